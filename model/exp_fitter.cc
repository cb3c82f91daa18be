#include "model/exp_fitter.h"

#include "model/exp_batch.h"
#include "model/exp_solve.h"
#include "model/radial_bins.h"

#include <Eigen/Core>
#include <Eigen/QR>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <sstream>

namespace lucent {
namespace {

using internal::ExpSumCost;
using internal::Falloffs;
using internal::FromParams;
using internal::Params;
using internal::RadialBins;
using internal::RunSolver;
using internal::SolveData;
using internal::SolveOutcome;
using internal::ToParams;

constexpr double kInf = std::numeric_limits<double>::infinity();
// The share of Rd above which a term counts as visible in a sample.
constexpr double kVisibleShare = 0.2;
// Samples (hat-weighted) a direction segment or wedge needs per exponential term before it is
// fitted on its own: three per parameter.
constexpr double kMinSupportPerTerm = 6.0;

// Least-squares line z = alpha + beta r through the selected points; false if degenerate.
bool FitLine(const Eigen::ArrayXd& r, const Eigen::ArrayXd& z, double* alpha, double* beta) {
  const int n = static_cast<int>(r.size());
  if (n < 2) return false;
  const double rm = r.mean(), zm = z.mean();
  const double srr = (r - rm).square().sum();
  if (!(srr > 1e-300)) return false;
  *beta = ((r - rm) * (z - zm)).sum() / srr;
  *alpha = zm - *beta * rm;
  return std::isfinite(*alpha) && std::isfinite(*beta);
}

// Whether some channel entry of data is missing (SolveData::channel_weight).
bool Masked(const SolveData& data) { return data.channel_weight.size() > 0; }

// The weight of each row: its row weight times the mean of its channel weights.
Eigen::ArrayXd RowWeights(const SolveData& data) {
  Eigen::ArrayXd w = data.sqrt_weight.size() > 0 ? Eigen::ArrayXd(data.sqrt_weight.square())
                                                 : Eigen::ArrayXd::Ones(data.size());
  if (Masked(data)) w *= data.channel_weight.rowwise().sum() / data.channels();
  return w;
}

// Start values by peeling exponentials off the log-profile from the tail inwards: the slowest
// term is a line through the far samples; it is subtracted, and the next term is a line through
// the residual of the next window towards the spot. Windows are quadratically spaced in r since
// faster terms live close to the spot.
Params PeelStart(const Eigen::ArrayXd& r,
                 const Eigen::ArrayXd& log_target,
                 int n,
                 const std::vector<double>& log_scale,
                 double window_exponent = 2.0) {
  const double r_min = r.minCoeff(), r_max = r.maxCoeff();
  const double span = std::max(r_max - r_min, 1e-12);
  const double z_max = log_target.maxCoeff();
  const Eigen::ArrayXd y = (log_target - z_max).exp();  // in (0, 1]
  std::vector<double> c(n), d(n);
  Eigen::ArrayXd peeled = Eigen::ArrayXd::Zero(r.size());
  for (int k = n - 1; k >= 0; --k) {
    const double lo = r_min + span * std::pow(double(k) / n, window_exponent);
    const double hi = r_min + span * std::pow(double(k + 1) / n, window_exponent);
    std::vector<double> rs, zs;
    double mean_residual = 0.0, mean_y = 0.0;
    int in_window = 0;
    for (int i = 0; i < r.size(); ++i) {
      if (r[i] < lo || r[i] > hi) continue;
      ++in_window;
      mean_y += y[i];
      const double residual = y[i] - peeled[i];
      if (residual > 0.1 * y[i]) {
        rs.push_back(r[i]);
        zs.push_back(residual);
        mean_residual += residual;
      }
    }
    // Vectorised log into an Eigen array, not in place through a Map: a std::vector is only
    // 16-byte aligned, and Eigen takes the head of an unaligned buffer with the scalar std::log,
    // whose last bit can differ from its own packet log, so the start (and the fit) would depend
    // on where the allocator put the buffer (two identical runs differed; tests/fit_resume).
    const Eigen::ArrayXd log_residual =
        Eigen::Map<const Eigen::ArrayXd>(zs.data(), zs.size()).log();
    Eigen::Map<Eigen::ArrayXd>(zs.data(), zs.size()) = log_residual;
    const double slower = k + 1 < n ? d[k + 1] : 0.0;
    double alpha = 0.0, beta = 0.0;
    const bool line = FitLine(Eigen::Map<Eigen::ArrayXd>(rs.data(), rs.size()),
                              Eigen::Map<Eigen::ArrayXd>(zs.data(), zs.size()),
                              &alpha,
                              &beta);
    if (line && -beta > 1.5 * slower && -beta > 1e-3 / span) {
      d[k] = -beta;
      c[k] = std::exp(alpha);
    } else {
      // No usable line: a fall-off well apart from the slower term, scaled to the window.
      d[k] = k + 1 < n ? 3.0 * slower : 1.0 / span;
      const double r_mid = 0.5 * (lo + hi);
      const double level = !rs.empty()     ? mean_residual / rs.size()
                           : in_window > 0 ? 0.1 * mean_y / in_window
                                           : 0.1;
      c[k] = level * std::exp(d[k] * r_mid);
    }
    c[k] = std::clamp(c[k], 1e-300, 1e300);
    if (!std::isfinite(c[k])) c[k] = 1.0;
    peeled += c[k] * (-d[k] * r).exp();
  }
  // With the peeled fall-offs fixed, the scales that minimise the relative error
  // sum_i ((Rd(r_i) - s_i) / s_i)^2 are a linear least-squares problem (the variable-projection
  // view of the c_k); they are a much better start than the peeled ones when they are positive.
  if (n > 1) {
    Eigen::MatrixXd a(r.size(), n);
    const Eigen::ArrayXd inv_y = y.inverse();
    for (int k = 0; k < n; ++k) a.col(k) = ((-d[k] * r).exp() * inv_y).matrix();
    const Eigen::VectorXd c_lin = a.colPivHouseholderQr().solve(Eigen::VectorXd::Ones(r.size()));
    if (c_lin.allFinite() && (c_lin.array() > 0.0).all())
      for (int k = 0; k < n; ++k) c[k] = c_lin[k];
  }
  for (double& ck : c) ck *= std::exp(z_max);
  for (double& ck : c)
    if (!std::isfinite(ck) || ck <= 0.0) ck = std::exp(std::clamp(z_max, -700.0, 700.0));
  return ToParams(c, d, log_scale);
}

// The per-channel log-scales held in p (first channel 0).
std::vector<double> LogScales(const Params& p) {
  std::vector<double> scale(p.x.size() - 2 * p.n + 1, 0.0);
  for (size_t s = 1; s < scale.size(); ++s) scale[s] = p.x[2 * p.n + s - 1];
  return scale;
}

// Index of a term to remove from converged parameters (merged fall-offs or a negligible share),
// or -1 when every term earns its place. A merge folds term k + 1 into term k.
int RedundantTerm(const SolveData& data, const ExpFitOptions& options, Params* p) {
  if (p->n <= 1) return -1;
  std::vector<double> c, d;
  FromParams(*p, &c, &d);
  // A slowest term that hardly decays over the data is a constant offset (a noise floor, not
  // scattering): it breaks Rd -> 0 (the paper's condition on Eq. 1), so it goes.
  if (!(d[p->n - 1] * data.r.maxCoeff() >= options.min_decay)) {
    c.pop_back();
    d.pop_back();
    *p = ToParams(c, d, LogScales(*p));
    return static_cast<int>(c.size());
  }
  for (int k = 0; k + 1 < p->n; ++k) {
    if (d[k] / d[k + 1] < options.min_falloff_ratio) {
      const double cs = c[k] + c[k + 1];
      d[k] = (c[k] * d[k] + c[k + 1] * d[k + 1]) / cs;
      c[k] = cs;
      c.erase(c.begin() + k + 1);
      d.erase(d.begin() + k + 1);
      *p = ToParams(c, d, LogScales(*p));
      return k + 1;
    }
  }
  // The share of each term in every sample at the solution.
  Eigen::ArrayXd log_m(data.size());
  double dd[kMaxTerms], eu[kMaxTerms];
  Falloffs(p->x.data(), p->n, dd, eu);
  Eigen::ArrayXXd t(data.size(), p->n);
  for (int k = 0; k < p->n; ++k) t.col(k) = p->x[k] - dd[k] * data.r;
  if (data.log_gain.size() > 0) t.colwise() += data.log_gain;
  const Eigen::ArrayXd t_max = t.rowwise().maxCoeff();
  log_m = t_max + (t.colwise() - t_max).exp().rowwise().sum().log();
  int worst = -1;
  double worst_share = options.min_term_fraction;
  for (int k = 0; k < p->n; ++k) {
    const double share = std::exp((t.col(k) - log_m).maxCoeff());
    if (share < worst_share) {
      worst_share = share;
      worst = k;
    }
  }
  if (worst < 0) {
    // A term that carries a visible share at only a sample or two is fitting those samples (an
    // outlier next to the spot, where a fast term can bend to any value), not a fall-off.
    double fewest = options.min_term_samples;
    for (int k = 0; k < p->n; ++k) {
      const Eigen::ArrayXd visible = ((t.col(k) - log_m).exp() >= kVisibleShare).cast<double>();
      const double support = data.sqrt_weight.size() > 0 || Masked(data)
                                 ? (visible * RowWeights(data)).sum()
                                 : visible.sum();
      if (support < fewest) {
        fewest = support;
        worst = k;
      }
    }
  }
  if (worst < 0) return -1;
  c.erase(c.begin() + worst);
  d.erase(d.begin() + worst);
  *p = ToParams(c, d, LogScales(*p));
  return worst;
}

// Number of distinct distances, counted up to `cap`.
int DistinctDistances(const Eigen::ArrayXd& r, int cap) {
  std::vector<double> seen;
  for (int i = 0; i < r.size() && static_cast<int>(seen.size()) < cap; ++i) {
    bool found = false;
    for (double s : seen)
      if (std::abs(s - r[i]) <= 1e-12 * std::max(1.0, std::abs(s))) {
        found = true;
        break;
      }
    if (!found) seen.push_back(r[i]);
  }
  return static_cast<int>(seen.size());
}

// Median of a copy of v.
double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  auto mid = v.begin() + v.size() / 2;
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

// The rows whose residual e_i lies within the robust outlier threshold, max(outlier_sigmas *
// 1.4826 * median |e| over the `basis` rows (all rows when empty), min_outlier_log_error); when
// more than max_outlier_fraction exceed it, only that many of the worst go.
std::vector<int> KeptRows(const Eigen::ArrayXd& e,
                          const std::vector<int>& basis,
                          const ExpFitOptions& options) {
  const int size = static_cast<int>(e.size());
  std::vector<double> basis_e;
  if (basis.empty()) {
    basis_e.assign(e.data(), e.data() + size);
  } else {
    for (int i : basis) basis_e.push_back(e[i]);
  }
  const double robust_sigma = 1.4826 * Median(basis_e);
  const double threshold =
      std::max(options.outlier_sigmas * robust_sigma, options.min_outlier_log_error);
  std::vector<int> keep;
  for (int i = 0; i < size; ++i)
    if (e[i] <= threshold) keep.push_back(i);
  const int max_reject = static_cast<int>(options.max_outlier_fraction * size);
  if (size - static_cast<int>(keep.size()) > max_reject) {
    std::vector<int> order(size);
    for (int i = 0; i < size; ++i) order[i] = i;
    std::nth_element(
        order.begin(), order.begin() + (size - max_reject), order.end(), [&](int a, int b) {
          return e[a] < e[b];
        });
    keep.assign(order.begin(), order.begin() + (size - max_reject));
    std::sort(keep.begin(), keep.end());
  }
  return keep;
}

// The result of an isotropic fit on SolveData.
struct CoreFit {
  Params params;
  std::vector<double> log_scale;  // per channel, first 0
  std::vector<int> inliers;       // indices into the SolveData rows that the final solve used
  FitReport report;
};

SolveData Subset(const SolveData& data, const std::vector<int>& rows) {
  SolveData s;
  s.objective = data.objective;
  const int m = static_cast<int>(rows.size());
  s.r.resize(m);
  s.target.resize(m, data.channels());
  if (data.log_gain.size()) s.log_gain.resize(m);
  if (data.log_offset.size()) s.log_offset.resize(m);
  if (data.sqrt_weight.size()) s.sqrt_weight.resize(m);
  if (Masked(data)) s.channel_weight.resize(m, data.channels());
  for (int j = 0; j < m; ++j) {
    if (Masked(data)) s.channel_weight.row(j) = data.channel_weight.row(rows[j]);
    if (data.sqrt_weight.size()) s.sqrt_weight[j] = data.sqrt_weight[rows[j]];
    s.r[j] = data.r[rows[j]];
    s.target.row(j) = data.target.row(rows[j]);
    if (data.log_gain.size()) s.log_gain[j] = data.log_gain[rows[j]];
    if (data.log_offset.size()) s.log_offset[j] = data.log_offset[rows[j]];
  }
  return s;
}

// Largest n the data can determine: 2 distinct distances and 2 residuals per term.
int SupportedTerms(const SolveData& data, int max_terms) {
  const int distinct = DistinctDistances(data.r, 2 * max_terms);
  const int entries = Masked(data) ? static_cast<int>((data.channel_weight > 0.0).count())
                                   : data.size() * data.channels();
  const int by_residuals = (entries - (data.channels() - 1)) / 2;
  return std::min({max_terms, distinct / 2, by_residuals});
}

// True when the parameters give a valid profile (finite positive c_k, finite ordered d_k > 0)
// with finite channel scales and a finite cost.
bool FiniteSolution(const Params& p, double cost) {
  if (!std::isfinite(cost) || !p.x.allFinite()) return false;
  ExpProfile profile;
  FromParams(p, &profile.c, &profile.falloff_per_mm);
  return profile.IsValid();
}

// Solves with order reduction: from `start` (n terms), remove redundant terms and re-solve;
// a failed solve restarts from a peeled start with one term fewer.
SolveOutcome SolveWithReduction(const SolveData& data,
                                const ExpFitOptions& options,
                                const Eigen::ArrayXd& peel_target,
                                const std::vector<double>& log_scale,
                                Params* p,
                                int* iterations) {
  SolveOutcome out;
  while (true) {
    out = RunSolver(data, options, p);
    *iterations += out.iterations;
    // A solve that stalled in a far-off valley can end "converged" at non-finite scales (the
    // stress benchmark found c = inf, d = 9e81 on 5 samples with an outlier): a numerical
    // failure, retried like any other.
    if (out.converged && !FiniteSolution(*p, out.cost)) {
      out.converged = false;
      out.failure = FitFailure::kNumerical;
    }
    if (!out.converged) {
      if (p->n <= 1) return out;
      *p = PeelStart(data.r, peel_target, p->n - 1, log_scale);
      continue;
    }
    if (RedundantTerm(data, options, p) >= 0) continue;
    // One term left that hardly decays: there is no fall-off in these samples to fit.
    double d[kMaxTerms], eu[kMaxTerms];
    Falloffs(p->x.data(), p->n, d, eu);
    if (p->n == 1 && !(d[0] * data.r.maxCoeff() >= options.min_decay)) {
      out.converged = false;
      out.failure = FitFailure::kNoDecay;
    }
    return out;
  }
}

// Log residuals (RMS over channels) per row at parameters p.
Eigen::ArrayXd RowResiduals(const SolveData& data, const Params& p) {
  ExpSumCost cost(data, p.n);
  Eigen::VectorXd res(cost.NumResiduals());
  cost(p.x.data(), res.data(), nullptr);
  Eigen::Map<Eigen::ArrayXXd> by_channel(res.data(), data.size(), data.channels());
  // Missing entries have residual 0 (weight 0): the mean is over the row's own channels.
  if (Masked(data))
    return (by_channel.square().rowwise().sum() / data.channel_weight.rowwise().sum().max(1e-300))
        .sqrt();
  return (by_channel.square().rowwise().sum() / data.channels()).sqrt();
}

// The combined log target of a shared fit: per row, the mean over channels of target - sigma.
Eigen::ArrayXd CombinedTarget(const SolveData& data, const std::vector<double>& log_scale) {
  if (Masked(data)) {  // the mean over the row's own channels
    Eigen::ArrayXd z = Eigen::ArrayXd::Zero(data.size());
    for (int ch = 0; ch < data.channels(); ++ch)
      z += data.channel_weight.col(ch) * (data.target.col(ch) - log_scale[ch]);
    return z / data.channel_weight.rowwise().sum().max(1e-300);
  }
  Eigen::ArrayXd z = data.target.col(0);
  for (int ch = 1; ch < data.channels(); ++ch) z += data.target.col(ch) - log_scale[ch];
  return z / data.channels();
}

// The end of the group of rows[begin] in GroupByDistance: the rows (sorted by distance) at the
// same distance, or in the same radial bin when `bins` is active.
size_t GroupEnd(const SolveData& data,
                const std::vector<int>& rows,
                const RadialBins& bins,
                size_t begin) {
  size_t end = begin + 1;
  const double r0 = data.r[rows[begin]];
  if (bins.active()) {
    const int bin = bins.Of(r0);
    while (end < rows.size() && bins.Of(data.r[rows[end]]) == bin) ++end;
  } else {
    while (end < rows.size() && data.r[rows[end]] == r0) ++end;
  }
  return end;
}

// GroupByDistance for data with missing channel entries: per channel the weighted mean of the
// entries it has (row weight times channel weight), and that weight summed as the merged row's
// channel weight (no row weight); the constant of the merge is Eq. 4's over the entries.
SolveData GroupMasked(const SolveData& data,
                      const std::vector<int>& rows,
                      const RadialBins& bins,
                      double* constant_cost) {
  const int channels = data.channels();
  std::vector<double> r, target, weight;
  *constant_cost = 0.0;
  auto row_weight = [&](int i) {
    return data.sqrt_weight.size() > 0 ? data.sqrt_weight[i] * data.sqrt_weight[i] : 1.0;
  };
  for (size_t begin = 0; begin < rows.size();) {
    const size_t end = GroupEnd(data, rows, bins, begin);
    const double r0 = data.r[rows[begin]];
    double mean_r = 0.0;
    for (size_t j = begin; j < end; ++j) mean_r += data.r[rows[j]];
    r.push_back(bins.active() ? mean_r / static_cast<double>(end - begin) : r0);
    for (int ch = 0; ch < channels; ++ch) {
      double w_sum = 0.0, mean = 0.0;
      for (size_t j = begin; j < end; ++j) {
        const double w = row_weight(rows[j]) * data.channel_weight(rows[j], ch);
        w_sum += w;
        mean += w * data.target(rows[j], ch);
      }
      mean = w_sum > 0.0 ? mean / w_sum : 0.0;
      for (size_t j = begin; j < end; ++j) {
        const double dev = data.target(rows[j], ch) - mean;
        *constant_cost += 0.5 * row_weight(rows[j]) * data.channel_weight(rows[j], ch) * dev * dev;
      }
      target.push_back(mean);
      weight.push_back(w_sum);
    }
    begin = end;
  }
  SolveData grouped;
  grouped.objective = data.objective;
  const int m = static_cast<int>(r.size());
  using RowMajor = Eigen::Array<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  grouped.r = Eigen::Map<Eigen::ArrayXd>(r.data(), m);
  grouped.target = Eigen::Map<RowMajor>(target.data(), m, channels);
  grouped.channel_weight = Eigen::Map<RowMajor>(weight.data(), m, channels);
  return grouped;
}

// The rows of `data` picked by `rows` (sorted by distance), merged into weighted rows: samples
// at the same distance always (for an isotropic model, whose prediction depends on r alone,
// sum_i (m(r) - z_i)^2 = w (m(r) - mean z)^2 + sum_i (z_i - mean z)^2, so the fit is unchanged
// and only the constant, returned in *constant_cost, moves; pixel grids repeat every distance
// up to 8 times), and, with active `bins`, samples in the same radial bin (mean r, mean target:
// an approximation that drops the profile's variation inside a bin, not a bias).
SolveData GroupByDistance(const SolveData& data,
                          const std::vector<int>& rows,
                          const RadialBins& bins,
                          double* constant_cost) {
  const int channels = data.channels();
  if (Masked(data)) return GroupMasked(data, rows, bins, constant_cost);
  std::vector<double> r, w, target;
  r.reserve(rows.size());
  *constant_cost = 0.0;
  for (size_t begin = 0; begin < rows.size();) {
    const size_t end = GroupEnd(data, rows, bins, begin);
    const double r0 = data.r[rows[begin]];
    const double count = static_cast<double>(end - begin);
    double mean_r = 0.0;
    for (size_t j = begin; j < end; ++j) mean_r += data.r[rows[j]];
    r.push_back(bins.active() ? mean_r / count : r0);  // exact merge: r0 itself, bit for bit
    w.push_back(count);
    for (int ch = 0; ch < channels; ++ch) {
      double mean = 0.0;
      for (size_t j = begin; j < end; ++j) mean += data.target(rows[j], ch);
      mean /= count;
      for (size_t j = begin; j < end; ++j) {
        const double dev = data.target(rows[j], ch) - mean;
        *constant_cost += 0.5 * dev * dev;
      }
      target.push_back(mean);
    }
    begin = end;
  }
  SolveData grouped;
  grouped.objective = data.objective;
  const int m = static_cast<int>(r.size());
  grouped.r = Eigen::Map<Eigen::ArrayXd>(r.data(), m);
  grouped.target =
      Eigen::Map<Eigen::Array<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
          target.data(), m, channels);
  grouped.sqrt_weight = Eigen::Map<Eigen::ArrayXd>(w.data(), m).sqrt();
  return grouped;
}

// Every k-th of the rows (sorted by distance), so that at most max_rows remain.
std::vector<int> EvenlySpaced(const std::vector<int>& rows, int max_rows) {
  if (static_cast<int>(rows.size()) <= max_rows) return rows;
  std::vector<int> picked;
  picked.reserve(max_rows);
  const double step = static_cast<double>(rows.size()) / max_rows;
  for (int j = 0; j < max_rows; ++j) picked.push_back(rows[static_cast<size_t>(j * step)]);
  return picked;
}

// Half the sum of squared residuals of data at p (channels and row weights included).
double CostAt(const SolveData& data, const Params& p) {
  ExpSumCost cost(data, p.n);
  Eigen::VectorXd res(cost.NumResiduals());
  cost(p.x.data(), res.data(), nullptr);
  return 0.5 * res.squaredNorm();
}

// The mean offset of channel ch's log target from the first channel's, over the rows that hold
// both (without any, the difference of the two channels' own means).
double InitialLogScale(const SolveData& data, int ch) {
  if (!Masked(data)) return (data.target.col(ch) - data.target.col(0)).mean();
  const Eigen::ArrayXd both = data.channel_weight.col(ch) * data.channel_weight.col(0);
  if (both.sum() > 0.0)
    return (both * (data.target.col(ch) - data.target.col(0))).sum() / both.sum();
  auto mean = [&](int c) {
    const double w = data.channel_weight.col(c).sum();
    return w > 0.0 ? (data.channel_weight.col(c) * data.target.col(c)).sum() / w : 0.0;
  };
  return mean(ch) - mean(0);
}

// Isotropic fit of all rows of data (any number of channels with shared fall-off).
CoreFit FitCore(const SolveData& all,
                const ExpFitOptions& options,
                const ExpProfile* start = nullptr) {
  CoreFit fit;
  fit.report.num_terms_requested = options.max_terms;
  const int channels = all.channels();
  const bool log_objective = all.objective == FitObjective::kLog;
  // Initial per-channel log-scales: mean offset of each channel from the first.
  fit.log_scale.assign(channels, 0.0);
  for (int ch = 1; ch < channels; ++ch) fit.log_scale[ch] = InitialLogScale(all, ch);

  const int n = SupportedTerms(all, options.max_terms);
  if (n < 1) {
    fit.report.failure = DistinctDistances(all.r, 2) < 2 && all.size() >= 2
                             ? FitFailure::kSingleDistance
                             : FitFailure::kTooFewSamples;
    return fit;
  }
  int iterations = 0;
  // Every solve sees a subset of the rows in distance order: sort once, filter after.
  std::vector<int> by_distance(all.size());
  for (int i = 0; i < all.size(); ++i) by_distance[i] = i;
  std::sort(
      by_distance.begin(), by_distance.end(), [&](int a, int b) { return all.r[a] < all.r[b]; });
  std::vector<char> member(all.size());
  // The sample budget (log objective only: the absolute one is for the NIST problems, whose
  // every point counts). Bins span the distances of all rows, so that every solve of this fit
  // sees the same bins.
  const SampleBudget budget = log_objective ? options.sample_budget : SampleBudget::kAll;
  const RadialBins bins = budget == SampleBudget::kRadialBins && all.size() > options.radial_bins
                              ? RadialBins(all.r.minCoeff(), all.r.maxCoeff(), options.radial_bins)
                              : RadialBins();
  // Solves on a set of rows (grouped by distance), from *p; adds the grouping constant back so
  // that the reported cost is Eq. 4 over the individual samples (exactly without bins).
  auto solve_rows =
      [&](const std::vector<int>& rows, Params* p, bool peel, double window_exponent = 2.0) {
        double constant_cost = 0.0;
        std::vector<int> sorted_rows;
        if (static_cast<int>(rows.size()) == all.size()) {
          sorted_rows = by_distance;
        } else {
          std::fill(member.begin(), member.end(), 0);
          for (int i : rows) member[i] = 1;
          sorted_rows.reserve(rows.size());
          for (int i : by_distance)
            if (member[i]) sorted_rows.push_back(i);
        }
        if (budget == SampleBudget::kSubsample)
          sorted_rows = EvenlySpaced(sorted_rows, options.max_samples);
        const SolveData data = GroupByDistance(all, sorted_rows, bins, &constant_cost);
        const Eigen::ArrayXd peel_target =
            log_objective ? CombinedTarget(data, fit.log_scale)
                          : Eigen::ArrayXd(data.target.col(0).max(1e-300).log());
        if (peel) *p = PeelStart(data.r, peel_target, n, fit.log_scale, window_exponent);
        SolveOutcome out =
            SolveWithReduction(data, options, peel_target, fit.log_scale, p, &iterations);
        out.cost += constant_cost;
        return out;
      };
  std::vector<int> rows(all.size());
  for (int i = 0; i < all.size(); ++i) rows[i] = i;
  const bool use_start = start != nullptr && start->num_terms() <= n;
  if (use_start) fit.params = ToParams(start->c, start->falloff_per_mm, fit.log_scale);
  SolveOutcome out = solve_rows(rows, &fit.params, !use_start);

  // Outliers (hot pixels, stray reflections): residuals beyond a robust threshold are rejected
  // and the fit repeated from the current solution. When more than max_outlier_fraction exceed
  // it (a start dragged off by many outliers), only the worst that many are dropped, and the
  // concentration steps repeat, as in least trimmed squares.
  if (out.converged && log_objective && options.outlier_sigmas > 0.0) {
    for (int round = 0; round < 4; ++round) {
      const Eigen::ArrayXd e = RowResiduals(all, fit.params);
      // No residual beyond the smallest possible threshold: nothing to reject, no median needed.
      if (round == 0 && e.maxCoeff() <= options.min_outlier_log_error) break;
      const std::vector<int> keep = KeptRows(e, rows, options);
      if (keep == rows) break;
      if (SupportedTerms(Subset(all, keep), fit.params.n) < fit.params.n) break;
      Params trial = fit.params;
      const SolveOutcome second = solve_rows(keep, &trial, false);
      if (!second.converged) break;
      fit.params = trial;
      rows = keep;
      out = second;
    }
  }
  // A solve that ended with fewer terms than the data support may have lost them to a poor
  // start, or to outliers since rejected: try fresh peeled starts with other windows and keep
  // the lowest cost (every candidate has passed the same redundancy tests).
  if (out.converged && fit.params.n < n && !use_start) {
    const bool rejected = static_cast<int>(rows.size()) < all.size();
    for (double window_exponent : {rejected ? 2.0 : 1.0, rejected ? 1.0 : 3.0}) {
      Params alt;
      const SolveOutcome again = solve_rows(rows, &alt, true, window_exponent);
      if (again.converged && alt.n > fit.params.n && again.cost < out.cost) {
        fit.params = alt;
        out = again;
      }
      if (fit.params.n == n) break;
    }
  }
  fit.inliers = rows;
  fit.report.num_outliers = all.size() - static_cast<int>(rows.size());
  fit.report.iterations = iterations;
  // With a sample budget the solves saw bins or a subset: report Eq. 4 over the inliers.
  fit.report.final_cost = out.converged && budget != SampleBudget::kAll
                              ? CostAt(Subset(all, rows), fit.params)
                              : out.cost;
  // For the log objective a single term is a line in (r, ln s): its least-squares fit on the
  // inliers, at the fit's channel scales, is the exact optimum of n = 1, so a converged fit that
  // costs more is a solver's local failure (seen on 4-7 samples with outliers: 3.9e210 *
  // exp(-35659 r) at cost 1e12, fit_stress_benchmark --show 703126). It gives way to the line,
  // or, when the line does not decay, the data show no decay.
  if (out.converged && log_objective) {
    const SolveData inliers = Subset(all, rows);
    const std::vector<double> log_scale = LogScales(fit.params);
    double alpha = 0.0, beta = 0.0;
    if (inliers.log_gain.size() == 0 && inliers.log_offset.size() == 0 &&
        FitLine(inliers.r, CombinedTarget(inliers, log_scale), &alpha, &beta)) {
      // Half the sum of squared log residuals of the line (as CostAt; the line may rise).
      double line_cost = 0.0;
      for (int i = 0; i < inliers.size(); ++i) {
        const double w = inliers.sqrt_weight.size() > 0 ? inliers.sqrt_weight[i] : 1.0;
        for (int ch = 0; ch < inliers.channels(); ++ch) {
          const double e = inliers.target(i, ch) - log_scale[ch] - (alpha + beta * inliers.r[i]);
          const double entry = Masked(inliers) ? inliers.channel_weight(i, ch) : 1.0;
          line_cost += 0.5 * w * w * entry * e * e;
        }
      }
      if (std::isfinite(line_cost) && line_cost < fit.report.final_cost * (1.0 - 1e-9)) {
        if (beta < 0.0 && alpha < 700.0) {
          fit.params = ToParams({std::exp(alpha)}, {-beta}, log_scale);
          fit.report.final_cost = line_cost;
        } else {
          out.converged = false;
          out.failure = FitFailure::kNoDecay;
        }
      }
    }
  }
  fit.report.num_terms = out.converged ? fit.params.n : 0;
  fit.report.num_samples = static_cast<int>(fit.inliers.size());
  fit.report.converged = out.converged;
  fit.report.failure = out.converged ? FitFailure::kNone : out.failure;
  for (int ch = 1; ch < channels; ++ch) fit.log_scale[ch] = fit.params.x[2 * fit.params.n + ch - 1];
  return fit;
}

ExpProfile ToProfile(const Params& p) {
  ExpProfile profile;
  FromParams(p, &profile.c, &profile.falloff_per_mm);
  return profile;
}

// Whether a sample value can enter a fit: finite, and > 0 for the log objective.
bool ValidValue(double v, bool log_objective) {
  return std::isfinite(v) && (!log_objective || v > 0.0);
}

// Builds SolveData from raw samples. A value is valid when finite (and > 0 for the log
// objective) at a finite distance >= 0. Without `any_channel` a row is kept only when every
// channel is valid; with it (several channels with one fall-off, Eq. 5) when some channel is,
// and the missing entries get channel weight 0 (SolveData::channel_weight, set only when some
// kept entry is missing). *invalid counts the samples with some invalid channel.
SolveData MakeSolveData(const double* r,
                        const double* value,
                        int n,
                        int stride,
                        int channels,
                        FitObjective objective,
                        std::vector<int>* kept,
                        int* invalid,
                        bool any_channel = false) {
  const bool log_objective = objective == FitObjective::kLog;
  auto valid = [&](double v) { return ValidValue(v, log_objective); };
  kept->clear();
  *invalid = 0;
  bool missing = false;
  for (int i = 0; i < n; ++i) {
    const bool r_ok = std::isfinite(r[i]) && r[i] >= 0.0;
    int good = 0;
    for (int ch = 0; ch < channels; ++ch) good += valid(value[i * stride + ch]) ? 1 : 0;
    if (!r_ok || good < channels) ++*invalid;
    if (r_ok && (good == channels || (any_channel && good > 0))) {
      kept->push_back(i);
      missing = missing || good < channels;
    }
  }
  SolveData data;
  data.objective = objective;
  const int m = static_cast<int>(kept->size());
  data.r.resize(m);
  data.target.resize(m, channels);
  if (missing) data.channel_weight.resize(m, channels);
  for (int j = 0; j < m; ++j) {
    const int i = (*kept)[j];
    data.r[j] = r[i];
    for (int ch = 0; ch < channels; ++ch) {
      const double v = value[i * stride + ch];
      const bool ok = valid(v);
      data.target(j, ch) = ok ? v : 1.0;  // a placeholder of weight 0
      if (missing) data.channel_weight(j, ch) = ok ? 1.0 : 0.0;
    }
  }
  if (log_objective) data.target = data.target.log();  // vectorised
  return data;
}

FitReport FailedReport(FitFailure failure, const ExpFitOptions& options, int invalid) {
  FitReport report;
  report.failure = failure;
  report.num_terms_requested = options.max_terms;
  report.num_invalid = invalid;
  return report;
}

// log Rd of Eq. 3 (before channel scales) at every row of data.
Eigen::ArrayXd AnisotropicLogModel(const SolveData& data,
                                   const std::vector<double>& theta,
                                   const std::vector<ExpProfile>& segments) {
  const SegmentRows rows(
      data.r.data(), theta.data(), data.size(), static_cast<int>(segments.size()));
  Eigen::ArrayXd m;
  EvalProfileSet(segments, rows, &m);
  return m.log();
}

// Half the sum of squared log residuals of Eq. 3 / Eq. 5 over every channel of data.
double AnisotropicCost(const SolveData& data,
                       const Eigen::ArrayXd& log_m,
                       const std::vector<double>& log_scale) {
  double cost = 0.0;
  for (int ch = 0; ch < data.channels(); ++ch) {
    const Eigen::ArrayXd e2 = (log_m + log_scale[ch] - data.target.col(ch)).square();
    cost += 0.5 * (Masked(data) ? (e2 * data.channel_weight.col(ch)).sum() : e2.sum());
  }
  return cost;
}

// The rows of an anisotropic solve under a sample budget (data: one target column, unweighted).
// kRadialBins: cells of 4 L direction wedges (edges at the segment centres and quarter-way
// between, so the hat weights are linear inside a cell and its mean direction carries their
// mean; 2 L wedges measured 2.6x the error against the truth of every sample on a strongly
// anisotropic profile, 4 L 1.3x, 8 L 1.06x at 1.3x the time) times max(8, radial_bins / 4)
// bins of sqrt(r); one row per non-empty cell with the
// mean distance, direction and target, weighted by its count. kSubsample: a fixed
// pseudo-random max_samples of them.
SolveData BinDirections(const SolveData& data,
                        const std::vector<double>& theta,
                        const ExpFitOptions& options,
                        std::vector<double>* cell_theta) {
  const int size = data.size();
  if (options.sample_budget == SampleBudget::kSubsample) {
    // A fixed pseudo-random subset (a pixel grid's regular order aliases with any stride and
    // leaves directions without samples), in storage order; deterministic.
    std::vector<std::pair<uint64_t, int>> keyed(size);
    for (int i = 0; i < size; ++i) {
      uint64_t h = 0x9E3779B97F4A7C15ull * static_cast<uint64_t>(i + 1);
      h ^= h >> 31;
      keyed[i] = {h * 0xBF58476D1CE4E5B9ull, i};
    }
    const int keep = std::min(size, options.max_samples);
    std::partial_sort(keyed.begin(), keyed.begin() + keep, keyed.end());
    std::vector<int> rows(keep);
    for (int j = 0; j < keep; ++j) rows[j] = keyed[j].second;
    std::sort(rows.begin(), rows.end());
    cell_theta->clear();
    for (int i : rows) cell_theta->push_back(theta[i]);
    return Subset(data, rows);
  }
  const int wedges = 4 * options.num_segments;
  const int radial = std::max(8, options.radial_bins / 4);
  if (size <= wedges * radial / 2) {
    *cell_theta = theta;
    return data;
  }
  const RadialBins bins(data.r.minCoeff(), data.r.maxCoeff(), radial);
  const double wedge_width = 2.0 * std::numbers::pi / wedges;
  const int cells = wedges * radial;
  std::vector<double> sum_r(cells, 0.0), sum_theta(cells, 0.0), sum_z(cells, 0.0);
  std::vector<int> count(cells, 0);
  for (int i = 0; i < size; ++i) {
    double t = std::fmod(theta[i], 2.0 * std::numbers::pi);
    if (t < 0.0) t += 2.0 * std::numbers::pi;
    const int wedge = std::min(static_cast<int>(t / wedge_width), wedges - 1);
    const int cell = wedge * radial + bins.Of(data.r[i]);
    sum_r[cell] += data.r[i];
    sum_theta[cell] += t;
    sum_z[cell] += data.target(i, 0);
    ++count[cell];
  }
  std::vector<double> r, z, w;
  cell_theta->clear();
  for (int c = 0; c < cells; ++c) {
    if (count[c] == 0) continue;
    r.push_back(sum_r[c] / count[c]);
    cell_theta->push_back(sum_theta[c] / count[c]);
    z.push_back(sum_z[c] / count[c]);
    w.push_back(count[c]);
  }
  SolveData binned;
  binned.objective = data.objective;
  const int m = static_cast<int>(r.size());
  binned.r = Eigen::Map<Eigen::ArrayXd>(r.data(), m);
  binned.target = Eigen::Map<Eigen::ArrayXd>(z.data(), m);
  binned.sqrt_weight = Eigen::Map<Eigen::ArrayXd>(w.data(), m).sqrt();
  return binned;
}

// Eq. 3 by block coordinate descent over the segments, from the given start profiles.
// data holds one log target column (a channel, or the combined target of Eq. 5).
std::vector<ExpProfile> FitSegments(const SolveData& data,
                                    const std::vector<double>& theta,
                                    std::vector<ExpProfile> segments,
                                    const ExpFitOptions& options,
                                    std::vector<FitReport>* reports,
                                    int* iterations) {
  const int num_segments = options.num_segments;
  reports->assign(num_segments, FitReport{});
  if (options.sample_budget != SampleBudget::kAll && data.objective == FitObjective::kLog &&
      data.sqrt_weight.size() == 0) {
    std::vector<double> cell_theta;
    const SolveData cells = BinDirections(data, theta, options, &cell_theta);
    if (cells.size() < data.size()) {
      ExpFitOptions all_rows = options;
      all_rows.sample_budget = SampleBudget::kAll;
      return FitSegments(cells, cell_theta, std::move(segments), all_rows, reports, iterations);
    }
  }
  // Rows in each segment's hat support and their weights.
  std::vector<std::vector<int>> rows(num_segments);
  std::vector<std::vector<double>> weight(num_segments);
  std::vector<std::vector<int>> other(num_segments);
  for (int i = 0; i < data.size(); ++i) {
    const HatWeights hat = ComputeHatWeights(theta[i], num_segments);
    for (int j = 0; j < 2; ++j) {
      if (hat.weight[j] <= 0.0) continue;
      rows[hat.segment[j]].push_back(i);
      weight[hat.segment[j]].push_back(hat.weight[j]);
      other[hat.segment[j]].push_back(hat.segment[1 - j]);
    }
  }
  ExpFitOptions segment_options = options;
  segment_options.outlier_sigmas = 0.0;  // the isotropic fit has already rejected outliers
  // log c of every segment, for the neighbours' offsets (renewed when a segment is refitted).
  std::vector<std::vector<double>> log_c(num_segments);
  for (int l = 0; l < num_segments; ++l) log_c[l] = segments[l].LogCoefficients();
  for (int sweep = 0; sweep < options.segment_sweeps; ++sweep) {
    for (int l = 0; l < num_segments; ++l) {
      FitReport& report = (*reports)[l];
      report.num_terms_requested = options.max_terms;
      if (rows[l].empty()) {
        report.converged = false;
        report.failure = FitFailure::kNoSamplesInDirection;
        report.num_terms = 0;
        continue;
      }
      SolveData sub = Subset(data, rows[l]);
      sub.log_gain.resize(sub.size());
      sub.log_offset.resize(sub.size());
      for (int j = 0; j < sub.size(); ++j) {
        const double w = weight[l][j];
        sub.log_gain[j] = std::log(w);
        const int o = other[l][j];
        sub.log_offset[j] =
            w < 1.0 ? std::log1p(-w) + segments[o].LogEval(sub.r[j], log_c[o]) : -kInf;
      }
      // The segment's support in samples (hat weights times row weights): a term needs
      // kMinSupportPerTerm of it, or a segment seen by a stray sample or two at a field's
      // border is fitted to them (c = 1e17, d = 300 / mm was seen) instead of keeping its start.
      double support = 0.0;
      for (int j = 0; j < sub.size(); ++j) {
        const double row_weight =
            sub.sqrt_weight.size() > 0 ? sub.sqrt_weight[j] * sub.sqrt_weight[j] : 1.0;
        support += weight[l][j] * row_weight;
      }
      const int n = std::min({segments[l].num_terms(),
                              SupportedTerms(sub, options.max_terms),
                              static_cast<int>(support / kMinSupportPerTerm)});
      if (n < 1) {
        report.converged = false;
        report.failure = FitFailure::kTooFewSamples;
        continue;
      }
      Params p;
      if (n == segments[l].num_terms()) {
        p = ToParams(segments[l].c, segments[l].falloff_per_mm, {0.0});
      } else {
        p = PeelStart(sub.r, sub.target.col(0), n, {0.0});
      }
      int its = 0;
      // The peel target of a segment ignores the neighbour; it is only used after a failure.
      const SolveOutcome out =
          SolveWithReduction(sub, segment_options, sub.target.col(0), {0.0}, &p, &its);
      *iterations += its;
      report.iterations += its;
      if (out.converged) {
        segments[l] = ToProfile(p);
        log_c[l] = segments[l].LogCoefficients();
        report.converged = true;
        report.failure = FitFailure::kNone;
        report.num_terms = p.n;
        report.final_cost = out.cost;
        report.num_samples = sub.size();
      } else {
        report.converged = false;
        report.failure = out.failure;
        report.num_terms = segments[l].num_terms();
      }
    }
  }
  return segments;
}

// One anisotropic fit of a profile set (a channel, or all channels with a shared fall-off).
struct AnisotropicSet {
  std::vector<ExpProfile> segments;
  std::vector<double> log_scale;
  std::vector<FitReport> reports;
  int iterations = 0;
  // Samples rejected as outliers, samples used, and the Eq. 3 / Eq. 5 cost over those.
  int num_rejected = 0;
  int num_samples = 0;
  double cost = 0.0;
  // The outlier threshold (log error) of the last rejection.
  double threshold = 0.0;
};

// Per-sample log residual (RMS over channels) of an anisotropic set on all rows of data.
Eigen::ArrayXd AnisotropicResiduals(const SolveData& data,
                                    const std::vector<double>& theta,
                                    const AnisotropicSet& set) {
  const Eigen::ArrayXd log_m = AnisotropicLogModel(data, theta, set.segments);
  Eigen::ArrayXd e = Eigen::ArrayXd::Zero(data.size());
  if (Masked(data)) {  // RMS over the row's own channels
    for (int ch = 0; ch < data.channels(); ++ch)
      e += data.channel_weight.col(ch) * (log_m + set.log_scale[ch] - data.target.col(ch)).square();
    return (e / data.channel_weight.rowwise().sum().max(1e-300)).sqrt();
  }
  for (int ch = 0; ch < data.channels(); ++ch)
    e += (log_m + set.log_scale[ch] - data.target.col(ch)).square();
  return (e / data.channels()).sqrt();
}

// Half the sum over all samples of min(e^2, tau^2): a cost that outliers cannot dominate, so two
// fits that rejected different samples compare.
double TrimmedCost(const SolveData& data,
                   const std::vector<double>& theta,
                   const AnisotropicSet& set,
                   double tau) {
  return 0.5 * AnisotropicResiduals(data, theta, set).square().min(tau * tau).sum();
}

// Start profiles from an isotropic fit of each segment's wedge, with the wedges' outliers
// rejected; *rows receives the samples no wedge rejected. Wedges too small to fit keep `iso`.
std::vector<ExpProfile> WedgeStarts(const SolveData& data,
                                    const std::vector<double>& theta,
                                    const ExpProfile& iso,
                                    const ExpFitOptions& options,
                                    std::vector<int>* rows,
                                    int* iterations) {
  std::vector<ExpProfile> starts(options.num_segments, iso);
  std::vector<std::vector<int>> wedge(options.num_segments);
  for (int i = 0; i < data.size(); ++i) {
    const HatWeights hat = ComputeHatWeights(theta[i], options.num_segments);
    wedge[hat.weight[0] >= hat.weight[1] ? hat.segment[0] : hat.segment[1]].push_back(i);
  }
  std::vector<char> rejected(data.size(), 0);
  for (int l = 0; l < options.num_segments; ++l) {
    if (static_cast<double>(wedge[l].size()) < kMinSupportPerTerm) continue;  // keeps iso
    const SolveData wedge_data = Subset(data, wedge[l]);
    if (SupportedTerms(wedge_data, 1) < 1) continue;
    const CoreFit wedge_fit = FitCore(wedge_data, options);
    *iterations += wedge_fit.report.iterations;
    if (!wedge_fit.report.converged) continue;
    starts[l] = ToProfile(wedge_fit.params);
    std::vector<char> kept(wedge[l].size(), 0);
    for (int j : wedge_fit.inliers) kept[j] = 1;
    for (size_t j = 0; j < wedge[l].size(); ++j)
      if (!kept[j]) rejected[wedge[l][j]] = 1;
  }
  rows->clear();
  for (int i = 0; i < data.size(); ++i)
    if (!rejected[i]) rows->push_back(i);
  return starts;
}

// Eq. 3 (or Eq. 5 with several channels) by block coordinate descent from `starts` on the
// samples `rows`; then outliers against the anisotropic model are rejected from all samples and
// the segments swept again, until the rejection no longer changes (at most three rounds).
AnisotropicSet FitAnisotropicSet(const SolveData& data,
                                 const std::vector<double>& theta,
                                 std::vector<ExpProfile> starts,
                                 const std::vector<int>& rows,
                                 std::vector<double> log_scale,
                                 const ExpFitOptions& options) {
  AnisotropicSet set;
  const int channels = data.channels();
  std::vector<int> kept = rows;
  SolveData inliers = Subset(data, kept);
  std::vector<double> inlier_theta(kept.size());
  for (size_t j = 0; j < kept.size(); ++j) inlier_theta[j] = theta[kept[j]];
  SolveData column;
  column.objective = inliers.objective;
  column.r = inliers.r;
  column.target = CombinedTarget(inliers, log_scale);
  set.segments =
      FitSegments(column, inlier_theta, std::move(starts), options, &set.reports, &set.iterations);
  // Refinements below start next to the solution: one sweep each (the rejection rounds
  // measured as accurate as full sweeps and about a third cheaper, docs/fitters.md).
  ExpFitOptions one_sweep = options;
  one_sweep.segment_sweeps = 1;
  if (options.shared_falloff && channels > 1) {
    // Alternate the exact minimiser of the scales given the shapes (Eq. 5 is additive in the
    // log-scales) with a sweep of the shapes on the updated combined target.
    for (int pass = 0; pass < 2; ++pass) {
      const Eigen::ArrayXd log_m = AnisotropicLogModel(inliers, inlier_theta, set.segments);
      for (int ch = 1; ch < channels; ++ch) {
        if (!Masked(inliers)) {
          log_scale[ch] = (inliers.target.col(ch) - log_m).mean();
        } else if (inliers.channel_weight.col(ch).sum() > 0.0) {
          log_scale[ch] =
              (inliers.channel_weight.col(ch) * (inliers.target.col(ch) - log_m)).sum() /
              inliers.channel_weight.col(ch).sum();
        }
      }
      column.target = CombinedTarget(inliers, log_scale);
      set.segments =
          FitSegments(column, inlier_theta, set.segments, one_sweep, &set.reports, &set.iterations);
    }
  }
  set.log_scale = log_scale;
  if (options.outlier_sigmas > 0.0 && options.objective == FitObjective::kLog) {
    for (int round = 0; round < 3; ++round) {
      const Eigen::ArrayXd e = AnisotropicResiduals(data, theta, set);
      std::vector<double> all_e(e.data(), e.data() + e.size());
      set.threshold =
          std::max(options.outlier_sigmas * 1.4826 * Median(all_e), options.min_outlier_log_error);
      const std::vector<int> keep = KeptRows(e, {}, options);
      if (keep == kept) break;
      kept = keep;
      inliers = Subset(data, kept);
      inlier_theta.resize(kept.size());
      for (size_t j = 0; j < kept.size(); ++j) inlier_theta[j] = theta[kept[j]];
      column.r = inliers.r;
      column.target = CombinedTarget(inliers, log_scale);
      set.segments =
          FitSegments(column, inlier_theta, set.segments, one_sweep, &set.reports, &set.iterations);
    }
  }
  set.num_rejected = data.size() - static_cast<int>(kept.size());
  set.num_samples = inliers.size();
  set.cost =
      AnisotropicCost(inliers, AnisotropicLogModel(inliers, inlier_theta, set.segments), log_scale);
  return set;
}

}  // namespace

