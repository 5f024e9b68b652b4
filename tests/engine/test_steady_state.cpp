// SteadyStateTarget (include/nmpc/steady_state.hpp) on the shipped H-NMPC and
// L-NMPC models, checked against the hand-written plant (sim/tricopter_dynamics):
// the target input, applied to the plant with the disturbance the controllers
// were told of, must leave it at rest.
#include "nmpc/steady_state.hpp"
#include "sim/tricopter_dynamics.hpp"
#include "tricopter/allocation.hpp"

#include "allocation_counter.hpp"
#include "h_nmpc_model.hpp"
#include "l_nmpc_model.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace {

using HModel = nmpc_generated::h_nmpc::Model;
using LModel = nmpc_generated::l_nmpc::Model;
namespace sim = nmpc::sim;

const sim::TricopterParams& plant() {
  static const sim::TricopterParams p = sim::load_tricopter_params(std::string(NMPC_CONFIG_DIR) + "/tricopter.yaml");
  return p;
}

template <class Model>
typename nmpc::SteadyStateTarget<Model, 3>::VecU stage_input(const std::array<double, Model::kNy>& y) {
  typename nmpc::SteadyStateTarget<Model, 3>::VecU u;
  for (int i = 0; i < Model::kNu; ++i) u(i) = y[Model::kNx + i];
  return u;
}

// The L-NMPC's target: rotor shares and tilt under which the plant's angular
// accelerations vanish at the commanded attitude, with the disturbance moment
// acting on the plant. Returns the plant's largest |pdot|, |qdot|, |rdot|.
double plant_angular_acceleration(const Eigen::Matrix<double, 6, 1>& x, const Eigen::Matrix<double, 4, 1>& u_low,
                                  const double* high_share, double KF, double Ktau, double Md_x, double Md_y) {
  sim::State s{};
  for (int i = 0; i < 6; ++i) s[6 + i] = x(i);
  sim::Input u{};
  for (int i = 0; i < 3; ++i) u[i] = std::sqrt(high_share[i] * high_share[i] + u_low(i) * u_low(i));
  u[3] = u_low(3);
  sim::ProcessDisturbance d;
  d.moment_B = {Md_x, Md_y, 0.0};
  const sim::State xdot = sim::tricopter_dynamics(plant(), s, u, KF, Ktau, &d);
  return std::max({std::fabs(xdot[9]), std::fabs(xdot[10]), std::fabs(xdot[11])});
}

TEST(SteadyStateTarget, LowLevelHoldsTheAttitudeAgainstAMoment) {
  using Target = nmpc::SteadyStateTarget<LModel, 3>;
  Target::VecU weight;
  for (int i = 0; i < 4; ++i) weight(i) = LModel::kStageWeight[6 + i];
  const Target target({3, 4, 5}, {true, true, true, true}, weight);
  Target::VecX x;
  x << 0.1, -0.05, 0.2, 0, 0, 0;
  const double KF = 0.9 * 6.85e-6, Ktau = 1.1 * 3.35e-7;
  const double share[3] = {560.0, 575.0, 520.0};
  Target::VecOd od;
  od << share[0], share[1], share[2], 0.3, -0.1;
  Target::VecU u;
  nmpc::test::AllocationScope scope;
  const nmpc::SteadyStateResult r = target.solve(x, stage_input<LModel>(LModel::kStageReference),
                                                 Target::VecP(KF, Ktau), od, u);
  EXPECT_EQ(scope.count(), 0u);
  EXPECT_TRUE(r.converged) << r.residual;
  EXPECT_LE(r.iterations, 5);
  EXPECT_EQ(r.inputs_at_bound, 0);
  EXPECT_LT(plant_angular_acceleration(x, u, share, KF, Ktau, 0.3, -0.1), 1e-6);
  // Without the disturbance the same target is another input: the moment moved it.
  od.tail<2>().setZero();
  Target::VecU u0;
  ASSERT_TRUE(target.solve(x, stage_input<LModel>(LModel::kStageReference), Target::VecP(KF, Ktau), od, u0).converged);
  EXPECT_LT(plant_angular_acceleration(x, u0, share, KF, Ktau, 0.0, 0.0), 1e-6);
  EXPECT_GT((u - u0).head<3>().norm(), 50.0);
}

