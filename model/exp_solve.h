#pragma once

// The solver core of the exponential fitters (model/exp_fitter.cc): the data of one solve, the
// residuals and analytic Jacobian of Eq. 4 in the ordered parametrisation, and the solver
// back-ends that minimise them. Internal to model/; callers use model/exp_fitter.h.

#include "model/exp_fitter.h"

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <vector>

namespace lucent::internal {

// The data of one solve. Targets are log values (log objective) or values (absolute); the
// model of sample i is exp(log_gain_i) * Rd(r_i) + exp(log_offset_i), where gain and offset carry
// the hat weight and the fixed neighbour segment of an anisotropic fit (absent: 1 and 0).
struct SolveData {
  Eigen::ArrayXd r;
  Eigen::ArrayXXd target;  // N x C
  Eigen::ArrayXd log_gain;
  Eigen::ArrayXd log_offset;
  // Square roots of the row weights (empty: all 1); a row of merged samples weighs their count.
  Eigen::ArrayXd sqrt_weight;
  // N x C weights of single entries on top of the row weights (empty: all 1): 0 where row i is
  // not a sample of channel ch (its target is then a placeholder), the count of a channel's
  // samples in a merged row. Only fits of several channels with a shared fall-off (Eq. 5) have
  // it, and only when some entry is missing.
  Eigen::ArrayXXd channel_weight;
  FitObjective objective = FitObjective::kLog;

  int size() const { return static_cast<int>(r.size()); }
  int channels() const { return static_cast<int>(target.cols()); }
};

// Unpacks the fall-offs d_k from x = (a, u): d_n = e^{u_n}, d_k = d_{k+1} + e^{u_k}. u is
// capped at 700 so that e^u stays finite: an infinite e^u times a zero term share made NaN
// Jacobians (the stress benchmark; such a fit fails as non-finite, model/exp_fitter.cc).
inline void Falloffs(const double* x, int n, double* d, double* eu) {
  double acc = 0.0;
  for (int k = n - 1; k >= 0; --k) {
    eu[k] = std::exp(std::min(x[n + k], 700.0));
    acc += eu[k];
    d[k] = acc;
  }
}

// The residuals and analytic Jacobian of Eq. 4 (or of plain least squares) for ceres::TinySolver.
class ExpSumCost {
 public:
  using Scalar = double;
  enum { NUM_RESIDUALS = Eigen::Dynamic, NUM_PARAMETERS = Eigen::Dynamic };

  ExpSumCost(const SolveData& data, int num_terms)
      : data_(data),
        n_(num_terms),
        rows_(data.size()),
        channels_(data.channels()),
        t_(rows_, num_terms),
        e_(rows_, num_terms),
        q_(rows_, num_terms),
        log_m_(rows_),
        tmp_(rows_),
        sum_(rows_) {
    if (data.channel_weight.size() > 0) sqrt_channel_weight_ = data.channel_weight.sqrt();
  }

  int NumResiduals() const { return rows_ * channels_; }
  int NumParameters() const { return 2 * n_ + channels_ - 1; }

  // log Rd (with gain and offset) at every sample for parameters x; fills t_, e_ and log_m_.
  void EvalLogModel(const double* x) const {
    double d[kMaxTerms], eu[kMaxTerms];
    Falloffs(x, n_, d, eu);
    for (int k = 0; k < n_; ++k) t_.col(k) = x[k] - d[k] * data_.r;
    if (data_.log_gain.size() > 0) t_.colwise() += data_.log_gain;
    // Column-wise so that Eigen's vectorised exp and log do the work (a row-wise reduction of
    // exp() falls back to scalar libm calls, 10x slower). One log-sum-exp over the terms and the
    // offset: e_ keeps exp(t - max) and sum_ their sum with the offset's, so that the Jacobian's
    // shares need no further exp.
    const bool offset = data_.log_offset.size() > 0;
    if (n_ == 1 && !offset) {
      log_m_ = t_.col(0);
    } else {
      tmp_ = t_.col(0);
      for (int k = 1; k < n_; ++k) tmp_ = tmp_.max(t_.col(k));
      if (offset) tmp_ = tmp_.max(data_.log_offset);
      for (int k = 0; k < n_; ++k) e_.col(k) = (t_.col(k) - tmp_).exp();
      sum_ = e_.col(0);
      for (int k = 1; k < n_; ++k) sum_ += e_.col(k);
      if (offset) sum_ += (data_.log_offset - tmp_).exp();
      log_m_ = tmp_ + sum_.log();
    }
    last_x_ = Eigen::Map<const Eigen::VectorXd>(x, NumParameters());
    evaluated_ = true;
  }

