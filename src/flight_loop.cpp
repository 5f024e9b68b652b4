#include "tricopter/flight_loop.hpp"

#include "nmpc/clock.hpp"
#include "nmpc/rk4.hpp"

#include <algorithm>
#include <cmath>

namespace tricopter {
namespace {

using HModel = nmpc_generated::h_nmpc::Model;
using LModel = nmpc_generated::l_nmpc::Model;
using EModel = nmpc_generated::nmhe::Model;

double elapsed_us(std::uint64_t since_ns) { return 1e-3 * static_cast<double>(nmpc::now_ns() - since_ns); }

// The NMHE's state (solver units) of a state [SI] and the two coefficients.
FlightLoop::Estimator::VecX estimator_state(const State& x_si, double KF, double Ktau) {
  FlightLoop::Estimator::VecX x;
  for (int i = 0; i < 12; ++i) x(i) = x_si[i] / EModel::kStateScale[i];
  x(12) = KF / EModel::kStateScale[12];
  x(13) = Ktau / EModel::kStateScale[13];
  return x;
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

FlightLoop::FlightLoop(const FlightLoopSettings& settings) : settings_(settings) { reset(); }

void FlightLoop::reset() {
  nmhe_.reset();
  high_.reset();
  low_.reset();
  out_ = LoopOutput{};
  out_.KF_estimate = EModel::kArrivalPrior[12] * EModel::kStateScale[12];
  out_.Ktau_estimate = EModel::kArrivalPrior[13] * EModel::kStateScale[13];
  setpoints_m_ = {};
  tick_ = 0;
  airborne_ = false;
  estimator_gap_ = false;
  high_ran_ = low_ran_ = false;
  samples_above_ = 0;
}

// A fresh window at measurement z, its parameters' prior (K_F, K_tau) the
// latest estimates: at lift-off the prior itself, after a gap what was learnt.
void FlightLoop::restart_estimator(const Measurement& z) {
  nmhe_.reset();
  nmhe_.set_arrival_prior(estimator_state(z.state, out_.KF_estimate, out_.Ktau_estimate));
}

// One NMHE interval of the estimate with the NMHE's own model and the command
// the actuators were given.
void FlightLoop::predict_estimate() {
  const Estimator::VecX x = estimator_state(out_.state_estimate, out_.KF_estimate, out_.Ktau_estimate);
  Estimator::VecX next;
  const Estimator::VecU u = Eigen::Map<const Estimator::VecU>(out_.command.data());
  using Integrator = nmpc::Rk4Integrator<EModel>;
  Integrator::simulate(x, u, Integrator::VecP::Zero(), Integrator::VecOd::Zero(), next);
  if (!next.allFinite()) return;  // hold rather than fly on a NaN
  for (int i = 0; i < 12; ++i) out_.state_estimate[i] = next(i) * EModel::kStateScale[i];
}

void FlightLoop::estimate(const Measurement* z) {
  const bool valid = z != nullptr && finite(*z);
  out_.measurement_missing = !valid;
  out_.estimator_restarted = false;
  if (valid) {
    samples_above_ = z->state[2] > settings_.liftoff_altitude_m ? samples_above_ + 1 : 0;
    if (!airborne_ && samples_above_ >= settings_.liftoff_samples) {
      // Lift-off: start the window at the current measurement and the prior parameters.
      out_.KF_estimate = EModel::kArrivalPrior[12] * EModel::kStateScale[12];
      out_.Ktau_estimate = EModel::kArrivalPrior[13] * EModel::kStateScale[13];
      restart_estimator(*z);
      airborne_ = true;
      estimator_gap_ = false;
    }
  }
  out_.estimator_running = airborne_;
  if (!airborne_) {
    // On the ground the vehicle rests: the estimate is the last valid measurement.
    if (valid) out_.state_estimate = z->state;
    out_.nmhe_status = valid ? nmpc::SolverStatus::kSuccess : nmpc::SolverStatus::kInvalidInput;
    out_.nmhe_qp_iterations = 0;
    return;
  }
  if (!runs(settings_.nmhe_every, tick_)) return;
  if (valid && estimator_gap_) {
    restart_estimator(*z);
    estimator_gap_ = false;
    out_.estimator_restarted = true;
  }
  nmpc::SolverStatus st = nmpc::SolverStatus::kInvalidInput;
  if (valid) {
    Estimator::VecY y;
    for (int i = 0; i < 12; ++i) y(i) = z->state[i];
    for (int i = 0; i < 4; ++i) y(12 + i) = z->applied_input[i];
    st = feedback_first() && nmhe_.prepared() ? nmpc::SolverStatus::kSuccess : nmhe_.preparation();
    if (st == nmpc::SolverStatus::kSuccess) {
      st = nmhe_.push_measurement(y);
      if (st == nmpc::SolverStatus::kInvalidInput) out_.measurement_missing = true;  // implausible
    }
    if (st == nmpc::SolverStatus::kSuccess) st = nmhe_.feedback();
  }
  out_.nmhe_status = st;
  out_.nmhe_qp_iterations = nmhe_.qp_iterations();
  if (out_.measurement_missing) {
    predict_estimate();
    estimator_gap_ = true;
  } else if (nmpc::usable(st)) {
    const Estimator::VecX x = nmhe_.state_si();
    for (int i = 0; i < 12; ++i) out_.state_estimate[i] = x(i);
    out_.KF_estimate = x(12);
    out_.Ktau_estimate = x(13);
  }
  // Otherwise the last estimate is held (the NMHE failed).
}

nmpc::SolverStatus FlightLoop::prepare_high(int ahead) {
  const State& x = out_.state_estimate;
  high_.set_parameters(HighSolver::VecP(out_.KF_estimate));
  HighSolver::VecOd od;
  od << x[9], x[10], x[11], out_.command[3], out_.low_share[0], out_.low_share[1], out_.low_share[2];
  high_.set_online_data(od);
  // Stage k tracks the set-point due k intervals ahead (the mission is known in
  // advance, so the controller sees a step coming over its horizon).
  HighSolver::VecY y;
  for (int i = 0; i < HModel::kNy; ++i) y(i) = HModel::kStageReference[i];
  // Prepared for a sample `ahead` samples from the set-points' (the next one in
  // prepare()): node k is then set-point k + ahead (sample = interval), the last held.
  for (int k = 0; k < HModel::kN; ++k) {
    for (int i = 0; i < 3; ++i) y(i) = setpoints_m_[std::min(k + ahead, HModel::kN)][i];
    high_.set_reference(k, y);
  }
  HighSolver::VecYN yN;
  for (int i = 0; i < HModel::kNyN; ++i) yN(i) = HModel::kTerminalReference[i];
  for (int i = 0; i < 3; ++i) yN(i) = setpoints_m_[HModel::kN][i];
  high_.set_terminal_reference(yN);
  return high_.preparation();
}

void FlightLoop::feedback_high() {
  const HighSolver::VecX x0 = Eigen::Map<const HighSolver::VecX>(out_.state_estimate.data());
  nmpc::SolverStatus st = feedback_first() && high_.prepared() ? nmpc::SolverStatus::kSuccess : prepare_high(0);
  if (st == nmpc::SolverStatus::kSuccess) st = high_.feedback(x0);
  out_.h_nmpc_status = st;
  out_.h_nmpc_qp_iterations = high_.qp_iterations();
  if (nmpc::usable(st)) {
    for (int i = 0; i < 4; ++i) out_.high_command[i] = high_.u(0)(i);
    if (!feedback_first()) high_.shift();
  } else {
    high_.initialize_state(x0);  // start over from the estimate; hold the last command
  }
}

nmpc::SolverStatus FlightLoop::prepare_low() {
  low_.set_parameters(LowSolver::VecP(out_.KF_estimate, out_.Ktau_estimate));
  low_.set_online_data(LowSolver::VecOd(out_.high_share[0], out_.high_share[1], out_.high_share[2]));
  // References: the H-NMPC's attitude command on every stage (spec section 3).
  // Its planned attitude stage by stage decays over the horizon as the H-NMPC
  // expects the vehicle to respond at once; the L-NMPC then rolled to a third
  // of the command and the position steps took 40 % longer (y RMSE 0.250 vs
  // 0.186 m on the square scenario).
  LowSolver::VecY y;
  for (int i = 0; i < LModel::kNy; ++i) y(i) = LModel::kStageReference[i];
  for (int i = 0; i < 3; ++i) y(i) = out_.high_command[i];
  low_.set_reference(y);
  LowSolver::VecYN yN = LowSolver::VecYN::Zero();
  for (int i = 0; i < 3; ++i) yN(i) = out_.high_command[i];
  low_.set_terminal_reference(yN);
  return low_.preparation();
}

void FlightLoop::feedback_low() {
  const LowSolver::VecX x0 = Eigen::Map<const LowSolver::VecX>(out_.state_estimate.data() + 6);
  nmpc::SolverStatus st = feedback_first() && low_.prepared() ? nmpc::SolverStatus::kSuccess : prepare_low();
  if (st == nmpc::SolverStatus::kSuccess) st = low_.feedback(x0);
  out_.l_nmpc_status = st;
  out_.l_nmpc_qp_iterations = low_.qp_iterations();
  if (nmpc::usable(st)) {
    for (int i = 0; i < 3; ++i) out_.low_share[i] = low_.u(0)(i);
    out_.low_tilt_rad = low_.u(0)(3);
    if (!feedback_first()) low_.shift();
  } else {
    low_.initialize_state(x0);
  }
}

const LoopOutput& FlightLoop::feedback(const Measurement* z, const PositionPreview& setpoints_m) {
  const std::uint64_t t0 = nmpc::now_ns();
  setpoints_m_ = setpoints_m;
  estimate(z);
  const std::uint64_t t1 = nmpc::now_ns();
  out_.nmhe_us = 1e-3 * static_cast<double>(t1 - t0);
  high_ran_ = runs(settings_.h_nmpc_every, tick_);
  if (high_ran_) feedback_high();
  const std::uint64_t t2 = nmpc::now_ns();
  out_.h_nmpc_us = 1e-3 * static_cast<double>(t2 - t1);
  // Allocation with the estimated K_F and the current tilt (the last command's).
  out_.high_share = allocate_thrust(out_.high_command[3], out_.KF_estimate, out_.command[3]);
  const std::uint64_t t3 = nmpc::now_ns();
  out_.allocation_us = 1e-3 * static_cast<double>(t3 - t2);
  low_ran_ = runs(settings_.l_nmpc_every, tick_);
  if (low_ran_) feedback_low();
  out_.l_nmpc_us = elapsed_us(t3);
  const RotorSpeeds omega = combine_shares(out_.high_share, out_.low_share, settings_.rotor_speed_max_rad_s);
  std::copy(omega.begin(), omega.end(), out_.command.begin());
  out_.command[3] = std::clamp(out_.low_tilt_rad, -settings_.tilt_max_rad, settings_.tilt_max_rad);
  out_.feedback_us = elapsed_us(t0);
  out_.prepare_us = 0.0;
  out_.loop_us = out_.feedback_us;
  ++tick_;
  return out_;
}

void FlightLoop::prepare() {
  if (!feedback_first()) return;
  // tick_ is the next sample's now: prepare the solvers that run in it.
  const std::uint64_t t0 = nmpc::now_ns();
  if (airborne_ && !estimator_gap_ && runs(settings_.nmhe_every, tick_)) nmhe_.preparation();
  const std::uint64_t t1 = nmpc::now_ns();
  if (high_ran_ && nmpc::usable(out_.h_nmpc_status)) high_.shift();
  high_ran_ = false;
  if (runs(settings_.h_nmpc_every, tick_)) prepare_high(1);
  const std::uint64_t t2 = nmpc::now_ns();
  if (low_ran_ && nmpc::usable(out_.l_nmpc_status)) low_.shift();
  low_ran_ = false;
  if (runs(settings_.l_nmpc_every, tick_)) prepare_low();
  const std::uint64_t t3 = nmpc::now_ns();
  out_.nmhe_us += 1e-3 * static_cast<double>(t1 - t0);
  out_.h_nmpc_us += 1e-3 * static_cast<double>(t2 - t1);
  out_.l_nmpc_us += 1e-3 * static_cast<double>(t3 - t2);
  out_.prepare_us = 1e-3 * static_cast<double>(t3 - t0);
  out_.loop_us = out_.feedback_us + out_.prepare_us;
}

void FlightLoop::skip(int samples) {
  if (samples <= 0) return;
  if (airborne_) {
    for (int i = 0; i < samples; ++i) predict_estimate();
    estimator_gap_ = true;
  }
  tick_ += samples;
}

const LoopOutput& FlightLoop::step(const Measurement* z, const PositionPreview& setpoints_m) {
  feedback(z, setpoints_m);
  prepare();
  return out_;
}

}  // namespace tricopter
