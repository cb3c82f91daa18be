#pragma once

// The spatially varying dipole baseline: per lit point xi, one homogeneous dipole (dipole.h)
// fitted to the samples s_i = s(xi, xo_i) of one channel at distances r_i = |xo_i - xi|.
//
//   Eq. 4 with the dipole:  O = sum_i [ log( e^k Rd(r_i; sigma_a, sigma_s') / s_i ) ]^2
//
// The measured units are arbitrary, so the overall scale e^k is a free parameter; only the shape
// of the profile determines sigma_a and sigma_s' (sigma_tr from the fall-off far from the source,
// sigma_t' from the near field within a few z_v of it, so samples there are essential). eta is
// held fixed. Parameters x = (log sigma_a, log sigma_s', k) keep both coefficients positive; the
// residuals are evaluated as log Rd directly (dipole.h), so no sample underflows.
//
// Solver: ceres::TinySolver on ceres::TinySolverAutoDiffFunction (Jets through the templated
// dipoles). Start: for each node of a log-spaced grid of absorption ratios sigma_a / sigma_t',
// the best sigma_t' (log-spaced scan, then golden-section search), each candidate scored on a
// subsample with its optimal k (the mean log residual) in closed form; LM starts at the best.
//
// Failures are reports, never exceptions or NaN: invalid options (kInvalidOptions), arrays of
// different sizes (kMalformedSamples), samples with r outside [0, 1e6] mm (NaN included) or
// non-finite or non-positive values (skipped, counted in num_invalid; kNoValidSamples when none
// remain), fewer than 3 valid samples or fewer than 3 distinct distances (kTooFewSamples), all
// samples at one distance (kSingleDistance), the iteration limit (kNotConverged, the last finite
// iterate is returned) and non-finite solver output (kNumerical).
//
// Worked example: the noise-free Jensen profile of marble's green channel (sigma_s' = 2.62,
// sigma_a = 0.0041 per mm, eta = 1.3) at 100 log-spaced distances in [0.05, 10] mm, scaled by
// 7.5, is fitted back to sigma_s' = 2.62, sigma_a = 0.0041 and k = log 7.5 (relative errors
// below 1e-8) in 4 Levenberg-Marquardt iterations.

#include "model/dipole.h"
#include "model/fit_report.h"

#include <ostream>
#include <span>
#include <string>
#include <string_view>

namespace lucent {

// Which dipole the fitter uses as its model.
enum class DipoleModel {
  kJensen,  // Jensen et al. 2001, (J1) of dipole.h: the paper's baseline.
  kBetter,  // d'Eon 2012, (B7) of dipole.h.
};

std::string_view ToString(DipoleModel model);
std::ostream& operator<<(std::ostream& os, DipoleModel model);

// Options of the per-point dipole fit.
struct DipoleFitOptions {
  // The dipole that is fitted.
  DipoleModel model = DipoleModel::kJensen;
  // Relative index of refraction eta, held fixed (1 <= eta <= 2.5, the range of dipole.h).
  double eta = 1.3;
  // Levenberg-Marquardt iterations allowed.
  int max_iterations = 200;
  // Stop when a step changes the cost (half the sum of squared log residuals) by less than this;
  // TinySolver compares the absolute change, not a relative one.
  double function_tolerance = 1e-14;
  // Stop when the largest (Jacobi-scaled) gradient component falls below this.
  double gradient_tolerance = 1e-14;
  // Stop when a step is shorter than this fraction of |x|.
  double parameter_tolerance = 1e-10;
  // Nodes per axis of the start grid (1 = only the geometric mid-point of each range).
  int init_grid_size = 9;
  // Smallest sigma_t' = sigma_a + sigma_s' of the start grid, in 1/mm.
  double init_min_sigma_t_prime_per_mm = 0.01;
  // Largest sigma_t' of the start grid, in 1/mm.
  double init_max_sigma_t_prime_per_mm = 100.0;
  // Smallest absorption ratio sigma_a / sigma_t' = 1 - alpha' of the start grid.
  double init_min_absorption_ratio = 1e-5;
  // Largest absorption ratio of the start grid (< 1).
  double init_max_absorption_ratio = 0.9;
  // Golden-section steps refining sigma_t' around its best grid node, per absorption ratio.
  int init_line_search_steps = 12;
  // The start grid is scored on at most this many samples, evenly strided over the valid ones.
  int init_max_samples = 64;
  // The solve sees the samples averaged in this many bins of sqrt(r), weighted by their counts
  // (the exponential fitter's radial sample budget); 0 = every sample (the default here; the
  // pipeline's FitStageOptions picks its own).
  int radial_bins = 0;

  // True when every field is in range; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const DipoleFitOptions& options);

// The dipole fitted to one channel of one lit point.
struct DipoleFit {
  // The fitted medium: sigma_s = the fitted sigma_s' (g = 0), sigma_a, and the options' eta;
  // sigma_s = sigma_a = 0 when the fit failed before solving.
  Medium medium{0.0, 0.0, 0.0, 1.3};
  // The dipole that was fitted.
  DipoleModel model = DipoleModel::kJensen;
  // The free log-scale k: samples ~ exp(k) Rd(r).
  double log_scale = 0.0;
  // How the fit went; num_terms is 1 when converged, otherwise 0 (num_terms_requested is 1).
  FitReport report;

  // The model value exp(k) Rd(r) at r_mm, in the units of the samples.
  double Eval(double r_mm) const;
  // Eval at r_mm[0..n) into rd (the same values to rounding: vectorised, the dipole's constants
  // computed once).
  void Eval(const double* r_mm, int n, double* rd) const;
};

std::ostream& operator<<(std::ostream& os, const DipoleFit& fit);

// Fits the dipole to one channel of samples: r_mm[i], value[i], i < n.
DipoleFit FitDipole(const double* r_mm,
                    const double* value,
                    int n,
                    const DipoleFitOptions& options);

// The same for two arrays; arrays of different sizes are a kMalformedSamples failure.
DipoleFit FitDipole(std::span<const double> r_mm,
                    std::span<const double> value,
                    const DipoleFitOptions& options);

}  // namespace lucent
