// Ipopt reference solver for the multiple-shooting NMPC NLP of a generated model.
//
// IpoptReference<Model> solves, to a tight tolerance, the same discretised
// optimal-control problem that the RTI solver iterates on, so that the two can
// be compared point for point (host-only code: it allocates, throws and links
// Ipopt; it is not meant for the real-time loop).
//
// The NLP. Variables X_0..X_N (kNx each) and U_0..U_{N-1} (kNu each), with
// N = Model::kN, all in solver units (value / kStateScale, like the model):
//
//   min  1/2 sum_{k=0}^{N-1} |y(X_k, U_k, p, od_k) - yref_k|^2_W
//      + 1/2 |yN(X_N, p, od_N) - yNref|^2_WN                         (W, WN diagonal)
//   s.t. X_0 = x0
//        X_{k+1} = F(X_k, U_k, p, od_k),   k = 0..N-1   (nmpc::Rk4Integrator::simulate)
//        umin_k <= U_k <= umax_k,          k = 0..N-1
//        xmin_k <= X_k <= xmax_k,          k = 1..N     (X_0 is fixed by x0)
//
// An infinite bound (+-inf, as in Model::kStateMin etc.) means "none": it is
// passed to Ipopt as +-1e20, beyond nlp_lower/upper_bound_inf = -+1e19.
//
// Derivatives. The objective gradient comes from the generated output Jacobians
// and the constraint Jacobian from Rk4Integrator::integrate (the exact
// derivative of the discrete RK4 map), both exact. The constraint Jacobian is
// sparse with the multiple-shooting block structure (dense [A_k B_k] and -I per
// dynamics row block). The Hessian of the Lagrangian is, by default
// (HessianMode::kFiniteDifference), the central difference of the exact stage
// Lagrangian gradients sigma * grad f_k + [A_k B_k]' lambda_{k+1}, symmetrised
// (block diagonal in the stages, relative error ~1e-10): the generated code has
// no second derivatives. Its error only affects the rate of convergence, never
// the point Ipopt converges to, because the KKT residuals Ipopt tests are exact.
// One Hessian costs 2 (kNx + kNu) integrations per stage (~1 ms for N = 30);
// Ipopt then needs 10-25 iterations on the shipped problems.
// HessianMode::kLimitedMemory uses Ipopt's L-BFGS instead. Measured on the
// shipped problems it is not fit for a reference: on the L-NMPC (controls ~600
// rad/s next to angles ~0.3 rad) it does not converge in 3000 iterations even
// at tol = 1e-8 (histories 6, 20, 50), and on the H-NMPC it stops at
// Solved_To_Acceptable_Level after ~1400 iterations (~8 s).
//
// Variable order inside Ipopt (interleaved, so that the KKT matrix is banded):
//   [X_0, U_0, X_1, U_1, ..., X_{N-1}, U_{N-1}, X_N];
// constraint order: [X_0 - x0, F_0 - X_1, ..., F_{N-1} - X_N].
//
// Multiplier conventions (Ipopt's): the Lagrangian is
//   f + sum_k lambda_k' g_k - z_L' (w - w_L) + z_U' (w_U - w)   (z_L, z_U >= 0)
// with g_0 = X_0 - x0 and g_{k+1} = F_k - X_{k+1}, so Result::lambda[k + 1] is
// the multiplier pi_k of the dynamics F_k - X_{k+1} = 0 in the OcpQpIpm
// convention (include/nmpc/ocp_qp_ipm.hpp), and the bound multipliers are
// lam_lb / lam_ub there. Multipliers of absent bounds are 0.
//
// Default data (constructor): x0 = 0, references, weights, bounds, parameters
// and online data from the Model's constants; no initial guess. Without an
// initial guess, U_k = clamp(0, umin_k, umax_k) and X is the forward simulation
// of those controls from x0 (a feasible start for the dynamics).
//
// Options (IpoptReferenceOptions) and the solve: sim/ipopt_driver.hpp.
//
// Not thread-safe (one object per thread); deterministic: the same data give
// bit-identical results.
#pragma once

