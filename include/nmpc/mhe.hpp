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
// outputs y(x, u) and yN(x) are any functions of the OCP file (its `cost`
// section, with generated Jacobians; config/README.md): the sensors' model. The
// measured controls u_k are decision variables: their measurement is part of
// z_k. The window grows from one node at start-up to N intervals and then moves
// by one interval per sample; the arrival cost sits on its first node.
//
// MheSolver<Model> runs the estimator: push_measurement(), preparation(),
// feedback(), estimates in solver and SI units. The QP of one Gauss-Newton
// step is an MheQp<NX, NU, N> (an OcpQp whose stage "controls" are [u_k; w_k],
// B_k = [dF/du, I], stored by its non-trivial blocks) whose first node is
// free with the arrival cost in Q_0, q_0; OcpQpForwardRiccati (ocp_qp_forward_riccati.hpp) solves it,
// factorised in preparation() so that feedback() costs a few matrix-vector
// products per stage.
//
// It holds all of its workspace: no heap, no exceptions, no RTTI; it may live
// in static storage. Not thread-safe.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <utility>

#include "nmpc/dense_kernels.hpp"
#include "nmpc/memory_layout.hpp"
#include "nmpc/model_traits.hpp"
#include "nmpc/ocp_qp.hpp"
#include "nmpc/ocp_qp_forward_riccati.hpp"
#include "nmpc/rk4.hpp"
#include "nmpc/shared_workspace.hpp"
#include "nmpc/status.hpp"

namespace nmpc {

// How the arrival cost moves with the window.
enum class MheArrival {
  // The paper's: fixed weights PL = diag(Model::kArrivalWeight), prior = the
  // previous window's estimate of its second node.
  kFixedWeights,
  // Filter update: the prior and its (full) weight are the cost of the first
  // node and stage seen from the second node, linearised (OcpQpForwardRiccati's
  // first_prediction_*), i.e. the information-form EKF update of the arrival cost.
  kFilter,
};

// The estimator. Model: a class from nmpc-codegen with kind estimator. Its
// outputs are general least-squares functions (the sensor model): kNy stage
// outputs y(x_k, u_k) = [the sensors' (kNyN); the measured controls' (kNu)] and
// kNyN terminal outputs yN(x_n), the sensors' at the newest node, where no
// control of the window acts (for sensors that depend on the state only, the
// same functions as the first kNyN stage outputs). Every control must enter
// some stage output (a measured control: the QP's control block is then
// positive definite). The estimated parameters are the last
// kNumParameterStates states (zero dynamics). No parameters or online data
// (kNp = kNod = 0).
// The shipped NMHE (config/nmhe.yaml): kNx = 18 (12 states, KF/KF0, Ktau/Ktau0,
// 4 disturbances), kNu = 4, the 12 states and the 4 controls measured (kNy =
// 16); config/nmhe_reduced_sensors.yaml measures position, attitude, body
// rates and the controls only (kNy = 13), no velocity.
//
// Gauss-Newton. With the output Jacobians Jx, Ju at the linearisation point
// and the residual res = y - z, each stage's QP cost is
//   Q_k = Jx'VJx, S_k = Ju'VJx, R_k = Ju'VJu (+ the noise block), q_k = Jx'V res,
//   r_k = Ju'V res,
// and the newest node's QN = JNx'VN JNx, qN = JNx'VN res_N. The products run
// over the generated sparsity patterns (kYxRows/Cols, ...), row by row: one
// output contributes the products of its own non-zeros only (for a sensor
// that measures one state, one diagonal entry of Q_k). Not the controllers'
// dense J'WJ (rti.hpp): at 18 states and 16 outputs that is ~6000 multiply-adds
// per stage, ~180 000 per window, where the shipped NMHE's patterns need 16.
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
// A measurement z (kNy values, SI, the Model's output order) holds the sensor
// outputs at the sample time t_j (the newest node's terminal output; once the
// window has moved on, the first kNyN outputs of that node's stage) and the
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
// accepted measurements. The default measurement bounds are
// Model::kMeasurementMin/Max: the bounds of the state or control an entry of z
// is (an output that is a variable itself), none for other outputs.
//
// Arrival cost. It is on the window's first node's state and does not depend
// on the outputs: the fixed weights PL = diag(kArrivalWeight), or the filter
// update, which carries the information of the first node's measurement and
// noise (Q_0, S_0, R_0 from its outputs, whatever they are) to the second. A
// state no sensor sees (a velocity without a velocity sensor) is then known
// through the dynamics that link it to the measured ones.
//
// Units: the solver works in solver units (SI / Model::kStateScale); state(),
// x(k), bounds and the arrival prior are in solver units, state_si() and
// parameters_si() in SI. Measurements are SI (the outputs are).
//
// Integrator: the discretisation x_{k+1} = F(x_k, u_k) and its Jacobians, a
// policy like RtiSolver's (rti.hpp; Rk4Integrator by default, or any class
// with its simulate()/integrate() interface).
template <class Model, class Integrator = Rk4Integrator<Model>>
class MheSolver {
 public:
  using Types = OcpTypes<Model, double>;  // the estimator computes in double
  static constexpr int NX = Types::NX, NU = Types::NU, NY = Types::NY, NYN = Types::NYN, N = Types::N;
  static constexpr int NPAR = Model::kNumParameterStates;  // estimated parameters: the last NPAR states

