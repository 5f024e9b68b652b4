// nmpc-codegen as a user runs it: deterministic output, and every malformed
// input refused with a message naming the file and line, a non-zero exit, and
// an earlier output left untouched; the output written as a set (all files or
// none, codegen/output_set.hpp), also when the generator fails or dies midway.
#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <fcntl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

namespace fs = std::filesystem;

namespace {

struct CodegenRun {
  int exit_code;
  std::string out;  // stdout and stderr
};

std::string read(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

void write(const fs::path& p, const std::string& text) { std::ofstream(p, std::ios::binary) << text; }

CodegenRun run_codegen(const std::string& args) {
  const fs::path log = fs::temp_directory_path() / ("codegen_log_" + std::to_string(::getpid()));
  const std::string cmd = std::string(NMPC_CODEGEN_EXE) + " " + args + " > " + log.string() + " 2>&1";
  const int status = std::system(cmd.c_str());
  CodegenRun r{WIFEXITED(status) ? WEXITSTATUS(status) : -1, read(log)};
  fs::remove(log);
  return r;
}

// Runs the generator with every file it writes limited to `max_file_bytes`
// (RLIMIT_FSIZE): the write that passes the limit fails with EFBIG where
// SIGXFSZ is ignored, or the kernel kills the generator with SIGXFSZ where
// `die` asks for the default action. exit_code: the exit status, or -signal.
CodegenRun run_codegen_file_limited(const std::vector<std::string>& args, rlim_t max_file_bytes, bool die) {
  const fs::path log = fs::temp_directory_path() / ("codegen_log_" + std::to_string(::getpid()));
  const pid_t child = ::fork();
  if (child == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    const rlimit no_core{0, 0}, limit{max_file_bytes, max_file_bytes};
    ::setrlimit(RLIMIT_CORE, &no_core);
    ::setrlimit(RLIMIT_FSIZE, &limit);
    std::signal(SIGXFSZ, die ? SIG_DFL : SIG_IGN);
    std::vector<char*> argv{const_cast<char*>(NMPC_CODEGEN_EXE)};
    for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    ::execv(NMPC_CODEGEN_EXE, argv.data());
    ::_exit(127);
  }
  int status = 0;
  ::waitpid(child, &status, 0);
  CodegenRun r{WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status), read(log)};
  fs::remove(log);
  return r;
}

std::set<std::string> names_in(const fs::path& dir) {
  std::set<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.insert(e.path().filename().string());
  return names;
}

std::string config(const char* problem) { return std::string(NMPC_CONFIG_DIR) + "/" + problem + ".yaml"; }

class CodegenCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("codegen_test_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    write(dir_ / "model.yaml", "name: toy\nconstants:\n  k: {value: 2.0, unit: 1/s}\n  m: 3.0\n");
  }
  void TearDown() override { fs::remove_all(dir_); }

  // A valid one-state problem; each bad-input case edits one line of it.
  static std::string base() {
    return "name: toy\n"                                   // 1
           "kind: controller\n"                            // 2
           "model: model.yaml\n"                           // 3
           "states:\n"                                     // 4
           "  - {name: a, unit: m}\n"                      // 5
           "controls:\n"                                   // 6
           "  - {name: b, unit: N, min: -m, max: m}\n"     // 7
           "dynamics:\n"                                   // 8
           "  a: -k*a + b/m\n"                             // 9
           "cost:\n"                                       // 10
           "  stage:\n"                                    // 11
           "    outputs: [a, b]\n"                         // 12
           "    weights: [1, 0.5*k]\n"                     // 13
           "  terminal: {outputs: [a], weights: [2]}\n"    // 14
           "horizon: {N: 10, interval_s: 0.01}\n"          // 15
           "integrator: {method: rk4, steps: 2}\n";        // 16
  }

  static std::string replace(std::string text, const std::string& from, const std::string& to) {
    const size_t at = text.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    return text.replace(at, from.size(), to);
  }

