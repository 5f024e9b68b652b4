// Moving horizon estimation (MHE) by real-time iterations, for a generated
// estimator model (nmpc-codegen, `kind: estimator`).
//
// The NLP of one window of n <= N intervals (N = Model::kN), in solver units
// (value / Model::kStateScale; parameters to be estimated are appended to the
// state with zero dynamics):
//
//   min  1/2 |x_0 - xbar|^2_PL + 1/2 sum_{k<n} |y(x_k, u_k) - z_k|^2_V
//        + 1/2 |yN(x_n) - zN_n|^2_VN + 1/2 sum_{k<n} |w_k|^2_W
//   s.t. x_{k+1} = F(x_k, u_k) + w_k          (RK4, Model::kIntegratorSteps per interval)
//        xmin <= x_k <= xmax,  k = 0..n
//
// with |r|^2_V = r' V r and V = diag(Model::kStageWeight), VN, PL, W the
// diagonal weights kTerminalWeight, kArrivalWeight, kProcessNoiseWeight. The
// measured controls u_k are decision variables: their measurement is part of
// z_k. The window grows from one node at start-up to N intervals and then moves
// by one interval per sample; the arrival cost sits on its first node.
//
// Two classes:
//  - MheQpRiccati solves the QP of one Gauss-Newton step, an OcpQp<NX, NU+NX, N>
//    whose stage "controls" are [u_k; w_k] (B_k = [dF/du, I]) and whose first
//    node is free with the arrival cost in Q_0, q_0. It factorises the window
//    forward, from the arrival cost to the newest node (the information form of
//    a Kalman filter), so that the newest measurement enters last: after
//    prepare(), a solve() with new gradients of the last stage and node costs a
//    few matrix-vector products per stage. State bounds (the parameters') are
//    handled by an active-set iteration on the same factorisation, with
//    OcpQpIpm on the same OcpQp as the last resort.
//  - MheSolver<Model> runs the estimator: push_measurement(), preparation(),
//    feedback(), estimates in solver and SI units.
//
// Both hold all of their workspace: no heap, no exceptions, no RTTI; they may
// live in static storage. Not thread-safe.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "nmpc/memory_layout.hpp"
#include "nmpc/ocp_qp.hpp"
#include "nmpc/ocp_qp_ipm.hpp"
#include "nmpc/rk4.hpp"
#include "nmpc/small_cholesky.hpp"
#include "nmpc/status.hpp"

namespace nmpc {

// Solver of the MHE's Gauss-Newton QP, an OcpQp<NX, NU + NX, N> with this
// structure on its first n stages (n <= N, set by prepare()):
//
//   B_k = [Bu_k, I]          (stage "controls" [du_k; dw_k], dw_k the process noise)
//   R_k = [Ru_k 0; 0 diag(rw_k)],  rw_k > 0     S_k = [Su_k; 0]
//   x0_fixed = false, Q_0 includes the arrival cost
//
// Q_k, S_k, Ru_k, q_k, r_k, b_k and the state bounds are otherwise arbitrary
// (the QP must be strictly convex: the arrival cost and Ru_k > 0 see to that).
// Control bounds are not supported (the Riccati path ignores them).
// The Riccati path reads only the first n stages; the interior-point fallback
// solves the whole OcpQp, so stages k >= n must not change the solution of the
// first n (MheSolver gives them A = I, B = [0, I], no cost, no bounds).
//
// Method. Eliminating dw_k = dx_{k+1} - A_k dx_k - Bu_k du_k - b_k turns the
// QP into a least-squares problem in (dx, du) that is solved by dynamic
// programming forward in k: with V_k(x) = 1/2 x'P_k x + p_k'x the cost of the
// nodes before x_k given x_k (arrival, measurements, noise; P_0 = Q_0),
//
//   V_{k+1}(x') = min_{xi = [x; u]} 1/2 xi'H_k xi + g_k'xi + 1/2 |x' - C_k xi - e_k|^2_{W_k}
//                 + 1/2 x''Q_{k+1}x' + q_{k+1}'x',
//   H_k = [P_k Su'; Su Ru],  g_k = [p_k; ru_k],  C_k = [A_k Bu_k],
//   W_k = diag(rw_k),  e_k = b_k - W_k^{-1} rw-part of r_k.
//
// With M_k = H_k + C'WC = L L', Y_k = L^{-1} C'W and G_k = L^{-T} Y_k:
//   P_{k+1} = W - Y_k'Y_k + Q_{k+1},   p_{k+1} = G_k'g_k - (W - Y_k'Y_k) e_k + q_{k+1};
//   then dx_n = -P_n^{-1} p_n and, backwards,
//   [dx_k; du_k] = G_k (dx_{k+1} - e_k) - M_k^{-1} g_k.
// The matrices depend on A, B, Q, R, S only. prepare() computes them (L^{-1}
// explicitly, so that solves are matrix-vector products) and every
// linear term that does not involve the last stage's q_{n-1}, r_{n-1}, b_{n-1}
// or the newest node's q_n; solve() takes those as they are then (the newest
// measurement), which costs O(n (NX + NU)^2). Its result is the exact QP
// solution whenever it satisfies the state bounds.
//
// State bounds. When it does not (an estimated parameter at its bound), a
// primal-dual active-set iteration (Hintermueller, Ito & Kunisch, SIAM J.
// Optim. 13(3), 2003) on the same factorisation adds the violated bounds as
// equalities and drops those whose multiplier has the wrong sign: with a bound
// multiplier nu_j on component j the solution is x_unc + sum_j r_j nu_j, where
// the response r_j (the solution for the gradient -e_j alone) costs one more
// forward and backward sweep, independent of the measurement. prepare()
// computes the responses of the bounds the linearisation point sits on (where
// the last step ended on a bound) and starts the iteration from them, so that
// solve() computes only those of bounds that become active anew. It needs at
// most MaxBounded bounded state components in the window (the NMHE: 2 per
// node) and max_active_set_iterations iterations; otherwise, or if a
// factorisation failed, OcpQpIpm solves the QP (cold start). Both give the
// exact QP solution.
//
// Solution conventions as OcpQpIpm's (ocp_qp_ipm.hpp): x, u (= [du; dw]), pi
// and the state-bound multipliers on the first n stages; x_k = x_n and u_k = 0
// beyond (on the Riccati and active-set paths).
template <int NX_, int NU_, int N_, int MaxBounded = 2 * (N_ + 1)>
class MheQpRiccati {
 public:
  static constexpr int NX = NX_;   // states (incl. appended parameters)
  static constexpr int NU = NU_;   // measured controls
  static constexpr int N = N_;     // intervals of a full window
  static constexpr int NV = NU + NX;  // QP stage controls [u; w]
  static constexpr int NXI = NX + NU;  // eliminated per stage: [x_k; u_k]
  using Qp = OcpQp<NX, NV, N>;
  using Solution = OcpQpSolution<NX, NV, N>;
  using Fallback = OcpQpIpm<NX, NV, N>;

