# Cross toolchain for the flight computer: 64-bit Arm Linux (Raspberry Pi 4/5,
# Jetson class), Debian's crossbuild-essential-arm64 (aarch64-linux-gnu-gcc 12).
#
#   cmake --workflow --preset aarch64      (CMakePresets.json; build-aarch64/)
#
# Executables are linked statically, so they run on any aarch64 Linux whatever its
# glibc, and here under qemu-user: ctest runs every test as `qemu-aarch64 <exe>`
# (no binfmt needed). The code generator is never cross-compiled: the project
# builds a host nmpc-codegen itself (cmake/NmpcGenerate.cmake, cmake/host-codegen/).
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)

set(_nmpc_triple aarch64-linux-gnu)
set(CMAKE_C_COMPILER ${_nmpc_triple}-gcc)
set(CMAKE_CXX_COMPILER ${_nmpc_triple}-g++)

# The target's libraries and headers come only from the cross sysroot; programs
# (the host's python3, bash, the generator) only from the host. Packages: only
# the sysroot as well, so that no x86-64 library is picked up through a host
# CMake package; the header-only Eigen is the one exception and is found with
# NO_CMAKE_FIND_ROOT_PATH (CMakeLists.txt), GoogleTest is built from the
# sources in /usr/src/googletest (tests/CMakeLists.txt).
set(CMAKE_FIND_ROOT_PATH /usr/${_nmpc_triple})
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)

# CPU: the ARMv8.0-A baseline, so that one binary runs on every board of the
# class: Cortex-A53 (Pi 3, Zero 2), A57 (Jetson Nano/TX2), A72 (Pi 4), A76 (Pi 5,
# ARMv8.2-A) and A78AE (Jetson Orin). -mcpu=cortex-a72 would already be wrong for
# a Pi 5 (and -mcpu=cortex-a76 illegal on a Pi 4: v8.2 instructions). Scheduling
# is tuned for the Cortex-A72, a middle ground whose code runs well on the
# others. A build for one board only may set NMPC_AARCH64_CPU_FLAGS, e.g.
# -mcpu=cortex-a76 for a Pi 5 (cmake -DNMPC_AARCH64_CPU_FLAGS=... --fresh).
# NEON and scalar FMA are part of the baseline: results differ from x86 in the
# last bits, tests compare with tolerances.
set(NMPC_AARCH64_CPU_FLAGS "-march=armv8-a -mtune=cortex-a72" CACHE STRING
  "CPU flags of the aarch64 cross build (default: any ARMv8-A, tuned for the Cortex-A72)")
set(CMAKE_C_FLAGS_INIT "${NMPC_AARCH64_CPU_FLAGS}")
set(CMAKE_CXX_FLAGS_INIT "${NMPC_AARCH64_CPU_FLAGS}")

# Static executables: no dependence on the target's shared libraries.
set(CMAKE_EXE_LINKER_FLAGS_INIT "-static")

# ctest (and gtest_discover_tests) run target executables through qemu-user.
# (Debian package qemu-user; scripts/setup.sh --firmware installs it.)
find_program(NMPC_QEMU_AARCH64 qemu-aarch64)
if(NMPC_QEMU_AARCH64)
  set(CMAKE_CROSSCOMPILING_EMULATOR ${NMPC_QEMU_AARCH64})
else()
  set(CMAKE_CROSSCOMPILING_EMULATOR qemu-aarch64)
endif()
