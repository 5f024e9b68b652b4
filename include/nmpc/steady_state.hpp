// Steady-state targets for offset-free tracking (target calculation, as in
// Muske & Badgwell 2002 / Pannocchia & Rawlings 2003): the input that holds a
// given state at rest under the current online data (disturbance estimates
// among them), closest to a nominal input in the controller's own input
// weights.
//
// A tracking NMPC with an input reference u_ref pulls its plan towards u_ref;
// when a disturbance moves the input that holds the reference (u_ss) away from
// u_ref, the closed loop settles where that pull balances the state error: a
// steady offset, whatever the disturbance estimate in the model. Tracking
// u_ref + (u_ss(d) - u_ss(0)) removes the part of the offset the disturbance
// causes and leaves the nominal reference as it was.
//
// Works on any generated model (Model::dynamics_jacobian, fixed sizes, no
// allocation); the iteration is double, a float model's functions (`scalar:
// float`) are evaluated in float and its tolerance is float's
// (Precision::kSteadyStateTolerance, scalar_traits.hpp). Preconditions: `rows` are distinct state indices (the
// derivatives that must vanish), weights > 0, bounds from the model.
#pragma once

#include "nmpc/model_traits.hpp"
#include "nmpc/scalar_traits.hpp"
#include "nmpc/dense_kernels.hpp"

#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <cmath>
#include <type_traits>

namespace nmpc {

struct SteadyStateResult {
  bool converged = false;  // max |rows of f| <= tolerance within the iteration limit
  int iterations = 0;
  double residual = 0.0;   // max |rows of f| at the returned input (units of those derivatives)
  int inputs_at_bound = 0; // inputs the model's bounds held (the rest of the balance moved to the others)
};

template <class Model, int NR>
class SteadyStateTarget {
 public:
  // Computes in double whatever the Model's scalar (a target is found once per
  // reference change, not per step).
  using Types = ModelTypes<Model, double>;
  static constexpr int NX = Types::NX, NU = Types::NU;
  using VecX = typename Types::VecX;
  using VecU = typename Types::VecU;
  using VecP = typename Types::VecP;
  using VecOd = typename Types::VecOd;
  using ModelScalarT = ModelScalar<Model>;
  static constexpr double kDefaultTolerance = Precision<ModelScalarT>::kSteadyStateTolerance;

  // rows: the state derivatives to zero; free: the inputs that may move away
  // from the nominal one; weight: the metric of "closest" (the stage cost's).
  SteadyStateTarget(const std::array<int, NR>& rows, const std::array<bool, NU>& free, const VecU& weight)
      : rows_(rows), free_(free), weight_(weight) {
    // The generated Jacobians write their structural non-zeros only.
    fx_.setZero();
    fu_.setZero();
    fp_.setZero();
    fs_.setZero();
    fxs_.setZero();
    fus_.setZero();
    fps_.setZero();
  }

