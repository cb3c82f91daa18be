#pragma once

// Sample binning (issue 4, stage 4): the valid samples s(xi, xo) of one winning frame, as the
// fitter's PointSamples of its lit point xi.
//
// For every pixel xo of the frame (within the radius limits), with centre (c + 0.5, r + 0.5)
// and the detected spot at (x_s, y_s) (SPEC.md §1):
//   dx = c + 0.5 - x_s,  dy = r + 0.5 - y_s,
//   r_mm = pixel_pitch_mm * sqrt(dx^2 + dy^2),   theta = atan2(dy, dx) in [0, 2 pi)
// and the values of all channels. Each channel decides on its own (issue 13: a darker channel
// must not cost another its tail): a value is a sample of its channel when it is finite, above
// noise_threshold x noise_floor (and > 0, since the error metric takes its log) and below
// saturation; the lit pixel is excluded when asked (SPEC.md §4: the valid samples lie "outside
// the lit pixel"). A pixel is kept when at least one channel is a sample; its other channels are
// stored as NaN, which every consumer (the fitters, Eq. 6, Eq. 8, the run file) reads as "not a
// sample of this channel". A pixel with no valid channel is counted once, under the first
// failing reason in the order non-finite, saturated, below noise; `partial` counts the kept
// pixels that miss some channel.
//
// Direction index: with L = num_segments the sample lies between the segment centres
// l = floor(theta L / (2 pi)) and l + 1 (mod L), so it feeds the hats of those two; samples are
// ordered by that index (then by pixel), and segment_begin gives each index's range, so a
// writer can append them per (xi, segment) without sorting again.
//
// Worked example: pitch 0.1 mm, spot at (10.5, 10.5), pixel (13, 14): dx = 3, dy = 4,
// r_mm = 0.5, theta = 0.9273; with L = 8 its index is 1.

#include "model/exp_fitter.h"
#include "storage/frame.h"

#include <cstdint>
#include <limits>
#include <ostream>
#include <string>
#include <vector>

namespace lucent {

// Direction wedges of the reach test (SampleBinningOptions::cut_at_reach).
inline constexpr int kReachWedges = 8;

// Options of the sample binning; configs/fit/*.yaml mirror these fields.
struct SampleBinningOptions {
  // Size of one camera pixel on the sample surface in mm (> 0).
  double pixel_pitch_mm = 0.1;
  // Camera noise floor in frame units (the manifest's, or the estimate of noise_floor.h).
  double noise_floor = 0.0;
  // A value must exceed noise_threshold x noise_floor to be a sample, and the reach test below
  // uses the same threshold. 1.5 rather than the 3 floors above which held-out pixels are
  // scored (SPEC.md section 4), so that a channel's samples cover the whole range where its
  // pixels are scored instead of ending about where it ends: on the analytic isotropic scene the
  // held-out error is 0.053 at 3, 0.043 at 2, 0.034 at 1.5 (docs/fitters.md "The sample
  // threshold"); the other analytic scenes stay bright over their field and do not change.
  double noise_threshold = 1.5;
  // Values at or above this are unusable; infinity = never.
  double saturation = std::numeric_limits<double>::infinity();
  // Pixels whose centre lies farther than this from the spot (pixels) are dropped; inf = none.
  double max_radius_px = std::numeric_limits<double>::infinity();
  // The same limit in mm; the smaller of the two applies.
  double max_radius_mm = std::numeric_limits<double>::infinity();
  // Leave out the lit pixel (the one holding the spot, dominated by the surface reflection).
  bool exclude_lit_pixel = true;
  // Direction segments L of the direction index (1 = isotropic).
  int num_segments = 1;
  // Each channel's samples end where its signal does: per direction wedge (kReachWedges), the
  // first of two successive 1-px rings whose mean value over every pixel (those below the
  // threshold included, so the mean is not biased by the selection) lies at or below the
  // threshold ends that channel's samples in that wedge. Without it, pixels of pure noise that
  // happen to pass the threshold keep a dim channel's "samples" going as a flat floor far beyond
  // its light, which a fit of exponentials then takes for the profile (docs/fitters.md).
  bool cut_at_reach = true;

  // True when every field is in range; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const SampleBinningOptions& options);

// The valid samples of one lit point and what was dropped.
struct BinnedSamples {
  // The samples: r_mm, theta and every channel's value (frame units), ordered by segment.
  PointSamples samples;
  // Row-major pixel index y * width + x of each sample's xo.
  std::vector<int32_t> pixel;
  // Direction index of each sample (see the header).
  std::vector<int16_t> segment;
  // Samples of index l are [segment_begin[l], segment_begin[l + 1]); size num_segments + 1.
  std::vector<int32_t> segment_begin;
  // Pixels looked at (inside the radius limits, lit pixel included).
  int64_t considered = 0;
  // Pixels dropped, each once: a non-finite channel, a saturated channel, a channel at or
  // below the noise threshold, the lit pixel.
  int64_t non_finite = 0;
  int64_t saturated = 0;
  int64_t below_noise = 0;
  int64_t excluded = 0;
  // Kept pixels of which some channel is not a sample (stored as NaN).
  int64_t partial = 0;
  // Channel values above the threshold that lie beyond their channel's reach (not samples).
  int64_t beyond_reach = 0;

  int size() const { return samples.size(); }
};

std::ostream& operator<<(std::ostream& os, const BinnedSamples& binned);

// Collects samples in pixel order and hands them over ordered by direction index: the one
// sample path of BinSamples and of the mesh binning (nodes/mesh_samples.h).
class SampleCollector {
 public:
  // Starts an empty collection of samples of `channels` values (1..kMaxSampleChannels;
  // std::invalid_argument otherwise); the thresholds are those of `options` (noise_threshold x
  // noise_floor, saturation; num_segments for the index).
  SampleCollector(int channels, const SampleBinningOptions& options);

  // Judges one pixel's values channel by channel (finite, below saturation, above the noise
  // threshold) and keeps it as a sample at (r_mm, theta) of exit pixel `pixel` when some channel
  // is valid (the others NaN), or counts why it was dropped in *out. Returns true when kept.
  bool Offer(const float* values, double r_mm, double theta, int32_t pixel, BinnedSamples* out);

  // Moves the kept samples into *out (samples, pixel, segment, segment_begin), stably ordered
  // by direction index.
  void Finish(BinnedSamples* out);

 private:
  int channels_;
  int num_segments_;
  float saturation_;
  double threshold_;
  std::vector<double> r_mm_, theta_, value_;
  std::vector<int32_t> pixel_;
  std::vector<int16_t> segment_;
};

// The valid samples of `frame` for the spot at (spot_x_px, spot_y_px) lighting pixel
// (lit_x, lit_y). Throws ConfigError when the options fail Check(), DataError when the frame's
// size and pixel count disagree, the spot is not finite or the lit pixel is outside the frame.
BinnedSamples BinSamples(const Frame& frame,
                         double spot_x_px,
                         double spot_y_px,
                         int lit_x,
                         int lit_y,
                         const SampleBinningOptions& options);

}  // namespace lucent
