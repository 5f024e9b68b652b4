// OCP QP solver for real-time iterations: a Riccati solve on the predicted
// active set, checked for optimality, with the interior-point method as fallback.
//
// In an RTI loop the active set rarely changes from one sample to the next. The
// QP of a real-time iteration is written in deltas around the previous (shifted)
// solution, so a control bound that was active there has lbu_k ~ 0 or ubu_k ~ 0
// now. prepare() fixes those controls at their bounds and factorises the
// equality-constrained LQ problem by a backward Riccati recursion; it needs no
// x0, so it belongs to the RTI preparation phase. solve() then only rolls the
// affine feedback law forward from x0 (O(N NX (NX + NU))) and checks the KKT
// conditions of the full QP: the free controls and the states inside their
// bounds, the multipliers of the fixed controls non-negative. If they hold, the
// result is the exact QP solution; if not (the active set changed), solve() runs
// OcpQpIpm on the same data, whose solution predicts the next active set.
//
// Sizes are fixed at compile time; no allocation, no exceptions. The data
// conventions, multiplier signs and preconditions are those of OcpQpIpm
// (ocp_qp_ipm.hpp).
#pragma once

#include <Eigen/Core>

#include <array>
#include <cmath>

#include "nmpc/ocp_qp.hpp"
#include "nmpc/ocp_qp_ipm.hpp"
#include "nmpc/small_cholesky.hpp"

namespace nmpc {

struct OcpQpActiveSetOptions {
  // A control bound counts as active in the guess when the delta bound is
  // within this of zero, relative to max(1, |bound|).
  double active_tolerance = 1e-7;
  // Tolerances of the optimality check: bound violation (relative to
  // max(1, |bound|)) and multiplier sign (relative to max(1, |gradient|)).
  double primal_tolerance = 1e-9;
  double dual_tolerance = 1e-9;
};

template <int NX_, int NU_, int N_>
class OcpQpActiveSetRiccati {
 public:
  static constexpr int NX = NX_, NU = NU_, N = N_;
  using Qp = OcpQp<NX, NU, N>;
  using Solution = OcpQpSolution<NX, NU, N>;
  using Fallback = OcpQpIpm<NX, NU, N>;

  // Which path the last solve() took.
  enum class Path { kNone, kPredictedActiveSet, kInteriorPoint };

  OcpQpActiveSetRiccati() = default;

  // Predicts the active set from the data and factorises the LQ problem with
  // those controls fixed. Call after the data (all but x0) is final.
  void prepare(const Qp& qp) {
    prepared_ = factorise(qp);
  }

  // Solves qp (prepared or not) into sol.
  QpStatus solve(const Qp& qp, Solution& sol) {
    if (prepared_ && rollout(qp, sol) && optimal(qp, sol)) {
      path_ = Path::kPredictedActiveSet;
      iterations_ = 0;
      prepared_ = false;
      return QpStatus::kSuccess;
    }
    prepared_ = false;
    path_ = Path::kInteriorPoint;
    const QpStatus s = ipm_.solve(qp, sol);
    iterations_ = ipm_.iterations();
    return s;
  }

  // Interior-point iterations of the last solve (0 on the predicted active set).
  int iterations() const { return iterations_; }
  Path last_path() const { return path_; }
  OcpQpActiveSetOptions& options() { return options_; }
  Fallback& fallback() { return ipm_; }

 private:
  using VecX = typename Qp::VecX;
  using VecU = typename Qp::VecU;
  using MatXX = typename Qp::MatXX;
  using MatXU = typename Qp::MatXU;
  using MatUX = typename Qp::MatUX;
  using MatUU = typename Qp::MatUU;

  static double scale(double v) { return std::isfinite(v) ? std::max(1.0, std::fabs(v)) : 1.0; }

