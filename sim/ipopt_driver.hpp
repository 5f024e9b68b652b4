// What the Ipopt reference solvers (sim/ipopt_reference.hpp for the NMPC NLP,
// sim/ipopt_mhe_reference.hpp for the MHE NLP) share, written once: the
// options, the solve (option setting, timing, statistics), and the base of
// their multiple-shooting TNLPs (evaluation cache, shooting maps, Hessian by
// central differences, sparsity helpers). Host-only: allocates, throws, links
// Ipopt.
//
// Options: tol = 1e-12 (Ipopt's scaled overall NLP error), bound_relax_factor = 0
// (Ipopt's default 1e-8 would let the solution violate the bounds by that much,
// i.e. solve a slightly different problem), print_level = 0 with "sb yes" (no
// banner), MUMPS. Any other Ipopt option can be passed through Options::extra_*.
// Initialize() is fed an empty option stream, so a stray ipopt.opt in the working
// directory is not read.
#pragma once

#include <Eigen/Core>

#include <IpIpoptApplication.hpp>
#include <IpSolveStatistics.hpp>
#include <IpTNLP.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "nmpc/rk4.hpp"

namespace nmpc::sim {

enum class HessianMode {
  kFiniteDifference,  // central differences of the exact Lagrangian gradient (default)
  kLimitedMemory,     // Ipopt's hessian_approximation limited-memory (L-BFGS)
};

struct IpoptReferenceOptions {
  double tol = 1e-12;                 // Ipopt "tol" (scaled overall NLP error)
  int max_iter = 500;                 // Ipopt "max_iter"
  int print_level = 0;                // Ipopt "print_level" (0..12)
  HessianMode hessian = HessianMode::kFiniteDifference;
  double bound_relax_factor = 0.0;    // Ipopt "bound_relax_factor"
  std::string linear_solver = "mumps";
  // Passed to Ipopt after the options above (so they may override them).
  std::vector<std::pair<std::string, std::string>> extra_string;
  std::vector<std::pair<std::string, double>> extra_numeric;
  std::vector<std::pair<std::string, int>> extra_integer;
};

// The part of a reference's Result that describes the solve rather than the solution.
struct IpoptSolveInfo {
  int status = 0;           // Ipopt::ApplicationReturnStatus (0 = Solve_Succeeded)
  bool converged = false;   // status == Solve_Succeeded
  double objective = 0.0;
  int iterations = 0;
  double solve_time_us = 0.0;  // wall clock of OptimizeTNLP
  // Ipopt's unscaled final residuals (SolveStatistics::Infeasibilities).
  double dual_infeasibility = 0.0;
  double constraint_violation = 0.0;
  double complementarity = 0.0;
  double kkt_error = 0.0;
};

// An infinite bound means "none": it reaches Ipopt as +-kIpoptInf, beyond
// nlp_lower/upper_bound_inf = -+1e19.
inline constexpr double kIpoptInf = 1e20;

inline double to_ipopt(double bound) {
  if (std::isinf(bound)) return bound > 0 ? kIpoptInf : -kIpoptInf;
  return bound;
}

// Solves nlp with options and fills info (the TNLP fills the rest of its Result
// in finalize_solution, objective included). Throws std::runtime_error, naming
// `who`, if Ipopt cannot be set up; a failed solve is only info.status.
inline void solve_with_ipopt(const IpoptReferenceOptions& options, Ipopt::SmartPtr<Ipopt::TNLP> nlp,
                             IpoptSolveInfo& info, const std::string& who) {
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app = IpoptApplicationFactory();
  if (!Ipopt::IsValid(app)) throw std::runtime_error(who + ": no IpoptApplication");
  auto* opts = Ipopt::GetRawPtr(app->Options());
  bool ok = true;
  ok &= opts->SetStringValue("sb", "yes");
  ok &= opts->SetIntegerValue("print_level", options.print_level);
  ok &= opts->SetNumericValue("tol", options.tol);
  ok &= opts->SetIntegerValue("max_iter", options.max_iter);
  ok &= opts->SetNumericValue("bound_relax_factor", options.bound_relax_factor);
  ok &= opts->SetStringValue("linear_solver", options.linear_solver);
  ok &= opts->SetNumericValue("nlp_lower_bound_inf", -1e19);
  ok &= opts->SetNumericValue("nlp_upper_bound_inf", 1e19);
  ok &= opts->SetStringValue("hessian_approximation",
                             options.hessian == HessianMode::kLimitedMemory ? "limited-memory" : "exact");
  for (const auto& [name, value] : options.extra_string) ok &= opts->SetStringValue(name, value);
  for (const auto& [name, value] : options.extra_numeric) ok &= opts->SetNumericValue(name, value);
  for (const auto& [name, value] : options.extra_integer) ok &= opts->SetIntegerValue(name, value);
  if (!ok) throw std::runtime_error(who + ": an Ipopt option was rejected");

  std::istringstream no_option_file;
  const Ipopt::ApplicationReturnStatus init = app->Initialize(no_option_file);
  if (init != Ipopt::Solve_Succeeded)
    throw std::runtime_error(who + ": IpoptApplication::Initialize failed (" +
                             std::to_string(static_cast<int>(init)) + ")");

  const auto t0 = std::chrono::steady_clock::now();
  const Ipopt::ApplicationReturnStatus status = app->OptimizeTNLP(nlp);
  const auto t1 = std::chrono::steady_clock::now();
  info.solve_time_us = std::chrono::duration<double, std::micro>(t1 - t0).count();
  info.status = static_cast<int>(status);
  info.converged = status == Ipopt::Solve_Succeeded;
  Ipopt::SmartPtr<Ipopt::SolveStatistics> stats = app->Statistics();
  if (Ipopt::IsValid(stats)) {
    info.iterations = stats->IterationCount();
    stats->Infeasibilities(info.dual_infeasibility, info.constraint_violation, info.complementarity,
                           info.kkt_error);
  }
}

// Variable bounds lo..hi of one block, written at x_l / x_u.
template <class Vec>
void put_bounds(const Vec& lo, const Vec& hi, Ipopt::Number* x_l, Ipopt::Number* x_u) {
  for (int i = 0; i < lo.size(); ++i) {
    x_l[i] = to_ipopt(lo(i));
    x_u[i] = to_ipopt(hi(i));
  }
}
inline void put_free(int n, Ipopt::Number* x_l, Ipopt::Number* x_u) {
  std::fill_n(x_l, n, -kIpoptInf);
  std::fill_n(x_u, n, kIpoptInf);
}

// Sparsity entries appended at e: a dense rows x cols block (column-major), a
// diagonal of n entries, the lower triangle of a dim x dim diagonal block
// (column by column), each with its top-left corner at (row0, col0).
inline void dense_pattern(int row0, int col0, int rows, int cols, Ipopt::Index* iRow, Ipopt::Index* jCol,
                          int& e) {
  for (int j = 0; j < cols; ++j)
    for (int i = 0; i < rows; ++i, ++e) {
      iRow[e] = row0 + i;
      jCol[e] = col0 + j;
    }
}
inline void diagonal_pattern(int row0, int col0, int n, Ipopt::Index* iRow, Ipopt::Index* jCol, int& e) {
  for (int i = 0; i < n; ++i, ++e) {
    iRow[e] = row0 + i;
    jCol[e] = col0 + i;
  }
}
inline void lower_triangle_pattern(int offset, int dim, Ipopt::Index* iRow, Ipopt::Index* jCol, int& e) {
  for (int j = 0; j < dim; ++j)
    for (int i = j; i < dim; ++i, ++e) {
      iRow[e] = offset + i;
      jCol[e] = offset + j;
    }
}

// Values of a dense block in dense_pattern's order, appended at e.
template <class Mat>
void append_column_major(const Mat& m, Ipopt::Number* values, int& e) {
  for (int j = 0; j < m.cols(); ++j)
    for (int i = 0; i < m.rows(); ++i) values[e++] = m(i, j);
}

// The Hessian block of a function at z from central differences of its exact
// gradient grad(z, g) (step ~ eps^(1/3), relative error ~1e-10), symmetrised,
// appended at e in lower_triangle_pattern's order. The generated code has no
// second derivatives; the error only affects Ipopt's rate of convergence, not
// the point it converges to (the KKT residuals it tests are exact).
template <int D, class Grad>
void append_fd_hessian(const Eigen::Matrix<double, D, 1>& z, Grad&& grad, Ipopt::Number* values, int& e) {
  using Vec = Eigen::Matrix<double, D, 1>;
  const double rel = std::cbrt(std::numeric_limits<double>::epsilon());
  Eigen::Matrix<double, D, D> H;
  Vec gp, gm;
  for (int j = 0; j < D; ++j) {
    const double h = rel * std::max(1.0, std::abs(z(j)));
    Vec zp = z, zm = z;
    zp(j) += h;
    zm(j) -= h;
    grad(zp, gp);
    grad(zm, gm);
    H.col(j) = (gp - gm) / (zp(j) - zm(j));
  }
  for (int j = 0; j < D; ++j)
    for (int i = j; i < D; ++i) values[e++] = 0.5 * (H(i, j) + H(j, i));
}

// The base of a reference's TNLP. Stage k's variables start at x[k * kStride]
// with (X_k, U_k); the final node X_N at x[N * kStride]. It caches, per
// iterate, the objective and its gradient (evaluate_objective) and the shooting
// maps F(X_k, U_k) with their Jacobians [A_k B_k] (integrate_stage), and holds
// the integrator and output workspaces the derived evaluations use. Every
// constraint of these NLPs is an equality g(w) = 0.
template <class Model, int kStride>
class ShootingTnlp : public Ipopt::TNLP {
 public:
  static constexpr int NX = Model::kNx;
  static constexpr int NU = Model::kNu;
  static constexpr int NY = Model::kNy;
  static constexpr int NYN = Model::kNyN;
  static constexpr int N = Model::kN;

