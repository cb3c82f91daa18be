// The alternative solver back-ends of model/exp_solve.h (fit_benchmark measures them against
// RunTinySolver):
//
// RunCeresProblem: the objective of RunTinySolver through ceres::Problem + ceres::Solve, one
// cost function of dynamic residual count wrapping ExpSumCost, LM steps solved by dense QR.
//
// RunVariableProjection (Golub and Pereyra 1973). Given the fall-offs d, the model is linear in
// the scales c, so c can be projected out: with the N x n matrix A_ik = rho_i e^{-d_k r_i} and
// a right-hand side b, c(d) = A^+ b (thin QR) and the residual f(d) = A c(d) - b = -P_perp b
// depend on the n fall-offs alone.
//   absolute objective: rho_i = sqrt(w_i),        b_i = sqrt(w_i) s_i        (exact VarPro);
//   log objective:      rho_i = sqrt(w_i) / s_i,  b_i = sqrt(w_i)
// i.e. for Eq. 4, whose c_k are not linear, stage 1 minimises the relative error
// sum_i w_i ((Rd(r_i) - s_i) / s_i)^2, whose optimum is close to Eq. 4's for small noise, and
// stage 2 finishes the true objective with RunTinySolver from there. The gain g_i and offset
// o_i of an anisotropic segment keep the model g_i Rd(r_i) + o_i linear in c: rho_i gains the
// factor g_i and s_i becomes s_i - o_i in b. The channels of Eq. 5 are combined into one log
// target for stage 1 (their log-scales are refitted in stage 2).
//
// The Jacobian is Kaufman's approximation
//   J_j = P_perp (dA/dd_j) c,   (dA/dd_j)_ik = -r_i A_ij [k == j],
// which drops a term orthogonal to f, so J^T f is still the exact gradient. Stage 1 works in
// v_k = log d_k, not in the ordered gaps u of Params: a collapsing gap is a plateau in u (the
// gradient carries e^{u}), where the projection stalled on NIST Lanczos3 from its second start
// (cost 2.1e-6 against the certified 8.06e-9), while in v two fall-offs simply pass each other
// and the terms are sorted at the end.
//
// Worked example: one term, s_i = 2 e^{-r_i}, absolute objective, start d = 1: A_i1 = e^{-r_i},
// c = 2, f = 0, and stage 2 stops at once at c = 2, d = 1.

#include "model/exp_solve.h"

#include <Eigen/Core>
#include <Eigen/QR>
#include <ceres/ceres.h>
#include <ceres/tiny_solver.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <vector>

namespace lucent::internal {
namespace {

// Stage 1 of a log-objective fit stops once a step gains less than this fraction of its
// starting cost: the surrogate's optimum is not Eq. 4's (they differ at second order in the
// noise), so converging it further only adds steps that stage 2 undoes.
constexpr double kSurrogateFunctionTolerance = 1e-3;
// Stage 1's initial LM trust region. TinySolver's default, 1e4, is nearly undamped
// Gauss-Newton, and from the peeled start its first step of a 3-term fit threw one fall-off
// gap from 5.7 to 246 /mm; with 1e2 fit_benchmark's isotropic n = 3 grid fits took 12.4
// iterations on average instead of 17.9, and NIST Lanczos1-3 still converge from both starts.
constexpr double kProjectedTrustRegionRadius = 1e2;

// ExpSumCost as one ceres::CostFunction; Ceres wants the Jacobian row-major, ExpSumCost writes
// it column-major, so it goes through a buffer.
class ExpSumCostFunction : public ceres::CostFunction {
 public:
  ExpSumCostFunction(const SolveData& data, int num_terms)
      : cost_(data, num_terms), jacobian_(cost_.NumResiduals(), cost_.NumParameters()) {
    set_num_residuals(cost_.NumResiduals());
    mutable_parameter_block_sizes()->push_back(cost_.NumParameters());
  }

  bool Evaluate(double const* const* parameters,
                double* residuals,
                double** jacobians) const override {
    const bool want_jacobian = jacobians != nullptr && jacobians[0] != nullptr;
    if (!cost_(parameters[0], residuals, want_jacobian ? jacobian_.data() : nullptr)) return false;
    if (want_jacobian)
      Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
          jacobians[0], jacobian_.rows(), jacobian_.cols()) = jacobian_;
    return true;
  }

