// The dense kernel layer (dense_kernels.hpp) against Eigen's LLT and dense
// inverses on random SPD matrices: both factor forms, the leading-block
// variant, the solves and the triangular inverse, double and float, sizes
// 1..24; the fused Cholesky, inverse and right solve of the forward Riccati;
// failures on indefinite and NaN input; the padding rule.
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/LU>

#include <limits>
#include <type_traits>

#include "nmpc/dense_kernels.hpp"

namespace {

template <class Scalar>
constexpr Scalar tolerance() {
  return std::is_same_v<Scalar, float> ? Scalar(2e-4) : Scalar(1e-11);
}

// A well-conditioned SPD matrix: G G' / M + I.
template <int M, class Scalar>
Eigen::Matrix<Scalar, M, M> random_spd() {
  const Eigen::Matrix<Scalar, M, M> g = Eigen::Matrix<Scalar, M, M>::Random();
  return g * g.transpose() / Scalar(M) + Eigen::Matrix<Scalar, M, M>::Identity();
}

template <int M, class Scalar>
void check_size() {
  using Mat = Eigen::Matrix<Scalar, M, M>;
  constexpr int C = 3;
  const Scalar tol = tolerance<Scalar>();
  const Mat a = random_spd<M, Scalar>();
  const Mat l_ref = a.llt().matrixL();
  const Eigen::Matrix<Scalar, M, C> b = Eigen::Matrix<Scalar, M, C>::Random();
  const Eigen::Matrix<Scalar, M, C> x_ref = a.llt().solve(b);

  // Plain factor: the lower triangle is L, the strict upper part untouched.
  Mat f = a;
  f.template triangularView<Eigen::StrictlyUpper>().setConstant(Scalar(7));
  ASSERT_TRUE(nmpc::cholesky_in_place(f)) << "M = " << M;
  const Mat l = f.template triangularView<Eigen::Lower>();
  EXPECT_LE((l - l_ref).cwiseAbs().maxCoeff(), tol) << "M = " << M;
  for (int j = 1; j < M; ++j)
    for (int i = 0; i < j; ++i) EXPECT_EQ(f(i, j), Scalar(7));
  Eigen::Matrix<Scalar, M, C> x = b;
  nmpc::cholesky_solve_in_place(f, x);
  EXPECT_LE((x - x_ref).cwiseAbs().maxCoeff(), tol) << "M = " << M;
  Mat li;
  nmpc::lower_triangular_inverse(f, li);
  const Mat li_ref = l_ref.inverse();
  EXPECT_LE((li - li_ref).cwiseAbs().maxCoeff(), tol) << "M = " << M;
  EXPECT_EQ(Mat(li.template triangularView<Eigen::StrictlyUpper>()), Mat::Zero());

  // Leading block of a larger matrix: the rest is not read.
  Eigen::Matrix<Scalar, M + 2, M + 2> big;
  big.setConstant(std::numeric_limits<Scalar>::quiet_NaN());
  big.template topLeftCorner<M, M>() = a;
  ASSERT_TRUE(nmpc::cholesky_in_place(big, M));
  EXPECT_LE((Mat(big.template topLeftCorner<M, M>().template triangularView<Eigen::Lower>()) - l_ref)
                .cwiseAbs().maxCoeff(), tol);
  Eigen::Matrix<Scalar, M + 2, 1> v;
  v.setConstant(std::numeric_limits<Scalar>::quiet_NaN());
  v.template head<M>() = b.col(0);
  nmpc::cholesky_solve_in_place(big, M, v);
  EXPECT_LE((v.template head<M>() - x_ref.col(0)).cwiseAbs().maxCoeff(), tol);

  // Reciprocal-diagonal factor: strict lower L, 1 / L(j, j), zero upper.
  Mat r = a;
  ASSERT_TRUE(nmpc::cholesky_reciprocal_in_place(r));
  for (int j = 0; j < M; ++j) {
    EXPECT_NEAR(r(j, j), Scalar(1) / l_ref(j, j), tol);
    for (int i = 0; i < M; ++i) {
      if (i > j) {
        EXPECT_NEAR(r(i, j), l_ref(i, j), tol);
      } else if (i < j) {
        EXPECT_EQ(r(i, j), Scalar(0));
      }
    }
  }
  Eigen::Matrix<Scalar, M, 1> w = b.col(0);
  nmpc::solve_lower_reciprocal(r, w);
  nmpc::solve_lower_t_reciprocal(r, w);
  EXPECT_LE((w - x_ref.col(0)).cwiseAbs().maxCoeff(), tol);
  Eigen::Matrix<Scalar, C, M> y = b.transpose();
  nmpc::solve_lower_right_reciprocal(r, y);  // y L^{-T}
  const Eigen::Matrix<Scalar, C, M> y_ref = b.transpose() * li_ref.transpose();
  EXPECT_LE((y - y_ref).cwiseAbs().maxCoeff(), tol);
}

// cholesky_with_inverse_in_place: L below the diagonal, L^{-1}' on and above
// it, B L^{-T} below; padded rows, garbage in A's strict upper part.
template <int M, int MP, class Scalar>
void check_with_inverse() {
  using Mat = Eigen::Matrix<Scalar, M, M>;
  constexpr int R = 5;
  const Scalar tol = tolerance<Scalar>();
  const Mat a = random_spd<M, Scalar>();
  const Mat l_ref = a.llt().matrixL();
  const Mat li_ref = l_ref.inverse();
  const Eigen::Matrix<Scalar, R, M> b = Eigen::Matrix<Scalar, R, M>::Random();
  Eigen::Matrix<Scalar, MP + R, M> z = Eigen::Matrix<Scalar, MP + R, M>::Zero();
  z.template topRows<M>() = a;
  z.template topRows<M>().template triangularView<Eigen::StrictlyUpper>().setConstant(Scalar(3));
  z.template bottomRows<R>() = b;
  ASSERT_TRUE((nmpc::cholesky_with_inverse_in_place<M, MP, R>(z))) << "M = " << M;
  const Mat top = z.template topRows<M>();
  const Mat li = top.transpose().template triangularView<Eigen::Lower>();
  EXPECT_LE((li - li_ref).cwiseAbs().maxCoeff(), tol) << "M = " << M;
  for (int j = 0; j < M; ++j)
    for (int i = j + 1; i < M; ++i) EXPECT_NEAR(top(i, j), l_ref(i, j), tol) << "M = " << M;
  const Eigen::Matrix<Scalar, R, M> y_ref = b * li_ref.transpose();
  EXPECT_LE((z.template bottomRows<R>() - y_ref).cwiseAbs().maxCoeff(), tol) << "M = " << M;
  // The padding rows stay zero.
  for (int i = M; i < MP; ++i) EXPECT_EQ(z.row(i).cwiseAbs().maxCoeff(), Scalar(0));
  Eigen::Matrix<Scalar, MP + R, M> bad = Eigen::Matrix<Scalar, MP + R, M>::Zero();
  bad.template topRows<M>() = a;
  bad(M - 1, M - 1) = -Scalar(1);
  EXPECT_FALSE((nmpc::cholesky_with_inverse_in_place<M, MP, R>(bad)));
  bad.template topRows<M>() = a;
  bad(0, 0) = std::numeric_limits<Scalar>::quiet_NaN();
  EXPECT_FALSE((nmpc::cholesky_with_inverse_in_place<M, MP, R>(bad)));
}

template <class Scalar>
void check_failures() {
  using Mat = Eigen::Matrix<Scalar, 4, 4>;
  Mat indefinite = random_spd<4, Scalar>();
  indefinite(2, 2) = Scalar(-1);
  Mat m = indefinite;
  EXPECT_FALSE(nmpc::cholesky_in_place(m));
  m = indefinite;
  EXPECT_FALSE(nmpc::cholesky_in_place(m, 4));
  m = indefinite;
  EXPECT_FALSE(nmpc::cholesky_reciprocal_in_place(m));
  // The leading 2 x 2 block is positive definite: its factorisation succeeds.
  m = indefinite;
  EXPECT_TRUE(nmpc::cholesky_in_place(m, 2));
  Mat nan = random_spd<4, Scalar>();
  nan(3, 3) = std::numeric_limits<Scalar>::quiet_NaN();
  m = nan;
  EXPECT_FALSE(nmpc::cholesky_in_place(m));
  m = nan;
  EXPECT_FALSE(nmpc::cholesky_reciprocal_in_place(m));
  Mat inf = random_spd<4, Scalar>();
  inf(0, 0) = std::numeric_limits<Scalar>::infinity();
  EXPECT_FALSE(nmpc::cholesky_reciprocal_in_place(inf));
}

TEST(DenseKernels, MatchEigenDouble) {
  check_size<1, double>();
  check_size<2, double>();
  check_size<5, double>();
  check_size<14, double>();
  check_size<18, double>();
  check_size<22, double>();
  check_size<24, double>();
}

TEST(DenseKernels, MatchEigenFloat) {
  check_size<1, float>();
  check_size<4, float>();
  check_size<9, float>();
  check_size<16, float>();
}

TEST(DenseKernels, CholeskyWithInverse) {
  check_with_inverse<1, 1, double>();
  check_with_inverse<3, 4, double>();
  check_with_inverse<14, 16, double>();
  check_with_inverse<22, 24, double>();
  check_with_inverse<22, 22, double>();
  check_with_inverse<9, 16, float>();
}

TEST(DenseKernels, RejectIndefiniteAndNaN) {
  check_failures<double>();
  check_failures<float>();
}

TEST(DenseKernels, PaddingRule) {
  if constexpr (nmpc::kSimdScalar<double>) {
    EXPECT_EQ(nmpc::simd_padded<double>(1), 1);
    EXPECT_EQ(nmpc::simd_padded<double>(2), 2);
    EXPECT_EQ(nmpc::simd_padded<double>(3), 4);
    EXPECT_EQ(nmpc::simd_padded<double>(5), 8);
    EXPECT_EQ(nmpc::simd_padded<double>(14), 16);
    EXPECT_EQ(nmpc::simd_padded<double>(18), 24);
    EXPECT_EQ(nmpc::simd_padded<double>(22), 24);
  } else {
    for (int n = 1; n <= 24; ++n) EXPECT_EQ(nmpc::simd_padded<double>(n), n);
  }
  for (int n = 1; n <= 40; ++n) {
    EXPECT_GE(nmpc::simd_padded<float>(n), n);
    EXPECT_LT(nmpc::simd_padded<float>(n), n + 8);
  }
}

}  // namespace
