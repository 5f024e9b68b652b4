#include "tricopter/allocation.hpp"

#include <algorithm>
#include <cmath>

namespace tricopter {

RotorSpeeds allocate_thrust(double thrust_N, double KF_N_s2, double tilt_rad) {
  const double per_rotor = std::max(0.0, thrust_N) / (3.0 * KF_N_s2);
  const double front = std::sqrt(per_rotor);
  return {front, front, std::sqrt(per_rotor / std::cos(tilt_rad))};
}

RotorSpeeds combine_shares(const RotorSpeeds& high_rad_s, const RotorSpeeds& low_rad_s, double max_rad_s) {
  // In squared speeds (thrust / K_F): high_i s + low_i <= max for every rotor.
  const double max2 = max_rad_s * max_rad_s;
  RotorSpeeds high2{}, low2{};
  double s = 1.0;
  for (int i = 0; i < 3; ++i) {
    high2[i] = high_rad_s[i] * high_rad_s[i];
    low2[i] = low_rad_s[i] * low_rad_s[i];
    if (high2[i] + low2[i] > max2) s = std::min(s, high2[i] > 0.0 ? std::max(0.0, max2 - low2[i]) / high2[i] : 0.0);
  }
  RotorSpeeds out{};
  for (int i = 0; i < 3; ++i) out[i] = std::min(max_rad_s, std::sqrt(s * high2[i] + low2[i]));
  return out;
}

}  // namespace tricopter
