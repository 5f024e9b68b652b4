// OcpQpForwardRiccati (include/nmpc/ocp_qp_forward_riccati.hpp) on random
// MHE-structured QPs (x0 free with an arrival cost, stage "controls" [u; w]):
// every path (Riccati, active set, interior point, cold and after a failed
// active set) gives the exact QP solution, checked against a dense KKT solve
// (tests/support/dense_qp.hpp) at 1e-8; growing windows, gradient-only
// updates after prepare(), state bounds active on both sides and on x_0, the
// iteration cap and empty bound intervals; implicit identity rows of the
// dynamics (MheQp's NXD < NX, the NMHE's parameter states) and diagonal
// node Hessians and no cross terms (MheQpStructure) on every path.
#include "dense_qp.hpp"
#include "nmpc/ocp_qp_forward_riccati.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <string>

namespace {

// The NMHE's sizes and a small one (fast dense solves).
constexpr int kNx = 18, kNu = 4, kN = 30;
constexpr int kSx = 5, kSu = 2, kSn = 8;

template <int NX, int NU, int N, int MB = 2 * (N + 1)>
using Solver = nmpc::OcpQpForwardRiccati<NX, NU, N, MB>;
template <int NX, int NU, int N>
using Qp = typename Solver<NX, NU, N>::Qp;
template <int NX, int NU, int N>
using Solution = typename Solver<NX, NU, N>::Solution;

// A random QP with the structure OcpQpForwardRiccati asks for on its first n
// stages and neutral stages beyond (as MheSolver builds it).
template <int NX, int NU, int N>
void random_mhe_qp(Qp<NX, NU, N>& qp, std::uint64_t seed, int n) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  const auto rnd = [&](auto& m) {
    for (int j = 0; j < m.cols(); ++j)
      for (int i = 0; i < m.rows(); ++i) m(i, j) = uni(rng);
  };
  qp.clear();
  for (int k = 0; k < N; ++k) {
    for (int i = 0; i < NX; ++i) qp.W[k](i) = 1.0 + 4.0 * (1.0 + uni(rng));
    if (k >= n) {  // neutral: x_{k+1} = x_k + w_k at no cost
      qp.set_A(k, Eigen::Matrix<double, NX, NX>::Identity());
      qp.Ru[k].setIdentity();
      continue;
    }
    Eigen::Matrix<double, NX, NX> a;
    rnd(a);
    qp.set_A(k, Eigen::Matrix<double, NX, NX>::Identity() + 0.1 * a);
    rnd(qp.Bu[k]);
    // Stage Hessian [Q Su'; Su Ru] = J'J + diag, positive definite in u.
    Eigen::Matrix<double, 8, NX + NU> J;
    rnd(J);
    const Eigen::Matrix<double, NX + NU, NX + NU> H = J.transpose() * J;
    qp.Q[k] = H.template topLeftCorner<NX, NX>();
    qp.Su[k] = H.template bottomLeftCorner<NU, NX>();
    qp.Ru[k] = H.template bottomRightCorner<NU, NU>() + Eigen::Matrix<double, NU, NU>::Identity();
    rnd(qp.q[k]);
    rnd(qp.ru[k]);
    rnd(qp.rw[k]);
    rnd(qp.b[k]);
  }
  Eigen::Matrix<double, 6, NX> JN;
  rnd(JN);
  qp.Q[n] = JN.transpose() * JN;
  rnd(qp.q[n]);
  qp.Q[0].diagonal().array() += 10.0;  // the arrival cost
}

// Bounds on the last `count` state components of every node 0..n, a fraction
// inside the range of the unconstrained solution, so that some nodes must move
// to them: lower ones, or both sides.
template <int NX, int NU, int N, class Sol>
void bound_components(Qp<NX, NU, N>& qp, const Sol& unconstrained, int n, int count, double fraction, bool both) {
  for (int i = NX - count; i < NX; ++i) {
    double lo = INFINITY, hi = -INFINITY;
    for (int k = 0; k <= n; ++k) {
      lo = std::min(lo, unconstrained.x[k](i));
      hi = std::max(hi, unconstrained.x[k](i));
    }
    for (int k = 0; k <= n; ++k) {
      qp.lbx[k](i) = lo + fraction * (hi - lo);
      if (both) qp.ubx[k](i) = hi - 0.5 * fraction * (hi - lo);
    }
  }
}

