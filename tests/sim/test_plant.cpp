// Tests of the host plant (sim/): truth model, YAML loader, CVODE integration against a
// fine-step RK4, ground contact, saturation, noise, error handling.
#include "sim/plant.hpp"
#include "sim/tricopter_dynamics.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <utility>
#include <vector>

#ifndef NMPC_CONFIG_DIR
#error "NMPC_CONFIG_DIR must point to the project's config/ folder"
#endif

namespace {

using nmpc::sim::GaussianNoise;
using nmpc::sim::Input;
using nmpc::sim::IntegrationMethod;
using nmpc::sim::Plant;
using nmpc::sim::PlantOptions;
using nmpc::sim::PlantStatus;
using nmpc::sim::ProcessDisturbance;
using nmpc::sim::State;
using nmpc::sim::TricopterParams;
namespace sim = nmpc::sim;

const std::string kConfig = std::string(NMPC_CONFIG_DIR) + "/tricopter.yaml";

const TricopterParams& params() {
  static const TricopterParams p = sim::load_tricopter_params(kConfig);
  return p;
}

// Spec section 6, as printed.
const Input kSpecTrimInput = {839.795, 853.402, 769.928, 0.1414};
constexpr double kSpecTrimPhi = -0.04130;

State trim_state(double phi, double z) {
  State x{};
  x[sim::kZ] = z;
  x[sim::kPhi] = phi;
  return x;
}

// Exact hover trim (Omega1..3, mu, phi) by Newton from the spec's rounded values:
// residual [vdot, wdot, pdot, qdot, rdot] = 0 at psi = theta = 0, zero velocities.
struct Trim {
  Input u;
  double phi;
};
Trim exact_trim() {
  const TricopterParams& P = params();
  double z[5] = {kSpecTrimInput[0], kSpecTrimInput[1], kSpecTrimInput[2], kSpecTrimInput[3],
                 kSpecTrimPhi};
  auto residual = [&](const double* zz, double* r) {
    const State xd = sim::tricopter_dynamics(P, trim_state(zz[4], 1.0),
                                             Input{zz[0], zz[1], zz[2], zz[3]}, P.KF0, P.Ktau0);
    r[0] = xd[sim::kV];
    r[1] = xd[sim::kW];
    r[2] = xd[sim::kP];
    r[3] = xd[sim::kQ];
    r[4] = xd[sim::kR];
  };
  for (int it = 0; it < 12; ++it) {
    double r[5], J[5][5];
    residual(z, r);
    for (int j = 0; j < 5; ++j) {
      double zp[5];
      std::copy(z, z + 5, zp);
      const double h = 1e-7 * std::max(1.0, std::abs(z[j]));
      zp[j] += h;
      double rp[5];
      residual(zp, rp);
      for (int i = 0; i < 5; ++i) J[i][j] = (rp[i] - r[i]) / h;
    }
    // Gaussian elimination with partial pivoting: J dz = -r.
    double b[5];
    for (int i = 0; i < 5; ++i) b[i] = -r[i];
    for (int k = 0; k < 5; ++k) {
      int piv = k;
      for (int i = k + 1; i < 5; ++i)
        if (std::abs(J[i][k]) > std::abs(J[piv][k])) piv = i;
      std::swap(J[k], J[piv]);
      std::swap(b[k], b[piv]);
      for (int i = k + 1; i < 5; ++i) {
        const double f = J[i][k] / J[k][k];
        for (int j = k; j < 5; ++j) J[i][j] -= f * J[k][j];
        b[i] -= f * b[k];
      }
    }
    for (int k = 4; k >= 0; --k) {
      double s = b[k];
      for (int j = k + 1; j < 5; ++j) s -= J[k][j] * b[j];
      b[k] = s / J[k][k];
    }
    for (int i = 0; i < 5; ++i) z[i] += b[i];
  }
  return {Input{z[0], z[1], z[2], z[3]}, z[4]};
}

Input scaled_thrust(const Input& u, double thrust_factor) {
  const double s = std::sqrt(thrust_factor);
  return {u[0] * s, u[1] * s, u[2] * s, u[3]};
}

// Fixed-step RK4 of the truth model with the input held over each sample.
State rk4_sample(const State& x0, const Input& u, double KF, double Ktau, double dt,
                 int substeps, const ProcessDisturbance* d = nullptr) {
  const TricopterParams& P = params();
  const double h = dt / substeps;
  State x = x0;
  for (int s = 0; s < substeps; ++s) {
    State k1 = sim::tricopter_dynamics(P, x, u, KF, Ktau, d), xt;
    for (int i = 0; i < 12; ++i) xt[i] = x[i] + 0.5 * h * k1[i];
    State k2 = sim::tricopter_dynamics(P, xt, u, KF, Ktau, d);
    for (int i = 0; i < 12; ++i) xt[i] = x[i] + 0.5 * h * k2[i];
    State k3 = sim::tricopter_dynamics(P, xt, u, KF, Ktau, d);
    for (int i = 0; i < 12; ++i) xt[i] = x[i] + h * k3[i];
    State k4 = sim::tricopter_dynamics(P, xt, u, KF, Ktau, d);
    for (int i = 0; i < 12; ++i) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
  }
  return x;
}

// A non-trivial input sequence around hover: every rotor and the tilt excited with
// different frequencies, plus K_F / K_tau steps (the parameters vary in flight).
struct Sample {
  Input u;
  double KF, Ktau;
};
constexpr double kTwoPi = 6.283185307179586;
std::vector<Sample> excitation(int n, double dt) {
  const TricopterParams& P = params();
  std::vector<Sample> seq;
  for (int k = 0; k < n; ++k) {
    const double t = k * dt;
    Sample s;
    s.u = {kSpecTrimInput[0] + 1.2 * std::sin(kTwoPi * 0.7 * t),
           kSpecTrimInput[1] + 1.0 * std::sin(kTwoPi * 1.1 * t + 0.4),
           kSpecTrimInput[2] + 1.6 * std::sin(kTwoPi * 0.9 * t + 1.0) + (k % 40 < 20 ? 0.6 : -0.6),
           kSpecTrimInput[3] + 0.006 * std::sin(kTwoPi * 1.3 * t)};
    s.KF = P.KF0 * (t < 1.0 ? 1.0 : 1.05);
    s.Ktau = P.Ktau0 * (t < 0.5 ? 1.0 : 0.9);
    seq.push_back(s);
  }
  return seq;
}

double max_abs_diff(const State& a, const State& b) {
  double e = 0.0;
  for (int i = 0; i < 12; ++i) e = std::max(e, std::abs(a[i] - b[i]));
  return e;
}

// ---------------------------------------------------------------------------------------
// Parameters

TEST(TricopterParams, LoadsConfigFile) {
  const TricopterParams& p = params();
  EXPECT_DOUBLE_EQ(p.m, 1.412);
  EXPECT_DOUBLE_EQ(p.g, 9.81);
  EXPECT_DOUBLE_EQ(p.l1, 0.357);
  EXPECT_DOUBLE_EQ(p.l2, 0.2845);
  EXPECT_DOUBLE_EQ(p.l3, 0.149);
  EXPECT_DOUBLE_EQ(p.l4, 0.2755);
  EXPECT_DOUBLE_EQ(p.Ixx, 0.0149);
  EXPECT_DOUBLE_EQ(p.Iyy, 0.0219);
  EXPECT_DOUBLE_EQ(p.Izz, 0.0344);
  EXPECT_DOUBLE_EQ(p.Ixz, 0.0202);
  EXPECT_DOUBLE_EQ(p.KF0, 6.85e-6);
  EXPECT_DOUBLE_EQ(p.Ktau0, 3.35e-7);
  EXPECT_DOUBLE_EQ(p.limits.rotor_speed_min, 0.0);
  EXPECT_DOUBLE_EQ(p.limits.rotor_speed_max, 1100.0);
  EXPECT_DOUBLE_EQ(p.limits.tilt_min, -0.5236);
  EXPECT_DOUBLE_EQ(p.limits.tilt_max, 0.5236);
}

std::string write_temp(const std::string& name, const std::string& text) {
  const std::string path = ::testing::TempDir() + name;
  std::ofstream(path) << text;
  return path;
}

TEST(TricopterParams, ErrorsNameTheProblem) {
  EXPECT_THROW(sim::load_tricopter_params("/nonexistent/tricopter.yaml"), std::runtime_error);

  const std::string good_limits =
      "limits:\n  rotor_speed_rad_s: {min: 0, max: 1100}\n  tilt_rad: {min: -0.5, max: 0.5}\n";
  const std::string all =
      "constants:\n  m: {value: 1.412}\n  g: 9.81\n  l1: {value: 0.357}\n  l2: {value: 0.2845}\n"
      "  l3: {value: 0.149}\n  l4: {value: 0.2755}\n  Ixx: {value: 0.0149}\n"
      "  Iyy: {value: 0.0219}\n  Izz: {value: 0.0344}\n  Ixz: {value: 0.0202}\n"
      "  KF0: {value: 6.85e-6}\n  Ktau0: {value: 3.35e-7}\n";
  // Plain numbers are accepted as well as {value: ...}.
  EXPECT_NO_THROW(sim::load_tricopter_params(write_temp("plant_ok.yaml", all + good_limits)));

  auto message_of = [](const std::string& path) {
    try {
      sim::load_tricopter_params(path);
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  std::string no_ixz = all;
  no_ixz.replace(no_ixz.find("  Ixz"), std::string("  Ixz: {value: 0.0202}\n").size(), "");
  EXPECT_NE(message_of(write_temp("plant_noixz.yaml", no_ixz + good_limits)).find("constants.Ixz"),
            std::string::npos);
  EXPECT_NE(message_of(write_temp("plant_nolim.yaml", all)).find("limits"), std::string::npos);
  std::string bad_m = all;
  bad_m.replace(bad_m.find("{value: 1.412}"), 14, "{value: heavy}");
  EXPECT_NE(message_of(write_temp("plant_badm.yaml", bad_m + good_limits)).find("constants.m"),
            std::string::npos);
  std::string neg_m = all;
  neg_m.replace(neg_m.find("{value: 1.412}"), 14, "{value: -1.0}");
  EXPECT_NE(message_of(write_temp("plant_negm.yaml", neg_m + good_limits)).find("mass"),
            std::string::npos);
  EXPECT_NE(message_of(write_temp("plant_syntax.yaml", "constants: {m: [1,\n")).find("YAML"),
            std::string::npos);
}

// ---------------------------------------------------------------------------------------
// Truth model

TEST(TricopterDynamics, SpecTestVector) {
  const State x = {0.1, -0.2, 1.3, 0.4, -0.3, 0.2, 0.05, -0.08, 0.3, 0.2, -0.1, 0.15};
  const Input u = {800, 870, 760, 0.2};
  const State expected = {0.458306354869,  -0.18232541649, 0.216131273971,  -0.808963147838,
                          -1.06541814123,  -0.223417305043, 0.188390051766, -0.10737190143,
                          0.145279267899,  49.8338399018,  -0.0926777125879, -27.7612850018};
  const State xdot = sim::tricopter_dynamics(params(), x, u, params().KF0, params().Ktau0);
  for (int i = 0; i < 12; ++i) {
    EXPECT_NEAR(xdot[i], expected[i], 1e-10 * std::abs(expected[i])) << "component " << i;
  }
}

TEST(TricopterDynamics, HoverTrim) {
  const TricopterParams& P = params();
  // The spec's trim as printed (mu to 4 digits): the translational accelerations are
  // < 1e-3; the angular ones are up to ~5e-3 rad/s^2 from the rounding of mu alone
  // (d rdot / d mu ~ 2e2 rad/s^2 per rad), so they get a 1e-2 bound.
  const State xd_spec = sim::tricopter_dynamics(P, trim_state(kSpecTrimPhi, 2.0), kSpecTrimInput,
                                                P.KF0, P.Ktau0);
  for (int i = 0; i < 9; ++i) EXPECT_LT(std::abs(xd_spec[i]), 1e-3) << "component " << i;
  for (int i = 9; i < 12; ++i) EXPECT_LT(std::abs(xd_spec[i]), 1e-2) << "component " << i;

  // The exact trim agrees with the printed one to its digits...
  const Trim tr = exact_trim();
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(tr.u[i], kSpecTrimInput[i], 5e-4) << "Omega" << i + 1;
  EXPECT_NEAR(tr.u[3], kSpecTrimInput[3], 5e-5);
  EXPECT_NEAR(tr.phi, kSpecTrimPhi, 5e-5);  // exact: -0.0413297
  // ...and there every acceleration vanishes.
  const State xd = sim::tricopter_dynamics(P, trim_state(tr.phi, 2.0), tr.u, P.KF0, P.Ktau0);
  for (int i = 0; i < 12; ++i) EXPECT_LT(std::abs(xd[i]), 1e-9) << "component " << i;
}

TEST(TricopterDynamics, DisturbanceIsAdditive) {
  const TricopterParams& P = params();
  const State x = {0.1, -0.2, 1.3, 0.4, -0.3, 0.2, 0.05, -0.08, 0.3, 0.2, -0.1, 0.15};
  const Input u = {800, 870, 760, 0.2};
  const State base = sim::tricopter_dynamics(P, x, u, P.KF0, P.Ktau0);
  ProcessDisturbance d;
  d.force_B = {0.3, -0.2, 0.5};
  d.moment_B = {0.01, -0.02, 0.005};
  for (int i = 0; i < 12; ++i) d.xdot[i] = 0.01 * (i + 1);
  const State with = sim::tricopter_dynamics(P, x, u, P.KF0, P.Ktau0, &d);
  const double G = P.Ixx * P.Izz - P.Ixz * P.Ixz;
  State expect = base;
  expect[sim::kU] += d.force_B[0] / P.m;
  expect[sim::kV] += d.force_B[1] / P.m;
  expect[sim::kW] += d.force_B[2] / P.m;
  expect[sim::kP] += (d.moment_B[0] * P.Izz - d.moment_B[2] * P.Ixz) / G;
  expect[sim::kQ] += d.moment_B[1] / P.Iyy;
  expect[sim::kR] += (d.moment_B[2] * P.Ixx - d.moment_B[0] * P.Ixz) / G;
  for (int i = 0; i < 12; ++i) {
    expect[i] += d.xdot[i];
    EXPECT_NEAR(with[i], expect[i], 1e-12 * (1.0 + std::abs(expect[i]))) << "component " << i;
  }
}

// ---------------------------------------------------------------------------------------
// CVODE plant vs fine-step RK4 (free flight, 2 s, 200 samples of 10 ms)

void check_against_rk4(const PlantOptions& opt, double tol_pos, double tol_all,
                       const char* label) {
  const double dt = 0.01;
  const int n = 200;
  const auto seq = excitation(n, dt);
  State x0 = trim_state(kSpecTrimPhi, 20.0);
  x0[sim::kU] = 0.5;
  x0[sim::kV] = -0.3;
  x0[sim::kP] = 0.1;
  x0[sim::kR] = -0.05;

  Plant plant(params(), opt);
  ASSERT_EQ(plant.reset(x0), PlantStatus::kOk);
  ASSERT_FALSE(plant.on_ground());
  State xr = x0;
  double max_err = 0.0, max_pos_err = 0.0, max_att = 0.0;
  for (int k = 0; k < n; ++k) {
    ASSERT_EQ(plant.step(seq[k].u, seq[k].KF, seq[k].Ktau, dt), PlantStatus::kOk)
        << plant.last_error();
    xr = rk4_sample(xr, seq[k].u, seq[k].KF, seq[k].Ktau, dt, 1000);  // h = 1e-5 s
    const State& xc = plant.state();
    for (int i = 0; i < 12; ++i) {
      const double e = std::abs(xc[i] - xr[i]);
      max_err = std::max(max_err, e);
      if (i < 3) max_pos_err = std::max(max_pos_err, e);
    }
    max_att = std::max({max_att, std::abs(xr[sim::kPhi]), std::abs(xr[sim::kTheta])});
  }
  EXPECT_FALSE(plant.on_ground());
  EXPECT_NEAR(plant.time(), n * dt, 1e-12);
  // The trajectory must be non-trivial: the vehicle rotates and moves.
  EXPECT_GT(max_att, 0.05);
  EXPECT_GT(max_abs_diff(xr, x0), 0.5);
  std::printf("[%s] max |CVODE - RK4| over 2 s: position %.3g m, any state %.3g; "
              "%ld model evaluations\n",
              label, max_pos_err, max_err, plant.rhs_evaluations());
  EXPECT_LT(max_pos_err, tol_pos);
  EXPECT_LT(max_err, tol_all);
}

TEST(PlantIntegration, AdamsDefaultMatchesRk4) {
  const PlantOptions opt;  // CV_ADAMS + fixed point, rtol = atol = 1e-10
  check_against_rk4(opt, 2e-7, 4e-7, "Adams rtol=atol=1e-10 (default)");
}

TEST(PlantIntegration, AdamsTightMatchesRk4) {
  PlantOptions opt;
  opt.rtol = 1e-12;
  opt.atol = 1e-12;
  check_against_rk4(opt, 5e-9, 1e-8, "Adams rtol=atol=1e-12");
}

TEST(PlantIntegration, BdfMatchesRk4) {
  PlantOptions opt;
  opt.method = IntegrationMethod::kBdfNewtonDense;
  check_against_rk4(opt, 5e-7, 1e-6, "BDF rtol=atol=1e-10");
}

TEST(PlantIntegration, HoversAtExactTrim) {
  const Trim tr = exact_trim();
  Plant plant(params());
  const State x0 = trim_state(tr.phi, 3.0);
  ASSERT_EQ(plant.reset(x0), PlantStatus::kOk);
  for (int k = 0; k < 100; ++k) ASSERT_EQ(plant.step(tr.u, 0.01), PlantStatus::kOk);
  EXPECT_LT(max_abs_diff(plant.state(), x0), 1e-8);
}

TEST(PlantIntegration, DisturbanceHeldOverStep) {
  // An upward body force equal to the weight holds a vehicle with stopped rotors.
  Plant plant(params());
  const State x0 = trim_state(0.0, 5.0);
  ASSERT_EQ(plant.reset(x0), PlantStatus::kOk);
  ProcessDisturbance d;
  d.force_B[2] = params().m * params().g;
  for (int k = 0; k < 50; ++k)
    ASSERT_EQ(plant.step(Input{0, 0, 0, 0}, params().KF0, params().Ktau0, 0.01, d),
              PlantStatus::kOk);
  EXPECT_LT(max_abs_diff(plant.state(), x0), 1e-12);
  // A state-derivative disturbance moves x at 0.2 m/s.
  ProcessDisturbance dx = d;
  dx.xdot[sim::kX] = 0.2;
  for (int k = 0; k < 50; ++k)
    ASSERT_EQ(plant.step(Input{0, 0, 0, 0}, params().KF0, params().Ktau0, 0.01, dx),
              PlantStatus::kOk);
  EXPECT_NEAR(plant.state()[sim::kX], 0.1, 1e-9);
  EXPECT_NEAR(plant.state()[sim::kZ], 5.0, 1e-12);
}

// ---------------------------------------------------------------------------------------
// Ground contact

TEST(PlantGround, RestsWithoutSinking) {
  const Trim tr = exact_trim();
  Plant plant(params());
  EXPECT_TRUE(plant.on_ground());  // constructed at the zero state, on the ground
  ASSERT_EQ(plant.reset(State{}), PlantStatus::kOk);
  EXPECT_TRUE(plant.on_ground());
  for (double factor : {0.0, 0.5, 0.9, 0.999}) {
    for (int k = 0; k < 100; ++k) {
      ASSERT_EQ(plant.step(scaled_thrust(tr.u, factor), 0.01), PlantStatus::kOk);
      for (int i = 0; i < 12; ++i) ASSERT_EQ(plant.state()[i], 0.0) << "factor " << factor;
      ASSERT_TRUE(plant.on_ground());
    }
  }
  // Asymmetric thrust below the weight: the ground also takes the moments.
  for (int k = 0; k < 50; ++k) {
    ASSERT_EQ(plant.step(Input{900, 300, 200, 0.5}, 0.01), PlantStatus::kOk);
    ASSERT_EQ(plant.state(), State{});
  }
  EXPECT_EQ(plant.touchdown_count(), 0);
}

TEST(PlantGround, LiftsOffWhenThrustExceedsWeight) {
  const TricopterParams& P = params();
  const Trim tr = exact_trim();
  Plant plant(P);
  ASSERT_EQ(plant.reset(State{}), PlantStatus::kOk);
  const Input u = scaled_thrust(tr.u, 1.1);  // moments still balanced
  // At phi = 0 (resting level) the vertical acceleration is Fz/m - g.
  const sim::BodyWrench w = sim::rotor_wrench(P, u.data(), P.KF0, P.Ktau0);
  const double a = w.force[2] / P.m - P.g;
  ASSERT_GT(a, 0.5);
  for (int k = 0; k < 100; ++k) {
    ASSERT_EQ(plant.step(u, 0.01), PlantStatus::kOk);
    const double t = 0.01 * (k + 1);
    EXPECT_NEAR(plant.state()[sim::kZ], 0.5 * a * t * t, 5e-8) << "t = " << t;
    EXPECT_NEAR(plant.state()[sim::kW], a * t, 5e-8);
  }
  EXPECT_FALSE(plant.on_ground());
  EXPECT_NEAR(plant.state()[sim::kV], w.force[1] / P.m * 1.0, 1e-8);  // tilted back rotor
}

TEST(PlantGround, FallingStopsAtGround) {
  const TricopterParams& P = params();
  Plant plant(P);
  State x0{};
  x0[sim::kZ] = 1.0;
  x0[sim::kU] = 0.7;  // forward velocity (level attitude: along x_E)
  ASSERT_EQ(plant.reset(x0), PlantStatus::kOk);
  ASSERT_FALSE(plant.on_ground());
  const double t_impact = std::sqrt(2.0 / P.g);  // 0.4515 s
  for (int k = 0; k < 100; ++k) {
    ASSERT_EQ(plant.step(Input{0, 0, 0, 0}, 0.01), PlantStatus::kOk) << plant.last_error();
    const double t = 0.01 * (k + 1);
    const State& x = plant.state();
    ASSERT_GE(x[sim::kZ], 0.0);
    if (t < t_impact) {
      EXPECT_NEAR(x[sim::kZ], 1.0 - 0.5 * P.g * t * t, 5e-8);  // CVODE at 1e-10
      EXPECT_FALSE(plant.on_ground());
    } else {
      EXPECT_TRUE(plant.on_ground());
      EXPECT_EQ(x[sim::kZ], 0.0);
      for (int i = sim::kU; i <= sim::kW; ++i) EXPECT_EQ(x[i], 0.0);
      for (int i = sim::kP; i <= sim::kR; ++i) EXPECT_EQ(x[i], 0.0);
      // Stopped where it touched down: the root is located precisely.
      EXPECT_NEAR(x[sim::kX], 0.7 * t_impact, 1e-7);
    }
  }
  EXPECT_EQ(plant.touchdown_count(), 1);
}

TEST(PlantGround, TouchdownLevelsUnlessAskedNotTo) {
  State x0{};
  x0[sim::kZ] = 0.5;
  x0[sim::kPhi] = 0.2;
  x0[sim::kTheta] = -0.1;
  x0[sim::kPsi] = 0.7;
  for (bool level : {true, false}) {
    PlantOptions opt;
    opt.level_on_touchdown = level;
    Plant plant(params(), opt);
    ASSERT_EQ(plant.reset(x0), PlantStatus::kOk);
    for (int k = 0; k < 50; ++k) ASSERT_EQ(plant.step(Input{0, 0, 0, 0}, 0.01), PlantStatus::kOk);
    ASSERT_TRUE(plant.on_ground());
    EXPECT_EQ(plant.state()[sim::kPhi], level ? 0.0 : 0.2);
    EXPECT_EQ(plant.state()[sim::kTheta], level ? 0.0 : -0.1);
    EXPECT_EQ(plant.state()[sim::kPsi], 0.7);
  }
}

TEST(PlantGround, TouchdownWithThrustRestartsFromRest) {
  const Trim tr = exact_trim();
  Plant plant(params());
  State x0 = trim_state(0.0, 0.02);
  x0[sim::kW] = -1.0;  // descending fast, thrust 10 % above weight cannot stop it in 2 cm
  ASSERT_EQ(plant.reset(x0), PlantStatus::kOk);
  const Input u = scaled_thrust(tr.u, 1.1);
  double zmin = 1.0;
  for (int k = 0; k < 50; ++k) {
    ASSERT_EQ(plant.step(u, 0.01), PlantStatus::kOk) << plant.last_error();
    zmin = std::min(zmin, plant.state()[sim::kZ]);
  }
  EXPECT_GE(zmin, 0.0);
  EXPECT_EQ(plant.touchdown_count(), 1);
  EXPECT_FALSE(plant.on_ground());
  EXPECT_GT(plant.state()[sim::kZ], 0.05);
  EXPECT_GT(plant.state()[sim::kW], 0.0);
}

TEST(PlantGround, ResetClampsBelowGround) {
  Plant plant(params());
  State x{};
  x[sim::kZ] = -0.3;
  x[sim::kW] = -2.0;
  x[sim::kP] = 1.0;
  x[sim::kPsi] = 0.4;
  ASSERT_EQ(plant.reset(x), PlantStatus::kOk);
  EXPECT_TRUE(plant.on_ground());
  EXPECT_EQ(plant.state()[sim::kZ], 0.0);
  EXPECT_EQ(plant.state()[sim::kW], 0.0);
  EXPECT_EQ(plant.state()[sim::kP], 0.0);
  EXPECT_EQ(plant.state()[sim::kPsi], 0.4);  // attitude kept
  // On the ground but moving up: flying.
  x[sim::kZ] = 0.0;
  x[sim::kW] = 1.0;
  ASSERT_EQ(plant.reset(x), PlantStatus::kOk);
  EXPECT_FALSE(plant.on_ground());
}

TEST(PlantGround, UpwardDisturbanceLiftsOff) {
  Plant plant(params());
  ProcessDisturbance d;
  d.force_B[2] = 0.99 * params().m * params().g;
  ASSERT_EQ(plant.step(Input{0, 0, 0, 0}, params().KF0, params().Ktau0, 0.01, d),
            PlantStatus::kOk);
  EXPECT_TRUE(plant.on_ground());
  d.force_B[2] = 1.01 * params().m * params().g;
  ASSERT_EQ(plant.step(Input{0, 0, 0, 0}, params().KF0, params().Ktau0, 0.01, d),
            PlantStatus::kOk);
  EXPECT_FALSE(plant.on_ground());
  EXPECT_GT(plant.state()[sim::kZ], 0.0);
}

TEST(PlantGround, HopsAndTumblesWithoutSinkingOrFailing) {
  // Random inputs around the weight with large rotor differences: the vehicle hops,
  // rolls, lands tilted, lifts off again. Every step must succeed, z must stay >= 0,
  // and a resting vehicle must be at rest.
  const Trim tr = exact_trim();
  Plant plant(params());
  std::mt19937_64 rng(2024);
  std::uniform_real_distribution<double> factor(0.8, 1.25), diff(-60.0, 60.0), tilt(-0.3, 0.3);
  long hops = 0;
  bool was_on_ground = true;
  for (int k = 0; k < 400; ++k) {
    const Input base = scaled_thrust(tr.u, factor(rng));
    const Input u = {base[0] + diff(rng), base[1] + diff(rng), base[2] + diff(rng), tilt(rng)};
    for (int j = 0; j < 3; ++j) {  // hold each random input for 30 ms
      ASSERT_EQ(plant.step(u, 0.01), PlantStatus::kOk) << plant.last_error();
      const State& x = plant.state();
      ASSERT_GE(x[sim::kZ], 0.0);
      if (plant.on_ground()) {
        ASSERT_EQ(x[sim::kZ], 0.0);
        for (int i : {sim::kU, sim::kV, sim::kW, sim::kP, sim::kQ, sim::kR}) ASSERT_EQ(x[i], 0.0);
      }
      if (was_on_ground && !plant.on_ground()) ++hops;
      was_on_ground = plant.on_ground();
    }
  }
  EXPECT_GT(hops, 1);
  EXPECT_GT(plant.touchdown_count(), 1);
}

// ---------------------------------------------------------------------------------------
// Saturation

TEST(PlantSaturation, ClampsToPhysicalLimits) {
  const auto& lim = params().limits;
  const Input raw = {2000.0, -50.0, 900.0, 1.0};
  const Input sat = sim::saturate_input(raw, lim);
  EXPECT_EQ(sat, (Input{lim.rotor_speed_max, lim.rotor_speed_min, 900.0, lim.tilt_max}));
  EXPECT_EQ(sim::saturate_input(Input{10, 20, 30, -2.0}, lim)[3], lim.tilt_min);

  State x0 = trim_state(0.0, 10.0);
  Plant a(params()), b(params());
  ASSERT_EQ(a.reset(x0), PlantStatus::kOk);
  ASSERT_EQ(b.reset(x0), PlantStatus::kOk);
  for (int k = 0; k < 20; ++k) {
    ASSERT_EQ(a.step(raw, 0.01), PlantStatus::kOk);
    ASSERT_EQ(b.step(sat, 0.01), PlantStatus::kOk);
  }
  EXPECT_TRUE(a.input_was_saturated());
  EXPECT_FALSE(b.input_was_saturated());
  EXPECT_EQ(a.applied_input(), sat);
  EXPECT_EQ(a.state(), b.state());
}

// ---------------------------------------------------------------------------------------
// Actuator lags, per-rotor thrust, earth-frame force (issue #10 plant faults)

// A first-order lag integrated with the body: the actuators' state after a step
// command is the exponential, in flight and on the ground.
TEST(PlantActuatorLag, FollowsTheFirstOrderResponse) {
  PlantOptions o;
  o.motor_lag_s = 0.03;
  o.servo_lag_s = 0.05;
  Plant plant(params(), o);
  ASSERT_EQ(plant.reset(trim_state(0.0, 10.0)), PlantStatus::kOk);
  const Input cmd = {800.0, 810.0, 700.0, 0.2};
  double t = 0.0;
  for (int k = 0; k < 5; ++k) {
    ASSERT_EQ(plant.step(cmd, 0.01), PlantStatus::kOk);
    t += 0.01;
    const Input& a = plant.applied_input();
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(a[i], cmd[i] * (1.0 - std::exp(-t / 0.03)), 1e-5 * cmd[i]) << k;
    EXPECT_NEAR(a[3], cmd[3] * (1.0 - std::exp(-t / 0.05)), 1e-7) << k;
  }
  EXPECT_FALSE(plant.input_was_saturated());

  // On the ground (rotors too slow to lift it) the same exponential, analytically.
  Plant ground(params(), o);
  ASSERT_EQ(ground.reset(State{}), PlantStatus::kOk);
  const Input idle = {300.0, 300.0, 300.0, -0.1};
  ASSERT_EQ(ground.step(idle, 0.02), PlantStatus::kOk);
  EXPECT_TRUE(ground.on_ground());
  EXPECT_NEAR(ground.applied_input()[0], 300.0 * (1.0 - std::exp(-0.02 / 0.03)), 1e-9);
  EXPECT_NEAR(ground.applied_input()[3], -0.1 * (1.0 - std::exp(-0.02 / 0.05)), 1e-12);
}

// Saturation acts on the command, and the lagging rotors give the vehicle less
// thrust at first: it climbs less than without the lag.
TEST(PlantActuatorLag, SaturatesTheCommandAndDelaysTheThrust) {
  PlantOptions lag;
  lag.motor_lag_s = 0.05;
  Plant a(params(), lag), b(params());
  const Trim tr = exact_trim();
  Input u = tr.u;
  for (int i = 0; i < 3; ++i) u[i] *= 1.1;
  ASSERT_EQ(a.reset(trim_state(tr.phi, 5.0)), PlantStatus::kOk);
  ASSERT_EQ(b.reset(trim_state(tr.phi, 5.0)), PlantStatus::kOk);
  for (int k = 0; k < 10; ++k) {
    ASSERT_EQ(a.step(u, 0.01), PlantStatus::kOk);
    ASSERT_EQ(b.step(u, 0.01), PlantStatus::kOk);
  }
  EXPECT_LT(a.state()[sim::kZ], 5.0);  // rotors started from rest
  EXPECT_GT(b.state()[sim::kZ], 5.0);
  ASSERT_EQ(a.step(Input{5000.0, 5000.0, 5000.0, 2.0}, 0.01), PlantStatus::kOk);
  EXPECT_TRUE(a.input_was_saturated());
  EXPECT_LT(a.applied_input()[0], params().limits.rotor_speed_max);
  EXPECT_EQ(a.applied_input()[3], params().limits.tilt_max);  // the servo has no lag here
}

TEST(PlantRotorFactors, OneRotorLosesThrustOnly) {
  TricopterParams p = params();
  const double u[4] = {800.0, 800.0, 800.0, 0.1};
  const sim::BodyWrench w0 = sim::rotor_wrench(p, u, p.KF0, p.Ktau0);
  p.rotor_KF_factor = {0.75, 1.0, 1.0};
  const sim::BodyWrench w1 = sim::rotor_wrench(p, u, p.KF0, p.Ktau0);
  const double F = p.KF0 * 800.0 * 800.0;
  EXPECT_NEAR(w0.force[2] - w1.force[2], 0.25 * F, 1e-12);
  EXPECT_NEAR(w1.moment[0] - w0.moment[0], 0.25 * F * p.l2, 1e-12);  // rolls to the right rotor's side
  EXPECT_EQ(w0.force[1], w1.force[1]);

  Plant plant(params());
  EXPECT_EQ(plant.set_rotor_KF_factors({-1.0, 1.0, 1.0}), PlantStatus::kInvalidArgument);
  ASSERT_EQ(plant.set_rotor_KF_factors({0.75, 1.0, 1.0}), PlantStatus::kOk);
  EXPECT_EQ(plant.params().rotor_KF_factor[0], 0.75);
  p.rotor_KF_factor = {1.0, 1.0, -0.1};
  EXPECT_THROW(sim::validate_tricopter_params(p), std::invalid_argument);
}

// An earth-frame force keeps its direction whatever the attitude.
TEST(TricopterDynamics, EarthFrameForceIsRotatedIntoTheBody) {
  const TricopterParams& P = params();
  State x = trim_state(0.3, 2.0);
  x[sim::kTheta] = -0.2;
  x[sim::kPsi] = 1.0;
  const Input u = {0.0, 0.0, 0.0, 0.0};
  ProcessDisturbance d;
  d.force_E = {0.0, 3.0, 0.0};
  const State a = sim::tricopter_dynamics(P, x, u, P.KF0, P.Ktau0, &d);
  const State b = sim::tricopter_dynamics(P, x, u, P.KF0, P.Ktau0);
  // Body acceleration difference rotated back to F_E: the force over the mass, along y_E.
  const std::array<double, 9> R = sim::rotation_earth_from_body(x[sim::kPhi], x[sim::kTheta], x[sim::kPsi]);
  for (int i = 0; i < 3; ++i) {
    double e = 0.0;
    for (int j = 0; j < 3; ++j) e += R[3 * i + j] * (a[sim::kU + j] - b[sim::kU + j]);
    EXPECT_NEAR(e, d.force_E[i] / P.m, 1e-12) << i;
  }
}

// ---------------------------------------------------------------------------------------
// Errors

TEST(PlantErrors, BadArgumentsLeaveStateAndPlantUsable) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const Trim tr = exact_trim();
  Plant plant(params());
  const State x0 = trim_state(tr.phi, 4.0);
  ASSERT_EQ(plant.reset(x0), PlantStatus::kOk);
  ASSERT_EQ(plant.step(tr.u, 0.01), PlantStatus::kOk);
  const State before = plant.state();
  const double t_before = plant.time();

  EXPECT_EQ(plant.step(Input{nan, 800, 800, 0}, 0.01), PlantStatus::kInvalidArgument);
  EXPECT_FALSE(plant.last_error().empty());
  EXPECT_EQ(plant.step(Input{800, 800, inf, 0}, 0.01), PlantStatus::kInvalidArgument);
  EXPECT_EQ(plant.step(tr.u, nan, params().Ktau0, 0.01), PlantStatus::kInvalidArgument);
  EXPECT_EQ(plant.step(tr.u, -1e-6, params().Ktau0, 0.01), PlantStatus::kInvalidArgument);
  EXPECT_EQ(plant.step(tr.u, 0.0), PlantStatus::kInvalidArgument);
  EXPECT_EQ(plant.step(tr.u, nan), PlantStatus::kInvalidArgument);
  ProcessDisturbance d;
  d.moment_B[1] = nan;
  EXPECT_EQ(plant.step(tr.u, params().KF0, params().Ktau0, 0.01, d),
            PlantStatus::kInvalidArgument);
  State bad = x0;
  bad[sim::kQ] = nan;
  EXPECT_EQ(plant.reset(bad), PlantStatus::kInvalidArgument);
  EXPECT_EQ(plant.state(), before);
  EXPECT_EQ(plant.time(), t_before);
  EXPECT_EQ(plant.set_tolerances(-1.0, 1e-9), PlantStatus::kInvalidArgument);

  // Still usable, with and without reset.
  ASSERT_EQ(plant.step(tr.u, 0.01), PlantStatus::kOk);
  EXPECT_TRUE(plant.last_error().empty());
  ASSERT_EQ(plant.reset(x0), PlantStatus::kOk);
  for (int k = 0; k < 10; ++k) ASSERT_EQ(plant.step(tr.u, 0.01), PlantStatus::kOk);
  EXPECT_LT(max_abs_diff(plant.state(), x0), 1e-8);
}

TEST(PlantErrors, CvodeFailuresAreReported) {
  const Trim tr = exact_trim();
  const State x0 = trim_state(tr.phi, 4.0);
  {
    // The model overflows (K_F huge): CVODE gives up on the right-hand side.
    Plant plant(params());
    ASSERT_EQ(plant.reset(x0), PlantStatus::kOk);
    EXPECT_EQ(plant.step(tr.u, std::numeric_limits<double>::max(), params().Ktau0, 0.01),
              PlantStatus::kIntegratorFailure);
    EXPECT_NE(plant.last_error().find("CVode"), std::string::npos) << plant.last_error();
    EXPECT_EQ(plant.state(), x0);
    EXPECT_EQ(plant.time(), 0.0);
    ASSERT_EQ(plant.step(tr.u, 0.01), PlantStatus::kOk) << plant.last_error();
  }
  {
    // Too few internal steps allowed for a long step.
    PlantOptions opt;
    opt.max_internal_steps = 5;
    Plant plant(params(), opt);
    ASSERT_EQ(plant.reset(x0), PlantStatus::kOk);
    EXPECT_EQ(plant.step(Input{1100, 0, 1100, 0.5}, 1.0), PlantStatus::kIntegratorFailure);
    EXPECT_NE(plant.last_error().find("CV_TOO_MUCH_WORK"), std::string::npos)
        << plant.last_error();
    EXPECT_EQ(plant.state(), x0);
    ASSERT_EQ(plant.reset(x0), PlantStatus::kOk);
    EXPECT_EQ(plant.step(tr.u, 1e-4), PlantStatus::kOk) << plant.last_error();
  }
}

TEST(PlantErrors, ConstructorValidates) {
  TricopterParams p = params();
  p.m = 0.0;
  EXPECT_THROW(Plant{p}, std::invalid_argument);
  EXPECT_THROW(Plant(params(), -1.0, 1e-9), std::invalid_argument);
}

TEST(Plant, IsMovable) {
  static_assert(!std::is_copy_constructible_v<Plant>);
  static_assert(!std::is_copy_assignable_v<Plant>);
  static_assert(std::is_nothrow_move_constructible_v<Plant>);
  const Trim tr = exact_trim();
  Plant a(params());
  ASSERT_EQ(a.reset(trim_state(tr.phi, 1.0)), PlantStatus::kOk);
  ASSERT_EQ(a.step(tr.u, 0.01), PlantStatus::kOk);
  Plant b(std::move(a));
  ASSERT_EQ(b.step(tr.u, 0.01), PlantStatus::kOk);
  EXPECT_NEAR(b.time(), 0.02, 1e-15);
  Plant c(params(), 1e-6, 1e-6);
  EXPECT_EQ(c.options().rtol, 1e-6);
  c = std::move(b);
  ASSERT_EQ(c.set_tolerances(1e-12, 1e-11), PlantStatus::kOk);
  EXPECT_EQ(c.options().rtol, 1e-12);
  EXPECT_EQ(c.options().atol, 1e-11);
  ASSERT_EQ(c.step(tr.u, 0.01), PlantStatus::kOk);
  EXPECT_NEAR(c.time(), 0.03, 1e-15);
}

// ---------------------------------------------------------------------------------------
// Noise

TEST(GaussianNoise, SeedDeterminesSequence) {
  const std::array<double, 16> sigma = {0.03,  0.03,  0.03,  0.045, 0.045, 0.045, 0.022, 0.022,
                                        0.022, 0.224, 0.224, 0.224, 0.003, 0.003, 0.003, 0.002};
  auto draw = [&](std::uint64_t seed) {
    GaussianNoise n(seed);
    std::vector<std::array<double, 16>> out;
    for (int k = 0; k < 100; ++k) out.push_back(n.sample(sigma));
    return out;
  };
  EXPECT_EQ(draw(42), draw(42));
  EXPECT_NE(draw(42), draw(43));

  GaussianNoise n(7);
  const auto first = n.sample(sigma);
  n.sample(std::array<double, 3>{1, 1, 1});  // odd count: leaves a cached pair member
  n.reseed(7);
  EXPECT_EQ(n.sample(sigma), first);
}

TEST(GaussianNoise, AddsScaledSamples) {
  GaussianNoise n(123);
  std::array<double, 3> v = {1.0, 2.0, 3.0};
  n.add(v, std::array<double, 3>{0.0, 0.0, 0.0});
  EXPECT_EQ(v, (std::array<double, 3>{1.0, 2.0, 3.0}));
  EXPECT_THROW(n.add(v, std::array<double, 3>{0.1, -0.1, 0.1}), std::invalid_argument);
  EXPECT_EQ(v, (std::array<double, 3>{1.0, 2.0, 3.0}));

  const int N = 20000;
  const std::array<double, 2> sigma = {0.5, 2.0};
  double sum[2] = {0, 0}, sq[2] = {0, 0};
  for (int k = 0; k < N; ++k) {
    const auto s = n.sample(sigma);
    for (int i = 0; i < 2; ++i) {
      sum[i] += s[i];
      sq[i] += s[i] * s[i];
    }
  }
  for (int i = 0; i < 2; ++i) {
    const double mean = sum[i] / N;
    const double sd = std::sqrt(sq[i] / N - mean * mean);
    EXPECT_NEAR(mean, 0.0, 4.0 * sigma[i] / std::sqrt(N));
    EXPECT_NEAR(sd / sigma[i], 1.0, 0.03);
  }
}

}  // namespace
