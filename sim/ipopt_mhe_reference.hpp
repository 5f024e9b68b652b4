// Ipopt reference solver for the moving-horizon-estimation NLP of a generated
// estimator model (the NLP of include/nmpc/mhe.hpp, full window).
//
// IpoptMheReference<Model> solves, to a tight tolerance, the NLP that
// nmpc::MheSolver iterates on, so that the two can be compared point for point
// (host-only: it allocates, throws and links Ipopt).
//
// The NLP. Variables X_0..X_N (kNx), U_0..U_{N-1} (kNu, the measured controls)
// and W_0..W_{N-1} (kNx, process noise), N = Model::kN, solver units:
//
//   min  1/2 |X_0 - xbar|^2_PL + 1/2 sum_{k<N} |y(X_k, U_k) - z_k|^2_V
//        + 1/2 |yN(X_N) - zN|^2_VN + 1/2 sum_{k<N} |W_k|^2_Wp
//   s.t. X_{k+1} = F(X_k, U_k) + W_k,   k = 0..N-1   (nmpc::Rk4Integrator::simulate)
//        xmin <= X_k <= xmax,            k = 0..N     (X_0 is free: no equality on it)
//        umin <= U_k <= umax
//
// with |r|^2_V = r'diag(V)r and |r|^2_PL = r'PL r (PL symmetric, dense: the
// filter arrival update's is); PL = diag(kArrivalWeight), V, VN, Wp default to the Model's
// kArrivalWeight, kStageWeight, kTerminalWeight, kProcessNoiseWeight, xbar to
// kArrivalPrior, the bounds to kStateMin/Max and kControlMin/Max; measurements
// default to zero.
//
// Derivatives as in IpoptReference (sim/ipopt_reference.hpp): exact gradients
// and constraint Jacobian (Rk4Integrator::integrate), and by default a Hessian
// of the Lagrangian from central differences of the exact stage Lagrangian
// gradients in (X_k, U_k); the noise block is the exact constant diag(Wp).
// The options (IpoptReferenceOptions) and the solve: sim/ipopt_driver.hpp.
//
// Variable order (interleaved, banded KKT matrix):
//   [X_0, U_0, W_0, X_1, U_1, W_1, ..., X_{N-1}, U_{N-1}, W_{N-1}, X_N];
// constraint k: F(X_k, U_k) + W_k - X_{k+1} = 0. Result::lambda[k] is its
// multiplier in Ipopt's convention (f + lambda'g).
//
// The outputs are the Model's, any functions (MheSolver's measurement layout:
// stage outputs [the sensors' (kNyN); the measured controls' (kNu)]).
// Default starting point: X_k = xbar, with the measured value for a state that
// a sensor measures itself (Model::kTerminalOutputState), U_k = the measured
// controls, W_k consistent with the dynamics.
#pragma once

#include "sim/ipopt_driver.hpp"

namespace nmpc::sim {

template <class Model>
class IpoptMheReference {
 public:
  static constexpr int NX = Model::kNx;
  static constexpr int NU = Model::kNu;
  static constexpr int NY = Model::kNy;
  static constexpr int NYN = Model::kNyN;
  static constexpr int N = Model::kN;
  static constexpr int NS = NX + NU;       // (X_k, U_k): the finite-difference block
  static constexpr int NZ = NX + NU + NX;  // one stage's variables (X_k, U_k, W_k)
  static_assert(Model::kNp == 0 && Model::kNod == 0, "IpoptMheReference: no parameters or online data");

  using VecX = Eigen::Matrix<double, NX, 1>;
  using VecU = Eigen::Matrix<double, NU, 1>;
  using VecY = Eigen::Matrix<double, NY, 1>;
  using VecYN = Eigen::Matrix<double, NYN, 1>;
  using Options = IpoptReferenceOptions;

  // status, converged, objective, iterations, timing, residuals: IpoptSolveInfo.
  struct Result : IpoptSolveInfo {
    std::vector<VecX> X;     // N + 1 states (solver units)
    std::vector<VecU> U;     // N controls
    std::vector<VecX> W;     // N process noise vectors
    std::vector<VecX> lambda;  // N dynamics multipliers
  };

  IpoptMheReference() {
    for (int i = 0; i < NY; ++i) v_(i) = Model::kStageWeight[i];
    for (int i = 0; i < NYN; ++i) vn_(i) = Model::kTerminalWeight[i];
    pl_.setZero();
    for (int i = 0; i < NX; ++i) {
      pl_(i, i) = Model::kArrivalWeight[i];
      wp_(i) = Model::kProcessNoiseWeight[i];
      xbar_(i) = Model::kArrivalPrior[i];
      xmin_(i) = Model::kStateMin[i];
      xmax_(i) = Model::kStateMax[i];
    }
    for (int i = 0; i < NU; ++i) {
      umin_(i) = Model::kControlMin[i];
      umax_(i) = Model::kControlMax[i];
    }
    z_.assign(N, VecY::Zero());
    zn_.setZero();
  }

