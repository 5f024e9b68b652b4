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
                         ::testing::Values("rotor_loss", "gust", "wind", "motor_lag", "actuation_delay", "mass_inertia",
                                           "noise_x3", "dropout", "outliers", "prior_off", "kf_outside_bound",
                                           "step_20m", "setpoint_underground", "setpoint_nan"),
                         [](const ::testing::TestParamInfo<const char*>& info) { return std::string(info.param); });

}  // namespace
