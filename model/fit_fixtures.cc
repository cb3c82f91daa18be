#include "model/fit_fixtures.h"

#include <cmath>

namespace lucent::fixtures {

PointSamples GridSamples(double pitch_mm, double radius_mm, int channels) {
  PointSamples s;
  s.num_channels = channels;
  const int half = static_cast<int>(radius_mm / pitch_mm);
  for (int y = -half; y <= half; ++y)
    for (int x = -half; x <= half; ++x) {
      const double dx = x * pitch_mm, dy = y * pitch_mm;
      const double r = std::hypot(dx, dy);
      if ((x == 0 && y == 0) || r > radius_mm) continue;
      s.r_mm.push_back(r);
      s.theta.push_back(DirectionAngle(dx, dy));
    }
  s.value.assign(s.r_mm.size() * channels, 0.0);
  return s;
}

void Synthesize(const PointModel& truth, double noise, std::mt19937* rng, PointSamples* s) {
  std::normal_distribution<double> gauss(0.0, 1.0);
  for (int i = 0; i < s->size(); ++i)
    for (int ch = 0; ch < s->num_channels; ++ch)
      s->value[i * s->num_channels + ch] =
          truth.Eval(ch, s->r_mm[i], s->theta.empty() ? 0.0 : s->theta[i]) *
          std::exp(noise * gauss(*rng));
}

void Synthesize(const PointModel& truth, double noise, uint32_t seed, PointSamples* s) {
  std::mt19937 rng(seed);
  Synthesize(truth, noise, &rng, s);
}

LanczosValues LanczosX() {
  LanczosValues x;
  for (int i = 0; i < 24; ++i) x[i] = 0.05 * i;
  return x;
}

ExpProfile LanczosProfile(const LanczosParameters& b) {
  return ExpProfile{{b[4], b[2], b[0]}, {b[5], b[3], b[1]}};
}

ExpFitOptions LanczosOptions() {
  ExpFitOptions options;
  options.objective = FitObjective::kAbsolute;
  options.max_terms = 3;
  options.max_iterations = 1000;
  options.function_tolerance = 0.0;
  options.gradient_tolerance = 0.0;
  options.parameter_tolerance = 1e-15;
  options.stall_tolerance = 0.0;
  options.stall_iterations = options.max_iterations;
  options.min_term_fraction = 0.0;
  options.min_falloff_ratio = 1.0;
  options.polish_iterations = 10;
  return options;
}

}  // namespace lucent::fixtures
