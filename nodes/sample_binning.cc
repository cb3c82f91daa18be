#include "nodes/sample_binning.h"

#include "model/exp_profile.h"
#include "storage/errors.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>

namespace lucent {

bool SampleBinningOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (!(pixel_pitch_mm > 0.0) || !std::isfinite(pixel_pitch_mm))
    return fail("pixel_pitch_mm must be finite and > 0");
  if (!(noise_floor >= 0.0) || !std::isfinite(noise_floor))
    return fail("noise_floor must be finite and >= 0");
  if (!(noise_threshold >= 0.0) || !std::isfinite(noise_threshold))
    return fail("noise_threshold must be finite and >= 0");
  if (!(saturation > 0.0)) return fail("saturation must be > 0");
  if (!(saturation > noise_threshold * noise_floor))
    return fail("saturation must lie above noise_threshold x noise_floor");
  if (!(max_radius_px > 0.0)) return fail("max_radius_px must be > 0");
  if (!(max_radius_mm > 0.0)) return fail("max_radius_mm must be > 0");
  if (num_segments < 1 || num_segments > 64) return fail("num_segments must be in 1..64");
  return true;
}

std::ostream& operator<<(std::ostream& os, const SampleBinningOptions& o) {
  return os << "SampleBinningOptions{pixel_pitch_mm=" << o.pixel_pitch_mm
            << ", noise_floor=" << o.noise_floor << ", noise_threshold=" << o.noise_threshold
            << ", saturation=" << o.saturation << ", max_radius_px=" << o.max_radius_px
            << ", max_radius_mm=" << o.max_radius_mm
            << ", exclude_lit_pixel=" << o.exclude_lit_pixel << ", num_segments=" << o.num_segments
            << "}";
}

std::ostream& operator<<(std::ostream& os, const BinnedSamples& b) {
  os << "BinnedSamples{" << b.size() << " samples x " << b.samples.num_channels << " channels of "
     << b.considered << " pixels; dropped: non_finite=" << b.non_finite
     << ", saturated=" << b.saturated << ", below_noise=" << b.below_noise
     << ", excluded=" << b.excluded << "; partial=" << b.partial << "; per segment";
  for (size_t l = 0; l + 1 < b.segment_begin.size(); ++l)
    os << " " << b.segment_begin[l + 1] - b.segment_begin[l];
  return os << "}";
}

SampleCollector::SampleCollector(int channels, const SampleBinningOptions& options)
    : channels_(channels),
      num_segments_(options.num_segments),
      saturation_(static_cast<float>(std::min(options.saturation, 3.0e38))),
      threshold_(options.noise_threshold * options.noise_floor) {
  if (channels < 1 || channels > kMaxSampleChannels)
    throw std::invalid_argument("SampleCollector: " + std::to_string(channels) +
                                " channels, not 1.." + std::to_string(kMaxSampleChannels));
}

bool SampleCollector::Offer(
    const float* p, double r_mm, double theta, int32_t pixel, BinnedSamples* out) {
  // Each channel on its own: a value is a sample of its channel when finite, below saturation
  // and above the noise threshold; the others are stored as NaN (not a sample of that channel).
  bool non_finite = false, saturated = false;
  int valid = 0;
  float kept[kMaxSampleChannels];
  for (int ch = 0; ch < channels_; ++ch) {
    kept[ch] = std::numeric_limits<float>::quiet_NaN();
    if (!std::isfinite(p[ch])) {
      non_finite = true;
    } else if (p[ch] >= saturation_) {
      saturated = true;
    } else if (p[ch] > threshold_ && p[ch] > 0.0f) {
      kept[ch] = p[ch];
      ++valid;
    }  // else below the threshold: not a sample of this channel
  }
  if (valid == 0) {
    if (non_finite) {
      ++out->non_finite;
    } else if (saturated) {
      ++out->saturated;
    } else {
      ++out->below_noise;
    }
    return false;
  }
  if (valid < channels_) ++out->partial;
  r_mm_.push_back(r_mm);
  theta_.push_back(theta);
  for (int ch = 0; ch < channels_; ++ch) value_.push_back(kept[ch]);
  pixel_.push_back(pixel);
  segment_.push_back(static_cast<int16_t>(
      std::min(num_segments_ - 1, static_cast<int>(theta * num_segments_ / kTwoPi))));
  return true;
}

