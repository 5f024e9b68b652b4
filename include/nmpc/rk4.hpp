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
// the static functions dynamics() and dynamics_jacobian(). The integrator
// computes in the Model's scalar (ModelScalar, scalar_traits.hpp: float for a
// model generated with `scalar: float`, else double).
#pragma once

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <type_traits>
#include <utility>

#include "nmpc/dense_kernels.hpp"  // the padding rule
#include "nmpc/memory_layout.hpp"
#include "nmpc/model_traits.hpp"
#include "nmpc/scalar_traits.hpp"

namespace nmpc {

// Structural sparsity of the sensitivities S = d x(t) / d v of the model's
// flow with respect to a seed v (x0, u or p): S(i, j) can be non-zero only if
// state i depends on seed j through a chain of f_x non-zeros, i.e. the
// transitive closure of f_x's pattern applied to the seed's pattern (the
// identity for x0, f_u's for u, f_p's for p). Any Runge-Kutta scheme keeps
// its stage sensitivities inside it, so products with S skip the rest.
template <class Model, int NCOL>
struct SensitivityPattern {
  static constexpr int NX = Model::kNx;
  // value[i * NCOL + j]: whether S(i, j) is structurally non-zero.
  using Table = std::array<bool, static_cast<std::size_t>(NX * (NCOL > 0 ? NCOL : 1))>;

  template <std::size_t NNZ>
  static constexpr Table closure(bool identity_seed, const std::array<std::uint16_t, NNZ>& seed_rows,
                                 const std::array<std::uint16_t, NNZ>& seed_cols) {
    Table t{};
    if (identity_seed) {
      for (int i = 0; i < NX && i < NCOL; ++i) t[static_cast<std::size_t>(i * NCOL + i)] = true;
    }
    for (std::size_t k = 0; k < NNZ; ++k) t[static_cast<std::size_t>(seed_rows[k] * NCOL + seed_cols[k])] = true;
    // S' = f_x S: propagate until nothing changes (at most NX rounds).
    for (bool changed = true; changed;) {
      changed = false;
      for (std::size_t k = 0; k < static_cast<std::size_t>(Model::kFxNnz); ++k) {
        const int r = Model::kFxRows[k], c = Model::kFxCols[k];
        for (int j = 0; j < NCOL; ++j) {
          const auto to = static_cast<std::size_t>(r * NCOL + j);
          if (t[static_cast<std::size_t>(c * NCOL + j)] && !t[to]) {
            t[to] = true;
            changed = true;
          }
        }
      }
    }
    return t;
  }
};

template <class Model>
class Rk4Integrator {
 public:
  using Types = ModelTypes<Model>;
  using Scalar = typename Types::Scalar;
  static constexpr int NX = Types::NX, NU = Types::NU, NP = Types::NP, NOD = Types::NOD;
  using VecX = typename Types::VecX;
  using VecU = typename Types::VecU;
  using VecP = typename Types::VecP;
  using VecOd = typename Types::VecOd;
  using MatXX = typename Types::MatXX;
  using MatXU = typename Types::MatXU;
  using MatXP = typename Types::MatXP;
  static constexpr int kSteps = Model::kIntegratorSteps;
  static constexpr double kIntervalS = Model::kIntervalS;

  Rk4Integrator() {
    // The generated Jacobians write their structural non-zeros only.
    fx_.setZero();
    fu_.setZero();
    fp_.setZero();
    // Their padding columns must stay zero; stage() writes the others.
    Ku1_.setZero();
    Ku2_.setZero();
    Kp1_.setZero();
    Kp2_.setZero();
  }