std::string_view ToString(FitSolver solver) {
  switch (solver) {
    case FitSolver::kTinySolver:
      return "TinySolver";
    case FitSolver::kCeresProblem:
      return "CeresProblem";
    case FitSolver::kVariableProjection:
      return "VariableProjection";
  }
  return "unknown";
}

std::ostream& operator<<(std::ostream& os, FitSolver solver) { return os << ToString(solver); }

std::string_view ToString(SampleBudget budget) {
  switch (budget) {
    case SampleBudget::kAll:
      return "all";
    case SampleBudget::kRadialBins:
      return "radial_bins";
    case SampleBudget::kSubsample:
      return "subsample";
  }
  return "unknown";
}

std::ostream& operator<<(std::ostream& os, SampleBudget budget) { return os << ToString(budget); }

bool ExpFitOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (max_terms < 1 || max_terms > kMaxTerms) return fail("max_terms must be in 1..4");
  if (num_segments < 1 || num_segments > 64) return fail("num_segments must be in 1..64");
  if (max_iterations < 1) return fail("max_iterations must be at least 1");
  if (stall_iterations < 1) return fail("stall_iterations must be at least 1");
  if (!(stall_tolerance >= 0.0)) return fail("stall_tolerance must be >= 0");
  if (!(function_tolerance >= 0.0)) return fail("function_tolerance must be >= 0");
  if (!(gradient_tolerance >= 0.0)) return fail("gradient_tolerance must be >= 0");
  if (!(parameter_tolerance >= 0.0)) return fail("parameter_tolerance must be >= 0");
  if (!(min_falloff_ratio >= 1.0)) return fail("min_falloff_ratio must be >= 1");
  if (!(min_decay >= 0.0)) return fail("min_decay must be >= 0");
  if (!(min_term_samples >= 0.0)) return fail("min_term_samples must be >= 0");
  if (!(min_term_fraction >= 0.0 && min_term_fraction < 1.0))
    return fail("min_term_fraction must be in [0, 1)");
  if (!(outlier_sigmas >= 0.0)) return fail("outlier_sigmas must be >= 0");
  if (!(min_outlier_log_error >= 0.0)) return fail("min_outlier_log_error must be >= 0");
  if (!(max_outlier_fraction >= 0.0 && max_outlier_fraction < 1.0))
    return fail("max_outlier_fraction must be in [0, 1)");
  if (segment_sweeps < 1) return fail("segment_sweeps must be at least 1");
  if (!(wedge_restart_fraction >= 0.0)) return fail("wedge_restart_fraction must be >= 0");
  if (radial_bins < 4 || radial_bins > 100000) return fail("radial_bins must be in 4..100000");
  if (max_samples < 8) return fail("max_samples must be at least 8");
  if (objective == FitObjective::kAbsolute && num_segments != 1)
    return fail("the absolute objective supports isotropic fits only");
  return true;
}

