#pragma once

// Prediction from a fitted run (the stage `lucent render --spot` and the held-out error use):
// the frame a laser spot at sub-pixel (X, Y) would give, per SPEC.md §3,
//   s(xo) = rho(xo) * sum_j w_j Rd_j(xo - spot),
// where j runs over the (up to) four lit points whose pixel centres surround the spot, w_j are
// their bilinear weights (renormalised over the points that hold a fit), and Rd_j is the model
// of lit point j evaluated at the distance and direction from the actual spot to xo's centre.
// Values are in the sweep's frame units, since the models are fitted to frame values.

#include "model/error_metric.h"
#include "model/texture.h"
#include "storage/frame.h"
#include "storage/run_file.h"

#include <limits>
#include <ostream>
#include <string>
#include <vector>

namespace lucent {

// One variant's model over the field, loaded from a run file.
struct FittedField {
  int width = 0;
  int height = 0;
  std::vector<std::string> channels;
  double pixel_pitch_mm = 0.0;
  VariantSpec variant;
  // Per pixel (y * width + x): the point's result (kNotDone where no frame lit it).
  std::vector<PointResult> points;
  // rho(xo) per pixel and channel: the variant's own texture (all 1 when the run file holds none
  // for it).
  TextureMap texture;
};

// Whether a point holds a model (fitted or interpolated).
bool HasModel(const PointResult& point);

// The model of lit point `point` without the texture: rd[ch] = Rd_ch(xi -> xo) for every channel,
// where (dx_px, dy_px) = xo - spot in pixels (SPEC.md §1 axes); NaN when the point holds no
// model. The one model evaluation that PredictSpot and the renders of nodes/render.h share.
void PointResponse(const FittedField& field, int point, double dx_px, double dy_px, double* rd);

// The variant with the lowest mean logE over channels in the run's summary (the first variant
// when the run has no summary yet).
std::string BestVariant(const RunFile& run);

// Loads one variant (by name; "" = BestVariant) with its own texture. DataError naming the run
// file when it has no such variant ("has: ...") or no fitted point.
FittedField LoadFittedField(const RunFile& run, const std::string& variant);

// A lit point whose model a spot uses, and its weight (the weights of a spot sum to 1).
struct SpotNeighbour {
  int point = -1;
  double weight = 0.0;
};

// The lit points whose models a spot at (x_px, y_px) uses (the header comment): the fitted ones
// among the four surrounding pixel centres with their renormalised bilinear weights; without
// any (between the lit pixels of a sparse sweep, or where fits failed), the fitted point nearest
// to the spot within kMaxNeighbourRing pixels of its pixel (ties to the lower index), with
// weight 1; empty when there is none. A spot at a pixel centre uses one point: that pixel's
// model when it has one.
inline constexpr int kMaxNeighbourRing = 8;
std::vector<SpotNeighbour> SpotNeighbours(const FittedField& field, double x_px, double y_px);

// The predicted frame for a spot at (x_px, y_px) (SPEC.md §1 pixel units). DataError when no
// fitted lit point lies within kMaxNeighbourRing pixels of the spot's pixel.
Frame PredictSpot(const FittedField& field, double x_px, double y_px);

// The held-out error (SPEC.md §4) of a variant over a synthetic sweep's held-out frames
// (truth/heldout.csv and truth/heldout/NNNN.exr), pooled over every scored pixel of every frame
// and channel, and per channel.
struct HeldOutSummary {
  // sqrt(mean (ln predicted/true)^2) over all scored (pixel, channel) pairs of all frames.
  double log_rms = std::numeric_limits<double>::quiet_NaN();
  // The same per channel.
  std::vector<double> channel_log_rms;
  // Frames and (pixel, channel) pairs scored, and pairs whose prediction was <= 0.
  int frames = 0;
  int64_t num_scored = 0;
  int64_t num_bad_prediction = 0;
};

std::ostream& operator<<(std::ostream& os, const HeldOutSummary& summary);

// Pools the held-out errors of several frames into one HeldOutSummary: the RMS over every scored
// pixel (per channel and over all channels) of all frames added.
class HeldOutPool {
 public:
  explicit HeldOutPool(int num_channels);
  void Add(const HeldOutError& error);
  HeldOutSummary Summary() const;

 private:
  int channels_;
  std::vector<double> sum_;
  std::vector<int64_t> count_;
  int frames_ = 0;
  int64_t bad_ = 0;
};

// Predicts every held-out spot of `sweep_dir` and scores it against its true frame. DataError
// when the sweep has no truth/heldout.csv or a frame is missing or of another size.
HeldOutSummary EvaluateHeldOut(const FittedField& field,
                               const std::string& sweep_dir,
                               const HeldOutOptions& options);

}  // namespace lucent
