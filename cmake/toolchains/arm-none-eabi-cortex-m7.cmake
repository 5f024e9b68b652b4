# Cross toolchain for the attitude microcontroller: bare-metal Cortex-M7
# (STM32F7/H7 class), Debian's gcc-arm-none-eabi 12 with newlib.
#
#   cmake --workflow --preset cortex-m7      (CMakePresets.json; build-cortex-m7/)
#
# Only the L-NMPC and the images' own sources are cross-compiled
# (firmware/mcu/); the images run under qemu-system-arm -M mps2-an500 (a
# Cortex-M7 with a double-precision FPU) and the STM32H743 image is linked
# only. The code generator and the host references come from the host build
# (build/; the preset's NMPC_HOST_* variables).
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR arm)

set(_nmpc_triple arm-none-eabi)
set(CMAKE_C_COMPILER ${_nmpc_triple}-gcc)
set(CMAKE_CXX_COMPILER ${_nmpc_triple}-g++)
set(CMAKE_ASM_COMPILER ${_nmpc_triple}-gcc)
# No operating system to run a test program: compiler checks build a library.
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)

set(CMAKE_FIND_ROOT_PATH /usr/lib/${_nmpc_triple})
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)

# The core and its double-precision FPU (STM32H7, mps2-an500). A float image
# for a single-precision FPU (STM32F7: fpv5-sp-d16) adds -mfpu=fpv5-sp-d16 to
# its own targets, compile and link (firmware/mcu/CMakeLists.txt): the last
# -mfpu wins and selects newlib's v7e-m+fp multilib instead of v7e-m+dp.
# No exceptions, no RTTI, no guarded statics (one thread), no heap in Eigen
# (EIGEN_NO_MALLOC turns any allocation into an assertion).
set(NMPC_CORTEX_M7_FLAGS "-mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard -mthumb")
set(CMAKE_C_FLAGS_INIT "${NMPC_CORTEX_M7_FLAGS} -ffunction-sections -fdata-sections")
set(CMAKE_CXX_FLAGS_INIT
  "${NMPC_CORTEX_M7_FLAGS} -ffunction-sections -fdata-sections -fno-exceptions -fno-rtti -fno-threadsafe-statics -DEIGEN_NO_MALLOC")
set(CMAKE_ASM_FLAGS_INIT "${NMPC_CORTEX_M7_FLAGS}")
# newlib-nano's libc and libm for memcpy and the maths; no libgloss (the
# images' own semihosting, firmware/targets/cortex_m7/: no stdio, no heap),
# their own start-up code and linker scripts, unused sections dropped.
set(CMAKE_EXE_LINKER_FLAGS_INIT "--specs=nano.specs -nostartfiles -Wl,--gc-sections")