  enum class Path { kNone, kRiccati, kActiveSet, kInteriorPoint };

  MheQpRiccati() {
    // The padding rows of the stage workspace stay zero.
    C_.setZero();
    wd_.setZero();
  }

  // Factorises the first n stages of qp (0 <= n <= N). Call when all data but
  // q[n-1], r[n-1], b[n-1], q[n] is final (the bounds included). Returns false (and solve() uses the
  // fallback) if a factorisation fails, i.e. the QP is not strictly convex or
  // the data are not finite.
  bool prepare(const Qp& qp, int n) {
    prepared_ = false;
    if (n < 0 || n > N) return false;
    n_ = n;
    MatXX P = qp.Q[0];
    VecX pt = VecX::Zero();  // p~_{k-1}: the linear term of P_k without q_k
    for (int k = 0; k < n; ++k) {
      const VecX wd = qp.R[k].diagonal().template tail<NX>();
      if (!(wd.minCoeff() > 0.0)) return false;
      // M = H + C'WC; Y = L^{-1} C'W. Every product below has a column-major
      // left operand and is formed column by column as combinations of its
      // columns, which vectorises (a transposed left operand would make each
      // entry a strided dot product); the NX-row operands are padded to NXP
      // rows of whole SIMD packets (Eigen vectorises a 14-row column in pairs).
      C_.template topLeftCorner<NX, NX>() = qp.A[k];
      C_.template block<NX, NU>(0, NX) = qp.B[k].template leftCols<NU>();
      wd_.template head<NX>() = wd;
      WC_ = wd_.asDiagonal() * C_;
      Ct_ = C_.transpose();
      MM_.noalias() = Ct_.lazyProduct(WC_);
      MatZZ& L = M_;
      L = MM_.template topLeftCorner<NXI, NXI>();
      L.template topLeftCorner<NX, NX>() += P;
      L.template bottomRightCorner<NU, NU>() += qp.R[k].template topLeftCorner<NU, NU>();
      L.template bottomLeftCorner<NU, NX>() += qp.S[k].template topRows<NU>();
      if (!cholesky_in_place(L)) return false;
      MatZZ& Li = Linv_[k];
      lower_triangular_inverse(L, Li);
      // Y' = W C L^{-T}: column j combines the columns r <= j of WC (L^{-1} is
      // lower triangular).
      for (int j = 0; j < NXI; ++j) {
        Yt_.col(j) = Li(j, 0) * WC_.col(0);
        for (int r = 1; r <= j; ++r) Yt_.col(j) += Li(j, r) * WC_.col(r);
      }
      YY_.noalias() = Yt_.lazyProduct(Yt_.transpose());
      Pt_ = -YY_.template topLeftCorner<NX, NX>();
      Pt_.diagonal() += wd;
      // G' = Y' L^{-1}: column j combines the columns r >= j of Y'.
      for (int j = 0; j < NXI; ++j) {
        GtP_.col(j) = Li(NXI - 1, j) * Yt_.col(NXI - 1);
        for (int r = j; r < NXI - 1; ++r) GtP_.col(j) += Li(r, j) * Yt_.col(r);
      }
      Gt_[k] = GtP_.template topRows<NX>();
      if (k + 1 < n) {
        e_[k] = noise_offset(qp, k, wd);
        pt = pt_next(qp, k, pt);
        if (k == 0) pt0_ = pt;
      } else {
        pbase_ = pt;  // p_{n-1} = pbase_ + q_{n-1}, finished in solve()
        Pt_last_ = Pt_;
      }
      if (k == 0) Pt0_ = Pt_;
      P = Pt_ + qp.Q[k + 1];
    }
    Pn_ = P;
    if (!cholesky_in_place(Pn_)) return false;
    predict_active_set(qp);
    prepared_ = true;
    return true;
  }

  // Solves qp (see prepare() for which data may have changed since): the
  // Riccati solution if it meets the state bounds, else the active-set
  // iteration's; the interior-point fallback without a successful prepare()
  // since the last solve() or when the active-set iteration gives up.
  QpStatus solve(const Qp& qp, Solution& sol) {
    const bool prepared = prepared_ && use_prepared_;
    prepared_ = false;
    if (prepared && riccati(qp, sol)) {
      if (within_bounds(qp, sol)) {
        path_ = Path::kRiccati;
        iterations_ = 0;
        return QpStatus::kSuccess;
      }
      if (active_set(qp, sol)) {
        path_ = Path::kActiveSet;
        return QpStatus::kSuccess;
      }
    }
    path_ = Path::kInteriorPoint;
    const QpStatus s = ipm_.solve(qp, sol);
    iterations_ = ipm_.iterations();
    return s;
  }

  // Window length of the last prepare().
  int intervals() const { return n_; }
  // Iterations of the last solve: 0 on the Riccati path, active-set
  // iterations (one per change of the active set) or interior-point iterations.
  int iterations() const { return iterations_; }
  int& max_active_set_iterations() { return max_active_set_iterations_; }
  // false: every solve() by the interior-point fallback, cold (a worst-case
  // measurement).
  bool& use_prepared() { return use_prepared_; }
  Path last_path() const { return path_; }
  // The cost of the first node and stage given x_1, 1/2 dx_1'Pt dx_1 + pt'dx_1
  // (without node 1's own cost), from the last prepare() and solve() with n >= 1:
  // the information-form prediction a filter would carry to node 1.
  const Eigen::Matrix<double, NX, NX>& first_prediction_hessian() const { return Pt0_; }
  const Eigen::Matrix<double, NX, 1>& first_prediction_gradient() const { return pt0_; }
  OcpQpIpmOptions& fallback_options() { return ipm_.options(); }
  // Bound violation accepted on the Riccati path, relative to max(1, |bound|).
  double& bound_tolerance() { return bound_tolerance_; }

 private:
  using VecX = Eigen::Matrix<double, NX, 1>;
  using VecXi = Eigen::Matrix<double, NXI, 1>;
  using MatXX = Eigen::Matrix<double, NX, NX>;
  using MatZZ = Eigen::Matrix<double, NXI, NXI>;
  using MatZX = Eigen::Matrix<double, NXI, NX>;
  using MatXZ = Eigen::Matrix<double, NX, NXI>;

  // Li = L^{-1} for L from cholesky_in_place (lower triangle), row by row so
  // that the inner loops run along contiguous columns of Li.
  static void lower_triangular_inverse(const MatZZ& L, MatZZ& Li) {
    Li.setIdentity();
    for (int k = 0; k < NXI; ++k) {
      const double inv = 1.0 / L(k, k);
      for (int j = 0; j <= k; ++j) Li(k, j) *= inv;
      for (int i = k + 1; i < NXI; ++i) {
        const double l = L(i, k);
        for (int j = 0; j <= k; ++j) Li(i, j) -= l * Li(k, j);
      }
    }
  }

