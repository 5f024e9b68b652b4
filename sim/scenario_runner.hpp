// Runs a scenario: the cascade flight loop against the CVODE plant with seeded
// noise, the scenario's plant mismatch and faults, the figures of merit of the
// run and its acceptance (Scenario::acceptance).
//
// Output (RunOptions::out_dir): log.csv is written as the run goes, one row per
// sample, flushed after every row, so that a run killed at any point leaves a log
// whose complete rows parse; summary.json is written at the end through a
// temporary file and a rename (never half written). A run stopped through
// RunOptions::stop_requested writes a summary of the samples so far, marked
// "partial": true.
#pragma once

#include <array>
#include <csignal>
#include <optional>
#include <string>
#include <vector>

#include "nmpc/sample_stats.hpp"
#include "tricopter/health.hpp"
#include "sim/scenario.hpp"
#include "sim/sitl_client.hpp"

namespace nmpc::sim {

using TimingStats = nmpc::SampleStats;  // [us]

struct RunSummary {
  std::array<double, 3> rmse_position_m{};    // true position vs set-point, whole run
  std::array<double, 3> rmse_attitude_deg{};  // true attitude vs H-NMPC command, airborne samples
  // The estimate's body velocity (u, v, w) vs the truth while the estimator
  // runs, and the true velocity's RMS over the same samples (what an estimate
  // that said "at rest" would be off by).
  std::array<double, 3> rmse_velocity_estimate_m_s{};
  std::array<double, 3> rms_velocity_m_s{};
  double KF_error_after_settle = 0.0;         // largest relative error > 2 s after each change
  double Ktau_error_after_settle = 0.0;
  // Samples x solvers with an output outside the solver's own bounds (informative:
  // the solvers clamp their outputs, so it cannot detect a bad flight; the
  // acceptance uses the plant's envelope below).
  int bound_violations = 0;
  int solver_failures = 0;                    // statuses after which nothing could be applied
  int qp_max_iterations = 0;                  // statuses "QP iteration limit" (usable)
  double liftoff_time_s = -1.0;
  TimingStats nmhe_us, h_nmpc_us, l_nmpc_us, loop_us;
  int samples = 0;
  int measurements_missing = 0;               // samples the flight loop flew on a prediction
  std::optional<SitlFigures> sitl;            // with RunOptions::sitl_address

  // The physical envelope, from the plant (never the solvers' own bounds).
  // Lowest true z after the take-off (from the first time the vehicle reached half
  // its first set-point's altitude; 0: touched the ground or never got there).
  double min_altitude_after_liftoff_m = 0.0;
  double max_tilt_rad = 0.0;                  // largest true |phi| or |theta|
  int ground_contacts_after_liftoff = 0;      // touchdowns after lift-off
  int actuator_saturated_samples = 0;         // samples the plant saturated the command
  int nonfinite_samples = 0;                  // samples with a NaN/Inf command or estimate
  // Samples with each health bit set (tricopter/health.hpp), safe-mode entries.
  std::array<int, tricopter::kHealthBitCount> health_samples{};
  int safe_mode_entries = 0;
  // Acceptance recovery: seconds from its after_s to the start of the first stretch
  // of hold_s with the true position error under error_m; -1 if none (or no criterion).
  double recovery_s = -1.0;
  double max_position_error_m = 0.0;          // largest true |p - p_ref| after the take-off
  bool partial = false;                       // stopped early (RunOptions::stop_requested)
  // Against the scenario's acceptance criteria: each failed criterion, in words.
  bool passed = true;
  std::vector<std::string> failures;
};

struct RunOptions {
  std::string out_dir;     // log.csv and summary.json go here (created); empty: none
  bool progress = false;   // a progress line on stderr every 5 s of simulated time
  // SITL: fly against tricopter-fc at HOST:PORT instead of the in-process loop.
  std::string sitl_address;
  double sitl_timeout_s = 10.0;  // a silent firmware ends the run after this long
  bool sitl_realtime = false;    // plant paced by the wall clock instead of lock-step
  // Polled once per sample: non-zero ends the run after the current sample, with a
  // partial summary (a SIGINT handler sets it).
  const volatile std::sig_atomic_t* stop_requested = nullptr;
  // The L-NMPC's inputs of every sample, as the in-process double loop passes
  // them (after its feedback(): parameters, online data, stage and terminal
  // references, x0), then the loop's controls and the L-NMPC's status, as CSV
  // (firmware/mcu/: the Cortex-M7 replay). Empty: none.
  std::string l_nmpc_record_path;
};

// Throws std::runtime_error if the plant fails, the output cannot be written or
// (SITL) the firmware stops answering; log.csv then holds every sample so far.
// A non-finite command is counted (nonfinite_samples) and not applied: the
// actuators keep the last finite one, as an ESC ignores a corrupt frame.
RunSummary run_scenario(const Scenario& scenario, const RunOptions& options);

// Checks a run's figures against the scenario's acceptance: fills r.passed and
// r.failures (one sentence per failed criterion, with the figure and the limit).
void check_acceptance(const Scenario& scenario, RunSummary& r);

}  // namespace nmpc::sim
