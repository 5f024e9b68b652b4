// Dense reference for the stage-structured QP (nmpc/ocp_qp.hpp), for tests of
// the structured solvers: it stacks all decision variables, treats a given
// active set as equalities and solves the stacked KKT system by Eigen's sparse
// LU, and checks the KKT conditions of a solution from dense matrices that
// share no code with the Riccati recursions. Variables w = [x_0 (if free), u_0,
// x_1, u_1, ..., x_N]. (Sparse, not dense, LU: the stacked system is banded,
// and at the estimator's size, ~1 800 rows, a dense LU took most of the QP
// tests' time, 4-5 minutes of them under qemu-aarch64.)
#pragma once

#include "nmpc/ocp_qp.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <Eigen/SparseLU>

#include <cmath>
#include <limits>
#include <string>
#include <utility>
#include <vector>

namespace nmpc::test {

using Eigen::MatrixXd;
using Eigen::VectorXd;

inline double infNorm(const VectorXd& v) { return v.size() ? v.lpNorm<Eigen::Infinity>() : 0.0; }

template <int NX, int NU, int N, bool SharedHessian = false, bool StateBounds = true>
struct DenseQp {
  using Qp = OcpQp<NX, NU, N, SharedHessian, StateBounds>;
  using Sol = OcpQpSolution<NX, NU, N, StateBounds>;
  int n = 0;
  std::vector<int> xo, uo;  // offsets, xo[0] = -1 with x0_fixed
  MatrixXd H, C;            // cost Hessian; dynamics rows C w = d
  VectorXd g, d;

  explicit DenseQp(const Qp& qp) : xo(N + 1, -1), uo(N, -1) {
    for (int k = 0; k < N; ++k) {
      if (k > 0 || !qp.x0_fixed) { xo[k] = n; n += NX; }
      uo[k] = n; n += NU;
    }
    xo[N] = n; n += NX;
    H = MatrixXd::Zero(n, n);
    g = VectorXd::Zero(n);
    C = MatrixXd::Zero(N * NX, n);
    d = VectorXd::Zero(N * NX);
    for (int k = 0; k < N; ++k) {
      const int u = uo[k], x = xo[k];
      H.block(u, u, NU, NU) += qp.R[k];
      g.segment(u, NU) += qp.r[k];
      if (x >= 0) {
        H.block(x, x, NX, NX) += qp.Q[k];
        H.block(u, x, NU, NX) += qp.S[k];
        H.block(x, u, NX, NU) += qp.S[k].transpose();
        g.segment(x, NX) += qp.q[k];
        C.block(k * NX, x, NX, NX) = qp.A[k];
      } else {
        g.segment(u, NU) += qp.S[k] * qp.x0;
      }
      C.block(k * NX, u, NX, NU) = qp.B[k];
      C.block(k * NX, xo[k + 1], NX, NX) = -MatrixXd::Identity(NX, NX);
      d.segment(k * NX, NX) = -qp.b[k];
      if (x < 0) d.segment(k * NX, NX) -= qp.A[k] * qp.x0;
    }
    H.block(xo[N], xo[N], NX, NX) += qp.Q[N];
    g.segment(xo[N], NX) += qp.q[N];
  }