  // e_k = b_k - W^{-1} rw_k: the residual of x_{k+1} = C xi + e that the
  // noise cost pulls towards.
  static VecX noise_offset(const Qp& qp, int k, const VecX& wd) {
    return qp.b[k] - qp.r[k].template tail<NX>().cwiseQuotient(wd);
  }

  // For P_k's linear term p_k = pt_prev + q_k: h_k = M_k^{-1} g_k and
  // p~_k = G'g - (W - Y'Y) e; returns p~_k. Needs e_[k] and Pt_ = W - Y'Y of stage k.
  VecX pt_next(const Qp& qp, int k, const VecX& pt_prev) {
    VecXi g;
    g.template head<NX>() = pt_prev + qp.q[k];
    g.template tail<NU>() = qp.r[k].template head<NU>();
    const VecXi v = Linv_[k] * g;
    h_[k].noalias() = Linv_[k].transpose() * v;
    VecX pt;
    pt.noalias() = Gt_[k] * g;
    pt.noalias() -= Pt_ * e_[k];
    return pt;
  }

  bool riccati(const Qp& qp, Solution& sol) {
    const int n = n_;
    VecX pn = qp.q[n];
    if (n > 0) {
      const int k = n - 1;
      const VecX wd = qp.R[k].diagonal().template tail<NX>();
      e_[k] = noise_offset(qp, k, wd);
      Pt_ = Pt_last_;
      const VecX pt = pt_next(qp, k, pbase_);
      if (k == 0) pt0_ = pt;
      pn += pt;
    }
    sol.x[n] = -pn;
    cholesky_solve_in_place(Pn_, sol.x[n]);
    for (int k = n - 1; k >= 0; --k) {
      VecXi xi = -h_[k];
      xi.noalias() += Gt_[k].transpose() * (sol.x[k + 1] - e_[k]);
      sol.x[k] = xi.template head<NX>();
      auto du = sol.u[k].template head<NU>();
      auto dw = sol.u[k].template tail<NX>();
      du = xi.template tail<NU>();
      dw = sol.x[k + 1] - qp.b[k];
      dw.noalias() -= qp.A[k] * sol.x[k];
      dw.noalias() -= qp.B[k].template leftCols<NU>() * du;
      // Stationarity in w: rw + W dw + pi = 0.
      sol.pi[k] = -(qp.r[k].template tail<NX>() + qp.R[k].diagonal().template tail<NX>().cwiseProduct(dw));
    }
    for (int k = n + 1; k <= N; ++k) sol.x[k] = sol.x[n];
    for (int k = n; k < N; ++k) {
      sol.u[k].setZero();
      sol.pi[k].setZero();
    }
    bool finite = true;
    for (int k = 0; k <= n; ++k) finite = finite && sol.x[k].allFinite();
    return finite;
  }

  // The change of the solution when gx_k (k >= k0) is added to q_k, all other
  // data zero: the forward sweep from k0 and the backward one, with the
  // prepared factors. Into dx_, dxi_ (nodes and stages 0..n).
  void response(const std::array<VecX, N + 1>& gx, int k0) {
    const int n = n_;
    VecX p = VecX::Zero();
    for (int k = k0; k < n; ++k) {  // g_k = [p_k; 0]
      p += gx[k];
      const VecXi v = Linv_[k].template leftCols<NX>() * p;
      dh_[k].noalias() = Linv_[k].transpose() * v;
      p = Gt_[k].template leftCols<NX>() * p;
    }
    dx_[n] = -(p + gx[n]);
    cholesky_solve_in_place(Pn_, dx_[n]);
    for (int k = n - 1; k >= 0; --k) {
      VecXi& xi = dxi_[k];
      xi.noalias() = Gt_[k].transpose() * dx_[k + 1];
      if (k >= k0) xi -= dh_[k];
      dx_[k] = xi.template head<NX>();
    }
  }

  // The bounded components of the window and the bounds predicted active:
  // those the linearisation point sits on (delta bound ~ 0, as after a step
  // that ended on them). Their responses need no measurement: computed here.
  void predict_active_set(const Qp& qp) {
    const auto scale = [](double v) { return std::isfinite(v) ? std::max(1.0, std::fabs(v)) : 1.0; };
    m_ = 0;
    columns_ = 0;
    bounded_fit_ = true;
    for (int k = 0; k <= n_; ++k) {
      for (int i = 0; i < NX; ++i) {
        const double lb = qp.lbx[k](i), ub = qp.ubx[k](i);
        if (!std::isfinite(lb) && !std::isfinite(ub)) continue;
        if (m_ == MaxBounded) {
          bounded_fit_ = false;
          return;
        }
        node_[m_] = k;
        comp_[m_] = i;
        column_[m_] = -1;
        side_[m_] = 0;
        if (std::fabs(lb) <= active_tolerance_ * scale(lb)) side_[m_] = -1;
        else if (std::fabs(ub) <= active_tolerance_ * scale(ub)) side_[m_] = 1;
        ++m_;
      }
    }
    for (int c = 0; c < m_; ++c)
      if (side_[c] != 0) add_column(c);
  }

  // The response to bound c's multiplier, at every bounded component: column
  // column_[c] of R_.
  void add_column(int c) {
    for (auto& g : gx_) g.setZero();
    gx_[node_[c]](comp_[c]) = -1.0;
    response(gx_, node_[c]);
    for (int r = 0; r < m_; ++r) R_(r, columns_) = dx_[node_[r]](comp_[r]);
    column_[c] = columns_++;
  }

