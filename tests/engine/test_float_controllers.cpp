// The float controllers (h_nmpc_float, l_nmpc_float: config/h_nmpc.yaml and
// config/l_nmpc.yaml generated with scalar float, config/CMakeLists.txt)
// against the double ones on nmpc-bench's closed loops: the same references,
// online data and parameters, the double controller flying the double model
// (RK4 of the generated dynamics), the float one fed the same measured state
// every step (its own trajectory guess, shifted as in flight). The reference
// is the double solver (exact QP solutions, tests/engine/test_rti.cpp); the
// difference of the applied controls is float rounding in the model
// functions, the linearisation and the QP.
#include "nmpc/rti.hpp"
#include "nmpc/rti_c_api.hpp"

#include "h_nmpc_float_model.hpp"
#include "h_nmpc_model.hpp"
#include "l_nmpc_float_model.hpp"
#include "l_nmpc_model.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <functional>
#include <type_traits>

namespace {

static_assert(std::is_same_v<nmpc::RtiSolver<nmpc_generated::h_nmpc_float::Model>::Scalar, float> &&
                  std::is_same_v<nmpc::RtiSolver<nmpc_generated::h_nmpc::Model>::Scalar, double>,
              "the solver's scalar is the generated Model's");

// Hover shares of each level (spec section 6), as in nmpc-bench.
constexpr double kShare[3] = {839.795 / M_SQRT2, 853.402 / M_SQRT2, 769.928 / M_SQRT2};

template <class DModel, class FModel>
struct Comparison {
  static constexpr int NU = DModel::kNu;
  std::array<double, NU> max_du{};  // max |u_float - u_double| over the loop, per control
  int steps = 0;
  int float_failures = 0;     // float feedback not kSuccess
  int double_failures = 0;
  int float_fallbacks = 0;    // float QP on the interior-point path
  int double_fallbacks = 0;
};

// `reference(step, y, yN)` sets both controllers' references (nmpc-bench's).
template <class DModel, class FModel>
Comparison<DModel, FModel> compare(const std::array<double, DModel::kNod>& od_values,
                                   const std::array<double, DModel::kNp>& p_values, int steps,
                                   const std::function<void(int, double*, double*)>& reference,
                                   bool interior_point = false) {
  using DSolver = nmpc::RtiSolver<DModel>;
  using FSolver = nmpc::RtiSolver<FModel>;
  static_assert(std::is_same_v<typename FSolver::Scalar, float>, "FModel is a float model");
  static DSolver d;  // static storage, as on the vehicle
  static FSolver f;
  d.reset();
  f.reset();
  // Every QP by the interior point (cold start, then the polish): the
  // fallback path in float.
  d.qp_solver().options().use_prepared = !interior_point;
  f.qp_solver().options().use_prepared = !interior_point;
  const Eigen::Map<const typename DSolver::VecOd> od(od_values.data());
  const Eigen::Map<const typename DSolver::VecP> p(p_values.data());
  EXPECT_EQ(d.set_online_data(od), nmpc::SolverStatus::kSuccess);
  EXPECT_EQ(d.set_parameters(p), nmpc::SolverStatus::kSuccess);
  EXPECT_EQ(f.set_online_data(od.template cast<float>()), nmpc::SolverStatus::kSuccess);
  EXPECT_EQ(f.set_parameters(p.template cast<float>()), nmpc::SolverStatus::kSuccess);
  typename DSolver::VecY y;
  typename DSolver::VecYN yN;
  for (int i = 0; i < DModel::kNy; ++i) y(i) = DModel::kStageReference[i];
  for (int i = 0; i < DModel::kNyN; ++i) yN(i) = DModel::kTerminalReference[i];
  typename DSolver::VecX x = DSolver::VecX::Zero();
  Comparison<DModel, FModel> c;
  using Path = typename DSolver::QpSolverType::Path;
  for (int s = 0; s < steps; ++s) {
    reference(s, y.data(), yN.data());
    d.set_reference(y);
    d.set_terminal_reference(yN);
    f.set_reference(y.template cast<float>());
    f.set_terminal_reference(yN.template cast<float>());
    EXPECT_EQ(d.preparation(), nmpc::SolverStatus::kSuccess) << s;
    EXPECT_EQ(f.preparation(), nmpc::SolverStatus::kSuccess) << s;
    const nmpc::SolverStatus ds = d.feedback(x), fs = f.feedback(x.template cast<float>());
    c.double_failures += ds != nmpc::SolverStatus::kSuccess;
    c.float_failures += fs != nmpc::SolverStatus::kSuccess;
    c.double_fallbacks += d.qp_solver().last_path() == Path::kInteriorPoint;
    c.float_fallbacks += static_cast<int>(f.qp_solver().last_path()) == static_cast<int>(Path::kInteriorPoint);
    const typename DSolver::VecU u = d.u(0);
    for (int i = 0; i < DModel::kNu; ++i) {
      c.max_du[i] = std::max(c.max_du[i], std::abs(double(f.u(0)(i)) - u(i)));
    }
    nmpc::Rk4Integrator<DModel>::simulate(x, u, p, od, x);
    d.shift();
    f.shift();
    ++c.steps;
  }
  return c;
}

template <class C>
void report(const char* name, const C& c, const char* const* control_names) {
  std::printf("%s float vs double, %d closed-loop steps: max |du|", name, c.steps);
  for (int i = 0; i < C::NU; ++i) std::printf(" %s %.3g", control_names[i], c.max_du[i]);
  std::printf("; interior-point steps float %d, double %d\n", c.float_fallbacks, c.double_fallbacks);
}

// nmpc-bench's H-NMPC loop: way points of a 1.5 m square, a new one every 2 s.
auto high_loop(bool interior_point) {
  return compare<nmpc_generated::h_nmpc::Model, nmpc_generated::h_nmpc_float::Model>(
      {0, 0, 0, 0.1414, kShare[0], kShare[1], kShare[2], 0, 0}, {6.85e-6}, 2400,
      [](int s, double* y, double* yN) {
        static const double wp[4][3] = {{1.5, 0, 0.5}, {1.5, 1.5, 0}, {0, 1.5, -0.5}, {0, 0, 0}};
        const double* w = wp[(s / 200) % 4];
        for (int i = 0; i < 3; ++i) y[i] = yN[i] = w[i];
      },
      interior_point);
}

// nmpc-bench's L-NMPC loop: attitude steps of 0.3 rad, a new one every second.
auto low_loop(bool interior_point) {
  return compare<nmpc_generated::l_nmpc::Model, nmpc_generated::l_nmpc_float::Model>(
      {kShare[0], kShare[1], kShare[2], 0, 0}, {6.85e-6, 3.35e-7}, 1200,
      [](int s, double* y, double* yN) {
        static const double att[4][3] = {{0.3, 0, 0}, {0, -0.3, 0}, {0, 0, 0.3}, {0, 0, 0}};
        const double* a = att[(s / 100) % 4];
        for (int i = 0; i < 3; ++i) y[i] = yN[i] = a[i];
      },
      interior_point);
}

// No failure, and each control's difference within its bound.
template <class C>
void expect_matches(const C& c, const std::array<double, C::NU>& bound) {
  EXPECT_EQ(c.double_failures, 0);
  EXPECT_EQ(c.float_failures, 0);
  for (int i = 0; i < C::NU; ++i) EXPECT_LT(c.max_du[i], bound[i]) << "control " << i;
}

// The bounds are ~10x the maxima measured on these loops (2026-12-22: a few
// ulps of float at each control's magnitude, 1.4 rad and ~7 N for the
// H-NMPC's, ~600 rad/s for the rotor speeds): H-NMPC 4.7e-7, 3.3e-7,
// 1.0e-7 rad, 2.5e-5 N; L-NMPC 1.2e-4, 1.4e-4, 2.5e-4 rad/s, 4.5e-7 rad.
// Model literals rounded to 4 digits (a mutation of format_literal) gave
// 2.7e-6 rad, 9.7e-4 N and 0.17-0.25 rad/s, 7.2e-4 rad.
constexpr std::array<double, 4> kHighBound = {5e-6, 5e-6, 5e-6, 2.5e-4};
constexpr std::array<double, 4> kLowBound = {2.5e-3, 2.5e-3, 2.5e-3, 5e-6};

TEST(FloatControllers, HighLevelMatchesDoubleOnTheBenchLoop) {
  const auto c = high_loop(false);
  report("H-NMPC", c, nmpc_generated::h_nmpc::Model::kControlNames.data());
  expect_matches(c, kHighBound);
}

TEST(FloatControllers, LowLevelMatchesDoubleOnTheBenchLoop) {
  const auto c = low_loop(false);
  report("L-NMPC", c, nmpc_generated::l_nmpc::Model::kControlNames.data());
  expect_matches(c, kLowBound);
}

// The interior-point fallback (and its polish) on every step: the float
// tolerances of scalar_traits.hpp.
TEST(FloatControllers, InteriorPointPathMatchesDouble) {
  const auto h = high_loop(true);
  report("H-NMPC (interior point)", h, nmpc_generated::h_nmpc::Model::kControlNames.data());
  EXPECT_EQ(h.float_fallbacks, h.steps);
  EXPECT_EQ(h.double_fallbacks, h.steps);
  expect_matches(h, kHighBound);
  const auto l = low_loop(true);
  report("L-NMPC (interior point)", l, nmpc_generated::l_nmpc::Model::kControlNames.data());
  EXPECT_EQ(l.float_fallbacks, l.steps);
  EXPECT_EQ(l.double_fallbacks, l.steps);
  expect_matches(l, kLowBound);
}

// The generated C API of a float controller takes and gives float arrays.
TEST(FloatControllers, CApiIsFloat) {
  using Api = nmpc::RtiCApi<nmpc::RtiSolver<nmpc_generated::h_nmpc_float::Model>>;
  static_assert(std::is_same_v<decltype(&Api::feedback), int (Api::*)(const float*, float*)>,
                "feedback(const float* x0, float* u0)");
}

}  // namespace
