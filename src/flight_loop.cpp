#include "tricopter/flight_loop.hpp"

#include "nmpc/clock.hpp"

#include <algorithm>
#include <cmath>

namespace tricopter {
namespace {

using HModel = nmpc_generated::h_nmpc::Model;
using LModel = nmpc_generated::l_nmpc::Model;
using EModel = nmpc_generated::nmhe::Model;

double elapsed_us(std::uint64_t since_ns) { return 1e-3 * static_cast<double>(nmpc::now_ns() - since_ns); }

}  // namespace

FlightLoop::FlightLoop(const FlightLoopSettings& settings) : settings_(settings) { reset(); }

void FlightLoop::reset() {
  nmhe_.reset();
  high_.reset();
  low_.reset();
  out_ = LoopOutput{};
  out_.KF_estimate = EModel::kArrivalPrior[12] * EModel::kStateScale[12];
  out_.Ktau_estimate = EModel::kArrivalPrior[13] * EModel::kStateScale[13];
  tick_ = 0;
  airborne_ = false;
  samples_above_ = 0;
}

void FlightLoop::estimate(const Measurement& z) {
  samples_above_ = z.state[2] > settings_.liftoff_altitude_m ? samples_above_ + 1 : 0;
  if (!airborne_ && samples_above_ >= settings_.liftoff_samples) {
    // Lift-off: start the window at the current measurement and the prior parameters.
    Estimator::VecX x0;
    for (int i = 0; i < 12; ++i) x0(i) = z.state[i] / EModel::kStateScale[i];
    x0(12) = EModel::kArrivalPrior[12];
    x0(13) = EModel::kArrivalPrior[13];
    nmhe_.reset();
    nmhe_.set_arrival_prior(x0);
    airborne_ = true;
  }
  out_.estimator_running = airborne_;
  if (!airborne_) {
    out_.state_estimate = z.state;
    out_.nmhe_status = nmpc::SolverStatus::kSuccess;
    out_.nmhe_qp_iterations = 0;
    return;
  }
  if (tick_ % settings_.nmhe_every != 0) return;
  Estimator::VecY y;
  for (int i = 0; i < 12; ++i) y(i) = z.state[i];
  for (int i = 0; i < 4; ++i) y(12 + i) = z.applied_input[i];
  out_.nmhe_status = nmhe_.preparation();
  if (out_.nmhe_status == nmpc::SolverStatus::kSuccess) out_.nmhe_status = nmhe_.push_measurement(y);
  if (out_.nmhe_status == nmpc::SolverStatus::kSuccess) out_.nmhe_status = nmhe_.feedback();
  out_.nmhe_qp_iterations = nmhe_.qp_iterations();
  if (nmpc::usable(out_.nmhe_status)) {
    const Estimator::VecX x = nmhe_.state_si();
    for (int i = 0; i < 12; ++i) out_.state_estimate[i] = x(i);
    out_.KF_estimate = x(12);
    out_.Ktau_estimate = x(13);
  }
  // Otherwise the last estimate is held (the NMHE refused the sample or failed).
}

void FlightLoop::run_high(const PositionPreview& setpoints_m) {
  if (tick_ % settings_.h_nmpc_every != 0) return;
  const State& x = out_.state_estimate;
  high_.set_parameters(HighSolver::VecP(out_.KF_estimate));
  HighSolver::VecOd od;
  od << x[9], x[10], x[11], out_.command[3], out_.low_share[0], out_.low_share[1], out_.low_share[2];
  high_.set_online_data(od);
  // Stage k tracks the set-point due k intervals ahead (the mission is known in
  // advance, so the controller sees a step coming over its horizon).
  HighSolver::VecY y;
  for (int i = 0; i < HModel::kNy; ++i) y(i) = HModel::kStageReference[i];
  for (int k = 0; k < HModel::kN; ++k) {
    for (int i = 0; i < 3; ++i) y(i) = setpoints_m[k][i];
    high_.set_reference(k, y);
  }
  HighSolver::VecYN yN;
  for (int i = 0; i < HModel::kNyN; ++i) yN(i) = HModel::kTerminalReference[i];
  for (int i = 0; i < 3; ++i) yN(i) = setpoints_m[HModel::kN][i];
  high_.set_terminal_reference(yN);
  const HighSolver::VecX x0 = Eigen::Map<const HighSolver::VecX>(x.data());
  out_.h_nmpc_status = high_.preparation();
  if (out_.h_nmpc_status == nmpc::SolverStatus::kSuccess) out_.h_nmpc_status = high_.feedback(x0);
  out_.h_nmpc_qp_iterations = high_.qp_iterations();
  if (nmpc::usable(out_.h_nmpc_status)) {
    for (int i = 0; i < 4; ++i) out_.high_command[i] = high_.u(0)(i);
    high_.shift();
  } else {
    high_.initialize_state(x0);  // start over from the estimate; hold the last command
  }
}

void FlightLoop::run_low() {
  if (tick_ % settings_.l_nmpc_every != 0) return;
  const State& x = out_.state_estimate;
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
  const LowSolver::VecX x0 = Eigen::Map<const LowSolver::VecX>(x.data() + 6);
  out_.l_nmpc_status = low_.preparation();
  if (out_.l_nmpc_status == nmpc::SolverStatus::kSuccess) out_.l_nmpc_status = low_.feedback(x0);
  out_.l_nmpc_qp_iterations = low_.qp_iterations();
  if (nmpc::usable(out_.l_nmpc_status)) {
    for (int i = 0; i < 3; ++i) out_.low_share[i] = low_.u(0)(i);
    out_.low_tilt_rad = low_.u(0)(3);
    low_.shift();
  } else {
    low_.initialize_state(x0);
  }
}

const LoopOutput& FlightLoop::step(const Measurement& z, const PositionPreview& setpoints_m) {
  const std::uint64_t t0 = nmpc::now_ns();
  estimate(z);
  const std::uint64_t t1 = nmpc::now_ns();
  out_.nmhe_us = 1e-3 * static_cast<double>(t1 - t0);
  run_high(setpoints_m);
  const std::uint64_t t2 = nmpc::now_ns();
  out_.h_nmpc_us = 1e-3 * static_cast<double>(t2 - t1);
  // Allocation with the estimated K_F and the current tilt (the last command's).
  out_.high_share = allocate_thrust(out_.high_command[3], out_.KF_estimate, out_.command[3]);
  const std::uint64_t t3 = nmpc::now_ns();
  out_.allocation_us = 1e-3 * static_cast<double>(t3 - t2);
  run_low();
  out_.l_nmpc_us = elapsed_us(t3);
  const RotorSpeeds omega = combine_shares(out_.high_share, out_.low_share, settings_.rotor_speed_max_rad_s);
  std::copy(omega.begin(), omega.end(), out_.command.begin());
  out_.command[3] = std::clamp(out_.low_tilt_rad, -settings_.tilt_max_rad, settings_.tilt_max_rad);
  out_.loop_us = elapsed_us(t0);
  ++tick_;
  return out_;
}

}  // namespace tricopter
