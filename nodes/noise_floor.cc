#include "nodes/noise_floor.h"

#include "storage/errors.h"

#include <algorithm>
#include <cmath>
#include <utility>

namespace lucent {
namespace {

// 1 / Phi^-1(3/4): makes the MAD a consistent estimate of a Gaussian's sigma.
constexpr double kMadToSigma = 1.482602218505602;

// The fourth difference (1, -4, 6, -4, 1): zero on cubics, sum of squares 70.
constexpr int kHalf = 2;
constexpr double kStencil[2 * kHalf + 1] = {1.0, -4.0, 6.0, -4.0, 1.0};
constexpr double kStencilNorm2 = 70.0;

// Median of v (reorders v); v must not be empty.
double Median(std::vector<float>* v) {
  const size_t mid = v->size() / 2;
  std::nth_element(v->begin(), v->begin() + mid, v->end());
  const double upper = (*v)[mid];
  if (v->size() % 2 == 1) return upper;
  const double lower = *std::max_element(v->begin(), v->begin() + mid);
  return 0.5 * (lower + upper);
}

void CheckFrameShape(const Frame& frame, const char* where) {
  const size_t expected = static_cast<size_t>(std::max(frame.width, 0)) *
                          std::max(frame.height, 0) * frame.channels.size();
  if (frame.width < 1 || frame.height < 1 || frame.channels.empty() ||
      frame.pixels.size() != expected)
    throw DataError(std::string(where) + ": frame has " + std::to_string(frame.pixels.size()) +
                    " values, not width x height x channels = " + std::to_string(expected));
}

}  // namespace

bool NoiseFloorOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (!(min_distance_px >= 0.0)) return fail("min_distance_px must be >= 0");
  if (max_samples_per_frame < 16) return fail("max_samples_per_frame must be at least 16");
  if (max_frames < 1) return fail("max_frames must be at least 1");
  if (!(saturation > 0.0)) return fail("saturation must be > 0");
  return true;
}

std::ostream& operator<<(std::ostream& os, const NoiseFloorOptions& o) {
  return os << "NoiseFloorOptions{min_distance_px=" << o.min_distance_px
            << ", max_samples_per_frame=" << o.max_samples_per_frame
            << ", max_frames=" << o.max_frames << ", saturation=" << o.saturation << "}";
}

std::ostream& operator<<(std::ostream& os, const NoiseFloorEstimate& e) {
  os << "NoiseFloorEstimate{noise_floor=" << e.noise_floor << ", sigma=[";
  for (size_t i = 0; i < e.sigma_per_channel.size(); ++i)
    os << (i ? ", " : "") << e.sigma_per_channel[i];
  return os << "], samples=" << e.num_samples << ", frames=" << e.num_frames
            << ", ignored=" << e.num_frames_ignored << "}";
}

NoiseFloorEstimator::NoiseFloorEstimator(const NoiseFloorOptions& options) : options_(options) {
  std::string why;
  if (!options_.Check(&why)) throw ConfigError("noise floor: " + why);
}

