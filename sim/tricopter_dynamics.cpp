#include "sim/tricopter_dynamics.hpp"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <stdexcept>

namespace nmpc::sim {

namespace {

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw std::runtime_error("load_tricopter_params(" + path + "): " + what);
}

double read_number(const YAML::Node& node, const std::string& path, const std::string& key) {
  if (!node) fail(path, "missing key '" + key + "'");
  YAML::Node value = node;
  if (node.IsMap()) {
    value = node["value"];
    if (!value) fail(path, "key '" + key + "' has no 'value'");
  }
  if (!value.IsScalar()) fail(path, "key '" + key + "' is not a number");
  try {
    return value.as<double>();
  } catch (const YAML::Exception&) {
    fail(path, "key '" + key + "' is not a number: '" + value.Scalar() + "'");
  }
}

}  // namespace

void validate_tricopter_params(const TricopterParams& p) {
  const double all[] = {p.m,   p.g,   p.l1,  p.l2,  p.l3,  p.l4,
                        p.Ixx, p.Iyy, p.Izz, p.Ixz, p.KF0, p.Ktau0,
                        p.limits.rotor_speed_min, p.limits.rotor_speed_max,
                        p.limits.tilt_min, p.limits.tilt_max,
                        p.rotor_KF_factor[0], p.rotor_KF_factor[1], p.rotor_KF_factor[2]};
  for (double v : all) {
    if (!std::isfinite(v)) throw std::invalid_argument("tricopter parameters: non-finite value");
  }
  for (double f : p.rotor_KF_factor) {
    if (f < 0.0) throw std::invalid_argument("tricopter parameters: rotor_KF_factor must be >= 0");
  }
  if (!(p.m > 0.0)) throw std::invalid_argument("tricopter parameters: mass must be positive");
  if (!(p.Ixx > 0.0 && p.Iyy > 0.0 && p.Izz > 0.0))
    throw std::invalid_argument("tricopter parameters: inertias must be positive");
  if (!(p.Ixx * p.Izz - p.Ixz * p.Ixz > 0.0))
    throw std::invalid_argument("tricopter parameters: Ixx Izz - Ixz^2 must be positive");
  if (p.limits.rotor_speed_min > p.limits.rotor_speed_max)
    throw std::invalid_argument("tricopter parameters: rotor speed limit min > max");
  if (p.limits.tilt_min > p.limits.tilt_max)
    throw std::invalid_argument("tricopter parameters: tilt limit min > max");
}

TricopterParams load_tricopter_params(const std::string& path) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::BadFile&) {
    fail(path, "cannot open file");
  } catch (const YAML::Exception& e) {
    fail(path, std::string("YAML error: ") + e.what());
  }
  if (!root.IsMap()) fail(path, "top level is not a map");
  const YAML::Node c = root["constants"];
  if (!c || !c.IsMap()) fail(path, "missing map 'constants'");
  const YAML::Node lim = root["limits"];
  if (!lim || !lim.IsMap()) fail(path, "missing map 'limits'");

  TricopterParams p;
  struct Field {
    const char* key;
    double* dst;
  };
  const Field fields[] = {{"m", &p.m},     {"g", &p.g},     {"l1", &p.l1},   {"l2", &p.l2},
                          {"l3", &p.l3},   {"l4", &p.l4},   {"Ixx", &p.Ixx}, {"Iyy", &p.Iyy},
                          {"Izz", &p.Izz}, {"Ixz", &p.Ixz}, {"KF0", &p.KF0}, {"Ktau0", &p.Ktau0}};
  for (const Field& f : fields) *f.dst = read_number(c[f.key], path, std::string("constants.") + f.key);

  const YAML::Node rs = lim["rotor_speed_rad_s"];
  if (!rs || !rs.IsMap()) fail(path, "missing map 'limits.rotor_speed_rad_s'");
  p.limits.rotor_speed_min = read_number(rs["min"], path, "limits.rotor_speed_rad_s.min");
  p.limits.rotor_speed_max = read_number(rs["max"], path, "limits.rotor_speed_rad_s.max");
  const YAML::Node tilt = lim["tilt_rad"];
  if (!tilt || !tilt.IsMap()) fail(path, "missing map 'limits.tilt_rad'");
  p.limits.tilt_min = read_number(tilt["min"], path, "limits.tilt_rad.min");
  p.limits.tilt_max = read_number(tilt["max"], path, "limits.tilt_rad.max");

  try {
    validate_tricopter_params(p);
  } catch (const std::invalid_argument& e) {
    fail(path, e.what());
  }
  return p;
}

std::array<double, 9> rotation_earth_from_body(double phi, double theta, double psi) noexcept {
  const double cph = std::cos(phi), sph = std::sin(phi);
  const double cth = std::cos(theta), sth = std::sin(theta);
  const double cps = std::cos(psi), sps = std::sin(psi);
  return {cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps,
          cth * sps, sph * sth * sps + cph * cps, cph * sth * sps - sph * cps,
          -sth,      sph * cth,                   cph * cth};
}

