// No heap allocation in the shipped solvers (allocation_counter.hpp, with
// Eigen's own guard): construction and RTI steps of the H-NMPC, of the L-NMPC
// alone and of the NMHE; construction of the C API objects the generated
// <name>_solver.cpp hold; and each QP fallback path, forced, with the path
// that ran asserted. The generated extern "C" functions: test_c_api.cpp.

// Eigen's guard reports through eigen_assert: on in this file whatever the
// build type (the only translation unit of this test that includes Eigen).
#undef NDEBUG
#define EIGEN_RUNTIME_NO_MALLOC

#include "allocation_counter.hpp"
#include "nmpc/mhe.hpp"
#include "nmpc/mhe_c_api.hpp"
#include "nmpc/rk4.hpp"
#include "nmpc/rti.hpp"
#include "nmpc/rti_c_api.hpp"

#include "h_nmpc_float_model.hpp"
#include "h_nmpc_model.hpp"
#include "l_nmpc_float_model.hpp"
#include "l_nmpc_model.hpp"
#include "nmhe_model.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <new>
#include <type_traits>

namespace {

using nmpc::SolverStatus;
using nmpc::test::EigenNoMallocScope;
using HSolver = nmpc::RtiSolver<nmpc_generated::h_nmpc::Model>;
using LSolver = nmpc::RtiSolver<nmpc_generated::l_nmpc::Model>;
using EModel = nmpc_generated::nmhe::Model;
using Mhe = nmpc::MheSolver<EModel>;

// A T constructed in static storage (as on the vehicle): the construction is
// the constructor alone. Each call constructs a new one in the same storage.
template <class T>
T& construct_in_static_storage() {
  alignas(T) static unsigned char storage[sizeof(T)];
  return *new (storage) T();
}

// The QP path of a solver's last feedback. Each forced path below is one
// expect_path() with the enumerator it must take (QpSolver::Path): a new path
// of a QP solver is one more call where it is forced.
template <class Solver>
using PathOf = typename std::decay_t<decltype(std::declval<Solver&>().qp_solver())>::Path;

template <class Solver>
void expect_path(Solver& solver, PathOf<Solver> expected, const char* forced_by) {
  const PathOf<Solver> ran = solver.qp_solver().last_path();
  EXPECT_TRUE(ran == expected) << forced_by << ": QpSolver::Path " << static_cast<int>(ran) << ", expected "
                               << static_cast<int>(expected);
}

// Runs `steps` RTI steps (preparation, feedback, shift) of a controller from
// the measured state x.
template <class Solver>
void rti_steps(Solver& solver, const typename Solver::VecX& x, int steps) {
  for (int step = 0; step < steps; ++step) {
    EXPECT_EQ(solver.preparation(), SolverStatus::kSuccess) << step;
    EXPECT_TRUE(nmpc::usable(solver.feedback(x))) << step;
    solver.shift();
  }
}

// The controllers: hover until the predicted active set holds, then a measured
// state far off the prediction, so that control bounds become active between
// preparation and feedback: the active-set repair; then the same with the
// repair turned off: the interior-point fallback and its polish.
template <class Solver>
void controller_paths_do_not_allocate(Solver& solver, const typename Solver::VecX& hover,
                                      const typename Solver::VecX& kicked) {
  using Path = PathOf<Solver>;
  {
    EigenNoMallocScope scope;
    rti_steps(solver, hover, 100);
    EXPECT_EQ(scope.count(), 0u);
  }
  expect_path(solver, Path::kPredictedActiveSet, "hover");
  {
    EigenNoMallocScope scope;
    ASSERT_EQ(solver.preparation(), SolverStatus::kSuccess);
    EXPECT_TRUE(nmpc::usable(solver.feedback(kicked)));
    EXPECT_EQ(scope.count(), 0u);
  }
  expect_path(solver, Path::kRepairedActiveSet, "a state far off the prediction");
  solver.shift();
  rti_steps(solver, hover, 100);
  auto& options = solver.qp_solver().options();
  const auto saved = options;
  options.max_repair_iterations = 0;
  {
    EigenNoMallocScope scope;
    ASSERT_EQ(solver.preparation(), SolverStatus::kSuccess);
    EXPECT_TRUE(nmpc::usable(solver.feedback(kicked)));
    EXPECT_EQ(scope.count(), 0u);
  }
  options = saved;
  expect_path(solver, Path::kInteriorPoint, "a state far off the prediction, no repair");
  EXPECT_TRUE(solver.qp_solver().polished_last());
  EXPECT_GT(solver.qp_iterations(), 0);
  const bool at_bound = ((solver.u(0) - solver.control_lower_bound()).array().abs() < 1e-6).any() ||
                        ((solver.u(0) - solver.control_upper_bound()).array().abs() < 1e-6).any();
  EXPECT_TRUE(at_bound) << "no control bound active: " << solver.u(0).transpose();
}

TEST(NoAllocation, HNmpcConstructionStepsAndFallback) {
  HSolver* solver = nullptr;
  {
    EigenNoMallocScope scope;
    solver = &construct_in_static_storage<HSolver>();
    // Hover shares of each level (spec section 6): Omega_trim / sqrt(2), tilt.
    HSolver::VecOd od;
    od << 0, 0, 0, 0.1414, 839.795 / M_SQRT2, 853.402 / M_SQRT2, 769.928 / M_SQRT2, 0, 0;
    EXPECT_EQ(solver->set_online_data(od), SolverStatus::kSuccess);
    EXPECT_EQ(scope.count(), 0u);
  }
  HSolver::VecX kicked;
  kicked << 4, -4, 3, 3, -3, 4;  // m, m/s: the attitude and thrust limits bind
  controller_paths_do_not_allocate(*solver, HSolver::VecX::Zero(), kicked);
  std::printf("sizeof(RtiSolver<h_nmpc>) = %zu bytes, sizeof(RtiSolver<l_nmpc>) = %zu bytes\n", sizeof(HSolver),
              sizeof(LSolver));
}

TEST(NoAllocation, LNmpcAloneConstructionStepsAndFallback) {
  LSolver* solver = nullptr;
  {
    EigenNoMallocScope scope;
    solver = &construct_in_static_storage<LSolver>();
    LSolver::VecOd od;
    od << 593.8, 603.4, 544.4, 0, 0;  // the high level's hover shares, no disturbance moment
    EXPECT_EQ(solver->set_online_data(od), SolverStatus::kSuccess);
    EXPECT_EQ(scope.count(), 0u);
  }
  LSolver::VecX kicked;
  kicked << 0.3, -0.3, 0.2, 6, -6, 4;  // rad, rad/s: rotor speeds and tilt at their limits
  controller_paths_do_not_allocate(*solver, LSolver::VecX::Zero(), kicked);
}

// The float controllers (h_nmpc_float, l_nmpc_float: scalar float), the
// same paths.
TEST(NoAllocation, FloatControllersConstructionStepsAndFallback) {
  using HF = nmpc::RtiSolver<nmpc_generated::h_nmpc_float::Model>;
  using LF = nmpc::RtiSolver<nmpc_generated::l_nmpc_float::Model>;
  HF* high = nullptr;
  LF* low = nullptr;
  {
    EigenNoMallocScope scope;
    high = &construct_in_static_storage<HF>();
    low = &construct_in_static_storage<LF>();
    HF::VecOd hod;
    hod << 0, 0, 0, 0.1414f, 839.795f / float(M_SQRT2), 853.402f / float(M_SQRT2), 769.928f / float(M_SQRT2), 0, 0;
    EXPECT_EQ(high->set_online_data(hod), SolverStatus::kSuccess);
    LF::VecOd lod;
    lod << 593.8f, 603.4f, 544.4f, 0, 0;
    EXPECT_EQ(low->set_online_data(lod), SolverStatus::kSuccess);
    EXPECT_EQ(scope.count(), 0u);
  }
  HF::VecX hkicked;
  hkicked << 4, -4, 3, 3, -3, 4;
  controller_paths_do_not_allocate(*high, HF::VecX::Zero(), hkicked);
  LF::VecX lkicked;
  lkicked << 0.3f, -0.3f, 0.2f, 6, -6, 4;
  controller_paths_do_not_allocate(*low, LF::VecX::Zero(), lkicked);
  std::printf("sizeof(RtiSolver<h_nmpc_float>) = %zu bytes, sizeof(RtiSolver<l_nmpc_float>) = %zu bytes\n",
              sizeof(HF), sizeof(LF));
}

// Measurements of the NMHE's own model flying from its arrival prior with
// constant controls near hover (the estimate's truth is the prior's K_F, K_tau).
class ModelFlight {
 public:
  ModelFlight() {
    for (int i = 0; i < EModel::kNx; ++i) x_(i) = EModel::kArrivalPrior[i];
    u_ << 595, 605, 544, 0.173;
  }
  Mhe::VecY next() {
    Mhe::VecY z;
    for (int i = 0; i < EModel::kNyN; ++i) z(i) = x_(i) * EModel::kStateScale[i];
    z.tail<EModel::kNu>() = u_;
    nmpc::Rk4Integrator<EModel>::simulate(x_, u_, {}, {}, x_);
    return z;
  }

