// The host plant: the tricopter "truth" model (sim/tricopter_dynamics.hpp) integrated
// with SUNDIALS CVODE, with actuator saturation, ground contact and process disturbance;
// plus a seeded Gaussian noise source for measurements.
//
// Step semantics
//   step(input, KF, Ktau, dt) holds the input constant over [t, t + dt] (zero-order hold).
//   The input is first saturated to the physical limits of config/tricopter.yaml
//   (rotor speeds to [rotor_speed_min, rotor_speed_max], tilt to [tilt_min, tilt_max]);
//   applied_input() returns what was applied (PlantOptions::motor_lag_s / servo_lag_s:
//   the actuators' actual state instead). A process disturbance, if given, is held
//   over the step as well. CVODE is re-initialised at every step (the right-hand side is
//   discontinuous at the step boundaries) and stops exactly at t + dt (CVodeSetStopTime).
//   Integrator: CV_ADAMS with the fixed-point nonlinear solver by default (the system is
//   not stiff); CV_BDF with Newton and a dense linear solver is available.
//
// Ground contact model (z up, flat ground plane z = 0; the vehicle is a rigid body whose
// reference point sits at z = 0 when it stands on its landing gear)
//   * Two modes: FLYING and RESTING.
//   * RESTING: the ground holds the whole state: z = 0, u = v = w = 0, p = q = r = 0,
//     x, y and the attitude (phi, theta, psi) frozen. Friction and the landing gear take
//     any horizontal force and any moment (the vehicle neither slides nor tips over).
//     At the start of every step the plant evaluates the model at the resting state with
//     this step's input and disturbance; the vehicle lifts off iff the earth-frame
//     vertical acceleration is strictly positive, i.e. iff the vertical component of the
//     thrust (plus disturbance) exceeds the weight. Otherwise the state is held for the
//     whole step (input and disturbance are constant over it, so the test holds for it).
//     Position-rate components of a ProcessDisturbance do not move a resting vehicle.
//   * FLYING: free flight, integrated by CVODE with a root function g = z and root
//     direction "decreasing" (CVodeRootInit). At a touchdown the integration stops at the
//     crossing, and the impact is perfectly inelastic: z := 0, all linear velocities and
//     body rates := 0, yaw and x, y kept; with PlantOptions::level_on_touchdown (default)
//     the vehicle settles on its gear, phi := theta := 0, otherwise the attitude is kept.
//     The mode becomes RESTING and the lift-off test above is applied at that instant for
//     the remainder of the step (a vehicle that touches down with thrust > weight
//     restarts from rest; CVODE is re-initialised from there).
//   * Chattering guard: after 32 touchdowns within one step the vehicle stays at rest
//     for the remainder of that step.
//   * The vehicle never sinks: a state with z < 0 is never returned. As a fallback for
//     a crossing that CVODE's root finder cannot see (z dipping below 0 and back within
//     one internal step), a step that ends with z < 0 is treated as a touchdown there.
//   * reset(x): z < 0 is clamped to 0. With z = 0 (or clamped) and an earth-frame
//     vertical velocity <= 0 the plant starts RESTING (velocities and rates zeroed, the
//     attitude as given: reset never levels); otherwise FLYING.
//   * Not modelled: bouncing, sliding, tipping over, ground effect, crashes (a vehicle
//     that lands upside down is levelled like any other).
//
// Error handling: step() and reset() never throw. They return a PlantStatus; on any
// failure the state, the mode and the time are left exactly as they were before the call
// and the plant stays usable (the next step re-initialises CVODE). last_error() says
// what went wrong (e.g. the CVODE return flag and its message). The constructor throws
// std::invalid_argument for bad parameters / options and std::runtime_error if a
// SUNDIALS object cannot be created.
#pragma once

#include "sim/tricopter_dynamics.hpp"

#include <array>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <random>
#include <stdexcept>
#include <string>

