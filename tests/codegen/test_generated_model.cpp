// The generated model functions of the shipped problems: the spec's test
// vector and hover trim, an independent implementation, the Jacobians against
// central differences, the cascade levels' consistency, no allocation.
#include "allocation_counter.hpp"
#include "spec_model.hpp"

#include "h_nmpc_model.hpp"
#include "l_nmpc_model.hpp"
#include "nmhe_model.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <random>
#include <vector>

namespace {

using Full = nmpc_generated::nmhe::Model;  // 12 states + KF/KF0, Ktau/Ktau0
using High = nmpc_generated::h_nmpc::Model;
using Low = nmpc_generated::l_nmpc::Model;

constexpr double kKF = 6.85e-6;
constexpr double kKtau = 3.35e-7;

// disturbance: Fd_x, Fd_y [N] (F_E), Md_x, Md_y [N m] (F_B), the NMHE's states 14-17.
std::array<double, 12> full_dynamics(const std::array<double, 12>& x, const std::array<double, 4>& u,
                                     double KF = kKF, double Ktau = kKtau,
                                     const std::array<double, 4>& disturbance = {}) {
  std::array<double, Full::kNx> xs{};
  for (int i = 0; i < 12; ++i) xs[i] = x[i];
  xs[12] = KF / Full::kStateScale[12];
  xs[13] = Ktau / Full::kStateScale[13];
  for (int i = 0; i < 4; ++i) xs[14 + i] = disturbance[i] / Full::kStateScale[14 + i];
  std::array<double, Full::kNx> f{};
  Full::dynamics(xs.data(), u.data(), nullptr, nullptr, f.data());
  std::array<double, 12> out{};
  for (int i = 0; i < 12; ++i) out[i] = f[i];
  return out;
}

TEST(GeneratedModel, ReproducesSpecTestVector) {
  const std::array<double, 12> x = {0.1, -0.2, 1.3, 0.4, -0.3, 0.2, 0.05, -0.08, 0.3, 0.2, -0.1, 0.15};
  const std::array<double, 4> u = {800, 870, 760, 0.2};
  const std::array<double, 12> expected = {0.458306354869,  -0.18232541649,  0.216131273971,
                                           -0.808963147838, -1.06541814123,  -0.223417305043,
                                           0.188390051766,  -0.10737190143,  0.145279267899,
                                           49.8338399018,   -0.0926777125879, -27.7612850018};
  const auto f = full_dynamics(x, u);
  for (int i = 0; i < 12; ++i) {
    EXPECT_NEAR(f[i], expected[i], 1e-10 * std::fabs(expected[i])) << "xdot[" << i << "]";
  }
}

// The spec's trim is rounded (Omega to 1e-3 rad/s, mu to 1e-4 rad), which alone
// leaves angular accelerations of a few 1e-3 rad/s^2. So: linear accelerations
// below 1e-3 at the spec's values, and the exact trim (Newton on the generated
// model) lies within the spec's rounding, with every acceleration below 1e-9.
TEST(GeneratedModel, HoverTrimHasNoAcceleration) {
  const std::array<double, 5> spec_trim = {839.795, 853.402, 769.928, 0.1414, -0.04130};
  auto accelerations = [](const std::array<double, 5>& t) {
    const std::array<double, 12> x = {0, 0, 1.5, 0, 0, 0, t[4], 0, 0, 0, 0, 0};
    const auto f = full_dynamics(x, {t[0], t[1], t[2], t[3]});
    return Eigen::Matrix<double, 5, 1>(f[4], f[5], f[9], f[10], f[11]);  // udot is 0 at theta = 0
  };
  const auto x = std::array<double, 12>{0, 0, 1.5, 0, 0, 0, spec_trim[4], 0, 0, 0, 0, 0};
  const auto f_spec = full_dynamics(x, {spec_trim[0], spec_trim[1], spec_trim[2], spec_trim[3]});
  for (int i : {3, 4, 5}) EXPECT_LT(std::fabs(f_spec[i]), 1e-3) << "xdot[" << i << "]";

  Eigen::Matrix<double, 5, 1> t = Eigen::Map<const Eigen::Matrix<double, 5, 1>>(spec_trim.data());
  for (int iteration = 0; iteration < 20; ++iteration) {
    std::array<double, 5> ta;
    Eigen::Map<Eigen::Matrix<double, 5, 1>>(ta.data()) = t;
    const auto r = accelerations(ta);
    Eigen::Matrix<double, 5, 5> J;
    for (int j = 0; j < 5; ++j) {
      auto tp = ta, tm = ta;
      const double h = 1e-6 * std::max(1.0, std::fabs(ta[j]));
      tp[j] += h;
      tm[j] -= h;
      J.col(j) = (accelerations(tp) - accelerations(tm)) / (2 * h);
    }
    t -= J.partialPivLu().solve(r);
  }
  std::array<double, 5> trim;
  Eigen::Map<Eigen::Matrix<double, 5, 1>>(trim.data()) = t;
  EXPECT_LT(accelerations(trim).cwiseAbs().maxCoeff(), 1e-9);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(trim[i], spec_trim[i], 5e-3) << "Omega" << i + 1;
  EXPECT_NEAR(trim[3], spec_trim[3], 5e-5) << "mu";
  EXPECT_NEAR(trim[4], spec_trim[4], 5e-5) << "phi";  // exact: -0.041330
}

struct Sampler {
  std::mt19937_64 rng{12345};
  double operator()(double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng); }
};

