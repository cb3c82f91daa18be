#include "model/dipole_fitter.h"

#include "model/exp_batch.h"
#include "model/radial_bins.h"

#include <Eigen/Core>
#include <ceres/tiny_solver.h>
#include <ceres/tiny_solver_autodiff_function.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <vector>

namespace lucent {
namespace {

// Parameters of the solve: log sigma_a, log sigma_s', k.
constexpr int kNumParameters = 3;
// Relative gap below which two distances count as one.
constexpr double kSameDistance = 1e-9;
// Distances beyond this (1 km) are corrupt data; their d^3 would overflow.
constexpr double kMaxDistanceMm = 1e6;

// log Rd at every r_mm[i] into log_rd[i], for the dipole of the given model.
template <typename T>
void DipoleLogRds(DipoleModel model,
                  const T& sigma_s_prime,
                  const T& sigma_a,
                  double eta,
                  const double* r_mm,
                  int n,
                  T* log_rd) {
  if (model == DipoleModel::kJensen) {
    const JensenDipole<T> dipole(sigma_s_prime, sigma_a, eta);
    for (int i = 0; i < n; ++i) log_rd[i] = dipole.LogRd(T(r_mm[i]));
  } else {
    const BetterDipole<T> dipole(sigma_s_prime, sigma_a, eta);
    for (int i = 0; i < n; ++i) log_rd[i] = dipole.LogRd(T(r_mm[i]));
  }
}

// log Rd at every distance of r, for the dipole of the given model, vectorised (Eigen's sqrt,
// exp and log over the array).
Eigen::ArrayXd DipoleLogRdArray(
    DipoleModel model, double sigma_s_prime, double sigma_a, double eta, const Eigen::ArrayXd& r) {
  if (model == DipoleModel::kJensen)
    return JensenDipole<double>(sigma_s_prime, sigma_a, eta).LogRd(r);
  return BetterDipole<double>(sigma_s_prime, sigma_a, eta).LogRd(r);
}

// Eq. 4 with the dipole: residual_i = log Rd(r_i) + k - log s_i.
// Rows may be weighted (radial bins: residual times the square root of the bin's count).
struct LogResidual {
  const std::vector<double>* r_mm;
  const std::vector<double>* log_value;
  DipoleModel model;
  double eta;
  const std::vector<double>* sqrt_weight = nullptr;  // empty or null: every row weighs 1

  int NumResiduals() const { return static_cast<int>(r_mm->size()); }