BodyWrench rotor_wrench(const TricopterParams& P, const double* u, double KF,
                        double Ktau) noexcept {
  const double O1s = u[kOmega1] * u[kOmega1];
  const double O2s = u[kOmega2] * u[kOmega2];
  const double O3s = u[kOmega3] * u[kOmega3];
  const double smu = std::sin(u[kMu]), cmu = std::cos(u[kMu]);
  // (A factor of exactly 1 leaves KF bit for bit as it was.)
  const double KF1 = KF * P.rotor_KF_factor[0], KF2 = KF * P.rotor_KF_factor[1], KF3 = KF * P.rotor_KF_factor[2];
  const double F1 = KF1 * O1s, F2 = KF2 * O2s, F3 = KF3 * O3s;
  const double t1 = Ktau * O1s, t2 = Ktau * O2s, t3 = Ktau * O3s;
  BodyWrench w;
  w.force = {0.0, -F3 * smu, F1 + F2 + F3 * cmu};
  w.moment = {F2 * P.l4 - F1 * P.l2,
              F3 * cmu * P.l1 - (F1 + F2) * P.l3 + t3 * smu,
              t1 - t2 - t3 * cmu + F3 * smu * P.l1};
  return w;
}

void tricopter_dynamics(const TricopterParams& P, const double* x, const double* u,
                        double KF, double Ktau, double* xdot,
                        const ProcessDisturbance* d) noexcept {
  const double ub = x[kU], vb = x[kV], wb = x[kW];
  const double phi = x[kPhi], th = x[kTheta], psi = x[kPsi];
  const double p = x[kP], q = x[kQ], r = x[kR];

  BodyWrench wr = rotor_wrench(P, u, KF, Ktau);
  if (d != nullptr) {
    for (int i = 0; i < 3; ++i) {
      wr.force[i] += d->force_B[i];
      wr.moment[i] += d->moment_B[i];
    }
    const std::array<double, 3>& fe = d->force_E;
    if (fe[0] != 0.0 || fe[1] != 0.0 || fe[2] != 0.0) {  // F_B = R_EB^T F_E
      const std::array<double, 9> R = rotation_earth_from_body(x[kPhi], x[kTheta], x[kPsi]);
      for (int i = 0; i < 3; ++i) wr.force[i] += R[i] * fe[0] + R[3 + i] * fe[1] + R[6 + i] * fe[2];
    }
  }
  const double Fx = wr.force[0], Fy = wr.force[1], Fz = wr.force[2];
  const double tx = wr.moment[0], ty = wr.moment[1], tz = wr.moment[2];

  const double cph = std::cos(phi), sph = std::sin(phi);
  const double cth = std::cos(th), sth = std::sin(th);
  const double cps = std::cos(psi), sps = std::sin(psi);
  const double tth = sth / cth;

  // Position: R_EB [u v w].
  xdot[kX] = cth * cps * ub + (sph * sth * cps - cph * sps) * vb + (cph * sth * cps + sph * sps) * wb;
  xdot[kY] = cth * sps * ub + (sph * sth * sps + cph * cps) * vb + (cph * sth * sps - sph * cps) * wb;
  xdot[kZ] = -sth * ub + sph * cth * vb + cph * cth * wb;

  // Translation (Newton, in F_B).
  const double g = P.g, m = P.m;
  xdot[kU] = r * vb - q * wb + g * sth + Fx / m;
  xdot[kV] = p * wb - r * ub - g * sph * cth + Fy / m;
  xdot[kW] = q * ub - p * vb - g * cph * cth + Fz / m;

  // Euler angles: T_EB [p q r].
  xdot[kPhi] = p + sph * tth * q + cph * tth * r;
  xdot[kTheta] = cph * q - sph * r;
  xdot[kPsi] = (sph * q + cph * r) / cth;

  // Rotation (Euler, +Ixz off-diagonal).
  const double Ixx = P.Ixx, Iyy = P.Iyy, Izz = P.Izz, Ixz = P.Ixz;
  const double G = Ixx * Izz - Ixz * Ixz;
  const double A = -p * q * Ixz + q * r * (Iyy - Izz);
  const double C = q * r * Ixz + p * q * (Ixx - Iyy);
  xdot[kP] = (A * Izz - C * Ixz + tx * Izz - tz * Ixz) / G;
  xdot[kQ] = ((Izz - Ixx) / Iyy) * p * r - (Ixz / Iyy) * (r * r - p * p) + ty / Iyy;
  xdot[kR] = (C * Ixx - A * Ixz + tz * Ixx - tx * Ixz) / G;

  if (d != nullptr) {
    for (int i = 0; i < kNumStates; ++i) xdot[i] += d->xdot[i];
  }
}

State tricopter_dynamics(const TricopterParams& p, const State& x, const Input& u, double KF,
                         double Ktau, const ProcessDisturbance* disturbance) noexcept {
  State xdot{};
  tricopter_dynamics(p, x.data(), u.data(), KF, Ktau, xdot.data(), disturbance);
  return xdot;
}

}  // namespace nmpc::sim