  static_assert(Model::kIsEstimator, "MheSolver needs a model of kind estimator");
  static_assert(Model::kNp == 0 && Model::kNod == 0, "MheSolver: parameters belong in the state");
  static_assert(NY == NYN + NU, "MheSolver: stage outputs must be [the sensors' (kNyN); the measured controls']");
  static_assert(NPAR >= 0 && NPAR <= NX, "MheSolver: kNumParameterStates out of range");

  using VecX = typename Types::VecX;
  using VecU = typename Types::VecU;
  using VecY = typename Types::VecY;
  using VecYN = typename Types::VecYN;
  using VecPar = Eigen::Matrix<double, NPAR, 1>;
  using MatXX = typename Types::MatXX;
  // The parameter states' dynamics (identity) are implicit in the QP.
  static constexpr int NXD = NX - NPAR;

 private:
  // The non-zeros of a generated Jacobian pattern (column-major rows/cols)
  // grouped by output row: the columns of row i are col[start[i] .. start[i+1]).
  template <int Rows, int Nnz>
  struct RowPattern {
    std::array<int, Rows + 1> start{};
    std::array<int, (Nnz > 0 ? Nnz : 1)> col{};
    // Whether each output depends on one variable at most (then J'VJ is diagonal).
    constexpr bool one_per_row() const {
      for (int i = 0; i < Rows; ++i)
        if (start[i + 1] - start[i] > 1) return false;
      return true;
    }
  };
  template <int Rows, int Nnz, class Index>
  static constexpr RowPattern<Rows, Nnz> row_pattern(const Index& rows, const Index& cols) {
    RowPattern<Rows, Nnz> p{};
    for (int e = 0; e < Nnz; ++e) ++p.start[rows[e] + 1];
    for (int i = 0; i < Rows; ++i) p.start[i + 1] += p.start[i];
    std::array<int, Rows + 1> next = p.start;
    for (int e = 0; e < Nnz; ++e) p.col[next[rows[e]]++] = cols[e];  // columns ascending within a row
    return p;
  }
  static constexpr auto kYx = row_pattern<NY, Model::kYxNnz>(Model::kYxRows, Model::kYxCols);
  static constexpr auto kYu = row_pattern<NY, Model::kYuNnz>(Model::kYuRows, Model::kYuCols);
  static constexpr auto kYNx = row_pattern<NYN, Model::kYNxNnz>(Model::kYNxRows, Model::kYNxCols);
  // Whether some output depends on both states and controls (S_k != 0).
  static constexpr bool has_cross_terms() {
    for (int i = 0; i < NY; ++i)
      if (kYx.start[i + 1] > kYx.start[i] && kYu.start[i + 1] > kYu.start[i]) return true;
    return false;
  }
  // The first state with a min or max in the Model (NX if none): the states
  // from it on may be bounded (set_state_bounds()).
  // The column profile of A_k's first NXD rows: the transitive closure of
  // the generated f_x pattern (rk4.hpp's SensitivityPattern; any Runge-Kutta
  // or explicit Euler integrator's sensitivities stay inside it).
  static constexpr std::array<int, NX> a_column_heights() {
    const auto p = SensitivityPattern<Model, NX>::closure(true, std::array<std::uint16_t, 0>{}, std::array<std::uint16_t, 0>{});
    std::array<int, NX> h{};
    for (int j = 0; j < NX; ++j)
      for (int i = 0; i < NXD; ++i)
        if (p[static_cast<std::size_t>(i * NX + j)]) h[j] = i + 1;
    return h;
  }
  // As a type (MheQpColumnProfile<h...>), the same for every Model with
  // the same f_x pattern.
  template <std::size_t... J>
  static MheQpColumnProfile<a_column_heights()[J]...> a_profile(std::index_sequence<J...>);
  using AProfile = decltype(a_profile(std::make_index_sequence<NX>{}));
  static constexpr int first_bounded_state() {
    constexpr double inf = std::numeric_limits<double>::infinity();
    for (int i = 0; i < NX; ++i)
      if (Model::kStateMin[i] > -inf || Model::kStateMax[i] < inf) return i;
    return NX;
  }