  // Runs the generator on `ocp` into an output folder that already holds a
  // good generation, and checks that it is refused with `message` at `line`.
  void expect_refused(const std::string& ocp, const std::string& message, int line) {
    const fs::path out = dir_ / "out";
    write(dir_ / "good.yaml", base());
    ASSERT_EQ(run_codegen((dir_ / "good.yaml").string() + " -o " + out.string()).exit_code, 0);
    const std::string before = read(out / "toy_model.cpp");

    write(dir_ / "bad.yaml", ocp);
    const CodegenRun r = run_codegen((dir_ / "bad.yaml").string() + " -o " + out.string());
    EXPECT_EQ(r.exit_code, 1) << r.out;
    const std::string where = (dir_ / "bad.yaml").string() + (line > 0 ? ":" + std::to_string(line) + ":" : ":");
    EXPECT_NE(r.out.find(where), std::string::npos) << "expected '" << where << "' in:\n" << r.out;
    EXPECT_NE(r.out.find(message), std::string::npos) << "expected '" << message << "' in:\n" << r.out;
    EXPECT_EQ(r.out.find("internal error"), std::string::npos) << r.out;
    EXPECT_EQ(read(out / "toy_model.cpp"), before);
    int files = 0;
    for (const auto& e : fs::directory_iterator(out)) {
      (void)e;
      ++files;
    }
    EXPECT_EQ(files, 4) << "left a temporary behind";
  }

  // The output folder's siblings that are not the test's own files (model.yaml
  // and the *.yaml it wrote): the folder itself and what the generator keeps
  // next to it.
  std::set<std::string> generator_entries() const {
    std::set<std::string> names;
    for (const std::string& n : names_in(dir_)) {
      if (n != "model.yaml" && n.find(".yaml") == std::string::npos) names.insert(n);
    }
    return names;
  }

  // A file size limit between the sizes of h_nmpc_model.hpp and
  // h_nmpc_model.cpp, the first two files of h_nmpc's set: generating h_nmpc
  // under it writes one file of the set and fails at the next.
  rlim_t mid_set_limit() const {
    const fs::path sizes = dir_ / "sizes";
    EXPECT_EQ(run_codegen(config("h_nmpc") + " -o " + (sizes / "out").string()).exit_code, 0);
    const auto hpp = fs::file_size(sizes / "out" / "h_nmpc_model.hpp");
    const auto cpp = fs::file_size(sizes / "out" / "h_nmpc_model.cpp");
    EXPECT_LT(hpp + 1000, cpp) << "the tests need a first file well below the second";
    fs::remove_all(sizes);
    return (hpp + cpp) / 2;
  }

  // The contents of every file of the set in `out`, by name.
  static std::map<std::string, std::string> contents(const fs::path& out) {
    std::map<std::string, std::string> files;
    for (const std::string& n : names_in(out)) files[n] = read(out / n);
    return files;
  }

  fs::path dir_;
};

TEST_F(CodegenCli, ValidToyProblemGenerates) {
  write(dir_ / "toy.yaml", base());
  const CodegenRun r = run_codegen((dir_ / "toy.yaml").string() + " -o " + (dir_ / "out").string());
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const std::string src = read(dir_ / "out" / "toy_model.cpp");
  EXPECT_NE(src.find("out_f[0] = "), std::string::npos);
  const std::string hdr = read(dir_ / "out" / "toy_model.hpp");
  EXPECT_NE(hdr.find("kControlMin = {{-3.0}}"), std::string::npos) << hdr;
  EXPECT_NE(hdr.find("kStageWeight = {{1.0, 1.0}}"), std::string::npos) << hdr;
}

