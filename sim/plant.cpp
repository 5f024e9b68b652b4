#include "sim/plant.hpp"

#include <cvode/cvode.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>
#include <sunnonlinsol/sunnonlinsol_fixedpoint.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <utility>

namespace nmpc::sim {

namespace {

bool all_finite(const double* v, std::size_t n) noexcept {
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(v[i])) return false;
  }
  return true;
}

bool disturbance_finite(const ProcessDisturbance& d) noexcept {
  return all_finite(d.force_B.data(), 3) && all_finite(d.moment_B.data(), 3) &&
         all_finite(d.force_E.data(), 3) && all_finite(d.xdot.data(), d.xdot.size());
}

// Earth-frame vertical velocity R_EB[2,:] [u v w].
double vertical_velocity(const State& x) noexcept {
  const double sth = std::sin(x[kTheta]), cth = std::cos(x[kTheta]);
  const double sph = std::sin(x[kPhi]), cph = std::cos(x[kPhi]);
  return -sth * x[kU] + sph * cth * x[kV] + cph * cth * x[kW];
}

// The resting state derived from x: on the ground, no motion, yaw kept, roll and pitch
// kept or levelled.
State rest_state(const State& x, bool level) noexcept {
  State r = x;
  if (level) r[kPhi] = r[kTheta] = 0.0;
  r[kZ] = 0.0;
  r[kU] = r[kV] = r[kW] = 0.0;
  r[kP] = r[kQ] = r[kR] = 0.0;
  return r;
}

std::string flag_message(const char* call, long flag) {
  char* name = CVodeGetReturnFlagName(flag);  // malloc'd by SUNDIALS
  std::string msg = std::string(call) + " returned " + std::to_string(flag);
  if (name != nullptr) {
    msg += " (";
    msg += name;
    msg += ")";
    std::free(name);
  }
  return msg;
}

}  // namespace

const char* to_string(PlantStatus status) noexcept {
  switch (status) {
    case PlantStatus::kOk: return "ok";
    case PlantStatus::kInvalidArgument: return "invalid argument";
    case PlantStatus::kIntegratorFailure: return "integrator failure";
  }
  return "unknown";
}

Input saturate_input(const Input& input, const TricopterLimits& lim) noexcept {
  Input u = input;
  for (int i = kOmega1; i <= kOmega3; ++i) {
    if (u[i] < lim.rotor_speed_min) u[i] = lim.rotor_speed_min;
    if (u[i] > lim.rotor_speed_max) u[i] = lim.rotor_speed_max;
  }
  if (u[kMu] < lim.tilt_min) u[kMu] = lim.tilt_min;
  if (u[kMu] > lim.tilt_max) u[kMu] = lim.tilt_max;
  return u;
}

// ---------------------------------------------------------------------------------------
// Impl: owns every SUNDIALS object (RAII); its address is CVODE's user data, stable
// across moves of the Plant.
struct Plant::Impl {
  TricopterParams params;
  PlantOptions options;

  // CVODE's state: the 12 rigid-body states, plus the 4 actuator states when a lag
  // is modelled (the first-order lags are part of the ODE: the rotor speeds and the
  // tilt the forces act with change continuously within a step).
  int n = kNumStates;
  std::array<double, kNumInputs> lag_s{};  // per actuator channel; 0: follows the command
  SUNContext ctx = nullptr;
  void* cvode = nullptr;
  N_Vector y = nullptr;
  SUNMatrix A = nullptr;
  SUNLinearSolver LS = nullptr;
  SUNNonlinearSolver NLS = nullptr;

  State x{};
  bool resting = true;
  double t = 0.0;
  long touchdowns = 0;
  long nrhs = 0;
  Input applied{};
  Input actuator{};  // the actuators' actual state (== the command without a lag)
  bool saturated = false;
  std::string error;
  std::string cvode_message;  // last message of CVODE's error handler

  // Right-hand-side data of the current step.
  Input u_rhs{};
  double KF = 0.0, Ktau = 0.0;
  ProcessDisturbance dist{};
  bool rhs_nonfinite = false;

