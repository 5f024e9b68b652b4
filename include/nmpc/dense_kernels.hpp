// The engine's small dense kernels: Cholesky factorisations, triangular
// solves and the triangular inverse of the fixed-size SPD blocks of the
// Riccati recursions (NU x NU, NX x NX, NX + NU), and the SIMD padding rule of
// the operands that are stored padded. Every solver uses these (one layer).
// Plain loops the compiler unrolls at these sizes: Eigen's LLT routes solves
// with several right-hand sides through its general triangular-solve kernel,
// which costs more than the arithmetic here.
//
// Two storage forms of a factor L (A = L L'), both in the lower triangle:
//  - plain (cholesky_in_place): L itself; the strict upper part of A is left
//    as it was. The triangular solves and lower_triangular_inverse read it.
//  - reciprocal diagonal (cholesky_reciprocal_in_place): the strict lower part
//    of L, the reciprocals 1 / L(j, j) on the diagonal (the substitutions then
//    multiply instead of divide) and a zero strict upper part (the column
//    updates of solve_lower_reciprocal read whole columns). The *_reciprocal
//    solves read it.
// Any floating-point Scalar (double, float), deduced from the matrices. No
// heap, no exceptions. A factorisation returns false, leaving A partly
// overwritten, on a pivot that is not positive (NaN included).
#pragma once

#include <Eigen/Core>

#include <cmath>
#include <limits>

