// Explicit Runge-Kutta 4 integrator of a generated model over one shooting
// interval, with forward sensitivities.
//
// The sensitivities are the exact derivative of the discrete map (the RK4
// scheme differentiated step by step, "internal numerical differentiation"),
// not an approximation of the continuous one, so Newton-type solvers built on
// them converge to the solution of the discretised problem.
//
// Model is a class emitted by nmpc-codegen (see <name>_model.hpp): it supplies
// kNx, kNu, kNp, kNod, kIntervalS, kIntegratorSteps, the sparsity patterns and
// the static functions dynamics() and dynamics_jacobian().
#pragma once

#include <Eigen/Core>

#include <array>
#include <utility>

namespace nmpc {

template <class Model>
class Rk4Integrator {
 public:
  static constexpr int NX = Model::kNx;
  static constexpr int NU = Model::kNu;
  static constexpr int NP = Model::kNp;
  static constexpr int NOD = Model::kNod;
  static constexpr int kSteps = Model::kIntegratorSteps;
  static constexpr double kIntervalS = Model::kIntervalS;

  using VecX = Eigen::Matrix<double, NX, 1>;
  using VecU = Eigen::Matrix<double, NU, 1>;
  using VecP = Eigen::Matrix<double, NP, 1>;
  using VecOd = Eigen::Matrix<double, NOD, 1>;
  using MatXX = Eigen::Matrix<double, NX, NX>;
  using MatXU = Eigen::Matrix<double, NX, NU>;
  using MatXP = Eigen::Matrix<double, NX, NP>;

  Rk4Integrator() {
    // The generated Jacobians write their structural non-zeros only.
    fx_.setZero();
    fu_.setZero();
    fp_.setZero();
  }