  Impl(const TricopterParams& p, const PlantOptions& o);
  ~Impl() { release(); }
  void release() noexcept;
  Impl(const Impl&) = delete;
  Impl& operator=(const Impl&) = delete;

  void check(int flag, const char* call) {
    if (flag < 0) throw std::runtime_error("Plant: " + flag_message(call, flag));
  }

  bool lagged() const noexcept { return n > kNumStates; }

  // The input the forces act with: the actuator state of the lagged channels, the
  // command of the others. act: the 4 actuator states.
  Input effective_input(const double* act) const noexcept {
    Input u = u_rhs;
    for (int i = 0; i < kNumInputs; ++i) {
      if (lag_s[i] > 0.0) u[i] = act[i];
    }
    return u;
  }

  // The exact solution of the lags with the command held for dt (a resting vehicle's
  // actuators, which CVODE does not integrate).
  void advance_actuators(Input& act, double dt) const noexcept {
    for (int i = 0; i < kNumInputs; ++i) {
      act[i] = lag_s[i] > 0.0 ? u_rhs[i] + (act[i] - u_rhs[i]) * std::exp(-dt / lag_s[i]) : u_rhs[i];
    }
  }

  static int rhs(realtype /*t*/, N_Vector yv, N_Vector ydot, void* user_data) {
    auto* self = static_cast<Impl*>(user_data);
    ++self->nrhs;
    const double* xv = N_VGetArrayPointer(yv);
    double* dx = N_VGetArrayPointer(ydot);
    if (self->lagged()) {
      const double* act = xv + kNumStates;
      const Input u = self->effective_input(act);
      tricopter_dynamics(self->params, xv, u.data(), self->KF, self->Ktau, dx, &self->dist);
      for (int i = 0; i < kNumInputs; ++i) {
        dx[kNumStates + i] = self->lag_s[i] > 0.0 ? (self->u_rhs[i] - act[i]) / self->lag_s[i] : 0.0;
      }
    } else {
      tricopter_dynamics(self->params, xv, self->u_rhs.data(), self->KF, self->Ktau, dx,
                         &self->dist);
    }
    if (!all_finite(dx, static_cast<std::size_t>(self->n))) {
      self->rhs_nonfinite = true;
      return 1;  // recoverable: CVODE may retry with a smaller step
    }
    return 0;
  }

  static int ground_root(realtype /*t*/, N_Vector yv, realtype* gout, void* /*user_data*/) {
    gout[0] = N_VGetArrayPointer(yv)[kZ];
    return 0;
  }

  static void error_handler(int /*code*/, const char* module, const char* function, char* msg,
                            void* user_data) {
    auto* self = static_cast<Impl*>(user_data);
    try {
      self->cvode_message = std::string(module ? module : "") + "::" +
                            (function ? function : "") + ": " + (msg ? msg : "");
    } catch (...) {
      // Out of memory while storing a message: drop it (never throw through C).
    }
  }

  // Earth-frame vertical acceleration at the resting state r with this step's input
  // (the actuators' state act where they lag).
  double resting_vertical_acceleration(const State& r, const Input& act) const noexcept {
    State xdot{};
    const Input u = effective_input(act.data());
    tricopter_dynamics(params, r.data(), u.data(), KF, Ktau, xdot.data(), &dist);
    const double sth = std::sin(r[kTheta]), cth = std::cos(r[kTheta]);
    const double sph = std::sin(r[kPhi]), cph = std::cos(r[kPhi]);
    return -sth * xdot[kU] + sph * cth * xdot[kV] + cph * cth * xdot[kW];
  }

  PlantStatus step(const Input& input, double KF, double Ktau, double dt,
                   const ProcessDisturbance& d);
};

