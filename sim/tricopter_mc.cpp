// tricopter-mc: Monte Carlo campaigns over a scenario (sim/monte_carlo.hpp).
//   tricopter-mc --scenario FILE --runs N [--jobs J] [--seed S] --out DIR   local, J workers
//   tricopter-mc --scenario FILE [--seed S] --only K --out DIR             run K alone (replay)
//   tricopter-mc --scenario FILE --runs N [--seed S] --out DIR --slice K --slurm-tasks T
//                                                            one slice (what a Slurm array task runs)
//   tricopter-mc --slurm [--slurm-partition P] [--slurm-tasks T] [--slurm-dry-run]
//                --scenario FILE --runs N [--seed S] --out DIR              a job array and its merge
//   tricopter-mc --merge DIR                                                runs.csv and the report
// Options of every mode that flies: --run-timeout S (kill a run after S s), --log-runs (each
// run's log.csv and summary.json in DIR/run-K). The seed defaults to the scenario's noise seed.
// Exit status: 0 all runs passed (a slice, a submission: all its rows written), 1 some run
// failed, 2 an error (bad arguments, unreadable files, sbatch failed).
// Hidden: --run-one K, the worker (one run, its row into DIR/rows).
#include "sim/monte_carlo.hpp"
#include "sim/scenario.hpp"

#include <CLI/CLI.hpp>

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <thread>

