#include "sim/scenario_runner.hpp"

#include "sim/plant.hpp"
#include "sim/text_io.hpp"
#include "sim/tricopter_dynamics.hpp"
#include "tricopter/flight_loop.hpp"

#include "nmpc/clock.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <deque>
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
    out << ",Om1_meas,Om2_meas,Om3_meas,mu_meas";
    // The supervisor's view (tricopter/health.hpp): mode and health word as integers.
    out << ",mode,health,setpoint_x,setpoint_y,setpoint_z,innovation";
    // The NMHE's disturbance estimates (tricopter::Disturbance).
    out << ",Fd_x_est,Fd_y_est,Md_x_est,Md_y_est\n";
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

// Written to PATH.tmp and renamed over PATH: a reader never sees half a summary.
void write_summary(const std::string& path, const Scenario& s, const RunSummary& r) {
  const std::string tmp = path + ".tmp";
  std::ofstream out(tmp);
  out << "{\n"
      << "  \"scenario\": " << json_string(s.name) << ",\n"
      << "  \"partial\": " << (r.partial ? "true" : "false") << ",\n"
      << "  \"passed\": " << (r.passed ? "true" : "false") << ",\n"
      << "  \"failures\": [";
  for (size_t i = 0; i < r.failures.size(); ++i) out << (i ? ", " : "") << json_string(r.failures[i]);
  out << "],\n"
      << "  \"samples\": " << r.samples << ",\n"
      << "  \"liftoff_time_s\": " << g(r.liftoff_time_s) << ",\n"
      << "  \"rmse_position_m\": {\"x\": " << g(r.rmse_position_m[0]) << ", \"y\": " << g(r.rmse_position_m[1])
      << ", \"z\": " << g(r.rmse_position_m[2]) << "},\n"
      << "  \"rmse_attitude_deg\": {\"phi\": " << g(r.rmse_attitude_deg[0]) << ", \"theta\": "
      << g(r.rmse_attitude_deg[1]) << ", \"psi\": " << g(r.rmse_attitude_deg[2]) << "},\n"
      << "  \"rmse_velocity_estimate_m_s\": {\"u\": " << g(r.rmse_velocity_estimate_m_s[0]) << ", \"v\": "
      << g(r.rmse_velocity_estimate_m_s[1]) << ", \"w\": " << g(r.rmse_velocity_estimate_m_s[2]) << "},\n"
      << "  \"rms_velocity_m_s\": {\"u\": " << g(r.rms_velocity_m_s[0]) << ", \"v\": " << g(r.rms_velocity_m_s[1])
      << ", \"w\": " << g(r.rms_velocity_m_s[2]) << "},\n"
      << "  \"estimator\": \"" << (s.estimator == Scenario::Estimator::kNmhe ? "nmhe" : "nmhe_reduced_sensors")
      << "\",\n"
      << "  \"controllers\": \"" << (s.float_controllers ? "float" : "double") << "\",\n"
      << "  \"param_error_after_settle\": {\"K_F\": " << g(r.KF_error_after_settle) << ", \"K_tau\": "
      << g(r.Ktau_error_after_settle) << "},\n"
      << "  \"bound_violations\": " << r.bound_violations << ",\n"
      << "  \"solver_failures\": " << r.solver_failures << ",\n"
      << "  \"qp_max_iterations\": " << r.qp_max_iterations << ",\n"
      << "  \"measurements_missing\": " << r.measurements_missing << ",\n"
      << "  \"envelope\": {\"min_altitude_after_liftoff_m\": " << g(r.min_altitude_after_liftoff_m)
      << ", \"max_tilt_rad\": " << g(r.max_tilt_rad)
      << ", \"ground_contacts_after_liftoff\": " << r.ground_contacts_after_liftoff
      << ", \"actuator_saturated_samples\": " << r.actuator_saturated_samples
      << ", \"nonfinite_samples\": " << r.nonfinite_samples
      << ", \"max_position_error_m\": " << g(r.max_position_error_m) << ", \"recovery_s\": " << g(r.recovery_s)
      << "},\n"
      << "  \"health_samples\": {";
  for (int b = 0; b < tricopter::kHealthBitCount; ++b)
    out << (b ? ", " : "") << "\"" << tricopter::health_bit_name(b) << "\": " << r.health_samples[b];
  out << "},\n"
      << "  \"safe_mode_entries\": " << r.safe_mode_entries << ",\n"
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
  out.close();
  if (!out) throw std::runtime_error("cannot write " + tmp);
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) throw std::runtime_error("cannot rename " + tmp + " to " + path + ": " + ec.message());
}