  // The primal-dual active-set iteration of the class comment, from the
  // Riccati solution in sol. False if it does not apply or converge.
  bool active_set(const Qp& qp, Solution& sol) {
    if (!bounded_fit_) return false;
    const int m = m_;
    const double tol = bound_tolerance_;
    const auto scale = [](double v) { return std::isfinite(v) ? std::max(1.0, std::fabs(v)) : 1.0; };
    for (int c = 0; c < m; ++c) {
      xu_[c] = sol.x[node_[c]](comp_[c]);
      nu_[c] = 0.0;
    }
    const auto bound = [&](int c) { return side_[c] < 0 ? qp.lbx[node_[c]](comp_[c]) : qp.ubx[node_[c]](comp_[c]); };
    for (int it = 0; it < max_active_set_iterations_; ++it) {
      // The active set implied by the current values and multipliers: add the
      // violated bounds, drop those with a wrong-signed multiplier (lower:
      // nu = lam_lb >= 0, upper: nu = -lam_ub <= 0), all at once. The first
      // pass keeps the predicted set.
      for (int c = 0; c < m; ++c) {
        z_[c] = xu_[c];
        for (int a = 0; a < m; ++a)
          if (side_[a] != 0) z_[c] += R_(c, column_[a]) * nu_[a];
      }
      bool changed = false;
      for (int c = 0; c < m; ++c) {
        const double lb = qp.lbx[node_[c]](comp_[c]), ub = qp.ubx[node_[c]](comp_[c]);
        if (side_[c] == 0) {
          if (z_[c] < lb - tol * scale(lb)) side_[c] = -1, changed = true;
          else if (z_[c] > ub + tol * scale(ub)) side_[c] = 1, changed = true;
        } else if (nu_[c] * side_[c] > tol * std::max(1.0, std::fabs(nu_[c]))) {
          side_[c] = 0, changed = true;
        }
      }
      if (!changed && it > 0) {
        iterations_ = it;
        return finish(qp, sol, m);
      }
      // Responses of the newly active components, then the multipliers.
      int na = 0;
      for (int c = 0; c < m; ++c) {
        if (side_[c] == 0) continue;
        if (column_[c] < 0) add_column(c);
        active_[na++] = c;
      }
      for (int c = 0; c < m; ++c) nu_[c] = 0.0;
      if (na == 0) continue;  // all dropped: the violated ones come back next
      auto& G = Gram_;
      auto& rhs = rhs_;
      for (int a = 0; a < na; ++a) {
        for (int b = 0; b < na; ++b) G(a, b) = R_(active_[a], column_[active_[b]]);
        rhs[a] = bound(active_[a]) - xu_[active_[a]];
      }
      if (!cholesky_in_place_dynamic(G, na)) return false;
      for (int a = 0; a < na; ++a) {  // G nu = rhs by the factor
        double v = rhs[a];
        for (int b = 0; b < a; ++b) v -= G(a, b) * rhs[b];
        rhs[a] = v / G(a, a);
      }
      for (int a = na - 1; a >= 0; --a) {
        double v = rhs[a];
        for (int b = a + 1; b < na; ++b) v -= G(b, a) * rhs[b];
        rhs[a] = v / G(a, a);
      }
      for (int a = 0; a < na; ++a) nu_[active_[a]] = rhs[a];
    }
    return false;
  }

  // Adds the response to the multipliers nu_ to the Riccati solution in sol.
  bool finish(const Qp& qp, Solution& sol, int m) {
    for (auto& g : gx_) g.setZero();
    int k0 = n_ + 1;
    for (int c = 0; c < m; ++c) {
      if (side_[c] == 0) continue;
      gx_[node_[c]](comp_[c]) = -nu_[c];
      k0 = std::min(k0, node_[c]);
    }
    if (k0 > n_) return false;
    response(gx_, k0);
    for (int k = 0; k <= n_; ++k) sol.x[k] += dx_[k];
    for (int k = 0; k < n_; ++k) {
      const auto du = dxi_[k].template tail<NU>();
      VecX dw = dx_[k + 1];
      dw.noalias() -= qp.A[k] * dx_[k];
      dw.noalias() -= qp.B[k].template leftCols<NU>() * du;
      sol.u[k].template head<NU>() += du;
      sol.u[k].template tail<NX>() += dw;
      sol.pi[k] -= qp.R[k].diagonal().template tail<NX>().cwiseProduct(dw);
    }
    for (int k = n_ + 1; k <= N; ++k) sol.x[k] = sol.x[n_];
    if (!within_bounds(qp, sol)) return false;
    for (int c = 0; c < m; ++c) {
      if (side_[c] < 0) sol.lam_lbx[node_[c]](comp_[c]) = std::max(0.0, nu_[c]);
      if (side_[c] > 0) sol.lam_ubx[node_[c]](comp_[c]) = std::max(0.0, -nu_[c]);
    }
    return true;
  }

  // Cholesky of the leading na x na block of a bounded dynamic matrix.
  template <class M>
  static bool cholesky_in_place_dynamic(M& A, int na) {
    for (int j = 0; j < na; ++j) {
      double d = A(j, j);
      for (int k = 0; k < j; ++k) d -= A(j, k) * A(j, k);
      if (!(d > 0.0)) return false;
      const double l = std::sqrt(d);
      A(j, j) = l;
      for (int i = j + 1; i < na; ++i) {
        double v = A(i, j);
        for (int k = 0; k < j; ++k) v -= A(i, k) * A(j, k);
        A(i, j) = v / l;
      }
    }
    return true;
  }

  bool within_bounds(const Qp& qp, Solution& sol) const {
    const double tol = bound_tolerance_;
    const auto scale = [](double v) { return std::isfinite(v) ? std::max(1.0, std::fabs(v)) : 1.0; };
    for (int k = 0; k <= N; ++k) {
      sol.lam_lbx[k].setZero();
      sol.lam_ubx[k].setZero();
      if (k > n_) continue;
      for (int i = 0; i < NX; ++i) {
        const double x = sol.x[k](i), lb = qp.lbx[k](i), ub = qp.ubx[k](i);
        if (x < lb - tol * scale(lb) || x > ub + tol * scale(ub)) return false;
      }
    }
    for (int k = 0; k < N; ++k) {
      sol.lam_lbu[k].setZero();
      sol.lam_ubu[k].setZero();
    }
    return true;
  }

