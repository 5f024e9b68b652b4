// Real-time iteration (RTI) solver for a generated multiple-shooting NMPC
// problem: one Gauss-Newton SQP step per sample, split into a preparation phase
// (integration, linearisation, QP construction: everything that does not need
// the new state) and a feedback phase (new state in, QP solve, first control out).
//
// The NLP, with the model, weights and bounds of the generated Model:
//
//   min  1/2 sum_{k<N} |y(x_k,u_k,p,od_k) - yref_k|^2_W + 1/2 |yN(x_N,p,od_N) - yNref|^2_WN
//   s.t. x_0 = x0,  x_{k+1} = F(x_k, u_k, p, od_k)   (the Integrator policy; by default
//        RK4 with Model::kIntegratorSteps per interval)
//        umin <= u_k <= umax,  xmin <= x_k <= xmax (k >= 1)
//
// Units are those of the Model (SI; scaled states in solver units). The solver
// computes in the Model's scalar (ModelScalar, scalar_traits.hpp: float for an
// OCP file with `scalar: float`), its default QP solver too; the Model's
// constants (weights, references, bounds) are rounded to it once.
// The object holds all of its workspace: no heap allocation, no exceptions,
// so it may live in static storage or on the stack. Not thread-safe.
//
// Memory. The linearisation's workspace (the integrator, the outputs and
// their Jacobians) is needed in preparation() only and the QP solution from
// feedback() on, so they share one union (layout() lists both): qp_solution()
// is valid from a feedback() that ran the QP until the next preparation().
#pragma once

#include <Eigen/Core>

#include <array>
#include <cmath>
#include <limits>
#include <type_traits>
#include <utility>

#include "nmpc/memory_layout.hpp"
#include "nmpc/model_traits.hpp"
#include "nmpc/ocp_qp.hpp"
#include "nmpc/ocp_qp_active_set.hpp"
#include "nmpc/rk4.hpp"
#include "nmpc/scalar_traits.hpp"
#include "nmpc/shared_workspace.hpp"
#include "nmpc/status.hpp"

