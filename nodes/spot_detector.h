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
//   3. A start. Unsaturated: the fixed point c = sum_i w_i I_i x_i / sum_i w_i I_i of a Gaussian
//      window w_i = exp(-|x_i - c|^2 / (2 s^2)), s = max(window_sigma_px, the spot's sigma from
//      its half-maximum area A: sqrt(A / (2 pi ln 2))), started at the cv::moments centroid of
//      the blob above half height (a bad pixel in the window takes the value at its mirror image
//      2c - x_i, bilinear). Saturated (a channel >= saturation inside the spot's blob; blobs of
//      more than max_saturated_area_px pixels are refused): a Gaussian bell fitted (weighted
//      linear least squares on log(I - b)) to the unsaturated rim pixels that stand
//      rim_min_fraction of the plateau above background, else the plateau's centroid.
//   4. The beam fit, which gives the centre: Levenberg-Marquardt (ceres::TinySolver, analytic
//      Jacobian) of the first-surface reflection and the glow around it, both centred on c,
//      over the window of pixels within ceil(4 s) of the start's pixel (saturated: the blob's
//      rim, 3 px beyond it, and at least 4 px around the start), bad pixels left out:
//        m(c, r) = A G(c, r) + B q^2 (1 + re^2 / l^2)^(-3/2) + b0,
//      G = the pixel-integrated unit Gaussian of sigma (erf over [c, c+1) x [r, r+1)), re^2 =
//      (1 + e1) dx^2 + (1 - e1) dy^2 + 2 e2 dx dy and q^2 = re^2 / (dx^2 + dy^2) for the offset
//      (dx, dy) of the pixel's centre from c: the glow is a Plummer profile (the shape of the
//      dipole's near field, z_r / (r^2 + z_r^2)^(3/2)) made elliptic as synth/profile_set.h
//      stretches profiles. Nine parameters: c, A > 0, sigma >= 0.25 px, B > 0, l >= max(1 px,
//      1.5 sigma), b0, e1, e2. A saturated pixel only bounds the model from below (residual
//      min(0, m - I)), so the unsaturated shoulder places the centre. The linear parameters
//      (A, B, b0) start from least squares over a small (sigma, l) grid; a fit that ends within
//      1.5 px of the edge or moves 0.5 px or more (and every saturated one) is also started from
//      the peak pixel's centre (the plateau's centroid), and the lower cost wins. A fit that
//      moves more than its window's half-width, or has fewer than 10 unsaturated pixels, keeps
//      the start (a saturated spot whose plateau the edge cuts is then refused as
//      kSaturatedBlobTooLarge: the start, the cut plateau's centroid, can lie pixels off).
//      The centre may leave the frame: a spot whose centre lies outside it (only its
//      glow in the frame) is `outside`; a centre less than 0.2 px beyond the edge is put on the
//      edge and found (by the edge, and most in a corner, the fit errs by up to ~0.2 px).
//      Where the sweep's beam sigma is known (SpotDetectorOptions::beam_sigma_px; `lucent fit`
//      estimates it, SweepBeamSigma), the unsaturated fit holds sigma to it (the saturated one
//      keeps it free), and a fit whose window the edge cuts and whose reflection is less than half
//      of the model at the brightest pixel is also started 1 px beyond the edge nearest to the
//      peak (the glow of a spot outside the frame lies in another basin of the cost): the lower
//      cost wins. A fit that runs more than its window's half-width out of the frame says the
//      spot lies outside it.
//   5. The local refinement, for glows that the point-symmetric model cannot follow (a vein
//      beside the spot): the reflection (sigma held where known) over a quadratic surface, on
//      the max(5, 2.5 sigma)-pixel square around the centre's pixel (shifted inside the frame),
//      from the beam fit's centre and the peak pixel's. It replaces the beam fit's centre when it
//      ends within 1 px of its start and explains the square better than the beam model (its
//      sigma, too, held) and its reflection is at least 0.3 of the model at the brightest pixel;
//      never on plateaus of more than 4 saturated pixels (the beam fit's rim places those).
//   6. Where the sweep's least reflection is given (SpotDetectorOptions::min_reflection_flux;
//      `lucent fit` estimates it, SweepMinReflectionFlux), an unsaturated spot whose reflection
//      (the flux A of the fit kept) is fainter is not the laser's: where its brightest pixel is an
//      outermost one, the glow of a spot beyond the edge, `outside`; elsewhere light without the
//      beam's reflection (a stray glint), `no_spot`. The first-surface reflection is the same in
//      every frame of a planar sweep (the laser's power times the Fresnel reflectance of one eta),
//      while the glow of a spot beyond the edge, fitted inside, lends the model's reflection only
//      its steep rise, and a glint's blob is wider than the beam: on seven analytic sweeps their
//      fluxes are 0.15-0.41 and ~0 of the sweep's median, those of the spots in the field by the
//      edge 0.26-1.1 (all but 2 of ~2,600 above 0.72; docs/performance.md).
//   Why a model: the centroid is unbiased only for a point-symmetric signal fully inside its
//   window; at physical brightness (reflection peak 1-5x the glow beside it) the window that
//   the edge cuts, or a plateau, leaves a bias of 0.1-0.5 px, which fitting both terms removes.
// Measured (spot_detector_test.cc, 32 x 32 RGB frames, reflection sigma 0.8 px whose peak is 1 /
// 2 / 5x the glow at the neighbouring pixels, better-dipole marble, skin1 and apple glow, read
// noise 1/300 and shot-like noise 1/100 of the peak value, 150 uniform random positions over the
// whole frame): interior (>= 2 px from the edges) 0.006-0.009 px RMS, border (within 2 px,
// outermost pixels included) 0.010-0.034 px, the outermost pixel alone 0.012-0.040 px (the
// centroid alone: 0.007-0.041 / 0.15-0.35 / 0.17-0.41 px); a glow stretched 2x 0.013-0.040 px
// interior, 0.054-0.074 px border (pixel-averaged glow); saturated at half the peak value (a
// quarter for ratio 5) 0.008-0.016 px interior, 0.025-0.069 px border (centroid and rim bell:
// 0.11-0.25 / 0.44-0.69 px). Where the glow itself saturates (peak 4x saturation at ratio 1-2,
// plateaus of 20-170 px) the interior is 0.02-0.06 px but the border 0.06-0.19 px (a corner spot
// whose beam fit fails refused): the glow's shoulder alone, cut by the edge, does not fix the
// centre. Spots 0.3-2 px beyond an edge come
// out `outside`. Rig-bright reflections (peak 0.2 on marble glow, 48 x 48): 0.006 px RMS at read
// noise 1e-3 (0.004 with the centroid), 0.03 px at 1e-2; saturated 4x / 40x: 0.011 / 0.04 px
// (the rim bell alone gave 0.001 / 0.0014 px there: the model's glow is not the frames'
// direction-dependent one at the spot). Cost: 2.2-3x the centroid's (docs/performance.md,
// "Spot detection accuracy"). On fifteen analytic sweeps (docs/analytic.md; 20-32 px, the beam
// estimated): interior 0.011-0.038 px, edge 0.014-0.043 px, saturated 0.024-0.061 px RMS; with
// step 6 none of 56 spots 0.5-3 px beyond the edge located (12 without it), 29 of 30 glints
// without the laser skipped (none without it), 3 of 13,164 spots in the field skipped.
// Positions are in SPEC.md §1 pixel units: the centre of pixel (c, r) is (c + 0.5, r + 0.5).