  bool operator()(const double* x, double* residuals, double* jacobian) const {
    // TinySolver evaluates an accepted trial point a second time for its Jacobian: reuse it.
    if (!evaluated_ || Eigen::Map<const Eigen::VectorXd>(x, NumParameters()) != last_x_)
      EvalLogModel(x);
    const bool log_objective = data_.objective == FitObjective::kLog;
    for (int ch = 0; ch < channels_; ++ch) {
      Eigen::Map<Eigen::ArrayXd> res(residuals + ch * rows_, rows_);
      const double sigma = ch == 0 ? 0.0 : x[2 * n_ + ch - 1];
      if (log_objective)
        res = log_m_ + sigma - data_.target.col(ch);
      else {
        // exp into the aligned tmp_ first: the residual buffer of a channel > 0 starts at an
        // unaligned address, and Eigen would take its head with the scalar exp (see PeelStart).
        tmp_ = (log_m_ + sigma).exp();
        res = tmp_ - data_.target.col(ch);
      }
      if (data_.sqrt_weight.size() > 0) res *= data_.sqrt_weight;
      if (sqrt_channel_weight_.size() > 0) res *= sqrt_channel_weight_.col(ch);
    }
    if (jacobian == nullptr) return true;

    double d[kMaxTerms], eu[kMaxTerms];
    Falloffs(x, n_, d, eu);
    // q_ik = (gain * c_k e^{-d_k r_i}) / model_i, the share of term k in sample i: d log model /
    // d a_k, i.e. e_ik / sum_i (EvalLogModel), no further exp needed.
    if (n_ == 1 && data_.log_offset.size() == 0) {
      q_.col(0).setOnes();
    } else {
      tmp_ = sum_.inverse();
      for (int k = 0; k < n_; ++k) q_.col(k) = e_.col(k) * tmp_;
    }
    if (!log_objective) {  // d model / d a_k = model * q_ik
      tmp_ = log_m_.exp();
      for (int k = 0; k < n_; ++k) q_.col(k) *= tmp_;
    }
    if (data_.sqrt_weight.size() > 0)
      for (int k = 0; k < n_; ++k) q_.col(k) *= data_.sqrt_weight;
    const int num_rows = NumResiduals();
    Eigen::Map<Eigen::MatrixXd> jac(jacobian, num_rows, NumParameters());
    const bool masked = sqrt_channel_weight_.size() > 0;
    for (int ch = 0; ch < channels_; ++ch) {
      const int row0 = ch * rows_;
      tmp_.setZero();
      for (int k = 0; k < n_; ++k) {
        tmp_ += q_.col(k);  // running sum over k <= j
        if (masked) {
          jac.col(k).segment(row0, rows_) = (q_.col(k) * sqrt_channel_weight_.col(ch)).matrix();
          jac.col(n_ + k).segment(row0, rows_) =
              (-eu[k] * data_.r * tmp_ * sqrt_channel_weight_.col(ch)).matrix();
        } else {
          jac.col(k).segment(row0, rows_) = q_.col(k).matrix();
          jac.col(n_ + k).segment(row0, rows_) = (-eu[k] * data_.r * tmp_).matrix();
        }
      }
      for (int s = 1; s < channels_; ++s) {
        auto col = jac.col(2 * n_ + s - 1).segment(row0, rows_);
        if (s != ch) {
          col.setZero();
        } else if (data_.sqrt_weight.size() > 0) {
          col = data_.sqrt_weight.matrix();
          if (masked) col.array() *= sqrt_channel_weight_.col(ch);
        } else if (masked) {
          col = sqrt_channel_weight_.col(ch).matrix();
        } else {
          col.setOnes();
        }
      }
    }
    return true;
  }

 private:
  const SolveData& data_;
  const int n_;
  const int rows_;
  const int channels_;
  mutable Eigen::ArrayXXd t_;
  mutable Eigen::ArrayXXd e_;
  mutable Eigen::ArrayXXd q_;
  mutable Eigen::ArrayXd log_m_;
  mutable Eigen::ArrayXd tmp_;
  mutable Eigen::ArrayXd sum_;
  mutable Eigen::VectorXd last_x_;
  Eigen::ArrayXXd sqrt_channel_weight_;
  mutable bool evaluated_ = false;
};

// Parameters of a solve: x = (a_1..a_n, u_1..u_n, sigma_2..sigma_C).
struct Params {
  int n = 0;
  Eigen::VectorXd x;
};

// Converts terms (c_k, d_k), d decreasing, and per-channel log-scales to solver parameters.
Params ToParams(const std::vector<double>& c,
                const std::vector<double>& d,
                const std::vector<double>& log_scale);

// The terms (c_k, d_k) of solver parameters.
void FromParams(const Params& p, std::vector<double>* c, std::vector<double>* d);

// The outcome of one solver run.
struct SolveOutcome {
  bool converged = false;
  FitFailure failure = FitFailure::kNone;
  int iterations = 0;
  double cost = 0.0;
};

// The back-ends; each minimises the objective of `data` from *p.
SolveOutcome RunTinySolver(const SolveData& data, const ExpFitOptions& options, Params* p);
// Up to `iterations` Gauss-Newton steps solved by QR from *x, each kept only if it lowers the
// cost (ExpFitOptions::polish_iterations); returns the final cost.
double Polish(const ExpSumCost& cost, int iterations, Eigen::VectorXd* x);
SolveOutcome RunCeresProblem(const SolveData& data, const ExpFitOptions& options, Params* p);
SolveOutcome RunVariableProjection(const SolveData& data, const ExpFitOptions& options, Params* p);

// Minimises the objective of `data` from *p with the back-end options.solver names.
SolveOutcome RunSolver(const SolveData& data, const ExpFitOptions& options, Params* p);

}  // namespace lucent::internal
