#include "model/exp_solve.h"

#include <Eigen/QR>
#include <ceres/tiny_solver.h>

#include <algorithm>
#include <cmath>

namespace lucent::internal {

// Converts terms (c_k, d_k), d decreasing, to the solver's parameters.
Params ToParams(const std::vector<double>& c,
                const std::vector<double>& d,
                const std::vector<double>& log_scale) {
  Params p;
  p.n = static_cast<int>(c.size());
  const int extra = std::max<int>(0, static_cast<int>(log_scale.size()) - 1);
  p.x.resize(2 * p.n + extra);
  for (int k = 0; k < p.n; ++k) {
    p.x[k] = std::log(c[k]);
    // A merged or rounded pair can leave a zero gap; keep it a tiny positive one.
    const double gap = k + 1 < p.n ? d[k] - d[k + 1] : d[k];
    p.x[p.n + k] = std::log(std::max(gap, 1e-12 * d[k]));
  }
  for (int s = 0; s < extra; ++s) p.x[2 * p.n + s] = log_scale[s + 1];
  return p;
}

// The terms (c_k, d_k) of solver parameters.
void FromParams(const Params& p, std::vector<double>* c, std::vector<double>* d) {
  double dd[kMaxTerms], eu[kMaxTerms];
  Falloffs(p.x.data(), p.n, dd, eu);
  c->resize(p.n);
  d->resize(p.n);
  for (int k = 0; k < p.n; ++k) {
    (*c)[k] = std::exp(p.x[k]);
    (*d)[k] = dd[k];
  }
}

// Gauss-Newton polish (see ExpFitOptions::polish_iterations).
double Polish(const ExpSumCost& cost, int iterations, Eigen::VectorXd* x) {
  const int m = cost.NumResiduals(), n = cost.NumParameters();
  Eigen::VectorXd f(m), f_new(m);
  Eigen::MatrixXd jac(m, n);
  cost(x->data(), f.data(), jac.data());
  double best = 0.5 * f.squaredNorm();
  for (int it = 0; it < iterations; ++it) {
    const Eigen::VectorXd step = jac.colPivHouseholderQr().solve(f);
    const Eigen::VectorXd trial = *x - step;
    if (!trial.allFinite()) break;
    cost(trial.data(), f_new.data(), nullptr);
    const double c = 0.5 * f_new.squaredNorm();
    if (!(c < best)) break;
    best = c;
    *x = trial;
    cost(x->data(), f.data(), jac.data());
  }
  return best;
}

SolveOutcome RunTinySolver(const SolveData& data, const ExpFitOptions& options, Params* p) {
  SolveOutcome out;
  ExpSumCost cost(data, p->n);
  Eigen::VectorXd residuals(cost.NumResiduals());
  cost(p->x.data(), residuals.data(), nullptr);
  const double cost0 = 0.5 * residuals.squaredNorm();
  if (!std::isfinite(cost0)) {
    out.failure = FitFailure::kNumerical;
    return out;
  }
  ceres::TinySolver<ExpSumCost> solver;
  solver.options.gradient_tolerance = options.gradient_tolerance;
  solver.options.parameter_tolerance = options.parameter_tolerance;
  solver.options.function_tolerance = options.function_tolerance * cost0;
  solver.options.cost_threshold = 0.0;
  // In chunks of iterations: a sum of exponentials fitted to a profile that is not one (a
  // dipole, a real material) has long flat valleys where LM creeps on for hundreds of steps
  // while the cost no longer moves. A chunk that lowers the cost by less than stall_tolerance
  // (relative) ends the solve as converged: the curve is found even if the parameters could
  // still drift along the valley.
  bool converged = false;
  double previous = cost0;
  while (out.iterations < options.max_iterations) {
    solver.options.max_num_iterations =
        std::min(options.stall_iterations, options.max_iterations - out.iterations) + 1;
    const auto& summary = solver.Solve(cost, &p->x);
    out.iterations += std::max(summary.iterations, 1);
    out.cost = summary.final_cost;
    if (!p->x.allFinite() || !std::isfinite(out.cost)) break;
    if (summary.status != ceres::TinySolver<ExpSumCost>::HIT_MAX_ITERATIONS ||
        previous - out.cost <= options.stall_tolerance * out.cost) {
      converged = true;
      break;
    }
    previous = out.cost;
  }
  if (!p->x.allFinite() || !std::isfinite(out.cost)) {
    out.failure = FitFailure::kNumerical;
    return out;
  }
  if (options.polish_iterations > 0) out.cost = Polish(cost, options.polish_iterations, &p->x);
  out.converged = converged;
  if (!p->x.allFinite() || !std::isfinite(out.cost)) out.failure = FitFailure::kNumerical;
  if (!out.converged) out.failure = FitFailure::kNotConverged;
  return out;
}

SolveOutcome RunSolver(const SolveData& data, const ExpFitOptions& options, Params* p) {
  switch (options.solver) {
    case FitSolver::kCeresProblem:
      return RunCeresProblem(data, options, p);
    case FitSolver::kVariableProjection:
      return RunVariableProjection(data, options, p);
    case FitSolver::kTinySolver:
      break;
  }
  return RunTinySolver(data, options, p);
}

}  // namespace lucent::internal
