// Cholesky factorisation and solves for the small fixed-size SPD blocks of the
// Riccati recursions (NU x NU, NX x NX), as plain loops the compiler unrolls:
// Eigen's LLT routes solves with several right-hand sides through its general
// triangular-solve kernel, which costs more than the arithmetic at these sizes.
// Any floating-point Scalar (double, float): deduced from the matrices.
#pragma once

#include <Eigen/Core>

#include <cmath>

namespace nmpc {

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

}  // namespace nmpc