  // Factors of stage k: Linv_[k] = L^{-1} (lower triangular), Gt_[k] = G_k'; h_[k],
  // e_[k] its linear terms; Pn_ the Cholesky factor of P_n.
  std::array<MatZZ, N> Linv_;
  std::array<MatXZ, N> Gt_;
  std::array<VecXi, N> h_;
  std::array<VecX, N> e_;
  MatZZ M_;
  // Stage workspace, NX rows padded to NXP (zero rows).
  static constexpr int NXP = (NX + 7) / 8 * 8;
  static constexpr int NXIP = (NXI + 7) / 8 * 8;
  using MatPZ = Eigen::Matrix<double, NXP, NXI>;
  Eigen::Matrix<double, NXP, NXIP> C_, WC_;  // [A B], W [A B], also padded to NXIP columns
  MatPZ Yt_, GtP_;  // Y_k', G_k'
  Eigen::Matrix<double, NXIP, NXP> Ct_;
  Eigen::Matrix<double, NXIP, NXIP> MM_;  // M_k, padded
  Eigen::Matrix<double, NXP, NXP> YY_;
  Eigen::Matrix<double, NXP, 1> wd_;
  MatXX Pn_ = MatXX::Identity();
  MatXX Pt_, Pt_last_;
  MatXX Pt0_ = MatXX::Zero();
  VecX pt0_ = VecX::Zero();
  VecX pbase_ = VecX::Zero();
  // Active-set workspace: bounded components (node, component), their
  // unconstrained values, side (-1 lower, +1 upper, 0 inactive), multiplier and
  // column of their response in R_ (values at every bounded component).
  std::array<int, MaxBounded> node_{}, comp_{}, side_{}, column_{}, active_{};
  std::array<double, MaxBounded> xu_{}, nu_{}, z_{}, rhs_{};
  Eigen::Matrix<double, MaxBounded, MaxBounded> R_, Gram_;
  std::array<VecX, N + 1> gx_, dx_;
  std::array<VecXi, N> dh_, dxi_;
  int m_ = 0, columns_ = 0;
  bool bounded_fit_ = true;
  int max_active_set_iterations_ = 20;
  bool use_prepared_ = true;
  double active_tolerance_ = 1e-7;
  Fallback ipm_;
  double bound_tolerance_ = 1e-9;
  int n_ = 0;
  bool prepared_ = false;
  Path path_ = Path::kNone;
  int iterations_ = 0;
};

// How the arrival cost moves with the window.
enum class MheArrival {
  // The paper's: fixed weights PL = diag(Model::kArrivalWeight), prior = the
  // previous window's estimate of its second node.
  kFixedWeights,
  // Filter update: the prior and its (full) weight are the cost of the first
  // node and stage seen from the second node, linearised (MheQpRiccati's
  // first_prediction_*), i.e. the information-form EKF update of the arrival cost.
  kFilter,
};

// The estimator. Model: a class from nmpc-codegen with kind estimator whose
// stage outputs are [terminal outputs (kNyN, functions of the state only);
// measured controls (kNu, functions of the controls only)] and whose terminal
// outputs are the first kNyN states; the remaining states are the appended
// parameters (zero dynamics). No parameters or online data (kNp = kNod = 0).
// The shipped NMHE: kNx = 18 (12 states, KF/KF0, Ktau/Ktau0, 4 disturbances), kNu = 4, kNy = 16.
//
// One sample (10 ms):
//   mhe.preparation();        // before the measurement: window moved, linearised, factorised
//   mhe.push_measurement(z);  // z = [state outputs measured now; controls applied since the last sample]
//   mhe.feedback();           // cheap: the newest gradients, one QP solve, full step
//   x = mhe.state_si();
//
// push_measurement() may as well come before preparation(); what counts is one
// measurement per feedback(). More Gauss-Newton iterations on the same window:
// preparation(Window::kKeep); feedback(); (no new measurement needed).
//
// A measurement z (kNy values, SI, the Model's output order) holds the state
// outputs at the sample time t_j (the newest node's terminal output) and the
// controls applied over [t_{j-1}, t_j] (the control part of the previous
// node's stage output). The control part of the first measurement after
// reset() has no interval in the window and only serves as the initial guess of
// the next interval's controls.
//
// Start-up: the window grows by one interval per sample from a single node
// (measured against the arrival cost) to N intervals; from then on each
// preparation() drops the oldest node. Invalid measurements (NaN, inf, outside
// the measurement bounds) are refused: the window and the estimate stay as they
// are, and the next valid measurement takes the pending node. A refused sample
// therefore does not advance the window: the sample grid is that of the
// accepted measurements.
//
// Units: the solver works in solver units (SI / Model::kStateScale); state(),
// x(k), bounds and the arrival prior are in solver units, state_si() and
// parameters_si() in SI. Measurements are SI (the outputs are).
template <class Model>
class MheSolver {
 public:
  static constexpr int NX = Model::kNx;
  static constexpr int NU = Model::kNu;
  static constexpr int NY = Model::kNy;
  static constexpr int NYN = Model::kNyN;
  static constexpr int N = Model::kN;
  static constexpr int NPAR = NX - NYN;  // appended parameters: the states after the measured ones

  static_assert(Model::kIsEstimator, "MheSolver needs a model of kind estimator");
  static_assert(Model::kNp == 0 && Model::kNod == 0, "MheSolver: parameters belong in the state");
  static_assert(NY == NYN + NU, "MheSolver: stage outputs must be [terminal outputs; controls]");

  using VecX = Eigen::Matrix<double, NX, 1>;
  using VecU = Eigen::Matrix<double, NU, 1>;
  using VecY = Eigen::Matrix<double, NY, 1>;
  using VecYN = Eigen::Matrix<double, NYN, 1>;
  using VecPar = Eigen::Matrix<double, NPAR, 1>;
  using MatXX = Eigen::Matrix<double, NX, NX>;
  using QpSolver = MheQpRiccati<NX, NU, N>;
  using Qp = typename QpSolver::Qp;
  using QpSolution = typename QpSolver::Solution;

  // Whether preparation() moves the window on by one sample (the default) or
  // linearises the same window again at the current estimate (a further
  // Gauss-Newton iteration on the same measurements).
  enum class Window { kAdvance, kKeep };

  // The QP solver starts with the Model's iteration budgets (the OCP file's
  // `qp` section): active-set iterations, then the interior point's.
  MheSolver() {
    qp_solver_.max_active_set_iterations() = Model::kQpRepairIterations;
    qp_solver_.fallback_options().max_iterations = Model::kQpMaxIterations;
    reset();
  }

  // Back to the state after construction: empty window, arrival prior and
  // weights, bounds and the arrival mode from the Model; estimate = prior.
  void reset() {
    for (int i = 0; i < NY; ++i) V_(i) = Model::kStageWeight[i];
    for (int i = 0; i < NYN; ++i) VN_(i) = Model::kTerminalWeight[i];
    for (int i = 0; i < NX; ++i) {
      Wp_(i) = Model::kProcessNoiseWeight[i];
      xbar_(i) = Model::kArrivalPrior[i];
      lbx_(i) = Model::kStateMin[i];
      ubx_(i) = Model::kStateMax[i];
    }
    PL_ = diagonal_arrival_weight();
    // Default measurement bounds: those of the measured variable (SI).
    for (int i = 0; i < NYN; ++i) {
      zmin_(i) = Model::kStateMin[i] * Model::kStateScale[i];
      zmax_(i) = Model::kStateMax[i] * Model::kStateScale[i];
    }
    for (int i = 0; i < NU; ++i) {
      zmin_(NYN + i) = Model::kControlMin[i];
      zmax_(NYN + i) = Model::kControlMax[i];
    }
    arrival_ = Model::kArrivalFilter ? MheArrival::kFilter : MheArrival::kFixedWeights;
    for (auto& x : X_) x = xbar_;
    for (auto& u : U_) u.setZero();
    for (auto& z : zy_) z.setZero();
    for (auto& z : zu_) z.setZero();
    u_last_.setZero();
    xbar_filter_ = xbar_;
    PL_filter_ = PL_;
    filter_ready_ = false;
    Jx_.setZero();
    Ju_.setZero();
    JNx_.setZero();
    clear_qp();
    sol_.setZero();
    n_ = 0;
    measurements_ = 0;
    z_pending_.setZero();
    has_pending_ = false;
    newest_measured_ = false;
    prepared_ = false;
    status_ = SolverStatus::kSuccess;
    step_norm_ = 0.0;
  }

