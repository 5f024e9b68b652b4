// sin and cos of one double angle together, inlined: the generated double
// models' state-dependent trigonometry (nmpc-codegen prints sin(a) and cos(a)
// of a state-dependent a as one nmpc::sin_cos(a)).
//
// Why not libm: the L-NMPC's attitude model needs sin and cos of phi and theta
// at each of its 240 model evaluations per preparation; libm's sincos is an
// out-of-line call with its own range checks (14.8 % of an L-NMPC run in a
// perf profile). Inlined, the two kernels' polynomials run interleaved with
// the surrounding model arithmetic.
//
// Method (the constants are derived by scripts/fit_sin_cos.py, which prints
// them and their error):
//  1. Reduction x = k pi/2 + r, |r| <= pi/4, k the integer nearest x 2/pi.
//     pi/2 is split into P1 + P2 + P3 (Cody-Waite): P1 and P2 have 33
//     significant bits, so k P1 and k P2 are exact for |k| < 2^20 and x - k P1
//     is exact (x and k P1 are within a factor of 2, Sterbenz); the split holds
//     119 bits of pi/2. The two remaining subtractions keep their rounding
//     errors (two-sum) as a correction lo, applied to first order in the
//     kernels. For |x| <= pi/4 (the attitude range) k = 0 and r = x.
//  2. Kernels in z = r^2 with minimax coefficients (relative error, fitted by
//     the script): sin r = r + r^3 S(z) and cos r = 1 - z/2 + z^2 C(z), both of
//     degree 5 in z; kernel error below 0.1 * 2^-53 relative. cos adds the
//     rounding error of w = 1 - z/2 back ((1 - w) - z/2 is exact), so the large
//     leading terms are rounded once.
//  3. The quadrant k mod 4 swaps and negates the pair.
// Accuracy (tests/engine/test_sin_cos.cpp, against long double over dense
// sweeps): within 1 ulp of the exact value for |x| <= kSinCosReducedMax
// (measured: at most 0.85 ulp, libm's ~0.5, in the -march=native build, where
// GCC contracts products and sums into FMAs; the reduction's products are
// exact with or without contraction).
// Beyond that, and for NaN and infinities, std::sin and std::cos are returned.
//
// Precondition: round-to-nearest (the default; the reduction rounds k with the
// 1.5 * 2^52 addition) and no -ffast-math (which may reassociate it away).
// Plain scalar C++: no intrinsics, any target (the Cortex-M7 and aarch64
// builds included).
#pragma once

#include <cmath>
#include <cstdint>

