#include "tricopter/allocation.hpp"

#include <algorithm>
#include <cmath>

namespace tricopter {

RotorSpeeds allocate_thrust(double thrust_N, double KF_N_s2, double tilt_rad) {
  const double per_rotor = std::max(0.0, thrust_N) / (3.0 * KF_N_s2);
  const double front = std::sqrt(per_rotor);
  return {front, front, std::sqrt(per_rotor / std::cos(tilt_rad))};
}

RotorSpeeds combine_shares(const RotorSpeeds& high_rad_s, const RotorSpeeds& low_rad_s) {
  RotorSpeeds out{};
  for (int i = 0; i < 3; ++i) out[i] = std::hypot(high_rad_s[i], low_rad_s[i]);
  return out;
}

}  // namespace tricopter