 private:
  ExpSumCost cost_;
  mutable Eigen::MatrixXd jacobian_;
};

// Ends a Ceres solve as converged when stall_iterations iterations lowered the cost by less
// than stall_tolerance (relative), the rule RunTinySolver applies to its chunks of iterations.
class StallCallback : public ceres::IterationCallback {
 public:
  StallCallback(int stall_iterations, double stall_tolerance)
      : stall_iterations_(stall_iterations), stall_tolerance_(stall_tolerance) {}

  ceres::CallbackReturnType operator()(const ceres::IterationSummary& summary) override {
    if (summary.iteration == 0) {
      previous_ = summary.cost;
    } else if (summary.iteration % stall_iterations_ == 0) {
      if (previous_ - summary.cost <= stall_tolerance_ * summary.cost)
        return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
      previous_ = summary.cost;
    }
    return ceres::SOLVER_CONTINUE;
  }

 private:
  const int stall_iterations_;
  const double stall_tolerance_;
  double previous_ = 0.0;
};

// The projected residual f(v) = A(v) c(v) - b of variable projection and its Kaufman Jacobian,
// for ceres::TinySolver over v_k = log d_k.
class ProjectedCost {
 public:
  using Scalar = double;
  enum { NUM_RESIDUALS = Eigen::Dynamic, NUM_PARAMETERS = Eigen::Dynamic };

  // log_rho: log of the row scaling rho_i; b: the scaled right-hand side.
  ProjectedCost(const Eigen::ArrayXd& r,
                const Eigen::ArrayXd& log_rho,
                const Eigen::VectorXd& b,
                int num_terms)
      : r_(r),
        log_rho_(log_rho),
        b_(b),
        n_(num_terms),
        a_(r.size(), num_terms),
        v_(r.size(), num_terms),
        qr_(r.size(), num_terms) {}

  int NumResiduals() const { return static_cast<int>(r_.size()); }
  int NumParameters() const { return n_; }

  // Solves for c at log fall-offs v; false when the projection is not usable there.
  bool Project(const double* v) const {
    for (int k = 0; k < n_; ++k) {
      d_[k] = std::exp(v[k]);
      // In the log domain so that e^{-d r} / s neither underflows nor overflows on its own.
      a_.col(k) = (log_rho_ - d_[k] * r_).exp().matrix();
    }
    last_v_ = Eigen::Map<const Eigen::VectorXd>(v, n_);
    qr_.compute(a_);
    c_ = qr_.solve(b_);
    valid_ = a_.allFinite() && c_.allFinite();
    return valid_;
  }

  bool operator()(const double* v, double* residuals, double* jacobian) const {
    // TinySolver evaluates an accepted trial point a second time for its Jacobian: reuse it.
    if (last_v_.size() != n_ || Eigen::Map<const Eigen::VectorXd>(v, n_) != last_v_) Project(v);
    Eigen::Map<Eigen::VectorXd> res(residuals, NumResiduals());
    if (!valid_) {
      // TinySolver ignores the return value; a non-finite residual makes it reject the step.
      res.setConstant(std::numeric_limits<double>::quiet_NaN());
      return false;
    }
    res.noalias() = a_ * c_ - b_;
    if (jacobian == nullptr) return true;
    // (dA/dv_k) c = d_k (dA/dd_k) c = -d_k c_k r A_:k.
    for (int k = 0; k < n_; ++k) v_.col(k) = (-d_[k] * c_[k] * r_ * a_.col(k).array()).matrix();
    // P_perp V = Q [0; (Q^T V)_{rank..}]: two Householder applications, no explicit Q.
    v_.applyOnTheLeft(qr_.householderQ().adjoint());
    v_.topRows(qr_.rank()).setZero();
    v_.applyOnTheLeft(qr_.householderQ());
    Eigen::Map<Eigen::MatrixXd>(jacobian, NumResiduals(), n_) = v_;
    return true;
  }

  const Eigen::VectorXd& c() const { return c_; }
  int rank() const { return static_cast<int>(qr_.rank()); }