void SampleCollector::Finish(BinnedSamples* out) {
  // Stable counting sort by segment: pixel order is kept inside each segment.
  const size_t n = r_mm_.size();
  out->samples.num_channels = channels_;
  out->segment_begin.assign(num_segments_ + 1, 0);
  for (int16_t l : segment_) ++out->segment_begin[l + 1];
  std::partial_sum(
      out->segment_begin.begin(), out->segment_begin.end(), out->segment_begin.begin());
  std::vector<int32_t> next(out->segment_begin.begin(), out->segment_begin.end() - 1);
  out->samples.r_mm.resize(n);
  out->samples.theta.resize(n);
  out->samples.value.resize(n * channels_);
  out->pixel.resize(n);
  out->segment.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const int32_t j = next[segment_[i]]++;
    out->samples.r_mm[j] = r_mm_[i];
    out->samples.theta[j] = theta_[i];
    std::copy_n(&value_[i * channels_], channels_, &out->samples.value[j * channels_]);
    out->pixel[j] = pixel_[i];
    out->segment[j] = segment_[i];
  }
}

namespace {

// The pixels BinSamples looks at: the bounding box and the squared radius limit (pixels).
struct PixelWindow {
  int x0, x1, y0, y1;
  double radius2;
};

// The reach test's ring (1 px wide) and direction wedge of a pixel at squared distance d2 and
// direction theta from the spot.
int ReachRing(double d2) { return static_cast<int>(std::sqrt(d2)); }
int ReachWedge(double theta) {
  return std::min(kReachWedges - 1, static_cast<int>(theta * kReachWedges / kTwoPi));
}

// SampleBinningOptions::cut_at_reach: per channel and wedge ([ch * kReachWedges + wedge]), the
// first ring whose pixels are no samples of that channel: the first of two successive rings
// (rings without pixels skipped) whose mean value over every pixel in them but the lit one lies
// at or below the threshold; a ring past the field where the channel never dims.
std::vector<int> ChannelReach(const Frame& frame,
                              double spot_x_px,
                              double spot_y_px,
                              int lit_x,
                              int lit_y,
                              const PixelWindow& window,
                              double threshold,
                              const SampleBinningOptions& options) {
  const int channels = frame.num_channels();
  const int rings = static_cast<int>(std::hypot(frame.width, frame.height)) + 2;
  std::vector<double> sum(static_cast<size_t>(channels) * kReachWedges * rings, 0.0);
  std::vector<int> count(sum.size(), 0);
  for (int y = window.y0; y <= window.y1; ++y) {
    const double dy = y + 0.5 - spot_y_px;
    for (int x = window.x0; x <= window.x1; ++x) {
      const double dx = x + 0.5 - spot_x_px;
      const double d2 = dx * dx + dy * dy;
      if (d2 > window.radius2 || (x == lit_x && y == lit_y)) continue;
      const int ring = std::min(rings - 1, ReachRing(d2));
      const int wedge = ReachWedge(DirectionAngle(dx, dy));
      const float* p = &frame.pixels[frame.index(x, y)];
      for (int ch = 0; ch < channels; ++ch) {
        if (!std::isfinite(p[ch])) continue;
        const size_t k = (static_cast<size_t>(ch) * kReachWedges + wedge) * rings + ring;
        sum[k] += std::min<double>(p[ch], options.saturation);
        ++count[k];
      }
    }
  }
  std::vector<int> reach(static_cast<size_t>(channels) * kReachWedges, rings);
  for (int ch = 0; ch < channels; ++ch)
    for (int w = 0; w < kReachWedges; ++w) {
      const size_t base = (static_cast<size_t>(ch) * kReachWedges + w) * rings;
      int previous_dim = -1;
      for (int ring = 1; ring < rings; ++ring) {
        if (count[base + ring] == 0) continue;
        const bool dim = !(sum[base + ring] / count[base + ring] > threshold);
        if (dim && previous_dim >= 0) {
          reach[ch * kReachWedges + w] = previous_dim;
          break;
        }
        previous_dim = dim ? ring : -1;
      }
    }
  return reach;
}

}  // namespace

