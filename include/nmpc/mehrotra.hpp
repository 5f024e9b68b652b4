// The control logic of a Mehrotra predictor-corrector iteration (Mehrotra,
// SIAM J. Optim. 2(4), 1992; as in HPIPM), shared by the interior-point QP
// solvers: from the predictor (affine-scaling) step, the centring target of
// the corrector, the weight of its second-order term, and the fraction to the
// boundary of the combined step. The solvers differ only in the constants
// (how low the centring target may go, whether the fraction may reach 1), so
// each names its own MehrotraPolicy; the linear algebra stays theirs.
//
// Units: mu, mu_aff and the targets are complementarity (multiplier times
// slack, the cost's units); alpha_aff and the fractions are step lengths in
// [0, 1]. No state, no allocation.
#pragma once

#include <algorithm>

namespace nmpc {

struct MehrotraPolicy {
  // The centring target never goes below centring_floor * max(tol,
  // tol_floor) * scale (scale: the solver's stationarity scale). Overshooting
  // slacks only inflate lam/t, and with it the rounding of the Riccati
  // recursion, without making the result more accurate; tol_floor keeps the
  // floor away from zero at tol ~ 0 (a forced iteration cap), where mu would
  // otherwise run into subnormal numbers.
  double centring_floor;
  double tol_floor;
  // The largest fraction to the boundary (1: a step may end on it).
  double max_fraction;

  // sigma mu of the corrector: Mehrotra's sigma = (mu_aff / mu)^3 (at most 1)
  // times mu, floored as above. Precondition: mu > 0.
  double centring_target(double mu, double mu_aff, double tol, double scale) const {
    const double ratio = std::min(1.0, mu_aff / mu);
    return std::max(ratio * ratio * ratio * mu, centring_floor * std::max(tol, tol_floor) * scale);
  }
  // Weight of the corrector's second-order term: it is that of the full
  // affine step, so after a short affine step it overshoots and the iteration
  // can cycle; damp it then.
  static double corrector_weight(double alpha_aff) { return std::min(1.0, 4.0 * alpha_aff); }
  // The fraction of the way to the boundary a step may go: step_fraction,
  // tending to 1 as mu -> 0 (the superlinear tail), at most max_fraction.
  double fraction_to_boundary(double step_fraction, double mu) const {
    return std::min(std::max(step_fraction, 1.0 - mu), max_fraction);
  }
};

}  // namespace nmpc