Plant::Impl::Impl(const TricopterParams& p, const PlantOptions& o) : params(p), options(o) {
  validate_tricopter_params(p);
  if (!(o.rtol > 0.0) || !(o.atol > 0.0) || !std::isfinite(o.rtol) || !std::isfinite(o.atol))
    throw std::invalid_argument("Plant: rtol and atol must be positive and finite");
  if (o.max_internal_steps <= 0)
    throw std::invalid_argument("Plant: max_internal_steps must be positive");
  if (!(o.max_internal_step >= 0.0) || !std::isfinite(o.max_internal_step))
    throw std::invalid_argument("Plant: max_internal_step must be >= 0 and finite");
  if (!(o.motor_lag_s >= 0.0) || !std::isfinite(o.motor_lag_s) || !(o.servo_lag_s >= 0.0) ||
      !std::isfinite(o.servo_lag_s))
    throw std::invalid_argument("Plant: motor_lag_s and servo_lag_s must be >= 0 and finite");
  lag_s = {o.motor_lag_s, o.motor_lag_s, o.motor_lag_s, o.servo_lag_s};
  if (o.motor_lag_s > 0.0 || o.servo_lag_s > 0.0) n = kNumStates + kNumInputs;

  // A throwing constructor does not run the destructor: free what was created here.
  try {
    if (SUNContext_Create(nullptr, &ctx) != 0 || ctx == nullptr)
      throw std::runtime_error("Plant: SUNContext_Create failed");
    y = N_VNew_Serial(n, ctx);
    if (y == nullptr) throw std::runtime_error("Plant: N_VNew_Serial failed");
    N_VConst(0.0, y);
    const int lmm = o.method == IntegrationMethod::kAdamsFixedPoint ? CV_ADAMS : CV_BDF;
    cvode = CVodeCreate(lmm, ctx);
    if (cvode == nullptr) throw std::runtime_error("Plant: CVodeCreate failed");
    check(CVodeSetErrHandlerFn(cvode, &Impl::error_handler, this), "CVodeSetErrHandlerFn");
    check(CVodeInit(cvode, &Impl::rhs, 0.0, y), "CVodeInit");
    check(CVodeSetUserData(cvode, this), "CVodeSetUserData");
    check(CVodeSStolerances(cvode, o.rtol, o.atol), "CVodeSStolerances");
    if (o.method == IntegrationMethod::kAdamsFixedPoint) {
      NLS = SUNNonlinSol_FixedPoint(y, 0, ctx);
      if (NLS == nullptr) throw std::runtime_error("Plant: SUNNonlinSol_FixedPoint failed");
      check(CVodeSetNonlinearSolver(cvode, NLS), "CVodeSetNonlinearSolver");
    } else {
      A = SUNDenseMatrix(n, n, ctx);
      if (A == nullptr) throw std::runtime_error("Plant: SUNDenseMatrix failed");
      LS = SUNLinSol_Dense(y, A, ctx);
      if (LS == nullptr) throw std::runtime_error("Plant: SUNLinSol_Dense failed");
      check(CVodeSetLinearSolver(cvode, LS, A), "CVodeSetLinearSolver");
    }
    check(CVodeRootInit(cvode, 1, &Impl::ground_root), "CVodeRootInit");
    int direction = -1;  // z decreasing through 0: touchdown
    check(CVodeSetRootDirection(cvode, &direction), "CVodeSetRootDirection");
    check(CVodeSetNoInactiveRootWarn(cvode), "CVodeSetNoInactiveRootWarn");
    check(CVodeSetMaxNumSteps(cvode, o.max_internal_steps), "CVodeSetMaxNumSteps");
    if (o.max_internal_step > 0.0)
      check(CVodeSetMaxStep(cvode, o.max_internal_step), "CVodeSetMaxStep");
  } catch (...) {
    release();
    throw;
  }
}

void Plant::Impl::release() noexcept {
  if (cvode != nullptr) CVodeFree(&cvode);
  if (NLS != nullptr) SUNNonlinSolFree(NLS);
  if (LS != nullptr) SUNLinSolFree(LS);
  if (A != nullptr) SUNMatDestroy(A);
  if (y != nullptr) N_VDestroy(y);
  if (ctx != nullptr) SUNContext_Free(&ctx);
  cvode = nullptr;
  NLS = nullptr;
  LS = nullptr;
  A = nullptr;
  y = nullptr;
  ctx = nullptr;
}

