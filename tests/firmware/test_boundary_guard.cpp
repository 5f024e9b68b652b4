// The firmware's boundary guard (firmware/app/boundary_guard.hpp) on its own:
// which measurements pass, when the failsafe starts, what it flies, and when
// it ends.
#include "app/boundary_guard.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace {

using tricopter::LoopOutput;
using tricopter::Measurement;
using tricopter::fc::BoundaryGuard;
using tricopter::fc::BoundarySettings;
using tricopter::sitl::Mode;
using Preview = tricopter::FlightLoop::PositionPreview;

Measurement hovering() {
  Measurement z;
  z.state[2] = 1.5;
  z.applied_input = {840.0, 853.0, 770.0, 0.14};
  return z;
}

LoopOutput airborne_at(double x, double y, double z) {
  LoopOutput o;
  o.state_estimate[0] = x;
  o.state_estimate[1] = y;
  o.state_estimate[2] = z;
  o.estimator_running = true;
  return o;
}

Preview mission() {
  Preview p;
  for (auto& n : p) n = {1.5, 0.0, 1.5};
  return p;
}

TEST(BoundaryGuard, PassesPlausibleMeasurementsAndRefusesTheRest) {
  BoundaryGuard g;
  const Measurement ok = hovering();
  EXPECT_TRUE(g.plausible(ok));
  Measurement noisy_rest = ok;
  noisy_rest.applied_input = {-0.004, 0.002, -0.001, 0.0};  // rotors at rest read through noise
  EXPECT_TRUE(g.plausible(noisy_rest));
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int i = 0; i < 16; ++i) {
    Measurement bad = ok;
    (i < 12 ? bad.state[i] : bad.applied_input[i - 12]) = nan;
    EXPECT_FALSE(g.plausible(bad)) << "NaN in entry " << i;
  }
  Measurement far = ok;
  far.state[0] = 5000.0;
  EXPECT_FALSE(g.plausible(far));
  Measurement spinning = ok;
  spinning.state[9] = 80.0;  // 80 rad/s: a failed gyro, not a tricopter
  EXPECT_FALSE(g.plausible(spinning));
  Measurement overspeed = ok;
  overspeed.applied_input[1] = 5000.0;
  EXPECT_FALSE(g.plausible(overspeed));

  Preview p = mission();
  const Measurement* use = nullptr;
  EXPECT_EQ(g.update(&ok, airborne_at(0, 0, 1.5), p, &use), Mode::kNormal);
  EXPECT_EQ(g.update(&far, airborne_at(0, 0, 1.5), p, &use), Mode::kPredicting);
  EXPECT_EQ(use, nullptr);  // the flight loop sees it as missing
  EXPECT_EQ(g.counts().invalid, 1u);
  EXPECT_EQ(g.update(&ok, airborne_at(0, 0, 1.5), p, &use), Mode::kNormal);
  EXPECT_EQ(use, &ok);
  // Set-points are part of the sample: non-finite or absurd ones refuse it.
  Preview bad = mission();
  bad[7][1] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(g.plausible(bad));
  EXPECT_EQ(g.update(&ok, airborne_at(0, 0, 1.5), bad, &use), Mode::kPredicting);
  EXPECT_EQ(use, nullptr);
  Preview far_away = mission();
  far_away[0][0] = 1e6;
  EXPECT_EQ(g.update(&ok, airborne_at(0, 0, 1.5), far_away, &use), Mode::kPredicting);
  EXPECT_EQ(g.counts().invalid, 3u);
}

TEST(BoundaryGuard, BeforeTheFirstMeasurementIdlesAndCountsNothing) {
  BoundaryGuard g;
  const Measurement* use = nullptr;
  for (int k = 0; k < 100; ++k) {  // a second of a program started before its sensors
    Preview p = mission();
    EXPECT_EQ(g.update(nullptr, LoopOutput{}, p, &use), Mode::kIdle) << k;
  }
  EXPECT_EQ(g.counts().late, 0u);
  EXPECT_EQ(g.counts().failsafe_entries, 0u);
  EXPECT_EQ(g.counts().fallback_samples, 0u);
  const Measurement z = hovering();
  Preview p = mission();
  EXPECT_EQ(g.update(&z, LoopOutput{}, p, &use), Mode::kNormal);  // at once: nothing to recover from
  EXPECT_EQ(use, &z);
  EXPECT_EQ(g.counts().recoveries, 0u);
}

