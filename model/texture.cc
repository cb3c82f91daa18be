#include "model/texture.h"

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace lucent {

bool TextureOptions::Check(std::string* why) const {
  auto fail = [why](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (!std::isfinite(min_value)) return fail("min_value (t2) must be finite");
  if (!std::isfinite(max_value)) return fail("max_value (t1) must be finite");
  if (min_value < 0.0) return fail("min_value (t2) must be >= 0");
  if (!(min_value < max_value)) {
    std::ostringstream os;
    os << "min_value (t2 = " << min_value << ") must be below max_value (t1 = " << max_value << ")";
    return fail(os.str());
  }
  return true;
}

std::ostream& operator<<(std::ostream& os, const TextureOptions& options) {
  return os << "TextureOptions{t2=min_value=" << options.min_value
            << ", t1=max_value=" << options.max_value << "}";
}

std::ostream& operator<<(std::ostream& os, const TextureMap& map) {
  os << "TextureMap{" << map.width << "x" << map.height << "x" << map.num_channels
     << ", empty=" << map.num_empty;
  if (!map.rho.empty()) {
    double lo = map.rho[0], hi = map.rho[0];
    for (double v : map.rho) {
      lo = std::fmin(lo, v);
      hi = std::fmax(hi, v);
    }
    os << ", rho in [" << lo << ", " << hi << "]";
  }
  return os << "}";
}

std::ostream& operator<<(std::ostream& os, const TextureCounters& counters) {
  return os << "TextureCounters{accepted=" << counters.accepted
            << ", outside_window=" << counters.outside_window << ", invalid=" << counters.invalid
            << "}";
}

TextureEstimator::TextureEstimator(int width,
                                   int height,
                                   int num_channels,
                                   const TextureOptions& options)
    : width_(width), height_(height), num_channels_(num_channels), options_(options) {
  if (width < 0 || height < 0 || num_channels < 1)
    throw std::invalid_argument("TextureEstimator: bad grid size");
  std::string why;
  if (!options.Check(&why)) throw std::invalid_argument("TextureEstimator: " + why);
  const size_t cells = static_cast<size_t>(width) * height * num_channels;
  if (cells > static_cast<size_t>(std::numeric_limits<int>::max()))
    throw std::invalid_argument("TextureEstimator: grid too large");
  sum_.resize(cells);
  count_.assign(cells, 0);
}

bool TextureEstimator::Add(int pixel_index, int channel, double measured, double predicted_rd) {
  if (pixel_index < 0 || pixel_index >= width_ * height_ || channel < 0 || channel >= num_channels_)
    throw std::out_of_range("TextureEstimator::Add: pixel or channel outside the grid");
  if (!std::isfinite(measured) || !std::isfinite(predicted_rd) || !(predicted_rd > 0.0)) {
    ++counters_.invalid;
    return false;
  }
  // Eq. 6: medium intensities only, t2 < s < t1.
  if (!(measured > options_.min_value && measured < options_.max_value)) {
    ++counters_.outside_window;
    return false;
  }
  const double ratio = measured / predicted_rd;
  const size_t cell = static_cast<size_t>(pixel_index) * num_channels_ + channel;
  if (!(ratio < kMaxTextureRatio) || count_[cell] >= kMaxTextureCount) {
    ++counters_.invalid;
    return false;
  }
  // 64.64 fixed point: the integer part and the fraction are exact doubles; the fraction scaled
  // by 2^64 is an integer below 2^64 (rounded only when ratio < 2^-11).
  const double whole = std::floor(ratio);
  const uint64_t integer = static_cast<uint64_t>(whole);
  const uint64_t fraction = static_cast<uint64_t>(std::nearbyint(std::ldexp(ratio - whole, 64)));
  FixedSum& sum = sum_[cell];
  sum.fraction += fraction;
  sum.integer += integer + (sum.fraction < fraction ? 1 : 0);
  ++count_[cell];
  ++counters_.accepted;
  return true;
}

bool TextureEstimator::Add(int x, int y, int channel, double measured, double predicted_rd) {
  if (x < 0 || x >= width_ || y < 0 || y >= height_)
    throw std::out_of_range("TextureEstimator::Add: pixel outside the grid");
  return Add(y * width_ + x, channel, measured, predicted_rd);
}

void TextureEstimator::Merge(const TextureEstimator& other) {
  if (other.width_ != width_ || other.height_ != height_ || other.num_channels_ != num_channels_)
    throw std::invalid_argument("TextureEstimator::Merge: different grids");
  if (other.options_.min_value != options_.min_value ||
      other.options_.max_value != options_.max_value)
    throw std::invalid_argument("TextureEstimator::Merge: different options");
  // Check every cell first so a failed merge leaves this estimator unchanged.
  for (size_t i = 0; i < count_.size(); ++i)
    if (count_[i] > kMaxTextureCount - other.count_[i])
      throw std::overflow_error("TextureEstimator::Merge: too many samples in one cell");
  for (size_t i = 0; i < count_.size(); ++i) {
    FixedSum& sum = sum_[i];
    const FixedSum& add = other.sum_[i];
    sum.fraction += add.fraction;
    sum.integer += add.integer + (sum.fraction < add.fraction ? 1 : 0);
    count_[i] += other.count_[i];
  }
  counters_.accepted += other.counters_.accepted;
  counters_.outside_window += other.counters_.outside_window;
  counters_.invalid += other.counters_.invalid;
}

TextureMap TextureEstimator::Finalize() const {
  TextureMap map;
  map.width = width_;
  map.height = height_;
  map.num_channels = num_channels_;
  map.rho.assign(count_.size(), 1.0);
  map.count = count_;
  for (size_t i = 0; i < count_.size(); ++i) {
    if (count_[i] == 0) {
      ++map.num_empty;
      continue;
    }
    // A function of the exact sum only, hence independent of the order of Add() and Merge().
    const double total = static_cast<double>(sum_[i].integer) +
                         std::ldexp(static_cast<double>(sum_[i].fraction), -64);
    map.rho[i] = total / count_[i];
  }
  return map;
}

}  // namespace lucent
