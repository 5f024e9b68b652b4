// The integrator as a template policy of RtiSolver and MheSolver: a second
// scheme, a test-only explicit Euler with its own sensitivity recursion,
// plugged in without editing the engine. Checked against independent
// references: the QP's dynamics blocks against the Euler map's central finite
// differences (not its own sensitivities) and its defects against the Euler
// map itself, and at a small step the closed loop against the default RK4's.
#include "nmpc/mhe.hpp"
#include "nmpc/rti.hpp"

#include "h_nmpc_model.hpp"
#include "l_nmpc_model.hpp"
#include "pendulum_mhe_model.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace {

using nmpc::SolverStatus;

// Explicit Euler, kSubsteps steps per interval: x_{i+1} = x_i + h f(x_i), and
// its exact discrete sensitivities S_{i+1} = S_i + h (f_x S_i + [0 f_u]).
template <class Model, int kSubsteps>
class EulerIntegrator {
 public:
  // A plugged integrator names its types from the same traits as the solvers.
  using Types = nmpc::ModelTypes<Model, double>;
  static constexpr int NX = Types::NX, NU = Types::NU, NP = Types::NP, NOD = Types::NOD;
  using VecX = typename Types::VecX;
  using VecU = typename Types::VecU;
  using VecP = typename Types::VecP;
  using VecOd = typename Types::VecOd;
  using MatXX = typename Types::MatXX;
  using MatXU = typename Types::MatXU;
  static constexpr double kH = Model::kIntervalS / kSubsteps;

  EulerIntegrator() {  // the generated Jacobians write their non-zeros only
    fx_.setZero();
    fu_.setZero();
    fp_.setZero();
  }

  static void simulate(const VecX& x, const VecU& u, const VecP& p, const VecOd& od, VecX& x_next) {
    VecX xi = x, f;
    for (int s = 0; s < kSubsteps; ++s) {
      Model::dynamics(xi.data(), u.data(), p.data(), od.data(), f.data());
      xi += kH * f;
    }
    x_next = xi;
  }

  void integrate(const VecX& x, const VecU& u, const VecP& p, const VecOd& od, VecX& x_next, MatXX& A,
                 MatXU& B) {
    VecX xi = x, f;
    A.setIdentity();
    B.setZero();
    for (int s = 0; s < kSubsteps; ++s) {
      Model::dynamics_jacobian(xi.data(), u.data(), p.data(), od.data(), f.data(), fx_.data(), fu_.data(),
                               fp_.data());
      B += kH * (fx_ * B + fu_);
      A += kH * (fx_ * A);
      xi += kH * f;
    }
    x_next = xi;
  }

 private:
  MatXX fx_;
  MatXU fu_;
  Eigen::Matrix<double, NX, NP> fp_;
};

using HModel = nmpc_generated::h_nmpc::Model;
using LModel = nmpc_generated::l_nmpc::Model;

// Central differences of Integrator::simulate in x and u at (x, u).
template <class Integrator>
void finite_differences(const typename Integrator::VecX& x, const typename Integrator::VecU& u,
                        const typename Integrator::VecP& p, const typename Integrator::VecOd& od,
                        typename Integrator::MatXX& A, typename Integrator::MatXU& B) {
  // Column j of d simulate / d v, v = x or u (perturbed by `perturbed`).
  const auto column = [&](auto v, int j, auto&& perturbed) {
    const double d = 1e-6 * (1.0 + std::fabs(v(j)));
    typename Integrator::VecX plus, minus;
    v(j) += d;
    perturbed(v, plus);
    v(j) -= 2 * d;
    perturbed(v, minus);
    return typename Integrator::VecX((plus - minus) / (2 * d));
  };
  const auto in_x = [&](const typename Integrator::VecX& v, typename Integrator::VecX& out) {
    Integrator::simulate(v, u, p, od, out);
  };
  const auto in_u = [&](const typename Integrator::VecU& v, typename Integrator::VecX& out) {
    Integrator::simulate(x, v, p, od, out);
  };
  for (int j = 0; j < Integrator::NX; ++j) A.col(j) = column(x, j, in_x);
  for (int j = 0; j < Integrator::NU; ++j) B.col(j) = column(u, j, in_u);
}

