// nmpc::sin_cos against long double sinl/cosl (x86: 64-bit significand, so the
// reference's own error is ~2^-11 ulp of a double) over dense sweeps: the
// attitude range, every quadrant, near multiples of pi/2, up to the reduced
// range's end, and the libm fallback beyond it (large, NaN, infinite).
#include "nmpc/sin_cos.hpp"

#include <gtest/gtest.h>

#include <cfloat>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>

namespace {

// |got - exact| in units of the last place of the double nearest exact.
double ulp_error(double got, long double exact) {
  const double e = static_cast<double>(exact);
  if (e == 0.0) return got == 0.0 ? 0.0 : std::numeric_limits<double>::infinity();
  const int exponent = std::ilogb(e);
  const long double ulp = std::ldexp(1.0L, std::max(exponent, DBL_MIN_EXP - 1) - (DBL_MANT_DIG - 1));
  return static_cast<double>(std::fabs(static_cast<long double>(got) - exact) / ulp);
}

struct Worst {
  double ulp = 0;
  double at = 0;
  void check(double x) {
    const nmpc::SinCos sc = nmpc::sin_cos(x);
    const long double lx = x;
    for (const double err : {ulp_error(sc.sin, std::sin(lx)), ulp_error(sc.cos, std::cos(lx))}) {
      if (err > ulp) {
        ulp = err;
        at = x;
      }
    }
  }
};

// The documented bound: within 1 ulp of the exact value.
constexpr double kMaxUlp = 1.0;

TEST(SinCos, AttitudeRangeWithinOneUlp) {
  if (LDBL_MANT_DIG < 64) GTEST_SKIP() << "the reference needs a long double wider than double";
  Worst w;
  for (int i = -2000000; i <= 2000000; ++i) w.check(i * (M_PI / 4e6));  // [-pi/4, pi/4]
  for (int i = -1000000; i <= 1000000; ++i) w.check(i * (M_PI / 1e6));  // [-pi, pi], all quadrants
  // Tiny and subnormal angles: sin x = x, cos x = 1.
  for (double x = 1e-300; x < 1e-3; x *= 1.37) {
    w.check(x);
    w.check(-x);
  }
  w.check(DBL_TRUE_MIN);
  std::printf("max error %.3f ulp at x = %.17g\n", w.ulp, w.at);
  RecordProperty("max_ulp", std::to_string(w.ulp));
  EXPECT_LE(w.ulp, kMaxUlp) << "at x = " << w.at;
  for (const double zero : {0.0, -0.0}) {
    EXPECT_EQ(nmpc::sin_cos(zero).sin, 0.0);
    EXPECT_EQ(std::signbit(nmpc::sin_cos(zero).sin), std::signbit(zero));
    EXPECT_EQ(nmpc::sin_cos(zero).cos, 1.0);
  }
}

TEST(SinCos, WholeReducedRangeWithinOneUlp) {
  if (LDBL_MANT_DIG < 64) GTEST_SKIP() << "the reference needs a long double wider than double";
  Worst w;
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> uniform(-nmpc::kSinCosReducedMax, nmpc::kSinCosReducedMax);
  std::uniform_real_distribution<double> log_magnitude(-3.0, std::log10(nmpc::kSinCosReducedMax));
  for (int i = 0; i < 2000000; ++i) {
    w.check(uniform(rng));
    w.check(std::copysign(std::pow(10.0, log_magnitude(rng)), uniform(rng)));
  }
  // The double nearest each multiple of pi/2 in the range (the reduction's
  // worst cancellations: no double is closer to one) and its neighbours.
  for (int k = 1; k * M_PI_2 <= nmpc::kSinCosReducedMax; ++k) {
    double x = static_cast<double>(k * (3.14159265358979323846264338327950288L / 2));
    for (int j = 0; j < 4; ++j) x = std::nextafter(x, 1e300);
    for (int j = 0; j < 9; ++j) {
      w.check(x);
      w.check(-x);
      x = std::nextafter(x, 0.0);
    }
  }
  w.check(nmpc::kSinCosReducedMax);
  std::printf("max error %.3f ulp at x = %.17g\n", w.ulp, w.at);
  RecordProperty("max_ulp", std::to_string(w.ulp));
  EXPECT_LE(w.ulp, kMaxUlp) << "at x = " << w.at;
}

TEST(SinCos, BeyondTheRangeIsLibm) {
  for (const double x : {std::nextafter(nmpc::kSinCosReducedMax, 1e300), -1e6, 1e22, -1e300, DBL_MAX}) {
    const nmpc::SinCos sc = nmpc::sin_cos(x);
    EXPECT_EQ(sc.sin, std::sin(x)) << x;
    EXPECT_EQ(sc.cos, std::cos(x)) << x;
  }
  const nmpc::SinCos nan = nmpc::sin_cos(std::numeric_limits<double>::quiet_NaN());
  EXPECT_TRUE(std::isnan(nan.sin));
  EXPECT_TRUE(std::isnan(nan.cos));
  const nmpc::SinCos inf = nmpc::sin_cos(-std::numeric_limits<double>::infinity());
  EXPECT_TRUE(std::isnan(inf.sin));
  EXPECT_TRUE(std::isnan(inf.cos));
}

}  // namespace
