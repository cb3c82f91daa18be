#include "nodes/test_frames.h"

#include "model/dipole.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>

namespace lucent {
namespace {

// Mass of the unit Gaussian N(mu, sigma^2) on [a, b).
double GaussianMass(double a, double b, double mu, double sigma) {
  const double k = 1.0 / (sigma * std::sqrt(2.0));
  return 0.5 * (std::erf((b - mu) * k) - std::erf((a - mu) * k));
}

// Isotropic glow of one channel at r_mm (1/mm^2).
double IsotropicRd(const SpotSceneOptions& scene, int channel, double r_mm) {
  if (!scene.glow_profiles.empty()) return scene.glow_profiles[channel].Eval(r_mm);
  if (scene.dipole_medium.empty()) return 0.0;
  const MeasuredMedium* medium = FindMeasuredMedium(scene.dipole_medium);
  const int medium_channel = scene.channels.size() == 1 ? 1 : channel;
  return BetterDipoleRd(medium->Channel(medium_channel), r_mm);
}

}  // namespace

bool SpotSceneOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (width < 1 || height < 1) return fail("width and height must be at least 1");
  if (channels.empty() || channels.size() > 3) return fail("channels must hold 1 to 3 names");
  if (!(pixel_pitch_mm > 0.0) || !std::isfinite(pixel_pitch_mm))
    return fail("pixel_pitch_mm must be finite and > 0");
  if (!(reflection_power >= 0.0) || !std::isfinite(reflection_power))
    return fail("reflection_power must be finite and >= 0");
  if (!(reflection_sigma_px > 0.0) || !std::isfinite(reflection_sigma_px))
    return fail("reflection_sigma_px must be finite and > 0");
  if (!glow_profiles.empty()) {
    if (glow_profiles.size() != channels.size())
      return fail("glow_profiles must hold one profile per channel");
    for (const ExpProfile& p : glow_profiles)
      if (!p.IsValid()) return fail("glow_profiles must be valid ExpProfiles");
  } else if (!dipole_medium.empty() && FindMeasuredMedium(dipole_medium) == nullptr) {
    return fail("dipole_medium '" + dipole_medium + "' is not a measured medium of model/dipole.h");
  }
  if (!(glow_power >= 0.0) || !std::isfinite(glow_power))
    return fail("glow_power must be finite and >= 0");
  if (!(stretch >= 1.0) || !std::isfinite(stretch)) return fail("stretch must be finite and >= 1");
  if (!std::isfinite(stretch_angle)) return fail("stretch_angle must be finite");
  if (glow_supersampling < 1 || glow_supersampling > 16)
    return fail("glow_supersampling must be in 1..16");
  if (!std::isfinite(background)) return fail("background must be finite");
  if (!(read_noise >= 0.0) || !std::isfinite(read_noise))
    return fail("read_noise must be finite and >= 0");
  if (!(shot_noise >= 0.0) || !std::isfinite(shot_noise))
    return fail("shot_noise must be finite and >= 0");
  if (!(saturation > 0.0)) return fail("saturation must be > 0");
  return true;
}

std::ostream& operator<<(std::ostream& os, const SpotSceneOptions& o) {
  os << "SpotSceneOptions{" << o.width << "x" << o.height << ", channels";
  for (const std::string& c : o.channels) os << " " << c;
  os << ", pitch_mm=" << o.pixel_pitch_mm << ", reflection=" << o.reflection_power
     << " sigma_px=" << o.reflection_sigma_px << ", glow=";
  if (!o.glow_profiles.empty()) {
    os << o.glow_profiles.size() << " profiles";
  } else {
    os << (o.dipole_medium.empty() ? "none" : o.dipole_medium);
  }
  return os << " x" << o.glow_power << ", stretch=" << o.stretch << "@" << o.stretch_angle
            << ", background=" << o.background << ", read_noise=" << o.read_noise
            << ", shot_noise=" << o.shot_noise << ", saturation=" << o.saturation << "}";
}

double SceneGlowRd(const SpotSceneOptions& scene, int channel, double r_mm, double theta) {
  if (scene.stretch == 1.0) return IsotropicRd(scene, channel, r_mm);
  const double c = std::cos(theta - scene.stretch_angle);
  const double s = std::sin(theta - scene.stretch_angle);
  const double q2 = c * c / (scene.stretch * scene.stretch) + s * s;
  return IsotropicRd(scene, channel, r_mm * std::sqrt(q2)) * q2;
}