TEST_F(CodegenCli, QpBudgetsReachTheModel) {
  const std::string hdr_default = [&] {
    write(dir_ / "toy.yaml", base());
    EXPECT_EQ(run_codegen((dir_ / "toy.yaml").string() + " -o " + (dir_ / "out").string()).exit_code, 0);
    return read(dir_ / "out" / "toy_model.hpp");
  }();
  EXPECT_NE(hdr_default.find("kQpMaxIterations = 30;"), std::string::npos) << hdr_default;
  EXPECT_NE(hdr_default.find("kQpRepairIterations = 8;"), std::string::npos);
  write(dir_ / "toy.yaml", base() + "qp: {max_iterations: 12, repair_iterations: 0, polish_iterations: 3}\n");
  const CodegenRun r = run_codegen((dir_ / "toy.yaml").string() + " -o " + (dir_ / "out").string());
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const std::string hdr = read(dir_ / "out" / "toy_model.hpp");
  EXPECT_NE(hdr.find("kQpMaxIterations = 12;"), std::string::npos) << hdr;
  EXPECT_NE(hdr.find("kQpRepairIterations = 0;"), std::string::npos);
  EXPECT_NE(hdr.find("kQpPolishIterations = 3;"), std::string::npos);
}
// kConstantOutputJacobians (RtiSolver then stores one stage Hessian): true
// for outputs linear in x and u (constant factors included), false as soon as
// one stage or terminal output Jacobian entry depends on a variable.
TEST_F(CodegenCli, ConstantOutputJacobiansFollowTheOutputs) {
  const auto header_of = [&](const std::string& ocp) {
    write(dir_ / "toy.yaml", ocp);
    const CodegenRun r = run_codegen((dir_ / "toy.yaml").string() + " -o " + (dir_ / "out").string());
    EXPECT_EQ(r.exit_code, 0) << r.out;
    return read(dir_ / "out" / "toy_model.hpp");
  };
  const std::string yes = "kConstantOutputJacobians = true;", no = "kConstantOutputJacobians = false;";
  EXPECT_NE(header_of(base()).find(yes), std::string::npos);
  EXPECT_NE(header_of(replace(base(), "outputs: [a, b]", "outputs: [2*a - b, b]")).find(yes), std::string::npos);
  EXPECT_NE(header_of(replace(base(), "outputs: [a, b]", "outputs: [a, b*b]")).find(no), std::string::npos);
  EXPECT_NE(header_of(replace(base(), "outputs: [a, b]", "outputs: [a*b, b]")).find(no), std::string::npos);
  EXPECT_NE(header_of(replace(base(), "terminal: {outputs: [a]", "terminal: {outputs: [sin(a)]")).find(no),
            std::string::npos);
}

TEST_F(CodegenCli, QpBudgetRefused) {
  expect_refused(base() + "qp: {max_iterations: 0}\n", "qp max_iterations must be positive", 17);
  expect_refused(base() + "qp: {repair_iterations: -1}\n", "qp repair_iterations must not be negative", 17);
  expect_refused(base() + "qp: {max_iteration: 5}\n", "unknown key 'max_iteration'", 17);
}

