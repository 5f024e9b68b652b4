// Allocation (eq. 19) and the combination of the two levels' shares.
#include "tricopter/allocation.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

namespace {

constexpr double kKF = 6.85e-6;

TEST(Allocation, EachRotorCarriesAThirdAlongZ) {
  for (double mu : {0.0, 0.1414, -0.3}) {
    const double Fz = 6.9;
    const auto w = tricopter::allocate_thrust(Fz, kKF, mu);
    EXPECT_DOUBLE_EQ(w[0], w[1]);
    const double thrust_z = kKF * (w[0] * w[0] + w[1] * w[1] + w[2] * w[2] * std::cos(mu));
    EXPECT_NEAR(thrust_z, Fz, 1e-12);
    EXPECT_NEAR(kKF * w[2] * w[2] * std::cos(mu), Fz / 3, 1e-12);
  }
}

TEST(Allocation, NegativeThrustGivesZeroSpeed) {
  const auto w = tricopter::allocate_thrust(-1.0, kKF, 0.1);
  for (double v : w) EXPECT_EQ(v, 0.0);
}

TEST(Allocation, SharesAddInThrust) {
  const tricopter::RotorSpeeds hi = {593.8, 603.4, 544.4}, lo = {595, 605, 544};
  const auto w = tricopter::combine_shares(hi, lo, 1100.0);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(w[i] * w[i], hi[i] * hi[i] + lo[i] * lo[i], 1e-9);
  // The spec's evidence for the rule: the L-NMPC's reference share, taken by
  // both levels, gives the hover trim within 0.3%.
  const double trim[3] = {839.795, 853.402, 769.928};
  const tricopter::RotorSpeeds share = {595, 605, 544};
  const auto hover = tricopter::combine_shares(share, share, 1100.0);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(hover[i], trim[i], 0.003 * trim[i]) << i;
}

TEST(Allocation, SaturationGivesUpCollectiveThrustNotMoments) {
  // Take-off: full collective share on top of a differential low share.
  const tricopter::RotorSpeeds hi = {961, 961, 963}, lo = {560, 690, 300};
  const double max = 1100.0;
  const auto w = tricopter::combine_shares(hi, lo, max);
  double top = 0;
  for (int i = 0; i < 3; ++i) top = std::max(top, w[i]);
  EXPECT_NEAR(top, max, 1e-9);  // the limiting rotor at its limit, none above
  // One scale s on the high share's thrust, the low share's kept whole.
  const double s = (w[0] * w[0] - lo[0] * lo[0]) / (hi[0] * hi[0]);
  EXPECT_GT(s, 0.0);
  EXPECT_LT(s, 1.0);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(w[i] * w[i], s * hi[i] * hi[i] + lo[i] * lo[i], 1e-6) << i;
  // Differential thrust between rotors 1 and 2 (the roll moment) as commanded.
  EXPECT_NEAR(w[1] * w[1] - w[0] * w[0], lo[1] * lo[1] - lo[0] * lo[0], 1e-6);
}

TEST(Allocation, BelowTheLimitNothingIsScaled) {
  const tricopter::RotorSpeeds hi = {700, 700, 702}, lo = {600, 610, 540};
  const auto w = tricopter::combine_shares(hi, lo, 1100.0);
  for (int i = 0; i < 3; ++i) EXPECT_DOUBLE_EQ(w[i], std::hypot(hi[i], lo[i]));
}

TEST(Allocation, LowShareAboveTheLimitIsClamped) {
  const tricopter::RotorSpeeds hi = {500, 500, 500}, lo = {1200, 300, 300};
  const auto w = tricopter::combine_shares(hi, lo, 1100.0);
  EXPECT_DOUBLE_EQ(w[0], 1100.0);
  EXPECT_DOUBLE_EQ(w[1], 300.0);  // the high share is given up entirely
  EXPECT_DOUBLE_EQ(w[2], 300.0);
}

}  // namespace
