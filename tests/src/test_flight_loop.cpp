// The cascade flight loop (src/flight_loop.cpp) in closed loop with the CVODE
// plant: start-up on the ground, status handling, per-level rates, no
// allocation inside step().
#include "tricopter/flight_loop.hpp"

#include "allocation_counter.hpp"
#include "flight_fixture.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <memory>
#include <string>

namespace {

using tricopter::FlightLoop;
using tricopter::FlightLoopSettings;
using tricopter::LoopOutput;
using tricopter::Measurement;
using tricopter::test::expect_command_within_limits;
using tricopter::test::Flight;

TEST(FlightLoop, TakesOffHoversAndDoesNotAllocate) {
  Flight f;
  bool held_on_ground = false;
  for (int k = 0; k < 300; ++k) {  // 3 s
    const Measurement m = f.measure();
    nmpc::test::AllocationScope scope;
    const LoopOutput& out = f.loop->step(m, f.preview);
    EXPECT_EQ(scope.count(), 0u) << "step " << k;
    if (k == 0) held_on_ground = !out.estimator_running;
    EXPECT_TRUE(nmpc::usable(out.nmhe_status)) << k;
    EXPECT_TRUE(nmpc::usable(out.h_nmpc_status)) << k;
    EXPECT_TRUE(nmpc::usable(out.l_nmpc_status)) << k;
    expect_command_within_limits(out, f.loop->settings());
    ASSERT_EQ(f.plant.step(out.command, 0.01), nmpc::sim::PlantStatus::kOk) << k;
  }
  EXPECT_TRUE(held_on_ground);  // the NMHE waits for lift-off
  const LoopOutput& out = f.loop->output();
  EXPECT_TRUE(out.estimator_running);
  EXPECT_NEAR(f.plant.state()[2], 1.5, 0.15);
  // Nominal plant: the learned coefficients near Table I's.
  EXPECT_NEAR(out.KF_estimate / 6.85e-6, 1.0, 0.05);
  EXPECT_NEAR(out.Ktau_estimate / 3.35e-7, 1.0, 0.05);
}

TEST(FlightLoop, RefusedMeasurementIsPredictedOverAndTheWindowRestarts) {
  Flight f;
  for (int k = 0; k < 150; ++k) f.step();
  ASSERT_TRUE(f.loop->output().estimator_running);
  const tricopter::State before = f.loop->output().state_estimate;
  Measurement bad = f.measure();
  bad.state[4] = std::numeric_limits<double>::quiet_NaN();
  const LoopOutput& out = f.step(bad);
  EXPECT_TRUE(out.measurement_missing);
  EXPECT_EQ(out.nmhe_status, nmpc::SolverStatus::kInvalidInput);
  // Predicted with the model, not frozen and not the NaN.
  EXPECT_NE(out.state_estimate, before);
  for (int i = 0; i < 12; ++i) EXPECT_TRUE(std::isfinite(out.state_estimate[i])) << i;
  EXPECT_NEAR(out.state_estimate[2], f.plant.state()[2], 0.01);
  EXPECT_TRUE(nmpc::usable(out.h_nmpc_status));
  EXPECT_TRUE(nmpc::usable(out.l_nmpc_status));
  expect_command_within_limits(out, f.loop->settings());
  // The next good sample restarts the window there; the ones after are taken as usual.
  EXPECT_TRUE(f.step().estimator_restarted);
  for (int k = 0; k < 20; ++k) {
    const LoopOutput& o = f.step();
    EXPECT_EQ(o.nmhe_status, nmpc::SolverStatus::kSuccess) << k;
    EXPECT_FALSE(o.estimator_restarted) << k;
  }
  EXPECT_NEAR(f.plant.state()[2], f.loop->output().state_estimate[2], 0.01);
}

TEST(FlightLoop, HalfSecondDropoutIsBridgedByPrediction) {
  Flight f;
  for (int k = 0; k < 200; ++k) f.step();
  ASSERT_TRUE(f.loop->output().estimator_running);
  const double KF = f.loop->output().KF_estimate;
  for (int k = 0; k < 50; ++k) {  // 0.5 s without measurements
    const tricopter::State before = f.loop->output().state_estimate;
    const LoopOutput& out = f.loop->step(nullptr, f.preview);
    ASSERT_EQ(f.plant.step(out.command, 0.01), nmpc::sim::PlantStatus::kOk);
    EXPECT_TRUE(out.measurement_missing) << k;
    EXPECT_NE(out.state_estimate, before) << "estimate frozen at sample " << k;
    EXPECT_EQ(out.KF_estimate, KF);  // nothing to learn from
    EXPECT_TRUE(nmpc::usable(out.h_nmpc_status)) << k;
    EXPECT_TRUE(nmpc::usable(out.l_nmpc_status)) << k;
    expect_command_within_limits(out, f.loop->settings());
  }
  // The model's prediction stayed with the (noise-free, nominal) vehicle.
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(f.loop->output().state_estimate[i], f.plant.state()[i], 0.02) << i;
  EXPECT_GT(f.plant.state()[2], 1.3);
  EXPECT_TRUE(f.step().estimator_restarted);
  for (int k = 0; k < 100; ++k) EXPECT_EQ(f.step().nmhe_status, nmpc::SolverStatus::kSuccess) << k;
  EXPECT_NEAR(f.plant.state()[2], 1.5, 0.1);
  EXPECT_NEAR(f.loop->output().KF_estimate / 6.85e-6, 1.0, 0.05);
}

// A missed deadline: the samples that went by are predicted over, and the
// window restarts at the next measurement (its grid cannot hold the gap).
TEST(FlightLoop, SkippedSamplesArePredictedAndRestartTheWindow) {
  Flight f;
  for (int k = 0; k < 200; ++k) f.step();
  ASSERT_TRUE(f.loop->output().estimator_running);
  const tricopter::State before = f.loop->output().state_estimate;
  const tricopter::Input held = f.loop->output().command;
  for (int k = 0; k < 3; ++k) ASSERT_EQ(f.plant.step(held, 0.01), nmpc::sim::PlantStatus::kOk);
  f.loop->skip(3);
  EXPECT_NE(f.loop->output().state_estimate, before);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(f.loop->output().state_estimate[i], f.plant.state()[i], 0.01) << i;
  EXPECT_TRUE(f.step().estimator_restarted);
  for (int k = 0; k < 50; ++k) EXPECT_EQ(f.step().nmhe_status, nmpc::SolverStatus::kSuccess) << k;
  EXPECT_NEAR(f.plant.state()[2], 1.5, 0.1);
}

TEST(FlightLoop, NoMeasurementOnTheGroundHoldsTheRestingEstimate) {
  Flight f;
  f.step();
  const tricopter::State rest = f.loop->output().state_estimate;
  const LoopOutput& out = f.loop->step(nullptr, f.preview);
  EXPECT_TRUE(out.measurement_missing);
  EXPECT_FALSE(out.estimator_running);
  EXPECT_EQ(out.state_estimate, rest);
}

// Feedback first: feedback() uses the solvers prepare() made ready, so the
// command leaves after the three feedback phases only; it still takes off and
// hovers, learns K_F and K_tau, and neither phase allocates.
TEST(FlightLoop, FeedbackFirstFliesAndDoesNotAllocate) {
  FlightLoopSettings s;
  s.rti_scheme = tricopter::RtiScheme::kFeedbackFirst;
  Flight f(s);
  for (int k = 0; k < 300; ++k) {
    const Measurement m = f.measure();
    nmpc::test::AllocationScope scope;
    const LoopOutput& out = f.loop->feedback(&m, f.preview);
    const tricopter::Input command = out.command;
    if (k > 10) {
      EXPECT_FALSE(f.loop->high().prepared()) << k;  // fed back: prepared by the last prepare()
      EXPECT_FALSE(f.loop->low().prepared()) << k;
    }
    f.loop->prepare();
    EXPECT_EQ(scope.count(), 0u) << "step " << k;
    EXPECT_TRUE(f.loop->high().prepared()) << k;
    EXPECT_TRUE(f.loop->low().prepared()) << k;
    EXPECT_EQ(out.command, command);  // prepare() does not touch the command
    EXPECT_TRUE(nmpc::usable(out.nmhe_status)) << k;
    EXPECT_TRUE(nmpc::usable(out.h_nmpc_status)) << k;
    EXPECT_TRUE(nmpc::usable(out.l_nmpc_status)) << k;
    expect_command_within_limits(out, f.loop->settings());
    ASSERT_EQ(f.plant.step(out.command, 0.01), nmpc::sim::PlantStatus::kOk) << k;
  }
  const LoopOutput& out = f.loop->output();
  EXPECT_NEAR(f.plant.state()[2], 1.5, 0.15);
  EXPECT_NEAR(out.KF_estimate / 6.85e-6, 1.0, 0.05);
  EXPECT_NEAR(out.Ktau_estimate / 3.35e-7, 1.0, 0.05);
  EXPECT_GT(out.prepare_us, 0.0);
}

TEST(FlightLoop, RunsEachLevelAtItsRate) {
  FlightLoopSettings s;
  s.h_nmpc_every = 2;  // the high level at half the rate of the low level
  Flight f(s);
  for (int k = 0; k < 100; ++k) f.step();
  ASSERT_TRUE(f.loop->output().estimator_running);
  for (int k = 0; k < 6; ++k) {
    const auto before = f.loop->output().high_command;
    const auto low_before = f.loop->output().low_share;
    const long tick = 100 + k;
    const LoopOutput& out = f.step();
    if (tick % 2 != 0) {
      EXPECT_EQ(out.high_command, before) << "the H-NMPC ran on tick " << tick;
    } else {
      EXPECT_NE(out.high_command, before) << "the H-NMPC did not run on tick " << tick;
    }
    EXPECT_NE(out.low_share, low_before) << "the L-NMPC did not run on tick " << tick;
    EXPECT_TRUE(nmpc::usable(out.l_nmpc_status));
  }
  for (int k = 0; k < 200; ++k) f.step();  // and it still flies: at 3 s, hovering
  EXPECT_NEAR(f.plant.state()[2], 1.5, 0.15);
}

// The loop split at the L-NMPC's input (feedback_to_low_level, a second
// LowLevelController standing for the microcontroller's, feedback_from_low_level)
// flies exactly as the loop in one piece: the same commands, bit for bit, in
// both schemes, without allocating.
void expect_split_flies_as_one(tricopter::RtiScheme scheme) {
  FlightLoopSettings s;
  s.rti_scheme = scheme;
  Flight whole(s), split(s);
  auto remote = std::make_unique<tricopter::LowLevelController<nmpc_generated::l_nmpc::Model>>();
  for (int k = 0; k < 300; ++k) {
    const Measurement m = whole.measure(), ms = split.measure();
    const tricopter::Input expected = whole.loop->step(m, whole.preview).command;
    nmpc::test::AllocationScope scope;
    const tricopter::LowLevelInput* in = split.loop->feedback_to_low_level(&ms, split.preview);
    ASSERT_NE(in, nullptr) << k;
    if (in->flags & tricopter::kLowReset) remote->reset();
    const tricopter::LowLevelInput sent = *in;
    const tricopter::LowLevelOutput answer = remote->feedback(sent);
    const LoopOutput& out = split.loop->feedback_from_low_level(&answer);
    remote->prepare(sent);
    split.loop->prepare();
    EXPECT_EQ(scope.count(), 0u) << "sample " << k;
    ASSERT_EQ(out.command, expected) << "sample " << k;
    EXPECT_FALSE(out.health & tricopter::kHealthLowLinkLost);
    ASSERT_EQ(whole.plant.step(expected, 0.01), nmpc::sim::PlantStatus::kOk) << k;
    ASSERT_EQ(split.plant.step(out.command, 0.01), nmpc::sim::PlantStatus::kOk) << k;
  }
  EXPECT_NEAR(split.plant.state()[2], 1.5, 0.15);
}

TEST(FlightLoop, SplitAtTheLowLevelFliesAsOnePiece) {
  expect_split_flies_as_one(tricopter::RtiScheme::kPrepareThenFeedback);
  expect_split_flies_as_one(tricopter::RtiScheme::kFeedbackFirst);
}

// The remote L-NMPC silent (the link lost): the loop's own flies each sample,
// flagged, and the supervisor takes the samples as failures: the safe mode
// after safe_mode_after_failures of them, the vehicle held in the air.
TEST(FlightLoop, LostLowLevelLinkFliesOnTheOwnLNmpcIntoTheSafeMode) {
  FlightLoopSettings s;
  s.rti_scheme = tricopter::RtiScheme::kFeedbackFirst;
  Flight f(s);
  auto remote = std::make_unique<tricopter::LowLevelController<nmpc_generated::l_nmpc::Model>>();
  auto split_step = [&](bool answered) -> const LoopOutput& {
    const Measurement m = f.measure();
    const tricopter::LowLevelInput in = *f.loop->feedback_to_low_level(&m, f.preview);
    tricopter::LowLevelOutput answer;
    if (answered) answer = remote->feedback(in);
    const LoopOutput& out = f.loop->feedback_from_low_level(answered ? &answer : nullptr);
    if (answered) remote->prepare(in);
    f.loop->prepare();
    EXPECT_EQ(f.plant.step(out.command, 0.01), nmpc::sim::PlantStatus::kOk);
    return out;
  };
  for (int k = 0; k < 250; ++k) split_step(true);
  ASSERT_EQ(f.loop->output().mode, tricopter::FlightMode::kNormal);
  const int after = s.supervisor.safe_mode_after_failures;
  for (int k = 0; k < 100; ++k) {
    const LoopOutput& out = split_step(false);
    EXPECT_TRUE(out.health & tricopter::kHealthLowLinkLost) << k;
    EXPECT_TRUE(nmpc::usable(out.l_nmpc_status)) << k;  // the own L-NMPC flies
    EXPECT_EQ(out.mode, k + 1 < after ? tricopter::FlightMode::kNormal : tricopter::FlightMode::kSafeHold) << k;
    expect_command_within_limits(out, f.loop->settings());
  }
  EXPECT_GT(f.plant.state()[2], 1.0);  // held, not dropped (1 s into the 2 s hold)
  // The link back: healthy samples end the safe mode.
  for (int k = 0; k < s.supervisor.recovery_samples + 5; ++k) split_step(true);
  EXPECT_EQ(f.loop->output().mode, tricopter::FlightMode::kNormal);
}

}  // namespace