 public:
  // The QP's structure from the generated output patterns: Q_k = Jx'VJx of
  // nodes 1..N (QN = JNx'VN JNx of the newest) is diagonal when every stage
  // and terminal output depends on one state at most (the NMHE's sensors
  // each measure one state; the shipped pendulum's accelerometer does not),
  // and Su_k is stored only if some output depends on both states and controls.
  // The noise weight is every stage's (kProcessNoiseWeight): stored once.
  // Only the states from the Model's first bounded one on may be bounded (the
  // NMHE's 6 parameter states; in generator order the parameters come last).
  // A_k is stored by the column profile of f_x's closure.
  using QpStructure = MheQpStructure<kYx.one_per_row() && kYNx.one_per_row(), has_cross_terms(), true,
                                     NX - first_bounded_state(), AProfile>;
  // The active set holds up to 62 bounded components and as many active
  // bounds as fit in the storage it shares with the interior point (0).
  using QpSolver = OcpQpForwardRiccati<NX, NU, N, 2 * (N + 1), NXD, QpStructure, 0>;
  using Qp = typename QpSolver::Qp;
  using QpSolution = typename QpSolver::Solution;
  static constexpr int kFirstBoundedState = Qp::kBoundFirst;

  // Whether preparation() moves the window on by one sample (the default) or
  // linearises the same window again at the current estimate (a further
  // Gauss-Newton iteration on the same measurements).
  enum class Window { kAdvance, kKeep };