void AddReflection(
    const SpotSceneOptions& scene, double spot_x_px, double spot_y_px, double power, Frame* frame) {
  const int channels = frame->num_channels();
  const double sigma = scene.reflection_sigma_px;
  const double amplitude = power * scene.reflection_power;
  // Beyond 8 sigma the Gaussian's mass is below 1e-15 of its total.
  const int x0 = std::max(0, static_cast<int>(std::floor(spot_x_px - 8.0 * sigma)));
  const int x1 = std::min(frame->width - 1, static_cast<int>(std::floor(spot_x_px + 8.0 * sigma)));
  const int y0 = std::max(0, static_cast<int>(std::floor(spot_y_px - 8.0 * sigma)));
  const int y1 = std::min(frame->height - 1, static_cast<int>(std::floor(spot_y_px + 8.0 * sigma)));
  for (int y = y0; y <= y1; ++y) {
    const double my = GaussianMass(y, y + 1.0, spot_y_px, sigma);
    for (int x = x0; x <= x1; ++x) {
      const double v = amplitude * my * GaussianMass(x, x + 1.0, spot_x_px, sigma);
      for (int ch = 0; ch < channels; ++ch) frame->at(x, y, ch) += static_cast<float>(v);
    }
  }
}

Frame RenderSpotFrame(const SpotSceneOptions& scene,
                      double spot_x_px,
                      double spot_y_px,
                      uint64_t seed) {
  std::string why;
  if (!scene.Check(&why)) throw std::invalid_argument("SpotSceneOptions: " + why);
  const int channels = static_cast<int>(scene.channels.size());
  std::vector<double> image(static_cast<size_t>(scene.width) * scene.height * channels,
                            scene.background);
  const bool has_glow = !scene.glow_profiles.empty() || !scene.dipole_medium.empty();
  if (has_glow && scene.glow_power > 0.0) {
    const int n = scene.glow_supersampling;
    const double pitch = scene.pixel_pitch_mm;
    const double scale = scene.glow_power * pitch * pitch / (n * n);
    for (int y = 0; y < scene.height; ++y) {
      for (int x = 0; x < scene.width; ++x) {
        for (int sy = 0; sy < n; ++sy) {
          for (int sx = 0; sx < n; ++sx) {
            const double dx = x + (sx + 0.5) / n - spot_x_px;
            const double dy = y + (sy + 0.5) / n - spot_y_px;
            const double r_mm = pitch * std::hypot(dx, dy);
            const double theta = DirectionAngle(dx, dy);
            for (int ch = 0; ch < channels; ++ch)
              image[(static_cast<size_t>(y) * scene.width + x) * channels + ch] +=
                  scale * SceneGlowRd(scene, ch, r_mm, theta);
          }
        }
      }
    }
  }
  Frame frame = Frame::Zeros(scene.width, scene.height, scene.channels);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<double> read(scene.shot_noise > 0.0 ? image.size() : 0, 0.0);
  for (size_t i = 0; i < image.size(); ++i) {
    double v = image[i];
    if (scene.read_noise > 0.0) {
      const double n = scene.read_noise * normal(rng);
      v += n;
      if (!read.empty()) read[i] = n;
    }
    frame.pixels[i] = static_cast<float>(v);
  }
  AddReflection(scene, spot_x_px, spot_y_px, 1.0, &frame);
  if (scene.shot_noise > 0.0) {
    // Its own stream, so that adding shot noise leaves the read noise's draws as they were.
    std::mt19937_64 shot_rng(seed ^ 0x9e3779b97f4a7c15ULL);
    for (size_t i = 0; i < image.size(); ++i) {
      const double noise_free = frame.pixels[i] - read[i];
      frame.pixels[i] = static_cast<float>(frame.pixels[i] +
                                           scene.shot_noise * std::sqrt(std::max(noise_free, 0.0)) *
                                               normal(shot_rng));
    }
  }
  if (std::isfinite(scene.saturation)) {
    const float sat = static_cast<float>(scene.saturation);
    for (float& v : frame.pixels) v = std::min(v, sat);
  }
  return frame;
}

std::vector<std::array<double, 2>> RasterSpotPositions(const SpotSceneOptions& scene,
                                                       double step_px,
                                                       double jitter_px,
                                                       uint64_t seed) {
  if (!(step_px > 0.0) || !(jitter_px >= 0.0))
    throw std::invalid_argument("RasterSpotPositions: step_px must be > 0 and jitter_px >= 0");
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> jitter(-jitter_px, jitter_px);
  // Inside the frame: [0, size) with a margin that keeps the position strictly below size.
  const double max_x = std::nextafter(static_cast<double>(scene.width), 0.0);
  const double max_y = std::nextafter(static_cast<double>(scene.height), 0.0);
  std::vector<std::array<double, 2>> positions;
  for (double y = 0.5 * step_px; y < scene.height; y += step_px) {
    for (double x = 0.5 * step_px; x < scene.width; x += step_px) {
      const double jx = jitter(rng), jy = jitter(rng);
      positions.push_back({std::clamp(x + jx, 0.0, max_x), std::clamp(y + jy, 0.0, max_y)});
    }
  }
  return positions;
}

}  // namespace lucent