  // x_next = F(x, u, p, od): the interval kIntervalS in kSteps RK4 steps.
  static void simulate(const VecX& x, const VecU& u, const VecP& p, const VecOd& od, VecX& x_next) {
    constexpr double h = kIntervalS / kSteps;
    VecX xi = x, k1, k2, k3, k4, tmp;
    for (int s = 0; s < kSteps; ++s) {
      f(xi, u, p, od, k1);
      tmp = xi + (0.5 * h) * k1;
      f(tmp, u, p, od, k2);
      tmp = xi + (0.5 * h) * k2;
      f(tmp, u, p, od, k3);
      tmp = xi + h * k3;
      f(tmp, u, p, od, k4);
      xi += (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
    x_next = xi;
  }

  // x_next = F(x, u, p, od) with A = dF/dx and B = dF/du.
  void integrate(const VecX& x, const VecU& u, const VecP& p, const VecOd& od, VecX& x_next,
                 MatXX& A, MatXU& B) {
    run<false>(x, u, p, od, x_next, A, B, nullptr);
  }

  // As integrate(), also with P = dF/dp.
  void integrate(const VecX& x, const VecU& u, const VecP& p, const VecOd& od, VecX& x_next,
                 MatXX& A, MatXU& B, MatXP& P) {
    run<true>(x, u, p, od, x_next, A, B, &P);
  }

 private:
  static void f(const VecX& x, const VecU& u, const VecP& p, const VecOd& od, VecX& out) {
    Model::dynamics(x.data(), u.data(), p.data(), od.data(), out.data());
  }

  // One stage: k = f(x), K = d k / d(x0, u[, p]) given S = d x / d(x0, u[, p]).
  template <bool kParams>
  void stage(const VecX& x, const VecU& u, const VecP& p, const VecOd& od, const MatXX& Sx,
             const MatXU& Su, const MatXP& Sp, VecX& k, MatXX& Kx, MatXU& Ku, MatXP& Kp) {
    Model::dynamics_jacobian(x.data(), u.data(), p.data(), od.data(), c_.data(), k.data(),
                             fx_.data(), fu_.data(), fp_.data());
    Kx.setZero();
    add_fx_times(Sx, Kx, std::make_index_sequence<Model::kFxNnz>{});
    Ku = fu_;
    add_fx_times(Su, Ku, std::make_index_sequence<Model::kFxNnz>{});
    if constexpr (kParams && NP > 0) {
      Kp = fp_;
      add_fx_times(Sp, Kp, std::make_index_sequence<Model::kFxNnz>{});
    }
  }

  // out += f_x * S over the structural non-zeros of f_x only, unrolled at
  // compile time (f_x of these models is 40-60 % zeros).
  template <class MatS, class MatOut, std::size_t... I>
  void add_fx_times(const MatS& S, MatOut& out, std::index_sequence<I...>) const {
    (add_scaled_row<Model::kFxRows[I], Model::kFxCols[I]>(S, out), ...);
  }
  // out.row(R) += f_x(R, C) * S.row(C), as scalar code (rows of column-major
  // matrices are strided; Eigen's row expressions would not be inlined).
  template <int R, int C, class MatS, class MatOut>
  void add_scaled_row(const MatS& S, MatOut& out) const {
    const double a = fx_(R, C);
    for (int j = 0; j < MatS::ColsAtCompileTime; ++j) out(R, j) += a * S(C, j);
  }

  template <bool kParams>
  void run(const VecX& x, const VecU& u, const VecP& p, const VecOd& od, VecX& x_next, MatXX& A,
           MatXU& B, MatXP* P) {
    constexpr double h = kIntervalS / kSteps;
    // u, p and od are held over the interval: their subexpressions once.
    Model::interval_constants(u.data(), p.data(), od.data(), c_.data());
    VecX xi = x;
    A.setIdentity();
    B.setZero();
    Sp_.setZero();
    for (int s = 0; s < kSteps; ++s) {
      stage<kParams>(xi, u, p, od, A, B, Sp_, k1_, Kx1_, Ku1_, Kp1_);
      xt_ = xi + (0.5 * h) * k1_;
      Sxt_ = A + (0.5 * h) * Kx1_;
      Sut_ = B + (0.5 * h) * Ku1_;
      if constexpr (kParams && NP > 0) Spt_ = Sp_ + (0.5 * h) * Kp1_;
      stage<kParams>(xt_, u, p, od, Sxt_, Sut_, Spt_, k2_, Kx2_, Ku2_, Kp2_);
      xt_ = xi + (0.5 * h) * k2_;
      Sxt_ = A + (0.5 * h) * Kx2_;
      Sut_ = B + (0.5 * h) * Ku2_;
      if constexpr (kParams && NP > 0) Spt_ = Sp_ + (0.5 * h) * Kp2_;
      // Accumulate the weighted sum as we go: k1 + 2 k2 (+ 2 k3 + k4 below).
      k1_ += 2.0 * k2_;
      Kx1_ += 2.0 * Kx2_;
      Ku1_ += 2.0 * Ku2_;
      if constexpr (kParams && NP > 0) Kp1_ += 2.0 * Kp2_;
      stage<kParams>(xt_, u, p, od, Sxt_, Sut_, Spt_, k2_, Kx2_, Ku2_, Kp2_);
      xt_ = xi + h * k2_;
      Sxt_ = A + h * Kx2_;
      Sut_ = B + h * Ku2_;
      if constexpr (kParams && NP > 0) Spt_ = Sp_ + h * Kp2_;
      k1_ += 2.0 * k2_;
      Kx1_ += 2.0 * Kx2_;
      Ku1_ += 2.0 * Ku2_;
      if constexpr (kParams && NP > 0) Kp1_ += 2.0 * Kp2_;
      stage<kParams>(xt_, u, p, od, Sxt_, Sut_, Spt_, k2_, Kx2_, Ku2_, Kp2_);
      xi += (h / 6.0) * (k1_ + k2_);
      A += (h / 6.0) * (Kx1_ + Kx2_);
      B += (h / 6.0) * (Ku1_ + Ku2_);
      if constexpr (kParams && NP > 0) Sp_ += (h / 6.0) * (Kp1_ + Kp2_);
    }
    x_next = xi;
    if constexpr (kParams && NP > 0) *P = Sp_;
  }

  std::array<double, (Model::kNumIntervalConstants > 0 ? Model::kNumIntervalConstants : 1)> c_{};
  MatXX fx_;
  MatXU fu_;
  MatXP fp_;
  VecX k1_, k2_, xt_;
  MatXX Kx1_, Kx2_, Sxt_;
  MatXU Ku1_, Ku2_, Sut_;
  MatXP Kp1_, Kp2_, Sp_, Spt_;
};

}  // namespace nmpc
