// The learning-based cascade of Mehndiratta & Kayacan (spec section 3, Fig. 2),
// one sample at a time, shared by the host simulator and the firmware:
//
//   measurement -> NMHE (state, K_F, K_tau) -> H-NMPC (phi*, theta*, psi*, Fz*)
//   -> allocation (eq. 19, estimated K_F, current tilt) -> Omega*
//   -> L-NMPC (attitude; Omega* as online data) -> Omega+, mu
//   -> rotor command Omega_i = sqrt(Omega*_i^2 + Omega+_i^2), mu
//
// Each solver runs a real-time iteration every `*_every` samples and is shifted
// after it. Two schemes (FlightLoopSettings::rti_scheme):
//   kPrepareThenFeedback: on a measurement, each solver is prepared with the
//     freshest data, then fed back; the command leaves after all of it.
//   kFeedbackFirst: the RTI as it runs on a vehicle. feedback() takes the
//     measurement through the three feedback phases (NMHE -> H-NMPC ->
//     allocation -> L-NMPC) to the command; prepare(), called after the
//     command has left, shifts and prepares all three for the next sample in
//     the slack of the period, with this sample's data (so the L-NMPC's
//     reference and the allocation's share it was prepared with are one sample
//     old at the next feedback).
// step() is feedback() then prepare() for callers that need no split. The
// H-NMPC's stage references preview the position set-points over its horizon;
// the L-NMPC tracks the H-NMPC's attitude command on all of its stages.
//
// Start-up on the ground: a vehicle resting on the ground produces samples the
// NMHE's free-flight model cannot explain (thrust without acceleration), which
// would drive K_F to its bound. Until the measured altitude has been above
// `liftoff_altitude_m` for `liftoff_samples` samples in a row (several sigma of
// the altitude noise, so noise alone does not trigger it), the estimate is the
// measurement itself, K_F and K_tau stay at the NMHE's prior, and the NMHE is
// not run; at lift-off its window is started from the current measurement.
//
// A missing measurement (nullptr, a non-finite value, or one the NMHE refuses)
// is bridged, not frozen over: the estimate is predicted one sample with the
// NMHE's model and the last command, and the controllers fly on the
// prediction. The next valid measurement after a gap restarts the NMHE window
// from that measurement with the last K_F, K_tau estimates as its prior (the
// window's fixed sample grid cannot hold the gap).
//
// The supervisor (tricopter/supervisor.hpp, tricopter/health.hpp) sits in the
// loop: set-points are made finite, fenced and shaped before the H-NMPC sees
// them; a measurement whose innovation against the one-sample prediction is
// beyond the gate is refused as an outlier (predicted over), and a run of
// refusals restarts the NMHE from the measurement and the prior; a solver
// that fails (no usable status, a non-finite output, a QP that did not
// converge) flies its shifted previous plan, and after
// `safe_mode_after_failures` failing samples the safe mode levels, holds the
// last good position, then descends and idles on the ground (FlightMode). Each
// sample's decisions are in LoopOutput::mode and ::health.
//
// The estimator is a template parameter (BasicFlightLoop<EstimatorModel>): a
// generated estimator with the NMHE's states (config/nmhe.yaml, same names,
// scales and interval) and any sensors that measure states themselves
// (Model::kTerminalOutputState), since the Measurement is the full state; the
// loop gives it the measured values of the states it senses and the applied
// input. FlightLoop is the shipped NMHE's (every state measured);
// ReducedSensorsFlightLoop the estimator of config/nmhe_reduced_sensors.yaml
// (position, attitude, rates: the velocities only through the model). Both
// are compiled in src/ (flight_loop.cpp, flight_loop_reduced_sensors.cpp:
// a program that uses FlightLoop only links no second loop).
// The controllers are template parameters too (HighModel, LowModel: the
// shipped H-NMPC and L-NMPC, or a variant of the same problems, the same
// names and sizes): FloatControllersFlightLoop flies the float ones
// (config/CMakeLists.txt: h_nmpc_float, l_nmpc_float, `scalar: float`) with
// the NMHE (double); the loop's own data stay double and are rounded to the
// controllers' scalar where they enter them (flight_loop_float.cpp).
//
// The object holds every solver in place (no heap, no exceptions); feedback(),
// prepare() and step() do not allocate. Not thread-safe. Units SI.
#pragma once