template <int NX, int NU, int N, int MB, int NXD, class S, int MA>
int active_bounds(const nmpc::OcpQpForwardRiccati<NX, NU, N, MB, NXD, S, MA>&,
                  const typename nmpc::OcpQpForwardRiccati<NX, NU, N, MB, NXD, S, MA>::Solution& sol) {
  int active = 0;
  for (int k = 0; k <= N; ++k)
    for (int j = 0; j < sol.NB; ++j) active += sol.lam_lbx[k](j) > 0.0 || sol.lam_ubx[k](j) > 0.0;
  return active;
}

// The dense KKT check (tests/support/dense_qp.hpp) on the general form of qp.
template <int NX, int NU, int N, int NXD, class S, int NB>
void expect_exact(const nmpc::MheQp<NX, NU, N, NXD, S>& qp, const nmpc::MheQpSolution<NX, NU + NX, N, NB>& sol,
                  const std::string& what) {
  static nmpc::OcpQp<NX, NU + NX, N> general;
  static nmpc::OcpQpSolution<NX, NU + NX, N> general_sol;
  nmpc::to_ocp_qp(qp, general);
  nmpc::to_ocp_qp(sol, general_sol);
  nmpc::test::expectExactSolution(general, general_sol, what);
}

std::string name(const char* what, int n, std::uint64_t seed) {
  return std::string(what) + " n " + std::to_string(n) + " seed " + std::to_string(seed);
}

template <int NX, int NU, int N>
void riccati_is_exact(int n, std::uint64_t seed) {
  static Qp<NX, NU, N> qp;
  static Solution<NX, NU, N> sol;
  static Solver<NX, NU, N> solver;
  random_mhe_qp<NX, NU, N>(qp, seed, n);
  ASSERT_TRUE(solver.prepare(qp, n));
  ASSERT_EQ(solver.solve(qp, sol), nmpc::QpStatus::kSuccess);
  EXPECT_EQ(solver.last_path(), (Solver<NX, NU, N>::Path::kRiccati));
  expect_exact(qp, sol, name("riccati", n, seed));
}

TEST(OcpQpForwardRiccati, RiccatiIsExactOnFullAndGrowingWindows) {
  for (int n : {0, 1, 2, kSn - 1, kSn})
    for (std::uint64_t seed = 1; seed <= 3; ++seed) riccati_is_exact<kSx, kSu, kSn>(n, 100 * n + seed);
  for (int n : {1, kN}) riccati_is_exact<kNx, kNu, kN>(n, 7 + n);
}

TEST(OcpQpForwardRiccati, NewestGradientsMayChangeAfterPrepare) {
  static Qp<kSx, kSu, kSn> qp;
  static Solution<kSx, kSu, kSn> sol;
  static Solver<kSx, kSu, kSn> solver;
  std::mt19937_64 rng(7);
  std::normal_distribution<double> normal;
  for (int n : {1, 2, kSn}) {
    random_mhe_qp<kSx, kSu, kSn>(qp, 900 + n, n);
    ASSERT_TRUE(solver.prepare(qp, n));
    // What the newest measurement changes: the last stage's gradients and
    // offset, the newest node's gradient.
    for (int i = 0; i < kSx; ++i) {
      qp.q[n - 1](i) += 3.0 * normal(rng);
      qp.q[n](i) += 3.0 * normal(rng);
      qp.b[n - 1](i) += normal(rng);
    }
    for (int i = 0; i < kSu; ++i) qp.ru[n - 1](i) += 3.0 * normal(rng);
    for (int i = 0; i < kSx; ++i) qp.rw[n - 1](i) += 3.0 * normal(rng);
    ASSERT_EQ(solver.solve(qp, sol), nmpc::QpStatus::kSuccess);
    EXPECT_EQ(solver.last_path(), (Solver<kSx, kSu, kSn>::Path::kRiccati));
    expect_exact(qp, sol, name("newest gradients", n, 900 + n));
  }
}

