// The learning-based cascade of Mehndiratta & Kayacan (spec section 3, Fig. 2),
// one sample at a time, shared by the host simulator and the firmware:
//
//   measurement -> NMHE (state, K_F, K_tau) -> H-NMPC (phi*, theta*, psi*, Fz*)
//   -> allocation (eq. 19, estimated K_F, current tilt) -> Omega*
//   -> L-NMPC (attitude; Omega* as online data) -> Omega+, mu
//   -> rotor command Omega_i = sqrt(Omega*_i^2 + Omega+_i^2), mu
//
// Each solver runs a full real-time iteration (preparation with the freshest
// data, then feedback) every `*_every` samples and is shifted after it. The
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
// The object holds every solver in place (no heap, no exceptions); step() does
// not allocate. Not thread-safe. Units SI.
#pragma once

#include <array>
#include <cstdint>

#include "h_nmpc_model.hpp"
#include "l_nmpc_model.hpp"
#include "nmhe_model.hpp"
#include "nmpc/mhe.hpp"
#include "nmpc/rti.hpp"
#include "nmpc/status.hpp"
#include "tricopter/allocation.hpp"

namespace tricopter {

using State = std::array<double, 12>;  // x y z u v w phi theta psi p q r
using Input = std::array<double, 4>;   // Omega1 Omega2 Omega3 [rad/s], mu [rad]

struct FlightLoopSettings {
  int nmhe_every = 1;    // run each solver every this many samples (>= 1)
  int h_nmpc_every = 1;
  int l_nmpc_every = 1;
  double liftoff_altitude_m = 0.15;
  int liftoff_samples = 3;
  // Actuator limits the combined command is clipped to.
  double rotor_speed_max_rad_s = 1100.0;
  double tilt_max_rad = 0.5236;
};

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
  bool estimator_running = false;     // false while held on the ground
  nmpc::SolverStatus nmhe_status = nmpc::SolverStatus::kSuccess;
  nmpc::SolverStatus h_nmpc_status = nmpc::SolverStatus::kSuccess;
  nmpc::SolverStatus l_nmpc_status = nmpc::SolverStatus::kSuccess;
  int nmhe_qp_iterations = 0, h_nmpc_qp_iterations = 0, l_nmpc_qp_iterations = 0;
  double nmhe_us = 0.0, h_nmpc_us = 0.0, allocation_us = 0.0, l_nmpc_us = 0.0, loop_us = 0.0;
};

class FlightLoop {
 public:
  using HighSolver = nmpc::RtiSolver<nmpc_generated::h_nmpc::Model>;
  using LowSolver = nmpc::RtiSolver<nmpc_generated::l_nmpc::Model>;
  using Estimator = nmpc::MheSolver<nmpc_generated::nmhe::Model>;

  explicit FlightLoop(const FlightLoopSettings& settings = {});
  FlightLoop(const FlightLoop&) = delete;
  FlightLoop& operator=(const FlightLoop&) = delete;

  // Back to the state after construction (vehicle on the ground, at rest).
  void reset();

  // Position set-points [m, F_E, z up] at the H-NMPC's nodes: entry k is due
  // k intervals (k * kIntervalS) from now; entry 0 is the current one.
  using PositionPreview = std::array<std::array<double, 3>, nmpc_generated::h_nmpc::Model::kN + 1>;

  // One control sample.
  const LoopOutput& step(const Measurement& z, const PositionPreview& setpoints_m);

  const LoopOutput& output() const { return out_; }
  const FlightLoopSettings& settings() const { return settings_; }
  const HighSolver& high() const { return high_; }
  const LowSolver& low() const { return low_; }
  const Estimator& estimator() const { return nmhe_; }

 private:
  void estimate(const Measurement& z);
  void run_high(const PositionPreview& setpoints_m);
  void run_low();

  FlightLoopSettings settings_;
  Estimator nmhe_;
  HighSolver high_;
  LowSolver low_;
  LoopOutput out_;
  std::int64_t tick_ = 0;
  bool airborne_ = false;
  int samples_above_ = 0;
};

}  // namespace tricopter
