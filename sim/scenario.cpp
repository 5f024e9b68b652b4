#include "sim/scenario.hpp"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <set>
#include <stdexcept>

namespace nmpc::sim {

std::array<double, 3> Scenario::setpoint(double t_s) const {
  std::array<double, 3> p = waypoints.front().position_m;
  for (const Waypoint& w : waypoints) {
    if (t_s + 1e-9 >= w.t_s) p = w.position_m;
  }
  return p;
}

double Scenario::parameter_factor(double t_s) const {
  if (t_s < nominal_until_s) return 1.0;
  const double phase = std::fmod(t_s - nominal_until_s, variation_period_s);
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

Scenario read_scenario(const YAML::Node& root, const std::string& path) {
  Reader r(path);
  r.keys(root, "the scenario",
         {"name", "model", "duration_s", "sample_s", "waypoints", "reference_preview", "rti_scheme", "command_delay_s", "parameter_variation",
          "rates_hz", "noise", "plant"},
         {"name", "duration_s", "sample_s", "waypoints", "parameter_variation", "noise", "plant"});
  Scenario s;
  s.name = root["name"].Scalar();
  const std::string model = root["model"] ? root["model"].Scalar() : "tricopter.yaml";
  s.model_file = (std::filesystem::path(path).parent_path() / model).string();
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

  if (const YAML::Node cd = root["command_delay_s"]) {
    s.command_delay_s = r.number(cd, "command_delay_s");
    if (s.command_delay_s >= s.sample_s) r.fail(cd, "command_delay_s must be shorter than sample_s");
  }

  const YAML::Node pv = root["parameter_variation"];
  r.keys(pv, "parameter_variation", {"nominal_until_s", "period_s", "amplitude"}, {"nominal_until_s", "period_s", "amplitude"});
  s.nominal_until_s = r.number(pv["nominal_until_s"], "nominal_until_s");
  s.variation_period_s = r.number(pv["period_s"], "period_s", true);
  s.variation_amplitude = r.number(pv["amplitude"], "amplitude");
  if (s.variation_amplitude >= 1.0) r.fail(pv["amplitude"], "amplitude must be below 1");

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
  r.keys(noise, "noise", {"seed", "measurement_sigma", "process_sigma"}, {"seed"});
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
  return s;
}

}  // namespace

}  // namespace nmpc::sim
