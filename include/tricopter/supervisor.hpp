// The flight loop's supervisor settings: the flight envelope the set-points are
// held to, the solver-health and estimator-health monitors, and the safe mode
// (tricopter/health.hpp for the modes and the health word). Units SI.
#pragma once

#include <array>
#include <cstdint>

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
  // measured position, velocity and attitude, against the one-sample
  // prediction) exceeds
  // innovation_gate is refused as an outlier; the innovation averaged over
  // innovation_window samples above innovation_limit is flagged; this many
  // consecutive refusals mean the estimate diverged: the NMHE restarts from the
  // measurement and the prior.
  double innovation_gate = 400.0;
  double innovation_limit = 45.0;
  int innovation_window = 50;
  int diverged_after_outliers = 10;
  // K_F or K_tau at an NMHE bound for longer than this is flagged [s].
  double parameter_at_bound_s = 1.0;
};

// nullptr if the settings are usable, else what is wrong ("supervisor.max_step_m
// must be positive").
const char* validate(const SupervisorSettings& s);

// The set-point part of the supervisor: each node of a preview is made finite
// (a non-finite node takes the last accepted set-point), held inside the
// geofence, and shaped: a set-point further than max_step_m from the reference
// being tracked is approached by a ramp at max_speed_m_s that ends on it (no
// jump at the end, where the vehicle is moving), a nearer one is passed as it
// is. The shaping state advances by one node per sample; the preview's later
// nodes continue the ramp one node interval each. No heap; SI units.
class SetpointSupervisor {
 public:
  using Position = std::array<double, 3>;  // [m], F_E, z up

  // Forget everything: the next supervise() starts the shaping at `start_m`.
  void restart_at(const Position& start_m);
  bool started() const { return started_; }

  // Supervises `nodes` set-points spaced `node_s` apart in place (node 0: now)
  // and advances the shaping state one sample (`sample_s`). Returns the
  // kHealthSetpoint* bits of what it changed. Precondition: started().
  std::uint32_t supervise(const SupervisorSettings& s, Position* preview, int nodes, double sample_s, double node_s);

  // Tracks `reference_m` exactly (the safe mode's own reference), so that the
  // shaping continues from it when set-points take over again.
  void follow(const Position& reference_m);

 private:
  struct Shaping {
    Position reference{};  // what the H-NMPC is asked to track
    Position target{};     // the set-point it is heading for
    bool ramping = false;
  };
  static void advance(const SupervisorSettings& s, Shaping& state, const Position& target, double dt_s);

  Shaping now_;
  Position last_accepted_{};
  bool started_ = false;
};

// The normalised innovation of each measurement against the one-sample
// prediction of the estimate, chi^2 = sum_i (z_i - x_i)^2 w_i with w_i the
// NMHE's measurement weights 1/sigma_i^2, and its running mean over a window.
class InnovationMonitor {
 public:
  static constexpr int kMaxWindow = 500;
  static double chi2(const double* measured, const double* predicted, const double* weights, int n);
  void reset();
  // Adds one sample's chi^2; returns the mean over the last `window` samples
  // (1 <= window <= kMaxWindow).
  double add(double chi2, int window);
  double mean() const { return count_ ? sum_ / count_ : 0.0; }

 private:
  std::array<double, kMaxWindow> ring_{};
  int next_ = 0, count_ = 0;
  double sum_ = 0.0;
};

}  // namespace tricopter
