// OCP QP solver for real-time iterations: a Riccati solve on the predicted
// active set, repaired by a primal-dual active-set iteration on the same
// factorisation, with the interior-point method as the last resort.
//
// In an RTI loop the active set rarely changes from one sample to the next. The
// QP of a real-time iteration is written in deltas around the previous (shifted)
// solution, so a control bound that was active there has lbu_k ~ 0 or ubu_k ~ 0
// now. prepare() fixes those controls at their bounds and factorises the
// equality-constrained LQ problem by a backward Riccati recursion; it needs no
// x0, so it belongs to the RTI preparation phase. solve() then rolls the affine
// feedback law forward from x0 (O(N NX (NX + NU))) and checks the KKT conditions
// of the full QP: the free controls inside their bounds, the multipliers of the
// fixed ones non-negative, the states inside their bounds. If they hold, the
// result is the exact QP solution (path kPredictedActiveSet).
//
// Repair (path kRepairedActiveSet). If the check fails, the active set is
// corrected by the primal-dual active-set iteration of Hintermueller, Ito &
// Kunisch (SIAM J. Optim. 13(3), 2003) without refactorising: a control that
// leaves the prepared set is a low-rank change of the prepared LQ problem. Let
// J*(g, c) be the optimal cost of the prepared problem as a function of a
// gradient offset g on the free controls and of the values c of the fixed ones.
// Then u_free = dJ*/dg and the multiplier of a fixed control is dJ*/dc, so a
// control newly at a bound (unknown: its multiplier, a gradient offset) and a
// fixed control released (unknown: the shift of its value) are coupled through
// the Hessian of J*, which is symmetric: one column per changed control, each
// one backward and forward sweep with the prepared factors (O(N NX^2)), read at
// the other changed controls. A small dense solve gives the unknowns, one more
// sweep the solution, and the KKT check the next active set. Each iteration
// costs a sweep per newly changed control plus one; at most MaxChanges controls
// may differ from the prepared set and max_repair_iterations iterations are
// made. The result, when the check passes, is again the exact QP solution.
//
// Fallback (path kInteriorPoint). Otherwise OcpQpIpm solves the QP; its active
// set is then factorised and checked (and repaired) the same way, so that a
// kSuccess from this path is the exact solution too, not the interior point's
// approximation to within its tolerance (polished_last() says whether that
// worked; with an active state bound it is not tried).
//
// Memory. The factorisation with the repair's workspace and the interior-point
// fallback are never needed at once (the fallback starts from the QP alone,
// the polish factorises its result anew), so they share one union: sizeof is
// about the larger of the two, not their sum (layout() lists both). The
// factorisation keeps in full only what the fast path reads (P_k, p_k, K_k,
// kff_k); the repair's Cholesky factors and its matrix M are packed
// triangles, the values of the fixed controls are read from the bounds, the
// perturbation is stored per changed control and a sweep's states are used as
// they are computed, not stored.
//
// Sizes are fixed at compile time; no allocation, no exceptions. The data
// conventions, multiplier signs and preconditions are those of OcpQpIpm
// (ocp_qp_ipm.hpp). State bounds are checked, never repaired: a violated one
// goes to the interior-point method.
#pragma once

#include <Eigen/Core>

#include <array>
#include <cmath>
#include <type_traits>

#include "nmpc/dense_kernels.hpp"
#include "nmpc/memory_layout.hpp"
#include "nmpc/ocp_qp.hpp"
#include "nmpc/ocp_qp_ipm.hpp"
#include "nmpc/scalar_traits.hpp"
#include "nmpc/packed_lower.hpp"
#include "nmpc/shared_workspace.hpp"

