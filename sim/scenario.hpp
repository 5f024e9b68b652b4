// A simulation scenario (config/square.yaml, config/scenarios/): time line of
// position set-points, the in-flight variation of K_F and K_tau, noise levels and
// seed, solver rates and plant tolerances; the plant's mismatch with the
// controllers' models, faults injected into the plant, the measurements or the
// set-points, and the acceptance criteria of the run. SI units. The keys are
// documented in config/README.md.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "tricopter/rti_scheme.hpp"
#include "tricopter/supervisor.hpp"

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

// A fault injected at a time (list `faults`). Only the plant, the measurement
// stream or the set-point stream see it, never the controllers' models.
enum class FaultKind {
  kRotorThrustLoss,     // rotor `rotor`'s K_F times `factor` from t_s on
  kForce,               // earth-frame force_N over [t_s, t_s + duration_s)
  kWind,                // from t_s on: force_N (mean) + first-order filtered noise
  kMeasurementDropout,  // no measurement reaches the flight loop over [t_s, t_s + duration_s)
  kOutlier,             // the sample at t_s: measured state `state_index` + offset
  kSetpointNan,         // the set-points are NaN over [t_s, t_s + duration_s)
};
const char* to_string(FaultKind kind);

struct Fault {
  FaultKind kind = FaultKind::kForce;
  double t_s = 0.0;
  double duration_s = 0.0;                // kForce, kMeasurementDropout, kSetpointNan
  int rotor = 1;                          // kRotorThrustLoss: 1 right, 2 left, 3 back
  double factor = 1.0;                    // kRotorThrustLoss: that rotor's K_F factor
  std::array<double, 3> force_N{};        // kForce, kWind (mean): F_E [N], z up
  std::array<double, 3> turbulence_sigma_N{};  // kWind: stationary sigma per F_E axis [N]
  double correlation_time_s = 1.0;        // kWind: the turbulence's filter time constant
  std::uint64_t seed = 0;                 // kWind: the turbulence's own noise source
  int state_index = 0;                    // kOutlier: x y z u v w phi theta psi p q r
  double offset = 0.0;                    // kOutlier: added to that measured state [SI]
  // End of the fault's effect (t_s + duration_s; t_s for an outlier; infinite for a
  // rotor loss and wind).
  double end_s() const;
};

// What "survived" means for a scenario (key `acceptance`; each criterion is
// checked only when given, but non-finite samples always fail a run). All
// figures are the plant's (RunSummary's envelope), never the solvers' own.
struct Acceptance {
  std::optional<double> min_altitude_after_liftoff_m;  // lowest true z after lift-off >= this
  std::optional<double> max_tilt_rad;                   // largest true |phi|, |theta| <= this
  int max_nonfinite_samples = 0;                        // NaN/Inf command or estimate samples
  std::optional<int> max_solver_failures;               // unusable solver statuses
  std::optional<int> max_ground_contacts_after_liftoff;
  std::optional<int> max_safe_mode_entries;
  std::optional<std::array<double, 3>> max_rmse_position_m;  // x, y, z against the mission
  // Largest relative K_F / K_tau estimate error more than 2 s after lift-off and
  // after each change (RunSummary::KF_error_after_settle).
  std::optional<double> max_KF_error_after_settle, max_Ktau_error_after_settle;
  // The true position error |p - p_ref| (the mission's set-point) is under
  // error_m for hold_s without a break, starting within within_s after after_s.
  struct Recovery {
    double after_s = 0.0, error_m = 0.1, within_s = 3.0, hold_s = 0.5;
  };
  std::optional<Recovery> recovery;
  std::vector<int> required_health_bits;  // tricopter::HealthBit indices that must be seen
  bool required_liftoff = true;           // false: staying on the ground is no failure
};

struct Scenario {
  std::string name;
  std::string model_file;  // key `model`, relative to the scenario file (default tricopter.yaml beside it)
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
  // The flight loop's estimator (key estimator: nmhe, the default, every state
  // measured; nmhe_reduced_sensors, position, attitude and rates only:
  // tricopter::ReducedSensorsFlightLoop).
  enum class Estimator { kNmhe, kNmheReducedSensors };
  Estimator estimator = Estimator::kNmhe;
  // The controllers' scalar (key controllers: double, the default; float, the
  // H-NMPC and L-NMPC generated with scalar float: tricopter::
  // FloatControllersFlightLoop, with the NMHE).
  bool float_controllers = false;

  PlantMismatch plant_mismatch;
  // Where the vehicle rests at t = 0 (x, y [m]; key initial_position_m).
  std::array<double, 2> initial_position_m{};
  // Shift of the parameter square wave, as a fraction of its period in [0, 1)
  // (key parameter_variation.phase).
  double variation_phase = 0.0;
  // Every measurement sigma is multiplied by this (key noise.scale); the NMHE
  // keeps its nominal weights.
  double noise_scale = 1.0;

  // Faults, in the order written (key `faults`).
  std::vector<Fault> faults;
  // The NMHE's K_F, K_tau prior relative to the generated one (key
  // estimator_prior: {KF_factor, Ktau_factor}): FlightLoopSettings.
  double estimator_KF_prior_factor = 1.0;
  double estimator_Ktau_prior_factor = 1.0;
  // The flight loop's supervisor (key `supervisor`: member names, defaults otherwise).
  tricopter::SupervisorSettings supervisor;
  Acceptance acceptance;

  // Position set-point at time t (the mission: without a kSetpointNan fault).
  std::array<double, 3> setpoint(double t_s) const;
  // K(t) / K_nominal: 1 until nominal_until_s, then 1 +- amplitude, + first
  // (shifted by variation_phase periods).
  double parameter_factor(double t_s) const;
};

// Reads and validates a scenario file; throws std::runtime_error with
// "FILE:LINE: message" on malformed input, and names the path tried when the
// model file does not exist (relative to the scenario file's folder).
Scenario load_scenario(const std::string& path);
// The same from text; `origin` names it in messages and locates `model:`.
Scenario parse_scenario(const std::string& yaml_text, const std::string& origin);

}  // namespace nmpc::sim
