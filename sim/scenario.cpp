#include "sim/scenario.hpp"

#include "tricopter/health.hpp"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <set>
#include <stdexcept>
#include <system_error>

namespace nmpc::sim {

std::array<double, 3> Scenario::setpoint(double t_s) const {
  std::array<double, 3> p = waypoints.front().position_m;
  for (const Waypoint& w : waypoints) {
    if (t_s + 1e-9 >= w.t_s) p = w.position_m;
  }
  return p;
}

const char* to_string(FaultKind kind) {
  switch (kind) {
    case FaultKind::kRotorThrustLoss: return "rotor_thrust_loss";
    case FaultKind::kForce: return "force";
    case FaultKind::kWind: return "wind";
    case FaultKind::kMeasurementDropout: return "measurement_dropout";
    case FaultKind::kOutlier: return "outlier";
    case FaultKind::kSetpointNan: return "setpoint_nan";
  }
  return "unknown";
}

double Fault::end_s() const {
  switch (kind) {
    case FaultKind::kRotorThrustLoss:
    case FaultKind::kWind: return std::numeric_limits<double>::infinity();
    case FaultKind::kOutlier: return t_s;
    default: return t_s + duration_s;
  }
}

double Scenario::parameter_factor(double t_s) const {
  if (t_s < nominal_until_s) return 1.0;
  const double phase = std::fmod(t_s - nominal_until_s + variation_phase * variation_period_s, variation_period_s);
  return phase < 0.5 * variation_period_s ? 1.0 + variation_amplitude : 1.0 - variation_amplitude;
}

namespace {

class Reader {
 public:
  explicit Reader(std::string file) : file_(std::move(file)) {}
  [[noreturn]] void fail(const YAML::Node& n, const std::string& what) const {
    const int line = n.Mark().is_null() ? 0 : n.Mark().line + 1;
    throw std::runtime_error(file_ + (line ? ":" + std::to_string(line) : "") + ": " + what);
  }
  void keys(const YAML::Node& n, const std::string& what, const std::set<std::string>& allowed,
            const std::set<std::string>& required) const {
    if (!n || !n.IsMap()) fail(n, what + " must be a map");
    for (const auto& kv : n) {
      if (!allowed.count(kv.first.Scalar())) fail(kv.first, "unknown key '" + kv.first.Scalar() + "' in " + what);
    }
    for (const auto& k : required) {
      if (!n[k]) fail(n, "missing key '" + k + "' in " + what);
    }
  }
  double number(const YAML::Node& n, const std::string& what, bool positive = false) const {
    double v = 0;
    if (!n.IsScalar() || !YAML::convert<double>::decode(n, v) || !std::isfinite(v)) fail(n, what + " must be a number");
    if (positive && !(v > 0)) fail(n, what + " must be positive");
    if (v < 0) fail(n, what + " must not be negative");
    return v;
  }
  double signed_number(const YAML::Node& n, const std::string& what) const {
    double v = 0;
    if (!n.IsScalar() || !YAML::convert<double>::decode(n, v) || !std::isfinite(v)) fail(n, what + " must be a number");
    return v;
  }
  int rate(const YAML::Node& n, const std::string& what) const {
    int v = 0;
    if (!n.IsScalar() || !YAML::convert<int>::decode(n, v) || v <= 0) fail(n, what + " must be a positive integer");
    return v;
  }
  int count(const YAML::Node& n, const std::string& what) const {
    int v = 0;
    if (!n.IsScalar() || !YAML::convert<int>::decode(n, v) || v < 0) fail(n, what + " must be a non-negative integer");
    return v;
  }
  bool boolean(const YAML::Node& n, const std::string& what) const {
    bool v = false;
    if (!n.IsScalar() || !YAML::convert<bool>::decode(n, v)) fail(n, what + " must be true or false");
    return v;
  }
  template <std::size_t N>
  std::array<double, N> vector(const YAML::Node& n, const std::string& what) const {
    if (!n.IsSequence() || n.size() != N) fail(n, what + " must be a list of " + std::to_string(N) + " numbers");
    std::array<double, N> v{};
    for (std::size_t i = 0; i < N; ++i) v[i] = signed_number(n[i], what + " entry");
    return v;
  }