#include <array>
#include <cstdint>

#include "h_nmpc_float_model.hpp"
#include "h_nmpc_model.hpp"
#include "l_nmpc_float_model.hpp"
#include "l_nmpc_model.hpp"
#include "nmhe_model.hpp"
#include "nmhe_reduced_sensors_model.hpp"
#include "nmpc/mhe.hpp"
#include "nmpc/rti.hpp"
#include "nmpc/status.hpp"
#include "tricopter/allocation.hpp"
#include "tricopter/health.hpp"
#include "tricopter/low_level.hpp"
#include "tricopter/rti_scheme.hpp"
#include "tricopter/supervisor.hpp"

namespace tricopter {

using State = std::array<double, 12>;  // x y z u v w phi theta psi p q r
using Input = std::array<double, 4>;   // Omega1 Omega2 Omega3 [rad/s], mu [rad]
// What no model term explains, as the NMHE estimates it: a force along x_E and
// y_E [N] (wind) and a moment about x_B and y_B [N m] (a weak rotor).
using Disturbance = std::array<double, 4>;  // Fd_x Fd_y [N], Md_x Md_y [N m]

struct FlightLoopSettings {
  RtiScheme rti_scheme = RtiScheme::kPrepareThenFeedback;
  int nmhe_every = 1;    // run each solver every this many samples (>= 1)
  int h_nmpc_every = 1;
  int l_nmpc_every = 1;
  double liftoff_altitude_m = 0.15;
  int liftoff_samples = 3;
  // Actuator limits the combined command is clipped to.
  double rotor_speed_max_rad_s = kRotorSpeedMaxRadS;
  double tilt_max_rad = kTiltMaxRad;
  // Vehicle mass [kg]: the safe mode's altitude hold when the H-NMPC is down.
  double mass_kg = 1.412;
  // The NMHE's prior of K_F and K_tau at lift-off, relative to the generated
  // one (config/nmhe.yaml).
  double KF_prior_factor = 1.0;
  double Ktau_prior_factor = 1.0;
  SupervisorSettings supervisor;
};

// nullptr if the settings are usable, else what is wrong (the first problem).
const char* validate(const FlightLoopSettings& settings);

// Failure injection (as PX4's `failure` command in SITL): makes a part of the
// cascade misbehave for a number of samples so that tests and scenarios can
// show the supervisor's answer. Not used in normal flight.
enum class InjectedFault : int {
  kHighFailure = 0,   // the H-NMPC's result is treated as a QP failure
  kLowFailure,        // the L-NMPC's
  kEstimatorFailure,  // the NMHE's
  kHighNonFinite,     // the H-NMPC returns success with a NaN command
  kLowNonFinite,      // the L-NMPC returns success with a NaN command
  kEstimateOffset,    // the NMHE's position estimate is off by `magnitude` [m] in x
};
inline constexpr int kInjectedFaultCount = 6;

// Who set the set-points: the mission's are supervised (fenced, shaped); a
// failsafe's own (the firmware's link-loss descent, which ends below the
// minimum altitude, on the ground) are flown as they are.
enum class SetpointOrigin { kMission, kFailsafe };

// What one sample measured: the full state and the input applied over the
// previous sample (spec: z = [x; u]).
struct Measurement {
  State state{};
  Input applied_input{};
};

// Everything step() decided and how long it took.
struct LoopOutput {
  Input command{};                    // to the rotors and the tilt servo
  std::array<double, 4> high_command{};  // H-NMPC: phi*, theta*, psi* [rad], Fz* [N]
  RotorSpeeds high_share{};           // Omega* from the allocation
  RotorSpeeds low_share{};            // Omega+ from the L-NMPC
  double low_tilt_rad = 0.0;          // mu from the L-NMPC
  State state_estimate{};
  double KF_estimate = 0.0;           // [N s^2]
  double Ktau_estimate = 0.0;         // [N m s^2]
  Disturbance disturbance_estimate{};  // to the H-NMPC (force) and the L-NMPC (moment)
  bool estimator_running = false;     // false while held on the ground
  bool measurement_missing = false;   // this sample's estimate is a prediction
  bool estimator_restarted = false;   // the NMHE window restarted this sample (after a gap)
  FlightMode mode = FlightMode::kOnGround;
  std::uint32_t health = 0;           // HealthBit flags of this sample (tricopter/health.hpp)
  std::array<double, 3> setpoint_m{}; // the supervised set-point the H-NMPC tracks now [m]
  double innovation = 0.0;            // averaged normalised innovation (chi^2 per measured state)
  nmpc::SolverStatus nmhe_status = nmpc::SolverStatus::kSuccess;
  nmpc::SolverStatus h_nmpc_status = nmpc::SolverStatus::kSuccess;
  nmpc::SolverStatus l_nmpc_status = nmpc::SolverStatus::kSuccess;
  int nmhe_qp_iterations = 0, h_nmpc_qp_iterations = 0, l_nmpc_qp_iterations = 0;
  // Times [us]: each solver's work this sample (both phases), the measurement
  // -> command part (feedback()), the prepare() part, and all of it.
  double nmhe_us = 0.0, h_nmpc_us = 0.0, allocation_us = 0.0, l_nmpc_us = 0.0;
  double feedback_us = 0.0, prepare_us = 0.0, loop_us = 0.0;
};

template <class EstimatorModel, class HighModel = nmpc_generated::h_nmpc::Model,
          class LowModel = nmpc_generated::l_nmpc::Model>
class BasicFlightLoop {
 public:
  using HighSolver = nmpc::RtiSolver<HighModel>;
  using LowLevel = LowLevelController<LowModel>;
  using LowSolver = typename LowLevel::Solver;
  using Estimator = nmpc::MheSolver<EstimatorModel>;

