#include "app/boundary_guard.hpp"

#include <algorithm>
#include <cmath>

namespace tricopter::fc {

bool BoundaryGuard::plausible(const Measurement& z) const {
  const double limit[12] = {s_.max_abs_position_m,   s_.max_abs_position_m,   s_.max_abs_position_m,
                            s_.max_abs_velocity_m_s, s_.max_abs_velocity_m_s, s_.max_abs_velocity_m_s,
                            s_.max_abs_angle_rad,    s_.max_abs_angle_rad,    s_.max_abs_angle_rad,
                            s_.max_abs_rate_rad_s,   s_.max_abs_rate_rad_s,   s_.max_abs_rate_rad_s};
  for (int i = 0; i < 12; ++i) {
    if (!std::isfinite(z.state[i]) || std::fabs(z.state[i]) > limit[i]) return false;
  }
  for (int i = 0; i < 3; ++i) {
    const double w = z.applied_input[i];
    // Magnitude only: a rotor at rest reads slightly negative through its sensor noise.
    if (!std::isfinite(w) || std::fabs(w) > s_.max_rotor_speed_rad_s) return false;
  }
  return std::isfinite(z.applied_input[3]) && std::fabs(z.applied_input[3]) <= s_.max_abs_tilt_rad;
}

bool BoundaryGuard::plausible(const FlightLoop::PositionPreview& setpoints_m) const {
  for (const auto& p : setpoints_m) {
    for (double v : p) {
      if (!std::isfinite(v) || std::fabs(v) > s_.max_abs_position_m) return false;
    }
  }
  return true;
}

sitl::Mode BoundaryGuard::update(const Measurement* z, const LoopOutput& last, FlightLoop::PositionPreview& setpoints_m,
                                 const Measurement** use) {
  restart_ = false;
  const bool valid = z != nullptr && plausible(*z) && plausible(setpoints_m);
  *use = valid ? z : nullptr;
  if (!seen_valid_) {
    if (!valid) {
      mode_ = sitl::Mode::kIdle;  // waiting for the sensors: not a fault
      return mode_;
    }
    seen_valid_ = true;
    mode_ = sitl::Mode::kNormal;
  }
  if (z == nullptr) {
    ++counts_.late;
  } else if (!valid) {
    ++counts_.invalid;
  }
  missing_in_row_ = valid ? 0 : missing_in_row_ + 1;
  valid_in_row_ = valid ? valid_in_row_ + 1 : 0;

  const bool in_failsafe = mode_ == sitl::Mode::kFailsafeDescent || mode_ == sitl::Mode::kIdle;
  if (in_failsafe && valid_in_row_ >= s_.recover_samples) {
    restart_ = mode_ == sitl::Mode::kIdle;
    mode_ = sitl::Mode::kNormal;
    ++counts_.recoveries;
  } else if (!in_failsafe && missing_in_row_ >= s_.missing_limit) {
    mode_ = sitl::Mode::kFailsafeDescent;
    ++counts_.failsafe_entries;
    failsafe_samples_ = 0;
    entry_m_ = {last.state_estimate[0], last.state_estimate[1], last.state_estimate[2]};
    airborne_at_entry_ = last.estimator_running;
  } else if (!in_failsafe) {
    mode_ = valid ? sitl::Mode::kNormal : sitl::Mode::kPredicting;
  }

  if (mode_ == sitl::Mode::kFailsafeDescent) {
    // Time to reach the ground from the entry altitude, and a margin to settle.
    const double descent_s = std::max(0.0, entry_m_[2]) / s_.descent_rate_m_s + s_.touchdown_margin_s;
    const double failsafe_t_s = static_cast<double>(failsafe_samples_) * s_.sample_s;
    if (!airborne_at_entry_ || failsafe_t_s >= descent_s - 1e-9) {
      mode_ = sitl::Mode::kIdle;
      ++counts_.idle_entries;
    } else {
      for (std::size_t j = 0; j < setpoints_m.size(); ++j) {
        const double t = failsafe_t_s + static_cast<double>(j) * s_.sample_s;
        const double z_m = std::max(-s_.descent_target_below_ground_m, entry_m_[2] - s_.descent_rate_m_s * t);
        setpoints_m[j] = {last.state_estimate[0], last.state_estimate[1], z_m};
      }
      ++failsafe_samples_;
    }
  }
  if (mode_ != sitl::Mode::kNormal) ++counts_.fallback_samples;
  return mode_;
}

}  // namespace tricopter::fc
