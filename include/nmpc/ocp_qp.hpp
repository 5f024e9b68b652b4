// Stage-structured optimal-control QP (the "OCP QP" of acados' layering).
//
//   min  sum_{k=0}^{N-1} 1/2 [x_k;u_k]' [Q_k S_k'; S_k R_k] [x_k;u_k] + q_k'x_k + r_k'u_k
//        + 1/2 x_N' Q_N x_N + q_N' x_N
//   s.t. x_{k+1} = A_k x_k + B_k u_k + b_k,          k = 0..N-1
//        lbx_k <= x_k <= ubx_k,  lbu_k <= u_k <= ubu_k
//        x_0 = x0                                     (only if x0_fixed)
//
// Sized at compile time; an object holds all of its data and never allocates.
// With SharedHessian the stage Hessian blocks Q_k, S_k, R_k (k < N) are one
// block for every stage (stored once: Q[k], S[k], R[k] all name it; Q[N] is
// its own), for problems whose Gauss-Newton Hessian is stage-invariant
// (constant output Jacobians and weights: RtiSolver declares it from the
// generated Model, never from the data).
// With StateBounds false the problem has no state bounds at all and stores
// none: lbx, ubx (and the solution's lam_lbx, lam_ubx) are empty arrays, the
// storage a controller without state constraints does not need (acados'
// idxbx empty; RtiSolver declares it from the generated Model's kStateMin,
// kStateMax).
// Scalar_ (double or float) is that of every block, the solution's too (the
// QP solvers compute in it).
// Bounds that are absent are +-infinity (std::numeric_limits<Scalar>::infinity()).
// With x0_fixed the bounds on x_0 are ignored; without it the cost on x_0 must make
// the problem strictly convex in x_0 (for the MHE: the arrival cost).
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <limits>

#include "nmpc/memory_layout.hpp"

namespace nmpc {

// The blocks of stages 0..N-1 (and, with Terminal, N) indexed by stage: one
// per stage, or with Shared one for all stages < N (and one for N).
template <class T, int N, bool Shared, bool Terminal>
class StageBlocks {
 public:
  static constexpr int kStored = Shared ? 1 + int(Terminal) : N + int(Terminal);
  T& operator[](int k) { return b_[static_cast<std::size_t>(index(k))]; }
  const T& operator[](int k) const { return b_[static_cast<std::size_t>(index(k))]; }

 private:
  static constexpr int index(int k) { return Shared ? (Terminal && k == N ? 1 : 0) : k; }
  std::array<T, kStored> b_;
};

template <int NX_, int NU_, int N_, bool SharedHessian_ = false, bool StateBounds_ = true, class Scalar_ = double>
struct OcpQp {
  using Scalar = Scalar_;
  static constexpr int NX = NX_;
  static constexpr int NU = NU_;
  static constexpr int N = N_;
  static constexpr bool kSharedHessian = SharedHessian_;
  static constexpr bool kStateBounds = StateBounds_;
  // Nodes with state-bound storage: N + 1, or 0 without state bounds.
  static constexpr std::size_t kStateBoundNodes = StateBounds_ ? N_ + 1 : 0;
  using VecX = Eigen::Matrix<Scalar, NX, 1>;
  using VecU = Eigen::Matrix<Scalar, NU, 1>;
  using MatXX = Eigen::Matrix<Scalar, NX, NX>;
  using MatXU = Eigen::Matrix<Scalar, NX, NU>;
  using MatUX = Eigen::Matrix<Scalar, NU, NX>;
  using MatUU = Eigen::Matrix<Scalar, NU, NU>;

  std::array<MatXX, N> A;
  std::array<MatXU, N> B;
  std::array<VecX, N> b;
  StageBlocks<MatXX, N, kSharedHessian, true> Q;  // Q[N] is the terminal weight
  StageBlocks<MatUX, N, kSharedHessian, false> S;
  StageBlocks<MatUU, N, kSharedHessian, false> R;
  std::array<VecX, N + 1> q;
  std::array<VecU, N> r;
  std::array<VecX, kStateBoundNodes> lbx, ubx;  // empty without StateBounds
  std::array<VecU, N> lbu, ubu;
  bool x0_fixed = true;
  VecX x0 = VecX::Zero();

  OcpQp() { clear(); }