// The L-NMPC at a tilted, rotating guess with hover-like rotor shares.
template <class Solver>
void set_attitude_problem(Solver& s, typename Solver::VecP& p, typename Solver::VecOd& od) {
  p << 6.85e-6, 1.3e-7;
  od << 420, 430, 380, 0.01, -0.02;
  ASSERT_EQ(s.set_parameters(p), SolverStatus::kSuccess);
  ASSERT_EQ(s.set_online_data(od), SolverStatus::kSuccess);
  for (int k = 0; k <= Solver::N; ++k) {
    typename Solver::VecX x;
    x << 0.2 - 0.01 * k, -0.15 + 0.005 * k, 0.3, 0.8, -0.5, 0.3;
    ASSERT_EQ(s.set_state_guess(k, x), SolverStatus::kSuccess);
  }
  for (int k = 0; k < Solver::N; ++k) {
    typename Solver::VecU u;
    u << 590 + k, 600 - k, 540, 0.17 - 0.004 * k;
    ASSERT_EQ(s.set_control_guess(k, u), SolverStatus::kSuccess);
  }
}

// The QP an RtiSolver with the Euler policy builds holds the Euler map's
// defects and Jacobians, not the RK4's.
TEST(IntegratorPolicy, RtiSolverLinearisesWithThePluggedIntegrator) {
  using Euler = EulerIntegrator<LModel, 3>;
  using Solver = nmpc::RtiSolver<LModel, nmpc::RtiDefaultQpSolver<LModel>, Euler>;
  static_assert(std::is_same_v<Solver::IntegratorType, Euler>);
  static Solver solver;
  Solver::VecP p;
  Solver::VecOd od;
  set_attitude_problem(solver, p, od);
  ASSERT_EQ(solver.preparation(), SolverStatus::kSuccess);
  const auto& qp = solver.qp();
  double worst_b = 0, worst_ab = 0, rk4_gap = 0;
  for (int k = 0; k < Solver::N; ++k) {
    Euler::VecX next, rk4_next;
    Euler::simulate(solver.x(k), solver.u(k), p, od, next);
    nmpc::Rk4Integrator<LModel>::simulate(solver.x(k), solver.u(k), p, od, rk4_next);
    worst_b = std::max(worst_b, (qp.b[k] - (next - solver.x(k + 1))).lpNorm<Eigen::Infinity>());
    rk4_gap = std::max(rk4_gap, (next - rk4_next).lpNorm<Eigen::Infinity>());
    Euler::MatXX A;
    Euler::MatXU B;
    finite_differences<Euler>(solver.x(k), solver.u(k), p, od, A, B);
    worst_ab = std::max({worst_ab, (qp.A[k] - A).norm() / A.norm(), (qp.B[k] - B).norm() / B.norm()});
  }
  EXPECT_LT(worst_b, 1e-13);
  EXPECT_LT(worst_ab, 1e-7);
  // Otherwise the check above could not tell the two schemes apart.
  EXPECT_GT(rk4_gap, 1e-6) << "Euler and RK4 agree: the test cannot see which one the solver used";
}

// Explicit Euler converges to the same flow as the RK4, at first order: the
// H-NMPC's closed loop (position step, each plant step the RK4) with Euler of
// kSubsteps steps per interval against the default RK4 solver; returns the
// largest state difference over the loop.
template <int kSubsteps>
double euler_closed_loop_gap() {
  using Euler = EulerIntegrator<HModel, kSubsteps>;
  using EulerSolver = nmpc::RtiSolver<HModel, nmpc::RtiDefaultQpSolver<HModel>, Euler>;
  using Rk4Solver = nmpc::RtiSolver<HModel>;
  static EulerSolver euler;
  static Rk4Solver rk4;
  Rk4Solver::VecOd od;
  od << 0, 0, 0, 0.1414, 593.8, 603.4, 544.4, 0, 0;
  const Rk4Solver::VecP p = Rk4Solver::VecP::Constant(6.85e-6);
  Rk4Solver::VecY yref;
  yref << 1.0, -0.5, 0.3, 0, 0, 0, -0.0414, 0, 0, 0.5 * 1.412 * 9.81;
  const Rk4Solver::VecYN yN = yref.head<6>();
  EXPECT_EQ(euler.set_online_data(od), SolverStatus::kSuccess);
  EXPECT_EQ(rk4.set_online_data(od), SolverStatus::kSuccess);
  EXPECT_EQ(euler.set_parameters(p), SolverStatus::kSuccess);
  EXPECT_EQ(rk4.set_parameters(p), SolverStatus::kSuccess);
  EXPECT_EQ(euler.set_reference(yref), SolverStatus::kSuccess);
  EXPECT_EQ(rk4.set_reference(yref), SolverStatus::kSuccess);
  EXPECT_EQ(euler.set_terminal_reference(yN), SolverStatus::kSuccess);
  EXPECT_EQ(rk4.set_terminal_reference(yN), SolverStatus::kSuccess);
  Rk4Solver::VecX x_e = Rk4Solver::VecX::Zero(), x_r = x_e;
  double worst_x = 0;
  for (int step = 0; step < 100; ++step) {
    EXPECT_EQ(euler.preparation(), SolverStatus::kSuccess) << step;
    EXPECT_EQ(rk4.preparation(), SolverStatus::kSuccess) << step;
    EXPECT_TRUE(nmpc::usable(euler.feedback(x_e))) << step;
    EXPECT_TRUE(nmpc::usable(rk4.feedback(x_r))) << step;
    nmpc::Rk4Integrator<HModel>::simulate(x_e, euler.u(0), p, od, x_e);
    nmpc::Rk4Integrator<HModel>::simulate(x_r, rk4.u(0), p, od, x_r);
    worst_x = std::max(worst_x, (x_e - x_r).lpNorm<Eigen::Infinity>());
    euler.shift();
    rk4.shift();
  }
  EXPECT_GT(x_r(0), 0.5) << "the loop must move for the comparison to mean anything";
  return worst_x;
}

