#pragma once

// Synthetic laser-spot frames with known truth, for the tests of nodes/ and graph/ (the library
// `lucent_nodes_fixtures`; the product never links it). A frame is what a camera sees of a flat
// translucent sample lit by a narrow beam at sub-pixel position (x_s, y_s) in SPEC.md §1 pixel
// units (pixel (c, r) covers [c, c+1) x [r, r+1), centre (c + 0.5, r + 0.5)):
//
//   I_ch(c, r) = background
//              + reflection_power * int_pixel G(x - x_s, y - y_s; reflection_sigma_px) dx dy
//              + glow_power * pitch^2 * Rd_ch(|xo - xi| in mm, theta)        (pixel centre xo)
//              + N(0, read_noise^2) + N(0, shot_noise^2 * max(I, 0))
//   then clipped to saturation when that is finite.
//
// G is a unit-integral Gaussian (the first-surface reflection, integrated exactly over the
// pixel with erf); Rd_ch is an ExpProfile per channel (Eq. 1) or the better dipole (B7 of
// model/dipole.h) of a measured medium (Jensen et al. 2001), evaluated at the pixel centre by default
// (so the samples equal the model there, which is what recovery tests compare against) or
// averaged over glow_supersampling^2 points of the pixel. Anisotropy as in synth/profile_set.h:
//
//   Rd_ch(r, theta) = Rd_ch_iso(r q(theta)) q(theta)^2,
//   q(theta)^2 = cos^2(theta - phi) / a^2 + sin^2(theta - phi),   a = stretch >= 1,
//
// so the glow reaches a times farther along phi and the total reflectance is kept. The glow is
// point-symmetric about the spot, so it must not move the detected centre.
//
// The noise floor of these frames, in the sense of the manifest's `noise_floor`, is read_noise.
//
// Worked example: 16 x 16, one channel, reflection_power 1, sigma 0.7 px, spot at (8, 8) (a
// pixel corner), no glow, no noise: the four pixels around the corner hold 0.1793 each.

#include "model/exp_profile.h"
#include "storage/frame.h"

#include <array>
#include <cstdint>
#include <limits>
#include <ostream>
#include <string>
#include <vector>

namespace lucent {

// Everything about a synthetic scene except the spot position and the noise seed.
struct SpotSceneOptions {
  // Frame size in pixels.
  int width = 48;
  int height = 48;
  // Channel names, 1 to 3 ("R", "G", "B" or "Y").
  std::vector<std::string> channels{"R", "G", "B"};
  // Camera pixel size on the sample surface in mm.
  double pixel_pitch_mm = 0.1;
  // Integral of the first-surface reflection over the image, in frame units x pixels.
  double reflection_power = 1.0;
  // Standard deviation of the Gaussian reflection in pixels.
  double reflection_sigma_px = 0.8;
  // Subsurface glow per channel (Eq. 1); empty: use dipole_medium (or no glow if that is empty).
  std::vector<ExpProfile> glow_profiles;
  // Measured medium (model/dipole.h) whose better dipole is the glow when glow_profiles is empty
  // ("marble", "apple", "skin1", "whole milk", "ketchup"); channel ch uses the medium's channel
  // ch (a single "Y" channel uses green). Empty: no glow.
  std::string dipole_medium;
  // Scale of the glow: frame value = glow_power * pitch^2 * Rd (Rd in 1/mm^2).
  double glow_power = 1.0;
  // Stretch a >= 1 of the glow along stretch_angle (1 = isotropic).
  double stretch = 1.0;
  // Direction phi of the stretch in radians, in pixel axes (y down).
  double stretch_angle = 0.0;
  // The glow is averaged over n x n points of each pixel; 1 = the value at the pixel centre.
  int glow_supersampling = 1;
  // Constant offset added to every pixel (dark level), in frame units.
  double background = 0.0;
  // Standard deviation of the Gaussian read noise added to every pixel, in frame units.
  double read_noise = 0.0;
  // Shot-like noise: N(0, shot_noise^2 * max(I, 0)) added to every value I (reflection, glow
  // and background), in frame units^(1/2); 0 = none (and the read noise's draws unchanged).
  double shot_noise = 0.0;
  // Values are clipped to this (the camera's saturation); infinity = never saturates.
  double saturation = std::numeric_limits<double>::infinity();

  // True when every field is in range; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const SpotSceneOptions& options);

// The noise-free glow of channel ch at distance r_mm in direction theta (1/mm^2), i.e. the
// truth that a fit of the binned samples should recover (before glow_power * pitch^2).
double SceneGlowRd(const SpotSceneOptions& scene, int channel, double r_mm, double theta);

// Renders one frame with the spot at (spot_x_px, spot_y_px); `seed` drives the read noise.
// Throws std::invalid_argument when the options fail Check().
Frame RenderSpotFrame(const SpotSceneOptions& scene,
                      double spot_x_px,
                      double spot_y_px,
                      uint64_t seed);

// Adds a second spot (reflection only, `power` times the scene's reflection_power) to a frame,
// for the two-spot tests.
void AddReflection(
    const SpotSceneOptions& scene, double spot_x_px, double spot_y_px, double power, Frame* frame);

// Spot positions {x_px, y_px} of a raster sweep over the scene's frame: a grid with step_px
// spacing starting at step_px / 2, row by row, each moved by a uniform jitter in
// [-jitter_px, jitter_px] per axis (seeded) and kept inside the frame.
std::vector<std::array<double, 2>> RasterSpotPositions(const SpotSceneOptions& scene,
                                                       double step_px,
                                                       double jitter_px,
                                                       uint64_t seed);

}  // namespace lucent