namespace nmpc {

struct OcpQpActiveSetOptions {
  // A control bound counts as active in the guess when the delta bound is
  // within this of zero, relative to max(1, |bound|).
  double active_tolerance = Precision<double>::kActiveTolerance;
  // Tolerances of the optimality check: bound violation (relative to
  // max(1, |bound|)) and multiplier sign (relative to max(1, |gradient|)).
  double primal_tolerance = Precision<double>::kPrimalTolerance;
  double dual_tolerance = Precision<double>::kDualTolerance;
  // Active-set iterations on the prepared factorisation before the
  // interior-point fallback (0: no repair).
  int max_repair_iterations = 8;
  // Factorise and check the interior-point solution's active set, repairing
  // it with at most this many iterations (0: return the interior point as is).
  int polish_iterations = 8;
  // false: ignore the prepared factorisation and solve every QP by the
  // interior-point fallback from a cold start (a worst-case measurement).
  bool use_prepared = true;
};

// The options of a Scalar's solver: the defaults above with that precision's
// tolerances (scalar_traits.hpp).
template <class Scalar>
OcpQpActiveSetOptions default_active_set_options() {
  OcpQpActiveSetOptions o;
  o.active_tolerance = Precision<Scalar>::kActiveTolerance;
  o.primal_tolerance = Precision<Scalar>::kPrimalTolerance;
  o.dual_tolerance = Precision<Scalar>::kDualTolerance;
  return o;
}

// SharedHessian_: solves OcpQp<NX, NU, N, true> (stage Hessian stored once);
// StateBounds_ false: OcpQp<NX, NU, N, SH, false> (no state bounds stored).
// Scalar_: the arithmetic (double or float); both options default to its
// precision (default_active_set_options(), default_ipm_options()).
template <int NX_, int NU_, int N_, int MaxChanges_ = 16, bool SharedHessian_ = false, bool StateBounds_ = true,
          class Scalar_ = double>
class OcpQpActiveSetRiccati {
 public:
  using Scalar = Scalar_;
  static constexpr int NX = NX_, NU = NU_, N = N_;
  static constexpr int MaxChanges = MaxChanges_;
  static constexpr bool kStateBounds = StateBounds_;
  static_assert(MaxChanges > 0, "OcpQpActiveSetRiccati needs room for one change");
  using Qp = OcpQp<NX, NU, N, SharedHessian_, StateBounds_, Scalar>;
  using Solution = OcpQpSolution<NX, NU, N, StateBounds_, Scalar>;
  using Fallback = OcpQpIpm<NX, NU, N, SharedHessian_, StateBounds_, Scalar>;

  // Which path the last solve() took.
  enum class Path { kNone, kPredictedActiveSet, kRepairedActiveSet, kInteriorPoint };

  OcpQpActiveSetRiccati() = default;

  // Predicts the active set from the data and factorises the LQ problem with
  // those controls fixed. Call after the data (all but x0) is final.
  void prepare(const Qp& qp) {
    use_factorisation();
    predict_active_set(qp);
    prepared_ = factorise(qp);
  }

  // Solves qp (prepared or not) into sol.
  QpStatus solve(const Qp& qp, Solution& sol) {
    const bool prepared = prepared_ && options_.use_prepared;
    prepared_ = false;
    polished_ = false;
    iterations_ = 0;
    repairs_ = 0;
    refactorisations_ = 0;
    if (prepared && rollout(qp, sol)) {
      const int changed = check_factorised_set(qp, sol);
      if (changed == 0) {
        path_ = Path::kPredictedActiveSet;
        return QpStatus::kSuccess;
      }
      if (changed > 0 && repair(qp, sol, options_.max_repair_iterations)) {
        path_ = Path::kRepairedActiveSet;
        return QpStatus::kSuccess;
      }
    }
    path_ = Path::kInteriorPoint;
    Fallback& ipm = use_fallback();
    const QpStatus s = ipm.solve(qp, sol);
    iterations_ = ipm.iterations();
    if ((s == QpStatus::kSuccess || s == QpStatus::kMaxIterations) && options_.polish_iterations > 0) {
      if (polish(qp, sol)) {
        polished_ = true;
        return QpStatus::kSuccess;
      }
      // The polish works in sol: give back the interior point's solution (a
      // second solve, on a path that has failed twice, keeps no copy in memory).
      return use_fallback().solve(qp, sol);
    }
    return s;
  }

  // QP iterations of the last solve: the active-set repair's plus the
  // interior point's (0 on the predicted active set).
  int iterations() const { return repairs_ + iterations_; }
  int interior_point_iterations() const { return iterations_; }
  // Active-set repair iterations of the last solve (also those of the polish).
  int repair_iterations() const { return repairs_; }
  // Factorisations of a changed active set in the last solve (past MaxChanges
  // changes, and one for the polish), besides prepare()'s.
  int refactorisations() const { return refactorisations_; }
  Path last_path() const { return path_; }
  // Whether the last interior-point solution was replaced by the exact one.
  bool polished_last() const { return polished_; }
  OcpQpActiveSetOptions& options() { return options_; }
  // The interior-point fallback's options (it is constructed with them for
  // each fallback solve: see Workspace).
  OcpQpIpmOptions& fallback_options() { return ipm_options_; }

  // Bytes per data member (memory_layout.hpp).
  template <class V>
  static void layout(V& v) {
    layout_member<decltype(options_)>(v, "options_");
    layout_member<decltype(ipm_options_)>(v, "ipm_options_");
    layout_member<Workspace>(v, "ws_");
  }

