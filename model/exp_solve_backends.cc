// The alternative solver back-ends of model/exp_solve.h (docs/fitters.md compares them):
//
// RunCeresProblem: the objective of RunTinySolver through ceres::Problem + ceres::Solve, one
// cost function of dynamic residual count wrapping ExpSumCost, LM steps solved by dense QR.
//
// RunVariableProjection (Golub and Pereyra 1973). Given the fall-offs d, the model is linear in
// the scales c, so c can be projected out: with the N x n matrix A_ik = rho_i e^{-d_k r_i} and
// the right-hand side b_i of the row scaling rho_i below, c(d) = A^+ b and the residual
// f(d) = A c(d) - b = -P_perp b is a function of the n fall-offs alone. For the absolute
// objective rho_i = sqrt(w_i) and this is exact variable projection; for the log objective the
// c_k are not linear, so stage 1 minimises the relative error
//   sum_i w_i ((Rd(r_i) - s_i) / s_i)^2,   rho_i = sqrt(w_i) / s_i,
// whose optimum is close to that of Eq. 4 for small noise, and stage 2 finishes the true
// objective with RunTinySolver from there. The gains g_i and offsets o_i of an anisotropic
// segment keep the model g_i Rd(r_i) + o_i linear in c: rho_i gains the factor g_i and
// b_i = sqrt(w_i) (s_i - o_i) / s_i (absolute: sqrt(w_i) (s_i - o_i)). Several channels of
// Eq. 5 are combined into one target for stage 1. The Jacobian is Kaufman's approximation
//   J_j = P_perp (dA/dd_j) c,   (dA/dd_j)_ik = -r_i A_ij [k == j],
// taken to u by d_k = sum_{m >= k} e^{u_m}; it drops a term orthogonal to the residual, so
// J^T f is still the exact gradient.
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

namespace lucent::internal {
namespace {

// Stage 1 stops once a step gains less than this fraction of its starting cost: its optimum is
// not Eq. 4's (they differ at second order in the noise), so stage 2 does the last digits.
constexpr double kProjectedFunctionTolerance = 1e-3;
// Stage 1's initial LM trust region (TinySolver's default is 1e4, nearly undamped
// Gauss-Newton): from the peeled start the first undamped step of a 3-term fit overshot one
// fall-off gap from 5.7 to 246 /mm and the solve took 16 steps; 1e2 cut the mean iterations of
// fit_benchmark's n = 3 cases by about a quarter.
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

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const bool want_jacobian = jacobians != nullptr && jacobians[0] != nullptr;
    if (!cost_(parameters[0], residuals, want_jacobian ? jacobian_.data() : nullptr))
      return false;
    if (want_jacobian)
      Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
          jacobians[0], jacobian_.rows(), jacobian_.cols()) = jacobian_;
    return true;
  }

 private:
  ExpSumCost cost_;
  mutable Eigen::MatrixXd jacobian_;
};

// The projected residual f(u) = A(u) c(u) - b of variable projection and its Kaufman Jacobian,
// for ceres::TinySolver over the n fall-off parameters u.
class ProjectedCost {
 public:
  using Scalar = double;
  enum { NUM_RESIDUALS = Eigen::Dynamic, NUM_PARAMETERS = Eigen::Dynamic };