  // Zero data, no bounds.
  void clear() {
    constexpr Scalar inf = std::numeric_limits<Scalar>::infinity();
    for (int k = 0; k < N; ++k) {
      A[k].setZero(); B[k].setZero(); b[k].setZero();
      S[k].setZero(); R[k].setZero(); r[k].setZero();
      lbu[k].setConstant(-inf); ubu[k].setConstant(inf);
    }
    for (int k = 0; k <= N; ++k) {
      Q[k].setZero(); q[k].setZero();
    }
    for (auto& v : lbx) v.setConstant(-inf);
    for (auto& v : ubx) v.setConstant(inf);
    x0.setZero();
  }

  // Bytes per data member (memory_layout.hpp).
  template <class V>
  static void layout(V& v) {
    layout_member<decltype(A)>(v, "A");
    layout_member<decltype(B)>(v, "B");
    layout_member<decltype(b)>(v, "b");
    layout_member<decltype(Q)>(v, kSharedHessian ? "Q (shared by the stages)" : "Q");
    layout_member<decltype(S)>(v, kSharedHessian ? "S (shared by the stages)" : "S");
    layout_member<decltype(R)>(v, kSharedHessian ? "R (shared by the stages)" : "R");
    layout_member<decltype(q)>(v, "q");
    layout_member<decltype(r)>(v, "r");
    if constexpr (kStateBounds) layout_group(v, "lbx, ubx", 2 * sizeof(lbx));
    layout_group(v, "lbu, ubu", 2 * sizeof(lbu));
    layout_member<decltype(x0)>(v, "x0");
  }
};

// Primal-dual solution of an OcpQp, for the Lagrangian
//   L = cost + sum_k pi_k' (A_k x_k + B_k u_k + b_k - x_{k+1})
//            - lam_lb' (z - lb) - lam_ub' (ub - z),   z = all x_k, u_k,
// so stationarity in x_k reads Q_k x_k + S_k' u_k + q_k + A_k' pi_k - pi_{k-1}
// - lam_lbx_k + lam_ubx_k = 0 (in u_k: R_k u_k + S_k x_k + r_k + B_k' pi_k
// - lam_lbu_k + lam_ubu_k = 0). pi_k = dJ*/db_k; lam_* >= 0, zero for absent
// bounds and, with x0_fixed, for x_0. See ocp_qp_ipm.hpp. Without
// StateBounds (that of the OcpQp) lam_lbx, lam_ubx are empty. For QPs that
// bound fewer variables (the MHE's MheQpSolution, ocp_qp_forward_riccati.hpp):
// lam_lbx, lam_ubx hold the last NB state components only, and without
// ControlBounds lam_lbu, lam_ubu are empty.
template <int NX_, int NU_, int N_, bool StateBounds_ = true, class Scalar_ = double, int NB_ = NX_,
          bool ControlBounds_ = true>
struct OcpQpSolution {
  using Scalar = Scalar_;
  static constexpr int NX = NX_, NU = NU_, N = N_, NB = NB_;
  static constexpr bool kStateBounds = StateBounds_;
  static constexpr bool kControlBounds = ControlBounds_;
  std::array<Eigen::Matrix<Scalar, NX, 1>, N + 1> x;
  std::array<Eigen::Matrix<Scalar, NU, 1>, N> u;
  std::array<Eigen::Matrix<Scalar, NX, 1>, N> pi;
  std::array<Eigen::Matrix<Scalar, NB, 1>, StateBounds_ ? N + 1 : 0> lam_lbx, lam_ubx;  // components NX-NB..NX-1
  std::array<Eigen::Matrix<Scalar, NU, 1>, ControlBounds_ ? N : 0> lam_lbu, lam_ubu;

  OcpQpSolution() { setZero(); }
  // Uninitialised (no zero fill), for storage that a QP solve overwrites
  // before it is read (RtiSolver's workspace).
  struct Uninitialized {};
  explicit OcpQpSolution(Uninitialized) {}
  void setZero() {
    for (auto& v : x) v.setZero();
    for (auto& v : u) v.setZero();
    for (auto& v : pi) v.setZero();
    for (auto& v : lam_lbx) v.setZero();
    for (auto& v : lam_ubx) v.setZero();
    for (auto& v : lam_lbu) v.setZero();
    for (auto& v : lam_ubu) v.setZero();
  }