// scalar: float (or --scalar float on a double file, the same bytes): float
// model functions (float locals and arguments, f-suffixed literals, so the
// std:: functions take their float overloads), `using Scalar = float;`, a
// float C API; the double header names no Scalar.
TEST_F(CodegenCli, FloatScalarGeneratesSinglePrecision) {
  write(dir_ / "toy.yaml", base() + "scalar: float\n");
  const CodegenRun r = run_codegen((dir_ / "toy.yaml").string() + " -o " + (dir_ / "out").string());
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const std::string src = read(dir_ / "out" / "toy_model.cpp");
  EXPECT_EQ(src.find("double"), std::string::npos) << src;
  EXPECT_NE(src.find("const float "), std::string::npos) << src;
  bool float_literal = false;
  for (size_t i = 1; i < src.size(); ++i) float_literal |= src[i] == 'f' && std::isdigit(static_cast<unsigned char>(src[i - 1]));
  EXPECT_TRUE(float_literal) << src;
  EXPECT_NE(read(dir_ / "out" / "toy_model.hpp").find("using Scalar = float;"), std::string::npos);
  const std::string api = read(dir_ / "out" / "toy_solver.h");
  EXPECT_NE(api.find("int toy_feedback(const float* x0, float* u0);"), std::string::npos) << api;
  EXPECT_NE(api.find("double toy_get_feedback_time_us(void);"), std::string::npos) << api;

  write(dir_ / "toy.yaml", base());
  ASSERT_EQ(run_codegen((dir_ / "toy.yaml").string() + " -o " + (dir_ / "two").string() + " --scalar float").exit_code, 0);
  EXPECT_EQ(read(dir_ / "two" / "toy_model.cpp"), src);
  ASSERT_EQ(run_codegen((dir_ / "toy.yaml").string() + " -o " + (dir_ / "three").string()).exit_code, 0);
  EXPECT_EQ(read(dir_ / "three" / "toy_model.hpp").find("Scalar"), std::string::npos);
  EXPECT_NE(read(dir_ / "three" / "toy_solver.h").find("int toy_feedback(const double* x0, double* u0);"),
            std::string::npos);
}

TEST_F(CodegenCli, ScalarRefused) {
  expect_refused(base() + "scalar: half\n", "scalar must be 'double' or 'float', got 'half'", 17);
  write(dir_ / "toy.yaml", base());
  const CodegenRun r = run_codegen((dir_ / "toy.yaml").string() + " -o " + (dir_ / "out").string() + " --scalar half");
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_NE(r.out.find("--scalar must be 'double' or 'float'"), std::string::npos) << r.out;
}

// A float model's constants must be normal floats (1e-50 printed as 0.0f, 1e300
// as inf before); the same model in double generates.
TEST_F(CodegenCli, ConstantOutsideFloatRangeRefused) {
  for (const char* constant : {"1e-50", "1e300"}) {
    const std::string model = replace(base(), "  a: -k*a + b/m\n", std::string("  a: -k*a + ") + constant + "*b/m\n");
    expect_refused(model + "scalar: float\n", "outside the range of a normal float (scalar: float)", 9);
    write(dir_ / "double.yaml", model);
    EXPECT_EQ(run_codegen((dir_ / "double.yaml").string() + " -o " + (dir_ / "double").string()).exit_code, 0)
        << constant;
  }
}

TEST_F(CodegenCli, TwoRunsGiveIdenticalBytes) {
  for (const char* problem : {"h_nmpc", "l_nmpc", "nmhe"}) {
    const std::string cfg = std::string(NMPC_CONFIG_DIR) + "/" + problem + ".yaml";
    ASSERT_EQ(run_codegen(cfg + " -o " + (dir_ / "one").string()).exit_code, 0);
    ASSERT_EQ(run_codegen(cfg + " -o " + (dir_ / "two").string()).exit_code, 0);
    for (const char* suffix : {"_model.hpp", "_model.cpp", "_solver.h", "_solver.cpp"}) {
      const std::string name = std::string(problem) + suffix;
      const std::string a = read(dir_ / "one" / name), b = read(dir_ / "two" / name);
      EXPECT_FALSE(a.empty());
      EXPECT_EQ(a, b) << name;
    }
  }
}

// The set is replaced as a whole: a write that fails after another file of
// the new set was written (h_nmpc_model.hpp fits the file size limit,
// h_nmpc_model.cpp does not) leaves the old set (toy's) as it was, exit 4,
// and no temporary.
TEST_F(CodegenCli, FailureMidSetLeavesTheOldSet) {
  const fs::path out = dir_ / "out";
  const rlim_t limit = mid_set_limit();
  write(dir_ / "toy.yaml", base());
  ASSERT_EQ(run_codegen((dir_ / "toy.yaml").string() + " -o " + out.string()).exit_code, 0);
  const auto old_files = contents(out);
  const auto old_entries = generator_entries();
  ASSERT_EQ(old_files.size(), 4u);

  const CodegenRun r = run_codegen_file_limited({config("h_nmpc"), "-o", out.string()}, limit, false);
  EXPECT_EQ(r.exit_code, 4) << r.out;
  EXPECT_NE(r.out.find("cannot write " + (out / "h_nmpc_model.cpp").string()), std::string::npos) << r.out;
  EXPECT_EQ(contents(out), old_files);
  EXPECT_EQ(generator_entries(), old_entries) << "left a temporary behind";
}