  // --- Inputs. Each returns kInvalidInput and changes nothing for a NaN or an
  // infinite value, or a lower bound above its upper bound.

  // The measurement of this sample (see the class comment). Refused if any
  // value is not finite or outside the measurement bounds.
  SolverStatus push_measurement(const VecY& z) {
    if (!z.allFinite() || (z.array() < zmin_.array()).any() || (z.array() > zmax_.array()).any())
      return SolverStatus::kInvalidInput;
    z_pending_ = z;
    has_pending_ = true;
    return SolverStatus::kSuccess;
  }
  // Plausibility range of measurements (SI, output order); +-inf for none.
  SolverStatus set_measurement_bounds(const VecY& lb, const VecY& ub) {
    return assign_bounds(lb, ub, zmin_, zmax_);
  }
  // Bounds on every node's state, solver units; +-inf for none. From the next
  // preparation() on.
  SolverStatus set_state_bounds(const VecX& lb, const VecX& ub) {
    return assign_bounds(lb, ub, lbx_, ubx_);
  }
  // Arrival prior of the window's first node (solver units), used from the next
  // preparation() until the window moves. Before the first measurement it is
  // also the initial guess.
  SolverStatus set_arrival_prior(const VecX& xbar) {
    if (!xbar.allFinite()) return SolverStatus::kInvalidInput;
    xbar_ = xbar;
    if (measurements_ == 0) {
      for (auto& x : X_) x = xbar;
    }
    return SolverStatus::kSuccess;
  }
  void set_arrival_update(MheArrival mode) { arrival_ = mode; }

  // --- The RTI step.

  // Moves the window on by one sample if its newest node has been measured
  // (Window::kAdvance), predicts the new node from the newest estimate with the
  // latest measured controls, linearises every interval at the current
  // estimate and factorises the QP. Needs no new measurement.
  SolverStatus preparation(Window window = Window::kAdvance) {
    prepared_ = false;
    if (window == Window::kAdvance && newest_measured_) advance();
    if (!linearise()) {
      status_ = SolverStatus::kNumericalError;
      return status_;
    }
    // A failed factorisation leaves the QP to the interior-point fallback.
    qp_solver_.prepare(qp_, n_);
    prepared_ = true;
    status_ = SolverStatus::kSuccess;
    return status_;
  }

  // Takes the pushed measurement into the window's newest node (or, without
  // one, reuses the measurement already there after preparation(Window::kKeep)),
  // solves the QP and applies the full step. kInvalidInput, nothing changed,
  // if the newest node has no measurement; kNotPrepared without preparation().
  // A QP stopped at its iteration limit is applied (kQpMaxIterations) only if
  // its iterate is primal feasible within the interior-point tolerance
  // (primal_feasible(), ocp_qp.hpp), else kQpFailure and nothing applied.
  // Every outcome, the rejections included, becomes status().
  SolverStatus feedback() {
    if (!prepared_) return status_ = SolverStatus::kNotPrepared;
    if (!has_pending_ && !newest_measured_) return status_ = SolverStatus::kInvalidInput;
    if (has_pending_) {
      zy_[n_] = z_pending_.template head<NYN>();
      if (n_ > 0) zu_[n_ - 1] = z_pending_.template tail<NU>();
      u_last_ = z_pending_.template tail<NU>();
      has_pending_ = false;
      if (!newest_measured_) ++measurements_;
      newest_measured_ = true;
    }
    newest_gradients();
    const QpStatus qs = qp_solver_.solve(qp_, sol_);
    prepared_ = false;
    if (qs == QpStatus::kNumericalError || qs == QpStatus::kInfeasible ||
        (qs == QpStatus::kMaxIterations && !primal_feasible(qp_, sol_, qp_solver_.fallback_options().tol))) {
      status_ = SolverStatus::kQpFailure;
      return status_;
    }
    if (arrival_ == MheArrival::kFilter && n_ >= 1) filter_prior();
    step_norm_ = 0.0;
    for (int k = 0; k <= n_; ++k) {
      // The QP solution meets the bounds up to the solver's tolerance (1e-9
      // relative); the clamp takes off that and the rounding of X + dX.
      X_[k] = (X_[k] + sol_.x[k]).cwiseMax(lbx_).cwiseMin(ubx_);
      step_norm_ = std::max(step_norm_, sol_.x[k].template lpNorm<Eigen::Infinity>());
    }
    for (int k = 0; k < n_; ++k) {
      U_[k] += sol_.u[k].template head<NU>();
      step_norm_ = std::max(step_norm_, sol_.u[k].template head<NU>().template lpNorm<Eigen::Infinity>());
    }
    status_ = qs == QpStatus::kSuccess ? SolverStatus::kSuccess : SolverStatus::kQpMaxIterations;
    return status_;
  }

  // --- Outputs (const: reading never changes the solver).

  // Estimate of the newest measured node (the current state), solver units.
  // Between preparation() and feedback() that is still the last sample's.
  const VecX& state() const { return X_[estimate_node()]; }
  // The same in SI units.
  VecX state_si() const { return to_si(state()); }
  // The appended parameters of the newest measured node in SI units (KF, Ktau).
  VecPar parameters_si() const { return state_si().template tail<NPAR>(); }
  // The window node state() refers to: window_intervals(), or one less while
  // the newest node awaits its measurement.
  int estimate_node() const { return newest_measured_ || n_ == 0 ? n_ : n_ - 1; }
  // Node k in [0, window_intervals()] of the window (oldest first), solver units.
  const VecX& x(int k) const { return X_[k]; }
  // Estimated controls of interval k in [0, window_intervals()).
  const VecU& u(int k) const { return U_[k]; }
  // Process noise of interval k of the estimate, w_k = x_{k+1} - F(x_k, u_k).
  VecX w(int k) const {
    VecX next;
    Rk4Integrator<Model>::simulate(X_[k], U_[k], kNoP, kNoOd, next);
    return X_[k + 1] - next;
  }
  // Intervals in the window (grows 0..N at start-up).
  int window_intervals() const { return n_; }
  // Accepted measurements since reset().
  long measurements() const { return measurements_; }
  // The outcome of the last preparation() or feedback(), rejected calls
  // included (the setters report through their return value only).
  SolverStatus status() const { return status_; }
  int qp_iterations() const { return qp_solver_.iterations(); }
  // Infinity norm of the last applied step (for iterating to convergence).
  double step_norm() const { return step_norm_; }
  // The NLP's cost at the current estimate, over the window up to
  // estimate_node() (evaluates the model: not for the loop).
  double cost() const {
    const int m = estimate_node();
    double f = 0.5 * (X_[0] - xbar_).dot(PL_ * (X_[0] - xbar_));
    VecY y;
    Eigen::Matrix<double, NY, NX> yx = Eigen::Matrix<double, NY, NX>::Zero();
    Eigen::Matrix<double, NY, NU> yu = Eigen::Matrix<double, NY, NU>::Zero();
    for (int k = 0; k < m; ++k) {
      Model::stage_output(X_[k].data(), U_[k].data(), nullptr, nullptr, y.data(), yx.data(), yu.data());
      const VecY r = y - stage_measurement(k);
      f += 0.5 * r.dot(V_.cwiseProduct(r));
      const VecX wk = w(k);
      f += 0.5 * wk.dot(Wp_.cwiseProduct(wk));
    }
    VecYN yN;
    Eigen::Matrix<double, NYN, NX> ynx = Eigen::Matrix<double, NYN, NX>::Zero();
    Model::terminal_output(X_[m].data(), nullptr, nullptr, yN.data(), ynx.data());
    const VecYN rN = yN - zy_[m];
    return f + 0.5 * rN.dot(VN_.cwiseProduct(rN));
  }
  // Measurements in the window: z_k of stage k, the state outputs of node k.
  VecY stage_measurement(int k) const {
    VecY z;
    z << zy_[k], zu_[k];
    return z;
  }
  const VecYN& node_measurement(int k) const { return zy_[k]; }
  const VecX& arrival_prior() const { return xbar_; }
  const MatXX& arrival_weight() const { return PL_; }
  MheArrival arrival_update() const { return arrival_; }
  const VecX& state_lower_bound() const { return lbx_; }
  const VecX& state_upper_bound() const { return ubx_; }
  bool prepared() const { return prepared_; }
  QpSolver& qp_solver() { return qp_solver_; }
  const Qp& qp() const { return qp_; }

