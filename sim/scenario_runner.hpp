// Runs a scenario: the cascade flight loop against the CVODE plant with seeded
// noise, and the figures of merit of the run.
#pragma once

#include <array>
#include <string>

#include "sim/scenario.hpp"

namespace nmpc::sim {

struct TimingStats {
  double median = 0.0, p99 = 0.0, max = 0.0;  // [us]
};

struct RunSummary {
  std::array<double, 3> rmse_position_m{};    // true position vs set-point, whole run
  std::array<double, 3> rmse_attitude_deg{};  // true attitude vs H-NMPC command, airborne samples
  double KF_error_after_settle = 0.0;         // largest relative error > 2 s after each change
  double Ktau_error_after_settle = 0.0;
  int bound_violations = 0;                   // samples x solvers with a bound violated
  int solver_failures = 0;                    // statuses after which nothing could be applied
  int qp_max_iterations = 0;                  // statuses "QP iteration limit" (usable)
  double liftoff_time_s = -1.0;
  TimingStats nmhe_us, h_nmpc_us, l_nmpc_us, loop_us;
  int samples = 0;
};

struct RunOptions {
  std::string out_dir;     // log.csv and summary.json go here (created); empty: none
  bool progress = false;   // a progress line on stderr every 5 s of simulated time
};

// Throws std::runtime_error if the plant fails or the output cannot be written.
RunSummary run_scenario(const Scenario& scenario, const RunOptions& options);

}  // namespace nmpc::sim