// Killed midway (SIGXFSZ at the same write): the old set is still the one in
// the folder, and the next run removes what the dead generator left.
TEST_F(CodegenCli, KilledMidSetLeavesTheOldSetAndTheNextRunCleansUp) {
  const fs::path out = dir_ / "out";
  const rlim_t limit = mid_set_limit();
  write(dir_ / "toy.yaml", base());
  ASSERT_EQ(run_codegen((dir_ / "toy.yaml").string() + " -o " + out.string()).exit_code, 0);
  const auto old_files = contents(out);
  const auto old_entries = generator_entries();

  const CodegenRun r = run_codegen_file_limited({config("h_nmpc"), "-o", out.string()}, limit, true);
  ASSERT_EQ(r.exit_code, -SIGXFSZ) << r.out;
  EXPECT_EQ(contents(out), old_files);
  EXPECT_GT(generator_entries().size(), old_entries.size()) << "the kill left nothing: not midway";

  ASSERT_EQ(run_codegen((dir_ / "toy.yaml").string() + " -o " + out.string()).exit_code, 0);
  EXPECT_EQ(contents(out), old_files);
  EXPECT_EQ(generator_entries(), old_entries);
}

// Unchanged files of a new set are the old files (same inode, same timestamp:
// the build does not recompile them); a run that changes nothing touches nothing.
TEST_F(CodegenCli, UnchangedFilesAreLeftUntouched) {
  const fs::path out = dir_ / "out";
  write(dir_ / "toy.yaml", base());
  ASSERT_EQ(run_codegen((dir_ / "toy.yaml").string() + " -o " + out.string()).exit_code, 0);
  const auto past = fs::file_time_type::clock::now() - std::chrono::hours(24);
  for (const std::string& n : names_in(out)) fs::last_write_time(out / n, past);
  const fs::path set = fs::read_symlink(out);

  ASSERT_EQ(run_codegen((dir_ / "toy.yaml").string() + " -o " + out.string()).exit_code, 0);
  EXPECT_EQ(fs::read_symlink(out), set) << "an unchanged set was replaced";

  write(dir_ / "toy.yaml", replace(base(), "weights: [2]", "weights: [3]"));  // the header only
  const auto before = contents(out);
  ASSERT_EQ(run_codegen((dir_ / "toy.yaml").string() + " -o " + out.string()).exit_code, 0);
  EXPECT_NE(read(out / "toy_model.hpp"), before.at("toy_model.hpp"));
  EXPECT_NE(fs::last_write_time(out / "toy_model.hpp"), past);
  for (const char* n : {"toy_model.cpp", "toy_solver.h", "toy_solver.cpp"}) {
    EXPECT_EQ(read(out / n), before.at(n)) << n;
    EXPECT_EQ(fs::last_write_time(out / n), past) << n;
  }
  EXPECT_EQ(generator_entries(), (std::set<std::string>{"out", fs::read_symlink(out).string()}));
}

