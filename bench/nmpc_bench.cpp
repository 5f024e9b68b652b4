// nmpc-bench: closed-loop timing and memory of the generated solvers.
//
// Each solver runs >= 5000 RTI steps in closed loop on its own model (RK4 of
// the generated dynamics) with reference changes that move the active set, and
// reports preparation, feedback and total time per step (median, p99, max), QP
// iterations, one Ipopt solve of the same NLP in the same run, the solver
// object's size and the peak stack of one preparation + feedback. The NMHE
// estimates the state of its own model flown by a PD hover controller on the
// estimate, with the spec's measurement noise and K_F, K_tau square waves.
// Feedback times are also reported by the QP path each step took; with
// --worst-case each path is forced on every step of a further run (nothing
// predicted, so every step repairs its whole active set; the interior point
// from a cold start; the interior point run to its iteration cap), which gives
// each path's worst case and the peak stack of a run on it. Last, each solver
// object's layout: the bytes of each data member, recursively through the QP,
// the QP solver and the integrator (memory_layout.hpp; "layout" in the JSON).
// h_nmpc_float and l_nmpc_float are the same controllers generated with scalar
// float (config/CMakeLists.txt): the same loops, in float through their float
// C API, against Ipopt on the double problem.
//   nmpc-bench [--steps N] [--json FILE] [--worst-case]
#include "h_nmpc_float_model.hpp"
#include "h_nmpc_model.hpp"
#include "l_nmpc_float_model.hpp"
#include "l_nmpc_model.hpp"
#include "nmhe_model.hpp"
#include "nmpc/clock.hpp"
#include "nmpc/memory_layout.hpp"
#include "nmpc/mhe_c_api.hpp"
#include "nmpc/rti.hpp"
#include "nmpc/rti_c_api.hpp"
#include "nmpc/status.h"
#include "nmpc/status.hpp"
#include "nmpc/sample_stats.hpp"
#include "sim/ipopt_mhe_reference.hpp"
#include "sim/ipopt_reference.hpp"
#include "stack_meter.hpp"

#include <Eigen/LU>

#include <CLI/CLI.hpp>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <initializer_list>
#include <fstream>
#include <functional>
#include <iostream>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace {

using nmpc::bench::body_stack_bytes;

using Stats = nmpc::SampleStats;
using nmpc::sample_stats;

// Feedback time and peak stack of one QP path: as taken in the closed loop, or
// forced on every step (worst-case mode).
struct PathFigures {
  std::string name;
  int steps = 0;
  Stats feedback_us;
  double qp_iterations_max = 0;
  size_t stack_bytes = 0;  // peak of a whole forced run (preparation + feedback), 0 if not measured
  int failures = 0;        // steps of a forced run whose result was not usable
  int inexact = 0;         // its usable steps at the QP's iteration limit (not the exact QP solution)
};

// One data member of a solver object (memory_layout.hpp): its name, bytes,
// depth (0 the object itself, 1 its members, ...) and whether its members
// overlap (alternatives in one block: a union, a SharedWorkspace).
struct LayoutRow {
  std::string name;
  size_t bytes = 0;
  int depth = 0;
  bool overlaps = false;
};

// The visitor of memory_layout.hpp that records the rows in order.
struct LayoutRecorder {
  std::vector<LayoutRow> rows;
  int depth = 0;
  void begin(const char* name, size_t bytes, bool overlaps) { rows.push_back({name, bytes, depth++, overlaps}); }
  void end() { --depth; }
};

template <class T>
std::vector<LayoutRow> layout_of(const char* name) {
  LayoutRecorder r;
  nmpc::layout_member<T>(r, name);
  return r.rows;
}

struct SolverFigures {
  std::string name;
  std::vector<LayoutRow> layout;  // the solver object's members, recursively
  std::vector<PathFigures> paths;       // closed loop, by the path each step took
  std::vector<PathFigures> worst_case;  // each path forced
  int steps = 0;
  Stats preparation_us, feedback_us, total_us;
  double qp_median = 0, qp_max = 0;
  double fast_path_fraction = 0;
  double ipopt_us = 0;
  int ipopt_iterations = 0;
  double ipopt_objective = 0, rti_objective = 0;
  size_t object_bytes = 0, stack_bytes = 0;
  int failures = 0;
};

