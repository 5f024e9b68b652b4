// nmpc-bench: closed-loop timing and memory of the generated solvers.
//
// Each solver runs >= 5000 RTI steps in closed loop on its own model (RK4 of
// the generated dynamics) with reference changes that move the active set, and
// reports preparation, feedback and total time per step (median, p99, max), QP
// iterations, one Ipopt solve of the same NLP in the same run, the solver
// object's size and the peak stack of one preparation + feedback. The NMHE
// estimates the state of its own model flown by a PD hover controller on the
// estimate, with the spec's measurement noise and K_F, K_tau square waves.
//   nmpc-bench [--steps N] [--json FILE]
#include "h_nmpc_model.hpp"
#include "h_nmpc_solver.h"
#include "l_nmpc_model.hpp"
#include "l_nmpc_solver.h"
#include "nmhe_model.hpp"
#include "nmpc/clock.hpp"
#include "nmpc/mhe_c_api.hpp"
#include "nmpc/rti.hpp"
#include "nmpc/sample_stats.hpp"
#include "sim/ipopt_mhe_reference.hpp"
#include "sim/ipopt_reference.hpp"
#include "stack_meter.hpp"

#include <Eigen/LU>

#include <CLI/CLI.hpp>

#include <algorithm>
#include <cstdio>
#include <cstring>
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

using nmpc::bench::peak_stack_bytes;
using nmpc::bench::thread_baseline_stack;

using Stats = nmpc::SampleStats;
using nmpc::sample_stats;