#include "storage/frame.h"

#include <limits>
#include <ostream>
#include <span>
#include <string>
#include <string_view>
#include <vector>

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
  // The laser beam's sigma in pixels where it is known (the same in every frame of a sweep): the
  // unsaturated beam fit and the local refinement then hold the reflection to it (steps 4-5).
  // 0 = fitted in each frame.
  double beam_sigma_px = 0.0;
  // The least reflection flux (SpotDetection::reflection_flux) of an unsaturated spot, which turns
  // on step 6: a spot with a fainter reflection is `outside` where its brightest pixel is an
  // outermost one, `no_spot` elsewhere.
  // 0 = `lucent fit` estimates it from the sweep (SweepMinReflectionFlux; DetectSpot alone: off),
  // -1 = off.
  double min_reflection_flux = 0.0;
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
  kNoSpot,                 // Nothing stands min_snr above the noise (laser off, occluded), or
                           // no beam's reflection (SpotDetectorOptions::min_reflection_flux).
  kTwoSpots,               // More than one blob: ambiguous, skipped.
  kSaturatedBlobTooLarge,  // The saturated blob exceeds max_saturated_area_px, or the frame's
                           // edge cuts it and the beam fit fails (its rim does not place it).
  kTooManyBadPixels,       // Over max_bad_pixel_fraction NaN/Inf values, or max_hot_pixels.
  kOutside,                // The spot's centre lies outside the frame (only its glow is in it).
};