// The per-step samples of a closed loop.
struct LoopSamples {
  std::vector<double> prep, fb, total, qp;
  std::vector<int> path;
  int fast = 0;
  int failures = 0;  // steps whose result was not usable (status.h)
  int inexact = 0;   // usable steps at the QP's iteration limit (NMPC_QP_MAX_ITERATIONS)
  // Counts one step's statuses.
  void count(std::initializer_list<int> statuses) {
    bool capped = false, failed = false;
    for (int s : statuses) {
      capped = capped || s == NMPC_QP_MAX_ITERATIONS;
      failed = failed || !nmpc::usable(static_cast<nmpc::SolverStatus>(s));
    }
    failures += failed;
    inexact += capped && !failed;
  }
};

// The closed-loop figures from the per-step samples (times in us, QP
// iterations) and the count of steps solved on the fast path.
void record_closed_loop(const LoopSamples& l, SolverFigures& fig) {
  fig.preparation_us = sample_stats(l.prep);
  fig.feedback_us = sample_stats(l.fb);
  fig.total_us = sample_stats(l.total);
  const Stats q = sample_stats(l.qp);
  fig.qp_median = q.median;
  fig.qp_max = q.max;
  fig.fast_path_fraction = double(l.fast) / static_cast<double>(l.qp.size());
  fig.failures = l.failures;
}

// Feedback figures of the steps of `l` that took path `code`.
PathFigures path_figures(const char* name, const LoopSamples& l, int code) {
  PathFigures f;
  f.name = name;
  std::vector<double> fb;
  for (size_t s = 0; s < l.fb.size(); ++s) {
    if (l.path[s] != code) continue;
    fb.push_back(l.fb[s]);
    f.qp_iterations_max = std::max(f.qp_iterations_max, l.qp[s]);
  }
  f.steps = static_cast<int>(fb.size());
  if (!fb.empty()) f.feedback_us = sample_stats(fb);
  return f;
}

// A forced run `loop()` on a painted stack: every step's feedback, and the
// peak stack of the whole run.
PathFigures forced_path(const char* name, const std::function<LoopSamples()>& loop) {
  LoopSamples l;
  const size_t stack = body_stack_bytes([&] { l = loop(); });
  PathFigures f;
  f.name = name;
  f.steps = static_cast<int>(l.fb.size());
  f.feedback_us = sample_stats(l.fb);
  f.qp_iterations_max = sample_stats(l.qp).max;
  f.stack_bytes = stack;
  f.failures = l.failures;
  f.inexact = l.inexact;
  return f;
}

// Closed loop of one controller against its own model, through the C API
// object the generated <name>_solver.cpp holds (RtiCApi). `reference(step, y,
// yN)` sets the references of each step. IpoptModel: the double model of the
// same problem (Model itself, or the double one of a float Model), for Ipopt.
template <class Model, class IpoptModel = Model>
class ControllerBench {
 public:
  using Solver = nmpc::RtiSolver<Model>;
  using Scalar = typename Solver::Scalar;
  using QpSolver = typename Solver::QpSolverType;
  using Path = typename QpSolver::Path;
  using Reference = std::function<void(int, std::vector<double>&, std::vector<double>&)>;

  ControllerBench(std::vector<double> od, std::vector<double> p, Reference reference)
      : od_(od.begin(), od.end()), p_(p.begin(), p.end()), od_d_(std::move(od)), p_d_(std::move(p)),
        reference_(std::move(reference)) {
    if (od_.size() != static_cast<size_t>(Model::kNod) || p_.size() != static_cast<size_t>(Model::kNp)) {
      throw std::invalid_argument("online data or parameters of the wrong size");
    }
  }