  using Integrator = nmpc::Rk4Integrator<Model>;
  using VecX = Eigen::Matrix<double, NX, 1>;
  using VecU = Eigen::Matrix<double, NU, 1>;
  using VecY = Eigen::Matrix<double, NY, 1>;
  using VecYN = Eigen::Matrix<double, NYN, 1>;
  using MatXX = typename Integrator::MatXX;
  using MatXU = typename Integrator::MatXU;

  bool get_nlp_info(Ipopt::Index& n, Ipopt::Index& m, Ipopt::Index& nnz_jac_g, Ipopt::Index& nnz_h_lag,
                    IndexStyleEnum& index_style) override {
    n = num_vars_;
    m = num_cons_;
    nnz_jac_g = jac_nnz_;
    nnz_h_lag = hess_nnz_;
    index_style = C_STYLE;
    return true;
  }

  bool get_bounds_info(Ipopt::Index n, Ipopt::Number* x_l, Ipopt::Number* x_u, Ipopt::Index m,
                       Ipopt::Number* g_l, Ipopt::Number* g_u) override {
    if (n != num_vars_ || m != num_cons_) return false;
    variable_bounds(x_l, x_u);
    std::fill(g_l, g_l + m, 0.0);
    std::fill(g_u, g_u + m, 0.0);
    return true;
  }