std::array<double, 12> random_state(Sampler& s) {
  std::array<double, 12> x{};
  for (int i = 0; i < 3; ++i) x[i] = s(-5, 5);
  for (int i = 3; i < 6; ++i) x[i] = s(-3, 3);
  for (int i = 6; i < 9; ++i) x[i] = s(-0.7, 0.7);
  for (int i = 9; i < 12; ++i) x[i] = s(-2, 2);
  return x;
}

std::array<double, 4> random_input(Sampler& s) {
  return {s(200, 1000), s(200, 1000), s(200, 1000), s(-0.5, 0.5)};
}

TEST(GeneratedModel, AgreesWithIndependentImplementation) {
  Sampler s;
  double worst = 0;
  for (int trial = 0; trial < 1000; ++trial) {
    const auto x = random_state(s);
    const auto u = random_input(s);
    const double KF = s(4e-6, 1e-5), Ktau = s(2e-7, 6e-7);
    const auto f = full_dynamics(x, u, KF, Ktau);
    const spec::Vec12 ref = spec::dynamics(Eigen::Map<const spec::Vec12>(x.data()),
                                           Eigen::Map<const spec::Vec4>(u.data()), KF, Ktau);
    for (int i = 0; i < 12; ++i) {
      const double err = std::fabs(f[i] - ref(i)) / (1.0 + std::fabs(ref(i)));
      worst = std::max(worst, err);
      ASSERT_LT(err, 1e-11) << "trial " << trial << " xdot[" << i << "]";
    }
  }
  std::cout << "largest relative difference: " << worst << "\n";
}

// Jacobians of every generated function against central differences, and the
// sparsity pattern: entries outside it must be zero.
template <class M>
struct Point {
  std::array<double, M::kNx> x{};
  std::array<double, M::kNu> u{};
  std::array<double, M::kNp> p{};
  std::array<double, M::kNod> od{};
};

template <class M, size_t NOut, class Eval, size_t NIn, size_t NJ>
void check_jacobian(const char* what, Eval eval, std::array<double, NIn> at,
                    const std::array<double, NJ>& jac, int nnz, const uint16_t* rows,
                    const uint16_t* cols) {
  static_assert(NJ == NOut * NIn);
  std::array<bool, NOut * NIn> in_pattern{};
  for (int k = 0; k < nnz; ++k) in_pattern[cols[k] * NOut + rows[k]] = true;
  for (size_t j = 0; j < NIn; ++j) {
    const double h = 1e-6 * std::max(1.0, std::fabs(at[j]));
    auto plus = at, minus = at;
    plus[j] += h;
    minus[j] -= h;
    const std::array<double, NOut> fp = eval(plus), fm = eval(minus);
    for (size_t i = 0; i < NOut; ++i) {
      const double fd = (fp[i] - fm[i]) / (2 * h);
      const double an = jac[j * NOut + i];
      EXPECT_NEAR(an, fd, 1e-6 * (1.0 + std::fabs(fd))) << M::kName << " " << what << "(" << i << "," << j << ")";
      if (!in_pattern[j * NOut + i]) {
        EXPECT_EQ(an, 0.0) << "written outside the pattern";
        EXPECT_LT(std::fabs(fd), 1e-7) << M::kName << " " << what << " pattern misses (" << i << "," << j << ")";
      }
    }
  }
}

