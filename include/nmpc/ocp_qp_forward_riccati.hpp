// Forward (information-form) Riccati solver for the stage-structured QP of
// moving horizon estimation (MheQp below: an OcpQp whose first node is free
// with an arrival cost and whose stage "controls" are [u_k; w_k], w_k the
// additive process noise of the dynamics, stored by its non-trivial blocks). The window is factorised forward,
// from the arrival cost to the newest node, as an information-form Kalman
// filter would, so that the newest measurement enters last. State bounds are
// handled by an active-set iteration on that factorisation or, as the last
// resort, by a primal-dual interior point whose Newton systems are the same
// forward recursion with the barrier on the diagonal of Q_k.
//
// Embedded use: fixed-size members only (no heap, no exceptions, no RTTI); the
// object may live in static storage. Not thread-safe.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <type_traits>
#include <utility>

#include "nmpc/dense_kernels.hpp"
#include "nmpc/mehrotra.hpp"
#include "nmpc/memory_layout.hpp"
#include "nmpc/ocp_qp.hpp"
#include "nmpc/ocp_qp_ipm.hpp"  // OcpQpIpmOptions: the interior point's parameters
#include "nmpc/packed_lower.hpp"
#include "nmpc/shared_workspace.hpp"

namespace nmpc {

// The QP of one MHE Gauss-Newton step: the OcpQp<NX, NU + NX, N> (ocp_qp.hpp)
// with stage "controls" [du_k; dw_k], dw_k the additive process noise, and
//
//   B_k = [Bu_k, I],  R_k = [Ru_k 0; 0 diag(W_k)],  S_k = [Su_k; 0],
//   r_k = [ru_k; rw_k],  x_0 free (Q_0 holds the arrival cost),  no control bounds,
//
// stored by its non-trivial blocks only: the identity noise columns of B, the
// zero blocks of R and S and the noise weight's off-diagonal are implicit
// (the NMHE's: 498 080 B as a general OcpQp<18, 22, 30>, 97 280 B here). Units are the
// caller's; W_k > 0 elementwise. to_ocp_qp() writes the general form (for
// checks against a general solver or a dense KKT solve).
//
// NXD: the states whose dynamics are stored, the leading ones; the others
// (an estimator's parameter states) have identity dynamics, x_{k+1,i} =
// x_{k,i} + w_{k,i}: their rows of A_k are those of the identity and of Bu_k
// zero, implicit (A and Bu hold the first NXD rows; the NMHE's 6 parameter
// states: 31 680 B). The products below apply the full A_k and Bu_k.
//
// Structure (MheQpStructure): what else is known to vanish, so not stored.
// With kDiagonalQ the Q_k of nodes 1..N are diagonal and stored as their
// diagonals (Qd; the NMHE's sensors each measure one state: 73 440 B less);
// Q_0, which holds the arrival cost, is always dense (Q[0]). Read Q_k
// through add_Q(), Q_times(), Q_row_dot(), dense_Q(); write node k >= 1's
// through Q_diagonal(k) then, Q[k] otherwise. Without kCrossTerms Su_k = 0
// and Su is not stored (no output depends on both states and controls, as
// the NMHE's: 17 280 B less); read it through dense_Su(). With kSharedW
// the noise weight is the same at every stage and stored once, in W[0]
// (4 176 B less); read it through noise_weight(k). With BoundedStates = nb
// >= 0 only the trailing nb states may be bounded (an estimator's parameter
// states; the generator knows which states have a min or max): lbx, ubx,
// the solution's bound multipliers and the interior point's slacks,
// multipliers and barrier terms hold those nb components (the NMHE's 6 of
// 18); read the bounds through lower(k, i), upper(k, i). The default (-1)
// lets every state be bounded. AProfile: the column profile of A_k's
// stored rows, a type with static constexpr std::array<int, NX> kHeight:
// column j's entries below row kHeight[j] are zero and not stored (the
// NMHE's: the transitive closure of the generated f_x pattern that
// rk4.hpp's sensitivities keep, 147 of 12 x 18 entries, 16 560 B less);
// every column of the diagonal must reach it (kHeight[j] > j for j < NXD).
// The default, MheQpDenseA, stores whole columns; MheQpColumnProfile<h...>
// is the profile of heights h. Read and write A_k through A_times(),
// At_times(), add_A_column(), A_column_dot(), A_rows(), dense_A(), set_A().
struct MheQpDenseA {};
template <int... H>
struct MheQpColumnProfile {
  static constexpr std::array<int, sizeof...(H)> kHeight{{H...}};
};
template <bool DiagonalQ, bool CrossTerms = true, bool SharedW = false, int BoundedStates = -1,
          class AProfile = MheQpDenseA>
struct MheQpStructure {
  static constexpr bool kDiagonalQ = DiagonalQ;
  static constexpr bool kCrossTerms = CrossTerms;
  static constexpr bool kSharedW = SharedW;
  static constexpr int kBoundedStates = BoundedStates;
  using AColumnProfile = AProfile;
};
using MheQpGeneral = MheQpStructure<false, true, false>;

template <int NX_, int NU_, int N_, int NXD_ = NX_, class Structure_ = MheQpGeneral>
struct MheQp {
  static constexpr int NX = NX_;
  static constexpr int NU = NU_;
  static constexpr int N = N_;
  static constexpr int NXD = NXD_;
  static constexpr int NXC = NX - NXD;  // states with identity dynamics
  using Structure = Structure_;
  static constexpr bool kDiagonalQ = Structure::kDiagonalQ;
  static constexpr bool kCrossTerms = Structure::kCrossTerms;
  static constexpr bool kSharedW = Structure::kSharedW;
  // The states that may be bounded: kBoundFirst..NX-1.
  static constexpr int NB = Structure::kBoundedStates < 0 ? NX : Structure::kBoundedStates;
  static constexpr int kBoundFirst = NX - NB;
  static_assert(NXD >= 0 && NXD <= NX, "MheQp: NXD out of range");
  static_assert(NB >= 0 && NB <= NX, "MheQp: BoundedStates out of range");

 private:
  static constexpr std::array<int, NX> a_heights() {
    std::array<int, NX> h{};
    for (int j = 0; j < NX; ++j) {
      if constexpr (std::is_same_v<typename Structure::AColumnProfile, MheQpDenseA>) h[j] = NXD;
      else h[j] = Structure::AColumnProfile::kHeight[j];
    }
    return h;
  }
  static constexpr bool a_heights_valid() {
    for (int j = 0; j < NX; ++j) {
      if (a_heights()[j] < 0 || a_heights()[j] > NXD || (j < NXD && a_heights()[j] <= j)) return false;
    }
    return true;
  }
  static_assert(a_heights_valid(), "MheQp: A's column profile must lie in NXD rows and contain the diagonal");
  static constexpr std::array<int, NX + 1> a_offsets() {
    std::array<int, NX + 1> o{};
    for (int j = 0; j < NX; ++j) o[j + 1] = o[j] + a_heights()[j];
    return o;
  }

 public:
  // A_k's stored rows: column j's first kAHeight[j] entries at kAOffset[j].
  static constexpr std::array<int, NX> kAHeight = a_heights();
  static constexpr std::array<int, NX + 1> kAOffset = a_offsets();
  static constexpr int kANnz = kAOffset[NX];
  using VecX = Eigen::Matrix<double, NX, 1>;
  using VecU = Eigen::Matrix<double, NU, 1>;
  using MatXX = Eigen::Matrix<double, NX, NX>;
  using MatXU = Eigen::Matrix<double, NX, NU>;
  using MatUX = Eigen::Matrix<double, NU, NX>;
  using MatUU = Eigen::Matrix<double, NU, NU>;
  using VecB = Eigen::Matrix<double, NB, 1>;  // the boundable components

  std::array<Eigen::Matrix<double, kANnz, 1>, N> A;  // rows 0..NXD-1 of A_k by its column profile
  std::array<Eigen::Matrix<double, NXD, NU>, N> Bu;  // rows 0..NXD-1 of Bu_k
  std::array<VecX, N> b;
  // Dense Q_k: all nodes' (Q[N] the newest node's), or with kDiagonalQ node 0's only.
  std::array<MatXX, kDiagonalQ ? 1 : N + 1> Q;
  std::array<VecX, kDiagonalQ ? N : 0> Qd;  // kDiagonalQ: diagonal of Q_k in Qd[k - 1], k = 1..N
  std::array<MatUX, kCrossTerms ? N : 0> Su;  // kCrossTerms only
  std::array<MatUU, N> Ru;
  std::array<VecX, kSharedW ? 1 : N> W;  // diagonal of the noise weight (kSharedW: every stage's)
  std::array<VecX, N + 1> q;
  std::array<VecU, N> ru;
  std::array<VecX, N> rw;
  std::array<VecB, N + 1> lbx, ubx;  // components kBoundFirst..NX-1

  MheQp() { clear(); }

  // The bounds of state component i of node k (+-inf where none may be).
  double lower(int k, int i) const {
    return i >= kBoundFirst ? lbx[k](i - kBoundFirst) : -std::numeric_limits<double>::infinity();
  }
  double upper(int k, int i) const {
    return i >= kBoundFirst ? ubx[k](i - kBoundFirst) : std::numeric_limits<double>::infinity();
  }

