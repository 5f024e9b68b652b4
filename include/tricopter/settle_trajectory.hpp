// What the flight loop does with a controller's trajectory after a feedback,
// shared by the flight loop (src/flight_loop_impl.hpp) and the Cortex-M7
// replay image (firmware/mcu/), which must call the solver exactly as the
// loop does. Header-only, no allocation; Solver is an nmpc::RtiSolver.
#pragma once

#include "nmpc/status.hpp"

namespace tricopter {

// A failure after which the solver's trajectory is still a sensible guess
// (the previous plan, or a feasible iterate): shift it; otherwise start over.
inline bool trajectory_kept(nmpc::SolverStatus st) {
  return st == nmpc::SolverStatus::kSuccess || st == nmpc::SolverStatus::kQpMaxIterations ||
         st == nmpc::SolverStatus::kQpFailure;
}

// After a feedback with status st from state x0: a trajectory that is still a
// guess is shifted to the next sample (here when shift_now, else by the
// caller before its next preparation, as feeding back first does); one that
// is not starts over from x0. An x0 the solver refuses as a guess (not
// finite) leaves the failed trajectory in place: then it starts over from the
// config's defaults (the references and data are set again before every
// preparation).
template <class Solver>
void settle_trajectory(Solver& solver, nmpc::SolverStatus st, const typename Solver::VecX& x0, bool shift_now) {
  if (!trajectory_kept(st)) {
    if (solver.initialize_state(x0) != nmpc::SolverStatus::kSuccess) solver.reset();
  } else if (shift_now) {
    solver.shift();
  }
}

}  // namespace tricopter