  // ---- problem data -------------------------------------------------------
  void set_stage_measurement(int k, const VecY& z) {
    if (k < 0 || k >= N) throw std::out_of_range("IpoptMheReference: stage index out of range");
    z_[k] = z;
  }
  void set_terminal_measurement(const VecYN& zn) { zn_ = zn; }
  // Arrival prior and its (symmetric) weight.
  void set_arrival(const VecX& xbar, const Eigen::Matrix<double, NX, NX>& weight) {
    xbar_ = xbar;
    pl_ = weight;
  }
  void set_state_bounds(const VecX& xmin, const VecX& xmax) {
    xmin_ = xmin;
    xmax_ = xmax;
  }
  // Starting point X (N + 1), U (N); W follows from the dynamics.
  void set_initial_guess(const std::vector<VecX>& X, const std::vector<VecU>& U) {
    if (X.size() != static_cast<std::size_t>(N + 1) || U.size() != static_cast<std::size_t>(N))
      throw std::invalid_argument("IpoptMheReference: initial guess of the wrong size");
    guess_x_ = X;
    guess_u_ = U;
  }
  void set_options(const Options& options) { options_ = options; }
  const Options& options() const { return options_; }

  // The objective at (X, U, W) (independent of Ipopt).
  double objective(const std::vector<VecX>& X, const std::vector<VecU>& U, const std::vector<VecX>& W) const {
    double f = 0.5 * (X[0] - xbar_).dot(pl_ * (X[0] - xbar_));
    VecY y;
    Eigen::Matrix<double, NY, NX> yx = Eigen::Matrix<double, NY, NX>::Zero();
    Eigen::Matrix<double, NY, NU> yu = Eigen::Matrix<double, NY, NU>::Zero();
    for (int k = 0; k < N; ++k) {
      Model::stage_output(X[k].data(), U[k].data(), nullptr, nullptr, y.data(), yx.data(), yu.data());
      f += 0.5 * (y - z_[k]).cwiseAbs2().dot(v_) + 0.5 * W[k].cwiseAbs2().dot(wp_);
    }
    VecYN yn;
    Eigen::Matrix<double, NYN, NX> ynx = Eigen::Matrix<double, NYN, NX>::Zero();
    Model::terminal_output(X[N].data(), nullptr, nullptr, yn.data(), ynx.data());
    return f + 0.5 * (yn - zn_).cwiseAbs2().dot(vn_);
  }

  // Solves the NLP. Throws std::runtime_error if Ipopt cannot be initialised;
  // any other failure is reported in Result::status (converged false).
  Result solve() {
    Result result;
    solve_with_ipopt(options_, new Nlp(*this, result), result, "IpoptMheReference");
    return result;
  }

 private:
  using Integrator = nmpc::Rk4Integrator<Model>;
  using MatXX = typename Integrator::MatXX;
  using MatXU = typename Integrator::MatXU;
  using VecS = Eigen::Matrix<double, NS, 1>;
  using VecP = typename Integrator::VecP;
  using VecOd = typename Integrator::VecOd;

  static constexpr int kNumVars = N * NZ + NX;
  static constexpr int kNumCons = N * NX;
  static constexpr int kJacNnz = N * (NX * NS + 2 * NX);
  static constexpr int kHessNnz = N * (NS * (NS + 1) / 2 + NX) + NX * (NX + 1) / 2;
  static constexpr int w_offset(int k) { return k * NZ + NX + NU; }

  class Nlp : public ShootingTnlp<Model, NZ> {
    using Base = ShootingTnlp<Model, NZ>;
    using Base::a_, Base::a_tmp_, Base::b_, Base::b_tmp_, Base::integrator_, Base::next_,
        Base::next_finite_, Base::x_offset, Base::u_offset, Base::y_, Base::yn_, Base::ynx_,
        Base::yu_, Base::yx_;

   public:
    Nlp(const IpoptMheReference& data, Result& result)
        : Base(kNumVars, kNumCons, kJacNnz, kHessNnz, data.options_.hessian), d_(data), result_(result) {}

    void variable_bounds(Ipopt::Number* x_l, Ipopt::Number* x_u) const override {
      for (int k = 0; k <= N; ++k) {
        put_bounds(d_.xmin_, d_.xmax_, x_l + x_offset(k), x_u + x_offset(k));
        if (k == N) break;
        put_bounds(d_.umin_, d_.umax_, x_l + u_offset(k), x_u + u_offset(k));
        put_free(NX, x_l + w_offset(k), x_u + w_offset(k));
      }
    }

