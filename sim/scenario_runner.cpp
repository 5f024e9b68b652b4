#include "sim/scenario_runner.hpp"

#include "sim/plant.hpp"
#include "sim/tricopter_dynamics.hpp"
#include "tricopter/flight_loop.hpp"

#include "nmpc/clock.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <vector>

namespace nmpc::sim {
namespace {

// One log row as text: every column but the *_us ones is deterministic.
class Log {
 public:
  void header(std::ostream& out) const {
    static const char* state[] = {"x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r"};
    out << "t";
    for (const char* s : state) out << "," << s;
    for (const char* s : state) out << "," << s << "_est";
    out << ",x_ref,y_ref,z_ref,phi_cmd,theta_cmd,psi_cmd,Fz_cmd,Om1_hi,Om2_hi,Om3_hi,Om1_lo,Om2_lo,Om3_lo,mu_lo"
           ",Om1,Om2,Om3,mu,KF_true,KF_est,Ktau_true,Ktau_est,estimator_running"
           ",nmhe_status,h_nmpc_status,l_nmpc_status,nmhe_qp_it,h_nmpc_qp_it,l_nmpc_qp_it"
           ",nmhe_us,h_nmpc_us,l_nmpc_us,loop_us,measurement_missing";
    // What the flight loop was given, at full precision (the firmware's replay backend reads it).
    for (const char* s : state) out << "," << s << "_meas";
    out << ",Om1_meas,Om2_meas,Om3_meas,mu_meas\n";
  }
};

std::string g(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.10g", v);
  return buf;
}

std::string exact(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

std::string json_timing(const TimingStats& t) {
  std::ostringstream o;
  o << "{\"median\": " << g(t.median) << ", \"p99\": " << g(t.p99) << ", \"max\": " << g(t.max) << "}";
  return o.str();
}

std::string json_sitl(const SitlFigures& f) {
  std::ostringstream o;
  o << "{\"packets_sent\": " << f.packets_sent << ", \"packets_received\": " << f.packets_received
    << ", \"packets_rejected\": " << f.packets_rejected << ", \"duplicates\": " << f.duplicates
    << ", \"retransmissions\": " << f.retransmissions << ", \"command_timeouts\": " << f.command_timeouts
    << ", \"firmware_reported\": " << (f.have_report ? "true" : "false");
  if (f.have_report) {
    const tricopter::sitl::ReportMsg& r = f.firmware;
    o << ", \"latency_us\": " << json_timing(r.latency_us) << ", \"step_us\": " << json_timing(r.step_us)
      << ", \"deadline_misses\": " << r.deadline_misses << ", \"fallbacks\": " << r.fallbacks
      << ", \"firmware\": {\"samples\": " << r.samples << ", \"missing_measurements\": " << r.missing_measurements
      << ", \"failsafe_entries\": " << r.failsafe_entries << ", \"solver_failures\": " << r.solver_failures
      << ", \"packets_received\": " << r.packets_received << ", \"packets_rejected\": " << r.packets_rejected
      << ", \"rejected_by_reason\": {";
    for (int i = 0; i < static_cast<int>(r.rejected_by_reason.size()); ++i) {
      o << (i ? ", " : "") << "\"" << tricopter::sitl::to_string(static_cast<tricopter::sitl::Reject>(i + 1))
        << "\": " << r.rejected_by_reason[i];
    }
    o << "}}";
  }
  return o.str() + "}";
}


std::string json_bounds(const std::array<std::array<double, 2>, 4>& b) {
  std::ostringstream o;
  o << "[";
  for (int i = 0; i < 4; ++i) {
    o << (i ? ", " : "") << "[";
    for (int j = 0; j < 2; ++j) o << (j ? ", " : "") << (std::isfinite(b[i][j]) ? g(b[i][j]) : "null");
    o << "]";
  }
  return o.str() + "]";
}

template <class Model>
std::array<std::array<double, 2>, 4> control_bounds() {
  std::array<std::array<double, 2>, 4> b{};
  for (int i = 0; i < 4; ++i) b[i] = {Model::kControlMin[i], Model::kControlMax[i]};
  return b;
}

void write_summary(const std::string& path, const Scenario& s, const RunSummary& r) {
  std::ofstream out(path);
  out << "{\n"
      << "  \"scenario\": \"" << s.name << "\",\n"
      << "  \"samples\": " << r.samples << ",\n"
      << "  \"liftoff_time_s\": " << g(r.liftoff_time_s) << ",\n"
      << "  \"rmse_position_m\": {\"x\": " << g(r.rmse_position_m[0]) << ", \"y\": " << g(r.rmse_position_m[1])
      << ", \"z\": " << g(r.rmse_position_m[2]) << "},\n"
      << "  \"rmse_attitude_deg\": {\"phi\": " << g(r.rmse_attitude_deg[0]) << ", \"theta\": "
      << g(r.rmse_attitude_deg[1]) << ", \"psi\": " << g(r.rmse_attitude_deg[2]) << "},\n"
      << "  \"param_error_after_settle\": {\"K_F\": " << g(r.KF_error_after_settle) << ", \"K_tau\": "
      << g(r.Ktau_error_after_settle) << "},\n"
      << "  \"bound_violations\": " << r.bound_violations << ",\n"
      << "  \"solver_failures\": " << r.solver_failures << ",\n"
      << "  \"qp_max_iterations\": " << r.qp_max_iterations << ",\n"
      << "  \"measurements_missing\": " << r.measurements_missing << ",\n"
      << "  \"rti_scheme\": \""
      << tricopter::to_string(r.sitl && r.sitl->have_report ? static_cast<tricopter::RtiScheme>(r.sitl->firmware.rti_scheme)
                                                            : s.rti_scheme)
      << "\",\n"
      << "  \"command_delay_s\": " << g(s.command_delay_s) << ",\n"
      << "  \"timing_us\": {\"nmhe\": " << json_timing(r.nmhe_us) << ", \"h_nmpc\": " << json_timing(r.h_nmpc_us)
      << ", \"l_nmpc\": " << json_timing(r.l_nmpc_us) << ", \"loop\": " << json_timing(r.loop_us) << "},\n"
      << "  \"paper\": {\"rmse_position_m\": {\"x\": 0.3494, \"y\": 0.3071, \"z\": 0.2848}, "
         "\"rmse_attitude_deg\": {\"phi\": 3.92, \"theta\": 5.74, \"psi\": 2.32}},\n"
      << "  \"bounds\": {\"h_nmpc_controls\": " << json_bounds(control_bounds<nmpc_generated::h_nmpc::Model>())
      << ", \"l_nmpc_controls\": " << json_bounds(control_bounds<nmpc_generated::l_nmpc::Model>()) << "}";
  if (r.sitl) out << ",\n  \"sitl\": " << json_sitl(*r.sitl);
  out << "\n}\n";
  if (!out) throw std::runtime_error("cannot write " + path);
}

template <class Model>
bool controls_within_bounds(const double* u) {
  for (int i = 0; i < Model::kNu; ++i) {
    const double tol = 1e-6 * std::max(1.0, std::fabs(u[i]));
    if (u[i] < Model::kControlMin[i] - tol || u[i] > Model::kControlMax[i] + tol) return false;
  }
  return true;
}

}  // namespace

RunSummary run_scenario(const Scenario& s, const RunOptions& options) {
  const TricopterParams params = load_tricopter_params(s.model_file);
  PlantOptions plant_options;
  plant_options.rtol = s.plant_rtol;
  plant_options.atol = s.plant_atol;
  Plant plant(params, plant_options);
  if (plant.reset(State{}) != PlantStatus::kOk) throw std::runtime_error("plant reset failed: " + plant.last_error());

  tricopter::FlightLoopSettings settings;
  const int sample_hz = static_cast<int>(std::lround(1.0 / s.sample_s));
  settings.nmhe_every = sample_hz / s.nmhe_rate_hz;
  settings.h_nmpc_every = sample_hz / s.h_nmpc_rate_hz;
  settings.l_nmpc_every = sample_hz / s.l_nmpc_rate_hz;
  settings.rotor_speed_max_rad_s = params.limits.rotor_speed_max;
  settings.tilt_max_rad = params.limits.tilt_max;
  settings.rti_scheme = s.rti_scheme;
  // The controller: the flight loop in-process, or the firmware over the SITL link.
  std::unique_ptr<tricopter::FlightLoop> loop;
  std::unique_ptr<SitlClient> sitl;
  if (options.sitl_address.empty()) {
    loop = std::make_unique<tricopter::FlightLoop>(settings);  // ~1 MB of solvers: not on the stack
  } else {
    sitl = std::make_unique<SitlClient>(options.sitl_address, options.sitl_timeout_s, options.sitl_realtime);
  }
  const std::uint64_t start_ns = nmpc::now_ns();
  const auto sample_ns = static_cast<std::uint64_t>(std::llround(s.sample_s * 1e9));

  GaussianNoise measurement_noise(s.seed), process_noise(s.seed ^ 0x9e3779b97f4a7c15ULL);
  const std::array<double, 16> sigma = {
      s.sigma_position_m,    s.sigma_position_m,    s.sigma_position_m,    s.sigma_velocity_m_s,
      s.sigma_velocity_m_s,  s.sigma_velocity_m_s,  s.sigma_attitude_rad,  s.sigma_attitude_rad,
      s.sigma_attitude_rad,  s.sigma_rate_rad_s,    s.sigma_rate_rad_s,    s.sigma_rate_rad_s,
      s.sigma_rotor_speed_rad_s, s.sigma_rotor_speed_rad_s, s.sigma_rotor_speed_rad_s, s.sigma_tilt_rad};

  std::unique_ptr<std::ofstream> log;
  if (!options.out_dir.empty()) {
    std::filesystem::create_directories(options.out_dir);
    log = std::make_unique<std::ofstream>(std::filesystem::path(options.out_dir) / "log.csv");
    Log().header(*log);
  }

  RunSummary r;
  const int steps = static_cast<int>(std::lround(s.duration_s / s.sample_s));
  std::vector<double> t_nmhe, t_high, t_low, t_loop;
  t_nmhe.reserve(steps);
  t_high.reserve(steps);
  t_low.reserve(steps);
  t_loop.reserve(steps);
  std::array<double, 3> sq_pos{}, sq_att{};
  int airborne_samples = 0;
  Input applied{}, previous_command{};
  for (int k = 0; k <= steps; ++k) {
    const double t = k * s.sample_s;
    const double factor = s.parameter_factor(t);
    const double KF = params.KF0 * factor, Ktau = params.Ktau0 * factor;
    const std::array<double, 3> ref = s.setpoint(t);

    // Measurement of the state and of the input applied over the last sample.
    std::array<double, 16> z{};
    for (int i = 0; i < 12; ++i) z[i] = plant.state()[i];
    for (int i = 0; i < 4; ++i) z[12 + i] = applied[i];
    measurement_noise.add(z, sigma);
    tricopter::Measurement m;
    std::copy(z.begin(), z.begin() + 12, m.state.begin());
    std::copy(z.begin() + 12, z.end(), m.applied_input.begin());

    tricopter::FlightLoop::PositionPreview preview;
    for (size_t j = 0; j < preview.size(); ++j) {
      preview[j] = s.setpoint(s.reference_preview ? t + j * nmpc_generated::h_nmpc::Model::kIntervalS : t);
    }
    if (sitl && options.sitl_realtime) {  // the plant keeps the wall clock's pace
      const std::uint64_t due = start_ns + static_cast<std::uint64_t>(k) * sample_ns;
      const std::uint64_t now = nmpc::now_ns();
      if (due > now) std::this_thread::sleep_for(std::chrono::nanoseconds(due - now));
    }
    // Real time: commands are taken until shortly before the sample ends (the plant's own step needs ~1 ms).
    const std::uint64_t collect_until = start_ns + static_cast<std::uint64_t>(k + 1) * sample_ns - sample_ns / 8;
    const tricopter::LoopOutput& out = sitl ? sitl->step(m, preview, t, collect_until) : loop->step(m, preview);
    if (out.measurement_missing) ++r.measurements_missing;

    // Figures of merit.
    const State& x = plant.state();
    for (int i = 0; i < 3; ++i) sq_pos[i] += (x[i] - ref[i]) * (x[i] - ref[i]);
    if (!plant.on_ground()) {
      ++airborne_samples;
      for (int i = 0; i < 3; ++i) sq_att[i] += std::pow(x[6 + i] - out.high_command[i], 2);
      if (r.liftoff_time_s < 0) r.liftoff_time_s = t;
    }
    const double since_change = t < s.nominal_until_s ? t - std::max(0.0, r.liftoff_time_s)
                                                      : std::fmod(t - s.nominal_until_s, 0.5 * s.variation_period_s);
    if (r.liftoff_time_s >= 0 && since_change > 2.0 && out.estimator_running) {
      r.KF_error_after_settle = std::max(r.KF_error_after_settle, std::fabs(out.KF_estimate - KF) / KF);
      r.Ktau_error_after_settle = std::max(r.Ktau_error_after_settle, std::fabs(out.Ktau_estimate - Ktau) / Ktau);
    }
    const double hc[4] = {out.high_command[0], out.high_command[1], out.high_command[2], out.high_command[3]};
    const double lc[4] = {out.low_share[0], out.low_share[1], out.low_share[2], out.low_tilt_rad};
    if (!controls_within_bounds<nmpc_generated::h_nmpc::Model>(hc)) ++r.bound_violations;
    if (!controls_within_bounds<nmpc_generated::l_nmpc::Model>(lc)) ++r.bound_violations;
    if (out.estimator_running) {
      using E = nmpc_generated::nmhe::Model;
      const double kf = out.KF_estimate / E::kStateScale[12], kt = out.Ktau_estimate / E::kStateScale[13];
      const double tol = 1e-6;
      if (kf < E::kStateMin[12] - tol || kf > E::kStateMax[12] + tol || kt < E::kStateMin[13] - tol ||
          kt > E::kStateMax[13] + tol) {
        ++r.bound_violations;
      }
    }
    // A sample the NMHE was not given is a missing measurement, not its failure.
    const bool nmhe_ran = !out.measurement_missing;
    for (nmpc::SolverStatus st : {nmhe_ran ? out.nmhe_status : nmpc::SolverStatus::kSuccess, out.h_nmpc_status,
                                  out.l_nmpc_status}) {
      if (!nmpc::usable(st)) ++r.solver_failures;
      if (st == nmpc::SolverStatus::kQpMaxIterations) ++r.qp_max_iterations;
    }
    t_nmhe.push_back(out.nmhe_us);
    t_high.push_back(out.h_nmpc_us);
    t_low.push_back(out.l_nmpc_us);
    t_loop.push_back(out.loop_us);

    if (log) {
      std::ostream& o = *log;
      o << g(t);
      for (double v : x) o << "," << g(v);
      for (double v : out.state_estimate) o << "," << g(v);
      for (double v : ref) o << "," << g(v);
      for (double v : out.high_command) o << "," << g(v);
      for (double v : out.high_share) o << "," << g(v);
      for (double v : out.low_share) o << "," << g(v);
      o << "," << g(out.low_tilt_rad);
      for (double v : out.command) o << "," << g(v);
      o << "," << g(KF) << "," << g(out.KF_estimate) << "," << g(Ktau) << "," << g(out.Ktau_estimate) << ","
        << (out.estimator_running ? 1 : 0) << "," << static_cast<int>(out.nmhe_status) << ","
        << static_cast<int>(out.h_nmpc_status) << "," << static_cast<int>(out.l_nmpc_status) << ","
        << out.nmhe_qp_iterations << "," << out.h_nmpc_qp_iterations << "," << out.l_nmpc_qp_iterations << ","
        << g(out.nmhe_us) << "," << g(out.h_nmpc_us) << "," << g(out.l_nmpc_us) << "," << g(out.loop_us) << ","
        << (out.measurement_missing ? 1 : 0);
      for (double v : m.state) o << "," << exact(v);
      for (double v : m.applied_input) o << "," << exact(v);
      o << "\n";
    }
    if (options.progress && k % static_cast<int>(std::lround(5.0 / s.sample_s)) == 0) {
      std::fprintf(stderr, "\rtricopter-sim: t = %5.1f s of %.1f s", t, s.duration_s);
      std::fflush(stderr);
    }
    if (k == steps) break;

    // The plant: the command held over the sample, with a body force/moment disturbance.
    ProcessDisturbance d;
    for (int i = 0; i < 3; ++i) {
      d.force_B[i] = process_noise.sample(s.sigma_force_N);
      d.moment_B[i] = process_noise.sample(s.sigma_moment_N_m);
    }
    // A computational delay: the last command acts for the first command_delay_s of the sample.
    const double delay = k > 0 ? std::min(s.command_delay_s, s.sample_s) : 0.0;
    if ((delay > 0.0 && plant.step(previous_command, KF, Ktau, delay, d) != PlantStatus::kOk) ||
        (delay < s.sample_s && plant.step(out.command, KF, Ktau, s.sample_s - delay, d) != PlantStatus::kOk)) {
      throw std::runtime_error("plant step failed at t = " + std::to_string(t) + ": " + plant.last_error());
    }
    previous_command = out.command;
    applied = plant.applied_input();
  }
  if (options.progress) std::fprintf(stderr, "\n");
  if (sitl) {
    sitl->finish();
    r.sitl = sitl->figures();
  }

  r.samples = steps + 1;
  for (int i = 0; i < 3; ++i) {
    r.rmse_position_m[i] = std::sqrt(sq_pos[i] / r.samples);
    r.rmse_attitude_deg[i] = airborne_samples ? std::sqrt(sq_att[i] / airborne_samples) * 180.0 / M_PI : 0.0;
  }
  r.nmhe_us = nmpc::sample_stats(t_nmhe);
  r.h_nmpc_us = nmpc::sample_stats(t_high);
  r.l_nmpc_us = nmpc::sample_stats(t_low);
  r.loop_us = nmpc::sample_stats(t_loop);
  if (!options.out_dir.empty()) write_summary((std::filesystem::path(options.out_dir) / "summary.json").string(), s, r);
  return r;
}

}  // namespace nmpc::sim
