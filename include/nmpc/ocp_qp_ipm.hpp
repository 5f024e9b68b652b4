// Primal-dual interior-point solver for the stage-structured QP OcpQp.
//
// OcpQpIpm solves OcpQp<NX, NU, N> (see ocp_qp.hpp) with box bounds on states
// and controls by Mehrotra's predictor-corrector method, in the manner of HPIPM
// (Frison & Diehl, "HPIPM: a high-performance quadratic programming framework
// for model predictive control", IFAC-PapersOnLine 2020). Each Newton system is
// condensed onto the equality-constrained LQ problem and solved by a backward
// Riccati recursion, so one iteration costs O(N (NX + NU)^3) and the solver
// never forms a matrix larger than a stage block. The Riccati factors are reused
// by the corrector, so an iteration costs one factorisation and two O(N n^2)
// substitutions (plus, near the solution with active state bounds, one or two
// for iterative refinement). It is meant for the real-time loop of the
// generated NMPC/MHE.
//
// Embedded use: every member is a fixed-size Eigen object, so construction and
// solve() never allocate, throw or use RTTI; the object may live in static
// storage or on the stack (sizeof grows as N (NX^2 + NX NU + NU^2); see the
// tests for figures). It is not thread-safe: one solver per thread.
//
// Conventions. With z the stacked x_k and u_k, the Lagrangian is
//
//   L = cost + sum_{k=0}^{N-1} pi_k' (A_k x_k + B_k u_k + b_k - x_{k+1})
//            - lam_lb' (z - lb) - lam_ub' (ub - z),
//
// so a solution returned with kSuccess satisfies, up to the tolerance,
//
//   R_k u_k + S_k x_k + r_k + B_k' pi_k - lam_lbu_k + lam_ubu_k = 0,  k < N
//   Q_k x_k + S_k' u_k + q_k + A_k' pi_k - pi_{k-1}
//                                       - lam_lbx_k + lam_ubx_k = 0,  0 < k < N
//   Q_N x_N + q_N - pi_{N-1} - lam_lbx_N + lam_ubx_N = 0
//   (only if !x0_fixed)  Q_0 x_0 + S_0' u_0 + q_0 + A_0' pi_0
//                                       - lam_lbx_0 + lam_ubx_0 = 0
//   lam >= 0,  lam_lb .* (z - lb) = 0,  lam_ub .* (ub - z) = 0.
//
// Hence pi_k = dJ*/db_k is the gradient of the optimal cost-to-go with respect
// to x_{k+1}, lam_lb = dJ*/dlb and lam_ub = -dJ*/dub. Multipliers of absent
// (infinite) bounds are 0. With x0_fixed, x_0 = x0 is not a decision variable:
// sol.x[0] = x0, its bounds are ignored and lam_lbx[0] = lam_ubx[0] = 0.
//
// Preconditions. Data finite (checked: NaN or inf gives kNumericalError). The
// problem must be convex with a positive definite reduced Hessian: with
// x0_fixed, R_k + B_k' P_{k+1} B_k > 0 along the Riccati recursion (true if
// every stage Hessian [Q S'; S R] is positive semidefinite and R_k > 0);
// without it, additionally the cost on x_0 (the MHE arrival cost) must make the
// problem strictly convex in x_0. Bounds are absent when infinite; lb = +inf or
// ub = -inf is infeasible, as is lb > ub. lb == ub is allowed: the barrier
// widens intervals narrower than 0.2 tol scale (see OcpQpIpmOptions) about
// their middle, so such a bound holds to within 0.1 tol scale, and only the
// net multiplier lam_lb - lam_ub is reported. Infeasibility between bounds and
// dynamics is not detected: it ends in kMaxIterations.
//
// Numerics. Near the solution lam/t of active bounds reaches ~1e10; with state
// bounds the Riccati sweeps then lose about eps lam/t of the step in pi, so the
// corrector step is refined iteratively with the same factors when that could
// matter. The centring target never goes below a tenth of the tolerance, which
// keeps lam/t from overshooting further.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "nmpc/dense_kernels.hpp"  // the reciprocal-diagonal Cholesky and its solves
#include "nmpc/mehrotra.hpp"
#include "nmpc/memory_layout.hpp"
#include "nmpc/ocp_qp.hpp"
#include "nmpc/scalar_traits.hpp"
#include "nmpc/packed_lower.hpp"

namespace nmpc {

struct OcpQpIpmOptions {
  int max_iterations = 30;
  // Convergence: every residual below tol times its scale, where stationarity
  // and complementarity (max of lam .* slack) are scaled by max(1, |q|, |r|),
  // dynamics by max(1, |b|, |x0|) and bound slacks by max(1, |finite bounds|)
  // (infinity norms over the horizon).
  double tol = Precision<double>::kQpTolerance;
  // Start: slacks at least init_slack inside the bounds, each multiplier at
  // mu0 sqrt(G) / slack with G = max(1, |cost gradient at the start|), so the
  // initial complementarity follows the cost scale.
  double mu0 = 1.0;
  double init_slack = 1.0;
  // Fraction-to-boundary factor: a step goes at most max(step_fraction, 1 - mu)
  // of the way to the boundary of the positive orthant of (slack, lam).
  double step_fraction = 0.995;
  // Start from sol.x, sol.u and sol.pi (e.g. the previous, shifted solution),
  // pushed inside the bounds, instead of zero; the bound multipliers restart
  // as above. Ignored if sol holds a non-finite value.
  bool warm_start = false;
  // At most this many iterative-refinement corrections per step (0: none).
  int refinement_steps = 1;
};

// The options of a Scalar's solver: the defaults above with that precision's
// tolerance (Precision<Scalar>::kQpTolerance).
template <class Scalar>
OcpQpIpmOptions default_ipm_options() {
  OcpQpIpmOptions o;
  o.tol = Precision<Scalar>::kQpTolerance;
  return o;
}

// Residuals of the last iterate, unscaled infinity norms (see OcpQpIpmOptions).
struct OcpQpIpmStats {
  int iterations = 0;
  double stationarity = 0.0;
  double dynamics = 0.0;
  double bounds = 0.0;
  double complementarity = 0.0;  // max of lam .* slack over the present bounds
};

// SharedHessian_: solves OcpQp<NX, NU, N, true> (stage Hessian stored once).
// StateBounds_ false: solves OcpQp<NX, NU, N, SH, false> (no state bounds, no
// storage for their slacks). Scalar_: the arithmetic (double or float); the
// options default to its precision (default_ipm_options()).
template <int NX_, int NU_, int N_, bool SharedHessian_ = false, bool StateBounds_ = true, class Scalar_ = double>
class OcpQpIpm {
 public:
  using Scalar = Scalar_;
  static constexpr int NX = NX_;
  static constexpr int NU = NU_;
  static constexpr int N = N_;
  static_assert(NX > 0 && NU > 0 && N > 0, "OcpQpIpm needs NX, NU, N > 0");

