// What the C APIs of the generated solvers (rti_c_api.hpp for the controllers,
// mhe_c_api.hpp for the estimators) share, written once: the solver, its reset,
// the timed preparation and feedback, the state bounds, the status getters,
// and the mapping of SolverStatus to the int the C functions return.
#pragma once

#include <Eigen/Core>

#include <cstdint>

#include "nmpc/clock.hpp"
#include "nmpc/status.hpp"

namespace nmpc {

template <class Solver>
class SolverCApi {
 public:
  int init() {
    solver_.reset();
    preparation_us_ = feedback_us_ = 0.0;
    return ok();
  }
  int preparation() {
    const std::uint64_t t0 = now_ns();
    const SolverStatus s = solver_.preparation();
    preparation_us_ = 1e-3 * static_cast<double>(now_ns() - t0);
    return code(s);
  }
  // Solver units, NX values each, in the solver's scalar.
  int set_state_bounds(const typename Solver::VecX::Scalar* lb, const typename Solver::VecX::Scalar* ub) {
    if (lb == nullptr || ub == nullptr) return invalid();
    return code(solver_.set_state_bounds(Eigen::Map<const typename Solver::VecX>(lb),
                                         Eigen::Map<const typename Solver::VecX>(ub)));
  }

  int status() const { return code(solver_.status()); }
  int qp_iterations() const { return solver_.qp_iterations(); }
  double preparation_us() const { return preparation_us_; }
  double feedback_us() const { return feedback_us_; }

  Solver& solver() { return solver_; }

 protected:
  static int code(SolverStatus s) { return static_cast<int>(s); }
  static int ok() { return code(SolverStatus::kSuccess); }
  static int invalid() { return code(SolverStatus::kInvalidInput); }

  // Runs the solver's feedback step (step() -> SolverStatus) and records its time.
  template <class Step>
  SolverStatus timed_feedback(Step&& step) {
    const std::uint64_t t0 = now_ns();
    const SolverStatus s = step();
    feedback_us_ = 1e-3 * static_cast<double>(now_ns() - t0);
    return s;
  }

  Solver solver_;

 private:
  double preparation_us_ = 0.0;
  double feedback_us_ = 0.0;
};

}  // namespace nmpc
