#pragma once

// A built-in synthetic material patch with known truth, sampled as a camera would see it around
// each lit point: the demo's data, and a fixture for tests that need lit points before
// `lucent synth` exists. It is model-based, not a light-transport simulation: the truth at a lit
// point is the better dipole (model/dipole.h) of a measured medium (Jensen et al. 2001) whose
// coefficients vary over the patch along marble-like veins, and whose profile is stretched
// along the vein direction, so the material is heterogeneous and anisotropic:
//
//   Rd_ch(r, theta) = BetterDipoleRd(medium_ch(x, y), r * q(theta)) * q(theta)^2,
//   q(theta)^2 = cos^2(theta - phi) / a^2 + sin^2(theta - phi),
//
// with stretch a(x, y) >= 1 along the vein angle phi (q = 1 everywhere is isotropic; the q^2
// factor keeps the total reflectance). Samples are the pixel centres within radius_px of the
// lit pixel, without the lit pixel itself, above the noise floor of the dynamic range, with
// lognormal noise.

#include "model/dipole.h"
#include "model/exp_fitter.h"

#include <array>
#include <cstdint>
#include <ostream>
#include <string>
#include <vector>

namespace lucent {

// Options of the built-in profile set.
struct ProfileSetOptions {
  // Lit points across and down the patch.
  int points_x = 12;
  int points_y = 12;
  // Spacing of the lit points in mm.
  double point_spacing_mm = 0.5;
  // Camera pixel size on the sample in mm.
  double pixel_pitch_mm = 0.1;
  // Samples are the pixels within this many pixels of the lit pixel.
  int radius_px = 30;
  // Standard deviation of the lognormal sample noise.
  double noise = 0.02;
  // Samples below peak / dynamic_range are under the noise floor and dropped.
  double dynamic_range = 1e4;
  // Name of the base medium in Jensen et al.'s table (model/dipole.h MeasuredMedia).
  std::string medium = "marble";
  // Largest stretch a of the profile along the veins (1 = isotropic).
  double max_stretch = 1.6;
  // Seed of the vein pattern and the noise.
  uint64_t seed = 1;

  // True when every field is in range; otherwise says why.
  bool Check(std::string* why) const;
};

// One lit point of the set: its samples and the truth that generated them.
struct ProfileSetPoint {
  // Position of the lit point on the patch in mm.
  double x_mm = 0.0;
  double y_mm = 0.0;
  // The medium of each channel (R, G, B) at this point.
  std::array<Medium, 3> medium;
  // Stretch a (>= 1) and its direction phi in radians.
  double stretch = 1.0;
  double stretch_angle = 0.0;
  // The measured samples (3 channels, directions filled).
  PointSamples samples;

  // The noise-free truth for one channel at distance r_mm in direction theta.
  double TruthRd(int channel, double r_mm, double theta) const;
};

std::ostream& operator<<(std::ostream& os, const ProfileSetPoint& point);

// Builds the set; options must pass Check().
std::vector<ProfileSetPoint> MakeProfileSet(const ProfileSetOptions& options);

}  // namespace lucent