void NoiseFloorEstimator::Add(const Frame& frame, double spot_x_px, double spot_y_px) {
  CheckFrameShape(frame, "noise floor");
  if (num_frames_ == 0) {
    num_channels_ = frame.num_channels();
    residuals_.assign(num_channels_, {});
  } else if (frame.num_channels() != num_channels_) {
    throw DataError("noise floor: frame has " + std::to_string(frame.num_channels()) +
                    " channels, the first frame had " + std::to_string(num_channels_));
  }
  if (num_frames_ >= options_.max_frames) {
    ++num_frames_ignored_;
    return;
  }
  ++num_frames_;
  const bool has_spot = std::isfinite(spot_x_px) && std::isfinite(spot_y_px);
  const double min_d2 = options_.min_distance_px * options_.min_distance_px;
  const float saturation = static_cast<float>(std::min(options_.saturation, 3.0e38));
  // Horizontal (h = true) and vertical stencils centred on (x, y) whose five pixels all lie
  // far from the spot: the nearest point of the stencil's pixels to the spot decides.
  auto far = [&](bool h, int x, int y) {
    if (!has_spot) return true;
    const double cx = std::clamp(spot_x_px, x - (h ? kHalf : 0.0), x + 1.0 + (h ? kHalf : 0.0));
    const double cy = std::clamp(spot_y_px, y - (h ? 0.0 : kHalf), y + 1.0 + (h ? 0.0 : kHalf));
    const double dx = spot_x_px - cx, dy = spot_y_px - cy;
    return dx * dx + dy * dy >= min_d2;
  };
  auto for_each_stencil = [&](auto&& body) {
    for (int h = 1; h >= 0; --h) {
      const int x0 = h ? kHalf : 0, y0 = h ? 0 : kHalf;
      for (int y = y0; y + y0 < frame.height; ++y)
        for (int x = x0; x + x0 < frame.width; ++x)
          if (far(h, x, y)) body(h == 1, x, y);
    }
  };
  int64_t eligible = 0;
  for_each_stencil([&](bool, int, int) { ++eligible; });
  if (eligible == 0) return;
  const int64_t stride =
      (eligible + options_.max_samples_per_frame - 1) / options_.max_samples_per_frame;
  int64_t n = 0;
  for_each_stencil([&](bool h, int x, int y) {
    if (n++ % stride != 0) return;
    for (int ch = 0; ch < num_channels_; ++ch) {
      double e = 0.0;
      bool usable = true;
      for (int k = -kHalf; k <= kHalf && usable; ++k) {
        const float v = h ? frame.at(x + k, y, ch) : frame.at(x, y + k, ch);
        usable = std::isfinite(v) && v < saturation;
        e += kStencil[k + kHalf] * static_cast<double>(v);
      }
      if (usable) residuals_[ch].push_back(static_cast<float>(e));
    }
  });
}

NoiseFloorEstimate NoiseFloorEstimator::Estimate() const {
  NoiseFloorEstimate estimate;
  estimate.num_frames = num_frames_;
  estimate.num_frames_ignored = num_frames_ignored_;
  if (num_channels_ == 0) throw DataError("noise floor: no frames");
  estimate.num_samples = static_cast<int64_t>(residuals_[0].size());
  for (int ch = 0; ch < num_channels_; ++ch) {
    if (residuals_[ch].empty())
      throw DataError("noise floor: no pixels far enough from the spot (min_distance_px " +
                      std::to_string(options_.min_distance_px) + ")");
    estimate.num_samples = std::min<int64_t>(estimate.num_samples, residuals_[ch].size());
    std::vector<float> v = residuals_[ch];
    const double median = Median(&v);
    for (float& e : v) e = static_cast<float>(std::abs(e - median));
    const double sigma = kMadToSigma * Median(&v) / std::sqrt(kStencilNorm2);
    estimate.sigma_per_channel.push_back(sigma);
    estimate.noise_floor = std::max(estimate.noise_floor, sigma);
  }
  return estimate;
}

NoiseFloorEstimate EstimateNoiseFloor(const Frame& frame,
                                      double spot_x_px,
                                      double spot_y_px,
                                      const NoiseFloorOptions& options) {
  NoiseFloorEstimator estimator(options);
  estimator.Add(frame, spot_x_px, spot_y_px);
  return estimator.Estimate();
}

NoiseFloorEstimate EstimateNoiseFloor(const std::vector<Frame>& frames,
                                      const std::vector<std::pair<double, double>>& spots_px,
                                      const NoiseFloorOptions& options) {
  if (spots_px.size() != frames.size())
    throw DataError("noise floor: " + std::to_string(frames.size()) + " frames but " +
                    std::to_string(spots_px.size()) + " spot positions");
  NoiseFloorEstimator estimator(options);
  for (size_t i = 0; i < frames.size(); ++i)
    estimator.Add(frames[i], spots_px[i].first, spots_px[i].second);
  return estimator.Estimate();
}

}  // namespace lucent
