// Monte Carlo campaigns (sim/monte_carlo.hpp, tricopter-mc): the draws, the
// percentiles and the CSV in-process; then the executable: a 20-run campaign of
// the square with the replay of its worst run, a run crashed by a real signal,
// runs that throw or time out, the Slurm scripts (run by hand, without Slurm),
// and a report without matplotlib.
#include "sim/monte_carlo.hpp"

#include "nmpc/sample_stats.hpp"

#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace {

namespace fs = std::filesystem;
namespace mc = nmpc::sim;

const std::string kMc = TRICOPTER_MC;
const std::string kConfig = NMPC_CONFIG_DIR;

fs::path scratch(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("mc_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

// Exit status of a shell command line.
int run(const std::string& cmd) {
  const int status = std::system(cmd.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// A table's rows without the measured wall_* columns.
std::vector<std::vector<std::string>> deterministic(const mc::CsvTable& t) {
  std::vector<std::vector<std::string>> out;
  for (const auto& row : t.rows) {
    std::vector<std::string> kept;
    for (size_t i = 0; i < row.size(); ++i) {
      if (t.header[i].rfind("wall_", 0) != 0) kept.push_back(t.header[i] + "=" + row[i]);
    }
    out.push_back(kept);
  }
  return out;
}

TEST(MonteCarloDraws, AreAFunctionOfSeedAndIndexAlone) {
  const mc::RunDraw a = mc::draw_run(42, 7), b = mc::draw_run(42, 7);
  EXPECT_EQ(a.noise_seed, b.noise_seed);
  EXPECT_EQ(a.initial_position_m, b.initial_position_m);
  EXPECT_EQ(a.mass_factor, b.mass_factor);
  EXPECT_EQ(a.motor_lag_s, b.motor_lag_s);
  EXPECT_EQ(a.noise_scale, b.noise_scale);
  // Another index or another seed: another variant.
  EXPECT_NE(mc::draw_run(42, 8).noise_seed, a.noise_seed);
  EXPECT_NE(mc::draw_run(43, 7).noise_seed, a.noise_seed);
  EXPECT_NE(mc::draw_run(43, 7).mass_factor, a.mass_factor);
  // Pinned values: a change of the generator or of the order of the draws
  // changes every campaign, and must be deliberate.
  const mc::RunDraw p = mc::draw_run(2018, 3);
  EXPECT_EQ(p.index, 3);
  EXPECT_EQ(p.noise_seed, 1228054474385168736ULL);
  EXPECT_NEAR(p.mass_factor, 0.940984, 1e-6);
  EXPECT_NEAR(p.motor_lag_s, 0.002924, 1e-6);
}

TEST(MonteCarloDraws, StayInsideAndCoverTheDocumentedRanges) {
  using VD = mc::VariantDistribution;
  struct Range {
    const char* name;
    double lo, hi;
    double (*get)(const mc::RunDraw&);
    double min = 1e300, max = -1e300, sum = 0;
  };
  std::vector<Range> ranges = {
      {"x0", -VD::kInitialPositionHalfWidth_m, VD::kInitialPositionHalfWidth_m, [](const mc::RunDraw& d) { return d.initial_position_m[0]; }},
      {"y0", -VD::kInitialPositionHalfWidth_m, VD::kInitialPositionHalfWidth_m, [](const mc::RunDraw& d) { return d.initial_position_m[1]; }},
      {"amplitude", VD::kVariationAmplitudeMin, VD::kVariationAmplitudeMax, [](const mc::RunDraw& d) { return d.variation_amplitude; }},
      {"phase", 0.0, 1.0, [](const mc::RunDraw& d) { return d.variation_phase; }},
      {"mass", 1 - VD::kMassFactorHalfWidth, 1 + VD::kMassFactorHalfWidth, [](const mc::RunDraw& d) { return d.mass_factor; }},
      {"inertia", 1 - VD::kInertiaFactorHalfWidth, 1 + VD::kInertiaFactorHalfWidth, [](const mc::RunDraw& d) { return d.inertia_factor; }},
      {"arm", 1 - VD::kArmLengthFactorHalfWidth, 1 + VD::kArmLengthFactorHalfWidth, [](const mc::RunDraw& d) { return d.arm_length_factor; }},
      {"motor lag", 0.0, VD::kMotorLagMax_s, [](const mc::RunDraw& d) { return d.motor_lag_s; }},
      {"noise scale", VD::kNoiseScaleMin, VD::kNoiseScaleMax, [](const mc::RunDraw& d) { return d.noise_scale; }},
  };
  const int n = 4000;
  std::set<std::uint64_t> seeds;
  for (int i = 0; i < n; ++i) {
    const mc::RunDraw d = mc::draw_run(2018, i);
    seeds.insert(d.noise_seed);
    for (Range& r : ranges) {
      const double v = r.get(d);
      r.min = std::min(r.min, v);
      r.max = std::max(r.max, v);
      r.sum += v;
    }
  }
  EXPECT_EQ(static_cast<int>(seeds.size()), n);
  for (const Range& r : ranges) {
    const double w = r.hi - r.lo;
    SCOPED_TRACE(r.name);
    EXPECT_GE(r.min, r.lo);
    EXPECT_LT(r.max, r.hi);
    // Uniform: the extremes of 4000 draws lie within 0.5 % of the ends, the
    // mean within 4 standard errors (w / sqrt(12 n)) of the middle.
    EXPECT_LT(r.min, r.lo + 0.005 * w);
    EXPECT_GT(r.max, r.hi - 0.005 * w);
    EXPECT_NEAR(r.sum / n, 0.5 * (r.lo + r.hi), 4 * w / std::sqrt(12.0 * n));
  }
}

TEST(MonteCarloDraws, ApplyDrawSetsTheScenarioFields) {
  const mc::Scenario base = mc::load_scenario(kConfig + "/campaigns/square_mc.yaml");
  const mc::RunDraw d = mc::draw_run(5, 11);
  const mc::Scenario s = mc::apply_draw(base, d);
  EXPECT_EQ(s.seed, d.noise_seed);
  EXPECT_EQ(s.initial_position_m, d.initial_position_m);
  EXPECT_EQ(s.variation_amplitude, d.variation_amplitude);
  EXPECT_EQ(s.variation_phase, d.variation_phase);
  EXPECT_EQ(s.plant_mismatch.mass_factor, d.mass_factor);
  EXPECT_EQ(s.plant_mismatch.inertia_factor, d.inertia_factor);
  EXPECT_EQ(s.plant_mismatch.arm_length_factor, d.arm_length_factor);
  EXPECT_EQ(s.plant_mismatch.motor_lag_s, d.motor_lag_s);
  EXPECT_EQ(s.noise_scale, d.noise_scale);
  // The rest is the scenario's.
  EXPECT_EQ(s.duration_s, base.duration_s);
  EXPECT_EQ(s.plant_mismatch.KF_factor, base.plant_mismatch.KF_factor);
  EXPECT_EQ(s.sigma_force_N, base.sigma_force_N);
}

TEST(MonteCarloPercentiles, NearestRankAsSampleStats) {
  std::vector<double> v;
  for (int i = 100; i >= 1; --i) v.push_back(i);
  const mc::Percentiles p = mc::percentiles(v);
  EXPECT_EQ(p.n, 100);
  EXPECT_EQ(p.p5, 6.0);   // rank round(0.05 * 99) = 5 of 0..99
  EXPECT_EQ(p.p50, 51.0);
  EXPECT_EQ(p.p95, 95.0);
  EXPECT_EQ(p.max, 100.0);
  for (int n : {1, 2, 7, 33}) {
    std::vector<double> w;
    for (int i = 0; i < n; ++i) w.push_back(std::sin(i * 1.7) * 10);
    const nmpc::SampleStats s = nmpc::sample_stats(w);
    EXPECT_EQ(mc::percentiles(w).p50, s.median);
    EXPECT_EQ(mc::percentiles(w).max, s.max);
  }
  EXPECT_EQ(mc::percentiles({}).n, 0);
}

TEST(MonteCarloCsv, RoundTripsQuotedFieldsAndExactNumbers) {
  const fs::path dir = scratch("csv");
  mc::RunRecord r;
  r.draw = mc::draw_run(1, 4);
  r.completed = true;
  r.summary.rmse_position_m = {0.1 + 1e-17, 1.0 / 3.0, 2e-300};
  r.failures = {"rmse x 0.3 > 0.25", "a \"quoted\", comma"};
  mc::write_row_file(dir.string(), r);
  const mc::CsvTable t = mc::read_csv(mc::row_file_path(dir.string(), 4));
  ASSERT_EQ(t.rows.size(), 1u);
  EXPECT_EQ(t.rows[0][t.column("failures")], "rmse x 0.3 > 0.25; a \"quoted\", comma");
  EXPECT_EQ(std::stod(t.rows[0][t.column("rmse_y_m")]), 1.0 / 3.0);
  EXPECT_EQ(std::stod(t.rows[0][t.column("rmse_z_m")]), 2e-300);
  EXPECT_EQ(std::stod(t.rows[0][t.column("mass_factor")]), r.draw.mass_factor);
  EXPECT_EQ(t.rows[0][t.column("completed")], "1");
  // A run that did not complete has no figures (empty cells), never zeros.
  mc::RunRecord failed;
  failed.draw = r.draw;
  for (const mc::Cell& c : mc::run_cells(failed)) {
    if (c.kind == mc::ColumnKind::kFigure) {
      EXPECT_EQ(c.text, "") << c.column;
    }
  }
  EXPECT_THROW(t.column("no such column"), std::runtime_error);
  fs::remove_all(dir);
}

TEST(MonteCarloSlices, PartitionTheRuns) {
  for (int runs : {1, 7, 8, 100}) {
    for (int tasks = 1; tasks <= std::min(runs, 12); ++tasks) {
      std::vector<int> all;
      size_t smallest = runs, largest = 0;
      for (int k = 0; k < tasks; ++k) {
        const std::vector<int> s = mc::slice_indices(runs, k, tasks);
        all.insert(all.end(), s.begin(), s.end());
        smallest = std::min(smallest, s.size());
        largest = std::max(largest, s.size());
      }
      ASSERT_EQ(static_cast<int>(all.size()), runs);
      for (int i = 0; i < runs; ++i) EXPECT_EQ(all[i], i);
      EXPECT_LE(largest - smallest, 1u);
    }
  }
}

// Issue #10 section 3: NMPC_MC_TEST_RUNS (20; fewer in sanitized builds, where a
// run is ~10x slower) runs of the square campaign, all passed; the report's figures
// are those of runs.csv; the replay command of the worst run flies it again alone
// and gives the same row.
TEST(MonteCarloCampaign, SquareTwentyRunsPassAndTheWorstReplaysExactly) {
  constexpr int kRuns = NMPC_MC_TEST_RUNS;
  const fs::path dir = scratch("square20");
  const auto t0 = std::chrono::steady_clock::now();
  const int rc = run(kMc + " --scenario " + kConfig + "/campaigns/square_mc.yaml --runs " + std::to_string(kRuns) +
                     " --jobs 2 --seed 10 --out " + dir.string());
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::cout << kRuns << "-run campaign: " << wall << " s wall\n" << read_text(dir / "report.md");
  EXPECT_EQ(rc, 0);
  const mc::CsvTable t = mc::read_csv((dir / "runs.csv").string());
  ASSERT_EQ(t.rows.size(), static_cast<size_t>(kRuns));
  for (size_t i = 0; i < t.rows.size(); ++i) {
    EXPECT_EQ(t.rows[i][0], std::to_string(i));
    EXPECT_EQ(t.rows[i][t.column("completed")], "1") << t.rows[i][t.column("failures")];
    EXPECT_EQ(t.rows[i][t.column("passed")], "1") << "run " << i << ": " << t.rows[i][t.column("failures")];
  }

  // report.json's percentiles are the runs' (recomputed here from runs.csv).
  const YAML::Node report = YAML::LoadFile((dir / "report.json").string());
  EXPECT_EQ(report["runs"].as<int>(), kRuns);
  EXPECT_EQ(report["passed"].as<int>(), kRuns);
  for (const char* figure : {"rmse_x_m", "rmse_z_m", "KF_error", "max_tilt_rad", "actuator_saturated_samples"}) {
    std::vector<double> v;
    for (const auto& row : t.rows) v.push_back(std::stod(row[t.column(figure)]));
    const mc::Percentiles p = mc::percentiles(v);
    EXPECT_EQ(report["figures"][figure]["p95"].as<double>(), p.p95) << figure;
    EXPECT_EQ(report["figures"][figure]["max"].as<double>(), p.max) << figure;
    EXPECT_EQ(report["figures"][figure]["p5"].as<double>(), p.p5) << figure;
  }
  // The PNGs (setup.sh installs matplotlib).
  ASSERT_TRUE(report["plots"].IsSequence());
  EXPECT_EQ(report["plots"].size(), 4u) << report["plots_note"].as<std::string>();
  for (const auto& png : report["plots"]) EXPECT_GT(fs::file_size(dir / png.as<std::string>()), 1000u);

  // The worst run, again, alone: the command the report gives.
  const int worst = report["worst_run"]["index"].as<int>();
  const std::string replay = report["worst_run"]["replay_command"].as<std::string>();
  EXPECT_NE(read_text(dir / "report.md").find(replay), std::string::npos);
  EXPECT_EQ(run(replay), 0);
  const fs::path replay_dir = dir / ("replay-" + std::to_string(worst));
  const mc::CsvTable again = mc::read_csv((replay_dir / "runs.csv").string());
  ASSERT_EQ(again.rows.size(), 1u);
  mc::CsvTable original = t;
  original.rows = {t.rows[worst]};
  EXPECT_EQ(deterministic(again), deterministic(original));
  EXPECT_TRUE(fs::exists(replay_dir / ("run-" + std::to_string(worst)) / "log.csv"));
  fs::remove_all(dir);
}

// The worker of `--run-one K` for the campaign in `dir`, once it runs (0: not found in time).
pid_t find_worker(const fs::path& dir, int index, double timeout_s) {
  const std::string needle = std::string("--run-one") + '\0' + std::to_string(index) + '\0';
  const auto t0 = std::chrono::steady_clock::now();
  while (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() < timeout_s) {
    for (const auto& e : fs::directory_iterator("/proc")) {
      const std::string name = e.path().filename().string();
      if (name.find_first_not_of("0123456789") != std::string::npos) continue;
      const std::string cmd = read_text(e.path() / "cmdline");
      if (cmd.find(needle) != std::string::npos && cmd.find(dir.string()) != std::string::npos) {
        return static_cast<pid_t>(std::stol(name));
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return 0;
}

// A worker that dies of a real SIGSEGV is one failed row with the reason; the
// other runs fly on and the campaign reports.
TEST(MonteCarloCampaign, ACrashedRunIsRecordedAndTheOthersGoOn) {
  const fs::path dir = scratch("crash");
  std::atomic<pid_t> victim{0};
  std::thread killer([&] {
    victim = find_worker(dir, 1, 120.0);
    if (victim > 0) ::kill(victim, SIGSEGV);
  });
  const int rc = run(kMc + " --scenario " + kConfig + "/hover.yaml --runs 3 --jobs 1 --out " + dir.string());
  killer.join();
  ASSERT_GT(victim.load(), 0) << "worker of run 1 not seen";
  EXPECT_EQ(rc, 1);
  const mc::CsvTable t = mc::read_csv((dir / "runs.csv").string());
  ASSERT_EQ(t.rows.size(), 3u);
  EXPECT_EQ(t.rows[0][t.column("completed")], "1");
  EXPECT_EQ(t.rows[2][t.column("completed")], "1");
  EXPECT_EQ(t.rows[1][t.column("completed")], "0");
  EXPECT_EQ(t.rows[1][t.column("passed")], "0");
  EXPECT_NE(t.rows[1][t.column("failures")].find("signal 11"), std::string::npos) << t.rows[1][t.column("failures")];
  EXPECT_EQ(t.rows[1][t.column("rmse_x_m")], "");
  const std::string md = read_text(dir / "report.md");
  EXPECT_NE(md.find("Passed: 2 of 3"), std::string::npos) << md;
  EXPECT_NE(md.find("--only 1"), std::string::npos) << "the crashed run is the worst";
  fs::remove_all(dir);
}

// A run that throws (here: run 1 cannot create its log folder, as a file is in
// the way) and runs past their time limit are failed rows with the reason.
TEST(MonteCarloCampaign, ThrowingAndTimedOutRunsAreRecorded) {
  const fs::path dir = scratch("throw");
  fs::create_directories(dir / "a");
  std::ofstream(dir / "a" / "run-1") << "in the way\n";
  EXPECT_EQ(run(kMc + " --scenario " + kConfig + "/hover.yaml --runs 2 --log-runs --out " + (dir / "a").string() +
                " 2>/dev/null"),
            1);
  mc::CsvTable t = mc::read_csv((dir / "a" / "runs.csv").string());
  ASSERT_EQ(t.rows.size(), 2u);
  EXPECT_EQ(t.rows[0][t.column("completed")], "1");
  EXPECT_TRUE(fs::exists(dir / "a" / "run-0" / "log.csv"));
  const std::string why = t.rows[1][t.column("failures")];
  EXPECT_EQ(t.rows[1][t.column("completed")], "0");
  EXPECT_NE(why.find("worker exited with status 2: tricopter-mc: error: "), std::string::npos) << why;
  EXPECT_NE(why.find("run-1"), std::string::npos) << why;

  EXPECT_EQ(run(kMc + " --scenario " + kConfig + "/hover.yaml --runs 2 --run-timeout 0.05 --out " +
                (dir / "b").string() + " 2>/dev/null"),
            1);
  t = mc::read_csv((dir / "b" / "runs.csv").string());
  ASSERT_EQ(t.rows.size(), 2u);
  for (const auto& row : t.rows) {
    EXPECT_NE(row[t.column("failures")].find("timed out after 0.05 s"), std::string::npos) << row[t.column("failures")];
  }
  fs::remove_all(dir);
}

// --slurm-dry-run prints the array and merge scripts without submitting; the
// array script's command, run by hand as task 1 of 3, flies exactly slice 1,
// and a merge of the incomplete campaign reports the missing runs as failed.
TEST(MonteCarloSlurm, DryRunScriptsFlyTheirSlice) {
  const fs::path dir = scratch("dry");
  const fs::path out = dir / "campaign", listing = dir / "scripts.txt";
  ASSERT_EQ(run(kMc + " --slurm --slurm-dry-run --slurm-tasks 3 --slurm-partition debug --scenario " + kConfig +
                "/hover.yaml --runs 7 --seed 99 --out " + out.string() + " > " + listing.string()),
            0);
  const std::string s = read_text(listing);
  std::cout << s;
  EXPECT_FALSE(fs::exists(out)) << "a dry run submits and writes nothing";
  for (const char* expected :
       {"#SBATCH --array=0-2\n", "#SBATCH --cpus-per-task=1\n", "--slice \"$SLURM_ARRAY_TASK_ID\" --slurm-tasks 3",
        "--seed 99 --runs 7", "sbatch --parsable --dependency=afterok:$ARRAY_JOB_ID --kill-on-invalid-dep=yes",
        " --merge "}) {
    EXPECT_NE(s.find(expected), std::string::npos) << expected;
  }
  size_t partitions = 0;
  for (size_t at = s.find("#SBATCH --partition=debug\n"); at != std::string::npos;
       at = s.find("#SBATCH --partition=debug\n", at + 1)) {
    ++partitions;
  }
  EXPECT_EQ(partitions, 2u) << "array and merge both in the partition";

  // The array script's exec line, as Slurm would run it for task 1.
  const size_t exec_at = s.find("exec ");
  ASSERT_NE(exec_at, std::string::npos);
  const std::string exec_line = s.substr(exec_at, s.find('\n', exec_at) - exec_at);
  EXPECT_EQ(run("SLURM_ARRAY_TASK_ID=1 bash -c '" + exec_line + "' 2>/dev/null"), 0) << exec_line;
  for (int i = 0; i < 7; ++i) {
    EXPECT_EQ(fs::exists(mc::row_file_path(out.string(), i)), i == 2 || i == 3) << "run " << i;  // [7/3, 14/3)
  }
  EXPECT_EQ(run(kMc + " --merge " + out.string() + " > /dev/null"), 1);
  const mc::CsvTable t = mc::read_csv((out / "runs.csv").string());
  ASSERT_EQ(t.rows.size(), 7u);
  int missing = 0;
  for (const auto& row : t.rows) missing += row[t.column("failures")].rfind("no row", 0) == 0;
  EXPECT_EQ(missing, 5);
  EXPECT_EQ(t.rows[2][t.column("passed")], "1");
  fs::remove_all(dir);
}

// Without matplotlib the campaign succeeds and its report says why there are no plots.
TEST(MonteCarloCampaign, ReportWithoutMatplotlib) {
  const fs::path dir = scratch("nompl");
  // A matplotlib package that cannot be imported, ahead of the real one on the path.
  fs::create_directories(dir / "py" / "matplotlib");
  std::ofstream(dir / "py" / "matplotlib" / "__init__.py") << "raise ImportError('hidden by the test')\n";
  EXPECT_EQ(run("PYTHONPATH=" + (dir / "py").string() + " " + kMc + " --scenario " + kConfig +
                "/hover.yaml --only 2 --out " + (dir / "c").string()),
            0);
  const std::string md = read_text(dir / "c" / "report.md");
  EXPECT_NE(md.find("plots not drawn: matplotlib is missing (hidden by the test)"), std::string::npos) << md;
  EXPECT_NE(md.find("Passed: 1 of 1"), std::string::npos) << md;
  EXPECT_TRUE(fs::exists(dir / "c" / "run-2" / "log.csv"));
  fs::remove_all(dir);
}

}  // namespace