namespace nmpc {

namespace detail {
// QP solvers with a prepare(qp) step (factorisations without x0) get it called
// in the preparation phase.
template <class T, class = void>
struct HasPrepare : std::false_type {};
template <class T>
struct HasPrepare<T, std::void_t<decltype(std::declval<T&>().prepare(std::declval<const typename T::Qp&>()))>>
    : std::true_type {};

// The OCP file's iteration budgets (Model::kQp*) on a QP solver: OcpQpIpm's
// max_iterations, or OcpQpActiveSetRiccati's repair and polish iterations and
// its fallback's max_iterations.
template <class T, class = void>
struct HasRepairOptions : std::false_type {};
template <class T>
struct HasRepairOptions<T, std::void_t<decltype(std::declval<T&>().options().max_repair_iterations)>>
    : std::true_type {};
template <class T, class = void>
struct HasMaxIterations : std::false_type {};
template <class T>
struct HasMaxIterations<T, std::void_t<decltype(std::declval<T&>().options().max_iterations)>> : std::true_type {};
template <class Model, class QpSolver>
void apply_qp_budgets(QpSolver& s) {
  if constexpr (HasRepairOptions<QpSolver>::value) {
    s.options().max_repair_iterations = Model::kQpRepairIterations;
    s.options().polish_iterations = Model::kQpPolishIterations;
    s.fallback_options().max_iterations = Model::kQpMaxIterations;
  } else if constexpr (HasMaxIterations<QpSolver>::value) {
    s.options().max_iterations = Model::kQpMaxIterations;
  }
}

// The tolerance a QP solver converges to (primal_feasible() of a kMaxIterations
// iterate is judged by it): OcpQpIpm's options().tol, or that of the
// interior-point fallback of OcpQpActiveSetRiccati; for other solvers that of
// their scalar's precision (Precision::kFeasibilityTolerance, 1e-9 in double).
template <class T, class = void>
struct HasTol : std::false_type {};
template <class T>
struct HasTol<T, std::void_t<decltype(std::declval<T&>().options().tol)>> : std::true_type {};
template <class T, class = void>
struct HasFallback : std::false_type {};
template <class T>
struct HasFallback<T, std::void_t<decltype(std::declval<T&>().fallback_options().tol)>> : std::true_type {};
template <class QpSolver>
double qp_tolerance(QpSolver& s) {
  if constexpr (HasTol<QpSolver>::value) {
    return s.options().tol;
  } else if constexpr (HasFallback<QpSolver>::value) {
    return s.fallback_options().tol;
  } else {
    return Precision<typename QpSolver::Qp::Scalar>::kFeasibilityTolerance;
  }
}

// Whether the Model bounds a state (a finite kStateMin or kStateMax, from the
// OCP file's state min/max): without, the QP stores no state bounds.
template <class Model>
constexpr bool has_state_bounds() {
  for (int i = 0; i < Model::kNx; ++i) {
    if (Model::kStateMin[i] > -std::numeric_limits<double>::infinity() ||
        Model::kStateMax[i] < std::numeric_limits<double>::infinity()) {
      return true;
    }
  }
  return false;
}

// Model::kConstantOutputJacobians (nmpc-codegen), false for a Model without
// it: whether the Gauss-Newton Hessian blocks are the same at every stage.
template <class Model, class = void>
struct ConstantOutputJacobians : std::false_type {};
template <class Model>
struct ConstantOutputJacobians<Model, std::void_t<decltype(Model::kConstantOutputJacobians)>>
    : std::bool_constant<Model::kConstantOutputJacobians> {};
}  // namespace detail

// QpSolver: OcpQpActiveSetRiccati (default, RtiDefaultQpSolver<Model>; fast when the active set persists)
// or OcpQpIpm, or any class with the same solve()/iterations() interface. Its
// Qp type is the QP the solver builds; by default the stage Hessian is stored
// once where the Model's output Jacobians are constant (OcpQp's SharedHessian),
// and state bounds are stored only where the Model has one (OcpQp's
// StateBounds; a QpSolver with StateBounds may be named for run-time ones).
//
// Integrator: the discretisation x_{k+1} = F(x_k, u_k, p, od_k) and its
// Jacobians, Rk4Integrator (rk4.hpp) by default. Any class with its interface
// may be plugged in without editing the solver:
//   static void simulate(const VecX& x, const VecU& u, const VecP& p, const VecOd& od, VecX& x_next);
//   void integrate(const VecX& x, const VecU& u, const VecP& p, const VecOd& od, VecX& x_next,
//                  MatXX& A, MatXU& B);   // A = dF/dx, B = dF/du
// with the solver's Eigen types (Model's sizes and scalar); layout() optional
// (memory_layout.hpp). No allocation, no exceptions, like the rest of the engine.
template <class Model>
using RtiDefaultQpSolver = OcpQpActiveSetRiccati<Model::kNx, Model::kNu, Model::kN, 16,
                                                 detail::ConstantOutputJacobians<Model>::value,
                                                 detail::has_state_bounds<Model>(), ModelScalar<Model>>;
template <class Model, class QpSolver = RtiDefaultQpSolver<Model>, class Integrator = Rk4Integrator<Model>>
class RtiSolver {
 public:
  using Types = OcpTypes<Model>;
  using Scalar = typename Types::Scalar;
  static constexpr int NX = Types::NX, NU = Types::NU, NP = Types::NP, NOD = Types::NOD;
  static constexpr int NY = Types::NY, NYN = Types::NYN, N = Types::N;
  using VecX = typename Types::VecX;
  using VecU = typename Types::VecU;
  using VecP = typename Types::VecP;
  using VecOd = typename Types::VecOd;
  using VecY = typename Types::VecY;
  using VecYN = typename Types::VecYN;
  using Qp = typename QpSolver::Qp;
  using QpSolution = OcpQpSolution<NX, NU, N, Qp::kStateBounds, Scalar>;
  static_assert(std::is_same_v<typename Qp::Scalar, Scalar>, "the QP solver computes in the Model's scalar");
  // Whether set_state_bounds() may bound a state.
  static constexpr bool kStateBounds = Qp::kStateBounds;
  using QpSolverType = QpSolver;
  using IntegratorType = Integrator;
  static_assert(!Qp::kSharedHessian || detail::ConstantOutputJacobians<Model>::value,
                "a QP with one stage Hessian needs a Model with constant output Jacobians");

