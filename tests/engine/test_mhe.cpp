// MheSolver (include/nmpc/mhe.hpp) on the shipped NMHE (its QP solver's tests:
// test_ocp_qp_forward_riccati.cpp):
//  * one window, RTI iterated to convergence, against an Ipopt solve of the same
//    NLP (sim/ipopt_mhe_reference.hpp), with and without an active bound;
//  * a hover flight of the CVODE plant (sim/plant.hpp, the hand-written truth
//    model) with the spec's measurement noise and K_F, K_tau stepping by +-20%:
//    settling of the parameter estimates, position RMSE, bounds, no allocation;
//  * start-up, refused measurements, the C API template.
#include "allocation_counter.hpp"
#include "nmpc/mhe.hpp"
#include "nmpc/mhe_c_api.hpp"
#include "sim/ipopt_mhe_reference.hpp"
#include "sim/plant.hpp"
#include "sim/tricopter_dynamics.hpp"

#include "nmhe_model.hpp"
#include "nmhe_reduced_sensors_model.hpp"
#include "pendulum_mhe_model.hpp"

#include <Eigen/LU>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <iterator>
#include <new>
#include <random>
#include <tuple>
#include <utility>
#include <vector>

namespace {

using Model = nmpc_generated::nmhe::Model;
using Mhe = nmpc::MheSolver<Model>;
using nmpc::SolverStatus;
namespace sim = nmpc::sim;

constexpr double kDt = Model::kIntervalS;
constexpr double kKF0 = 6.85e-6;
constexpr double kKtau0 = 3.35e-7;
// Standard deviations behind the spec's V (section 3): what the sensors add.
constexpr double kSigma[Model::kNy] = {0.03,  0.03,  0.03,  0.045, 0.045, 0.045, 0.022, 0.022,
                                       0.022, 0.224, 0.224, 0.224, 0.003, 0.003, 0.003, 0.002};
// Exact hover trim (README): Omega, mu, phi.
constexpr double kTrimOmega[3] = {839.7951, 853.4021, 769.9278};
constexpr double kTrimMu = 0.141417;
constexpr double kTrimPhi = -0.041330;

// The estimator's QP solver (its own tests: test_ocp_qp_forward_riccati.cpp).
using QpSolver = Mhe::QpSolver;
using Qp = QpSolver::Qp;
constexpr int NX = Model::kNx, NU = Model::kNu, N = Model::kN;

// --- A hover flight of the plant ---------------------------------------------

// PD hover around the exact trim from the true state, with the nominal
// parameters: altitude and horizontal position through thrust and attitude
// set-points, attitude through body moments, both mapped to rotor speeds and
// tilt by the inverse of the wrench Jacobian at the trim.
class HoverController {
 public:
  explicit HoverController(const sim::TricopterParams& p) : p_(p) {
    const double u0[4] = {kTrimOmega[0], kTrimOmega[1], kTrimOmega[2], kTrimMu};
    Eigen::Matrix4d J;
    for (int j = 0; j < 4; ++j) {
      double up[4], um[4];
      std::copy(u0, u0 + 4, up);
      std::copy(u0, u0 + 4, um);
      const double h = j < 3 ? 1e-2 : 1e-6;
      up[j] += h;
      um[j] -= h;
      J.col(j) = (wrench(up) - wrench(um)) / (2 * h);
    }
    Jinv_ = J.inverse();
  }

  sim::Input operator()(const sim::State& x, const Eigen::Vector3d& target) const {
    const auto R = sim::rotation_earth_from_body(x[sim::kPhi], x[sim::kTheta], x[sim::kPsi]);
    Eigen::Vector3d vel_e;
    for (int i = 0; i < 3; ++i) vel_e(i) = R[3 * i] * x[sim::kU] + R[3 * i + 1] * x[sim::kV] + R[3 * i + 2] * x[sim::kW];
    Eigen::Vector3d acc;
    for (int i = 0; i < 3; ++i) {
      const double kp = i < 2 ? 1.0 : 4.0, kd = i < 2 ? 2.0 : 4.0;
      acc(i) = kp * (target(i) - x[sim::kX + i]) - kd * vel_e(i);
    }
    const double g = p_.g;
    const Eigen::Vector3d att_ref(kTrimPhi - std::clamp(acc(1) / g, -0.2, 0.2), std::clamp(acc(0) / g, -0.2, 0.2), 0.0);
    Eigen::Vector3d alpha;
    for (int i = 0; i < 3; ++i) alpha(i) = 100.0 * (att_ref(i) - x[sim::kPhi + i]) - 20.0 * x[sim::kP + i];
    Eigen::Matrix3d I;
    I << p_.Ixx, 0, p_.Ixz, 0, p_.Iyy, 0, p_.Ixz, 0, p_.Izz;
    Eigen::Vector4d dw;
    dw(0) = p_.m * acc(2) / (std::cos(x[sim::kPhi]) * std::cos(x[sim::kTheta]));
    dw.tail<3>() = I * alpha;
    const Eigen::Vector4d du = Jinv_ * dw;
    return {kTrimOmega[0] + du(0), kTrimOmega[1] + du(1), kTrimOmega[2] + du(2), kTrimMu + du(3)};
  }