// A plain folder of an earlier generator (or the empty one a build tool made)
// becomes the set's link; a folder with anything else is refused, untouched.
TEST_F(CodegenCli, PlainOutputFolder) {
  const fs::path out = dir_ / "out";
  write(dir_ / "toy.yaml", base());
  fs::create_directories(out);
  write(out / "toy_model.cpp", "old\n");
  write(out / "toy_solver.h", "old\n");
  ASSERT_EQ(run_codegen((dir_ / "toy.yaml").string() + " -o " + out.string() + "/").exit_code, 0);
  EXPECT_TRUE(fs::is_symlink(out));
  EXPECT_EQ(names_in(out), (std::set<std::string>{"toy_model.hpp", "toy_model.cpp", "toy_solver.h", "toy_solver.cpp"}));
  EXPECT_NE(read(out / "toy_model.cpp"), "old\n");
  EXPECT_EQ(generator_entries(), (std::set<std::string>{"out", fs::read_symlink(out).string()}));

  const fs::path mine = dir_ / "mine";
  fs::create_directories(mine);
  write(mine / "notes.txt", "mine\n");
  const CodegenRun r = run_codegen((dir_ / "toy.yaml").string() + " -o " + mine.string());
  EXPECT_EQ(r.exit_code, 4) << r.out;
  EXPECT_NE(r.out.find("holds notes.txt"), std::string::npos) << r.out;
  EXPECT_EQ(names_in(mine), std::set<std::string>{"notes.txt"});
  EXPECT_EQ(read(mine / "notes.txt"), "mine\n");
}

