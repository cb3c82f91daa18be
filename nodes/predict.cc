#include "nodes/predict.h"

#include "model/exp_profile.h"
#include "nodes/fit_variants.h"
#include "storage/errors.h"
#include "storage/exr_io.h"
#include "storage/spots_csv.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>

namespace lucent {

std::string BestVariant(const RunFile& run) {
  const std::vector<VariantSpec>& variants = run.info().variants;
  if (!run.HasSummary()) return variants.empty() ? std::string() : variants[0].name;
  const std::vector<VariantSummary> summary = run.ReadSummary();
  int best = 0;
  double best_error = std::numeric_limits<double>::infinity();
  for (size_t v = 0; v < summary.size(); ++v) {
    double sum = 0.0;
    for (double e : summary[v].mean_log_error) sum += e;
    if (sum < best_error) {  // NaN (a variant without fits) never wins
      best_error = sum;
      best = static_cast<int>(v);
    }
  }
  return variants[best].name;
}

FittedField LoadFittedField(const RunFile& run, const std::string& variant) {
  const RunInfo& info = run.info();
  const std::string name = variant.empty() ? BestVariant(run) : variant;
  const int v = run.VariantIndex(name);
  if (v < 0) {
    std::string has;
    for (const VariantSpec& s : info.variants) has += (has.empty() ? "" : ", ") + s.name;
    throw DataError(run.path() + ": no model variant '" + name + "' (has: " + has + ")");
  }
  FittedField field;
  field.width = info.width;
  field.height = info.height;
  field.channels = info.channels;
  field.pixel_pitch_mm = info.pixel_pitch_mm;
  field.variant = info.variants[v];
  field.points.resize(info.num_points());
  const std::vector<PointStatus> statuses = run.ReadPointStatuses(v);
  int fitted = 0;
  for (int p = 0; p < info.num_points(); ++p) {
    if (statuses[p] != PointStatus::kFitted && statuses[p] != PointStatus::kInterpolated) continue;
    field.points[p] = run.ReadPointResult(v, p);
    ++fitted;
  }
  if (fitted == 0) throw DataError(run.path() + ": variant '" + name + "' has no fitted point");
  if (run.HasTexture(v)) {
    field.texture = run.ReadTexture(v);
  } else {
    field.texture.width = info.width;
    field.texture.height = info.height;
    field.texture.num_channels = info.num_channels();
    field.texture.rho.assign(static_cast<size_t>(info.num_points()) * info.num_channels(), 1.0);
    field.texture.count.assign(field.texture.rho.size(), 0);
  }
  return field;
}

bool HasModel(const PointResult& point) {
  return point.status == PointStatus::kFitted || point.status == PointStatus::kInterpolated;
}

void PointResponse(const FittedField& field, int point, double dx_px, double dy_px, double* rd) {
  const double r_mm = field.pixel_pitch_mm * std::sqrt(dx_px * dx_px + dy_px * dy_px);
  const double theta = DirectionAngle(dx_px, dy_px);
  const int channels = static_cast<int>(field.channels.size());
  for (int ch = 0; ch < channels; ++ch)
    rd[ch] = EvalVariant(field.variant, field.points[point], ch, r_mm, theta);
}

std::vector<SpotNeighbour> SpotNeighbours(const FittedField& field, double x_px, double y_px) {
  // The four pixel centres around the spot and their bilinear weights.
  const double fx = x_px - 0.5, fy = y_px - 0.5;
  const int x0 = static_cast<int>(std::floor(fx)), y0 = static_cast<int>(std::floor(fy));
  const double ax = fx - x0, ay = fy - y0;
  std::vector<SpotNeighbour> used;
  double total = 0.0;
  for (int j = 0; j < 4; ++j) {
    const int x = x0 + (j & 1), y = y0 + (j >> 1);
    const double w = ((j & 1) ? ax : 1.0 - ax) * ((j >> 1) ? ay : 1.0 - ay);
    if (x < 0 || y < 0 || x >= field.width || y >= field.height || w <= 0.0) continue;
    if (!HasModel(field.points[y * field.width + x])) continue;
    used.push_back({y * field.width + x, w});
    total += w;
  }
  if (used.empty()) {
    // No fitted neighbour (between the lit pixels of a sparse sweep, or where fits failed): the
    // fitted point nearest to the spot (ties to the lower index) within kMaxNeighbourRing pixels
    // of its pixel, with weight 1.
    const int cx = static_cast<int>(std::floor(x_px)), cy = static_cast<int>(std::floor(y_px));
    int best = -1;
    double best_d2 = std::numeric_limits<double>::infinity();
    for (int y = std::max(0, cy - kMaxNeighbourRing);
         y <= std::min(field.height - 1, cy + kMaxNeighbourRing); ++y)
      for (int x = std::max(0, cx - kMaxNeighbourRing);
           x <= std::min(field.width - 1, cx + kMaxNeighbourRing); ++x) {
        if (!HasModel(field.points[y * field.width + x])) continue;
        const double ex = x + 0.5 - x_px, ey = y + 0.5 - y_px, d2 = ex * ex + ey * ey;
        if (d2 < best_d2) {  // raster order: a tie keeps the lower index
          best = y * field.width + x;
          best_d2 = d2;
        }
      }
    if (best >= 0) used.push_back({best, 1.0});
    total = 1.0;
  }
  for (SpotNeighbour& n : used) n.weight /= total;
  return used;
}

Frame PredictSpot(const FittedField& field, double x_px, double y_px) {
  const std::vector<SpotNeighbour> used = SpotNeighbours(field, x_px, y_px);
  if (used.empty()) {
    char where[64];
    std::snprintf(where, sizeof where, "spot %.3f,%.3f", x_px, y_px);
    throw DataError(std::string(where) + ": no fitted lit point near it (variant '" +
                    field.variant.name + "')");
  }
  Frame frame = Frame::Zeros(field.width, field.height, field.channels);
  const int channels = frame.num_channels();
  for (int y = 0; y < field.height; ++y)
    for (int x = 0; x < field.width; ++x) {
      const double dx = x + 0.5 - x_px, dy = y + 0.5 - y_px;
      double sums[3] = {0.0, 0.0, 0.0};  // at most 3 channels (RunInfo::Check)
      for (const SpotNeighbour& n : used) {
        double rd[3];
        PointResponse(field, n.point, dx, dy, rd);
        for (int ch = 0; ch < channels; ++ch) sums[ch] += n.weight * rd[ch];
      }
      for (int ch = 0; ch < channels; ++ch) {
        const double rho =
            field.texture.rho[(static_cast<size_t>(y) * field.width + x) * channels + ch];
        frame.at(x, y, ch) = static_cast<float>(rho * sums[ch]);
      }
    }
  return frame;
}

std::ostream& operator<<(std::ostream& os, const HeldOutSummary& s) {
  os << "HeldOutSummary{log_rms=" << s.log_rms << ", channels";
  for (double e : s.channel_log_rms) os << " " << e;
  return os << ", frames=" << s.frames << ", scored=" << s.num_scored
            << ", bad=" << s.num_bad_prediction << "}";
}

HeldOutPool::HeldOutPool(int num_channels)
    : channels_(num_channels), sum_(num_channels + 1, 0.0), count_(num_channels + 1, 0) {}

void HeldOutPool::Add(const HeldOutError& e) {
  for (int ch = 0; ch <= channels_; ++ch) {
    const HeldOutChannelError& c = ch < channels_ ? e.channel[ch] : e.overall;
    if (c.num_scored == 0) continue;
    sum_[ch] += c.log_rms * c.log_rms * static_cast<double>(c.num_scored);
    count_[ch] += c.num_scored;
  }
  bad_ += e.overall.num_bad_prediction;
  ++frames_;
}

HeldOutSummary HeldOutPool::Summary() const {
  HeldOutSummary out;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int ch = 0; ch < channels_; ++ch)
    out.channel_log_rms.push_back(count_[ch] ? std::sqrt(sum_[ch] / count_[ch]) : nan);
  out.log_rms = count_[channels_] ? std::sqrt(sum_[channels_] / count_[channels_]) : nan;
  out.num_scored = count_[channels_];
  out.num_bad_prediction = bad_;
  out.frames = frames_;
  return out;
}