namespace nmpc {

// --- The padding rule.

// Whether Eigen vectorises Scalar on this target (false on a Cortex-M7, or
// with EIGEN_DONT_VECTORIZE).
template <class Scalar>
inline constexpr bool kSimdScalar = Eigen::internal::packet_traits<Scalar>::Vectorizable;

// Rows (or columns) that a padded operand of n rows stores: 1, 2 and 4 as
// they are, otherwise whole multiples of 8 (one AVX-512 packet of double, two
// of AVX2), so that each column is whole packets without a scalar remainder
// (Eigen vectorises a 14-row column in pairs); n itself without SIMD, where
// padding is scalar work on zeros. The padding is zero and stays zero.
template <class Scalar>
constexpr int simd_padded(int n) {
  return !kSimdScalar<Scalar> ? n : n <= 1 ? n : n <= 2 ? 2 : n <= 4 ? 4 : (n + 7) / 8 * 8;
}

// --- Plain factor.

// A = L L' in place (lower triangle of A becomes L; the upper part is left as
// is). Returns false if A is not numerically positive definite.
template <int M, class Scalar>
bool cholesky_in_place(Eigen::Matrix<Scalar, M, M>& A) {
  for (int j = 0; j < M; ++j) {
    Scalar d = A(j, j);
    for (int k = 0; k < j; ++k) d -= A(j, k) * A(j, k);
    if (!(d > Scalar(0))) return false;  // also catches NaN
    const Scalar l = std::sqrt(d);
    A(j, j) = l;
    const Scalar inv = Scalar(1) / l;
    for (int i = j + 1; i < M; ++i) {
      Scalar s = A(i, j);
      for (int k = 0; k < j; ++k) s -= A(i, k) * A(j, k);
      A(i, j) = s * inv;
    }
  }
  return true;
}

// The leading n x n block of a (bounded, e.g. fixed maximum size) matrix A,
// as cholesky_in_place; the rest of A is not read. Precondition: 0 <= n <=
// min(A.rows(), A.cols()).
template <class Mat>
bool cholesky_in_place(Mat& A, int n) {
  using Scalar = typename Mat::Scalar;
  for (int j = 0; j < n; ++j) {
    Scalar d = A(j, j);
    for (int k = 0; k < j; ++k) d -= A(j, k) * A(j, k);
    if (!(d > Scalar(0))) return false;
    const Scalar l = std::sqrt(d);
    A(j, j) = l;
    for (int i = j + 1; i < n; ++i) {
      Scalar v = A(i, j);
      for (int k = 0; k < j; ++k) v -= A(i, k) * A(j, k);
      A(i, j) = v / l;
    }
  }
  return true;
}

// B <- (L L')^{-1} B for L from cholesky_in_place.
template <int M, int C, class Scalar>
void cholesky_solve_in_place(const Eigen::Matrix<Scalar, M, M>& L, Eigen::Matrix<Scalar, M, C>& B) {
  for (int c = 0; c < C; ++c) {
    for (int i = 0; i < M; ++i) {  // L y = b
      Scalar s = B(i, c);
      for (int k = 0; k < i; ++k) s -= L(i, k) * B(k, c);
      B(i, c) = s / L(i, i);
    }
    for (int i = M - 1; i >= 0; --i) {  // L' x = y
      Scalar s = B(i, c);
      for (int k = i + 1; k < M; ++k) s -= L(k, i) * B(k, c);
      B(i, c) = s / L(i, i);
    }
  }
}

// b <- (L L')^{-1} b on the leading n entries, L the leading block's factor
// from cholesky_in_place(L, n); b is any indexable vector of >= n entries.
template <class Mat, class Vec>
void cholesky_solve_in_place(const Mat& L, int n, Vec& b) {
  for (int i = 0; i < n; ++i) {
    auto s = b[i];
    for (int k = 0; k < i; ++k) s -= L(i, k) * b[k];
    b[i] = s / L(i, i);
  }
  for (int i = n - 1; i >= 0; --i) {
    auto s = b[i];
    for (int k = i + 1; k < n; ++k) s -= L(k, i) * b[k];
    b[i] = s / L(i, i);
  }
}

// Li = L^{-1} for L from cholesky_in_place (its lower triangle; Li's strict
// upper part is zero), row by row so that the inner loops run along
// contiguous columns of Li.
template <int M, class Scalar>
void lower_triangular_inverse(const Eigen::Matrix<Scalar, M, M>& L, Eigen::Matrix<Scalar, M, M>& Li) {
  Li.setIdentity();
  for (int k = 0; k < M; ++k) {
    const Scalar inv = Scalar(1) / L(k, k);
    for (int j = 0; j <= k; ++j) Li(k, j) *= inv;
    for (int i = k + 1; i < M; ++i) {
      const Scalar l = L(i, k);
      for (int j = 0; j <= k; ++j) Li(i, j) -= l * Li(k, j);
    }
  }
}

// The Cholesky factor, its inverse and a right solve at once, for a Riccati
// stage that needs all three (OcpQpForwardRiccati: L_k^{-1} and Y_k' =
// W C L_k^{-T}), in one right-looking pass of whole-column operations over
// the stacked matrix Z = [A; B] (one vector operation per packet of Z's MP + R
// rows, fixed sizes, no triangular trip counts):
//  - in: rows 0..MP-1: the lower triangle of the M x M SPD matrix A (the
//    strict upper part and the rows M..MP-1 are not read as data; the
//    padding rows must be zero); rows MP..MP+R-1: B (R x M).
//  - out: rows 0..M-1 hold L (A = L L') below the diagonal, 1 / L(j, j) on
//    it and L^{-T} above it, so that their transpose's lower triangle is
//    exactly L^{-1}; rows MP..: B L^{-T}.
// L^{-T} is formed in the strict upper part as the right solve of the
// identity, I L^{-T}: its column c has non-zeros in rows <= c only, which
// are the rows that the factorisation no longer needs once it has passed
// them; each pass j clears row j right of the diagonal (what the
// elimination left there) before that row starts holding L^{-T}.
// MP: the padded row count (simd_padded()), >= M. Returns false on a pivot
// that is not positive and finite (NaN included), Z then partly overwritten.
template <int M, int MP, int R, class Scalar>
bool cholesky_with_inverse_in_place(Eigen::Matrix<Scalar, MP + R, M>& Z) {
  static_assert(MP >= M, "cholesky_with_inverse_in_place: MP < M");
  constexpr Scalar kInf = std::numeric_limits<Scalar>::infinity();
  for (int j = 0; j < M; ++j) {
    const Scalar d = Z(j, j);
    if (!(d > Scalar(0) && d < kInf)) return false;
    const Scalar s = Scalar(1) / std::sqrt(d);
    Z.col(j) *= s;
    Z(j, j) = s;  // L^{-1}(j, j): the identity's unit, scaled
    for (int c = j + 1; c < M; ++c) Z(j, c) = Scalar(0);
    for (int c = j + 1; c < M; ++c) Z.col(c) -= Z(c, j) * Z.col(j);
  }
  return true;
}

// --- Reciprocal-diagonal factor (see the header comment).

// A = L L' in place, right-looking by columns (each step one column scale and
// rank-one column updates, which vectorise). Also fails on an infinite pivot.
template <int M, class Scalar>
bool cholesky_reciprocal_in_place(Eigen::Matrix<Scalar, M, M>& a) {
  constexpr Scalar kInf = std::numeric_limits<Scalar>::infinity();
  for (int j = 0; j < M; ++j) {
    const Scalar d = a(j, j);
    if (!(d > Scalar(0) && d < kInf)) return false;
    const Scalar inv = Scalar(1) / std::sqrt(d);
    a.col(j) *= inv;  // rows above j are scratch until zeroed below
    a(j, j) = inv;
    for (int c = j + 1; c < M; ++c) a.col(c) -= a(c, j) * a.col(j);
  }
  for (int j = 1; j < M; ++j) a.col(j).head(j).setZero();
  return true;
}

// v <- L^{-1} v.
template <int M, class Scalar>
void solve_lower_reciprocal(const Eigen::Matrix<Scalar, M, M>& l, Eigen::Matrix<Scalar, M, 1>& v) {
  for (int j = 0; j < M; ++j) {
    const Scalar t = v(j) * l(j, j);
    v -= t * l.col(j);  // also hits v(j), which is set next
    v(j) = t;
  }
}

// v <- L^{-T} v.
template <int M, class Scalar>
void solve_lower_t_reciprocal(const Eigen::Matrix<Scalar, M, M>& l, Eigen::Matrix<Scalar, M, 1>& v) {
  for (int j = M - 1; j >= 0; --j) {
    Scalar s = v(j);
    for (int r = j + 1; r < M; ++r) s -= l(r, j) * v(r);
    v(j) = s * l(j, j);
  }
}

// y <- y L^{-T} (the columns of y' are right-hand sides).
template <int R, int M, class Scalar>
void solve_lower_right_reciprocal(const Eigen::Matrix<Scalar, M, M>& l, Eigen::Matrix<Scalar, R, M>& y) {
  for (int j = 0; j < M; ++j) {
    y.col(j) *= l(j, j);
    for (int c = j + 1; c < M; ++c) y.col(c) -= l(c, j) * y.col(j);
  }
}

}  // namespace nmpc
