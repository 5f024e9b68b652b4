// Start-up code of the Cortex-M7 images (firmware/targets/*/): the vector
// table, the reset handler and loud fault handlers. Board-independent: the
// linker script places things and defines the symbols below
// (firmware/targets/mps2_an500/, firmware/targets/stm32h743/).
//
// Reset: the FPU is enabled before anything else runs (the C++ code may use
// the FPU's registers anywhere, memcpy included), then .data and the code
// that runs from ITCM (.itcm_text; empty where there is none) are copied from
// their load addresses, .bss is zeroed, the static constructors run, then
// main(); its return value ends the program through semihosting.
#include "semihosting.hpp"

#include <cstdint>
#include <cstring>

extern "C" {
// Linker-script symbols: load address, start and end of each region to set up.
extern std::uint32_t _sidata[], _sdata[], _edata[], _sbss[], _ebss[], _estack[];
extern std::uint32_t _siitcm[], _sitcm[], _eitcm[];
void __libc_init_array();
// main() under a name C++ allows to call (the same symbol).
int application_main() __asm__("main");
// newlib's __libc_init_array calls these; -nostartfiles leaves them out.
void _init() {}
void _fini() {}
void Reset_Handler();
[[noreturn]] void reset_continue();
}

// The reset handler's C++ part, after the FPU is on.
extern "C" void reset_continue() {
  std::memcpy(_sdata, _sidata, static_cast<std::size_t>(_edata - _sdata) * 4);
  std::memcpy(_sitcm, _siitcm, static_cast<std::size_t>(_eitcm - _sitcm) * 4);
  std::memset(_sbss, 0, static_cast<std::size_t>(_ebss - _sbss) * 4);
  __asm__ volatile("dsb\n isb" ::: "memory");  // the copied code is fetched fresh
  __libc_init_array();
  mcu::exit(application_main());
}

namespace {

[[noreturn]] void fault(const char* what) {
  const std::uint32_t cfsr = *reinterpret_cast<volatile std::uint32_t*>(0xE000ED28);
  mcu::write("FATAL: ");
  mcu::write(what);
  mcu::write(" CFSR=0x");
  mcu::write_hex32(cfsr);
  mcu::write("\n");
  mcu::exit(71);
}

void nmi() { fault("NMI"); }
void hard_fault() { fault("HardFault"); }
void mem_manage() { fault("MemManage"); }
void bus_fault() { fault("BusFault"); }
void usage_fault() { fault("UsageFault"); }
void unexpected() { fault("unexpected exception"); }

}  // namespace

// CPACR (0xE000ED88): full access to CP10 and CP11, the FPU, before any
// floating-point instruction; hence in assembly, with no compiled code before.
extern "C" __attribute__((naked, noreturn)) void Reset_Handler() {
  __asm__ volatile(
      "ldr r0, =0xE000ED88\n"
      "ldr r1, [r0]\n"
      "orr r1, r1, #(0xF << 20)\n"
      "str r1, [r0]\n"
      "dsb\n"
      "isb\n"
      "b reset_continue\n");
}

// The ARMv7-M core's vector table (the parts' own interrupts are never enabled).
using Handler = void (*)();
extern "C" __attribute__((section(".isr_vector"), used)) const Handler g_vectors[16] = {
    reinterpret_cast<Handler>(_estack),
    Reset_Handler,
    nmi,
    hard_fault,
    mem_manage,
    bus_fault,
    usage_fault,
    nullptr,
    nullptr,
    nullptr,
    nullptr,
    unexpected,  // SVCall
    unexpected,  // DebugMonitor
    nullptr,
    unexpected,  // PendSV
    unexpected,  // SysTick (the instruction counter polls it: no interrupt)
};
