#include "synth/camera.h"
#include "synth/split_mix.h"

#include <cmath>
#include <numbers>
#include <vector>

namespace lucent {
namespace {

// Largest finite half value.
constexpr double kHalfMax = 65504.0;
// Below this many expected photons the shot noise is drawn exactly.
constexpr double kExactPoissonBelow = 64.0;

// A uniform number in (0, 1) from (key, counter).
double Uniform(uint64_t key, uint64_t counter) {
  const uint64_t h = SplitMixFinalise(key + kSplitMixGamma * (counter + 1));
  return (static_cast<double>(h >> 11) + 0.5) * 0x1.0p-53;
}

// A standard normal number from two uniforms of (key, counter, counter + 1) (Box-Muller).
double Normal(uint64_t key, uint64_t counter) {
  const double u1 = Uniform(key, counter), u2 = Uniform(key, counter + 1);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

// Poisson(lambda) drawn by inversion of one uniform: exact, O(lambda), for small lambda.
double ExactPoisson(double lambda, double u) {
  double p = std::exp(-lambda), cdf = p;
  int k = 0;
  while (u > cdf && k < 1000) {
    ++k;
    p *= lambda / k;
    cdf += p;
  }
  return k;
}

// Share of a Gaussian (centre, sigma) that falls in [c, c + 1).
double AxisFraction(double centre, double sigma, int c) {
  if (sigma <= 0.0) return std::floor(centre) == c ? 1.0 : 0.0;
  const double s = 1.0 / (std::numbers::sqrt2 * sigma);
  const double a = (c - centre) * s, b = (c + 1 - centre) * s;
  // erfc on the far side keeps the tails accurate.
  if (a >= 0.0) return 0.5 * (std::erfc(a) - std::erfc(b));
  if (b <= 0.0) return 0.5 * (std::erfc(-b) - std::erfc(-a));
  return 0.5 * (std::erf(b) - std::erf(a));
}

}  // namespace

bool CameraOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (!(std::isfinite(exposure) && exposure > 0.0)) return fail("exposure must be > 0");
  if (!(std::isfinite(gain) && gain > 0.0)) return fail("gain must be > 0");
  if (!(std::isfinite(photons_per_unit) && photons_per_unit >= 0.0)) {
    return fail("photons_per_unit must be >= 0 (0 = no shot noise)");
  }
  if (!(std::isfinite(read_noise) && read_noise >= 0.0)) return fail("read_noise must be >= 0");
  if (!(std::isfinite(noise_floor) && noise_floor >= 0.0)) return fail("noise_floor must be >= 0");
  if (!(std::isfinite(reflection_gain) && reflection_gain >= 0.0))
    return fail("reflection_gain must be >= 0");
  if (!(std::isfinite(saturation) && saturation > noise_floor)) {
    return fail("saturation must be finite and above noise_floor");
  }
  if (output == ExrPixelType::kHalf && saturation > kHalfMax) {
    return fail("saturation must be at most 65504 for half output");
  }
  return true;
}

std::ostream& operator<<(std::ostream& os, const CameraOptions& o) {
  return os << "CameraOptions{exposure " << o.exposure << ", gain " << o.gain
            << ", photons_per_unit " << o.photons_per_unit << ", read_noise " << o.read_noise
            << ", noise_floor " << o.noise_floor << ", saturation " << o.saturation << ", "
            << o.output << ", first_surface " << o.first_surface << ", reflection_gain "
            << o.reflection_gain << ", noise_free " << o.noise_free
            << "}";
}

std::ostream& operator<<(std::ostream& os, const SpotReflection& s) {
  return os << "SpotReflection{(" << s.x_px << ", " << s.y_px << ") px, sigma " << s.sigma_px
            << " px, energy " << s.energy << "}";
}

std::ostream& operator<<(std::ostream& os, const CameraStats& s) {
  return os << "CameraStats{saturated " << s.saturated << ", clipped_black " << s.clipped_black
            << "}";
}

double SpotReflectionEnergy(double fresnel, double power, double pixel_pitch_mm) {
  return fresnel * power / (std::numbers::pi * pixel_pitch_mm * pixel_pitch_mm);
}

double SpotReflectionAt(const SpotReflection& spot, int x, int y) {
  return spot.energy * AxisFraction(spot.x_px, spot.sigma_px, x) *
         AxisFraction(spot.y_px, spot.sigma_px, y);
}

Frame ApplyCamera(const Frame& radiance,
                  const SpotReflection& spot,
                  const CameraOptions& options,
                  uint64_t seed,
                  CameraStats* stats) {
  Frame out = radiance;
  const int channels = radiance.num_channels();
  // The reflection is separable: one factor per column and one per row.
  std::vector<double> fx(radiance.width, 0.0), fy(radiance.height, 0.0);
  if (options.first_surface && spot.energy != 0.0) {
    for (int x = 0; x < radiance.width; ++x) fx[x] = AxisFraction(spot.x_px, spot.sigma_px, x);
    for (int y = 0; y < radiance.height; ++y) fy[y] = AxisFraction(spot.y_px, spot.sigma_px, y);
  }
  const bool shot = !options.noise_free && options.photons_per_unit > 0.0;
  const bool read = !options.noise_free && options.read_noise > 0.0;
  const uint64_t key = SplitMixFinalise(seed ^ 0x6c7563656e74ULL);  // "lucent"
  CameraStats counts;
  for (int y = 0; y < radiance.height; ++y) {
    for (int x = 0; x < radiance.width; ++x) {
      const double reflection = spot.energy * fx[x] * fy[y];
      for (int ch = 0; ch < channels; ++ch) {
        const size_t i = radiance.index(x, y, ch);
        double v = (static_cast<double>(radiance.pixels[i]) + reflection) * options.exposure *
                   options.gain;
        // Four random numbers per value: Poisson, its Gaussian approximation, read noise.
        const uint64_t counter = 4 * static_cast<uint64_t>(i);
        if (!std::isfinite(v)) {
          // Kept for the nodes to count, neither noised nor clipped.
          out.pixels[i] = static_cast<float>(v);
          continue;
        }
        if (shot && v > 0.0) {
          const double lambda = v * options.photons_per_unit;
          const double photons = lambda < kExactPoissonBelow
                                     ? ExactPoisson(lambda, Uniform(key, counter))
                                     : lambda + std::sqrt(lambda) * Normal(key, counter);
          v = photons / options.photons_per_unit;
        }
        if (read) v += options.read_noise * Normal(key, counter + 2);
        if (v >= options.saturation) {
          v = options.saturation;
          ++counts.saturated;
        } else if (v < options.noise_floor) {
          v = 0.0;
          ++counts.clipped_black;
        }
        out.pixels[i] = static_cast<float>(v);
      }
    }
  }
  if (stats) *stats = counts;
  return out;
}

}  // namespace lucent