TEST_F(CodegenCli, UnknownKey) { expect_refused(base() + "horizn: 3\n", "unknown key 'horizn'", 17); }
TEST_F(CodegenCli, UnknownKeyInVariable) {
  expect_refused(replace(base(), "unit: m}", "unit: m, mn: 0}"), "unknown key 'mn'", 5);
}
TEST_F(CodegenCli, MissingKey) {
  expect_refused(replace(base(), "horizon: {N: 10, interval_s: 0.01}\n", ""), "missing key 'horizon'", 1);
}
TEST_F(CodegenCli, WrongType) { expect_refused(replace(base(), "N: 10", "N: ten"), "horizon N must be an integer", 15); }
TEST_F(CodegenCli, WrongTypeList) {
  expect_refused(replace(base(), "outputs: [a, b]", "outputs: a"), "outputs must be a non-empty list", 12);
}
TEST_F(CodegenCli, UndeclaredName) {
  expect_refused(replace(base(), "-k*a + b/m", "-k*a + c/m"), "uses 'c', which is not declared", 9);
}
TEST_F(CodegenCli, DuplicateName) {
  expect_refused(replace(base(), "{name: b, unit: N,", "{name: a, unit: N,"), "duplicate name 'a'", 7);
}
TEST_F(CodegenCli, NameClashesWithModelConstant) {
  expect_refused(replace(base(), "{name: b, unit: N,", "{name: k, unit: N,"), "duplicate name 'k'", 7);
}
TEST_F(CodegenCli, ExpressionDoesNotParse) {
  expect_refused(replace(base(), "-k*a + b/m", "-k*a + * b"), "unexpected '*' at column 8 of expression '-k*a + * b'", 9);
}
TEST_F(CodegenCli, UnbalancedParenthesis) {
  expect_refused(replace(base(), "-k*a + b/m", "-k*(a + b/m"), "missing ')'", 9);
}
TEST_F(CodegenCli, UnknownFunction) {
  expect_refused(replace(base(), "-k*a + b/m", "-k*sn(a)"), "unknown function 'sn'", 9);
}
TEST_F(CodegenCli, PythonPowerOperator) {
  expect_refused(replace(base(), "-k*a + b/m", "-k*a**2"), "'**' is not an operator", 9);
}
TEST_F(CodegenCli, WeightOfWrongSize) {
  expect_refused(replace(base(), "weights: [1, 0.5*k]", "weights: [1]"), "stage cost weights has 1 entries, expected 2", 13);
}
TEST_F(CodegenCli, NegativeWeight) {
  expect_refused(replace(base(), "weights: [1, 0.5*k]", "weights: [1, -0.5*k]"), "weight 1 is negative", 13);
}
TEST_F(CodegenCli, LowerBoundAboveUpperBound) {
  expect_refused(replace(base(), "min: -m, max: m", "min: m, max: -m"), "lower bound of b", 7);
}
TEST_F(CodegenCli, HorizonNotPositive) {
  expect_refused(replace(base(), "N: 10", "N: 0"), "horizon N must be positive", 15);
}
TEST_F(CodegenCli, IntervalNotPositive) {
  expect_refused(replace(base(), "interval_s: 0.01", "interval_s: -0.01"), "interval_s must be positive", 15);
}
TEST_F(CodegenCli, TerminalCostUsesControl) {
  expect_refused(replace(base(), "terminal: {outputs: [a]", "terminal: {outputs: [b]"), "uses control 'b'", 14);
}
TEST_F(CodegenCli, DynamicsOfUnknownState) {
  expect_refused(replace(base(), "  a: -k*a + b/m\n", "  a: -k*a + b/m\n  c: 1\n"), "'c', which is not a state", 10);
}
TEST_F(CodegenCli, MissingDynamics) {
  expect_refused(replace(base(), "  a: -k*a + b/m\n", "  {}\n"), "missing dynamics of state 'a'", 0);
}
// Constants that are no finite real double: the printer wrote the real part
// of a complex one (sqrt(-1)*b became 0.0) and "nan" or "inf" for the others.
TEST_F(CodegenCli, ConstantNotFiniteReal) {
  for (const char* bad : {"sqrt(-1)*b/m", "(-8)^(1/3)*b", "1e400*b", "log(-2)*a", "asin(2)"}) {
    expect_refused(replace(base(), "  a: -k*a + b/m\n", std::string("  a: -k*a + ") + bad + "\n"),
                   "which is not a finite real number", 9);
  }
}
TEST_F(CodegenCli, YamlSyntaxError) {
  expect_refused(replace(base(), "outputs: [a, b]", "outputs: [a, b"), "YAML syntax error", 0);
}
TEST_F(CodegenCli, BoundUsesUnknownName) {
  expect_refused(replace(base(), "max: m}", "max: mass}"), "uses 'mass', which is not a model constant", 7);
}
TEST_F(CodegenCli, UnknownIntegrator) {
  expect_refused(replace(base(), "method: rk4", "method: euler"), "integrator method must be 'rk4'", 16);
}
TEST_F(CodegenCli, MissingModelFile) {
  const fs::path out = dir_ / "out";
  write(dir_ / "bad.yaml", replace(base(), "model.yaml", "nowhere.yaml"));
  const CodegenRun r = run_codegen((dir_ / "bad.yaml").string() + " -o " + out.string());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.out.find("nowhere.yaml: cannot open file"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(out));
}
TEST_F(CodegenCli, BadModelConstant) {
  write(dir_ / "model.yaml", "name: toy\nconstants:\n  k: {value: fast}\n  m: 3.0\n");
  const CodegenRun r = run_codegen((dir_ / "toy.yaml").string() + " -o " + (dir_ / "out").string());
  write(dir_ / "toy.yaml", base());
  const CodegenRun r2 = run_codegen((dir_ / "toy.yaml").string() + " -o " + (dir_ / "out").string());
  EXPECT_EQ(r2.exit_code, 1);
  EXPECT_NE(r2.out.find("model.yaml:3:"), std::string::npos) << r2.out;
  EXPECT_NE(r2.out.find("'fast', which is not a model constant"), std::string::npos) << r2.out;
  (void)r;
}
// A two-state estimator with general outputs: a sensor a*b that depends on a
// state and the control, the control measured, the terminal sensor a itself;
// c is an estimated parameter (zero dynamics).
std::string toy_estimator() {
  return "name: toy\n"
         "kind: estimator\n"
         "model: model.yaml\n"
         "states:\n"
         "  - {name: a, unit: m, min: -1, max: 2}\n"
         "  - {name: c, unit: 1, scale: 2}\n"
         "controls:\n"
         "  - {name: b, unit: N, min: -m, max: m}\n"
         "dynamics:\n"
         "  a: -k*c*a + b/m\n"
         "  c: 0\n"
         "cost:\n"
         "  stage: {outputs: [a*b, b], weights: [1, 1]}\n"
         "  terminal: {outputs: [a], weights: [2]}\n"
         "estimator: {arrival_weights: [1, 1], arrival_prior: [0, 1], process_noise_weights: [1, 1]}\n"
         "horizon: {N: 10, interval_s: 0.01}\n"
         "integrator: {method: rk4, steps: 2}\n";
}

