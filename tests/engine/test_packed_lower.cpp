// PackedLower (packed_lower.hpp) against the full matrix it stands for: every
// element is stored once (kSize distinct slots, LAPACK 'L' order), pack()
// reads only the lower triangle, and unpack_symmetric / unpack_lower give the
// mirrored and the lower-triangular matrix; double and float, sizes 1..16.
// lower_times() and lower_transpose_times() against the dense triangular
// products (sizes 1..24, double).
#include <gtest/gtest.h>

#include <Eigen/Core>

#include <set>
#include <utility>

#include "nmpc/packed_lower.hpp"

namespace {

template <int M, class Scalar>
void check_round_trip() {
  using P = nmpc::PackedLower<M, Scalar>;
  using Mat = typename P::Matrix;
  static_assert(P::kSize == M * (M + 1) / 2);
  Mat a = Mat::Random();
  Mat sym = a.template triangularView<Eigen::Lower>();
  sym.template triangularView<Eigen::StrictlyUpper>() = sym.transpose();
  // The strict upper part of the input is garbage: pack() must not read it.
  a.template triangularView<Eigen::StrictlyUpper>().setConstant(Scalar(1e6));
  P p;
  p.pack(a);
  Mat full, lower;
  p.unpack_symmetric(full);
  p.unpack_lower(lower);
  EXPECT_EQ(full, sym) << "M = " << M;
  EXPECT_EQ(lower, Mat(sym.template triangularView<Eigen::Lower>())) << "M = " << M;
  // (i, j) and (j, i) are one slot, and distinct pairs are distinct slots.
  std::set<const Scalar*> slots;
  for (int j = 0; j < M; ++j) {
    for (int i = j; i < M; ++i) {
      EXPECT_EQ(&p(i, j), &p(j, i));
      slots.insert(&p(i, j));
    }
  }
  EXPECT_EQ(int(slots.size()), P::kSize);
  p(M - 1, 0) = Scalar(7);
  p.unpack_symmetric(full);
  EXPECT_EQ(full(0, M - 1), Scalar(7));
}

template <class Scalar, int... Ms>
void check_sizes(std::integer_sequence<int, Ms...>) {
  (check_round_trip<Ms + 1, Scalar>(), ...);
}

TEST(PackedLower, RoundTripsEverySizeUpTo16) {
  check_sizes<double>(std::make_integer_sequence<int, 16>{});
  check_sizes<float>(std::make_integer_sequence<int, 16>{});
}

template <int M>
void check_triangular_products() {
  using P = nmpc::PackedLower<M, double>;
  using Mat = typename P::Matrix;
  using Vec = Eigen::Matrix<double, M, 1>;
  Mat a = Mat::Random();
  const Mat t = a.template triangularView<Eigen::Lower>();
  // The strict upper part of the input is garbage: pack() must not read it.
  a.template triangularView<Eigen::StrictlyUpper>().setConstant(1e6);
  P p;
  p.pack(a);
  const Vec b = Vec::Random();
  const Vec tb = t * b, ttb = t.transpose() * b;
  EXPECT_LE((p.lower_times(b) - tb).cwiseAbs().maxCoeff(), 1e-13) << "M = " << M;
  EXPECT_LE((p.lower_transpose_times(b) - ttb).cwiseAbs().maxCoeff(), 1e-13) << "M = " << M;
}

template <int... Ms>
void check_product_sizes(std::integer_sequence<int, Ms...>) {
  (check_triangular_products<Ms + 1>(), ...);
}

TEST(PackedLower, TriangularProductsMatchDense) { check_product_sizes(std::make_integer_sequence<int, 24>{}); }

}  // namespace