 private:
  using VecX = typename Qp::VecX;
  using VecU = typename Qp::VecU;
  using MatXX = typename Qp::MatXX;
  using MatXU = typename Qp::MatXU;
  using MatUX = typename Qp::MatUX;
  using MatUU = typename Qp::MatUU;

  // Past this many new columns in one iteration, refactorising is cheaper: a
  // sweep costs about 4 NX^2 + 4 NX NU flops per stage, a factorisation
  // about 2 NX^3 + 6 NX^2 NU (~5x more at 6 states and 4 controls).
  static constexpr int kRefactorisationSweeps = 8;
  static_assert(MaxChanges <= 127, "slot_ holds signed char");

  static Scalar scale(Scalar v) { return std::isfinite(v) ? std::max(Scalar(1), std::fabs(v)) : Scalar(1); }

  void predict_active_set(const Qp& qp) {
    // In the solver's scalar: a double tolerance would make every test a
    // software double operation on a single-precision FPU (Cortex-M7 fpv5-sp).
    const Scalar ta = static_cast<Scalar>(options_.active_tolerance);
    for (int k = 0; k < N; ++k) {
      for (int i = 0; i < NU; ++i) {
        const Scalar lb = qp.lbu[k](i), ub = qp.ubu[k](i);
        signed char f = 0;
        if (std::fabs(lb) <= ta * scale(lb)) f = -1;
        if (std::fabs(ub) <= ta * scale(ub)) f = 1;
        fix(k, i, f);
      }
    }
  }

  void fix(int k, int i, signed char side) { ws_.first().fixed_[k][i] = side; }
  // The value c at which control (k, i) is held on side (-1 lower, +1 upper;
  // 0: free, 0). From the bounds, not stored: prepare() and solve() see the
  // same bounds.
  static Scalar fixed_value(const Qp& qp, int k, int i, signed char side) {
    return side < 0 ? qp.lbu[k](i) : (side > 0 ? qp.ubu[k](i) : Scalar(0));
  }