struct SolverFigures {
  std::string name;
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

// The C API of one generated controller, as function pointers.
struct Api {
  int (*init)();
  int (*set_reference)(int, const double*);
  int (*set_terminal_reference)(const double*);
  int (*set_online_data)(int, const double*);
  int (*set_parameters)(const double*);
  int (*preparation)();
  int (*feedback)(const double*, double*);
  void (*shift)();
  int (*qp_iterations)();
  double (*objective)();
};

// Closed loop of one controller against its own model. `reference(step, y, yN)`
// sets the references of each step.
// The closed-loop figures from the per-step samples (times in us, QP
// iterations) and the count of steps solved on the fast path.
void record_closed_loop(const std::vector<double>& prep, const std::vector<double>& fb,
                        const std::vector<double>& total, const std::vector<double>& qp, int fast,
                        SolverFigures& fig) {
  fig.preparation_us = sample_stats(prep);
  fig.feedback_us = sample_stats(fb);
  fig.total_us = sample_stats(total);
  const Stats q = sample_stats(qp);
  fig.qp_median = q.median;
  fig.qp_max = q.max;
  fig.fast_path_fraction = double(fast) / static_cast<double>(qp.size());
}

template <class Model>
SolverFigures run(const char* name, const Api& api, int steps, const std::vector<double>& od,
                  const std::vector<double>& p,
                  const std::function<void(int, std::vector<double>&, std::vector<double>&)>& reference) {
  using Integrator = nmpc::Rk4Integrator<Model>;
  if (od.size() != static_cast<size_t>(Model::kNod) || p.size() != static_cast<size_t>(Model::kNp)) {
    throw std::invalid_argument(std::string(name) + ": online data or parameters of the wrong size");
  }
  SolverFigures fig;
  fig.name = name;
  fig.steps = steps;
  api.init();
  api.set_online_data(-1, od.data());
  api.set_parameters(p.data());
  std::vector<double> y(Model::kStageReference.begin(), Model::kStageReference.end());
  std::vector<double> yN(Model::kTerminalReference.begin(), Model::kTerminalReference.end());
  typename Integrator::VecX x = Integrator::VecX::Zero();
  typename Integrator::VecU u;
  const Eigen::Map<const typename Integrator::VecP> pv(p.data());
  const Eigen::Map<const typename Integrator::VecOd> odv(od.data());
  std::vector<double> prep, fb, total, qp;
  int fast = 0;
  for (int s = 0; s < steps; ++s) {
    reference(s, y, yN);
    api.set_reference(-1, y.data());
    api.set_terminal_reference(yN.data());
    const std::uint64_t t0 = nmpc::now_ns();
    const int ps = api.preparation();
    const std::uint64_t t1 = nmpc::now_ns();
    const int fs = api.feedback(x.data(), u.data());
    const std::uint64_t t2 = nmpc::now_ns();
    if (ps != NMPC_SUCCESS || fs != NMPC_SUCCESS) ++fig.failures;
    prep.push_back(1e-3 * double(t1 - t0));
    fb.push_back(1e-3 * double(t2 - t1));
    total.push_back(1e-3 * double(t2 - t0));
    qp.push_back(api.qp_iterations());
    if (api.qp_iterations() == 0) ++fast;
    Integrator::simulate(x, u, pv, odv, x);
    api.shift();
  }
  record_closed_loop(prep, fb, total, qp, fast, fig);

  // One Ipopt solve of the NLP of the first step after a reference change
  // (cold start from x0), and RTI iterated to convergence on it for the cost.
  reference(0, y, yN);
  nmpc::sim::IpoptReference<Model> ipopt;
  ipopt.set_initial_state(Integrator::VecX::Zero());
  ipopt.set_parameters(pv);
  ipopt.set_online_data(typename Integrator::VecOd(odv));
  ipopt.set_stage_references(Eigen::Map<const typename nmpc::sim::IpoptReference<Model>::VecY>(y.data()));
  ipopt.set_terminal_reference(Eigen::Map<const typename nmpc::sim::IpoptReference<Model>::VecYN>(yN.data()));
  const auto result = ipopt.solve();
  fig.ipopt_us = result.solve_time_us;
  fig.ipopt_iterations = result.iterations;
  fig.ipopt_objective = result.objective;

  api.init();
  api.set_online_data(-1, od.data());
  api.set_parameters(p.data());
  api.set_reference(-1, y.data());
  api.set_terminal_reference(yN.data());
  x.setZero();
  for (int i = 0; i < 50; ++i) {
    api.preparation();
    api.feedback(x.data(), u.data());
  }
  api.preparation();
  fig.rti_objective = api.objective();

  fig.object_bytes = sizeof(nmpc::RtiSolver<Model>);
  const size_t base = thread_baseline_stack();
  const size_t used = peak_stack_bytes([&] {
    api.preparation();
    api.feedback(x.data(), u.data());
  });
  fig.stack_bytes = used > base ? used - base : 0;
  return fig;
}

// The NMHE in the loop: its own model (RK4 of the generated dynamics, the
// parameters held as states) at hover, a PD controller on the estimate
// (altitude and position through thrust and attitude set-points, mapped to
// rotor speeds and tilt by the inverse of the model's input Jacobian at the
// trim), measurements with the spec's noise, and K_F, K_tau square waves of
// +-20 % (period 4 s, K_tau a quarter period behind).
SolverFigures run_nmhe(int steps) {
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
  VecX x = VecX::Zero();
  x(2) = 1.5;
  x(6) = phi_trim;
  x(12) = x(13) = 1.0;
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

  api.init();
  VecU u = u_trim, u_prev = u_trim;
  Solver::VecY z;
  VecX x_hat;
  std::vector<double> prep, fb, total, qp;
  int fast = 0;
  for (int s = 0; s < steps; ++s) {
    const double t = s * Model::kIntervalS;
    for (int i = 0; i < 12; ++i) z(i) = x(i) + sigma[i] * normal(rng);
    for (int i = 0; i < 4; ++i) z(12 + i) = u_prev(i) + sigma[12 + i] * normal(rng);
    const std::uint64_t t0 = nmpc::now_ns();
    const int ps = api.preparation();
    const std::uint64_t t1 = nmpc::now_ns();
    const int ms = api.push_measurement(z.data());
    const int fs = api.feedback(x_hat.data());
    const std::uint64_t t2 = nmpc::now_ns();
    if (ps != NMPC_SUCCESS || ms != NMPC_SUCCESS || fs != NMPC_SUCCESS) ++fig.failures;
    prep.push_back(1e-3 * double(t1 - t0));
    fb.push_back(1e-3 * double(t2 - t1));
    total.push_back(1e-3 * double(t2 - t0));
    qp.push_back(api.qp_iterations());
    if (api.qp_iterations() == 0) ++fast;
    // The controller sees the estimate (solver units = SI for the 12 states).
    u = control(Solver::to_solver_units(x_hat));
    x(12) = t < 2.0 ? 1.0 : square(t, 0.0);
    x(13) = t < 3.0 ? 1.0 : square(t, 1.0);
    Integrator::simulate(x, u, Integrator::VecP(), Integrator::VecOd(), x);
    u_prev = u;
  }
  record_closed_loop(prep, fb, total, qp, fast, fig);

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
  const size_t base = thread_baseline_stack();
  const size_t used = peak_stack_bytes([&] {
    api.preparation();
    api.push_measurement(z.data());
    api.feedback(x_hat.data());
  });
  fig.stack_bytes = used > base ? used - base : 0;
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
}

std::string json_stats(const Stats& s) {
  std::ostringstream o;
  o << "{\"median\": " << s.median << ", \"p99\": " << s.p99 << ", \"max\": " << s.max << "}";
  return o.str();
}

void write_json(const std::string& path, const std::vector<SolverFigures>& figs) {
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
        << "    \"failures\": " << f.failures << ",\n"
        << "    \"memory_bytes\": {\"object\": " << f.object_bytes << ", \"stack\": " << f.stack_bytes << "}\n"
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
  app.add_option("--solver", only, "time only these solvers (h_nmpc, l_nmpc, nmhe; default all)")
      ->check(CLI::IsMember({"h_nmpc", "l_nmpc", "nmhe"}));
  CLI11_PARSE(app, argc, argv);

  const double share[3] = {839.795 / M_SQRT2, 853.402 / M_SQRT2, 769.928 / M_SQRT2};
  std::vector<SolverFigures> figs;

  const auto wanted = [&only](const char* name) {
    return only.empty() || std::find(only.begin(), only.end(), name) != only.end();
  };

  // H-NMPC: way points of a 1.5 m square, a new one every 2 s.
  const Api h{h_nmpc_init, h_nmpc_set_reference, h_nmpc_set_terminal_reference, h_nmpc_set_online_data,
              h_nmpc_set_parameters, h_nmpc_preparation, h_nmpc_feedback, h_nmpc_shift,
              h_nmpc_get_qp_iterations, h_nmpc_get_objective};
  if (wanted("h_nmpc")) figs.push_back(run<nmpc_generated::h_nmpc::Model>(
      "h_nmpc", h, steps, {0, 0, 0, 0.1414, share[0], share[1], share[2], 0, 0}, {6.85e-6},
      [](int s, std::vector<double>& y, std::vector<double>& yN) {
        static const double wp[4][3] = {{1.5, 0, 0.5}, {1.5, 1.5, 0}, {0, 1.5, -0.5}, {0, 0, 0}};
        const double* w = wp[(s / 200) % 4];
        for (int i = 0; i < 3; ++i) y[i] = yN[i] = w[i];
      }));

  // L-NMPC: attitude steps of 0.3 rad, a new one every second.
  const Api l{l_nmpc_init, l_nmpc_set_reference, l_nmpc_set_terminal_reference, l_nmpc_set_online_data,
              l_nmpc_set_parameters, l_nmpc_preparation, l_nmpc_feedback, l_nmpc_shift,
              l_nmpc_get_qp_iterations, l_nmpc_get_objective};
  if (wanted("l_nmpc")) figs.push_back(run<nmpc_generated::l_nmpc::Model>(
      "l_nmpc", l, steps, {share[0], share[1], share[2], 0, 0}, {6.85e-6, 3.35e-7},
      [](int s, std::vector<double>& y, std::vector<double>& yN) {
        static const double att[4][3] = {{0.3, 0, 0}, {0, -0.3, 0}, {0, 0, 0.3}, {0, 0, 0}};
        const double* a = att[(s / 100) % 4];
        for (int i = 0; i < 3; ++i) y[i] = yN[i] = a[i];
      }));

  if (wanted("nmhe")) figs.push_back(run_nmhe(steps));

  std::printf("nmpc-bench on %s\n\n", machine().c_str());
  print_table(figs);
  if (!json.empty()) write_json(json, figs);
  return 0;
}