#include "sim/ipopt_driver.hpp"

namespace nmpc::sim {

template <class Model>
class IpoptReference {
 public:
  static constexpr int NX = Model::kNx;
  static constexpr int NU = Model::kNu;
  static constexpr int NP = Model::kNp;
  static constexpr int NOD = Model::kNod;
  static constexpr int NY = Model::kNy;
  static constexpr int NYN = Model::kNyN;
  static constexpr int N = Model::kN;
  static constexpr int NZ = NX + NU;  // one stage's variables (X_k, U_k)

  using VecX = Eigen::Matrix<double, NX, 1>;
  using VecU = Eigen::Matrix<double, NU, 1>;
  using VecP = Eigen::Matrix<double, NP, 1>;
  using VecOd = Eigen::Matrix<double, NOD, 1>;
  using VecY = Eigen::Matrix<double, NY, 1>;
  using VecYN = Eigen::Matrix<double, NYN, 1>;
  using Options = IpoptReferenceOptions;

  // status, converged, objective, iterations, timing, residuals: IpoptSolveInfo.
  struct Result : IpoptSolveInfo {
    std::vector<VecX> X;      // N + 1 states (solver units)
    std::vector<VecU> U;      // N controls
    std::vector<VecX> lambda;  // N + 1 equality multipliers (see the header comment)
    std::vector<VecX> z_lower_x, z_upper_x;  // N + 1 state bound multipliers (0 for X_0)
    std::vector<VecU> z_lower_u, z_upper_u;  // N control bound multipliers
  };

  IpoptReference() {
    x0_.setZero();
    for (int i = 0; i < NY; ++i) w_(i) = Model::kStageWeight[i];
    for (int i = 0; i < NYN; ++i) wn_(i) = Model::kTerminalWeight[i];
    VecY yref;
    for (int i = 0; i < NY; ++i) yref(i) = Model::kStageReference[i];
    yref_.assign(N, yref);
    for (int i = 0; i < NYN; ++i) yref_n_(i) = Model::kTerminalReference[i];
    for (int i = 0; i < NP; ++i) p_(i) = Model::kParameterDefault[i];
    VecOd od;
    for (int i = 0; i < NOD; ++i) od(i) = Model::kOnlineDataDefault[i];
    od_.assign(N + 1, od);
    VecU umin, umax;
    for (int i = 0; i < NU; ++i) {
      umin(i) = Model::kControlMin[i];
      umax(i) = Model::kControlMax[i];
    }
    umin_.assign(N, umin);
    umax_.assign(N, umax);
    VecX xmin, xmax;
    for (int i = 0; i < NX; ++i) {
      xmin(i) = Model::kStateMin[i];
      xmax(i) = Model::kStateMax[i];
    }
    xmin_.assign(N + 1, xmin);
    xmax_.assign(N + 1, xmax);
  }

  // ---- problem data -------------------------------------------------------
  void set_initial_state(const VecX& x0) { x0_ = x0; }
  void set_parameters(const VecP& p) { p_ = p; }

  // Stage k = 0..N-1 reference, or all stages at once.
  void set_stage_reference(int k, const VecY& yref) { yref_.at(check_stage(k, N)) = yref; }
  void set_stage_references(const VecY& yref) { yref_.assign(N, yref); }
  void set_stage_references(const std::vector<VecY>& yref) {
    check_size(yref.size(), N, "stage references");
    yref_ = yref;
  }
  void set_terminal_reference(const VecYN& yref_n) { yref_n_ = yref_n; }

  // Diagonals of W and WN (default: the Model's).
  void set_stage_weight(const VecY& w) { w_ = w; }
  void set_terminal_weight(const VecYN& wn) { wn_ = wn; }

