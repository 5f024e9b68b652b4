// Control allocation of the cascade (spec eq. 19) and the combination of the
// two levels' rotor commands (spec section 3).
//
// The H-NMPC commands a collective thrust share Fz* [N]; the allocation turns
// it into rotor speeds with the estimated thrust coefficient and the current
// tilt, so that each rotor carries a third of it along z_B:
//   Omega*_1 = Omega*_2 = sqrt(Fz* / (3 K_F)),  Omega*_3 = sqrt(Fz* / (3 K_F cos mu)).
// The L-NMPC adds its own share Omega+; thrusts add, so
//   Omega_i = sqrt(Omega*_i^2 + Omega+_i^2).
// Where that exceeds a rotor's limit, attitude comes first (decision, as
// multirotor mixers desaturate): the high level's share is scaled down on all
// rotors alike, so the L-NMPC's differential thrusts, its moments, stay whole
// and only collective thrust is given up. Clamping each rotor instead cuts the
// faster rotors' differential share: at full take-off thrust that left the
// roll unopposed (0.22 rad at lift-off in the square scenario).
#pragma once

#include <array>

namespace tricopter {

using RotorSpeeds = std::array<double, 3>;  // [rad/s], rotors 1 (right), 2 (left), 3 (back)

// The actuators' limits (FlightLoopSettings' defaults; the split cascade's
// microcontroller, which drives the actuators, clips to them).
inline constexpr double kRotorSpeedMaxRadS = 1100.0;
inline constexpr double kTiltMaxRad = 0.5236;

// Preconditions: KF_N_s2 > 0, |tilt_rad| < pi/2. A negative thrust is treated as 0.
RotorSpeeds allocate_thrust(double thrust_N, double KF_N_s2, double tilt_rad);

// Rotor speeds whose thrusts are the sums of the two shares' thrusts: s times
// the high share's plus the low share's, with the largest s in [0, 1] that
// keeps every rotor at or below max_rad_s; a rotor whose low share alone
// exceeds max_rad_s is clamped to it. Precondition: max_rad_s > 0.
RotorSpeeds combine_shares(const RotorSpeeds& high_rad_s, const RotorSpeeds& low_rad_s, double max_rad_s);

}  // namespace tricopter