namespace nmpc {

// sin(x) and cos(x).
struct SinCos {
  double sin;
  double cos;
};

// The largest |x| reduced here (k <= 652); larger arguments go to libm,
// which reduces them exactly. No double in the range is closer to a multiple
// of pi/2 than 2^-60.5 (k = 29; scripts/fit_sin_cos.py), where the split's
// truncation is 2^-57.5 relative: the reduced argument keeps double accuracy.
inline constexpr double kSinCosReducedMax = 1024.0;

namespace sin_cos_detail {
// scripts/fit_sin_cos.py's output.
inline constexpr double kTwoOverPi = 0x1.45f306dc9c883p-1;
inline constexpr double kHalfPi1 = 0x1.921fb54400000p+0;
inline constexpr double kHalfPi2 = 0x1.0b4611a600000p-34;
inline constexpr double kHalfPi3 = 0x1.3198a2e037073p-69;
inline constexpr double kSin0 = -0x1.5555555555548p-3;
inline constexpr double kSin1 = 0x1.111111110f7d0p-7;
inline constexpr double kSin2 = -0x1.a01a019bfded9p-13;
inline constexpr double kSin3 = 0x1.71de3567d29c2p-19;
inline constexpr double kSin4 = -0x1.ae5e5a913e32cp-26;
inline constexpr double kSin5 = 0x1.5d8fd1a4cdb26p-33;
inline constexpr double kCos0 = 0x1.555555555554bp-5;
inline constexpr double kCos1 = -0x1.6c16c16c14f91p-10;
inline constexpr double kCos2 = 0x1.a01a019c844b4p-16;
inline constexpr double kCos3 = -0x1.27e4f7eac21c0p-22;
inline constexpr double kCos4 = 0x1.1ee9d7b345aa0p-29;
inline constexpr double kCos5 = -0x1.8fa4994383e44p-37;
// Adding and subtracting 1.5 * 2^52 rounds a double of magnitude < 2^51 to
// the nearest integer (ties to even) in the current rounding mode.
inline constexpr double kRoundShift = 0x1.8p52;
// Below pi/4 (rounded down) x is its own reduced argument.
inline constexpr double kQuarterPi = 0x1.921fb54442d18p-1;
}  // namespace sin_cos_detail

namespace sin_cos_detail {
// sin and cos of r + lo, |r| <= pi/4 (a little beyond after rounding k),
// |lo| < 2^-52 |r|. sin(r + lo) = sin r + lo cos r and cos(r + lo) = cos r -
// lo sin r to first order, with cos r ~ 1 - z/2 and sin r ~ r. The
// polynomials in Estrin's scheme (pairs, then z^2 and z^4): half Horner's
// latency. sin takes the sign of r: -0 stays -0 (r + tiny would round to +0),
// and no double in the range reduces to 0.
template <bool kCorrection>
inline SinCos kernels(double r, double lo) {
  const double z = r * r;
  const double z2 = z * z;
  const double z4 = z2 * z2;
  const double hz = 0.5 * z;
  const double sp = (kSin0 + z * kSin1) + z2 * (kSin2 + z * kSin3) + z4 * (kSin4 + z * kSin5);
  const double cp = (kCos0 + z * kCos1) + z2 * (kCos2 + z * kCos3) + z4 * (kCos4 + z * kCos5);
  const double w = 1.0 - hz;
  if constexpr (kCorrection) {
    const double s = r + ((r * z) * sp + (lo - lo * hz));
    const double c = w + ((((1.0 - w) - hz) - r * lo) + z2 * cp);
    return {std::copysign(s, r), c};
  } else {
    const double s = r + (r * z) * sp;
    const double c = w + (((1.0 - w) - hz) + z2 * cp);
    return {std::copysign(s, r), c};
  }
}

// Out of line and cold: the libm fallback's call would otherwise make every
// caller save registers and align its stack on the fast path too.
[[gnu::cold, gnu::noinline]] inline SinCos libm_sin_cos(double x) { return {std::sin(x), std::cos(x)}; }
}  // namespace sin_cos_detail

// {sin(x), cos(x)}; see the file comment for the method and its accuracy.
inline SinCos sin_cos(double x) {
  using namespace sin_cos_detail;
  const double ax = std::fabs(x);
  // The attitude range needs no reduction (a branch the models' angles
  // predict: its latency would precede both kernels).
  if (ax <= kQuarterPi) return kernels<false>(x, 0.0);
  // The negated comparison also sends NaN to libm.
  if (!(ax <= kSinCosReducedMax)) return libm_sin_cos(x);
  const double k = (x * kTwoOverPi + kRoundShift) - kRoundShift;
  // r + lo = x - k (P1 + P2 + P3): the two subtractions' rounding errors kept
  // (two-sum), so a near multiple of pi/2 keeps its relative accuracy.
  const double t = x - k * kHalfPi1;  // exact
  const double u2 = k * kHalfPi2;     // exact
  const double a = t - u2;
  const double a_t = a - t;
  const double e1 = (t - (a - a_t)) - (u2 + a_t);
  const double u3 = k * kHalfPi3;
  const double r = a - u3;
  const double r_a = r - a;
  const SinCos sc = kernels<true>(r, e1 + ((a - (r - r_a)) - (u3 + r_a)));
  // Quadrant q = k mod 4: (sin, cos) = (s, c), (c, -s), (-s, -c), (-c, s).
  const auto q = static_cast<std::uint32_t>(static_cast<std::int32_t>(k));
  const double sin_abs = (q & 1U) ? sc.cos : sc.sin;
  const double cos_abs = (q & 1U) ? sc.sin : sc.cos;
  return {(q & 2U) ? -sin_abs : sin_abs, ((q + 1U) & 2U) ? -cos_abs : cos_abs};
}

}  // namespace nmpc
