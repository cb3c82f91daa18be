#include "model/error_metric.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace lucent {

std::ostream& operator<<(std::ostream& os, const LogError& error) {
  return os << "LogError{logE=" << error.log_error << ", valid=" << error.num_valid
            << ", skipped=" << error.num_skipped << "}";
}

LogError ComputeLogError(const double* predicted, const double* measured, int n) {
  LogError error;
  double sum_sq = 0.0;
  for (int i = 0; i < n; ++i) {
    const double p = predicted[i];
    const double s = measured[i];
    if (!std::isfinite(p) || !std::isfinite(s) || !(p > 0.0) || !(s > 0.0)) {
      ++error.num_skipped;
      continue;
    }
    // ln p - ln s rather than ln(p / s): the ratio of two finite doubles can overflow.
    const double log_e = std::log(p) - std::log(s);
    sum_sq += log_e * log_e;
    ++error.num_valid;
  }
  if (error.num_valid > 0) error.log_error = std::sqrt(sum_sq / error.num_valid);
  return error;
}

std::vector<LogError> ComputeLogError(const PointModel& model,
                                      const PointSamples& samples,
                                      const double* rho) {
  const int n = samples.size();
  const int channels = samples.num_channels;
  if (channels < 1 || model.num_channels != channels)
    throw std::invalid_argument("ComputeLogError: model and samples differ in channels");
  if (samples.value.size() != static_cast<size_t>(n) * channels)
    throw std::invalid_argument("ComputeLogError: samples.value has the wrong size");
  if (!samples.theta.empty() && samples.theta.size() != static_cast<size_t>(n))
    throw std::invalid_argument("ComputeLogError: samples.theta has the wrong size");
  if (model.num_segments < 1 || (model.num_segments > 1 && samples.theta.empty()))
    throw std::invalid_argument("ComputeLogError: an anisotropic model needs sample directions");
  const size_t num_profiles =
      static_cast<size_t>(model.num_segments) * (model.shared_falloff ? 1 : channels);
  if (model.profiles.size() != num_profiles ||
      (model.shared_falloff && model.channel_scale.size() != static_cast<size_t>(channels)))
    throw std::invalid_argument("ComputeLogError: the model has the wrong number of profiles");

  std::vector<LogError> errors;
  errors.reserve(channels);
  std::vector<double> predicted(n), measured(n);
  for (int ch = 0; ch < channels; ++ch) {
    for (int i = 0; i < n; ++i) {
      const double theta = samples.theta.empty() ? 0.0 : samples.theta[i];
      const size_t k = static_cast<size_t>(i) * channels + ch;
      // Eq. 2: the prediction is rho(xo) Rd(xi -> xo).
      predicted[i] = (rho ? rho[k] : 1.0) * model.Eval(ch, samples.r_mm[i], theta);
      measured[i] = samples.value[k];
    }
    errors.push_back(ComputeLogError(predicted.data(), measured.data(), n));
  }
  return errors;
}

void LogErrorSummary::Add(double log_error) {
  if (std::isnan(log_error)) {
    ++num_nan_;
    return;
  }
  sum_ += log_error;
  min_ = std::min(min_, log_error);
  max_ = std::max(max_, log_error);
  ++count_;
}

void LogErrorSummary::Merge(const LogErrorSummary& other) {
  sum_ += other.sum_;
  min_ = std::min(min_, other.min_);
  max_ = std::max(max_, other.max_);
  count_ += other.count_;
  num_nan_ += other.num_nan_;
}

double LogErrorSummary::mean() const {
  return count_ ? sum_ / static_cast<double>(count_) : std::numeric_limits<double>::quiet_NaN();
}

std::ostream& operator<<(std::ostream& os, const LogErrorSummary& summary) {
  return os << "LogErrorSummary{mean=" << summary.mean() << ", min=" << summary.min()
            << ", max=" << summary.max() << ", points=" << summary.count()
            << ", nan=" << summary.num_nan() << "}";
}

