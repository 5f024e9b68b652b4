// The flight loop's supervisor settings: the flight envelope the set-points are
// held to, the solver-health and estimator-health monitors, and the safe mode
// (tricopter/health.hpp for the modes and the health word). Units SI.
#pragma once

#include <array>

namespace tricopter {

struct SupervisorSettings {
  // Flight envelope of the position set-points (F_E, z up) [m]: a set-point
  // outside the box is clamped into it (kHealthSetpointClamped); z_min is the
  // minimum altitude.
  std::array<double, 3> geofence_min_m{-50.0, -50.0, 0.3};
  std::array<double, 3> geofence_max_m{50.0, 50.0, 20.0};
  // A set-point further than max_step_m from the reference being tracked is
  // approached as a ramp at max_speed_m_s (kHealthSetpointShaped); steps up to
  // max_step_m are passed as they are.
  double max_step_m = 1.6;
  double max_speed_m_s = 1.0;
  // The attitude the L-NMPC is asked to track is clipped to +-this (roll, pitch)
  // [rad]: away from the Euler singularity at pi/2.
  double max_attitude_rad = 0.8;
  // Solver health: a failed solver flies its shifted previous plan; after this
  // many consecutive samples without a usable result, the safe mode.
  int safe_mode_after_failures = 10;
  double safe_hold_s = 2.0;          // level and hold, then
  double safe_descent_m_s = 0.3;     // descend at this rate to the ground
  int recovery_samples = 50;         // healthy samples that end the safe mode
  // Estimator health: a measurement whose normalised innovation (chi^2 over the
  // 12 measured states, against the one-sample prediction) exceeds
  // innovation_gate is refused as an outlier; the innovation averaged over
  // innovation_window samples above innovation_limit is flagged; this many
  // consecutive refusals mean the estimate diverged: the NMHE restarts from the
  // measurement and the prior.
  double innovation_gate = 400.0;
  double innovation_limit = 60.0;
  int innovation_window = 50;
  int diverged_after_outliers = 10;
  // K_F or K_tau at an NMHE bound for longer than this is flagged [s].
  double parameter_at_bound_s = 1.0;
};

}  // namespace tricopter
