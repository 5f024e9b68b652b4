// The flight loop's output as it travels in a Command message, both ways: the
// firmware packs its LoopOutput into the message, the simulator unpacks it for
// its log and figures. One mapping, so the two ends cannot disagree.
#pragma once

#include "protocol/sitl_protocol.hpp"
#include "tricopter/flight_loop.hpp"

namespace tricopter::sitl {

// Everything but measurement_sequence, mode and previous_latency_us.
inline void pack(const LoopOutput& o, CommandMsg& c) {
  c.command = o.command;
  c.estimator_running = o.estimator_running ? 1 : 0;
  c.measurement_missing = o.measurement_missing ? 1 : 0;
  c.nmhe_status = static_cast<std::uint8_t>(o.nmhe_status);
  c.h_nmpc_status = static_cast<std::uint8_t>(o.h_nmpc_status);
  c.l_nmpc_status = static_cast<std::uint8_t>(o.l_nmpc_status);
  c.nmhe_qp_iterations = static_cast<std::uint16_t>(o.nmhe_qp_iterations);
  c.h_nmpc_qp_iterations = static_cast<std::uint16_t>(o.h_nmpc_qp_iterations);
  c.l_nmpc_qp_iterations = static_cast<std::uint16_t>(o.l_nmpc_qp_iterations);
  c.high_command = o.high_command;
  c.high_share = o.high_share;
  c.low_share = o.low_share;
  c.low_tilt_rad = o.low_tilt_rad;
  c.state_estimate = o.state_estimate;
  c.KF_estimate = o.KF_estimate;
  c.Ktau_estimate = o.Ktau_estimate;
  c.nmhe_us = o.nmhe_us;
  c.h_nmpc_us = o.h_nmpc_us;
  c.allocation_us = o.allocation_us;
  c.l_nmpc_us = o.l_nmpc_us;
  c.loop_us = o.loop_us;
  c.health = o.health;
  c.flight_mode = static_cast<std::uint8_t>(o.mode);
  c.setpoint_m = o.setpoint_m;
  c.innovation = o.innovation;
}

// The inverse of pack() (the fields a Command does not carry are zero).
inline LoopOutput unpack(const CommandMsg& c) {
  LoopOutput o;
  o.command = c.command;
  o.estimator_running = c.estimator_running != 0;
  o.measurement_missing = c.measurement_missing != 0;
  o.nmhe_status = static_cast<nmpc::SolverStatus>(c.nmhe_status);
  o.h_nmpc_status = static_cast<nmpc::SolverStatus>(c.h_nmpc_status);
  o.l_nmpc_status = static_cast<nmpc::SolverStatus>(c.l_nmpc_status);
  o.nmhe_qp_iterations = c.nmhe_qp_iterations;
  o.h_nmpc_qp_iterations = c.h_nmpc_qp_iterations;
  o.l_nmpc_qp_iterations = c.l_nmpc_qp_iterations;
  o.high_command = c.high_command;
  o.high_share = c.high_share;
  o.low_share = c.low_share;
  o.low_tilt_rad = c.low_tilt_rad;
  o.state_estimate = c.state_estimate;
  o.KF_estimate = c.KF_estimate;
  o.Ktau_estimate = c.Ktau_estimate;
  o.nmhe_us = c.nmhe_us;
  o.h_nmpc_us = c.h_nmpc_us;
  o.allocation_us = c.allocation_us;
  o.l_nmpc_us = c.l_nmpc_us;
  o.loop_us = c.loop_us;
  o.health = c.health;
  o.mode = static_cast<FlightMode>(c.flight_mode);
  o.setpoint_m = c.setpoint_m;
  o.innovation = c.innovation;
  return o;
}

}  // namespace tricopter::sitl