  // The QP solver starts with the Model's iteration budgets (the OCP file's
  // `qp` section) where it has such options.
  RtiSolver() {
    detail::apply_qp_budgets<Model>(qp_solver_);
    reset();
  }

  // Back to the state after construction: config defaults for references,
  // parameters, online data and bounds; zero state trajectory; controls at the
  // stage reference's control part where the output is a control, else 0, clipped
  // to the bounds.
  void reset() {
    for (int i = 0; i < NY; ++i) W_(i) = Model::kStageWeight[i];
    for (int i = 0; i < NYN; ++i) WN_(i) = Model::kTerminalWeight[i];
    for (int k = 0; k < N; ++k) {
      for (int i = 0; i < NY; ++i) yref_[k](i) = Model::kStageReference[i];
    }
    for (int i = 0; i < NYN; ++i) yrefN_(i) = Model::kTerminalReference[i];
    for (int i = 0; i < NP; ++i) p_(i) = Model::kParameterDefault[i];
    for (int k = 0; k <= N; ++k) {
      for (int i = 0; i < NOD; ++i) od_[k](i) = Model::kOnlineDataDefault[i];
    }
    for (int i = 0; i < NU; ++i) {
      lbu_(i) = Model::kControlMin[i];
      ubu_(i) = Model::kControlMax[i];
    }
    for (int i = 0; i < NX; ++i) {
      lbx_(i) = Model::kStateMin[i];
      ubx_(i) = Model::kStateMax[i];
    }
    for (auto& x : X_) x.setZero();
    for (auto& u : U_) u = lbu_.cwiseMax(VecU::Zero()).cwiseMin(ubu_);
    qp_.clear();
    qp_.x0_fixed = true;
    use_solution().setZero();
    prepared_ = false;
    status_ = SolverStatus::kSuccess;
    objective_ = 0.0;
    step_norm_ = 0.0;
  }

  // --- Inputs. Each returns kInvalidInput (and changes nothing) for a NaN or
  // infinite value or an index out of range.

  // Stage reference yref_k (NY values), k in [0, N).
  SolverStatus set_reference(int k, const VecY& yref) {
    if (k < 0 || k >= N || !yref.allFinite()) return SolverStatus::kInvalidInput;
    yref_[k] = yref;
    return SolverStatus::kSuccess;
  }
  // The same stage reference on every stage.
  SolverStatus set_reference(const VecY& yref) {
    if (!yref.allFinite()) return SolverStatus::kInvalidInput;
    for (auto& y : yref_) y = yref;
    return SolverStatus::kSuccess;
  }
  SolverStatus set_terminal_reference(const VecYN& yref) {
    if (!yref.allFinite()) return SolverStatus::kInvalidInput;
    yrefN_ = yref;
    return SolverStatus::kSuccess;
  }
  // Online data of node k in [0, N].
  SolverStatus set_online_data(int k, const VecOd& od) {
    if (k < 0 || k > N || !od.allFinite()) return SolverStatus::kInvalidInput;
    od_[k] = od;
    return SolverStatus::kSuccess;
  }
  // The same online data on every node.
  SolverStatus set_online_data(const VecOd& od) {
    if (!od.allFinite()) return SolverStatus::kInvalidInput;
    for (auto& o : od_) o = od;
    return SolverStatus::kSuccess;
  }
  SolverStatus set_parameters(const VecP& p) {
    if (!p.allFinite()) return SolverStatus::kInvalidInput;
    p_ = p;
    return SolverStatus::kSuccess;
  }
  // Bounds on every u_k; +-infinity for none. Requires lb <= ub.
  SolverStatus set_control_bounds(const VecU& lb, const VecU& ub) {
    return assign_bounds(lb, ub, lbu_, ubu_);
  }
  // Bounds on every x_k, k >= 1; +-infinity for none. Requires lb <= ub.
  // Without kStateBounds (a Model with no state min/max and the default
  // QpSolver) only +-infinity is accepted, anything else is kInvalidInput.
  SolverStatus set_state_bounds(const VecX& lb, const VecX& ub) {
    if constexpr (!kStateBounds) {
      constexpr Scalar inf = std::numeric_limits<Scalar>::infinity();
      if (!(lb.array() == -inf).all() || !(ub.array() == inf).all()) return SolverStatus::kInvalidInput;
    }
    return assign_bounds(lb, ub, lbx_, ubx_);
  }
  // Initial guess of node k (state in [0, N], control in [0, N)).
  SolverStatus set_state_guess(int k, const VecX& x) {
    if (k < 0 || k > N || !x.allFinite()) return SolverStatus::kInvalidInput;
    X_[k] = x;
    prepared_ = false;
    return SolverStatus::kSuccess;
  }
  SolverStatus set_control_guess(int k, const VecU& u) {
    if (k < 0 || k >= N || !u.allFinite()) return SolverStatus::kInvalidInput;
    U_[k] = u;
    prepared_ = false;
    return SolverStatus::kSuccess;
  }
  // Initial guess from a state: every node at x (a vehicle at rest), the
  // controls unchanged.
  SolverStatus initialize_state(const VecX& x) {
    if (!x.allFinite()) return SolverStatus::kInvalidInput;
    for (auto& xk : X_) xk = x;
    prepared_ = false;
    return SolverStatus::kSuccess;
  }