    bool get_starting_point(Ipopt::Index n, bool init_x, Ipopt::Number* x, bool init_z, Ipopt::Number*,
                            Ipopt::Number*, Ipopt::Index, bool init_lambda, Ipopt::Number*) override {
      if (n != kNumVars || !init_x || init_z || init_lambda) return false;
      std::vector<VecX> X = d_.guess_x_;
      std::vector<VecU> U = d_.guess_u_;
      if (X.empty()) {
        X.assign(N + 1, d_.xbar_);
        U.resize(N);
        for (int k = 0; k <= N; ++k) {
          const VecYN zs = k < N ? VecYN(d_.z_[k].template head<NYN>()) : d_.zn_;
          for (int i = 0; i < NYN; ++i) {
            const int s = Model::kTerminalOutputState[i];
            if (s >= 0) X[k](s) = zs(i) / Model::kStateScale[s];
          }
          if (k < N) U[k] = d_.z_[k].template tail<NU>();
        }
      }
      for (int k = 0; k <= N; ++k) {
        Eigen::Map<VecX>(x + x_offset(k)) = X[k];
        if (k == N) break;
        Eigen::Map<VecU>(x + u_offset(k)) = U[k];
        VecX next;
        Integrator::simulate(X[k], U[k], VecP(), VecOd(), next);
        Eigen::Map<VecX>(x + w_offset(k)) = X[k + 1] - next;
      }
      return true;
    }

    bool eval_g(Ipopt::Index n, const Ipopt::Number* x, bool new_x, Ipopt::Index m, Ipopt::Number* g) override {
      if (n != kNumVars || m != kNumCons) return false;
      this->update_dynamics(x, new_x);
      for (int k = 0; k < N; ++k)
        Eigen::Map<VecX>(g + k * NX) = next_[k] + Eigen::Map<const VecX>(x + w_offset(k)) -
                                       Eigen::Map<const VecX>(x + x_offset(k + 1));
      return next_finite_;
    }

    bool eval_jac_g(Ipopt::Index n, const Ipopt::Number* x, bool new_x, Ipopt::Index m, Ipopt::Index nele_jac,
                    Ipopt::Index* iRow, Ipopt::Index* jCol, Ipopt::Number* values) override {
      if (n != kNumVars || m != kNumCons || nele_jac != kJacNnz) return false;
      if (values == nullptr) {
        int e = 0;
        for (int k = 0; k < N; ++k) {
          const int row0 = k * NX;
          dense_pattern(row0, x_offset(k), NX, NS, iRow, jCol, e);  // [A_k B_k]
          diagonal_pattern(row0, w_offset(k), NX, iRow, jCol, e);  // I on W_k
          diagonal_pattern(row0, x_offset(k + 1), NX, iRow, jCol, e);  // -I on X_{k+1}
        }
        return e == kJacNnz;
      }
      this->update_dynamics(x, new_x);
      int e = 0;
      for (int k = 0; k < N; ++k) {
        append_column_major(a_[k], values, e);
        append_column_major(b_[k], values, e);
        for (int i = 0; i < NX; ++i) values[e++] = 1.0;
        for (int i = 0; i < NX; ++i) values[e++] = -1.0;
      }
      return next_finite_;
    }

    bool eval_h(Ipopt::Index n, const Ipopt::Number* x, bool, Ipopt::Number obj_factor, Ipopt::Index m,
                const Ipopt::Number* lambda, bool, Ipopt::Index nele_hess, Ipopt::Index* iRow, Ipopt::Index* jCol,
                Ipopt::Number* values) override {
      if (n != kNumVars || m != kNumCons || nele_hess != kHessNnz) return false;
      if (values == nullptr) {  // per stage: lower triangle of the (X, U) block, the W diagonal; then X_N
        int e = 0;
        for (int k = 0; k < N; ++k) {
          lower_triangle_pattern(x_offset(k), NS, iRow, jCol, e);
          for (int i = 0; i < NX; ++i, ++e) iRow[e] = jCol[e] = w_offset(k) + i;
        }
        lower_triangle_pattern(x_offset(N), NX, iRow, jCol, e);
        return e == kHessNnz;
      }
      int e = 0;
      for (int k = 0; k < N; ++k) {
        const Eigen::Map<const VecX> lam(lambda + k * NX);
        append_fd_hessian(
            VecS(Eigen::Map<const VecS>(x + x_offset(k))),
            [&](const VecS& s, VecS& g) { stage_lagrangian_gradient(k, s, obj_factor, lam, g); },
            values, e);
        for (int i = 0; i < NX; ++i) values[e++] = obj_factor * d_.wp_(i);
      }
      append_fd_hessian(
          VecX(Eigen::Map<const VecX>(x + x_offset(N))),
          [&](const VecX& xn, VecX& g) { terminal_gradient(xn, obj_factor, g); }, values, e);
      return std::all_of(values, values + kHessNnz, [](double v) { return std::isfinite(v); });
    }