// The bounded instance of a seed: the unconstrained solution, then `count`
// components bounded so that some bounds are active (x_0's among them).
template <int NX, int NU, int N, int MB>
void bounded_instance(Qp<NX, NU, N>& qp, Solution<NX, NU, N>& sol, Solver<NX, NU, N, MB>& solver,
                      std::uint64_t seed, int n, int count, bool both) {
  random_mhe_qp<NX, NU, N>(qp, seed, n);
  ASSERT_TRUE(solver.prepare(qp, n));
  ASSERT_EQ(solver.solve(qp, sol), nmpc::QpStatus::kSuccess);
  bound_components<NX, NU, N>(qp, sol, n, count, 0.3, both);
}

TEST(OcpQpForwardRiccati, ViolatedBoundsAreSolvedExactlyOnTheActiveSet) {
  static Qp<kSx, kSu, kSn> qp;
  static Solution<kSx, kSu, kSn> sol;
  static Solver<kSx, kSu, kSn> solver;
  for (std::uint64_t seed = 1; seed <= 6; ++seed) {
    const int n = seed % 3 == 0 ? kSn - 2 : kSn;
    bounded_instance(qp, sol, solver, 4240 + seed, n, 1 + seed % 2, seed % 2 == 0);
    ASSERT_TRUE(solver.prepare(qp, n));
    ASSERT_EQ(solver.solve(qp, sol), nmpc::QpStatus::kSuccess);
    EXPECT_EQ(solver.last_path(), (Solver<kSx, kSu, kSn>::Path::kActiveSet));
    EXPECT_GT(solver.iterations(), 0);
    EXPECT_GT(active_bounds(solver, sol), 0);
    expect_exact(qp, sol, name("active set", n, seed));
  }
}

// The interior point, forced three ways: no prepare (cold), an active set
// that may not iterate, more bounded components than the active set holds.
template <int NX, int NU, int N>
void interior_point_is_exact(std::uint64_t seed, int n, int count, bool both) {
  static Qp<NX, NU, N> qp;
  static Solution<NX, NU, N> sol;
  static Solver<NX, NU, N> solver;
  static Solver<NX, NU, N, 2> small;  // holds 2 bounded components
  bounded_instance(qp, sol, solver, seed, n, count, both);
  {
    solver.use_prepared() = false;
    ASSERT_TRUE(solver.prepare(qp, n));
    ASSERT_EQ(solver.solve(qp, sol), nmpc::QpStatus::kSuccess);
    solver.use_prepared() = true;
    EXPECT_EQ(solver.last_path(), (Solver<NX, NU, N>::Path::kInteriorPoint));
    EXPECT_GT(solver.iterations(), 0);
    EXPECT_GT(active_bounds(solver, sol), 0);
    expect_exact(qp, sol, name("cold interior point", n, seed));
  }
  {
    solver.max_active_set_iterations() = 0;
    ASSERT_TRUE(solver.prepare(qp, n));
    ASSERT_EQ(solver.solve(qp, sol), nmpc::QpStatus::kSuccess);
    solver.max_active_set_iterations() = 20;
    EXPECT_EQ(solver.last_path(), (Solver<NX, NU, N>::Path::kInteriorPoint));
    expect_exact(qp, sol, name("interior point after the active set", n, seed));
  }
  {
    ASSERT_TRUE(small.prepare(qp, n));
    ASSERT_EQ(small.solve(qp, sol), nmpc::QpStatus::kSuccess);
    EXPECT_EQ(small.last_path(), (Solver<NX, NU, N, 2>::Path::kInteriorPoint));
    expect_exact(qp, sol, name("interior point, bounds beyond MaxBounded", n, seed));
  }
}

TEST(OcpQpForwardRiccati, InteriorPointIsExact) {
  for (std::uint64_t seed = 1; seed <= 6; ++seed) {
    const int n = seed % 3 == 0 ? kSn - 3 : kSn;
    interior_point_is_exact<kSx, kSu, kSn>(5000 + seed, n, 1 + seed % 3, seed % 2 == 0);
  }
  // The NMHE's size, 6 bounded components per node as the NMHE has.
  interior_point_is_exact<kNx, kNu, kN>(77, kN, 6, true);
  interior_point_is_exact<kNx, kNu, kN>(78, 12, 6, false);
}