template <class M>
void check_all_jacobians(const Point<M>& pt) {
  std::array<double, M::kNx> f{};
  std::array<double, M::kNx * M::kNx> fx{};
  std::array<double, M::kNx * M::kNu> fu{};
  std::array<double, M::kNx * M::kNp> fp{};
  M::dynamics_jacobian(pt.x.data(), pt.u.data(), pt.p.data(), pt.od.data(), f.data(), fx.data(),
                       fu.data(), fp.data());
  std::array<double, M::kNx> f_plain{};
  M::dynamics(pt.x.data(), pt.u.data(), pt.p.data(), pt.od.data(), f_plain.data());
  for (int i = 0; i < M::kNx; ++i) EXPECT_NEAR(f[i], f_plain[i], 1e-13 * (1 + std::fabs(f[i])));

  auto dyn_x = [&](const std::array<double, M::kNx>& x) {
    std::array<double, M::kNx> out{};
    M::dynamics(x.data(), pt.u.data(), pt.p.data(), pt.od.data(), out.data());
    return out;
  };
  auto dyn_u = [&](const std::array<double, M::kNu>& u) {
    std::array<double, M::kNx> out{};
    M::dynamics(pt.x.data(), u.data(), pt.p.data(), pt.od.data(), out.data());
    return out;
  };
  auto dyn_p = [&](const std::array<double, M::kNp>& p) {
    std::array<double, M::kNx> out{};
    M::dynamics(pt.x.data(), pt.u.data(), p.data(), pt.od.data(), out.data());
    return out;
  };
  check_jacobian<M, M::kNx>("f_x", dyn_x, pt.x, fx, M::kFxNnz, M::kFxRows.data(), M::kFxCols.data());
  check_jacobian<M, M::kNx>("f_u", dyn_u, pt.u, fu, M::kFuNnz, M::kFuRows.data(), M::kFuCols.data());
  check_jacobian<M, M::kNx>("f_p", dyn_p, pt.p, fp, M::kFpNnz, M::kFpRows.data(), M::kFpCols.data());

  std::array<double, M::kNy> y{};
  std::array<double, M::kNy * M::kNx> yx{};
  std::array<double, M::kNy * M::kNu> yu{};
  M::stage_output(pt.x.data(), pt.u.data(), pt.p.data(), pt.od.data(), y.data(), yx.data(), yu.data());
  std::array<double, M::kNy * M::kNx> scratch_x{};
  std::array<double, M::kNy * M::kNu> scratch_u{};
  auto out_x = [&](const std::array<double, M::kNx>& x) {
    std::array<double, M::kNy> out{};
    M::stage_output(x.data(), pt.u.data(), pt.p.data(), pt.od.data(), out.data(), scratch_x.data(), scratch_u.data());
    return out;
  };
  auto out_u = [&](const std::array<double, M::kNu>& u) {
    std::array<double, M::kNy> out{};
    M::stage_output(pt.x.data(), u.data(), pt.p.data(), pt.od.data(), out.data(), scratch_x.data(), scratch_u.data());
    return out;
  };
  check_jacobian<M, M::kNy>("y_x", out_x, pt.x, yx, M::kYxNnz, M::kYxRows.data(), M::kYxCols.data());
  check_jacobian<M, M::kNy>("y_u", out_u, pt.u, yu, M::kYuNnz, M::kYuRows.data(), M::kYuCols.data());

  std::array<double, M::kNyN> yN{};
  std::array<double, M::kNyN * M::kNx> yNx{}, scratch_N{};
  M::terminal_output(pt.x.data(), pt.p.data(), pt.od.data(), yN.data(), yNx.data());
  auto outN = [&](const std::array<double, M::kNx>& x) {
    std::array<double, M::kNyN> out{};
    M::terminal_output(x.data(), pt.p.data(), pt.od.data(), out.data(), scratch_N.data());
    return out;
  };
  check_jacobian<M, M::kNyN>("yN_x", outN, pt.x, yNx, M::kYNxNnz, M::kYNxRows.data(), M::kYNxCols.data());
}