  // The QP solver starts with the Model's iteration budgets (the OCP file's
  // `qp` section): active-set iterations, then the interior point's, then its
  // polish's.
  MheSolver() {
    qp_solver_.max_active_set_iterations() = Model::kQpRepairIterations;
    qp_solver_.fallback_options().max_iterations = Model::kQpMaxIterations;
    qp_solver_.max_polish_iterations() = Model::kQpPolishIterations;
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
    for (int i = 0; i < NY; ++i) {
      zmin_(i) = Model::kMeasurementMin[i];
      zmax_(i) = Model::kMeasurementMax[i];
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
    JNx_.setZero();
    clear_qp();
    use_solution().setZero();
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
  // preparation() on. Only the states from kFirstBoundedState on may be
  // bounded (those from the Model's first state with a min or max: a
  // compile-time property, as RtiSolver's kStateBounds); a finite bound
  // before it is kInvalidInput.
  SolverStatus set_state_bounds(const VecX& lb, const VecX& ub) {
    constexpr int b0 = kFirstBoundedState;
    if (!(lb.template head<b0>().array() == -std::numeric_limits<double>::infinity()).all() ||
        !(ub.template head<b0>().array() == std::numeric_limits<double>::infinity()).all())
      return SolverStatus::kInvalidInput;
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
  // (primal_feasible(), ocp_qp.hpp), else kQpFailure and nothing applied;
  // kNumericalError, nothing applied, if the step would overflow the window.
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
    QpSolution& sol_ = use_solution();
    const QpStatus qs = qp_solver_.solve(qp_, sol_);
    prepared_ = false;
    if (qs == QpStatus::kNumericalError || qs == QpStatus::kInfeasible ||
        (qs == QpStatus::kMaxIterations && !primal_feasible(qp_, sol_, qp_solver_.fallback_options().tol))) {
      status_ = SolverStatus::kQpFailure;
      return status_;
    }
    // The QP's step is finite, but x + dx can still overflow where a state has
    // no bound (extreme but finite data): nothing applied then.
    for (int k = 0; k <= n_; ++k) {
      if (!(X_[k] + sol_.x[k]).allFinite()) return status_ = SolverStatus::kNumericalError;
    }
    for (int k = 0; k < n_; ++k) {
      if (!(U_[k] + sol_.u[k].template head<NU>()).allFinite()) return status_ = SolverStatus::kNumericalError;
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
    Integrator::simulate(X_[k], U_[k], kNoP, kNoOd, next);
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
    typename Types::MatYX yx = Types::MatYX::Zero();
    typename Types::MatYU yu = Types::MatYU::Zero();
    for (int k = 0; k < m; ++k) {
      Model::stage_output(X_[k].data(), U_[k].data(), nullptr, nullptr, y.data(), yx.data(), yu.data());
      const VecY r = y - stage_measurement(k);
      f += 0.5 * r.dot(V_.cwiseProduct(r));
      const VecX wk = w(k);
      f += 0.5 * wk.dot(Wp_.cwiseProduct(wk));
    }
    VecYN yN;
    typename Types::MatYNX ynx = Types::MatYNX::Zero();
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
    layout_group(v, "newest stage's and node's linearisation",
                 sizeof(arrival_q_) + sizeof(y_last_) + sizeof(yN_) + sizeof(Jx_last_) + sizeof(Ju_last_) +
                     sizeof(JNx_));
    layout_member<decltype(qp_)>(v, "qp_");
    layout_member<decltype(ws_)>(v, "ws_");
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
  using VecP = typename Types::VecP;
  using VecOd = typename Types::VecOd;
  inline static const VecP kNoP = VecP::Zero();
  inline static const VecOd kNoOd = VecOd::Zero();

  // Every control enters a stage output: R_k = Ju'VJu can be positive definite.
  static constexpr bool every_control_measured() {
    for (int j = 0; j < NU; ++j) {
      bool seen = false;
      for (int e = 0; e < Model::kYuNnz; ++e) seen = seen || Model::kYuCols[e] == j;
      if (!seen) return false;
    }
    return true;
  }
  static_assert(every_control_measured(), "MheSolver: every control must be measured (enter a stage output)");
  // The parameter states have zero dynamics: no entry of f_x or f_u in their rows.
  static constexpr bool parameters_are_constant() {
    for (int e = 0; e < Model::kFxNnz; ++e)
      if (Model::kFxRows[e] >= NXD) return false;
    for (int e = 0; e < Model::kFuNnz; ++e)
      if (Model::kFuRows[e] >= NXD) return false;
    return true;
  }
  static_assert(parameters_are_constant(), "MheSolver: the last kNumParameterStates states must have zero dynamics");

  static MatXX diagonal_arrival_weight() {
    MatXX P = MatXX::Zero();
    for (int i = 0; i < NX; ++i) P(i, i) = Model::kArrivalWeight[i];
    return P;
  }


  // QP data that never changes: the process noise weight diag(W) (its
  // identity columns in B are implicit in MheQp). Stages beyond the window
  // are neutral.
  void clear_qp() {
    qp_.clear();
    qp_.W[0] = Wp_;
    for (int k = 0; k < N; ++k) neutral_stage(k);
  }
  // A stage after the newest node: x_{k+1} = x_k + w_k at no cost, so it
  // follows the newest node and leaves the solution of the window unchanged.
  void neutral_stage(int k) {
    qp_.set_A(k, MatXX::Identity());
    qp_.Bu[k].setZero();
    qp_.b[k].setZero();
    qp_.clear_Q(k + 1);
    qp_.q[k + 1].setZero();
    if constexpr (Qp::kCrossTerms) qp_.Su[k].setZero();
    qp_.Ru[k].setIdentity();
    qp_.ru[k].setZero();
    qp_.rw[k].setZero();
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
    VecX next;
    Integrator::simulate(X_[n_ - 1], U_[n_ - 1], kNoP, kNoOd, next);
    X_[n_] = next.allFinite() ? next : X_[n_ - 1];
    zy_[n_].setZero();
    newest_measured_ = false;
  }

  // Gauss-Newton QP of the window at (X_, U_), except the gradients that the
  // newest measurement changes (q[n-1], r[n-1], q[n]: newest_gradients()).
  bool linearise() {
    const int n = n_;
    bool finite = true;
    Linearisation& lin = use_linearisation();
    auto& x_next = lin.x_next;
    auto& y = lin.y;
    auto& Jx = lin.Jx;
    auto& Ju = lin.Ju;
    for (int k = 0; k < n; ++k) {
      lin.integrator.integrate(X_[k], U_[k], kNoP, kNoOd, x_next, lin.A, lin.Bu);
      qp_.set_A(k, lin.A);
      qp_.Bu[k] = lin.Bu.template topRows<NXD>();
      qp_.b[k].setZero();
      // The noise w_k = x_{k+1} - F(x_k, u_k) is linearised where it is
      // consistent, so b_k = 0 and its gradient W w_k sits in rw_k.
      qp_.rw[k] = Wp_.cwiseProduct(X_[k + 1] - x_next);
      Model::stage_output(X_[k].data(), U_[k].data(), nullptr, nullptr, y.data(), Jx.data(), Ju.data());
      stage_hessian(k, Jx, Ju);
      if (k + 1 < n) {
        const VecY res = y - stage_measurement(k);
        stage_gradients(k, Jx, Ju, res);
      } else {
        y_last_ = y;
        Jx_last_ = Jx;
        Ju_last_ = Ju;
      }
      finite = finite && qp_.A_finite(k) && qp_.Bu[k].allFinite() && x_next.allFinite() && y.allFinite();
    }
    Model::terminal_output(X_[n].data(), nullptr, nullptr, yN_.data(), JNx_.data());
    node_hessian<NYN>(n, kYNx, JNx_, VN_);
    // Arrival cost on node 0.
    qp_.Q[0] += PL_;
    arrival_q_.noalias() = PL_ * (X_[0] - xbar_);
    if (n >= 2) qp_.q[0] += arrival_q_;
    for (int k = 0; k <= n; ++k) {
      qp_.lbx[k] = (lbx_ - X_[k]).template tail<Qp::NB>();
      qp_.ubx[k] = (ubx_ - X_[k]).template tail<Qp::NB>();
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
    add_gradient<NYN>(kYNx, JNx_, VN_, VecYN(yN_ - zy_[n]), qp_.q[n]);
    if (n == 0) qp_.q[0] += arrival_q_;
  }

  // out += J'diag(v)J over the row pattern p of J (the Gauss-Newton block of
  // the outputs J is the Jacobian of): each row adds the products of its own
  // non-zeros. Written as J(i,a) J(i,b) v(i) so that one non-zero per row
  // gives exactly the product J(i,a)^2 v(i).
  template <int Rows, class Pattern, class J, class W, class Out>
  static void add_gauss_newton(const Pattern& p, const J& jac, const W& v, Out& out) {
    for (int i = 0; i < Rows; ++i) {
      for (int e = p.start[i]; e < p.start[i + 1]; ++e) {
        const int a = p.col[e];
        const double jv = jac(i, a);
        for (int f = p.start[i]; f < p.start[i + 1]; ++f) out(a, p.col[f]) += jv * jac(i, p.col[f]) * v(i);
      }
    }
  }
  // Q_k = J'diag(v)J of node k's outputs (J with pattern p): into Q_k's
  // diagonal when the QP stores it so (every row of p has one non-zero at
  // most, so add_gauss_newton writes entries (a, a) only), else into the
  // dense Q_k.
  template <int Rows, class Pattern, class J, class W>
  void node_hessian(int k, const Pattern& p, const J& jac, const W& v) {
    if constexpr (Qp::kDiagonalQ) {
      if (k > 0) {
        struct Diagonal {
          VecX& d;
          double& operator()(int a, int) { return d(a); }
        } out{qp_.Q_diagonal(k)};
        out.d.setZero();
        add_gauss_newton<Rows>(p, jac, v, out);
        return;
      }
    }
    qp_.Q[k].setZero();
    add_gauss_newton<Rows>(p, jac, v, qp_.Q[k]);
  }
  // out += Jl'diag(v)Jr over the row patterns pl, pr (the cross block S = Ju'VJx).
  template <int Rows, class PL, class PR, class JL, class JR, class W, class Out>
  static void add_gauss_newton_cross(const PL& pl, const JL& jl, const PR& pr, const JR& jr, const W& v, Out& out) {
    for (int i = 0; i < Rows; ++i) {
      for (int e = pl.start[i]; e < pl.start[i + 1]; ++e) {
        const int a = pl.col[e];
        const double jv = jl(i, a);
        for (int f = pr.start[i]; f < pr.start[i + 1]; ++f) out(a, pr.col[f]) += jv * jr(i, pr.col[f]) * v(i);
      }
    }
  }
  // out += J'diag(v) res over the row pattern p.
  template <int Rows, class Pattern, class J, class W, class R, class Out>
  static void add_gradient(const Pattern& p, const J& jac, const W& v, const R& res, Out&& out) {
    for (int i = 0; i < Rows; ++i) {
      for (int e = p.start[i]; e < p.start[i + 1]; ++e) out(p.col[e]) += jac(i, p.col[e]) * v(i) * res(i);
    }
  }
  // Q_k = Jx'VJx, Su_k = Ju'VJx, Ru_k = Ju'VJu (the noise weight stays diag(W)).
  void stage_hessian(int k, const typename Types::MatYX& jx, const typename Types::MatYU& ju) {
    node_hessian<NY>(k, kYx, jx, V_);
    qp_.Ru[k].setZero();
    add_gauss_newton<NY>(kYu, ju, V_, qp_.Ru[k]);
    if constexpr (Qp::kCrossTerms) {
      qp_.Su[k].setZero();
      add_gauss_newton_cross<NY>(kYu, ju, kYx, jx, V_, qp_.Su[k]);
    }
  }
  // q_k = Jx'V res, ru_k = Ju'V res for the stage residual res = y - z.
  void stage_gradients(int k, const typename Types::MatYX& jx, const typename Types::MatYU& ju,
                       const VecY& res) {
    qp_.q[k].setZero();
    add_gradient<NY>(kYx, jx, V_, res, qp_.q[k]);
    qp_.ru[k].setZero();
    add_gradient<NY>(kYu, ju, V_, res, qp_.ru[k]);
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

  // Workspace. The newest stage's and node's outputs and Jacobians stay from
  // preparation() to feedback() (its gradients take the newest measurement).
  VecX arrival_q_;
  VecY y_last_;
  VecYN yN_;
  typename Types::MatYX Jx_last_;
  typename Types::MatYU Ju_last_;
  typename Types::MatYNX JNx_;
  Qp qp_;
  // The linearisation's workspace (preparation() only) and the QP solution
  // (feedback() only: it is applied there and not read after) share one
  // block of memory, as RtiSolver's do (rti.hpp).
  struct Linearisation {
    // The generated output Jacobians write their structural non-zeros only
    // and the products read only those (the zeros keep the copies into
    // Jx_last_, Ju_last_ free of stale values).
    Linearisation() {
      Jx.setZero();
      Ju.setZero();
    }
    Integrator integrator;
    VecX x_next;
    VecY y;
    typename Types::MatYX Jx;
    typename Types::MatYU Ju;
    // The discretisation's Jacobians (the QP keeps their first NXD rows).
    MatXX A;
    typename Types::MatXU Bu;

    template <class V>
    static void layout(V& v) {
      layout_member<decltype(integrator)>(v, "integrator");
      layout_group(v, "x_next, y, Jx, Ju, A, Bu",
                   sizeof(x_next) + sizeof(y) + sizeof(Jx) + sizeof(Ju) + sizeof(A) + sizeof(Bu));
    }
  };
  struct WorkspaceNames {
    static constexpr const char* kFirst = "sol: the QP solution (one of two)";
    static constexpr const char* kSecond = "lin: linearisation workspace (one of two)";
  };
  SharedWorkspace<QpSolution, Linearisation, WorkspaceNames> ws_;
  Linearisation& use_linearisation() { return ws_.use_second(); }
  // Not zeroed: the QP solve overwrites it (reset() zeroes it).
  QpSolution& use_solution() { return ws_.use_first(typename QpSolution::Uninitialized{}); }
  QpSolver qp_solver_;

  bool prepared_ = false;
  SolverStatus status_ = SolverStatus::kSuccess;
  double step_norm_ = 0.0;
};

}  // namespace nmpc