BinnedSamples BinSamples(const Frame& frame,
                         double spot_x_px,
                         double spot_y_px,
                         int lit_x,
                         int lit_y,
                         const SampleBinningOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw ConfigError("sample binning: " + why);
  const int channels = frame.num_channels();
  const size_t expected =
      static_cast<size_t>(std::max(frame.width, 0)) * std::max(frame.height, 0) * channels;
  if (frame.width < 1 || frame.height < 1 || channels < 1 || frame.pixels.size() != expected)
    throw DataError("sample binning: frame has " + std::to_string(frame.pixels.size()) +
                    " values, not width x height x channels = " + std::to_string(expected));
  if (!std::isfinite(spot_x_px) || !std::isfinite(spot_y_px))
    throw DataError("sample binning: spot position is not finite");
  if (lit_x < 0 || lit_y < 0 || lit_x >= frame.width || lit_y >= frame.height)
    throw DataError("sample binning: lit pixel (" + std::to_string(lit_x) + ", " +
                    std::to_string(lit_y) + ") is outside the " + std::to_string(frame.width) +
                    "x" + std::to_string(frame.height) + " frame");

  const double pitch = options.pixel_pitch_mm;
  const double radius_px = std::min(options.max_radius_px, options.max_radius_mm / pitch);
  const double radius2 = radius_px * radius_px;
  // The pixels whose centre can lie within the radius.
  int x0 = 0, x1 = frame.width - 1, y0 = 0, y1 = frame.height - 1;
  if (std::isfinite(radius_px)) {
    x0 = std::max(x0, static_cast<int>(std::floor(spot_x_px - radius_px - 0.5)));
    x1 = std::min(x1, static_cast<int>(std::ceil(spot_x_px + radius_px)));
    y0 = std::max(y0, static_cast<int>(std::floor(spot_y_px - radius_px - 0.5)));
    y1 = std::min(y1, static_cast<int>(std::ceil(spot_y_px + radius_px)));
  }
  BinnedSamples out;
  out.samples.num_channels = channels;
  const double threshold = options.noise_threshold * options.noise_floor;
  const PixelWindow window{x0, x1, y0, y1, radius2};
  const std::vector<int> reach =
      options.cut_at_reach
          ? ChannelReach(frame, spot_x_px, spot_y_px, lit_x, lit_y, window, threshold, options)
          : std::vector<int>();
  SampleCollector collector(channels, options);
  float values[kMaxSampleChannels];
  for (int y = y0; y <= y1; ++y) {
    const double dy = y + 0.5 - spot_y_px;
    for (int x = x0; x <= x1; ++x) {
      const double dx = x + 0.5 - spot_x_px;
      const double d2 = dx * dx + dy * dy;
      if (d2 > radius2) continue;
      ++out.considered;
      if (options.exclude_lit_pixel && x == lit_x && y == lit_y) {
        ++out.excluded;
        continue;
      }
      const double theta = DirectionAngle(dx, dy);
      const float* p = &frame.pixels[frame.index(x, y)];
      if (!reach.empty()) {
        const int ring = ReachRing(d2);
        const int wedge = ReachWedge(theta);
        std::copy_n(p, channels, values);
        for (int ch = 0; ch < channels; ++ch)
          if (ring >= reach[ch * kReachWedges + wedge] && values[ch] > threshold &&
              values[ch] < options.saturation) {
            values[ch] = 0.0f;  // beyond the channel's reach: not a sample
            ++out.beyond_reach;
          }
        p = values;
      }
      collector.Offer(
          p, pitch * std::sqrt(d2), theta, static_cast<int32_t>(y * frame.width + x), &out);
    }
  }
  collector.Finish(&out);
  return out;
}

}  // namespace lucent
