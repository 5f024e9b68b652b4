// The flight loop with the reduced-sensor estimator
// (tricopter::ReducedSensorsFlightLoop, config/nmhe_reduced_sensors.yaml).
#include "flight_loop_impl.hpp"

namespace tricopter {

template class BasicFlightLoop<nmpc_generated::nmhe_reduced_sensors::Model>;
static_assert(loop_estimator<nmpc_generated::nmhe_reduced_sensors::Model>(),
              "the flight loop's estimators: the NMHE's states, sensors of states (see flight_loop.hpp)");

}  // namespace tricopter