  LoopSamples loop(int steps) {
    using Integrator = nmpc::Rk4Integrator<Model>;
    api_.init();
    api_.set_online_data(-1, od_.data());
    api_.set_parameters(p_.data());
    std::vector<double> y(Model::kStageReference.begin(), Model::kStageReference.end());
    std::vector<double> yN(Model::kTerminalReference.begin(), Model::kTerminalReference.end());
    typename Integrator::VecX x = Integrator::VecX::Zero();
    typename Integrator::VecU u;
    const Eigen::Map<const typename Integrator::VecP> pv(p_.data());
    const Eigen::Map<const typename Integrator::VecOd> odv(od_.data());
    LoopSamples l;
    for (int s = 0; s < steps; ++s) {
      reference_(s, y, yN);
      set_references(y, yN);
      const std::uint64_t t0 = nmpc::now_ns();
      const int ps = api_.preparation();
      const std::uint64_t t1 = nmpc::now_ns();
      const int fs = api_.feedback(x.data(), u.data());
      const std::uint64_t t2 = nmpc::now_ns();
      l.count({ps, fs});
      l.prep.push_back(1e-3 * double(t1 - t0));
      l.fb.push_back(1e-3 * double(t2 - t1));
      l.total.push_back(1e-3 * double(t2 - t0));
      l.qp.push_back(api_.qp_iterations());
      const Path path = qp_solver().last_path();
      l.path.push_back(static_cast<int>(path));
      if (path == Path::kPredictedActiveSet) ++l.fast;
      Integrator::simulate(x, u, pv, odv, x);
      api_.shift();
    }
    return l;
  }

  QpSolver& qp_solver() { return api_.solver().qp_solver(); }

  SolverFigures run(const char* name, int steps, bool worst_case) {
    SolverFigures fig;
    fig.name = name;
    fig.steps = steps;
    const LoopSamples l = loop(steps);
    record_closed_loop(l, fig);
    fig.paths.push_back(path_figures("predicted_active_set", l, static_cast<int>(Path::kPredictedActiveSet)));
    fig.paths.push_back(path_figures("repaired_active_set", l, static_cast<int>(Path::kRepairedActiveSet)));
    fig.paths.push_back(path_figures("interior_point", l, static_cast<int>(Path::kInteriorPoint)));
    if (worst_case) {
      const nmpc::OcpQpActiveSetOptions saved = qp_solver().options();
      const nmpc::OcpQpIpmOptions saved_ipm = qp_solver().fallback_options();
      const int forced_steps = std::min(steps, 1000);
      // Nothing predicted: every step repairs the whole active set.
      qp_solver().options().active_tolerance = -1.0;
      fig.worst_case.push_back(forced_path("active_set_change", [&] { return loop(forced_steps); }));
      qp_solver().options() = saved;
      qp_solver().options().use_prepared = false;
      fig.worst_case.push_back(forced_path("cold_interior_point", [&] { return loop(forced_steps); }));
      // tol 0 never converges: every step runs to the iteration cap, then polishes.
      qp_solver().fallback_options().tol = 0.0;
      fig.worst_case.push_back(forced_path("iteration_cap", [&] { return loop(forced_steps); }));
      qp_solver().options() = saved;
      qp_solver().fallback_options() = saved_ipm;
    }

    // One Ipopt solve of the NLP of the first step after a reference change
    // (cold start from x0), and RTI iterated to convergence on it for the cost.
    using Integrator = nmpc::Rk4Integrator<Model>;
    using IpoptIntegrator = nmpc::Rk4Integrator<IpoptModel>;
    std::vector<double> y(Model::kStageReference.begin(), Model::kStageReference.end());
    std::vector<double> yN(Model::kTerminalReference.begin(), Model::kTerminalReference.end());
    reference_(0, y, yN);
    const Eigen::Map<const typename IpoptIntegrator::VecP> pv(p_d_.data());
    const Eigen::Map<const typename IpoptIntegrator::VecOd> odv(od_d_.data());
    nmpc::sim::IpoptReference<IpoptModel> ipopt;
    ipopt.set_initial_state(IpoptIntegrator::VecX::Zero());
    ipopt.set_parameters(pv);
    ipopt.set_online_data(typename IpoptIntegrator::VecOd(odv));
    ipopt.set_stage_references(Eigen::Map<const typename nmpc::sim::IpoptReference<IpoptModel>::VecY>(y.data()));
    ipopt.set_terminal_reference(Eigen::Map<const typename nmpc::sim::IpoptReference<IpoptModel>::VecYN>(yN.data()));
    const auto result = ipopt.solve();
    fig.ipopt_us = result.solve_time_us;
    fig.ipopt_iterations = result.iterations;
    fig.ipopt_objective = result.objective;

    api_.init();
    api_.set_online_data(-1, od_.data());
    api_.set_parameters(p_.data());
    set_references(y, yN);
    typename Integrator::VecX x = Integrator::VecX::Zero();
    typename Integrator::VecU u;
    for (int i = 0; i < 50; ++i) {
      api_.preparation();
      api_.feedback(x.data(), u.data());
    }
    api_.preparation();
    fig.rti_objective = api_.objective();

    fig.object_bytes = sizeof(Solver);
    fig.layout = layout_of<Solver>("RtiSolver");
    fig.stack_bytes = body_stack_bytes([&] {
      api_.preparation();
      api_.feedback(x.data(), u.data());
    });
    return fig;
  }

