// Fuzz target of a generated RTI controller's C API (built once per controller:
// NMPC_FUZZ_SOLVER is h_nmpc or l_nmpc). The input is a sequence of calls:
// every setter with drawn doubles (NaN, inf, huge values included) and drawn
// indices, preparation, feedback, shift, init and every getter, in any order.
// Properties: every call returns a status.h code; an index out of range is
// rejected before the array is read (the arrays passed are exactly as long as
// a valid call needs: AddressSanitizer sees any read past them); a usable
// feedback writes a finite u0, a failed one leaves u0 alone; the getters
// return finite values at any time, as the solver only ever applies finite
// inputs and finite steps.
#include <fuzzer/FuzzedDataProvider.h>

#include <cmath>
#include <cstdint>
#include <memory>

#include "fuzz_values.hpp"

#define NMPC_CAT2(a, b) a##b
#define NMPC_CAT(a, b) NMPC_CAT2(a, b)
#define NMPC_STR2(a) #a
#define NMPC_STR(a) NMPC_STR2(a)
#define API(function) NMPC_CAT(NMPC_FUZZ_SOLVER, _##function)
#include NMPC_STR(NMPC_CAT(NMPC_FUZZ_SOLVER, _solver.h))
#include NMPC_STR(NMPC_CAT(NMPC_FUZZ_SOLVER, _model.hpp))

namespace {

using Model = nmpc_generated::NMPC_FUZZ_SOLVER::Model;
using nmpc::fuzz::check;
using nmpc::fuzz::draw_doubles;
using nmpc::fuzz::known;
using nmpc::fuzz::trace;
using nmpc::fuzz::usable;
constexpr int NX = Model::kNx, NU = Model::kNu, NP = Model::kNp, NOD = Model::kNod;
constexpr int NY = Model::kNy, NYN = Model::kNyN, N = Model::kN;
static_assert(NP > 0 && NOD > 0, "the controllers this target is built for have parameters and online data");

// Heap copies of exactly the length a valid call reads, so that AddressSanitizer
// sees one value too many (a stack array would hide it among its neighbours).
template <int M>
std::unique_ptr<double[]> exact(const double (&v)[M]) {
  auto p = std::make_unique<double[]>(M > 0 ? M : 1);
  for (int i = 0; i < M; ++i) p[i] = v[i];
  return p;
}

// An index around the valid range [-1, last] (-1: every stage or node).
int draw_index(FuzzedDataProvider& in, int last) { return in.ConsumeIntegralInRange(-3, last + 2); }

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FuzzedDataProvider in(data, size);
  check(known(API(init)()) == NMPC_SUCCESS, "init failed", -1);
  double x[NX] = {}, u[NU], y[NY], yN[NYN], od[NOD], p[NP];
  double lbx[NX], ubx[NX], lbu[NU], ubu[NU];
  while (in.remaining_bytes() > 0) {
    switch (in.ConsumeIntegralInRange(0, 11)) {
      case 0: {
        const int stage = draw_index(in, N - 1);
        draw_doubles(in, y, Model::kStageReference.data());
        const int s = known(API(set_reference)(stage, exact(y).get()));
        trace("set_reference", stage, y, s);
        check(s == ((stage >= -1 && stage < N && nmpc::fuzz::all_finite(y)) ? NMPC_SUCCESS : NMPC_INVALID_INPUT),
              "set_reference: wrong status", s);
        break;
      }
      case 1: {
        draw_doubles(in, yN, Model::kTerminalReference.data());
        const int s = known(API(set_terminal_reference)(exact(yN).get()));
        trace("set_terminal_reference", 0, yN, s);
        check(s == (nmpc::fuzz::all_finite(yN) ? NMPC_SUCCESS : NMPC_INVALID_INPUT), "set_terminal_reference", s);
        break;
      }
      case 2: {
        const int node = draw_index(in, N);
        draw_doubles(in, od, Model::kOnlineDataDefault.data());
        const int s = known(API(set_online_data)(node, exact(od).get()));
        trace("set_online_data", node, od, s);
        check(s == ((node >= -1 && node <= N && nmpc::fuzz::all_finite(od)) ? NMPC_SUCCESS : NMPC_INVALID_INPUT),
              "set_online_data: wrong status", s);
        break;
      }
      case 3: {
        draw_doubles(in, p, Model::kParameterDefault.data());
        const int s = known(API(set_parameters)(exact(p).get()));
        trace("set_parameters", 0, p, s);
        check(s == (nmpc::fuzz::all_finite(p) ? NMPC_SUCCESS : NMPC_INVALID_INPUT), "set_parameters", s);
        break;
      }
      case 4:
        draw_doubles(in, lbu, Model::kControlMin.data());
        draw_doubles(in, ubu, Model::kControlMax.data());
        trace("set_control_bounds lb", 0, lbu, known(API(set_control_bounds)(exact(lbu).get(), exact(ubu).get())));
        trace("set_control_bounds ub", 0, ubu, 0);
        break;
      case 5:
        draw_doubles(in, lbx, Model::kStateMin.data());
        draw_doubles(in, ubx, Model::kStateMax.data());
        trace("set_state_bounds lb", 0, lbx, known(API(set_state_bounds)(exact(lbx).get(), exact(ubx).get())));
        trace("set_state_bounds ub", 0, ubx, 0);
        break;
      case 6:
        draw_doubles(in, x);
        trace("initialize_state", 0, x, known(API(initialize_state)(exact(x).get())));
        break;
      case 7: {
        const int s = known(API(preparation)());
        trace("preparation", 0, {API(get_objective)()}, s);
        if (s == NMPC_SUCCESS) {
          const double objective = API(get_objective)();
          check(std::isfinite(objective) && objective >= 0, "prepared with an objective not finite and >= 0", s);
        }
        break;
      }
      case 8: {
        draw_doubles(in, x);
        constexpr double kUntouched = -12345.678;
        double u0[NU];
        for (double& v : u0) v = kUntouched;
        const int s = known(API(feedback)(exact(x).get(), u0));
        trace("feedback x0", 0, x, s);
        trace("feedback u0", 0, u0, s);
        if (usable(s)) {
          check(nmpc::fuzz::all_finite(u0), "usable feedback with a non-finite u0", s);
        } else {
          for (double v : u0) check(v == kUntouched, "failed feedback wrote u0", s);
        }
        if (!nmpc::fuzz::all_finite(x)) check(s == NMPC_INVALID_INPUT, "non-finite x0 accepted", s);
        break;
      }
      case 9:
        API(shift)();
        trace("shift", 0, {0.0}, 0);
        break;
      case 10:
        check(known(API(init)()) == NMPC_SUCCESS, "init failed", -1);
        break;
      default: {
        const int node = draw_index(in, N);
        const int s = known(API(get_state)(node, x));
        trace("get_state", node, x, s);
        check((s == NMPC_SUCCESS) == (node >= 0 && node <= N), "get_state: wrong status", s);
        if (s == NMPC_SUCCESS) check(nmpc::fuzz::all_finite(x), "non-finite state", s);
        const int t = known(API(get_control)(node, u));
        trace("get_control", node, u, t);
        check((t == NMPC_SUCCESS) == (node >= 0 && node < N), "get_control: wrong status", t);
        if (t == NMPC_SUCCESS) check(nmpc::fuzz::all_finite(u), "non-finite control", t);
        check(API(get_qp_iterations)() >= 0, "negative QP iterations", known(API(get_status)()));
        break;
      }
    }
  }
  return 0;
}