TEST_F(CodegenCli, EstimatorOutputsDescribeTheMeasurement) {
  write(dir_ / "est.yaml", toy_estimator());
  const CodegenRun r = run_codegen((dir_ / "est.yaml").string() + " -o " + (dir_ / "out").string());
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const std::string hdr = read(dir_ / "out" / "toy_model.hpp");
  // z = [terminal sensor a; control b]: the bounds of a and b.
  EXPECT_NE(hdr.find("kTerminalOutputState = {{0}}"), std::string::npos) << hdr;
  EXPECT_NE(hdr.find("kMeasurementMin = {{-1.0, -3.0}}"), std::string::npos) << hdr;
  EXPECT_NE(hdr.find("kMeasurementMax = {{2.0, 3.0}}"), std::string::npos) << hdr;
  EXPECT_NE(hdr.find("kNumParameterStates = 1;"), std::string::npos) << hdr;
  // The stage sensor a*b: non-zeros in both d y/d x and d y/d u (row 0).
  EXPECT_NE(hdr.find("kYxRows = {{0}}"), std::string::npos) << hdr;
  EXPECT_NE(hdr.find("kYuRows = {{0, 1}}"), std::string::npos) << hdr;
  EXPECT_NE(read(dir_ / "out" / "toy_solver.h").find("TOY_NPAR = 1,"), std::string::npos);

  // A terminal sensor that is an expression has no plausibility range.
  write(dir_ / "est.yaml", replace(toy_estimator(), "outputs: [a], weights", "outputs: [a^2], weights"));
  ASSERT_EQ(run_codegen((dir_ / "est.yaml").string() + " -o " + (dir_ / "out").string()).exit_code, 0);
  const std::string hdr2 = read(dir_ / "out" / "toy_model.hpp");
  EXPECT_NE(hdr2.find("kTerminalOutputState = {{-1}}"), std::string::npos) << hdr2;
  EXPECT_NE(hdr2.find("kMeasurementMin = {{-kInf, -3.0}}"), std::string::npos) << hdr2;
}

TEST_F(CodegenCli, EstimatorOutputLayoutChecked) {
  expect_refused(replace(toy_estimator(), "outputs: [a*b, b], weights: [1, 1]", "outputs: [a*b], weights: [1]"),
                 "expected 1 + 1 stage outputs, got 1", 13);
}

// The estimator (MheSolver) is double only: scalar: float is refused where it is written.
TEST_F(CodegenCli, FloatEstimatorRefused) {
  const std::string text = toy_estimator();
  const int line = static_cast<int>(std::count(text.begin(), text.end(), '\n')) + 1;
  expect_refused(text + "scalar: float\n", "scalar: float is for controllers; the estimator (MheSolver) is double only",
                 line);
}

TEST_F(CodegenCli, EstimatorSectionChecked) {
  write(dir_ / "est.yaml", replace(base(), "kind: controller", "kind: estimator") +
                               "estimator: {arrival_weights: [1], arrival_prior: [0, 1], process_noise_weights: [1]}\n");
  const CodegenRun r = run_codegen((dir_ / "est.yaml").string() + " -o " + (dir_ / "out").string());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.out.find("arrival_prior has 2 entries, expected 1"), std::string::npos) << r.out;
}

}  // namespace