std::ostream& operator<<(std::ostream& os, const ExpFitOptions& o) {
  return os << "ExpFitOptions{max_terms=" << o.max_terms << ", num_segments=" << o.num_segments
            << ", shared_falloff=" << o.shared_falloff
            << ", objective=" << (o.objective == FitObjective::kLog ? "log" : "absolute")
            << ", solver=" << o.solver << ", max_iterations=" << o.max_iterations
            << ", sample_budget=" << o.sample_budget << "}";
}

ProfileFit FitProfile(const double* r_mm,
                      const double* value,
                      int n,
                      const ExpFitOptions& options,
                      const ExpProfile* start) {
  ProfileFit fit;
  std::string why;
  if (!options.Check(&why) || n < 0 || (n > 0 && (r_mm == nullptr || value == nullptr))) {
    fit.report = FailedReport(FitFailure::kInvalidOptions, options, 0);
    return fit;
  }
  std::vector<int> kept;
  int invalid = 0;
  const SolveData data = MakeSolveData(r_mm, value, n, 1, 1, options.objective, &kept, &invalid);
  if (data.size() == 0) {
    fit.report = FailedReport(
        n > 0 ? FitFailure::kNoValidSamples : FitFailure::kTooFewSamples, options, invalid);
    return fit;
  }
  if (start != nullptr && (!start->IsValid() || start->num_terms() > options.max_terms)) {
    fit.report = FailedReport(FitFailure::kInvalidOptions, options, invalid);
    return fit;
  }
  CoreFit core = FitCore(data, options, start);
  fit.report = core.report;
  fit.report.num_invalid = invalid;
  if (core.report.converged) fit.profile = ToProfile(core.params);
  return fit;
}

