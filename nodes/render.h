#pragma once

// Relighting a fitted field (issue 5, SPEC.md §3 `lucent render --diffuse / --pattern`):
//
//   out(xo) = rho(xo) * sum over pixels xi of E(xi) * Rd_xi(xo - xi) * dA
//
// with Rd_xi the model a laser spot at xi's centre uses (nodes/predict.h: SpotNeighbours, so the
// pixel's own fit, or a neighbour's for a pixel the sweep left without one; PointResponse) and
// E(xi) the incident irradiance at xi's pixel (1 everywhere for RenderDiffuse).
//
// Units (agreed with synth's truth renders): the model is fitted in frame units for one laser
// spot of the sweep's beam power, and unit irradiance means one beam power per pixel area, so
// dA = 1 pixel area and the diffuse image is the sum over every pixel centre of the predicted spot
// frames PredictSpot(field, x + 0.5, y + 0.5) -- except at the self term below.
//
// The self term (xo == xi): the model never saw distances below the smallest sampled one (the
// lit pixel is not sampled, so with the spot at the pixel centre the nearest samples lie
// kSmallestSampledDistancePx = 1 px away, along the pixel axes; along the diagonals only at
// 1.41 px). The self term is the model at 1 px averaged over the axis directions towards the
// neighbours inside the field (four inside, fewer on the border): the model clamped at the
// smallest sampled distance, in the directions where samples reach it. (With all four axes, the
// 8-segment fits of a tiny Monte Carlo scene exploded at the field's corners, 10^3 x the truth:
// their outward segments had no samples at all.)
// For an isotropic model that is Rd(1 px), where PredictSpot would extrapolate to Rd(0). (An
// average over the pixel's area with the distance clamped at 1 px was tried first: it evaluates
// diagonal segments at 1 px, which the 8-segment fits never saw there, and on the default scene
// that self term was 95-99 % of the image; the axis average gives 14 %, as the isotropic fits.)
// RenderStats::self_fraction reports its share of the image.
//
// The cut-off: the pair (xi, xo) is skipped when |xo - xi| exceeds xi's cut-off radius, the
// distance where every profile of xi's model (every segment and channel) has fallen to
// relative_cutoff of its value at the smallest sampled distance. For a sum of exponentials the
// radius follows from the fall-offs by bisection (bracketed by r_min + ln(1/cutoff) / d_min); a
// dipole is bracketed by doubling. For one exponential c exp(-d r) (d in 1/px) the skipped tail is
// at most cutoff * exp(-d r_min) * (1 + d R) of the point's total 2 pi c / d^2 (continuous bound).
//
// Cost: each output pixel gathers the lit points within the largest cut-off radius, so the time
// grows with field area x cut-off area, not field area squared (nodes/render_benchmark.cc).
// Rows of xo are rendered in parallel (tbb::parallel_for); each pixel's sum runs in a fixed
// order, so the result does not depend on the thread count.

#include "nodes/predict.h"
#include "storage/frame.h"

#include <cstdint>
#include <ostream>
#include <string>

namespace lucent {

// The smallest sampled distance of a lit point in pixels (see the header comment).
inline constexpr double kSmallestSampledDistancePx = 1.0;

struct RenderOptions {
  // Skip a pair when the model has fallen below this fraction of its value at the smallest
  // sampled distance; 0 keeps every pair. Must be in [0, 1).
  double relative_cutoff = 1e-4;
  // Worker threads; 0 uses every core.
  int threads = 0;

  // True when every field is in range; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const RenderOptions& options);

// What a render did.
struct RenderStats {
  // (lit point, output pixel) pairs whose model was evaluated, and those skipped (beyond the
  // point's cut-off radius, or lit by zero irradiance); the two sum to lit_points * pixels.
  int64_t pairs_evaluated = 0;
  int64_t pairs_skipped = 0;
  // The largest and the mean cut-off radius over the lit points in mm (infinity without a
  // cut-off or for a model that does not fall off).
  double cutoff_radius_mm_max = 0.0;
  double cutoff_radius_mm_mean = 0.0;
  // Pixels that light the field: those with a model of their own and those that borrow a
  // neighbour's (as PredictSpot does for a spot at their centre; a pixel no frame lit, e.g.
  // where two spots of the sweep fell into one pixel). Pixels without either light nothing.
  int64_t lit_points = 0;
  int64_t borrowed_points = 0;
  // Share of the self terms (xo == xi) in the sum of the image over pixels and channels.
  double self_fraction = 0.0;
};

std::ostream& operator<<(std::ostream& os, const RenderStats& stats);

// The cut-off radius in mm of one lit point (see the header comment); infinity when
// relative_cutoff is 0 or the model does not fall off; NaN when the point holds no model.
double CutoffRadiusMm(const FittedField& field, int point, double relative_cutoff);

// Uniform unit irradiance over the field. ConfigError when options fail Check().
Frame RenderDiffuse(const FittedField& field,
                    const RenderOptions& options,
                    RenderStats* stats = nullptr);

// DataError "WHERE: ..." unless `irradiance` can light the field: the field's size, one channel
// or the field's channels (by name), finite and non-negative values.
void CheckIrradiance(const FittedField& field, const Frame& irradiance, const std::string& where);

// The response to an incident irradiance image (one channel for every channel, or one per
// channel of the field). DataError "irradiance: ..." as CheckIrradiance says; ConfigError when
// options fail Check().
Frame RenderPattern(const FittedField& field,
                    const Frame& irradiance,
                    const RenderOptions& options,
                    RenderStats* stats = nullptr);

}  // namespace lucent
