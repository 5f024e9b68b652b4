#include "semihosting.hpp"

#include <cerrno>
#include <cstddef>

namespace mcu {
namespace {

// ARM semihosting operations (Arm IHI 0056).
constexpr int kSysWrite0 = 0x04;
constexpr int kSysGetCmdline = 0x15;
constexpr int kSysExitExtended = 0x20;
constexpr std::uint32_t kAdpStoppedApplicationExit = 0x20026;

int call(int op, const void* arg) {
  register int r0 __asm__("r0") = op;
  register const void* r1 __asm__("r1") = arg;
  __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
  return r0;
}

}  // namespace

void write(const char* text) { call(kSysWrite0, text); }

void write_uint(std::uint64_t v) {
  char digits[21];
  int n = sizeof digits - 1;
  digits[n] = '\0';
  do {
    digits[--n] = static_cast<char>('0' + v % 10);
    v /= 10;
  } while (v != 0);
  write(digits + n);
}

namespace {
void write_hex(std::uint64_t v, int nibbles) {
  char digits[17];
  for (int i = 0; i < nibbles; ++i) digits[i] = "0123456789abcdef"[(v >> (4 * (nibbles - 1 - i))) & 0xf];
  digits[nibbles] = '\0';
  write(digits);
}
}  // namespace

void write_hex32(std::uint32_t v) { write_hex(v, 8); }
void write_hex64(std::uint64_t v) { write_hex(v, 16); }

bool command_line(char* buffer, int size) {
  struct {
    char* buffer;
    int size;
  } block{buffer, size - 1};
  if (call(kSysGetCmdline, &block) != 0) return false;
  buffer[block.size] = '\0';
  return true;
}

void exit(int status) {
  const std::uint32_t block[2] = {kAdpStoppedApplicationExit, static_cast<std::uint32_t>(status)};
  call(kSysExitExtended, block);
  for (;;) __asm__ volatile("bkpt 0");  // no debugger took it
}

}  // namespace mcu

// The images have no heap: anything that asks newlib for memory ends the
// program with a message (the map-file test also checks that no allocator is
// linked at all).
extern "C" void* _sbrk(std::ptrdiff_t) {
  mcu::write("FATAL: _sbrk called: this image has no heap\n");
  mcu::exit(70);
}
