// The C API of a generated moving horizon estimator, written once: a generated
// <name>_solver.cpp wraps an MheCApi<MheSolver<Model>> as its opaque instance
// type (caller-provided memory, or the one static instance) and forwards its
// extern "C" functions to it (as rti_c_api.hpp does for the
// controllers). Arrays are plain double pointers in the Model's order; every
// function that can fail returns an nmpc::SolverStatus as int. init,
// preparation, status, timings: SolverCApi (solver_c_api.hpp).
#pragma once

#include <Eigen/Core>

#include "nmpc/mhe.hpp"
#include "nmpc/solver_c_api.hpp"

namespace nmpc {

template <class Solver>
class MheCApi : public SolverCApi<Solver> {
  using Base = SolverCApi<Solver>;
  using Base::code, Base::ok, Base::invalid, Base::solver_;

 public:
  static constexpr int NX = Solver::NX, NU = Solver::NU, NY = Solver::NY, NYN = Solver::NYN;
  static constexpr int N = Solver::N, NPAR = Solver::NPAR;

  // z: NY values, SI, the Model's output order (see MheSolver).
  int push_measurement(const double* z) {
    if (z == nullptr) return invalid();
    return code(solver_.push_measurement(Eigen::Map<const typename Solver::VecY>(z)));
  }
  int set_measurement_bounds(const double* lb, const double* ub) {
    if (lb == nullptr || ub == nullptr) return invalid();
    return code(solver_.set_measurement_bounds(Eigen::Map<const typename Solver::VecY>(lb),
                                               Eigen::Map<const typename Solver::VecY>(ub)));
  }
  int set_arrival_prior(const double* xbar) {
    if (xbar == nullptr) return invalid();
    return code(solver_.set_arrival_prior(Eigen::Map<const typename Solver::VecX>(xbar)));
  }
  // 0: fixed weights (default), 1: filter update (MheArrival).
  int set_arrival_update(int mode) {
    if (mode != 0 && mode != 1) return invalid();
    solver_.set_arrival_update(mode == 0 ? MheArrival::kFixedWeights : MheArrival::kFilter);
    return ok();
  }

  // x_si (NX values, may be null): the newest state estimate in SI units.
  int feedback(double* x_si) {
    const SolverStatus s = this->timed_feedback([&] { return solver_.feedback(); });
    if (x_si != nullptr && usable(s)) Eigen::Map<typename Solver::VecX>{x_si} = solver_.state_si();
    return code(s);
  }

  // Node in [0, window_intervals()], solver units.
  int get_state(int node, double* x) const {
    if (x == nullptr || node < 0 || node > solver_.window_intervals()) return invalid();
    Eigen::Map<typename Solver::VecX>{x} = solver_.x(node);
    return ok();
  }
  int get_state_si(double* x) const {
    if (x == nullptr) return invalid();
    Eigen::Map<typename Solver::VecX>{x} = solver_.state_si();
    return ok();
  }
  int get_parameters_si(double* p) const {
    if (p == nullptr) return invalid();
    Eigen::Map<typename Solver::VecPar>{p} = solver_.parameters_si();
    return ok();
  }
  int window_intervals() const { return solver_.window_intervals(); }
};

}  // namespace nmpc