namespace {

namespace fs = std::filesystem;
namespace mc = nmpc::sim;

std::string self_executable() {
  std::error_code ec;
  const fs::path p = fs::read_symlink("/proc/self/exe", ec);
  if (ec) throw std::runtime_error("cannot find this executable (/proc/self/exe): " + ec.message());
  return p.string();
}

std::string command_line(int argc, char** argv) {
  std::string s;
  for (int i = 0; i < argc; ++i) s += (i ? " " : "") + mc::shell_quote(argv[i]);
  return s;
}

double unix_now_s() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"tricopter-mc: Monte Carlo campaigns of a scenario (noise, start, parameter variation, plant "
               "mismatch), locally or on Slurm"};
  std::string scenario_path, out_dir, merge_dir, slurm_partition;
  int runs = 0, jobs = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  int only = -1, slice = -1, slurm_tasks = 0, run_one = -1;
  std::uint64_t seed = 0;
  double run_timeout_s = 0.0;
  bool slurm = false, slurm_dry_run = false, log_runs = false;
  app.add_option("--scenario", scenario_path, "scenario file (e.g. config/campaigns/square_mc.yaml)");
  app.add_option("--runs", runs, "number of runs")->check(CLI::PositiveNumber);
  app.add_option("--jobs", jobs, "runs at the same time (default: the number of cores)")->check(CLI::PositiveNumber);
  CLI::Option* seed_opt = app.add_option("--seed", seed, "campaign seed (default: the scenario's noise seed)");
  app.add_option("--out", out_dir, "campaign folder: runs.csv, report.md, report.json, PNGs");
  app.add_option("--only", only, "fly run K of the campaign alone (reproduces it exactly; logs in DIR/run-K)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--slice", slice, "fly only slice K of --slurm-tasks T (what a Slurm array task runs)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--run-timeout", run_timeout_s, "kill a run after this many seconds; it counts as failed")
      ->check(CLI::NonNegativeNumber);
  app.add_flag("--log-runs", log_runs, "keep each run's log.csv and summary.json in DIR/run-K");
  app.add_option("--merge", merge_dir, "gather the rows of the campaign in DIR into runs.csv and the report");
  app.add_flag("--slurm", slurm, "submit as a Slurm job array of slices and a dependent merge job");
  app.add_option("--slurm-partition", slurm_partition, "Slurm partition (default: the cluster's default)");
  app.add_option("--slurm-tasks", slurm_tasks, "array tasks (default: one per 10 runs)")->check(CLI::PositiveNumber);
  app.add_flag("--slurm-dry-run", slurm_dry_run, "print the Slurm scripts and sbatch commands, submit nothing");
  app.add_option("--run-one", run_one, "worker: fly run K, write DIR/rows/K.csv")->group("");  // hidden
  CLI11_PARSE(app, argc, argv);

  try {
    if (!merge_dir.empty()) {
      const mc::CampaignReport r = mc::merge_campaign(fs::absolute(merge_dir).string(), NMPC_PYTHON3, NMPC_MC_REPORT_SCRIPT);
      std::printf("tricopter-mc: %d of %d runs passed; worst run %d; report %s/report.md\n%s%s", r.passed, r.runs,
                  r.worst_index, merge_dir.c_str(), r.plots_note.c_str(), r.plots_note.empty() ? "" : "\n");
      return r.passed == r.runs ? 0 : 1;
    }
    if (scenario_path.empty() || out_dir.empty()) throw CLI::RequiredError("--scenario and --out");
    const nmpc::sim::Scenario base = nmpc::sim::load_scenario(scenario_path);  // fails early on a bad file
    mc::CampaignSpec spec;
    spec.scenario_path = fs::absolute(scenario_path).lexically_normal().string();
    spec.seed = seed_opt->count() ? seed : base.seed;
    spec.runs = runs;
    spec.only = only;
    spec.executable = self_executable();
    spec.command_line = command_line(argc, argv);
    spec.started_unix_s = unix_now_s();
    const std::string dir = fs::absolute(out_dir).lexically_normal().string();

    if (run_one >= 0) {  // the worker: one run in this process
      const std::string log_dir = log_runs ? (fs::path(dir) / ("run-" + std::to_string(run_one))).string() : "";
      mc::write_row_file(dir, mc::run_variant(base, spec.seed, run_one, log_dir));
      return 0;
    }

    mc::SliceOptions slice_options;
    slice_options.executable = spec.executable;
    slice_options.jobs = jobs;
    slice_options.run_timeout_s = run_timeout_s;
    slice_options.log_runs = log_runs;

    if (only >= 0) {
      if (slurm || slice >= 0) throw std::runtime_error("--only flies one run locally: no --slurm, no --slice");
      fs::remove_all(fs::path(dir) / "rows");
      mc::write_campaign_spec(dir, spec);
      slice_options.log_runs = true;
      mc::run_slice(spec, dir, {only}, slice_options);
      const mc::CampaignReport r = mc::merge_campaign(dir, NMPC_PYTHON3, NMPC_MC_REPORT_SCRIPT);
      std::printf("tricopter-mc: run %d %s; its log: %s/run-%d/; report %s/report.md\n", only,
                  r.passed ? "passed" : "failed", dir.c_str(), only, dir.c_str());
      return r.passed == r.runs ? 0 : 1;
    }
    if (runs <= 0) throw std::runtime_error("--runs N is needed (or --only K, --merge DIR)");

    if (slurm) {
      mc::SlurmOptions so;
      so.tasks = slurm_tasks > 0 ? std::min(slurm_tasks, runs) : (runs + 9) / 10;
      so.partition = slurm_partition;
      so.log_runs = log_runs;
      so.run_timeout_s = run_timeout_s;
      if (slurm_dry_run) {
        const mc::SlurmScripts s = mc::slurm_scripts(spec, dir, so);
        std::printf("# %s/slurm/array.sh\n%s\n# %s/slurm/merge.sh\n%s\n# submission\n%s\nARRAY_JOB_ID=<its id>\n%s\n",
                    dir.c_str(), s.array_script.c_str(), dir.c_str(), s.merge_script.c_str(), s.array_submit.c_str(),
                    s.merge_submit.c_str());
        return 0;
      }
      fs::remove_all(fs::path(dir) / "rows");
      mc::write_campaign_spec(dir, spec);
      const auto [array_id, merge_id] = mc::submit_slurm(spec, dir, so);
      std::printf("array_job_id=%s\nmerge_job_id=%s\n", array_id.c_str(), merge_id.c_str());
      std::fprintf(stderr, "tricopter-mc: %d runs in %d array tasks (job %s), merge job %s; report: %s/report.md\n",
                   runs, so.tasks, array_id.c_str(), merge_id.c_str(), dir.c_str());
      return 0;
    }

    if (slice >= 0) {
      if (slurm_tasks <= 0 || slice >= slurm_tasks) throw std::runtime_error("--slice K needs --slurm-tasks T > K");
      // The submitter wrote campaign.json; a slice flown elsewhere writes it, and
      // one of another campaign in the folder is refused.
      if (fs::exists(fs::path(dir) / "campaign.json")) {
        const mc::CampaignSpec there = mc::read_campaign_spec(dir);
        if (there.scenario_path != spec.scenario_path || there.seed != spec.seed || there.runs != spec.runs ||
            there.only != -1) {
          throw std::runtime_error(dir + "/campaign.json is another campaign's (scenario, seed or runs differ)");
        }
      } else {
        mc::write_campaign_spec(dir, spec);
      }
      mc::run_slice(spec, dir, mc::slice_indices(runs, slice, slurm_tasks), slice_options);
      return 0;  // failed runs are rows: the merge job must still run
    }

    fs::remove_all(fs::path(dir) / "rows");
    mc::write_campaign_spec(dir, spec);
    std::fprintf(stderr, "tricopter-mc: %d runs of %s, seed %llu, %d at a time\n", runs, scenario_path.c_str(),
                 static_cast<unsigned long long>(spec.seed), jobs);
    mc::run_slice(spec, dir, mc::campaign_indices(spec), slice_options);
    const mc::CampaignReport r = mc::merge_campaign(dir, NMPC_PYTHON3, NMPC_MC_REPORT_SCRIPT);
    std::printf("tricopter-mc: %d of %d runs passed; worst run %d, replay:\n  %s\nreport: %s/report.md\n%s%s", r.passed,
                r.runs, r.worst_index, r.replay_command.c_str(), dir.c_str(), r.plots_note.c_str(),
                r.plots_note.empty() ? "" : "\n");
    return r.passed == r.runs ? 0 : 1;
  } catch (const CLI::Error& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "tricopter-mc: error: %s\n", e.what());
    return 2;
  }
}