TEST(IntegratorPolicy, EulerClosedLoopConvergesToRk4AtFirstOrder) {
  const double gap20 = euler_closed_loop_gap<20>(), gap200 = euler_closed_loop_gap<200>();
  std::printf("Euler vs RK4 closed loop, max |dx|: %.3g (T/20), %.3g (T/200)\n", gap20, gap200);
  EXPECT_LT(gap200, 1e-3);
  // First order: ten times the steps, about a tenth of the gap.
  EXPECT_LT(gap200, 0.2 * gap20);
  EXPECT_GT(gap200, 0.05 * gap20);
}

// MheSolver with the Euler policy: its QP's dynamics blocks are the Euler
// map's (finite differences), its process noise w_k is measured against it.
TEST(IntegratorPolicy, MheSolverLinearisesWithThePluggedIntegrator) {
  using PModel = nmpc_generated::pendulum_mhe::Model;
  using Euler = EulerIntegrator<PModel, 2>;
  using Mhe = nmpc::MheSolver<PModel, Euler>;
  static Mhe mhe;
  Euler::VecX x(0.4, 0.0, 1.3);
  Euler::VecU u_prev = Euler::VecU::Zero();
  for (int j = 0; j < 25; ++j) {
    const Euler::VecU u(2.0 * std::sin(3.0 * j * PModel::kIntervalS));
    Mhe::VecY y;
    Eigen::Matrix<double, 3, 3> yx = Eigen::Matrix<double, 3, 3>::Zero();
    Mhe::VecY yu = Mhe::VecY::Zero();
    PModel::stage_output(x.data(), u.data(), nullptr, nullptr, y.data(), yx.data(), yu.data());
    Mhe::VecY z;
    z << y(0), y(1), u_prev(0);
    ASSERT_EQ(mhe.preparation(), SolverStatus::kSuccess);
    ASSERT_EQ(mhe.push_measurement(z), SolverStatus::kSuccess);
    ASSERT_TRUE(nmpc::usable(mhe.feedback())) << j;
    Euler::simulate(x, u, {}, {}, x);
    u_prev = u;
  }
  ASSERT_EQ(mhe.preparation(Mhe::Window::kKeep), SolverStatus::kSuccess);
  const int n = mhe.window_intervals();
  ASSERT_GT(n, 5);
  double worst_ab = 0, worst_w = 0;
  for (int k = 0; k < n; ++k) {
    Euler::MatXX A;
    Euler::MatXU B;
    finite_differences<Euler>(mhe.x(k), mhe.u(k), {}, {}, A, B);
    worst_ab = std::max({worst_ab, (mhe.qp().dense_A(k) - A).norm() / A.norm(),
                         (mhe.qp().dense_Bu(k) - B).norm() / (B.norm() + 1e-300)});
    Euler::VecX next;
    Euler::simulate(mhe.x(k), mhe.u(k), {}, {}, next);
    worst_w = std::max(worst_w, (mhe.w(k) - (mhe.x(k + 1) - next)).lpNorm<Eigen::Infinity>());
  }
  EXPECT_LT(worst_ab, 1e-7);
  EXPECT_LT(worst_w, 1e-14);
}

}  // namespace
