// OcpQpActiveSetRiccati: the predicted-active-set path gives the same solution
// as the interior-point method, and falls back to it when the prediction fails.
#include "allocation_counter.hpp"
#include "nmpc/ocp_qp_active_set.hpp"

#include <gtest/gtest.h>

#include <random>

namespace {

template <int NX, int NU, int N>
struct Instance {
  nmpc::OcpQp<NX, NU, N> qp;
};

// Random convex instance; bounds at zero on a random subset of controls, with
// gradients that push against them where `push` (so those bounds are active).
template <int NX, int NU, int N>
void random_qp(nmpc::OcpQp<NX, NU, N>& qp, std::uint64_t seed, bool push, bool x0_fixed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  std::bernoulli_distribution coin(0.3);
  qp.clear();
  qp.x0_fixed = x0_fixed;
  auto rnd = [&](auto& m) {
    for (int i = 0; i < m.rows(); ++i)
      for (int j = 0; j < m.cols(); ++j) m(i, j) = n(rng);
  };
  for (int k = 0; k <= N; ++k) {
    Eigen::Matrix<double, NX, NX> M;
    rnd(M);
    qp.Q[k] = M * M.transpose() / NX + 0.1 * Eigen::Matrix<double, NX, NX>::Identity();
    rnd(qp.q[k]);
  }
  for (int k = 0; k < N; ++k) {
    rnd(qp.A[k]);
    qp.A[k] = 0.3 * qp.A[k] / std::sqrt(double(NX)) + Eigen::Matrix<double, NX, NX>::Identity() * 0.9;
    rnd(qp.B[k]);
    rnd(qp.b[k]);
    qp.b[k] *= 0.1;
    Eigen::Matrix<double, NU, NU> M;
    rnd(M);
    qp.R[k] = M * M.transpose() / NU + 0.5 * Eigen::Matrix<double, NU, NU>::Identity();
    qp.S[k].setZero();
    rnd(qp.r[k]);
    for (int i = 0; i < NU; ++i) {
      qp.lbu[k](i) = -50.0;
      qp.ubu[k](i) = 50.0;
      if (coin(rng)) {
        qp.lbu[k](i) = 0.0;                    // a bound the guess sits on
        qp.r[k](i) = push ? 20.0 : -20.0;      // active only when pushed against
      }
    }
  }
  rnd(qp.x0);
}

template <int NX, int NU, int N>
double max_difference(const nmpc::OcpQpSolution<NX, NU, N>& a, const nmpc::OcpQpSolution<NX, NU, N>& b) {
  double d = 0;
  for (int k = 0; k <= N; ++k) d = std::max(d, (a.x[k] - b.x[k]).template lpNorm<Eigen::Infinity>());
  for (int k = 0; k < N; ++k) {
    d = std::max(d, (a.u[k] - b.u[k]).template lpNorm<Eigen::Infinity>());
    d = std::max(d, (a.pi[k] - b.pi[k]).template lpNorm<Eigen::Infinity>());
    d = std::max(d, (a.lam_lbu[k] - b.lam_lbu[k]).template lpNorm<Eigen::Infinity>());
  }
  return d;
}

template <int NX, int NU, int N>
void compare(std::uint64_t seed, bool push, bool x0_fixed) {
  static nmpc::OcpQp<NX, NU, N> qp;
  static nmpc::OcpQpSolution<NX, NU, N> fast, ipm_sol;
  static nmpc::OcpQpActiveSetRiccati<NX, NU, N> solver;
  static nmpc::OcpQpIpm<NX, NU, N> ipm;
  random_qp(qp, seed, push, x0_fixed);
  ASSERT_EQ(ipm.solve(qp, ipm_sol), nmpc::QpStatus::kSuccess)
      << "seed " << seed << " NX " << NX << " x0_fixed " << x0_fixed << " iterations " << ipm.iterations()
      << " stat " << ipm.stats().stationarity << " dyn " << ipm.stats().dynamics << " compl "
      << ipm.stats().complementarity;
  solver.prepare(qp);
  ASSERT_EQ(solver.solve(qp, fast), nmpc::QpStatus::kSuccess);
  using Path = typename nmpc::OcpQpActiveSetRiccati<NX, NU, N>::Path;
  EXPECT_EQ(solver.last_path(), push ? Path::kPredictedActiveSet : Path::kInteriorPoint)
      << "seed " << seed;
  EXPECT_LT(max_difference(fast, ipm_sol), 1e-8) << "seed " << seed;
}

TEST(OcpQpActiveSetRiccati, PredictedActiveSetMatchesInteriorPoint) {
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    compare<6, 4, 30>(seed, true, true);
    compare<3, 2, 5>(seed, true, true);
    compare<6, 4, 30>(seed, true, false);
  }
}

TEST(OcpQpActiveSetRiccati, WrongPredictionFallsBackToInteriorPoint) {
  for (std::uint64_t seed = 11; seed <= 20; ++seed) {
    compare<6, 4, 30>(seed, false, true);
    compare<3, 2, 5>(seed, false, false);
  }
}

TEST(OcpQpActiveSetRiccati, UnpreparedSolveUsesInteriorPoint) {
  static nmpc::OcpQp<6, 4, 30> qp;
  static nmpc::OcpQpSolution<6, 4, 30> sol;
  static nmpc::OcpQpActiveSetRiccati<6, 4, 30> solver;
  random_qp(qp, 3, true, true);
  EXPECT_EQ(solver.solve(qp, sol), nmpc::QpStatus::kSuccess);
  EXPECT_EQ(solver.last_path(), (nmpc::OcpQpActiveSetRiccati<6, 4, 30>::Path::kInteriorPoint));
  EXPECT_GT(solver.iterations(), 0);
}

TEST(OcpQpActiveSetRiccati, DoesNotAllocate) {
  static nmpc::OcpQp<6, 4, 30> qp;
  static nmpc::OcpQpSolution<6, 4, 30> sol;
  random_qp(qp, 5, true, true);
  nmpc::test::AllocationScope scope;
  static nmpc::OcpQpActiveSetRiccati<6, 4, 30> solver;
  for (int i = 0; i < 10; ++i) {
    solver.prepare(qp);
    solver.solve(qp, sol);
  }
  EXPECT_EQ(scope.count(), 0u);
}

}  // namespace