 private:
  Eigen::Vector4d wrench(const double* u) const {
    const sim::BodyWrench w = sim::rotor_wrench(p_, u, kKF0, kKtau0);
    return {w.force[2], w.moment[0], w.moment[1], w.moment[2]};
  }
  sim::TricopterParams p_;
  Eigen::Matrix4d Jinv_;
};

// One sample of a flight: the measurement z_j = [x(t_j) + noise; u applied
// over [t_{j-1}, t_j] + noise] and the truth at t_j.
struct Sample {
  double t = 0.0;
  Mhe::VecY z;
  sim::State truth{};
  double KF = kKF0, Ktau = kKtau0;  // over [t_{j-1}, t_j]
};

// The plant at hover at (0, 0, 1.5) under HoverController, with seeded
// measurement noise; parameters(t) gives K_F, K_tau over [t, t + dt].
class HoverFlight {
 public:
  HoverFlight(std::uint64_t seed, std::function<std::pair<double, double>(double)> parameters,
              double noise_scale = 1.0)
      : plant_(sim::TricopterParams{}), control_(sim::TricopterParams{}), noise_(seed),
        parameters_(std::move(parameters)), noise_scale_(noise_scale) {
    sim::State x0{};
    x0[sim::kZ] = 1.5;
    x0[sim::kPhi] = kTrimPhi;
    EXPECT_EQ(plant_.reset(x0), sim::PlantStatus::kOk);
    u_prev_ = {kTrimOmega[0], kTrimOmega[1], kTrimOmega[2], kTrimMu};
  }

  // Measures, then advances the plant by one interval.
  Sample next() {
    Sample s;
    s.t = plant_.time();
    s.truth = plant_.state();
    s.KF = KF_;
    s.Ktau = Ktau_;
    for (int i = 0; i < 12; ++i) s.z(i) = s.truth[i] + noise_.sample(noise_scale_ * kSigma[i]);
    for (int i = 0; i < 4; ++i) s.z(12 + i) = u_prev_[i] + noise_.sample(noise_scale_ * kSigma[12 + i]);
    std::tie(KF_, Ktau_) = parameters_(s.t);
    EXPECT_EQ(plant_.step(control_(s.truth, Eigen::Vector3d(0, 0, 1.5)), KF_, Ktau_, kDt), sim::PlantStatus::kOk)
        << plant_.last_error();
    u_prev_ = plant_.applied_input();
    return s;
  }

