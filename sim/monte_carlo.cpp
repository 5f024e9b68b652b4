#include "sim/monte_carlo.hpp"

#include "sim/text_io.hpp"

#include "nmpc/sample_stats.hpp"

#include <yaml-cpp/yaml.h>

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>
#include <stdexcept>
#include <thread>

extern char** environ;

namespace nmpc::sim {
namespace {

namespace fs = std::filesystem;
using VD = VariantDistribution;

// splitmix64's output function: a bijection that mixes every input bit into
// every output bit, so consecutive counters give independent-looking words.
std::uint64_t mix64(std::uint64_t z) {
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

// The run's own stream: keyed by (seed, index) alone.
class DrawStream {
 public:
  DrawStream(std::uint64_t seed, int index)
      : state_(mix64(seed + 0x9e3779b97f4a7c15ULL) ^ mix64(0xd1b54a32d192ed03ULL * (static_cast<std::uint64_t>(index) + 1))) {}
  std::uint64_t next() {
    state_ += 0x9e3779b97f4a7c15ULL;
    return mix64(state_);
  }
  // Uniform on [lo, hi): the top 53 bits as a double in [0, 1).
  double uniform(double lo, double hi) { return lo + (hi - lo) * (static_cast<double>(next() >> 11) * 0x1.0p-53); }

 private:
  std::uint64_t state_;
};

std::string exact(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

std::string short_number(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.4g", v);
  return buf;
}

// A measured time [s] to 0.1 ms: the worker overhead (~10 ms) is a difference of two of them.
std::string seconds_text(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.4f", v);
  return buf;
}

std::string read_text(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path.string() + ": cannot open file");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::vector<std::string> header_names() {
  std::vector<std::string> h;
  for (const Cell& c : run_cells(RunRecord{})) h.push_back(c.column);
  return h;
}

void write_row_text(const std::string& campaign_dir, int index, const std::vector<std::string>& header,
                    const std::vector<std::string>& row) {
  fs::create_directories(fs::path(campaign_dir) / "rows");
  write_atomically(row_file_path(campaign_dir, index), csv_line(header) + csv_line(row));
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

double unix_now_s() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

std::string duration_text(double s) {
  char buf[32];
  if (s < 60) {
    std::snprintf(buf, sizeof buf, "%.0f s", s);
  } else {
    std::snprintf(buf, sizeof buf, "%dm%02ds", static_cast<int>(s) / 60, static_cast<int>(s) % 60);
  }
  return buf;
}

// The last non-empty line of a worker's output (what it said before it ended).
std::string last_line(const fs::path& path) {
  std::ifstream in(path);
  std::string line, last;
  while (std::getline(in, line)) {
    if (line.find_first_not_of(" \t\r") != std::string::npos) last = line;
  }
  if (last.size() > 300) last = last.substr(0, 300) + "...";
  return last;
}

}  // namespace

RunDraw draw_run(std::uint64_t campaign_seed, int index) {
  // The order of the draws is part of the format: a new quantity goes at the end.
  DrawStream g(campaign_seed, index);
  RunDraw d;
  d.index = index;
  d.noise_seed = g.next();
  d.initial_position_m[0] = g.uniform(-VD::kInitialPositionHalfWidth_m, VD::kInitialPositionHalfWidth_m);
  d.initial_position_m[1] = g.uniform(-VD::kInitialPositionHalfWidth_m, VD::kInitialPositionHalfWidth_m);
  d.variation_amplitude = g.uniform(VD::kVariationAmplitudeMin, VD::kVariationAmplitudeMax);
  d.variation_phase = g.uniform(0.0, 1.0);
  d.mass_factor = g.uniform(1.0 - VD::kMassFactorHalfWidth, 1.0 + VD::kMassFactorHalfWidth);
  d.inertia_factor = g.uniform(1.0 - VD::kInertiaFactorHalfWidth, 1.0 + VD::kInertiaFactorHalfWidth);
  d.arm_length_factor = g.uniform(1.0 - VD::kArmLengthFactorHalfWidth, 1.0 + VD::kArmLengthFactorHalfWidth);
  d.motor_lag_s = g.uniform(0.0, VD::kMotorLagMax_s);
  d.noise_scale = g.uniform(VD::kNoiseScaleMin, VD::kNoiseScaleMax);
  return d;
}

Scenario apply_draw(Scenario s, const RunDraw& d) {
  s.seed = d.noise_seed;
  s.initial_position_m = d.initial_position_m;
  s.variation_amplitude = d.variation_amplitude;
  s.variation_phase = d.variation_phase;
  s.plant_mismatch.mass_factor = d.mass_factor;
  s.plant_mismatch.inertia_factor = d.inertia_factor;
  s.plant_mismatch.arm_length_factor = d.arm_length_factor;
  s.plant_mismatch.motor_lag_s = d.motor_lag_s;
  s.noise_scale = d.noise_scale;
  return s;
}

RunRecord run_variant(const Scenario& base, std::uint64_t campaign_seed, int index, const std::string& log_dir) {
  RunRecord r;
  r.draw = draw_run(campaign_seed, index);
  const Scenario s = apply_draw(base, r.draw);
  RunOptions options;
  options.out_dir = log_dir;
  const auto t0 = std::chrono::steady_clock::now();
  r.summary = run_scenario(s, options);
  r.wall_run_s = seconds_since(t0);
  r.completed = true;
  r.passed = r.summary.passed;
  r.failures = r.summary.failures;
  return r;
}

std::vector<Cell> run_cells(const RunRecord& r) {
  std::vector<Cell> c;
  const auto add = [&](const std::string& name, ColumnKind kind, std::string text) {
    c.push_back({name, kind, std::move(text)});
  };
  const RunDraw& d = r.draw;
  add("index", ColumnKind::kDraw, std::to_string(d.index));
  add("noise_seed", ColumnKind::kDraw, std::to_string(d.noise_seed));
  add("x0_m", ColumnKind::kDraw, exact(d.initial_position_m[0]));
  add("y0_m", ColumnKind::kDraw, exact(d.initial_position_m[1]));
  add("variation_amplitude", ColumnKind::kDraw, exact(d.variation_amplitude));
  add("variation_phase", ColumnKind::kDraw, exact(d.variation_phase));
  add("mass_factor", ColumnKind::kDraw, exact(d.mass_factor));
  add("inertia_factor", ColumnKind::kDraw, exact(d.inertia_factor));
  add("arm_length_factor", ColumnKind::kDraw, exact(d.arm_length_factor));
  add("motor_lag_s", ColumnKind::kDraw, exact(d.motor_lag_s));
  add("noise_scale", ColumnKind::kDraw, exact(d.noise_scale));

  // Figures only for a run that completed: an empty cell is "no value", never a zero.
  const RunSummary& s = r.summary;
  const auto fig = [&](const std::string& name, double v) { add(name, ColumnKind::kFigure, r.completed ? exact(v) : ""); };
  const auto count = [&](const std::string& name, int v) {
    add(name, ColumnKind::kFigure, r.completed ? std::to_string(v) : "");
  };
  fig("rmse_x_m", s.rmse_position_m[0]);
  fig("rmse_y_m", s.rmse_position_m[1]);
  fig("rmse_z_m", s.rmse_position_m[2]);
  fig("rmse_phi_deg", s.rmse_attitude_deg[0]);
  fig("rmse_theta_deg", s.rmse_attitude_deg[1]);
  fig("rmse_psi_deg", s.rmse_attitude_deg[2]);
  fig("KF_error", s.KF_error_after_settle);
  fig("Ktau_error", s.Ktau_error_after_settle);
  fig("liftoff_time_s", s.liftoff_time_s);
  fig("min_altitude_m", s.min_altitude_after_liftoff_m);
  fig("max_tilt_rad", s.max_tilt_rad);
  fig("max_position_error_m", s.max_position_error_m);
  count("ground_contacts", s.ground_contacts_after_liftoff);
  count("actuator_saturated_samples", s.actuator_saturated_samples);
  count("nonfinite_samples", s.nonfinite_samples);
  count("bound_violations", s.bound_violations);
  count("solver_failures", s.solver_failures);
  count("qp_max_iterations", s.qp_max_iterations);
  count("measurements_missing", s.measurements_missing);
  count("safe_mode_entries", s.safe_mode_entries);
  // The fallbacks: samples that flew a solver's shifted previous plan.
  count("fallback_samples", s.health_samples[6] + s.health_samples[7]);
  static_assert(tricopter::kHealthHighFallback == 1u << 6 && tricopter::kHealthLowFallback == 1u << 7,
                "fallback_samples sums the H-NMPC and L-NMPC fallback bits");
  for (int b = 0; b < tricopter::kHealthBitCount; ++b) {
    count(std::string("health_") + tricopter::health_bit_name(b), s.health_samples[b]);
  }

  add("completed", ColumnKind::kOutcome, r.completed ? "1" : "0");
  add("passed", ColumnKind::kOutcome, r.passed ? "1" : "0");
  std::string reasons;
  for (const std::string& f : r.failures) reasons += (reasons.empty() ? "" : "; ") + f;
  std::replace(reasons.begin(), reasons.end(), '\n', ' ');
  add("failures", ColumnKind::kOutcome, reasons);
  add("wall_run_s", ColumnKind::kTiming, r.wall_run_s >= 0 ? seconds_text(r.wall_run_s) : "");
  add("wall_process_s", ColumnKind::kTiming, r.wall_process_s >= 0 ? seconds_text(r.wall_process_s) : "");
  return c;
}

int CsvTable::column(const std::string& name) const {
  const auto it = std::find(header.begin(), header.end(), name);
  if (it == header.end()) throw std::runtime_error("no column '" + name + "'");
  return static_cast<int>(it - header.begin());
}

std::string csv_line(const std::vector<std::string>& fields) {
  std::string line;
  for (size_t i = 0; i < fields.size(); ++i) {
    const std::string& f = fields[i];
    if (i) line += ',';
    if (f.find_first_of(",\"\n\r") == std::string::npos) {
      line += f;
    } else {
      line += '"';
      for (char ch : f) line += ch == '"' ? std::string("\"\"") : std::string(1, ch);
      line += '"';
    }
  }
  return line + "\n";
}

namespace {

std::vector<std::string> split_csv_line(const std::string& line) {
  std::vector<std::string> fields(1);
  bool quoted = false;
  for (size_t i = 0; i < line.size(); ++i) {
    const char ch = line[i];
    if (quoted) {
      if (ch == '"' && i + 1 < line.size() && line[i + 1] == '"') {
        fields.back() += '"';
        ++i;
      } else if (ch == '"') {
        quoted = false;
      } else {
        fields.back() += ch;
      }
    } else if (ch == '"') {
      quoted = true;
    } else if (ch == ',') {
      fields.emplace_back();
    } else if (ch != '\r') {
      fields.back() += ch;
    }
  }
  return fields;
}

}  // namespace

CsvTable read_csv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open file");
  CsvTable t;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty()) continue;
    std::vector<std::string> f = split_csv_line(line);
    if (t.header.empty()) {
      t.header = std::move(f);
    } else if (f.size() != t.header.size()) {
      throw std::runtime_error(path + ":" + std::to_string(line_no) + ": " + std::to_string(f.size()) +
                               " fields, the header has " + std::to_string(t.header.size()));
    } else {
      t.rows.push_back(std::move(f));
    }
  }
  if (t.header.empty()) throw std::runtime_error(path + ": empty file");
  return t;
}

std::string row_file_path(const std::string& campaign_dir, int index) {
  char name[32];
  std::snprintf(name, sizeof name, "%06d.csv", index);
  return (fs::path(campaign_dir) / "rows" / name).string();
}

void write_row_file(const std::string& campaign_dir, const RunRecord& record) {
  std::vector<std::string> header, row;
  for (const Cell& c : run_cells(record)) {
    header.push_back(c.column);
    row.push_back(c.text);
  }
  write_row_text(campaign_dir, record.draw.index, header, row);
}

Percentiles percentiles(std::vector<double> v) {
  Percentiles p;
  p.n = static_cast<int>(v.size());
  if (v.empty()) return p;
  std::sort(v.begin(), v.end());
  p.p5 = nmpc::quantile(v, 0.05);
  p.p50 = nmpc::quantile(v, 0.5);
  p.p95 = nmpc::quantile(v, 0.95);
  p.max = v.back();
  return p;
}

void write_campaign_spec(const std::string& campaign_dir, const CampaignSpec& spec) {
  fs::create_directories(campaign_dir);
  std::ostringstream o;
  o << "{\n  \"scenario\": " << json_string(spec.scenario_path) << ",\n  \"seed\": " << spec.seed
    << ",\n  \"runs\": " << spec.runs << ",\n  \"only\": " << spec.only
    << ",\n  \"executable\": " << json_string(spec.executable)
    << ",\n  \"command_line\": " << json_string(spec.command_line) << ",\n  \"started_unix_s\": "
    << exact(spec.started_unix_s) << "\n}\n";
  write_atomically(fs::path(campaign_dir) / "campaign.json", o.str());
}

CampaignSpec read_campaign_spec(const std::string& campaign_dir) {
  const std::string path = (fs::path(campaign_dir) / "campaign.json").string();
  try {
    const YAML::Node n = YAML::Load(read_text(path));  // JSON is YAML
    CampaignSpec s;
    s.scenario_path = n["scenario"].as<std::string>();
    s.seed = n["seed"].as<std::uint64_t>();
    s.runs = n["runs"].as<int>();
    s.only = n["only"].as<int>();
    s.executable = n["executable"].as<std::string>();
    s.command_line = n["command_line"].as<std::string>();
    s.started_unix_s = n["started_unix_s"].as<double>();
    if (s.runs < 0 || (s.only < 0 && s.runs == 0)) throw std::runtime_error("no runs");
    return s;
  } catch (const std::runtime_error& e) {  // YAML::Exception is one
    throw std::runtime_error(path + ": not a campaign description (" + e.what() + ")");
  }
}

std::vector<int> campaign_indices(const CampaignSpec& spec) {
  if (spec.only >= 0) return {spec.only};
  std::vector<int> v(spec.runs);
  for (int i = 0; i < spec.runs; ++i) v[i] = i;
  return v;
}

std::vector<int> slice_indices(int runs, int slice, int tasks) {
  // Slice k is [k N / T, (k + 1) N / T): sizes differ by one at most.
  const long begin = static_cast<long>(slice) * runs / tasks, end = static_cast<long>(slice + 1) * runs / tasks;
  std::vector<int> v;
  for (long i = begin; i < end; ++i) v.push_back(static_cast<int>(i));
  return v;
}

int run_slice(const CampaignSpec& spec, const std::string& campaign_dir, const std::vector<int>& indices,
              const SliceOptions& options) {
  fs::create_directories(fs::path(campaign_dir) / "rows");
  struct Worker {
    int index;
    std::chrono::steady_clock::time_point start;
    bool timed_out = false;
  };
  std::map<pid_t, Worker> active;
  const auto t0 = std::chrono::steady_clock::now();
  const std::string seed = std::to_string(spec.seed);
  size_t next = 0;
  int done = 0, passed = 0;

  const auto start_worker = [&](int index) {
    const std::string log = fs::path(row_file_path(campaign_dir, index)).replace_extension(".log").string();
    const std::string k = std::to_string(index);
    std::vector<std::string> args = {options.executable, "--run-one", k, "--scenario", spec.scenario_path,
                                     "--seed", seed, "--out", campaign_dir};
    if (options.log_runs) args.push_back("--log-runs");
    std::vector<char*> argv;
    for (std::string& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
    pid_t pid = 0;
    const int err = posix_spawn(&pid, options.executable.c_str(), &actions, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    if (err != 0) throw std::runtime_error("cannot start " + options.executable + ": " + std::strerror(err));
    active[pid] = Worker{index, std::chrono::steady_clock::now()};
  };

  // What a worker left: its row (with the process's wall time added), or a failed row saying why.
  const auto finish_worker = [&](const Worker& w, int status) {
    const double wall = seconds_since(w.start);
    const std::string row_path = row_file_path(campaign_dir, w.index);
    const fs::path log = fs::path(row_path).replace_extension(".log");
    std::string reason;
    if (w.timed_out) {
      reason = "timed out after " + short_number(options.run_timeout_s) + " s (killed)";
    } else if (WIFSIGNALED(status)) {
      reason = "worker killed by signal " + std::to_string(WTERMSIG(status)) + " (" + strsignal(WTERMSIG(status)) + ")";
    } else if (WIFEXITED(status) && WEXITSTATUS(status) != 0) {
      reason = "worker exited with status " + std::to_string(WEXITSTATUS(status));
    } else if (!fs::exists(row_path)) {
      reason = "worker exited without writing its row";
    }
    bool ok = false;
    if (reason.empty()) {
      CsvTable t = read_csv(row_path);
      if (t.rows.size() != 1) throw std::runtime_error(row_path + ": expected one row");
      t.rows[0][t.column("wall_process_s")] = seconds_text(wall);
      write_row_text(campaign_dir, w.index, t.header, t.rows[0]);
      ok = t.rows[0][t.column("passed")] == "1";
      fs::remove(log);
    } else {
      const std::string said = last_line(log);
      if (!said.empty()) reason += ": " + said;
      RunRecord r;
      r.draw = draw_run(spec.seed, w.index);
      r.failures = {reason};
      r.wall_process_s = wall;
      fs::remove(row_path);  // a half-written or stale row of this index
      write_row_file(campaign_dir, r);
    }
    ++done;
    passed += ok ? 1 : 0;
    if (options.progress) {
      const double elapsed = seconds_since(t0);
      const double eta = elapsed / done * (static_cast<double>(indices.size()) - done);
      std::fprintf(stderr, "tricopter-mc: %d/%zu runs done, %d passed, %d failed, elapsed %s, ETA %s%s%s\n", done,
                   indices.size(), passed, done - passed, duration_text(elapsed).c_str(), duration_text(eta).c_str(),
                   ok ? "" : " -- failed run ", ok ? "" : std::to_string(w.index).c_str());
    }
  };

  const int jobs = std::max(1, options.jobs);
  while (next < indices.size() || !active.empty()) {
    while (static_cast<int>(active.size()) < jobs && next < indices.size()) start_worker(indices[next++]);
    int status = 0;
    const pid_t pid = ::waitpid(-1, &status, WNOHANG);
    if (pid > 0) {
      const auto it = active.find(pid);
      if (it == active.end()) continue;  // not one of ours
      const Worker w = it->second;
      active.erase(it);
      finish_worker(w, status);
      continue;
    }
    if (pid < 0 && errno != EINTR) throw std::runtime_error(std::string("waitpid: ") + std::strerror(errno));
    if (options.run_timeout_s > 0) {
      for (auto& [p, w] : active) {
        if (!w.timed_out && seconds_since(w.start) > options.run_timeout_s) {
          w.timed_out = true;
          ::kill(p, SIGKILL);
        }
      }
    }
    // Polling (2 ms) instead of a blocking wait, so that time-outs need no
    // signal handler; it costs nothing next to a run of seconds.
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return passed;
}

namespace {

struct FigureRow {
  std::string name;
  Percentiles p;
};

// `python3 script DIR`: the PNG names it printed, or why there are none.
std::string draw_plots(const std::string& python3, const std::string& script, const std::string& dir,
                       std::vector<std::string>* pngs) {
  const std::string cmd = shell_quote(python3) + " " + shell_quote(script) + " " + shell_quote(dir);  // its stderr: ours
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return "plots not drawn: cannot run " + python3;
  std::string out;
  char buf[512];
  while (std::fgets(buf, sizeof buf, p)) out += buf;
  const int status = ::pclose(p);
  std::vector<std::string> lines;
  std::stringstream ss(out);
  for (std::string l; std::getline(ss, l);) {
    if (!l.empty()) lines.push_back(l);
  }
  const int rc = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  if (rc == 0) {
    for (const std::string& l : lines) {
      if (l.size() > 4 && l.compare(l.size() - 4, 4, ".png") == 0) pngs->push_back(l);
    }
    return "";
  }
  // mc_report.py exits 3 when matplotlib cannot be imported.
  const std::string said = lines.empty() ? "" : lines.back();
  if (rc == 3) return "plots not drawn: " + said;
  return "plots not drawn: " + script + " failed (status " + std::to_string(rc) + "): " + said;
}

}  // namespace

CampaignReport merge_campaign(const std::string& campaign_dir, const std::string& python3,
                              const std::string& plot_script) {
  const CampaignSpec spec = read_campaign_spec(campaign_dir);
  const std::vector<int> indices = campaign_indices(spec);
  const std::vector<std::string> header = header_names();
  const std::vector<Cell> layout = run_cells(RunRecord{});

  CsvTable table;
  table.header = header;
  for (int index : indices) {
    const std::string path = row_file_path(campaign_dir, index);
    RunRecord drawn;
    drawn.draw = draw_run(spec.seed, index);
    const std::vector<Cell> expected = run_cells(drawn);
    if (!fs::exists(path)) {
      RunRecord r;
      r.draw = draw_run(spec.seed, index);
      r.failures = {"no row: the run never finished (its task or worker was killed?)"};
      std::vector<std::string> row;
      for (const Cell& c : run_cells(r)) row.push_back(c.text);
      table.rows.push_back(row);
      continue;
    }
    const CsvTable t = read_csv(path);
    if (t.header != header) throw std::runtime_error(path + ": columns differ from this tricopter-mc's");
    if (t.rows.size() != 1) throw std::runtime_error(path + ": expected one row");
    for (size_t i = 0; i < layout.size(); ++i) {
      if (layout[i].kind == ColumnKind::kDraw && t.rows[0][i] != expected[i].text) {
        throw std::runtime_error(path + ": " + header[i] + " is " + t.rows[0][i] + ", campaign seed " +
                                 std::to_string(spec.seed) + " draws " + expected[i].text +
                                 ": a row of another campaign");
      }
    }
    table.rows.push_back(t.rows[0]);
  }
  std::string csv;
  csv += csv_line(table.header);
  for (const auto& row : table.rows) csv += csv_line(row);
  write_atomically(fs::path(campaign_dir) / "runs.csv", csv);

  CampaignReport rep;
  rep.runs = static_cast<int>(indices.size());
  const int c_completed = table.column("completed"), c_passed = table.column("passed"),
            c_failures = table.column("failures");
  const int c_x = table.column("rmse_x_m"), c_y = table.column("rmse_y_m"), c_z = table.column("rmse_z_m");
  const int c_wall_run = table.column("wall_run_s"), c_wall_process = table.column("wall_process_s");
  std::vector<std::pair<int, std::string>> failed;  // index, reasons
  double worst_key = -1.0;
  for (const auto& row : table.rows) {
    const int index = std::stoi(row[0]);
    const bool completed = row[c_completed] == "1", passed = row[c_passed] == "1";
    rep.completed += completed;
    rep.passed += passed;
    if (!passed) failed.push_back({index, row[c_failures].empty() ? "(no reason given)" : row[c_failures]});
    // Worst: any failed run beats any passed one (a run that did not complete
    // most of all), then the largest position RMSE norm.
    double key = 0.0;
    if (completed) {
      const double x = std::stod(row[c_x]), y = std::stod(row[c_y]), z = std::stod(row[c_z]);
      key = std::sqrt(x * x + y * y + z * z);
      key = key / (1.0 + key);  // in [0, 1): leaves room above for failures
    }
    if (!passed) key += completed ? 1.0 : 2.0;
    if (key > worst_key) {
      worst_key = key;
      rep.worst_index = index;
    }
  }

  std::vector<FigureRow> figures;
  for (size_t i = 0; i < layout.size(); ++i) {
    if (layout[i].kind != ColumnKind::kFigure) continue;
    std::vector<double> v;
    for (const auto& row : table.rows) {
      if (!row[i].empty()) v.push_back(std::stod(row[i]));
    }
    figures.push_back({header[i], percentiles(v)});
  }
  std::vector<double> wall_run, wall_process, overhead;
  for (const auto& row : table.rows) {
    if (!row[c_wall_run].empty()) wall_run.push_back(std::stod(row[c_wall_run]));
    if (!row[c_wall_process].empty()) wall_process.push_back(std::stod(row[c_wall_process]));
    if (!row[c_wall_run].empty() && !row[c_wall_process].empty()) {
      overhead.push_back(std::stod(row[c_wall_process]) - std::stod(row[c_wall_run]));
    }
  }
  const Percentiles p_run = percentiles(wall_run), p_process = percentiles(wall_process),
                    p_overhead = percentiles(overhead);
  double cpu_s = 0.0;
  for (double w : wall_process) cpu_s += w;

  const std::string replay_dir = (fs::path(campaign_dir) / ("replay-" + std::to_string(rep.worst_index))).string();
  rep.replay_command = shell_quote(spec.executable) + " --scenario " + shell_quote(spec.scenario_path) + " --seed " +
                       std::to_string(spec.seed) + " --only " + std::to_string(rep.worst_index) + " --out " +
                       shell_quote(replay_dir);

  std::vector<std::string> pngs;
  rep.plots_note = draw_plots(python3, plot_script, campaign_dir, &pngs);
  const double campaign_wall_s = unix_now_s() - spec.started_unix_s;  // plots included

  // report.json: the figures for programs (the Slurm test compares them).
  // Figures at full precision (compared between campaigns); measured times as measured (4 digits).
  const auto json_p = [](const Percentiles& p, bool measured = false) {
    const auto num = measured ? short_number : exact;
    return "{\"p5\": " + num(p.p5) + ", \"p50\": " + num(p.p50) + ", \"p95\": " + num(p.p95) +
           ", \"max\": " + num(p.max) + ", \"n\": " + std::to_string(p.n) + "}";
  };
  std::ostringstream j;
  j << "{\n  \"scenario\": " << json_string(spec.scenario_path) << ",\n  \"seed\": " << spec.seed
    << ",\n  \"runs\": " << rep.runs << ",\n  \"completed\": " << rep.completed << ",\n  \"passed\": " << rep.passed
    << ",\n  \"pass_rate\": " << exact(rep.runs ? static_cast<double>(rep.passed) / rep.runs : 0.0)
    << ",\n  \"failed_runs\": [";
  for (size_t i = 0; i < failed.size(); ++i) {
    j << (i ? ", " : "") << "{\"index\": " << failed[i].first << ", \"failures\": " << json_string(failed[i].second)
      << "}";
  }
  j << "],\n  \"figures\": {";
  for (size_t i = 0; i < figures.size(); ++i) {
    j << (i ? "," : "") << "\n    " << json_string(figures[i].name) << ": " << json_p(figures[i].p);
  }
  j << "\n  },\n  \"worst_run\": {\"index\": " << rep.worst_index
    << ", \"replay_command\": " << json_string(rep.replay_command) << "},\n  \"timing_s\": {\"campaign_wall\": "
    << short_number(campaign_wall_s) << ", \"workers_total\": " << short_number(cpu_s)
    << ", \"run\": " << json_p(p_run, true) << ", \"worker_process\": " << json_p(p_process, true)
    << ", \"worker_overhead\": " << json_p(p_overhead, true)
    << "},\n  \"plots\": [";
  for (size_t i = 0; i < pngs.size(); ++i) j << (i ? ", " : "") << json_string(pngs[i]);
  j << "],\n  \"plots_note\": " << json_string(rep.plots_note) << "\n}\n";
  write_atomically(fs::path(campaign_dir) / "report.json", j.str());

  // report.md: the same for people.
  std::ostringstream m;
  const auto pct = [](int a, int b) { return b ? short_number(100.0 * a / b) : std::string("0"); };
  m << "# Monte Carlo campaign\n\n"
    << "- scenario: `" << spec.scenario_path << "`\n"
    << "- campaign seed: " << spec.seed << (spec.only >= 0 ? ", run " + std::to_string(spec.only) + " alone" : "")
    << "\n- command: `" << spec.command_line << "`\n\n"
    << "**Passed: " << rep.passed << " of " << rep.runs << " runs (" << pct(rep.passed, rep.runs) << " %)**; "
    << rep.completed << " completed (the others threw, crashed, were killed or timed out).\n\n";
  if (!failed.empty()) {
    m << "## Failed runs\n\n| run | why |\n|---|---|\n";
    for (const auto& [index, why] : failed) m << "| " << index << " | " << why << " |\n";
    m << "\n";
  }
  m << "## Figures over the " << rep.completed << " completed runs\n\n"
    << "Nearest-rank percentiles; definitions as in summary.json (RMSE over the whole run, attitude over the airborne "
       "samples, parameter errors more than 2 s after each change).\n\n"
    << "| figure | p5 | p50 | p95 | max |\n|---|---|---|---|---|\n";
  for (const FigureRow& f : figures) {
    m << "| " << f.name << " | " << short_number(f.p.p5) << " | " << short_number(f.p.p50) << " | "
      << short_number(f.p.p95) << " | " << short_number(f.p.max) << " |\n";
  }
  m << "\n## Worst run\n\nRun " << rep.worst_index
    << " (failed runs first, then the largest norm of the position RMSE). It replays alone, exactly, with\n\n```sh\n"
    << rep.replay_command << "\n```\n\n(its log.csv and summary.json then in `" << replay_dir << "/run-"
    << rep.worst_index << "/`).\n\n";
  m << "## Variants\n\nEach run's values are drawn from the campaign seed and the run index alone, independent and "
       "uniform:\n\n| quantity | range |\n|---|---|\n"
    << "| initial position x0, y0 | +-" << VD::kInitialPositionHalfWidth_m << " m |\n"
    << "| K_F/K_tau variation amplitude | " << VD::kVariationAmplitudeMin << " .. " << VD::kVariationAmplitudeMax
    << " |\n| variation phase | 0 .. 1 of the period |\n"
    << "| mass | x (1 +- " << VD::kMassFactorHalfWidth << ") |\n"
    << "| inertia | x (1 +- " << VD::kInertiaFactorHalfWidth << ") |\n"
    << "| arm lengths | x (1 +- " << VD::kArmLengthFactorHalfWidth << ") |\n"
    << "| motor lag | 0 .. " << VD::kMotorLagMax_s * 1e3 << " ms |\n"
    << "| measurement noise | x " << VD::kNoiseScaleMin << " .. " << VD::kNoiseScaleMax << " |\n"
    << "| noise seed | 64-bit word |\n\n";
  m << "## Time\n\n"
    << "- campaign: " << short_number(campaign_wall_s) << " s from its start (or submission) to this report; "
    << short_number(cpu_s) << " s of worker processes in all\n"
    << "- one run (run_scenario in the worker) [s]: p50 " << short_number(p_run.p50) << ", p95 "
    << short_number(p_run.p95) << ", max " << short_number(p_run.max) << "\n"
    << "- worker overhead (process wall time minus the run: start, loading, writing the row) [s]: p50 "
    << short_number(p_overhead.p50) << ", p95 " << short_number(p_overhead.p95) << ", max "
    << short_number(p_overhead.max) << "\n\n";
  m << "## Plots\n\n";
  if (pngs.empty()) {
    m << rep.plots_note << "\n";
  } else {
    for (const std::string& png : pngs) m << "![" << png << "](" << png << ")\n";
  }
  write_atomically(fs::path(campaign_dir) / "report.md", m.str());
  return rep;
}

std::string shell_quote(const std::string& s) {
  if (!s.empty() && s.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-./=:+,@%") ==
                        std::string::npos) {
    return s;
  }
  std::string o = "'";
  for (char c : s) o += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return o + "'";
}

SlurmScripts slurm_scripts(const CampaignSpec& spec, const std::string& campaign_dir, const SlurmOptions& options) {
  if (options.tasks < 1 || options.tasks > spec.runs) {
    throw std::runtime_error("--slurm-tasks must be between 1 and the number of runs");
  }
  // #SBATCH lines are not shell words: a path with white space cannot be quoted there.
  if (campaign_dir.find_first_of(" \t\n'\"") != std::string::npos) {
    throw std::runtime_error("Slurm: the campaign folder's path must not contain white space or quotes: " + campaign_dir);
  }
  const fs::path slurm_dir = fs::path(campaign_dir) / "slurm";
  const std::string partition = options.partition.empty() ? "" : "#SBATCH --partition=" + options.partition + "\n";
  SlurmScripts s;
  std::ostringstream a;
  a << "#!/bin/bash\n"
    << "# tricopter-mc campaign " << campaign_dir << ": array task k flies slice k of " << options.tasks << " of the "
    << spec.runs << " runs\n# (runs [k*" << spec.runs << "/" << options.tasks << ", (k+1)*" << spec.runs << "/"
    << options.tasks << ")), writing rows/NNNNNN.csv there.\n"
    << "#SBATCH --job-name=tricopter-mc\n"
    << "#SBATCH --array=0-" << options.tasks - 1 << "\n"
    << "#SBATCH --ntasks=1\n#SBATCH --cpus-per-task=1\n"
    << "#SBATCH --output=" << (slurm_dir / "task-%A_%a.out").string() << "\n"
    << partition << "exec " << shell_quote(spec.executable) << " --scenario " << shell_quote(spec.scenario_path)
    << " --seed " << spec.seed << " --runs " << spec.runs << " --out " << shell_quote(campaign_dir)
    << " --slice \"$SLURM_ARRAY_TASK_ID\" --slurm-tasks " << options.tasks << " --jobs 1"
    << (options.run_timeout_s > 0 ? " --run-timeout " + short_number(options.run_timeout_s) : "")
    << (options.log_runs ? " --log-runs" : "") << "\n";
  s.array_script = a.str();
  std::ostringstream g;
  g << "#!/bin/bash\n"
    << "# tricopter-mc campaign " << campaign_dir << ": runs.csv and the report from the array's rows.\n"
    << "#SBATCH --job-name=tricopter-mc-merge\n"
    << "#SBATCH --ntasks=1\n#SBATCH --cpus-per-task=1\n"
    << "#SBATCH --output=" << (slurm_dir / "merge-%j.out").string() << "\n"
    << partition << "exec " << shell_quote(spec.executable) << " --merge " << shell_quote(campaign_dir) << "\n";
  s.merge_script = g.str();
  s.array_submit = "sbatch --parsable " + (slurm_dir / "array.sh").string();
  s.merge_submit = "sbatch --parsable --dependency=afterok:$ARRAY_JOB_ID --kill-on-invalid-dep=yes " +
                   (slurm_dir / "merge.sh").string();
  return s;
}

namespace {

// Runs `cmd` (a shell command line); its job id, from sbatch --parsable's "ID[;CLUSTER]".
std::string sbatch(const std::string& cmd) {
  FILE* p = ::popen((cmd + " 2>&1").c_str(), "r");
  if (!p) throw std::runtime_error("cannot run " + cmd);
  std::string out;
  char buf[512];
  while (std::fgets(buf, sizeof buf, p)) out += buf;
  const int status = ::pclose(p);
  while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
  const std::string id = out.substr(0, out.find(';'));
  if (status != 0 || id.empty() || id.find_first_not_of("0123456789") != std::string::npos) {
    throw std::runtime_error("`" + cmd + "` failed: " + out);
  }
  return id;
}

}  // namespace

std::pair<std::string, std::string> submit_slurm(const CampaignSpec& spec, const std::string& campaign_dir,
                                                 const SlurmOptions& options) {
  const SlurmScripts s = slurm_scripts(spec, campaign_dir, options);
  const fs::path slurm_dir = fs::path(campaign_dir) / "slurm";
  fs::create_directories(slurm_dir);
  write_atomically(slurm_dir / "array.sh", s.array_script);
  write_atomically(slurm_dir / "merge.sh", s.merge_script);
  const std::string array_id = sbatch(s.array_submit);
  std::string merge_cmd = s.merge_submit;
  merge_cmd.replace(merge_cmd.find("$ARRAY_JOB_ID"), std::strlen("$ARRAY_JOB_ID"), array_id);
  const std::string merge_id = sbatch(merge_cmd);
  return {array_id, merge_id};
}

}  // namespace nmpc::sim