  // Bytes per data member (memory_layout.hpp; the QP and its solver with
  // their own members where they describe them).
  template <class V>
  static void layout(V& v) {
    layout_member<decltype(X_)>(v, "X_");
    layout_member<decltype(U_)>(v, "U_");
    layout_member<decltype(zy_)>(v, "zy_");
    layout_member<decltype(zu_)>(v, "zu_");
    layout_group(v, "window and arrival vectors, weights, bounds",
                 sizeof(u_last_) + 2 * sizeof(xbar_) + 2 * sizeof(PL_) + sizeof(V_) + sizeof(VN_) + sizeof(Wp_) +
                     2 * sizeof(lbx_) + 3 * sizeof(zmin_));
    layout_member<decltype(integrator_)>(v, "integrator_");
    layout_group(v, "linearisation workspace",
                 2 * sizeof(x_next_) + sizeof(Bu_) + 2 * sizeof(y_) + sizeof(yN_) + 2 * sizeof(Jx_) + 2 * sizeof(Ju_) +
                     sizeof(JNx_));
    layout_member<decltype(qp_)>(v, "qp_");
    layout_member<decltype(sol_)>(v, "sol_");
    layout_member<decltype(qp_solver_)>(v, "qp_solver_");
  }

  static VecX to_si(const VecX& x) {
    VecX s;
    for (int i = 0; i < NX; ++i) s(i) = x(i) * Model::kStateScale[i];
    return s;
  }
  static VecX to_solver_units(const VecX& x_si) {
    VecX s;
    for (int i = 0; i < NX; ++i) s(i) = x_si(i) / Model::kStateScale[i];
    return s;
  }

 private:
  using Integrator = Rk4Integrator<Model>;
  using VecP = typename Integrator::VecP;
  using VecOd = typename Integrator::VecOd;
  inline static const VecP kNoP = VecP::Zero();
  inline static const VecOd kNoOd = VecOd::Zero();

  // The structure the class comment asks of the outputs, from the sparsity
  // patterns: terminal output i is state i; stage outputs < kNyN are the
  // terminal outputs, the others depend on controls only (so S_k = 0).
  static constexpr bool outputs_have_mhe_structure() {
    if (Model::kYNxNnz != NYN || Model::kYxNnz != NYN || Model::kYuNnz != NU) return false;
    for (int i = 0; i < NYN; ++i) {
      if (Model::kYNxRows[i] != i || Model::kYNxCols[i] != i) return false;
      if (Model::kYxRows[i] != i || Model::kYxCols[i] != i) return false;
    }
    for (int i = 0; i < NU; ++i) {
      if (Model::kYuRows[i] != NYN + i || Model::kYuCols[i] != i) return false;
    }
    return true;
  }
  static_assert(outputs_have_mhe_structure(),
                "MheSolver: terminal outputs must be the first kNyN states, stage outputs "
                "[those states; the controls]");

  static MatXX diagonal_arrival_weight() {
    MatXX P = MatXX::Zero();
    for (int i = 0; i < NX; ++i) P(i, i) = Model::kArrivalWeight[i];
    return P;
  }


  // QP data that never changes: the process noise enters every stage as
  // [0 I] in B and diag(W) in R. Stages beyond the window are neutral.
  void clear_qp() {
    qp_.clear();
    qp_.x0_fixed = false;
    for (int k = 0; k < N; ++k) {
      qp_.B[k].template rightCols<NX>().setIdentity();
      qp_.R[k].diagonal().template tail<NX>() = Wp_;
      neutral_stage(k);
    }
  }
  // A stage after the newest node: x_{k+1} = x_k + w_k at no cost, so it
  // follows the newest node and leaves the solution of the window unchanged.
  void neutral_stage(int k) {
    qp_.A[k].setIdentity();
    qp_.B[k].template leftCols<NU>().setZero();
    qp_.b[k].setZero();
    qp_.Q[k + 1].setZero();
    qp_.q[k + 1].setZero();
    qp_.S[k].setZero();
    qp_.R[k].template topLeftCorner<NU, NU>().setIdentity();
    qp_.r[k].setZero();
    qp_.lbx[k + 1].setConstant(-std::numeric_limits<double>::infinity());
    qp_.ubx[k + 1].setConstant(std::numeric_limits<double>::infinity());
  }

  // Appends a node (start-up) or moves the window by one node.
  void advance() {
    if (n_ < N) {
      ++n_;
    } else {
      // The previous window's estimate of its second node is the new prior.
      if (arrival_ == MheArrival::kFilter && filter_ready_) {
        xbar_ = xbar_filter_;
        PL_ = PL_filter_;
      } else {
        xbar_ = X_[1];
      }
      for (int k = 0; k < N; ++k) {
        X_[k] = X_[k + 1];
        zy_[k] = zy_[k + 1];
      }
      for (int k = 0; k + 1 < N; ++k) {
        U_[k] = U_[k + 1];
        zu_[k] = zu_[k + 1];
      }
    }
    // The new interval: the latest measured controls held, the new node
    // predicted, or a copy of the previous one where the prediction is not
    // finite (extreme but finite measurements): a NaN in the window would be
    // handed out by the getters and never leave it (as in RtiSolver::shift;
    // found by tests/fuzz/fuzz_nmhe_c_api). linearise() then reports the
    // model's overflow as kNumericalError.
    U_[n_ - 1] = u_last_;
    zu_[n_ - 1] = u_last_;
    Integrator::simulate(X_[n_ - 1], U_[n_ - 1], kNoP, kNoOd, x_next_);
    X_[n_] = x_next_.allFinite() ? x_next_ : X_[n_ - 1];
    zy_[n_].setZero();
    newest_measured_ = false;
  }