  // Invalid settings (validate()) leave the loop refusing: every sample then
  // commands idle with status kInvalidInput; settings_error() says why.
  explicit BasicFlightLoop(const FlightLoopSettings& settings = {});
  BasicFlightLoop(const BasicFlightLoop&) = delete;
  BasicFlightLoop& operator=(const BasicFlightLoop&) = delete;

  // Back to the state after construction (vehicle on the ground, at rest).
  void reset();

  // Position set-points [m, F_E, z up] at the H-NMPC's nodes: entry k is due
  // k intervals (k * kIntervalS) from now; entry 0 is the current one.
  using HModel = HighModel;
  using PositionPreview = std::array<std::array<double, 3>, HModel::kN + 1>;

  // The measurement -> command part of one sample; z == nullptr: none arrived
  // in time. The command is output().command afterwards.
  const LoopOutput& feedback(const Measurement* z, const PositionPreview& setpoints_m,
                             SetpointOrigin origin = SetpointOrigin::kMission);
  // Shifts and prepares for the next sample (kFeedbackFirst; nothing to do in
  // kPrepareThenFeedback). Call once after each feedback(), after the command
  // has been sent.
  void prepare();
  // Samples that went by without feedback() (a missed deadline; `samples` >= 0):
  // the estimate is predicted over them with the command the actuators held,
  // the NMHE window restarts at the next measurement, the rates keep their phase.
  void skip(int samples);
  // One whole control sample: feedback(), then prepare().
  const LoopOutput& step(const Measurement* z, const PositionPreview& setpoints_m);
  const LoopOutput& step(const Measurement& z, const PositionPreview& setpoints_m) { return step(&z, setpoints_m); }

  // The split at the L-NMPC's input, for a deployment that runs the L-NMPC on
  // another processor (firmware/README.md, "Split cascade"). feedback() is
  // feedback_to_low_level(), this loop's own LowLevelController on the input it
  // returns, then the rest of the sample; a split caller instead sends the
  // input, has the remote LowLevelController (the same class) answer, and
  // completes the sample with feedback_from_low_level(). prepare() then
  // prepares the NMHE and the H-NMPC (the remote side prepares its L-NMPC
  // itself after answering).
  // nullptr: no L-NMPC this sample (landed by the safe mode, or refusing
  // settings): the sample is complete, output() is final.
  const LowLevelInput* feedback_to_low_level(const Measurement* z, const PositionPreview& setpoints_m,
                                             SetpointOrigin origin = SetpointOrigin::kMission);
  // Completes the sample with the remote L-NMPC's answer to the input
  // feedback_to_low_level() returned. low == nullptr: no answer (the link is
  // lost): this loop's own L-NMPC flies the sample (from a fresh start the
  // first time) and the sample is flagged kHealthLowLinkLost, a failing sample
  // for the supervisor (safe mode after safe_mode_after_failures of them).
  const LoopOutput& feedback_from_low_level(const LowLevelOutput* low);

