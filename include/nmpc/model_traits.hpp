// The sizes and Eigen types a generated Model implies, defined once for every
// class that works on a Model: the integrator (rk4.hpp), the controller
// (rti.hpp), the estimator (mhe.hpp), the steady-state target
// (steady_state.hpp). Each of those names the types it exposes from here
// (`using VecX = typename Types::VecX;`), so a size or a scalar has one source
// and a class's public types are those of any other class on the same Model.
//
// Model: a generated model (nmpc-codegen) or a hand-written one with the same
// members: kNx, kNu, kNp, kNod (every model), and kNy, kNyN, kN (an OCP:
// controllers and estimators). Scalar: the model's (ModelScalar, double
// unless the model names float) unless a class computes in another one (the
// estimator and the steady-state target compute in double).
#pragma once

#include <Eigen/Core>

#include "nmpc/scalar_traits.hpp"

namespace nmpc {

// What the dynamics x' = f(x, u, p, od) need: states, controls, parameters,
// online data.
template <class Model, class Scalar_ = ModelScalar<Model>>
struct ModelTypes {
  using Scalar = Scalar_;
  static constexpr int NX = Model::kNx;
  static constexpr int NU = Model::kNu;
  static constexpr int NP = Model::kNp;
  static constexpr int NOD = Model::kNod;
  using VecX = Eigen::Matrix<Scalar, NX, 1>;
  using VecU = Eigen::Matrix<Scalar, NU, 1>;
  using VecP = Eigen::Matrix<Scalar, NP, 1>;
  using VecOd = Eigen::Matrix<Scalar, NOD, 1>;
  using MatXX = Eigen::Matrix<Scalar, NX, NX>;
  using MatXU = Eigen::Matrix<Scalar, NX, NU>;
  using MatXP = Eigen::Matrix<Scalar, NX, NP>;
};

// An optimal control or estimation problem on the Model: its horizon of N
// intervals, stage outputs y (NY) and terminal outputs (NYN), and their
// Jacobians.
template <class Model, class Scalar_ = ModelScalar<Model>>
struct OcpTypes : ModelTypes<Model, Scalar_> {
  using Scalar = Scalar_;
  static constexpr int NY = Model::kNy;
  static constexpr int NYN = Model::kNyN;
  static constexpr int N = Model::kN;
  using VecY = Eigen::Matrix<Scalar, NY, 1>;
  using VecYN = Eigen::Matrix<Scalar, NYN, 1>;
  using MatYX = Eigen::Matrix<Scalar, NY, ModelTypes<Model, Scalar_>::NX>;
  using MatYU = Eigen::Matrix<Scalar, NY, ModelTypes<Model, Scalar_>::NU>;
  using MatYNX = Eigen::Matrix<Scalar, NYN, ModelTypes<Model, Scalar_>::NX>;
};

}  // namespace nmpc