bool HeldOutOptions::Check(std::string* why) const {
  auto fail = [why](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (!std::isfinite(noise_floor) || noise_floor < 0.0)
    return fail("noise_floor must be finite and >= 0");
  if (!(saturation > kHeldOutNoiseFloorFactor * noise_floor)) {
    std::ostringstream os;
    os << "saturation (" << saturation << ") must exceed 3 x noise_floor ("
       << kHeldOutNoiseFloorFactor * noise_floor << ")";
    return fail(os.str());
  }
  return true;
}

std::ostream& operator<<(std::ostream& os, const HeldOutOptions& options) {
  return os << "HeldOutOptions{noise_floor=" << options.noise_floor
            << ", saturation=" << options.saturation << "}";
}

std::ostream& operator<<(std::ostream& os, const HeldOutChannelError& error) {
  return os << "HeldOutChannelError{log_rms=" << error.log_rms << ", scored=" << error.num_scored
            << ", bad_prediction=" << error.num_bad_prediction
            << ", near_spot=" << error.num_near_spot
            << ", invalid_truth=" << error.num_invalid_truth
            << ", below_floor=" << error.num_below_floor << ", saturated=" << error.num_saturated
            << "}";
}

std::ostream& operator<<(std::ostream& os, const HeldOutError& error) {
  os << "HeldOutError{overall=" << error.overall;
  for (size_t ch = 0; ch < error.channel.size(); ++ch)
    os << ", ch" << ch << "=" << error.channel[ch];
  return os << "}";
}

namespace {

// The held-out error over n points of num_channels values, skipping the points `near_spot` says.
template <typename T, typename NearSpot>
HeldOutError HeldOutMasked(const T* predicted,
                           const T* truth,
                           int64_t n,
                           int num_channels,
                           const NearSpot& near_spot,
                           const HeldOutOptions& options) {
  const double lower = kHeldOutNoiseFloorFactor * options.noise_floor;
  HeldOutError result;
  result.channel.resize(num_channels);
  std::vector<double> sum_sq(num_channels, 0.0);
  for (int64_t i = 0; i < n; ++i) {
    const bool near = near_spot(i);
    for (int ch = 0; ch < num_channels; ++ch) {
      HeldOutChannelError& e = result.channel[ch];
      if (near) {
        ++e.num_near_spot;
        continue;
      }
      const size_t k = static_cast<size_t>(i) * num_channels + ch;
      const double t = static_cast<double>(truth[k]);
      if (!std::isfinite(t) || !(t > 0.0)) {
        ++e.num_invalid_truth;
        continue;
      }
      if (t < lower) {
        ++e.num_below_floor;
        continue;
      }
      if (t >= options.saturation) {
        ++e.num_saturated;
        continue;
      }
      const double p = static_cast<double>(predicted[k]);
      double log_e;
      if (std::isfinite(p) && p > 0.0) {
        log_e = std::log(p) - std::log(t);
      } else {
        log_e = kBadPredictionLogError;
        ++e.num_bad_prediction;
      }
      sum_sq[ch] += log_e * log_e;
      ++e.num_scored;
    }
  }
  double total_sq = 0.0;
  HeldOutChannelError& all = result.overall;
  for (int ch = 0; ch < num_channels; ++ch) {
    HeldOutChannelError& e = result.channel[ch];
    if (e.num_scored > 0) e.log_rms = std::sqrt(sum_sq[ch] / static_cast<double>(e.num_scored));
    total_sq += sum_sq[ch];
    all.num_scored += e.num_scored;
    all.num_bad_prediction += e.num_bad_prediction;
    all.num_near_spot += e.num_near_spot;
    all.num_invalid_truth += e.num_invalid_truth;
    all.num_below_floor += e.num_below_floor;
    all.num_saturated += e.num_saturated;
  }
  if (all.num_scored > 0) all.log_rms = std::sqrt(total_sq / static_cast<double>(all.num_scored));
  return result;
}

template <typename T>
HeldOutError HeldOut(const T* predicted,
                     const T* truth,
                     int width,
                     int height,
                     int num_channels,
                     double spot_x_px,
                     double spot_y_px,
                     const HeldOutOptions& options) {
  if (width < 0 || height < 0 || num_channels < 1)
    throw std::invalid_argument("ComputeHeldOutError: bad frame size");
  if (!std::isfinite(spot_x_px) || !std::isfinite(spot_y_px))
    throw std::invalid_argument("ComputeHeldOutError: spot position is not finite");
  std::string why;
  if (!options.Check(&why)) throw std::invalid_argument("ComputeHeldOutError: " + why);
  const double min_dist_sq = kHeldOutMinSpotDistancePx * kHeldOutMinSpotDistancePx;
  const auto near_spot = [&](int64_t i) {
    const double dx = static_cast<double>(i % std::max(width, 1)) + 0.5 - spot_x_px;
    const double dy = static_cast<double>(i / std::max(width, 1)) + 0.5 - spot_y_px;
    return dx * dx + dy * dy < min_dist_sq;
  };
  return HeldOutMasked(predicted, truth, static_cast<int64_t>(width) * height, num_channels,
                       near_spot, options);
}

}  // namespace

HeldOutError ComputeHeldOutError(const float* predicted,
                                 const float* truth,
                                 int width,
                                 int height,
                                 int num_channels,
                                 double spot_x_px,
                                 double spot_y_px,
                                 const HeldOutOptions& options) {
  return HeldOut(predicted, truth, width, height, num_channels, spot_x_px, spot_y_px, options);
}

HeldOutError ComputeHeldOutError(const double* predicted,
                                 const double* truth,
                                 int width,
                                 int height,
                                 int num_channels,
                                 double spot_x_px,
                                 double spot_y_px,
                                 const HeldOutOptions& options) {
  return HeldOut(predicted, truth, width, height, num_channels, spot_x_px, spot_y_px, options);
}

HeldOutError ComputeHeldOutError(const float* predicted,
                                 const float* truth,
                                 const std::vector<bool>& near_spot,
                                 int num_channels,
                                 const HeldOutOptions& options) {
  if (num_channels < 1) throw std::invalid_argument("ComputeHeldOutError: bad frame size");
  std::string why;
  if (!options.Check(&why)) throw std::invalid_argument("ComputeHeldOutError: " + why);
  return HeldOutMasked(predicted,
                       truth,
                       static_cast<int64_t>(near_spot.size()),
                       num_channels,
                       [&near_spot](int64_t i) { return static_cast<bool>(near_spot[i]); },
                       options);
}

}  // namespace lucent
