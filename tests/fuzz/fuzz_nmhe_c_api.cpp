// Fuzz target of the generated NMHE's C API. The input is a sequence of calls:
// measurements, measurement and state bounds and the arrival prior with drawn
// doubles (NaN, inf, huge values included), the arrival update mode, drawn
// node indices, preparation, feedback, init and every getter, in any order.
// Properties: every call returns a status.h code; a usable feedback writes a
// finite estimate, a failed one leaves it alone; the getters return finite
// values at any time and the window never grows past N.
#include <fuzzer/FuzzedDataProvider.h>

#include <cmath>
#include <cstdint>
#include <memory>

#include "fuzz_values.hpp"
#include "nmhe_model.hpp"
#include "nmhe_solver.h"

namespace {

using Model = nmpc_generated::nmhe::Model;
using nmpc::fuzz::check;
using nmpc::fuzz::draw_doubles;
using nmpc::fuzz::known;
using nmpc::fuzz::trace;
using nmpc::fuzz::usable;
constexpr int NX = NMHE_NX, NY = NMHE_NY, N = NMHE_N;
constexpr int NPAR = NMHE_NPAR;  // the estimated parameters: the last NPAR states
static_assert(NX == Model::kNx && NY == Model::kNy && N == Model::kN, "nmhe_solver.h and nmhe_model.hpp agree");

// A hover measurement (the model's output order: position, velocity, attitude,
// rates, then the three rotor speeds and the tilt), the centre of the drawn ones.
constexpr double kHover[NY] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 595, 605, 544, 0.173};

// Heap copies of exactly the length a call reads: AddressSanitizer sees any
// read past them.
template <int M>
std::unique_ptr<double[]> exact(const double (&v)[M]) {
  auto p = std::make_unique<double[]>(M);
  for (int i = 0; i < M; ++i) p[i] = v[i];
  return p;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FuzzedDataProvider in(data, size);
  check(known(nmhe_init()) == NMPC_SUCCESS, "init failed", -1);
  double z[NY], lbz[NY], ubz[NY], lbx[NX], ubx[NX], x[NX];
  while (in.remaining_bytes() > 0) {
    switch (in.ConsumeIntegralInRange(0, 8)) {
      case 0: {
        draw_doubles(in, z, kHover);
        const int s = known(nmhe_push_measurement(exact(z).get()));
        trace("push_measurement", 0, z, s);
        if (!nmpc::fuzz::all_finite(z)) check(s == NMPC_INVALID_INPUT, "non-finite measurement accepted", s);
        break;
      }
      case 1: {
        draw_doubles(in, lbz);
        draw_doubles(in, ubz);
        for (int i = 0; i < NY; ++i) {  // mostly below and above the hover measurement
          if (in.ConsumeBool()) lbz[i] = kHover[i] - std::fabs(lbz[i]);
          if (in.ConsumeBool()) ubz[i] = kHover[i] + std::fabs(ubz[i]);
        }
        trace("set_measurement_bounds lb", 0, lbz, known(nmhe_set_measurement_bounds(exact(lbz).get(), exact(ubz).get())));
        trace("set_measurement_bounds ub", 0, ubz, 0);
        break;
      }
      case 2:
        draw_doubles(in, lbx, Model::kStateMin.data());
        draw_doubles(in, ubx, Model::kStateMax.data());
        trace("set_state_bounds lb", 0, lbx, known(nmhe_set_state_bounds(exact(lbx).get(), exact(ubx).get())));
        trace("set_state_bounds ub", 0, ubx, 0);
        break;
      case 3: {
        draw_doubles(in, x, Model::kArrivalPrior.data());
        const int s = known(nmhe_set_arrival_prior(exact(x).get()));
        trace("set_arrival_prior", 0, x, s);
        check(s == (nmpc::fuzz::all_finite(x) ? NMPC_SUCCESS : NMPC_INVALID_INPUT), "set_arrival_prior", s);
        break;
      }
      case 4: {
        const int mode = in.ConsumeIntegralInRange(-1, 2);
        const int s = known(nmhe_set_arrival_update(mode));
        trace("set_arrival_update", mode, s);
        check(s == ((mode == 0 || mode == 1) ? NMPC_SUCCESS : NMPC_INVALID_INPUT), "set_arrival_update", s);
        break;
      }
      case 5:
        trace("preparation", nmhe_get_window_intervals(), known(nmhe_preparation()));
        break;
      case 6: {
        constexpr double kUntouched = -12345.678;
        double estimate[NX];
        for (double& v : estimate) v = kUntouched;
        const int s = known(nmhe_feedback(estimate));
        trace("feedback", nmhe_get_qp_iterations(), estimate, s);
        if (usable(s)) {
          check(nmpc::fuzz::all_finite(estimate), "usable feedback with a non-finite estimate", s);
        } else {
          for (double v : estimate) check(v == kUntouched, "failed feedback wrote the estimate", s);
        }
        break;
      }
      case 7:
        trace("init", 0, 0);
        check(known(nmhe_init()) == NMPC_SUCCESS, "init failed", -1);
        break;
      default: {
        const int window = nmhe_get_window_intervals();
        check(window >= 0 && window <= N, "window outside [0, N]", window);
        const int node = in.ConsumeIntegralInRange(-2, N + 2);
        const int s = known(nmhe_get_state(node, x));
        check((s == NMPC_SUCCESS) == (node >= 0 && node <= window), "get_state: wrong status", s);
        if (s == NMPC_SUCCESS) check(nmpc::fuzz::all_finite(x), "non-finite window state", s);
        check(known(nmhe_get_state_si(x)) == NMPC_SUCCESS && nmpc::fuzz::all_finite(x), "non-finite estimate", 0);
        double par[NPAR];
        check(known(nmhe_get_parameters_si(par)) == NMPC_SUCCESS && nmpc::fuzz::all_finite(par),
              "non-finite parameters", 0);
        check(nmhe_get_qp_iterations() >= 0, "negative QP iterations", known(nmhe_get_status()));
        break;
      }
    }
  }
  return 0;
}