  // Gauss-Newton QP of the window at (X_, U_), except the gradients that the
  // newest measurement changes (q[n-1], r[n-1], q[n]: newest_gradients()).
  bool linearise() {
    const int n = n_;
    bool finite = true;
    for (int k = 0; k < n; ++k) {
      integrator_.integrate(X_[k], U_[k], kNoP, kNoOd, x_next_, qp_.A[k], Bu_);
      qp_.B[k].template leftCols<NU>() = Bu_;
      qp_.b[k].setZero();
      // The noise w_k = x_{k+1} - F(x_k, u_k) is linearised where it is
      // consistent, so b_k = 0 and its gradient W w_k sits in r_k.
      qp_.r[k].template tail<NX>() = Wp_.cwiseProduct(X_[k + 1] - x_next_);
      Model::stage_output(X_[k].data(), U_[k].data(), nullptr, nullptr, y_.data(), Jx_.data(), Ju_.data());
      // Gauss-Newton blocks. By the output structure (outputs_have_mhe_structure)
      // output i < kNyN depends on state i only and output kNyN + i on control i
      // only: Q_k and R_k are diagonal, S_k = 0.
      qp_.Q[k].setZero();
      qp_.Q[k].diagonal().template head<NYN>() = output_weight_x(Jx_, V_);
      qp_.R[k].template topLeftCorner<NU, NU>() = output_weight_u(Ju_).asDiagonal();
      if (k + 1 < n) {
        const VecY res = y_ - stage_measurement(k);
        stage_gradients(k, Jx_, Ju_, res);
      } else {
        y_last_ = y_;
        Jx_last_ = Jx_;
        Ju_last_ = Ju_;
      }
      finite = finite && qp_.A[k].allFinite() && Bu_.allFinite() && x_next_.allFinite() && y_.allFinite();
    }
    Model::terminal_output(X_[n].data(), nullptr, nullptr, yN_.data(), JNx_.data());
    qp_.Q[n].setZero();
    qp_.Q[n].diagonal().template head<NYN>() = output_weight_x(JNx_, VN_);
    // Arrival cost on node 0.
    qp_.Q[0] += PL_;
    arrival_q_.noalias() = PL_ * (X_[0] - xbar_);
    if (n >= 2) qp_.q[0] += arrival_q_;
    for (int k = 0; k <= n; ++k) {
      qp_.lbx[k] = lbx_ - X_[k];
      qp_.ubx[k] = ubx_ - X_[k];
    }
    if (n < N) neutral_stage(n);  // the stage the window has just taken over from the tail
    return finite && yN_.allFinite();
  }

  // Gradients of the newest stage and node, with the newest measurement.
  void newest_gradients() {
    const int n = n_;
    if (n > 0) {
      stage_gradients(n - 1, Jx_last_, Ju_last_, y_last_ - stage_measurement(n - 1));
      if (n == 1) qp_.q[0] += arrival_q_;
    }
    qp_.q[n].setZero();
    for (int i = 0; i < NYN; ++i) qp_.q[n](i) = JNx_(i, i) * VN_(i) * (yN_(i) - zy_[n](i));
    if (n == 0) qp_.q[0] += arrival_q_;
  }

  // Diagonals of the Gauss-Newton blocks J'VJ (see linearise()).
  template <class J, class W>
  static VecYN output_weight_x(const J& jx, const W& v) {
    VecYN d;
    for (int i = 0; i < NYN; ++i) d(i) = jx(i, i) * jx(i, i) * v(i);
    return d;
  }
  VecU output_weight_u(const Eigen::Matrix<double, NY, NU>& ju) const {
    VecU d;
    for (int i = 0; i < NU; ++i) d(i) = ju(NYN + i, i) * ju(NYN + i, i) * V_(NYN + i);
    return d;
  }
  // q_k = Jx'V res, ru_k = Ju'V res for the stage residual res = y - z.
  void stage_gradients(int k, const Eigen::Matrix<double, NY, NX>& jx, const Eigen::Matrix<double, NY, NU>& ju,
                       const VecY& res) {
    qp_.q[k].setZero();
    for (int i = 0; i < NYN; ++i) qp_.q[k](i) = jx(i, i) * V_(i) * res(i);
    for (int i = 0; i < NU; ++i) qp_.r[k](i) = ju(NYN + i, i) * V_(NYN + i) * res(NYN + i);
  }

  // Filter update of the arrival cost for when the window next moves: the
  // minimiser and Hessian of the first stage's cost seen from node 1, at the
  // linearisation point (X_ before the step).
  void filter_prior() {
    const MatXX& H = qp_solver_.first_prediction_hessian();
    MatXX L = H;
    if (!cholesky_in_place(L)) {
      filter_ready_ = false;
      return;
    }
    VecX d = -qp_solver_.first_prediction_gradient();
    cholesky_solve_in_place(L, d);
    xbar_filter_ = X_[1] + d;
    PL_filter_ = 0.5 * (H + H.transpose());
    filter_ready_ = xbar_filter_.allFinite();
  }

  // Window (linearisation point and estimate), measurements, weights.
  std::array<VecX, N + 1> X_;
  std::array<VecU, N> U_;
  std::array<VecYN, N + 1> zy_;  // state outputs measured at node k
  std::array<VecU, N> zu_;       // controls measured over interval k
  VecU u_last_;
  VecX xbar_, xbar_filter_;
  MatXX PL_, PL_filter_;
  bool filter_ready_ = false;
  MheArrival arrival_ = MheArrival::kFixedWeights;
  VecY V_;
  VecYN VN_;
  VecX Wp_;
  VecX lbx_, ubx_;
  VecY zmin_, zmax_;
  VecY z_pending_;
  bool has_pending_ = false;
  bool newest_measured_ = false;
  int n_ = 0;
  long measurements_ = 0;

  // Workspace.
  Integrator integrator_;
  VecX x_next_, arrival_q_;
  typename Integrator::MatXU Bu_;
  VecY y_, y_last_;
  VecYN yN_;
  Eigen::Matrix<double, NY, NX> Jx_, Jx_last_;
  Eigen::Matrix<double, NY, NU> Ju_, Ju_last_;
  Eigen::Matrix<double, NYN, NX> JNx_;
  Qp qp_;
  QpSolution sol_;
  QpSolver qp_solver_;

  bool prepared_ = false;
  SolverStatus status_ = SolverStatus::kSuccess;
  double step_norm_ = 0.0;
};

}  // namespace nmpc
