// Acceptance of the whole cascade on the spec's 60 s square trajectory
// (config/square.yaml) against the CVODE plant: issue #5's figures.
#include "sim/scenario.hpp"
#include "sim/scenario_runner.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace {

namespace fs = std::filesystem;

// log.csv without the measured-time columns (*_us), which differ run to run.
std::string deterministic_columns(const fs::path& csv) {
  std::ifstream in(csv);
  std::string line, out;
  std::vector<bool> keep;
  bool header = true;
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::string cell;
    std::vector<std::string> cells;
    while (std::getline(ss, cell, ',')) cells.push_back(cell);
    if (header) {
      for (const auto& c : cells) keep.push_back(c.size() < 3 || c.compare(c.size() - 3, 3, "_us") != 0);
      header = false;
    }
    for (size_t i = 0; i < cells.size() && i < keep.size(); ++i) {
      if (keep[i]) out += cells[i] + ",";
    }
    out += "\n";
  }
  return out;
}

// Issue #5's acceptance beyond the RMSE: K_F and K_tau within 5 % > 2 s after
// each change, the plant's envelope (the solvers' own bounds cannot be
// violated: they clamp), no non-finite sample, no solver failure.
void expect_sound_flight(const nmpc::sim::RunSummary& r) {
  EXPECT_LE(r.KF_error_after_settle, 0.05);
  EXPECT_LE(r.Ktau_error_after_settle, 0.05);
  EXPECT_GE(r.min_altitude_after_liftoff_m, 0.2);
  EXPECT_EQ(r.ground_contacts_after_liftoff, 0);
  EXPECT_LE(r.max_tilt_rad, 0.6);
  EXPECT_EQ(r.nonfinite_samples, 0);
  EXPECT_EQ(r.solver_failures, 0);
}

// The whole acceptance list of issue #5 on one 60 s run (about 5 s), and a
// second run for determinism.
TEST(SquareScenario, CascadeMeetsTheAcceptanceFigures) {
  const nmpc::sim::Scenario s = nmpc::sim::load_scenario(std::string(NMPC_CONFIG_DIR) + "/square.yaml");
  const fs::path dir = fs::temp_directory_path() / ("square_" + std::to_string(::getpid()));
  nmpc::sim::RunOptions options;
  options.out_dir = (dir / "one").string();
  const nmpc::sim::RunSummary r = nmpc::sim::run_scenario(s, options);
  std::cout << "position RMSE [m] " << r.rmse_position_m[0] << " " << r.rmse_position_m[1] << " "
            << r.rmse_position_m[2] << "\nattitude RMSE [deg] " << r.rmse_attitude_deg[0] << " "
            << r.rmse_attitude_deg[1] << " " << r.rmse_attitude_deg[2] << "\nK_F, K_tau error after settle "
            << r.KF_error_after_settle << " " << r.Ktau_error_after_settle << "\nbound violations "
            << r.bound_violations << ", solver failures " << r.solver_failures << ", lift-off at "
            << r.liftoff_time_s << " s\nmin altitude after lift-off " << r.min_altitude_after_liftoff_m
            << " m, max tilt " << r.max_tilt_rad << " rad, saturated samples " << r.actuator_saturated_samples
            << ", ground contacts after lift-off " << r.ground_contacts_after_liftoff << "\nloop median "
            << r.loop_us.median << " us\n";
  EXPECT_LE(r.rmse_position_m[0], 0.25);
  EXPECT_LE(r.rmse_position_m[1], 0.25);
  EXPECT_LE(r.rmse_position_m[2], 0.17);
  EXPECT_LE(r.rmse_attitude_deg[0], 3.92);
  EXPECT_LE(r.rmse_attitude_deg[1], 5.74);
  EXPECT_LE(r.rmse_attitude_deg[2], 2.32);
  expect_sound_flight(r);
  EXPECT_TRUE(r.passed);
  EXPECT_TRUE(fs::exists(dir / "one" / "summary.json"));

  // Same seed, same log (all but the measured times).
  options.out_dir = (dir / "two").string();
  nmpc::sim::run_scenario(s, options);
  const std::string a = deterministic_columns(dir / "one" / "log.csv");
  const std::string b = deterministic_columns(dir / "two" / "log.csv");
  EXPECT_GT(a.size(), 100000u);
  EXPECT_TRUE(a == b) << "log.csv differs between two runs with the same seed";
  fs::remove_all(dir);
}