namespace nmpc::sim {

enum class IntegrationMethod {
  kAdamsFixedPoint,  // CV_ADAMS + SUNNonlinSol_FixedPoint (default; non-stiff system)
  kBdfNewtonDense,   // CV_BDF + Newton + SUNLinSol_Dense (difference-quotient Jacobian)
};

struct PlantOptions {
  // CVODE tolerances. The defaults cost ~30 model evaluations per 10 ms step (CVODE
  // restarts at every step) and keep a 2 s open-loop flight within ~1e-7 of a converged
  // reference (tests/sim/test_plant.cpp); the global error scales about linearly with
  // the tolerance.
  double rtol = 1e-10;  // relative tolerance
  double atol = 1e-10;  // absolute tolerance (all states, SI units)
  IntegrationMethod method = IntegrationMethod::kAdamsFixedPoint;
  long max_internal_steps = 20000;  // CVodeSetMaxNumSteps (per CVode call)
  double max_internal_step = 0.0;   // CVodeSetMaxStep; 0 = no limit
  bool level_on_touchdown = true;   // settle level (phi = theta = 0) at a touchdown
  // First-order actuator lags, time constants [s] (0: the actuator follows the
  // command at once): tau dOmega_i/dt = Omega_cmd_i - Omega_i for the three rotors,
  // tau_servo dmu/dt = mu_cmd - mu for the tilt. Saturation applies to the command.
  // With either > 0 the four actuator states are integrated by CVODE with the rigid
  // body (they start at 0 after reset()), applied_input() is their actual state at
  // the end of the step (what ESC and servo telemetry report), and on the ground
  // they follow their exact exponential; lift-off is tested at step starts with the
  // actual rotor speeds.
  double motor_lag_s = 0.0;
  double servo_lag_s = 0.0;
};

enum class PlantStatus {
  kOk = 0,
  kInvalidArgument,     // non-finite input / parameter / state, dt <= 0, negative K
  kIntegratorFailure,   // a CVODE call returned an error flag
};
const char* to_string(PlantStatus status) noexcept;

// Clamps rotor speeds and tilt to the limits. NaN passes through unchanged (the plant
// rejects non-finite input before it saturates).
Input saturate_input(const Input& input, const TricopterLimits& limits) noexcept;

class Plant {
 public:
  explicit Plant(const TricopterParams& params, const PlantOptions& options = {});
  Plant(const TricopterParams& params, double rtol, double atol);
  ~Plant();
  Plant(const Plant&) = delete;
  Plant& operator=(const Plant&) = delete;
  // Movable; a moved-from Plant may only be destroyed or assigned to.
  Plant(Plant&&) noexcept;
  Plant& operator=(Plant&&) noexcept;

  // Sets the state (see the contact rules above) and the time to 0.
  // kInvalidArgument (nothing changed) if any component is non-finite.
  PlantStatus reset(const State& x0) noexcept;

  // Advances by dt_s with the input held (after saturation). KF, Ktau >= 0, finite.
  PlantStatus step(const Input& input, double KF, double Ktau, double dt_s,
                   const ProcessDisturbance& disturbance = {}) noexcept;
  // Same with the nominal KF0, Ktau0 of the parameters.
  PlantStatus step(const Input& input, double dt_s) noexcept;

  // Each rotor's thrust coefficient relative to the K_F of step() (a rotor losing
  // thrust); TricopterParams::rotor_KF_factor. Finite, >= 0; takes effect at the
  // next step; reset() keeps it.
  PlantStatus set_rotor_KF_factors(const std::array<double, 3>& factors) noexcept;

  // Changes the CVODE tolerances (both > 0); takes effect at the next step.
  PlantStatus set_tolerances(double rtol, double atol) noexcept;

  const State& state() const noexcept;
  bool on_ground() const noexcept;            // RESTING mode
  double time() const noexcept;               // s since the last reset
  const Input& applied_input() const noexcept;  // saturated input (or actuator state) after the last good step
  bool input_was_saturated() const noexcept;  // did saturation change it?
  long touchdown_count() const noexcept;      // touchdowns since the last reset
  long rhs_evaluations() const noexcept;      // model evaluations since construction
  const std::string& last_error() const noexcept;  // empty after a good call
  const TricopterParams& params() const noexcept;
  const PlantOptions& options() const noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Seeded Gaussian noise: std::mt19937_64 and a standard normal distribution. The same
// seed gives the same sequence (on the same standard library). Every channel draws one
// sample whatever its sigma, so the sequence does not depend on the sigmas.
class GaussianNoise {
 public:
  explicit GaussianNoise(std::uint64_t seed) : rng_(seed) {}

  void reseed(std::uint64_t seed) {
    rng_.seed(seed);
    normal_.reset();  // drop the cached second sample of the pair
  }

  // One sample of N(0, sigma^2). sigma >= 0.
  double sample(double sigma) { return sigma * normal_(rng_); }

  // v[i] += N(0, sigma[i]^2). Throws std::invalid_argument for a negative or non-finite
  // sigma (before it changes anything).
  template <std::size_t N>
  void add(std::array<double, N>& v, const std::array<double, N>& sigma) {
    for (double s : sigma) {
      if (!(s >= 0.0) || s == std::numeric_limits<double>::infinity())
        throw std::invalid_argument("GaussianNoise: sigma must be finite and >= 0");
    }
    for (std::size_t i = 0; i < N; ++i) v[i] += sigma[i] * normal_(rng_);
  }

  template <std::size_t N>
  std::array<double, N> sample(const std::array<double, N>& sigma) {
    std::array<double, N> v{};
    add(v, sigma);
    return v;
  }

 private:
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
};

}  // namespace nmpc::sim