  // A_k x, A_k'y, Bu_k u, Bu_k'y with the implicit rows (A_k column by
  // column over its profile, each a fixed-size segment).
  VecX A_times(int k, const VecX& x) const {
    VecX y;
    y.template head<NXD>().setZero();
    add_A_times(k, x, y, std::make_index_sequence<NX>{});
    y.template tail<NXC>() = x.template tail<NXC>();
    return y;
  }
  VecX At_times(int k, const VecX& y) const {
    VecX r;
    At_times(k, y, r, std::make_index_sequence<NX>{});
    r.template tail<NXC>() += y.template tail<NXC>();
    return r;
  }
  VecX Bu_times(int k, const VecU& u) const {
    VecX y;
    y.template head<NXD>().noalias() = Bu[k] * u;
    y.template tail<NXC>().setZero();
    return y;
  }
  VecU But_times(int k, const VecX& y) const {
    VecU r;
    r.noalias() = Bu[k].transpose() * y.template head<NXD>();
    return r;
  }
  // Column i of A_k, times c, added to e.
  void add_A_column(int k, int i, double c, VecX& e) const {
    e.head(kAHeight[i]) += c * A_column(k, i);
    if (i >= NXD) e(i) += c;
  }
  // Column i of A_k's stored rows dotted with the first NXD entries of v.
  double A_column_dot(int k, int i, const VecX& v) const { return A_column(k, i).dot(v.head(kAHeight[i])); }
  // Rows 0..NXD-1 of A_k into the NXD x NX block `out` (zeros below the profile).
  template <class Block>
  void A_rows(int k, Block&& out) const {
    for (int j = 0; j < NX; ++j) {
      out.col(j).head(kAHeight[j]) = A_column(k, j);
      out.col(j).tail(NXD - kAHeight[j]).setZero();
    }
  }
  // A_k = rows 0..NXD-1 of `a` (NXD or more rows, NX columns); its entries
  // below the profile are dropped (they must be zero).
  template <class M>
  void set_A(int k, const M& a) {
    for (int j = 0; j < NX; ++j) A[k].segment(kAOffset[j], kAHeight[j]) = a.col(j).head(kAHeight[j]);
  }
  bool A_finite(int k) const { return A[k].allFinite(); }
  // The full A_k and Bu_k.
  MatXX dense_A(int k) const {
    MatXX a = MatXX::Identity();
    A_rows(k, a.template topRows<NXD>());
    return a;
  }
  MatXU dense_Bu(int k) const {
    MatXU b = MatXU::Zero();
    b.template topRows<NXD>() = Bu[k];
    return b;
  }

  // Column j of A_k's stored rows.
  auto A_column(int k, int j) const { return A[k].segment(kAOffset[j], kAHeight[j]); }
  template <std::size_t... J>
  void add_A_times(int k, const VecX& x, VecX& y, std::index_sequence<J...>) const {
    (add_A_column_times<int(J)>(k, x(int(J)), y), ...);
  }
  template <int J>
  void add_A_column_times(int k, double c, VecX& y) const {
    constexpr int h = kAHeight[J];
    if constexpr (h > 0) y.template head<h>() += c * A[k].template segment<h>(kAOffset[J]);
  }
  template <std::size_t... J>
  void At_times(int k, const VecX& y, VecX& r, std::index_sequence<J...>) const {
    ((r(int(J)) = column_dot<int(J)>(k, y)), ...);
  }
  template <int J>
  double column_dot(int k, const VecX& y) const {
    constexpr int h = kAHeight[J];
    if constexpr (h > 0) return A[k].template segment<h>(kAOffset[J]).dot(y.template head<h>());
    return 0.0;
  }

  // Q_k with its structure: P += Q_k, Q_k x, row i of Q_k times x, the dense Q_k,
  // Q_k = 0, and (kDiagonalQ, k >= 1) the diagonal to write.
  template <class M>
  void add_Q(int k, M& P) const {
    if constexpr (kDiagonalQ) {
      if (k > 0) {
        P.diagonal() += Qd[k - 1];
        return;
      }
    }
    P += Q[k];
  }
  VecX Q_times(int k, const VecX& x) const {
    if constexpr (kDiagonalQ) {
      if (k > 0) return Qd[k - 1].cwiseProduct(x);
    }
    return Q[k] * x;
  }
  double Q_row_dot(int k, int i, const VecX& x) const {
    if constexpr (kDiagonalQ) {
      if (k > 0) return Qd[k - 1](i) * x(i);
    }
    return Q[k].row(i).dot(x);
  }
  MatXX dense_Q(int k) const {
    if constexpr (kDiagonalQ) {
      if (k > 0) return Qd[k - 1].asDiagonal();
    }
    return Q[k];
  }
  void clear_Q(int k) {
    if constexpr (kDiagonalQ) {
      if (k > 0) {
        Qd[k - 1].setZero();
        return;
      }
    }
    Q[k].setZero();
  }
  const VecX& noise_weight(int k) const { return W[kSharedW ? 0 : k]; }
  MatUX dense_Su(int k) const {
    if constexpr (kCrossTerms) return Su[k];
    return MatUX::Zero();
  }
  VecX& Q_diagonal(int k) {
    static_assert(kDiagonalQ, "MheQp::Q_diagonal: Q_k is dense");
    return Qd[k - 1];
  }

  // Zero data, unit noise weights, no bounds.
  void clear() {
    constexpr double inf = std::numeric_limits<double>::infinity();
    for (int k = 0; k < N; ++k) {
      A[k].setZero(); Bu[k].setZero(); b[k].setZero();
      if constexpr (kCrossTerms) Su[k].setZero();
      Ru[k].setZero();
      if (!kSharedW || k == 0) W[k].setOnes();
      ru[k].setZero(); rw[k].setZero();
    }
    for (int k = 0; k <= N; ++k) {
      clear_Q(k); q[k].setZero();
      lbx[k].setConstant(-inf); ubx[k].setConstant(inf);
    }
  }

