#pragma once

// Spot detection (issue 4, stage 2): where the laser spot of one frame lies, with sub-pixel
// accuracy, or why the frame cannot be used.
//
// The channels are averaged into one image. Bad pixels are set to the background b (the
// image's median), marked, and counted: non-finite pixels; saturated lines, i.e. saturated
// blobs (cv::connectedComponentsWithStats) whose second moments (each pixel a unit square) have
// axes more than max_saturated_elongation : 1 (rows or columns clipped by the sensor: five
// pixels in a row are 5:1, a saturated spot's plateau below 2:1); and the hot pixels of step 2.
// Then (OpenCV on CV_32F):
//   1. noise sigma = the frame's robust noise (or the known noise floor); the peak p comes from
//      cv::minMaxLoc. p - b <= min_snr * sigma: no spot.
//   2. Blobs: cv::threshold at b + max(second_spot_ratio (p - b), second_spot_snr sigma) and
//      cv::connectedComponentsWithStats (8-connected). A peak whose blob is smaller than
//      min_spot_area_px is a hot pixel: it is marked bad and step 1 repeated (more than
//      max_hot_pixels such pixels: too many bad pixels). Every other blob of at least
//      min_spot_area_px pixels is a second spot. (So a spot must be at least min_spot_area_px
//      pixels above second_spot_ratio of its peak: a reflection with sigma >= 0.5 px is.)
//      Two spots whose glows join above the threshold make one blob with two peaks: another
//      local maximum (cv::dilate 3 x 3) of the blob, v above b with v - b >= second_spot_ratio
//      (p - b), is a second spot when the blob thresholded at max(second_spot_dip (v - b),
//      second_spot_snr sigma) below v no longer joins it to the peak. Noise on a spot's flank
//      makes local maxima without such a dip; two equal spots of sigma 0.8 px are told apart
//      from about 3 px (at 2.5 px the dip between them is under 25 %, and they are one spot).
//   3. Unsaturated: the centre is the fixed point c = sum_i w_i I_i x_i / sum_i w_i I_i of a
//      Gaussian window w_i = exp(-|x_i - c|^2 / (2 s^2)), s = max(window_sigma_px, the spot's
//      sigma from its half-maximum area A: sqrt(A / (2 pi ln 2))), started at the
//      cv::moments centroid of the blob above half height. For a signal that is point-symmetric
//      about the true centre (reflection plus any glow that is the same in opposite
//      directions, plus a constant background) the true centre is that fixed point, so neither
//      the glow nor the background biases it; only pixel sampling and noise do. A bad pixel in
//      the window takes the value at its mirror image 2c - x_i (bilinear), which keeps the sum
//      point-symmetric (a NaN next to the peak: 0.014 px error, spot_detector_test.cc; leaving
//      the pixel and its nearest mirror pixel out instead gave 0.13 px).
//   4. Saturated (a channel >= saturation inside the spot's blob): the plateau alone fixes the
//      centre only to a fraction of its size (a clipped centroid of plateau and rim was 0.14 px
//      RMS for a plateau of ~7 px), so the centre comes from a Gaussian bell fitted (weighted
//      linear least squares on log(I - b)) to the unsaturated pixels of the plateau's rim that
//      stand rim_min_fraction of the plateau above background, with the plateau's cv::moments
//      centroid as the fallback (also when the bell's centre lies off the plateau's bounding
//      box, as it can for a rim that the frame's edge cuts); blobs of more than
//      max_saturated_area_px pixels are refused.
// Measured on nodes/test_frames.h frames (48 x 48 RGB, Gaussian reflection sigma 0.8 px, peak
// 0.2, marble glow; 300 random positions, spot_detector_test.cc): unsaturated RMS error
// 0.004 px at read noise 1e-3 (peak SNR 200 per channel), 0.01 px at 3e-3, 0.03 px at 1e-2,
// 0.06 px at 2e-2, i.e. about 0.6 / SNR; at noise 1e-3 a reflection sigma of 0.5 / 0.6 / 1 /
// 2 / 3 px gives 0.025 / 0.012 / 0.004 / 0.016 / 0.031 px (below 0.5 px the spot is undersampled:
// 0.06 px at 0.4 px, whatever the method; wide spots lose peak SNR); the anisotropic glow (a = 2)
// moves the mean by < 5e-4 px; noise-free sampling error < 0.004 px. Saturated (peak 4x and 40x
// saturation): 0.001 to 0.003 px RMS at noise 1e-3, 0.008 px at 1e-2; this relies on the
// reflection's rim being bell-shaped, which real optics only approximate: a narrow reflection
// (sigma 0.5 px) on a glow as bright as it, clipped to a plateau of 1-4 px, is 0.04 px RMS
// inside the frame and 0.14-0.38 px within 3 px of its edge (tests/spot_accuracy_benchmark,
// spot_detector_test.cc). A spot whose window
// reaches the frame's border is located (clipped_by_edge is set) but its centre is pulled inwards,
// by up to a pixel for a spot on the border. Positions are in SPEC.md §1 pixel units: the centre of
// pixel (c, r) is (c + 0.5, r + 0.5).

