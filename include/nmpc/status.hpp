// Status codes of the generated solvers (shared by the C++ classes and the C API).
#pragma once

#include <cmath>

#include "nmpc/status.h"

namespace nmpc {

enum class SolverStatus : int {
  kSuccess = 0,
  kQpMaxIterations = 1,  // the QP stopped at its iteration limit at an iterate that is
                         // primal feasible within the QP's tolerance (dynamics and
                         // bounds, primal_feasible() in ocp_qp.hpp); it was applied
                         // (usable, not optimal)
  kQpFailure = 2,        // the QP failed (not convex, infeasible bounds, or stopped at
                         // its limit at an infeasible iterate); nothing applied
  kInvalidInput = 3,     // an input was rejected (NaN/inf, index out of range, a lower
                         // bound above its upper bound); the solver is unchanged
  kNotPrepared = 4,      // feedback() without preparation() since the last feedback
  kNumericalError = 5,   // NaN/inf while integrating, linearising or applying a step;
                         // nothing applied
};

inline const char* to_string(SolverStatus s) {
  switch (s) {
    case SolverStatus::kSuccess: return "success";
    case SolverStatus::kQpMaxIterations: return "qp_max_iterations";
    case SolverStatus::kQpFailure: return "qp_failure";
    case SolverStatus::kInvalidInput: return "invalid_input";
    case SolverStatus::kNotPrepared: return "not_prepared";
    case SolverStatus::kNumericalError: return "numerical_error";
  }
  return "unknown";
}

static_assert(static_cast<int>(SolverStatus::kNumericalError) == NMPC_NUMERICAL_ERROR &&
                  static_cast<int>(SolverStatus::kNotPrepared) == NMPC_NOT_PREPARED &&
                  static_cast<int>(SolverStatus::kInvalidInput) == NMPC_INVALID_INPUT &&
                  static_cast<int>(SolverStatus::kQpFailure) == NMPC_QP_FAILURE &&
                  static_cast<int>(SolverStatus::kQpMaxIterations) == NMPC_QP_MAX_ITERATIONS &&
                  static_cast<int>(SolverStatus::kSuccess) == NMPC_SUCCESS,
              "status.h and SolverStatus must agree");

// True for statuses after which the returned control may be applied: a
// converged QP, or one stopped at its limit at a primal feasible iterate (the
// solvers report an infeasible one as kQpFailure).
inline bool usable(SolverStatus s) {
  return s == SolverStatus::kSuccess || s == SolverStatus::kQpMaxIterations;
}

// A valid bound pair for every entry: no NaN, lb <= ub, and neither lb = +inf
// nor ub = -inf (infinite on the open side means "no bound"). V: a vector with
// size() and operator()(i), e.g. an Eigen vector.
template <class V>
bool bounds_valid(const V& lb, const V& ub) {
  for (int i = 0; i < lb.size(); ++i) {
    if (std::isnan(lb(i)) || std::isnan(ub(i)) || lb(i) > ub(i) || lb(i) == INFINITY || ub(i) == -INFINITY) {
      return false;
    }
  }
  return true;
}

// The bound setters' contract: (lo, hi) = (lb, ub) if bounds_valid(lb, ub);
// otherwise kInvalidInput with lo and hi unchanged.
template <class V>
SolverStatus assign_bounds(const V& lb, const V& ub, V& lo, V& hi) {
  if (!bounds_valid(lb, ub)) return SolverStatus::kInvalidInput;
  lo = lb;
  hi = ub;
  return SolverStatus::kSuccess;
}

}  // namespace nmpc