  void finalize_solution(Ipopt::SolverReturn, Ipopt::Index n, const Ipopt::Number* x,
                         const Ipopt::Number* z_L, const Ipopt::Number* z_U, Ipopt::Index m,
                         const Ipopt::Number*, const Ipopt::Number* lambda, Ipopt::Number obj_value,
                         const Ipopt::IpoptData*, Ipopt::IpoptCalculatedQuantities*) override {
    if (n != num_vars_ || m != num_cons_) return;
    store_solution(x, z_L, z_U, lambda, obj_value);
  }

  bool eval_f(Ipopt::Index n, const Ipopt::Number* x, bool new_x, Ipopt::Number& obj_value) override {
    if (n != num_vars_) return false;
    update_outputs(x, new_x);
    obj_value = objective_;
    return std::isfinite(obj_value);
  }

  bool eval_grad_f(Ipopt::Index n, const Ipopt::Number* x, bool new_x, Ipopt::Number* grad_f) override {
    if (n != num_vars_) return false;
    update_outputs(x, new_x);
    std::copy(grad_.begin(), grad_.end(), grad_f);
    return true;
  }

 protected:
  // hess_nnz: that of the finite-difference Hessian; none is passed to Ipopt for
  // HessianMode::kLimitedMemory (Ipopt approximates it).
  ShootingTnlp(int num_vars, int num_cons, int jac_nnz, int hess_nnz, HessianMode hessian)
      : num_vars_(num_vars),
        num_cons_(num_cons),
        jac_nnz_(jac_nnz),
        hess_nnz_(hessian == HessianMode::kFiniteDifference ? hess_nnz : 0) {
    yx_.setZero();
    yu_.setZero();
    ynx_.setZero();
    next_.resize(N);
    a_.resize(N);
    b_.resize(N);
  }

