#pragma once

// The error metric of SPEC.md section 4 (Fuchs et al., MPI-I-2005-4-006, Eqs. 7 and 8).
//
//   Eq. 7  E(xi -> xo) = rho(xo) Rd(xi -> xo) / s(xi, xo)                 (1 is perfect)
//   Eq. 8  logE(xi)    = sqrt( (1/|X|) sum_{xo in X} (ln E(xi -> xo))^2 )
//   Table  mean over all lit points xi of logE(xi)
//   Held-out: sqrt( mean over P of (ln(predicted / true))^2 ),
//          P = { pixels : 3 noise_floor <= true < saturation, |centre - spot| >= 1.5 px }
//
// X is the set of valid samples of xi: the pipeline selects them (above the noise threshold,
// below saturation, outside the lit pixel) before they reach ComputeLogError, which only skips
// (and counts) pairs that are non-positive or non-finite, where ln E does not exist.
//
// Held-out pixels with a valid truth but a prediction that is <= 0 or not finite are not
// dropped (that would flatter a model that predicts nothing): each enters the RMS with the log
// error kBadPredictionLogError = ln 10^4, the whole dynamic range of the paper's samples, and is
// counted in num_bad_prediction. Pixels whose truth is not finite or <= 0 are never scored.
//
// Worked example: a model that is 4 % too bright everywhere has E = 1.04 at every sample, so
// logE = ln 1.04 = 0.0392 (the paper's Table 1 reads 0.0397 for marble: ~4 % typical deviation).

#include "model/exp_fitter.h"
#include "model/exp_profile.h"

#include <cstdint>
#include <limits>
#include <ostream>
#include <string>
#include <vector>

namespace lucent {

// Eq. 7: the pointwise error E of a prediction rho Rd against a measurement s.
inline double PointwiseError(double predicted, double measured) { return predicted / measured; }

// Eq. 8 for one lit point and one channel.
struct LogError {
  // sqrt(mean (ln E)^2) over the valid pairs; NaN when there are none.
  double log_error = std::numeric_limits<double>::quiet_NaN();
  // Pairs that entered the mean.
  int num_valid = 0;
  // Pairs skipped because a value was <= 0 or not finite.
  int num_skipped = 0;
};

std::ostream& operator<<(std::ostream& os, const LogError& error);

// Eq. 8 over plain arrays: predicted[i] = rho(xo_i) Rd(xi -> xo_i) and measured[i] = s(xi, xo_i)
// for i < n.
LogError ComputeLogError(const double* predicted, const double* measured, int n);

// Eq. 8 per channel for the model of one lit point and its samples; rho, when given, holds
// rho(xo) per sample and channel in the layout of samples.value (nullptr means rho = 1). Throws
// std::invalid_argument when the model and the samples disagree in channels or sizes.
std::vector<LogError> ComputeLogError(const PointModel& model,
                                      const PointSamples& samples,
                                      const double* rho = nullptr);

// The mean of logE(xi) over lit points (the paper's Table 1), with its range.
class LogErrorSummary {
 public:
  // Adds logE of one lit point; NaN (a point without valid samples) is ignored and counted.
  void Add(double log_error);
  // Adds the points of another summary (partial summaries from other threads).
  void Merge(const LogErrorSummary& other);

  // Mean logE over the points added; NaN when none.
  double mean() const;
  // Smallest and largest logE added; NaN when none.
  double min() const { return count_ ? min_ : std::numeric_limits<double>::quiet_NaN(); }
  double max() const { return count_ ? max_ : std::numeric_limits<double>::quiet_NaN(); }
  // Points in the mean.
  int64_t count() const { return count_; }
  // NaN inputs that were ignored.
  int64_t num_nan() const { return num_nan_; }

 private:
  double sum_ = 0.0;
  double min_ = std::numeric_limits<double>::infinity();
  double max_ = -std::numeric_limits<double>::infinity();
  int64_t count_ = 0;
  int64_t num_nan_ = 0;
};

std::ostream& operator<<(std::ostream& os, const LogErrorSummary& summary);

// SPEC.md section 4: true values below this many noise floors are not scored.
inline constexpr double kHeldOutNoiseFloorFactor = 3.0;
// SPEC.md section 4: pixels whose centre is closer than this to the spot are not scored.
inline constexpr double kHeldOutMinSpotDistancePx = 1.5;
// The log error a scored pixel gets when its prediction is <= 0 or not finite: ln 10^4.
inline constexpr double kBadPredictionLogError = 9.210340371976184;

// The frame units of a held-out comparison.
struct HeldOutOptions {
  // Camera noise floor in frame units; true values below 3 noise floors are not scored.
  double noise_floor = 0.0;
  // True values at or above this are unusable (infinity: no saturation).
  double saturation = std::numeric_limits<double>::infinity();

  // True when noise_floor is finite and >= 0 and saturation > 3 noise_floor; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const HeldOutOptions& options);

// The held-out error of one channel (or of all channels pooled) and where its pixels went.
struct HeldOutChannelError {
  // RMS of ln(predicted / true) over the scored pixels; NaN when none was scored.
  double log_rms = std::numeric_limits<double>::quiet_NaN();
  // Pixels in the RMS, bad predictions included.
  int64_t num_scored = 0;
  // Scored pixels whose prediction was <= 0 or not finite (they enter as kBadPredictionLogError).
  int64_t num_bad_prediction = 0;
  // Pixels not scored: centre closer than 1.5 px to the spot.
  int64_t num_near_spot = 0;
  // ... true value not finite or <= 0.
  int64_t num_invalid_truth = 0;
  // ... true value below 3 noise floors.
  int64_t num_below_floor = 0;
  // ... true value at or above saturation.
  int64_t num_saturated = 0;
};

std::ostream& operator<<(std::ostream& os, const HeldOutChannelError& error);

// The held-out error of one predicted frame against its true frame.
struct HeldOutError {
  // One entry per channel.
  std::vector<HeldOutChannelError> channel;
  // Every (pixel, channel) pair pooled into one RMS; counts summed over channels.
  HeldOutChannelError overall;
};

std::ostream& operator<<(std::ostream& os, const HeldOutError& error);

// Held-out error of SPEC.md section 4 for frames of width x height x num_channels values,
// row-major and channel-interleaved (index (r * width + c) * num_channels + ch), and a spot at
// (spot_x_px, spot_y_px) in the pixel units of SPEC.md section 1 (pixel centres at c + 0.5,
// r + 0.5). Throws std::invalid_argument on bad sizes, a non-finite spot or options that fail
// Check().
HeldOutError ComputeHeldOutError(const float* predicted,
                                 const float* truth,
                                 int width,
                                 int height,
                                 int num_channels,
                                 double spot_x_px,
                                 double spot_y_px,
                                 const HeldOutOptions& options);
// The same for points that are not a pixel grid (a mesh's vertex frames, nodes/mesh_render.h):
// near_spot.size() points of num_channels values each, and the points near_spot marks are not
// scored (counted as near the spot) instead of those within 1.5 px of a spot.
HeldOutError ComputeHeldOutError(const float* predicted,
                                 const float* truth,
                                 const std::vector<bool>& near_spot,
                                 int num_channels,
                                 const HeldOutOptions& options);
// As above for frames of doubles.
HeldOutError ComputeHeldOutError(const double* predicted,
                                 const double* truth,
                                 int width,
                                 int height,
                                 int num_channels,
                                 double spot_x_px,
                                 double spot_y_px,
                                 const HeldOutOptions& options);

}  // namespace lucent
