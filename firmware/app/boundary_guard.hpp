// What the firmware does at the hardware boundary, before the flight loop:
// which measurements the loop gets, and what is flown when none come.
//
//   - before the first valid measurement the motors idle (kIdle) and nothing
//     is counted: a program started before its sensors is not a failure;
//   - a measurement that is late (none by the period's deadline) or invalid
//     (non-finite, or outside the physical plausibility box below, or with
//     set-points that are not finite or outside the box) is handed to the
//     flight loop as missing: the loop predicts over it (kPredicting);
//   - after `missing_limit` missing periods in a row (default 5) the firmware
//     flies a failsafe (kFailsafeDescent): the flight loop keeps running on its
//     predicted estimate, its set-points replaced by the estimate's own x, y
//     (so it corrects no horizontal error it cannot see: it flies level) and a
//     descent at `descent_rate_m_s` from the altitude at entry to the
//     ground (z = 0, which the flight loop approaches from above); once the
//     descent has had time to reach it plus `touchdown_margin_s` (a few cm
//     above the ground by then), or at once if the vehicle never lifted off,
//     the motors are commanded to idle (kIdle). Without measurements the
//     flight loop's estimate is an open-loop prediction: how far it drifts
//     from the vehicle over the descent sets how well this lands;
//   - `recover_samples` valid measurements in a row end the failsafe (from idle
//     on the ground the flight loop restarts from the ground).
// Each event is counted here; the caller logs them. The reliability supervisor
// (solver and estimator health) belongs in src/, not here.
#pragma once

#include <cstdint>

#include "protocol/sitl_protocol.hpp"
#include "tricopter/flight_loop.hpp"

namespace tricopter::fc {

struct BoundarySettings {
  int missing_limit = 5;             // missing periods before the failsafe (>= 1)
  int recover_samples = 3;           // valid measurements in a row to leave it
  double descent_rate_m_s = 0.3;
  double descent_target_below_ground_m = 0.0;  // the set-point ends this far below z = 0
  double touchdown_margin_s = 2.0;
  double sample_s = 0.01;
  // Plausibility box of a measurement (SI): beyond it a sensor has failed.
  double max_abs_position_m = 1000.0, max_abs_velocity_m_s = 50.0, max_abs_angle_rad = 3.5,
         max_abs_rate_rad_s = 50.0, max_rotor_speed_rad_s = 2000.0, max_abs_tilt_rad = 1.6;
};

struct BoundaryCounts {
  std::uint64_t late = 0;              // periods without a measurement
  std::uint64_t invalid = 0;           // measurements refused as implausible or non-finite
  std::uint64_t failsafe_entries = 0;
  std::uint64_t idle_entries = 0;
  std::uint64_t recoveries = 0;
  std::uint64_t fallback_samples = 0;  // samples flown predicting, in failsafe or idle
};

class BoundaryGuard {
 public:
  explicit BoundaryGuard(const BoundarySettings& settings = {}) : s_(settings) {}

  // One period. z: the measurement that arrived in time, or nullptr.
  // estimate: the flight loop's last output. Returns the mode for this sample;
  // setpoints_m is replaced by the failsafe's in kFailsafeDescent, and the
  // measurement to give the loop (nullptr if missing) is in *use.
  // `setpoints_m` must be the ones that came with z (or the held ones without z).
  sitl::Mode update(const Measurement* z, const LoopOutput& last, FlightLoop::PositionPreview& setpoints_m,
                    const Measurement** use);

  // True after update() returned from kIdle to flying: the caller resets the loop.
  bool restart_from_ground() const { return restart_; }
  bool plausible(const Measurement& z) const;
  bool plausible(const FlightLoop::PositionPreview& setpoints_m) const;
  const BoundaryCounts& counts() const { return counts_; }
  sitl::Mode mode() const { return mode_; }

 private:
  BoundarySettings s_;
  BoundaryCounts counts_;
  sitl::Mode mode_ = sitl::Mode::kNormal;
  int missing_in_row_ = 0, valid_in_row_ = 0;
  long failsafe_samples_ = 0;  // samples in the failsafe so far
  std::array<double, 3> entry_m_{};
  bool airborne_at_entry_ = false;
  bool seen_valid_ = false;  // a valid measurement has arrived since start-up
  bool restart_ = false;
};

}  // namespace tricopter::fc