  // Bytes per data member (memory_layout.hpp).
  template <class V>
  static void layout(V& v) {
    layout_member<decltype(A)>(v, kANnz < NXD * NX ? "A (column profile)" : "A");
    layout_member<decltype(Bu)>(v, "Bu");
    layout_member<decltype(b)>(v, "b");
    layout_member<decltype(Q)>(v, kDiagonalQ ? "Q (node 0)" : "Q");
    if constexpr (kDiagonalQ) layout_member<decltype(Qd)>(v, "Qd (diagonal, nodes 1..N)");
    if constexpr (kCrossTerms) layout_member<decltype(Su)>(v, "Su");
    layout_member<decltype(Ru)>(v, "Ru");
    layout_member<decltype(W)>(v, "W");
    layout_group(v, "q, ru, rw", sizeof(q) + sizeof(ru) + sizeof(rw));
    layout_group(v, NB < NX ? "lbx, ubx (boundable states)" : "lbx, ubx", 2 * sizeof(lbx));
  }
};

// The general form of an MheQp (x0_fixed false, no control bounds).
template <int NX, int NU, int N, int NXD, class S>
void to_ocp_qp(const MheQp<NX, NU, N, NXD, S>& m, OcpQp<NX, NU + NX, N>& qp) {
  qp.clear();
  qp.x0_fixed = false;
  for (int k = 0; k < N; ++k) {
    qp.A[k] = m.dense_A(k);
    qp.B[k] << m.dense_Bu(k), Eigen::Matrix<double, NX, NX>::Identity();
    qp.b[k] = m.b[k];
    qp.S[k].template topRows<NU>() = m.dense_Su(k);
    qp.R[k].template topLeftCorner<NU, NU>() = m.Ru[k];
    qp.R[k].diagonal().template tail<NX>() = m.noise_weight(k);
    qp.r[k] << m.ru[k], m.rw[k];
  }
  for (int k = 0; k <= N; ++k) {
    qp.Q[k] = m.dense_Q(k);
    qp.q[k] = m.q[k];
    qp.lbx[k].template tail<MheQp<NX, NU, N, NXD, S>::NB>() = m.lbx[k];
    qp.ubx[k].template tail<MheQp<NX, NU, N, NXD, S>::NB>() = m.ubx[k];
  }
}

// Primal-dual solution of an MheQp: that of its general form
// (OcpQpSolution<NX, NU + NX, N>, the same conventions) without the
// control-bound multipliers, which are zero (an MheQp has no control bounds;
// the NMHE's: 10 560 B), and the state-bound multipliers those of the
// boundable states, the trailing NB (MheQp::NB). to_ocp_qp() writes the
// general form (for checks against a general solver or a dense KKT solve).
template <int NX, int NV, int N, int NB = NX>
using MheQpSolution = OcpQpSolution<NX, NV, N, true, double, NB, false>;

// The general form of an MheQpSolution (the multipliers it does not hold zero).
template <int NX, int NV, int N, int NB>
void to_ocp_qp(const MheQpSolution<NX, NV, N, NB>& m, OcpQpSolution<NX, NV, N>& sol) {
  sol.setZero();
  sol.x = m.x;
  sol.u = m.u;
  sol.pi = m.pi;
  for (int k = 0; k <= N; ++k) {
    sol.lam_lbx[k].template tail<NB>() = m.lam_lbx[k];
    sol.lam_ubx[k].template tail<NB>() = m.lam_ubx[k];
  }
}

// primal_feasible() (ocp_qp.hpp) of an MheQp: the dynamics within tol times
// max(1, |b|) and the state bounds within tol times max(1, |finite bound|).
template <int NX, int NU, int N, int NXD, class S>
bool primal_feasible(const MheQp<NX, NU, N, NXD, S>& qp,
                     const MheQpSolution<NX, NU + NX, N, MheQp<NX, NU, N, NXD, S>::NB>& sol, double tol) {
  constexpr int NB = MheQp<NX, NU, N, NXD, S>::NB;
  double eq_scale = 1.0, bnd_scale = 1.0;
  for (int k = 0; k < N; ++k) eq_scale = std::max(eq_scale, qp.b[k].cwiseAbs().maxCoeff());
  for (int k = 0; k <= N; ++k) {
    detail::grow_bound_scale(qp.lbx[k], bnd_scale);
    detail::grow_bound_scale(qp.ubx[k], bnd_scale);
  }
  for (int k = 0; k < N; ++k) {
    Eigen::Matrix<double, NX, 1> e = qp.b[k] - sol.x[k + 1] + sol.u[k].template tail<NX>();
    e += qp.A_times(k, sol.x[k]);
    e += qp.Bu_times(k, sol.u[k].template head<NU>());
    if (!(e.cwiseAbs().maxCoeff() <= tol * eq_scale)) return false;  // NaN fails
  }
  for (int k = 0; k <= N; ++k) {
    if (!detail::within_bounds(qp.lbx[k], sol.x[k].template tail<NB>(), qp.ubx[k], tol * bnd_scale)) return false;
  }
  return true;
}

// Solver of an MheQp on its first n stages (n <= N, set by prepare()).
// Q_k, Su_k, Ru_k, q_k, r_k, b_k and the state bounds are arbitrary
// (the QP must be strictly convex: the arrival cost and Ru_k > 0 see to that).
// Control bounds are not supported (every path ignores them). Only the first
// n stages are read; the solution beyond them is x_k = x_n, u_k = 0, pi_k = 0,
// which is the solution of the whole QP when the stages k >= n are neutral
// (MheSolver gives them A = I, Bu = 0, no cost, no bounds).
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
// The matrices depend on A, B, Q, R, S only. prepare() computes them and every
// linear term that does not involve the last stage's q_{n-1}, r_{n-1}, b_{n-1}
// or the newest node's q_n; solve() takes those as they are then (the newest
// measurement), which costs O(n (NX + NU)^2). Its result is the exact QP
// solution whenever it satisfies the state bounds.
//
// Storage. Per stage only L_k^{-1}, packed (PackedLower: (NX+NU)(NX+NU+1)/2
// values; explicit, so that applying M_k^{-1} is two triangular products
// without a substitution's dependency chain), and the linear terms. G_k is
// not stored: it is applied as G_k d = M_k^{-1} C_k'(W_k d) and G_k'g =
// W_k C_k M_k^{-1} g with the QP's own A_k, Bu_k (for the NMHE 95 KB less,
// at two triangular products and one product with C_k' more per stage of
// the backward sweep).
//
// State bounds, active set. When it does not (an estimated parameter at its
// bound), a primal-dual active-set iteration (Hintermueller, Ito & Kunisch,
// SIAM J. Optim. 13(3), 2003) on the same factorisation adds the violated
// bounds as equalities and drops those whose multiplier has the wrong sign:
// with a bound multiplier nu_j on component j the solution is
// x_unc + sum_j r_j nu_j, where the response r_j (the solution for the
// gradient -e_j alone) costs one more forward and backward sweep, independent
// of the measurement. prepare() computes the responses of the bounds the
// linearisation point sits on (where the last step ended on a bound) and
// starts the iteration from them, so that solve() computes only those of
// bounds that become active anew. It needs at most MaxBounded bounded state
// components in the window, at most kMaxActive of them active at once
// (MaxActive, or with MaxActive = 0 as many as the active set's matrices
// hold in the storage they share with the interior point's data, at most
// MaxBounded: the NMHE's 43 of 62) and max_active_set_iterations iterations.
//
// State bounds, interior point. Otherwise, or if a factorisation failed, or
// without a prepare() since the last solve(), Mehrotra's predictor-corrector
// interior point solves the QP from a cold start (z = 0 pushed inside the
// bounds; the parameters and the convergence test of OcpQpIpm, see
// OcpQpIpmOptions: max_iterations, tol, mu0, init_slack, step_fraction; the
// others do not apply). Its Newton system is the QP above with Q_k + Sigma_k
// (Sigma_k = lam/slack of node k's bounds, diagonal) and a shifted gradient,
// so each iteration costs one forward factorisation and two sweeps
// (predictor, corrector), and reuses the active set's and the factorisation's
// storage. Intervals narrower than 0.2 tol scale are widened about their
// middle, as OcpQpIpm does. Its answer, converged or stopped by the
// iteration cap, is then polished (polish()): its active set held as
// equalities and solved exactly, corrected up to max_polish_iterations
// times. Every path returns the exact QP solution, the interior point when
// its polish succeeds (polished_last()) and otherwise to its tolerance, or
// kMaxIterations at the cap.
//
// Solution conventions as OcpQpIpm's (ocp_qp_ipm.hpp): x, u (= [du; dw]), pi
// and the state-bound multipliers on the first n stages; x_k = x_n and u_k = 0
// beyond.
template <int NX_, int NU_, int N_, int MaxBounded = 2 * (N_ + 1), int NXD = NX_, class Structure = MheQpGeneral,
          int MaxActive = MaxBounded>
class OcpQpForwardRiccati {
 public:
  static constexpr int NX = NX_;   // states (incl. appended parameters)
  static constexpr int NU = NU_;   // measured controls
  static constexpr int N = N_;     // intervals of a full window
  static constexpr int NV = NU + NX;  // QP stage controls [u; w]
  static constexpr int NXI = NX + NU;  // eliminated per stage: [x_k; u_k]
  using Qp = MheQp<NX, NU, N, NXD, Structure>;
  static constexpr int NB = Qp::NB;  // boundable states, from B0
  static constexpr int B0 = Qp::kBoundFirst;
  using Solution = MheQpSolution<NX, NV, N, NB>;

  enum class Path { kNone, kRiccati, kActiveSet, kInteriorPoint };

  OcpQpForwardRiccati() = default;

  // Factorises the first n stages of qp (0 <= n <= N). Call when all data but
  // q[n-1], r[n-1], b[n-1], q[n] is final (the bounds included). Returns false
  // (and solve() uses the interior point) if a factorisation fails, i.e. the
  // QP is not strictly convex or the data are not finite.
  bool prepare(const Qp& qp, int n) {
    prepared_ = false;
    barrier_ = false;
    if (n < 0 || n > N) return false;
    n_ = n;
    if (!factorise(qp, qp)) return false;
    pbase_ = linear_sweep(qp, qp);
    predict_active_set(qp);
    prepared_ = true;
    return true;
  }