 private:
  Mhe::VecX x_;
  Mhe::VecU u_;
};

// Pushes the next measurement and runs one RTI step of the estimator.
void mhe_step(Mhe& mhe, ModelFlight& flight) {
  const Mhe::VecY z = flight.next();
  EXPECT_EQ(mhe.preparation(), SolverStatus::kSuccess);
  EXPECT_EQ(mhe.push_measurement(z), SolverStatus::kSuccess);
  EXPECT_EQ(mhe.feedback(), SolverStatus::kSuccess);
}

// The NMHE: start-up and a full window on the Riccati path; a lower bound on
// K_F above the estimate (K_F and K_tau the only bounded states: the
// active-set iteration's 2 per node) for the active-set path; the same with
// no active-set iteration allowed for the interior-point fallback.
TEST(NoAllocation, NmheConstructionStepsAndFallbacks) {
  using Path = Mhe::QpSolver::Path;
  static ModelFlight flight;
  Mhe* mhe = nullptr;
  {
    EigenNoMallocScope scope;
    mhe = &construct_in_static_storage<Mhe>();
    for (int j = 0; j < EModel::kN + 10; ++j) mhe_step(*mhe, flight);
    EXPECT_EQ(scope.count(), 0u);
  }
  ASSERT_EQ(mhe->window_intervals(), EModel::kN);
  expect_path(*mhe, Path::kRiccati, "a full window within the bounds");

  Mhe::VecX lb = Mhe::VecX::Constant(-INFINITY), ub = Mhe::VecX::Constant(INFINITY);
  lb(12) = mhe->state()(12) + 0.05;
  lb(13) = EModel::kStateMin[13];
  ub(12) = EModel::kStateMax[12];
  ub(13) = EModel::kStateMax[13];
  {
    EigenNoMallocScope scope;
    EXPECT_EQ(mhe->set_state_bounds(lb, ub), SolverStatus::kSuccess);
    mhe_step(*mhe, flight);
    EXPECT_EQ(scope.count(), 0u);
  }
  expect_path(*mhe, Path::kActiveSet, "a lower bound on K_F above the estimate");
  EXPECT_GT(mhe->qp_iterations(), 0);
  EXPECT_NEAR(mhe->state()(12), lb(12), 1e-8);

  lb(12) += 0.05;
  {
    EigenNoMallocScope scope;
    EXPECT_EQ(mhe->set_state_bounds(lb, ub), SolverStatus::kSuccess);
    mhe->qp_solver().max_active_set_iterations() = 0;
    mhe_step(*mhe, flight);
    EXPECT_EQ(scope.count(), 0u);
  }
  mhe->qp_solver().max_active_set_iterations() = 20;
  expect_path(*mhe, Path::kInteriorPoint, "no active-set iteration allowed");
  EXPECT_GT(mhe->qp_iterations(), 0);
  EXPECT_NEAR(mhe->state()(12), lb(12), 1e-5);  // on the bound to the interior-point method's tolerance
  std::printf("sizeof(MheSolver<nmhe>) = %zu bytes\n", sizeof(Mhe));
}

// What each generated <name>_solver.cpp holds in static storage.
TEST(NoAllocation, CApiObjectsConstructAndInit) {
  EigenNoMallocScope scope;
  EXPECT_EQ(construct_in_static_storage<nmpc::RtiCApi<HSolver>>().init(), NMPC_SUCCESS);
  EXPECT_EQ(construct_in_static_storage<nmpc::RtiCApi<LSolver>>().init(), NMPC_SUCCESS);
  EXPECT_EQ(construct_in_static_storage<nmpc::MheCApi<Mhe>>().init(), NMPC_SUCCESS);
  EXPECT_EQ(scope.count(), 0u);
}

}  // namespace
