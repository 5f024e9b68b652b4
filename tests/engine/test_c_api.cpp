// The generated C API of the H-NMPC and L-NMPC solvers.
#include "h_nmpc_solver.h"
#include "l_nmpc_solver.h"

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

}  // namespace