  template <typename T>
  bool operator()(const T* x, T* residuals) const {
    using std::exp;
    const int n = NumResiduals();
    DipoleLogRds(model, exp(x[1]), exp(x[0]), eta, r_mm->data(), n, residuals);
    for (int i = 0; i < n; ++i) residuals[i] += x[2] - (*log_value)[i];
    if (sqrt_weight != nullptr && !sqrt_weight->empty())
      for (int i = 0; i < n; ++i) residuals[i] *= (*sqrt_weight)[i];
    return true;
  }
};

// The samples averaged in `bins` radial bins (model/radial_bins.h; mean r, mean log value,
// weight = count), as the exponential fitter's radial sample budget.
void RadialBinned(const std::vector<double>& r,
                  const std::vector<double>& log_value,
                  int bins,
                  std::vector<double>* bin_r,
                  std::vector<double>* bin_log_value,
                  std::vector<double>* sqrt_weight) {
  const auto [lo, hi] = std::minmax_element(r.begin(), r.end());
  const internal::RadialBins radial(*lo, *hi, bins);
  std::vector<double> sum_r(bins, 0.0), sum_z(bins, 0.0);
  std::vector<int> count(bins, 0);
  for (size_t i = 0; i < r.size(); ++i) {
    const int b = radial.active() ? radial.Of(r[i]) : 0;
    sum_r[b] += r[i];
    sum_z[b] += log_value[i];
    ++count[b];
  }
  for (int b = 0; b < bins; ++b) {
    if (count[b] == 0) continue;
    bin_r->push_back(sum_r[b] / count[b]);
    bin_log_value->push_back(sum_z[b] / count[b]);
    sqrt_weight->push_back(std::sqrt(static_cast<double>(count[b])));
  }
}

DipoleFit Failed(DipoleFit fit, FitFailure failure) {
  fit.report.converged = false;
  fit.report.failure = failure;
  fit.report.num_terms = 0;
  return fit;
}

bool Fail(std::string* why, const std::string& message) {
  if (why) *why = message;
  return false;
}

// Log-spaced value i of count between lo and hi (the geometric mid-point when count == 1).
double LogSpaced(double lo, double hi, int i, int count) {
  if (count == 1) return std::sqrt(lo * hi);
  return lo * std::pow(hi / lo, static_cast<double>(i) / (count - 1));
}

}  // namespace

std::string_view ToString(DipoleModel model) {
  switch (model) {
    case DipoleModel::kJensen:
      return "jensen";
    case DipoleModel::kBetter:
      return "better";
  }
  return "unknown";
}

std::ostream& operator<<(std::ostream& os, DipoleModel model) { return os << ToString(model); }

bool DipoleFitOptions::Check(std::string* why) const {
  std::ostringstream os;
  if (model != DipoleModel::kJensen && model != DipoleModel::kBetter)
    return Fail(why, "model must be jensen or better");
  if (!(eta >= 1.0 && eta <= 2.5)) {
    os << "eta must lie in [1, 2.5], got " << eta;
    return Fail(why, os.str());
  }
  if (max_iterations < 1) {
    os << "max_iterations must be >= 1, got " << max_iterations;
    return Fail(why, os.str());
  }
  if (!(function_tolerance >= 0.0) || !(gradient_tolerance >= 0.0) ||
      !(parameter_tolerance >= 0.0) || !std::isfinite(function_tolerance) ||
      !std::isfinite(gradient_tolerance) || !std::isfinite(parameter_tolerance))
    return Fail(why, "function_, gradient_ and parameter_tolerance must be finite and >= 0");
  if (init_grid_size < 1 || init_grid_size > 100) {
    os << "init_grid_size must lie in [1, 100], got " << init_grid_size;
    return Fail(why, os.str());
  }
  if (!(init_min_sigma_t_prime_per_mm > 0.0) ||
      !(init_max_sigma_t_prime_per_mm >= init_min_sigma_t_prime_per_mm) ||
      !std::isfinite(init_max_sigma_t_prime_per_mm)) {
    os << "need 0 < init_min_sigma_t_prime_per_mm <= init_max_sigma_t_prime_per_mm < inf, got "
       << init_min_sigma_t_prime_per_mm << " and " << init_max_sigma_t_prime_per_mm;
    return Fail(why, os.str());
  }
  if (!(init_min_absorption_ratio > 0.0) ||
      !(init_max_absorption_ratio >= init_min_absorption_ratio) ||
      !(init_max_absorption_ratio < 1.0)) {
    os << "need 0 < init_min_absorption_ratio <= init_max_absorption_ratio < 1, got "
       << init_min_absorption_ratio << " and " << init_max_absorption_ratio;
    return Fail(why, os.str());
  }
  if (init_line_search_steps < 0 || init_line_search_steps > 100) {
    os << "init_line_search_steps must lie in [0, 100], got " << init_line_search_steps;
    return Fail(why, os.str());
  }
  if (radial_bins != 0 && radial_bins < 2 * kNumParameters) {
    os << "radial_bins must be 0 (every sample) or >= " << 2 * kNumParameters << ", got "
       << radial_bins;
    return Fail(why, os.str());
  }
  if (init_max_samples < kNumParameters) {
    os << "init_max_samples must be >= " << kNumParameters << ", got " << init_max_samples;
    return Fail(why, os.str());
  }
  return true;
}

std::ostream& operator<<(std::ostream& os, const DipoleFitOptions& o) {
  return os << "DipoleFitOptions{model=" << o.model << ", eta=" << o.eta
            << ", max_iterations=" << o.max_iterations
            << ", function_tolerance=" << o.function_tolerance
            << ", gradient_tolerance=" << o.gradient_tolerance
            << ", parameter_tolerance=" << o.parameter_tolerance
            << ", init_grid_size=" << o.init_grid_size << ", init_sigma_t_prime=["
            << o.init_min_sigma_t_prime_per_mm << ", " << o.init_max_sigma_t_prime_per_mm
            << "]/mm, init_absorption_ratio=[" << o.init_min_absorption_ratio << ", "
            << o.init_max_absorption_ratio
            << "], init_line_search_steps=" << o.init_line_search_steps
            << ", init_max_samples=" << o.init_max_samples << ", radial_bins=" << o.radial_bins
            << "}";
}

double DipoleFit::Eval(double r_mm) const {
  const double sp = medium.sigma_s_prime_per_mm(), sa = medium.sigma_a_per_mm;
  double log_rd = 0.0;
  DipoleLogRds(model, sp, sa, medium.eta, &r_mm, 1, &log_rd);
  return std::exp(log_scale + log_rd);
}

void DipoleFit::Eval(const double* r_mm, int n, double* rd) const {
  const double sp = medium.sigma_s_prime_per_mm(), sa = medium.sigma_a_per_mm;
  // Into an aligned array first: Eigen takes the unaligned head of a destination with the scalar
  // exp, whose last bits differ, and which samples those are would depend on the address.
  Eigen::ArrayXd values =
      (log_scale +
       DipoleLogRdArray(model, sp, sa, medium.eta, Eigen::Map<const Eigen::ArrayXd>(r_mm, n)))
          .exp();
  FlushUnderflow(1.0, &values);
  std::copy(values.data(), values.data() + n, rd);
}

std::ostream& operator<<(std::ostream& os, const DipoleFit& fit) {
  return os << "DipoleFit{" << fit.model << ", " << fit.medium << ", log_scale=" << fit.log_scale
            << ", " << fit.report << "}";
}

DipoleFit FitDipole(std::span<const double> r_mm,
                    std::span<const double> value,
                    const DipoleFitOptions& options) {
  if (r_mm.size() != value.size()) {
    DipoleFit fit;
    fit.model = options.model;
    fit.medium.eta = options.eta;
    fit.report.num_terms_requested = 1;
    fit.report.num_invalid = static_cast<int>(std::max(r_mm.size(), value.size()));
    return Failed(fit, FitFailure::kMalformedSamples);
  }
  return FitDipole(r_mm.data(), value.data(), static_cast<int>(r_mm.size()), options);
}

DipoleFit FitDipole(const double* r_mm,
                    const double* value,
                    int n,
                    const DipoleFitOptions& options) {
  DipoleFit fit;
  fit.model = options.model;
  fit.medium.eta = options.eta;
  fit.report.num_terms_requested = 1;
  if (!options.Check(nullptr)) return Failed(fit, FitFailure::kInvalidOptions);
  if (n > 0 && (r_mm == nullptr || value == nullptr)) {
    fit.report.num_invalid = n;
    return Failed(fit, FitFailure::kMalformedSamples);
  }

  // Keep the samples the log objective can use.
  std::vector<double> r, log_value;
  r.reserve(std::max(n, 0));
  log_value.reserve(std::max(n, 0));
  for (int i = 0; i < n; ++i) {
    // NaN distances fail both comparisons.
    const bool r_ok = r_mm[i] >= 0.0 && r_mm[i] <= kMaxDistanceMm;
    if (r_ok && std::isfinite(value[i]) && value[i] > 0.0) {
      r.push_back(r_mm[i]);
      log_value.push_back(std::log(value[i]));
    } else {
      ++fit.report.num_invalid;
    }
  }
  const int num_valid = static_cast<int>(r.size());
  fit.report.num_samples = num_valid;
  if (num_valid == 0) return Failed(fit, FitFailure::kNoValidSamples);
  if (num_valid < kNumParameters) return Failed(fit, FitFailure::kTooFewSamples);

  // Distinct distances: one leaves the fall-off unidentifiable, two cannot fix three parameters.
  std::vector<double> sorted = r;
  std::sort(sorted.begin(), sorted.end());
  const double tolerance = kSameDistance * std::max(1.0, sorted.back());
  int distinct = 1;
  for (int i = 1; i < num_valid; ++i)
    if (sorted[i] - sorted[i - 1] > tolerance) ++distinct;
  if (distinct == 1) return Failed(fit, FitFailure::kSingleDistance);
  if (distinct < kNumParameters) return Failed(fit, FitFailure::kTooFewSamples);

  // Start: for each absorption ratio q = sigma_a / sigma_t' of a log-spaced grid, the best
  // sigma_t' by a log-spaced scan refined by golden-section search; LM starts at the best pair.
  // The cost valley is narrow in sigma_t' (the near field fixes it) and in a plain 2-D grid the
  // broad plateau of q -> 0 scores better than nodes that miss the valley, and from there LM
  // drifts to sigma_a -> 0, where the gradient vanishes. Each candidate is scored on a strided
  // subsample with k eliminated in closed form (for fixed sigma_a, sigma_s' the optimal k is the
  // mean of log s_i - log Rd(r_i)).
  const int stride = (num_valid + options.init_max_samples - 1) / options.init_max_samples;
  const int num_scored = (num_valid + stride - 1) / stride;
  Eigen::ArrayXd r_scored(num_scored), log_value_scored(num_scored);
  for (int j = 0; j < num_scored; ++j) {
    r_scored[j] = r[j * stride];
    log_value_scored[j] = log_value[j * stride];
  }
  // Cost of (log sigma_t', q); its optimal k goes to *k.
  const auto score = [&](double log_sigma_t, double ratio, double* k) {
    const double sigma_t_prime = std::exp(log_sigma_t);
    const Eigen::ArrayXd e = log_value_scored - DipoleLogRdArray(options.model,
                                                                 (1.0 - ratio) * sigma_t_prime,
                                                                 ratio * sigma_t_prime,
                                                                 options.eta,
                                                                 r_scored);
    const double mean = e.mean();
    const double cost = (e - mean).square().sum();
    if (k) *k = mean;
    return std::isfinite(cost) ? cost : std::numeric_limits<double>::infinity();
  };
  const int grid = options.init_grid_size;
  const double t_lo = std::log(options.init_min_sigma_t_prime_per_mm);
  const double t_hi = std::log(options.init_max_sigma_t_prime_per_mm);
  const double t_step = grid > 1 ? (t_hi - t_lo) / (grid - 1) : 0.0;
  double best_cost = std::numeric_limits<double>::infinity();
  double best_log_sigma_t = 0.0, best_ratio = 0.0;
  for (int j = 0; j < grid; ++j) {
    const double ratio =
        LogSpaced(options.init_min_absorption_ratio, options.init_max_absorption_ratio, j, grid);
    int best_i = 0;
    double cost_i = std::numeric_limits<double>::infinity();
    for (int i = 0; i < grid; ++i) {
      const double cost = score(t_lo + i * t_step, ratio, nullptr);
      if (cost < cost_i) {
        cost_i = cost;
        best_i = i;
      }
    }
    // Golden-section search over the two grid steps around the best node.
    double a = t_lo + std::max(best_i - 1, 0) * t_step;
    double b = t_lo + std::min(best_i + 1, grid - 1) * t_step;
    constexpr double kGolden = 0.61803398874989484820;
    double c = b - kGolden * (b - a), d = a + kGolden * (b - a);
    double cost_c = score(c, ratio, nullptr), cost_d = score(d, ratio, nullptr);
    for (int step = 0; step < options.init_line_search_steps; ++step) {
      if (cost_c < cost_d) {
        b = d;
        d = c;
        cost_d = cost_c;
        c = b - kGolden * (b - a);
        cost_c = score(c, ratio, nullptr);
      } else {
        a = c;
        c = d;
        cost_c = cost_d;
        d = a + kGolden * (b - a);
        cost_d = score(d, ratio, nullptr);
      }
    }
    const double line_best = cost_c < cost_d ? c : d;
    const double line_cost = std::min(cost_c, cost_d);
    const double node = t_lo + best_i * t_step;
    const bool line_wins = line_cost < cost_i;
    if (std::min(line_cost, cost_i) < best_cost) {
      best_cost = std::min(line_cost, cost_i);
      best_log_sigma_t = line_wins ? line_best : node;
      best_ratio = ratio;
    }
  }
  if (!std::isfinite(best_cost)) return Failed(fit, FitFailure::kNumerical);
  double k0 = 0.0;
  score(best_log_sigma_t, best_ratio, &k0);
  const double start_sigma_t = std::exp(best_log_sigma_t);
  Eigen::Vector3d x(
      std::log(best_ratio * start_sigma_t), std::log((1.0 - best_ratio) * start_sigma_t), k0);

  using AutoDiff = ceres::TinySolverAutoDiffFunction<LogResidual, Eigen::Dynamic, kNumParameters>;
  std::vector<double> bin_r, bin_log_value, sqrt_weight;
  const bool binned = options.radial_bins > 0 && num_valid > options.radial_bins;
  if (binned) RadialBinned(r, log_value, options.radial_bins, &bin_r, &bin_log_value, &sqrt_weight);
  const LogResidual functor = binned
                                  ? LogResidual{&bin_r, &bin_log_value, options.model, options.eta,
                                                &sqrt_weight}
                                  : LogResidual{&r, &log_value, options.model, options.eta};
  const AutoDiff function(functor);
  ceres::TinySolver<AutoDiff> solver;
  solver.options.max_num_iterations = options.max_iterations;
  solver.options.function_tolerance = options.function_tolerance;
  solver.options.gradient_tolerance = options.gradient_tolerance;
  solver.options.parameter_tolerance = options.parameter_tolerance;
  const auto& summary = solver.Solve(function, &x);

  fit.report.iterations = summary.iterations;
  fit.report.final_cost = summary.final_cost;
  if (binned && x.allFinite()) {  // Eq. 4 over the samples, not the bins
    std::vector<double> residuals(num_valid);
    LogResidual{&r, &log_value, options.model, options.eta}(x.data(), residuals.data());
    double cost = 0.0;
    for (double e : residuals) cost += 0.5 * e * e;
    fit.report.final_cost = cost;
  }
  const double sigma_a = std::exp(x[0]), sigma_s_prime = std::exp(x[1]);
  if (!x.allFinite() || !std::isfinite(summary.final_cost) || !std::isfinite(sigma_a) ||
      !std::isfinite(sigma_s_prime) || !(sigma_a > 0.0) || !(sigma_s_prime > 0.0)) {
    fit.report.final_cost = 0.0;
    return Failed(fit, FitFailure::kNumerical);
  }
  fit.medium = Medium{sigma_s_prime, sigma_a, 0.0, options.eta};
  fit.log_scale = x[2];
  if (summary.status == ceres::TinySolver<AutoDiff>::HIT_MAX_ITERATIONS)
    return Failed(fit, FitFailure::kNotConverged);
  fit.report.converged = true;
  fit.report.failure = FitFailure::kNone;
  fit.report.num_terms = 1;
  return fit;
}

}  // namespace lucent