 private:
  // The references in the solver's scalar (its C API takes that scalar).
  void set_references(const std::vector<double>& y, const std::vector<double>& yN) {
    y_.assign(y.begin(), y.end());
    yN_.assign(yN.begin(), yN.end());
    api_.set_reference(-1, y_.data());
    api_.set_terminal_reference(yN_.data());
  }

  static inline nmpc::RtiCApi<Solver> api_;  // static storage, as in <name>_solver.cpp
  std::vector<Scalar> od_, p_, y_, yN_;  // in the solver's scalar
  std::vector<double> od_d_, p_d_;       // the same, double (Ipopt)
  Reference reference_;
};

// The NMHE in the loop: its own model (RK4 of the generated dynamics, the
// parameters held as states) at hover, a PD controller on the estimate
// (altitude and position through thrust and attitude set-points, mapped to
// rotor speeds and tilt by the inverse of the model's input Jacobian at the
// trim), measurements with the spec's noise, and K_F, K_tau square waves of
// +-20 % (period 4 s, K_tau a quarter period behind).
SolverFigures run_nmhe(int steps, bool worst_case) {
  using Model = nmpc_generated::nmhe::Model;
  using Solver = nmpc::MheSolver<Model>;
  using Integrator = nmpc::Rk4Integrator<Model>;
  using VecX = Solver::VecX;
  using VecU = Solver::VecU;
  static nmpc::MheCApi<Solver> api;
  SolverFigures fig;
  fig.name = "nmhe";
  fig.steps = steps;

  const VecU u_trim(839.7951, 853.4021, 769.9278, 0.141417);
  const double phi_trim = -0.041330, g = 9.81;
  VecX x_start = VecX::Zero();
  x_start(2) = 1.5;
  x_start(6) = phi_trim;
  x_start(12) = x_start(13) = 1.0;
  const VecX& x = x_start;
  // d(wdot, pdot, qdot, rdot)/du at the trim.
  Eigen::Matrix4d J;
  {
    std::array<double, Model::kNumIntervalConstants> c{};
    Eigen::Matrix<double, Model::kNx, 1> f;
    Eigen::Matrix<double, Model::kNx, Model::kNx> fx = Eigen::Matrix<double, Model::kNx, Model::kNx>::Zero();
    Eigen::Matrix<double, Model::kNx, Model::kNu> fu = Eigen::Matrix<double, Model::kNx, Model::kNu>::Zero();
    Model::interval_constants(u_trim.data(), nullptr, nullptr, c.data());
    Model::dynamics_jacobian(x.data(), u_trim.data(), nullptr, nullptr, c.data(), f.data(), fx.data(), fu.data(),
                             nullptr);
    J << fu.row(5), fu.row(9), fu.row(10), fu.row(11);
  }
  const Eigen::Matrix4d Jinv = J.inverse();
  const auto control = [&](const VecX& e) {
    Eigen::Vector3d acc;
    for (int i = 0; i < 3; ++i) {  // near hover, body velocities ~ earth-frame rates
      const double kp = i < 2 ? 1.0 : 4.0, kd = i < 2 ? 2.0 : 4.0;
      acc(i) = kp * ((i == 2 ? 1.5 : 0.0) - e(i)) - kd * e(3 + i);
    }
    const Eigen::Vector3d att(phi_trim - std::clamp(acc(1) / g, -0.2, 0.2), std::clamp(acc(0) / g, -0.2, 0.2), 0.0);
    Eigen::Vector4d a;
    a(0) = acc(2);
    for (int i = 0; i < 3; ++i) a(1 + i) = 100.0 * (att(i) - e(6 + i)) - 20.0 * e(9 + i);
    return VecU(u_trim + Jinv * a);
  };
  const double sigma[16] = {0.03, 0.03, 0.03, 0.045, 0.045, 0.045, 0.022, 0.022,
                            0.022, 0.224, 0.224, 0.224, 0.003, 0.003, 0.003, 0.002};
  std::mt19937_64 rng(1);
  std::normal_distribution<double> normal;
  const auto square = [](double t, double phase) { return std::fmod(t + phase, 4.0) < 2.0 ? 1.2 : 0.8; };

  using Path = Solver::QpSolver::Path;
  Solver::VecY z;
  VecX x_hat;
  // The closed loop from the start (the plant, the noise and the solver reset).
  const auto loop = [&](int n) {
    api.init();
    VecX x = x_start;
    VecU u = u_trim, u_prev = u_trim;
    rng.seed(1);
    LoopSamples l;
    for (int s = 0; s < n; ++s) {
      const double t = s * Model::kIntervalS;
      for (int i = 0; i < 12; ++i) z(i) = x(i) + sigma[i] * normal(rng);
      for (int i = 0; i < 4; ++i) z(12 + i) = u_prev(i) + sigma[12 + i] * normal(rng);
      const std::uint64_t t0 = nmpc::now_ns();
      const int ps = api.preparation();
      const std::uint64_t t1 = nmpc::now_ns();
      const int ms = api.push_measurement(z.data());
      const int fs = api.feedback(x_hat.data());
      const std::uint64_t t2 = nmpc::now_ns();
      l.count({ps, ms, fs});
      l.prep.push_back(1e-3 * double(t1 - t0));
      l.fb.push_back(1e-3 * double(t2 - t1));
      l.total.push_back(1e-3 * double(t2 - t0));
      l.qp.push_back(api.qp_iterations());
      const Path path = api.solver().qp_solver().last_path();
      l.path.push_back(static_cast<int>(path));
      if (path == Path::kRiccati) ++l.fast;
      // The controller sees the estimate (solver units = SI for the 12 states).
      u = control(Solver::to_solver_units(x_hat));
      x(12) = t < 2.0 ? 1.0 : square(t, 0.0);
      x(13) = t < 3.0 ? 1.0 : square(t, 1.0);
      Integrator::simulate(x, u, Integrator::VecP(), Integrator::VecOd(), x);
      u_prev = u;
    }
    return l;
  };
  const LoopSamples l = loop(steps);
  record_closed_loop(l, fig);
  fig.paths.push_back(path_figures("riccati", l, static_cast<int>(Path::kRiccati)));
  fig.paths.push_back(path_figures("active_set", l, static_cast<int>(Path::kActiveSet)));
  fig.paths.push_back(path_figures("interior_point", l, static_cast<int>(Path::kInteriorPoint)));

  // Ipopt on the last window's NLP; RTI iterated to convergence on it.
  Solver& mhe = api.solver();
  nmpc::sim::IpoptMheReference<Model> ipopt;
  for (int k = 0; k < Model::kN; ++k) ipopt.set_stage_measurement(k, mhe.stage_measurement(k));
  ipopt.set_terminal_measurement(mhe.node_measurement(Model::kN));
  ipopt.set_arrival(mhe.arrival_prior(), mhe.arrival_weight());
  nmpc::sim::IpoptReferenceOptions options;
  options.tol = 1e-10;
  ipopt.set_options(options);
  const auto result = ipopt.solve();
  fig.ipopt_us = result.solve_time_us;
  fig.ipopt_iterations = result.iterations;
  fig.ipopt_objective = result.objective;
  for (int i = 0; i < 50 && !(i > 0 && mhe.step_norm() < 1e-12); ++i) {
    mhe.preparation(Solver::Window::kKeep);
    mhe.feedback();
  }
  fig.rti_objective = mhe.cost();

  fig.object_bytes = sizeof(Solver);
  fig.layout = layout_of<Solver>("MheSolver");
  fig.stack_bytes = body_stack_bytes([&] {
    api.preparation();
    api.push_measurement(z.data());
    api.feedback(x_hat.data());
  });

  // Last: the forced runs replace the nominal window the checks above read.
  if (worst_case) {
    auto& qps = api.solver().qp_solver();
    const nmpc::OcpQpIpmOptions saved = qps.fallback_options();
    const int forced_steps = std::min(steps, 300);
    qps.use_prepared() = false;
    fig.worst_case.push_back(forced_path("cold_interior_point", [&] { return loop(forced_steps); }));
    qps.fallback_options().tol = 0.0;  // never converges: every step to the cap
    fig.worst_case.push_back(forced_path("iteration_cap", [&] { return loop(forced_steps); }));
    qps.fallback_options() = saved;
    qps.use_prepared() = true;
  }
  return fig;
}