  // --- The RTI step.

  // Linearises at the current guess and builds the QP. Uses the references,
  // online data, parameters and bounds set so far.
  SolverStatus preparation() {
    prepared_ = false;
    objective_ = 0.0;
    // The workspace is in the object, not on the stack: this frame and the
    // integrator's would otherwise set the peak stack of an RTI step.
    Linearisation& w = use_linearisation();
    for (int k = 0; k < N; ++k) {
      w.integrator.integrate(X_[k], U_[k], p_, od_[k], w.x_next, qp_.A[k], qp_.B[k]);
      qp_.b[k] = w.x_next - X_[k + 1];
      Model::stage_output(X_[k].data(), U_[k].data(), p_.data(), od_[k].data(), w.y.data(), w.Jx.data(),
                          w.Ju.data());
      w.residual = w.y - yref_[k];
      w.Wr = W_.cwiseProduct(w.residual);
      objective_ += Scalar(0.5) * w.residual.dot(w.Wr);
      // Gauss-Newton blocks, once where the QP stores one for all stages.
      // lazyProduct: Eigen would route these small fixed sizes through its
      // general (GEMM) kernel.
      if (!Qp::kSharedHessian || k == 0) {
        w.WJx = W_.asDiagonal() * w.Jx;
        w.WJu = W_.asDiagonal() * w.Ju;
        qp_.Q[k] = w.Jx.transpose().lazyProduct(w.WJx);
        qp_.S[k] = w.Ju.transpose().lazyProduct(w.WJx);
        qp_.R[k] = w.Ju.transpose().lazyProduct(w.WJu);
      }
      qp_.q[k].noalias() = w.Jx.transpose() * w.Wr;
      qp_.r[k].noalias() = w.Ju.transpose() * w.Wr;
      qp_.lbu[k] = lbu_ - U_[k];
      qp_.ubu[k] = ubu_ - U_[k];
      if constexpr (kStateBounds) {
        qp_.lbx[k] = lbx_ - X_[k];
        qp_.ubx[k] = ubx_ - X_[k];
      }
    }
    Model::terminal_output(X_[N].data(), p_.data(), od_[N].data(), w.yN.data(), w.JNx.data());
    w.residualN = w.yN - yrefN_;
    w.WrN = WN_.cwiseProduct(w.residualN);
    objective_ += Scalar(0.5) * w.residualN.dot(w.WrN);
    w.WJNx = WN_.asDiagonal() * w.JNx;
    qp_.Q[N] = w.JNx.transpose().lazyProduct(w.WJNx);
    qp_.q[N].noalias() = w.JNx.transpose() * w.WrN;
    if constexpr (kStateBounds) {
      qp_.lbx[N] = lbx_ - X_[N];
      qp_.ubx[N] = ubx_ - X_[N];
    }
    if (!std::isfinite(objective_) || !linearisation_finite()) {
      status_ = SolverStatus::kNumericalError;
      return status_;
    }
    if constexpr (detail::HasPrepare<QpSolver>::value) qp_solver_.prepare(qp_);
    prepared_ = true;
    status_ = SolverStatus::kSuccess;
    return status_;
  }

