// Packed storage of a small symmetric or lower-triangular M x M block: its
// lower triangle only, column by column, M (M + 1) / 2 values instead of M^2
// (LAPACK's 'L' packed format). For blocks that are kept between the steps of
// a solver but are not on its fastest path: the interior point's cost-to-go
// Hessians, the active set's Cholesky factors and its repair matrix. A solver
// unpacks a block into a full Eigen matrix where it multiplies with it (one
// copy per use, cheap next to the product) and packs what it computes.
//
// Scalar: double or float (the solver's). Fixed size at compile time; no
// allocation. The values are uninitialised until written (pack() or
// operator()).
#pragma once

#include <Eigen/Core>

#include <array>
#include <utility>

namespace nmpc {

template <int M, class Scalar = double>
class PackedLower {
 public:
  static_assert(M > 0, "PackedLower needs M > 0");
  static constexpr int kSize = M * (M + 1) / 2;
  using Matrix = Eigen::Matrix<Scalar, M, M>;

  // Element (i, j) of the symmetric matrix: (i, j) and (j, i) are one value.
  Scalar& operator()(int i, int j) { return v_[index(i, j)]; }
  Scalar operator()(int i, int j) const { return v_[index(i, j)]; }

  // Loops of constant trip count with the triangle as a condition, so that
  // the compiler unrolls them completely (a triangular loop it vectorises
  // with run-time trip counts, which costs more than the copy at these sizes).

  // The lower triangle of a (its strict upper part is not read).
  template <class Derived>
  void pack(const Eigen::MatrixBase<Derived>& a) {
    for (int j = 0; j < M; ++j)
      for (int i = 0; i < M; ++i)
        if (i >= j) v_[index(i, j)] = a(i, j);
  }
  // a := the symmetric matrix (the lower triangle mirrored).
  void unpack_symmetric(Matrix& a) const {
    for (int j = 0; j < M; ++j)
      for (int i = 0; i < M; ++i) a(i, j) = v_[index(i, j)];
  }
  // a := the lower-triangular matrix (strict upper part zero).
  void unpack_lower(Matrix& a) const {
    for (int j = 0; j < M; ++j)
      for (int i = 0; i < M; ++i) a(i, j) = i >= j ? v_[index(i, j)] : Scalar(0);
  }

  // T b and T' b for T the stored lower-triangular matrix (e.g. the inverse
  // of a Cholesky factor, so that a solve with the factored matrix is
  // T'(T b), without the dependency chain of a substitution). Loops of
  // constant trip count, unrolled completely: T b as M independent
  // accumulators in registers (as column updates along the packed columns it
  // stores and reloads overlapping unaligned segments of the result, ~3x
  // slower at M = 22), T' b as dots along the contiguous packed columns.
  Eigen::Matrix<Scalar, M, 1> lower_times(const Eigen::Matrix<Scalar, M, 1>& b) const {
    Scalar y[M] = {};
#pragma GCC unroll 64
    for (int j = 0; j < M; ++j) {
#pragma GCC unroll 64
      for (int i = 0; i < M; ++i)
        if (i >= j) y[i] += v_[index(i, j)] * b(j);
    }
    return Eigen::Map<const Eigen::Matrix<Scalar, M, 1>>(y);
  }
  Eigen::Matrix<Scalar, M, 1> lower_transpose_times(const Eigen::Matrix<Scalar, M, 1>& b) const {
    Eigen::Matrix<Scalar, M, 1> y;
    lower_transpose_times_columns(b, y, std::make_integer_sequence<int, M>{});
    return y;
  }

 private:
  // Column J below the diagonal (and on it), M - J values.
  template <int J>
  Eigen::Map<const Eigen::Matrix<Scalar, M - J, 1>> column() const {
    return Eigen::Map<const Eigen::Matrix<Scalar, M - J, 1>>(&v_[index(J, J)]);
  }
  template <int... J>
  void lower_transpose_times_columns(const Eigen::Matrix<Scalar, M, 1>& b, Eigen::Matrix<Scalar, M, 1>& y,
                                     std::integer_sequence<int, J...>) const {
    ((y(J) = column<J>().dot(b.template tail<M - J>())), ...);
  }
  // Column j starts after the M + (M - 1) + ... + (M - j + 1) values before it.
  static constexpr int index(int i, int j) {
    return i >= j ? j * M - j * (j - 1) / 2 + (i - j) : i * M - i * (i - 1) / 2 + (j - i);
  }
  std::array<Scalar, kSize> v_;
};

}  // namespace nmpc