std::string machine() {
  std::ifstream cpu("/proc/cpuinfo");
  std::string line, model = "unknown cpu";
  while (std::getline(cpu, line)) {
    if (line.rfind("model name", 0) == 0) {
      model = line.substr(line.find(':') + 2);
      break;
    }
  }
  return model + ", " + std::to_string(std::thread::hardware_concurrency()) + " threads, g++ " + __VERSION__;
}

void print_table(const std::vector<SolverFigures>& figs) {
  std::printf("%-8s %-13s %9s %9s %9s\n", "solver", "time [us]", "median", "p99", "max");
  for (const auto& f : figs) {
    const Stats* rows[] = {&f.preparation_us, &f.feedback_us, &f.total_us};
    const char* names[] = {"preparation", "feedback", "total"};
    for (int i = 0; i < 3; ++i) {
      std::printf("%-8s %-13s %9.2f %9.2f %9.2f\n", i == 0 ? f.name.c_str() : "", names[i], rows[i]->median,
                  rows[i]->p99, rows[i]->max);
    }
  }
  std::printf("\n%-8s %6s %8s %8s %10s %10s %8s %12s %12s %9s %9s\n", "solver", "steps", "qp_med", "qp_max",
              "fast_path", "ipopt_us", "ipopt_it", "ipopt/total", "obj_rel_err", "object_B", "stack_B");
  for (const auto& f : figs) {
    std::printf("%-8s %6d %8.0f %8.0f %9.1f%% %10.0f %8d %12.0f %12.1e %9zu %9zu\n", f.name.c_str(), f.steps,
                f.qp_median, f.qp_max, 100 * f.fast_path_fraction, f.ipopt_us, f.ipopt_iterations,
                f.ipopt_us / f.total_us.median,
                std::fabs(f.rti_objective - f.ipopt_objective) / std::max(1e-12, std::fabs(f.ipopt_objective)),
                f.object_bytes, f.stack_bytes);
  }
  std::printf("\n%-8s %-20s %6s %9s %9s %9s %6s %9s %6s %6s\n", "solver", "feedback by path", "steps", "median", "p99",
              "max [us]", "qp_it", "stack_B", "failed", "capped");
  for (const auto& f : figs) {
    bool first = true;
    const auto row = [&](const PathFigures& p, const char* tag) {
      std::printf("%-8s %-20s %6d %9.2f %9.2f %9.2f %6.0f %9s %6d %6d\n", first ? f.name.c_str() : "",
                  (p.name + tag).c_str(), p.steps, p.feedback_us.median, p.feedback_us.p99, p.feedback_us.max,
                  p.qp_iterations_max, p.stack_bytes ? std::to_string(p.stack_bytes).c_str() : "-", p.failures, p.inexact);
      first = false;
    };
    for (const auto& p : f.paths) row(p, "");
    for (const auto& p : f.worst_case) row(p, " (forced)");
  }
}

