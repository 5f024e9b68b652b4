// RtiSolver on the shipped H-NMPC and L-NMPC: closed loop on the solver's own
// model, exact QP solutions on every path, input validation, status
// semantics (no allocation: test_no_allocation.cpp).
#include "dense_qp.hpp"
#include "nmpc/rti.hpp"

#include "h_nmpc_model.hpp"
#include "l_nmpc_model.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>
#include <memory>

namespace {

using HModel = nmpc_generated::h_nmpc::Model;
using LModel = nmpc_generated::l_nmpc::Model;
using HSolver = nmpc::RtiSolver<HModel>;
using LSolver = nmpc::RtiSolver<LModel>;
// The L-NMPC with run-time state bounds (its OCP file declares none).
using LBoundedSolver =
    nmpc::RtiSolver<LModel, nmpc::OcpQpActiveSetRiccati<LModel::kNx, LModel::kNu, LModel::kN, 16, true, true>>;

// Hover shares of each level (spec section 6): Omega_trim / sqrt(2).
constexpr double kHoverShare[3] = {839.795 / M_SQRT2, 853.402 / M_SQRT2, 769.928 / M_SQRT2};
constexpr double kHoverTilt = 0.1414;

HSolver::VecOd high_online_data() {
  HSolver::VecOd od;
  od << 0, 0, 0, kHoverTilt, kHoverShare[0], kHoverShare[1], kHoverShare[2], 0, 0;  // no disturbance force
  return od;
}

template <class Solver>
bool within_bounds(const Solver& s, const typename Solver::VecU& u) {
  return (u.array() >= s.control_lower_bound().array() - 1e-9).all() &&
         (u.array() <= s.control_upper_bound().array() + 1e-9).all();
}

TEST(RtiSolver, HighLevelFliesPositionStep) {
  static HSolver solver;  // static storage, as on the vehicle
  solver.reset();
  ASSERT_EQ(solver.set_online_data(high_online_data()), nmpc::SolverStatus::kSuccess);
  HSolver::VecY yref;
  yref << 1.5, 0, 0, 0, 0, 0, -0.0414, 0, 0, 0.5 * 1.412 * 9.81;
  ASSERT_EQ(solver.set_reference(yref), nmpc::SolverStatus::kSuccess);
  HSolver::VecYN yN;
  yN << 1.5, 0, 0, 0, 0, 0;
  ASSERT_EQ(solver.set_terminal_reference(yN), nmpc::SolverStatus::kSuccess);

  HSolver::VecX x = HSolver::VecX::Zero();
  const HSolver::VecP p = HSolver::VecP::Constant(6.85e-6);
  const HSolver::VecOd od = high_online_data();
  int max_qp_iterations = 0;
  for (int step = 0; step < 500; ++step) {
    ASSERT_EQ(solver.preparation(), nmpc::SolverStatus::kSuccess) << step;
    ASSERT_EQ(solver.feedback(x), nmpc::SolverStatus::kSuccess) << step;
    max_qp_iterations = std::max(max_qp_iterations, solver.qp_iterations());
    const HSolver::VecU u = solver.u(0);
    ASSERT_TRUE(within_bounds(solver, u)) << step << ": " << u.transpose();
    nmpc::Rk4Integrator<HModel>::simulate(x, u, p, od, x);
    solver.shift();
  }
  std::cout << "final state " << x.transpose() << ", max QP iterations " << max_qp_iterations << "\n";
  EXPECT_NEAR(x(0), 1.5, 0.02);
  EXPECT_NEAR(x(1), 0.0, 0.02);
  EXPECT_NEAR(x(2), 0.0, 0.02);
  EXPECT_LT(x.tail<3>().norm(), 0.02);
}

// The H-NMPC closed loop of nmpc-bench (1.5 m square, a way point every 2 s),
// whose QP at step 625 once ended on the interior-point path ~3e-4 N inside
// the weakly weighted Fz_c's lower bound (weight 0.005) with kSuccess. Around
// it, every QP the RTI solved, and the same QP solved with the repair turned
// off (interior point, then polish), is the exact solution: checked against a
// dense KKT solve at 1e-8.
TEST(RtiSolver, BenchClosedLoopQpsAreExactOnEveryPath) {
  static HSolver solver;
  solver.reset();
  HSolver::VecOd od = high_online_data();
  ASSERT_EQ(solver.set_online_data(od), nmpc::SolverStatus::kSuccess);
  const HSolver::VecP p = HSolver::VecP::Constant(6.85e-6);
  ASSERT_EQ(solver.set_parameters(p), nmpc::SolverStatus::kSuccess);
  HSolver::VecY y;
  HSolver::VecYN yN;
  for (int i = 0; i < HModel::kNy; ++i) y(i) = HModel::kStageReference[i];
  for (int i = 0; i < HModel::kNyN; ++i) yN(i) = HModel::kTerminalReference[i];
  static const double wp[4][3] = {{1.5, 0, 0.5}, {1.5, 1.5, 0}, {0, 1.5, -0.5}, {0, 0, 0}};
  static HSolver::QpSolverType ipm_then_polish, raw_ipm;
  ipm_then_polish.options().max_repair_iterations = 0;
  raw_ipm.options().max_repair_iterations = 0;
  raw_ipm.options().polish_iterations = 0;
  static HSolver::Qp qp;
  static HSolver::QpSolution sol;
  HSolver::VecX x = HSolver::VecX::Zero();
  double raw_ipm_error = 0.0;
  int repaired = 0;
  for (int step = 0; step <= 650; ++step) {
    for (int i = 0; i < 3; ++i) y(i) = yN(i) = wp[(step / 200) % 4][i];
    solver.set_reference(y);
    solver.set_terminal_reference(yN);
    ASSERT_EQ(solver.preparation(), nmpc::SolverStatus::kSuccess) << step;
    ASSERT_EQ(solver.feedback(x), nmpc::SolverStatus::kSuccess) << step;
    if (step >= 600) {
      const std::string name = "step " + std::to_string(step);
      qp = solver.qp();
      nmpc::test::expectExactSolution(qp, solver.qp_solution(), name + " (RTI)");
      repaired += solver.qp_solver().last_path() == decltype(raw_ipm)::Path::kRepairedActiveSet;
      ipm_then_polish.prepare(qp);
      ASSERT_EQ(ipm_then_polish.solve(qp, sol), nmpc::QpStatus::kSuccess) << name;
      EXPECT_TRUE(ipm_then_polish.polished_last() ||
                  ipm_then_polish.last_path() == decltype(raw_ipm)::Path::kPredictedActiveSet) << name;
      nmpc::test::expectExactSolution(qp, sol, name + " (interior point + polish)");
      raw_ipm.solve(qp, sol);
      for (int k = 0; k < HModel::kN; ++k)
        raw_ipm_error = std::max(raw_ipm_error, (sol.u[k] - solver.qp_solution().u[k]).cwiseAbs().maxCoeff());
    }
    nmpc::Rk4Integrator<HModel>::simulate(x, solver.u(0), p, od, x);
    solver.shift();
  }
  EXPECT_GT(repaired, 0) << "the window should exercise the repair";
  std::printf("[rti] steps 600-650: %d repaired; the unpolished interior point is off by up to %.2e\n",
              repaired, raw_ipm_error);
}

// The stage Hessian stored once (the default for the generated controllers,
// whose output Jacobians are constant) is the Gauss-Newton Hessian of every
// stage: the same QPs and steps as a solver that builds one per stage. Equal to
// rounding, not bit for bit: the two instantiations are compiled apart, and
// where the compiler contracts a*b + c into a fused multiply-add (aarch64 GCC
// does by default) it may do so in one and not the other (the gradients
// differed in their last bits there). A wrong shared Hessian is off by O(1).
template <class A, class B>
::testing::AssertionResult near(const A& a, const B& b) {
  const double err = (a - b).cwiseAbs().maxCoeff(), scale = 1.0 + std::max(a.cwiseAbs().maxCoeff(), b.cwiseAbs().maxCoeff());
  if (err <= 1e-12 * scale) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "differ by " << err << " (scale " << scale << ")";
}

TEST(RtiSolver, SharedStageHessianIsEveryStagesHessian) {
  static_assert(HSolver::Qp::kSharedHessian && LSolver::Qp::kSharedHessian, "the controllers share it");
  using PerStage = nmpc::RtiSolver<HModel, nmpc::OcpQpActiveSetRiccati<HModel::kNx, HModel::kNu, HModel::kN>>;
  static_assert(!PerStage::Qp::kSharedHessian, "the reference builds one per stage");
  static HSolver shared;
  static PerStage per_stage;
  shared.reset();
  per_stage.reset();
  const HSolver::VecOd od = high_online_data();
  const HSolver::VecP p = HSolver::VecP::Constant(6.85e-6);
  HSolver::VecY y;
  for (int i = 0; i < HModel::kNy; ++i) y(i) = HModel::kStageReference[i];
  y.head<3>() << 1.5, -1.0, 0.5;
  ASSERT_EQ(shared.set_online_data(od), nmpc::SolverStatus::kSuccess);
  ASSERT_EQ(per_stage.set_online_data(od), nmpc::SolverStatus::kSuccess);
  ASSERT_EQ(shared.set_parameters(p), nmpc::SolverStatus::kSuccess);
  ASSERT_EQ(per_stage.set_parameters(p), nmpc::SolverStatus::kSuccess);
  ASSERT_EQ(shared.set_reference(y), nmpc::SolverStatus::kSuccess);
  ASSERT_EQ(per_stage.set_reference(y), nmpc::SolverStatus::kSuccess);
  HSolver::VecX x = HSolver::VecX::Zero();
  for (int step = 0; step < 40; ++step) {
    ASSERT_EQ(shared.preparation(), nmpc::SolverStatus::kSuccess);
    ASSERT_EQ(per_stage.preparation(), nmpc::SolverStatus::kSuccess);
    for (int k = 0; k <= HModel::kN; ++k) {
      ASSERT_TRUE(near(shared.qp().Q[k], per_stage.qp().Q[k])) << "step " << step << " stage " << k;
      if (k == HModel::kN) break;
      ASSERT_TRUE(near(shared.qp().S[k], per_stage.qp().S[k])) << "step " << step << " stage " << k;
      ASSERT_TRUE(near(shared.qp().R[k], per_stage.qp().R[k])) << "step " << step << " stage " << k;
      ASSERT_TRUE(near(shared.qp().q[k], per_stage.qp().q[k])) << "step " << step << " stage " << k;
    }
    ASSERT_EQ(shared.feedback(x), nmpc::SolverStatus::kSuccess);
    ASSERT_EQ(per_stage.feedback(x), nmpc::SolverStatus::kSuccess);
    ASSERT_TRUE(near(shared.u(0), per_stage.u(0))) << "step " << step;
    nmpc::Rk4Integrator<HModel>::simulate(x, shared.u(0), p, od, x);
    shared.shift();
    per_stage.shift();
  }
}

// The OCP file's qp budgets (generated Model constants) are what the solver runs with.
TEST(RtiSolver, QpBudgetsComeFromTheOcpFile) {
  static HSolver solver;
  EXPECT_EQ(solver.qp_solver().options().max_repair_iterations, HModel::kQpRepairIterations);
  EXPECT_EQ(solver.qp_solver().options().polish_iterations, HModel::kQpPolishIterations);
  EXPECT_EQ(solver.qp_solver().fallback_options().max_iterations, HModel::kQpMaxIterations);
}

TEST(RtiSolver, LowLevelTracksAttitudeSteps) {
  static LSolver solver;
  LSolver::VecOd od;
  od << kHoverShare[0], kHoverShare[1], kHoverShare[2], 0, 0;  // no disturbance moment
  const LSolver::VecP p(6.85e-6, 3.35e-7);
  for (int axis = 0; axis < 3; ++axis) {
    solver.reset();
    ASSERT_EQ(solver.set_online_data(od), nmpc::SolverStatus::kSuccess);
    ASSERT_EQ(solver.set_parameters(p), nmpc::SolverStatus::kSuccess);
    LSolver::VecY yref;
    yref << 0, 0, 0, 0, 0, 0, 595, 605, 544, 0.173;
    yref(axis) = 0.3;
    LSolver::VecYN yN = LSolver::VecYN::Zero();
    yN(axis) = 0.3;
    solver.set_reference(yref);
    solver.set_terminal_reference(yN);
    LSolver::VecX x = LSolver::VecX::Zero();
    for (int step = 0; step < 300; ++step) {
      ASSERT_EQ(solver.preparation(), nmpc::SolverStatus::kSuccess);
      ASSERT_TRUE(nmpc::usable(solver.feedback(x))) << step;
      const LSolver::VecU u = solver.u(0);
      ASSERT_TRUE(within_bounds(solver, u)) << step << ": " << u.transpose();
      nmpc::Rk4Integrator<LModel>::simulate(x, u, p, od, x);
      solver.shift();
    }
    std::cout << "axis " << axis << " final attitude " << x.head<3>().transpose() << "\n";
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(x(i), i == axis ? 0.3 : 0.0, 0.02) << "axis " << axis;
    EXPECT_LT(x.tail<3>().norm(), 0.02);
  }
}

TEST(RtiSolver, RejectsBadInputAndStaysUsable) {
  static LSolver solver;
  solver.reset();
  const double nan = std::nan(""), inf = INFINITY;
  LSolver::VecX x = LSolver::VecX::Zero();
  EXPECT_EQ(solver.set_reference(0, LSolver::VecY::Constant(nan)), nmpc::SolverStatus::kInvalidInput);
  EXPECT_EQ(solver.set_reference(LModel::kN, LSolver::VecY::Zero()), nmpc::SolverStatus::kInvalidInput);
  EXPECT_EQ(solver.set_terminal_reference(LSolver::VecYN::Constant(inf)), nmpc::SolverStatus::kInvalidInput);
  EXPECT_EQ(solver.set_parameters(LSolver::VecP(nan, 1.0)), nmpc::SolverStatus::kInvalidInput);
  EXPECT_EQ(solver.set_online_data(-1, LSolver::VecOd::Zero()), nmpc::SolverStatus::kInvalidInput);
  EXPECT_EQ(solver.set_control_bounds(LSolver::VecU::Constant(1.0), LSolver::VecU::Constant(0.0)),
            nmpc::SolverStatus::kInvalidInput);
  EXPECT_EQ(solver.feedback(x), nmpc::SolverStatus::kNotPrepared);
  ASSERT_EQ(solver.preparation(), nmpc::SolverStatus::kSuccess);
  x(0) = nan;
  EXPECT_EQ(solver.feedback(x), nmpc::SolverStatus::kInvalidInput);
  x(0) = inf;
  EXPECT_EQ(solver.feedback(x), nmpc::SolverStatus::kInvalidInput);
  // Nothing was changed by the rejected calls: the defaults are still in place.
  EXPECT_EQ(solver.parameters()(0), LModel::kParameterDefault[0]);
  EXPECT_EQ(solver.control_upper_bound()(0), LModel::kControlMax[0]);
  x(0) = 0.1;
  EXPECT_EQ(solver.feedback(x), nmpc::SolverStatus::kSuccess);
  EXPECT_TRUE(solver.u(0).allFinite());
}

// A rejected feedback() is the status, not the earlier success; the
// preparation still stands, so a valid x0 then succeeds.
TEST(RtiSolver, RejectedFeedbackIsTheStatus) {
  static LSolver solver;
  solver.reset();
  LSolver::VecX x = LSolver::VecX::Zero();
  ASSERT_EQ(solver.preparation(), nmpc::SolverStatus::kSuccess);
  ASSERT_EQ(solver.feedback(x), nmpc::SolverStatus::kSuccess);
  EXPECT_EQ(solver.feedback(x), nmpc::SolverStatus::kNotPrepared);
  EXPECT_EQ(solver.status(), nmpc::SolverStatus::kNotPrepared);
  ASSERT_EQ(solver.preparation(), nmpc::SolverStatus::kSuccess);
  EXPECT_EQ(solver.status(), nmpc::SolverStatus::kSuccess);
  x(0) = std::nan("");
  EXPECT_EQ(solver.feedback(x), nmpc::SolverStatus::kInvalidInput);
  EXPECT_EQ(solver.status(), nmpc::SolverStatus::kInvalidInput);
  x(0) = 0.0;
  EXPECT_EQ(solver.feedback(x), nmpc::SolverStatus::kSuccess);
  EXPECT_EQ(solver.status(), nmpc::SolverStatus::kSuccess);
}

// State bounds are a compile-time property: the controllers' OCP files bound
// no state, so their QPs store none (the layout's lbx, ubx, lam_lbx, lam_ubx
// and the interior point's state slacks are gone) and set_state_bounds()
// accepts only "none"; a QP solver named with StateBounds takes them.
TEST(RtiSolver, StateBoundsOnlyWhereTheQpHasThem) {
  static_assert(!HSolver::kStateBounds && !LSolver::kStateBounds, "the controllers' OCP files bound no state");
  static_assert(LBoundedSolver::kStateBounds, "named with StateBounds");
  static_assert(std::tuple_size<decltype(LSolver::Qp::lbx)>::value == 0 &&
                    std::tuple_size<decltype(LSolver::QpSolution::lam_lbx)>::value == 0,
                "no storage for state bounds");
  static LSolver solver;
  static LBoundedSolver bounded;
  solver.reset();
  bounded.reset();
  LSolver::VecX lbx = LSolver::VecX::Constant(-INFINITY), ubx = LSolver::VecX::Constant(INFINITY);
  EXPECT_EQ(solver.set_state_bounds(lbx, ubx), nmpc::SolverStatus::kSuccess);
  ubx(0) = 0.6;
  EXPECT_EQ(solver.set_state_bounds(lbx, ubx), nmpc::SolverStatus::kInvalidInput);
  EXPECT_EQ(solver.state_upper_bound()(0), INFINITY) << "a refused bound was stored";
  EXPECT_EQ(bounded.set_state_bounds(lbx, ubx), nmpc::SolverStatus::kSuccess);
  EXPECT_EQ(bounded.state_upper_bound()(0), 0.6);
}

// An infeasible QP (state bounds the dynamics cannot reach from x0 within the
// control bounds) ends the interior-point method in kMaxIterations: that
// iterate is not primal feasible, so it is a failure and nothing is applied
// (it used to be applied as kQpMaxIterations).
TEST(RtiSolver, InfeasibleQpAtTheIterationLimitIsNotUsable) {
  // The L-NMPC's OCP has no state bounds: its QP solver named with them.
  using LSolver = LBoundedSolver;
  static LSolver solver;
  solver.reset();
  LSolver::VecOd od;
  od << kHoverShare[0], kHoverShare[1], kHoverShare[2], 0, 0;
  ASSERT_EQ(solver.set_online_data(od), nmpc::SolverStatus::kSuccess);
  // Roll angle in [0.5, 0.6] rad from node 1 on, from level: out of reach in one interval.
  LSolver::VecX lbx = LSolver::VecX::Constant(-INFINITY), ubx = LSolver::VecX::Constant(INFINITY);
  lbx(0) = 0.5;
  ubx(0) = 0.6;
  ASSERT_EQ(solver.set_state_bounds(lbx, ubx), nmpc::SolverStatus::kSuccess);
  const LSolver::VecU u_before = solver.u(0);
  ASSERT_EQ(solver.preparation(), nmpc::SolverStatus::kSuccess);
  EXPECT_EQ(solver.feedback(LSolver::VecX::Zero()), nmpc::SolverStatus::kQpFailure);
  EXPECT_FALSE(nmpc::usable(solver.status()));
  EXPECT_EQ(solver.qp_solver().last_path(), LSolver::QpSolverType::Path::kInteriorPoint);
  // The same QP on its own: kMaxIterations (the step length collapses before
  // the limit; OcpQpIpm reports both alike), which the solver used to apply.
  nmpc::OcpQpIpmFor<LSolver::Qp> ipm;
  LSolver::QpSolution sol;
  EXPECT_EQ(ipm.solve(solver.qp(), sol), nmpc::QpStatus::kMaxIterations)
      << "not a kMaxIterations QP: the test no longer tests what it says";
  EXPECT_FALSE(nmpc::primal_feasible(solver.qp(), solver.qp_solution(), 1e-6));
  EXPECT_EQ(solver.u(0), u_before) << "the infeasible iterate was applied";
}

// primal_feasible(): the dynamics and the bounds within tol times their scales.
TEST(PrimalFeasible, DynamicsAndBoundsWithinTolerance) {
  using Qp = nmpc::OcpQp<2, 1, 3>;
  Qp qp;
  nmpc::OcpQpSolution<2, 1, 3> sol;
  for (int k = 0; k < 3; ++k) {
    qp.A[k] << 1, 0.1, 0, 1;
    qp.B[k] << 0, 0.1;
    qp.b[k] << 0.5, 0;
    qp.lbu[k].setConstant(-2.0);
    qp.ubu[k].setConstant(2.0);
  }
  qp.x0 << 1, 0;
  sol.x[0] = qp.x0;
  for (int k = 0; k < 3; ++k) {
    sol.u[k].setConstant(1.0);
    sol.x[k + 1] = qp.A[k] * sol.x[k] + qp.B[k] * sol.u[k] + qp.b[k];
  }
  const double tol = 1e-8;  // scales: dynamics max(1, |b|, |x0|) = 1, bounds max(1, 2) = 2
  EXPECT_TRUE(nmpc::primal_feasible(qp, sol, tol));
  auto bad = sol;
  bad.x[2](0) += 2 * tol;  // dynamics residual of intervals 1 and 2
  EXPECT_FALSE(nmpc::primal_feasible(qp, bad, tol));
  bad = sol;
  bad.x[2](0) += 0.5 * tol;
  EXPECT_TRUE(nmpc::primal_feasible(qp, bad, tol));
  bad = sol;
  bad.u[1](0) = 2.0 + 3 * tol;  // the bound (scale 2) is violated by more than 2 tol
  bad.x[2] = qp.A[1] * bad.x[1] + qp.B[1] * bad.u[1] + qp.b[1];
  bad.x[3] = qp.A[2] * bad.x[2] + qp.B[2] * bad.u[2] + qp.b[2];
  EXPECT_FALSE(nmpc::primal_feasible(qp, bad, tol));
  bad = sol;
  bad.x[0](1) = 3 * tol;  // x_0 is fixed at x0
  EXPECT_FALSE(nmpc::primal_feasible(qp, bad, tol));
  bad = sol;
  bad.u[2](0) = std::nan("");
  EXPECT_FALSE(nmpc::primal_feasible(qp, bad, tol));
}

}  // namespace