#include "storage/frame.h"

#include <limits>
#include <ostream>
#include <string>
#include <string_view>

namespace lucent {

// Options of the spot detector; configs/fit/*.yaml mirror these fields.
struct SpotDetectorOptions {
  // Values at or above this (in any channel) are saturated; infinity = never.
  double saturation = std::numeric_limits<double>::infinity();
  // Known camera noise floor (sigma of the dark noise) in frame units; 0 = estimate per frame.
  double noise_floor = 0.0;
  // A spot's peak must stand this many noise sigmas above the background.
  double min_snr = 10.0;
  // A blob that reaches this fraction of the main peak (above background) is a second spot.
  double second_spot_ratio = 0.2;
  // ... and it must also stand this many noise sigmas above the background.
  double second_spot_snr = 6.0;
  // A second peak inside the spot's blob is a second spot when the blob splits between the two
  // at this fraction of the second peak's height below it (and second_spot_snr sigmas).
  double second_spot_dip = 0.25;
  // Blobs smaller than this (pixels) are noise, not spots.
  int min_spot_area_px = 2;
  // Most hot pixels (peaks without a blob of min_spot_area_px) removed before the frame is
  // refused as having too many bad pixels.
  int max_hot_pixels = 16;
  // Largest saturated blob (pixels) that is still located.
  int max_saturated_area_px = 400;
  // A saturated blob whose axes (second moments) are more than this : 1 is a line (rows or
  // columns clipped by the sensor), marked as bad pixels, not a spot.
  double max_saturated_elongation = 4.0;
  // Rim pixels of a saturated spot must stand this fraction of the plateau above background.
  double rim_min_fraction = 0.05;
  // Largest fraction of non-finite pixel values before the frame is refused.
  double max_bad_pixel_fraction = 0.01;
  // Smallest standard deviation of the refinement's Gaussian window, in pixels; the window
  // grows to the spot's own sigma (from its half-maximum area) for wider spots.
  double window_sigma_px = 1.0;
  // Most iterations of the refinement.
  int max_iterations = 100;
  // The refinement stops when the centre moves less than this (pixels).
  double tolerance_px = 1e-5;

  // True when every field is in range; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const SpotDetectorOptions& options);

// What became of a frame.
enum class SpotStatus {
  kFound,                  // One spot, located.
  kNoSpot,                 // Nothing stands min_snr above the noise (laser off, occluded).
  kTwoSpots,               // More than one blob: ambiguous, skipped.
  kSaturatedBlobTooLarge,  // The saturated blob exceeds max_saturated_area_px.
  kTooManyBadPixels,       // Over max_bad_pixel_fraction NaN/Inf values, or max_hot_pixels.
};

// Stable snake_case name of a status, as in the run file and `lucent export spots`
// ("found", "no_spot", "two_spots", "saturated_blob_too_large", "too_many_bad_pixels").
std::string_view ToString(SpotStatus status);
std::ostream& operator<<(std::ostream& os, SpotStatus status);

// The spot of one frame.
struct SpotDetection {
  // Found, or why not.
  SpotStatus status = SpotStatus::kNoSpot;
  // Sub-pixel centre in SPEC.md §1 pixel units (NaN unless found).
  double x_px = std::numeric_limits<double>::quiet_NaN();
  double y_px = std::numeric_limits<double>::quiet_NaN();
  // Quality figure: the peak's signal-to-noise ratio (peak - background) / noise_sigma,
  // at most 1e6 (noise-free frames).
  double quality = 0.0;
  // Peak of the channel-mean image (hot pixels removed) and its background (median), frame
  // units.
  double peak = 0.0;
  double background = 0.0;
  // Noise sigma used for the thresholds (the option, or the frame's estimate).
  double noise_sigma = 0.0;
  // Blobs above the spot threshold (of at least min_spot_area_px pixels).
  int num_blobs = 0;
  // True when the peak is saturated and the centre comes from the saturated blob.
  bool saturated = false;
  // Pixels of the saturated blob (0 when not saturated).
  int saturated_area_px = 0;
  // Hot pixels removed (see max_hot_pixels).
  int hot_pixels = 0;
  // Pixels of saturated lines removed (see max_saturated_elongation).
  int saturated_line_px = 0;
  // Pixel values (pixel x channel) that were NaN or Inf.
  int non_finite_values = 0;
  // True when the spot's window reaches the frame's border: the centre is less accurate.
  bool clipped_by_edge = false;
  // Iterations the refinement took (0 for saturated spots, 1 when the rim fit was used).
  int iterations = 0;

  bool found() const { return status == SpotStatus::kFound; }
};

std::ostream& operator<<(std::ostream& os, const SpotDetection& detection);

// Finds the laser spot of one frame. Never throws for bad pixel values (they are counted);
// throws DataError for a frame whose size and pixel count disagree or that has no pixels, and
// ConfigError when the options fail Check().
SpotDetection DetectSpot(const Frame& frame, const SpotDetectorOptions& options);

}  // namespace lucent