  // Online data od_k, k = 0..N (od_N enters the terminal output only).
  void set_online_data(int k, const VecOd& od) { od_.at(check_stage(k, N + 1)) = od; }
  void set_online_data(const VecOd& od) { od_.assign(N + 1, od); }
  void set_online_data(const std::vector<VecOd>& od) {
    check_size(od.size(), N + 1, "online data");
    od_ = od;
  }

  // Control bounds of stage k = 0..N-1, or of all stages.
  void set_control_bounds(int k, const VecU& umin, const VecU& umax) {
    check_stage(k, N);
    umin_[k] = umin;
    umax_[k] = umax;
  }
  void set_control_bounds(const VecU& umin, const VecU& umax) {
    umin_.assign(N, umin);
    umax_.assign(N, umax);
  }
  // State bounds of node k = 1..N, or of all nodes (those of X_0 are ignored).
  void set_state_bounds(int k, const VecX& xmin, const VecX& xmax) {
    check_stage(k, N + 1);
    xmin_[k] = xmin;
    xmax_[k] = xmax;
  }
  void set_state_bounds(const VecX& xmin, const VecX& xmax) {
    xmin_.assign(N + 1, xmin);
    xmax_.assign(N + 1, xmax);
  }

  // Initial guess: X (N + 1) and U (N). Kept for every later solve() until
  // replaced or cleared; X_0 of the guess need not equal x0.
  void set_initial_guess(const std::vector<VecX>& X, const std::vector<VecU>& U) {
    check_size(X.size(), N + 1, "initial guess X");
    check_size(U.size(), N, "initial guess U");
    guess_x_ = X;
    guess_u_ = U;
  }
  // Controls only: X is their forward simulation from x0 (at solve time).
  void set_initial_guess(const std::vector<VecU>& U) {
    check_size(U.size(), N, "initial guess U");
    guess_x_.clear();
    guess_u_ = U;
  }
  void clear_initial_guess() {
    guess_x_.clear();
    guess_u_.clear();
  }

  void set_options(const Options& options) { options_ = options; }
  const Options& options() const { return options_; }

  // Read access to the data (tests, reports).
  const VecX& initial_state() const { return x0_; }
  const VecP& parameters() const { return p_; }
  const std::vector<VecY>& stage_references() const { return yref_; }
  const VecYN& terminal_reference() const { return yref_n_; }
  const VecY& stage_weight() const { return w_; }
  const VecYN& terminal_weight() const { return wn_; }
  const std::vector<VecOd>& online_data() const { return od_; }
  const std::vector<VecU>& control_min() const { return umin_; }
  const std::vector<VecU>& control_max() const { return umax_; }
  const std::vector<VecX>& state_min() const { return xmin_; }
  const std::vector<VecX>& state_max() const { return xmax_; }

  // The objective of the NLP at (X, U) (independent of Ipopt).
  double objective(const std::vector<VecX>& X, const std::vector<VecU>& U) const {
    check_size(X.size(), N + 1, "X");
    check_size(U.size(), N, "U");
    double f = 0.0;
    Eigen::Matrix<double, NY, 1> y;
    Eigen::Matrix<double, NY, NX> yx = Eigen::Matrix<double, NY, NX>::Zero();
    Eigen::Matrix<double, NY, NU> yu = Eigen::Matrix<double, NY, NU>::Zero();
    for (int k = 0; k < N; ++k) {
      Model::stage_output(X[k].data(), U[k].data(), p_.data(), od_[k].data(), y.data(),
                          yx.data(), yu.data());
      f += 0.5 * (y - yref_[k]).cwiseAbs2().dot(w_);
    }
    Eigen::Matrix<double, NYN, 1> yn;
    Eigen::Matrix<double, NYN, NX> ynx = Eigen::Matrix<double, NYN, NX>::Zero();
    Model::terminal_output(X[N].data(), p_.data(), od_[N].data(), yn.data(), ynx.data());
    f += 0.5 * (yn - yref_n_).cwiseAbs2().dot(wn_);
    return f;
  }