  // Bytes per data member (memory_layout.hpp).
  template <class V>
  static void layout(V& v) {
    layout_member<decltype(x)>(v, "x");
    layout_member<decltype(u)>(v, "u");
    layout_member<decltype(pi)>(v, "pi");
    if constexpr (kStateBounds) layout_group(v, "lam_lbx, lam_ubx", 2 * sizeof(lam_lbx));
    if constexpr (kControlBounds) layout_group(v, "lam_lbu, lam_ubu", 2 * sizeof(lam_lbu));
  }
};

namespace detail {
// primal_feasible()'s pieces, shared with the MHE's QP (ocp_qp_forward_riccati.hpp).
// scale := max(scale, |v_i|) over the finite v_i.
template <class V>
void grow_bound_scale(const V& v, double& scale) {
  for (int i = 0; i < v.size(); ++i) {
    if (std::isfinite(v(i))) scale = std::max(scale, double(std::abs(v(i))));
  }
}
// lb - t <= z <= ub + t and z finite, written as !(a <= b) so that NaN fails.
template <class V, class Z>
bool within_bounds(const V& lb, const Z& z, const V& ub, typename V::Scalar t) {
  for (int i = 0; i < z.size(); ++i) {
    if (!(lb(i) - z(i) <= t) || !(z(i) - ub(i) <= t) || !std::isfinite(z(i))) return false;
  }
  return true;
}
}  // namespace detail

// Primal feasibility of a QP iterate within tolerance `tol`, the test that
// makes an iterate returned with kMaxIterations usable (status.hpp): every value
// finite, the dynamics residual within tol max(1, |b|, |x0|) and every bound met
// within tol max(1, |finite bounds|), infinity norms over the horizon (the
// scales of OcpQpIpm's convergence test):
//   |A_k x_k + B_k u_k + b_k - x_{k+1}| and, with x0_fixed, |x_0 - x0|;
//   lbu_k - u_k, u_k - ubu_k and lbx_k - x_k, x_k - ubx_k (x_0 excluded where
//   fixed: its bounds are ignored).
// Optimality is not part of it: a feasible iterate that stopped short of the
// optimum still satisfies the model and the bounds.
template <int NX, int NU, int N, bool SH, bool SB, class Scalar>
bool primal_feasible(const OcpQp<NX, NU, N, SH, SB, Scalar>& qp, const OcpQpSolution<NX, NU, N, SB, Scalar>& sol,
                     double tol) {
  double eq_scale = 1.0, bnd_scale = 1.0;
  const auto bound_scale = [&bnd_scale](const auto& v) { detail::grow_bound_scale(v, bnd_scale); };
  for (int k = 0; k < N; ++k) {
    eq_scale = std::max(eq_scale, double(qp.b[k].cwiseAbs().maxCoeff()));
    bound_scale(qp.lbu[k]);
    bound_scale(qp.ubu[k]);
  }
  if constexpr (SB) {
    for (int k = qp.x0_fixed ? 1 : 0; k <= N; ++k) {
      bound_scale(qp.lbx[k]);
      bound_scale(qp.ubx[k]);
    }
  }
  if (qp.x0_fixed) eq_scale = std::max(eq_scale, double(qp.x0.cwiseAbs().maxCoeff()));
  const double eq_tol = tol * eq_scale, bnd_tol = tol * bnd_scale;
  if (qp.x0_fixed && !(double((sol.x[0] - qp.x0).cwiseAbs().maxCoeff()) <= eq_tol)) return false;
  for (int k = 0; k < N; ++k) {
    const typename OcpQp<NX, NU, N, SH, SB, Scalar>::VecX e = qp.A[k] * sol.x[k] + qp.B[k] * sol.u[k] + qp.b[k] - sol.x[k + 1];
    if (!(double(e.cwiseAbs().maxCoeff()) <= eq_tol)) return false;
    if (!detail::within_bounds(qp.lbu[k], sol.u[k], qp.ubu[k], bnd_tol)) return false;
  }
  if constexpr (SB) {
    for (int k = qp.x0_fixed ? 1 : 0; k <= N; ++k) {
      if (!detail::within_bounds(qp.lbx[k], sol.x[k], qp.ubx[k], bnd_tol)) return false;
    }
  }
  return true;
}

enum class QpStatus : int {
  kSuccess = 0,
  kMaxIterations = 1,  // returned the last iterate, not converged; usable only where
                       // primal_feasible() (the callers in rti.hpp and mhe.hpp check)
  kNumericalError = 2, // factorisation failed (not convex, NaN in data)
  kInfeasible = 3,     // a lower bound above its upper bound
};

}  // namespace nmpc
