// Fuzz target of the scenario reader, nmpc::sim::parse_scenario (sim/scenario.hpp):
// the input is a scenario file's text.
// Properties: the only exception is std::runtime_error (the documented one)
// and its message starts with the file's name ("FILE:LINE: message"); a
// scenario it returns is one the runner can fly: positive duration and sample
// time, waypoints in increasing time from t = 0 with finite positions, a
// command delay shorter than the sample, positive rates, finite noise levels.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <stdexcept>
#include <string>

#include "sim/scenario.hpp"

namespace {

const char* const kOrigin = "scenario.yaml";

[[noreturn]] void violated(const std::string& what) {
  std::fprintf(stderr, "fuzz_scenario: %s\n", what.c_str());
  std::abort();
}

void check(bool property, const std::string& what) {
  if (!property) violated(what);
}

bool finite_nonnegative(double v) { return std::isfinite(v) && v >= 0; }

void check_scenario(const nmpc::sim::Scenario& s) {
  check(std::isfinite(s.duration_s) && s.duration_s > 0, "duration_s");
  check(std::isfinite(s.sample_s) && s.sample_s > 0, "sample_s");
  check(!s.waypoints.empty() && s.waypoints.front().t_s == 0.0, "first waypoint");
  for (std::size_t i = 0; i < s.waypoints.size(); ++i) {
    const auto& w = s.waypoints[i];
    check(std::isfinite(w.t_s) && (i == 0 || w.t_s > s.waypoints[i - 1].t_s), "waypoint times");
    for (double p : w.position_m) check(std::isfinite(p), "waypoint position");
  }
  check(finite_nonnegative(s.command_delay_s) && s.command_delay_s < s.sample_s, "command_delay_s");
  check(s.nmhe_rate_hz > 0 && s.h_nmpc_rate_hz > 0 && s.l_nmpc_rate_hz > 0, "rates");
  for (double sigma : {s.sigma_position_m, s.sigma_velocity_m_s, s.sigma_attitude_rad, s.sigma_rate_rad_s,
                       s.sigma_rotor_speed_rad_s, s.sigma_tilt_rad, s.sigma_force_N, s.sigma_moment_N_m,
                       s.noise_scale}) {
    check(finite_nonnegative(sigma), "noise level");
  }
  check(std::isfinite(s.plant_rtol) && s.plant_rtol > 0 && std::isfinite(s.plant_atol) && s.plant_atol > 0,
        "plant tolerances");
  check(s.variation_phase >= 0 && s.variation_phase < 1, "parameter_variation phase");
  check(finite_nonnegative(s.nominal_until_s) && std::isfinite(s.variation_period_s) && s.variation_period_s > 0 &&
            std::isfinite(s.variation_amplitude),
        "parameter_variation");
  const auto& m = s.plant_mismatch;
  for (double f : {m.mass_factor, m.inertia_factor, m.arm_length_factor, m.KF_factor, m.Ktau_factor}) {
    check(std::isfinite(f) && f > 0, "plant_mismatch factor");
  }
  check(finite_nonnegative(m.motor_lag_s) && finite_nonnegative(m.servo_lag_s) && m.actuation_delay_samples >= 0,
        "plant_mismatch lags");
  for (double p : s.initial_position_m) check(std::isfinite(p), "initial_position_m");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    check_scenario(nmpc::sim::parse_scenario(std::string(reinterpret_cast<const char*>(data), size), kOrigin));
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    check(what.compare(0, std::char_traits<char>::length(kOrigin), kOrigin) == 0,
          "an error without the file's name: " + what);
  } catch (const std::exception& e) {
    violated(std::string("an exception other than std::runtime_error: ") + e.what());
  }
  return 0;
}
