// Cholesky factorisation and solves for the small fixed-size SPD blocks of the
// Riccati recursions (NU x NU, NX x NX), as plain loops the compiler unrolls:
// Eigen's LLT routes solves with several right-hand sides through its general
// triangular-solve kernel, which costs more than the arithmetic at these sizes.
#pragma once

#include <Eigen/Core>

#include <cmath>

namespace nmpc {

// A = L L' in place (lower triangle of A becomes L; the upper part is left as
// is). Returns false if A is not numerically positive definite.
template <int M>
bool cholesky_in_place(Eigen::Matrix<double, M, M>& A) {
  for (int j = 0; j < M; ++j) {
    double d = A(j, j);
    for (int k = 0; k < j; ++k) d -= A(j, k) * A(j, k);
    if (!(d > 0.0)) return false;  // also catches NaN
    const double l = std::sqrt(d);
    A(j, j) = l;
    const double inv = 1.0 / l;
    for (int i = j + 1; i < M; ++i) {
      double s = A(i, j);
      for (int k = 0; k < j; ++k) s -= A(i, k) * A(j, k);
      A(i, j) = s * inv;
    }
  }
  return true;
}

// B <- (L L')^{-1} B for L from cholesky_in_place.
template <int M, int C>
void cholesky_solve_in_place(const Eigen::Matrix<double, M, M>& L, Eigen::Matrix<double, M, C>& B) {
  for (int c = 0; c < C; ++c) {
    for (int i = 0; i < M; ++i) {  // L y = b
      double s = B(i, c);
      for (int k = 0; k < i; ++k) s -= L(i, k) * B(k, c);
      B(i, c) = s / L(i, i);
    }
    for (int i = M - 1; i >= 0; --i) {  // L' x = y
      double s = B(i, c);
      for (int k = i + 1; k < M; ++k) s -= L(k, i) * B(k, c);
      B(i, c) = s / L(i, i);
    }
  }
}

}  // namespace nmpc