PlantStatus Plant::Impl::step(const Input& input, double KF_in, double Ktau_in, double dt,
                              const ProcessDisturbance& d) {
  error.clear();
  if (!all_finite(input.data(), input.size())) {
    error = "step: non-finite input";
    return PlantStatus::kInvalidArgument;
  }
  if (!std::isfinite(KF_in) || !std::isfinite(Ktau_in) || KF_in < 0.0 || Ktau_in < 0.0) {
    error = "step: KF and Ktau must be finite and >= 0";
    return PlantStatus::kInvalidArgument;
  }
  if (!std::isfinite(dt) || !(dt > 0.0)) {
    error = "step: dt must be finite and > 0";
    return PlantStatus::kInvalidArgument;
  }
  if (!disturbance_finite(d)) {
    error = "step: non-finite disturbance";
    return PlantStatus::kInvalidArgument;
  }

  const Input u_sat = saturate_input(input, params.limits);
  u_rhs = u_sat;
  KF = KF_in;
  Ktau = Ktau_in;
  dist = d;

  // Work on copies; commit only on success.
  State xw = x;
  Input act = actuator;
  bool rest = resting;
  long touch = 0;
  double tl = 0.0;  // local time within the step, [0, dt]
  // Touchdown / lift-off alternations within one step. A vehicle that keeps bouncing
  // off the ground (thrust barely above the weight, moments tipping it back down) is
  // held at rest for the remainder of the step once this many touchdowns occurred.
  constexpr int kMaxTouchdownsPerStep = 32;

  while (tl < dt) {
    if (rest) {
      if (touch >= kMaxTouchdownsPerStep) break;  // chattering: stay on the ground
      // Touchdown within rounding of the step's end: too short an interval for CVODE;
      // the lift-off test is made again at the start of the next step.
      if (dt - tl <= 1e-9 * dt) break;
      // With lagging actuators the test is made with their state at tl: rotors that
      // spin up on the ground lift the vehicle at the next step start (or touchdown).
      if (!(resting_vertical_acceleration(xw, act) > 0.0)) break;  // held for the rest of dt
      rest = false;  // lift-off from rest at time tl
    }

    double* yv = N_VGetArrayPointer(y);
    std::copy(xw.begin(), xw.end(), yv);
    if (lagged()) std::copy(act.begin(), act.end(), yv + kNumStates);
    rhs_nonfinite = false;
    cvode_message.clear();
    int flag = CVodeReInit(cvode, tl, y);
    if (flag >= 0) flag = CVodeSetStopTime(cvode, dt);
    if (flag < 0) {
      error = flag_message("CVodeReInit/CVodeSetStopTime", flag) + ": " + cvode_message;
      return PlantStatus::kIntegratorFailure;
    }
    realtype tret = tl;
    flag = CVode(cvode, dt, y, &tret, CV_NORMAL);
    if (flag < 0) {
      error = flag_message("CVode", flag);
      if (!cvode_message.empty()) error += ": " + cvode_message;
      if (rhs_nonfinite) error += " [the model returned a non-finite derivative]";
      return PlantStatus::kIntegratorFailure;
    }
    std::copy(yv, yv + kNumStates, xw.begin());
    if (lagged()) std::copy(yv + kNumStates, yv + n, act.begin());
    if (!all_finite(xw.data(), xw.size()) || !all_finite(act.data(), act.size())) {
      error = "CVode returned a non-finite state";
      return PlantStatus::kIntegratorFailure;
    }
    if (flag == CV_ROOT_RETURN) {
      xw = rest_state(xw, options.level_on_touchdown);  // inelastic touchdown
      rest = true;
      ++touch;
      tl = std::min(static_cast<double>(tret), dt);
      continue;
    }
    tl = dt;  // CV_SUCCESS / CV_TSTOP_RETURN (tret == dt) or a warning (> 0)
  }

  if (rest && lagged() && tl < dt) advance_actuators(act, dt - tl);  // held on the ground
  if (!lagged()) act = u_sat;
  if (!rest && xw[kZ] < 0.0) {  // fallback: a crossing the root finder did not see
    xw = rest_state(xw, options.level_on_touchdown);
    rest = true;
    ++touch;
  }

  x = xw;
  resting = rest;
  t += dt;
  touchdowns += touch;
  saturated = u_sat != input;
  actuator = act;
  // What the actuators report: the saturated command, or with a lag their actual state.
  applied = lagged() ? effective_input(act.data()) : u_sat;
  return PlantStatus::kOk;
}