  // Solves the NLP. Throws std::runtime_error if Ipopt cannot be initialised;
  // any other failure is reported in Result::status (Result::converged false),
  // with the last iterate Ipopt returned (if any).
  Result solve() {
    Result result;
    solve_with_ipopt(options_, new Nlp(*this, result), result, "IpoptReference");
    return result;
  }

 private:
  using Integrator = nmpc::Rk4Integrator<Model>;
  using MatXX = typename Integrator::MatXX;
  using MatXU = typename Integrator::MatXU;
  using VecZ = Eigen::Matrix<double, NZ, 1>;

  static constexpr int kNumVars = N * NZ + NX;
  static constexpr int kNumCons = (N + 1) * NX;
  static constexpr int kJacNnz = NX + N * (NX * NZ + NX);
  static constexpr int kHessNnz = N * NZ * (NZ + 1) / 2 + NX * (NX + 1) / 2;

  static int check_stage(int k, int count) {
    if (k < 0 || k >= count) throw std::out_of_range("IpoptReference: stage index out of range");
    return k;
  }
  static void check_size(std::size_t size, int expected, const char* what) {
    if (size != static_cast<std::size_t>(expected))
      throw std::invalid_argument(std::string("IpoptReference: wrong number of ") + what);
  }

  // The TNLP: evaluates the NLP for Ipopt; writes the solution into *result.
  class Nlp : public ShootingTnlp<Model, NZ> {
    using Base = ShootingTnlp<Model, NZ>;
    using Base::a_, Base::a_tmp_, Base::b_, Base::b_tmp_, Base::integrator_, Base::next_,
        Base::next_finite_, Base::x_offset, Base::u_offset, Base::y_, Base::yn_, Base::ynx_,
        Base::yu_, Base::yx_;

   public:
    Nlp(const IpoptReference& data, Result& result)
        : Base(kNumVars, kNumCons, kJacNnz, kHessNnz, data.options_.hessian),
          d_(data),
          result_(result) {}

    void variable_bounds(Ipopt::Number* x_l, Ipopt::Number* x_u) const override {
      for (int k = 0; k <= N; ++k) {
        if (k == 0)  // X_0 is fixed by its equality constraint
          put_free(NX, x_l + x_offset(k), x_u + x_offset(k));
        else
          put_bounds(d_.xmin_[k], d_.xmax_[k], x_l + x_offset(k), x_u + x_offset(k));
        if (k == N) break;
        put_bounds(d_.umin_[k], d_.umax_[k], x_l + u_offset(k), x_u + u_offset(k));
      }
    }

    bool get_starting_point(Ipopt::Index n, bool init_x, Ipopt::Number* x, bool init_z,
                            Ipopt::Number*, Ipopt::Number*, Ipopt::Index, bool init_lambda,
                            Ipopt::Number*) override {
      if (n != kNumVars || !init_x || init_z || init_lambda) return false;
      std::vector<VecU> U = d_.guess_u_;
      if (U.empty()) {
        U.resize(N);
        for (int k = 0; k < N; ++k)
          U[k] = VecU::Zero().cwiseMax(d_.umin_[k]).cwiseMin(d_.umax_[k]);
      }
      std::vector<VecX> X = d_.guess_x_;
      if (X.empty()) {
        X.resize(N + 1);
        X[0] = d_.x0_;
        for (int k = 0; k < N; ++k) Integrator::simulate(X[k], U[k], d_.p_, d_.od_[k], X[k + 1]);
      }
      for (int k = 0; k <= N; ++k) {
        Eigen::Map<VecX>(x + x_offset(k)) = X[k];
        if (k < N) Eigen::Map<VecU>(x + u_offset(k)) = U[k];
      }
      return true;
    }