bool finite(const double* v, int n) {
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(v[i])) return false;
  }
  return true;
}

// The plant's physics: the model file's times the scenario's mismatch factors.
TricopterParams plant_params(const TricopterParams& model, const PlantMismatch& m) {
  TricopterParams p = model;
  p.m *= m.mass_factor;
  for (double* v : {&p.Ixx, &p.Iyy, &p.Izz, &p.Ixz}) *v *= m.inertia_factor;
  for (double* v : {&p.l1, &p.l2, &p.l3, &p.l4}) *v *= m.arm_length_factor;
  return p;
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

void check_acceptance(const Scenario& s, RunSummary& r) {
  const Acceptance& a = s.acceptance;
  std::vector<std::string>& f = r.failures;
  f.clear();
  auto num = [](double v) { return g(v); };
  const bool lifted = r.liftoff_time_s >= 0;
  if (a.required_liftoff && !lifted) f.push_back("never lifted off");
  if (a.min_altitude_after_liftoff_m && r.min_altitude_after_liftoff_m < *a.min_altitude_after_liftoff_m)
    f.push_back("min altitude after take-off " + num(r.min_altitude_after_liftoff_m) + " m < " +
                num(*a.min_altitude_after_liftoff_m) + " m");
  if (a.max_tilt_rad && r.max_tilt_rad > *a.max_tilt_rad)
    f.push_back("max tilt " + num(r.max_tilt_rad) + " rad > " + num(*a.max_tilt_rad) + " rad");
  if (r.nonfinite_samples > a.max_nonfinite_samples)
    f.push_back(std::to_string(r.nonfinite_samples) + " samples with a non-finite command or estimate (allowed " +
                std::to_string(a.max_nonfinite_samples) + ")");
  if (a.max_solver_failures && r.solver_failures > *a.max_solver_failures)
    f.push_back(std::to_string(r.solver_failures) + " solver failures > " + std::to_string(*a.max_solver_failures));
  if (a.max_ground_contacts_after_liftoff && r.ground_contacts_after_liftoff > *a.max_ground_contacts_after_liftoff)
    f.push_back(std::to_string(r.ground_contacts_after_liftoff) + " ground contacts after lift-off > " +
                std::to_string(*a.max_ground_contacts_after_liftoff));
  if (a.max_safe_mode_entries && r.safe_mode_entries > *a.max_safe_mode_entries)
    f.push_back(std::to_string(r.safe_mode_entries) + " safe-mode entries > " + std::to_string(*a.max_safe_mode_entries));
  if (a.max_rmse_position_m) {
    static const char* axis[3] = {"x", "y", "z"};
    for (int i = 0; i < 3; ++i) {
      if (!(r.rmse_position_m[i] <= (*a.max_rmse_position_m)[i]))
        f.push_back(std::string("position RMSE ") + axis[i] + " " + num(r.rmse_position_m[i]) + " m > " +
                    num((*a.max_rmse_position_m)[i]) + " m");
    }
  }
  if (a.max_KF_error_after_settle && !(r.KF_error_after_settle <= *a.max_KF_error_after_settle))
    f.push_back("K_F error after settling " + num(r.KF_error_after_settle) + " > " + num(*a.max_KF_error_after_settle));
  if (a.max_Ktau_error_after_settle && !(r.Ktau_error_after_settle <= *a.max_Ktau_error_after_settle))
    f.push_back("K_tau error after settling " + num(r.Ktau_error_after_settle) + " > " +
                num(*a.max_Ktau_error_after_settle));
  if (a.recovery) {
    const Acceptance::Recovery& c = *a.recovery;
    if (r.recovery_s < 0 || r.recovery_s > c.within_s)
      f.push_back("position error not back under " + num(c.error_m) + " m for " + num(c.hold_s) + " s within " +
                  num(c.within_s) + " s after t = " + num(c.after_s) + " s (" +
                  (r.recovery_s < 0 ? std::string("never") : "after " + num(r.recovery_s) + " s") + ")");
  }
  for (int bit : a.required_health_bits) {
    if (r.health_samples[bit] == 0)
      f.push_back(std::string("health bit ") + tricopter::health_bit_name(bit) + " never set");
  }
  if (r.partial) f.push_back("run stopped early after " + std::to_string(r.samples) + " samples");
  r.passed = f.empty();
}

namespace {

// RunOptions::l_nmpc_record_path: one row per sample (names from the
// generated problem), every value with 17 significant digits (exact).
void record_l_nmpc_header(std::ostream& os) {
  using LM = nmpc_generated::l_nmpc::Model;
  os << "sample";
  for (const char* n : LM::kParameterNames) os << ",p_" << n;
  for (const char* n : LM::kOnlineDataNames) os << ",od_" << n;
  for (int i = 0; i < LM::kNy; ++i) os << ",y_" << i;
  for (int i = 0; i < LM::kNyN; ++i) os << ",yN_" << i;
  for (const char* n : LM::kStateNames) os << ",x0_" << n;
  for (const char* n : LM::kControlNames) os << ",u_" << n;
  os << ",status\n";
}

void record_l_nmpc(std::ostream& os, int k, const tricopter::LoopOutput& out, const tricopter::FlightLoop::LowSolver& low) {
  char buf[32];
  auto put = [&](double v) {
    std::snprintf(buf, sizeof buf, ",%.17g", v);
    os << buf;
  };
  os << k;
  for (int i = 0; i < low.NP; ++i) put(low.parameters()(i));
  for (int i = 0; i < low.NOD; ++i) put(low.online_data(0)(i));
  for (int i = 0; i < low.NY; ++i) put(low.reference(0)(i));
  for (int i = 0; i < low.NYN; ++i) put(low.terminal_reference()(i));
  for (int i = 0; i < low.NX; ++i) put(out.state_estimate[6 + i]);
  for (int i = 0; i < 3; ++i) put(out.low_share[i]);
  put(out.low_tilt_rad);
  os << ',' << static_cast<int>(out.l_nmpc_status) << '\n';
}

}  // namespace

RunSummary run_scenario(const Scenario& s, const RunOptions& options) {
  const TricopterParams params = load_tricopter_params(s.model_file);
  const PlantMismatch& mismatch = s.plant_mismatch;
  PlantOptions plant_options;
  plant_options.rtol = s.plant_rtol;
  plant_options.atol = s.plant_atol;
  plant_options.motor_lag_s = mismatch.motor_lag_s;
  plant_options.servo_lag_s = mismatch.servo_lag_s;
  Plant plant(plant_params(params, mismatch), plant_options);
  State x0{};
  x0[kX] = s.initial_position_m[0];
  x0[kY] = s.initial_position_m[1];
  if (plant.reset(x0) != PlantStatus::kOk) throw std::runtime_error("plant reset failed: " + plant.last_error());

  // The controllers know the model file only (the mismatch is the plant's).
  tricopter::FlightLoopSettings settings;
  const int sample_hz = static_cast<int>(std::lround(1.0 / s.sample_s));
  settings.nmhe_every = sample_hz / s.nmhe_rate_hz;
  settings.h_nmpc_every = sample_hz / s.h_nmpc_rate_hz;
  settings.l_nmpc_every = sample_hz / s.l_nmpc_rate_hz;
  settings.rotor_speed_max_rad_s = params.limits.rotor_speed_max;
  settings.tilt_max_rad = params.limits.tilt_max;
  settings.rti_scheme = s.rti_scheme;
  settings.KF_prior_factor = s.estimator_KF_prior_factor;
  settings.Ktau_prior_factor = s.estimator_Ktau_prior_factor;
  settings.supervisor = s.supervisor;
  settings.mass_kg = params.m;
  if (const char* why = tricopter::validate(settings)) throw std::runtime_error(s.name + ": flight-loop settings: " + why);
  // The controller: the flight loop in-process, or the firmware over the SITL link.
  std::unique_ptr<tricopter::FlightLoop> loop;
  std::unique_ptr<tricopter::ReducedSensorsFlightLoop> reduced_loop;  // with `estimator: nmhe_reduced_sensors`
  std::unique_ptr<tricopter::FloatControllersFlightLoop> float_loop;  // with `controllers: float`
  std::unique_ptr<SitlClient> sitl;
  if (options.sitl_address.empty()) {
    // ~1 MB of solvers: not on the stack.
    if (s.float_controllers) float_loop = std::make_unique<tricopter::FloatControllersFlightLoop>(settings);
    else if (s.estimator == Scenario::Estimator::kNmhe) loop = std::make_unique<tricopter::FlightLoop>(settings);
    else reduced_loop = std::make_unique<tricopter::ReducedSensorsFlightLoop>(settings);
  } else {
    if (s.float_controllers) throw std::runtime_error(s.name + ": the firmware over the SITL link runs the double controllers");
    if (s.estimator != Scenario::Estimator::kNmhe)
      throw std::runtime_error(s.name + ": the firmware over the SITL link runs the NMHE (estimator: nmhe)");
    // The link has no "no measurement" datagram (the firmware's own timeout is its dropout).
    for (const Fault& f : s.faults) {
      if (f.kind == FaultKind::kMeasurementDropout)
        throw std::runtime_error(s.name + ": a measurement_dropout fault cannot be flown over the SITL link");
    }
    sitl = std::make_unique<SitlClient>(options.sitl_address, options.sitl_timeout_s, options.sitl_realtime);
  }
  const std::uint64_t start_ns = nmpc::now_ns();
  const auto sample_ns = static_cast<std::uint64_t>(std::llround(s.sample_s * 1e9));

  GaussianNoise measurement_noise(s.seed), process_noise(s.seed ^ 0x9e3779b97f4a7c15ULL);
  const double ns = s.noise_scale;
  const std::array<double, 16> sigma = {
      s.sigma_position_m * ns,    s.sigma_position_m * ns,    s.sigma_position_m * ns,
      s.sigma_velocity_m_s * ns,  s.sigma_velocity_m_s * ns,  s.sigma_velocity_m_s * ns,
      s.sigma_attitude_rad * ns,  s.sigma_attitude_rad * ns,  s.sigma_attitude_rad * ns,
      s.sigma_rate_rad_s * ns,    s.sigma_rate_rad_s * ns,    s.sigma_rate_rad_s * ns,
      s.sigma_rotor_speed_rad_s * ns, s.sigma_rotor_speed_rad_s * ns, s.sigma_rotor_speed_rad_s * ns,
      s.sigma_tilt_rad * ns};

  // Wind turbulence: per F_E axis a first-order (Gauss-Markov) process with the
  // fault's correlation time, sampled exactly at the sample rate, stationary sigma.
  struct Turbulence {
    GaussianNoise noise{0};
    std::array<double, 3> value{};
    bool started = false;
  };
  std::vector<Turbulence> turbulence(s.faults.size());
  for (size_t i = 0; i < s.faults.size(); ++i) turbulence[i].noise.reseed(s.faults[i].seed);

  std::unique_ptr<std::ofstream> log;
  if (!options.out_dir.empty()) {
    std::filesystem::create_directories(options.out_dir);
    log = std::make_unique<std::ofstream>(std::filesystem::path(options.out_dir) / "log.csv");
    if (!*log) throw std::runtime_error("cannot write " + (std::filesystem::path(options.out_dir) / "log.csv").string());
    Log().header(*log);
  }

  std::unique_ptr<std::ofstream> record;
  if (!options.l_nmpc_record_path.empty()) {
    if (!loop) throw std::runtime_error(s.name + ": the L-NMPC's inputs are recorded from the in-process double loop");
    record = std::make_unique<std::ofstream>(options.l_nmpc_record_path);
    if (!*record) throw std::runtime_error("cannot write " + options.l_nmpc_record_path);
    record_l_nmpc_header(*record);
  }

  RunSummary r;
  const int steps = static_cast<int>(std::lround(s.duration_s / s.sample_s));
  std::vector<double> t_nmhe, t_high, t_low, t_loop;
  t_nmhe.reserve(steps);
  t_high.reserve(steps);
  t_low.reserve(steps);
  t_loop.reserve(steps);
  std::array<double, 3> sq_pos{}, sq_att{}, sq_vel{}, sq_vel_true{};
  int estimator_samples = 0;
  int airborne_samples = 0, samples = 0;
  long touchdowns_at_liftoff = 0;
  double recovery_run_start = -1.0;
  bool was_safe = false;
  bool took_off = false;
  Input applied{}, previous_command{}, last_finite_command{};
  // Actuation delay: the command of sample k reaches the actuators at sample k + N
  // (until then they hold what they were given before the run: rotors stopped).
  std::deque<Input> in_transit(static_cast<size_t>(mismatch.actuation_delay_samples), Input{});
  const auto active = [](const Fault& f, double t) { return t + 1e-9 >= f.t_s && t + 1e-9 < f.t_s + f.duration_s; };
  const auto setpoint_nan = [&](double t) {
    for (const Fault& f : s.faults) {
      if (f.kind == FaultKind::kSetpointNan && active(f, t)) return true;
    }
    return false;
  };
  const std::array<double, 3> kNanPoint = {std::nan(""), std::nan(""), std::nan("")};
  for (int k = 0; k <= steps; ++k) {
    if (options.stop_requested && *options.stop_requested) {
      r.partial = true;
      break;
    }
    const double t = k * s.sample_s;
    const double factor = s.parameter_factor(t);
    const double KF = params.KF0 * factor * mismatch.KF_factor, Ktau = params.Ktau0 * factor * mismatch.Ktau_factor;
    const std::array<double, 3> ref = s.setpoint(t);  // the mission: the figures' reference
    const std::array<double, 3> given = setpoint_nan(t) ? kNanPoint : ref;  // what the loop is told

    // Measurement of the state and of the input applied over the last sample.
    std::array<double, 16> z{};
    for (int i = 0; i < 12; ++i) z[i] = plant.state()[i];
    for (int i = 0; i < 4; ++i) z[12 + i] = applied[i];
    measurement_noise.add(z, sigma);
    bool dropped = false;
    for (const Fault& f : s.faults) {
      if (f.kind == FaultKind::kOutlier && std::lround(f.t_s / s.sample_s) == k) z[f.state_index] += f.offset;
      if (f.kind == FaultKind::kMeasurementDropout && active(f, t)) dropped = true;
    }
    tricopter::Measurement m;
    std::copy(z.begin(), z.begin() + 12, m.state.begin());
    std::copy(z.begin() + 12, z.end(), m.applied_input.begin());

    tricopter::FlightLoop::PositionPreview preview;
    for (size_t j = 0; j < preview.size(); ++j) {
      const double tj = s.reference_preview ? t + j * nmpc_generated::h_nmpc::Model::kIntervalS : t;
      preview[j] = setpoint_nan(tj) ? kNanPoint : s.setpoint(tj);
    }
    if (sitl && options.sitl_realtime) {  // the plant keeps the wall clock's pace
      const std::uint64_t due = start_ns + static_cast<std::uint64_t>(k) * sample_ns;
      const std::uint64_t now = nmpc::now_ns();
      if (due > now) std::this_thread::sleep_for(std::chrono::nanoseconds(due - now));
    }
    // Real time: commands are taken until shortly before the sample ends (the plant's own step needs ~1 ms).
    const std::uint64_t collect_until = start_ns + static_cast<std::uint64_t>(k + 1) * sample_ns - sample_ns / 8;
    const tricopter::Measurement* delivered = dropped ? nullptr : &m;
    if (record && loop) {  // step() split, so that the L-NMPC's inputs are this sample's
      record_l_nmpc(*record, k, loop->feedback(delivered, preview), loop->low());
      loop->prepare();
    }
    const tricopter::LoopOutput& out = sitl   ? sitl->step(m, preview, t, collect_until)
                                       : record && loop ? loop->output()
                                       : loop ? loop->step(delivered, preview)
                                       : float_loop ? float_loop->step(delivered, preview)
                                                    : reduced_loop->step(delivered, preview);
    if (out.measurement_missing) ++r.measurements_missing;
    ++samples;

    // Figures of merit, from the plant.
    const State& x = plant.state();
    for (int i = 0; i < 3; ++i) sq_pos[i] += (x[i] - ref[i]) * (x[i] - ref[i]);
    if (!plant.on_ground()) {
      ++airborne_samples;
      for (int i = 0; i < 3; ++i) sq_att[i] += std::pow(x[6 + i] - out.high_command[i], 2);
      if (r.liftoff_time_s < 0) {
        r.liftoff_time_s = t;
        touchdowns_at_liftoff = plant.touchdown_count();
      }
    }
    // The take-off ends when the vehicle first reaches half its first set-point's
    // altitude; from then on the envelope's altitude counts.
    if (!took_off && r.liftoff_time_s >= 0 && x[kZ] >= 0.5 * s.waypoints.front().position_m[2]) {
      took_off = true;
      r.min_altitude_after_liftoff_m = x[kZ];
    }
    const double error_m = std::sqrt(std::pow(x[0] - ref[0], 2) + std::pow(x[1] - ref[1], 2) + std::pow(x[2] - ref[2], 2));
    if (took_off) r.min_altitude_after_liftoff_m = std::min(r.min_altitude_after_liftoff_m, x[kZ]);
    if (took_off) r.max_position_error_m = std::max(r.max_position_error_m, error_m);
    r.max_tilt_rad = std::max({r.max_tilt_rad, std::fabs(x[kPhi]), std::fabs(x[kTheta])});
    if (const auto& rc = s.acceptance.recovery; rc && t + 1e-9 >= rc->after_s && r.recovery_s < 0) {
      if (error_m < rc->error_m) {
        if (recovery_run_start < 0) recovery_run_start = t;
        if (t - recovery_run_start + 1e-9 >= rc->hold_s) r.recovery_s = recovery_run_start - rc->after_s;
      } else {
        recovery_run_start = -1.0;
      }
    }
    if (out.estimator_running) {
      ++estimator_samples;
      for (int i = 0; i < 3; ++i) {
        sq_vel[i] += std::pow(out.state_estimate[kU + i] - x[kU + i], 2);
        sq_vel_true[i] += x[kU + i] * x[kU + i];
      }
    }
    const bool command_finite = finite(out.command.data(), 4);
    if (!command_finite || !finite(out.state_estimate.data(), 12) || !std::isfinite(out.KF_estimate) ||
        !std::isfinite(out.Ktau_estimate)) {
      ++r.nonfinite_samples;
    }
    for (int b = 0; b < tricopter::kHealthBitCount; ++b) {
      if (out.health & (1u << b)) ++r.health_samples[b];
    }
    const bool safe = out.mode == tricopter::FlightMode::kSafeHold || out.mode == tricopter::FlightMode::kSafeDescent;
    if (safe && !was_safe) ++r.safe_mode_entries;
    was_safe = safe;

    const double since_change =
        t < s.nominal_until_s
            ? t - std::max(0.0, r.liftoff_time_s)
            : std::min(t - s.nominal_until_s,
                       std::fmod(t - s.nominal_until_s + s.variation_phase * s.variation_period_s, 0.5 * s.variation_period_s));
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
      for (double v : given) o << "," << g(v);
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
      o << "," << static_cast<int>(out.mode) << "," << out.health;
      for (double v : out.setpoint_m) o << "," << g(v);
      o << "," << g(out.innovation);
      for (double v : out.disturbance_estimate) o << "," << g(v);
      o << "\n";
      // Every row reaches the file as it is written: a killed run leaves whole rows.
      o.flush();
      if (!o) throw std::runtime_error("cannot write " + (std::filesystem::path(options.out_dir) / "log.csv").string());
    }
    if (options.progress && k % static_cast<int>(std::lround(5.0 / s.sample_s)) == 0) {
      std::fprintf(stderr, "\rtricopter-sim: t = %5.1f s of %.1f s", t, s.duration_s);
      std::fflush(stderr);
    }
    if (k == steps) break;

    // The plant: the command held over the sample, with a body force/moment disturbance
    // and the faults' earth-frame forces.
    ProcessDisturbance d;
    for (int i = 0; i < 3; ++i) {
      d.force_B[i] = process_noise.sample(s.sigma_force_N);
      d.moment_B[i] = process_noise.sample(s.sigma_moment_N_m);
    }
    std::array<double, 3> rotor_factor = {1.0, 1.0, 1.0};
    for (size_t i = 0; i < s.faults.size(); ++i) {
      const Fault& f = s.faults[i];
      if (t + 1e-9 < f.t_s) continue;
      if (f.kind == FaultKind::kRotorThrustLoss) rotor_factor[f.rotor - 1] *= f.factor;
      if (f.kind == FaultKind::kForce && active(f, t)) {
        for (int j = 0; j < 3; ++j) d.force_E[j] += f.force_N[j];
      }
      if (f.kind == FaultKind::kWind) {
        Turbulence& w = turbulence[i];
        const double a = std::exp(-s.sample_s / f.correlation_time_s);
        for (int j = 0; j < 3; ++j) {
          const double n = w.noise.sample(1.0);
          // Started from its stationary distribution, then x+ = a x + sqrt(1 - a^2) sigma n.
          w.value[j] = w.started ? a * w.value[j] + std::sqrt(1.0 - a * a) * f.turbulence_sigma_N[j] * n
                                 : f.turbulence_sigma_N[j] * n;
          d.force_E[j] += f.force_N[j] + w.value[j];
        }
        w.started = true;
      }
    }
    if (rotor_factor != plant.params().rotor_KF_factor && plant.set_rotor_KF_factors(rotor_factor) != PlantStatus::kOk)
      throw std::runtime_error("rotor fault: " + plant.last_error());
    // A non-finite command never reaches the actuators: they keep the last finite one.
    if (command_finite) last_finite_command = out.command;
    in_transit.push_back(last_finite_command);
    const Input command = in_transit.front();
    in_transit.pop_front();
    // A computational delay: the last command acts for the first command_delay_s of the sample.
    const double delay = k > 0 ? std::min(s.command_delay_s, s.sample_s) : 0.0;
    if ((delay > 0.0 && plant.step(previous_command, KF, Ktau, delay, d) != PlantStatus::kOk) ||
        (delay < s.sample_s && plant.step(command, KF, Ktau, s.sample_s - delay, d) != PlantStatus::kOk)) {
      throw std::runtime_error("plant step failed at t = " + std::to_string(t) + ": " + plant.last_error());
    }
    if (plant.input_was_saturated()) ++r.actuator_saturated_samples;
    previous_command = command;
    applied = plant.applied_input();
  }
  if (options.progress) std::fprintf(stderr, "\n");
  if (sitl) {
    sitl->finish();
    r.sitl = sitl->figures();
  }

  r.samples = samples;
  if (r.liftoff_time_s >= 0) r.ground_contacts_after_liftoff = static_cast<int>(plant.touchdown_count() - touchdowns_at_liftoff);
  for (int i = 0; i < 3; ++i) {
    r.rmse_position_m[i] = samples ? std::sqrt(sq_pos[i] / r.samples) : 0.0;
    r.rmse_attitude_deg[i] = airborne_samples ? std::sqrt(sq_att[i] / airborne_samples) * 180.0 / M_PI : 0.0;
    r.rmse_velocity_estimate_m_s[i] = estimator_samples ? std::sqrt(sq_vel[i] / estimator_samples) : 0.0;
    r.rms_velocity_m_s[i] = estimator_samples ? std::sqrt(sq_vel_true[i] / estimator_samples) : 0.0;
  }
  r.nmhe_us = nmpc::sample_stats(t_nmhe);
  r.h_nmpc_us = nmpc::sample_stats(t_high);
  r.l_nmpc_us = nmpc::sample_stats(t_low);
  r.loop_us = nmpc::sample_stats(t_loop);
  check_acceptance(s, r);
  if (!options.out_dir.empty()) write_summary((std::filesystem::path(options.out_dir) / "summary.json").string(), s, r);
  return r;
}

}  // namespace nmpc::sim