// A weak rotor's moment that the nominal rotor-1 share cannot balance within
// its bound: rotor 1 is held at 700 rad/s and the other inputs balance the rest.
TEST(SteadyStateTarget, InputAtItsBoundIsHeldAndTheOthersBalance) {
  using Target = nmpc::SteadyStateTarget<LModel, 3>;
  Target::VecU weight;
  for (int i = 0; i < 4; ++i) weight(i) = LModel::kStageWeight[6 + i];
  const Target target({3, 4, 5}, {true, true, true, true}, weight);
  const Target::VecX x = Target::VecX::Zero();
  const double share[3] = {594.0, 603.0, 544.0};
  Target::VecOd od;
  od << share[0], share[1], share[2], 0.6, 0.0;
  Target::VecU u;
  const nmpc::SteadyStateResult r = target.solve(x, stage_input<LModel>(LModel::kStageReference),
                                                 Target::VecP(6.85e-6, 3.35e-7), od, u);
  EXPECT_TRUE(r.converged) << r.residual;
  EXPECT_EQ(r.inputs_at_bound, 1);
  EXPECT_EQ(u(0), LModel::kControlMax[0]);
  for (int i = 1; i < 4; ++i) {
    EXPECT_GE(u(i), LModel::kControlMin[i]);
    EXPECT_LE(u(i), LModel::kControlMax[i]);
  }
  EXPECT_LT(plant_angular_acceleration(x, u, share, 6.85e-6, 3.35e-7, 0.6, 0.0), 1e-6);
}

// The H-NMPC's target: the attitude and thrust share that hold the plant at
// rest in a wind, the rotor speeds from the cascade's own allocation; the yaw
// (not free) stays the nominal one.
TEST(SteadyStateTarget, HighLevelLeansIntoTheWind) {
  using Target = nmpc::SteadyStateTarget<HModel, 3>;
  Target::VecU weight;
  for (int i = 0; i < 4; ++i) weight(i) = HModel::kStageWeight[6 + i];
  const Target target({3, 4, 5}, {true, true, false, true}, weight);
  const double KF = 1.1 * 6.85e-6, mu = 0.12;
  const double low[3] = {580.0, 610.0, 500.0};
  Target::VecOd od;
  od << 0, 0, 0, mu, low[0], low[1], low[2], 1.0, -0.5;
  Target::VecU nominal = stage_input<HModel>(HModel::kStageReference);
  nominal(2) = 0.4;  // yaw
  Target::VecU u;
  const nmpc::SteadyStateResult r = target.solve(Target::VecX::Zero(), nominal, Target::VecP(KF), od, u);
  EXPECT_TRUE(r.converged) << r.residual << " after " << r.iterations << ", u " << u.transpose() << " nominal " << nominal.transpose();
  EXPECT_EQ(u(2), 0.4);
  const tricopter::RotorSpeeds high = tricopter::allocate_thrust(u(3), KF, mu);
  sim::State s{};
  s[6] = u(0);
  s[7] = u(1);
  s[8] = u(2);
  sim::Input in{};
  for (int i = 0; i < 3; ++i) in[i] = std::sqrt(high[i] * high[i] + low[i] * low[i]);
  in[3] = mu;
  sim::ProcessDisturbance d;
  d.force_E = {1.0, -0.5, 0.0};
  const sim::State xdot = sim::tricopter_dynamics(plant(), s, in, KF, 3.35e-7, &d);
  for (int i = 3; i < 6; ++i) EXPECT_LT(std::fabs(xdot[i]), 1e-6) << i;
  // It leans: 1.1 N of wind is asin(1.1 / (m g)) = 0.08 rad of tilt.
  EXPECT_GT(std::hypot(u(0) - nominal(0), u(1) - nominal(1)), 0.05);
}

}  // namespace