HeldOutSummary EvaluateHeldOut(const FittedField& field,
                               const std::string& sweep_dir,
                               const HeldOutOptions& options) {
  const std::filesystem::path truth = std::filesystem::path(sweep_dir) / "truth";
  const std::vector<SpotRow> spots = ReadSpotsCsv((truth / "heldout.csv").string());
  const int channels = static_cast<int>(field.channels.size());
  HeldOutPool pool(channels);
  for (const SpotRow& spot : spots) {
    char name[16];
    std::snprintf(name, sizeof name, "%04d.exr", spot.id);
    const std::string path = (truth / "heldout" / name).string();
    const Frame true_frame = ReadExrFrame(path, field.channels);
    if (true_frame.width != field.width || true_frame.height != field.height)
      throw DataError(path + ": " + std::to_string(true_frame.width) + "x" +
                      std::to_string(true_frame.height) + " frame, the run's field is " +
                      std::to_string(field.width) + "x" + std::to_string(field.height));
    const Frame predicted = PredictSpot(field, spot.x_px, spot.y_px);
    const HeldOutError e = ComputeHeldOutError(predicted.pixels.data(),
                                               true_frame.pixels.data(),
                                               field.width,
                                               field.height,
                                               channels,
                                               spot.x_px,
                                               spot.y_px,
                                               options);
    pool.Add(e);
  }
  return pool.Summary();
}

}  // namespace lucent