    bool eval_g(Ipopt::Index n, const Ipopt::Number* x, bool new_x, Ipopt::Index m,
                Ipopt::Number* g) override {
      if (n != kNumVars || m != kNumCons) return false;
      this->update_dynamics(x, new_x);
      Eigen::Map<VecX>{g} = Eigen::Map<const VecX>{x} - d_.x0_;
      for (int k = 0; k < N; ++k)
        Eigen::Map<VecX>(g + (k + 1) * NX) = next_[k] - Eigen::Map<const VecX>(x + x_offset(k + 1));
      return next_finite_;
    }

    bool eval_jac_g(Ipopt::Index n, const Ipopt::Number* x, bool new_x, Ipopt::Index m,
                    Ipopt::Index nele_jac, Ipopt::Index* iRow, Ipopt::Index* jCol,
                    Ipopt::Number* values) override {
      if (n != kNumVars || m != kNumCons || nele_jac != kJacNnz) return false;
      if (values == nullptr) {
        int e = 0;
        diagonal_pattern(0, x_offset(0), NX, iRow, jCol, e);
        for (int k = 0; k < N; ++k) {
          const int row0 = (k + 1) * NX;
          dense_pattern(row0, x_offset(k), NX, NZ, iRow, jCol, e);  // [A_k B_k]
          diagonal_pattern(row0, x_offset(k + 1), NX, iRow, jCol, e);  // -I on X_{k+1}
        }
        return e == kJacNnz;
      }
      this->update_dynamics(x, new_x);
      int e = 0;
      for (int i = 0; i < NX; ++i) values[e++] = 1.0;
      for (int k = 0; k < N; ++k) {
        append_column_major(a_[k], values, e);
        append_column_major(b_[k], values, e);
        for (int i = 0; i < NX; ++i) values[e++] = -1.0;
      }
      return next_finite_;
    }

    bool eval_h(Ipopt::Index n, const Ipopt::Number* x, bool, Ipopt::Number obj_factor,
                Ipopt::Index m, const Ipopt::Number* lambda, bool, Ipopt::Index nele_hess,
                Ipopt::Index* iRow, Ipopt::Index* jCol, Ipopt::Number* values) override {
      if (n != kNumVars || m != kNumCons || nele_hess != kHessNnz) return false;
      if (values == nullptr) {  // lower triangle of each stage block, then the terminal one
        int e = 0;
        for (int k = 0; k < N; ++k) lower_triangle_pattern(x_offset(k), NZ, iRow, jCol, e);
        lower_triangle_pattern(x_offset(N), NX, iRow, jCol, e);
        return e == kHessNnz;
      }
      int e = 0;
      for (int k = 0; k < N; ++k) {
        const Eigen::Map<const VecX> lam(lambda + (k + 1) * NX);
        append_fd_hessian(
            VecZ(Eigen::Map<const VecZ>(x + x_offset(k))),
            [&](const VecZ& z, VecZ& g) { stage_lagrangian_gradient(k, z, obj_factor, lam, g); },
            values, e);
      }
      append_fd_hessian(
          VecX(Eigen::Map<const VecX>(x + x_offset(N))),
          [&](const VecX& xn, VecX& g) { terminal_gradient(xn, obj_factor, g); }, values, e);
      return std::all_of(values, values + kHessNnz, [](double v) { return std::isfinite(v); });
    }

    void store_solution(const Ipopt::Number* x, const Ipopt::Number* z_L, const Ipopt::Number* z_U,
                        const Ipopt::Number* lambda, double objective) override {
      Result& r = result_;
      r.X.resize(N + 1);
      r.U.resize(N);
      r.lambda.resize(N + 1);
      r.z_lower_x.assign(N + 1, VecX::Zero());
      r.z_upper_x.assign(N + 1, VecX::Zero());
      r.z_lower_u.resize(N);
      r.z_upper_u.resize(N);
      for (int k = 0; k <= N; ++k) {
        r.X[k] = Eigen::Map<const VecX>(x + x_offset(k));
        r.lambda[k] = Eigen::Map<const VecX>(lambda + k * NX);
        if (k > 0) {
          r.z_lower_x[k] = Eigen::Map<const VecX>(z_L + x_offset(k));
          r.z_upper_x[k] = Eigen::Map<const VecX>(z_U + x_offset(k));
        }
        if (k == N) break;
        r.U[k] = Eigen::Map<const VecU>(x + u_offset(k));
        r.z_lower_u[k] = Eigen::Map<const VecU>(z_L + u_offset(k));
        r.z_upper_u[k] = Eigen::Map<const VecU>(z_U + u_offset(k));
      }
      r.objective = objective;
    }

