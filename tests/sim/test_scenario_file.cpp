// The scenario file's fault, mismatch, supervisor and acceptance keys
// (config/README.md): parsed into the Scenario, refused with FILE:LINE, and the
// acceptance judged on a real (short) run, where every criterion can fail.
#include "sim/scenario.hpp"
#include "sim/scenario_runner.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>
#include <stdexcept>
#include <string>

namespace {

namespace fs = std::filesystem;
using nmpc::sim::FaultKind;
using nmpc::sim::Scenario;

// A scenario file's text beside config/tricopter.yaml (origin: a file in config/).
const std::string kOrigin = std::string(NMPC_CONFIG_DIR) + "/test_scenario.yaml";

std::string base(const std::string& extra, const std::string& duration = "3.0") {
  return "name: t\nduration_s: " + duration +
         "\nsample_s: 0.01\n"
         "waypoints:\n  - {t_s: 0.0, position_m: [0.0, 0.0, 1.5]}\n"
         "parameter_variation: {nominal_until_s: 100.0, period_s: 20.0, amplitude: 0.2}\n"
         "noise: {seed: 3}\n"
         "plant: {rtol: 1.0e-8, atol: 1.0e-8}\n" +
         extra;
}

std::string error_of(const std::string& text, const std::string& origin = kOrigin) {
  try {
    nmpc::sim::parse_scenario(text, origin);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

TEST(ScenarioFile, ReadsMismatchFaultsPriorSupervisorAndAcceptance) {
  const Scenario s = nmpc::sim::parse_scenario(
      base("plant_mismatch: {mass_factor: 1.15, inertia_factor: 1.2, arm_length_factor: 0.9, KF_factor: 1.6,\n"
           "                 Ktau_factor: 0.8, motor_lag_s: 0.03, servo_lag_s: 0.05, actuation_delay_samples: 2}\n"
           "initial_position_m: [1.0, -2.0]\n"
           "estimator_prior: {KF_factor: 0.6, Ktau_factor: 1.4}\n"
           "supervisor: {geofence_min_m: [-5, -5, 0.5], max_step_m: 2.0, recovery_samples: 20}\n"
           "faults:\n"
           "  - {kind: rotor_thrust_loss, t_s: 1.0, rotor: 3, factor: 0.75}\n"
           "  - {kind: force, t_s: 1.0, duration_s: 2.0, force_N: [0, 3, 0]}\n"
           "  - {kind: wind, t_s: 0.5, mean_force_N: [1, 0, 0], turbulence_sigma_N: [0.5, 0.5, 0], correlation_time_s: 2}\n"
           "  - {kind: measurement_dropout, t_s: 1.5, duration_s: 0.3}\n"
           "  - {kind: outlier, t_s: 2.0, state: phi, offset: 0.5}\n"
           "  - {kind: setpoint_nan, t_s: 2.5, duration_s: 0.2}\n"
           "acceptance: {min_altitude_after_liftoff_m: 0.2, max_tilt_rad: 0.6, max_solver_failures: 0,\n"
           "             recovery: {after_s: 1.0, error_m: 0.1, within_s: 1.5}, required_health: [parameter_at_bound],\n"
           "             max_rmse_position_m: [0.3, 0.3, 0.3]}\n"),
      kOrigin);
  EXPECT_EQ(s.plant_mismatch.mass_factor, 1.15);
  EXPECT_EQ(s.plant_mismatch.inertia_factor, 1.2);
  EXPECT_EQ(s.plant_mismatch.arm_length_factor, 0.9);
  EXPECT_EQ(s.plant_mismatch.KF_factor, 1.6);
  EXPECT_EQ(s.plant_mismatch.Ktau_factor, 0.8);
  EXPECT_EQ(s.plant_mismatch.motor_lag_s, 0.03);
  EXPECT_EQ(s.plant_mismatch.servo_lag_s, 0.05);
  EXPECT_EQ(s.plant_mismatch.actuation_delay_samples, 2);
  EXPECT_EQ(s.initial_position_m[0], 1.0);
  EXPECT_EQ(s.initial_position_m[1], -2.0);
  EXPECT_EQ(s.estimator_KF_prior_factor, 0.6);
  EXPECT_EQ(s.estimator_Ktau_prior_factor, 1.4);
  EXPECT_EQ(s.supervisor.geofence_min_m[2], 0.5);
  EXPECT_EQ(s.supervisor.max_step_m, 2.0);
  EXPECT_EQ(s.supervisor.recovery_samples, 20);
  EXPECT_EQ(s.supervisor.max_speed_m_s, tricopter::SupervisorSettings{}.max_speed_m_s);  // default kept
  ASSERT_EQ(s.faults.size(), 6u);
  EXPECT_EQ(s.faults[0].kind, FaultKind::kRotorThrustLoss);
  EXPECT_EQ(s.faults[0].rotor, 3);
  EXPECT_EQ(s.faults[0].factor, 0.75);
  EXPECT_TRUE(std::isinf(s.faults[0].end_s()));
  EXPECT_EQ(s.faults[1].force_N[1], 3.0);
  EXPECT_EQ(s.faults[1].end_s(), 3.0);
  EXPECT_EQ(s.faults[2].kind, FaultKind::kWind);
  EXPECT_EQ(s.faults[2].turbulence_sigma_N[1], 0.5);
  EXPECT_EQ(s.faults[2].correlation_time_s, 2.0);
  EXPECT_EQ(s.faults[3].kind, FaultKind::kMeasurementDropout);
  EXPECT_EQ(s.faults[4].kind, FaultKind::kOutlier);
  EXPECT_EQ(s.faults[4].state_index, 6);
  EXPECT_EQ(s.faults[5].kind, FaultKind::kSetpointNan);
  ASSERT_TRUE(s.acceptance.recovery);
  EXPECT_EQ(s.acceptance.recovery->within_s, 1.5);
  EXPECT_EQ(s.acceptance.recovery->hold_s, 0.5);
  ASSERT_EQ(s.acceptance.required_health_bits.size(), 1u);
  EXPECT_EQ(s.acceptance.required_health_bits[0], 9);  // parameter_at_bound
}

TEST(ScenarioFile, PhaseAndNoiseScale) {
  const Scenario s = nmpc::sim::parse_scenario(
      "name: t\nduration_s: 30\nsample_s: 0.01\nwaypoints:\n  - {t_s: 0, position_m: [0, 0, 1]}\n"
      "parameter_variation: {nominal_until_s: 10.0, period_s: 20.0, amplitude: 0.2, phase: 0.5}\n"
      "noise: {seed: 1, scale: 3}\nplant: {rtol: 1.0e-8, atol: 1.0e-8}\n",
      kOrigin);
  EXPECT_EQ(s.noise_scale, 3.0);
  EXPECT_EQ(s.parameter_factor(5.0), 1.0);
  EXPECT_DOUBLE_EQ(s.parameter_factor(11.0), 0.8);  // half a period ahead: the - half first
  EXPECT_DOUBLE_EQ(s.parameter_factor(21.0), 1.2);
}

TEST(ScenarioFile, RefusesBadKeysWithFileAndLine) {
  const std::string file = kOrigin + ":";
  EXPECT_EQ(error_of(base("plant_mismatch: {mass_factr: 1.1}\n")).rfind(file + "9: unknown key 'mass_factr'", 0), 0u)
      << error_of(base("plant_mismatch: {mass_factr: 1.1}\n"));
  EXPECT_NE(error_of(base("plant_mismatch: {mass_factor: -1}\n")).find(":9: plant_mismatch.mass_factor must"),
            std::string::npos);
  EXPECT_NE(error_of(base("faults:\n  - {kind: meteor, t_s: 1}\n")).find(":10: unknown fault kind 'meteor'"),
            std::string::npos);
  EXPECT_NE(error_of(base("faults:\n  - {kind: rotor_thrust_loss, t_s: 1, rotor: 4, factor: 0.5}\n")).find(":10: rotor must"),
            std::string::npos);
  EXPECT_NE(error_of(base("faults:\n  - {kind: outlier, t_s: 1, state: alpha, offset: 1}\n")).find(":10: state must"),
            std::string::npos);
  EXPECT_NE(error_of(base("faults:\n  - {kind: force, t_s: 1, force_N: [0, 3, 0]}\n")).find("missing key 'duration_s'"),
            std::string::npos);
  EXPECT_NE(error_of(base("faults:\n  - {kind: force, t_s: 9, duration_s: 1, force_N: [0, 3, 0]}\n"))
                .find("after the end of the run"),
            std::string::npos);
  EXPECT_NE(error_of(base("supervisor: {max_stepp: 1}\n")).find(":9: unknown key 'max_stepp' in supervisor"),
            std::string::npos);
  EXPECT_NE(error_of(base("supervisor: {geofence_min_m: [0, 0]}\n")).find("must be a list of 3 numbers"),
            std::string::npos);
  EXPECT_NE(error_of(base("acceptance: {required_health: [flying_well]}\n")).find("unknown health bit 'flying_well'"),
            std::string::npos);
  EXPECT_NE(error_of(base("acceptance: {recovery: {after_s: 2, error_m: 0.1, within_s: 3}}\n"))
                .find("beyond the end of the run"),
            std::string::npos);
  EXPECT_NE(error_of(base("estimator_prior: {KF_factor: 0}\n")).find("estimator_prior.KF_factor must be positive"),
            std::string::npos);
  EXPECT_NE(error_of(base("initial_position_m: [1, 2, 3]\n")).find(":9: initial_position_m must be a list of 2"),
            std::string::npos);
}

// Issue #10 section 5: a scenario elsewhere whose model is not found says which
// path was tried, relative to what, and how to set it.
TEST(ScenarioFile, MissingModelNamesThePathTriedAndTheKey) {
  const fs::path dir = fs::temp_directory_path() / ("scenario_model_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path file = dir / "mine.yaml";
  std::ofstream(file) << base("");
  std::string e;
  try {
    nmpc::sim::load_scenario(file.string());
  } catch (const std::runtime_error& ex) {
    e = ex.what();
  }
  EXPECT_EQ(e.rfind(file.string() + ":1: model file not found", 0), 0u) << e;
  EXPECT_NE(e.find("tried '" + (dir / "tricopter.yaml").string() + "'"), std::string::npos) << e;
  EXPECT_NE(e.find("relative to the scenario file's folder '" + dir.string() + "'"), std::string::npos) << e;
  EXPECT_NE(e.find("model:"), std::string::npos) << e;

  std::ofstream(file) << base("model: ../nowhere/tricopter.yaml\n");
  try {
    nmpc::sim::load_scenario(file.string());
    e.clear();
  } catch (const std::runtime_error& ex) {
    e = ex.what();
  }
  EXPECT_EQ(e.rfind(file.string() + ":9: model file not found: tried '" + (dir / "../nowhere/tricopter.yaml").string() + "'", 0),
            0u)
      << e;
  fs::remove_all(dir);
}

// The criteria judge the plant: on the same short hover, criteria the flight
// meets pass and ones it cannot meet fail, each with its figure.
TEST(ScenarioAcceptance, JudgesTheFlightAndCanFail) {
  Scenario s = nmpc::sim::parse_scenario(
      base("acceptance: {min_altitude_after_liftoff_m: 0.0, max_tilt_rad: 0.6, max_solver_failures: 0}\n", "4.0"),
      kOrigin);
  nmpc::sim::RunSummary r = nmpc::sim::run_scenario(s, {});
  EXPECT_TRUE(r.passed) << (r.failures.empty() ? "" : r.failures[0]);
  EXPECT_GT(r.liftoff_time_s, 0.0);
  EXPECT_GT(r.max_tilt_rad, 0.0);

  s.acceptance.max_tilt_rad = 1e-4;
  s.acceptance.min_altitude_after_liftoff_m = 5.0;
  s.acceptance.required_health_bits = {2};  // setpoint_refused: nothing to refuse here
  s.acceptance.max_rmse_position_m = std::array<double, 3>{1e-3, 1e-3, 1e-3};
  s.acceptance.recovery = nmpc::sim::Acceptance::Recovery{1.0, 1e-4, 1.0, 0.5};
  nmpc::sim::check_acceptance(s, r);
  EXPECT_FALSE(r.passed);
  std::string all;
  for (const std::string& f : r.failures) all += f + "\n";
  EXPECT_NE(all.find("max tilt"), std::string::npos) << all;
  EXPECT_NE(all.find("min altitude after take-off"), std::string::npos) << all;
  EXPECT_NE(all.find("health bit setpoint_refused never set"), std::string::npos) << all;
  EXPECT_NE(all.find("position RMSE z"), std::string::npos) << all;
  EXPECT_NE(all.find("not back under"), std::string::npos) << all;
}

// Plant-side faults reach the plant only: a gust moves the vehicle, and the
// figures see it (against the same run without it).
TEST(ScenarioFaults, GustPushesTheVehicleAndIsSeenInTheFigures) {
  const Scenario calm = nmpc::sim::parse_scenario(base("", "8.0"), kOrigin);
  const Scenario gust = nmpc::sim::parse_scenario(
      base("faults:\n  - {kind: force, t_s: 5.0, duration_s: 1.0, force_N: [0, 3, 0]}\n", "8.0"), kOrigin);
  const nmpc::sim::RunSummary a = nmpc::sim::run_scenario(calm, {});
  const nmpc::sim::RunSummary b = nmpc::sim::run_scenario(gust, {});
  EXPECT_GT(b.rmse_position_m[1], 1.5 * a.rmse_position_m[1]);
  // Before the gust the runs are the same flight.
  EXPECT_EQ(a.liftoff_time_s, b.liftoff_time_s);
}

// The set-point fault reaches the flight loop only: the logged set-points (what
// the loop was given) are NaN over the window and the mission's elsewhere, and
// the run goes on to its end (a non-finite command would be counted, not applied).
TEST(ScenarioFaults, NanSetpointsReachTheLoopOverTheirWindow) {
  const Scenario s = nmpc::sim::parse_scenario(
      base("faults:\n  - {kind: setpoint_nan, t_s: 3.0, duration_s: 0.5}\n", "4.0"), kOrigin);
  const fs::path dir = fs::temp_directory_path() / ("scenario_nan_" + std::to_string(::getpid()));
  nmpc::sim::RunOptions o;
  o.out_dir = dir.string();
  const nmpc::sim::RunSummary r = nmpc::sim::run_scenario(s, o);
  EXPECT_EQ(r.samples, 401);
  std::ifstream in(dir / "log.csv");
  std::string line;
  std::getline(in, line);
  int nan_rows = 0, rows = 0;
  while (std::getline(in, line)) {
    const std::string t = line.substr(0, line.find(','));
    const bool in_window = std::stod(t) >= 3.0 - 1e-9 && std::stod(t) < 3.5 - 1e-9;
    // x_ref is column 25 (t, 12 true states, 12 estimates).
    size_t at = 0;
    for (int c = 0; c < 25; ++c) at = line.find(',', at) + 1;
    const std::string x_ref = line.substr(at, line.find(',', at) - at);
    EXPECT_EQ(x_ref == "nan", in_window) << "t = " << t << ": " << x_ref;
    nan_rows += x_ref == "nan";
    ++rows;
  }
  EXPECT_EQ(rows, 401);
  EXPECT_EQ(nan_rows, 50);
  fs::remove_all(dir);
}

// log.csv's columns by name.
struct Log {
  std::vector<std::string> header;
  std::vector<std::vector<double>> rows;
  double at(size_t row, const std::string& name) const {
    for (size_t c = 0; c < header.size(); ++c) {
      if (header[c] == name) return rows[row][c];
    }
    ADD_FAILURE() << "no column " << name;
    return 0.0;
  }
};

Log read_log(const fs::path& csv) {
  Log log;
  std::ifstream in(csv);
  std::string line, cell;
  std::getline(in, line);
  std::stringstream h(line);
  while (std::getline(h, cell, ',')) log.header.push_back(cell);
  while (std::getline(in, line)) {
    std::stringstream r(line);
    std::vector<double> row;
    while (std::getline(r, cell, ',')) row.push_back(std::stod(cell));
    log.rows.push_back(row);
  }
  return log;
}

Log fly(const std::string& extra, const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
  nmpc::sim::RunOptions o;
  o.out_dir = dir.string();
  nmpc::sim::run_scenario(nmpc::sim::parse_scenario(base(extra, "1.0"), kOrigin), o);
  Log log = read_log(dir / "log.csv");
  fs::remove_all(dir);
  return log;
}

// The measured input (rotor speed noise 0.003 rad/s) is what the actuators did:
// the previous sample's command, or with an actuation delay of one sample the one
// before; the vehicle starts where initial_position_m puts it.
TEST(ScenarioMismatch, ActuationDelayAndInitialPositionReachThePlant) {
  const Log now = fly("initial_position_m: [1.0, -2.0]\n", "mismatch_now");
  const Log late = fly("plant_mismatch: {actuation_delay_samples: 1}\n", "mismatch_late");
  EXPECT_EQ(now.at(0, "x"), 1.0);
  EXPECT_EQ(now.at(0, "y"), -2.0);
  EXPECT_EQ(late.at(0, "x"), 0.0);
  ASSERT_EQ(now.rows.size(), 101u);
  ASSERT_EQ(late.rows.size(), 101u);
  for (size_t k = 2; k < 100; ++k) {
    EXPECT_NEAR(now.at(k + 1, "Om1_meas"), now.at(k, "Om1"), 0.02) << k;
    EXPECT_NEAR(late.at(k + 1, "Om1_meas"), late.at(k - 1, "Om1"), 0.02) << k;
  }
  EXPECT_NEAR(late.at(1, "Om1_meas"), 0.0, 0.02);  // nothing had arrived yet
}

// With a motor lag the measured rotor speed is the actual one, behind the command.
TEST(ScenarioMismatch, MotorLagIsMeasuredAsTheActualRotorSpeed) {
  const Log lag = fly("plant_mismatch: {motor_lag_s: 0.05}\n", "mismatch_lag");
  // The first command of a take-off (from rest): after one sample the rotor has reached
  // 1 - exp(-0.01 / 0.05) of it.
  EXPECT_NEAR(lag.at(1, "Om1_meas"), lag.at(0, "Om1") * (1.0 - std::exp(-0.2)), 0.05);
  EXPECT_LT(lag.at(1, "Om1_meas"), 0.5 * lag.at(0, "Om1"));
}

}  // namespace
