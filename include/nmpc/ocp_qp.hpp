// Stage-structured optimal-control QP (the "OCP QP" of acados' layering).
//
//   min  sum_{k=0}^{N-1} 1/2 [x_k;u_k]' [Q_k S_k'; S_k R_k] [x_k;u_k] + q_k'x_k + r_k'u_k
//        + 1/2 x_N' Q_N x_N + q_N' x_N
//   s.t. x_{k+1} = A_k x_k + B_k u_k + b_k,          k = 0..N-1
//        lbx_k <= x_k <= ubx_k,  lbu_k <= u_k <= ubu_k
//        x_0 = x0                                     (only if x0_fixed)
//
// Sized at compile time; an object holds all of its data and never allocates.
// Bounds that are absent are +-infinity (std::numeric_limits<double>::infinity()).
// With x0_fixed the bounds on x_0 are ignored; without it the cost on x_0 must make
// the problem strictly convex in x_0 (for the MHE: the arrival cost).
#pragma once

#include <Eigen/Core>

#include <array>
#include <limits>

namespace nmpc {

template <int NX_, int NU_, int N_>
struct OcpQp {
  static constexpr int NX = NX_;
  static constexpr int NU = NU_;
  static constexpr int N = N_;
  using VecX = Eigen::Matrix<double, NX, 1>;
  using VecU = Eigen::Matrix<double, NU, 1>;
  using MatXX = Eigen::Matrix<double, NX, NX>;
  using MatXU = Eigen::Matrix<double, NX, NU>;
  using MatUX = Eigen::Matrix<double, NU, NX>;
  using MatUU = Eigen::Matrix<double, NU, NU>;

  std::array<MatXX, N> A;
  std::array<MatXU, N> B;
  std::array<VecX, N> b;
  std::array<MatXX, N + 1> Q;  // Q[N] is the terminal weight
  std::array<MatUX, N> S;
  std::array<MatUU, N> R;
  std::array<VecX, N + 1> q;
  std::array<VecU, N> r;
  std::array<VecX, N + 1> lbx, ubx;
  std::array<VecU, N> lbu, ubu;
  bool x0_fixed = true;
  VecX x0 = VecX::Zero();

  OcpQp() { clear(); }

  // Zero data, no bounds.
  void clear() {
    constexpr double inf = std::numeric_limits<double>::infinity();
    for (int k = 0; k < N; ++k) {
      A[k].setZero(); B[k].setZero(); b[k].setZero();
      S[k].setZero(); R[k].setZero(); r[k].setZero();
      lbu[k].setConstant(-inf); ubu[k].setConstant(inf);
    }
    for (int k = 0; k <= N; ++k) {
      Q[k].setZero(); q[k].setZero();
      lbx[k].setConstant(-inf); ubx[k].setConstant(inf);
    }
    x0.setZero();
  }
};

// Primal-dual solution of an OcpQp, for the Lagrangian
//   L = cost + sum_k pi_k' (A_k x_k + B_k u_k + b_k - x_{k+1})
//            - lam_lb' (z - lb) - lam_ub' (ub - z),   z = all x_k, u_k,
// so stationarity in x_k reads Q_k x_k + S_k' u_k + q_k + A_k' pi_k - pi_{k-1}
// - lam_lbx_k + lam_ubx_k = 0 (in u_k: R_k u_k + S_k x_k + r_k + B_k' pi_k
// - lam_lbu_k + lam_ubu_k = 0). pi_k = dJ*/db_k; lam_* >= 0, zero for absent
// bounds and, with x0_fixed, for x_0. See ocp_qp_ipm.hpp.
template <int NX_, int NU_, int N_>
struct OcpQpSolution {
  static constexpr int NX = NX_, NU = NU_, N = N_;
  std::array<Eigen::Matrix<double, NX, 1>, N + 1> x;
  std::array<Eigen::Matrix<double, NU, 1>, N> u;
  std::array<Eigen::Matrix<double, NX, 1>, N> pi;
  std::array<Eigen::Matrix<double, NX, 1>, N + 1> lam_lbx, lam_ubx;
  std::array<Eigen::Matrix<double, NU, 1>, N> lam_lbu, lam_ubu;

  OcpQpSolution() { setZero(); }
  void setZero() {
    for (auto& v : x) v.setZero();
    for (auto& v : u) v.setZero();
    for (auto& v : pi) v.setZero();
    for (auto& v : lam_lbx) v.setZero();
    for (auto& v : lam_ubx) v.setZero();
    for (auto& v : lam_lbu) v.setZero();
    for (auto& v : lam_ubu) v.setZero();
  }
};

enum class QpStatus : int {
  kSuccess = 0,
  kMaxIterations = 1,  // returned the last iterate; usable but not converged
  kNumericalError = 2, // factorisation failed (not convex, NaN in data)
  kInfeasible = 3,     // a lower bound above its upper bound
};

}  // namespace nmpc
