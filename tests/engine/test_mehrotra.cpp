// MehrotraPolicy (nmpc/mehrotra.hpp) against its formulas evaluated by hand.
#include "nmpc/mehrotra.hpp"

#include <gtest/gtest.h>

namespace {

constexpr nmpc::MehrotraPolicy kPolicy{0.1, 1e-12, 1.0 - 1e-10};

TEST(MehrotraPolicy, CentringTargetIsTheCubedRatioAboveItsFloor) {
  // mu 1, mu_aff 0.5: (0.5)^3 * 1 = 0.125, floor 0.1 * 1e-8 * 2.
  EXPECT_DOUBLE_EQ(kPolicy.centring_target(1.0, 0.5, 1e-8, 2.0), 0.125);
  // mu 2, mu_aff 0.2: 0.1^3 * 2 = 2e-3.
  EXPECT_DOUBLE_EQ(kPolicy.centring_target(2.0, 0.2, 1e-8, 1.0), 2e-3);
  // A predictor that increased mu: the ratio is capped at 1.
  EXPECT_DOUBLE_EQ(kPolicy.centring_target(1e-3, 5e-3, 1e-8, 1.0), 1e-3);
}

TEST(MehrotraPolicy, CentringTargetStopsAtTheFloor) {
  // 1e-6^3 * 1e-6 is far below 0.1 * max(1e-4, 1e-12) * 3 = 3e-5.
  EXPECT_DOUBLE_EQ(kPolicy.centring_target(1e-6, 1e-12, 1e-4, 3.0), 3e-5);
  // tol 0 (a forced iteration cap): the floor uses tol_floor, not zero.
  EXPECT_DOUBLE_EQ(kPolicy.centring_target(1e-6, 0.0, 0.0, 1.0), 0.1 * 1e-12);
}

TEST(MehrotraPolicy, CorrectorWeightIsDampedAfterShortAffineSteps) {
  EXPECT_DOUBLE_EQ(nmpc::MehrotraPolicy::corrector_weight(0.1), 0.4);
  EXPECT_DOUBLE_EQ(nmpc::MehrotraPolicy::corrector_weight(0.25), 1.0);
  EXPECT_DOUBLE_EQ(nmpc::MehrotraPolicy::corrector_weight(0.9), 1.0);
}

TEST(MehrotraPolicy, FractionToBoundaryTendsToOneButStopsAtItsMaximum) {
  EXPECT_DOUBLE_EQ(kPolicy.fraction_to_boundary(0.995, 0.1), 0.995);     // 1 - mu below it
  EXPECT_DOUBLE_EQ(kPolicy.fraction_to_boundary(0.995, 1e-4), 1.0 - 1e-4);  // the superlinear tail
  EXPECT_DOUBLE_EQ(kPolicy.fraction_to_boundary(0.995, 0.0), 1.0 - 1e-10);  // never on the boundary
  constexpr nmpc::MehrotraPolicy reaching{0.1, 1e-12, 1.0};
  EXPECT_DOUBLE_EQ(reaching.fraction_to_boundary(0.995, 0.0), 1.0);
}

}  // namespace
