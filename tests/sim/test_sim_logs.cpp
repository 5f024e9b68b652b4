// Issue #10 section 6, with the real tricopter-sim binary: a run killed with
// SIGKILL half-way leaves a log.csv whose complete rows parse; SIGINT ends a run
// early with a partial summary; a failed acceptance is a non-zero exit status
// with the failures printed.
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace {

namespace fs = std::filesystem;

fs::path temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

// Starts tricopter-sim on the scenario with its output to out/, stdout+stderr to out/sim.txt.
pid_t start_sim(const std::string& scenario, const fs::path& out) {
  const std::string text = (out / "sim.txt").string();
  const pid_t pid = ::fork();
  if (pid == 0) {
    const std::string out_dir = (out / "run").string();
    std::freopen(text.c_str(), "w", stdout);
    ::dup2(::fileno(stdout), 2);
    ::execl(NMPC_TRICOPTER_SIM, NMPC_TRICOPTER_SIM, "--scenario", scenario.c_str(), "--out", out_dir.c_str(),
            "--no-plots", "--quiet", static_cast<char*>(nullptr));
    std::_Exit(127);
  }
  return pid;
}

std::string read(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Waits until the file has at least `lines` newline characters (the run is under way).
bool wait_for_lines(const fs::path& p, long lines, pid_t pid) {
  for (int i = 0; i < 6000; ++i) {
    const std::string t = read(p);
    if (std::count(t.begin(), t.end(), '\n') >= lines) return true;
    int status = 0;
    if (::waitpid(pid, &status, WNOHANG) == pid) return false;  // ended before
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return false;
}

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> cells;
  std::stringstream ss(line);
  std::string c;
  while (std::getline(ss, c, ',')) cells.push_back(c);
  return cells;
}

// Every complete row (ending in a newline) has the header's cells, each a number.
// Returns the number of complete rows.
long complete_rows_that_parse(const fs::path& csv) {
  const std::string t = read(csv);
  std::stringstream in(t.substr(0, t.rfind('\n') + 1));  // a torn last row is not a complete row
  std::string line;
  std::getline(in, line);
  const size_t columns = split(line).size();
  EXPECT_GT(columns, 80u);
  long rows = 0;
  while (std::getline(in, line)) {
    const std::vector<std::string> cells = split(line);
    EXPECT_EQ(cells.size(), columns) << "row " << rows + 2;
    for (const std::string& c : cells) {
      char* end = nullptr;
      std::strtod(c.c_str(), &end);
      EXPECT_TRUE(!c.empty() && *end == '\0') << "row " << rows + 2 << ": '" << c << "'";
    }
    ++rows;
  }
  return rows;
}

const std::string kSquare = std::string(NMPC_CONFIG_DIR) + "/square.yaml";

TEST(SimLogs, SigkillHalfWayLeavesCompleteRowsThatParse) {
  const fs::path dir = temp_dir("sim_kill");
  const pid_t pid = start_sim(kSquare, dir);
  ASSERT_TRUE(wait_for_lines(dir / "run" / "log.csv", 1500, pid)) << read(dir / "sim.txt");
  ASSERT_EQ(::kill(pid, SIGKILL), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFSIGNALED(status));
  const long rows = complete_rows_that_parse(dir / "run" / "log.csv");
  // Rows are flushed whole, one at a time: the file ends at a row's end (a buffered
  // stream would have cut a row where its buffer filled).
  const std::string text = read(dir / "run" / "log.csv");
  EXPECT_EQ(text.back(), '\n');
  EXPECT_GE(rows, 1499);
  EXPECT_LT(rows, 6001);  // killed half-way, not after the end
  EXPECT_FALSE(fs::exists(dir / "run" / "summary.json"));  // no half-written summary either
  fs::remove_all(dir);
}

TEST(SimLogs, SigintEndsTheRunWithAPartialSummary) {
  const fs::path dir = temp_dir("sim_int");
  const pid_t pid = start_sim(kSquare, dir);
  ASSERT_TRUE(wait_for_lines(dir / "run" / "log.csv", 1000, pid)) << read(dir / "sim.txt");
  ASSERT_EQ(::kill(pid, SIGINT), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status)) << read(dir / "sim.txt");
  EXPECT_EQ(WEXITSTATUS(status), 130) << read(dir / "sim.txt");
  const std::string summary = read(dir / "run" / "summary.json");
  EXPECT_NE(summary.find("\"partial\": true"), std::string::npos) << summary;
  EXPECT_NE(summary.find("\"passed\": false"), std::string::npos) << summary;
  const size_t at = summary.find("\"samples\": ");
  ASSERT_NE(at, std::string::npos);
  const long samples = std::strtol(summary.c_str() + at + 11, nullptr, 10);
  EXPECT_GE(samples, 999);
  EXPECT_LT(samples, 6001);
  // Every sample of the summary is in the log, complete.
  EXPECT_EQ(complete_rows_that_parse(dir / "run" / "log.csv"), samples);
  EXPECT_FALSE(fs::exists(dir / "run" / "summary.json.tmp"));
  EXPECT_NE(read(dir / "sim.txt").find("interrupted"), std::string::npos);
  fs::remove_all(dir);
}

TEST(SimLogs, FailedAcceptanceIsANonZeroExitWithTheFailures) {
  const fs::path dir = temp_dir("sim_accept");
  const fs::path scenario = dir / "strict.yaml";
  std::ofstream(scenario) << "name: strict\nmodel: " << NMPC_CONFIG_DIR
                          << "/tricopter.yaml\nduration_s: 3.0\nsample_s: 0.01\n"
                             "waypoints:\n  - {t_s: 0.0, position_m: [0.0, 0.0, 1.5]}\n"
                             "parameter_variation: {nominal_until_s: 100.0, period_s: 20.0, amplitude: 0.2}\n"
                             "noise: {seed: 3}\nplant: {rtol: 1.0e-8, atol: 1.0e-8}\n"
                             "acceptance: {max_tilt_rad: 1.0e-4}\n";
  const pid_t pid = start_sim(scenario.string(), dir);
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 3) << read(dir / "sim.txt");
  EXPECT_NE(read(dir / "sim.txt").find("acceptance failed: max tilt"), std::string::npos) << read(dir / "sim.txt");
  EXPECT_NE(read(dir / "run" / "summary.json").find("\"passed\": false"), std::string::npos);
  fs::remove_all(dir);
}

}  // namespace
