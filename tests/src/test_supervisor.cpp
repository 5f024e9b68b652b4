// The supervisor in the flight loop (tricopter/supervisor.hpp, src/flight_loop.cpp):
// each failure injected into a flying cascade (against the CVODE plant), the
// vehicle's answer judged on the plant's own state, the event counted in the
// health word; and the set-point supervision alone.
#include "flight_fixture.hpp"
#include "tricopter/supervisor.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <string>

namespace {

using tricopter::FlightLoop;
using tricopter::FlightLoopSettings;
using tricopter::FlightMode;
using tricopter::InjectedFault;
using tricopter::LoopOutput;
using tricopter::Measurement;
using tricopter::SetpointSupervisor;
using tricopter::SupervisorSettings;
using tricopter::test::Flight;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr int kNodes = 31;

// --- Set-points alone.

struct Shaper {
  SupervisorSettings s;
  SetpointSupervisor sup;
  std::array<SetpointSupervisor::Position, kNodes> preview{};
  std::uint32_t step(const SetpointSupervisor::Position& target) {
    preview.fill(target);
    return sup.supervise(s, preview.data(), kNodes, 0.01, 0.01);
  }
};

TEST(SetpointSupervisor, PassesStepsUpToMaxStepUnchanged) {
  Shaper sh;
  sh.sup.restart_at({0, 0, 0});
  EXPECT_EQ(sh.step({0, 0, 1.5}), 0u);  // the square's take-off
  EXPECT_EQ(sh.preview[0], (SetpointSupervisor::Position{0, 0, 1.5}));
  EXPECT_EQ(sh.step({1.5, 0, 1.5}), 0u);  // and its steps
  EXPECT_EQ(sh.preview[0], (SetpointSupervisor::Position{1.5, 0, 1.5}));
}

TEST(SetpointSupervisor, RefusesNonFiniteAndFencesTheRest) {
  Shaper sh;
  sh.sup.restart_at({0, 0, 1.5});
  sh.step({1.0, 0, 1.5});
  EXPECT_EQ(sh.step({kNaN, 0, 1.5}), tricopter::kHealthSetpointRefused);
  EXPECT_EQ(sh.preview[0], (SetpointSupervisor::Position{1.0, 0, 1.5}));  // the last accepted
  for (const auto& p : sh.preview) EXPECT_EQ(p, sh.preview[0]);
  EXPECT_EQ(sh.step({1.0, 0, -1.0}), tricopter::kHealthSetpointClamped);  // under the ground
  EXPECT_EQ(sh.preview[0][2], sh.s.geofence_min_m[2]);
  EXPECT_EQ(sh.step({1.0, 80.0, 1.5}) & tricopter::kHealthSetpointClamped, tricopter::kHealthSetpointClamped);
  EXPECT_LE(sh.preview.back()[1], sh.s.geofence_max_m[1]);
}

TEST(SetpointSupervisor, FarStepIsARampThatEndsOnTheTargetWithoutAJump) {
  Shaper sh;
  sh.sup.restart_at({0, 0, 1.5});
  double x = 0.0;
  int samples = 0;
  std::uint32_t bits = 0;
  while (samples < 5000) {
    bits = sh.step({20.0, 0, 1.5});
    const double dx = sh.preview[0][0] - x;
    ASSERT_LE(dx, sh.s.max_speed_m_s * 0.01 + 1e-12) << samples;
    ASSERT_GE(dx, 0.0) << samples;
    // The preview runs ahead on the same ramp.
    EXPECT_NEAR(sh.preview[5][0], std::min(20.0, sh.preview[0][0] + 5 * 0.01 * sh.s.max_speed_m_s), 1e-9);
    x = sh.preview[0][0];
    ++samples;
    if (x == 20.0) break;
    EXPECT_EQ(bits, tricopter::kHealthSetpointShaped);
  }
  EXPECT_EQ(x, 20.0);
  EXPECT_NEAR(samples, 20.0 / (sh.s.max_speed_m_s * 0.01), 2);
  EXPECT_EQ(sh.step({20.0, 0, 1.5}), 0u);
}

// --- Settings.

TEST(Supervisor, SettingsAreValidatedWithAClearError) {
  FlightLoopSettings s;
  EXPECT_EQ(tricopter::validate(s), nullptr);
  s.nmhe_every = 0;
  ASSERT_NE(tricopter::validate(s), nullptr);
  EXPECT_NE(std::strstr(tricopter::validate(s), "nmhe_every"), nullptr);
  FlightLoop loop(s);  // refuses: idles, does not divide by zero
  ASSERT_NE(loop.settings_error(), nullptr);
  FlightLoop::PositionPreview p{};
  Measurement m;
  const LoopOutput& out = loop.step(m, p);
  EXPECT_EQ(out.command, (tricopter::Input{0, 0, 0, 0}));
  EXPECT_EQ(out.h_nmpc_status, nmpc::SolverStatus::kInvalidInput);

  FlightLoopSettings t;
  t.supervisor.max_step_m = -1.0;
  ASSERT_NE(tricopter::validate(t), nullptr);
  EXPECT_NE(std::strstr(tricopter::validate(t), "max_step_m"), nullptr);
  FlightLoopSettings u;
  u.KF_prior_factor = 3.0;  // outside the NMHE's K_F bounds
  EXPECT_NE(tricopter::validate(u), nullptr);
  FlightLoopSettings v;
  v.supervisor.geofence_min_m[0] = v.supervisor.geofence_max_m[0];
  EXPECT_NE(tricopter::validate(v), nullptr);
}

// --- Injected into a hover at 1.5 m (2 s after take-off from the ground).

Flight hovering(const FlightLoopSettings& s = {}) {
  Flight f(s);
  f.fly(200);
  EXPECT_EQ(f.loop->output().mode, FlightMode::kNormal);
  EXPECT_NEAR(f.plant.state()[2], 1.5, 0.1);
  f.health_samples = {};
  f.min_altitude_m = 1e9;
  return f;
}

double position_error(const Flight& f, double x = 0.0, double y = 0.0, double z = 1.5) {
  const auto& s = f.plant.state();
  return std::sqrt((s[0] - x) * (s[0] - x) + (s[1] - y) * (s[1] - y) + (s[2] - z) * (s[2] - z));
}

TEST(Supervisor, ShortQpFailureFliesTheShiftedPlan) {
  Flight f = hovering();
  f.loop->inject(InjectedFault::kHighFailure, 5);
  f.fly(100);
  EXPECT_EQ(f.seen(tricopter::kHealthHighFallback), 5);
  EXPECT_EQ(f.seen(tricopter::kHealthSafeMode), 0);
  EXPECT_GT(f.min_altitude_m, 1.4);
  EXPECT_LT(position_error(f), 0.05);
}

TEST(Supervisor, PersistentFailureEntersTheSafeModeAndRecovers) {
  Flight f = hovering();
  const int K = f.loop->settings().supervisor.safe_mode_after_failures;
  f.loop->inject(InjectedFault::kHighFailure, 60);
  bool entered = false;
  for (int k = 0; k < 60; ++k) {
    f.fly(1);
    if (k == K - 1) entered = f.loop->output().mode == FlightMode::kSafeHold;
  }
  EXPECT_TRUE(entered) << "the safe mode after " << K << " failing samples";
  EXPECT_EQ(f.seen(tricopter::kHealthHighFallback), 60);
  f.fly(300);
  EXPECT_EQ(f.loop->output().mode, FlightMode::kNormal);  // recovered
  EXPECT_GT(f.min_altitude_m, 1.2);
  EXPECT_LT(f.max_tilt_rad, 0.3);
  EXPECT_LT(position_error(f), 0.1);
}

TEST(Supervisor, LastingFailureHoldsThenDescendsAndIdlesOnTheGround) {
  Flight f = hovering();
  f.loop->inject(InjectedFault::kHighFailure, 100000);
  bool held = false, descended = false;
  for (int k = 0; k < 1500; ++k) {
    f.fly(1);
    held = held || f.loop->output().mode == FlightMode::kSafeHold;
    descended = descended || f.loop->output().mode == FlightMode::kSafeDescent;
    if (f.loop->output().mode == FlightMode::kSafeHold) {
      EXPECT_GT(f.plant.state()[2], 1.2) << k;
    }
  }
  EXPECT_TRUE(held);
  EXPECT_TRUE(descended);
  EXPECT_EQ(f.loop->output().mode, FlightMode::kOnGround);
  EXPECT_TRUE(f.plant.on_ground());
  EXPECT_EQ(f.loop->output().command, (tricopter::Input{0, 0, 0, 0}));
  EXPECT_LT(f.max_tilt_rad, 0.3);
  EXPECT_TRUE(f.all_finite);
  // Landed at the held x, y, not somewhere else.
  EXPECT_LT(std::hypot(f.plant.state()[0], f.plant.state()[1]), 0.3);
}

TEST(Supervisor, NonFiniteSolverOutputIsAFailureNotACommand) {
  Flight f = hovering();
  f.loop->inject(InjectedFault::kHighNonFinite, 3);
  f.fly(20);
  f.loop->inject(InjectedFault::kLowNonFinite, 3);
  f.fly(100);
  EXPECT_EQ(f.seen(tricopter::kHealthNonFiniteOutput), 6);
  EXPECT_EQ(f.seen(tricopter::kHealthHighFallback), 3);
  EXPECT_EQ(f.seen(tricopter::kHealthLowFallback), 3);
  EXPECT_TRUE(f.all_finite);
  EXPECT_GT(f.min_altitude_m, 1.4);
}

TEST(Supervisor, LowLevelAndEstimatorFailuresAreBridged) {
  Flight f = hovering();
  f.loop->inject(InjectedFault::kLowFailure, 5);
  f.fly(50);
  f.loop->inject(InjectedFault::kEstimatorFailure, 3);
  f.fly(100);
  EXPECT_EQ(f.seen(tricopter::kHealthLowFallback), 5);
  EXPECT_EQ(f.seen(tricopter::kHealthNmheFailed), 3);
  EXPECT_GE(f.seen(tricopter::kHealthEstimatorRestarted), 1);  // the window restarts after the failure
  EXPECT_EQ(f.seen(tricopter::kHealthSafeMode), 0);
  EXPECT_GT(f.min_altitude_m, 1.4);
  EXPECT_LT(position_error(f), 0.05);
}

TEST(Supervisor, DivergedEstimateRestartsFromTheMeasurement) {
  Flight f = hovering();
  f.loop->inject(InjectedFault::kEstimateOffset, 1, 1.0);  // the estimate jumps 1 m off
  f.fly(200);
  const int n = f.loop->settings().supervisor.diverged_after_outliers;
  EXPECT_EQ(f.seen(tricopter::kHealthMeasurementOutlier), n - 1);
  EXPECT_EQ(f.seen(tricopter::kHealthEstimatorDiverged), 1);
  EXPECT_NEAR(f.loop->output().state_estimate[0], f.plant.state()[0], 0.02);
  EXPECT_GT(f.min_altitude_m, 1.2);
  EXPECT_LT(position_error(f), 0.1);
}

TEST(Supervisor, SingleSampleGlitchesAreRefused) {
  Flight f = hovering();
  for (int glitch = 0; glitch < 2; ++glitch) {
    Measurement m = f.measure();
    if (glitch == 0) m.state[0] += 1.0;  // position
    if (glitch == 1) m.state[6] += 0.5;  // roll
    f.record(f.step(m));
    EXPECT_NEAR(f.loop->output().state_estimate[0], f.plant.state()[0], 0.02);
    EXPECT_NEAR(f.loop->output().state_estimate[6], f.plant.state()[6], 0.02);
    f.fly(50);
  }
  EXPECT_EQ(f.seen(tricopter::kHealthMeasurementOutlier), 2);
  EXPECT_EQ(f.seen(tricopter::kHealthEstimatorDiverged), 0);
  EXPECT_LT(position_error(f), 0.05);
}

TEST(Supervisor, NonFiniteSetPointsAreRefusedAndTheVehicleHolds) {
  Flight f = hovering();
  for (auto& p : f.preview) p = {kNaN, 0.0, 1.5};
  f.fly(50);
  EXPECT_EQ(f.seen(tricopter::kHealthSetpointRefused), 50);
  EXPECT_EQ(f.loop->output().setpoint_m, (std::array<double, 3>{0.0, 0.0, 1.5}));
  EXPECT_LT(position_error(f), 0.05);
  EXPECT_TRUE(f.all_finite);
}

TEST(Supervisor, SetPointUnderTheGroundIsClampedToTheMinimumAltitude) {
  Flight f = hovering();
  for (auto& p : f.preview) p = {0.0, 0.0, -1.0};
  f.fly(400);
  const double z_min = f.loop->settings().supervisor.geofence_min_m[2];
  EXPECT_EQ(f.seen(tricopter::kHealthSetpointClamped), 400);
  EXPECT_GT(f.min_altitude_m, z_min - 0.1);
  EXPECT_NEAR(f.plant.state()[2], z_min, 0.05);
}

TEST(Supervisor, TwentyMetreStepIsShapedInsideTheAttitudeEnvelope) {
  Flight f = hovering();
  for (auto& p : f.preview) p = {20.0, 0.0, 1.5};
  f.fly(2600);
  EXPECT_GT(f.seen(tricopter::kHealthSetpointShaped), 1500);
  EXPECT_LT(f.max_tilt_rad, 0.8);
  EXPECT_GT(f.min_altitude_m, 1.2);
  EXPECT_EQ(f.plant.touchdown_count(), 0);
  EXPECT_LT(position_error(f, 20.0), 0.1);
  EXPECT_EQ(f.seen(tricopter::kHealthSafeMode), 0);
}

TEST(Supervisor, ThrustCoefficientOutsideTheEstimatorBoundIsFlaggedAndFlown) {
  Flight f = hovering();
  f.KF_factor = 1.6;  // the plant's K_F above the NMHE's bound (1.4 K_F0)
  f.fly(500);
  EXPECT_GT(f.seen(tricopter::kHealthParameterAtBound), 200);
  EXPECT_TRUE(f.loop->output().health & tricopter::kHealthParameterAtBound);
  EXPECT_GT(f.min_altitude_m, 0.2);
  EXPECT_TRUE(f.all_finite);
}

}  // namespace