  // Stacked bound data and the solver's values, in the order of w.
  struct Stacked { VectorXd w, lb, ub, lam_lb, lam_ub, pi; };
  Stacked stack(const Qp& qp, const Sol& sol) const {
    Stacked s{VectorXd(n), VectorXd(n), VectorXd(n), VectorXd(n), VectorXd(n), VectorXd(N * NX)};
    for (int k = 0; k <= N; ++k) {
      if (xo[k] >= 0) {
        s.w.segment(xo[k], NX) = sol.x[k];
        if constexpr (StateBounds) {
          s.lb.segment(xo[k], NX) = qp.lbx[k];
          s.ub.segment(xo[k], NX) = qp.ubx[k];
          s.lam_lb.segment(xo[k], NX) = sol.lam_lbx[k];
          s.lam_ub.segment(xo[k], NX) = sol.lam_ubx[k];
        } else {  // none: the dense problem's state bounds are infinite
          s.lb.segment(xo[k], NX).setConstant(-std::numeric_limits<double>::infinity());
          s.ub.segment(xo[k], NX).setConstant(std::numeric_limits<double>::infinity());
          s.lam_lb.segment(xo[k], NX).setZero();
          s.lam_ub.segment(xo[k], NX).setZero();
        }
      }
      if (k < N) {
        s.w.segment(uo[k], NU) = sol.u[k];
        s.lb.segment(uo[k], NU) = qp.lbu[k];
        s.ub.segment(uo[k], NU) = qp.ubu[k];
        s.lam_lb.segment(uo[k], NU) = sol.lam_lbu[k];
        s.lam_ub.segment(uo[k], NU) = sol.lam_ubu[k];
        s.pi.segment(k * NX, NX) = sol.pi[k];
      }
    }
    return s;
  }
};

struct DenseResult {
  VectorXd w, pi, lam_lb, lam_ub;
  int active = 0;
};

// Equality-constrained KKT solve with the bounds in `active_lb/ub` as equalities.
template <class D>
DenseResult denseSolve(const D& dq, const VectorXd& lb, const VectorXd& ub,
                       const std::vector<bool>& active_lb, const std::vector<bool>& active_ub) {
  const int n = dq.n, me = static_cast<int>(dq.C.rows());
  std::vector<std::pair<int, int>> rows;  // (variable, +1 lower / -1 upper)
  for (int i = 0; i < n; ++i) {
    if (lb(i) == ub(i) && (active_lb[i] || active_ub[i])) {
      rows.push_back({i, 0});  // one equality; the sign of nu picks the side
      continue;
    }
    if (active_lb[i]) rows.push_back({i, 1});
    if (active_ub[i]) rows.push_back({i, -1});
  }
  const int ma = static_cast<int>(rows.size()), m = me + ma;
  std::vector<Eigen::Triplet<double>> entries;
  VectorXd rhs = VectorXd::Zero(n + m);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i)
      if (dq.H(i, j) != 0.0) entries.emplace_back(i, j, dq.H(i, j));
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < me; ++i)
      if (dq.C(i, j) != 0.0) {
        entries.emplace_back(n + i, j, dq.C(i, j));
        entries.emplace_back(j, n + i, dq.C(i, j));
      }
  rhs.head(n) = -dq.g;
  rhs.segment(n, me) = dq.d;
  for (int j = 0; j < ma; ++j) {
    const int i = rows[j].first;
    entries.emplace_back(i, n + me + j, 1.0);
    entries.emplace_back(n + me + j, i, 1.0);
    rhs(n + me + j) = rows[j].second >= 0 ? lb(i) : ub(i);
  }
  Eigen::SparseMatrix<double> K(n + m, n + m);
  K.setFromTriplets(entries.begin(), entries.end());
  Eigen::SparseLU<Eigen::SparseMatrix<double>> lu;
  lu.compute(K);
  EXPECT_EQ(lu.info(), Eigen::Success) << "dense reference: singular KKT matrix";
  const VectorXd sol = lu.solve(rhs);
  // The reference is only as good as its residual (the tests compare to 1e-8).
  EXPECT_LE(infNorm(K * sol - rhs), 1e-10 * (1.0 + infNorm(rhs))) << "dense reference: residual";
  DenseResult r;
  r.w = sol.head(n);
  r.pi = sol.segment(n, me);
  r.lam_lb = VectorXd::Zero(n);
  r.lam_ub = VectorXd::Zero(n);
  // L = f + nu'(e_i'w - bound): nu = -lam_lb for a lower, +lam_ub for an upper.
  for (int j = 0; j < ma; ++j) {
    const double nu = sol(n + me + j);
    const int i = rows[j].first;
    if (rows[j].second > 0) r.lam_lb(i) = -nu;
    else if (rows[j].second < 0) r.lam_ub(i) = nu;
    else (nu < 0 ? r.lam_lb(i) : r.lam_ub(i)) = std::abs(nu);
  }
  r.active = ma;
  return r;
}