  // Solves the QP for the measured state x0 and applies the full step.
  // The first control is u(0) afterwards. A QP stopped at its iteration limit
  // is applied (kQpMaxIterations) only if its iterate is primal feasible within
  // the QP's tolerance (primal_feasible(), ocp_qp.hpp), else kQpFailure and
  // nothing applied. Every outcome, a rejected x0 (kInvalidInput) and a missing
  // preparation (kNotPrepared) included, becomes status(); after either of
  // those two the preparation still stands.
  SolverStatus feedback(const VecX& x0) {
    if (!x0.allFinite()) return status_ = SolverStatus::kInvalidInput;
    if (!prepared_) return status_ = SolverStatus::kNotPrepared;
    qp_.x0 = x0 - X_[0];
    QpSolution& sol = use_solution();
    const QpStatus qs = qp_solver_.solve(qp_, sol);
    if (qs == QpStatus::kNumericalError || qs == QpStatus::kInfeasible ||
        (qs == QpStatus::kMaxIterations && !primal_feasible(qp_, sol, detail::qp_tolerance(qp_solver_)))) {
      status_ = SolverStatus::kQpFailure;
      return status_;
    }
    step_norm_ = 0.0;
    for (int k = 0; k <= N; ++k) {
      X_[k] += sol.x[k];
      step_norm_ = std::max(step_norm_, sol.x[k].template lpNorm<Eigen::Infinity>());
    }
    for (int k = 0; k < N; ++k) {
      U_[k] += sol.u[k];
      step_norm_ = std::max(step_norm_, sol.u[k].template lpNorm<Eigen::Infinity>());
    }
    X_[0] = x0;
    prepared_ = false;
    status_ = qs == QpStatus::kSuccess ? SolverStatus::kSuccess : SolverStatus::kQpMaxIterations;
    return status_;
  }

  // Moves the trajectory one interval ahead as the next initial guess; the new
  // last node is the model's prediction from the old one with the last control,
  // or a copy of the old one where the prediction is not finite (finite but
  // extreme parameters or online data): a NaN in the guess would stay there
  // through every later shift, and the getters would hand it out (found by
  // tests/fuzz/fuzz_l_nmpc_c_api). The next preparation() then reports the
  // model's overflow as kNumericalError.
  void shift() {
    for (int k = 0; k < N; ++k) X_[k] = X_[k + 1];
    for (int k = 0; k + 1 < N; ++k) U_[k] = U_[k + 1];
    VecX x_next;
    Integrator::simulate(X_[N - 1], U_[N - 1], p_, od_[N], x_next);
    X_[N] = x_next.allFinite() ? x_next : X_[N - 1];
    prepared_ = false;
  }

  // --- Outputs (const: reading never changes the solver).
  const VecX& x(int k) const { return X_[k]; }  // k in [0, N]
  const VecU& u(int k) const { return U_[k]; }  // k in [0, N)
  // The outcome of the last preparation() or feedback(), rejected calls
  // included (the setters report through their return value only).
  SolverStatus status() const { return status_; }
  // The cost at the last linearisation point (computed by preparation()).
  Scalar objective() const { return objective_; }
  // Infinity norm of the last applied step (for iterating to convergence).
  Scalar step_norm() const { return step_norm_; }
  int qp_iterations() const { return qp_solver_.iterations(); }
  const VecY& reference(int k) const { return yref_[k]; }
  const VecYN& terminal_reference() const { return yrefN_; }
  const VecOd& online_data(int k) const { return od_[k]; }
  const VecP& parameters() const { return p_; }
  const VecU& control_lower_bound() const { return lbu_; }
  const VecU& control_upper_bound() const { return ubu_; }
  const VecX& state_lower_bound() const { return lbx_; }
  const VecX& state_upper_bound() const { return ubx_; }
  bool prepared() const { return prepared_; }
  QpSolver& qp_solver() { return qp_solver_; }
  // The last QP (x0 included after feedback()) and its solution (the step),
  // valid from a feedback() that ran the QP (kSuccess, kQpMaxIterations,
  // kQpFailure) until the next preparation() (the two share memory). No QP
  // solve starts from the previous one's solution.
  const Qp& qp() const { return qp_; }
  const QpSolution& qp_solution() const { return ws_.first(); }

