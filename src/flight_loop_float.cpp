// The flight loop with the float controllers (tricopter::FloatControllersFlightLoop:
// h_nmpc_float, l_nmpc_float, config/square_float.yaml) and the NMHE.
#include "flight_loop_impl.hpp"

namespace tricopter {

template class BasicFlightLoop<nmpc_generated::nmhe::Model, nmpc_generated::h_nmpc_float::Model,
                               nmpc_generated::l_nmpc_float::Model>;

}  // namespace tricopter