TEST(GeneratedModel, JacobiansMatchCentralDifferences) {
  Sampler s;
  for (int trial = 0; trial < 20; ++trial) {
    const auto x12 = random_state(s);
    const auto u4 = random_input(s);
    Point<Full> full;
    for (int i = 0; i < 12; ++i) full.x[i] = x12[i];
    full.x[12] = s(0.6, 1.4);
    full.x[13] = s(0.7, 1.7);
    for (int i = 14; i < 16; ++i) full.x[i] = s(-3, 3);
    for (int i = 16; i < 18; ++i) full.x[i] = s(-0.5, 0.5);
    full.u = u4;
    check_all_jacobians(full);

    Point<High> high;
    for (int i = 0; i < 6; ++i) high.x[i] = x12[i];
    high.u = {s(-0.7, 0.7), s(-0.7, 0.7), s(-0.7, 0.7), s(0.5, 13)};
    high.p = {s(4e-6, 1e-5)};
    high.od = {s(-2, 2), s(-2, 2), s(-2, 2), s(-0.4, 0.4), s(0, 700), s(0, 700), s(0, 700), s(-3, 3), s(-3, 3)};
    check_all_jacobians(high);

    Point<Low> low;
    for (int i = 0; i < 6; ++i) low.x[i] = x12[6 + i];
    low.u = {s(0, 700), s(0, 700), s(0, 700), s(-0.4, 0.4)};
    low.p = {s(4e-6, 1e-5), s(2e-7, 6e-7)};
    low.od = {s(0, 700), s(0, 700), s(0, 700), s(-0.5, 0.5), s(-0.5, 0.5)};
    check_all_jacobians(low);
  }
}

// With the allocation of eq. (19) and the summed thrust shares, each level's
// model is the full model restricted to its states (spec: consistent models).
TEST(GeneratedModel, CascadeLevelsAreConsistentWithFullModel) {
  Sampler s;
  for (int trial = 0; trial < 200; ++trial) {
    const auto x = random_state(s);
    const double KF = s(4e-6, 1e-5), Ktau = s(2e-7, 6e-7);
    const double Fz_hi = s(1, 13), mu = s(-0.4, 0.4);
    const std::array<double, 3> lo = {s(0, 700), s(0, 700), s(0, 700)};
    const std::array<double, 3> hi = {std::sqrt(Fz_hi / (3 * KF)), std::sqrt(Fz_hi / (3 * KF)),
                                      std::sqrt(Fz_hi / (3 * KF * std::cos(mu)))};
    std::array<double, 4> u{};
    for (int i = 0; i < 3; ++i) u[i] = std::sqrt(hi[i] * hi[i] + lo[i] * lo[i]);
    u[3] = mu;
    // The NMHE's disturbance estimates reach each level as online data.
    const std::array<double, 4> d = {s(-3, 3), s(-3, 3), s(-0.5, 0.5), s(-0.5, 0.5)};
    const auto f = full_dynamics(x, u, KF, Ktau, d);

    const std::array<double, 6> xh = {x[0], x[1], x[2], x[3], x[4], x[5]};
    const std::array<double, 4> uh = {x[6], x[7], x[8], Fz_hi};
    const std::array<double, 1> ph = {KF};
    const std::array<double, High::kNod> odh = {x[9], x[10], x[11], mu, lo[0], lo[1], lo[2], d[0], d[1]};
    std::array<double, 6> fh{};
    High::dynamics(xh.data(), uh.data(), ph.data(), odh.data(), fh.data());
    for (int i = 0; i < 6; ++i) ASSERT_NEAR(fh[i], f[i], 1e-9 * (1 + std::fabs(f[i]))) << "H-NMPC " << i;

    const std::array<double, 6> xl = {x[6], x[7], x[8], x[9], x[10], x[11]};
    const std::array<double, 4> ul = {lo[0], lo[1], lo[2], mu};
    const std::array<double, 2> pl = {KF, Ktau};
    std::array<double, 6> fl{};
    const std::array<double, Low::kNod> odl = {hi[0], hi[1], hi[2], d[2], d[3]};
    Low::dynamics(xl.data(), ul.data(), pl.data(), odl.data(), fl.data());
    for (int i = 0; i < 6; ++i) ASSERT_NEAR(fl[i], f[6 + i], 1e-9 * (1 + std::fabs(f[6 + i]))) << "L-NMPC " << i;
  }
}