// ---------------------------------------------------------------------------------------

Plant::Plant(const TricopterParams& params, const PlantOptions& options)
    : impl_(std::make_unique<Impl>(params, options)) {}

Plant::Plant(const TricopterParams& params, double rtol, double atol)
    : Plant(params, [&] {
        PlantOptions o;
        o.rtol = rtol;
        o.atol = atol;
        return o;
      }()) {}

Plant::~Plant() = default;
Plant::Plant(Plant&&) noexcept = default;
Plant& Plant::operator=(Plant&&) noexcept = default;

PlantStatus Plant::reset(const State& x0) noexcept {
  Impl& s = *impl_;
  s.error.clear();
  if (!all_finite(x0.data(), x0.size())) {
    try {
      s.error = "reset: non-finite state";
    } catch (...) {
    }
    return PlantStatus::kInvalidArgument;
  }
  State x = x0;
  if (x[kZ] <= 0.0) {
    x[kZ] = 0.0;
    if (vertical_velocity(x) <= 0.0) {
      s.x = rest_state(x, false);
      s.resting = true;
    } else {
      s.x = x;
      s.resting = false;
    }
  } else {
    s.x = x;
    s.resting = false;
  }
  s.t = 0.0;
  s.touchdowns = 0;
  s.applied = Input{};
  s.actuator = Input{};  // rotors stopped, tilt servo centred
  s.saturated = false;
  return PlantStatus::kOk;
}

PlantStatus Plant::step(const Input& input, double KF, double Ktau, double dt_s,
                        const ProcessDisturbance& disturbance) noexcept {
  if (!impl_) return PlantStatus::kInvalidArgument;  // moved-from
  try {
    return impl_->step(input, KF, Ktau, dt_s, disturbance);
  } catch (...) {  // only std::string allocation can throw in there
    return PlantStatus::kIntegratorFailure;
  }
}

PlantStatus Plant::step(const Input& input, double dt_s) noexcept {
  if (!impl_) return PlantStatus::kInvalidArgument;
  return step(input, impl_->params.KF0, impl_->params.Ktau0, dt_s);
}

PlantStatus Plant::set_rotor_KF_factors(const std::array<double, 3>& factors) noexcept {
  Impl& s = *impl_;
  s.error.clear();
  for (double f : factors) {
    if (!std::isfinite(f) || f < 0.0) {
      try {
        s.error = "set_rotor_KF_factors: factors must be finite and >= 0";
      } catch (...) {
      }
      return PlantStatus::kInvalidArgument;
    }
  }
  s.params.rotor_KF_factor = factors;
  return PlantStatus::kOk;
}

PlantStatus Plant::set_tolerances(double rtol, double atol) noexcept {
  Impl& s = *impl_;
  s.error.clear();
  if (!(rtol > 0.0) || !(atol > 0.0) || !std::isfinite(rtol) || !std::isfinite(atol)) {
    try {
      s.error = "set_tolerances: rtol and atol must be positive and finite";
    } catch (...) {
    }
    return PlantStatus::kInvalidArgument;
  }
  const int flag = CVodeSStolerances(s.cvode, rtol, atol);
  if (flag < 0) {
    try {
      s.error = flag_message("CVodeSStolerances", flag);
    } catch (...) {
    }
    return PlantStatus::kIntegratorFailure;
  }
  s.options.rtol = rtol;
  s.options.atol = atol;
  return PlantStatus::kOk;
}

const State& Plant::state() const noexcept { return impl_->x; }
bool Plant::on_ground() const noexcept { return impl_->resting; }
double Plant::time() const noexcept { return impl_->t; }
const Input& Plant::applied_input() const noexcept { return impl_->applied; }
bool Plant::input_was_saturated() const noexcept { return impl_->saturated; }
long Plant::touchdown_count() const noexcept { return impl_->touchdowns; }
long Plant::rhs_evaluations() const noexcept { return impl_->nrhs; }
const std::string& Plant::last_error() const noexcept { return impl_->error; }
const TricopterParams& Plant::params() const noexcept { return impl_->params; }
const PlantOptions& Plant::options() const noexcept { return impl_->options; }

}  // namespace nmpc::sim
