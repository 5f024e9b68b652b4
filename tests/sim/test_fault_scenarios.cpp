// Issue #10: every scenario of config/scenarios/ flown against the CVODE plant,
// judged by its own `acceptance:` section (what "survived" means for it, on the
// plant's figures). One test per scenario file, so ctest runs them in parallel.
#include "sim/scenario.hpp"
#include "sim/scenario_runner.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <string>

namespace {

class FaultScenario : public ::testing::TestWithParam<const char*> {};

TEST_P(FaultScenario, MeetsItsAcceptance) {
  const std::string path = std::string(NMPC_CONFIG_DIR) + "/scenarios/" + GetParam() + ".yaml";
  const nmpc::sim::Scenario s = nmpc::sim::load_scenario(path);
  const nmpc::sim::RunSummary r = nmpc::sim::run_scenario(s, {});
  std::printf("%s: RMSE %.3f %.3f %.3f m, min altitude after lift-off %.3f m, max tilt %.3f rad, saturated %d, "
              "ground contacts %d, non-finite %d, solver failures %d, recovery %.2f s, K_F / K_tau error %.3f / %.3f\n",
              GetParam(), r.rmse_position_m[0], r.rmse_position_m[1], r.rmse_position_m[2],
              r.min_altitude_after_liftoff_m, r.max_tilt_rad, r.actuator_saturated_samples,
              r.ground_contacts_after_liftoff, r.nonfinite_samples, r.solver_failures, r.recovery_s,
              r.KF_error_after_settle, r.Ktau_error_after_settle);
  std::string failures;
  for (const std::string& f : r.failures) failures += "\n  " + f;
  EXPECT_TRUE(r.passed) << path << ":" << failures;
  EXPECT_EQ(r.samples, static_cast<int>(s.duration_s / s.sample_s + 0.5) + 1);
}

INSTANTIATE_TEST_SUITE_P(Scenarios, FaultScenario,
                         ::testing::Values("gust", "motor_lag", "actuation_delay", "mass_inertia",
                                           "noise_x3", "dropout", "outliers", "prior_off", "kf_outside_bound",
                                           "step_20m", "setpoint_underground", "setpoint_nan"),
                         [](const ::testing::TestParamInfo<const char*>& info) { return std::string(info.param); });

// Scenarios the cascade does not survive today, each with what fails and why;
// when a change makes one pass, this test says so and it moves to the list above.
//   rotor_loss: one rotor's 25 % thrust loss is a constant roll moment (~115
//     rad/s^2 with this inertia) that the NMHE's model (one K_F for all rotors,
//     no moment disturbance) cannot explain: its rate estimate lags the truth
//     by several rad/s, K_F runs to its lower bound and the L-NMPC flips the
//     vehicle. Needs a moment-disturbance state in the NMHE and the L-NMPC.
//   wind: a 1 N steady wind leaves a steady position offset (no offset-free
//     action in the cascade): x RMSE and tilt just beyond their limits.
struct KnownFailure {
  const char* scenario;
  const char* expected;  // a substring of one of its failures
};

class KnownFailingScenario : public ::testing::TestWithParam<KnownFailure> {};

TEST_P(KnownFailingScenario, StillFailsAsDocumented) {
  const std::string path = std::string(NMPC_CONFIG_DIR) + "/scenarios/" + GetParam().scenario + ".yaml";
  const nmpc::sim::RunSummary r = nmpc::sim::run_scenario(nmpc::sim::load_scenario(path), {});
  std::string failures;
  bool found = false;
  for (const std::string& f : r.failures) {
    failures += "\n  " + f;
    found = found || f.find(GetParam().expected) != std::string::npos;
  }
  EXPECT_FALSE(r.passed) << path << " passes now: move it to the scenarios that must pass";
  EXPECT_TRUE(found) << path << " fails differently than documented:" << failures;
}

INSTANTIATE_TEST_SUITE_P(Scenarios, KnownFailingScenario,
                         ::testing::Values(KnownFailure{"rotor_loss", "ground contacts"},
                                           KnownFailure{"wind", "position RMSE x"}),
                         [](const ::testing::TestParamInfo<KnownFailure>& info) {
                           return std::string(info.param.scenario);
                         });

}  // namespace