 private:
  const Eigen::ArrayXd& r_;
  const Eigen::ArrayXd& log_rho_;
  const Eigen::VectorXd& b_;
  const int n_;
  mutable Eigen::MatrixXd a_;
  mutable Eigen::MatrixXd v_;
  mutable Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr_;
  mutable Eigen::VectorXd c_;
  mutable Eigen::VectorXd last_v_;
  mutable double d_[kMaxTerms];
  mutable bool valid_ = false;
};

// Half the sum of squared residuals of the true objective at x; +inf when not finite.
double TrueCost(const SolveData& data, int num_terms, const Eigen::VectorXd& x) {
  ExpSumCost cost(data, num_terms);
  Eigen::VectorXd residuals(cost.NumResiduals());
  cost(x.data(), residuals.data(), nullptr);
  const double value = 0.5 * residuals.squaredNorm();
  return std::isfinite(value) ? value : std::numeric_limits<double>::infinity();
}

// The row scaling log rho_i and right-hand side b_i of the projection (module comment) for data,
// with the channel log-scales of x; false where it does not apply (the absolute objective has
// no channel scales to combine several channels with; data with missing channel entries have no
// single combined row target).
bool ProjectionRows(const SolveData& data,
                    const Eigen::VectorXd& x,
                    int n,
                    Eigen::ArrayXd* log_rho,
                    Eigen::VectorXd* b) {
  const int rows = data.size();
  if (data.channel_weight.size() > 0) return false;
  const bool has_weight = data.sqrt_weight.size() > 0;
  const bool has_offset = data.log_offset.size() > 0;
  *log_rho = has_weight ? Eigen::ArrayXd(data.sqrt_weight.log()) : Eigen::ArrayXd::Zero(rows);
  if (data.log_gain.size() > 0) *log_rho += data.log_gain;
  const Eigen::ArrayXd sqrt_w = has_weight ? data.sqrt_weight : Eigen::ArrayXd::Ones(rows);
  if (data.objective == FitObjective::kAbsolute) {
    if (data.channels() != 1) return false;
    const Eigen::ArrayXd s = data.target.col(0);
    *b = (sqrt_w * (has_offset ? Eigen::ArrayXd(s - data.log_offset.exp()) : s)).matrix();
    return true;
  }
  Eigen::ArrayXd z = data.target.col(0);
  for (int ch = 1; ch < data.channels(); ++ch) z += data.target.col(ch) - x[2 * n + ch - 1];
  z /= data.channels();
  *log_rho -= z;
  // (s - o) / s = 1 - e^{log o - z}.
  *b = (sqrt_w * (has_offset ? Eigen::ArrayXd(1.0 - (data.log_offset - z).exp())
                             : Eigen::ArrayXd::Ones(rows)))
           .matrix();
  return true;
}

// Stage 1: minimises the projected objective over the fall-offs from those of *p; on success
// *p holds the projected c_k (all positive), the fall-offs and p's channel log-scales.
bool SolveProjected(const SolveData& data,
                    const ExpFitOptions& options,
                    Params* p,
                    int* iterations) {
  const int n = p->n;
  Eigen::ArrayXd log_rho;
  Eigen::VectorXd b;
  if (!ProjectionRows(data, p->x, n, &log_rho, &b)) return false;
  ProjectedCost cost(data.r, log_rho, b, n);
  double d[kMaxTerms], eu[kMaxTerms];
  Falloffs(p->x.data(), n, d, eu);
  Eigen::VectorXd v(n);
  for (int k = 0; k < n; ++k) v[k] = std::log(d[k]);
  Eigen::VectorXd residuals(cost.NumResiduals());
  cost(v.data(), residuals.data(), nullptr);
  const double start_cost = 0.5 * residuals.squaredNorm();
  if (!std::isfinite(start_cost) || cost.rank() < n) return false;

  ceres::TinySolver<ProjectedCost> solver;
  solver.options.max_num_iterations = options.max_iterations;
  solver.options.gradient_tolerance = options.gradient_tolerance;
  solver.options.parameter_tolerance = options.parameter_tolerance;
  solver.options.function_tolerance =
      (data.objective == FitObjective::kLog
           ? std::max(options.function_tolerance, kSurrogateFunctionTolerance)
           : options.function_tolerance) *
      start_cost;
  solver.options.initial_trust_region_radius = kProjectedTrustRegionRadius;
  solver.options.cost_threshold = 0.0;
  *iterations = solver.Solve(cost, &v).iterations;

  // The solver's last evaluation may have been a rejected trial point: project at v again.
  if (!v.allFinite() || !cost.Project(v.data()) || cost.rank() < n) return false;
  const Eigen::VectorXd& c = cost.c();
  if (!(c.array() > 0.0).all()) return false;
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](int i, int j) { return v[i] > v[j]; });
  std::vector<double> c_sorted(n), d_sorted(n);
  for (int k = 0; k < n; ++k) {
    c_sorted[k] = c[order[k]];
    d_sorted[k] = std::exp(v[order[k]]);
  }
  for (int k = 0; k + 1 < n; ++k)
    if (!(d_sorted[k] > d_sorted[k + 1])) return false;
  // The surrogate can drift to d_n -> 0, a constant floor under the far samples; stage 2 then
  // converges there (a worse optimum: 0.0495 against 0.0087 in one 3-term fit) and the fitter
  // drops the term anyway (ExpFitOptions::min_decay). TinySolver from the given start instead.
  if (!(d_sorted[n - 1] * data.r.maxCoeff() >= options.min_decay)) return false;
  std::vector<double> log_scale(p->x.size() - 2 * n + 1, 0.0);
  for (size_t s = 1; s < log_scale.size(); ++s) log_scale[s] = p->x[2 * n + s - 1];
  *p = ToParams(c_sorted, d_sorted, log_scale);
  return p->x.allFinite();
}

}  // namespace

