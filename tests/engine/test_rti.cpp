// RtiSolver on the shipped H-NMPC and L-NMPC: closed loop on the solver's own
// model, input validation (no allocation: test_no_allocation.cpp).
#include "nmpc/rti.hpp"

#include "h_nmpc_model.hpp"
#include "l_nmpc_model.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>

namespace {

using HModel = nmpc_generated::h_nmpc::Model;
using LModel = nmpc_generated::l_nmpc::Model;
using HSolver = nmpc::RtiSolver<HModel>;
using LSolver = nmpc::RtiSolver<LModel>;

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

}  // namespace