  // See InjectedFault; `samples` >= 0 from the next feedback() on.
  void inject(InjectedFault fault, int samples, double magnitude = 0.0);

  const LoopOutput& output() const { return out_; }
  const char* settings_error() const { return settings_error_; }
  const FlightLoopSettings& settings() const { return settings_; }
  const HighSolver& high() const { return high_; }
  const LowSolver& low() const { return low_.solver(); }
  const Estimator& estimator() const { return nmhe_; }

 private:
  bool feedback_first() const { return settings_.rti_scheme == RtiScheme::kFeedbackFirst; }
  bool runs(int every, std::int64_t tick) const { return tick % every == 0; }
  void estimate(const Measurement* z);
  void predict_estimate();
  State predicted_estimate() const;
  double prior_KF() const;
  double prior_Ktau() const;
  nmpc::SolverStatus restart_estimator(const Measurement& z);
  void forget_estimates();  // K_F, K_tau and the disturbances back to the prior
  nmpc::SolverStatus prepare_high(int ahead);
  void feedback_high();
  void make_low_level_input();
  const LoopOutput& complete_feedback(const LowLevelOutput& low);
  void supervise_setpoints(SetpointOrigin origin);
  void update_mode();
  std::array<double, 4> safe_hold_command() const;
  bool injected(InjectedFault f) const { return injected_[static_cast<int>(f)] > 0; }

  static_assert(HModel::kN == LowModel::kN, "one plan length for both levels");

  FlightLoopSettings settings_;
  const char* settings_error_ = nullptr;
  Estimator nmhe_;
  HighSolver high_;
  LowLevel low_;
  LowLevelInput low_in_{};          // this sample's input to the L-NMPC
  bool low_local_ = false;          // this loop's own L-NMPC fed back this sample (prepare() prepares it)
  bool low_stale_ = false;          // ... it flew a sample while the remote one was down: reset before reuse
  bool low_reset_pending_ = false;  // reset() since the last input: the remote L-NMPC starts over too
  std::uint64_t feedback_t0_ns_ = 0, low_t0_ns_ = 0;
  LoopOutput out_;
  PositionPreview setpoints_m_{};  // the latest set-points (prepare() uses them)
  std::int64_t tick_ = 0;           // samples fed back so far
  bool airborne_ = false;
  bool estimator_gap_ = false;      // measurements were missing since the last NMHE sample
  bool high_ran_ = false, low_ran_ = false;  // this sample: fed back, awaiting the shift
  int samples_above_ = 0;
  // Supervisor state.
  SetpointSupervisor setpoint_supervisor_;
  InnovationMonitor innovation_;
  StoredPlan<HModel::kN> high_plan_;
  bool have_measurement_ = false;  // a valid one since reset()
  bool gate_ready_ = false;        // the last sample was an accepted NMHE sample
  int consecutive_outliers_ = 0, at_bound_samples_ = 0;
  int failing_samples_ = 0, healthy_samples_ = 0;
  FlightMode mode_ = FlightMode::kOnGround;
  bool landed_ = false;           // by the safe mode: idle until reset()
  double safe_elapsed_s_ = 0.0;
  std::array<double, 3> last_good_position_m_{}, safe_hold_m_{};
  double safe_psi_rad_ = 0.0, safe_thrust_N_ = 0.0;
  std::array<int, kInjectedFaultCount> injected_{};
  double injected_offset_m_ = 0.0;
};

using FlightLoop = BasicFlightLoop<nmpc_generated::nmhe::Model>;
using ReducedSensorsFlightLoop = BasicFlightLoop<nmpc_generated::nmhe_reduced_sensors::Model>;
extern template class BasicFlightLoop<nmpc_generated::nmhe::Model>;
extern template class BasicFlightLoop<nmpc_generated::nmhe_reduced_sensors::Model>;
using FloatControllersFlightLoop =
    BasicFlightLoop<nmpc_generated::nmhe::Model, nmpc_generated::h_nmpc_float::Model, nmpc_generated::l_nmpc_float::Model>;
extern template class BasicFlightLoop<nmpc_generated::nmhe::Model, nmpc_generated::h_nmpc_float::Model,
                                      nmpc_generated::l_nmpc_float::Model>;

}  // namespace tricopter
