// Rk4Integrator: the sensitivities are the derivative of the discrete map.
#include "allocation_counter.hpp"
#include "nmpc/rk4.hpp"

#include "h_nmpc_model.hpp"
#include "l_nmpc_model.hpp"
#include "nmhe_model.hpp"

#include <gtest/gtest.h>

#include <random>

namespace {

template <class Model>
void check_sensitivities(std::uint64_t seed) {
  using I = nmpc::Rk4Integrator<Model>;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  I integrator;
  for (int trial = 0; trial < 10; ++trial) {
    typename I::VecX x;
    typename I::VecU u;
    typename I::VecP p;
    typename I::VecOd od;
    for (int i = 0; i < I::NX; ++i) x(i) = 0.3 * unit(rng) + (Model::kStateScale[i] != 1.0 ? 1.0 : 0.0);
    for (int i = 0; i < I::NU; ++i) {
      const double lo = std::isfinite(Model::kControlMin[i]) ? Model::kControlMin[i] : -1.0;
      const double hi = std::isfinite(Model::kControlMax[i]) ? Model::kControlMax[i] : 1.0;
      u(i) = lo + (hi - lo) * (0.5 + 0.4 * unit(rng));
    }
    if constexpr (Model::kIsEstimator) u << 800 + 50 * unit(rng), 800, 700, 0.1;
    for (int i = 0; i < I::NP; ++i) p(i) = Model::kParameterDefault[i] * (1 + 0.2 * unit(rng));
    for (int i = 0; i < I::NOD; ++i) od(i) = 300 * std::fabs(unit(rng));
    // H-NMPC: rates and tilt, Omega+ (3), the disturbance force [N]; L-NMPC:
    // Omega* (3), the disturbance moment [N m].
    if constexpr (I::NOD == 9) {
      od.template head<4>() << 0.2 * unit(rng), 0.2 * unit(rng), 0.2 * unit(rng), 0.2 * unit(rng);
      od.template tail<2>() << 0.5 * unit(rng), 0.5 * unit(rng);
    }
    if constexpr (I::NOD == 5) od.template tail<2>() << 0.05 * unit(rng), 0.05 * unit(rng);

    typename I::VecX xn, xs;
    typename I::MatXX A;
    typename I::MatXU B;
    typename I::MatXP P;
    integrator.integrate(x, u, p, od, xn, A, B, P);
    I::simulate(x, u, p, od, xs);
    EXPECT_LT((xn - xs).norm(), 1e-13 * (1 + xs.norm()));
    for (int j = 0; j < I::NX; ++j) {
      const double h = 1e-6 * std::max(1.0, std::fabs(x(j)));
      typename I::VecX xp = x, xm = x, fp, fm;
      xp(j) += h;
      xm(j) -= h;
      I::simulate(xp, u, p, od, fp);
      I::simulate(xm, u, p, od, fm);
      const typename I::VecX fd = (fp - fm) / (2 * h);
      EXPECT_LT((A.col(j) - fd).template lpNorm<Eigen::Infinity>(), 1e-7 * (1 + fd.norm())) << Model::kName << " A col " << j;
    }
    for (int j = 0; j < I::NU; ++j) {
      const double h = 1e-6 * std::max(1.0, std::fabs(u(j)));
      typename I::VecU up = u, um = u;
      typename I::VecX fp, fm;
      up(j) += h;
      um(j) -= h;
      I::simulate(x, up, p, od, fp);
      I::simulate(x, um, p, od, fm);
      const typename I::VecX fd = (fp - fm) / (2 * h);
      EXPECT_LT((B.col(j) - fd).template lpNorm<Eigen::Infinity>(), 1e-7 * (1 + fd.norm())) << Model::kName << " B col " << j;
    }
    if constexpr (I::NP > 0) for (int j = 0; j < I::NP; ++j) {
      const double h = 1e-6 * std::max(1e-12, std::fabs(p(j)));
      typename I::VecP pp = p, pm = p;
      typename I::VecX fp, fm;
      pp(j) += h;
      pm(j) -= h;
      I::simulate(x, u, pp, od, fp);
      I::simulate(x, u, pm, od, fm);
      const typename I::VecX fd = (fp - fm) / (2 * h);
      EXPECT_LT((P.col(j) - fd).norm(), 1e-6 * fd.norm() + 1e-9) << Model::kName << " P col " << j;
    }
  }
}

TEST(Rk4Integrator, SensitivitiesMatchCentralDifferencesHNmpc) { check_sensitivities<nmpc_generated::h_nmpc::Model>(1); }
TEST(Rk4Integrator, SensitivitiesMatchCentralDifferencesLNmpc) { check_sensitivities<nmpc_generated::l_nmpc::Model>(2); }
TEST(Rk4Integrator, SensitivitiesMatchCentralDifferencesNmhe) { check_sensitivities<nmpc_generated::nmhe::Model>(3); }

// RK4 is fourth order: halving the step divides the error by about 16.
TEST(Rk4Integrator, IsFourthOrder) {
  using M = nmpc_generated::l_nmpc::Model;
  using I = nmpc::Rk4Integrator<M>;
  I::VecX x;
  x << 0.3, -0.2, 0.1, 2.0, -1.5, 1.0;
  I::VecU u(650, 500, 600, 0.2);
  I::VecP p(6.85e-6, 3.35e-7);
  I::VecOd od;
  od << 400, 450, 420, 0.03, -0.02;
  // Reference: the same map with 64x finer steps, by composing simulate over sub-intervals
  // is not possible (fixed interval), so compare the step-doubling error ratio instead.
  I::VecX one;
  I::simulate(x, u, p, od, one);
  // Two half intervals through the continuous model with explicit RK4 steps of h/2.
  auto rk4 = [&](const I::VecX& x0, double h, int steps) {
    I::VecX xi = x0, k1, k2, k3, k4;
    auto f = [&](const I::VecX& s, I::VecX& out) { M::dynamics(s.data(), u.data(), p.data(), od.data(), out.data()); };
    for (int i = 0; i < steps; ++i) {
      f(xi, k1); f(xi + 0.5 * h * k1, k2); f(xi + 0.5 * h * k2, k3); f(xi + h * k3, k4);
      xi += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4);
    }
    return xi;
  };
  const double T = M::kIntervalS;
  EXPECT_LT((one - rk4(x, T / M::kIntegratorSteps, M::kIntegratorSteps)).norm(), 1e-15);
  const I::VecX fine = rk4(x, T / 256, 256);
  const double e1 = (rk4(x, T / 2, 2) - fine).norm(), e2 = (rk4(x, T / 4, 4) - fine).norm();
  EXPECT_GT(e1 / e2, 12.0);
  EXPECT_LT(e1 / e2, 20.0);
}