// Bytes of rows[i] not in its listed members (padding, small members): its
// size less their sum, or less the largest where they overlap; -1 where it
// lists none.
long unlisted_bytes(const std::vector<LayoutRow>& rows, size_t i) {
  size_t listed = 0;
  bool any = false;
  for (size_t j = i + 1; j < rows.size() && rows[j].depth > rows[i].depth; ++j) {
    if (rows[j].depth == rows[i].depth + 1) {
      listed = rows[i].overlaps ? std::max(listed, rows[j].bytes) : listed + rows[j].bytes;
      any = true;
    }
  }
  return any && listed <= rows[i].bytes ? static_cast<long>(rows[i].bytes - listed) : -1;
}

void print_layouts(const std::vector<SolverFigures>& figs) {
  for (const auto& f : figs) {
    std::printf("\n%s object layout [bytes]\n", f.name.c_str());
    for (size_t i = 0; i < f.layout.size(); ++i) {
      const LayoutRow& r = f.layout[i];
      const long rest = unlisted_bytes(f.layout, i);
      const std::string label = r.name + (r.overlaps ? " (union)" : "");
      std::printf("  %*s%-*s %9zu", 2 * r.depth, "", 44 - 2 * r.depth, label.c_str(), r.bytes);
      if (rest > 0) std::printf("   (%ld in padding and small members)", rest);
      std::printf("\n");
    }
  }
}

