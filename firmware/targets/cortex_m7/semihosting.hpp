// Semihosting for the Cortex-M7 images: the program talks to the debugger
// (here qemu-system-arm -semihosting-config enable=on,target=native) through
// `bkpt 0xab`. No stdio, no heap: text goes out as it is written; a real
// board without a debugger attached would stop at the breakpoint.
#pragma once

#include <cstdint>

namespace mcu {

// Writes a NUL-terminated string to the debugger's console (SYS_WRITE0).
void write(const char* text);
// Writes v in decimal, or as 8 / 16 hex digits (the exact bits of a float or
// double, for comparisons that must not go through a decimal conversion).
void write_uint(std::uint64_t v);
void write_hex32(std::uint32_t v);
void write_hex64(std::uint64_t v);
// The command line the debugger passes (SYS_GET_CMDLINE; QEMU: the -kernel
// file, then -append); false if there is none.
bool command_line(char* buffer, int size);
// Ends the program with this status (SYS_EXIT_EXTENDED: QEMU exits with it).
[[noreturn]] void exit(int status);

}  // namespace mcu
