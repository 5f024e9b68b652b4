// What the C API fuzz targets feed the solvers: doubles drawn from the input,
// weighted towards the values that break numerical code (NaN, +-inf, huge,
// tiny, signed zeros) and towards plausible ones, so that a run also reaches
// the solvers' success paths; and the check of the status codes they return.
#pragma once

#include <fuzzer/FuzzedDataProvider.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>

#include "nmpc/status.h"

namespace nmpc::fuzz {

inline double draw_double(FuzzedDataProvider& in, double nominal) {
  constexpr double kSpecial[] = {std::numeric_limits<double>::quiet_NaN(),
                                 std::numeric_limits<double>::infinity(),
                                 -std::numeric_limits<double>::infinity(),
                                 std::numeric_limits<double>::max(),
                                 -std::numeric_limits<double>::max(),
                                 std::numeric_limits<double>::denorm_min(),
                                 std::numeric_limits<double>::min(),
                                 1e300,
                                 -1e300,
                                 1e150,
                                 0.0,
                                 -0.0};
  switch (in.ConsumeIntegralInRange(0, 3)) {
    case 0: return kSpecial[in.ConsumeIntegralInRange<std::size_t>(0, std::size(kSpecial) - 1)];
    case 1: return in.ConsumeFloatingPoint<double>();  // any bit pattern's magnitude
    case 2: return nominal * (1.0 + in.ConsumeFloatingPointInRange(-0.5, 0.5));
    default: return nominal + in.ConsumeFloatingPointInRange(-1.0, 1.0);
  }
}

template <int M>
void draw_doubles(FuzzedDataProvider& in, double (&out)[M], const double* nominal = nullptr) {
  for (int i = 0; i < M; ++i) out[i] = draw_double(in, nominal ? nominal[i] : 0.0);
}

template <int M>
bool all_finite(const double (&v)[M]) {
  for (double d : v) {
    if (!std::isfinite(d)) return false;
  }
  return true;
}

// With NMPC_FUZZ_TRACE set, each call and what it got, on stderr: replaying a
// crash with it shows the sequence that led there.
inline bool tracing() {
  static const bool on = std::getenv("NMPC_FUZZ_TRACE") != nullptr;
  return on;
}
template <int M>
void trace(const char* call, int index, const double (&v)[M], int status) {
  if (!tracing()) return;
  std::fprintf(stderr, "%s(%d) -> %d:", call, index, status);
  for (double d : v) std::fprintf(stderr, " %.17g", d);
  std::fprintf(stderr, "\n");
}
inline void trace(const char* call, int index, int status) {
  if (tracing()) std::fprintf(stderr, "%s(%d) -> %d\n", call, index, status);
}

// A property of the C API failed: report it as a crash, with the input
// libFuzzer saves next to it.
[[noreturn]] inline void violated(const char* what, int status) {
  std::fprintf(stderr, "fuzz: %s (status %d)\n", what, status);
  std::abort();
}

inline void check(bool property, const char* what, int status) {
  if (!property) violated(what, status);
}

// Every int the C API returns is one of status.h's codes.
inline int known(int status) {
  check(status >= NMPC_SUCCESS && status <= NMPC_NUMERICAL_ERROR, "status outside status.h", status);
  return status;
}

inline bool usable(int status) { return status == NMPC_SUCCESS || status == NMPC_QP_MAX_ITERATIONS; }

}  // namespace nmpc::fuzz
