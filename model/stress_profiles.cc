#include "model/stress_profiles.h"

#include <algorithm>
#include <cmath>
#include <random>

namespace lucent {
namespace {

// A uniform double in [lo, hi) from a 64-bit generator (portable, unlike std distributions).
double Uniform(std::mt19937_64& rng, double lo, double hi) {
  return lo + (hi - lo) * (static_cast<double>(rng() >> 11) * 0x1.0p-53);
}

double LogUniform(std::mt19937_64& rng, double lo, double hi) {
  return std::exp(Uniform(rng, std::log(lo), std::log(hi)));
}

// A standard normal by Box-Muller (portable across standard libraries).
double Gaussian(std::mt19937_64& rng) {
  const double u1 = std::max(Uniform(rng, 0.0, 1.0), 1e-300);
  const double u2 = Uniform(rng, 0.0, 1.0);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(kTwoPi * u2);
}

}  // namespace

std::ostream& operator<<(std::ostream& os, const StressProfile& p) {
  return os << "StressProfile{" << p.truth << ", samples=" << p.r_mm.size() << ", noise=" << p.noise
            << ", outliers=" << p.num_outliers << ", nearly_equal=" << p.nearly_equal_falloffs
            << "}";
}

StressProfile MakeStressProfile(uint64_t seed, uint64_t index) {
  std::mt19937_64 rng(seed * 0x9E3779B97F4A7C15ull + index);
  StressProfile p;
  const int n = 1 + static_cast<int>(rng() % 3);
  // Fall-offs from the slowest up, ratios 1.5..10, all inside 0.05..50 per mm.
  std::vector<double> d(n);
  d[n - 1] = LogUniform(rng, 0.05, 50.0 / std::pow(1.5, n - 1));
  for (int k = n - 2; k >= 0; --k) d[k] = std::min(50.0, d[k + 1] * LogUniform(rng, 1.5, 10.0));
  if (n >= 2 && Uniform(rng, 0.0, 1.0) < 0.1) {
    const int k = static_cast<int>(rng() % (n - 1));
    d[k] = d[k + 1] * Uniform(rng, 1.001, 1.05);
    p.nearly_equal_falloffs = true;
  }
  for (int k = 0; k + 1 < n; ++k)
    if (!(d[k] > d[k + 1])) d[k] = d[k + 1] * 1.001;
  // Scale 1e-8..1e8; faster terms weigh 0.3..30 times the next slower one near the spot.
  const double scale = LogUniform(rng, 1e-8, 1e8);
  std::vector<double> c(n);
  c[n - 1] = scale;
  for (int k = n - 2; k >= 0; --k) c[k] = c[k + 1] * LogUniform(rng, 0.3, 30.0);
  p.truth.c = c;
  p.truth.falloff_per_mm = d;

  // Distances out to where the slowest term has fallen by e^-2..e^-10, denser far out, as the
  // pixels of a camera around a lit point are.
  const int samples = static_cast<int>(std::round(LogUniform(rng, 3.0, 5000.0)));
  const double r_max = Uniform(rng, 2.0, 10.0) / d[n - 1];
  const double r_min = r_max * Uniform(rng, 0.0, 0.05);
  p.noise = Uniform(rng, 0.0, 1.0) < 0.2 ? 0.0 : Uniform(rng, 0.0, 0.2);
  const bool outliers = Uniform(rng, 0.0, 1.0) < 0.5;
  p.r_mm.resize(samples);
  p.value.resize(samples);
  for (int i = 0; i < samples; ++i) {
    const double r = std::max(r_min, r_max * std::sqrt(Uniform(rng, 0.0, 1.0)));
    double v = p.truth.Eval(r) * std::exp(p.noise * Gaussian(rng));
    if (outliers && Uniform(rng, 0.0, 1.0) < 0.05) {
      const double factor = std::exp(Uniform(rng, 1.5, 4.0));
      v = Uniform(rng, 0.0, 1.0) < 0.5 ? v * factor : v / factor;
      ++p.num_outliers;
    }
    p.r_mm[i] = r;
    p.value[i] = v;
  }
  return p;
}

double LogErrorAgainstTruth(const ExpProfile& fit, const StressProfile& p) {
  double sum = 0.0;
  for (double r : p.r_mm) {
    const double e = fit.LogEval(r) - p.truth.LogEval(r);
    sum += e * e;
  }
  return p.r_mm.empty() ? 0.0 : std::sqrt(sum / p.r_mm.size());
}

bool IsWellPosed(const StressProfile& p) {
  if (static_cast<int>(p.r_mm.size()) < kWellPosedMinSamples) return false;
  for (int k = 0; k < p.truth.num_terms(); ++k) {
    int visible = 0;
    for (double r : p.r_mm)
      if (p.truth.c[k] * std::exp(-p.truth.falloff_per_mm[k] * r) >=
          kWellPosedVisibleShare * p.truth.Eval(r))
        ++visible;
    if (visible < kWellPosedMinVisible) return false;
  }
  return true;
}

}  // namespace lucent