  static constexpr bool kStateBounds = StateBounds_;
  using Qp = OcpQp<NX, NU, N, SharedHessian_, StateBounds_, Scalar>;
  using Solution = OcpQpSolution<NX, NU, N, StateBounds_, Scalar>;

  OcpQpIpm() : options_(default_ipm_options<Scalar>()) {}
  explicit OcpQpIpm(const OcpQpIpmOptions& options) : options_(options) {}

  // Solves qp into sol. kSuccess: converged. kMaxIterations: not converged
  // within max_iterations, or the step length collapsed; sol holds the last
  // iterate. kInfeasible: a bound pair is empty (nothing else is detected).
  // kNumericalError: NaN/inf data or a failed Cholesky factorisation (problem
  // not convex); sol is then unspecified. The solver keeps no state between
  // calls apart from options, so it may be reused after any status.
  QpStatus solve(const Qp& qp, Solution& sol);

  int iterations() const { return stats_.iterations; }
  const OcpQpIpmStats& stats() const { return stats_; }
  const OcpQpIpmOptions& options() const { return options_; }
  OcpQpIpmOptions& options() { return options_; }

  // Bytes per data member (memory_layout.hpp).
  template <class V>
  static void layout(V& v) {
    layout_member<decltype(P_)>(v, "P_ (packed lower triangles)");
    layout_member<decltype(L_)>(v, "L_");
    layout_member<decltype(Yt_)>(v, "Yt_");
    layout_group(v, "rgx_, rgu_, rb_", sizeof(rgx_) + sizeof(rgu_) + sizeof(rb_));
    if constexpr (kStateBounds) {
      layout_group(v, "dx_, dx_aff_", sizeof(dx_) + sizeof(dx_aff_));
    } else {
      layout_member<decltype(dx_)>(v, "dx_");
    }
    layout_group(v, "du_, du_aff_", 2 * sizeof(du_));
    layout_member<decltype(dpi_)>(v, "dpi_");
    if constexpr (kStateBounds) layout_member<decltype(ddpi_)>(v, "ddpi_");
    if constexpr (kStateBounds) layout_group(v, "t_lbx_, t_ubx_", 2 * sizeof(t_lbx_));
    layout_group(v, "t_lbu_, t_ubu_", 2 * sizeof(t_lbu_));
  }

 private:
  using VecX = typename Qp::VecX;
  using VecU = typename Qp::VecU;
  using MatXX = typename Qp::MatXX;
  using MatXU = typename Qp::MatXU;
  using MatUU = typename Qp::MatUU;
  static constexpr Scalar kInf = std::numeric_limits<Scalar>::infinity();
  static constexpr Scalar kMinStepLength = Scalar(Precision<Scalar>::kMinStepLength);
  // Never aim below a tenth of the tolerance (lam/t reaches 1e16 otherwise);
  // the floor holds at tol < Precision::kCentringFloor (1e-16 in double) too
  // (tol = 0: nmpc-bench's forced iteration cap), where the factorisation
  // would otherwise fail before the cap. A step may end on the boundary
  // (tau -> 1).
  static constexpr MehrotraPolicy kMehrotra{0.1, Precision<Scalar>::kCentringFloor, Precision<Scalar>::kMaxStepFraction};

  // The bounds of one x_k or u_k and their slacks and multipliers. An absent
  // side keeps slack 1 and multiplier 0, so it drops out of the barrier
  // Hessian lam/t without a mask; only the per-side loops test finiteness.
  template <int M>
  struct Block {
    using Vec = Eigen::Matrix<Scalar, M, 1>;
    const Vec& lb;
    const Vec& ub;
    Vec& z;
    Vec& t_lb;
    Vec& t_ub;
    Vec& lam_lb;
    Vec& lam_ub;
    Scalar delta;
    // The bounds the barrier uses: an interval narrower than 2 delta (lb == ub
    // in particular) is widened to that about its middle, so that it has an
    // interior; delta is a tenth of the bound tolerance.
    Scalar lo(int i) const { return ub(i) - lb(i) < Scalar(2) * delta ? Scalar(0.5) * (lb(i) + ub(i)) - delta : lb(i); }
    Scalar hi(int i) const { return ub(i) - lb(i) < Scalar(2) * delta ? Scalar(0.5) * (lb(i) + ub(i)) + delta : ub(i); }
  };

  // Right-hand side of a condensed solve: predictor (r_m = lam t), corrector
  // (second-order and centring terms added), or the residual stored in rgx_,
  // rgu_, rb_ (iterative refinement).
  enum class Rhs { kAffine, kCorrector, kResidual };

  Block<NX> x_block(const Qp& qp, Solution& sol, int k) {
    return {qp.lbx[k], qp.ubx[k], sol.x[k], t_lbx_[k], t_ubx_[k], sol.lam_lbx[k], sol.lam_ubx[k], delta_};
  }
  Block<NU> u_block(const Qp& qp, Solution& sol, int k) {
    return {qp.lbu[k], qp.ubu[k], sol.u[k], t_lbu_[k], t_ubu_[k], sol.lam_lbu[k], sol.lam_ubu[k], delta_};
  }

  // f(i, sgn, rd, t, lam) for every present side of the block: sgn = +1 for a
  // lower bound (slack z - lb), -1 for an upper one (slack ub - z); rd is the
  // slack residual (z - lb) - t resp. (ub - z) - t.
  template <int M, class F>
  static void for_each_side(const Block<M>& b, F&& f) {
    for (int i = 0; i < M; ++i) {
      if (b.lb(i) > -kInf) f(i, 1.0, b.z(i) - b.lo(i) - b.t_lb(i), b.t_lb(i), b.lam_lb(i));
      if (b.ub(i) < kInf) f(i, -1.0, b.hi(i) - b.z(i) - b.t_ub(i), b.t_ub(i), b.lam_ub(i));
    }
  }