// The pattern the products skip by: for the NMHE, positions drive nothing
// (their columns of dF/dx are unit vectors), the parameters and disturbances
// are constant (their rows too), yaw drives only the positions, the velocities
// (it rotates the disturbance force into F_B) and itself; 148 of 324 entries.
TEST(SensitivityPattern, IsTheClosureOfTheJacobianPattern) {
  using M = nmpc_generated::nmhe::Model;
  constexpr auto t = nmpc::SensitivityPattern<M, M::kNx>::closure(true, std::array<std::uint16_t, 0>{},
                                                                  std::array<std::uint16_t, 0>{});
  const auto at = [&](int i, int j) { return t[static_cast<std::size_t>(i * M::kNx + j)]; };
  int count = 0;
  for (int i = 0; i < M::kNx; ++i)
    for (int j = 0; j < M::kNx; ++j) count += at(i, j);
  EXPECT_EQ(count, 148);
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < M::kNx; ++i) EXPECT_EQ(at(i, j), i == j) << i << "," << j;
  for (int i = 12; i < M::kNx; ++i)
    for (int j = 0; j < M::kNx; ++j) EXPECT_EQ(at(i, j), i == j) << i << "," << j;
  for (int i = 0; i < M::kNx; ++i) EXPECT_EQ(at(i, 8), i <= 5 || i == 8) << i;
  // Every entry outside the pattern is exactly zero in the integrated A.
  using I = nmpc::Rk4Integrator<M>;
  I integrator;
  I::VecX x, xn;
  x << 0.1, -0.2, 1.3, 0.4, -0.3, 0.2, 0.05, -0.08, 0.3, 0.2, -0.1, 0.15, 1.1, 0.9, 0.4, -0.3, 0.02, -0.01;
  I::MatXX A;
  I::MatXU B;
  integrator.integrate(x, I::VecU(800, 870, 760, 0.2), I::VecP(), I::VecOd(), xn, A, B);
  for (int i = 0; i < M::kNx; ++i) {
    for (int j = 0; j < M::kNx; ++j) {
      if (!at(i, j)) {
        EXPECT_EQ(A(i, j), 0.0) << i << "," << j;
      }
    }
  }
}

TEST(Rk4Integrator, DoesNotAllocate) {
  using M = nmpc_generated::nmhe::Model;
  using I = nmpc::Rk4Integrator<M>;
  nmpc::test::AllocationScope scope;
  I integrator;
  I::VecX x = I::VecX::Zero(), xn;
  x(12) = x(13) = 1.0;
  I::VecU u(800, 800, 700, 0.1);
  I::VecP p;
  I::VecOd od;
  I::MatXX A;
  I::MatXU B;
  for (int i = 0; i < 100; ++i) integrator.integrate(x, u, p, od, xn, A, B);
  EXPECT_EQ(scope.count(), 0u);
}

}  // namespace