  // log_rho: log of the row scaling rho_i; b: the scaled right-hand side.
  ProjectedCost(const Eigen::ArrayXd& r, const Eigen::ArrayXd& log_rho, const Eigen::VectorXd& b,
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

  // Solves for c at fall-off parameters u; false when the projection is not usable there.
  bool Project(const double* u) const {
    double acc = 0.0;
    for (int k = n_ - 1; k >= 0; --k) {
      eu_[k] = std::exp(u[k]);
      acc += eu_[k];
      // In the log domain so that e^{-d r} / s neither underflows nor overflows on its own.
      a_.col(k) = (log_rho_ - acc * r_).exp().matrix();
    }
    last_u_ = Eigen::Map<const Eigen::VectorXd>(u, n_);
    qr_.compute(a_);
    c_ = qr_.solve(b_);
    valid_ = a_.allFinite() && c_.allFinite();
    return valid_;
  }

  bool operator()(const double* u, double* residuals, double* jacobian) const {
    if (last_u_.size() != n_ || Eigen::Map<const Eigen::VectorXd>(u, n_) != last_u_) Project(u);
    Eigen::Map<Eigen::VectorXd> res(residuals, NumResiduals());
    if (!valid_) {
      // TinySolver ignores the return value; a non-finite residual makes it reject the step.
      res.setConstant(std::numeric_limits<double>::quiet_NaN());
      return false;
    }
    res.noalias() = a_ * c_ - b_;
    if (jacobian == nullptr) return true;
    // (dA/dd_k) c = -r A_:k c_k; d_k depends on u_m for m >= k, so column m sums k <= m.
    Eigen::ArrayXd running = Eigen::ArrayXd::Zero(r_.size());
    for (int m = 0; m < n_; ++m) {
      running -= r_ * a_.col(m).array() * c_[m];
      v_.col(m) = (eu_[m] * running).matrix();
    }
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
  mutable Eigen::VectorXd last_u_;
  mutable double eu_[kMaxTerms];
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

// The row scaling log rho_i and right-hand side b_i of the projection for data at parameters x
// (module comment). Several channels of Eq. 5 are combined into one log target with the
// log-scales of x: stage 1 only finds the shape, stage 2 refits the scales on every channel.
// False when the projection does not apply (the absolute objective with several channels).
bool ProjectionRows(const SolveData& data, const Eigen::VectorXd& x, int n,
                    Eigen::ArrayXd* log_rho, Eigen::VectorXd* b) {
  const int rows = data.size();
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
  *b = (sqrt_w * (has_offset ? Eigen::ArrayXd(1.0 - (data.log_offset - z).exp())
                             : Eigen::ArrayXd::Ones(rows)))
           .matrix();
  return true;
}

// Stage 1: minimises the projected objective over u from *p; on success *p holds the projected
// c_k (all positive) and the fall-offs, and *iterations the solver's iterations.
bool SolveProjected(const SolveData& data, const ExpFitOptions& options, Params* p,
                    int* iterations) {
  const int n = p->n;
  Eigen::ArrayXd log_rho;
  Eigen::VectorXd b;
  if (!ProjectionRows(data, p->x, n, &log_rho, &b)) return false;
  ProjectedCost cost(data.r, log_rho, b, n);
  Eigen::VectorXd u = p->x.segment(n, n);
  if (!cost.Project(u.data()) || cost.rank() < n) return false;
  Eigen::VectorXd residuals(cost.NumResiduals());
  cost(u.data(), residuals.data(), nullptr);
  const double start_cost = 0.5 * residuals.squaredNorm();
  if (!std::isfinite(start_cost)) return false;
  ceres::TinySolver<ProjectedCost> solver;
  solver.options.max_num_iterations = options.max_iterations;
  solver.options.gradient_tolerance = options.gradient_tolerance;
  solver.options.parameter_tolerance = options.parameter_tolerance;
  solver.options.function_tolerance =
      std::max(options.function_tolerance, kProjectedFunctionTolerance) * start_cost;
  solver.options.initial_trust_region_radius = kProjectedTrustRegionRadius;
  solver.options.cost_threshold = 0.0;
  const auto& summary = solver.Solve(cost, &u);
  *iterations = summary.iterations;
  // The solver's last evaluation may have been a rejected trial point: project at u again.
  if (!u.allFinite() || !cost.Project(u.data()) || cost.rank() < n) return false;
  const Eigen::VectorXd& c = cost.c();
  if (!(c.array() > 0.0).all()) return false;
  for (int k = 0; k < n; ++k) p->x[k] = std::log(c[k]);
  p->x.segment(n, n) = u;
  return p->x.allFinite();
}

}  // namespace

SolveOutcome RunCeresProblem(const SolveData& data, const ExpFitOptions& options, Params* p) {
  SolveOutcome out;
  ExpSumCostFunction cost_function(data, p->n);
  Eigen::VectorXd residuals(cost_function.num_residuals());
  const double* start = p->x.data();
  cost_function.Evaluate(&start, residuals.data(), nullptr);
  if (!std::isfinite(residuals.squaredNorm())) {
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
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);

  // iterations[0] is the evaluation at the start, not a step.
  out.iterations = std::max<int>(0, static_cast<int>(summary.iterations.size()) - 1);
  out.cost = summary.final_cost;
  if (!summary.IsSolutionUsable() || !p->x.allFinite() || !std::isfinite(out.cost)) {
    out.failure = FitFailure::kNumerical;
    return out;
  }
  out.converged = summary.termination_type != ceres::NO_CONVERGENCE;
  if (!out.converged) out.failure = FitFailure::kNotConverged;
  return out;
}

SolveOutcome RunVariableProjection(const SolveData& data, const ExpFitOptions& options,
                                   Params* p) {
  Params projected = *p;
  int projected_iterations = 0;
  if (SolveProjected(data, options, &projected, &projected_iterations)) {
    // Stage 2 starts from the better of the projected point and the given one on the true
    // objective, so a start that is already converged (a refit) is not made worse.
    if (!(TrueCost(data, p->n, projected.x) <= TrueCost(data, p->n, p->x))) projected = *p;
    SolveOutcome out = RunTinySolver(data, options, &projected);
    out.iterations += projected_iterations;
    if (out.converged) {
      *p = projected;
      return out;
    }
  }
  // The projection failed (rank, a c_k <= 0) or stage 2 did not converge: TinySolver from the
  // given start.
  SolveOutcome out = RunTinySolver(data, options, p);
  out.iterations += projected_iterations;
  return out;
}

}  // namespace lucent::internal
