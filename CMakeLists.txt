cmake_minimum_required(VERSION 3.25)
project(tricopter_nmpc VERSION 0.1.0 LANGUAGES CXX)

# Code generator for embedded NMPC/NMHE (fixed-size RTI solvers), applied to a
# tilt-rotor tricopter, with a SUNDIALS host simulator and an Ipopt reference.

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(NMPC_WERROR "Treat warnings as errors (CI)" OFF)
# The simulator (SUNDIALS), the Ipopt references, the benchmark and the tests
# that use them exist for the host only: off by default in cross builds. Either
# way the generated solvers, src/, firmware/ and the remaining tests are built
# (a cross build generates with a host nmpc-codegen, cmake/NmpcGenerate.cmake).
if(CMAKE_CROSSCOMPILING)
  set(_nmpc_host_tools_default OFF)
else()
  set(_nmpc_host_tools_default ON)
endif()
option(NMPC_BUILD_HOST_TOOLS "Build the simulator, the Ipopt references, the benchmark and their tests"
  ${_nmpc_host_tools_default})

add_compile_options(-Wall -Wextra -Wpedantic)

# Host builds target this machine's CPU (AVX2 and FMA where it has them), as
# BLASFEO's X64_AUTOMATIC target does for acados: the fixed-size kernels run
# about twice as fast (nmpc-bench). Turn it off for host binaries that must run
# on other machines. Cross builds (the firmware) choose their CPU in their
# toolchain file. Per target: every target but those marked NMPC_PORTABLE, the
# installed copies of the generated libraries (cmake/NmpcGenerate.cmake), which
# the install test checks for instructions beyond the x86-64 baseline.
include(CheckCXXCompilerFlag)
set(_nmpc_native_default OFF)
if(NOT CMAKE_CROSSCOMPILING)
  check_cxx_compiler_flag(-march=native NMPC_COMPILER_HAS_MARCH_NATIVE)
  set(_nmpc_native_default ${NMPC_COMPILER_HAS_MARCH_NATIVE})
endif()
option(NMPC_NATIVE_ARCH "Compile host code for the build machine's CPU (-march=native)" ${_nmpc_native_default})
if(NMPC_NATIVE_ARCH)
  set(_nmpc_native "$<NOT:$<BOOL:$<TARGET_PROPERTY:NMPC_PORTABLE>>>")
  add_compile_options("$<${_nmpc_native}:-march=native>")
  # GCC 12 warns inside its own AVX-512 intrinsics wherever Eigen's AVX-512
  # packets are inlined (_mm512_undefined_pd, GCC bug 105593; masked partial
  # loads read as out of bounds), fixed in GCC 13. Only these three, only there.
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
    add_compile_options("$<${_nmpc_native}:-Wno-maybe-uninitialized;-Wno-uninitialized;-Wno-array-bounds>")
  endif()
endif()
if(NMPC_WERROR)
  add_compile_options(-Werror)
endif()

# Sanitized builds (presets asan and fuzz): every target, the generator
# included, is compiled and linked with -fsanitize=${NMPC_SANITIZE}; UBSan
# findings abort, or a test would only print "runtime error" and pass.
# NMPC_FUZZ (clang only) adds libFuzzer's coverage instrumentation and the
# targets in tests/fuzz/.
set(NMPC_SANITIZE "" CACHE STRING "Sanitizers of every target, e.g. address,undefined (empty: none)")
option(NMPC_FUZZ "Build the libFuzzer targets (tests/fuzz/, clang)" OFF)
set(NMPC_SANITIZER_LINK_OPTIONS "")
if(NMPC_SANITIZE)
  add_compile_options(-fsanitize=${NMPC_SANITIZE} -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  set(NMPC_SANITIZER_LINK_OPTIONS -fsanitize=${NMPC_SANITIZE})
  add_link_options(${NMPC_SANITIZER_LINK_OPTIONS})
  # LeakSanitizer reports CLN's (GiNaC's number library) never-freed
  # allocations when nmpc-codegen exits: third-party, suppressed wherever the
  # generator runs (cmake/NmpcGenerate.cmake, the test presets' LSAN_OPTIONS).
  set(NMPC_LSAN_OPTIONS "suppressions=${CMAKE_CURRENT_SOURCE_DIR}/tests/sanitizers/lsan.supp")
endif()
if(NMPC_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "NMPC_FUZZ needs clang++ (libFuzzer): configure with the fuzz preset")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  # Clang before 17 leaves C++14's sized deallocation off (GCC has it on): the
  # same operator delete overloads, and so the same allocation counter, in both.
  add_compile_options($<$<COMPILE_LANGUAGE:CXX>:-fsized-deallocation>)
endif()

if(CMAKE_CROSSCOMPILING)
  # Header-only: the host's Eigen serves every target, but the toolchain's package
  # search sees the target's sysroot only.
  find_package(Eigen3 3.4 REQUIRED NO_MODULE NO_CMAKE_FIND_ROOT_PATH)
else()
  find_package(Eigen3 3.4 REQUIRED NO_MODULE)
endif()

# The engine: header-only templates sized at compile time.
add_library(nmpc_engine INTERFACE)
target_include_directories(nmpc_engine INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(nmpc_engine INTERFACE Eigen3::Eigen)
include(GNUInstallDirs)
install(TARGETS nmpc_engine EXPORT nmpc-targets)
install(DIRECTORY include/nmpc DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})

enable_testing()
# Bare metal (the cortex-m7 preset): only the L-NMPC and the images' own
# sources (firmware/mcu/), generated with the host build's nmpc-codegen.
if(CMAKE_SYSTEM_NAME STREQUAL "Generic")
  include(cmake/NmpcGenerate.cmake)
  add_subdirectory(config)
  add_subdirectory(firmware/mcu)
  return()
endif()
# The generator runs on the build machine: built here in host builds; a cross
# build builds its own host copy (nmpc_host_codegen, cmake/NmpcGenerate.cmake).
if(NOT CMAKE_CROSSCOMPILING)
  add_subdirectory(codegen)
endif()
include(cmake/NmpcGenerate.cmake)
add_subdirectory(config)
add_subdirectory(src)
if(NMPC_BUILD_HOST_TOOLS)
  add_subdirectory(sim)
endif()
add_subdirectory(bench)  # nmpc-bench on the host only (bench/CMakeLists.txt), fc-probe everywhere
add_subdirectory(firmware)
add_subdirectory(tests)

# find_package(tricopter_nmpc) for users of the installed solvers.
install(EXPORT nmpc-targets NAMESPACE nmpc:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tricopter_nmpc
        FILE tricopter_nmpcTargets.cmake)
install(FILES cmake/tricopter_nmpcConfig.cmake DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tricopter_nmpc)
