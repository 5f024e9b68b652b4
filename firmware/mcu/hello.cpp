// The smallest Cortex-M7 image: start-up, FPU, .data/.bss, semihosting.
// Prints a line computed in double precision, exits with status 0.
#include "semihosting.hpp"

namespace {
volatile double g_x = 0.5;  // .data: copied at reset
int g_zero;                 // .bss: zeroed at reset
}  // namespace

int main() {
  const double y = g_x * 3.0 + 0.25;  // on the FPU (vmul.f64): faults if it were off
  mcu::write("hello from the Cortex-M7: 0.5*3+0.25 = ");
  mcu::write_uint(static_cast<unsigned>(y * 100.0));
  mcu::write("/100\n");
  return g_zero;
}
