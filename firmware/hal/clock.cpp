#include "hal/hal.hpp"

#include "nmpc/clock.hpp"

#include <cerrno>
#include <ctime>

namespace tricopter::fc {

// The engine's clock (std::chrono::steady_clock, CLOCK_MONOTONIC on Linux), so
// the solvers' timings, the socket deadlines and the loop's ticks agree.
std::uint64_t Clock::now_ns() { return nmpc::now_ns(); }

void Clock::sleep_until(std::uint64_t t_ns) {
  const timespec ts{static_cast<time_t>(t_ns / 1000000000ull), static_cast<long>(t_ns % 1000000000ull)};
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

}  // namespace tricopter::fc
