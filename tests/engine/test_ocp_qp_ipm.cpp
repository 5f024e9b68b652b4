// Tests of OcpQpIpm against a dense KKT solve, plus status and allocation checks.
//
// The dense reference stacks all decision variables, treats the bounds the IPM
// found active as equalities and solves the resulting KKT system by LU; the KKT
// conditions are also checked from the solution alone, with dense matrices that
// do not share code with the structured solver.

// Eigen's own malloc guard (EigenNoMallocScope) on top of the allocation
// counter; eigen_assert reports it, so NDEBUG is off in this file.
#undef NDEBUG
#define EIGEN_RUNTIME_NO_MALLOC

#include "allocation_counter.hpp"
#include "dense_qp.hpp"
#include "nmpc/ocp_qp_ipm.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <cmath>
#include <cstdio>
#include <iostream>
#include <limits>
#include <memory>
#include <new>
#include <random>
#include <string>
#include <vector>

namespace nmpc {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
using Eigen::MatrixXd;
using Eigen::VectorXd;

using nmpc::test::DenseQp;
using nmpc::test::DenseResult;
using nmpc::test::denseSolve;
using nmpc::test::expectKkt;
using nmpc::test::expectMatchesDenseOnItsActiveSet;
using nmpc::test::infNorm;

// ---------------------------------------------------------------------------
// Random instances.

template <int NX, int NU, int N>
struct Case {
  using Qp = OcpQp<NX, NU, N>;
  using Sol = OcpQpSolution<NX, NU, N>;
  using Ipm = OcpQpIpm<NX, NU, N>;
};

MatrixXd randn(std::mt19937& rng, int rows, int cols) {
  std::normal_distribution<double> nd(0.0, 1.0);
  MatrixXd m(rows, cols);
  for (int j = 0; j < cols; ++j)
    for (int i = 0; i < rows; ++i) m(i, j) = nd(rng);
  return m;
}

// Generic stage: mildly stable random dynamics, random positive definite stage
// Hessian (full coupling S), random linear terms.
template <int NX, int NU, int N>
void randomQp(OcpQp<NX, NU, N>& qp, std::mt19937& rng, bool x0_fixed) {
  qp.clear();
  qp.x0_fixed = x0_fixed;
  for (int k = 0; k <= N; ++k) {
    const MatrixXd w = randn(rng, NX + NU, NX + NU);
    MatrixXd h = w * w.transpose() / (NX + NU) + 0.1 * MatrixXd::Identity(NX + NU, NX + NU);
    qp.Q[k] = h.topLeftCorner(NX, NX);
    qp.q[k] = randn(rng, NX, 1);
    if (k == N) break;
    qp.S[k] = h.bottomLeftCorner(NU, NX);
    qp.R[k] = h.bottomRightCorner(NU, NU);
    qp.r[k] = randn(rng, NU, 1);
    qp.A[k] = 0.95 * MatrixXd::Identity(NX, NX) + 0.3 / std::sqrt(double(NX)) * randn(rng, NX, NX);
    qp.B[k] = 0.5 * randn(rng, NX, NU);
    qp.b[k] = 0.1 * randn(rng, NX, 1);
  }
  qp.x0 = 2.0 * randn(rng, NX, 1);
}

// MHE-shaped stage: measurement cost C'C of rank < NX (so Q_N is singular),
// diagonal noise weights, S = 0, arrival cost on x_0 only.
template <int NX, int NU, int N>
void mheQp(OcpQp<NX, NU, N>& qp, std::mt19937& rng) {
  qp.clear();
  qp.x0_fixed = false;
  const int ny = NX / 2;
  for (int k = 0; k <= N; ++k) {
    const MatrixXd c = randn(rng, ny, NX);
    qp.Q[k] = c.transpose() * c;
    qp.q[k] = -c.transpose() * randn(rng, ny, 1);
    if (k == N) break;
    qp.R[k] = (1.0 + randn(rng, NU, 1).array().abs()).matrix().asDiagonal();
    qp.A[k] = MatrixXd::Identity(NX, NX) + 0.1 / std::sqrt(double(NX)) * randn(rng, NX, NX);
    qp.B[k] = 0.3 * randn(rng, NX, NU);
    qp.b[k] = 0.05 * randn(rng, NX, 1);
  }
  const MatrixXd w = randn(rng, NX, NX);
  qp.Q[0] += w * w.transpose() / NX + 0.5 * MatrixXd::Identity(NX, NX);  // arrival cost
}

// Bounds that cut the unconstrained optimum: on every input component (both
// sides, or one side, per component) at frac of its largest magnitude, and on
// the first n_state_bounded states the same way.
template <int NX, int NU, int N>
void addBounds(OcpQp<NX, NU, N>& qp, const OcpQpSolution<NX, NU, N>& unc, std::mt19937& rng, double frac,
               int n_state_bounded) {
  std::uniform_int_distribution<int> kind(0, 3);
  for (int i = 0; i < NU; ++i) {
    double m = 0.0;
    for (int k = 0; k < N; ++k) m = std::max(m, std::abs(unc.u[k](i)));
    const int t = kind(rng);
    for (int k = 0; k < N; ++k) {
      if (t != 2) qp.lbu[k](i) = -frac * m;
      if (t != 1) qp.ubu[k](i) = frac * m;
    }
  }
  for (int i = 0; i < n_state_bounded; ++i) {
    double m = 0.0;
    for (int k = 1; k <= N; ++k) m = std::max(m, std::abs(unc.x[k](i)));
    for (int k = 0; k <= N; ++k) {
      qp.lbx[k](i) = -frac * m;
      qp.ubx[k](i) = frac * m;
    }
  }
}

// Solves qp with the IPM at the default tolerance and checks KKT; then, at a
// tighter tolerance, rebuilds the dense solution on the IPM's active set and
// compares primal and dual values. (An IPM iterate is off the exact solution
// by about its slack on each active bound, i.e. complementarity / lam, so
// with weakly active bounds (lam ~ 1e-3) the default tol = 1e-10 on
// complementarity guarantees ~1e-7 there, not 1e-8.) Returns the active count.
template <int NX, int NU, int N>
int checkAgainstDense(const OcpQp<NX, NU, N>& qp, const char* name, double tol = 1e-8) {
  auto ipm = std::make_unique<OcpQpIpm<NX, NU, N>>();
  auto sol = std::make_unique<OcpQpSolution<NX, NU, N>>();
  EXPECT_EQ(ipm->solve(qp, *sol), QpStatus::kSuccess) << name;
  const int it_default = ipm->iterations();
  const DenseQp<NX, NU, N> dq(qp);
  expectKkt(dq, dq.stack(qp, *sol), tol);

  ipm->options().tol = 1e-13;
  EXPECT_EQ(ipm->solve(qp, *sol), QpStatus::kSuccess) << name;
  std::cout << "[ipm] " << name << ": " << it_default << " iterations (tol 1e-10), " << ipm->iterations()
            << " (tol 1e-13)\n";
  if (qp.x0_fixed) {
    EXPECT_EQ(sol->x[0], qp.x0);
    EXPECT_EQ(sol->lam_lbx[0].norm() + sol->lam_ubx[0].norm(), 0.0);
  }
  const auto s = dq.stack(qp, *sol);
  expectKkt(dq, s, tol);

  return expectMatchesDenseOnItsActiveSet(dq, s, name, tol).active;
}

template <int NX, int NU, int N>
void randomBoundedCase(unsigned seed, bool x0_fixed, int n_state_bounded, bool mhe, int min_active) {
  std::mt19937 rng(seed);
  auto qp = std::make_unique<OcpQp<NX, NU, N>>();
  if (mhe) mheQp(*qp, rng);
  else randomQp(*qp, rng, x0_fixed);
  auto unc = std::make_unique<OcpQpSolution<NX, NU, N>>();
  auto ipm = std::make_unique<OcpQpIpm<NX, NU, N>>();
  ASSERT_EQ(ipm->solve(*qp, *unc), QpStatus::kSuccess);
  addBounds(*qp, *unc, rng, 0.5, n_state_bounded);
  char name[96];
  std::snprintf(name, sizeof name, "%d/%d/%d seed %u %s%s", NX, NU, N, seed,
                x0_fixed ? "x0 fixed" : "x0 free", mhe ? " (MHE)" : "");
  const int active = checkAgainstDense(*qp, name);
  EXPECT_GE(active, min_active) << name;
  std::cout << "[ipm]   active bounds: " << active << "\n";
}

// ---------------------------------------------------------------------------

TEST(OcpQpIpm, RandomBoundedSmall) {
  for (unsigned seed : {1u, 2u, 3u}) {
    randomBoundedCase<3, 2, 5>(seed, true, 0, false, 1);
    randomBoundedCase<3, 2, 5>(seed, false, 1, false, 1);
  }
}

TEST(OcpQpIpm, RandomBoundedNmpcSize) {
  randomBoundedCase<6, 4, 30>(11, true, 0, false, 10);
  randomBoundedCase<6, 4, 30>(12, false, 0, false, 10);
  randomBoundedCase<6, 4, 30>(13, false, 2, false, 10);
}

TEST(OcpQpIpm, RandomBoundedMheSize) {
  randomBoundedCase<14, 18, 30>(21, true, 2, false, 10);
  randomBoundedCase<14, 18, 30>(22, false, 2, true, 10);
}

TEST(OcpQpIpm, UnconstrainedMatchesDense) {
  std::mt19937 rng(5);
  auto qp = std::make_unique<OcpQp<6, 4, 30>>();
  for (bool fixed : {true, false}) {
    randomQp(*qp, rng, fixed);
    auto sol = std::make_unique<OcpQpSolution<6, 4, 30>>();
    OcpQpIpm<6, 4, 30> ipm;
    ASSERT_EQ(ipm.solve(*qp, *sol), QpStatus::kSuccess);
    EXPECT_LE(ipm.iterations(), 2);
    const DenseQp<6, 4, 30> dq(*qp);
    const auto s = dq.stack(*qp, *sol);
    const std::vector<bool> none(dq.n, false);
    const DenseResult r = denseSolve(dq, s.lb, s.ub, none, none);
    EXPECT_LE(infNorm(r.w - s.w), 1e-10);
    EXPECT_LE(infNorm(r.pi - s.pi), 1e-10);
  }
}

TEST(OcpQpIpm, EqualAndOneSidedBoundsAndX0Bounds) {
  std::mt19937 rng(7);
  auto qp = std::make_unique<OcpQp<3, 2, 5>>();
  randomQp(*qp, rng, false);
  qp->lbu[2](0) = qp->ubu[2](0) = 0.25;     // fixed input
  qp->lbx[0](1) = qp->ubx[0](1) = -0.5;     // fixed component of the free x_0
  qp->ubx[0](0) = -1.0;                     // x_0 bounds apply when x_0 is free
  qp->lbx[3](2) = 0.8;
  checkAgainstDense(*qp, "3/2/5 equal bounds");
  // The same bounds on x_0 are ignored when x_0 is fixed.
  qp->x0_fixed = true;
  qp->x0 << 5.0, 5.0, 5.0;
  checkAgainstDense(*qp, "3/2/5 equal bounds, x0 fixed");
}

TEST(OcpQpIpm, ErrorStatusesAndRecovery) {
  using C = Case<6, 4, 30>;
  std::mt19937 rng(3);
  auto good = std::make_unique<C::Qp>();
  randomQp(*good, rng, true);
  auto sol = std::make_unique<C::Sol>();
  auto ipm = std::make_unique<C::Ipm>();
  ASSERT_EQ(ipm->solve(*good, *sol), QpStatus::kSuccess);
  addBounds(*good, *sol, rng, 0.5, 0);

  auto bad = std::make_unique<C::Qp>(*good);
  bad->lbu[4](1) = 1.0;
  bad->ubu[4](1) = 0.5;
  EXPECT_EQ(ipm->solve(*bad, *sol), QpStatus::kInfeasible);
  *bad = *good;
  bad->lbx[7](0) = kInf;
  EXPECT_EQ(ipm->solve(*bad, *sol), QpStatus::kInfeasible);
  // Bounds on a fixed x_0 are ignored, even empty ones.
  *bad = *good;
  bad->lbx[0](0) = 1.0;
  bad->ubx[0](0) = 0.0;
  EXPECT_EQ(ipm->solve(*bad, *sol), QpStatus::kSuccess);

  // Non-convex: negative definite input weight, no bounds.
  *bad = *good;
  for (int k = 0; k < C::Qp::N; ++k) {
    bad->lbu[k].setConstant(-kInf);
    bad->ubu[k].setConstant(kInf);
  }
  bad->R[10] = -10.0 * C::Qp::MatUU::Identity();
  EXPECT_EQ(ipm->solve(*bad, *sol), QpStatus::kNumericalError);

  const double nan = std::numeric_limits<double>::quiet_NaN();
  *bad = *good;
  bad->Q[5](2, 2) = nan;
  EXPECT_EQ(ipm->solve(*bad, *sol), QpStatus::kNumericalError);
  *bad = *good;
  bad->A[29](0, 3) = nan;
  EXPECT_EQ(ipm->solve(*bad, *sol), QpStatus::kNumericalError);
  *bad = *good;
  bad->ubu[3](0) = nan;
  EXPECT_EQ(ipm->solve(*bad, *sol), QpStatus::kNumericalError);
  *bad = *good;
  bad->x0(1) = kInf;
  EXPECT_EQ(ipm->solve(*bad, *sol), QpStatus::kNumericalError);

  // Iteration limit: last iterate returned, status says so.
  ipm->options().max_iterations = 2;
  EXPECT_EQ(ipm->solve(*good, *sol), QpStatus::kMaxIterations);
  EXPECT_EQ(ipm->iterations(), 2);
  ipm->options().max_iterations = 30;

  // The same object still solves a good instance correctly.
  auto ref = std::make_unique<C::Sol>();
  ASSERT_EQ(C::Ipm().solve(*good, *ref), QpStatus::kSuccess);
  ASSERT_EQ(ipm->solve(*good, *sol), QpStatus::kSuccess);
  for (int k = 0; k < C::Qp::N; ++k) {
    EXPECT_LE(infNorm(sol->u[k] - ref->u[k]), 1e-12);
    EXPECT_LE(infNorm(sol->pi[k] - ref->pi[k]), 1e-12);
  }
  checkAgainstDense(*good, "6/4/30 after errors");
}

// The solution moves far from where the bounds put the start (unconstrained
// optimum ~30 inside [0, 50], start 1 above 0): Mehrotra's corrector used to
// overshoot and cycle here.
TEST(OcpQpIpm, OptimumFarFromStart) {
  for (unsigned seed : {14u, 17u, 19u, 23u}) {
    for (bool fixed : {true, false}) {
      std::mt19937 rng(seed);
      auto qp = std::make_unique<OcpQp<3, 2, 5>>();
      randomQp(*qp, rng, fixed);
      std::bernoulli_distribution coin(0.4);
      for (int k = 0; k < 5; ++k) {
        for (int i = 0; i < 2; ++i) {
          qp->lbu[k](i) = coin(rng) ? 0.0 : -50.0;
          qp->ubu[k](i) = 50.0;
          qp->r[k](i) = -20.0;
        }
      }
      checkAgainstDense(*qp, fixed ? "3/2/5 far optimum, x0 fixed" : "3/2/5 far optimum, x0 free");
    }
  }
}

// Scaling the cost scales the multipliers and nothing else; the iteration
// count should not care much either. (Residuals are scaled by max(1, |q|, |r|),
// so a cost far below 1 needs a tolerance scaled with it for the same relative
// accuracy.)
TEST(OcpQpIpm, CostScaling) {
  using C = Case<6, 4, 30>;
  std::mt19937 rng(8);
  auto qp = std::make_unique<C::Qp>();
  randomQp(*qp, rng, true);
  auto ref = std::make_unique<C::Sol>();
  ASSERT_EQ(C::Ipm().solve(*qp, *ref), QpStatus::kSuccess);
  addBounds(*qp, *ref, rng, 0.5, 0);
  C::Ipm ipm;
  ipm.options().tol = 1e-12;  // so that the comparison below is about scaling only
  ASSERT_EQ(ipm.solve(*qp, *ref), QpStatus::kSuccess);
  const int base = ipm.iterations();
  for (double scale : {1e-3, 1e3}) {
    auto scaled = std::make_unique<C::Qp>(*qp);
    for (int k = 0; k <= C::Qp::N; ++k) {
      scaled->Q[k] *= scale;
      scaled->q[k] *= scale;
      if (k == C::Qp::N) break;
      scaled->R[k] *= scale;
      scaled->S[k] *= scale;
      scaled->r[k] *= scale;
    }
    auto sol = std::make_unique<C::Sol>();
    ipm.options().tol = 1e-12 * std::min(1.0, scale);
    ASSERT_EQ(ipm.solve(*scaled, *sol), QpStatus::kSuccess) << scale;
    std::cout << "[ipm] cost x " << scale << ": " << ipm.iterations() << " iterations (x 1: " << base << ")\n";
    EXPECT_LE(ipm.iterations(), base + 4) << scale;
    for (int k = 0; k < C::Qp::N; ++k) {
      EXPECT_LE(infNorm(sol->u[k] - ref->u[k]), 1e-8) << scale;
      EXPECT_LE(infNorm(sol->pi[k] / scale - ref->pi[k]), 1e-8) << scale;
      EXPECT_LE(infNorm(sol->lam_lbu[k] / scale - ref->lam_lbu[k]), 1e-8) << scale;
      EXPECT_LE(infNorm(sol->lam_ubu[k] / scale - ref->lam_ubu[k]), 1e-8) << scale;
    }
  }
}

TEST(OcpQpIpm, WarmStartConverges) {
  using C = Case<6, 4, 30>;
  std::mt19937 rng(4);
  auto qp = std::make_unique<C::Qp>();
  randomQp(*qp, rng, true);
  auto sol = std::make_unique<C::Sol>();
  C::Ipm ipm;
  ASSERT_EQ(ipm.solve(*qp, *sol), QpStatus::kSuccess);
  addBounds(*qp, *sol, rng, 0.5, 0);
  ASSERT_EQ(ipm.solve(*qp, *sol), QpStatus::kSuccess);
  const int cold = ipm.iterations();
  // Shift the problem a little, as between two control periods.
  qp->x0 *= 1.05;
  auto ref = std::make_unique<C::Sol>();
  ASSERT_EQ(C::Ipm().solve(*qp, *ref), QpStatus::kSuccess);
  ipm.options().warm_start = true;
  ASSERT_EQ(ipm.solve(*qp, *sol), QpStatus::kSuccess);
  std::cout << "[ipm] warm start: " << ipm.iterations() << " iterations (cold " << cold << ")\n";
  for (int k = 0; k < C::Qp::N; ++k) EXPECT_LE(infNorm(sol->u[k] - ref->u[k]), 1e-8);
}

// ---------------------------------------------------------------------------
// No allocation in construction or solve.

template <int NX, int NU, int N>
std::size_t allocationsOfSolve(const OcpQp<NX, NU, N>& qp, OcpQpSolution<NX, NU, N>& sol, QpStatus& status,
                               int& iterations) {
  using Ipm = OcpQpIpm<NX, NU, N>;
  alignas(Ipm) static unsigned char storage[sizeof(Ipm)];  // static storage, as in firmware
  nmpc::test::EigenNoMallocScope scope;
  Ipm* ipm = new (storage) Ipm();
  status = ipm->solve(qp, sol);
  status = ipm->solve(qp, sol);  // and again, reusing the object
  iterations = ipm->iterations();
  ipm->~Ipm();
  {
    Ipm on_stack;
    on_stack.solve(qp, sol);
  }
  return scope.count();
}

TEST(OcpQpIpm, NoAllocation) {
  {
    std::mt19937 rng(31);
    auto qp = std::make_unique<OcpQp<6, 4, 30>>();
    auto sol = std::make_unique<OcpQpSolution<6, 4, 30>>();
    randomQp(*qp, rng, true);
    ASSERT_EQ((OcpQpIpm<6, 4, 30>().solve(*qp, *sol)), QpStatus::kSuccess);
    addBounds(*qp, *sol, rng, 0.5, 0);
    QpStatus st;
    int it = 0;
    EXPECT_EQ(allocationsOfSolve(*qp, *sol, st, it), 0u);
    EXPECT_EQ(st, QpStatus::kSuccess);
  }
  {
    std::mt19937 rng(32);
    auto qp = std::make_unique<OcpQp<14, 18, 30>>();
    auto sol = std::make_unique<OcpQpSolution<14, 18, 30>>();
    mheQp(*qp, rng);
    ASSERT_EQ((OcpQpIpm<14, 18, 30>().solve(*qp, *sol)), QpStatus::kSuccess);
    addBounds(*qp, *sol, rng, 0.5, 2);
    QpStatus st;
    int it = 0;
    EXPECT_EQ(allocationsOfSolve(*qp, *sol, st, it), 0u);
    EXPECT_EQ(st, QpStatus::kSuccess);
  }
}

// The controllers' QP shape: one stage Hessian for all stages, input bounds
// only (the solver then keeps no predictor state step and no refinement
// buffer). Against the dense KKT solve on its active set, x0 fixed and free.
TEST(OcpQpIpm, SharedHessianWithoutStateBoundsMatchesDense) {
  constexpr int NX = 6, NU = 4, N = 30;
  using Qp = OcpQp<NX, NU, N, true, false>;
  using Ipm = OcpQpIpm<NX, NU, N, true, false>;
  for (unsigned seed : {41u, 42u, 43u, 44u}) {
    const bool x0_fixed = seed % 2 == 1;
    std::mt19937 rng(seed);
    auto full = std::make_unique<OcpQp<NX, NU, N>>();
    randomQp(*full, rng, x0_fixed);
    auto qp = std::make_unique<Qp>();
    qp->x0_fixed = x0_fixed;
    qp->x0 = full->x0;
    qp->Q[0] = full->Q[0] + MatrixXd::Identity(NX, NX);  // strictly convex in a free x_0
    qp->S[0] = full->S[0];
    qp->R[0] = full->R[0];
    qp->Q[N] = full->Q[N];
    for (int k = 0; k < N; ++k) {
      qp->A[k] = full->A[k];
      qp->B[k] = full->B[k];
      qp->b[k] = full->b[k];
      qp->q[k] = full->q[k];
      qp->r[k] = full->r[k];
    }
    qp->q[N] = full->q[N];
    auto ipm = std::make_unique<Ipm>();
    auto sol = std::make_unique<OcpQpSolution<NX, NU, N, false>>();
    ASSERT_EQ(ipm->solve(*qp, *sol), QpStatus::kSuccess);
    // Both bounds of every input at half its largest unconstrained magnitude.
    for (int i = 0; i < NU; ++i) {
      double m = 0.0;
      for (int k = 0; k < N; ++k) m = std::max(m, std::abs(sol->u[k](i)));
      for (int k = 0; k < N; ++k) {
        qp->lbu[k](i) = -0.5 * m;
        qp->ubu[k](i) = 0.5 * m;
      }
    }
    ipm->options().tol = 1e-13;
    ASSERT_EQ(ipm->solve(*qp, *sol), QpStatus::kSuccess) << "seed " << seed;
    const DenseQp<NX, NU, N, true, false> dq(*qp);
    const auto s = dq.stack(*qp, *sol);
    expectKkt(dq, s, 1e-8);
    const std::string name = "shared Hessian, no state bounds, seed " + std::to_string(seed);
    EXPECT_GE(expectMatchesDenseOnItsActiveSet(dq, s, name, 1e-8).active, 10) << name;
  }
}

TEST(OcpQpIpm, ReportSizes) {
  std::cout << "[ipm] sizeof OcpQpIpm<3,2,5>    = " << sizeof(OcpQpIpm<3, 2, 5>) << " B\n"
            << "[ipm] sizeof OcpQpIpm<6,4,30>   = " << sizeof(OcpQpIpm<6, 4, 30>) << " B\n"
            << "[ipm] sizeof OcpQpIpm<14,18,30> = " << sizeof(OcpQpIpm<14, 18, 30>) << " B\n";
  EXPECT_LT(sizeof(OcpQpIpm<6, 4, 30>), 40u * 1024u);
}

}  // namespace
}  // namespace nmpc