   private:
    // sigma * grad f_k + [A_k B_k]' lam at z = (X_k, U_k).
    void stage_lagrangian_gradient(int k, const VecZ& z, double sigma, const Eigen::Map<const VecX>& lam,
                                   VecZ& g) {
      const VecX xk = z.template head<NX>();
      const VecU uk = z.template tail<NU>();
      Model::stage_output(xk.data(), uk.data(), d_.p_.data(), d_.od_[k].data(), y_.data(),
                          yx_.data(), yu_.data());
      const VecY wr = sigma * d_.w_.cwiseProduct(y_ - d_.yref_[k]);
      VecX xnext;
      integrate_stage(k, xk, uk, xnext, a_tmp_, b_tmp_);
      g.template head<NX>().noalias() = yx_.transpose() * wr;
      g.template head<NX>().noalias() += a_tmp_.transpose() * lam;
      g.template tail<NU>().noalias() = yu_.transpose() * wr;
      g.template tail<NU>().noalias() += b_tmp_.transpose() * lam;
    }

    void terminal_gradient(const VecX& xn, double sigma, VecX& g) {
      Model::terminal_output(xn.data(), d_.p_.data(), d_.od_[N].data(), yn_.data(), ynx_.data());
      g.noalias() = ynx_.transpose() * (sigma * d_.wn_.cwiseProduct(yn_ - d_.yref_n_));
    }

    double evaluate_objective(const Ipopt::Number* x, std::vector<double>& grad) override {
      double f = 0.0;
      for (int k = 0; k < N; ++k) {
        const Eigen::Map<const VecX> xk(x + x_offset(k));
        const Eigen::Map<const VecU> uk(x + u_offset(k));
        Model::stage_output(xk.data(), uk.data(), d_.p_.data(), d_.od_[k].data(), y_.data(),
                            yx_.data(), yu_.data());
        const VecY r = y_ - d_.yref_[k];
        const VecY wr = d_.w_.cwiseProduct(r);
        f += 0.5 * r.dot(wr);
        Eigen::Map<VecX>(grad.data() + x_offset(k)).noalias() = yx_.transpose() * wr;
        Eigen::Map<VecU>(grad.data() + u_offset(k)).noalias() = yu_.transpose() * wr;
      }
      const Eigen::Map<const VecX> xn(x + x_offset(N));
      Model::terminal_output(xn.data(), d_.p_.data(), d_.od_[N].data(), yn_.data(), ynx_.data());
      const VecYN rn = yn_ - d_.yref_n_;
      const VecYN wrn = d_.wn_.cwiseProduct(rn);
      f += 0.5 * rn.dot(wrn);
      Eigen::Map<VecX>(grad.data() + x_offset(N)).noalias() = ynx_.transpose() * wrn;
      return f;
    }

    void integrate_stage(int k, const VecX& xk, const VecU& uk, VecX& next, MatXX& a,
                         MatXU& b) override {
      integrator_.integrate(xk, uk, d_.p_, d_.od_[k], next, a, b);
    }

    const IpoptReference& d_;
    Result& result_;
  };

  VecX x0_;
  VecP p_;
  VecY w_;
  VecYN wn_;
  std::vector<VecY> yref_;
  VecYN yref_n_;
  std::vector<VecOd> od_;
  std::vector<VecU> umin_, umax_;
  std::vector<VecX> xmin_, xmax_;
  std::vector<VecX> guess_x_;
  std::vector<VecU> guess_u_;
  Options options_;
};

}  // namespace nmpc::sim
