// OcpQpActiveSetRiccati: every path (predicted active set, repaired by low-rank
// updates or by a refactorisation, interior point with polish) gives the exact
// QP solution, checked against a dense KKT solve.
#include "allocation_counter.hpp"
#include "dense_qp.hpp"
#include "nmpc/ocp_qp_active_set.hpp"

#include <gtest/gtest.h>

#include <random>
#include <string>
#include <vector>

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
using Path = typename nmpc::OcpQpActiveSetRiccati<NX, NU, N>::Path;

// Solves a random instance with the active-set solver (options as given) and
// checks the path it took and that its answer is exact.
template <int NX, int NU, int N>
void solve_and_check(std::uint64_t seed, bool push, bool x0_fixed, Path<NX, NU, N> expected,
                     const nmpc::OcpQpActiveSetOptions& options = {}, int flips = -1) {
  static nmpc::OcpQp<NX, NU, N> qp;
  static nmpc::OcpQpSolution<NX, NU, N> sol;
  static nmpc::OcpQpActiveSetRiccati<NX, NU, N> solver;
  random_qp(qp, seed, push, x0_fixed);
  // flips >= 0: pushed bounds everywhere except `flips` of them, pulled away.
  for (int k = 0, f = 0; k < N && f < flips; ++k)
    for (int i = 0; i < NU && f < flips; ++i)
      if (qp.lbu[k](i) == 0.0) qp.r[k](i) = -20.0, ++f;
  solver.options() = options;
  solver.prepare(qp);
  const std::string name = "seed " + std::to_string(seed) + " " + std::to_string(NX) + "/" +
                           std::to_string(NU) + "/" + std::to_string(N) + (x0_fixed ? " x0 fixed" : " x0 free");
  ASSERT_EQ(solver.solve(qp, sol), nmpc::QpStatus::kSuccess) << name;
  EXPECT_EQ(solver.last_path(), expected) << name;
  if (expected == Path<NX, NU, N>::kInteriorPoint) {
    EXPECT_TRUE(solver.polished_last()) << name;
  }
  if (flips > 0) {
    EXPECT_EQ(solver.refactorisations(), 0) << name << ": a few changes are low-rank updates";
    EXPECT_GE(solver.repair_iterations(), 1) << name;
  }
  nmpc::test::expectExactSolution(qp, sol, name);
}

TEST(OcpQpActiveSetRiccati, PredictedActiveSetIsExact) {
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    solve_and_check<6, 4, 30>(seed, true, true, Path<6, 4, 30>::kPredictedActiveSet);
    solve_and_check<3, 2, 5>(seed, true, true, Path<3, 2, 5>::kPredictedActiveSet);
    solve_and_check<6, 4, 30>(seed, true, false, Path<6, 4, 30>::kPredictedActiveSet);
  }
}

TEST(OcpQpActiveSetRiccati, AFewChangedBoundsAreRepairedByLowRankUpdates) {
  for (std::uint64_t seed = 21; seed <= 30; ++seed) {
    for (int flips : {1, 2, 4}) {
      solve_and_check<6, 4, 30>(seed, true, true, Path<6, 4, 30>::kRepairedActiveSet, {}, flips);
      solve_and_check<6, 4, 30>(seed, true, false, Path<6, 4, 30>::kRepairedActiveSet, {}, flips);
    }
  }
}

TEST(OcpQpActiveSetRiccati, AWrongPredictionIsRepaired) {
  // About a third of the controls predicted on a bound they leave: more than
  // MaxChanges, so the repair refactorises.
  for (std::uint64_t seed = 11; seed <= 20; ++seed) {
    solve_and_check<6, 4, 30>(seed, false, true, Path<6, 4, 30>::kRepairedActiveSet);
    solve_and_check<3, 2, 5>(seed, false, false, Path<3, 2, 5>::kRepairedActiveSet);
  }
}