TEST(BoundaryGuard, DescendsAfterTheMissingLimitThenIdles) {
  BoundarySettings s;
  s.missing_limit = 5;
  s.descent_rate_m_s = 0.5;
  s.touchdown_margin_s = 1.0;
  s.descent_target_below_ground_m = 0.3;
  BoundaryGuard g(s);
  const LoopOutput last = airborne_at(1.0, -2.0, 1.5);
  const Measurement* use = nullptr;
  const Measurement first = hovering();
  Preview p0 = mission();
  ASSERT_EQ(g.update(&first, last, p0, &use), Mode::kNormal);
  for (int k = 0; k < 4; ++k) {
    Preview p = mission();
    EXPECT_EQ(g.update(nullptr, last, p, &use), Mode::kPredicting) << k;
    EXPECT_EQ(p, mission()) << "set-points must stay the mission's while predicting";
  }
  Preview p = mission();
  ASSERT_EQ(g.update(nullptr, last, p, &use), Mode::kFailsafeDescent);
  EXPECT_EQ(g.counts().failsafe_entries, 1u);
  // Hold at the estimate's x, y (level); descent from its altitude at the rate.
  for (std::size_t j = 0; j < p.size(); ++j) {
    EXPECT_DOUBLE_EQ(p[j][0], 1.0);
    EXPECT_DOUBLE_EQ(p[j][1], -2.0);
    EXPECT_NEAR(p[j][2], 1.5 - 0.5 * 0.01 * static_cast<double>(j), 1e-12) << j;
  }
  // 1.5 m at 0.5 m/s is 3 s, plus the 1 s margin: idle after 400 samples of descent.
  int descent = 1;
  Mode m = Mode::kFailsafeDescent;
  while (m == Mode::kFailsafeDescent && descent < 1000) {
    Preview q = mission();
    m = g.update(nullptr, last, q, &use);
    if (m == Mode::kFailsafeDescent) {
      ++descent;
      EXPECT_GE(q[0][2], -s.descent_target_below_ground_m);
    }
  }
  EXPECT_EQ(m, Mode::kIdle);
  EXPECT_EQ(descent, 400);
  EXPECT_EQ(g.counts().idle_entries, 1u);
  EXPECT_EQ(g.counts().late, 5u + 400u);
  // Measurements back: recover after three valid ones in a row, restarting from the ground.
  const Measurement z = hovering();
  Preview q = mission();
  EXPECT_EQ(g.update(&z, last, q, &use), Mode::kIdle);
  EXPECT_EQ(g.update(&z, last, q, &use), Mode::kIdle);
  EXPECT_EQ(g.update(&z, last, q, &use), Mode::kNormal);
  EXPECT_TRUE(g.restart_from_ground());
  EXPECT_EQ(g.counts().recoveries, 1u);
}

TEST(BoundaryGuard, OnTheGroundWithoutMeasurementsGoesStraightToIdle) {
  BoundaryGuard g;
  LoopOutput on_ground;  // estimator not running: never lifted off
  const Measurement* use = nullptr;
  const Measurement z = hovering();
  Preview p0 = mission();
  ASSERT_EQ(g.update(&z, on_ground, p0, &use), Mode::kNormal);
  Mode m = Mode::kNormal;
  for (int k = 0; k < 5; ++k) {
    Preview p = mission();
    m = g.update(nullptr, on_ground, p, &use);
  }
  EXPECT_EQ(m, Mode::kIdle);
  EXPECT_EQ(g.counts().failsafe_entries, 1u);
  EXPECT_EQ(g.counts().idle_entries, 1u);
}

TEST(BoundaryGuard, AFewMissingSamplesDoNotTriggerTheFailsafe) {
  BoundaryGuard g;
  const Measurement z = hovering();
  const Measurement* use = nullptr;
  for (int k = 0; k < 100; ++k) {
    Preview p = mission();
    const bool missing = k % 5 < 4 && k % 10 < 4;  // bursts of 4
    EXPECT_NE(g.update(missing ? nullptr : &z, airborne_at(0, 0, 1.5), p, &use), Mode::kFailsafeDescent) << k;
  }
  EXPECT_EQ(g.counts().failsafe_entries, 0u);
}

}  // namespace
