#include "tricopter/supervisor.hpp"

#include "tricopter/health.hpp"

#include <algorithm>
#include <cmath>

namespace tricopter {
namespace {

double distance(const SetpointSupervisor::Position& a, const SetpointSupervisor::Position& b) {
  return std::sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) + (a[2] - b[2]) * (a[2] - b[2]));
}

bool finite(double v) { return std::isfinite(v); }

}  // namespace

const char* validate(const SupervisorSettings& s) {
  for (int i = 0; i < 3; ++i) {
    if (!finite(s.geofence_min_m[i]) || !finite(s.geofence_max_m[i]) || !(s.geofence_min_m[i] < s.geofence_max_m[i]))
      return "supervisor.geofence_min_m must be finite and below geofence_max_m on every axis";
  }
  if (!(s.geofence_min_m[2] >= 0.0)) return "supervisor.geofence_min_m[2] (the minimum altitude) must not be negative";
  if (!finite(s.max_step_m) || !(s.max_step_m > 0.0)) return "supervisor.max_step_m must be positive";
  if (!finite(s.max_speed_m_s) || !(s.max_speed_m_s > 0.0)) return "supervisor.max_speed_m_s must be positive";
  if (!(s.max_attitude_rad > 0.0 && s.max_attitude_rad < 1.5))
    return "supervisor.max_attitude_rad must be in (0, 1.5): the Euler angles are singular at pi/2";
  if (s.safe_mode_after_failures < 1) return "supervisor.safe_mode_after_failures must be at least 1";
  if (!finite(s.safe_hold_s) || !(s.safe_hold_s >= 0.0)) return "supervisor.safe_hold_s must not be negative";
  if (!finite(s.safe_descent_m_s) || !(s.safe_descent_m_s > 0.0)) return "supervisor.safe_descent_m_s must be positive";
  if (s.recovery_samples < 1) return "supervisor.recovery_samples must be at least 1";
  if (!(s.innovation_gate > 0.0)) return "supervisor.innovation_gate must be positive";
  if (!(s.innovation_limit > 0.0)) return "supervisor.innovation_limit must be positive";
  if (s.innovation_window < 1 || s.innovation_window > InnovationMonitor::kMaxWindow)
    return "supervisor.innovation_window must be in [1, 500]";
  if (s.diverged_after_outliers < 1) return "supervisor.diverged_after_outliers must be at least 1";
  if (!finite(s.parameter_at_bound_s) || !(s.parameter_at_bound_s >= 0.0))
    return "supervisor.parameter_at_bound_s must not be negative";
  return nullptr;
}

void SetpointSupervisor::restart_at(const Position& start_m) {
  now_ = Shaping{start_m, start_m, false};
  last_accepted_ = start_m;
  started_ = true;
}

void SetpointSupervisor::follow(const Position& reference_m) {
  now_ = Shaping{reference_m, reference_m, false};
  last_accepted_ = reference_m;
}

void SetpointSupervisor::advance(const SupervisorSettings& s, Shaping& st, const Position& target, double dt_s) {
  // A new target decides whether it is approached by a jump or by a ramp; an
  // unchanged one keeps the decision, so a ramp runs on to its end.
  if (distance(target, st.target) > 1e-9) {
    st.target = target;
    st.ramping = distance(target, st.reference) > s.max_step_m;
  }
  if (!st.ramping) {
    st.reference = target;
    return;
  }
  const double d = distance(target, st.reference), stride = s.max_speed_m_s * dt_s;
  if (d <= stride) {
    st.reference = target;
    st.ramping = false;
    return;
  }
  for (int i = 0; i < 3; ++i) st.reference[i] += (target[i] - st.reference[i]) * (stride / d);
}

std::uint32_t SetpointSupervisor::supervise(const SupervisorSettings& s, Position* preview, int nodes, double sample_s,
                                            double node_s) {
  std::uint32_t bits = 0;
  bool refused_now = false;
  for (int k = 0; k < nodes; ++k) {
    Position& p = preview[k];
    if (!finite(p[0]) || !finite(p[1]) || !finite(p[2])) {
      p = k == 0 ? last_accepted_ : preview[k - 1];  // already finite and inside the fence
      bits |= kHealthSetpointRefused;
      refused_now = refused_now || k == 0;
    }
    for (int i = 0; i < 3; ++i) {
      const double c = std::clamp(p[i], s.geofence_min_m[i], s.geofence_max_m[i]);
      if (c != p[i]) bits |= kHealthSetpointClamped;
      p[i] = c;
    }
  }
  if (!refused_now) last_accepted_ = preview[0];
  advance(s, now_, preview[0], sample_s);
  preview[0] = now_.reference;
  if (now_.ramping) bits |= kHealthSetpointShaped;
  Shaping ahead = now_;
  for (int k = 1; k < nodes; ++k) {
    advance(s, ahead, preview[k], node_s);
    preview[k] = ahead.reference;
  }
  return bits;
}

double InnovationMonitor::chi2(const double* measured, const double* predicted, const double* weights, int n) {
  double c = 0.0;
  for (int i = 0; i < n; ++i) c += (measured[i] - predicted[i]) * (measured[i] - predicted[i]) * weights[i];
  return c;
}

void InnovationMonitor::reset() {
  next_ = count_ = 0;
  sum_ = 0.0;
}

double InnovationMonitor::add(double chi2, int window) {
  window = std::clamp(window, 1, kMaxWindow);
  while (count_ >= window) {  // drop the oldest
    const int oldest = (next_ - count_ + kMaxWindow) % kMaxWindow;
    sum_ -= ring_[oldest];
    --count_;
  }
  ring_[next_] = chi2;
  next_ = (next_ + 1) % kMaxWindow;
  ++count_;
  sum_ += chi2;
  return mean();
}

}  // namespace tricopter
