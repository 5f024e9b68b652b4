// The cascade's attitude level (spec section 3): the L-NMPC, its fallback plan
// and the order of its solver calls, as the flight loop runs it each sample
// (tricopter/flight_loop.hpp). The loop runs it in-process; the split
// deployment runs the same class on the microcontroller (firmware/mcu/
// link_image.cpp) on a LowLevelInput that came over the serial link, so that
// the two are one code path. Header-only (a template on the L-NMPC's generated
// model), no heap, no exceptions; not thread-safe. Units SI.
//
// Per sample: feedback(in) -> the output (Omega+, mu), then, after the command
// has left, prepare(in) with the same input (shift, and under kFeedbackFirst
// the preparation for the next sample). Also here: the offset-free input
// reference both controllers' stage costs use.
#pragma once

#include <array>
#include <cmath>
#include <initializer_list>

#include "nmpc/rti.hpp"
#include "nmpc/steady_state.hpp"
#include "tricopter/health.hpp"
#include "tricopter/low_level_data.hpp"
#include "tricopter/settle_trajectory.hpp"

namespace tricopter {
namespace detail {

// The first failure of a chain of calls (setters, then the solver); every
// call of the list has run, so each setter's rejection is in its status.
inline nmpc::SolverStatus first_failure(std::initializer_list<nmpc::SolverStatus> statuses) {
  for (nmpc::SolverStatus st : statuses) {
    if (st != nmpc::SolverStatus::kSuccess) return st;
  }
  return nmpc::SolverStatus::kSuccess;
}

template <class V>
bool all_finite(const V& v) {
  for (double x : v) {
    if (!std::isfinite(x)) return false;
  }
  return true;
}

// The stage cost's input reference, offset-free (nmpc/steady_state.hpp): the
// nominal one (config/) moved by what the disturbance changes in the input that
// holds `x_rest` at rest, u_ref + u_ss(od) - u_ss(od_undisturbed). The rows that
// must vanish are the velocity (H-NMPC) or rate (L-NMPC) derivatives, states 3-5
// of both. Without it the H-NMPC flew a steady 1 N wind 0.18 m downwind and the
// L-NMPC held a weak rotor's roll 0.07 rad short of its command.
// The arguments in the controller's scalar (a float controller's are
// widened), the result double.
template <class Model, class X, class P, class Od>
typename nmpc::ModelTypes<Model, double>::VecU offset_free_input_reference(const X& x_rest_s, const P& p_s,
                                                                           const Od& od_s, const Od& od_undisturbed_s,
                                                                           const std::array<bool, Model::kNu>& free) {
  using Types = nmpc::ModelTypes<Model, double>;
  const typename Types::VecX x_rest = x_rest_s.template cast<double>();
  const typename Types::VecP p = p_s.template cast<double>();
  const typename Types::VecOd od = od_s.template cast<double>(), od_undisturbed = od_undisturbed_s.template cast<double>();
  using Target = nmpc::SteadyStateTarget<Model, 3>;
  typename Target::VecU nominal, weight;
  for (int i = 0; i < Model::kNu; ++i) {
    nominal(i) = Model::kStageReference[Model::kNx + i];
    weight(i) = Model::kStageWeight[Model::kNx + i];
  }
  const Target target({3, 4, 5}, free, weight);
  typename Target::VecU with, without;
  target.solve(x_rest, nominal, p, od, with);
  target.solve(x_rest, nominal, p, od_undisturbed, without);
  const typename Target::VecU u_ref = nominal + (with - without);
  // An iterate that left the finite numbers: the nominal reference.
  return u_ref.allFinite() ? u_ref : nominal;
}

}  // namespace detail

// A controller's last usable plan (N controls of 4) and how many samples old it is.
template <int N>
struct StoredPlan {
  std::array<std::array<double, 4>, N> u{};
  int age = 0;
  bool valid = false;

  // The solver's plan after a successful feedback (an nmpc::RtiSolver).
  template <class Solver>
  void keep(const Solver& solver) {
    for (int k = 0; k < N; ++k) {
      for (int i = 0; i < 4; ++i) u[k][i] = solver.u(k)(i);
    }
    age = 0;
    valid = true;
  }
  // A sample without one: the plan one sample older, shifted to now; nullptr
  // when none is left.
  const std::array<double, 4>* shifted() {
    ++age;
    return valid && age < N ? &u[age] : nullptr;
  }
};

template <class LowModel>
class LowLevelController {
 public:
  using Solver = nmpc::RtiSolver<LowModel>;
  using LModel = LowModel;
  static_assert(LowModel::kNx == 6 && LowModel::kNu == 4 && LowModel::kNp == 2 && LowModel::kNod == 5,
                "the L-NMPC: attitude and rates; Omega+ (3), mu; K_F, K_tau; Omega* (3), Md_x, Md_y");
  static_assert(LowModel::kNy == LowModel::kNx + LowModel::kNu,
                "the stage outputs are the states, then the controls");

  LowLevelController() = default;
  LowLevelController(const LowLevelController&) = delete;
  LowLevelController& operator=(const LowLevelController&) = delete;

