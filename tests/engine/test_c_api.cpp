// The generated C API of the H-NMPC, L-NMPC and NMHE solvers.
#include "allocation_counter.hpp"
#include "h_nmpc_solver.h"
#include "l_nmpc_solver.h"
#include "nmhe_solver.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstring>

namespace {

// Runs `steps` RTI steps of the L-NMPC from a tilted state; with `read_all`,
// every getter is called between preparation and feedback.
std::array<double, L_NMPC_NU> run_low_level(int steps, bool read_all) {
  EXPECT_EQ(l_nmpc_init(), NMPC_SUCCESS);
  const double od[L_NMPC_NOD] = {593.8, 603.4, 544.4};
  const double p[L_NMPC_NP] = {6.85e-6, 3.35e-7};
  const double y[L_NMPC_NY] = {0.2, -0.1, 0.05, 0, 0, 0, 595, 605, 544, 0.173};
  const double yN[L_NMPC_NYN] = {0.2, -0.1, 0.05, 0, 0, 0};
  EXPECT_EQ(l_nmpc_set_online_data(-1, od), NMPC_SUCCESS);
  EXPECT_EQ(l_nmpc_set_parameters(p), NMPC_SUCCESS);
  EXPECT_EQ(l_nmpc_set_reference(-1, y), NMPC_SUCCESS);
  EXPECT_EQ(l_nmpc_set_terminal_reference(yN), NMPC_SUCCESS);
  double x[L_NMPC_NX] = {0.05, 0.02, 0, 0.1, 0, 0};
  std::array<double, L_NMPC_NU> u{};
  for (int s = 0; s < steps; ++s) {
    EXPECT_EQ(l_nmpc_preparation(), NMPC_SUCCESS);
    if (read_all) {
      double buf[L_NMPC_NX];
      for (int k = 0; k <= L_NMPC_N; ++k) EXPECT_EQ(l_nmpc_get_state(k, buf), NMPC_SUCCESS);
      for (int k = 0; k < L_NMPC_N; ++k) EXPECT_EQ(l_nmpc_get_control(k, buf), NMPC_SUCCESS);
      (void)l_nmpc_get_objective();
      (void)l_nmpc_get_status();
      (void)l_nmpc_get_qp_iterations();
      (void)l_nmpc_get_preparation_time_us();
      (void)l_nmpc_get_feedback_time_us();
      EXPECT_EQ(l_nmpc_get_state(L_NMPC_N + 1, buf), NMPC_INVALID_INPUT);
      EXPECT_EQ(l_nmpc_get_control(-1, buf), NMPC_INVALID_INPUT);
    }
    EXPECT_EQ(l_nmpc_feedback(x, u.data()), NMPC_SUCCESS);
    l_nmpc_shift();
    x[3] *= 0.9;  // a made-up measurement sequence, the same in both runs
    x[0] += 0.001;
  }
  return u;
}

TEST(GeneratedCApi, GettersDoNotChangeTheSolution) {
  const auto plain = run_low_level(20, false);
  const auto read = run_low_level(20, true);
  EXPECT_EQ(std::memcmp(plain.data(), read.data(), sizeof plain), 0) << "not bit-identical";
  EXPECT_GT(l_nmpc_get_objective(), 0.0);
  EXPECT_GT(l_nmpc_get_feedback_time_us(), 0.0);
  EXPECT_GT(l_nmpc_get_preparation_time_us(), 0.0);
}

TEST(GeneratedCApi, RejectsBadInput) {
  ASSERT_EQ(h_nmpc_init(), NMPC_SUCCESS);
  double x[H_NMPC_NX] = {0, 0, 0, 0, 0, 0};
  double u[H_NMPC_NU];
  EXPECT_EQ(h_nmpc_feedback(x, u), NMPC_NOT_PREPARED);
  ASSERT_EQ(h_nmpc_preparation(), NMPC_SUCCESS);
  x[2] = NAN;
  EXPECT_EQ(h_nmpc_feedback(x, u), NMPC_INVALID_INPUT);
  EXPECT_EQ(h_nmpc_feedback(nullptr, u), NMPC_INVALID_INPUT);
  const double bad_y[H_NMPC_NY] = {INFINITY, 0, 0, 0, 0, 0, 0, 0, 0, 0};
  EXPECT_EQ(h_nmpc_set_reference(-1, bad_y), NMPC_INVALID_INPUT);
  // An index out of range is rejected before the array is read: the arrays
  // here are one value short (the asan preset sees a read past them).
  EXPECT_EQ(h_nmpc_set_reference(H_NMPC_N, bad_y + 1), NMPC_INVALID_INPUT);
  EXPECT_EQ(h_nmpc_set_reference(-2, bad_y + 1), NMPC_INVALID_INPUT);
  const double od[H_NMPC_NOD] = {0, 0, 0, 0, 0, 0, 0};
  EXPECT_EQ(h_nmpc_set_online_data(H_NMPC_N + 1, od + 1), NMPC_INVALID_INPUT);
  EXPECT_EQ(h_nmpc_set_online_data(-2, od + 1), NMPC_INVALID_INPUT);
  const double lb[H_NMPC_NU] = {1, 1, 1, 1}, ub[H_NMPC_NU] = {0, 0, 0, 0};
  EXPECT_EQ(h_nmpc_set_control_bounds(lb, ub), NMPC_INVALID_INPUT);
  const double p[H_NMPC_NP] = {NAN};
  EXPECT_EQ(h_nmpc_set_parameters(p), NMPC_INVALID_INPUT);
  x[2] = 0;
  EXPECT_EQ(h_nmpc_feedback(x, u), NMPC_SUCCESS);
  for (double v : u) EXPECT_TRUE(std::isfinite(v));
}

// --- No allocation in any function of the C APIs -----------------------------

// The functions of one generated controller C API, so that one test serves both.
struct RtiCFunctions {
  int nx, nu, n;
  int (*init)(void);
  int (*set_reference)(int, const double*);
  int (*set_terminal_reference)(const double*);
  int (*set_online_data)(int, const double*);
  int (*set_parameters)(const double*);
  int (*set_control_bounds)(const double*, const double*);
  int (*set_state_bounds)(const double*, const double*);
  int (*initialize_state)(const double*);
  int (*preparation)(void);
  int (*feedback)(const double*, double*);
  void (*shift)(void);
  int (*get_state)(int, double*);
  int (*get_control)(int, double*);
  double (*get_objective)(void);
  int (*get_status)(void);
  int (*get_qp_iterations)(void);
  double (*get_preparation_time_us)(void);
  double (*get_feedback_time_us)(void);
};
#define NMPC_RTI_C_FUNCTIONS(p, P)                                                                             \
  RtiCFunctions {                                                                                              \
    P##_NX, P##_NU, P##_N, p##_init, p##_set_reference, p##_set_terminal_reference, p##_set_online_data,       \
        p##_set_parameters, p##_set_control_bounds, p##_set_state_bounds, p##_initialize_state,              \
        p##_preparation, p##_feedback, p##_shift, p##_get_state, p##_get_control, p##_get_objective,           \
        p##_get_status, p##_get_qp_iterations, p##_get_preparation_time_us, p##_get_feedback_time_us         \
  }

// A controller's data (arrays long enough for either): hover at the reference,
// then a measured state so far off that a control bound becomes active between
// preparation and feedback (the QP's interior-point fallback, the only path
// with iterations).
struct RtiCCase {
  RtiCFunctions f;
  std::array<double, 16> y, yN, od, p, lbu, ubu, hover, kicked;
};

void expect_controller_c_api_does_not_allocate(const RtiCCase& c) {
  const RtiCFunctions& f = c.f;
  const std::array<double, 16> no_lbx = [] { std::array<double, 16> v; v.fill(-INFINITY); return v; }();
  const std::array<double, 16> no_ubx = [] { std::array<double, 16> v; v.fill(INFINITY); return v; }();
  std::array<double, 16> buf{};
  int hover_iterations = -1, kicked_iterations = -1, failures = 0;
  nmpc::test::AllocationScope scope;
  failures += f.init() != NMPC_SUCCESS;
  failures += f.set_reference(-1, c.y.data()) != NMPC_SUCCESS;
  failures += f.set_reference(0, c.y.data()) != NMPC_SUCCESS;
  failures += f.set_terminal_reference(c.yN.data()) != NMPC_SUCCESS;
  failures += f.set_online_data(-1, c.od.data()) != NMPC_SUCCESS;
  failures += f.set_online_data(f.n, c.od.data()) != NMPC_SUCCESS;
  failures += f.set_parameters(c.p.data()) != NMPC_SUCCESS;
  failures += f.set_control_bounds(c.lbu.data(), c.ubu.data()) != NMPC_SUCCESS;
  failures += f.set_state_bounds(no_lbx.data(), no_ubx.data()) != NMPC_SUCCESS;
  failures += f.initialize_state(c.hover.data()) != NMPC_SUCCESS;
  for (int step = 0; step < 100; ++step) {
    failures += f.preparation() != NMPC_SUCCESS;
    failures += f.feedback(c.hover.data(), buf.data()) != NMPC_SUCCESS;
    failures += f.get_state(f.n, buf.data()) != NMPC_SUCCESS;
    failures += f.get_control(f.n - 1, buf.data()) != NMPC_SUCCESS;
    failures += !std::isfinite(f.get_objective() + f.get_preparation_time_us() + f.get_feedback_time_us());
    failures += f.get_status() != NMPC_SUCCESS;
    f.shift();
  }
  hover_iterations = f.get_qp_iterations();
  failures += f.preparation() != NMPC_SUCCESS;
  failures += f.feedback(c.kicked.data(), buf.data()) != NMPC_SUCCESS;
  kicked_iterations = f.get_qp_iterations();
  const std::size_t allocations = scope.count();
  EXPECT_EQ(allocations, 0u);
  EXPECT_EQ(failures, 0);
  EXPECT_EQ(hover_iterations, 0);  // on the predicted active set
  EXPECT_GT(kicked_iterations, 0);  // repaired (or interior point): QP iterations either way
}

TEST(GeneratedCApi, HNmpcDoesNotAllocate) {
  RtiCCase c{NMPC_RTI_C_FUNCTIONS(h_nmpc, H_NMPC), {}, {}, {}, {}, {}, {}, {}, {}};
  c.y = {0, 0, 0, 0, 0, 0, -0.0414, 0, 0, 6.92586};
  c.od = {0, 0, 0, 0.1414, 593.8, 603.4, 544.4, 0, 0};
  c.p = {6.85e-6};
  c.lbu = {-M_PI / 4, -M_PI / 4, -INFINITY, 0.1385172};
  c.ubu = {M_PI / 4, M_PI / 4, INFINITY, 13.85172};
  c.kicked = {4, -4, 3, 3, -3, 4};  // m, m/s
  expect_controller_c_api_does_not_allocate(c);
}

TEST(GeneratedCApi, LNmpcDoesNotAllocate) {
  RtiCCase c{NMPC_RTI_C_FUNCTIONS(l_nmpc, L_NMPC), {}, {}, {}, {}, {}, {}, {}, {}};
  c.y = {0, 0, 0, 0, 0, 0, 595, 605, 544, 0.173};
  c.od = {593.8, 603.4, 544.4, 0, 0};
  c.p = {6.85e-6, 3.35e-7};
  c.lbu = {0, 0, 0, -0.4363323};
  c.ubu = {700, 700, 700, 0.4363323};
  c.kicked = {0.3, -0.3, 0.2, 6, -6, 4};  // rad, rad/s
  expect_controller_c_api_does_not_allocate(c);
}

// The NMHE on the constant measurement of an exact hover (trim rotor speeds,
// tilt and roll of the nominal K_F, K_tau; README), from a prior K_F 27 % low;
// then an upper bound on K_F below the estimate (K_F and K_tau the only bounded
// states), which the QP meets on the active-set path (the Riccati path is the
// one without iterations).
TEST(GeneratedCApi, NmheDoesNotAllocate) {
  const double z[NMHE_NY] = {0, 0, 0, 0, 0, 0, -0.041330, 0, 0, 0, 0, 0, 839.7951, 853.4021, 769.9278, 0.141417};
  double lbz[NMHE_NY], ubz[NMHE_NY], lbx[NMHE_NX], ubx[NMHE_NX], x[NMHE_NX], prior[NMHE_NX] = {};
  for (double& v : lbz) v = -1e4;
  for (double& v : ubz) v = 1e4;
  for (double& v : lbx) v = -INFINITY;
  for (double& v : ubx) v = INFINITY;
  lbx[12] = 0.6, ubx[12] = 1.4, lbx[13] = 0.7, ubx[13] = 1.7;  // solver units
  prior[12] = 0.73, prior[13] = 0.9;
  int failures = 0, riccati_iterations = -1, bounded_iterations = -1;
  double kf_estimate = 0.0, kf_bound = 0.0;
  nmpc::test::AllocationScope scope;
  failures += nmhe_init() != NMPC_SUCCESS;
  failures += nmhe_set_measurement_bounds(lbz, ubz) != NMPC_SUCCESS;
  failures += nmhe_set_state_bounds(lbx, ubx) != NMPC_SUCCESS;
  failures += nmhe_set_arrival_prior(prior) != NMPC_SUCCESS;
  failures += nmhe_set_arrival_update(1) != NMPC_SUCCESS;
  for (int j = 0; j < NMHE_N + 10; ++j) {
    failures += nmhe_preparation() != NMPC_SUCCESS;
    failures += nmhe_push_measurement(z) != NMPC_SUCCESS;
    failures += nmhe_feedback(x) != NMPC_SUCCESS;
    failures += nmhe_get_state(nmhe_get_window_intervals(), x) != NMPC_SUCCESS;
    failures += nmhe_get_state_si(x) != NMPC_SUCCESS;
    failures += nmhe_get_parameters_si(x) != NMPC_SUCCESS;
    failures += nmhe_get_status() != NMPC_SUCCESS;
    failures += !std::isfinite(nmhe_get_preparation_time_us() + nmhe_get_feedback_time_us());
  }
  riccati_iterations = nmhe_get_qp_iterations();
  failures += nmhe_get_state(NMHE_N, x) != NMPC_SUCCESS;
  kf_bound = ubx[12] = x[12] - 0.05;
  failures += nmhe_set_state_bounds(lbx, ubx) != NMPC_SUCCESS;
  failures += nmhe_preparation() != NMPC_SUCCESS;
  failures += nmhe_push_measurement(z) != NMPC_SUCCESS;
  failures += nmhe_feedback(x) != NMPC_SUCCESS;
  bounded_iterations = nmhe_get_qp_iterations();
  failures += nmhe_get_state(NMHE_N, x) != NMPC_SUCCESS;
  kf_estimate = x[12];
  const std::size_t allocations = scope.count();
  EXPECT_EQ(allocations, 0u);
  EXPECT_EQ(failures, 0);
  EXPECT_EQ(nmhe_get_window_intervals(), NMHE_N);
  EXPECT_EQ(riccati_iterations, 0);
  EXPECT_GT(bounded_iterations, 0);
  EXPECT_NEAR(kf_estimate, kf_bound, 1e-6);
}

}  // namespace