  // u_ss for state x: starts at u_nominal, Gauss-Newton on the minimum-norm
  // correction, inputs that reach a bound of the model held there. On return
  // u holds the last iterate (finite, within the bounds) whether or not it
  // converged.
  SteadyStateResult solve(const VecX& x, const VecU& u_nominal, const VecP& p, const VecOd& od, VecU& u,
                          int max_iterations = 10, double tolerance = kDefaultTolerance) const {
    SteadyStateResult result;
    std::array<bool, NU> active = free_;
    u = u_nominal;
    for (int it = 0;; ++it) {
      evaluate(x, u, p, od);
      Eigen::Matrix<double, NR, 1> r;
      Eigen::Matrix<double, NR, NU> J;
      for (int i = 0; i < NR; ++i) {
        r(i) = f_(rows_[i]);
        J.row(i) = fu_.row(rows_[i]);
      }
      result.residual = r.cwiseAbs().maxCoeff();
      result.iterations = it;
      if (!std::isfinite(result.residual)) break;
      if (result.residual <= tolerance) {
        result.converged = true;
        break;
      }
      if (it == max_iterations) break;
      // New deviation e' (free inputs only) of least |e'|_W with the linearised
      // rows at zero: J_F e'_F = J_F e_F - r, e'_F = W^-1 J_F' (J_F W^-1 J_F')^-1 (J_F e_F - r).
      Eigen::Matrix<double, NU, NR> WinvJt = Eigen::Matrix<double, NU, NR>::Zero();
      VecU e = u - u_nominal;
      Eigen::Matrix<double, NR, 1> b = -r;
      for (int j = 0; j < NU; ++j) {
        if (!active[j]) continue;
        WinvJt.row(j) = J.col(j).transpose() / weight_(j);
        b += J.col(j) * e(j);
      }
      Eigen::Matrix<double, NR, NR> S = J * WinvJt;
      // Fewer free inputs than rows (or a singular direction): least squares,
      // by a small relative regularisation.
      S.diagonal().array() += 1e-12 * (S.diagonal().cwiseAbs().maxCoeff() + 1e-300);
      if (!cholesky_in_place(S)) break;
      cholesky_solve_in_place(S, b);
      const VecU e_new = WinvJt * b;
      for (int j = 0; j < NU; ++j) {
        if (!active[j]) continue;
        const double v = u_nominal(j) + e_new(j);
        const double c = std::clamp(v, Model::kControlMin[j], Model::kControlMax[j]);
        if (c != v) active[j] = false;  // held at its bound from here on
        u(j) = c;
      }
    }
    result.inputs_at_bound = 0;
    for (int j = 0; j < NU; ++j) result.inputs_at_bound += free_[j] && !active[j];
    return result;
  }

 private:
  // f_, fx_, fu_ at (x, u, p, od), in the model's scalar.
  void evaluate(const VecX& x, const VecU& u, const VecP& p, const VecOd& od) const {
    if constexpr (std::is_same_v<ModelScalarT, double>) {
      Model::dynamics_jacobian(x.data(), u.data(), p.data(), od.data(), f_.data(), fx_.data(), fu_.data(),
                               fp_.data());
    } else {
      const Eigen::Matrix<ModelScalarT, NX, 1> xs = x.template cast<ModelScalarT>();
      const Eigen::Matrix<ModelScalarT, NU, 1> us = u.template cast<ModelScalarT>();
      const typename ModelTypes<Model>::VecP ps = p.template cast<ModelScalarT>();
      const typename ModelTypes<Model>::VecOd ods = od.template cast<ModelScalarT>();
      Model::dynamics_jacobian(xs.data(), us.data(), ps.data(), ods.data(), fs_.data(), fxs_.data(), fus_.data(),
                               fps_.data());
      f_ = fs_.template cast<double>();
      fx_ = fxs_.template cast<double>();
      fu_ = fus_.template cast<double>();
    }
  }

  std::array<int, NR> rows_;
  std::array<bool, NU> free_;
  VecU weight_;
  // Workspace of dynamics_jacobian (mutable: solve() is logically const).
  mutable VecX f_;
  mutable Eigen::Matrix<double, NX, NX> fx_;
  mutable Eigen::Matrix<double, NX, NU> fu_;
  mutable Eigen::Matrix<double, NX, (Model::kNp > 0 ? Model::kNp : 1)> fp_;
  // The same for a float model (unused, size-1 placeholders, for a double one).
  static constexpr bool kSingle = !std::is_same_v<ModelScalarT, double>;
  mutable Eigen::Matrix<ModelScalarT, kSingle ? NX : 1, 1> fs_;
  mutable Eigen::Matrix<ModelScalarT, kSingle ? NX : 1, kSingle ? NX : 1> fxs_;
  mutable Eigen::Matrix<ModelScalarT, kSingle ? NX : 1, kSingle ? NU : 1> fus_;
  mutable Eigen::Matrix<ModelScalarT, kSingle ? NX : 1, (kSingle && Model::kNp > 0 ? Model::kNp : 1)> fps_;
};

}  // namespace nmpc
