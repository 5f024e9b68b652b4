// The scalar type of the engine and its tolerances per precision, in one place.
//
// A generated Model names its scalar with `using Scalar = float;` (nmpc-codegen,
// the OCP file's `scalar: float`); a Model without it is double (every model
// generated before the option, and the hand-written ones of the tests). The
// controllers' engine (rk4.hpp, ocp_qp*.hpp, dense_kernels.hpp, rti.hpp and
// the C API) computes in that scalar; the estimator (mhe.hpp) is double only.
//
// The tolerances are per precision, not scaled from one formula: the double
// values are those the engine was tuned with (a double build computes exactly
// what it did before the scalar became a parameter); the float values are
// chosen for single precision's epsilon (1.19e-7) and measured on the
// closed loops of tests/engine/test_float_controllers.cpp and
// config/square_float.yaml (the reasons are next to each value).
#pragma once

#include <type_traits>

namespace nmpc {

// ModelScalar<Model>: Model::Scalar, or double for a Model without one.
template <class Model, class = void>
struct ModelScalarOf {
  using type = double;
};
template <class Model>
struct ModelScalarOf<Model, std::void_t<typename Model::Scalar>> {
  using type = typename Model::Scalar;
};
template <class Model>
using ModelScalar = typename ModelScalarOf<Model>::type;

// The tolerances of a precision: each line gives the double value, then the
// float one. Relative tolerances are relative to max(1, |value|) as their
// users (ocp_qp_ipm.hpp, ocp_qp_active_set.hpp) say.
template <class Scalar>
struct Precision {
  static_assert(std::is_same_v<Scalar, double> || std::is_same_v<Scalar, float>, "double or float");
  static constexpr bool kSingle = std::is_same_v<Scalar, float>;
  // OcpQpIpmOptions::tol: the interior point's convergence test. Float: the
  // residuals of an iterate are rounded at ~eps |data| (~1e-6 at the
  // controllers' gradient scales); 1e-4 is ~1000 eps, reached in as many
  // iterations as the double's 1e-10.
  static constexpr double kQpTolerance = kSingle ? 1e-4 : 1e-10;
  // The interior point's centring target never goes below 0.1 max(tol, this)
  // times the stationarity scale (mu would otherwise run into denormals at a
  // forced tol = 0). Float: ~eps^2, below which lam t is rounding.
  static constexpr double kCentringFloor = kSingle ? 1e-12 : 1e-16;
  // A step shorter than this ends the interior point (kMaxIterations).
  // Float: ~10 eps, a shorter step changes no float iterate.
  static constexpr double kMinStepLength = kSingle ? 1e-6 : 1e-12;
  // The largest fraction to the boundary of an interior-point step. Float:
  // 1 - mu rounds to 1.0f for mu < 3e-8, and a step onto the boundary leaves
  // a zero (or 1-ulp negative) slack; 1 - 1e-6 is ~8 eps below 1.
  static constexpr double kMaxStepFraction = kSingle ? 1.0 - 1e-6 : 1.0;
  // OcpQpActiveSetOptions: a bound active in the guess. Float: a bound left
  // active by the previous step sits at it within a few ulps (U + (lb - U)
  // rounded); 1e-5 is ~100 eps.
  static constexpr double kActiveTolerance = kSingle ? 1e-5 : 1e-7;
  // OcpQpActiveSetOptions: bound violation and multiplier sign of the
  // optimality check. Float: the rollout and the multipliers carry ~eps
  // times the Riccati factors' conditioning (~1e2 here); a check at the
  // double's 1e-9 would reject exact float solutions and send every step to
  // the interior point.
  static constexpr double kPrimalTolerance = kSingle ? 1e-5 : 1e-9;
  static constexpr double kDualTolerance = kSingle ? 1e-5 : 1e-9;
  // primal_feasible()'s tolerance for a QP solver without options().tol.
  static constexpr double kFeasibilityTolerance = kSingle ? 1e-4 : 1e-9;
  // SteadyStateTarget: the residual of the rows that must vanish (m/s^2,
  // rad/s^2 of O(10) terms: float rounds them at ~1e-6).
  static constexpr double kSteadyStateTolerance = kSingle ? 1e-4 : 1e-7;
};

}  // namespace nmpc
