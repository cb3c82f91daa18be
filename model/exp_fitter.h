#pragma once

// Levenberg-Marquardt fits of the exponential model (Eqs. 1, 3, 4, 5) to the samples of one lit
// point.
//
//   Eq. 4  O = sum_i [ log( Rd(r_i) / s_i ) ]^2        (log objective: uniform relative error)
//
// Parametrisation. A profile with n terms is solved in x = (a_1..a_n, u_1..u_n) with
//   c_k = exp(a_k),   d_n = exp(u_n),   d_k = d_{k+1} + exp(u_k)   (k < n),
// so every fall-off stays positive (Rd -> 0 as r -> infinity, as the paper requires of Eq. 1)
// and the terms stay ordered d_1 > d_2 > ... > d_n whatever step the solver takes. log Rd is evaluated as a
// log-sum-exp, so fall-offs of 50/mm at 20 mm neither underflow nor lose the gradient. The
// Jacobian is analytic: with q_ik = c_k e^{-d_k r_i} / Rd(r_i),
//   d log Rd / d a_k = q_ik,   d log Rd / d u_j = -r_i e^{u_j} sum_{k <= j} q_ik.
// Eq. 5 adds per-channel log-scales sigma_ch (sigma of the first channel is 0), which enter the
// log residual additively.
//
// Solver: ceres::TinySolver with that Jacobian (docs/fitters.md has the measurements behind the
// choice). Start: exponentials peeled off the log-profile from the tail inwards. Order: a term
// whose fall-off merges with its neighbour or that contributes nothing at any sample is removed
// and the fit repeated with n - 1 (the paper's reduction of n). Outliers (hot pixels) beyond
// a robust threshold are rejected once and the fit repeated.
//
// Anisotropic fits (Eq. 3, L segments) start every segment from the isotropic fit, then sweep
// the segments (block coordinate descent): segment l is refitted on the samples in its hat
// support with the neighbouring segment's contribution held fixed, so each sweep lowers the
// exact Eq. 3 objective.

#include "model/exp_profile.h"
#include "model/fit_report.h"

#include <ostream>
#include <string>
#include <string_view>
#include <vector>

namespace lucent {

// Which residual the solver minimises.
enum class FitObjective {
  kLog,       // Eq. 4: log(model / sample).
  kAbsolute,  // model - sample: plain least squares (the NIST StRD problems are posed so).
};

// The back-end that minimises the objective of one solve (docs/fitters.md compares them).
enum class FitSolver {
  kTinySolver,          // ceres::TinySolver with the analytic Jacobian.
  kCeresProblem,        // ceres::Problem + Solver (dense QR, LM) with the same cost.
  kVariableProjection,  // c_k projected out (linear given d), LM on the fall-offs, then a
                        // TinySolver polish on the full objective.
};

std::string_view ToString(FitSolver solver);
std::ostream& operator<<(std::ostream& os, FitSolver solver);

// How many rows a solve of the log objective sees (docs/fitters.md has the measurements).
// Samples at exactly the same distance always merge into one weighted row (exact for an
// isotropic model); the budget decides what happens beyond that.
enum class SampleBudget {
  kAll,         // every sample is a row.
  kRadialBins,  // samples averaged in bins of sqrt(r) (isotropic solves: radial_bins bins;
                // anisotropic: 2 L direction wedges of radial_bins / 4 bins, at least 8), one
                // row per non-empty bin weighted by its count. Outliers are still judged, and
                // errors reported, on the individual samples.
  kSubsample,   // at most max_samples rows: evenly spaced in distance order (isotropic), a
                // fixed pseudo-random subset (anisotropic).
};

std::string_view ToString(SampleBudget budget);
std::ostream& operator<<(std::ostream& os, SampleBudget budget);

// Options of every exponential fit; the keys of configs/fit/*.yaml mirror these fields.
struct ExpFitOptions {
  // Most exponential terms n per profile (1..4).
  int max_terms = 3;
  // Direction segments L (1 = isotropic, Eq. 1; more = Eq. 3).
  int num_segments = 1;
  // Eq. 5: one set of fall-offs for all channels with per-channel scale factors.
  bool shared_falloff = false;
  // Which samples a shared fall-off (Eq. 5) fits: those valid in some channel, each channel's
  // residuals over its own samples (false), or only those valid in every channel (true, the
  // rule before issue 13; docs/fitters.md compares them).
  bool shared_every_channel = false;
  // The residual the solver minimises.
  FitObjective objective = FitObjective::kLog;
  // The solver back-end.
  FitSolver solver = FitSolver::kTinySolver;
  // Levenberg-Marquardt iterations allowed per solve.
  int max_iterations = 100;
  // Stop when a step changes the cost by less than this fraction of the starting cost.
  double function_tolerance = 1e-10;
  // Stop when the largest gradient component falls below this.
  double gradient_tolerance = 1e-12;
  // Stop when a step is shorter than this fraction of |x|.
  double parameter_tolerance = 1e-10;
  // The solver runs in chunks of this many iterations; a chunk that lowers the cost by less
  // than stall_tolerance (relative) ends the solve as converged (a flat valley, not a failure).
  int stall_iterations = 10;
  double stall_tolerance = 1e-3;
  // Gauss-Newton steps solved by QR after the solver stops: TinySolver's normal equations limit
  // the last digits of ill-conditioned problems (the NIST Lanczos data); 0 skips them.
  int polish_iterations = 0;
  // Adjacent fall-offs closer than this ratio (d_k / d_{k+1}) are merged into one term.
  double min_falloff_ratio = 1.05;
  // A slowest term whose d_n * max(r) stays below this hardly decays: it is dropped (Rd -> 0).
  double min_decay = 0.05;
  // A term carrying less than this fraction of Rd at every sample is dropped.
  double min_term_fraction = 1e-3;
  // A term must carry at least 20 % of Rd at this many samples, or it is dropped.
  double min_term_samples = 3.0;
  // Residuals beyond this many robust standard deviations are outliers (0 disables rejection).
  double outlier_sigmas = 5.0;
  // ... and only when they also exceed this absolute log error (ln 1.25).
  double min_outlier_log_error = 0.223;
  // At most this fraction of the samples may be rejected as outliers.
  double max_outlier_fraction = 0.2;
  // Block coordinate sweeps over the segments of an anisotropic fit.
  int segment_sweeps = 3;
  // An anisotropic fit that still rejects more than this fraction of the samples is repeated
  // from isotropic fits of each segment's own wedge (masking: to an isotropic start a strong
  // anisotropy can look like outliers and hide real ones), and the better fit is kept. 0: after
  // any rejection (docs/fitters.md: 0.02 halves seg8 fit time and costs up to 20 % in logE).
  double wedge_restart_fraction = 0.0;
  // The rows each solve of the log objective sees (the absolute objective uses every sample).
  // (kAll here, so the fitter alone is exact; the pipeline's FitStageOptions picks its own.)
  SampleBudget sample_budget = SampleBudget::kAll;
  int radial_bins = 64;
  int max_samples = 512;