// Issue #11 section 4: the square with the reduced-sensor estimator
// (config/square_reduced_sensors.yaml: position, attitude, rates and the
// applied input measured, no velocity). Bounds, none from this run:
//  - position RMSE within the paper's own figures (0.3494 / 0.3071 / 0.2848 m,
//    flown with every state measured);
//  - K_F and K_tau within issue #5's 5 % > 2 s after each change, the plant's
//    envelope and no failures, as the full-sensor square;
//  - velocities estimated: each axis's estimate error (RMS) below the true
//    velocity's RMS, i.e. better than the estimate "at rest" that an estimator
//    without velocity information would give.
TEST(SquareScenario, ReducedSensorsFliesAndEstimatesVelocities) {
  const nmpc::sim::Scenario s =
      nmpc::sim::load_scenario(std::string(NMPC_CONFIG_DIR) + "/square_reduced_sensors.yaml");
  ASSERT_EQ(s.estimator, nmpc::sim::Scenario::Estimator::kNmheReducedSensors);
  const nmpc::sim::RunSummary r = nmpc::sim::run_scenario(s, nmpc::sim::RunOptions{});
  std::cout << "reduced sensors: position RMSE [m] " << r.rmse_position_m[0] << " " << r.rmse_position_m[1] << " "
            << r.rmse_position_m[2] << "\nvelocity estimate RMSE [m/s] " << r.rmse_velocity_estimate_m_s[0] << " "
            << r.rmse_velocity_estimate_m_s[1] << " " << r.rmse_velocity_estimate_m_s[2] << " (true RMS "
            << r.rms_velocity_m_s[0] << " " << r.rms_velocity_m_s[1] << " " << r.rms_velocity_m_s[2]
            << ")\nK_F, K_tau error after settle " << r.KF_error_after_settle << " " << r.Ktau_error_after_settle
            << "\nbound violations " << r.bound_violations << ", solver failures " << r.solver_failures << "\n";
  EXPECT_LE(r.rmse_position_m[0], 0.3494);
  EXPECT_LE(r.rmse_position_m[1], 0.3071);
  EXPECT_LE(r.rmse_position_m[2], 0.2848);
  expect_sound_flight(r);
  for (int i = 0; i < 3; ++i) {
    EXPECT_GT(r.rms_velocity_m_s[i], 0.1) << i;  // the square moves the vehicle on every axis
    EXPECT_LT(r.rmse_velocity_estimate_m_s[i], r.rms_velocity_m_s[i]) << i;
  }
}

}  // namespace

// Issue #11 section 3: the square with the float H-NMPC and L-NMPC
// (config/square_float.yaml: h_nmpc_float, l_nmpc_float and the NMHE), both
// runs in this test: position RMSE within 5 % of the double run's on each
// axis, no bound violation, no solver failure, the plant's envelope.
TEST(SquareScenario, FloatControllersFlyAsTheDoubleOnes) {
  const nmpc::sim::Scenario d = nmpc::sim::load_scenario(std::string(NMPC_CONFIG_DIR) + "/square.yaml");
  const nmpc::sim::Scenario f = nmpc::sim::load_scenario(std::string(NMPC_CONFIG_DIR) + "/square_float.yaml");
  ASSERT_FALSE(d.float_controllers);
  ASSERT_TRUE(f.float_controllers);
  const nmpc::sim::RunSummary rd = nmpc::sim::run_scenario(d, nmpc::sim::RunOptions{});
  const nmpc::sim::RunSummary rf = nmpc::sim::run_scenario(f, nmpc::sim::RunOptions{});
  std::cout << "position RMSE [m] double " << rd.rmse_position_m[0] << " " << rd.rmse_position_m[1] << " "
            << rd.rmse_position_m[2] << ", float " << rf.rmse_position_m[0] << " " << rf.rmse_position_m[1] << " "
            << rf.rmse_position_m[2] << "\nfloat: bound violations " << rf.bound_violations << ", solver failures "
            << rf.solver_failures << ", QP iteration limits " << rf.qp_max_iterations << "; H-NMPC median "
            << rf.h_nmpc_us.median << " us (double " << rd.h_nmpc_us.median << "), L-NMPC median "
            << rf.l_nmpc_us.median << " us (double " << rd.l_nmpc_us.median << ")\n";
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(rf.rmse_position_m[i], rd.rmse_position_m[i], 0.05 * rd.rmse_position_m[i]) << i;
  EXPECT_EQ(rf.bound_violations, 0);
  expect_sound_flight(rf);
  EXPECT_TRUE(rf.passed);
}
