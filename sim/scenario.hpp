// A simulation scenario (config/square.yaml): time line of position set-points,
// the in-flight variation of K_F and K_tau, noise levels and seed, solver rates
// and plant tolerances. SI units.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "tricopter/rti_scheme.hpp"

namespace nmpc::sim {

struct Waypoint {
  double t_s = 0.0;                       // active from this time on
  std::array<double, 3> position_m{};    // F_E, z up
};

// The plant's physics where they differ from the controllers' models (key
// `plant_mismatch`; every default: none). Factors multiply config/tricopter.yaml.
struct PlantMismatch {
  double mass_factor = 1.0;         // plant mass / model mass
  double inertia_factor = 1.0;      // Ixx, Iyy, Izz, Ixz
  double arm_length_factor = 1.0;   // l1 .. l4
  double KF_factor = 1.0;           // on top of parameter_variation
  double Ktau_factor = 1.0;
  double motor_lag_s = 0.0;         // first-order rotor-speed lag, time constant (0: none)
  double servo_lag_s = 0.0;         // first-order tilt-servo lag, time constant (0: none)
  int actuation_delay_samples = 0;  // whole samples from a command to the actuators
};

struct Scenario {
  std::string name;
  std::string model_file;  // tricopter.yaml beside the scenario
  double duration_s = 60.0;
  double sample_s = 0.01;
  std::vector<Waypoint> waypoints;  // sorted by time, first at t = 0
  double nominal_until_s = 10.0;
  double variation_period_s = 20.0;
  double variation_amplitude = 0.2;
  int nmhe_rate_hz = 100, h_nmpc_rate_hz = 100, l_nmpc_rate_hz = 100;
  std::uint64_t seed = 0;
  // Measurement noise: position, velocity, attitude, rates, rotor speeds, tilt.
  double sigma_position_m = 0.03, sigma_velocity_m_s = 0.045, sigma_attitude_rad = 0.022;
  double sigma_rate_rad_s = 0.224, sigma_rotor_speed_rad_s = 0.003, sigma_tilt_rad = 0.002;
  // Process noise: body force and moment disturbances.
  double sigma_force_N = 0.0, sigma_moment_N_m = 0.0;
  double plant_rtol = 1e-8, plant_atol = 1e-8;
  // The H-NMPC's stage k tracks the set-point due at t + k * interval (the
  // mission is known ahead); false: every stage tracks the current set-point.
  bool reference_preview = true;
  // Time from the measurement to the command taking effect (key
  // command_delay_s, default 0): the plant applies the previous command for
  // this long at the start of each sample, as a computation's latency would.
  double command_delay_s = 0.0;
  // Order of the RTI phases in the flight loop (key rti_scheme).
  tricopter::RtiScheme rti_scheme = tricopter::RtiScheme::kPrepareThenFeedback;

  PlantMismatch plant_mismatch;
  // Where the vehicle rests at t = 0 (x, y [m]; key initial_position_m).
  std::array<double, 2> initial_position_m{};
  // Shift of the parameter square wave, as a fraction of its period in [0, 1)
  // (key parameter_variation.phase).
  double variation_phase = 0.0;
  // Every measurement sigma is multiplied by this (key noise.scale); the NMHE
  // keeps its nominal weights.
  double noise_scale = 1.0;

  // Position set-point at time t.
  std::array<double, 3> setpoint(double t_s) const;
  // K(t) / K_nominal: 1 until nominal_until_s, then 1 +- amplitude, + first.
  double parameter_factor(double t_s) const;
};

// Reads and validates a scenario file; throws std::runtime_error with
// "FILE:LINE: message" on malformed input.
Scenario load_scenario(const std::string& path);
// The same from text; `origin` names it in messages and locates `model:`.
Scenario parse_scenario(const std::string& yaml_text, const std::string& origin);

}  // namespace nmpc::sim