  // Barrier Hessian lam/t of a block (an absent side adds 0/1).
  template <int M>
  static Eigen::Matrix<Scalar, M, 1> barrier_of(const Block<M>& b) {
    return b.lam_lb.cwiseQuotient(b.t_lb) + b.lam_ub.cwiseQuotient(b.t_ub);
  }

  // f(block, dz, dz_aff) for every block with at least one present bound.
  template <class F>
  void for_each_bounded_block(const Qp& qp, Solution& sol, F&& f) {
    for (int k = 0; k <= N; ++k) {
      if constexpr (kStateBounds) {
        if (has_xb_[k]) f(x_block(qp, sol, k), dx_[k], dx_aff_[k]);
      }
      if (k < N && has_ub_[k]) f(u_block(qp, sol, k), du_[k], du_aff_[k]);
    }
  }

  // Where the predictor writes its state step: only state bounds' corrector
  // terms read it, so without them it goes into dx_ (which the corrector
  // overwrites) and dx_aff_ takes no memory.
  std::array<VecX, N + 1>& predictor_dx() {
    if constexpr (kStateBounds) {
      return dx_aff_;
    } else {
      return dx_;
    }
  }

  QpStatus check_data(const Qp& qp);
  void initialize(const Qp& qp, Solution& sol);
  bool compute_residuals(const Qp& qp, Solution& sol);
  bool factorize(const Qp& qp, Solution& sol);
  template <int M>
  void add_bound_gradient(const Block<M>& b, const Eigen::Matrix<Scalar, M, 1>& dz_aff, Rhs rhs,
                        Eigen::Matrix<Scalar, M, 1>& g) const;
  void solve_lq(const Qp& qp, Solution& sol, Rhs rhs, std::array<VecX, N + 1>& dx,
               std::array<VecU, N>& du, std::array<VecX, N>& dpi, bool with_pi);
  Scalar newton_residual(const Qp& qp, Solution& sol);
  void refine(const Qp& qp, Solution& sol);
  // f(i, dt_lb, dlam_lb, dt_ub, dlam_ub) for each bounded component of the
  // block, for the combined step; absent sides get zeros.
  template <int M, class F>
  void for_each_component_step(const Block<M>& b, const Eigen::Matrix<Scalar, M, 1>& dz,
                            const Eigen::Matrix<Scalar, M, 1>& dz_aff, F&& f) const;
  Scalar max_step(const Qp& qp, Solution& sol, Rhs rhs);
  Scalar affine_complementarity(const Qp& qp, Solution& sol, Scalar alpha);
  void take_step(const Qp& qp, Solution& sol, Scalar alpha);
  void net_equality_multipliers(const Qp& qp, Solution& sol);

  // r_m of one side for the corrector: lam t + dlam_aff dt_aff - sigma mu,
  // with the affine step of the side from dz_aff (one division per side and
  // pass: inv_t = 1/t is passed in).
  Scalar corrector(Scalar sgn, Scalar rd, Scalar t, Scalar inv_t, Scalar lam, Scalar dz_aff) const {
    const Scalar dt_aff = sgn * dz_aff + rd;
    const Scalar dlam_aff = -lam * (t + dt_aff) * inv_t;
    return lam * t + corr_scale_ * dlam_aff * dt_aff - sigma_mu_;
  }
  // alpha := largest step <= alpha with v + alpha dv >= 0 (a division only
  // when the side actually limits the step).
  static void limit_step(Scalar v, Scalar dv, Scalar& alpha) {
    if (v + alpha * dv < Scalar(0)) alpha = -v / dv;
  }

  // Small dense kernels on whole fixed-size columns. Eigen's blocked products
  // and generic triangular solvers are tuned for large dynamic matrices; at
  // stage sizes these are faster.
  //
  // c += s a b (s = +-1) for fixed-size, column-major a. Tiny products go to
  // Eigen's unrolled coefficient-based kernel (its own threshold); larger
  // ones keep one column of c in registers at a time, which at stage sizes
  // beats Eigen's blocked GEMM/GEMV (packing dominates) and stays clear of
  // them (and of a false GCC 12 AVX-512 -Wmaybe-uninitialized in them).
  template <class C, class A, class B>
  static void add_product(C& c, const A& a, const B& b, Scalar s) {
    constexpr int kRows = C::RowsAtCompileTime, kCols = C::ColsAtCompileTime, kDepth = A::ColsAtCompileTime;
    if constexpr (kRows + kCols + kDepth < 20) {
      if (s > Scalar(0)) {
        c.noalias() += a.lazyProduct(b);
      } else {
        c.noalias() -= a.lazyProduct(b);
      }
    } else {
      for (int j = 0; j < kCols; ++j) {
        Eigen::Matrix<Scalar, kRows, 1> acc = c.col(j);
        for (int k = 0; k < kDepth; ++k) acc += (s * b(k, j)) * a.col(k);
        c.col(j) = acc;
      }
    }
  }

  // a b, likewise.
  template <class A, class B>
  static Eigen::Matrix<Scalar, A::RowsAtCompileTime, B::ColsAtCompileTime> product(const A& a, const B& b) {
    Eigen::Matrix<Scalar, A::RowsAtCompileTime, B::ColsAtCompileTime> c;
    if constexpr (A::RowsAtCompileTime + B::ColsAtCompileTime + A::ColsAtCompileTime < 20) {
      c.noalias() = a.lazyProduct(b);
    } else {
      c.setZero();
      add_product(c, a, b, 1.0);
    }
    return c;
  }
  // c += s a' b, likewise (the larger case on a column-major copy of a').
  template <class C, class A, class B>
  static void add_product_t(C& c, const A& a, const B& b, Scalar s) {
    constexpr int kRows = C::RowsAtCompileTime, kCols = C::ColsAtCompileTime, kDepth = A::RowsAtCompileTime;
    if constexpr (kRows + kCols + kDepth < 20) {
      if (s > Scalar(0)) {
        c.noalias() += a.transpose().lazyProduct(b);
      } else {
        c.noalias() -= a.transpose().lazyProduct(b);
      }
    } else {
      const Eigen::Matrix<Scalar, kRows, kDepth> at = a.transpose();
      add_product(c, at, b, s);
    }
  }