  // Backward Riccati recursion of the LQ problem with the predicted active
  // controls fixed: u_i = c_i enters as data (B c moves into b, the cross terms
  // into the gradients), and row i of the stage becomes u_i = c_i.
  bool factorise(const Qp& qp) {
    for (int k = 0; k < N; ++k) {
      for (int i = 0; i < NU; ++i) {
        const double lb = qp.lbu[k](i), ub = qp.ubu[k](i);
        fixed_[k][i] = 0;
        if (std::fabs(lb) <= options_.active_tolerance * scale(lb)) fixed_[k][i] = -1;
        if (std::fabs(ub) <= options_.active_tolerance * scale(ub)) fixed_[k][i] = 1;
        c_[k](i) = fixed_[k][i] < 0 ? lb : (fixed_[k][i] > 0 ? ub : 0.0);
      }
    }
    P_[N] = qp.Q[N];
    p_[N] = qp.q[N];
    for (int k = N - 1; k >= 0; --k) {
      MatXU B = qp.B[k];
      MatUX S = qp.S[k];
      MatUU R = qp.R[k];
      VecU r = qp.r[k];
      VecX b = qp.b[k];
      VecX q = qp.q[k];
      for (int i = 0; i < NU; ++i) {
        if (!fixed_[k][i]) continue;
        const double c = c_[k](i);
        b += B.col(i) * c;
        q += S.row(i).transpose() * c;
        r += R.col(i) * c;
        B.col(i).setZero();
        S.row(i).setZero();
        R.row(i).setZero();
        R.col(i).setZero();
        R(i, i) = 1.0;
        r(i) = -c;
      }
      // lazyProduct throughout: Eigen would send these small fixed sizes through
      // its general (GEMM) kernel.
      PB_ = P_[k + 1].lazyProduct(B);
      G_ = R + B.transpose().lazyProduct(PB_);
      H_ = S + PB_.transpose().lazyProduct(qp.A[k]);
      w_ = P_[k + 1] * b + p_[k + 1];
      g_ = r;
      g_.noalias() += B.transpose() * w_;
      if (!cholesky_in_place(G_)) return false;
      K_[k] = -H_;
      cholesky_solve_in_place(G_, K_[k]);
      kff_[k] = -g_;
      cholesky_solve_in_place(G_, kff_[k]);
      PA_ = P_[k + 1].lazyProduct(qp.A[k]);
      P_[k] = qp.Q[k] + qp.A[k].transpose().lazyProduct(PA_) + H_.transpose().lazyProduct(K_[k]);
      P_[k] = 0.5 * (P_[k] + P_[k].transpose()).eval();
      p_[k] = q;
      p_[k].noalias() += qp.A[k].transpose() * w_;
      p_[k].noalias() += H_.transpose() * kff_[k];
    }
    return P_[0].allFinite() && p_[0].allFinite();
  }

  bool rollout(const Qp& qp, Solution& sol) {
    if (qp.x0_fixed) {
      sol.x[0] = qp.x0;
    } else {
      MatXX L = P_[0];
      if (!cholesky_in_place(L)) return false;
      sol.x[0] = -p_[0];
      cholesky_solve_in_place(L, sol.x[0]);
    }
    for (int k = 0; k < N; ++k) {
      sol.u[k].noalias() = K_[k] * sol.x[k];
      sol.u[k] += kff_[k];
      sol.x[k + 1] = qp.b[k];
      sol.x[k + 1].noalias() += qp.A[k] * sol.x[k];
      sol.x[k + 1].noalias() += qp.B[k] * sol.u[k];
      sol.pi[k] = p_[k + 1];
      sol.pi[k].noalias() += P_[k + 1] * sol.x[k + 1];
    }
    return sol.x[N].allFinite();
  }

  // KKT of the full QP at the rollout; fills the bound multipliers.
  bool optimal(const Qp& qp, Solution& sol) const {
    const double tp = options_.primal_tolerance, td = options_.dual_tolerance;
    for (int k = 0; k <= N; ++k) {
      sol.lam_lbx[k].setZero();
      sol.lam_ubx[k].setZero();
      if (k == 0 && qp.x0_fixed) continue;
      for (int i = 0; i < NX; ++i) {
        const double x = sol.x[k](i), lb = qp.lbx[k](i), ub = qp.ubx[k](i);
        if (x < lb - tp * scale(lb) || x > ub + tp * scale(ub)) return false;
      }
    }
    for (int k = 0; k < N; ++k) {
      sol.lam_lbu[k].setZero();
      sol.lam_ubu[k].setZero();
      VecU grad = qp.r[k];
      grad.noalias() += qp.R[k] * sol.u[k];
      grad.noalias() += qp.S[k] * sol.x[k];
      grad.noalias() += qp.B[k].transpose() * sol.pi[k];
      for (int i = 0; i < NU; ++i) {
        const double u = sol.u[k](i), lb = qp.lbu[k](i), ub = qp.ubu[k](i);
        if (fixed_[k][i] == 0) {
          if (u < lb - tp * scale(lb) || u > ub + tp * scale(ub)) return false;
        } else if (fixed_[k][i] < 0) {
          if (grad(i) < -td * scale(grad(i))) return false;  // pushing away from the lower bound
          sol.lam_lbu[k](i) = std::max(0.0, grad(i));
        } else {
          if (grad(i) > td * scale(grad(i))) return false;
          sol.lam_ubu[k](i) = std::max(0.0, -grad(i));
        }
      }
    }
    return true;
  }

  OcpQpActiveSetOptions options_;
  Fallback ipm_;
  // The prepared factorisation: u_k = K_k x_k + kff_k, pi_k = P_{k+1} x_{k+1} + p_{k+1}.
  std::array<MatXX, N + 1> P_;
  std::array<VecX, N + 1> p_;
  std::array<MatUX, N> K_;
  std::array<VecU, N> kff_;
  std::array<std::array<signed char, NU>, N> fixed_{};  // -1 lower, +1 upper, 0 free
  std::array<VecU, N> c_;
  // Workspace of the recursion.
  MatXU PB_;
  MatXX PA_;
  MatUU G_;
  MatUX H_;
  VecX w_;
  VecU g_;
  bool prepared_ = false;
  Path path_ = Path::kNone;
  int iterations_ = 0;
};

}  // namespace nmpc
