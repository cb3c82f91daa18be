#include "model/exp_profile.h"

#include <algorithm>
#include <limits>

namespace lucent {

double DirectionAngle(double dx, double dy) {
  double theta = std::atan2(dy, dx);
  if (theta < 0.0) theta += kTwoPi;
  // atan2 of a tiny negative dy can round to exactly 2 pi.
  return theta >= kTwoPi ? 0.0 : theta;
}

HatWeights ComputeHatWeights(double theta, int num_segments) {
  HatWeights hat;
  if (num_segments <= 1) return hat;
  const double step = kTwoPi / num_segments;
  double t = std::fmod(theta, kTwoPi);
  if (t < 0.0) t += kTwoPi;
  const double u = t / step;
  int lower = static_cast<int>(std::floor(u));
  double frac = u - lower;
  lower %= num_segments;
  hat.segment = {lower, (lower + 1) % num_segments};
  hat.weight = {1.0 - frac, frac};
  return hat;
}

double HatWeight(double theta, int segment, int num_segments) {
  const HatWeights hat = ComputeHatWeights(theta, num_segments);
  double w = 0.0;
  for (int j = 0; j < 2; ++j)
    if (hat.segment[j] == segment) w += hat.weight[j];
  return w;
}

double ExpProfile::Eval(double r_mm) const {
  return EvalSumOfExponentials(c.data(), falloff_per_mm.data(), num_terms(), r_mm);
}

double ExpProfile::LogEval(double r_mm) const { return LogEval(r_mm, LogCoefficients()); }

double ExpProfile::LogEval(double r_mm, const std::vector<double>& log_c) const {
  if (c.empty()) return -std::numeric_limits<double>::infinity();
  double t_max = -std::numeric_limits<double>::infinity();
  for (int k = 0; k < num_terms(); ++k)
    t_max = std::max(t_max, log_c[k] - falloff_per_mm[k] * r_mm);
  double sum = 0.0;
  for (int k = 0; k < num_terms(); ++k)
    sum += std::exp(log_c[k] - falloff_per_mm[k] * r_mm - t_max);
  return t_max + std::log(sum);
}

std::vector<double> ExpProfile::LogCoefficients() const {
  std::vector<double> log_c(c.size());
  for (size_t k = 0; k < c.size(); ++k) log_c[k] = std::log(c[k]);
  return log_c;
}

bool ExpProfile::IsValid() const {
  if (c.empty() || c.size() != falloff_per_mm.size()) return false;
  for (int k = 0; k < num_terms(); ++k) {
    if (!std::isfinite(c[k]) || !(c[k] > 0.0)) return false;
    if (!std::isfinite(falloff_per_mm[k]) || !(falloff_per_mm[k] > 0.0)) return false;
    if (k > 0 && !(falloff_per_mm[k] < falloff_per_mm[k - 1])) return false;
  }
  return true;
}

std::ostream& operator<<(std::ostream& os, const ExpProfile& profile) {
  os << "ExpProfile{";
  for (int k = 0; k < profile.num_terms(); ++k) {
    if (k) os << " + ";
    os << profile.c[k] << "*exp(-" << profile.falloff_per_mm[k] << "*r)";
  }
  return os << "}";
}

double PointModel::Eval(int channel, double r_mm, double theta) const {
  const HatWeights hat = ComputeHatWeights(theta, num_segments);
  double rd = 0.0;
  for (int j = 0; j < 2; ++j)
    if (hat.weight[j] > 0.0) rd += hat.weight[j] * Profile(channel, hat.segment[j]).Eval(r_mm);
  return shared_falloff ? channel_scale[channel] * rd : rd;
}

void PointModel::EvalChannels(double r_mm, double theta, double* rd) const {
  const HatWeights hat = ComputeHatWeights(theta, num_segments);
  const int profile_sets = shared_falloff ? 1 : num_channels;
  for (int set = 0; set < profile_sets; ++set) {
    double sum = 0.0;
    for (int j = 0; j < 2; ++j)
      if (hat.weight[j] > 0.0) sum += hat.weight[j] * Profile(set, hat.segment[j]).Eval(r_mm);
    rd[set] = sum;
  }
  if (shared_falloff)
    for (int ch = num_channels - 1; ch >= 0; --ch) rd[ch] = channel_scale[ch] * rd[0];
}

std::ostream& operator<<(std::ostream& os, const PointModel& model) {
  os << "PointModel{L=" << model.num_segments << ", channels=" << model.num_channels
     << (model.shared_falloff ? ", shared, scale=[" : ", per-channel");
  if (model.shared_falloff) {
    for (size_t i = 0; i < model.channel_scale.size(); ++i)
      os << (i ? " " : "") << model.channel_scale[i];
    os << "]";
  }
  for (const ExpProfile& p : model.profiles) os << ", " << p;
  return os << "}";
}

PointModel MakeIsotropicModel(std::vector<ExpProfile> per_channel) {
  PointModel model;
  model.num_channels = static_cast<int>(per_channel.size());
  model.channel_scale.assign(model.num_channels, 1.0);
  model.profiles = std::move(per_channel);
  return model;
}

}  // namespace lucent
