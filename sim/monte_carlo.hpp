// Monte Carlo campaigns over a scenario (issue #10): N variants of one scenario,
// each with its own noise, start, parameter variation, plant mismatch and noise
// level, flown in isolated worker processes (locally over the cores, or as a
// Slurm job array), gathered into runs.csv and a report. The command line is
// tricopter-mc (sim/tricopter_mc.cpp); the plots are sim/mc_report.py's.
//
// Reproducibility: run k's variant is a pure function of (campaign seed, k)
// (draw_run), never of the order, the slice or the machine that runs it, so any
// run or slice can be recomputed anywhere; the scenario runner is deterministic
// for a given variant. Every runs.csv column but the wall_* ones is therefore
// identical between two campaigns with the same scenario and seed.
//
// Folder of a campaign (DIR):
//   campaign.json   what was asked (scenario, seed, runs or only, command line, start)
//   rows/NNNNNN.csv one file per finished run: a header line and its row (written
//                   atomically by whoever ran it; a missing file is a missing run)
//   runs.csv        every row, by index (written by merge_campaign)
//   report.json, report.md, *.png   the report (merge_campaign, mc_report.py)
//   run-K/          with --only K: the run's log.csv and summary.json
//   slurm/          with --slurm: the job scripts and the tasks' output
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "sim/scenario.hpp"
#include "sim/scenario_runner.hpp"