// {"name": ..., "bytes": ..., "members": [...]} of rows[i], recursively.
std::string json_layout(const std::vector<LayoutRow>& rows, size_t i) {
  std::ostringstream o;
  o << "{\"name\": \"" << rows[i].name << "\", \"bytes\": " << rows[i].bytes;
  if (rows[i].overlaps) o << ", \"overlaps\": true";
  bool first = true;
  for (size_t j = i + 1; j < rows.size() && rows[j].depth > rows[i].depth; ++j) {
    if (rows[j].depth != rows[i].depth + 1) continue;
    o << (first ? ", \"members\": [" : ", ") << json_layout(rows, j);
    first = false;
  }
  if (!first) o << "]";
  o << "}";
  return o.str();
}

std::string json_stats(const Stats& s) {
  std::ostringstream o;
  o << "{\"median\": " << s.median << ", \"p99\": " << s.p99 << ", \"max\": " << s.max << "}";
  return o.str();
}

// {"path": {"steps", "feedback_us", "worst_case_us", "qp_iterations_max", "stack_bytes"}, ...}
std::string json_paths(const std::vector<PathFigures>& paths) {
  std::ostringstream o;
  o << "{";
  for (size_t i = 0; i < paths.size(); ++i) {
    const auto& p = paths[i];
    o << (i ? ", " : "") << "\"" << p.name << "\": {\"steps\": " << p.steps
      << ", \"feedback_us\": " << json_stats(p.feedback_us) << ", \"worst_case_us\": " << p.feedback_us.max
      << ", \"qp_iterations_max\": " << p.qp_iterations_max << ", \"stack_bytes\": " << p.stack_bytes
      << ", \"failures\": " << p.failures << ", \"inexact\": " << p.inexact << "}";
  }
  o << "}";
  return o.str();
}