TEST(GeneratedModel, FunctionsDoNotAllocate) {
  Point<Full> pt;
  pt.x[12] = pt.x[13] = 1.0;
  pt.u = {800, 800, 700, 0.1};
  std::array<double, Full::kNx> f{};
  std::array<double, Full::kNx * Full::kNx> fx{};
  std::array<double, Full::kNx * Full::kNu> fu{};
  std::array<double, Full::kNy> y{};
  std::array<double, Full::kNy * Full::kNx> yx{};
  std::array<double, Full::kNy * Full::kNu> yu{};
  std::array<double, Full::kNyN * Full::kNx> yNx{};
  nmpc::test::AllocationScope scope;
  for (int i = 0; i < 100; ++i) {
    Full::dynamics(pt.x.data(), pt.u.data(), nullptr, nullptr, f.data());
    Full::dynamics_jacobian(pt.x.data(), pt.u.data(), nullptr, nullptr, f.data(), fx.data(), fu.data(), nullptr);
    Full::stage_output(pt.x.data(), pt.u.data(), nullptr, nullptr, y.data(), yx.data(), yu.data());
    Full::terminal_output(pt.x.data(), nullptr, nullptr, y.data(), yNx.data());
  }
  EXPECT_EQ(scope.count(), 0u);
  // The counter itself works: a vector allocates.
  {
    nmpc::test::AllocationScope probe;
    std::vector<double> v(100);
    EXPECT_GT(probe.count(), 0u);
  }
}

TEST(GeneratedModel, HeaderConstantsFollowConfig) {
  EXPECT_EQ(High::kNx, 6);
  EXPECT_EQ(High::kNu, 4);
  EXPECT_EQ(High::kN, 30);
  EXPECT_EQ(High::kIntegratorSteps, 2);
  EXPECT_DOUBLE_EQ(High::kIntervalS, 0.01);
  EXPECT_DOUBLE_EQ(High::kStageReference[9], 0.5 * 1.412 * 9.81);
  EXPECT_DOUBLE_EQ(High::kControlMax[0], M_PI / 4);
  EXPECT_DOUBLE_EQ(High::kControlMin[3], 0.01 * 1.412 * 9.81);
  EXPECT_DOUBLE_EQ(Low::kControlMax[3], 25 * M_PI / 180);
  EXPECT_DOUBLE_EQ(Low::kStageWeight[7], 1.3e-4);
  EXPECT_DOUBLE_EQ(Full::kStateScale[12], 6.85e-6);
  EXPECT_DOUBLE_EQ(Full::kStateMin[12], 4.11e-6 / 6.85e-6);
  EXPECT_DOUBLE_EQ(Full::kArrivalPrior[13], 3e-7 / 3.35e-7);
  EXPECT_DOUBLE_EQ(Full::kStageWeight[15], 1 / (0.002 * 0.002));
  EXPECT_STREQ(Low::kControlNames[3], "mu");
  EXPECT_STREQ(High::kControlUnits[3], "N");
}

}  // namespace
