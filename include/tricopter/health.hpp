// The flight loop's mode and its health word (tricopter/flight_loop.hpp,
// tricopter/supervisor.hpp): what the supervisor decided and why, one word per
// sample, logged by the simulator and the firmware and counted in summaries.
// Names are the log's and summary.json's (health_bit_name, to_string(FlightMode)).
#pragma once

#include <cstdint>

namespace tricopter {

// What the cascade is doing. Transitions (supervisor.hpp):
//   kOnGround -> kNormal at lift-off;
//   kNormal -> kSafeHold after `safe_mode_after_failures` consecutive samples
//     without a usable solver result (or a non-finite command);
//   kSafeHold -> kSafeDescent after `safe_hold_s`; kSafeDescent -> kOnGround on
//     the ground (the rotors idle);
//   kSafeHold / kSafeDescent -> kNormal after `recovery_samples` healthy samples.
enum class FlightMode : std::uint8_t {
  kOnGround = 0,    // before lift-off, or landed by the safe mode (idle)
  kNormal = 1,      // the cascade tracks the (supervised) set-points
  kSafeHold = 2,    // level and hold the last good position estimate
  kSafeDescent = 3, // level, controlled descent at the held x, y
};

inline const char* to_string(FlightMode m) {
  switch (m) {
    case FlightMode::kOnGround: return "on_ground";
    case FlightMode::kNormal: return "normal";
    case FlightMode::kSafeHold: return "safe_hold";
    case FlightMode::kSafeDescent: return "safe_descent";
  }
  return "unknown";
}

// One bit per event; a sample's word is the OR of what happened in it.
enum HealthBit : std::uint32_t {
  kHealthMeasurementMissing = 1u << 0,   // none, non-finite, or refused: the estimate is a prediction
  kHealthMeasurementOutlier = 1u << 1,   // refused by the innovation gate (a glitch)
  kHealthSetpointRefused = 1u << 2,      // non-finite set-point: the previous one kept
  kHealthSetpointClamped = 1u << 3,      // outside the flight envelope (geofence, minimum altitude)
  kHealthSetpointShaped = 1u << 4,       // a step beyond max_step_m: approached as a ramp
  kHealthNmheFailed = 1u << 5,           // the NMHE returned no usable estimate (prediction used)
  kHealthHighFallback = 1u << 6,         // H-NMPC failed: its shifted previous plan used
  kHealthLowFallback = 1u << 7,          // L-NMPC failed: its shifted previous plan used
  kHealthInnovationHigh = 1u << 8,       // averaged normalised innovation above its limit
  kHealthParameterAtBound = 1u << 9,     // K_F or K_tau held at an NMHE bound longer than T
  kHealthEstimatorRestarted = 1u << 10,  // the NMHE window restarted (after a gap or a divergence)
  kHealthEstimatorDiverged = 1u << 11,   // ... because the estimate diverged from the measurements
  kHealthSafeMode = 1u << 12,            // mode is kSafeHold or kSafeDescent
  kHealthCommandSaturated = 1u << 13,    // the combined rotor/tilt command was clipped to the actuators
  kHealthAttitudeLimited = 1u << 14,     // the attitude command was clipped to the attitude envelope
  kHealthNonFiniteOutput = 1u << 15,     // a solver returned a non-finite value (treated as a failure)
  kHealthLowLinkLost = 1u << 16,         // split cascade: the microcontroller's L-NMPC did not answer (a failure;
                                         // the loop's own L-NMPC flew the sample)
};
inline constexpr int kHealthBitCount = 17;

// "measurement_missing", ... (bit index 0 .. kHealthBitCount - 1); nullptr outside.
inline const char* health_bit_name(int bit) {
  static const char* const names[kHealthBitCount] = {
      "measurement_missing", "measurement_outlier", "setpoint_refused",    "setpoint_clamped",
      "setpoint_shaped",     "nmhe_failed",         "h_nmpc_fallback",     "l_nmpc_fallback",
      "innovation_high",     "parameter_at_bound",  "estimator_restarted", "estimator_diverged",
      "safe_mode",           "command_saturated",   "attitude_limited",    "nonfinite_output",
      "l_nmpc_link_lost"};
  return bit >= 0 && bit < kHealthBitCount ? names[bit] : nullptr;
}

}  // namespace tricopter