PointFit FitPointModel(const PointSamples& samples, const ExpFitOptions& options) {
  return FitPointModel(samples, options, nullptr);
}

PointFit FitPointModel(const PointSamples& samples,
                       const ExpFitOptions& options,
                       FitStart* start) {
  PointFit fit;
  const int channels = samples.num_channels;
  const int n = samples.size();
  std::string why;
  if (!options.Check(&why) ||
      (options.objective == FitObjective::kAbsolute && options.shared_falloff)) {
    fit.report = FailedReport(FitFailure::kInvalidOptions, options, 0);
    return fit;
  }
  if (channels < 1 || channels > 3 || samples.value.size() != size_t(n) * channels ||
      (!samples.theta.empty() && samples.theta.size() != size_t(n)) ||
      (options.num_segments > 1 && samples.theta.size() != size_t(n))) {
    fit.report = FailedReport(FitFailure::kMalformedSamples, options, 0);
    return fit;
  }
  fit.model.num_segments = options.num_segments;
  fit.model.num_channels = channels;
  fit.model.shared_falloff = options.shared_falloff;
  fit.model.channel_scale.assign(channels, 1.0);

  // Profile sets: one (shared fall-off, all channels) or one per channel. Every channel has its
  // own samples (PointSamples): a per-channel set fits the samples valid in its channel, a shared
  // set every sample valid in some channel, each channel's residuals over its own samples.
  const int sets = options.shared_falloff ? 1 : channels;
  std::vector<SolveData> set_data(sets);
  std::vector<std::vector<double>> set_theta(sets);
  int invalid = 0;
  for (int set = 0; set < sets; ++set) {
    std::vector<int> kept;
    int set_invalid = 0;
    set_data[set] =
        MakeSolveData(samples.r_mm.data(),
                      samples.value.data() + (options.shared_falloff ? 0 : set),
                      n,
                      channels,
                      options.shared_falloff ? channels : 1,
                      options.objective,
                      &kept,
                      &set_invalid,
                      /*any_channel=*/!(options.shared_falloff && options.shared_every_channel));
    if (set_data[set].size() == 0) {
      fit.report = FailedReport(
          n > 0 ? FitFailure::kNoValidSamples : FitFailure::kTooFewSamples, options, set_invalid);
      return fit;
    }
    set_theta[set].assign(set_data[set].size(), 0.0);
    if (!samples.theta.empty())
      for (size_t j = 0; j < kept.size(); ++j) set_theta[set][j] = samples.theta[kept[j]];
  }
  // The point's report counts the samples not valid in every channel.
  const bool log_objective = options.objective == FitObjective::kLog;
  for (int i = 0; i < n; ++i) {
    bool ok = std::isfinite(samples.r_mm[i]) && samples.r_mm[i] >= 0.0;
    for (int ch = 0; ch < channels && ok; ++ch)
      ok = ValidValue(samples.value[static_cast<size_t>(i) * channels + ch], log_objective);
    invalid += ok ? 0 : 1;
  }

  fit.report.converged = true;
  fit.report.num_terms_requested = options.max_terms;
  fit.report.num_invalid = invalid;
  fit.model.profiles.resize(static_cast<size_t>(sets) * options.num_segments);
  fit.segment_reports.resize(fit.model.profiles.size());
  const bool reuse = start != nullptr && start->shared_falloff == options.shared_falloff &&
                     static_cast<int>(start->sets.size()) == sets;
  if (start != nullptr && !reuse) {
    start->sets.clear();
    start->shared_falloff = options.shared_falloff;
  }
  for (int set = 0; set < sets; ++set) {
    const SolveData& data = set_data[set];
    const std::vector<double>& theta = set_theta[set];
    // An anisotropic fit starts from the isotropic one and its inliers; since to an isotropic
    // model the anisotropy itself can look like outliers, the final rejection below is made
    // again from all samples against the anisotropic model.
    FitStart::Set iso_set;
    if (reuse) {
      iso_set = start->sets[set];
    } else {
      const CoreFit core = FitCore(data, options);
      iso_set = {ToProfile(core.params), core.log_scale, core.inliers, core.report, {}, {}};
      if (start != nullptr) start->sets.push_back(iso_set);
      fit.report.iterations += core.report.iterations;
    }
    const FitStart::Set& core = iso_set;
    if (options.num_segments == 1) fit.report.num_outliers += core.report.num_outliers;
    fit.report.num_samples = core.report.num_samples;
    if (!core.report.converged) {
      fit.report.converged = false;
      fit.report.failure = core.report.failure;
      fit.report.num_terms = 0;
      fit.model.profiles.clear();
      fit.segment_reports.assign(sets * options.num_segments, core.report);
      return fit;
    }
    if (options.shared_falloff)
      for (int ch = 0; ch < channels; ++ch)
        fit.model.channel_scale[ch] = std::exp(core.log_scale[ch]);
    const ExpProfile& iso = core.profile;
    fit.report.num_terms = std::max(fit.report.num_terms, iso.num_terms());
    if (options.num_segments == 1) {
      fit.model.profiles[set] = iso;
      fit.segment_reports[set] = core.report;
      fit.report.final_cost += core.report.final_cost;
      continue;
    }
    // Anisotropic: every segment starts from the isotropic fit, on its inliers, or, when this
    // set has an anisotropic fit of fewer segments already (seg8 before seg12), from the
    // coarse segment nearest its direction (docs/fitters.md: as accurate, ~1 s less on a
    // 32 x 32 sweep). To an isotropic model a strong anisotropy (an order of magnitude between
    // directions) can look like outliers and hide real ones; so when the anisotropic model
    // still rejects more than wedge_restart_fraction of the samples, the fit is repeated with
    // each segment started from an isotropic fit of its own wedge (the samples nearest its
    // centre, its outliers rejected), and the fit with the lower trimmed cost wins.
    const std::vector<ExpProfile> iso_starts(options.num_segments, iso);
    std::vector<ExpProfile> segment_starts = iso_starts;
    const std::vector<ExpProfile>& coarse = iso_set.segments;
    const int num_coarse = static_cast<int>(coarse.size());
    const bool refine = num_coarse > 1 && num_coarse < options.num_segments;
    if (refine) {
      for (int l = 0; l < options.num_segments; ++l) {
        const long nearest = std::lround(static_cast<double>(l) * num_coarse / options.num_segments);
        segment_starts[l] = coarse[nearest % num_coarse];
      }
    }
    AnisotropicSet best = FitAnisotropicSet(
        data, theta, std::move(segment_starts), core.inliers, core.log_scale, options);
    if (refine) {
      // A coarse segment's fast near-field term (fitted to the one or two samples nearest the
      // spot in its direction) can start a neighbouring direction where it does not fit, and
      // block coordinate descent does not always leave it (logE 5-10 in one channel at 4 of
      // 1,024 points of graph/fit_pipeline_benchmark's sweep). A finer fit that explains the
      // samples worse than the coarse model is fitted again from the isotropic start, and the
      // better of the two kept.
      AnisotropicSet coarse_set;
      coarse_set.segments = coarse;
      coarse_set.log_scale = iso_set.segment_log_scale;
      const double tau = best.threshold > 0.0 ? best.threshold : kInf;
      const double fine_cost = TrimmedCost(data, theta, best, tau);
      if (fine_cost > TrimmedCost(data, theta, coarse_set, tau)) {
        AnisotropicSet fresh =
            FitAnisotropicSet(data, theta, iso_starts, core.inliers, core.log_scale, options);
        if (TrimmedCost(data, theta, fresh, tau) < fine_cost) {
          fresh.iterations += best.iterations;
          best = std::move(fresh);
        } else {
          best.iterations += fresh.iterations;
        }
      }
    }
    if (best.num_rejected > options.wedge_restart_fraction * data.size()) {
      // Wedge starts are each segment's own fit already: one sweep from them (measured: the
      // same logE on the benchmark and tests/fit_pipeline as three, 28 % less seg8 time).
      ExpFitOptions restart = options;
      restart.segment_sweeps = 1;
      std::vector<int> wedge_rows;
      std::vector<ExpProfile> wedge_starts =
          WedgeStarts(data, theta, iso, options, &wedge_rows, &fit.report.iterations);
      AnisotropicSet other =
          FitAnisotropicSet(data, theta, wedge_starts, wedge_rows, core.log_scale, restart);
      const double tau = best.threshold;
      if (TrimmedCost(data, theta, other, tau) < TrimmedCost(data, theta, best, tau)) {
        other.iterations += best.iterations;
        best = std::move(other);
      } else {
        best.iterations += other.iterations;
      }
    }
    if (options.shared_falloff)
      for (int ch = 0; ch < channels; ++ch)
        fit.model.channel_scale[ch] = std::exp(best.log_scale[ch]);
    if (start != nullptr && static_cast<int>(best.segments.size()) > num_coarse) {
      start->sets[set].segments = best.segments;
      start->sets[set].segment_log_scale = best.log_scale;
    }
    fit.report.num_outliers += best.num_rejected;
    fit.report.num_samples = best.num_samples;
    fit.report.iterations += best.iterations;
    fit.report.final_cost += best.cost;
    for (int l = 0; l < options.num_segments; ++l) {
      fit.model.profiles[set * options.num_segments + l] = best.segments[l];
      fit.segment_reports[set * options.num_segments + l] = best.reports[l];
    }
  }
  return fit;
}

}  // namespace lucent
