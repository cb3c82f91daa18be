#pragma once

// The figures of `lucent report` (issue 5, SPEC.md §3), computed from a finished run file: the
// Table-1 rows, maps over the field and the paper's Fig. 3 curves. Numbers only; the pictures,
// the HTML page and report.json are drawn from them by apps/report_command.cc.
//
// Every map is a FieldMap over the lit-point grid (point id p = y * width + x), NaN where the map
// has no value (a pixel no frame lit, a failed fit, a dipole in a map of exponential terms):
//   - logE(xi) of SPEC.md §4 per variant (one channel, or the mean over channels);
//   - the model order: terms per profile, averaged over the point's profiles (Eq. 1's n);
//   - the slowest fall-off: min_k d_k of each profile in 1/mm, averaged over the profiles;
//   - the anisotropy at a fixed distance r: over the L segment centres theta_l = 2 pi l / L,
//       A(xi) = mean over channels of  std_l Rd_l(r) / Rd_iso(r),
//     with Rd_iso the isotropic variant at the same point (the mean over segments without one).
//     An isotropic material gives 0; seg profiles c_l = 1 + a cos(2 theta_l) over an iso c = 1
//     give a / sqrt(2).
// Worked example: a 2 x 1 field whose point 0 has logE {0.1, 0.3} and point 1 was not lit gives
// LogErrorMap(points, -1) = {0.2, NaN}; its Table-1 row recomputes {0.1, 0.3} from the points.

#include "model/exp_fitter.h"
#include "model/texture.h"
#include "storage/frame.h"
#include "storage/run_file.h"

#include <cstdint>
#include <limits>
#include <ostream>
#include <string>
#include <vector>

namespace lucent {

// A scalar map over the field; NaN where it has no value.
struct FieldMap {
  int width = 0;
  int height = 0;
  // Per point, index y * width + x.
  std::vector<double> value;

  // A map of the given size with no value anywhere.
  static FieldMap Empty(int width, int height);
  double At(int x, int y) const { return value[static_cast<size_t>(y) * width + x]; }
  // Smallest and largest finite value; NaN when there is none.
  double Min() const;
  double Max() const;
  // Mean of the finite values; NaN when there is none.
  double Mean() const;
  // Number of finite values.
  int NumFinite() const;
};

std::ostream& operator<<(std::ostream& os, const FieldMap& map);

// What one variant of a run holds per point.
struct VariantPoints {
  VariantSpec spec;
  int width = 0;
  int height = 0;
  int num_channels = 1;
  // Per point; kNotDone where no frame lit it.
  std::vector<PointStatus> status;
  // Per point; read only where status is kFitted or kInterpolated (default elsewhere).
  std::vector<PointResult> result;

  // True when the point holds a model (fitted or interpolated).
  bool HasModel(int point) const {
    return status[point] == PointStatus::kFitted || status[point] == PointStatus::kInterpolated;
  }
};

std::ostream& operator<<(std::ostream& os, const VariantPoints& points);

// Reads every point of variant `variant` (an index into run.info().variants).
VariantPoints ReadVariantPoints(const RunFile& run, int variant);

// The Table-1 line of one variant: the summary the run file stores next to the same means
// recomputed from the per-point logE.
struct Table1Row {
  VariantSpec spec;
  // As stored in /summary.
  VariantSummary summary;
  // Mean over the points with a finite logE, per channel (NaN when none).
  std::vector<double> recomputed_mean_log_error;
  // Points behind each recomputed mean, per channel.
  std::vector<int64_t> points_in_mean;
};

std::ostream& operator<<(std::ostream& os, const Table1Row& row);

// The row of `points` with its stored `summary`.
Table1Row ComputeTable1Row(const VariantPoints& points, const VariantSummary& summary);

// logE(xi) of one channel; channel -1: the mean over the channels with a finite logE.
FieldMap LogErrorMap(const VariantPoints& points, int channel);

// Terms per profile, averaged over the point's profiles; NaN for dipoles and points without a
// model.
FieldMap ModelOrderMap(const VariantPoints& points);

// min_k d_k (1/mm) of each profile, averaged over the point's profiles (the slowest fall-off,
// which sets how far light travels); NaN for dipoles and points without a model.
FieldMap SlowestFalloffMap(const VariantPoints& points);

// The anisotropy of the header comment at distance r_mm: std over the segment centres of
// Rd_l(r_mm) relative to `iso` (nullptr: the mean over segments), mean over channels. NaN where
// `segmented` has no model, has one segment, or the reference is not positive.
FieldMap AnisotropyMap(const VariantPoints& segmented, const VariantPoints* iso, double r_mm);

// The PointStatus of each point as a number (0 not lit, 1 fitted, 2 failed, 3 interpolated, 4 no
// samples).
FieldMap StatusMap(const VariantPoints& points);

// Points per PointStatus (index = the status' number).
std::vector<int64_t> CountStatuses(const VariantPoints& points);

// The texture rho (Eq. 6) averaged over channels; NaN where no sample entered any channel.
FieldMap TextureMeanMap(const TextureMap& texture);

// The points of the paper's Fig. 3: the lowest, the median and the highest finite value of
// `log_error` (ties: the lowest point id), without repeats; fewer when the map has fewer values.
struct Fig3Choice {
  int point = -1;
  // "best", "median" or "worst".
  std::string label;
};

std::vector<Fig3Choice> ChooseFig3Points(const FieldMap& log_error);

// One model's curve over distance for Fig. 3.
struct Fig3Curve {
  // The variant's name.
  std::string variant;
  // Whether it is a dipole (drawn dashed).
  bool dipole = false;
  // Per channel, per entry of Fig3Point::r_mm: Rd averaged over kFig3Directions directions.
  std::vector<std::vector<double>> value;
};

// Directions over which a Fig. 3 curve is averaged (an anisotropic model is one line).
inline constexpr int kFig3Directions = 16;
// Distances per Fig. 3 curve.
inline constexpr int kFig3CurvePoints = 64;

// The paper's Fig. 3 for one point: its samples against distance and the models over them.
struct Fig3Point {
  int point = -1;
  int x = 0;
  int y = 0;
  std::string label;
  // logE of the chosen variant at the point, per channel.
  std::vector<double> log_error;
  // The point's samples as stored.
  PointSamples samples;
  // Distances of the curves, from the nearest to the farthest sample.
  std::vector<double> r_mm;
  // One per variant that holds a model at the point.
  std::vector<Fig3Curve> curves;
};

std::ostream& operator<<(std::ostream& os, const Fig3Point& figure);

// The Fig. 3 data of `choice` over `samples`, with a curve of every variant of `variants` that
// holds a model at the point and logE taken from variants[chosen].
Fig3Point ComputeFig3Point(const Fig3Choice& choice,
                           const PointSamples& samples,
                           const std::vector<VariantPoints>& variants,
                           int chosen);

// The mean of frames of one size (the measured counterpart of the diffusely lit render: every
// spot lights one pixel). DataError naming the frame that cannot be read or differs in size.
Frame MeanOfFrames(const std::vector<std::string>& paths, const std::vector<std::string>& channels);

}  // namespace lucent
