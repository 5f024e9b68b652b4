// The cascade split at the L-NMPC's input (tricopter/flight_loop.hpp): what the
// flight loop hands its attitude level each sample, and what it gets back, as
// plain data. In one process the loop passes them to its own
// LowLevelController (tricopter/low_level.hpp); in the split deployment
// (firmware/README.md, "Split cascade") the flight computer sends the input to
// the microcontroller over the serial link (firmware/protocol/low_level_messages.hpp)
// and the microcontroller's LowLevelController answers with the output.
// No solver headers here: the serial protocol and the MCU's link code use it.
// Units SI.
#pragma once

#include <array>
#include <cstdint>

#include "nmpc/status.hpp"

namespace tricopter {

// LowLevelInput::flags.
enum LowLevelFlag : std::uint8_t {
  kLowRun = 1u << 0,            // the L-NMPC runs this sample (l_nmpc_every); else nothing happens
  kLowFeedbackFirst = 1u << 1,  // RtiScheme::kFeedbackFirst: feed back on the last preparation, then prepare
  kLowPrepareNext = 1u << 2,    // kFeedbackFirst: it runs next sample, so prepare after the feedback
  kLowReset = 1u << 3,          // the loop was reset: start the controller over before this sample
  kLowInjectFailure = 1u << 4,  // InjectedFault::kLowFailure
  kLowInjectNonFinite = 1u << 5,  // InjectedFault::kLowNonFinite
};

// One sample's L-NMPC stage, exactly what the flight loop uses: the reference
// (the H-NMPC's attitude command, held in the attitude envelope), the online
// data (Omega* from the allocation, the NMHE's moment disturbance), the
// parameters (the NMHE's K_F, K_tau) and the initial state (the estimate's
// attitude and rates).
struct LowLevelInput {
  std::array<double, 3> attitude_rad{};      // phi*, theta*, psi*
  std::array<double, 3> high_share_rad_s{};  // Omega* of rotors 1..3
  double KF = 0.0;                           // [N s^2]
  double Ktau = 0.0;                         // [N m s^2]
  std::array<double, 2> moment_disturbance_Nm{};  // Md_x, Md_y
  std::array<double, 6> attitude_state{};    // phi, theta, psi [rad], p, q, r [rad/s]
  std::uint8_t flags = 0;                    // LowLevelFlag
};

// What the L-NMPC decided for the sample.
struct LowLevelOutput {
  std::array<double, 3> low_share_rad_s{};  // Omega+ of rotors 1..3
  double tilt_rad = 0.0;                    // mu
  nmpc::SolverStatus status = nmpc::SolverStatus::kSuccess;
  int qp_iterations = 0;
  std::uint32_t health = 0;  // kHealthLowFallback, kHealthNonFiniteOutput (tricopter/health.hpp)
};

}  // namespace tricopter