  static constexpr int x_offset(int k) { return k * kStride; }
  static constexpr int u_offset(int k) { return k * kStride + NX; }

  // Bounds of all variables (to_ipopt's values), written at x_l / x_u.
  virtual void variable_bounds(Ipopt::Number* x_l, Ipopt::Number* x_u) const = 0;
  // Ipopt's final point, bound multipliers z_L / z_U, constraint multipliers and objective.
  virtual void store_solution(const Ipopt::Number* x, const Ipopt::Number* z_L, const Ipopt::Number* z_U,
                              const Ipopt::Number* lambda, double objective) = 0;
  // The objective at x and its gradient (grad: zeros on entry, one entry per variable).
  virtual double evaluate_objective(const Ipopt::Number* x, std::vector<double>& grad) = 0;
  // next = F(xk, uk) of stage k, with a = dF/dx, b = dF/du.
  virtual void integrate_stage(int k, const VecX& xk, const VecU& uk, VecX& next, MatXX& a, MatXU& b) = 0;

  // Fills next_, a_, b_ at x (once per iterate); next_finite_ says whether all are finite.
  void update_dynamics(const Ipopt::Number* x, bool new_x) {
    if (new_x) invalidate();
    if (dynamics_valid_) return;
    next_finite_ = true;
    for (int k = 0; k < N; ++k) {
      const VecX xk = Eigen::Map<const VecX>(x + x_offset(k));
      const VecU uk = Eigen::Map<const VecU>(x + u_offset(k));
      integrate_stage(k, xk, uk, next_[k], a_[k], b_[k]);
      next_finite_ = next_finite_ && next_[k].allFinite() && a_[k].allFinite() && b_[k].allFinite();
    }
    dynamics_valid_ = true;
  }

  Integrator integrator_;
  bool next_finite_ = true;
  std::vector<VecX> next_;
  std::vector<MatXX> a_;
  std::vector<MatXU> b_;
  MatXX a_tmp_;  // the Jacobians of the Hessian's finite-difference evaluations
  MatXU b_tmp_;
  VecY y_;
  Eigen::Matrix<double, NY, NX> yx_;
  Eigen::Matrix<double, NY, NU> yu_;
  VecYN yn_;
  Eigen::Matrix<double, NYN, NX> ynx_;

 private:
  void update_outputs(const Ipopt::Number* x, bool new_x) {
    if (new_x) invalidate();
    if (outputs_valid_) return;
    grad_.assign(num_vars_, 0.0);
    objective_ = evaluate_objective(x, grad_);
    outputs_valid_ = true;
  }

  void invalidate() {
    outputs_valid_ = false;
    dynamics_valid_ = false;
  }

  const int num_vars_, num_cons_, jac_nnz_, hess_nnz_;
  bool outputs_valid_ = false;
  bool dynamics_valid_ = false;
  double objective_ = 0.0;
  std::vector<double> grad_;
};

}  // namespace nmpc::sim