  // x_next = F(x, u, p, od): the interval kIntervalS in kSteps RK4 steps.
  static void simulate(const VecX& x, const VecU& u, const VecP& p, const VecOd& od, VecX& x_next) {
    constexpr Scalar h = static_cast<Scalar>(kIntervalS / kSteps);
    VecX xi = x, k1, k2, k3, k4, tmp;
    for (int s = 0; s < kSteps; ++s) {
      f(xi, u, p, od, k1);
      tmp = xi + (Scalar(0.5) * h) * k1;
      f(tmp, u, p, od, k2);
      tmp = xi + (Scalar(0.5) * h) * k2;
      f(tmp, u, p, od, k3);
      tmp = xi + h * k3;
      f(tmp, u, p, od, k4);
      xi += (h / Scalar(6)) * (k1 + Scalar(2) * k2 + Scalar(2) * k3 + k4);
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

  // Bytes per data member (memory_layout.hpp).
  template <class V>
  static void layout(V& v) {
    layout_member<decltype(c_)>(v, "c_ (interval constants)");
    layout_group(v, "fx_, fu_, fp_", sizeof(fx_) + sizeof(fu_) + sizeof(fp_));
    layout_group(v, "k1_, k2_, xt_", 3 * sizeof(k1_));
    layout_group(v, "Sx_, Kx1_, Kx2_, Sxt_", 4 * sizeof(Sx_));
    layout_group(v, "Su_, Ku1_, Ku2_, Sut_", 4 * sizeof(Su_));
    layout_group(v, "Sp_, Kp1_, Kp2_, Spt_", 4 * sizeof(Sp_));
  }

 private:
  static void f(const VecX& x, const VecU& u, const VecP& p, const VecOd& od, VecX& out) {
    Model::dynamics(x.data(), u.data(), p.data(), od.data(), out.data());
  }

  // The sensitivities are kept row-major with their columns padded to whole
  // SIMD packets (zero columns), so f_x * S is a sum of scaled contiguous rows,
  // f_x(R, C) * S.row(C), one vector operation each, over f_x's structural
  // non-zeros and the rows of S that can be non-zero. The state sensitivity
  // too, although part of it is structurally zero (its pattern is the
  // transitive closure of f_x's): scalar code on that pattern was slower
  // (nmpc-bench preparation with this layout and stage() inlined: H-NMPC
  // 20.9 -> 18.4 us, L-NMPC 22.0 -> 20.1 us).
  // Without SIMD (Eigen does not vectorise this Scalar: a Cortex-M7) a row
  // operation is scalar code over padding and structural zeros alike, so the
  // column-major layout and the pattern are kept (the Cortex-M7 L-NMPC:
  // 1 097 640 -> 733 120 instructions a step, median of the replay).
  static constexpr bool kSimd = kSimdScalar<Scalar>;
  static constexpr int padded(int c) { return simd_padded<Scalar>(c); }
  template <int C>
  using Sens = Eigen::Matrix<Scalar, NX, padded(C), (kSimd && padded(C) > 1 ? Eigen::RowMajor : Eigen::ColMajor)>;
  // Row-major up to 8 states (one packet per row); the NMHE's 14 (padded to
  // 16) was slower so (preparation 218 -> 233 us): column-major, scalar code
  // on the pattern.
  using SensX = std::conditional_t<(kSimd && NX <= 8), Sens<NX>, MatXX>;
  using SensU = Sens<NU>;
  using SensP = Sens<NP>;

  // One stage: k = f(x), K = d k / d(x0, u[, p]) given S = d x / d(x0, u[, p]).
  // Always inlined: out of line (GCC's choice for the L-NMPC's 20 f_x
  // non-zeros) its K and S are references that may alias, so every product
  // row is stored and reloaded (the L-NMPC's preparation: +2 us).
  template <bool kParams>
  EIGEN_ALWAYS_INLINE void stage(const VecX& x, const VecU& u, const VecP& p, const VecOd& od, const SensX& Sx,
             const SensU& Su, const SensP& Sp, VecX& k, SensX& Kx, SensU& Ku, SensP& Kp) {
    Model::dynamics_jacobian(x.data(), u.data(), p.data(), od.data(), c_.data(), k.data(),
                             fx_.data(), fu_.data(), fp_.data());
    Kx.setZero();
    add_fx_times<kPatternX>(Sx, Kx, std::make_index_sequence<Model::kFxNnz>{});
    set_nonzeros<Model::kFuNnz, Model::kFuRows, Model::kFuCols>(fu_, Ku);
    add_fx_times<kPatternU>(Su, Ku, std::make_index_sequence<Model::kFxNnz>{});
    if constexpr (kParams && NP > 0) {
      set_nonzeros<Model::kFpNnz, Model::kFpRows, Model::kFpCols>(fp_, Kp);
      add_fx_times<kPatternP>(Sp, Kp, std::make_index_sequence<Model::kFxNnz>{});
    }
  }

  // out = [J 0]. A sparse J (at most half its entries structural non-zeros)
  // over its non-zeros in scalar loads: the model just wrote them one scalar
  // store each (see add_scaled()); a dense one as a block copy, fewer
  // instructions (nmpc-bench preparation, scalar copies: L-NMPC's f_u, 12 of
  // 24, 18.19 -> 17.80 us; H-NMPC's, 18 of 24, 17.18 -> 18.33 us).
  template <int NNZ, const auto& Rows, const auto& Cols, class MatJ, class MatOut>
  static EIGEN_ALWAYS_INLINE void set_nonzeros(const MatJ& J, MatOut& out) {
    if constexpr (2 * NNZ <= MatJ::SizeAtCompileTime) {
      out.setZero();
      for (int k = 0; k < NNZ; ++k) out(Rows[k], Cols[k]) = J(Rows[k], Cols[k]);
    } else {
      out.template leftCols<MatJ::ColsAtCompileTime>() = J;
    }
  }

  // Structural non-zeros of A = dF/dx, B = dF/du, P = dF/dp.
  static constexpr auto kPatternX =
      SensitivityPattern<Model, NX>::closure(true, std::array<std::uint16_t, 0>{}, std::array<std::uint16_t, 0>{});
  static constexpr auto kPatternU = SensitivityPattern<Model, NU>::closure(false, Model::kFuRows, Model::kFuCols);
  static constexpr auto kPatternP = SensitivityPattern<Model, NP>::closure(false, Model::kFpRows, Model::kFpCols);
  // Whether row r of a sensitivity with this pattern can be non-zero.
  template <std::size_t Size>
  static constexpr bool row_nonzero(const std::array<bool, Size>& pattern, int r) {
    constexpr int cols = static_cast<int>(Size) / NX;
    for (int j = 0; j < cols; ++j)
      if (pattern[static_cast<std::size_t>(r * cols + j)]) return true;
    return false;
  }

  // out += f_x * S over the structural non-zeros of f_x (and of S), unrolled
  // at compile time.
  template <const auto& Pattern, class MatS, class MatOut, std::size_t... I>
  void add_fx_times(const MatS& S, MatOut& out, std::index_sequence<I...>) const {
    (add_scaled_row<Pattern, Model::kFxRows[I], Model::kFxCols[I]>(S, out), ...);
  }
  // out.row(R) += f_x(R, C) * S.row(C): a vector operation on a row-major S,
  // scalar code on the pattern of a column-major one (its rows are strided).
  template <const auto& Pattern, int R, int C, class MatS, class MatOut>
  void add_scaled_row(const MatS& S, MatOut& out) const {
    if constexpr (!row_nonzero(Pattern, C)) {
      return;
    } else if constexpr (MatS::IsRowMajor) {
      out.row(R).noalias() += fx_(R, C) * S.row(C);
    } else {
      add_scaled_row_on_pattern<Pattern, R, C>(S, out, std::make_index_sequence<MatS::ColsAtCompileTime>{});
    }
  }
  template <const auto& Pattern, int R, int C, class MatS, class MatOut, std::size_t... J>
  void add_scaled_row_on_pattern(const MatS& S, MatOut& out, std::index_sequence<J...>) const {
    constexpr int NCOL = MatS::ColsAtCompileTime;
    const Scalar a = fx_(R, C);
    ((Pattern[static_cast<std::size_t>(C * NCOL + static_cast<int>(J))] ? void(out(R, J) += a * S(C, J)) : void()),
     ...);
  }

  // out = x + a k element by element, in scalar loads (so also the step's
  // final x + h/6 (k1 + 2 k2 + 2 k3 + k4)): k was just written by
  // the generated model, one scalar store per entry, and a vector load
  // spanning several stores is not forwarded from them (it waits until they
  // reach the cache), on the stages' critical path x -> f(x) -> x
  // (nmpc-bench preparation: H-NMPC 18.23 -> 17.39 us, L-NMPC 19.70 -> 18.92).
  // The same for the sensitivity matrices' K1 += 2 K2 (every coefficient,
  // padding included), inlined always: GCC outlined Eigen's unrolled
  // `Kx1_ += 2 * Kx2_` for the H-NMPC's 6 x 8 in one build (nmpc-bench:
  // H-NMPC preparation 18.2 vs 17.1 us).
  template <class Mat>
  static EIGEN_ALWAYS_INLINE void add_scaled(Mat& out, const Mat& x, Scalar a, const Mat& k) {
    constexpr int n = Mat::SizeAtCompileTime;
    Scalar* o = out.data();
    const Scalar* xd = x.data();
    const Scalar* kd = k.data();
#pragma GCC unroll 64
    for (int i = 0; i < n; ++i) o[i] = xd[i] + a * kd[i];
  }

  template <bool kParams>
  void run(const VecX& x, const VecU& u, const VecP& p, const VecOd& od, VecX& x_next, MatXX& A,
           MatXU& B, MatXP* P) {
    constexpr Scalar h = static_cast<Scalar>(kIntervalS / kSteps);
    // u, p and od are held over the interval: their subexpressions once.
    Model::interval_constants(u.data(), p.data(), od.data(), c_.data());
    VecX xi = x;
    Sx_.setIdentity();
    Su_.setZero();
    Sp_.setZero();
    for (int s = 0; s < kSteps; ++s) {
      stage<kParams>(xi, u, p, od, Sx_, Su_, Sp_, k1_, Kx1_, Ku1_, Kp1_);
      add_scaled(xt_, xi, Scalar(0.5) * h, k1_);
      Sxt_ = Sx_ + (Scalar(0.5) * h) * Kx1_;
      Sut_ = Su_ + (Scalar(0.5) * h) * Ku1_;
      if constexpr (kParams && NP > 0) Spt_ = Sp_ + (Scalar(0.5) * h) * Kp1_;
      stage<kParams>(xt_, u, p, od, Sxt_, Sut_, Spt_, k2_, Kx2_, Ku2_, Kp2_);
      add_scaled(xt_, xi, Scalar(0.5) * h, k2_);
      Sxt_ = Sx_ + (Scalar(0.5) * h) * Kx2_;
      Sut_ = Su_ + (Scalar(0.5) * h) * Ku2_;
      if constexpr (kParams && NP > 0) Spt_ = Sp_ + (Scalar(0.5) * h) * Kp2_;
      // Accumulate the weighted sum as we go: k1 + 2 k2 (+ 2 k3 + k4 below).
      add_scaled(k1_, k1_, Scalar(2), k2_);
      add_scaled(Kx1_, Kx1_, Scalar(2), Kx2_);
      add_scaled(Ku1_, Ku1_, Scalar(2), Ku2_);
      if constexpr (kParams && NP > 0) add_scaled(Kp1_, Kp1_, Scalar(2), Kp2_);
      stage<kParams>(xt_, u, p, od, Sxt_, Sut_, Spt_, k2_, Kx2_, Ku2_, Kp2_);
      add_scaled(xt_, xi, h, k2_);
      Sxt_ = Sx_ + h * Kx2_;
      Sut_ = Su_ + h * Ku2_;
      if constexpr (kParams && NP > 0) Spt_ = Sp_ + h * Kp2_;
      add_scaled(k1_, k1_, Scalar(2), k2_);
      add_scaled(Kx1_, Kx1_, Scalar(2), Kx2_);
      add_scaled(Ku1_, Ku1_, Scalar(2), Ku2_);
      if constexpr (kParams && NP > 0) add_scaled(Kp1_, Kp1_, Scalar(2), Kp2_);
      stage<kParams>(xt_, u, p, od, Sxt_, Sut_, Spt_, k2_, Kx2_, Ku2_, Kp2_);
      for (int i = 0; i < NX; ++i) xi.coeffRef(i) += (h / Scalar(6)) * (k1_.coeff(i) + k2_.coeff(i));
      Sx_ += (h / Scalar(6)) * (Kx1_ + Kx2_);
      Su_ += (h / Scalar(6)) * (Ku1_ + Ku2_);
      if constexpr (kParams && NP > 0) Sp_ += (h / Scalar(6)) * (Kp1_ + Kp2_);
    }
    x_next = xi;
    A = Sx_.template leftCols<NX>();
    B = Su_.template leftCols<NU>();
    if constexpr (kParams && NP > 0) *P = Sp_.template leftCols<NP>();
  }

  std::array<Scalar, (Model::kNumIntervalConstants > 0 ? Model::kNumIntervalConstants : 1)> c_{};
  MatXX fx_;
  MatXU fu_;
  MatXP fp_;
  VecX k1_, k2_, xt_;
  SensX Sx_, Kx1_, Kx2_, Sxt_;
  SensU Su_, Ku1_, Ku2_, Sut_;
  SensP Sp_, Kp1_, Kp2_, Spt_;
};

}  // namespace nmpc
