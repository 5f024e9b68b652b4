// Tilt-rotor tricopter: hand-written 12-state equations of motion (the simulator's
// "truth" model) and the physical constants of config/tricopter.yaml.
//
// This file is deliberately independent of the generated solver code: it is written
// directly from shared/reference/tricopter-spec.md, section 2 (whose signs are
// authoritative), so that the closed loop is checked against a model that did not go
// through the code generator.
//
//   state  x = [x, y, z, u, v, w, phi, theta, psi, p, q, r]
//            position in F_E (z up), linear velocity and body rates in F_B,
//            ZYX Euler angles (yaw psi, pitch theta, roll phi)
//   input  u = [Omega1, Omega2, Omega3, mu]   rotor speeds (rad/s), back-rotor tilt (rad)
//   params    K_F (N s^2), K_tau (N m s^2)   time-varying, passed per call
//
// Rotor 1 right (l3, -l2, 0), rotor 2 left (l3, +l4, 0), rotor 3 back (-l1, 0, 0) tilted
// about x_B by mu. F_i = K_F Omega_i^2, tau_i = K_tau Omega_i^2. The thrust enters with
// Omega_i^2, so the sign of a rotor speed does not matter; the plant saturates it to the
// physical limits (>= 0) before it gets here.
#pragma once

#include <array>
#include <string>

namespace nmpc::sim {

inline constexpr int kNumStates = 12;
inline constexpr int kNumInputs = 4;

using State = std::array<double, kNumStates>;
using Input = std::array<double, kNumInputs>;

// Indices into State / Input.
enum StateIndex : int { kX = 0, kY, kZ, kU, kV, kW, kPhi, kTheta, kPsi, kP, kQ, kR };
enum InputIndex : int { kOmega1 = 0, kOmega2, kOmega3, kMu };

// Physical actuator limits (config/tricopter.yaml, block `limits`): what the plant
// saturates at. Wider than any solver bound.
struct TricopterLimits {
  double rotor_speed_min = 0.0;     // rad/s
  double rotor_speed_max = 1100.0;  // rad/s
  double tilt_min = -0.5236;        // rad
  double tilt_max = 0.5236;         // rad
};

// Physical constants (Table I of the paper). The default member values are Table I and
// the limits of config/tricopter.yaml, so that a default-constructed object is usable;
// the config file is the source of truth: load it with load_tricopter_params().
struct TricopterParams {
  double m = 1.412;      // kg
  double g = 9.81;       // m/s^2
  double l1 = 0.357;     // m, back rotor arm (along -x_B)
  double l2 = 0.2845;    // m, right rotor arm (along -y_B)
  double l3 = 0.149;     // m, front rotors' arm (along +x_B)
  double l4 = 0.2755;    // m, left rotor arm (along +y_B)
  double Ixx = 0.0149;   // kg m^2
  double Iyy = 0.0219;   // kg m^2
  double Izz = 0.0344;   // kg m^2
  double Ixz = 0.0202;   // kg m^2 (+Ixz off-diagonal)
  double KF0 = 6.85e-6;  // N s^2, nominal thrust coefficient
  double Ktau0 = 3.35e-7;  // N m s^2, nominal drag-moment coefficient
  // Each rotor's thrust coefficient relative to the K_F passed per call (a damaged
  // propeller: rotor_KF_factor[i] < 1). Not in the model file; 1 unless a scenario's
  // fault sets it. The drag moment of the rotor is left as it is.
  std::array<double, 3> rotor_KF_factor{1.0, 1.0, 1.0};
  TricopterLimits limits;
};

// Reads `constants` (each either `{value: ...}` or a plain number) and `limits`
// (`rotor_speed_rad_s: {min, max}`, `tilt_rad: {min, max}`) from a YAML file of the form
// of config/tricopter.yaml. Every field above is required but rotor_KF_factor (1). Throws std::runtime_error
// (message names the file and the key) if the file cannot be read or parsed, a key is
// missing or not a number, or the values are not physical (m, inertias not positive,
// Ixx Izz - Ixz^2 <= 0, a limit's min > max, a negative rotor_KF_factor, anything
// non-finite).
TricopterParams load_tricopter_params(const std::string& path);

// Throws std::invalid_argument if the parameters are not physical (see above).
void validate_tricopter_params(const TricopterParams& params);

// Additive process disturbance, held constant by the caller over a step.
//   force_B, moment_B: added to the rotor forces / moments in F_B (N, N m);
//   force_E:           a force fixed in F_E (N, z up: a gust or wind), rotated into
//                      F_B with the attitude at each evaluation, so it keeps its
//                      earth-frame direction while the vehicle turns within a step;
//   xdot:              added to the state derivative (any units of x per second),
//                      e.g. the w_k of the estimator's model divided by the step.
struct ProcessDisturbance {
  std::array<double, 3> force_B{};
  std::array<double, 3> moment_B{};
  std::array<double, 3> force_E{};
  State xdot{};
};

// The body-frame forces and moments of the rotors (spec section 2), without gravity.
struct BodyWrench {
  std::array<double, 3> force{};   // Fx, Fy, Fz (N)
  std::array<double, 3> moment{};  // tau_x, tau_y, tau_z (N m)
};
BodyWrench rotor_wrench(const TricopterParams& p, const double* u, double KF,
                        double Ktau) noexcept;

// xdot = f(x, u; K_F, K_tau) (+ disturbance). x, u, xdot: arrays of 12, 4, 12 doubles;
// xdot must not alias x. No checks: non-finite inputs give non-finite outputs, and the
// Euler-angle kinematics are singular at cos(theta) = 0.
void tricopter_dynamics(const TricopterParams& p, const double* x, const double* u,
                        double KF, double Ktau, double* xdot,
                        const ProcessDisturbance* disturbance = nullptr) noexcept;

State tricopter_dynamics(const TricopterParams& p, const State& x, const Input& u,
                         double KF, double Ktau,
                         const ProcessDisturbance* disturbance = nullptr) noexcept;

// Rotation F_B -> F_E (R_EB of the spec), row-major: v_E[i] = sum_j R[3 i + j] v_B[j].
std::array<double, 9> rotation_earth_from_body(double phi, double theta, double psi) noexcept;

}  // namespace nmpc::sim