  // Backward Riccati recursion of the LQ problem with the controls in fixed_
  // held at their bounds c (fixed_value()): u_i = c_i enters as data (B c
  // moves into b, the cross terms into the gradients), and row i of the stage
  // becomes u_i = c_i. P_0 is formed (into LP0_) only for a free x_0.
  bool factorise(const Qp& qp) {
    Factorisation& f = ws_.first();
    f.P(N) = qp.Q[N];
    f.p_[N] = qp.q[N];
    for (int k = N - 1; k >= 0; --k) {
      MatXU B = qp.B[k];
      MatUX S = qp.S[k];
      MatUU R = qp.R[k];
      VecU r = qp.r[k];
      VecX b = qp.b[k];
      VecX q = qp.q[k];
      for (int i = 0; i < NU; ++i) {
        if (!f.fixed_[k][i]) continue;
        const Scalar c = fixed_value(qp, k, i, f.fixed_[k][i]);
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
      const MatXX& Pn = f.P(k + 1);
      const MatXU PB = Pn.lazyProduct(B);
      MatUU G = R + B.transpose().lazyProduct(PB);
      const MatUX H = S + PB.transpose().lazyProduct(qp.A[k]);
      const VecX w = Pn * b + f.p_[k + 1];
      VecU g = r;
      g.noalias() += B.transpose() * w;
      if (!cholesky_in_place(G)) return false;
      f.K_[k] = -H;
      cholesky_solve_in_place(G, f.K_[k]);
      f.kff_[k] = -g;
      cholesky_solve_in_place(G, f.kff_[k]);
      f.Lg_[k].pack(G);
      if (k > 0 || !qp.x0_fixed) {
        const MatXX PA = Pn.lazyProduct(qp.A[k]);
        MatXX& Pk = k > 0 ? f.P(k) : f.LP0_;
        Pk = qp.Q[k] + qp.A[k].transpose().lazyProduct(PA) + H.transpose().lazyProduct(f.K_[k]);
        Pk = 0.5 * (Pk + Pk.transpose()).eval();
      }
      f.p_[k] = q;
      f.p_[k].noalias() += qp.A[k].transpose() * w;
      f.p_[k].noalias() += H.transpose() * f.kff_[k];
    }
    if (!qp.x0_fixed && !(f.LP0_.allFinite() && cholesky_in_place(f.LP0_))) return false;
    return f.K_[0].allFinite() && f.p_[0].allFinite();
  }

  bool rollout(const Qp& qp, Solution& sol) {
    if (qp.x0_fixed) {
      sol.x[0] = qp.x0;
    } else {
      sol.x[0] = -ws_.first().p_[0];
      cholesky_solve_in_place(ws_.first().LP0_, sol.x[0]);
    }
    for (int k = 0; k < N; ++k) {
      sol.u[k].noalias() = ws_.first().K_[k] * sol.x[k];
      sol.u[k] += ws_.first().kff_[k];
      sol.x[k + 1] = qp.b[k];
      sol.x[k + 1].noalias() += qp.A[k] * sol.x[k];
      sol.x[k + 1].noalias() += qp.B[k] * sol.u[k];
      sol.pi[k] = ws_.first().p_[k + 1];
      sol.pi[k].noalias() += ws_.first().P(k + 1) * sol.x[k + 1];
    }
    return sol.x[N].allFinite();
  }

  // Gradient of the QP's Lagrangian in u_k (without bound multipliers).
  static VecU control_gradient(const Qp& qp, const Solution& sol, int k) {
    VecU grad = qp.r[k];
    grad.noalias() += qp.R[k] * sol.u[k];
    grad.noalias() += qp.S[k] * sol.x[k];
    grad.noalias() += qp.B[k].transpose() * sol.pi[k];
    return grad;
  }

  // KKT of the full QP at sol, the rollout of the factorised set fixed_:
  // 0 if it holds (the multipliers filled), else the number of controls whose
  // state the check changed in state_ (the repair's start), or -1 if a state
  // bound is violated.
  int check_factorised_set(const Qp& qp, Solution& sol) {
    ws_.first().state_ = ws_.first().fixed_;
    return update_active_set(qp, sol);
  }

  bool states_within_bounds(const Qp& qp, Solution& sol) const {
    const Scalar tp = options_.primal_tolerance;
    for (int k = 0; k < int(Qp::kStateBoundNodes); ++k) {  // none without StateBounds
      sol.lam_lbx[k].setZero();
      sol.lam_ubx[k].setZero();
      if (k == 0 && qp.x0_fixed) continue;
      for (int i = 0; i < NX; ++i) {
        const Scalar x = sol.x[k](i), lb = qp.lbx[k](i), ub = qp.ubx[k](i);
        if (!(x >= lb - tp * scale(lb)) || !(x <= ub + tp * scale(ub))) return false;  // a NaN fails
      }
    }
    return true;
  }

  // --- Repair.
  // Adds to the perturbation a theta of control (k, i), which has a column
  // (slot_): a gradient offset if it is free in the prepared set, a shift of
  // its value if it is fixed there (sweep() turns it into the LQ problem's
  // data). Only controls with a column are ever perturbed, so the
  // perturbation is stored per column (dtheta_), not per control.
  void add_perturbation(int k, int i, Scalar theta) {
    ws_.first().dtheta_[ws_.first().slot_[k][i]] += theta;
    ws_.first().kmax_ = std::max(ws_.first().kmax_, k);
  }

  void clear_perturbation() {
    ws_.first().dtheta_.fill(Scalar(0));
    ws_.first().kmax_ = -1;
  }

  // The perturbation of control (k, i).
  Scalar perturbation(int k, int i) const {
    const int s = ws_.first().slot_[k][i];
    return s < 0 ? Scalar(0) : ws_.first().dtheta_[s];
  }

  // The fixed controls' part of stage k's perturbation (the free ones' zero).
  VecU fixed_part(int k) const {
    VecU f;
    for (int i = 0; i < NU; ++i) f(i) = ws_.first().fixed_[k][i] == 0 ? Scalar(0) : perturbation(k, i);
    return f;
  }

  // The response of the prepared problem to the perturbation on stages <=
  // kmax_: backward through the affine terms (dkff_, dp_), then forward from
  // dx_0 (0 with x0 fixed), calling visit(k, dx_k, du_k, dx_{k+1}) at each
  // stage (du_k the free controls' response and the fixed ones' shift); the
  // response's pi_k is response_pi(k, dx_{k+1}). The states are not stored:
  // each caller takes what it needs on the way.
  template <class Visit>
  void sweep(const Qp& qp, Visit&& visit) {
    Factorisation& f = ws_.first();
    for (int k = N - 1; k > f.kmax_; --k) {
      f.dkff_[k].setZero();
      f.dp_[k].setZero();
    }
    VecX dp = VecX::Zero();  // dp_{k+1}
    MatUU L;
    for (int k = f.kmax_; k >= 0; --k) {
      f.dp_[k] = dp;
      // A shift c of the fixed controls moves B c into b, S' c into q and
      // R c into the free controls' gradient; row i of a fixed control reads
      // u_i = c_i (factorise()), so its gradient offset is -c_i. A free
      // control's theta is its gradient offset.
      const VecU c = fixed_part(k);
      const VecX db = qp.B[k] * c;
      const VecU Rc = qp.R[k] * c;
      VecX w = dp;
      w.noalias() += f.P(k + 1) * db;
      VecU g;
      g.noalias() = qp.B[k].transpose() * w;
      for (int i = 0; i < NU; ++i)
        g(i) = f.fixed_[k][i] ? -c(i) : g(i) + perturbation(k, i) + Rc(i);
      f.dkff_[k] = -g;
      f.Lg_[k].unpack_lower(L);
      cholesky_solve_in_place(L, f.dkff_[k]);
      dp.noalias() = qp.S[k].transpose() * c;
      dp.noalias() += qp.A[k].transpose() * w;
      dp.noalias() += f.K_[k].transpose() * g;  // H' dkff = K' g
    }
    VecX dx;
    if (qp.x0_fixed) {
      dx.setZero();
    } else {
      dx = -dp;
      cholesky_solve_in_place(f.LP0_, dx);
    }
    for (int k = 0; k < N; ++k) {
      // The free controls' response and the fixed ones' shift (disjoint).
      VecU du = f.dkff_[k];
      du.noalias() += f.K_[k] * dx;
      for (int i = 0; i < NU; ++i)
        if (f.fixed_[k][i]) du(i) = perturbation(k, i);
      VecX dx_next;
      dx_next.noalias() = qp.A[k] * dx;
      dx_next.noalias() += qp.B[k] * du;
      visit(k, static_cast<const VecX&>(dx), static_cast<const VecU&>(du), static_cast<const VecX&>(dx_next));
      dx = dx_next;
    }
  }
  // pi_k of the last sweep's response, from its dx_{k+1} and affine term.
  VecX response_pi(int k, const VecX& dx_next) const {
    VecX dpi = ws_.first().dp_[k];
    dpi.noalias() += ws_.first().P(k + 1) * dx_next;
    return dpi;
  }
  // dual_value() of a sweep's response at control (k, i), from what it
  // visits at stage k.
  Scalar response_dual(const Qp& qp, int k, int i, const VecX& dx, const VecU& du, const VecX& dx_next) const {
    if (ws_.first().fixed_[k][i] == 0) return du(i);
    return dual_value(qp, dx, du, response_pi(k, dx_next), k, i);
  }

  // The part of dJ*/dtheta of control (k, i) that is linear in the solution:
  // u for a prepared-free control; for a prepared-fixed one its Lagrangian
  // gradient (the multiplier of its fixing) less r (a response has none).
  Scalar dual_value(const Qp& qp, const VecX& x, const VecU& u, const VecX& pi, int k, int i) const {
    if (ws_.first().fixed_[k][i] == 0) return u(i);
    return qp.R[k].row(i).dot(u) + qp.S[k].row(i).dot(x) + qp.B[k].col(i).dot(pi);
  }

  // The next active set from sol (state_ is the current one): free controls
  // outside their bounds join the bound, bound ones with a wrong-signed
  // multiplier are released; fills the multipliers. Returns the number of
  // controls that changed state, or -1 if a state bound is violated or the
  // solution is not finite (a NaN passes every comparison below).
  int update_active_set(const Qp& qp, Solution& sol) {
    if (!states_within_bounds(qp, sol)) return -1;
    const Scalar tp = options_.primal_tolerance, td = options_.dual_tolerance;
    int changed = 0;
    for (int k = 0; k < N; ++k) {
      sol.lam_lbu[k].setZero();
      sol.lam_ubu[k].setZero();
      if (!sol.u[k].allFinite() || !sol.pi[k].allFinite()) return -1;
      const VecU grad = control_gradient(qp, sol, k);
      for (int i = 0; i < NU; ++i) {
        const signed char side = ws_.first().state_[k][i];
        const Scalar u = sol.u[k](i), lb = qp.lbu[k](i), ub = qp.ubu[k](i);
        signed char next = side;
        if (side == 0) {
          if (u < lb - tp * scale(lb)) next = -1;
          else if (u > ub + tp * scale(ub)) next = 1;
        } else {
          // The bound's multiplier: from theta (nu = lam_ub - lam_lb, a gradient
          // offset) for a prepared-free control, else from the gradient.
          const Scalar g = ws_.first().fixed_[k][i] == 0 ? -ws_.first().theta_[ws_.first().slot_[k][i]] : grad(i);
          const Scalar lam = side < 0 ? g : -g;
          if (lam < -td * scale(lam)) next = 0;
          else if (side < 0) sol.lam_lbu[k](i) = std::max<Scalar>(0, lam);
          else sol.lam_ubu[k](i) = std::max<Scalar>(0, lam);
        }
        if (next != side) {
          ws_.first().state_[k][i] = next;
          ++changed;
        }
      }
    }
    return changed;
  }

  // The solution in hand, the rollout of the factorised set, becomes the
  // repair's base: no column is cached for it yet. The base itself is not
  // kept: the iterate is always the base plus sum_s theta_s column_s, and a
  // step adds the response to the change of theta (low_rank_step()).
  void rebase() {
    for (auto& row : ws_.first().slot_) row.fill(-1);
    ws_.first().nslots_ = 0;
  }

  // Primal-dual active-set iteration from sol, the rollout of the factorised
  // set, and state_, the set its check implied (check_factorised_set()).
  // Small changes of the factorised set are low-rank updates (a sweep per
  // changed control); more than MaxChanges, or more new ones than a
  // refactorisation costs, and the current set is factorised instead.
  bool repair(const Qp& qp, Solution& sol, int max_iterations) {
    rebase();
    for (int it = 1; it <= max_iterations; ++it) {
      repairs_ = it;
      int nchanges = 0, nnew = 0;
      for (int k = 0; k < N; ++k)
        for (int i = 0; i < NU; ++i)
          if (ws_.first().state_[k][i] != ws_.first().fixed_[k][i]) {
            ++nchanges;
            nnew += ws_.first().slot_[k][i] < 0;
          }
      if (nchanges > MaxChanges || nnew > kRefactorisationSweeps) {
        // Factorise the current set: a new base, nothing cached.
        for (int k = 0; k < N; ++k)
          for (int i = 0; i < NU; ++i) fix(k, i, ws_.first().state_[k][i]);
        ++refactorisations_;
        if (!factorise(qp) || !rollout(qp, sol)) return false;
        rebase();
      } else if (!low_rank_step(qp, sol)) {
        return false;
      }
      const int changed = update_active_set(qp, sol);
      if (changed < 0) return false;
      if (changed == 0) return true;
    }
    return false;
  }

  // One repair step by low-rank updates: the columns of the changes that have
  // none yet, theta, and the solution for it.
  bool low_rank_step(const Qp& qp, Solution& sol) {
    // Columns of the new changes: one sweep each, read at every cached one.
    // sol is the base plus sum_t theta_t column_t over the old columns, so a
    // new one's value at the base is its value at sol less that sum.
    const int old = ws_.first().nslots_;
    for (int k = 0; k < N; ++k) {
      for (int i = 0; i < NU; ++i) {
        if (ws_.first().state_[k][i] == ws_.first().fixed_[k][i] || ws_.first().slot_[k][i] >= 0) continue;
        const int s = ws_.first().nslots_++;
        ws_.first().slot_[k][i] = static_cast<signed char>(s);
        ws_.first().where_[s] = {k, i};
        clear_perturbation();
        add_perturbation(k, i, 1.0);
        // Row s of M_ (the Hessian of J* is symmetric: M_ stores one triangle).
        sweep(qp, [&](int kk, const VecX& dx, const VecU& du, const VecX& dx_next) {
          for (int t = 0; t <= s; ++t) {
            if (ws_.first().where_[t][0] == kk) {
              ws_.first().M_(t, s) = response_dual(qp, kk, ws_.first().where_[t][1], dx, du, dx_next);
            }
          }
        });
        Scalar v0 = dual_value(qp, sol.x[k], sol.u[k], sol.pi[k], k, i) + (ws_.first().fixed_[k][i] ? qp.r[k](i) : Scalar(0));
        for (int t = 0; t < old; ++t) v0 -= ws_.first().M_(s, t) * ws_.first().theta_[t];
        ws_.first().value0_[s] = v0;
      }
    }
    for (int s = 0; s < ws_.first().nslots_; ++s) ws_.first().theta_old_[s] = s < old ? ws_.first().theta_[s] : Scalar(0);
    if (!solve_changes(qp)) return false;
    // The solution for theta: sol plus one sweep for the change of theta.
    clear_perturbation();
    for (int s = 0; s < ws_.first().nslots_; ++s) {
      const Scalar d = ws_.first().theta_[s] - ws_.first().theta_old_[s];
      if (d != Scalar(0)) add_perturbation(ws_.first().where_[s][0], ws_.first().where_[s][1], d);
    }
    if (ws_.first().kmax_ < 0) return true;  // theta unchanged
    sweep(qp, [&](int k, const VecX& dx, const VecU& du, const VecX& dx_next) {
      sol.x[k] += dx;
      sol.u[k] += du;
      sol.pi[k] += response_pi(k, dx_next);
      if (k == N - 1) sol.x[N] += dx_next;
    });
    return sol.x[N].allFinite();
  }

  // theta of every cached control from its equation: prepared-free and now on
  // a bound, u = bound; prepared-fixed and released, multiplier 0; prepared-
  // fixed and now on its other bound, theta known; back in its prepared state,
  // theta 0. Dense LU with partial pivoting of the unknown part (the matrix is
  // symmetric but indefinite).
  bool solve_changes(const Qp& qp) {
    int nu = 0;
    for (int s = 0; s < ws_.first().nslots_; ++s) {
      const int k = ws_.first().where_[s][0], i = ws_.first().where_[s][1];
      const signed char f = ws_.first().fixed_[k][i], side = ws_.first().state_[k][i];
      ws_.first().theta_[s] = Scalar(0);
      if (side == f) continue;
      if (f != 0 && side != 0) ws_.first().theta_[s] = fixed_value(qp, k, i, side) - fixed_value(qp, k, i, f);
      else ws_.first().unknown_[nu++] = s;
    }
    if (nu == 0) return true;
    for (int a = 0; a < nu; ++a) {
      const int s = ws_.first().unknown_[a], k = ws_.first().where_[s][0], i = ws_.first().where_[s][1];
      Scalar target = Scalar(0);  // released: multiplier 0
      if (ws_.first().fixed_[k][i] == 0) target = ws_.first().state_[k][i] < 0 ? qp.lbu[k](i) : qp.ubu[k](i);
      Scalar rhs = target - ws_.first().value0_[s];
      for (int t = 0; t < ws_.first().nslots_; ++t) rhs -= ws_.first().M_(s, t) * ws_.first().theta_[t];
      ws_.first().rhs_[a] = rhs;
      for (int b = 0; b < nu; ++b) ws_.first().lu_(a, b) = ws_.first().M_(s, ws_.first().unknown_[b]);
    }
    for (int j = 0; j < nu; ++j) {
      int piv = j;
      for (int i = j + 1; i < nu; ++i)
        if (std::fabs(ws_.first().lu_(i, j)) > std::fabs(ws_.first().lu_(piv, j))) piv = i;
      if (!(std::fabs(ws_.first().lu_(piv, j)) > Scalar(0))) return false;
      if (piv != j) {
        ws_.first().lu_.row(piv).swap(ws_.first().lu_.row(j));
        std::swap(ws_.first().rhs_[piv], ws_.first().rhs_[j]);
      }
      for (int i = j + 1; i < nu; ++i) {
        const Scalar l = ws_.first().lu_(i, j) / ws_.first().lu_(j, j);
        for (int b = j + 1; b < nu; ++b) ws_.first().lu_(i, b) -= l * ws_.first().lu_(j, b);
        ws_.first().rhs_[i] -= l * ws_.first().rhs_[j];
      }
    }
    for (int a = nu - 1; a >= 0; --a) {
      Scalar v = ws_.first().rhs_[a];
      for (int b = a + 1; b < nu; ++b) v -= ws_.first().lu_(a, b) * ws_.first().rhs_[b];
      ws_.first().rhs_[a] = v / ws_.first().lu_(a, a);
      if (!std::isfinite(ws_.first().rhs_[a])) return false;
    }
    for (int a = 0; a < nu; ++a) ws_.first().theta_[ws_.first().unknown_[a]] = ws_.first().rhs_[a];
    return true;
  }

  // The interior-point solution's active set, factorised, checked, repaired.
  bool polish(const Qp& qp, Solution& sol) {
    use_factorisation();
    for (int k = 0; k < int(Qp::kStateBoundNodes); ++k) {
      if (k == 0 && qp.x0_fixed) continue;
      for (int i = 0; i < NX; ++i)
        if (sol.lam_lbx[k](i) > Scalar(0) || sol.lam_ubx[k](i) > Scalar(0)) {
          const Scalar xl = sol.x[k](i) - qp.lbx[k](i), xu = qp.ubx[k](i) - sol.x[k](i);
          if (sol.lam_lbx[k](i) > xl || sol.lam_ubx[k](i) > xu) return false;  // an active state bound
        }
    }
    for (int k = 0; k < N; ++k) {
      for (int i = 0; i < NU; ++i) {
        const Scalar sl = sol.u[k](i) - qp.lbu[k](i), su = qp.ubu[k](i) - sol.u[k](i);
        signed char f = 0;
        if (sol.lam_lbu[k](i) > sl) f = -1;
        else if (sol.lam_ubu[k](i) > su) f = 1;
        fix(k, i, f);
      }
    }
    ++refactorisations_;
    if (!factorise(qp) || !rollout(qp, sol)) return false;
    const int changed = check_factorised_set(qp, sol);
    return changed == 0 || (changed > 0 && repair(qp, sol, options_.polish_iterations));
  }

  // The prepared factorisation and the repair's workspace.
  struct Factorisation {
    // u_k = K_k x_k + kff_k, pi_k = P_{k+1} x_{k+1} + p_{k+1} (P_[k - 1] is
    // P_k, k >= 1: P()); Lg_ the Cholesky factors of the reduced Hessians
    // R + B'PB (packed: only the repair reads them), LP0_ that of P_0 (only
    // without a fixed x0).
    std::array<MatXX, N> P_;
    std::array<VecX, N + 1> p_;
    std::array<MatUX, N> K_;
    std::array<VecU, N> kff_;
    std::array<PackedLower<NU, Scalar>, N> Lg_;
    MatXX LP0_;
    std::array<std::array<signed char, NU>, N> fixed_{};  // -1 lower, +1 upper, 0 free
    // Workspace of the repair: the affine terms of the perturbation's
    // response (dp_[k] at x_{k+1}), the changes, their perturbation (a theta
    // per column) and the symmetric matrix M_ of their responses (one
    // triangle stored).
    std::array<VecU, N> dkff_;
    std::array<VecX, N> dp_;
    int kmax_ = -1;
    std::array<std::array<signed char, NU>, N> state_{};  // the repair's current set
    std::array<std::array<signed char, NU>, N> slot_{};   // column of M_, -1 none
    std::array<std::array<int, 2>, MaxChanges> where_{};  // (k, i) of each column
    std::array<int, MaxChanges> unknown_{};
    std::array<Scalar, MaxChanges> theta_{}, theta_old_{}, value0_{}, rhs_{}, dtheta_{};
    PackedLower<MaxChanges, Scalar> M_;
    Eigen::Matrix<Scalar, MaxChanges, MaxChanges> lu_;
    int nslots_ = 0;

    MatXX& P(int k) { return P_[static_cast<std::size_t>(k - 1)]; }
    const MatXX& P(int k) const { return P_[static_cast<std::size_t>(k - 1)]; }

    template <class V>
    static void layout(V& v) {
      layout_member<decltype(P_)>(v, "P_ (P_1..P_N)");
      layout_member<decltype(p_)>(v, "p_");
      layout_member<decltype(K_)>(v, "K_");
      layout_member<decltype(kff_)>(v, "kff_");
      layout_member<decltype(Lg_)>(v, "Lg_ (packed lower triangles)");
      layout_member<decltype(LP0_)>(v, "LP0_");
      layout_member<decltype(fixed_)>(v, "fixed_");
      layout_member<decltype(dkff_)>(v, "dkff_");
      layout_member<decltype(dp_)>(v, "dp_");
      layout_group(v, "state_, slot_", 2 * sizeof(state_));
      layout_group(v, "where_, unknown_, theta_, theta_old_, value0_, rhs_, dtheta_",
                   sizeof(where_) + sizeof(unknown_) + 5 * sizeof(theta_));
      layout_member<decltype(M_)>(v, "M_ (packed lower triangle)");
      layout_member<decltype(lu_)>(v, "lu_");
    }
  };
  // The interior-point fallback and the factorisation are never needed at
  // the same time (the fallback starts afresh, from qp alone; the polish
  // factorises anew from its solution), so they share one block of memory.
  struct WorkspaceNames {
    static constexpr const char* kFirst = "as: factorisation and repair (one of two)";
    static constexpr const char* kSecond = "ipm: interior-point fallback (one of two)";
  };
  using Workspace = SharedWorkspace<Factorisation, Fallback, WorkspaceNames>;

  void use_factorisation() { ws_.use_first(); }
  Fallback& use_fallback() {
    Fallback& ipm = ws_.use_second(ipm_options_);
    ipm.options() = ipm_options_;  // a no-op where just constructed with them
    return ipm;
  }

  OcpQpActiveSetOptions options_ = default_active_set_options<Scalar>();
  OcpQpIpmOptions ipm_options_ = default_ipm_options<Scalar>();
  Workspace ws_;
  bool prepared_ = false;
  bool polished_ = false;
  Path path_ = Path::kNone;
  int iterations_ = 0;
  int repairs_ = 0;
  int refactorisations_ = 0;
};

}  // namespace nmpc