  void reset() {
    solver_.reset();
    plan_ = {};
    ran_ = false;
    last_status_ = nmpc::SolverStatus::kSuccess;
  }

  // The feedback phase of one sample (in.flags & kLowRun; the caller skips it
  // otherwise): under kFeedbackFirst on the last preparation (or this input's
  // if there is none), else prepared now; a failure flies the stored plan
  // shifted to now, and with none left the high level's share alone (Omega+ =
  // 0, mu = 0).
  LowLevelOutput feedback(const LowLevelInput& in) {
    const bool feedback_first = (in.flags & kLowFeedbackFirst) != 0;
    const typename Solver::VecX x0 =
        Eigen::Map<const Eigen::Matrix<double, 6, 1>>(in.attitude_state.data()).template cast<typename Solver::Scalar>();
    nmpc::SolverStatus st = feedback_first && solver_.prepared() ? nmpc::SolverStatus::kSuccess : prepare_solver(in);
    if (st == nmpc::SolverStatus::kSuccess) st = solver_.feedback(x0);
    if (in.flags & kLowInjectFailure) st = nmpc::SolverStatus::kQpFailure;
    std::array<double, 4> u0{};
    for (int i = 0; i < 4; ++i) u0[i] = solver_.u(0)(i);
    LowLevelOutput out;
    if (nmpc::usable(st) && (in.flags & kLowInjectNonFinite)) u0[1] = std::nan("");
    if (nmpc::usable(st) && !detail::all_finite(u0)) {
      out.health |= kHealthNonFiniteOutput;
      st = nmpc::SolverStatus::kNumericalError;
    }
    out.status = st;
    out.qp_iterations = solver_.qp_iterations();
    if (st == nmpc::SolverStatus::kSuccess) {
      plan_.keep(solver_);
    } else {
      out.health |= kHealthLowFallback;
      const std::array<double, 4>* planned = plan_.shifted();
      // No plan left: the high level's share alone, no differential thrust.
      u0 = planned != nullptr ? *planned : std::array<double, 4>{0.0, 0.0, 0.0, 0.0};
    }
    for (int i = 0; i < 3; ++i) out.low_share_rad_s[i] = u0[i];
    out.tilt_rad = u0[3];
    settle_trajectory(solver_, st, x0, !feedback_first);
    ran_ = true;
    last_status_ = st;
    return out;
  }

  // After the command has left (kFeedbackFirst only; nothing to do otherwise):
  // shifts the trajectory fed back this sample and, with kLowPrepareNext,
  // prepares for the next sample with this sample's input.
  void prepare(const LowLevelInput& in) {
    if (!(in.flags & kLowFeedbackFirst)) return;
    if (ran_ && trajectory_kept(last_status_)) solver_.shift();
    ran_ = false;
    if (in.flags & kLowPrepareNext) (void)prepare_solver(in);
  }

  const Solver& solver() const { return solver_; }

 private:
  // References: the H-NMPC's attitude command on every stage (spec section 3).
  // Its planned attitude stage by stage decays over the horizon as the H-NMPC
  // expects the vehicle to respond at once; the L-NMPC then rolled to a third
  // of the command and the position steps took 40 % longer (y RMSE 0.250 vs
  // 0.186 m on the square scenario).
  nmpc::SolverStatus prepare_solver(const LowLevelInput& in) {
    const typename Solver::VecP p(in.KF, in.Ktau);
    typename Solver::VecOd od;
    od << in.high_share_rad_s[0], in.high_share_rad_s[1], in.high_share_rad_s[2], in.moment_disturbance_Nm[0],
        in.moment_disturbance_Nm[1];
    typename Solver::VecY y;
    for (int i = 0; i < LowModel::kNy; ++i) y(i) = LowModel::kStageReference[i];
    for (int i = 0; i < 3; ++i) y(i) = in.attitude_rad[i];
    {
      typename Solver::VecOd od_undisturbed = od;
      od_undisturbed.template tail<2>().setZero();
      typename Solver::VecX x_rest = Solver::VecX::Zero();
      for (int i = 0; i < 3; ++i) x_rest(i) = in.attitude_rad[i];
      y.template tail<LowModel::kNu>() =
          detail::offset_free_input_reference<LowModel>(x_rest, p, od, od_undisturbed, {true, true, true, true})
              .template cast<typename Solver::Scalar>();
    }
    typename Solver::VecYN yN = Solver::VecYN::Zero();
    for (int i = 0; i < 3; ++i) yN(i) = in.attitude_rad[i];
    const nmpc::SolverStatus st = detail::first_failure({solver_.set_parameters(p), solver_.set_online_data(od),
                                                          solver_.set_reference(y), solver_.set_terminal_reference(yN)});
    return st == nmpc::SolverStatus::kSuccess ? solver_.preparation() : st;
  }

  Solver solver_;
  StoredPlan<LowModel::kN> plan_;
  bool ran_ = false;  // fed back this sample, awaiting the shift
  nmpc::SolverStatus last_status_ = nmpc::SolverStatus::kSuccess;
};

}  // namespace tricopter