// The active set's response columns capped (MaxActive): with more bounds
// active than it holds the interior point solves the QP; with MaxActive = 0
// it holds as many as fit beside the interior point's data, here enough.
TEST(OcpQpForwardRiccati, ActiveBoundsBeyondTheColumnsTakeTheInteriorPoint) {
  constexpr int kMb = 2 * (kSn + 1);
  using Capped = nmpc::OcpQpForwardRiccati<kSx, kSu, kSn, kMb, kSx, nmpc::MheQpGeneral, 1>;
  using Fitted = nmpc::OcpQpForwardRiccati<kSx, kSu, kSn, kMb, kSx, nmpc::MheQpGeneral, 0>;
  static_assert(Capped::kMaxActive == 1, "MaxActive given");
  static_assert(Fitted::kMaxActive > 1 && Fitted::kMaxActive <= kMb, "MaxActive fitted");
  static_assert(Solver<kSx, kSu, kSn>::kMaxActive == kMb, "the default: every bounded component");
  static Qp<kSx, kSu, kSn> qp;
  static Solution<kSx, kSu, kSn> sol;
  static Solver<kSx, kSu, kSn> solver;
  static Capped capped;
  static Fitted fitted;
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    bounded_instance(qp, sol, solver, 5600 + seed, kSn, 2, true);
    ASSERT_TRUE(fitted.prepare(qp, kSn));
    ASSERT_EQ(fitted.solve(qp, sol), nmpc::QpStatus::kSuccess);
    EXPECT_EQ(fitted.last_path(), Fitted::Path::kActiveSet);
    EXPECT_GT(active_bounds(fitted, sol), 1);
    expect_exact(qp, sol, name("fitted columns", kSn, seed));
    ASSERT_TRUE(capped.prepare(qp, kSn));
    ASSERT_EQ(capped.solve(qp, sol), nmpc::QpStatus::kSuccess);
    EXPECT_EQ(capped.last_path(), Capped::Path::kInteriorPoint);
    expect_exact(qp, sol, name("capped columns", kSn, seed));
  }
}

// A QP with MheQp's structure (implicit identity rows, NXD < NX; diagonal
// Q_k of nodes 1..N with MheQpStructure's kDiagonalQ), from the general one
// `full` that has it: A_k, Bu_k by their first NXD rows, Q_k by its
// diagonal, Su_k not at all without kCrossTerms, the bounds of the
// boundable states only (MheQp::NB).
template <class StructuredQp>
void copy_structured(const Qp<kSx, kSu, kSn>& full, StructuredQp& qp) {
  constexpr int kNxd = StructuredQp::NXD;
  for (int k = 0; k < kSn; ++k) {
    qp.set_A(k, full.dense_A(k));
    qp.Bu[k] = full.Bu[k].template topRows<kNxd>();
    qp.b[k] = full.b[k];
    if constexpr (StructuredQp::kCrossTerms) qp.Su[k] = full.Su[k];
    qp.Ru[k] = full.Ru[k];
    if (!StructuredQp::kSharedW || k == 0) qp.W[k] = full.W[k];
    qp.ru[k] = full.ru[k];
    qp.rw[k] = full.rw[k];
  }
  for (int k = 0; k <= kSn; ++k) {
    if constexpr (StructuredQp::kDiagonalQ) {
      if (k == 0) qp.Q[0] = full.Q[0];
      else qp.Q_diagonal(k) = full.Q[k].diagonal();
    } else {
      qp.Q[k] = full.Q[k];
    }
    qp.q[k] = full.q[k];
    qp.lbx[k] = full.lbx[k].template tail<StructuredQp::NB>();
    qp.ubx[k] = full.ubx[k].template tail<StructuredQp::NB>();
  }
}