    void store_solution(const Ipopt::Number* x, const Ipopt::Number*, const Ipopt::Number*,
                        const Ipopt::Number* lambda, double objective) override {
      Result& r = result_;
      r.X.resize(N + 1);
      r.U.resize(N);
      r.W.resize(N);
      r.lambda.resize(N);
      for (int k = 0; k <= N; ++k) {
        r.X[k] = Eigen::Map<const VecX>(x + x_offset(k));
        if (k == N) break;
        r.U[k] = Eigen::Map<const VecU>(x + u_offset(k));
        r.W[k] = Eigen::Map<const VecX>(x + w_offset(k));
        r.lambda[k] = Eigen::Map<const VecX>(lambda + k * NX);
      }
      r.objective = objective;
    }

   private:
    // sigma * grad_(X,U) f_k + [A_k B_k]' lam at s = (X_k, U_k); f_0 includes the arrival cost.
    void stage_lagrangian_gradient(int k, const VecS& s, double sigma, const Eigen::Map<const VecX>& lam,
                                   VecS& g) {
      const VecX xk = s.template head<NX>();
      const VecU uk = s.template tail<NU>();
      Model::stage_output(xk.data(), uk.data(), nullptr, nullptr, y_.data(), yx_.data(), yu_.data());
      const VecY wr = sigma * d_.v_.cwiseProduct(y_ - d_.z_[k]);
      VecX xnext;
      integrate_stage(k, xk, uk, xnext, a_tmp_, b_tmp_);
      g.template head<NX>().noalias() = yx_.transpose() * wr;
      g.template head<NX>().noalias() += a_tmp_.transpose() * lam;
      if (k == 0) g.template head<NX>() += sigma * (d_.pl_ * (xk - d_.xbar_));
      g.template tail<NU>().noalias() = yu_.transpose() * wr;
      g.template tail<NU>().noalias() += b_tmp_.transpose() * lam;
    }

    void terminal_gradient(const VecX& xn, double sigma, VecX& g) {
      Model::terminal_output(xn.data(), nullptr, nullptr, yn_.data(), ynx_.data());
      g.noalias() = ynx_.transpose() * (sigma * d_.vn_.cwiseProduct(yn_ - d_.zn_));
    }

    double evaluate_objective(const Ipopt::Number* x, std::vector<double>& grad) override {
      const Eigen::Map<const VecX> x0(x + x_offset(0));
      double f = 0.5 * (x0 - d_.xbar_).dot(d_.pl_ * (x0 - d_.xbar_));
      Eigen::Map<VecX>(grad.data() + x_offset(0)) = d_.pl_ * (x0 - d_.xbar_);
      for (int k = 0; k < N; ++k) {
        const Eigen::Map<const VecX> xk(x + x_offset(k));
        const Eigen::Map<const VecU> uk(x + u_offset(k));
        const Eigen::Map<const VecX> wk(x + w_offset(k));
        Model::stage_output(xk.data(), uk.data(), nullptr, nullptr, y_.data(), yx_.data(), yu_.data());
        const VecY r = y_ - d_.z_[k];
        const VecY wr = d_.v_.cwiseProduct(r);
        f += 0.5 * r.dot(wr) + 0.5 * wk.cwiseAbs2().dot(d_.wp_);
        Eigen::Map<VecX>(grad.data() + x_offset(k)).noalias() += yx_.transpose() * wr;
        Eigen::Map<VecU>(grad.data() + u_offset(k)).noalias() = yu_.transpose() * wr;
        Eigen::Map<VecX>(grad.data() + w_offset(k)) = d_.wp_.cwiseProduct(wk);
      }
      const Eigen::Map<const VecX> xn(x + x_offset(N));
      Model::terminal_output(xn.data(), nullptr, nullptr, yn_.data(), ynx_.data());
      const VecYN rn = yn_ - d_.zn_;
      const VecYN wrn = d_.vn_.cwiseProduct(rn);
      f += 0.5 * rn.dot(wrn);
      Eigen::Map<VecX>(grad.data() + x_offset(N)).noalias() = ynx_.transpose() * wrn;
      return f;
    }

    void integrate_stage(int, const VecX& xk, const VecU& uk, VecX& next, MatXX& a, MatXU& b) override {
      integrator_.integrate(xk, uk, VecP(), VecOd(), next, a, b);
    }

    const IpoptMheReference& d_;
    Result& result_;
  };

  VecY v_;
  VecYN vn_;
  Eigen::Matrix<double, NX, NX> pl_;
  VecX wp_, xbar_, xmin_, xmax_;
  VecU umin_, umax_;
  std::vector<VecY> z_;
  VecYN zn_;
  std::vector<VecX> guess_x_;
  std::vector<VecU> guess_u_;
  Options options_;
};

}  // namespace nmpc::sim