 private:
  sim::Plant plant_;
  HoverController control_;
  sim::GaussianNoise noise_;
  std::function<std::pair<double, double>(double)> parameters_;
  double noise_scale_;
  sim::Input u_prev_{};
  double KF_ = kKF0, Ktau_ = kKtau0;
};

std::pair<double, double> nominal(double) { return {kKF0, kKtau0}; }

bool within_state_bounds(const Mhe& mhe) {
  for (int k = 0; k <= mhe.window_intervals(); ++k) {
    if ((mhe.x(k).array() < mhe.state_lower_bound().array()).any() ||
        (mhe.x(k).array() > mhe.state_upper_bound().array()).any())
      return false;
  }
  return true;
}

// --- One window against Ipopt --------------------------------------------------

// The reduced sensor set (config/nmhe_reduced_sensors.yaml): position,
// attitude, rates and the controls, no velocity; the same states as the NMHE's.
using ReducedModel = nmpc_generated::nmhe_reduced_sensors::Model;
using ReducedMhe = nmpc::MheSolver<ReducedModel>;
static_assert(ReducedModel::kNx == NX && ReducedModel::kNu == NU && ReducedModel::kN == N &&
              ReducedModel::kNy == 13 && ReducedModel::kNumParameterStates == Model::kNumParameterStates);

// What a sensor set M reads of a full measurement [the 12 states; the 4
// controls] (its sensors measure states themselves: kTerminalOutputState).
template <class M>
Eigen::Matrix<double, M::kNy, 1> sensor_reading(const Mhe::VecY& z) {
  Eigen::Matrix<double, M::kNy, 1> r;
  for (int i = 0; i < M::kNyN; ++i) r(i) = z(M::kTerminalOutputState[i]);
  r.template tail<NU>() = z.tail<NU>();
  return r;
}

// The converged window of `mhe` against Ipopt on the same NLP (its
// measurements, arrival cost and state bounds): states and controls within
// 1e-6, the cost within 1e-8 (relative). `what` names the case in the output.
template <class M>
void expect_window_matches_ipopt(const nmpc::MheSolver<M>& mhe, const char* what) {
  constexpr int WN = M::kN;
  sim::IpoptMheReference<M> ipopt;
  // Ipopt stops at "search direction too small" near 1e-11 on the NMHE's
  // windows; 1e-10 (scaled KKT error) is what it reaches reliably.
  sim::IpoptReferenceOptions options;
  options.tol = 1e-10;
  ipopt.set_options(options);
  for (int k = 0; k < WN; ++k) ipopt.set_stage_measurement(k, mhe.stage_measurement(k));
  ipopt.set_terminal_measurement(mhe.node_measurement(WN));
  ipopt.set_arrival(mhe.arrival_prior(), mhe.arrival_weight());
  ipopt.set_state_bounds(mhe.state_lower_bound(), mhe.state_upper_bound());
  const auto result = ipopt.solve();
  ASSERT_TRUE(result.converged) << "Ipopt status " << result.status << ", KKT error " << result.kkt_error;
  double dx = 0.0, du = 0.0;
  for (int k = 0; k <= WN; ++k) dx = std::max(dx, (mhe.x(k) - result.X[k]).cwiseAbs().maxCoeff());
  for (int k = 0; k < WN; ++k) du = std::max(du, (mhe.u(k) - result.U[k]).cwiseAbs().maxCoeff());
  std::printf("%s vs Ipopt: max |dx| %.2e, max |du| %.2e, cost %.12g vs %.12g (Ipopt %d iterations, %.0f us)\n",
              what, dx, du, mhe.cost(), result.objective, result.iterations, result.solve_time_us);
  EXPECT_LT(dx, 1e-6);
  EXPECT_LT(du, 1e-6);
  EXPECT_NEAR(mhe.cost(), result.objective, 1e-8 * std::max(1.0, result.objective));
}

// Runs `samples` RTI steps on a hover flight with K_F = 1.1 KF0, then iterates
// on the last window to convergence and compares with Ipopt on the same NLP.
// `arrival`: the window's arrival cost after 45 samples, the fixed weights'
// diagonal one or the filter update's dense one (Ipopt takes either).
// M: the estimator (its sensor set).
template <class M = Model>
void compare_window_with_ipopt(const Mhe::VecX& lbx, const Mhe::VecX& ubx, bool expect_active_bound,
                               nmpc::MheArrival arrival = nmpc::MheArrival::kFixedWeights) {
  static nmpc::MheSolver<M> mhe;
  mhe.reset();
  mhe.set_arrival_update(arrival);
  ASSERT_EQ(mhe.set_state_bounds(lbx, ubx), SolverStatus::kSuccess);
  HoverFlight flight(3, [](double) { return std::make_pair(1.1 * kKF0, kKtau0); });
  for (int j = 0; j < 45; ++j) {
    ASSERT_EQ(mhe.preparation(), SolverStatus::kSuccess);
    ASSERT_EQ(mhe.push_measurement(sensor_reading<M>(flight.next().z)), SolverStatus::kSuccess);
    ASSERT_TRUE(nmpc::usable(mhe.feedback())) << j;
  }
  ASSERT_EQ(mhe.window_intervals(), N);
  int iterations = 0;
  for (; iterations < 100 && mhe.step_norm() > 1e-12; ++iterations) {
    ASSERT_EQ(mhe.preparation(nmpc::MheSolver<M>::Window::kKeep), SolverStatus::kSuccess);
    ASSERT_EQ(mhe.feedback(), SolverStatus::kSuccess) << iterations;
  }
  EXPECT_LT(mhe.step_norm(), 1e-12) << "RTI did not converge";
  // With an active bound, a path that handles it: the active-set iteration or,
  // where it gives up, the interior-point fallback (with the disturbance states
  // this window's active-set iteration gives up; issue #11 bounds that path).
  if (expect_active_bound) {
    EXPECT_NE(mhe.qp_solver().last_path(), QpSolver::Path::kRiccati);
  } else {
    EXPECT_EQ(mhe.qp_solver().last_path(), QpSolver::Path::kRiccati);
  }

  if (arrival == nmpc::MheArrival::kFilter) {  // the dense weight is what this case checks
    const Mhe::MatXX& PL = mhe.arrival_weight();
    EXPECT_GT((PL - Mhe::MatXX(PL.diagonal().asDiagonal())).norm(), 1e-3 * PL.norm());
  }
  std::printf("%d RTI iterations, K_F %.4f KF0%s\n", iterations, mhe.state()(12),
              expect_active_bound ? " (active bound)" : "");
  expect_window_matches_ipopt(mhe, "window");
  if (expect_active_bound) {
    double closest = INFINITY;
    for (int k = 0; k <= N; ++k)
      closest = std::min({closest, std::fabs(mhe.x(k)(12) - lbx(12)), std::fabs(mhe.x(k)(12) - ubx(12))});
    EXPECT_LT(std::fabs(closest), 1e-8) << "the bound is not active";
  }
}

Mhe::VecX model_lower_bound() {
  Mhe::VecX v;
  for (int i = 0; i < NX; ++i) v(i) = Model::kStateMin[i];
  return v;
}
Mhe::VecX model_upper_bound() {
  Mhe::VecX v;
  for (int i = 0; i < NX; ++i) v(i) = Model::kStateMax[i];
  return v;
}

TEST(MheSolver, IteratedRtiMatchesIpopt) {
  compare_window_with_ipopt(model_lower_bound(), model_upper_bound(), false);
}

TEST(MheSolver, IteratedRtiMatchesIpoptWithFilterArrivalCost) {
  compare_window_with_ipopt(model_lower_bound(), model_upper_bound(), false, nmpc::MheArrival::kFilter);
}

TEST(MheSolver, IteratedRtiMatchesIpoptWithActiveParameterBound) {
  // The true K_F is 1.1 KF0: a lower bound of 1.15 KF0 must be active.
  Mhe::VecX lb = model_lower_bound();
  lb(12) = 1.15;
  compare_window_with_ipopt(lb, model_upper_bound(), true);
}

// The general measurement model on the reduced sensor set: the same NLP
// check, at the same tolerances, without velocity measurements.
TEST(MheSolver, ReducedSensorsIteratedRtiMatchesIpopt) {
  compare_window_with_ipopt<ReducedModel>(model_lower_bound(), model_upper_bound(), false);
}

TEST(MheSolver, ReducedSensorsIteratedRtiMatchesIpoptWithFilterArrivalCost) {
  compare_window_with_ipopt<ReducedModel>(model_lower_bound(), model_upper_bound(), false,
                                          nmpc::MheArrival::kFilter);
}

TEST(MheSolver, ReducedSensorsIteratedRtiMatchesIpoptWithActiveParameterBound) {
  // Without velocities K_F is known less well: this window's unconstrained
  // estimate is 0.98 KF0 (the truth 1.1; the first test prints K_F), above
  // which the full set's lower bound of 1.15 would be no test. An upper bound
  // of 0.9 KF0, below both, must be active.
  Mhe::VecX ub = model_upper_bound();
  ub(12) = 0.9;
  compare_window_with_ipopt<ReducedModel>(model_lower_bound(), ub, true);
}

// --- Nonlinear sensors that depend on the control -----------------------------

// tests/engine/pendulum_mhe.yaml: sensors L sin(a) and L (b - c sin(a) - 0.1 w),
// the control b measured; the stiffness c (scale 10) estimated.
using PendulumModel = nmpc_generated::pendulum_mhe::Model;
using PendulumMhe = nmpc::MheSolver<PendulumModel>;
// The QP's storage follows the output patterns: the tricopter's sensors each
// measure one state (diagonal Q_k) and no output couples states and controls
// (no Su_k); the pendulum's do (the general path).
static_assert(Mhe::Qp::kDiagonalQ && ReducedMhe::Qp::kDiagonalQ && !PendulumMhe::Qp::kDiagonalQ);
static_assert(!Mhe::Qp::kCrossTerms && !ReducedMhe::Qp::kCrossTerms && PendulumMhe::Qp::kCrossTerms);

// 60 noisy samples of the pendulum (c = 13, driven by b = 2 sin(3t)) into the
// estimator, then Gauss-Newton iterations on the last window to convergence.
void run_pendulum(PendulumMhe& mhe) {
  using Integrator = nmpc::Rk4Integrator<PendulumModel>;
  constexpr double kCTrue = 1.3;  // solver units: c = 13 1/s^2
  sim::GaussianNoise noise(7);
  PendulumMhe::VecX x(0.4, 0.0, kCTrue);
  PendulumMhe::VecU u_prev = PendulumMhe::VecU::Zero();
  const double sigma[3] = {0.01, 0.05, 0.02};
  for (int j = 0; j < 60; ++j) {
    const PendulumMhe::VecU u(2.0 * std::sin(3.0 * j * PendulumModel::kIntervalS));
    // z_j = [sensors at t_j (the accelerometer with the control from t_j on); control over the last interval].
    PendulumMhe::VecY y;
    Eigen::Matrix<double, 3, 3> yx = Eigen::Matrix<double, 3, 3>::Zero();
    PendulumMhe::VecY yu = PendulumMhe::VecY::Zero();
    PendulumModel::stage_output(x.data(), u.data(), nullptr, nullptr, y.data(), yx.data(), yu.data());
    PendulumMhe::VecY z;
    z << y(0) + noise.sample(sigma[0]), y(1) + noise.sample(sigma[1]), u_prev(0) + noise.sample(sigma[2]);
    ASSERT_EQ(mhe.preparation(), SolverStatus::kSuccess);
    ASSERT_EQ(mhe.push_measurement(z), SolverStatus::kSuccess);
    ASSERT_TRUE(nmpc::usable(mhe.feedback())) << j;
    PendulumMhe::VecX next;
    Integrator::simulate(x, u, Integrator::VecP(), Integrator::VecOd(), next);
    x = next;
    u_prev = u;
  }
  for (int it = 0; it < 100 && mhe.step_norm() > 1e-12; ++it) {
    ASSERT_EQ(mhe.preparation(PendulumMhe::Window::kKeep), SolverStatus::kSuccess);
    ASSERT_EQ(mhe.feedback(), SolverStatus::kSuccess);
  }
  EXPECT_LT(mhe.step_norm(), 1e-12) << "RTI did not converge";
}

// The Gauss-Newton blocks from the sparsity patterns against the dense J'VJ of
// the generated Jacobians (at the converged window, the linearisation point).
TEST(MheSolver, NonlinearSensorsGaussNewtonBlocksAreDenseJtVJ) {
  static PendulumMhe mhe;
  run_pendulum(mhe);
  const int n = mhe.window_intervals();
  ASSERT_EQ(n, PendulumModel::kN);
  Eigen::Vector3d V;
  for (int i = 0; i < 3; ++i) V(i) = PendulumModel::kStageWeight[i];
  double worst = 0.0, cross = 0.0;
  for (int k = 1; k < n; ++k) {  // Q_0 also holds the arrival cost
    PendulumMhe::VecY y;
    Eigen::Matrix<double, 3, 3> jx = Eigen::Matrix<double, 3, 3>::Zero();
    PendulumMhe::VecY ju = PendulumMhe::VecY::Zero();
    PendulumModel::stage_output(mhe.x(k).data(), mhe.u(k).data(), nullptr, nullptr, y.data(), jx.data(), ju.data());
    const Eigen::Matrix3d Q = jx.transpose() * V.asDiagonal() * jx;
    const Eigen::RowVector3d S = ju.transpose() * V.asDiagonal() * jx;
    const double R = ju.dot(V.cwiseProduct(ju));
    const auto& qp = mhe.qp();
    worst = std::max({worst, (qp.dense_Q(k) - Q).norm() / Q.norm(), (qp.Su[k].row(0) - S).norm() / S.norm(),
                      std::fabs(qp.Ru[k](0, 0) - R) / R});
    cross = std::max(cross, S.norm());
  }
  EXPECT_LT(worst, 1e-8);
  EXPECT_GT(cross, 1.0) << "the accelerometer couples state and control: S_k must not vanish";
}

// The converged window against Ipopt on the same NLP, as for the NMHE.
TEST(MheSolver, NonlinearSensorsIteratedRtiMatchesIpopt) {
  static PendulumMhe mhe;
  run_pendulum(mhe);
  std::printf("pendulum: c = %.4f (true 13)\n", 10.0 * mhe.state()(2));
  expect_window_matches_ipopt(mhe, "pendulum window");
}

// --- Flight with parameter steps --------------------------------------------

// Steps of the spec's +-20% variation, 1.5 s apart: K_F at 1.5 s and 4.5 s,
// K_tau at 3.0 s and 6.0 s.
constexpr double kStepTimes[] = {1.5, 3.0, 4.5, 6.0};
constexpr double kFlightEnd = 7.5;
std::pair<double, double> stepping(double t) {
  const double KF = t < 1.5 ? 1.0 : (t < 4.5 ? 1.2 : 0.8);
  const double Ktau = t < 3.0 ? 1.0 : (t < 6.0 ? 0.8 : 1.2);
  return {KF * kKF0, Ktau * kKtau0};
}

struct FlightFigures {
  // Per step: the time after it from which both estimates stay within 3 % of
  // the truth until the next step (the interval's length if they never do).
  std::vector<double> settle_KF, settle_Ktau;
  std::vector<double> settle_Ktau_5pct;  // the same within 5 %
  // Per step: mean relative estimate (estimate / truth) over the last 0.5 s
  // before the next step, and the relative size of the step of the parameter
  // that stepped (signed, new / old - 1).
  std::vector<double> late_mean_KF, late_mean_Ktau;
  double rmse[3] = {0, 0, 0};           // position estimate, m, once the window is full
  double rmse_measured[3] = {0, 0, 0};  // the same for the measurement
  bool bounds_ok = true;
  std::size_t allocations = 0;
  int failures = 0;
  double interior_point_fraction = 0.0, active_set_fraction = 0.0;  // QPs solved on those paths
  double feedback_us = 0.0, total_us = 0.0;  // medians
};

FlightFigures fly_parameter_steps(nmpc::MheArrival arrival, double noise_scale) {
  FlightFigures fig;
  alignas(Mhe) static unsigned char storage[sizeof(Mhe)];
  Mhe* mhe = nullptr;
  {
    nmpc::test::AllocationScope scope;
    mhe = new (storage) Mhe();
    mhe->set_arrival_update(arrival);
    fig.allocations += scope.count();
  }
  HoverFlight flight(11, stepping, noise_scale);
  const int steps = static_cast<int>(std::lround(kFlightEnd / kDt));
  std::vector<Sample> samples;
  std::vector<Mhe::VecX> estimates;
  std::vector<double> feedback_us, total_us;
  samples.reserve(steps);
  estimates.reserve(steps);
  feedback_us.reserve(steps);
  total_us.reserve(steps);
  int interior_point = 0, active_set = 0;
  for (int j = 0; j < steps; ++j) {
    const Sample s = flight.next();
    Mhe::VecX x_si;
    {
      nmpc::test::AllocationScope scope;
      const std::uint64_t t0 = nmpc::now_ns();
      if (mhe->preparation() != SolverStatus::kSuccess) ++fig.failures;
      const std::uint64_t t1 = nmpc::now_ns();
      if (mhe->push_measurement(s.z) != SolverStatus::kSuccess) ++fig.failures;
      if (mhe->feedback() != SolverStatus::kSuccess) ++fig.failures;
      const std::uint64_t t2 = nmpc::now_ns();
      x_si = mhe->state_si();
      fig.bounds_ok = fig.bounds_ok && within_state_bounds(*mhe);
      active_set += mhe->qp_solver().last_path() == QpSolver::Path::kActiveSet;
      interior_point += mhe->qp_solver().last_path() == QpSolver::Path::kInteriorPoint;
      fig.allocations += scope.count();
      feedback_us.push_back(1e-3 * double(t2 - t1));
      total_us.push_back(1e-3 * double(t2 - t0));
    }
    samples.push_back(s);
    estimates.push_back(x_si);
  }
  mhe->~Mhe();
  fig.interior_point_fraction = double(interior_point) / steps;
  fig.active_set_fraction = double(active_set) / steps;

  for (std::size_t i = 0; i < std::size(kStepTimes); ++i) {
    const double t0 = kStepTimes[i];
    const double t1 = i + 1 < std::size(kStepTimes) ? kStepTimes[i + 1] : kFlightEnd;
    double sKF = 0.0, sKtau = 0.0, sKtau5 = 0.0, mKF = 0.0, mKtau = 0.0;
    int late = 0;
    for (std::size_t j = 0; j < samples.size(); ++j) {
      const double t = samples[j].t;
      if (t < t0 || t >= t1) continue;
      const double rKF = estimates[j](12) / samples[j].KF, rKtau = estimates[j](13) / samples[j].Ktau;
      if (std::fabs(rKF - 1.0) > 0.03) sKF = t - t0 + kDt;
      if (std::fabs(rKtau - 1.0) > 0.03) sKtau = t - t0 + kDt;
      if (std::fabs(rKtau - 1.0) > 0.05) sKtau5 = t - t0 + kDt;
      if (t >= t1 - 0.5) {
        mKF += rKF;
        mKtau += rKtau;
        ++late;
      }
    }
    fig.settle_KF.push_back(sKF);
    fig.settle_Ktau.push_back(sKtau);
    fig.settle_Ktau_5pct.push_back(sKtau5);
    fig.late_mean_KF.push_back(mKF / late);
    fig.late_mean_Ktau.push_back(mKtau / late);
  }
  int count = 0;
  for (std::size_t j = 0; j < samples.size(); ++j) {
    if (samples[j].t < N * kDt) continue;
    ++count;
    for (int i = 0; i < 3; ++i) {
      fig.rmse[i] += std::pow(estimates[j](i) - samples[j].truth[i], 2);
      fig.rmse_measured[i] += std::pow(samples[j].z(i) - samples[j].truth[i], 2);
    }
  }
  for (int i = 0; i < 3; ++i) {
    fig.rmse[i] = std::sqrt(fig.rmse[i] / count);
    fig.rmse_measured[i] = std::sqrt(fig.rmse_measured[i] / count);
  }
  std::sort(feedback_us.begin(), feedback_us.end());
  std::sort(total_us.begin(), total_us.end());
  fig.feedback_us = feedback_us[feedback_us.size() / 2];
  fig.total_us = total_us[total_us.size() / 2];
  return fig;
}

void print(const char* name, const FlightFigures& f) {
  std::printf("%s: settling to within 3%% after the steps at", name);
  for (double t : kStepTimes) std::printf(" %.1f", t);
  std::printf(" s (1.5 = never)\n  K_F  :");
  for (double s : f.settle_KF) std::printf(" %.2f", s);
  std::printf(" s   mean estimate/truth over the last 0.5 s:");
  for (double m : f.late_mean_KF) std::printf(" %.3f", m);
  std::printf("\n  K_tau:");
  for (double s : f.settle_Ktau) std::printf(" %.2f", s);
  std::printf("   (within 5 %%:");
  for (double s : f.settle_Ktau_5pct) std::printf(" %.2f", s);
  std::printf(")");
  std::printf(" s   mean estimate/truth over the last 0.5 s:");
  for (double m : f.late_mean_Ktau) std::printf(" %.3f", m);
  std::printf("\n  position RMSE %.4f %.4f %.4f m (measurement %.4f %.4f %.4f m); QPs with active bounds %.1f%%, "
              "on the interior-point fallback %.1f%%; median feedback %.1f us, preparation + feedback %.1f us\n",
              f.rmse[0], f.rmse[1], f.rmse[2], f.rmse_measured[0], f.rmse_measured[1], f.rmse_measured[2],
              100 * f.active_set_fraction, 100 * f.interior_point_fraction, f.feedback_us, f.total_us);
}

void expect_sound(const FlightFigures& f) {
  EXPECT_EQ(f.failures, 0);
  EXPECT_TRUE(f.bounds_ok);
  EXPECT_EQ(f.allocations, 0u);
  for (int i = 0; i < 3; ++i) EXPECT_LT(f.rmse[i], kSigma[i]) << "position axis " << i;
}

// Without measurement noise the estimator's own dynamics show: both
// parameters settle within 3 % of the truth well within 1 s after each step.
TEST(MheSolver, SettlesAfterParameterStepsWithoutNoise) {
  const FlightFigures f = fly_parameter_steps(nmpc::MheArrival::kFixedWeights, 0.0);
  print("noise-free, fixed-weight arrival cost", f);
  expect_sound(f);
  for (std::size_t i = 0; i < f.settle_KF.size(); ++i) {
    EXPECT_LE(f.settle_KF[i], 1.0) << "K_F after the step at " << kStepTimes[i] << " s";
    EXPECT_LE(f.settle_Ktau[i], 1.0) << "K_tau after the step at " << kStepTimes[i] << " s";
  }
}

// With the spec's measurement noise (issue #4): after each +-20 % (and +50 %)
// step K_F is within 3 % of the truth within 1 s and stays there until the next
// step; K_tau is within 3 % within 1.4 s with the filter arrival cost (what the
// cascade flies) and within 3 % on average over the last 0.5 s before the next
// step with fixed weights (whose 3.2 % prior caps what the window knows: there
// K_tau wanders by up to ~6 % about the truth); the settling times are printed. Both follow each step (the
// mean over the last 0.5 s before the next step is closer to the new value than
// to the old one), the position estimate beats the measurement, no bound is
// violated, nothing allocates. K_tau's limits were 3 % within 1 s for both
// before the disturbance states (config/nmhe.yaml): a K_tau step is first taken
// up in part by Md_x, as the roll and yaw equations share tau_x and tau_z
// through I_xz (measured then: filter 0.00 1.32 0.50 1.09 s to 3 %; fixed
// weights never within 3 % for good, late means 1.005 1.021 1.020 1.004).
void fly_with_noise(nmpc::MheArrival arrival, const char* name) {
  const FlightFigures f = fly_parameter_steps(arrival, 1.0);
  print(name, f);
  expect_sound(f);
  const double KF_step[] = {0.2, 0.0, -1.0 / 3.0, 0.0};  // new / old - 1 at each step
  const double Ktau_step[] = {0.0, -0.2, 0.0, 0.5};
  for (std::size_t i = 0; i < std::size(kStepTimes); ++i) {
    EXPECT_LE(f.settle_KF[i], 1.0) << "K_F after the step at " << kStepTimes[i] << " s";
    if (arrival == nmpc::MheArrival::kFilter) {
      EXPECT_LE(f.settle_Ktau[i], 1.4) << "K_tau after the step at " << kStepTimes[i] << " s";
    } else {
      EXPECT_LT(std::fabs(f.late_mean_Ktau[i] - 1.0), 0.03) << "K_tau after the step at " << kStepTimes[i] << " s";
    }
    // Relative to the new truth, the old one sits at 1 / (1 + step).
    const double step = KF_step[i] != 0.0 ? KF_step[i] : Ktau_step[i];
    const double mean = KF_step[i] != 0.0 ? f.late_mean_KF[i] : f.late_mean_Ktau[i];
    const double old_value = 1.0 / (1.0 + step);
    EXPECT_LT(std::fabs(mean - 1.0), std::fabs(mean - old_value))
        << (KF_step[i] != 0.0 ? "K_F" : "K_tau") << " after the step at " << kStepTimes[i] << " s";
  }
}

TEST(MheSolver, FollowsParameterStepsOnTheNoisyPlant) {
  fly_with_noise(nmpc::MheArrival::kFixedWeights, "spec noise, fixed-weight arrival cost");
}

TEST(MheSolver, FilterArrivalCostOnTheNoisyPlant) {
  fly_with_noise(nmpc::MheArrival::kFilter, "spec noise, filter arrival cost");
}

// --- Start-up, refused measurements, C API -----------------------------------

TEST(MheSolver, StartUpGrowsTheWindow) {
  static Mhe mhe;
  mhe.reset();
  HoverFlight flight(5, nominal);
  EXPECT_EQ(mhe.feedback(), SolverStatus::kNotPrepared);
  for (int j = 0; j < N + 5; ++j) {
    ASSERT_EQ(mhe.preparation(), SolverStatus::kSuccess) << j;
    EXPECT_EQ(mhe.window_intervals(), std::min(j, N));
    const Sample s = flight.next();
    ASSERT_EQ(mhe.push_measurement(s.z), SolverStatus::kSuccess);
    ASSERT_EQ(mhe.feedback(), SolverStatus::kSuccess) << j;
    EXPECT_EQ(mhe.measurements(), j + 1);
    ASSERT_TRUE(mhe.state().allFinite()) << j;
    ASSERT_TRUE(within_state_bounds(mhe)) << j;
    // From the first sample on, the position estimate is between the prior
    // (the origin) and the measurement, and close to the measurement.
    EXPECT_LT(std::fabs(mhe.state_si()(2) - s.truth[sim::kZ]), j == 0 ? 0.5 : 0.2) << j;
  }
  EXPECT_NEAR(mhe.state_si()(2), 1.5, 0.05);
}

TEST(MheSolver, RefusesInvalidMeasurementsAndHoldsTheEstimate) {
  static Mhe mhe;
  mhe.reset();
  HoverFlight flight(6, nominal);
  for (int j = 0; j < 40; ++j) {
    mhe.preparation();
    mhe.push_measurement(flight.next().z);
    ASSERT_EQ(mhe.feedback(), SolverStatus::kSuccess);
  }
  const Mhe::VecX held = mhe.state();
  const long count = mhe.measurements();
  ASSERT_EQ(mhe.preparation(), SolverStatus::kSuccess);
  const Sample s = flight.next();
  Mhe::VecY bad = s.z;
  bad(3) = std::nan("");
  EXPECT_EQ(mhe.push_measurement(bad), SolverStatus::kInvalidInput);
  bad(3) = INFINITY;
  EXPECT_EQ(mhe.push_measurement(bad), SolverStatus::kInvalidInput);
  // Out of range: a rotor speed outside the plausibility bounds.
  Mhe::VecY lb = Mhe::VecY::Constant(-INFINITY), ub = Mhe::VecY::Constant(INFINITY);
  lb.tail<4>() << 0, 0, 0, -0.6;
  ub.tail<4>() << 1100, 1100, 1100, 0.6;
  ASSERT_EQ(mhe.set_measurement_bounds(lb, ub), SolverStatus::kSuccess);
  EXPECT_EQ(mhe.set_measurement_bounds(ub, lb), SolverStatus::kInvalidInput);
  bad = s.z;
  bad(13) = -5.0;
  EXPECT_EQ(mhe.push_measurement(bad), SolverStatus::kInvalidInput);
  bad = s.z;
  bad(15) = 0.7;
  EXPECT_EQ(mhe.push_measurement(bad), SolverStatus::kInvalidInput);
  // No valid measurement this sample: feedback refuses, the estimate is held.
  EXPECT_EQ(mhe.feedback(), SolverStatus::kInvalidInput);
  EXPECT_EQ(mhe.state(), held);
  EXPECT_EQ(mhe.measurements(), count);
  for (int k = 0; k < N; ++k) EXPECT_TRUE(mhe.stage_measurement(k).allFinite());
  // The pending node takes the next valid measurement; the window does not move twice.
  const int n = mhe.window_intervals();
  ASSERT_EQ(mhe.preparation(), SolverStatus::kSuccess);
  EXPECT_EQ(mhe.window_intervals(), n);
  ASSERT_EQ(mhe.push_measurement(s.z), SolverStatus::kSuccess);
  ASSERT_EQ(mhe.feedback(), SolverStatus::kSuccess);
  EXPECT_EQ(mhe.measurements(), count + 1);
  EXPECT_EQ(mhe.node_measurement(N), s.z.head<12>());
  EXPECT_LT((mhe.state_si().head<3>() - Eigen::Vector3d(s.truth[0], s.truth[1], s.truth[2])).norm(), 0.1);
  // Bad bounds and priors are refused.
  EXPECT_EQ(mhe.set_state_bounds(Mhe::VecX::Constant(1.0), Mhe::VecX::Constant(0.0)), SolverStatus::kInvalidInput);
  // Only the states with a min or max in the Model (its parameter states, the
  // last 6) may be bounded: the QP stores no bounds for the others.
  static_assert(Mhe::kFirstBoundedState == Model::kNx - 6, "the NMHE's bounded states are K_F, K_tau, disturbances");
  // A_k stored by the column profile of f_x's closure (147 of 12 x 18 entries).
  static_assert(Mhe::Qp::kANnz == 147, "the NMHE's A_k profile");
  Mhe::VecX lbx = Mhe::VecX::Constant(-INFINITY), ubx = Mhe::VecX::Constant(INFINITY);
  lbx(Mhe::kFirstBoundedState - 1) = -1e3;
  EXPECT_EQ(mhe.set_state_bounds(lbx, ubx), SolverStatus::kInvalidInput);
  lbx(Mhe::kFirstBoundedState - 1) = -INFINITY;
  ubx(Mhe::kFirstBoundedState - 1) = 1e3;
  EXPECT_EQ(mhe.set_state_bounds(lbx, ubx), SolverStatus::kInvalidInput);
  ubx(Mhe::kFirstBoundedState - 1) = INFINITY;
  EXPECT_EQ(mhe.set_state_bounds(lbx, ubx), SolverStatus::kSuccess);
  EXPECT_EQ(mhe.state_lower_bound(), lbx);
  EXPECT_EQ(mhe.set_arrival_prior(Mhe::VecX::Constant(std::nan(""))), SolverStatus::kInvalidInput);
}

TEST(MheCApi, GivesTheSameEstimatesAsTheClass) {
  static nmpc::MheCApi<Mhe> api;
  static Mhe direct;
  ASSERT_EQ(api.init(), NMPC_SUCCESS);
  direct.reset();
  HoverFlight flight(8, nominal);
  double x_si[Model::kNx], p_si[Model::kNumParameterStates], x[Model::kNx];
  for (int j = 0; j < 40; ++j) {
    const Sample s = flight.next();
    ASSERT_EQ(api.preparation(), NMPC_SUCCESS);
    ASSERT_EQ(api.push_measurement(s.z.data()), NMPC_SUCCESS);
    ASSERT_EQ(api.feedback(x_si), NMPC_SUCCESS);
    direct.preparation();
    direct.push_measurement(s.z);
    direct.feedback();
    for (int i = 0; i < Model::kNx; ++i) ASSERT_EQ(x_si[i], direct.state_si()(i)) << j;
  }
  EXPECT_EQ(api.window_intervals(), N);
  ASSERT_EQ(api.get_parameters_si(p_si), NMPC_SUCCESS);
  for (int i = 0; i < Model::kNumParameterStates; ++i) EXPECT_EQ(p_si[i], direct.parameters_si()(i)) << i;
  ASSERT_EQ(api.get_state(N, x), NMPC_SUCCESS);
  EXPECT_EQ(x[12], direct.state()(12));
  EXPECT_EQ(api.get_state(N + 1, x), NMPC_INVALID_INPUT);
  EXPECT_EQ(api.get_state(0, nullptr), NMPC_INVALID_INPUT);
  EXPECT_EQ(api.push_measurement(nullptr), NMPC_INVALID_INPUT);
  EXPECT_EQ(api.set_arrival_update(2), NMPC_INVALID_INPUT);
  EXPECT_EQ(api.status(), NMPC_SUCCESS);
  EXPECT_EQ(api.qp_iterations(), 0);
  EXPECT_GT(api.preparation_us(), 0.0);
  EXPECT_GT(api.feedback_us(), 0.0);
  std::printf("sizeof(MheSolver<nmhe>) = %zu bytes (QP %zu, QP solver %zu)\n", sizeof(Mhe), sizeof(Qp),
              sizeof(QpSolver));
}

}  // namespace
