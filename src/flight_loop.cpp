// The flight loop with the shipped NMHE (tricopter::FlightLoop) and the
// settings check; the definitions are in flight_loop_impl.hpp.
#include "flight_loop_impl.hpp"

namespace tricopter {

const char* validate(const FlightLoopSettings& s) {
  if (s.nmhe_every != 1)
    return "nmhe_every must be 1: the NMHE's window holds one measurement per generated interval "
           "(regenerate config/nmhe.yaml with another interval_s for another estimator rate)";
  if (s.h_nmpc_every < 1 || s.l_nmpc_every < 1) return "h_nmpc_every and l_nmpc_every must be at least 1";
  if (!(s.liftoff_altitude_m > 0.0) || !std::isfinite(s.liftoff_altitude_m))
    return "liftoff_altitude_m must be positive";
  if (s.liftoff_samples < 1) return "liftoff_samples must be at least 1";
  if (!(s.rotor_speed_max_rad_s > 0.0) || !std::isfinite(s.rotor_speed_max_rad_s))
    return "rotor_speed_max_rad_s must be positive";
  if (!(s.tilt_max_rad > 0.0 && s.tilt_max_rad < 1.5)) return "tilt_max_rad must be in (0, 1.5)";
  if (!(s.mass_kg > 0.0) || !std::isfinite(s.mass_kg)) return "mass_kg must be positive";
  // Every estimator of the loop has the NMHE's bounds and priors (loop_estimator()).
  using EModel = NmheModel;
  const double kf = EModel::kArrivalPrior[kKF] * s.KF_prior_factor, kt = EModel::kArrivalPrior[kKtau] * s.Ktau_prior_factor;
  if (!(kf >= EModel::kStateMin[kKF] && kf <= EModel::kStateMax[kKF]))
    return "KF_prior_factor puts the NMHE's K_F prior outside its bounds (config/nmhe.yaml)";
  if (!(kt >= EModel::kStateMin[kKtau] && kt <= EModel::kStateMax[kKtau]))
    return "Ktau_prior_factor puts the NMHE's K_tau prior outside its bounds (config/nmhe.yaml)";
  return validate(s.supervisor);
}

template class BasicFlightLoop<nmpc_generated::nmhe::Model>;
static_assert(loop_estimator<nmpc_generated::nmhe::Model>(),
              "the flight loop's estimator: the NMHE's states, sensors of states (see flight_loop.hpp)");

}  // namespace tricopter