 private:
  std::string file_;
};

}  // namespace

namespace {

Scenario read_scenario(const YAML::Node& root, const std::string& path);

YAML::Node parse_yaml(const std::string& text, const std::string& path) {
  try {
    return YAML::Load(text);
  } catch (const YAML::ParserException& e) {
    throw std::runtime_error(path + ":" + std::to_string(e.mark.line + 1) + ": YAML syntax error: " + e.msg);
  }
}

}  // namespace

Scenario load_scenario(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open file");
  std::stringstream text;
  text << in.rdbuf();
  return parse_scenario(text.str(), path);
}

Scenario parse_scenario(const std::string& yaml_text, const std::string& origin) {
  return read_scenario(parse_yaml(yaml_text, origin), origin);
}

namespace {

void read_mismatch(const Reader& r, const YAML::Node& n, Scenario& s) {
  r.keys(n, "plant_mismatch",
         {"mass_factor", "inertia_factor", "arm_length_factor", "KF_factor", "Ktau_factor", "motor_lag_s", "servo_lag_s",
          "actuation_delay_samples"},
         {});
  PlantMismatch& m = s.plant_mismatch;
  auto factor = [&](const char* key, double& out) {
    if (n[key]) out = r.number(n[key], std::string("plant_mismatch.") + key, true);
  };
  factor("mass_factor", m.mass_factor);
  factor("inertia_factor", m.inertia_factor);
  factor("arm_length_factor", m.arm_length_factor);
  factor("KF_factor", m.KF_factor);
  factor("Ktau_factor", m.Ktau_factor);
  if (n["motor_lag_s"]) m.motor_lag_s = r.number(n["motor_lag_s"], "plant_mismatch.motor_lag_s");
  if (n["servo_lag_s"]) m.servo_lag_s = r.number(n["servo_lag_s"], "plant_mismatch.servo_lag_s");
  if (n["actuation_delay_samples"])
    m.actuation_delay_samples = r.count(n["actuation_delay_samples"], "plant_mismatch.actuation_delay_samples");
}

void read_supervisor(const Reader& r, const YAML::Node& n, tricopter::SupervisorSettings& v) {
  r.keys(n, "supervisor",
         {"geofence_min_m", "geofence_max_m", "max_step_m", "max_speed_m_s", "max_attitude_rad", "safe_mode_after_failures",
          "safe_hold_s", "safe_descent_m_s", "recovery_samples", "innovation_gate", "innovation_limit",
          "innovation_window", "diverged_after_outliers", "parameter_at_bound_s"},
         {});
  if (n["geofence_min_m"]) v.geofence_min_m = r.vector<3>(n["geofence_min_m"], "supervisor.geofence_min_m");
  if (n["geofence_max_m"]) v.geofence_max_m = r.vector<3>(n["geofence_max_m"], "supervisor.geofence_max_m");
  for (int i = 0; i < 3; ++i) {
    if (v.geofence_min_m[i] > v.geofence_max_m[i])
      r.fail(n["geofence_min_m"] ? n["geofence_min_m"] : n["geofence_max_m"], "supervisor: geofence_min_m above geofence_max_m");
  }
  const std::pair<const char*, double*> positive[] = {
      {"max_step_m", &v.max_step_m},         {"max_speed_m_s", &v.max_speed_m_s},
      {"max_attitude_rad", &v.max_attitude_rad}, {"safe_hold_s", &v.safe_hold_s},
      {"safe_descent_m_s", &v.safe_descent_m_s}, {"innovation_gate", &v.innovation_gate},
      {"innovation_limit", &v.innovation_limit}, {"parameter_at_bound_s", &v.parameter_at_bound_s}};
  for (const auto& [key, dst] : positive) {
    if (n[key]) *dst = r.number(n[key], std::string("supervisor.") + key, true);
  }
  const std::pair<const char*, int*> counts[] = {{"safe_mode_after_failures", &v.safe_mode_after_failures},
                                                 {"recovery_samples", &v.recovery_samples},
                                                 {"innovation_window", &v.innovation_window},
                                                 {"diverged_after_outliers", &v.diverged_after_outliers}};
  for (const auto& [key, dst] : counts) {
    if (n[key]) *dst = r.rate(n[key], std::string("supervisor.") + key);
  }
}

Fault read_fault(const Reader& r, const YAML::Node& n, const Scenario& s) {
  if (!n.IsMap() || !n["kind"]) r.fail(n, "a fault must be a map with a key 'kind'");
  const std::string kind = n["kind"].Scalar();
  Fault f;
  const std::string what = "fault '" + kind + "'";
  if (kind == "rotor_thrust_loss") {
    f.kind = FaultKind::kRotorThrustLoss;
    r.keys(n, what, {"kind", "t_s", "rotor", "factor"}, {"t_s", "rotor", "factor"});
    const int rotor = r.rate(n["rotor"], "rotor");
    if (rotor > 3) r.fail(n["rotor"], "rotor must be 1 (right), 2 (left) or 3 (back)");
    f.rotor = rotor;
    f.factor = r.number(n["factor"], "factor");
  } else if (kind == "force") {
    f.kind = FaultKind::kForce;
    r.keys(n, what, {"kind", "t_s", "duration_s", "force_N"}, {"t_s", "duration_s", "force_N"});
    f.duration_s = r.number(n["duration_s"], "duration_s", true);
    f.force_N = r.vector<3>(n["force_N"], "force_N");
  } else if (kind == "wind") {
    f.kind = FaultKind::kWind;
    r.keys(n, what, {"kind", "t_s", "mean_force_N", "turbulence_sigma_N", "correlation_time_s", "seed"},
           {"t_s", "mean_force_N"});
    f.force_N = r.vector<3>(n["mean_force_N"], "mean_force_N");
    if (n["turbulence_sigma_N"]) {
      f.turbulence_sigma_N = r.vector<3>(n["turbulence_sigma_N"], "turbulence_sigma_N");
      for (double v : f.turbulence_sigma_N) {
        if (v < 0) r.fail(n["turbulence_sigma_N"], "turbulence_sigma_N must not be negative");
      }
    }
    if (n["correlation_time_s"]) f.correlation_time_s = r.number(n["correlation_time_s"], "correlation_time_s", true);
    // Its own stream: adding a wind does not change the measurement or process noise.
    f.seed = s.seed ^ 0x5bd1e995ULL;
    if (n["seed"] && !YAML::convert<std::uint64_t>::decode(n["seed"], f.seed))
      r.fail(n["seed"], "seed must be a non-negative integer");
  } else if (kind == "measurement_dropout" || kind == "setpoint_nan") {
    f.kind = kind == "setpoint_nan" ? FaultKind::kSetpointNan : FaultKind::kMeasurementDropout;
    r.keys(n, what, {"kind", "t_s", "duration_s"}, {"t_s", "duration_s"});
    f.duration_s = r.number(n["duration_s"], "duration_s", true);
  } else if (kind == "outlier") {
    f.kind = FaultKind::kOutlier;
    r.keys(n, what, {"kind", "t_s", "state", "offset"}, {"t_s", "state", "offset"});
    static const char* names[12] = {"x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r"};
    const std::string state = n["state"].Scalar();
    f.state_index = -1;
    for (int i = 0; i < 12; ++i) {
      if (state == names[i]) f.state_index = i;
    }
    if (f.state_index < 0) r.fail(n["state"], "state must be one of x y z u v w phi theta psi p q r");
    f.offset = r.signed_number(n["offset"], "offset");
  } else {
    r.fail(n["kind"], "unknown fault kind '" + kind +
                          "' (rotor_thrust_loss, force, wind, measurement_dropout, outlier, setpoint_nan)");
  }
  f.t_s = r.number(n["t_s"], "fault t_s");
  if (f.t_s > s.duration_s) r.fail(n["t_s"], "fault t_s is after the end of the run (duration_s)");
  return f;
}

void read_acceptance(const Reader& r, const YAML::Node& n, Scenario& s) {
  r.keys(n, "acceptance",
         {"min_altitude_after_liftoff_m", "max_tilt_rad", "max_nonfinite_samples", "max_solver_failures",
          "max_ground_contacts_after_liftoff", "max_safe_mode_entries", "max_rmse_position_m", "recovery",
          "required_health", "required_liftoff", "max_KF_error_after_settle", "max_Ktau_error_after_settle"},
         {});
  Acceptance& a = s.acceptance;
  if (n["min_altitude_after_liftoff_m"])
    a.min_altitude_after_liftoff_m = r.signed_number(n["min_altitude_after_liftoff_m"], "min_altitude_after_liftoff_m");
  if (n["max_tilt_rad"]) a.max_tilt_rad = r.number(n["max_tilt_rad"], "max_tilt_rad", true);
  if (n["max_nonfinite_samples"]) a.max_nonfinite_samples = r.count(n["max_nonfinite_samples"], "max_nonfinite_samples");
  if (n["max_solver_failures"]) a.max_solver_failures = r.count(n["max_solver_failures"], "max_solver_failures");
  if (n["max_ground_contacts_after_liftoff"])
    a.max_ground_contacts_after_liftoff = r.count(n["max_ground_contacts_after_liftoff"], "max_ground_contacts_after_liftoff");
  if (n["max_safe_mode_entries"]) a.max_safe_mode_entries = r.count(n["max_safe_mode_entries"], "max_safe_mode_entries");
  if (n["max_rmse_position_m"]) {
    a.max_rmse_position_m = r.vector<3>(n["max_rmse_position_m"], "max_rmse_position_m");
    for (double v : *a.max_rmse_position_m) {
      if (!(v > 0)) r.fail(n["max_rmse_position_m"], "max_rmse_position_m entries must be positive");
    }
  }
  if (n["max_KF_error_after_settle"])
    a.max_KF_error_after_settle = r.number(n["max_KF_error_after_settle"], "max_KF_error_after_settle", true);
  if (n["max_Ktau_error_after_settle"])
    a.max_Ktau_error_after_settle = r.number(n["max_Ktau_error_after_settle"], "max_Ktau_error_after_settle", true);
  if (const YAML::Node rc = n["recovery"]) {
    r.keys(rc, "acceptance.recovery", {"after_s", "error_m", "within_s", "hold_s"}, {"after_s", "error_m", "within_s"});
    Acceptance::Recovery v;
    v.after_s = r.number(rc["after_s"], "recovery.after_s");
    v.error_m = r.number(rc["error_m"], "recovery.error_m", true);
    v.within_s = r.number(rc["within_s"], "recovery.within_s", true);
    if (rc["hold_s"]) v.hold_s = r.number(rc["hold_s"], "recovery.hold_s");
    if (v.after_s + v.within_s + v.hold_s > s.duration_s)
      r.fail(rc, "recovery: after_s + within_s + hold_s is beyond the end of the run (duration_s)");
    a.recovery = v;
  }
  if (const YAML::Node h = n["required_health"]) {
    if (!h.IsSequence()) r.fail(h, "required_health must be a list of health bit names");
    for (const auto& b : h) {
      int bit = -1;
      for (int i = 0; i < tricopter::kHealthBitCount; ++i) {
        if (b.Scalar() == tricopter::health_bit_name(i)) bit = i;
      }
      if (bit < 0) r.fail(b, "unknown health bit '" + b.Scalar() + "' (tricopter/health.hpp: health_bit_name)");
      a.required_health_bits.push_back(bit);
    }
  }
  if (n["required_liftoff"]) a.required_liftoff = r.boolean(n["required_liftoff"], "required_liftoff");
}

Scenario read_scenario(const YAML::Node& root, const std::string& path) {
  Reader r(path);
  r.keys(root, "the scenario",
         {"name", "model", "duration_s", "sample_s", "waypoints", "reference_preview", "rti_scheme", "estimator", "controllers", "command_delay_s", "parameter_variation",
          "rates_hz", "noise", "plant", "plant_mismatch", "initial_position_m", "faults", "estimator_prior", "supervisor",
          "acceptance"},
         {"name", "duration_s", "sample_s", "waypoints", "parameter_variation", "noise", "plant"});
  Scenario s;
  s.name = root["name"].Scalar();
  const std::string model = root["model"] ? root["model"].Scalar() : "tricopter.yaml";
  const std::filesystem::path folder = std::filesystem::path(path).parent_path();
  s.model_file = (folder / model).string();
  // The error_code overload: a name the file system refuses (too long, say)
  // is a scenario error at the `model:` key, not a filesystem_error.
  std::error_code fs_error;
  if (!std::filesystem::exists(s.model_file, fs_error)) {
    const std::string where = folder.empty() ? "the current folder" : "the scenario file's folder '" + folder.string() + "'";
    r.fail(root["model"] ? root["model"] : root,
           "model file not found: tried '" + s.model_file + "' ('" + model + "' relative to " + where + ")" +
               (fs_error ? " (" + fs_error.message() + ")" : std::string()) +
               (root["model"] ? "" : "; without a `model:` key the default 'tricopter.yaml' beside the scenario is used") +
               "; set `model:` to the model file's path relative to the scenario file, e.g. `model: ../tricopter.yaml`");
  }
  s.duration_s = r.number(root["duration_s"], "duration_s", true);
  s.sample_s = r.number(root["sample_s"], "sample_s", true);

  const YAML::Node wps = root["waypoints"];
  if (!wps.IsSequence() || wps.size() == 0) r.fail(wps, "waypoints must be a non-empty list");
  for (const auto& w : wps) {
    r.keys(w, "a waypoint", {"t_s", "position_m"}, {"t_s", "position_m"});
    Waypoint p;
    p.t_s = r.number(w["t_s"], "waypoint t_s");
    const YAML::Node pos = w["position_m"];
    if (!pos.IsSequence() || pos.size() != 3) r.fail(pos, "position_m must be a list of 3 numbers");
    for (int i = 0; i < 3; ++i) p.position_m[i] = r.signed_number(pos[i], "position_m entry");
    if (!s.waypoints.empty() && p.t_s <= s.waypoints.back().t_s) r.fail(w, "waypoints must be in increasing time");
    s.waypoints.push_back(p);
  }
  if (s.waypoints.front().t_s != 0.0) r.fail(wps, "the first waypoint must be at t_s = 0");

  if (const YAML::Node rp = root["reference_preview"]) {
    if (!rp.IsScalar() || !YAML::convert<bool>::decode(rp, s.reference_preview)) r.fail(rp, "reference_preview must be true or false");
  }

  if (const YAML::Node rs = root["rti_scheme"]) {
    if (!rs.IsScalar() || !tricopter::parse_rti_scheme(rs.Scalar().c_str(), &s.rti_scheme))
      r.fail(rs, "rti_scheme must be prepare_then_feedback or feedback_first");
  }

  if (const YAML::Node e = root["estimator"]) {
    const std::string name = e.IsScalar() ? e.Scalar() : "";
    if (name == "nmhe") s.estimator = Scenario::Estimator::kNmhe;
    else if (name == "nmhe_reduced_sensors") s.estimator = Scenario::Estimator::kNmheReducedSensors;
    else r.fail(e, "estimator must be nmhe or nmhe_reduced_sensors");
  }
  if (const YAML::Node c = root["controllers"]) {
    const std::string name = c.IsScalar() ? c.Scalar() : "";
    if (name == "float") s.float_controllers = true;
    else if (name != "double") r.fail(c, "controllers must be double or float");
    if (s.float_controllers && s.estimator != Scenario::Estimator::kNmhe)
      r.fail(c, "controllers: float flies with the NMHE (estimator: nmhe)");
  }

  if (const YAML::Node cd = root["command_delay_s"]) {
    s.command_delay_s = r.number(cd, "command_delay_s");
    if (s.command_delay_s >= s.sample_s) r.fail(cd, "command_delay_s must be shorter than sample_s");
  }

  const YAML::Node pv = root["parameter_variation"];
  r.keys(pv, "parameter_variation", {"nominal_until_s", "period_s", "amplitude", "phase"}, {"nominal_until_s", "period_s", "amplitude"});
  s.nominal_until_s = r.number(pv["nominal_until_s"], "nominal_until_s");
  s.variation_period_s = r.number(pv["period_s"], "period_s", true);
  s.variation_amplitude = r.number(pv["amplitude"], "amplitude");
  if (s.variation_amplitude >= 1.0) r.fail(pv["amplitude"], "amplitude must be below 1");
  if (const YAML::Node ph = pv["phase"]) {
    s.variation_phase = r.number(ph, "parameter_variation.phase");
    if (s.variation_phase >= 1.0) r.fail(ph, "parameter_variation.phase must be in [0, 1) (a fraction of period_s)");
  }

  if (const YAML::Node rates = root["rates_hz"]) {
    r.keys(rates, "rates_hz", {"nmhe", "h_nmpc", "l_nmpc"}, {});
    const int sample_hz = static_cast<int>(std::lround(1.0 / s.sample_s));
    auto read_rate = [&](const char* key, int& out) {
      if (!rates[key]) return;
      out = r.rate(rates[key], std::string("rates_hz.") + key);
      if (sample_hz % out != 0) r.fail(rates[key], std::string("rates_hz.") + key + " must divide the sample rate");
    };
    read_rate("nmhe", s.nmhe_rate_hz);
    read_rate("h_nmpc", s.h_nmpc_rate_hz);
    read_rate("l_nmpc", s.l_nmpc_rate_hz);
  }

  const YAML::Node noise = root["noise"];
  r.keys(noise, "noise", {"seed", "measurement_sigma", "process_sigma", "scale"}, {"seed"});
  if (noise["scale"]) s.noise_scale = r.number(noise["scale"], "noise.scale");
  std::uint64_t seed = 0;
  if (!YAML::convert<std::uint64_t>::decode(noise["seed"], seed)) r.fail(noise["seed"], "seed must be a non-negative integer");
  s.seed = seed;
  if (const YAML::Node m = noise["measurement_sigma"]) {
    r.keys(m, "measurement_sigma",
           {"position_m", "velocity_m_s", "attitude_rad", "rate_rad_s", "rotor_speed_rad_s", "tilt_rad"}, {});
    if (m["position_m"]) s.sigma_position_m = r.number(m["position_m"], "position_m");
    if (m["velocity_m_s"]) s.sigma_velocity_m_s = r.number(m["velocity_m_s"], "velocity_m_s");
    if (m["attitude_rad"]) s.sigma_attitude_rad = r.number(m["attitude_rad"], "attitude_rad");
    if (m["rate_rad_s"]) s.sigma_rate_rad_s = r.number(m["rate_rad_s"], "rate_rad_s");
    if (m["rotor_speed_rad_s"]) s.sigma_rotor_speed_rad_s = r.number(m["rotor_speed_rad_s"], "rotor_speed_rad_s");
    if (m["tilt_rad"]) s.sigma_tilt_rad = r.number(m["tilt_rad"], "tilt_rad");
  }
  if (const YAML::Node p = noise["process_sigma"]) {
    r.keys(p, "process_sigma", {"force_N", "moment_N_m"}, {});
    if (p["force_N"]) s.sigma_force_N = r.number(p["force_N"], "force_N");
    if (p["moment_N_m"]) s.sigma_moment_N_m = r.number(p["moment_N_m"], "moment_N_m");
  }

  const YAML::Node plant = root["plant"];
  r.keys(plant, "plant", {"rtol", "atol"}, {"rtol", "atol"});
  s.plant_rtol = r.number(plant["rtol"], "plant rtol", true);
  s.plant_atol = r.number(plant["atol"], "plant atol", true);

  if (const YAML::Node pm = root["plant_mismatch"]) read_mismatch(r, pm, s);
  if (const YAML::Node ip = root["initial_position_m"]) {
    if (!ip.IsSequence() || ip.size() != 2) r.fail(ip, "initial_position_m must be a list of 2 numbers (x, y)");
    for (int i = 0; i < 2; ++i) s.initial_position_m[i] = r.signed_number(ip[i], "initial_position_m entry");
  }
  if (const YAML::Node ep = root["estimator_prior"]) {
    r.keys(ep, "estimator_prior", {"KF_factor", "Ktau_factor"}, {});
    if (ep["KF_factor"]) s.estimator_KF_prior_factor = r.number(ep["KF_factor"], "estimator_prior.KF_factor", true);
    if (ep["Ktau_factor"]) s.estimator_Ktau_prior_factor = r.number(ep["Ktau_factor"], "estimator_prior.Ktau_factor", true);
  }
  if (const YAML::Node sv = root["supervisor"]) read_supervisor(r, sv, s.supervisor);
  if (const YAML::Node fs = root["faults"]) {
    if (!fs.IsSequence()) r.fail(fs, "faults must be a list");
    for (const auto& f : fs) s.faults.push_back(read_fault(r, f, s));
  }
  if (const YAML::Node ac = root["acceptance"]) read_acceptance(r, ac, s);
  return s;
}

}  // namespace

}  // namespace nmpc::sim