// Stable snake_case name of a status, as in the run file and `lucent export spots`
// ("found", "no_spot", "two_spots", "saturated_blob_too_large", "too_many_bad_pixels",
// "outside").
std::string_view ToString(SpotStatus status);
std::ostream& operator<<(std::ostream& os, SpotStatus status);

// The spot of one frame.
struct SpotDetection {
  // Found, or why not.
  SpotStatus status = SpotStatus::kNoSpot;
  // Sub-pixel centre in SPEC.md §1 pixel units (NaN unless found or outside).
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
  // The reflection's sigma in pixels (the option's where it is set; NaN when no beam was fitted).
  double beam_sigma_px = std::numeric_limits<double>::quiet_NaN();
  // The reflection's share of the model at the brightest pixel of the fit kept (the beam fit's or
  // the refinement's; NaN when no beam was fitted).
  double reflection_share = std::numeric_limits<double>::quiet_NaN();
  // The reflection's flux (its sum over the pixels, channel mean, frame units) in the fit kept;
  // NaN when no beam was fitted.
  double reflection_flux = std::numeric_limits<double>::quiet_NaN();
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

// The laser beam's sigma of a sweep (SpotDetectorOptions::beam_sigma_px) from detections of some
// of its frames made without one: the median fitted sigma of the found, unsaturated spots whose
// window the edge does not cut; 0 (fitted per frame) when fewer than kMinBeamSigmaSpots are.
inline constexpr int kMinBeamSigmaSpots = 5;
double SweepBeamSigma(std::span<const SpotDetection> detections);

// The frames of a sweep of `num_frames` whose spots SweepBeamSigma and SweepMinReflectionFlux read:
// kBeamSampleFrames of them (all when fewer), evenly spaced, so that a raster sweep's first rows,
// which all lie by the edge, are not the only ones.
inline constexpr size_t kBeamSampleFrames = 64;
std::vector<size_t> BeamSampleFrames(size_t num_frames);

// The sweep's least reflection flux of a spot (SpotDetectorOptions::min_reflection_flux) from
// detections of the same frames made with the sweep's beam sigma held: over the found,
// unsaturated spots (by the edge too: a small sweep's few interior ones may all lie on one
// medium; the edge cuts the window, not the fitted flux), kMinReflectionFraction of the median flux
// where the reflection is as constant as physics makes it, i.e. the robust spread of ln flux
// (1.4826 x the median absolute deviation; in `spread` where given) is at most
// kMaxReflectionSpread: 0.01-0.05 on the analytic sweeps. Otherwise -1 (off): where the fit's
// reflection also takes up a glow's sharp peak, which varies with the medium (0.22-0.80 on the
// Monte Carlo frames of the default scene at physical brightness), a faint reflection does not
// tell a spot from a glow (docs/performance.md). -1 too when fewer than kMinBeamSigmaSpots are
// found.
inline constexpr double kMinReflectionFraction = 0.5;
inline constexpr double kMaxReflectionSpread = 0.15;
double SweepMinReflectionFlux(std::span<const SpotDetection> detections, double* spread = nullptr);

// What the sweep says of its beam, where `options` leaves it to the sweep: a beam_sigma_px of 0
// becomes SweepBeamSigma of the spots of `sample_frames` (those of BeamSampleFrames) detected
// with the sigma fitted per frame, then a min_reflection_flux of 0 becomes SweepMinReflectionFlux
// of the same frames detected with that sigma held (-1, off, without a sigma). Deterministic.
struct SweepBeam {
  SpotDetectorOptions options;
  bool beam_sigma_estimated = false;
  bool min_reflection_flux_estimated = false;
  // SweepMinReflectionFlux's spread of the reflection (NaN when not estimated).
  double reflection_spread = std::numeric_limits<double>::quiet_NaN();
};
SweepBeam EstimateSweepBeam(const SpotDetectorOptions& options,
                            std::span<const Frame> sample_frames);

}  // namespace lucent