namespace nmpc::sim {

// The distributions every run is drawn from: independent and uniform on
// [min, max] (uniform is the honest choice for tolerances given as +-x %).
// They replace the scenario's own values of those fields; every other field of
// the scenario (mission, K_F/K_tau factors, servo lag, actuation delay, process
// noise, rates, tolerances) is kept.
struct VariantDistribution {
  static constexpr double kInitialPositionHalfWidth_m = 0.5;  // x0, y0 in [-0.5, 0.5] m
  static constexpr double kVariationAmplitudeMin = 0.10;      // K_F, K_tau square wave
  static constexpr double kVariationAmplitudeMax = 0.25;      //   relative amplitude
  // variation_phase in [0, 1) of the period.
  static constexpr double kMassFactorHalfWidth = 0.10;        // mass x [0.9, 1.1]
  static constexpr double kInertiaFactorHalfWidth = 0.20;     // Ixx, Iyy, Izz, Ixz x [0.8, 1.2]
  static constexpr double kArmLengthFactorHalfWidth = 0.02;   // l1 .. l4 x [0.98, 1.02]
  static constexpr double kMotorLagMax_s = 0.030;             // rotor lag in [0, 30] ms
  static constexpr double kNoiseScaleMin = 0.5;               // every measurement sigma
  static constexpr double kNoiseScaleMax = 1.5;               //   x [0.5, 1.5]
};

// One run's variant: everything drawn for it.
struct RunDraw {
  int index = 0;
  std::uint64_t noise_seed = 0;             // Scenario::seed of the run
  std::array<double, 2> initial_position_m{};
  double variation_amplitude = 0.0;
  double variation_phase = 0.0;             // fraction of the period, [0, 1)
  double mass_factor = 1.0;
  double inertia_factor = 1.0;
  double arm_length_factor = 1.0;
  double motor_lag_s = 0.0;
  double noise_scale = 1.0;
};

// Run `index`'s variant of the campaign `campaign_seed`, from a counter-based
// generator (splitmix64 of the seed and the index, then its own stream): no
// state is shared between runs, and the values are the same on every platform
// (no std:: distribution, whose algorithms the standard leaves open).
// Precondition: index >= 0.
RunDraw draw_run(std::uint64_t campaign_seed, int index);

// `base` with the draw's fields put in (see VariantDistribution).
Scenario apply_draw(Scenario base, const RunDraw& draw);

// What one run gave. `completed` is false when the run did not end normally
// (it threw, crashed, was killed or timed out, or its row never arrived): then
// `summary` holds no figures and `failures` says why.
struct RunRecord {
  RunDraw draw;
  bool completed = false;
  RunSummary summary;
  bool passed = false;                     // completed and summary.passed
  std::vector<std::string> failures;       // summary.failures, or why it did not complete
  double wall_run_s = -1.0;                // run_scenario alone, in the worker (-1: unknown)
  double wall_process_s = -1.0;            // the worker process, spawn to exit (-1: unknown)
};

// Flies one variant in this process (the worker's job): apply_draw, then
// run_scenario with the run's logs in `log_dir` (empty: none). An exception
// from the runner propagates.
RunRecord run_variant(const Scenario& base, std::uint64_t campaign_seed, int index, const std::string& log_dir);

// One runs.csv cell: its column name, what kind of value it is, its text. Draws
// and figures are written with 17 significant digits, so that a row read back
// is the same double.
enum class ColumnKind {
  kDraw,     // drawn for the run (checked against draw_run when merging)
  kFigure,   // a deterministic result: percentiles in the report
  kOutcome,  // passed, failures
  kTiming,   // wall_*: measured, differs run to run
};
struct Cell {
  std::string column;
  ColumnKind kind;
  std::string text;  // empty: no value (a run that did not complete has no figures)
};
// Every column of runs.csv, in order; the names of run_cells(RunRecord{}) are the header.
std::vector<Cell> run_cells(const RunRecord& record);

// A CSV table (runs.csv or a row file), fields quoted as RFC 4180 does.
struct CsvTable {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  // Column index of `name`; throws std::runtime_error when there is none.
  int column(const std::string& name) const;
};
std::string csv_line(const std::vector<std::string>& fields);
// Throws std::runtime_error ("PATH: ...") for a missing file or a row whose
// length differs from the header's.
CsvTable read_csv(const std::string& path);

// Writes rows/NNNNNN.csv in `campaign_dir` atomically (temporary file, then rename).
void write_row_file(const std::string& campaign_dir, const RunRecord& record);
std::string row_file_path(const std::string& campaign_dir, int index);

// p5, p50, p95 and max of v (nmpc::quantile, nearest rank): zeros when `v` is empty.
struct Percentiles {
  double p5 = 0.0, p50 = 0.0, p95 = 0.0, max = 0.0;
  int n = 0;  // number of samples
};
Percentiles percentiles(std::vector<double> v);

// What a campaign is (DIR/campaign.json). `only` >= 0: the campaign is that one
// run (the replay of a run of a campaign with this seed); otherwise runs 0 .. runs-1.
struct CampaignSpec {
  std::string scenario_path;   // absolute
  std::uint64_t seed = 0;
  int runs = 0;
  int only = -1;
  std::string executable;      // absolute path of tricopter-mc (replay command)
  std::string command_line;    // as it was called
  double started_unix_s = 0.0; // start of the campaign (local) or its submission (Slurm)
};
void write_campaign_spec(const std::string& campaign_dir, const CampaignSpec& spec);
// Throws std::runtime_error for a missing or malformed file.
CampaignSpec read_campaign_spec(const std::string& campaign_dir);
// The indices of the campaign's runs, ascending.
std::vector<int> campaign_indices(const CampaignSpec& spec);
// Slice `slice` of `tasks` (contiguous, sizes differing by at most one) of the
// indices 0 .. runs-1. Preconditions: 0 <= slice < tasks, tasks >= 1.
std::vector<int> slice_indices(int runs, int slice, int tasks);

// How run_slice runs its workers.
struct SliceOptions {
  std::string executable;      // tricopter-mc, started as a worker with --run-one
  int jobs = 1;                // workers at the same time (>= 1)
  double run_timeout_s = 0.0;  // a worker is killed after this long (0: never)
  bool log_runs = false;       // each run's log.csv and summary.json in DIR/run-K
  bool progress = true;        // a line on stderr after each run: done / N, passes, ETA
};

// Flies `indices` of the campaign in `campaign_dir`, each in its own worker
// process (posix_spawn of `executable --run-one K`): a worker that throws,
// aborts, crashes, is killed or times out becomes a failed row with the reason
// (its exit status or signal and the last line it printed), and the others go
// on. Every index has a row file when it returns. Returns the number of runs
// that passed. Throws std::runtime_error only when a worker cannot be started.
int run_slice(const CampaignSpec& spec, const std::string& campaign_dir, const std::vector<int>& indices,
              const SliceOptions& options);

// The report's figures, as merge_campaign found them.
struct CampaignReport {
  int runs = 0;       // expected
  int completed = 0;  // rows of runs that ended normally
  int passed = 0;
  int worst_index = -1;
  std::string replay_command;  // flies the worst run alone, exactly as in the campaign
  std::string plots_note;      // the PNGs written, or why there are none
};

// Gathers the rows of the campaign in `campaign_dir` into runs.csv (a missing
// row counts as a failed run: "no row: ..."), and writes report.json and
// report.md: pass rate, failed runs with their reasons, p5/p50/p95/max of each
// figure over the completed runs, the worst run (failed before passed, then the
// largest position RMSE norm) with the command that replays it, wall times and
// the worker overhead; then the PNGs through `python3 plot_script DIR` (missing
// matplotlib: the report says so, nothing fails). Throws std::runtime_error
// for an unreadable campaign or a row of another campaign (its drawn values
// differ from draw_run's).
CampaignReport merge_campaign(const std::string& campaign_dir, const std::string& python3,
                              const std::string& plot_script);

// Slurm: a job array of `tasks` slices and a merge job after it.
struct SlurmOptions {
  int tasks = 1;             // array tasks (each a slice of the runs, one CPU)
  std::string partition;     // empty: the cluster's default
  bool log_runs = false;
  double run_timeout_s = 0.0;
};
struct SlurmScripts {
  std::string array_script;  // sbatch script of the array (#SBATCH --array=0-(tasks-1))
  std::string merge_script;  // sbatch script of the merge (tricopter-mc --merge DIR)
  // The sbatch command lines; the merge's names the array job as "$ARRAY_JOB_ID".
  std::string array_submit, merge_submit;
};
// The scripts for the campaign in `campaign_dir` (absolute: shared storage).
// Precondition: 1 <= options.tasks <= spec.runs.
SlurmScripts slurm_scripts(const CampaignSpec& spec, const std::string& campaign_dir, const SlurmOptions& options);
// Writes the scripts into DIR/slurm and submits them with sbatch (the merge
// with --dependency=afterok:ARRAY --kill-on-invalid-dep=yes). Returns the
// array's and the merge's job ids. Throws std::runtime_error when sbatch fails.
std::pair<std::string, std::string> submit_slurm(const CampaignSpec& spec, const std::string& campaign_dir,
                                                 const SlurmOptions& options);

// `s` quoted for a POSIX shell ('...'), unless it needs no quoting.
std::string shell_quote(const std::string& s);

}  // namespace nmpc::sim