  // Bytes per data member (memory_layout.hpp).
  template <class V>
  static void layout(V& v) {
    layout_member<decltype(X_)>(v, "X_");
    layout_member<decltype(U_)>(v, "U_");
    layout_member<decltype(yref_)>(v, "yref_");
    layout_member<decltype(yrefN_)>(v, "yrefN_");
    layout_member<decltype(od_)>(v, "od_");
    layout_member<decltype(p_)>(v, "p_");
    layout_group(v, "lbu_, ubu_, lbx_, ubx_", 2 * sizeof(lbu_) + 2 * sizeof(lbx_));
    layout_group(v, "W_, WN_", sizeof(W_) + sizeof(WN_));
    layout_member<decltype(qp_)>(v, "qp_");
    layout_member<Workspace>(v, "ws_");
    layout_member<decltype(qp_solver_)>(v, "qp_solver_");
  }

 private:
  // The linearisation's workspace (preparation() only).
  struct Linearisation {
    // The generated output Jacobians write their structural non-zeros only.
    Linearisation() {
      Jx.setZero();
      Ju.setZero();
      JNx.setZero();
    }
    Integrator integrator;
    VecX x_next;
    VecY y, residual, Wr;
    VecYN yN, residualN, WrN;
    typename Types::MatYX Jx, WJx;
    typename Types::MatYU Ju, WJu;
    typename Types::MatYNX JNx, WJNx;

    template <class V>
    static void layout(V& v) {
      layout_member<decltype(integrator)>(v, "integrator");
      layout_group(v, "x_next, y, residual, Wr, yN, residualN, WrN", sizeof(x_next) + 3 * sizeof(y) + 3 * sizeof(yN));
      layout_group(v, "Jx, WJx, Ju, WJu, JNx, WJNx", 2 * (sizeof(Jx) + sizeof(Ju) + sizeof(JNx)));
    }
  };
  // The linearisation's workspace and the QP solution are never needed at
  // once (the QP solvers write the whole solution, from the QP alone), so
  // they share one block of memory.
  struct WorkspaceNames {
    static constexpr const char* kFirst = "sol: the QP solution (one of two)";
    static constexpr const char* kSecond = "lin: linearisation workspace (one of two)";
  };
  using Workspace = SharedWorkspace<QpSolution, Linearisation, WorkspaceNames>;

  Linearisation& use_linearisation() { return ws_.use_second(); }
  // Not zeroed: the QP solve overwrites it (reset() zeroes it for the getter).
  QpSolution& use_solution() { return ws_.use_first(typename QpSolution::Uninitialized{}); }

  bool linearisation_finite() const {
    for (int k = 0; k < N; ++k) {
      if (!qp_.A[k].allFinite() || !qp_.B[k].allFinite() || !qp_.b[k].allFinite() ||
          !qp_.q[k].allFinite() || !qp_.r[k].allFinite()) {
        return false;
      }
    }
    return qp_.q[N].allFinite() && qp_.Q[N].allFinite();
  }

  // Trajectory (linearisation point) and inputs.
  std::array<VecX, N + 1> X_;
  std::array<VecU, N> U_;
  std::array<VecY, N> yref_;
  VecYN yrefN_;
  std::array<VecOd, N + 1> od_;
  VecP p_;
  VecU lbu_, ubu_;
  VecX lbx_, ubx_;
  VecY W_;
  VecYN WN_;

  // Workspace.
  Qp qp_;
  Workspace ws_;
  QpSolver qp_solver_;

  bool prepared_ = false;
  SolverStatus status_ = SolverStatus::kSuccess;
  Scalar objective_ = 0;
  Scalar step_norm_ = 0;
};

}  // namespace nmpc
