// The C API of a generated RTI solver, written once: each generated
// <name>_solver.cpp wraps an RtiCApi<RtiSolver<Model>> as its opaque instance
// type (caller-provided memory, or the one static instance) and forwards its
// extern "C" functions to it. Arrays are plain pointers to the solver's own
// scalar (double, or float for a `scalar: float` problem: no conversion at the
// API, as a PX4 user would expect) in the Model's order and units; every
// function returns an nmpc::SolverStatus as int.
// init, preparation, status, timings: SolverCApi (solver_c_api.hpp).
#pragma once

#include <Eigen/Core>

#include <limits>

#include "nmpc/rti.hpp"
#include "nmpc/solver_c_api.hpp"

namespace nmpc {

template <class Solver>
class RtiCApi : public SolverCApi<Solver> {
  using Base = SolverCApi<Solver>;
  using Base::code, Base::ok, Base::invalid, Base::solver_;

 public:
  static constexpr int NX = Solver::NX, NU = Solver::NU, NP = Solver::NP, NOD = Solver::NOD;
  static constexpr int NY = Solver::NY, NYN = Solver::NYN, N = Solver::N;
  using Scalar = typename Solver::Scalar;

  // stage in [0, N), or -1 for every stage. Indices are checked before the
  // array is read (here and in set_online_data): passing it on converts it to
  // a vector, which reads all NY values even when the solver then rejects the
  // index, and a caller with a bad index may well hold a shorter array.
  int set_reference(int stage, const Scalar* y) {
    if (y == nullptr || stage < -1 || stage >= N) return invalid();
    const Eigen::Map<const typename Solver::VecY> v(y);
    return code(stage == -1 ? solver_.set_reference(v) : solver_.set_reference(stage, v));
  }
  int set_terminal_reference(const Scalar* y) {
    if (y == nullptr) return invalid();
    return code(solver_.set_terminal_reference(Eigen::Map<const typename Solver::VecYN>(y)));
  }
  // node in [0, N], or -1 for every node.
  int set_online_data(int node, const Scalar* od) {
    if ((od == nullptr && NOD > 0) || node < -1 || node > N) return invalid();
    const Eigen::Map<const typename Solver::VecOd> v(od);
    return code(node == -1 ? solver_.set_online_data(v) : solver_.set_online_data(node, v));
  }
  int set_parameters(const Scalar* p) {
    if (p == nullptr && NP > 0) return invalid();
    return code(solver_.set_parameters(Eigen::Map<const typename Solver::VecP>(p)));
  }
  int set_control_bounds(const Scalar* lb, const Scalar* ub) {
    if (lb == nullptr || ub == nullptr) return invalid();
    return code(solver_.set_control_bounds(Eigen::Map<const typename Solver::VecU>(lb),
                                           Eigen::Map<const typename Solver::VecU>(ub)));
  }
  int initialize_state(const Scalar* x) {
    if (x == nullptr) return invalid();
    return code(solver_.initialize_state(Eigen::Map<const typename Solver::VecX>(x)));
  }
  // u0 (NU values) may be null.
  int feedback(const Scalar* x0, Scalar* u0) {
    // A missing x0 is rejected as a non-finite one, so that status() reports it.
    if (x0 == nullptr) {
      return code(solver_.feedback(Solver::VecX::Constant(std::numeric_limits<Scalar>::quiet_NaN())));
    }
    const SolverStatus s = this->timed_feedback(
        [&] { return solver_.feedback(Eigen::Map<const typename Solver::VecX>(x0)); });
    if (u0 != nullptr && usable(s)) Eigen::Map<typename Solver::VecU>{u0} = solver_.u(0);
    return code(s);
  }
  void shift() { solver_.shift(); }

  int get_state(int node, Scalar* x) const {
    if (x == nullptr || node < 0 || node > N) return invalid();
    Eigen::Map<typename Solver::VecX>{x} = solver_.x(node);
    return ok();
  }
  int get_control(int stage, Scalar* u) const {
    if (u == nullptr || stage < 0 || stage >= N) return invalid();
    Eigen::Map<typename Solver::VecU>{u} = solver_.u(stage);
    return ok();
  }
  Scalar objective() const { return solver_.objective(); }
};

}  // namespace nmpc