// Random QPs given the structure (the last kSx - NXD states with identity
// dynamics, bounded as the NMHE's parameters; with kDiagonalQ diagonal Q_k
// of nodes 1..N, Q_0 dense; without kCrossTerms Su_k = 0) and solved in the structured storage: the
// Riccati solution, then with bounds the active set, the cold interior point
// and its polish (which holds components of the implicit rows), each against
// the dense KKT solve of the general QP (`full`: independent of the
// structured storage and its products).
template <int NXD, class Structure>
void structured_qp_is_exact(std::uint64_t seed0, const char* what) {
  using Structured = nmpc::OcpQpForwardRiccati<kSx, kSu, kSn, 2 * (kSn + 1), NXD, Structure>;
  static Qp<kSx, kSu, kSn> full;
  static typename Structured::Qp qp;
  static typename Structured::Solution sol;
  static Structured solver;
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    const int n = seed % 2 == 0 ? kSn - 2 : kSn;
    random_mhe_qp<kSx, kSu, kSn>(full, seed0 + seed, n);
    for (int k = 0; k < kSn; ++k) {
      Eigen::Matrix<double, kSx, kSx> a = full.dense_A(k);
      a.template bottomRows<kSx - NXD>().setZero();
      for (int i = NXD; i < kSx; ++i) a(i, i) = 1.0;
      for (int j = 0; j < kSx; ++j)  // zero below the column profile
        for (int i = Structured::Qp::kAHeight[j]; i < NXD; ++i) a(i, j) = 0.0;
      full.set_A(k, a);
      full.Bu[k].template bottomRows<kSx - NXD>().setZero();
    }
    if constexpr (Structure::kDiagonalQ) {
      for (int k = 1; k <= kSn; ++k) {
        const Eigen::Matrix<double, kSx, 1> d = full.Q[k].diagonal();
        full.Q[k] = d.asDiagonal();
      }
    }
    if constexpr (!Structure::kCrossTerms) {
      for (auto& su : full.Su) su.setZero();
    }
    if constexpr (Structure::kSharedW) {
      for (auto& w : full.W) w = full.W[0];
    }
    copy_structured(full, qp);
    ASSERT_TRUE(solver.prepare(qp, n));
    ASSERT_EQ(solver.solve(qp, sol), nmpc::QpStatus::kSuccess);
    EXPECT_EQ(solver.last_path(), Structured::Path::kRiccati);
    expect_exact(full, sol, name((std::string(what) + ", riccati").c_str(), n, seed));
    // Bounds on the two last states (both sides for even seeds).
    bound_components<kSx, kSu, kSn>(full, sol, n, 2, 0.3, seed % 2 == 0);
    copy_structured(full, qp);
    ASSERT_TRUE(solver.prepare(qp, n));
    ASSERT_EQ(solver.solve(qp, sol), nmpc::QpStatus::kSuccess);
    EXPECT_EQ(solver.last_path(), Structured::Path::kActiveSet);
    EXPECT_GT(active_bounds(solver, sol), 0);
    expect_exact(full, sol, name((std::string(what) + ", active set").c_str(), n, seed));
    solver.use_prepared() = false;
    ASSERT_TRUE(solver.prepare(qp, n));
    ASSERT_EQ(solver.solve(qp, sol), nmpc::QpStatus::kSuccess);
    solver.use_prepared() = true;
    EXPECT_EQ(solver.last_path(), Structured::Path::kInteriorPoint);
    EXPECT_TRUE(solver.polished_last());
    expect_exact(full, sol, name((std::string(what) + ", cold interior point").c_str(), n, seed));
  }
}

// The last two states with identity dynamics, implicit (NXD = NX - 2).
TEST(OcpQpForwardRiccati, ImplicitIdentityRowsAreExactOnEveryPath) {
  structured_qp_is_exact<kSx - 2, nmpc::MheQpGeneral>(6100, "implicit rows");
}

// And diagonal node Hessians stored as diagonals, as the NMHE's QP has them.
TEST(OcpQpForwardRiccati, DiagonalNodeHessiansAreExactOnEveryPath) {
  structured_qp_is_exact<kSx - 2, nmpc::MheQpStructure<true>>(6200, "diagonal Q");
}

// And without the cross terms Su_k (not stored), as the NMHE's QP.
TEST(OcpQpForwardRiccati, WithoutCrossTermsIsExactOnEveryPath) {
  structured_qp_is_exact<kSx - 2, nmpc::MheQpStructure<true, false>>(6300, "no Su");
}