// KKT conditions of the solver's output, from the dense data alone.
template <class D, class S>
void expectKkt(const D& dq, const S& s, double tol) {
  const VectorXd stat = dq.H * s.w + dq.g + dq.C.transpose() * s.pi - s.lam_lb + s.lam_ub;
  EXPECT_LE(infNorm(stat), tol) << "stationarity";
  EXPECT_LE(infNorm(dq.C * s.w - dq.d), tol) << "dynamics";
  for (int i = 0; i < dq.n; ++i) {
    EXPECT_GE(s.lam_lb(i), 0.0);
    EXPECT_GE(s.lam_ub(i), 0.0);
    if (std::isfinite(s.lb(i))) {
      EXPECT_GE(s.w(i) - s.lb(i), -tol) << "lower bound " << i;
      EXPECT_LE(s.lam_lb(i) * std::abs(s.w(i) - s.lb(i)), tol) << "complementarity " << i;
    } else {
      EXPECT_EQ(s.lam_lb(i), 0.0);
    }
    if (std::isfinite(s.ub(i))) {
      EXPECT_GE(s.ub(i) - s.w(i), -tol) << "upper bound " << i;
      EXPECT_LE(s.lam_ub(i) * std::abs(s.ub(i) - s.w(i)), tol) << "complementarity " << i;
    } else {
      EXPECT_EQ(s.lam_ub(i), 0.0);
    }
  }
}

// The dense KKT solve on the active set of s (the bounds whose multiplier
// exceeds their slack) gives the same primal and dual values to tol, with
// non-negative multipliers. Returns the dense result.
template <class D, class S>
DenseResult expectMatchesDenseOnItsActiveSet(const D& dq, const S& s, const std::string& name, double tol) {
  std::vector<bool> alb(dq.n), aub(dq.n);
  for (int i = 0; i < dq.n; ++i) {
    alb[i] = std::isfinite(s.lb(i)) && s.lam_lb(i) > s.w(i) - s.lb(i);
    aub[i] = std::isfinite(s.ub(i)) && s.lam_ub(i) > s.ub(i) - s.w(i);
  }
  const DenseResult r = denseSolve(dq, s.lb, s.ub, alb, aub);
  EXPECT_LE(infNorm(r.w - s.w), tol) << name << " primal";
  EXPECT_LE(infNorm(r.pi - s.pi), tol) << name << " pi";
  EXPECT_LE(infNorm(r.lam_lb - s.lam_lb), tol) << name << " lam_lb";
  EXPECT_LE(infNorm(r.lam_ub - s.lam_ub), tol) << name << " lam_ub";
  // The dense point must itself be optimal: multipliers of the active set >= 0.
  EXPECT_GE(r.lam_lb.minCoeff(), 0.0) << name;
  EXPECT_GE(r.lam_ub.minCoeff(), 0.0) << name;
  return r;
}

// sol is the exact solution of qp: its KKT conditions hold from the dense
// data (to tol / 10), and it matches the dense solve on its active set to tol.
template <class Qp, class Sol>
void expectExactSolution(const Qp& qp, const Sol& sol, const std::string& name, double tol = 1e-8) {
  const DenseQp<Qp::NX, Qp::NU, Qp::N, Qp::kSharedHessian, Qp::kStateBounds> dq(qp);
  const auto s = dq.stack(qp, sol);
  {
    SCOPED_TRACE(name);
    expectKkt(dq, s, 0.1 * tol);
  }
  expectMatchesDenseOnItsActiveSet(dq, s, name, tol);
}

}  // namespace nmpc::test