  // Solves qp (see prepare() for which data may have changed since): the
  // Riccati solution if it meets the state bounds, else the active-set
  // iteration's; the interior point without a successful prepare() since the
  // last solve() or when the active-set iteration gives up.
  QpStatus solve(const Qp& qp, Solution& sol) {
    const bool prepared = prepared_ && use_prepared_;
    prepared_ = false;
    polished_ = false;
    if (prepared && riccati(qp, qp, sol)) {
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
    // The filter's prediction (first_prediction_*) is that of the QP itself,
    // not of a barrier problem.
    const MatXX Pt0 = Pt0_;
    const VecX pt0 = pt0_;
    const QpStatus s = interior_point(qp, sol);
    Pt0_ = Pt0;
    pt0_ = pt0;
    barrier_ = false;
    return s;
  }

  // Window length of the last prepare().
  int intervals() const { return n_; }
  // Iterations of the last solve: 0 on the Riccati path, active-set
  // iterations (one per change of the active set) or interior-point iterations.
  int iterations() const { return iterations_; }
  int& max_active_set_iterations() { return max_active_set_iterations_; }
  // false: every solve() by the interior point, cold (a worst-case
  // measurement).
  bool& use_prepared() { return use_prepared_; }
  Path last_path() const { return path_; }
  // The cost of the first node and stage given x_1, 1/2 dx_1'Pt dx_1 + pt'dx_1
  // (without node 1's own cost), from the last prepare() and solve() with n >= 1:
  // the information-form prediction a filter would carry to node 1.
  const Eigen::Matrix<double, NX, NX>& first_prediction_hessian() const { return Pt0_; }
  const Eigen::Matrix<double, NX, 1>& first_prediction_gradient() const { return pt0_; }
  // The interior point's parameters (see the class comment for those used).
  OcpQpIpmOptions& fallback_options() { return ipm_options_; }
  // Polish iterations after the interior point (0: none) and whether the
  // last solve() ended with a successful polish (an exact solution).
  int& max_polish_iterations() { return max_polish_iterations_; }
  bool polished_last() const { return polished_; }
  // Bound violation accepted on the Riccati path, relative to max(1, |bound|).
  double& bound_tolerance() { return bound_tolerance_; }

  // Bytes per data member (memory_layout.hpp), the small ones grouped.
  template <class V>
  static void layout(V& v) {
    layout_member<decltype(Linv_)>(v, "Linv_ (packed)");
    layout_group(v, "h_, pte_", sizeof(h_) + sizeof(pte_));
    layout_member<decltype(stage_ws_)>(v, "stage_ws_");
    layout_group(v, "Pn_, Pt_last_, Pt0_", 3 * sizeof(Pn_));
    layout_group(v, "active set: indices, values", 5 * sizeof(node_) + 4 * sizeof(xu_));
    layout_member<decltype(ws_)>(v, "ws_");
    layout_member<decltype(fix_)>(v, "fix_");
  }

 private:
  using VecX = typename Qp::VecX;
  using VecU = typename Qp::VecU;
  using VecV = Eigen::Matrix<double, NV, 1>;
  using MatXX = typename Qp::MatXX;
  using VecXi = Eigen::Matrix<double, NXI, 1>;
  // factorise()'s operands of NX and NXI rows, padded to whole SIMD packets.
  static constexpr int NXP = simd_padded<double>(NX);
  static constexpr int NXIP = simd_padded<double>(NXI);
  using Stacked = Eigen::Matrix<double, NXIP + NXP, NXI>;
  static constexpr double kInf = std::numeric_limits<double>::infinity();
  static constexpr MehrotraPolicy kMehrotra{1e-3, 1e-12, 1.0 - 1e-10};

  static double scale(double v) { return std::isfinite(v) ? std::max(1.0, std::fabs(v)) : 1.0; }

  // The linear data (q, r, b) of the QP come from `lin`: the QP itself, or
  // the interior point's residuals (StepData); the matrices always from qp.

  // e_k = b_k - W^{-1} rw_k: the residual of x_{k+1} = C xi + e that the
  // noise cost pulls towards.
  // With fixing_ it includes the held components' A_k(:, i) c_i.
  template <class Lin>
  VecX noise_offset(const Qp& qp, const Lin& lin, int k) const {
    VecX e = lin.b[k] - lin.rw[k].cwiseQuotient(qp.noise_weight(k));
    if (fixing_) {
      for (int i = 0; i < NX; ++i)
        if (fix_[k][i] != 0) qp.add_A_column(k, i, fix_value(qp, k, i), e);
    }
    return e;
  }

  // The lower triangle of C'WC (C' as Ct, inner dimension NXD) into Z's top
  // block, by column blocks B of 8 from row 8 B down (the strict upper part
  // of the diagonal blocks gets values too, unread).
  template <class Z, int... B>
  static EIGEN_ALWAYS_INLINE void lower_product(const Eigen::Matrix<double, NXIP, NXD>& Ct, const Eigen::Matrix<double, NXD, NXI>& WC,
                            Z& z, std::integer_sequence<int, B...>) {
    ((z.template block<NXIP - 8 * B, std::min(8, NXI - 8 * B)>(8 * B, 8 * B).noalias() =
          Ct.template middleRows<NXIP - 8 * B>(8 * B).lazyProduct(
              WC.template middleCols<std::min(8, NXI - 8 * B)>(8 * B))),
     ...);
  }
  // The lower triangle of the leading NX x NX block of Yt Yt' into YY, by
  // column blocks as lower_product().
  template <class Y, int... B>
  static EIGEN_ALWAYS_INLINE void lower_gram(const Y& Yt, Eigen::Matrix<double, NXP, NX>& YY, std::integer_sequence<int, B...>) {
    ((YY.template block<NXP - 8 * B, std::min(8, NX - 8 * B)>(8 * B, 8 * B).noalias() =
          Yt.template middleRows<NXP - 8 * B>(8 * B).lazyProduct(
              Yt.template middleRows<std::min(8, NX - 8 * B)>(8 * B).transpose())),
     ...);
  }

  // The matrices of the recursion over the first n_ stages (with the barrier
  // diagonal ipm().dQ added to Q_k when barrier_), the terms
  // pte_k = (W - Y'Y) e_k of the stages before the last, Pt_last_ of the last.
  // With fixing_ (the polish), the components fix_ of each node are held at
  // their bound: their columns of C and rows and columns of M are taken out
  // (M gets a unit diagonal there), what the held values contribute to the
  // cost goes into the linear data ipm().step (q_k, ru_k) as it is formed (lin
  // is then ipm().step), their share of the dynamics into e_k (noise_offset()).
  template <class Lin>
  bool factorise(const Qp& qp, const Lin& lin) {
    const int n = n_;
    StageScratch& f = stage_ws_.use_first();
    MatXX P = qp.Q[0];
    if (barrier_) P.diagonal().template tail<NB>() += ipm().dQ[0];
    for (int k = 0; k < n; ++k) {
      const VecX& wd = qp.noise_weight(k);
      if (!(wd.minCoeff() > 0.0)) return false;
      // C = [A_k Bu_k] is stored by its NXD dynamic rows Cd; its other rows
      // are those of the identity (parameter states), so C'WC = Cd'Wd Cd +
      // diag(w) on the parameter columns. Held components (fix_, the polish)
      // take their columns out of C.
      qp.A_rows(k, f.Ct.template topLeftCorner<NX, NXD>().transpose());  // stored by its column profile
      f.Ct.template block<NU, NXD>(NX, 0) = qp.Bu[k].transpose();
      if (fixing_) {
        for (int i = 0; i < NX; ++i)
          if (fix_[k][i] != 0) f.Ct.row(i).setZero();
      }
      f.WC = wd.template head<NXD>().asDiagonal() * f.Ct.template topRows<NXI>().transpose();
      // Z = [M; W C] for cholesky_with_inverse_in_place: M = H + C'WC, its
      // lower triangle only (blocks of 8 columns from their diagonal down,
      // column-major operands, which vectorise).
      Stacked& Z = f.Z;
      // All of Z is written below but its rows of W C beyond the dynamic ones
      // (zero but for the parameter diagonal) and the strict upper part of
      // M, which is not read (finite: zero at construction, since then
      // L^{-T} values).
      Z.template bottomRows<NXP - NXD>().setZero();
      lower_product(f.Ct, f.WC, Z, std::make_integer_sequence<int, (NXI + 7) / 8>{});
      auto M = Z.template topRows<NXI>();
      M.template topLeftCorner<NX, NX>() += P;
      M.template bottomRightCorner<NU, NU>() += qp.Ru[k];
      if constexpr (Qp::kCrossTerms) M.template bottomLeftCorner<NU, NX>() += qp.Su[k];
      Z.template middleRows<NXD>(NXIP) = f.WC;
      for (int i = NXD; i < NX; ++i) {
        if (fixing_ && fix_[k][i] != 0) continue;
        M(i, i) += wd(i);
        Z(NXIP + i, i) = wd(i);
      }
      if (fixing_) {
        // hold_fixed() reads whole columns: the upper triangle too.
        for (int j = 0; j < NXI; ++j)
          for (int i = j + 1; i < NXI; ++i) M(j, i) = M(i, j);
        hold_fixed(qp, k, M, ipm().step.q[k], &ipm().step.ru[k]);
      }
      // L^{-1} (the transpose of Z's top block, lower triangle) and
      // Y' = W C L^{-T} (Z's bottom rows).
      if (!cholesky_with_inverse_in_place<NXI, NXIP, NXP>(Z)) return false;
      Linv_[k].pack(Z.template topRows<NXI>().transpose());
      // Only the NX x NX block of Y'Y enters P, symmetric: its lower triangle.
      const auto Yt = Z.template bottomRows<NXP>();
      lower_gram(Yt, f.YY, std::make_integer_sequence<int, (NX + 7) / 8>{});
      for (int j = 0; j < NX; ++j) {
        f.Pt(j, j) = wd(j) - f.YY(j, j);
        for (int i = j + 1; i < NX; ++i) f.Pt(i, j) = f.Pt(j, i) = -f.YY(i, j);
      }
      if (k + 1 < n) {
        pte_[k].noalias() = f.Pt * noise_offset(qp, lin, k);
      } else {
        Pt_last_ = f.Pt;
      }
      if (k == 0) Pt0_ = f.Pt;
      P = f.Pt;
      qp.add_Q(k + 1, P);
      if (barrier_) P.diagonal().template tail<NB>() += ipm().dQ[k + 1];
    }
    Pn_ = P;
    if (fixing_) hold_fixed(qp, n, Pn_, ipm().step.q[n], nullptr);
    return cholesky_in_place(Pn_);
  }

  // The bound component i of node k is held at (polish).
  double fix_value(const Qp& qp, int k, int i) const {
    return fix_[k][i] < 0 ? qp.lower(k, i) : qp.upper(k, i);
  }

  // Takes node k's held components out of the symmetric matrix H (whose
  // leading NX rows and columns are node k's state, the rest of the rows ru's):
  // the held values' share H(:, i) c_i moves into the linear terms q, ru; row
  // and column i become e_i (the held component's own equation is then
  // decoupled, its value set by riccati()).
  template <class H>
  void hold_fixed(const Qp& qp, int k, H& h, VecX& q, VecU* ru) const {
    for (int i = 0; i < NX; ++i) {
      if (fix_[k][i] == 0) continue;
      const double c = fix_value(qp, k, i);
      q += c * h.col(i).template head<NX>();
      if (ru) *ru += c * h.col(i).template tail<NU>();
    }
    for (int i = 0; i < NX; ++i) {
      if (fix_[k][i] == 0) continue;
      h.row(i).setZero();
      h.col(i).setZero();
      h(i, i) = 1.0;
    }
  }

  // The gradient of stage k's eliminated variables, g_k = [p_k; ru_k] with
  // p_k = pt_prev + q_k (+ the barrier's dq_k).
  template <class Lin>
  VecXi stage_gradient(const Lin& lin, int k, const VecX& pt_prev) const {
    VecXi g;
    g.template head<NX>() = pt_prev + lin.q[k];
    if (barrier_) g.template segment<NB>(B0) += ipm().dq[k];
    g.template tail<NU>() = lin.ru[k];
    return g;
  }

  // M_k^{-1} g by the packed factor: L^{-T} (L^{-1} g).
  VecXi stage_solve(int k, const VecXi& g) const {
    return Linv_[k].lower_transpose_times(Linv_[k].lower_times(g));
  }

  // C_k xi = A_k x + Bu_k u for xi = [x; u], with C_k's held columns (fix_,
  // the polish) taken out as factorise() takes them out.
  VecX stage_map(const Qp& qp, int k, VecXi xi) const {
    if (fixing_) {
      for (int i = 0; i < NX; ++i)
        if (fix_[k][i] != 0) xi(i) = 0.0;
    }
    return qp.A_times(k, xi.template head<NX>()) + qp.Bu_times(k, xi.template tail<NU>());
  }

  // G_k d = M_k^{-1} C_k'W_k d. With held components (the polish) C_k's
  // columns i are out of G_k; M_k's row and column i are e_i then, so they
  // change component i of the result only, which set_fixed() overwrites.
  VecXi gain_times(const Qp& qp, int k, const VecX& d) const {
    const VecX wd = qp.noise_weight(k).cwiseProduct(d);
    VecXi c;
    c.template head<NX>() = qp.At_times(k, wd);
    c.template tail<NU>() = qp.But_times(k, wd);
    return stage_solve(k, c);
  }

  // For P_k's linear term p_k = pt_prev + q_k: h_k = M_k^{-1} g_k and
  // p~_k = G'g - (W - Y'Y) e = W C h_k - pte_k; returns p~_k. Needs
  // pte_[k] (e_k itself is not stored: noise_offset() forms it where it is
  // needed, from the same linear data).
  template <class Lin>
  VecX pt_next(const Qp& qp, const Lin& lin, int k, const VecX& pt_prev) {
    h_[k] = stage_solve(k, stage_gradient(lin, k, pt_prev));
    return qp.noise_weight(k).cwiseProduct(stage_map(qp, k, h_[k])) - pte_[k];
  }

  // The linear terms of the stages before the last (prepare()'s part of the
  // forward sweep); returns p~_{n-2}, the part of p_{n-1} without q_{n-1}.
  template <class Lin>
  VecX linear_sweep(const Qp& qp, const Lin& lin) {
    VecX pt = VecX::Zero();
    for (int k = 0; k + 1 < n_; ++k) {
      pt = pt_next(qp, lin, k, pt);
      if (k == 0) pt0_ = pt;
    }
    return pt;
  }

  // The last stage's linear terms and the backward sweep: the solution of the
  // QP (with the barrier terms when barrier_) into sol.
  template <class Lin>
  bool riccati(const Qp& qp, const Lin& lin, Solution& sol) {
    const int n = n_;
    VecX pn = lin.q[n];
    if (barrier_) pn.template tail<NB>() += ipm().dq[n];
    if (n > 0) {
      const int k = n - 1;
      pte_[k].noalias() = Pt_last_ * noise_offset(qp, lin, k);
      const VecX pt = pt_next(qp, lin, k, pbase_);
      if (k == 0) pt0_ = pt;
      pn += pt;
    }
    sol.x[n] = -pn;
    cholesky_solve_in_place(Pn_, sol.x[n]);
    if (fixing_) set_fixed(qp, n, sol.x[n]);
    for (int k = n - 1; k >= 0; --k) {
      const VecXi xi = gain_times(qp, k, sol.x[k + 1] - noise_offset(qp, lin, k)) - h_[k];
      sol.x[k] = xi.template head<NX>();
      if (fixing_) set_fixed(qp, k, sol.x[k]);
      auto du = sol.u[k].template head<NU>();
      auto dw = sol.u[k].template tail<NX>();
      du = xi.template tail<NU>();
      dw = sol.x[k + 1] - lin.b[k] - qp.A_times(k, sol.x[k]) - qp.Bu_times(k, du);
      // Stationarity in w: rw + W dw + pi = 0.
      sol.pi[k] = -(lin.rw[k] + qp.noise_weight(k).cwiseProduct(dw));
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

  void set_fixed(const Qp& qp, int k, VecX& x) const {
    for (int i = 0; i < NX; ++i)
      if (fix_[k][i] != 0) x(i) = fix_value(qp, k, i);
  }

  // The change of the solution when gx_k (k >= k0) is added to q_k, all other
  // data zero: the forward sweep from k0 and the backward one, with the
  // prepared factors. Into resp().dx, dxi (nodes and stages 0..n).
  void response(const Qp& qp, const std::array<VecX, N + 1>& gx, int k0) {
    const int n = n_;
    Responses& r = resp();
    VecX p = VecX::Zero();
    for (int k = k0; k < n; ++k) {  // g_k = [p_k; 0]
      p += gx[k];
      VecXi g;
      g << p, VecU::Zero();
      r.dh[k] = stage_solve(k, g);
      p = qp.noise_weight(k).cwiseProduct(stage_map(qp, k, r.dh[k]));
    }
    r.dx[n] = -(p + gx[n]);
    cholesky_solve_in_place(Pn_, r.dx[n]);
    for (int k = n - 1; k >= 0; --k) {
      VecXi& xi = r.dxi[k];
      xi = gain_times(qp, k, r.dx[k + 1]);
      if (k >= k0) xi -= r.dh[k];
      r.dx[k] = xi.template head<NX>();
    }
  }

  // The bounded components of the window and the bounds predicted active:
  // those the linearisation point sits on (delta bound ~ 0, as after a step
  // that ended on them). Their responses need no measurement: computed here.
  void predict_active_set(const Qp& qp) {
    ws_.use_first();
    m_ = 0;
    columns_ = 0;
    bounded_fit_ = true;
    for (int k = 0; k <= n_; ++k) {
      for (int i = B0; i < NX; ++i) {
        const double lb = qp.lower(k, i), ub = qp.upper(k, i);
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
      if (side_[c] != 0 && !add_column(qp, c)) {
        bounded_fit_ = false;  // more predicted active bounds than columns
        return;
      }
  }

  // The response to bound c's multiplier, at every bounded component: column
  // column_[c] of R_. False if R_ is full (kMaxActive columns).
  bool add_column(const Qp& qp, int c) {
    if (columns_ == kMaxActive) return false;
    for (auto& g : resp().gx) g.setZero();
    resp().gx[node_[c]](comp_[c]) = -1.0;
    response(qp, resp().gx, node_[c]);
    for (int r = 0; r < m_; ++r) R_()(r, columns_) = resp().dx[node_[r]](comp_[r]);
    column_[c] = columns_++;
    return true;
  }

  // The primal-dual active-set iteration of the class comment, from the
  // Riccati solution in sol. False if it does not apply or converge.
  bool active_set(const Qp& qp, Solution& sol) {
    if (!bounded_fit_) return false;
    const int m = m_;
    const double tol = bound_tolerance_;
    for (int c = 0; c < m; ++c) {
      xu_[c] = sol.x[node_[c]](comp_[c]);
      nu_[c] = 0.0;
    }
    const auto bound = [&](int c) { return side_[c] < 0 ? qp.lower(node_[c], comp_[c]) : qp.upper(node_[c], comp_[c]); };
    for (int it = 0; it < max_active_set_iterations_; ++it) {
      // The active set implied by the current values and multipliers: add the
      // violated bounds, drop those with a wrong-signed multiplier (lower:
      // nu = lam_lb >= 0, upper: nu = -lam_ub <= 0), all at once. The first
      // pass keeps the predicted set.
      for (int c = 0; c < m; ++c) {
        z_[c] = xu_[c];
        for (int a = 0; a < m; ++a)
          if (side_[a] != 0) z_[c] += R_()(c, column_[a]) * nu_[a];
      }
      bool changed = false;
      for (int c = 0; c < m; ++c) {
        const double lb = qp.lower(node_[c], comp_[c]), ub = qp.upper(node_[c], comp_[c]);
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
        if (column_[c] < 0 && !add_column(qp, c)) return false;
        active_[na++] = c;
      }
      for (int c = 0; c < m; ++c) nu_[c] = 0.0;
      if (na == 0) continue;  // all dropped: the violated ones come back next
      auto& G = Gram_();
      auto& rhs = rhs_;
      for (int a = 0; a < na; ++a) {
        for (int b = 0; b < na; ++b) G(a, b) = R_()(active_[a], column_[active_[b]]);
        rhs[a] = bound(active_[a]) - xu_[active_[a]];
      }
      if (!cholesky_in_place(G, na)) return false;
      cholesky_solve_in_place(G, na, rhs);  // G nu = rhs
      for (int a = 0; a < na; ++a) nu_[active_[a]] = rhs[a];
    }
    return false;
  }

  // Adds the response to the multipliers nu_ to the Riccati solution in sol.
  bool finish(const Qp& qp, Solution& sol, int m) {
    for (auto& g : resp().gx) g.setZero();
    int k0 = n_ + 1;
    for (int c = 0; c < m; ++c) {
      if (side_[c] == 0) continue;
      resp().gx[node_[c]](comp_[c]) = -nu_[c];
      k0 = std::min(k0, node_[c]);
    }
    if (k0 > n_) return false;
    response(qp, resp().gx, k0);
    for (int k = 0; k <= n_; ++k) sol.x[k] += resp().dx[k];
    for (int k = 0; k < n_; ++k) {
      const auto du = resp().dxi[k].template tail<NU>();
      const VecX dw = resp().dx[k + 1] - qp.A_times(k, resp().dx[k]) - qp.Bu_times(k, du);
      sol.u[k].template head<NU>() += du;
      sol.u[k].template tail<NX>() += dw;
      sol.pi[k] -= qp.noise_weight(k).cwiseProduct(dw);
    }
    for (int k = n_ + 1; k <= N; ++k) sol.x[k] = sol.x[n_];
    if (!within_bounds(qp, sol)) return false;
    for (int c = 0; c < m; ++c) {
      if (side_[c] < 0) sol.lam_lbx[node_[c]](comp_[c] - B0) = std::max(0.0, nu_[c]);
      if (side_[c] > 0) sol.lam_ubx[node_[c]](comp_[c] - B0) = std::max(0.0, -nu_[c]);
    }
    return true;
  }

  // Zeroes all bound multipliers; true if the state bounds hold (Riccati path).
  // Written as !(a >= b) so that a NaN fails: the active set's finish() can
  // make one from extreme but finite bounds (found by fuzz_nmhe_c_api).
  bool within_bounds(const Qp& qp, Solution& sol) const {
    const double tol = bound_tolerance_;
    for (int k = 0; k <= N; ++k) {
      sol.lam_lbx[k].setZero();
      sol.lam_ubx[k].setZero();
      if (k > n_) continue;
      for (int i = B0; i < NX; ++i) {
        const double x = sol.x[k](i), lb = qp.lower(k, i), ub = qp.upper(k, i);
        if (!(x >= lb - tol * scale(lb)) || !(x <= ub + tol * scale(ub))) return false;
      }
    }
    return true;
  }

  // --- Interior point. Per bounded side (s = +1 lower, -1 upper) a slack t
  // with s (x - bound) = t at the solution, and a multiplier lam >= 0; the
  // primal residual rp = s (x - bound) - t. For a step dx of x:
  //   dt = s dx + rp,  dlam = -(rc + lam dt) / t,  rc = lam t + c dt_aff dlam_aff - sigma_mu,
  // which eliminated from the Newton system adds lam / t to Q's diagonal and
  // s (rc + lam rp) / t to the gradient: the barrier terms ipm().dQ, ipm().dq. The
  // Newton step (dz, dpi) is then the solution of the QP with those and the
  // residuals of the iterate as its linear data (ipm().step: the gradient of the
  // Lagrangian and the dynamics residual), by factorise() and riccati(). In
  // this form the data scale with the residuals, so the rounding of the
  // barrier's large lam / t near the solution stays small against the step.

  // The bounds of component i of node k as the interior point uses them
  // (narrow intervals widened about their middle by delta_).
  void ipm_bounds(const Qp& qp, int k, int i, double& lb, double& ub) const {
    lb = qp.lower(k, i);
    ub = qp.upper(k, i);
    if (ub - lb < 2.0 * delta_) {
      const double mid = 0.5 * (lb + ub);
      lb = mid - delta_;
      ub = mid + delta_;
    }
  }

  // Calls f(k, i, s, bound, t, lam) for every present side of every bounded
  // component i of nodes 0..n (t, lam the slack and multiplier, by reference;
  // the interior point's per-bound arrays are indexed by i - B0).
  template <class F>
  void for_each_side(const Qp& qp, F&& f) {
    for (int k = 0; k <= n_; ++k) {
      for (int i = B0; i < NX; ++i) {
        double lb, ub;
        ipm_bounds(qp, k, i, lb, ub);
        if (lb > -kInf) f(k, i, 1.0, lb, ipm().tl[k](i - B0), ipm().ll[k](i - B0));
        if (ub < kInf) f(k, i, -1.0, ub, ipm().tu[k](i - B0), ipm().lu[k](i - B0));
      }
    }
  }

  // rc of one side: lam t for the predictor, plus Mehrotra's second-order
  // term and the centring for the corrector (the affine step of x in resp().dx).
  double complementarity_rhs(int k, int i, double s, double rp, double t, double lam, bool corrector) const {
    double rc = lam * t;
    if (corrector) {
      const double dta = s * resp().dx[k](i) + rp, dla = -lam * (t + dta) / t;
      rc += corr_scale_ * dta * dla - sigma_mu_;
    }
    return rc;
  }

  // Barrier terms of the Newton system at the iterate (ipm().xc, t, lam).
  void barrier_terms(const Qp& qp, bool corrector) {
    for (int k = 0; k <= n_; ++k) {
      ipm().dQ[k].setZero();
      ipm().dq[k].setZero();
    }
    for_each_side(qp, [&](int k, int i, double s, double bnd, double t, double lam) {
      const double x = ipm().xc[k](i), rp = s * (x - bnd) - t;
      const double rc = complementarity_rhs(k, i, s, rp, t, lam, corrector);
      ipm().dQ[k](i - B0) += lam / t;
      ipm().dq[k](i - B0) += s * (rc + lam * rp) / t;
    });
  }

  // The largest step in (0, 1] along the Newton step in sol that keeps t and
  // lam non-negative.
  double max_step(const Qp& qp, const Solution& sol, bool corrector) {
    double alpha = 1.0;
    for_each_side(qp, [&](int k, int i, double s, double bnd, double t, double lam) {
      const double x = ipm().xc[k](i), rp = s * (x - bnd) - t, dx = sol.x[k](i);
      const double rc = complementarity_rhs(k, i, s, rp, t, lam, corrector);
      const double dt = s * dx + rp, dlam = -(rc + lam * dt) / t;
      if (dt < 0.0) alpha = std::min(alpha, -t / dt);
      if (dlam < 0.0) alpha = std::min(alpha, -lam / dlam);
    });
    return alpha;
  }

  // Mean complementarity after the affine step alpha (direction in resp().dx).
  double affine_complementarity(const Qp& qp, double alpha) {
    double comp = 0.0;
    for_each_side(qp, [&](int k, int i, double s, double bnd, double t, double lam) {
      const double x = ipm().xc[k](i), rp = s * (x - bnd) - t;
      const double dt = s * resp().dx[k](i) + rp, dlam = -lam * (t + dt) / t;
      comp += (t + alpha * dt) * (lam + alpha * dlam);
    });
    return comp / num_sides_;
  }

  // The iterate moves by alpha along the corrector's Newton step in sol.
  void take_step(const Qp& qp, const Solution& sol, double alpha) {
    for_each_side(qp, [&](int k, int i, double s, double bnd, double& t, double& lam) {
      const double x = ipm().xc[k](i), rp = s * (x - bnd) - t, dx = sol.x[k](i);
      const double rc = complementarity_rhs(k, i, s, rp, t, lam, true);
      const double dt = s * dx + rp, dlam = -(rc + lam * dt) / t;
      t += alpha * dt;
      lam += alpha * dlam;
    });
    for (int k = 0; k <= n_; ++k) ipm().xc[k] += alpha * sol.x[k];
    for (int k = 0; k < n_; ++k) {
      ipm().uc[k] += alpha * sol.u[k];
      ipm().pic[k] += alpha * sol.pi[k];
    }
  }

  // Residuals of the iterate into ipm().step and their norms (OcpQpIpm's
  // convergence test); false if one is not finite. Sets mu_ (mean
  // complementarity) and the maxima.
  bool residuals(const Qp& qp) {
    const int n = n_;
    double rs = 0.0, re = 0.0, rb = 0.0, rcm = 0.0, sum = 0.0;
    for (int k = 0; k <= n; ++k) {
      VecX& gx = ipm().step.q[k];
      gx.template head<B0>() = qp.q[k].template head<B0>();
      gx.template tail<NB>() = qp.q[k].template tail<NB>() - ipm().ll[k] + ipm().lu[k];
      gx += qp.Q_times(k, ipm().xc[k]);
      if (k < n) {
        const auto du = ipm().uc[k].template head<NU>();
        const auto dw = ipm().uc[k].template tail<NX>();
        if constexpr (Qp::kCrossTerms) gx.noalias() += qp.Su[k].transpose() * du;
        gx += qp.At_times(k, ipm().pic[k]);
        // Stationarity in u and w (B = [Bu, I], R = blkdiag(Ru, diag(W))).
        VecU& gu = ipm().step.ru[k];
        gu = qp.ru[k];
        gu.noalias() += qp.Ru[k] * du;
        if constexpr (Qp::kCrossTerms) gu.noalias() += qp.Su[k] * ipm().xc[k];
        gu += qp.But_times(k, ipm().pic[k]);
        VecX& gw = ipm().step.rw[k];
        gw = qp.rw[k] + qp.noise_weight(k).cwiseProduct(dw) + ipm().pic[k];
        rs = std::max({rs, gu.cwiseAbs().maxCoeff(), gw.cwiseAbs().maxCoeff()});
        VecX& e = ipm().step.b[k];
        e = qp.b[k] - ipm().xc[k + 1] + dw + qp.A_times(k, ipm().xc[k]) + qp.Bu_times(k, du);
        re = std::max(re, e.cwiseAbs().maxCoeff());
      }
      if (k > 0) gx -= ipm().pic[k - 1];
      rs = std::max(rs, gx.cwiseAbs().maxCoeff());
    }
    for_each_side(qp, [&](int k, int i, double s, double bnd, double t, double lam) {
      rb = std::max(rb, std::fabs(s * (ipm().xc[k](i) - bnd) - t));
      rcm = std::max(rcm, lam * t);
      sum += lam * t;
    });
    stationarity_ = rs;
    dynamics_ = re;
    bounds_ = rb;
    complementarity_ = rcm;
    mu_ = num_sides_ > 0 ? sum / num_sides_ : 0.0;
    return std::isfinite(rs + re + rb + rcm);
  }

  // Cold start: z = 0 pushed init_slack inside the bounds, multipliers at
  // mu0 sqrt(G) / t (OcpQpIpm's rule, G the cost gradient at the start).
  void ipm_start(const Qp& qp) {
    const double s0 = ipm_options_.init_slack;
    for (int k = 0; k <= n_; ++k) {
      ipm().xc[k].setZero();
      ipm().tl[k].setOnes();
      ipm().tu[k].setOnes();
      ipm().ll[k].setZero();
      ipm().lu[k].setZero();
      for (int i = B0; i < NX; ++i) {
        double lb, ub;
        ipm_bounds(qp, k, i, lb, ub);
        const bool hl = lb > -kInf, hu = ub < kInf;
        double& x = ipm().xc[k](i);
        double& tl = ipm().tl[k](i - B0);
        double& tu = ipm().tu[k](i - B0);
        if (hl && hu && ub - lb <= 2.0 * s0) {
          x = 0.5 * (lb + ub);
          tl = tu = std::max(0.5 * (ub - lb), 1e-2 * s0);
          continue;
        }
        if (hl) x = std::max(x, lb + s0);
        if (hu) x = std::min(x, ub - s0);
        if (hl) tl = x - lb;
        if (hu) tu = ub - x;
      }
    }
    for (int k = 0; k < n_; ++k) {
      ipm().uc[k].setZero();
      ipm().pic[k].setZero();
    }
    double g = 1.0;
    for (int k = 0; k <= n_; ++k) {
      VecX gx = qp.q[k];
      gx += qp.Q_times(k, ipm().xc[k]);
      g = std::max(g, gx.cwiseAbs().maxCoeff());
      if (k < n_) {
        VecU gu = qp.ru[k];
        if constexpr (Qp::kCrossTerms) gu.noalias() += qp.Su[k] * ipm().xc[k];
        g = std::max({g, gu.cwiseAbs().maxCoeff(), qp.rw[k].cwiseAbs().maxCoeff()});
      }
    }
    if (!(g < kInf)) g = 1.0;  // NaN data: caught by the first residual
    const double mu0 = ipm_options_.mu0 * std::sqrt(g);
    for_each_side(qp, [&](int, int, double, double, double t, double& lam) { lam = mu0 / t; });
  }

  // The interior point of the class comment, into sol.
  QpStatus interior_point(const Qp& qp, Solution& sol) {
    iterations_ = 0;
    const int n = n_;
    if (n < 0 || n > N) return QpStatus::kNumericalError;
    // Scales of the convergence test, the bound count, empty intervals.
    scale_stat_ = scale_eq_ = scale_bnd_ = 1.0;
    for (int k = 0; k <= n; ++k) {
      scale_stat_ = std::max(scale_stat_, qp.q[k].cwiseAbs().maxCoeff());
      if (k < n) {
        scale_stat_ = std::max({scale_stat_, qp.ru[k].cwiseAbs().maxCoeff(), qp.rw[k].cwiseAbs().maxCoeff()});
        scale_eq_ = std::max(scale_eq_, qp.b[k].cwiseAbs().maxCoeff());
      }
      for (int i = B0; i < NX; ++i) {
        const double lb = qp.lower(k, i), ub = qp.upper(k, i);
        if (!(lb <= ub) || lb == kInf || ub == -kInf) return QpStatus::kInfeasible;
        if (std::isfinite(lb)) scale_bnd_ = std::max(scale_bnd_, std::fabs(lb));
        if (std::isfinite(ub)) scale_bnd_ = std::max(scale_bnd_, std::fabs(ub));
      }
    }
    if (!std::isfinite(scale_stat_ + scale_eq_ + scale_bnd_)) return QpStatus::kNumericalError;
    const double tol = ipm_options_.tol;
    delta_ = 0.1 * tol * scale_bnd_;
    num_sides_ = 0;
    for_each_side(qp, [&](int, int, double, double, double, double) { ++num_sides_; });
    ws_.use_second();
    ipm_start(qp);
    barrier_ = true;
    for (int it = 0;; ++it) {
      iterations_ = it;
      if (!residuals(qp)) return QpStatus::kNumericalError;
      const double mu = mu_;
      const bool converged = stationarity_ <= tol * scale_stat_ && dynamics_ <= tol * scale_eq_ &&
                             bounds_ <= tol * scale_bnd_ && complementarity_ <= tol * scale_stat_;
      if (converged || it >= ipm_options_.max_iterations) {
        if (polish(qp, sol)) return QpStatus::kSuccess;
        ipm_solution(qp, sol);
        return converged ? QpStatus::kSuccess : QpStatus::kMaxIterations;
      }
      // Predictor: the affine-scaling direction, into resp().dx (x only).
      barrier_terms(qp, false);
      if (!factorise(qp, ipm().step)) return QpStatus::kNumericalError;
      pbase_ = linear_sweep(qp, ipm().step);
      if (!riccati(qp, ipm().step, sol)) return QpStatus::kNumericalError;
      if (num_sides_ == 0) {  // an equality-constrained QP: one Newton step is exact
        take_step(qp, sol, 1.0);
        continue;
      }
      for (int k = 0; k <= n; ++k) resp().dx[k] = sol.x[k];
      const double alpha_aff = max_step(qp, sol, false);
      const double mu_aff = affine_complementarity(qp, alpha_aff);
      // The centring target never goes below 1e-3 tol (OcpQpIpm: 0.1 tol): in
      // the step form the barrier's rounding stays small, and the last
      // iterates then leave an error below 1e-8 in weakly determined
      // multipliers (the tests' dense KKT check); the tol floor 1e-12 keeps it
      // off zero at tol = 0 (the forced iteration cap).
      sigma_mu_ = kMehrotra.centring_target(mu, mu_aff, tol, scale_stat_);
      corr_scale_ = MehrotraPolicy::corrector_weight(alpha_aff);
      // Corrector: the same factors, new barrier gradients.
      barrier_terms(qp, true);
      pbase_ = linear_sweep(qp, ipm().step);
      if (!riccati(qp, ipm().step, sol)) return QpStatus::kNumericalError;
      // The fraction to the boundary never reaches 1 here: a zero slack would
      // divide by zero.
      const double tau = kMehrotra.fraction_to_boundary(ipm_options_.step_fraction, mu);
      const double alpha = std::min(1.0, tau * max_step(qp, sol, true));
      if (!std::isfinite(alpha)) return QpStatus::kNumericalError;
      take_step(qp, sol, alpha);
      if (alpha < 1e-12) {
        iterations_ = it + 1;
        residuals(qp);
        if (polish(qp, sol)) return QpStatus::kSuccess;
        ipm_solution(qp, sol);
        return QpStatus::kMaxIterations;
      }
    }
  }

  // --- Polish. The interior point's active set (the sides whose multiplier
  // exceeds their slack) held as equalities: the QP with those components
  // fixed at their bounds, solved exactly by the forward recursion on the
  // remaining ones (factorise() with fixing_), is the QP's solution if the
  // free components meet their bounds and the held ones' multipliers (the
  // Lagrangian's gradient there) have the right sign, both within
  // bound_tolerance_. Otherwise the set is corrected (violated bounds held,
  // wrong-signed ones released) and solved again, up to
  // max_polish_iterations times; false if that does not settle it. Each
  // iteration costs one factorisation and one pair of sweeps.
  bool polish(const Qp& qp, Solution& sol) {
    polished_ = false;
    if (num_sides_ == 0 || max_polish_iterations_ <= 0) return false;
    for (auto& f : fix_) f.fill(0);
    for_each_side(qp, [&](int k, int i, double s, double, double t, double lam) {
      if (!(lam > t)) return;
      // A widened interval's two sides: the larger multiplier's.
      if (s < 0 && fix_[k][i] < 0 && ipm().ll[k](i - B0) >= lam) return;
      fix_[k][i] = s > 0 ? -1 : 1;
    });
    const double tol = bound_tolerance_, lam_tol = bound_tolerance_ * scale_stat_;
    barrier_ = false;
    for (int it = 0; it < max_polish_iterations_; ++it) {
      for (int k = 0; k <= n_; ++k) ipm().step.q[k] = qp.q[k];
      for (int k = 0; k < n_; ++k) {
        ipm().step.ru[k] = qp.ru[k];
        ipm().step.rw[k] = qp.rw[k];
        ipm().step.b[k] = qp.b[k];
      }
      fixing_ = true;
      bool ok = factorise(qp, ipm().step);
      if (ok) {
        pbase_ = linear_sweep(qp, ipm().step);
        ok = riccati(qp, ipm().step, sol);
      }
      fixing_ = false;
      if (!ok) return false;
      bool changed = false;
      for (int k = 0; k <= N; ++k) {
        sol.lam_lbx[k].setZero();
        sol.lam_ubx[k].setZero();
      }
      for (int k = 0; k <= n_; ++k) {
        for (int i = B0; i < NX; ++i) {
          const double lb = qp.lower(k, i), ub = qp.upper(k, i), x = sol.x[k](i);
          signed char& f = fix_[k][i];
          if (f == 0) {
            if (x < lb - tol * scale(lb)) f = -1, changed = true;
            else if (x > ub + tol * scale(ub)) f = 1, changed = true;
            continue;
          }
          // The net multiplier lam_lb - lam_ub: the gradient of the
          // Lagrangian without the bounds, in this component.
          const double net = lagrangian_gradient(qp, sol, k, i);
          if (!std::isfinite(net)) return false;  // a NaN would pass the sign test
          if (ub - lb < 2.0 * delta_) {  // an equality: either sign
            sol.lam_lbx[k](i - B0) = std::max(net, 0.0);
            sol.lam_ubx[k](i - B0) = std::max(-net, 0.0);
          } else if (f * net > lam_tol) {  // lower: net >= 0, upper: net <= 0
            f = 0, changed = true;
          } else {
            (f < 0 ? sol.lam_lbx[k](i - B0) : sol.lam_ubx[k](i - B0)) = std::max(-f * net, 0.0);
          }
        }
      }
      if (!changed) {
        polished_ = true;
        return true;
      }
    }
    return false;
  }

  // Component i of node k's gradient of the Lagrangian without the bound
  // terms: Q x + q + Su'du + A'pi_k - pi_{k-1}.
  double lagrangian_gradient(const Qp& qp, const Solution& sol, int k, int i) const {
    double g = qp.q[k](i) + qp.Q_row_dot(k, i, sol.x[k]);
    if (k < n_) {
      if constexpr (Qp::kCrossTerms) g += qp.Su[k].col(i).dot(sol.u[k].template head<NU>());
      g += qp.A_column_dot(k, i, sol.pi[k]);
      if (i >= NXD) g += sol.pi[k](i);
    }
    if (k > 0) g -= sol.pi[k - 1](i);
    return g;
  }

  // The iterate into sol, with the solution conventions of the class comment;
  // on a widened interval only the net multiplier is reported.
  void ipm_solution(const Qp& qp, Solution& sol) {
    const int n = n_;
    for (int k = 0; k <= N; ++k) {
      sol.x[k] = ipm().xc[std::min(k, n)];
      sol.lam_lbx[k].setZero();
      sol.lam_ubx[k].setZero();
    }
    for (int k = 0; k < N; ++k) {
      if (k < n) {
        sol.u[k] = ipm().uc[k];
        sol.pi[k] = ipm().pic[k];
      } else {
        sol.u[k].setZero();
        sol.pi[k].setZero();
      }
    }
    for_each_side(qp, [&](int k, int i, double s, double, double, double lam) {
      (s > 0 ? sol.lam_lbx[k] : sol.lam_ubx[k])(i - B0) = lam;
    });
    for (int k = 0; k <= n; ++k) {
      for (int j = 0; j < NB; ++j) {
        if (!(qp.ubx[k](j) - qp.lbx[k](j) < 2.0 * delta_)) continue;
        const double net = sol.lam_lbx[k](j) - sol.lam_ubx[k](j);
        sol.lam_lbx[k](j) = std::max(net, 0.0);
        sol.lam_ubx[k](j) = std::max(-net, 0.0);
      }
    }
  }

  // Factors of stage k: Linv_[k] = L^{-1} (lower triangular, packed); h_[k],
  // e_[k], pte_[k] its linear terms; Pn_ the Cholesky factor of P_n.
  std::array<PackedLower<NXI, double>, N> Linv_;
  std::array<VecXi, N> h_;
  std::array<VecX, N> pte_;
  // Stage workspace of factorise(); Ct's padding rows are zero (set when it
  // is constructed in the shared block).
  struct StageScratch {
    StageScratch() {
      Ct.setZero();
      Z.setZero();
    }
    Stacked Z;  // [M_k; W C_k] in, [L_k and L_k^{-T}; Y_k'] out (cholesky_with_inverse_in_place)
    Eigen::Matrix<double, NXIP, NXD> Ct;  // C_k' (dynamic rows of C_k), padded
    Eigen::Matrix<double, NXD, NXI> WC;  // W C_k (dynamic rows)
    Eigen::Matrix<double, NXP, NX> YY;  // Y'Y, lower triangle
    MatXX Pt;  // W - Y'Y of the stage
  };
  // The responses' workspace (active set; dx also the interior point's
  // affine step): right-hand sides gx, nodes dx, stages dh, dxi.
  struct Responses {
    std::array<VecX, N + 1> gx, dx;
    std::array<VecXi, N> dh, dxi;
  };
  // factorise() runs before and between their uses, never during one: the
  // responses are formed from finished factors (prepare(), the active set),
  // and the interior point's affine step lives from its predictor's sweep to
  // its step, after the iteration's factorisation. So they share storage
  // (shared_workspace.hpp): factorise() switches to its scratch, resp() to
  // the responses.
  struct StageWorkspaceNames {
    static constexpr const char* kFirst = "factorise() scratch: Z, Ct, WC, YY, Pt";
    static constexpr const char* kSecond = "responses: gx, dx, dh, dxi";
  };
  SharedWorkspace<StageScratch, Responses, StageWorkspaceNames> stage_ws_;
  Responses& resp() { return stage_ws_.use_second(); }
  // In const members, after resp() in the same phase.
  const Responses& resp() const { return stage_ws_.second(); }
  MatXX Pn_ = MatXX::Identity();
  MatXX Pt_last_;
  MatXX Pt0_ = MatXX::Zero();
  VecX pt0_ = VecX::Zero();
  VecX pbase_ = VecX::Zero();
  // Active-set workspace: bounded components (node, component), their
  // unconstrained values, side (-1 lower, +1 upper, 0 inactive), multiplier and
  // column of their response in R_ (values at every bounded component).
  std::array<int, MaxBounded> node_{}, comp_{}, side_{}, column_{}, active_{};
  std::array<double, MaxBounded> xu_{}, nu_{}, z_{}, rhs_{};
  int m_ = 0, columns_ = 0;
  bool bounded_fit_ = true;
  int max_active_set_iterations_ = 20;
  bool use_prepared_ = true;
  double active_tolerance_ = 1e-7;
  double bound_tolerance_ = 1e-9;
  // Interior-point workspace: the barrier terms on Q_k's diagonal and q_k (read
  // by factorise() and riccati() when barrier_), the iterate (x, u, pi) and
  // slacks t and multipliers lam of the lower and upper state bounds.
  OcpQpIpmOptions ipm_options_;
  bool barrier_ = false;
  struct StepData {  // the Newton system's linear data, as MheQp's q, ru, rw, b
    std::array<VecX, N + 1> q;
    std::array<VecU, N> ru;
    std::array<VecX, N> rw, b;
  };
  // The active set's response and Gram matrices (R_ and Gram_: values at
  // every bounded component), and the interior point's iterate and Newton
  // data: never needed at the same time (prepare() and the active set before
  // the interior point in one solve(), which starts cold), so they share
  // storage (shared_workspace.hpp): predict_active_set() and
  // interior_point() switch.
  struct InteriorPointData {
    std::array<Eigen::Matrix<double, NB, 1>, N + 1> dQ, dq, tl, tu, ll, lu;  // components B0..NX-1
    std::array<VecX, N + 1> xc;
    std::array<VecV, N> uc;
    std::array<VecX, N> pic;
    StepData step;
  };
  // Columns of R_ (and Gram_'s size): MaxActive, or (0) as many as fit in
  // the interior point's side of the shared storage, at most MaxBounded.
  static constexpr int fitting_columns() {
    int c = 1;
    while (c < MaxBounded && (MaxBounded + c + 1) * (c + 1) * int(sizeof(double)) <= int(sizeof(InteriorPointData))) ++c;
    return c;
  }

 public:
  static constexpr int kMaxActive = MaxActive > 0 ? std::min(MaxActive, MaxBounded) : fitting_columns();

 private:
  struct ActiveSetMatrices {
    Eigen::Matrix<double, MaxBounded, kMaxActive> R;
    Eigen::Matrix<double, kMaxActive, kMaxActive> Gram;
  };
  struct WorkspaceNames {
    static constexpr const char* kFirst = "active set: R, Gram";
    static constexpr const char* kSecond = "interior point: iterate, barrier, Newton data";
  };
  SharedWorkspace<ActiveSetMatrices, InteriorPointData, WorkspaceNames> ws_;

  // The shared workspace's two sides (see ws_); reading the one not in use
  // is a precondition violation.
  Eigen::Matrix<double, MaxBounded, kMaxActive>& R_() { return ws_.first().R; }
  Eigen::Matrix<double, kMaxActive, kMaxActive>& Gram_() { return ws_.first().Gram; }
  InteriorPointData& ipm() { return ws_.second(); }
  const InteriorPointData& ipm() const { return ws_.second(); }
  // Polish: the components held at a bound (-1 lower, +1 upper, 0 free).
  std::array<std::array<signed char, NX>, N + 1> fix_{};
  bool fixing_ = false, polished_ = false;
  int max_polish_iterations_ = 8;
  double sigma_mu_ = 0.0, corr_scale_ = 0.0, mu_ = 0.0, delta_ = 0.0;
  double scale_stat_ = 1.0, scale_eq_ = 1.0, scale_bnd_ = 1.0;
  double stationarity_ = 0.0, dynamics_ = 0.0, bounds_ = 0.0, complementarity_ = 0.0;
  int num_sides_ = 0;
  int n_ = 0;
  bool prepared_ = false;
  Path path_ = Path::kNone;
  int iterations_ = 0;
};

}  // namespace nmpc