// And one noise weight for every stage, stored once, as the NMHE's QP.
TEST(OcpQpForwardRiccati, SharedNoiseWeightIsExactOnEveryPath) {
  structured_qp_is_exact<kSx - 2, nmpc::MheQpStructure<true, false, true>>(6400, "shared W");
}

// And bounds, their multipliers and the interior point's per-bound data
// stored for the two boundable states only (the bounded ones), as the NMHE's.
TEST(OcpQpForwardRiccati, BoundableStatesOnlyAreExactOnEveryPath) {
  using Structure = nmpc::MheQpStructure<true, false, true, 2>;
  static_assert(nmpc::OcpQpForwardRiccati<kSx, kSu, kSn, 2 * (kSn + 1), kSx - 2, Structure>::Qp::NB == 2);
  structured_qp_is_exact<kSx - 2, Structure>(6500, "boundable states");
}

// And A_k stored by a column profile (the NMHE's: f_x's closure), each
// column of A's stored rows cut at its own height.
TEST(OcpQpForwardRiccati, AColumnProfileIsExactOnEveryPath) {
  using Structure = nmpc::MheQpStructure<true, false, true, 2, nmpc::MheQpColumnProfile<1, 3, 3, 2, 0>>;
  static_assert(nmpc::MheQp<kSx, kSu, kSn, kSx - 2, Structure>::kANnz == 9, "the profile's entries");
  structured_qp_is_exact<kSx - 2, Structure>(6600, "A column profile");
}

TEST(OcpQpForwardRiccati, InteriorPointWithoutBoundsIsOneNewtonStep) {
  static Qp<kSx, kSu, kSn> qp;
  static Solution<kSx, kSu, kSn> sol;
  static Solver<kSx, kSu, kSn> solver;
  random_mhe_qp<kSx, kSu, kSn>(qp, 31, kSn);
  solver.use_prepared() = false;
  ASSERT_TRUE(solver.prepare(qp, kSn));
  ASSERT_EQ(solver.solve(qp, sol), nmpc::QpStatus::kSuccess);
  EXPECT_EQ(solver.iterations(), 1);
  expect_exact(qp, sol, "interior point, no bounds");
}

TEST(OcpQpForwardRiccati, EmptyIntervalsAreHeldAtTheirValue) {
  static Qp<kSx, kSu, kSn> qp;
  static Solution<kSx, kSu, kSn> sol;
  static Solver<kSx, kSu, kSn> solver;
  random_mhe_qp<kSx, kSu, kSn>(qp, 41, kSn);
  for (int k = 0; k <= kSn; ++k) qp.lbx[k](0) = qp.ubx[k](0) = 0.25;
  solver.use_prepared() = false;
  ASSERT_TRUE(solver.prepare(qp, kSn));
  ASSERT_EQ(solver.solve(qp, sol), nmpc::QpStatus::kSuccess);
  solver.use_prepared() = true;
  for (int k = 0; k <= kSn; ++k) EXPECT_NEAR(sol.x[k](0), 0.25, 1e-10) << k;
  // x_k(0) fixed: the dense solve with those as equalities.
  expect_exact(qp, sol, "lb == ub");
}

TEST(OcpQpForwardRiccati, IterationCapReturnsTheFeasibleIterate) {
  static Qp<kNx, kNu, kN> qp;
  static Solution<kNx, kNu, kN> sol;
  static Solver<kNx, kNu, kN> solver;
  bounded_instance(qp, sol, solver, 90, kN, 6, true);
  solver.use_prepared() = false;
  solver.max_polish_iterations() = 0;  // the raw iterate
  // tol 0 never converges: the cap ends every solve (nmpc-bench --worst-case).
  solver.fallback_options().tol = 0.0;
  for (int cap : {3, 30}) {
    solver.fallback_options().max_iterations = cap;
    ASSERT_TRUE(solver.prepare(qp, kN));
    EXPECT_EQ(solver.solve(qp, sol), nmpc::QpStatus::kMaxIterations) << cap;
    EXPECT_EQ(solver.iterations(), cap);
    EXPECT_FALSE(solver.polished_last());
    for (int k = 0; k <= kN; ++k) ASSERT_TRUE(sol.x[k].allFinite()) << cap;
  }
  // At the cap of 30 the iterate is the solution in all but the last digits.
  EXPECT_TRUE(nmpc::primal_feasible(qp, sol, 1e-9));
  expect_exact(qp, sol, "iteration cap, tol 0");
  solver.fallback_options() = nmpc::OcpQpIpmOptions{};
  solver.max_polish_iterations() = 8;
  solver.use_prepared() = true;
}