TEST(OcpQpActiveSetRiccati, InteriorPointFallbackIsPolishedToTheExactSolution) {
  nmpc::OcpQpActiveSetOptions no_repair;
  no_repair.max_repair_iterations = 0;
  for (std::uint64_t seed = 31; seed <= 40; ++seed) {
    solve_and_check<6, 4, 30>(seed, false, true, Path<6, 4, 30>::kInteriorPoint, no_repair);
    solve_and_check<6, 4, 30>(seed, true, false, Path<6, 4, 30>::kPredictedActiveSet, no_repair);
    solve_and_check<3, 2, 5>(seed, false, false, Path<3, 2, 5>::kInteriorPoint, no_repair);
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
  EXPECT_TRUE(solver.polished_last());
  nmpc::test::expectExactSolution(qp, sol, "unprepared");
}

// The controllers' QP shape (stage Hessian shared, no state bounds), on each
// path: the prepared set right, repaired by low-rank updates, and the
// interior point (no state bounds: no predictor state step stored) polished.
TEST(OcpQpActiveSetRiccati, SharedHessianWithoutStateBoundsIsExactOnEachPath) {
  constexpr int NX = 6, NU = 4, N = 30;
  using Solver = nmpc::OcpQpActiveSetRiccati<NX, NU, N, 16, true, false>;
  using P = Solver::Path;
  static nmpc::OcpQp<NX, NU, N> full;
  static nmpc::OcpQp<NX, NU, N, true, false> qp;
  static nmpc::OcpQpSolution<NX, NU, N, false> sol;
  static Solver solver;
  for (std::uint64_t seed = 51; seed <= 56; ++seed) {
    const bool x0_fixed = seed % 2 == 1;
    random_qp(full, seed, true, x0_fixed);
    qp.x0_fixed = x0_fixed;
    qp.x0 = full.x0;
    qp.Q[0] = full.Q[0];
    qp.S[0] = full.S[0];
    qp.R[0] = full.R[0];
    qp.Q[N] = full.Q[N];
    for (int k = 0; k < N; ++k) {
      qp.A[k] = full.A[k];
      qp.B[k] = full.B[k];
      qp.b[k] = full.b[k];
      qp.lbu[k] = full.lbu[k];
      qp.ubu[k] = full.ubu[k];
    }
    for (int k = 0; k <= N; ++k) qp.q[k] = full.q[k];
    const struct {
      int flips;
      bool use_prepared;
      P path;
    } cases[] = {{-1, true, P::kPredictedActiveSet}, {2, true, P::kRepairedActiveSet}, {-1, false, P::kInteriorPoint}};
    for (const auto& c : cases) {
      // Pushed against every bound at zero except `flips` of them.
      for (int k = 0, f = 0; k < N; ++k) {
        for (int i = 0; i < NU; ++i) {
          qp.r[k](i) = full.r[k](i);
          if (full.lbu[k](i) == 0.0 && f++ < c.flips) qp.r[k](i) = -20.0;
        }
      }
      solver.options().use_prepared = c.use_prepared;
      solver.prepare(qp);
      const std::string name = "shared Hessian, no state bounds, seed " + std::to_string(seed) + " path " +
                               std::to_string(int(c.path));
      ASSERT_EQ(solver.solve(qp, sol), nmpc::QpStatus::kSuccess) << name;
      EXPECT_EQ(solver.last_path(), c.path) << name;
      if (c.path == P::kInteriorPoint) {
        EXPECT_TRUE(solver.polished_last()) << name;
      }
      nmpc::test::expectExactSolution(qp, sol, name);
    }
  }
}

TEST(OcpQpActiveSetRiccati, NoPathAllocates) {
  static nmpc::OcpQp<6, 4, 30> qp;
  static nmpc::OcpQpSolution<6, 4, 30> sol;
  using P = Path<6, 4, 30>;
  static nmpc::OcpQpActiveSetRiccati<6, 4, 30> solver;
  // Each path once: predicted, repaired by low-rank updates, repaired by a
  // refactorisation, interior point with polish.
  const struct {
    bool push;
    int flips, repairs;
    P path;
  } cases[] = {{true, -1, 8, P::kPredictedActiveSet},
               {true, 2, 8, P::kRepairedActiveSet},
               {false, -1, 8, P::kRepairedActiveSet},
               {false, -1, 0, P::kInteriorPoint}};
  for (const auto& c : cases) {
    random_qp(qp, 5, c.push, true);
    for (int k = 0, f = 0; k < 30 && f < c.flips; ++k)
      for (int i = 0; i < 4 && f < c.flips; ++i)
        if (qp.lbu[k](i) == 0.0) qp.r[k](i) = -20.0, ++f;
    solver.options().max_repair_iterations = c.repairs;
    nmpc::test::AllocationScope scope;
    solver.prepare(qp);
    const auto status = solver.solve(qp, sol);
    const auto allocations = scope.count();
    EXPECT_EQ(status, nmpc::QpStatus::kSuccess);
    EXPECT_EQ(solver.last_path(), c.path);
    EXPECT_EQ(allocations, 0u);
  }
}

}  // namespace