  OcpQpIpmOptions options_;
  OcpQpIpmStats stats_;

  // Riccati factors. P_[k]: cost-to-go Hessian at x_k, packed (symmetric;
  // P_[0] only without x0_fixed, and then overwritten by its Cholesky factor,
  // lower-triangular). L_[k]: Cholesky factor, with the reciprocal diagonal
  // (dense_kernels.hpp), of R_k + B_k' P_{k+1} B_k (+ barrier).
  // Yt_[k] = (S_k + B_k' P_{k+1} A_k)' L_k^{-T}. Then P_k = Q_k + A_k' P_{k+1}
  // A_k - Yt_k Yt_k' (+ barrier) and du_k = -L_k^{-T} (Yt_k' dx_k + v_k).
  std::array<PackedLower<NX, Scalar>, N + 1> P_;
  std::array<MatUU, N> L_;
  std::array<MatXU, N> Yt_;
  // Residuals of stationarity (x, u) and dynamics at the current iterate.
  std::array<VecX, N + 1> rgx_;
  std::array<VecU, N> rgu_;
  std::array<VecX, N> rb_;
  // Affine (predictor) and combined steps. dpi_[k] holds p_{k+1}, the
  // cost-to-go gradient, between the backward and the forward sweep. No
  // dx_aff_ without state bounds (predictor_dx()).
  std::array<VecX, N + 1> dx_;
  std::array<VecX, kStateBounds ? N + 1 : 0> dx_aff_;
  std::array<VecU, N> du_, du_aff_;
  std::array<VecX, N> dpi_;
  VecX p0_;
  // Multiplier part of an iterative-refinement correction (which only state
  // bounds need: refine()).
  std::array<VecX, kStateBounds ? N : 0> ddpi_;
  // Bound slacks (the multipliers live in the Solution); none for states
  // without StateBounds.
  std::array<VecX, Qp::kStateBoundNodes> t_lbx_, t_ubx_;
  std::array<VecU, N> t_lbu_, t_ubu_;
  std::array<bool, N + 1> has_xb_{};
  std::array<bool, N> has_ub_{};
  int num_bounds_ = 0;
  Scalar mu_ = 0.0;  // mean complementarity
  Scalar barrier_max_ = 0.0;  // largest lam/t of a state bound, last factorisation
  Scalar sigma_mu_ = 0.0;
  Scalar corr_scale_ = 1.0;  // weight of the corrector's second-order term
  Scalar scale_stat_ = 1.0, scale_eq_ = 1.0, scale_bnd_ = 1.0;
  Scalar delta_ = 0.0;  // see Block::lo()
};

// Same solver, named by its QP type.
template <class QpT>
using OcpQpIpmFor = OcpQpIpm<QpT::NX, QpT::NU, QpT::N, QpT::kSharedHessian, QpT::kStateBounds, typename QpT::Scalar>;

// ---------------------------------------------------------------------------

template <int NX_, int NU_, int N_, bool SH_, bool SB_, class S_>
QpStatus OcpQpIpm<NX_, NU_, N_, SH_, SB_, S_>::check_data(const Qp& qp) {
  num_bounds_ = 0;
  bool nan = false, empty = false;
  Scalar bnd = 1.0;
  auto check = [&](Scalar lb, Scalar ub) {
    nan |= std::isnan(lb) || std::isnan(ub);
    empty |= lb > ub || lb == kInf || ub == -kInf;
    bool any = false;
    if (lb > -kInf && lb < kInf) { ++num_bounds_; any = true; bnd = std::max(bnd, std::abs(lb)); }
    if (ub < kInf && ub > -kInf) { ++num_bounds_; any = true; bnd = std::max(bnd, std::abs(ub)); }
    return any;
  };
  for (int k = 0; k <= N; ++k) {
    has_xb_[k] = false;
    if constexpr (kStateBounds) {
      if (k > 0 || !qp.x0_fixed) {
        for (int i = 0; i < NX; ++i) has_xb_[k] |= check(qp.lbx[k](i), qp.ubx[k](i));
      }
    }
    if (k < N) {
      has_ub_[k] = false;
      for (int i = 0; i < NU; ++i) has_ub_[k] |= check(qp.lbu[k](i), qp.ubu[k](i));
    }
  }
  if (nan) return QpStatus::kNumericalError;
  if (empty) return QpStatus::kInfeasible;

  // NaN in the remaining data shows up in the residuals; these are only scales.
  Scalar stat = 1.0, eq = 1.0;
  for (int k = 0; k < N; ++k) {
    stat = std::max(stat, qp.r[k].cwiseAbs().maxCoeff());
    eq = std::max(eq, qp.b[k].cwiseAbs().maxCoeff());
  }
  for (int k = qp.x0_fixed ? 1 : 0; k <= N; ++k) stat = std::max(stat, qp.q[k].cwiseAbs().maxCoeff());
  if (qp.x0_fixed) eq = std::max(eq, qp.x0.cwiseAbs().maxCoeff());
  scale_stat_ = stat;
  scale_eq_ = eq;
  scale_bnd_ = bnd;
  delta_ = Scalar(0.1 * options_.tol) * bnd;
  return QpStatus::kSuccess;
}

template <int NX_, int NU_, int N_, bool SH_, bool SB_, class S_>
void OcpQpIpm<NX_, NU_, N_, SH_, SB_, S_>::initialize(const Qp& qp, Solution& sol) {
  bool warm = options_.warm_start;
  if (warm) {  // an iterate left by a kNumericalError may hold NaN
    Scalar sum = 0.0;
    for (int k = 0; k < N; ++k) sum += sol.x[k].sum() + sol.u[k].sum() + sol.pi[k].sum();
    warm = std::isfinite(sum + sol.x[N].sum());
  }
  if (!warm) {
    for (auto& v : sol.x) v.setZero();
    for (auto& v : sol.u) v.setZero();
    for (auto& v : sol.pi) v.setZero();
  }
  if (qp.x0_fixed) sol.x[0] = qp.x0;
  for (auto& v : t_lbx_) v.setOnes();
  for (auto& v : t_ubx_) v.setOnes();
  for (auto& v : sol.lam_lbx) v.setZero();
  for (auto& v : sol.lam_ubx) v.setZero();
  for (int k = 0; k < N; ++k) {
    t_lbu_[k].setOnes(); t_ubu_[k].setOnes();
    sol.lam_lbu[k].setZero(); sol.lam_ubu[k].setZero();
  }
  // Move z at least init_slack inside its bounds so that the slacks start
  // consistent (rd = 0); an interval narrower than that starts at its middle
  // with inconsistent slacks, which the infeasible-start method corrects.
  const Scalar s = options_.init_slack;
  for_each_bounded_block(qp, sol, [&](auto b, const auto&, const auto&) {
    for (int i = 0; i < b.z.size(); ++i) {
      const Scalar lb = b.lo(i), ub = b.hi(i);
      const bool hl = lb > -kInf, hu = ub < kInf;
      Scalar& z = b.z(i);
      if (hl && hu) {
        if (ub - lb <= Scalar(2) * s) {
          z = Scalar(0.5) * (lb + ub);
          b.t_lb(i) = b.t_ub(i) = std::max<Scalar>(Scalar(0.5) * (ub - lb), Scalar(1e-2) * s);
        } else {
          z = std::min(std::max(z, lb + s), ub - s);
          b.t_lb(i) = z - lb;
          b.t_ub(i) = ub - z;
        }
      } else if (hl) {
        z = std::max(z, lb + s);
        b.t_lb(i) = z - lb;
      } else if (hu) {
        z = std::min(z, ub - s);
        b.t_ub(i) = ub - z;
      }
    }
  });
  // Multipliers at mu / t, with mu = mu0 sqrt(G) and G the cost gradient at
  // the start (at least 1): multipliers end up at the scale of the gradient
  // and slacks at that of z, and the geometric mean keeps the iteration count
  // flat over cost scalings of 1e-3 to 1e4.
  Scalar g = 1.0;
  for (int k = 0; k <= N; ++k) {
    if (k < N) {
      VecU gu = qp.r[k];
      add_product(gu, qp.R[k], sol.u[k], 1.0);
      add_product(gu, qp.S[k], sol.x[k], 1.0);
      g = std::max(g, gu.cwiseAbs().maxCoeff());
    }
    if (k == 0 && qp.x0_fixed) continue;
    VecX gx = qp.q[k];
    add_product(gx, qp.Q[k], sol.x[k], 1.0);
    if (k < N) gx.noalias() += qp.S[k].transpose().lazyProduct(sol.u[k]);
    g = std::max(g, gx.cwiseAbs().maxCoeff());
  }
  if (!(g < kInf)) g = 1.0;  // NaN data: caught by the first residual
  const Scalar mu0 = Scalar(options_.mu0) * std::sqrt(g);
  for_each_bounded_block(qp, sol, [&](auto b, const auto&, const auto&) {
    for (int i = 0; i < b.z.size(); ++i) {
      if (b.lb(i) > -kInf) b.lam_lb(i) = mu0 / b.t_lb(i);
      if (b.ub(i) < kInf) b.lam_ub(i) = mu0 / b.t_ub(i);
    }
  });
}

template <int NX_, int NU_, int N_, bool SH_, bool SB_, class S_>
bool OcpQpIpm<NX_, NU_, N_, SH_, SB_, S_>::compute_residuals(const Qp& qp, Solution& sol) {
  Scalar rs = 0.0, re = 0.0;
  for (int k = 0; k < N; ++k) {
    VecU& gu = rgu_[k];
    gu = qp.r[k] - sol.lam_lbu[k] + sol.lam_ubu[k];
    add_product(gu, qp.R[k], sol.u[k], 1.0);
    add_product(gu, qp.S[k], sol.x[k], 1.0);
    gu.noalias() += qp.B[k].transpose().lazyProduct(sol.pi[k]);
    rs = std::max(rs, gu.cwiseAbs().maxCoeff());

    VecX& e = rb_[k];
    e = qp.b[k] - sol.x[k + 1];
    add_product(e, qp.A[k], sol.x[k], 1.0);
    add_product(e, qp.B[k], sol.u[k], 1.0);
    re = std::max(re, e.cwiseAbs().maxCoeff());

    VecX& gx = rgx_[k];
    if (k == 0 && qp.x0_fixed) {
      gx.setZero();
      continue;
    }
    gx = qp.q[k];
    if constexpr (kStateBounds) {
      gx -= sol.lam_lbx[k];
      gx += sol.lam_ubx[k];
    }
    if (k > 0) gx -= sol.pi[k - 1];
    add_product(gx, qp.Q[k], sol.x[k], 1.0);
    gx.noalias() += qp.S[k].transpose().lazyProduct(sol.u[k]);
    gx.noalias() += qp.A[k].transpose().lazyProduct(sol.pi[k]);
    rs = std::max(rs, gx.cwiseAbs().maxCoeff());
  }
  VecX& gN = rgx_[N];
  gN = qp.q[N] - sol.pi[N - 1];
  if constexpr (kStateBounds) {
    gN -= sol.lam_lbx[N];
    gN += sol.lam_ubx[N];
  }
  add_product(gN, qp.Q[N], sol.x[N], 1.0);
  rs = std::max(rs, gN.cwiseAbs().maxCoeff());

  Scalar rd_max = 0.0, comp = 0.0, comp_max = 0.0;
  for_each_bounded_block(qp, sol, [&](auto b, const auto&, const auto&) {
    for_each_side(b, [&](int, Scalar, Scalar rd, Scalar& t, Scalar& lam) {
      rd_max = std::max(rd_max, std::abs(rd));
      comp += t * lam;
      comp_max = std::max(comp_max, t * lam);
    });
  });
  stats_.stationarity = rs;
  stats_.dynamics = re;
  stats_.bounds = rd_max;
  stats_.complementarity = comp_max;
  mu_ = num_bounds_ > 0 ? comp / Scalar(num_bounds_) : Scalar(0);
  // max() drops NaN, so test the sums, which propagate it.
  Scalar sum = 0.0;
  for (int k = 0; k < N; ++k) sum += rgu_[k].sum() + rb_[k].sum() + rgx_[k].sum();
  sum += rgx_[N].sum() + comp + rd_max;
  return std::isfinite(sum);
}

template <int NX_, int NU_, int N_, bool SH_, bool SB_, class S_>
bool OcpQpIpm<NX_, NU_, N_, SH_, SB_, S_>::factorize(const Qp& qp, Solution& sol) {
  // Only state bounds put lam/t into P (input bounds meet it in R_k + B_k'
  // P_{k+1} B_k, whose Schur complement stays moderate), so only they decide
  // whether the step needs refinement.
  barrier_max_ = 0.0;
  auto x_barrier = [this](const Block<NX>& b) {
    const VecX d = barrier_of(b);
    barrier_max_ = std::max(barrier_max_, d.maxCoeff());
    return d;
  };
  MatXX P = qp.Q[N];  // P_{k+1}, unpacked
  if constexpr (kStateBounds) {
    if (has_xb_[N]) P.diagonal() += x_barrier(x_block(qp, sol, N));
  }
  P_[N].pack(P);
  for (int k = N - 1; k >= 0; --k) {
    const MatXX& A = qp.A[k];
    const MatXU& B = qp.B[k];
    const MatXU PB = product(P, B);
    MatUU& L = L_[k];
    L = qp.R[k];
    add_product_t(L, B, PB, 1.0);
    if (has_ub_[k]) L.diagonal() += barrier_of(u_block(qp, sol, k));
    const bool x_free = k > 0 || !qp.x0_fixed;  // else x_0 is data: no P_0, Yt_0
    MatXX& Pk = P;  // P_k replaces P_{k+1} once PB and PA are formed
    MatXU& Yt = Yt_[k];
    if (x_free) {
      // Independent of the factorisation below, so issued first to overlap
      // with its sqrt/division latency chain.
      const MatXX PA = product(P, A);
      Pk = qp.Q[k];
      add_product_t(Pk, A, PA, 1.0);
      Yt = qp.S[k].transpose();
      add_product_t(Yt, A, PB, 1.0);
    }
    if (!cholesky_reciprocal_in_place(L)) return false;
    if (!x_free) break;
    solve_lower_right_reciprocal(L, Yt);
    add_product(Pk, Yt, Yt.transpose(), -1.0);
    if constexpr (kStateBounds) {
      if (has_xb_[k]) Pk.diagonal() += x_barrier(x_block(qp, sol, k));
    }
    // Keep P exactly symmetric so rounding does not build up over the horizon.
    for (int j = 0; j < NX; ++j) {
      for (int i = j + 1; i < NX; ++i) Pk(i, j) = Pk(j, i) = Scalar(0.5) * (Pk(i, j) + Pk(j, i));
    }
    P_[k].pack(Pk);
  }
  if (!qp.x0_fixed) {  // P holds P_0
    if (!cholesky_reciprocal_in_place(P)) return false;
    P_[0].pack(P);
  }
  return true;
}

template <int NX_, int NU_, int N_, bool SH_, bool SB_, class S_>
template <int M>
void OcpQpIpm<NX_, NU_, N_, SH_, SB_, S_>::add_bound_gradient(const Block<M>& b, const Eigen::Matrix<Scalar, M, 1>& dz_aff,
                                              Rhs rhs, Eigen::Matrix<Scalar, M, 1>& g) const {
  // Eliminating dt = sgn dz + rd and dlam = -(r_m + lam dt)/t from the Newton
  // system adds lam/t to the Hessian and sgn (r_m + lam rd)/t to the gradient.
  for_each_side(b, [&](int i, Scalar sgn, Scalar rd, Scalar& t, Scalar& lam) {
    const Scalar inv_t = Scalar(1) / t;
    const Scalar rm = rhs == Rhs::kAffine ? lam * t : corrector(sgn, rd, t, inv_t, lam, dz_aff(i));
    g(i) += sgn * (rm + lam * rd) * inv_t;
  });
}

template <int NX_, int NU_, int N_, bool SH_, bool SB_, class S_>
void OcpQpIpm<NX_, NU_, N_, SH_, SB_, S_>::solve_lq(const Qp& qp, Solution& sol, Rhs rhs, std::array<VecX, N + 1>& dx,
                                     std::array<VecU, N>& du, std::array<VecX, N>& dpi, bool with_pi) {
  // Backward sweep: cost-to-go gradient p_k, and v_k = L_k^{-1} (gu_k + B_k' w)
  // stored in du[k], with w = P_{k+1} rb_k + p_{k+1}.
  const bool bounds = rhs != Rhs::kResidual;
  VecX& pN = dpi[N - 1];
  pN = rgx_[N];
  if constexpr (kStateBounds) {
    if (bounds && has_xb_[N]) add_bound_gradient(x_block(qp, sol, N), dx_aff_[N], rhs, pN);
  }
  MatXX P;  // P_{k+1}, unpacked
  for (int k = N - 1; k >= 0; --k) {
    VecX w = dpi[k];
    P_[k + 1].unpack_symmetric(P);
    add_product(w, P, rb_[k], 1.0);
    VecU& v = du[k];
    v = rgu_[k];
    if (bounds && has_ub_[k]) add_bound_gradient(u_block(qp, sol, k), du_aff_[k], rhs, v);
    v.noalias() += qp.B[k].transpose().lazyProduct(w);
    solve_lower_reciprocal(L_[k], v);
    if (k == 0 && qp.x0_fixed) break;
    VecX& p = k > 0 ? dpi[k - 1] : p0_;
    p = rgx_[k];
    if constexpr (kStateBounds) {
      if (bounds && has_xb_[k]) add_bound_gradient(x_block(qp, sol, k), dx_aff_[k], rhs, p);
    }
    p.noalias() += qp.A[k].transpose().lazyProduct(w);
    add_product(p, Yt_[k], v, -1.0);
  }

  // Forward sweep.
  if (qp.x0_fixed) {
    dx[0].setZero();
  } else {
    dx[0] = -p0_;
    P_[0].unpack_lower(P);
    solve_lower_reciprocal(P, dx[0]);
    solve_lower_t_reciprocal(P, dx[0]);
  }
  for (int k = 0; k < N; ++k) {
    const bool x_free = k > 0 || !qp.x0_fixed;
    du[k] = -du[k];
    if (x_free) du[k].noalias() -= Yt_[k].transpose().lazyProduct(dx[k]);
    solve_lower_t_reciprocal(L_[k], du[k]);
    dx[k + 1] = rb_[k];
    if (x_free) add_product(dx[k + 1], qp.A[k], dx[k], 1.0);
    add_product(dx[k + 1], qp.B[k], du[k], 1.0);
    if (with_pi) {
      P_[k + 1].unpack_symmetric(P);
      add_product(dpi[k], P, dx[k + 1], 1.0);
    }
  }
}

template <int NX_, int NU_, int N_, bool SH_, bool SB_, class S_>
S_ OcpQpIpm<NX_, NU_, N_, SH_, SB_, S_>::newton_residual(const Qp& qp, Solution& sol) {
  // Residual of the condensed Newton system at the step (dx_, du_, dpi_),
  // accumulated in place into rgx_, rgu_, rb_, which hold the residuals of
  // the iterate on entry (the corrector's bound terms are added here).
  const auto& dx = dx_;
  const auto& du = du_;
  const auto& dpi = dpi_;
  Scalar e = 0.0;
  for (int k = 0; k <= N; ++k) {
    if (k > 0 || !qp.x0_fixed) {
      VecX& g = rgx_[k];
      if constexpr (kStateBounds) {
        if (has_xb_[k]) {
          const auto b = x_block(qp, sol, k);
          add_bound_gradient(b, dx_aff_[k], Rhs::kCorrector, g);
          g += barrier_of(b).cwiseProduct(dx[k]);
        }
      }
      add_product(g, qp.Q[k], dx[k], 1.0);
      if (k < N) {
        g.noalias() += qp.S[k].transpose().lazyProduct(du[k]);
        g.noalias() += qp.A[k].transpose().lazyProduct(dpi[k]);
      }
      if (k > 0) g -= dpi[k - 1];
      e = std::max(e, g.cwiseAbs().maxCoeff());
    }
    if (k == N) break;
    VecU& g = rgu_[k];
    if (has_ub_[k]) {
      const auto b = u_block(qp, sol, k);
      add_bound_gradient(b, du_aff_[k], Rhs::kCorrector, g);
      g += barrier_of(b).cwiseProduct(du[k]);
    }
    add_product(g, qp.R[k], du[k], 1.0);
    add_product(g, qp.S[k], dx[k], 1.0);
    g.noalias() += qp.B[k].transpose().lazyProduct(dpi[k]);
    e = std::max(e, g.cwiseAbs().maxCoeff());
    VecX& c = rb_[k];
    c -= dx[k + 1];
    add_product(c, qp.A[k], dx[k], 1.0);
    add_product(c, qp.B[k], du[k], 1.0);
    e = std::max(e, c.cwiseAbs().maxCoeff());
  }
  return e;
}

template <int NX_, int NU_, int N_, bool SH_, bool SB_, class S_>
void OcpQpIpm<NX_, NU_, N_, SH_, SB_, S_>::refine(const Qp& qp, Solution& sol) {
  // Iterative refinement of the corrector step with the same factors. The
  // barrier lam/t of active state bounds reaches 1e10 and more near the
  // solution; the Riccati sweeps then lose about eps * lam/t * |dz| in dpi,
  // which would stall stationarity long before the tolerance.
  if constexpr (!kStateBounds) {
    return;  // no state bound, no barrier in P (barrier_max_ is 0)
  } else {
  if (options_.refinement_steps <= 0 || barrier_max_ == 0.0) return;
  const Scalar target = 0.1 * options_.tol * std::min(scale_stat_, scale_eq_);
  Scalar dz = 0.0;
  for (int k = 0; k < N; ++k) {
    dz = std::max(dz, std::max(dx_[k + 1].cwiseAbs().maxCoeff(), du_[k].cwiseAbs().maxCoeff()));
  }
  // Cheap a-priori bound (with a margin for the conditioning of the stage
  // blocks) that skips the residual while the barrier is still mild.
  if (1e3 * std::numeric_limits<Scalar>::epsilon() * barrier_max_ * dz < target) return;
  for (int r = 0; r < options_.refinement_steps; ++r) {
    if (r > 0) compute_residuals(qp, sol);  // same iterate: same values
    if (!(newton_residual(qp, sol) > target)) return;
    // The correction (dx, du) goes into rgx_, rgu_: the backward sweep has
    // consumed each block before the forward sweep writes it.
    solve_lq(qp, sol, Rhs::kResidual, rgx_, rgu_, ddpi_, true);
    for (int k = 0; k < N; ++k) {
      dx_[k] += rgx_[k];
      du_[k] += rgu_[k];
      dpi_[k] += ddpi_[k];
    }
    dx_[N] += rgx_[N];
  }
  }
}

template <int NX_, int NU_, int N_, bool SH_, bool SB_, class S_>
template <int M, class F>
void OcpQpIpm<NX_, NU_, N_, SH_, SB_, S_>::for_each_component_step(const Block<M>& b, const Eigen::Matrix<Scalar, M, 1>& dz,
                                                  const Eigen::Matrix<Scalar, M, 1>& dz_aff, F&& f) const {
  for (int i = 0; i < M; ++i) {
    const bool hl = b.lb(i) > -kInf, hu = b.ub(i) < kInf;
    if (!hl && !hu) continue;
    Scalar dtl = 0.0, dll = 0.0, dtu = 0.0, dlu = 0.0;
    if (hl) {
      const Scalar t = b.t_lb(i), lam = b.lam_lb(i), rd = b.z(i) - b.lo(i) - t;
      const Scalar inv_t = Scalar(1) / t;
      dtl = dz(i) + rd;
      dll = -(corrector(1.0, rd, t, inv_t, lam, dz_aff(i)) + lam * dtl) * inv_t;
    }
    if (hu) {
      const Scalar t = b.t_ub(i), lam = b.lam_ub(i), rd = b.hi(i) - b.z(i) - t;
      const Scalar inv_t = Scalar(1) / t;
      dtu = -dz(i) + rd;
      dlu = -(corrector(-1.0, rd, t, inv_t, lam, dz_aff(i)) + lam * dtu) * inv_t;
    }
    f(i, dtl, dll, dtu, dlu);
  }
}

template <int NX_, int NU_, int N_, bool SH_, bool SB_, class S_>
S_ OcpQpIpm<NX_, NU_, N_, SH_, SB_, S_>::max_step(const Qp& qp, Solution& sol, Rhs rhs) {
  Scalar alpha = 1.0;
  for_each_bounded_block(qp, sol, [&](auto b, const auto& dz, const auto& dza) {
    if (rhs == Rhs::kAffine) {
      for_each_side(b, [&](int i, Scalar sgn, Scalar rd, Scalar& t, Scalar& lam) {
        const Scalar dt = sgn * dza(i) + rd;
        limit_step(t, dt, alpha);
        limit_step(lam, -lam * (t + dt) / t, alpha);
      });
    } else {
      for_each_component_step(b, dz, dza, [&](int i, Scalar dtl, Scalar dll, Scalar dtu, Scalar dlu) {
        limit_step(b.t_lb(i), dtl, alpha);
        limit_step(b.lam_lb(i), dll, alpha);
        limit_step(b.t_ub(i), dtu, alpha);
        limit_step(b.lam_ub(i), dlu, alpha);
      });
    }
  });
  return alpha;
}

template <int NX_, int NU_, int N_, bool SH_, bool SB_, class S_>
S_ OcpQpIpm<NX_, NU_, N_, SH_, SB_, S_>::affine_complementarity(const Qp& qp, Solution& sol, Scalar alpha) {
  Scalar comp = 0.0;
  for_each_bounded_block(qp, sol, [&](auto b, const auto&, const auto& dza) {
    for_each_side(b, [&](int i, Scalar sgn, Scalar rd, Scalar& t, Scalar& lam) {
      const Scalar dt = sgn * dza(i) + rd;
      const Scalar dlam = -lam * (t + dt) / t;
      comp += (t + alpha * dt) * (lam + alpha * dlam);
    });
  });
  return comp / num_bounds_;
}

template <int NX_, int NU_, int N_, bool SH_, bool SB_, class S_>
void OcpQpIpm<NX_, NU_, N_, SH_, SB_, S_>::take_step(const Qp& qp, Solution& sol, Scalar alpha) {
  // Slacks and multipliers first: their step depends on the old z. Absent
  // sides get a zero step, so they stay at t = 1, lam = 0.
  for_each_bounded_block(qp, sol, [&](auto b, const auto& dz, const auto& dza) {
    for_each_component_step(b, dz, dza, [&](int i, Scalar dtl, Scalar dll, Scalar dtu, Scalar dlu) {
      b.t_lb(i) += alpha * dtl;
      b.lam_lb(i) += alpha * dll;
      b.t_ub(i) += alpha * dtu;
      b.lam_ub(i) += alpha * dlu;
    });
  });
  for (int k = 0; k < N; ++k) {
    if (k > 0 || !qp.x0_fixed) sol.x[k] += alpha * dx_[k];
    sol.u[k] += alpha * du_[k];
    sol.pi[k] += alpha * dpi_[k];
  }
  sol.x[N] += alpha * dx_[N];
}

template <int NX_, int NU_, int N_, bool SH_, bool SB_, class S_>
void OcpQpIpm<NX_, NU_, N_, SH_, SB_, S_>::net_equality_multipliers(const Qp& qp, Solution& sol) {
  // On a (widened) interval narrower than 2 delta, lb == ub in particular,
  // only lam_lb - lam_ub is determined; report the net value on one side.
  for_each_bounded_block(qp, sol, [&](auto b, const auto&, const auto&) {
    for (int i = 0; i < b.z.size(); ++i) {
      if (!(b.ub(i) - b.lb(i) < Scalar(2) * b.delta)) continue;
      const Scalar net = b.lam_lb(i) - b.lam_ub(i);
      b.lam_lb(i) = std::max<Scalar>(net, 0);
      b.lam_ub(i) = std::max<Scalar>(-net, 0);
    }
  });
}

template <int NX_, int NU_, int N_, bool SH_, bool SB_, class S_>
QpStatus OcpQpIpm<NX_, NU_, N_, SH_, SB_, S_>::solve(const Qp& qp, Solution& sol) {
  stats_ = OcpQpIpmStats{};
  const QpStatus data = check_data(qp);
  if (data != QpStatus::kSuccess) return data;
  initialize(qp, sol);
  const Scalar tol = options_.tol;
  for (int it = 0;; ++it) {
    stats_.iterations = it;
    if (!compute_residuals(qp, sol)) return QpStatus::kNumericalError;
    const Scalar mu = mu_;
    if (stats_.stationarity <= double(tol * scale_stat_) && stats_.dynamics <= double(tol * scale_eq_) &&
        stats_.bounds <= double(tol * scale_bnd_) && stats_.complementarity <= double(tol * scale_stat_)) {
      net_equality_multipliers(qp, sol);
      return QpStatus::kSuccess;
    }
    if (it >= options_.max_iterations) {
      net_equality_multipliers(qp, sol);
      return QpStatus::kMaxIterations;
    }
    if (!factorize(qp, sol)) return QpStatus::kNumericalError;

    if (num_bounds_ == 0) {
      // Plain equality-constrained QP: one Newton step is exact.
      sigma_mu_ = 0.0;
      solve_lq(qp, sol, Rhs::kAffine, dx_, du_, dpi_, true);
      take_step(qp, sol, 1.0);
      continue;
    }
    // Predictor: affine-scaling direction (no dpi needed).
    solve_lq(qp, sol, Rhs::kAffine, predictor_dx(), du_aff_, dpi_, false);
    const Scalar alpha_aff = max_step(qp, sol, Rhs::kAffine);
    const Scalar mu_aff = affine_complementarity(qp, sol, alpha_aff);
    sigma_mu_ = kMehrotra.centring_target(mu, mu_aff, tol, scale_stat_);
    corr_scale_ = MehrotraPolicy::corrector_weight(alpha_aff);
    // Corrector: centred direction with the second-order term of the predictor.
    solve_lq(qp, sol, Rhs::kCorrector, dx_, du_, dpi_, true);
    refine(qp, sol);
    const Scalar tau = kMehrotra.fraction_to_boundary(options_.step_fraction, mu);
    const Scalar alpha = std::min<Scalar>(1, tau * max_step(qp, sol, Rhs::kCorrector));
    if (!std::isfinite(alpha)) return QpStatus::kNumericalError;
    take_step(qp, sol, alpha);
    if (alpha < kMinStepLength) {
      stats_.iterations = it + 1;
      compute_residuals(qp, sol);
      net_equality_multipliers(qp, sol);
      return QpStatus::kMaxIterations;
    }
  }
}

}  // namespace nmpc