// The polish after a capped interior point: exact whenever it reports
// success, on random instances of both sizes, from caps of 0 to 6 iterations
// (tol 0: the interior point never converges by itself) and with polish
// budgets of 1 to 8; from 3 iterations on it succeeds on all of them.
template <int NX, int NU, int N>
void capped_polish_is_exact(std::uint64_t seed, int n, int count, bool both) {
  static Qp<NX, NU, N> qp;
  static Solution<NX, NU, N> sol;
  static Solver<NX, NU, N> solver;
  bounded_instance(qp, sol, solver, seed, n, count, both);
  solver.use_prepared() = false;
  solver.fallback_options().tol = 0.0;
  for (int cap = 0; cap <= 6; ++cap) {
    for (int budget : {1, 8}) {
      solver.fallback_options().max_iterations = cap;
      solver.max_polish_iterations() = budget;
      ASSERT_TRUE(solver.prepare(qp, n));
      const nmpc::QpStatus st = solver.solve(qp, sol);
      const std::string what = name("capped polish", n, seed) + " cap " + std::to_string(cap) + " budget " +
                               std::to_string(budget);
      EXPECT_EQ(st == nmpc::QpStatus::kSuccess, solver.polished_last()) << what;
      if (st == nmpc::QpStatus::kSuccess) {
        EXPECT_GT(active_bounds(solver, sol), 0) << what;
        expect_exact(qp, sol, what);
      } else {
        EXPECT_EQ(st, nmpc::QpStatus::kMaxIterations) << what;
      }
      if (cap >= 3 && budget == 8) {
        EXPECT_TRUE(solver.polished_last()) << what;
      }
    }
  }
  solver.fallback_options() = nmpc::OcpQpIpmOptions{};
  solver.max_polish_iterations() = 8;
  solver.use_prepared() = true;
}

TEST(OcpQpForwardRiccati, CappedInteriorPointIsPolishedExactly) {
  for (std::uint64_t seed = 1; seed <= 8; ++seed) {
    const int n = seed % 3 == 0 ? kSn - 3 : kSn;
    capped_polish_is_exact<kSx, kSu, kSn>(7000 + seed, n, 1 + seed % 3, seed % 2 == 0);
  }
  capped_polish_is_exact<kNx, kNu, kN>(7100, kN, 6, true);
  capped_polish_is_exact<kNx, kNu, kN>(7101, 17, 6, false);
}

TEST(OcpQpForwardRiccati, EmptyBoundPairIsInfeasible) {
  static Qp<kSx, kSu, kSn> qp;
  static Solution<kSx, kSu, kSn> sol;
  static Solver<kSx, kSu, kSn> solver;
  random_mhe_qp<kSx, kSu, kSn>(qp, 51, kSn);
  qp.lbx[3](1) = 1.0;
  qp.ubx[3](1) = 0.5;
  solver.use_prepared() = false;
  ASSERT_TRUE(solver.prepare(qp, kSn));
  EXPECT_EQ(solver.solve(qp, sol), nmpc::QpStatus::kInfeasible);
  solver.use_prepared() = true;
}

TEST(OcpQpForwardRiccati, NotConvexIsANumericalError) {
  static Qp<kSx, kSu, kSn> qp;
  static Solution<kSx, kSu, kSn> sol;
  static Solver<kSx, kSu, kSn> solver;
  random_mhe_qp<kSx, kSu, kSn>(qp, 61, kSn);
  qp.Ru[2] = -1e4 * Eigen::Matrix<double, kSu, kSu>::Identity();
  EXPECT_FALSE(solver.prepare(qp, kSn));
  EXPECT_EQ(solver.solve(qp, sol), nmpc::QpStatus::kNumericalError);
  EXPECT_EQ(solver.last_path(), (Solver<kSx, kSu, kSn>::Path::kInteriorPoint));
}

}  // namespace