  // True when every field is in range; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const ExpFitOptions& options);

// Most channels a sample holds (R, G, B).
inline constexpr int kMaxSampleChannels = 3;

// The samples of one lit point xi: distances, directions and measured values. Each channel has
// its own samples: a value that is not finite or not positive (the binning stores NaN) is not a
// sample of its channel, and the sample still counts for the others (issue 13: no channel loses
// its tail because another is darker).
struct PointSamples {
  // Distance |xo - xi| per sample in mm.
  std::vector<double> r_mm;
  // Direction of (xo - xi) per sample in [0, 2 pi); may be empty for isotropic fits.
  std::vector<double> theta;
  // Measured values, sample-major: value[i * num_channels + ch]; NaN where sample i is not a
  // sample of channel ch.
  std::vector<double> value;
  // Channels per sample (1..3).
  int num_channels = 1;

  int size() const { return static_cast<int>(r_mm.size()); }
};

// The fit of one profile (one channel, or one shared set of channels for Eq. 5).
struct ProfileFit {
  // The fitted profile; empty (no terms) when the fit failed.
  ExpProfile profile;
  // Per-channel scale factors of Eq. 5 (first is 1); size 1 for a single channel.
  std::vector<double> channel_scale{1.0};
  // How the fit went.
  FitReport report;
};

// Fits Eq. 1 to one channel of samples: r_mm[i], value[i], i < n. With `start` the solver
// begins there instead of at the peeled start (the NIST problems prescribe their starts).
ProfileFit FitProfile(const double* r_mm,
                      const double* value,
                      int n,
                      const ExpFitOptions& options,
                      const ExpProfile* start = nullptr);

// The fit of a whole lit point: every channel and direction segment.
struct PointFit {
  // The model, complete whenever report.converged (failed segments fall back to the
  // isotropic profile and say so in segment_reports).
  PointModel model;
  // The outcome for the point as a whole (iterations summed over every solve).
  FitReport report;
  // One report per profile, indexed as PointModel::profiles.
  std::vector<FitReport> segment_reports;
};

// The fits inside FitPointModel calls on the same samples, one entry per profile set (each
// channel, or one for a shared fall-off), kept so that the fits of other direction counts start
// from them instead of fitting them again: an 8-segment fit starts from the isotropic one, so
// iso_channel and seg8_channel share it, and a 12-segment fit from the 8-segment one
// (nodes/fit_variants fits the variants in the order of their segment counts).
struct FitStart {
  // One profile set's isotropic fit and its finest anisotropic fit so far.
  struct Set {
    ExpProfile profile;
    // Per-channel log-scales (first 0; one entry per channel of a shared fall-off).
    std::vector<double> log_scale;
    // The valid samples (in order) that its final solve used.
    std::vector<int> inliers;
    FitReport report;
    // The anisotropic fit of the set with the most segments so far (empty: none yet), and its
    // per-channel log-scales.
    std::vector<ExpProfile> segments;
    std::vector<double> segment_log_scale;
  };
  std::vector<Set> sets;
  // Whether the sets were fitted with a shared fall-off (they start only such fits).
  bool shared_falloff = false;
};

// Fits Eq. 1, 3 or 5 (as the options say) to the samples of one lit point.
PointFit FitPointModel(const PointSamples& samples, const ExpFitOptions& options);

// The same; `start` carries the fits between calls on the same samples whose options differ
// in num_segments alone: when it holds sets of this shared_falloff, their isotropic fits are used
// (bit-identical to fitting them again; their iterations are not counted again), and an
// anisotropic fit with more segments than the finest one held starts from that one's segments
// (each segment from the coarse segment nearest its direction); when
// empty, it receives this call's.
PointFit FitPointModel(const PointSamples& samples,
                       const ExpFitOptions& options,
                       FitStart* start);

}  // namespace lucent
