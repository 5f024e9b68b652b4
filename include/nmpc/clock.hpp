// Monotonic time for the solvers' per-phase timing.
//
// Hosted builds use std::chrono::steady_clock. Bare-metal builds define
// NMPC_EXTERNAL_CLOCK and provide `uint64_t nmpc_clock_ns(void)` from their HAL
// (a cycle counter or a timer), so the engine itself needs no OS.
#pragma once

#include <cstdint>

#ifdef NMPC_EXTERNAL_CLOCK
extern "C" std::uint64_t nmpc_clock_ns(void);
#else
#include <chrono>
#endif

namespace nmpc {

inline std::uint64_t now_ns() {
#ifdef NMPC_EXTERNAL_CLOCK
  return nmpc_clock_ns();
#else
  return static_cast<std::uint64_t>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                        std::chrono::steady_clock::now().time_since_epoch())
                                        .count());
#endif
}

}  // namespace nmpc
