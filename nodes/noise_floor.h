#pragma once

// Noise-floor estimation (issue 4): the camera's noise floor, for manifests without
// `noise_floor` (SPEC.md §2), from pixels far from the laser spot.
//
// The estimator is robust to the glow and to a dark offset: per channel it takes the fourth
// differences e = I(x-2) - 4 I(x-1) + 6 I(x) - 4 I(x+1) + I(x+2), along rows and along columns,
// of pixels whose stencil lies at least min_distance_px from the spot (white noise of sigma
// gives var(e) = 70 sigma^2; a dark offset and any cubic trend give e = 0, so the slowly
// curving far glow adds little), and returns
//
//   sigma = 1.4826 * median_i |e_i - median(e)| / sqrt(70)            (MAD, Gaussian-consistent)
//
// so hot pixels and the odd remaining spot pixel do not move it. The noise floor is the largest
// per-channel sigma. Frames are pooled: up to max_samples_per_frame residuals per frame and
// channel (a regular subsample), from at most max_frames frames, so memory is bounded.
//
// A second difference (var 6 sigma^2) was 22 % high on a 24 x 24 marble frame whose glow is 100x
// the noise 8 px from the spot; the fourth difference along rows and columns is 2.5 % off. Where
// the glow's curvature over a few pixels exceeds the noise everywhere outside min_distance_px,
// the estimate comes out high, and the threshold built from it errs towards dropping samples,
// not towards keeping noise.
//
// Worked example: pure N(0, 0.01^2) noise in one 64 x 64 frame gives 0.0100 per channel with a
// spread of about 2 % (measured over 300 seeds).

#include "storage/frame.h"

#include <cstdint>
#include <limits>
#include <ostream>
#include <string>
#include <utility>
#include <vector>

namespace lucent {

// Options of the noise-floor estimate.
struct NoiseFloorOptions {
  // Stencils closer than this to the spot (pixels) are left out: the glow curves there.
  double min_distance_px = 12.0;
  // Residuals kept per frame and channel (a regular subsample of the eligible ones).
  int max_samples_per_frame = 8192;
  // Frames after this many are ignored (they would not change the estimate, only the memory).
  int max_frames = 64;
  // Values at or above this are left out (with their stencils); infinity = never.
  double saturation = std::numeric_limits<double>::infinity();

  // True when every field is in range; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const NoiseFloorOptions& options);

// The estimated noise floor.
struct NoiseFloorEstimate {
  // The noise floor in frame units: the largest per-channel sigma.
  double noise_floor = 0.0;
  // Robust noise sigma per channel, frame units.
  std::vector<double> sigma_per_channel;
  // Residuals used per channel.
  int64_t num_samples = 0;
  // Frames that contributed, and frames ignored past max_frames.
  int num_frames = 0;
  int num_frames_ignored = 0;
};

std::ostream& operator<<(std::ostream& os, const NoiseFloorEstimate& estimate);

// Pools frames one at a time (the pipeline streams them) and estimates at the end.
class NoiseFloorEstimator {
 public:
  // Throws ConfigError when the options fail Check().
  explicit NoiseFloorEstimator(const NoiseFloorOptions& options);

  // Adds the residuals of one frame whose spot is at (spot_x_px, spot_y_px); a NaN position
  // (no spot found) uses the whole frame. Throws DataError when the frame's channels differ from
  // the first frame's or its pixel count does not match its size.
  void Add(const Frame& frame, double spot_x_px, double spot_y_px);

  // The estimate so far. Throws DataError("noise floor: ...") when no residual was gathered
  // (every frame too small or the spot covering it all).
  NoiseFloorEstimate Estimate() const;

 private:
  NoiseFloorOptions options_;
  int num_channels_ = 0;
  int num_frames_ = 0;
  int num_frames_ignored_ = 0;
  // Residuals per channel.
  std::vector<std::vector<float>> residuals_;
};

// The noise floor of one frame (spot at (spot_x_px, spot_y_px), NaN for none).
NoiseFloorEstimate EstimateNoiseFloor(const Frame& frame,
                                      double spot_x_px,
                                      double spot_y_px,
                                      const NoiseFloorOptions& options);

// The noise floor of several frames; spots_px[i] = {x_px, y_px} of frame i (NaN for none).
NoiseFloorEstimate EstimateNoiseFloor(const std::vector<Frame>& frames,
                                      const std::vector<std::pair<double, double>>& spots_px,
                                      const NoiseFloorOptions& options);

}  // namespace lucent