SolveOutcome RunCeresProblem(const SolveData& data, const ExpFitOptions& options, Params* p) {
  SolveOutcome out;
  ExpSumCostFunction cost_function(data, p->n);
  Eigen::VectorXd residuals(cost_function.num_residuals());
  const double* start = p->x.data();
  if (!cost_function.Evaluate(&start, residuals.data(), nullptr) ||
      !std::isfinite(residuals.squaredNorm())) {
    out.failure = FitFailure::kNumerical;
    return out;
  }
  ceres::Problem::Options problem_options;
  // The cost function lives on this stack frame.
  problem_options.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  problem.AddResidualBlock(&cost_function, nullptr, p->x.data());

  ceres::Solver::Options solver_options;
  solver_options.minimizer_type = ceres::TRUST_REGION;
  solver_options.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  solver_options.linear_solver_type = ceres::DENSE_QR;
  solver_options.num_threads = 1;
  solver_options.minimizer_progress_to_stdout = false;
  solver_options.logging_type = ceres::SILENT;
  solver_options.max_num_iterations = options.max_iterations;
  // Ceres compares the cost change with the current cost, not the starting cost.
  solver_options.function_tolerance = options.function_tolerance;
  solver_options.gradient_tolerance = options.gradient_tolerance;
  solver_options.parameter_tolerance = options.parameter_tolerance;
  StallCallback stall(options.stall_iterations, options.stall_tolerance);
  solver_options.callbacks.push_back(&stall);
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);

  // iterations[0] is the evaluation at the start, not a step.
  out.iterations = std::max<int>(0, static_cast<int>(summary.iterations.size()) - 1);
  out.cost = summary.final_cost;
  if (!summary.IsSolutionUsable() || !p->x.allFinite() || !std::isfinite(out.cost)) {
    out.failure = FitFailure::kNumerical;
    return out;
  }
  // Ceres' LM steps are solved by QR but stay damped to the end, and on some CPUs (rounding,
  // FMA) stopped 1.7e-7 off the certified Lanczos3 parameters: the same polish as TinySolver's.
  if (options.polish_iterations > 0) {
    ExpSumCost polish_cost(data, p->n);
    out.cost = Polish(polish_cost, options.polish_iterations, &p->x);
  }
  out.converged = summary.termination_type != ceres::NO_CONVERGENCE;
  if (!out.converged) out.failure = FitFailure::kNotConverged;
  return out;
}

SolveOutcome RunVariableProjection(const SolveData& data, const ExpFitOptions& options, Params* p) {
  Params projected = *p;
  int projected_iterations = 0;
  if (SolveProjected(data, options, &projected, &projected_iterations)) {
    // Stage 2 starts from the better of the projected point and the given one on the true
    // objective, so that a start that is already converged (a refit) is not made worse.
    if (!(TrueCost(data, p->n, projected.x) <= TrueCost(data, p->n, p->x))) projected = *p;
    SolveOutcome out = RunTinySolver(data, options, &projected);
    out.iterations += projected_iterations;
    if (out.converged) {
      *p = projected;
      return out;
    }
  }
  // The projection failed (rank, a c_k <= 0, fall-offs that coincide) or stage 2 did not
  // converge: TinySolver from the given start.
  SolveOutcome out = RunTinySolver(data, options, p);
  out.iterations += projected_iterations;
  return out;
}

}  // namespace lucent::internal
