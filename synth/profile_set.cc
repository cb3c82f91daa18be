#include "synth/profile_set.h"

#include <cmath>
#include <random>

namespace lucent {
namespace {

// Smooth veins in [0, 1]: ridges of a warped sinusoid, as in procedural marble.
double Vein(double x_mm, double y_mm, double phase) {
  const double warp = 0.6 * std::sin(1.3 * x_mm + phase) + 0.4 * std::sin(2.1 * y_mm - phase);
  const double s = std::sin(1.7 * (x_mm + 0.8 * y_mm) + 2.0 * warp);
  return std::pow(1.0 - std::abs(s), 3.0);
}

}  // namespace

bool ProfileSetOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (points_x < 1 || points_y < 1) return fail("points_x and points_y must be at least 1");
  if (!(point_spacing_mm > 0.0)) return fail("point_spacing_mm must be > 0");
  if (!(pixel_pitch_mm > 0.0)) return fail("pixel_pitch_mm must be > 0");
  if (radius_px < 2) return fail("radius_px must be at least 2");
  if (!(noise >= 0.0 && noise < 1.0)) return fail("noise must be in [0, 1)");
  if (!(dynamic_range > 1.0)) return fail("dynamic_range must be > 1");
  if (FindMeasuredMedium(medium) == nullptr) return fail("unknown medium '" + medium + "'");
  if (!(max_stretch >= 1.0 && max_stretch <= 4.0)) return fail("max_stretch must be in [1, 4]");
  return true;
}

double ProfileSetPoint::TruthRd(int channel, double r_mm, double theta) const {
  const double c = std::cos(theta - stretch_angle), s = std::sin(theta - stretch_angle);
  const double q2 = c * c / (stretch * stretch) + s * s;
  return BetterDipoleRd(medium[channel], r_mm * std::sqrt(q2)) * q2;
}

std::ostream& operator<<(std::ostream& os, const ProfileSetPoint& p) {
  return os << "ProfileSetPoint{(" << p.x_mm << ", " << p.y_mm << ") mm, G " << p.medium[1]
            << ", stretch " << p.stretch << " at " << p.stretch_angle << " rad, "
            << p.samples.size() << " samples}";
}

std::vector<ProfileSetPoint> MakeProfileSet(const ProfileSetOptions& options) {
  const MeasuredMedium& base = *FindMeasuredMedium(options.medium);
  std::mt19937_64 rng(options.seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  const double phase = std::uniform_real_distribution<double>(0.0, kTwoPi)(rng);
  std::vector<ProfileSetPoint> points;
  points.reserve(static_cast<size_t>(options.points_x) * options.points_y);
  for (int j = 0; j < options.points_y; ++j) {
    for (int i = 0; i < options.points_x; ++i) {
      ProfileSetPoint p;
      p.x_mm = i * options.point_spacing_mm;
      p.y_mm = j * options.point_spacing_mm;
      const double v = Vein(p.x_mm, p.y_mm, phase);
      // Veins scatter more and absorb more, and stretch the light along themselves.
      for (int ch = 0; ch < 3; ++ch) {
        p.medium[ch] = base.Channel(ch);
        p.medium[ch].sigma_s_per_mm *= 1.0 + 1.5 * v;
        p.medium[ch].sigma_a_per_mm *= 1.0 + 8.0 * v;
      }
      p.stretch = 1.0 + (options.max_stretch - 1.0) * v;
      p.stretch_angle = std::fmod(0.6 + 0.3 * std::sin(p.x_mm - p.y_mm + phase) + kTwoPi, kTwoPi);

      PointSamples& s = p.samples;
      s.num_channels = 3;
      const int rad = options.radius_px;
      double peak = 0.0;
      for (int ch = 0; ch < 3; ++ch)
        peak = std::max(peak, p.TruthRd(ch, options.pixel_pitch_mm, 0.0));
      const double floor = peak / options.dynamic_range;
      for (int dy = -rad; dy <= rad; ++dy) {
        for (int dx = -rad; dx <= rad; ++dx) {
          if ((dx == 0 && dy == 0) || dx * dx + dy * dy > rad * rad) continue;
          const double r = options.pixel_pitch_mm * std::hypot(dx, dy);
          const double theta = DirectionAngle(dx, dy);
          std::array<double, 3> value;
          bool above = true;
          for (int ch = 0; ch < 3; ++ch) {
            value[ch] = p.TruthRd(ch, r, theta) * std::exp(options.noise * gauss(rng));
            above = above && value[ch] > floor;
          }
          if (!above) continue;
          s.r_mm.push_back(r);
          s.theta.push_back(theta);
          s.value.insert(s.value.end(), value.begin(), value.end());
        }
      }
      points.push_back(std::move(p));
    }
  }
  return points;
}

}  // namespace lucent
