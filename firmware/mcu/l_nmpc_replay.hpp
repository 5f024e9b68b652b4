// The L-NMPC's part of one flight-loop sample, replayed from recorded inputs:
// the same solver calls, in the same order, as the flight loop
// (src/flight_loop_impl.hpp: prepare_low(), feedback_low(), settle_trajectory).
// Shared by the Cortex-M7 image (replay_image.cpp, data compiled in) and the
// host's reference (host_replay.cpp, data read from the CSV), so that both
// compute the same thing from the same numbers.
//
// A row is one sample's inputs in the solver's units, concatenated:
//   p (NP), online data (NOD), stage reference (NY, every stage),
//   terminal reference (NYN), x0 (NX)
// as tricopter-sim --record-l-nmpc writes them (RtiSolver getters after the
// loop's feedback()). Header-only, no allocation.
#pragma once

#include "tricopter/settle_trajectory.hpp"

#include <Eigen/Core>

namespace mcu {

template <class Solver>
constexpr int replay_row_width() {
  return Solver::NP + Solver::NOD + Solver::NY + Solver::NYN + Solver::NX;
}

// Where a sample's time went; lap(k) is called at the end of each phase:
// 0 before anything, 1 after setting the data and preparation(), 2 after
// feedback(x0) and reading u0, 3 after settle_trajectory (the shift).
struct NoLaps {
  void operator()(int) const {}
};

// One sample: set p, online data and references, preparation(), feedback(x0),
// u0 = u(0), then shift (or start over from x0 after a failure), as the loop
// does with its L-NMPC every sample. Returns the sample's status.
template <class Solver, class Laps = NoLaps>
nmpc::SolverStatus replay_sample(Solver& solver, const typename Solver::Scalar* row, typename Solver::VecU& u0,
                                 Laps&& lap = Laps{}) {
  const typename Solver::VecP p = Eigen::Map<const typename Solver::VecP>(row);
  row += Solver::NP;
  const typename Solver::VecOd od = Eigen::Map<const typename Solver::VecOd>(row);
  row += Solver::NOD;
  const typename Solver::VecY y = Eigen::Map<const typename Solver::VecY>(row);
  row += Solver::NY;
  const typename Solver::VecYN yN = Eigen::Map<const typename Solver::VecYN>(row);
  row += Solver::NYN;
  const typename Solver::VecX x0 = Eigen::Map<const typename Solver::VecX>(row);
  lap(0);
  nmpc::SolverStatus st = solver.set_parameters(p);
  if (st == nmpc::SolverStatus::kSuccess) st = solver.set_online_data(od);
  if (st == nmpc::SolverStatus::kSuccess) st = solver.set_reference(y);
  if (st == nmpc::SolverStatus::kSuccess) st = solver.set_terminal_reference(yN);
  if (st == nmpc::SolverStatus::kSuccess) st = solver.preparation();
  lap(1);
  if (st == nmpc::SolverStatus::kSuccess) st = solver.feedback(x0);
  u0 = solver.u(0);
  lap(2);
  tricopter::settle_trajectory(solver, st, x0, true);
  lap(3);
  return st;
}

}  // namespace mcu
