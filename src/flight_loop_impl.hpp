// The flight loop's member definitions (tricopter/flight_loop.hpp), a
// template on the estimator: included by flight_loop.cpp, which instantiates
// the NMHE's loop (the firmware's), and flight_loop_reduced_sensors.cpp, the
// reduced-sensor estimator's (simulator only; a separate object, so that a
// program that never uses it does not link it). Private to src/.
#pragma once

#include "tricopter/flight_loop.hpp"
#include "tricopter/settle_trajectory.hpp"

#include "nmpc/clock.hpp"
#include "nmpc/rk4.hpp"

#include <algorithm>
#include <cmath>
#include <initializer_list>

namespace tricopter {
namespace {

using HModel = nmpc_generated::h_nmpc::Model;
using LModel = nmpc_generated::l_nmpc::Model;
using NmheModel = nmpc_generated::nmhe::Model;  // the states every estimator of the loop has

double elapsed_us(std::uint64_t since_ns) { return 1e-3 * static_cast<double>(nmpc::now_ns() - since_ns); }

constexpr bool same_name(const char* a, const char* b) {
  while (*a != '\0' && *a == *b) ++a, ++b;
  return *a == *b;
}

// Index of a named entry of a generated problem's name table (compile time: a
// renamed or removed entry in config/ fails the build here, not in flight).
template <std::size_t N>
constexpr int index_of(const std::array<const char*, N>& names, const char* name) {
  for (std::size_t i = 0; i < N; ++i) {
    if (same_name(names[i], name)) return static_cast<int>(i);
  }
  return -1;
}

constexpr int kKF = index_of(NmheModel::kStateNames, "KF");
constexpr int kKtau = index_of(NmheModel::kStateNames, "Ktau");
constexpr int kFdX = index_of(NmheModel::kStateNames, "Fd_x");
constexpr int kMdX = index_of(NmheModel::kStateNames, "Md_x");
static_assert(kKF == 12 && kKtau == 13, "the NMHE's states: the 12 of the vehicle, then K_F and K_tau");
static_assert(kFdX == 14 && index_of(NmheModel::kStateNames, "Fd_y") == 15 && kMdX == 16 &&
                  index_of(NmheModel::kStateNames, "Md_y") == 17 && NmheModel::kNx == 18,
              "the NMHE's disturbance states: Fd_x, Fd_y, Md_x, Md_y after K_tau");
constexpr int kHighFdX = index_of(HModel::kOnlineDataNames, "Fd_x");
static_assert(kHighFdX >= 0 && index_of(HModel::kOnlineDataNames, "Fd_y") == kHighFdX + 1 && HModel::kNod == 9,
              "the H-NMPC's online data: p, q, r, mu, Omega+ (3), Fd_x, Fd_y");
static_assert(index_of(LModel::kOnlineDataNames, "Md_x") == 3 && index_of(LModel::kOnlineDataNames, "Md_y") == 4 &&
                  LModel::kNod == 5,
              "the L-NMPC's online data: Omega* (3), Md_x, Md_y");

static_assert(HModel::kNy == HModel::kNx + HModel::kNu && LModel::kNy == LModel::kNx + LModel::kNu,
              "the controllers' stage outputs are their states, then their controls");

// An estimator the loop can run: the NMHE's states (names, scales, interval),
// sensors that measure states themselves (the Measurement is the full state),
// then the measured controls.
template <class M>
constexpr bool loop_estimator() {
  if (M::kNx != NmheModel::kNx || M::kNu != NmheModel::kNu || M::kIntervalS != NmheModel::kIntervalS) return false;
  for (int i = 0; i < M::kNx; ++i) {
    if (!same_name(M::kStateNames[i], NmheModel::kStateNames[i]) || M::kStateScale[i] != NmheModel::kStateScale[i] ||
        M::kStateMin[i] != NmheModel::kStateMin[i] || M::kStateMax[i] != NmheModel::kStateMax[i] ||
        M::kArrivalPrior[i] != NmheModel::kArrivalPrior[i])
      return false;
  }
  for (int i = 0; i < M::kNyN; ++i) {
    if (M::kTerminalOutputState[i] < 0 || M::kTerminalOutputState[i] >= 12) return false;
  }
  return M::kNy == M::kNyN + M::kNu;
}

// A state with the entries the estimator M's sensors measure from `measured`
// and the others from `otherwise` (for the NMHE, which senses all 12: the
// measurement itself). A state no sensor sees is never taken from the
// Measurement, which holds the full state only because the simulator has it.
template <class M>
State sensed(const State& measured, const State& otherwise) {
  State s = otherwise;
  for (int i = 0; i < M::kNyN; ++i) s[M::kTerminalOutputState[i]] = measured[M::kTerminalOutputState[i]];
  return s;
}

// The NMHE's state (solver units) of a state [SI], the two coefficients and
// the disturbances.
template <class M>
typename nmpc::ModelTypes<M, double>::VecX estimator_state(const State& x_si, double KF, double Ktau,
                                                            const Disturbance& d) {
  using EModel = M;
  typename nmpc::ModelTypes<M, double>::VecX x;
  for (int i = 0; i < 12; ++i) x(i) = x_si[i] / EModel::kStateScale[i];
  x(kKF) = KF / EModel::kStateScale[kKF];
  x(kKtau) = Ktau / EModel::kStateScale[kKtau];
  for (int i = 0; i < 4; ++i) x(kFdX + i) = d[i] / EModel::kStateScale[kFdX + i];
  return x;
}

// One sample is one NMHE interval (validate() holds nmhe_every at 1).
constexpr double kSampleS = NmheModel::kIntervalS;

// dz/dt in F_E of a state (ZYX Euler angles, body velocities).
double vertical_speed(const State& x) {
  return -std::sin(x[7]) * x[3] + std::sin(x[6]) * std::cos(x[7]) * x[4] + std::cos(x[6]) * std::cos(x[7]) * x[5];
}

bool finite(const Measurement& z) {
  for (double v : z.state) {
    if (!std::isfinite(v)) return false;
  }
  for (double v : z.applied_input) {
    if (!std::isfinite(v)) return false;
  }
  return true;
}

}  // namespace

template <class EModel, class HM, class LM>
BasicFlightLoop<EModel, HM, LM>::BasicFlightLoop(const FlightLoopSettings& settings) : settings_(settings), settings_error_(validate(settings)) {
  reset();
}

template <class EModel, class HM, class LM>
void BasicFlightLoop<EModel, HM, LM>::inject(InjectedFault fault, int samples, double magnitude) {
  injected_[static_cast<int>(fault)] = std::max(0, samples);
  if (fault == InjectedFault::kEstimateOffset) injected_offset_m_ = magnitude;
}

template <class EModel, class HM, class LM>
void BasicFlightLoop<EModel, HM, LM>::reset() {
  nmhe_.reset();
  high_.reset();
  low_.reset();
  out_ = LoopOutput{};
  out_.KF_estimate = prior_KF();
  out_.Ktau_estimate = prior_Ktau();
  setpoints_m_ = {};
  tick_ = 0;
  airborne_ = false;
  estimator_gap_ = false;
  high_ran_ = low_ran_ = false;
  samples_above_ = 0;
  setpoint_supervisor_ = SetpointSupervisor{};
  innovation_.reset();
  high_plan_ = {};
  low_in_ = {};
  low_local_ = low_stale_ = false;
  low_reset_pending_ = true;
  have_measurement_ = gate_ready_ = false;
  consecutive_outliers_ = at_bound_samples_ = 0;
  failing_samples_ = healthy_samples_ = 0;
  mode_ = FlightMode::kOnGround;
  landed_ = false;
  safe_elapsed_s_ = 0.0;
  last_good_position_m_ = safe_hold_m_ = {};
  safe_psi_rad_ = safe_thrust_N_ = 0.0;
  injected_ = {};
  injected_offset_m_ = 0.0;
}

template <class EModel, class HM, class LM>
double BasicFlightLoop<EModel, HM, LM>::prior_KF() const {
  return EModel::kArrivalPrior[kKF] * settings_.KF_prior_factor * EModel::kStateScale[kKF];
}
template <class EModel, class HM, class LM>
double BasicFlightLoop<EModel, HM, LM>::prior_Ktau() const {
  return EModel::kArrivalPrior[kKtau] * settings_.Ktau_prior_factor * EModel::kStateScale[kKtau];
}

// A fresh window at measurement z, its parameters' prior (K_F, K_tau and the
// disturbances) the latest estimates: at lift-off the prior itself, after a gap
// what was learnt; the states no sensor sees, the latest estimate.
// A prior the NMHE refuses (a non-finite estimate) is replaced by the config's
// priors (and zero for the states no sensor sees); the status is that of the prior finally set (refused only for a
// non-finite z, which the callers never pass).
template <class EModel, class HM, class LM>
nmpc::SolverStatus BasicFlightLoop<EModel, HM, LM>::restart_estimator(const Measurement& z) {
  nmhe_.reset();
  nmpc::SolverStatus st = nmhe_.set_arrival_prior(
      estimator_state<EModel>(sensed<EModel>(z.state, out_.state_estimate), out_.KF_estimate, out_.Ktau_estimate,
                              out_.disturbance_estimate));
  if (st != nmpc::SolverStatus::kSuccess) {
    forget_estimates();
    st = nmhe_.set_arrival_prior(estimator_state<EModel>(sensed<EModel>(z.state, State{}), out_.KF_estimate,
                                                         out_.Ktau_estimate, out_.disturbance_estimate));
  }
  return st;
}

template <class EModel, class HM, class LM>
void BasicFlightLoop<EModel, HM, LM>::forget_estimates() {
  out_.KF_estimate = prior_KF();
  out_.Ktau_estimate = prior_Ktau();
  for (int i = 0; i < 4; ++i) out_.disturbance_estimate[i] = EModel::kArrivalPrior[kFdX + i] * EModel::kStateScale[kFdX + i];
}

// One NMHE interval of the estimate with the NMHE's own model and the command
// the actuators were given.
template <class EModel, class HM, class LM>
State BasicFlightLoop<EModel, HM, LM>::predicted_estimate() const {
  const typename Estimator::VecX x =
      estimator_state<EModel>(out_.state_estimate, out_.KF_estimate, out_.Ktau_estimate, out_.disturbance_estimate);
  typename Estimator::VecX next;
  const typename Estimator::VecU u = Eigen::Map<const typename Estimator::VecU>(out_.command.data());
  using Integrator = nmpc::Rk4Integrator<EModel>;
  Integrator::simulate(x, u, Integrator::VecP::Zero(), Integrator::VecOd::Zero(), next);
  if (!next.allFinite()) return out_.state_estimate;  // hold rather than fly on a NaN
  State p;
  for (int i = 0; i < 12; ++i) p[i] = next(i) * EModel::kStateScale[i];
  return p;
}

template <class EModel, class HM, class LM>
void BasicFlightLoop<EModel, HM, LM>::predict_estimate() { out_.state_estimate = predicted_estimate(); }

template <class EModel, class HM, class LM>
void BasicFlightLoop<EModel, HM, LM>::estimate(const Measurement* z) {
  bool valid = z != nullptr && finite(*z);
  out_.measurement_missing = !valid;
  out_.estimator_restarted = false;
  if (valid) {
    if (!have_measurement_) {
      // The shaping starts where the vehicle is, not at the origin.
      setpoint_supervisor_.restart_at({z->state[0], z->state[1], z->state[2]});
      have_measurement_ = true;
    }
    samples_above_ = z->state[2] > settings_.liftoff_altitude_m ? samples_above_ + 1 : 0;
    if (!airborne_ && !landed_ && samples_above_ >= settings_.liftoff_samples) {
      // Lift-off: start the window at the current measurement and the prior parameters.
      forget_estimates();
      airborne_ = true;
      // Refused: treated as a gap, so the next valid sample restarts it again.
      estimator_gap_ = restart_estimator(*z) != nmpc::SolverStatus::kSuccess;
      gate_ready_ = false;
      innovation_.reset();
    }
  }
  out_.estimator_running = airborne_;
  if (!airborne_) {
    // On the ground the vehicle rests: the estimate is the last valid measurement.
    // (A state no sensor sees: zero, at rest.)
    if (valid) out_.state_estimate = sensed<EModel>(z->state, State{});
    out_.nmhe_status = valid ? nmpc::SolverStatus::kSuccess : nmpc::SolverStatus::kInvalidInput;
    out_.nmhe_qp_iterations = 0;
    if (!valid) out_.health |= kHealthMeasurementMissing;
    return;
  }
  if (!runs(settings_.nmhe_every, tick_)) return;
  const SupervisorSettings& sv = settings_.supervisor;
  // The innovation gate: the measurement against the one-sample prediction of
  // the last estimate (only after an accepted sample: after a gap the window
  // restarts from the measurement anyway).
  if (valid && gate_ready_) {
    const State predicted = predicted_estimate();
    // Position, velocity and attitude: where a glitch shows. Not the body
    // rates: a sudden moment (a rotor failing) moves them by ~1 rad/s per
    // sample, 5 sigma, at once, and refusing them would hide the real motion.
    // Of the estimator's sensors, those that measure these states (all nine
    // for the NMHE), with their weights.
    std::array<double, EModel::kNyN> measured{}, expected{}, weight{};
    int gated = 0;
    for (int i = 0; i < EModel::kNyN; ++i) {
      const int state = EModel::kTerminalOutputState[i];
      if (state >= 9) continue;
      measured[gated] = z->state[state];
      expected[gated] = predicted[state];
      weight[gated++] = EModel::kStageWeight[i];
    }
    const double chi2 = InnovationMonitor::chi2(measured.data(), expected.data(), weight.data(), gated);
    if (chi2 > sv.innovation_gate) {
      valid = false;
      out_.measurement_missing = true;
      out_.health |= kHealthMeasurementOutlier;
      if (++consecutive_outliers_ >= sv.diverged_after_outliers) {
        // Not a glitch: the estimate left the measurements. Start over from
        // the measurement and the prior; what was learnt is not trusted.
        out_.health |= kHealthEstimatorDiverged;
        forget_estimates();
        out_.state_estimate = sensed<EModel>(z->state, predicted);
        estimator_gap_ = true;
        valid = true;
        out_.measurement_missing = false;
        out_.health &= ~kHealthMeasurementOutlier;
        consecutive_outliers_ = 0;
        innovation_.reset();
      }
    } else {
      consecutive_outliers_ = 0;
      out_.innovation = innovation_.add(chi2, sv.innovation_window);
      if (out_.innovation > sv.innovation_limit) out_.health |= kHealthInnovationHigh;
    }
  }
  if (valid && estimator_gap_) {
    if (restart_estimator(*z) == nmpc::SolverStatus::kSuccess) {
      estimator_gap_ = false;
      out_.estimator_restarted = true;
      out_.health |= kHealthEstimatorRestarted;
    } else {
      valid = false;  // no window to run: an estimator failure this sample (kInvalidInput)
    }
  }
  nmpc::SolverStatus st = nmpc::SolverStatus::kInvalidInput;
  if (valid) {
    typename Estimator::VecY y;
    // The estimator's sensors read the states they measure; then the applied input.
    for (int i = 0; i < EModel::kNyN; ++i) y(i) = z->state[EModel::kTerminalOutputState[i]];
    for (int i = 0; i < EModel::kNu; ++i) y(EModel::kNyN + i) = z->applied_input[i];
    st = feedback_first() && nmhe_.prepared() ? nmpc::SolverStatus::kSuccess : nmhe_.preparation();
    if (st == nmpc::SolverStatus::kSuccess) {
      st = nmhe_.push_measurement(y);
      if (st == nmpc::SolverStatus::kInvalidInput) out_.measurement_missing = true;  // implausible
    }
    if (st == nmpc::SolverStatus::kSuccess) st = nmhe_.feedback();
    if (injected(InjectedFault::kEstimatorFailure)) st = nmpc::SolverStatus::kQpFailure;
  }
  typename Estimator::VecX x = Estimator::VecX::Zero();
  if (nmpc::usable(st)) {
    x = nmhe_.state_si();
    if (!x.allFinite()) {
      out_.health |= kHealthNonFiniteOutput;
      st = nmpc::SolverStatus::kNumericalError;
    }
  }
  out_.nmhe_status = st;
  out_.nmhe_qp_iterations = nmhe_.qp_iterations();
  if (out_.measurement_missing) {
    out_.health |= kHealthMeasurementMissing;
    predict_estimate();
    estimator_gap_ = true;
    // A refused outlier keeps the gate on (a run of them is a divergence); a
    // sample that did not come, or came broken, turns it off until the window
    // has restarted (the prediction over a dropout drifts).
    if (!(out_.health & kHealthMeasurementOutlier)) gate_ready_ = false;
  } else if (nmpc::usable(st)) {
    for (int i = 0; i < 12; ++i) out_.state_estimate[i] = x(i);
    out_.KF_estimate = x(kKF);
    out_.Ktau_estimate = x(kKtau);
    for (int i = 0; i < 4; ++i) out_.disturbance_estimate[i] = x(kFdX + i);
    if (injected(InjectedFault::kEstimateOffset)) out_.state_estimate[0] += injected_offset_m_;
    gate_ready_ = true;
  } else {
    // The NMHE failed on a valid measurement: bridge by prediction, restart the window.
    out_.health |= kHealthNmheFailed;
    predict_estimate();
    estimator_gap_ = true;
    gate_ready_ = false;
  }
  // A coefficient pinned at an NMHE bound: the plant is outside what the
  // estimator may believe (flagged, flown on).
  const double kf = out_.KF_estimate / EModel::kStateScale[kKF], kt = out_.Ktau_estimate / EModel::kStateScale[kKtau];
  const double margin = 1e-3;
  const bool at_bound = kf <= EModel::kStateMin[kKF] + margin || kf >= EModel::kStateMax[kKF] - margin ||
                        kt <= EModel::kStateMin[kKtau] + margin || kt >= EModel::kStateMax[kKtau] - margin;
  at_bound_samples_ = at_bound ? at_bound_samples_ + 1 : 0;
  if (at_bound_samples_ * kSampleS > sv.parameter_at_bound_s) out_.health |= kHealthParameterAtBound;
}

// The set-points the H-NMPC tracks this sample: the user's, supervised, in
// normal flight; the safe mode's own hold or descent otherwise.
template <class EModel, class HM, class LM>
void BasicFlightLoop<EModel, HM, LM>::supervise_setpoints(SetpointOrigin origin) {
  if (origin == SetpointOrigin::kFailsafe && mode_ != FlightMode::kSafeHold && mode_ != FlightMode::kSafeDescent) {
    setpoint_supervisor_.follow(setpoints_m_[0]);
  } else if (mode_ == FlightMode::kSafeHold || mode_ == FlightMode::kSafeDescent) {
    for (int k = 0; k <= HModel::kN; ++k) {
      const double t = safe_elapsed_s_ + k * HModel::kIntervalS;
      const double descent = std::max(0.0, t - settings_.supervisor.safe_hold_s) * settings_.supervisor.safe_descent_m_s;
      // Down to below the ground, so that the vehicle settles on it.
      setpoints_m_[k] = {safe_hold_m_[0], safe_hold_m_[1], std::max(safe_hold_m_[2] - descent, -0.5)};
    }
    setpoint_supervisor_.follow(setpoints_m_[0]);
  } else {
    if (!setpoint_supervisor_.started()) {
      setpoint_supervisor_.restart_at({out_.state_estimate[0], out_.state_estimate[1], out_.state_estimate[2]});
    }
    out_.health |= setpoint_supervisor_.supervise(settings_.supervisor, setpoints_m_.data(), HModel::kN + 1, kSampleS,
                                                  HModel::kIntervalS);
  }
  out_.setpoint_m = setpoints_m_[0];
}

template <class EModel, class HM, class LM>
nmpc::SolverStatus BasicFlightLoop<EModel, HM, LM>::prepare_high(int ahead) {
  const State& x = out_.state_estimate;
  typename HighSolver::VecOd od;
  od << x[9], x[10], x[11], out_.command[3], out_.low_share[0], out_.low_share[1], out_.low_share[2],
      out_.disturbance_estimate[0], out_.disturbance_estimate[1];
  nmpc::SolverStatus st =
      detail::first_failure({high_.set_parameters(typename HighSolver::VecP(out_.KF_estimate)), high_.set_online_data(od)});
  // Stage k tracks the set-point due k intervals ahead (the mission is known in
  // advance, so the controller sees a step coming over its horizon).
  typename HighSolver::VecY y;
  for (int i = 0; i < HModel::kNy; ++i) y(i) = HModel::kStageReference[i];
  {
    typename HighSolver::VecOd od_rest = od, od_undisturbed;
    od_rest.template head<3>().setZero();  // at rest: no body rates
    od_undisturbed = od_rest;
    od_undisturbed.template segment<2>(kHighFdX).setZero();
    typename HighSolver::VecX x_rest = HighSolver::VecX::Zero();
    // The attitude is commanded (phi, theta, Fz move; yaw is the user's).
    const auto u_ref = detail::offset_free_input_reference<HM>(x_rest, typename HighSolver::VecP(out_.KF_estimate), od_rest,
                                                           od_undisturbed, {true, true, false, true});
    y.template tail<HModel::kNu>() = u_ref.template cast<typename HighSolver::Scalar>();
  }
  // Prepared for a sample `ahead` samples from the set-points' (the next one in
  // prepare()): node k is then set-point k + ahead (sample = interval), the last held.
  for (int k = 0; k < HModel::kN; ++k) {
    for (int i = 0; i < 3; ++i) y(i) = setpoints_m_[std::min(k + ahead, HModel::kN)][i];
    st = detail::first_failure({st, high_.set_reference(k, y)});
  }
  typename HighSolver::VecYN yN;
  for (int i = 0; i < HModel::kNyN; ++i) yN(i) = HModel::kTerminalReference[i];
  for (int i = 0; i < 3; ++i) yN(i) = setpoints_m_[HModel::kN][i];
  st = detail::first_failure({st, high_.set_terminal_reference(yN)});
  return st == nmpc::SolverStatus::kSuccess ? high_.preparation() : st;
}

template <class EModel, class HM, class LM>
void BasicFlightLoop<EModel, HM, LM>::feedback_high() {
  // The loop's estimate (double), in the controller's scalar.
  const typename HighSolver::VecX x0 = Eigen::Map<const typename nmpc::ModelTypes<HM, double>::VecX>(out_.state_estimate.data())
                                           .template cast<typename HighSolver::Scalar>();
  nmpc::SolverStatus st = feedback_first() && high_.prepared() ? nmpc::SolverStatus::kSuccess : prepare_high(0);
  if (st == nmpc::SolverStatus::kSuccess) st = high_.feedback(x0);
  if (injected(InjectedFault::kHighFailure)) st = nmpc::SolverStatus::kQpFailure;
  std::array<double, 4> u0{};
  for (int i = 0; i < 4; ++i) u0[i] = high_.u(0)(i);
  if (nmpc::usable(st) && injected(InjectedFault::kHighNonFinite)) u0[0] = std::nan("");
  if (nmpc::usable(st) && !detail::all_finite(u0)) {
    out_.health |= kHealthNonFiniteOutput;
    st = nmpc::SolverStatus::kNumericalError;
  }
  out_.h_nmpc_status = st;
  out_.h_nmpc_qp_iterations = high_.qp_iterations();
  if (st == nmpc::SolverStatus::kSuccess) {
    out_.high_command = u0;
    high_plan_.keep(high_);
  } else {
    // Not converged or failed: the previous plan, shifted to now.
    out_.health |= kHealthHighFallback;
    if (const std::array<double, 4>* planned = high_plan_.shifted()) {
      out_.high_command = *planned;
    } else if (mode_ == FlightMode::kSafeHold || mode_ == FlightMode::kSafeDescent) {
      out_.high_command = safe_hold_command();
    }  // else: hold the last command
  }
  settle_trajectory(high_, st, x0, !feedback_first());
}

// The L-NMPC's input of this sample (tricopter/low_level_data.hpp): roll and
// pitch of the H-NMPC's command held inside the attitude envelope, away from
// the Euler singularity; the allocation's Omega*; the NMHE's estimates.
template <class EModel, class HM, class LM>
void BasicFlightLoop<EModel, HM, LM>::make_low_level_input() {
  LowLevelInput& in = low_in_;
  const double lim = settings_.supervisor.max_attitude_rad;
  for (int i = 0; i < 3; ++i) in.attitude_rad[i] = out_.high_command[i];
  for (int i = 0; i < 2; ++i) {
    const double c = std::clamp(in.attitude_rad[i], -lim, lim);
    if (c != in.attitude_rad[i]) out_.health |= kHealthAttitudeLimited;
    in.attitude_rad[i] = c;
  }
  in.high_share_rad_s = out_.high_share;
  in.KF = out_.KF_estimate;
  in.Ktau = out_.Ktau_estimate;
  in.moment_disturbance_Nm = {out_.disturbance_estimate[2], out_.disturbance_estimate[3]};
  for (int i = 0; i < 6; ++i) in.attitude_state[i] = out_.state_estimate[6 + i];
  std::uint8_t f = 0;
  if (low_ran_) f |= kLowRun;
  if (feedback_first()) f |= kLowFeedbackFirst;
  if (feedback_first() && runs(settings_.l_nmpc_every, tick_ + 1)) f |= kLowPrepareNext;
  if (low_reset_pending_) f |= kLowReset;
  if (injected(InjectedFault::kLowFailure)) f |= kLowInjectFailure;
  if (injected(InjectedFault::kLowNonFinite)) f |= kLowInjectNonFinite;
  in.flags = f;
}

// The safe mode's attitude and thrust when the H-NMPC has no plan left: near
// level (the H-NMPC's trim roll, which balances the tilted back rotor's side
// force), a PD hold of the set-point (hold position, or the descent) of its own.
template <class EModel, class HM, class LM>
std::array<double, 4> BasicFlightLoop<EModel, HM, LM>::safe_hold_command() const {
  constexpr double kG = 9.81, kP = 1.0, kD = 1.5, kTilt = 0.2;  // [m/s^2], [1/s^2], [1/s], [rad]
  const State& x = out_.state_estimate;
  const double cph = std::cos(x[6]), sph = std::sin(x[6]), cth = std::cos(x[7]), sth = std::sin(x[7]);
  const double cps = std::cos(x[8]), sps = std::sin(x[8]);
  // Earth-frame horizontal velocity (ZYX Euler angles).
  const double vx = cth * cps * x[3] + (sph * sth * cps - cph * sps) * x[4] + (cph * sth * cps + sph * sps) * x[5];
  const double vy = cth * sps * x[3] + (sph * sth * sps + cph * cps) * x[4] + (cph * sth * sps - sph * cps) * x[5];
  const double ax = kP * (setpoints_m_[0][0] - x[0]) - kD * vx, ay = kP * (setpoints_m_[0][1] - x[1]) - kD * vy;
  // In the heading frame: pitch accelerates forward, roll to the left negatively.
  const double forward = cps * ax + sps * ay, left = -sps * ax + cps * ay;
  const double theta = std::clamp(forward / kG, -kTilt, kTilt);
  const double phi = HModel::kStageReference[6] + std::clamp(-left / kG, -kTilt, kTilt);
  const double dz = setpoints_m_[0][2] - x[2];
  const double thrust = safe_thrust_N_ + settings_.mass_kg * (2.0 * dz - 2.5 * vertical_speed(x));
  return {phi, theta, safe_psi_rad_, std::clamp(thrust, HModel::kControlMin[3], HModel::kControlMax[3])};
}

// Solver health -> mode, after this sample's solvers ran.
template <class EModel, class HM, class LM>
void BasicFlightLoop<EModel, HM, LM>::update_mode() {
  const bool failed = !nmpc::usable(out_.nmhe_status) && !out_.measurement_missing && airborne_;
  const bool sample_failed =
      failed || (out_.health & (kHealthHighFallback | kHealthLowFallback | kHealthLowLinkLost)) != 0;
  failing_samples_ = sample_failed ? failing_samples_ + 1 : 0;
  // Healthy: every solver usable on a measured (not predicted) sample.
  healthy_samples_ = sample_failed || out_.measurement_missing ? 0 : healthy_samples_ + 1;
  if (!sample_failed && airborne_) {
    last_good_position_m_ = {out_.state_estimate[0], out_.state_estimate[1], out_.state_estimate[2]};
  }
  const SupervisorSettings& sv = settings_.supervisor;
  switch (mode_) {
    case FlightMode::kOnGround:
      if (airborne_) mode_ = FlightMode::kNormal;
      break;
    case FlightMode::kNormal:
      if (failing_samples_ >= sv.safe_mode_after_failures) {
        mode_ = FlightMode::kSafeHold;
        safe_elapsed_s_ = 0.0;
        safe_hold_m_ = last_good_position_m_;
        safe_psi_rad_ = out_.state_estimate[8];
        safe_thrust_N_ = high_plan_.valid ? high_plan_.u[0][3] : HModel::kStageReference[9];
        healthy_samples_ = 0;
      }
      break;
    case FlightMode::kSafeHold:
    case FlightMode::kSafeDescent:
      safe_elapsed_s_ += kSampleS;
      if (healthy_samples_ >= sv.recovery_samples) {
        mode_ = FlightMode::kNormal;
      } else if (safe_elapsed_s_ >= sv.safe_hold_s) {
        mode_ = FlightMode::kSafeDescent;
        // On the ground: the measured altitude is down and the vehicle is slow.
        if (out_.state_estimate[2] < settings_.liftoff_altitude_m && std::fabs(vertical_speed(out_.state_estimate)) < 0.1 &&
            !out_.measurement_missing) {
          mode_ = FlightMode::kOnGround;
          landed_ = true;
          airborne_ = false;
        }
      }
      break;
  }
}

template <class EModel, class HM, class LM>
const LowLevelInput* BasicFlightLoop<EModel, HM, LM>::feedback_to_low_level(const Measurement* z,
                                                                           const PositionPreview& setpoints_m,
                                                                           SetpointOrigin origin) {
  const std::uint64_t t0 = nmpc::now_ns();
  feedback_t0_ns_ = t0;
  out_.health = 0;
  low_local_ = false;
  if (settings_error_ != nullptr) {  // refusing: idle
    out_.command = {};
    out_.nmhe_status = out_.h_nmpc_status = out_.l_nmpc_status = nmpc::SolverStatus::kInvalidInput;
    ++tick_;
    return nullptr;
  }
  setpoints_m_ = setpoints_m;
  estimate(z);
  supervise_setpoints(origin);
  const std::uint64_t t1 = nmpc::now_ns();
  out_.nmhe_us = 1e-3 * static_cast<double>(t1 - t0);
  if (landed_) {
    // Landed by the safe mode: idle until reset().
    out_.command = {};
    out_.high_share = out_.low_share = {};
    out_.low_tilt_rad = 0.0;
    out_.mode = mode_;
    out_.h_nmpc_us = out_.allocation_us = out_.l_nmpc_us = 0.0;
    out_.feedback_us = out_.loop_us = elapsed_us(t0);
    out_.prepare_us = 0.0;
    high_ran_ = low_ran_ = false;
    for (int& n : injected_) n = std::max(0, n - 1);
    ++tick_;
    return nullptr;
  }
  high_ran_ = runs(settings_.h_nmpc_every, tick_);
  if (high_ran_) feedback_high();
  const std::uint64_t t2 = nmpc::now_ns();
  out_.h_nmpc_us = 1e-3 * static_cast<double>(t2 - t1);
  // Allocation with the estimated K_F and the current tilt (the last command's).
  out_.high_share = allocate_thrust(out_.high_command[3], out_.KF_estimate, out_.command[3]);
  low_ran_ = runs(settings_.l_nmpc_every, tick_);
  make_low_level_input();
  low_t0_ns_ = nmpc::now_ns();
  out_.allocation_us = 1e-3 * static_cast<double>(low_t0_ns_ - t2);
  return &low_in_;
}

template <class EModel, class HM, class LM>
const LoopOutput& BasicFlightLoop<EModel, HM, LM>::feedback(const Measurement* z, const PositionPreview& setpoints_m,
                                                            SetpointOrigin origin) {
  const LowLevelInput* in = feedback_to_low_level(z, setpoints_m, origin);
  if (in == nullptr) return out_;
  LowLevelOutput low;
  if (low_ran_) low = low_.feedback(*in);
  low_local_ = true;
  low_reset_pending_ = false;
  return complete_feedback(low);
}

template <class EModel, class HM, class LM>
const LoopOutput& BasicFlightLoop<EModel, HM, LM>::feedback_from_low_level(const LowLevelOutput* low) {
  LowLevelOutput own;
  if (low == nullptr) {
    // The remote L-NMPC is silent: this loop's own flies the sample, from a
    // fresh start the first time (its last preparation is of long ago).
    if (!low_stale_) low_.reset();
    low_stale_ = true;
    if (low_ran_) own = low_.feedback(low_in_);
    low_local_ = true;
    low = &own;
    out_.health |= kHealthLowLinkLost;
  } else {
    low_stale_ = false;
    low_reset_pending_ = false;
  }
  return complete_feedback(*low);
}

// The rest of a sample after the L-NMPC: its result, the combined command, the mode.
template <class EModel, class HM, class LM>
const LoopOutput& BasicFlightLoop<EModel, HM, LM>::complete_feedback(const LowLevelOutput& low) {
  if (low_ran_) {
    out_.l_nmpc_status = low.status;
    out_.l_nmpc_qp_iterations = low.qp_iterations;
    out_.health |= low.health;
    out_.low_share = low.low_share_rad_s;
    out_.low_tilt_rad = low.tilt_rad;
  }
  out_.l_nmpc_us = elapsed_us(low_t0_ns_);
  const RotorSpeeds omega = combine_shares(out_.high_share, out_.low_share, settings_.rotor_speed_max_rad_s);
  for (int i = 0; i < 3; ++i) {
    const double wanted = std::sqrt(out_.high_share[i] * out_.high_share[i] + out_.low_share[i] * out_.low_share[i]);
    if (omega[i] < wanted * (1.0 - 1e-12)) out_.health |= kHealthCommandSaturated;
  }
  Input command{omega[0], omega[1], omega[2], std::clamp(out_.low_tilt_rad, -settings_.tilt_max_rad, settings_.tilt_max_rad)};
  if (command[3] != out_.low_tilt_rad) out_.health |= kHealthCommandSaturated;
  if (detail::all_finite(command)) {
    out_.command = command;
  } else {
    out_.health |= kHealthNonFiniteOutput;  // the last command is held
  }
  update_mode();
  if (mode_ == FlightMode::kSafeHold || mode_ == FlightMode::kSafeDescent) out_.health |= kHealthSafeMode;
  out_.mode = mode_;
  out_.feedback_us = elapsed_us(feedback_t0_ns_);
  out_.prepare_us = 0.0;
  out_.loop_us = out_.feedback_us;
  for (int& n : injected_) n = std::max(0, n - 1);
  ++tick_;
  return out_;
}

template <class EModel, class HM, class LM>
void BasicFlightLoop<EModel, HM, LM>::prepare() {
  if (!feedback_first() || settings_error_ != nullptr) return;
  // tick_ is the next sample's now: prepare the solvers that run in it.
  const std::uint64_t t0 = nmpc::now_ns();
  // The statuses of these preparations are not lost: a failed one leaves its
  // solver unprepared, so the feedback prepares again and checks that status.
  if (airborne_ && !estimator_gap_ && runs(settings_.nmhe_every, tick_)) (void)nmhe_.preparation();
  const std::uint64_t t1 = nmpc::now_ns();
  if (high_ran_ && trajectory_kept(out_.h_nmpc_status)) high_.shift();
  high_ran_ = false;
  if (!landed_ && runs(settings_.h_nmpc_every, tick_)) (void)prepare_high(1);
  const std::uint64_t t2 = nmpc::now_ns();
  if (low_local_) {
    LowLevelInput in = low_in_;
    if (landed_) in.flags &= static_cast<std::uint8_t>(~kLowPrepareNext);
    low_.prepare(in);
  }
  low_ran_ = low_local_ = false;
  const std::uint64_t t3 = nmpc::now_ns();
  out_.nmhe_us += 1e-3 * static_cast<double>(t1 - t0);
  out_.h_nmpc_us += 1e-3 * static_cast<double>(t2 - t1);
  out_.l_nmpc_us += 1e-3 * static_cast<double>(t3 - t2);
  out_.prepare_us = 1e-3 * static_cast<double>(t3 - t0);
  out_.loop_us = out_.feedback_us + out_.prepare_us;
}

template <class EModel, class HM, class LM>
void BasicFlightLoop<EModel, HM, LM>::skip(int samples) {
  if (samples <= 0) return;
  if (airborne_) {
    for (int i = 0; i < samples; ++i) predict_estimate();
    estimator_gap_ = true;
    gate_ready_ = false;
  }
  if (mode_ == FlightMode::kSafeHold || mode_ == FlightMode::kSafeDescent) safe_elapsed_s_ += samples * kSampleS;
  tick_ += samples;
}

template <class EModel, class HM, class LM>
const LoopOutput& BasicFlightLoop<EModel, HM, LM>::step(const Measurement* z, const PositionPreview& setpoints_m) {
  feedback(z, setpoints_m);
  prepare();
  return out_;
}

}  // namespace tricopter