void write_json(const std::string& path, const std::vector<SolverFigures>& figs) {
  // The objectives at full precision: a check compares them to ~1e-9.
  const auto exact = [](double v) {
    char text[32];
    std::snprintf(text, sizeof text, "%.17g", v);
    return std::string(text);
  };
  std::ofstream out(path);
  out << "{\n  \"machine\": \"" << machine() << "\",\n";
  for (size_t i = 0; i < figs.size(); ++i) {
    const auto& f = figs[i];
    out << "  \"" << f.name << "\": {\n"
        << "    \"steps\": " << f.steps << ",\n"
        << "    \"preparation_us\": " << json_stats(f.preparation_us) << ",\n"
        << "    \"feedback_us\": " << json_stats(f.feedback_us) << ",\n"
        << "    \"total_us\": " << json_stats(f.total_us) << ",\n"
        << "    \"qp_iterations\": {\"median\": " << f.qp_median << ", \"max\": " << f.qp_max << "},\n"
        << "    \"predicted_active_set_fraction\": " << f.fast_path_fraction << ",\n"
        << "    \"ipopt_us\": " << f.ipopt_us << ",\n"
        << "    \"ipopt_iterations\": " << f.ipopt_iterations << ",\n"
        << "    \"objective\": {\"rti\": " << exact(f.rti_objective) << ", \"ipopt\": " << exact(f.ipopt_objective)
        << "},\n"
        << "    \"failures\": " << f.failures << ",\n"
        << "    \"memory_bytes\": {\"object\": " << f.object_bytes << ", \"stack\": " << f.stack_bytes << "},\n"
        << "    \"layout\": " << (f.layout.empty() ? std::string("{}") : json_layout(f.layout, 0)) << ",\n"
        << "    \"paths\": " << json_paths(f.paths) << ",\n"
        << "    \"worst_case\": " << json_paths(f.worst_case) << "\n"
        << "  }" << (i + 1 < figs.size() ? "," : "") << "\n";
  }
  out << "}\n";
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"nmpc-bench: closed-loop timing and memory of the generated solvers"};
  int steps = 5000;
  std::string json;
  app.add_option("--steps", steps, "closed-loop RTI steps per solver (>= 5000 for reported figures)");
  app.add_option("--json", json, "also write the figures as JSON to this file");
  std::vector<std::string> only;
  app.add_option("--solver", only,
                 "time only these solvers (h_nmpc, l_nmpc, nmhe, h_nmpc_float, l_nmpc_float; default all)")
      ->check(CLI::IsMember({"h_nmpc", "l_nmpc", "nmhe", "h_nmpc_float", "l_nmpc_float"}));
  bool worst_case = false;
  app.add_flag("--worst-case", worst_case,
               "also force each QP path on every step (active-set change, cold interior point, iteration cap) "
               "and report its time and peak stack");
  CLI11_PARSE(app, argc, argv);

  const double share[3] = {839.795 / M_SQRT2, 853.402 / M_SQRT2, 769.928 / M_SQRT2};
  std::vector<SolverFigures> figs;

  const auto wanted = [&only](const char* name) {
    return only.empty() || std::find(only.begin(), only.end(), name) != only.end();
  };

  // H-NMPC: way points of a 1.5 m square, a new one every 2 s.
  const auto run_high = [&](auto model, const char* name) {
    using Model = decltype(model);
    ControllerBench<Model, nmpc_generated::h_nmpc::Model> h(
        {0, 0, 0, 0.1414, share[0], share[1], share[2], 0, 0}, {6.85e-6},
        [](int s, std::vector<double>& y, std::vector<double>& yN) {
          static const double wp[4][3] = {{1.5, 0, 0.5}, {1.5, 1.5, 0}, {0, 1.5, -0.5}, {0, 0, 0}};
          const double* w = wp[(s / 200) % 4];
          for (int i = 0; i < 3; ++i) y[i] = yN[i] = w[i];
        });
    figs.push_back(h.run(name, steps, worst_case));
  };
  // L-NMPC: attitude steps of 0.3 rad, a new one every second.
  const auto run_low = [&](auto model, const char* name) {
    using Model = decltype(model);
    ControllerBench<Model, nmpc_generated::l_nmpc::Model> l(
        {share[0], share[1], share[2], 0, 0}, {6.85e-6, 3.35e-7},
        [](int s, std::vector<double>& y, std::vector<double>& yN) {
          static const double att[4][3] = {{0.3, 0, 0}, {0, -0.3, 0}, {0, 0, 0.3}, {0, 0, 0}};
          const double* a = att[(s / 100) % 4];
          for (int i = 0; i < 3; ++i) y[i] = yN[i] = a[i];
        });
    figs.push_back(l.run(name, steps, worst_case));
  };
  if (wanted("h_nmpc")) run_high(nmpc_generated::h_nmpc::Model{}, "h_nmpc");
  if (wanted("l_nmpc")) run_low(nmpc_generated::l_nmpc::Model{}, "l_nmpc");
  if (wanted("nmhe")) figs.push_back(run_nmhe(steps, worst_case));
  if (wanted("h_nmpc_float")) run_high(nmpc_generated::h_nmpc_float::Model{}, "h_nmpc_float");
  if (wanted("l_nmpc_float")) run_low(nmpc_generated::l_nmpc_float::Model{}, "l_nmpc_float");

  std::printf("nmpc-bench on %s\n\n", machine().c_str());
  print_table(figs);
  print_layouts(figs);
  if (!json.empty()) write_json(json, figs);
  return 0;
}
