// Tests of the Ipopt reference solver of the multiple-shooting NMPC NLP
// (sim/ipopt_reference.hpp) on the generated H-NMPC and L-NMPC problems.
//
// Every solution is checked independently of Ipopt's own termination test:
//  * the dynamics defects |F(X_k, U_k) - X_{k+1}| (Rk4Integrator::simulate) and X_0 - x0;
//  * the bounds;
//  * first-order optimality of the reduced (single-shooting) problem: the gradient of the
//    objective with respect to U, through the dynamics, by an adjoint sweep over the exact
//    RK4 sensitivities (no Ipopt multiplier involved), projected on the active bounds;
//  * the objective, re-evaluated;
//  * agreement with a second solve from a different (infeasible) initial guess and with
//    the limited-memory Hessian mode;
//  * determinism (bit-identical repeats).
#include "sim/ipopt_reference.hpp"

#include "h_nmpc_model.hpp"
#include "l_nmpc_model.hpp"
#include "nmpc/rk4.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

namespace {

using HModel = nmpc_generated::h_nmpc::Model;
using LModel = nmpc_generated::l_nmpc::Model;
using nmpc::sim::IpoptReference;

constexpr double kPi = 3.14159265358979323846;
// Hover trim of the spec (section 6): Omega = [839.795, 853.402, 769.928] rad/s, mu = 0.1414;
// each level's share is Omega / sqrt(2).
constexpr double kMuTrim = 0.1414;
const double kShare[3] = {839.795 / std::sqrt(2.0), 853.402 / std::sqrt(2.0),
                          769.928 / std::sqrt(2.0)};

template <class Model>
using Ref = IpoptReference<Model>;

// H-NMPC at the hover trim: zero body rates, trim tilt, low level's shares at trim.
Ref<HModel> make_h_nmpc() {
  Ref<HModel> ref;
  Ref<HModel>::VecOd od;
  od << 0.0, 0.0, 0.0, kMuTrim, kShare[0], kShare[1], kShare[2], 0.0, 0.0;  // no disturbance force
  ref.set_online_data(od);
  ref.set_initial_state(Ref<HModel>::VecX::Zero());
  return ref;
}

// L-NMPC with the nominal parameters and the high level's shares at trim.
Ref<LModel> make_l_nmpc() {
  Ref<LModel> ref;
  Ref<LModel>::VecP p;
  p << 6.85e-6, 3.35e-7;
  ref.set_parameters(p);
  Ref<LModel>::VecOd od;
  od << kShare[0], kShare[1], kShare[2], 0.0, 0.0;  // no disturbance moment
  ref.set_online_data(od);
  ref.set_initial_state(Ref<LModel>::VecX::Zero());
  return ref;
}

template <class Model>
void set_state_reference(Ref<Model>& ref, int index, double value) {
  auto yref = ref.stage_references()[0];
  yref(index) = value;
  ref.set_stage_references(yref);
  auto yn = ref.terminal_reference();
  yn(index) = value;
  ref.set_terminal_reference(yn);
}

// Largest dynamics defect, including X_0 - x0.
template <class Model>
double max_defect(const Ref<Model>& ref, const typename Ref<Model>::Result& r) {
  using Integrator = nmpc::Rk4Integrator<Model>;
  double d = (r.X[0] - ref.initial_state()).template lpNorm<Eigen::Infinity>();
  typename Ref<Model>::VecX next;
  for (int k = 0; k < Model::kN; ++k) {
    Integrator::simulate(r.X[k], r.U[k], ref.parameters(), ref.online_data()[k], next);
    d = std::max(d, (next - r.X[k + 1]).template lpNorm<Eigen::Infinity>());
  }
  return d;
}

// Largest bound violation (0 if every bound holds).
template <class Model>
double max_bound_violation(const Ref<Model>& ref, const typename Ref<Model>::Result& r) {
  double v = 0.0;
  for (int k = 0; k < Model::kN; ++k)
    for (int i = 0; i < Model::kNu; ++i) {
      v = std::max(v, ref.control_min()[k](i) - r.U[k](i));
      v = std::max(v, r.U[k](i) - ref.control_max()[k](i));
    }
  for (int k = 1; k <= Model::kN; ++k)
    for (int i = 0; i < Model::kNx; ++i) {
      v = std::max(v, ref.state_min()[k](i) - r.X[k](i));
      v = std::max(v, r.X[k](i) - ref.state_max()[k](i));
    }
  return v;
}

// Gradient of the single-shooting objective Phi(U) (states simulated from x0) with
// respect to U, by the adjoint recursion over the exact RK4 sensitivities.
// adjoint (optional) receives the co-states: adj_N = d(terminal cost)/dX_N and
// adj_k = d(cost-to-go from stage k)/dX_k.
template <class Model>
std::vector<typename Ref<Model>::VecU> reduced_gradient(
    const Ref<Model>& ref, const std::vector<typename Ref<Model>::VecU>& U,
    std::vector<typename Ref<Model>::VecX>* adjoint = nullptr) {
  using R = Ref<Model>;
  constexpr int N = Model::kN;
  nmpc::Rk4Integrator<Model> integrator;
  std::vector<typename R::VecX> X(N + 1);
  std::vector<Eigen::Matrix<double, Model::kNx, Model::kNx>> A(N);
  std::vector<Eigen::Matrix<double, Model::kNx, Model::kNu>> B(N);
  X[0] = ref.initial_state();
  for (int k = 0; k < N; ++k)
    integrator.integrate(X[k], U[k], ref.parameters(), ref.online_data()[k], X[k + 1], A[k], B[k]);
  typename R::VecY y;
  Eigen::Matrix<double, Model::kNy, Model::kNx> yx = decltype(yx)::Zero();
  Eigen::Matrix<double, Model::kNy, Model::kNu> yu = decltype(yu)::Zero();
  typename R::VecYN yn;
  Eigen::Matrix<double, Model::kNyN, Model::kNx> ynx = decltype(ynx)::Zero();
  Model::terminal_output(X[N].data(), ref.parameters().data(), ref.online_data()[N].data(),
                         yn.data(), ynx.data());
  typename R::VecX adj =
      ynx.transpose() * ref.terminal_weight().cwiseProduct(yn - ref.terminal_reference());
  std::vector<typename R::VecU> g(N);
  if (adjoint) adjoint->assign(N + 1, adj);
  for (int k = N - 1; k >= 0; --k) {
    Model::stage_output(X[k].data(), U[k].data(), ref.parameters().data(),
                        ref.online_data()[k].data(), y.data(), yx.data(), yu.data());
    const typename R::VecY wr = ref.stage_weight().cwiseProduct(y - ref.stage_references()[k]);
    g[k] = yu.transpose() * wr + B[k].transpose() * adj;
    adj = yx.transpose() * wr + A[k].transpose() * adj;
    if (adjoint) (*adjoint)[k] = adj;
  }
  return g;
}

struct ActiveBounds {
  std::vector<int> lower, upper;  // per control component: number of stages at the bound
};

// Projected reduced gradient: at a lower bound only g < 0 violates optimality, at an upper
// bound only g > 0, inside any g != 0. Also counts the active control bounds.
template <class Model>
double projected_gradient(const Ref<Model>& ref, const typename Ref<Model>::Result& r,
                          ActiveBounds* active = nullptr) {
  const auto g = reduced_gradient<Model>(ref, r.U);
  constexpr double kActive = 1e-7;
  if (active) {
    active->lower.assign(Model::kNu, 0);
    active->upper.assign(Model::kNu, 0);
  }
  double worst = 0.0;
  for (int k = 0; k < Model::kN; ++k)
    for (int i = 0; i < Model::kNu; ++i) {
      const double lo = ref.control_min()[k](i), hi = ref.control_max()[k](i);
      const bool at_lo = std::isfinite(lo) && r.U[k](i) - lo <= kActive * (1.0 + std::abs(lo));
      const bool at_hi = std::isfinite(hi) && hi - r.U[k](i) <= kActive * (1.0 + std::abs(hi));
      double viol = std::abs(g[k](i));
      if (at_lo) viol = std::max(0.0, -g[k](i));
      if (at_hi) viol = std::max(0.0, g[k](i));
      worst = std::max(worst, viol);
      if (active && at_lo) ++active->lower[i];
      if (active && at_hi) ++active->upper[i];
    }
  return worst;
}

template <class Model>
double max_difference(const typename Ref<Model>::Result& a, const typename Ref<Model>::Result& b) {
  double d = 0.0;
  for (int k = 0; k <= Model::kN; ++k) {
    d = std::max(d, (a.X[k] - b.X[k]).template lpNorm<Eigen::Infinity>());
    if (k < Model::kN) d = std::max(d, (a.U[k] - b.U[k]).template lpNorm<Eigen::Infinity>());
  }
  return d;
}

template <class Model>
bool bit_identical(const typename Ref<Model>::Result& a, const typename Ref<Model>::Result& b) {
  if (a.iterations != b.iterations || a.objective != b.objective) return false;
  for (int k = 0; k <= Model::kN; ++k) {
    if (a.X[k] != b.X[k] || a.lambda[k] != b.lambda[k]) return false;
    if (k < Model::kN && a.U[k] != b.U[k]) return false;
  }
  return true;
}

void report(const char* name, int iterations, double time_us, double objective) {
  std::printf("[ipopt-reference] %-32s iterations %3d  solve %8.1f us  objective %.12g\n", name,
              iterations, time_us, objective);
  ::testing::Test::RecordProperty(std::string(name) + "_iterations", iterations);
  ::testing::Test::RecordProperty(std::string(name) + "_solve_us", static_cast<int>(time_us));
}

// The checks every solution must pass; returns the solution.
template <class Model>
typename Ref<Model>::Result solve_and_check(Ref<Model>& ref, const char* name,
                                           double gradient_tol, ActiveBounds* active = nullptr,
                                           bool state_bounds_active = false) {
  const auto r = ref.solve();
  report(name, r.iterations, r.solve_time_us, r.objective);
  EXPECT_TRUE(r.converged) << name << ": Ipopt status " << r.status;
  EXPECT_EQ(r.status, 0) << name;  // Ipopt::Solve_Succeeded
  if (r.X.size() != Model::kN + 1u || r.U.size() != static_cast<std::size_t>(Model::kN)) {
    ADD_FAILURE() << name << ": no solution returned";
    return r;
  }
  EXPECT_LT(max_defect(ref, r), 1e-9) << name;
  EXPECT_LE(max_bound_violation(ref, r), 0.0) << name;
  EXPECT_LT(r.constraint_violation, 1e-9) << name;
  EXPECT_LT(r.dual_infeasibility, 1e-9) << name;
  EXPECT_NEAR(ref.objective(r.X, r.U), r.objective, 1e-12 * (1.0 + std::abs(r.objective))) << name;
  std::printf("[ipopt-reference] %-32s defect %.2e  dual inf %.2e", name, max_defect(ref, r),
              r.dual_infeasibility);
  if (!state_bounds_active) {
    const double pg = projected_gradient(ref, r, active);
    std::printf("  projected reduced gradient %.2e", pg);
    EXPECT_LT(pg, gradient_tol) << name;
    // Without active state bounds Ipopt's equality multipliers are the co-states:
    // lambda_k = adj_k (k >= 1, from stationarity in X_k) and lambda_0 = -adj_0.
    std::vector<typename Ref<Model>::VecX> adj;
    reduced_gradient<Model>(ref, r.U, &adj);
    double scale = 1.0, err = (r.lambda[0] + adj[0]).template lpNorm<Eigen::Infinity>();
    for (int k = 0; k <= Model::kN; ++k) scale = std::max(scale, adj[k].template lpNorm<Eigen::Infinity>());
    for (int k = 1; k <= Model::kN; ++k)
      err = std::max(err, (r.lambda[k] - adj[k]).template lpNorm<Eigen::Infinity>());
    std::printf("  multiplier error %.2e", err / scale);
    EXPECT_LT(err / scale, 1e-8) << name;
  }
  std::printf("\n");
  return r;
}

// A different, infeasible start: states all at a fixed offset, controls at random
// points inside their bounds (clipped to a box where a bound is infinite).
template <class Model>
void set_other_guess(Ref<Model>& ref, double state_offset, double control_span, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> unit(0.1, 0.9);
  std::vector<typename Ref<Model>::VecX> X(Model::kN + 1,
                                           Ref<Model>::VecX::Constant(state_offset));
  std::vector<typename Ref<Model>::VecU> U(Model::kN);
  for (int k = 0; k < Model::kN; ++k)
    for (int i = 0; i < Model::kNu; ++i) {
      double lo = ref.control_min()[k](i), hi = ref.control_max()[k](i);
      if (!std::isfinite(lo)) lo = -control_span;
      if (!std::isfinite(hi)) hi = control_span;
      U[k](i) = lo + (hi - lo) * unit(rng);
    }
  ref.set_initial_guess(X, U);
}

std::string describe(const ActiveBounds& a, const std::array<const char*, 4>& names) {
  std::string s;
  for (std::size_t i = 0; i < names.size(); ++i)
    s += std::string(names[i]) + ": lower " + std::to_string(a.lower[i]) + ", upper " +
         std::to_string(a.upper[i]) + "; ";
  return s;
}

// ---------------------------------------------------------------------------------------

TEST(IpoptReference, HNmpcHoverStaysAtTrim) {
  auto ref = make_h_nmpc();
  ActiveBounds active;
  const auto r = solve_and_check(ref, "h_nmpc hover", 1e-7, &active);
  ASSERT_EQ(r.U.size(), static_cast<std::size_t>(HModel::kN));
  // Hover trim: Fz = m g cos(phi) with the low level's share, Fy balanced by the roll.
  for (int k = 0; k < HModel::kN; ++k) {
    EXPECT_NEAR(r.U[k](0), HModel::kStageReference[6], 0.01) << k;  // phi_c ~ -0.0414
    EXPECT_NEAR(r.U[k](1), 0.0, 1e-6) << k;                          // theta_c
    EXPECT_NEAR(r.U[k](2), 0.0, 1e-6) << k;                          // psi_c
    EXPECT_NEAR(r.U[k](3), HModel::kStageReference[9], 0.05) << k;   // Fz_c ~ 0.5 m g
  }
  for (int k = 0; k <= HModel::kN; ++k)
    EXPECT_LT(r.X[k].lpNorm<Eigen::Infinity>(), 1e-2) << k;  // drifts by ~6 mm in v
  for (int i = 0; i < HModel::kNu; ++i) {
    EXPECT_EQ(active.lower[i], 0) << i;
    EXPECT_EQ(active.upper[i], 0) << i;
  }
  // psi_c and the states have infinite bounds, i.e. none: their multipliers are exactly 0.
  for (int k = 0; k < HModel::kN; ++k) {
    EXPECT_EQ(r.z_lower_u[k](2), 0.0) << k;
    EXPECT_EQ(r.z_upper_u[k](2), 0.0) << k;
    EXPECT_EQ(r.z_lower_x[k + 1].lpNorm<Eigen::Infinity>(), 0.0) << k;
    EXPECT_EQ(r.z_upper_x[k + 1].lpNorm<Eigen::Infinity>(), 0.0) << k;
    EXPECT_GT(r.z_lower_u[k](3), 0.0) << k;  // finite bounds: positive multipliers
  }
}

TEST(IpoptReference, HNmpcStepInXActivatesBoundsAndIsUnique) {
  auto ref = make_h_nmpc();
  set_state_reference(ref, 0, 1.5);  // x_ref = 1.5 m at every stage and at the end
  ActiveBounds active;
  const auto r = solve_and_check(ref, "h_nmpc step x 1.5 m", 1e-7, &active);
  ASSERT_EQ(r.U.size(), static_cast<std::size_t>(HModel::kN));
  std::printf("[ipopt-reference] h_nmpc step active control bounds (stages of %d): %s\n",
              HModel::kN, describe(active, HModel::kControlNames).c_str());
  // The thrust saturates at m g (Fz_c upper bound) over the first stages; the pitch
  // peaks at ~31 deg, inside its +-45 deg bound (see HNmpcLargeStepSaturatesPitch).
  EXPECT_GT(active.upper[3], 0);
  for (int k = 0; k < HModel::kN; ++k) EXPECT_LE(r.U[k](1), kPi / 4);
  // The solution moves towards the reference.
  EXPECT_GT(r.X[HModel::kN](0), 0.0);
  EXPECT_GT(r.X[HModel::kN](3), 0.0);

  // Same solution from a different, infeasible start.
  auto other = ref;
  set_other_guess(other, 0.3, 1.0, 7);
  const auto r2 = solve_and_check(other, "h_nmpc step (other start)", 1e-7);
  std::printf("[ipopt-reference] h_nmpc step: |other start - first| = %.2e\n",
              max_difference<HModel>(r, r2));
  EXPECT_LT(max_difference<HModel>(r, r2), 1e-7);

  // Deterministic.
  const auto r3 = ref.solve();
  EXPECT_TRUE(bit_identical<HModel>(r, r3));
}

TEST(IpoptReference, HNmpcLargeStepSaturatesPitch) {
  auto ref = make_h_nmpc();
  set_state_reference(ref, 0, 3.0);  // x_ref = 3 m
  ActiveBounds active;
  const auto r = solve_and_check(ref, "h_nmpc step x 3 m", 1e-7, &active);
  ASSERT_EQ(r.U.size(), static_cast<std::size_t>(HModel::kN));
  std::printf("[ipopt-reference] h_nmpc 3 m step active control bounds (stages of %d): %s\n",
              HModel::kN, describe(active, HModel::kControlNames).c_str());
  EXPECT_GT(active.upper[1], 0);  // theta_c at +45 deg
  EXPECT_GT(active.upper[3], 0);  // Fz_c at m g
  // On the bound up to the interior point's last barrier step (bound_relax_factor = 0:
  // never outside it).
  std::printf("[ipopt-reference] h_nmpc 3 m step: pi/4 - theta_c[0] = %.2e\n", kPi / 4 - r.U[0](1));
  EXPECT_NEAR(r.U[0](1), kPi / 4, 1e-10);
  EXPECT_LE(r.U[0](1), kPi / 4);
  auto other = ref;
  set_other_guess(other, -0.2, 0.5, 5);
  const auto r2 = solve_and_check(other, "h_nmpc step x 3 m (other start)", 1e-7);
  EXPECT_LT(max_difference<HModel>(r, r2), 1e-7);
}

TEST(IpoptReference, HNmpcStateBoundChangedByCaller) {
  auto ref = make_h_nmpc();
  set_state_reference(ref, 0, 1.5);
  // Limit the body-frame forward speed u to 0.5 m/s on nodes 1..N.
  Ref<HModel>::VecX xmin = Ref<HModel>::VecX::Constant(-HModel::kInf);
  Ref<HModel>::VecX xmax = Ref<HModel>::VecX::Constant(HModel::kInf);
  xmax(3) = 0.5;
  ref.set_state_bounds(xmin, xmax);
  const auto r = solve_and_check(ref, "h_nmpc step, u <= 0.5 m/s", 0.0, nullptr, true);
  ASSERT_EQ(r.X.size(), HModel::kN + 1u);
  int at_bound = 0;
  for (int k = 1; k <= HModel::kN; ++k) at_bound += (0.5 - r.X[k](3) < 1e-7) ? 1 : 0;
  std::printf("[ipopt-reference] h_nmpc step with u <= 0.5: %d nodes at the bound\n", at_bound);
  EXPECT_GT(at_bound, 0);
  auto other = ref;
  set_other_guess(other, 0.1, 1.0, 11);
  const auto r2 = solve_and_check(other, "h_nmpc u <= 0.5 (other start)", 0.0, nullptr, true);
  EXPECT_LT(max_difference<HModel>(r, r2), 1e-7);
}

TEST(IpoptReference, LNmpcRollStep) {
  auto ref = make_l_nmpc();
  set_state_reference(ref, 0, 0.3);  // phi_ref = 0.3 rad
  ActiveBounds active;
  const auto r = solve_and_check(ref, "l_nmpc roll step 0.3 rad", 1e-7, &active);
  ASSERT_EQ(r.U.size(), static_cast<std::size_t>(LModel::kN));
  std::printf("[ipopt-reference] l_nmpc step active control bounds (stages of %d): %s\n",
              LModel::kN, describe(active, LModel::kControlNames).c_str());
  // The roll moves towards the reference: positive roll needs tau_x = F2 l4 - F1 l2 > 0.
  EXPECT_GT(r.X[LModel::kN](0), 0.0);
  EXPECT_GT(r.U[0](1), r.U[0](0));

  auto other = ref;
  set_other_guess(other, -0.05, 1.0, 3);
  const auto r2 = solve_and_check(other, "l_nmpc roll step (other start)", 1e-7);
  std::printf("[ipopt-reference] l_nmpc step: |other start - first| = %.2e\n",
              max_difference<LModel>(r, r2));
  EXPECT_LT(max_difference<LModel>(r, r2), 1e-7);

  const auto r3 = ref.solve();
  EXPECT_TRUE(bit_identical<LModel>(r, r3));
}

TEST(IpoptReference, RejectsBadSizes) {
  Ref<HModel> ref;
  EXPECT_THROW(ref.set_initial_guess(std::vector<Ref<HModel>::VecX>(3),
                                     std::vector<Ref<HModel>::VecU>(HModel::kN)),
               std::invalid_argument);
  EXPECT_THROW(ref.set_online_data(HModel::kN + 1, Ref<HModel>::VecOd::Zero()), std::out_of_range);
  EXPECT_THROW(ref.set_stage_reference(-1, Ref<HModel>::VecY::Zero()), std::out_of_range);
}

}  // namespace
