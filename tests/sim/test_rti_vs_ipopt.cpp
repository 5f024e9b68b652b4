// The RTI solvers, iterated to convergence on one NLP, reach Ipopt's solution of
// the same NLP (same discretisation, cost, bounds, online data) within 1e-6 in
// scaled states and controls: at hover and in aggressive cases with bounds active.
#include "nmpc/rti.hpp"
#include "sim/ipopt_reference.hpp"

#include "h_nmpc_model.hpp"
#include "l_nmpc_model.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace {

template <class Model>
struct Case {
  typename nmpc::RtiSolver<Model>::VecX x0;
  typename nmpc::RtiSolver<Model>::VecY yref;
  typename nmpc::RtiSolver<Model>::VecYN yN;
  typename nmpc::RtiSolver<Model>::VecOd od;
  typename nmpc::RtiSolver<Model>::VecP p;
};

// Controls scaled by their bound range (1 where unbounded), states by 1.
template <class Model>
double control_scale(int i) {
  const double r = Model::kControlMax[i] - Model::kControlMin[i];
  return std::isfinite(r) ? r : 1.0;
}

template <class Model>
void expect_same_solution(const Case<Model>& c, int expect_active_bounds) {
  static nmpc::RtiSolver<Model> rti;
  rti.reset();
  ASSERT_EQ(rti.set_reference(c.yref), nmpc::SolverStatus::kSuccess);
  ASSERT_EQ(rti.set_terminal_reference(c.yN), nmpc::SolverStatus::kSuccess);
  ASSERT_EQ(rti.set_online_data(c.od), nmpc::SolverStatus::kSuccess);
  ASSERT_EQ(rti.set_parameters(c.p), nmpc::SolverStatus::kSuccess);
  ASSERT_EQ(rti.initialize_state(c.x0), nmpc::SolverStatus::kSuccess);
  // Full Gauss-Newton steps until the step is at the QP tolerance's level (with
  // active bounds the interior-point fallback leaves steps of ~1e-9).
  int iterations = 0;
  for (; iterations < 100; ++iterations) {
    ASSERT_EQ(rti.preparation(), nmpc::SolverStatus::kSuccess);
    ASSERT_EQ(rti.feedback(c.x0), nmpc::SolverStatus::kSuccess) << iterations;
    if (rti.step_norm() < 1e-11) break;
  }
  EXPECT_LT(rti.step_norm(), 1e-7) << "RTI did not converge";

  nmpc::sim::IpoptReference<Model> ipopt;
  ipopt.set_initial_state(c.x0);
  ipopt.set_stage_references(c.yref);
  ipopt.set_terminal_reference(c.yN);
  ipopt.set_online_data(c.od);
  ipopt.set_parameters(c.p);
  const auto r = ipopt.solve();
  ASSERT_TRUE(r.converged) << r.status;

  double dx = 0, du = 0;
  int active = 0;
  for (int k = 0; k <= Model::kN; ++k) dx = std::max(dx, (rti.x(k) - r.X[k]).template lpNorm<Eigen::Infinity>());
  for (int k = 0; k < Model::kN; ++k) {
    for (int i = 0; i < Model::kNu; ++i) {
      du = std::max(du, std::fabs(rti.u(k)(i) - r.U[k](i)) / control_scale<Model>(i));
      const double tol = 1e-7 * control_scale<Model>(i);
      if (std::fabs(r.U[k](i) - Model::kControlMin[i]) < tol || std::fabs(r.U[k](i) - Model::kControlMax[i]) < tol) ++active;
    }
  }
  std::cout << Model::kName << ": " << iterations << " RTI iterations (last step " << rti.step_norm() << "), " << r.iterations << " Ipopt iterations, "
            << active << " active control bounds, max |dx| " << dx << ", max scaled |du| " << du << "\n";
  EXPECT_LT(dx, 1e-6);
  EXPECT_LT(du, 1e-6);
  if (expect_active_bounds) EXPECT_GE(active, expect_active_bounds);
  else EXPECT_EQ(active, 0);
}

using H = nmpc_generated::h_nmpc::Model;
using L = nmpc_generated::l_nmpc::Model;
constexpr double kShare[3] = {839.795 / M_SQRT2, 853.402 / M_SQRT2, 769.928 / M_SQRT2};

Case<H> high_case(double x_target) {
  Case<H> c;
  c.x0.setZero();
  c.yref << x_target, 0, 0, 0, 0, 0, -0.0414, 0, 0, 0.5 * 1.412 * 9.81;
  c.yN << x_target, 0, 0, 0, 0, 0;
  c.od << 0, 0, 0, 0.1414, kShare[0], kShare[1], kShare[2], 0.2, -0.1;  // and a disturbance force [N]
  c.p << 6.85e-6;
  return c;
}

Case<L> low_case(double roll_target) {
  Case<L> c;
  c.x0.setZero();
  c.yref << roll_target, 0, 0, 0, 0, 0, 595, 605, 544, 0.173;
  c.yN << roll_target, 0, 0, 0, 0, 0;
  c.od << kShare[0], kShare[1], kShare[2], 0.02, -0.01;  // and a disturbance moment [N m]
  c.p << 6.85e-6, 3.35e-7;
  return c;
}

TEST(RtiVsIpopt, HighLevelAtHover) { expect_same_solution<H>(high_case(0.0), 0); }
TEST(RtiVsIpopt, HighLevelAggressiveStepWithActiveBounds) { expect_same_solution<H>(high_case(1.5), 1); }
TEST(RtiVsIpopt, LowLevelAtHover) { expect_same_solution<L>(low_case(0.0), 0); }
TEST(RtiVsIpopt, LowLevelAggressiveRollWithActiveBounds) { expect_same_solution<L>(low_case(0.6), 1); }

}  // namespace
