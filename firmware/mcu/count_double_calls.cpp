// The float image's check that it does no double-precision arithmetic at run
// time: on a single-precision FPU (-mfpu=fpv5-sp-d16) every double operation
// is a call into libgcc's software routines. The link wraps each of them
// (ld --wrap, firmware/mcu/CMakeLists.txt): the wrapper counts the call and
// goes on to the routine; the image prints the count after its replay.
#include <cstdint>

extern "C" {
// Arithmetic and comparisons; conversions between float and double (and
// integers) apart: the solver's options hold double tolerances, converted
// once per QP (3 per sample), never per element.
volatile std::uint32_t g_double_calls = 0;
volatile std::uint32_t g_double_conversions = 0;
}

// A wrapper keeps every argument register (the routines take doubles in
// r0-r3: the base procedure-call standard, whatever the FPU).
#define MCU_COUNT_CALLS_TO(routine, counter)            \
  __asm__(".section .text.__wrap_" #routine ",\"ax\",%progbits\n" \
          ".global __wrap_" #routine "\n"               \
          ".type __wrap_" #routine ", %function\n"      \
          ".thumb_func\n"                               \
          "__wrap_" #routine ":\n"                      \
          "  push {r0, r1}\n"                           \
          "  ldr r0, =" #counter "\n"                   \
          "  ldr r1, [r0]\n"                            \
          "  adds r1, r1, #1\n"                         \
          "  str r1, [r0]\n"                            \
          "  pop {r0, r1}\n"                            \
          "  b __real_" #routine "\n"                   \
          ".ltorg\n"                                    \
          ".previous\n");

MCU_COUNT_CALLS_TO(__aeabi_dadd, g_double_calls)
MCU_COUNT_CALLS_TO(__aeabi_dsub, g_double_calls)
MCU_COUNT_CALLS_TO(__aeabi_drsub, g_double_calls)
MCU_COUNT_CALLS_TO(__aeabi_dmul, g_double_calls)
MCU_COUNT_CALLS_TO(__aeabi_ddiv, g_double_calls)
MCU_COUNT_CALLS_TO(__aeabi_dcmpeq, g_double_calls)
MCU_COUNT_CALLS_TO(__aeabi_dcmplt, g_double_calls)
MCU_COUNT_CALLS_TO(__aeabi_dcmple, g_double_calls)
MCU_COUNT_CALLS_TO(__aeabi_dcmpge, g_double_calls)
MCU_COUNT_CALLS_TO(__aeabi_dcmpgt, g_double_calls)
MCU_COUNT_CALLS_TO(__aeabi_dcmpun, g_double_calls)
MCU_COUNT_CALLS_TO(__aeabi_f2d, g_double_conversions)
MCU_COUNT_CALLS_TO(__aeabi_d2f, g_double_conversions)
MCU_COUNT_CALLS_TO(__aeabi_i2d, g_double_conversions)
MCU_COUNT_CALLS_TO(__aeabi_ui2d, g_double_conversions)
MCU_COUNT_CALLS_TO(__aeabi_l2d, g_double_conversions)
MCU_COUNT_CALLS_TO(__aeabi_ul2d, g_double_conversions)
MCU_COUNT_CALLS_TO(__aeabi_d2iz, g_double_conversions)
MCU_COUNT_CALLS_TO(__aeabi_d2uiz, g_double_conversions)
MCU_COUNT_CALLS_TO(__aeabi_d2lz, g_double_conversions)
MCU_COUNT_CALLS_TO(__aeabi_d2ulz, g_double_conversions)
MCU_COUNT_CALLS_TO(__adddf3, g_double_calls)
MCU_COUNT_CALLS_TO(__subdf3, g_double_calls)
MCU_COUNT_CALLS_TO(__muldf3, g_double_calls)
MCU_COUNT_CALLS_TO(__divdf3, g_double_calls)
MCU_COUNT_CALLS_TO(__extendsfdf2, g_double_conversions)
MCU_COUNT_CALLS_TO(__truncdfsf2, g_double_conversions)
