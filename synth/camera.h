#pragma once

// The camera of the synthetic rig: turns the exitant subsurface light of one laser spot (from
// synth/transport.h's RenderSpot or any other renderer) into the frame a real HDR camera would
// write. Per pixel (x, y) and channel, in this order:
//
//   s    = radiance(x, y) + R(x, y)                 R: first-surface reflection of the spot
//   v    = s * exposure * gain                      expected value in frame units
//   N    ~ Poisson(v * photons_per_unit)            shot noise (exact below 64 photons, the
//   v    = N / photons_per_unit                       Gaussian approximation above)
//   v   += read_noise * z,   z ~ N(0, 1)            read noise
//   v    = saturation           if v >= saturation  clipping of the sensor
//   v    = 0                    if v <  noise_floor black-level clip (0 clips negatives only)
//
// The first-surface reflection is the part of the laser that the surface reflects directly: a
// Gaussian of the beam's width centred on the spot, integrated over each pixel with erf,
//   R(x, y) = energy * Fx(x) * Fy(y),
//   Fx(c)   = (erf((c + 1 - x_px) / (sqrt(2) sigma_px)) - erf((c - x_px) / (sqrt(2) sigma_px))) /
//   2,
// so the lit pixel is bright (and may saturate) as on a real rig; `energy` is the reflection's
// sum over an unbounded frame. In the units of RenderSpot's exit estimator (value = power * flux
// through the pixel / (pi * pixel area), the radiance of a Lambertian emitter; the default
// next-event estimator gives the radiance straight up, within -10 % .. +4 % of it, see
// synth/transport.h) a reflected fraction F (Fresnel at the incidence angle) of the beam power is
// energy = F * power / (pi * pixel_pitch_mm^2): SpotReflectionEnergy below (times the camera's
// reflection_gain).
//
// Worked example: a spot at (10.5, 7.5) with sigma_px = 0.5 puts Fx(10) = erf(1/sqrt(2)) =
// 0.6827 of the energy's x-share into column 10, so 0.466 of the energy into pixel (10, 7).
//
// Noise is deterministic per seed and counter-based: the random numbers of pixel i, channel ch
// are a hash of (seed, i, ch), so frames come out bit-identical whatever the thread count or
// the order in which frames are rendered.

#include "storage/exr_io.h"
#include "storage/frame.h"

#include <cstdint>
#include <ostream>
#include <string>

namespace lucent {

// The camera model's settings.
struct CameraOptions {
  // Exposure factor applied to the incoming light (> 0).
  double exposure = 1.0;
  // Gain from exposed light to frame units (> 0).
  double gain = 1.0;
  // Photons per frame unit of the output; the shot noise's variance is v / photons_per_unit
  // (0 = no shot noise).
  double photons_per_unit = 1e4;
  // Standard deviation of the read noise in frame units (>= 0).
  double read_noise = 0.0;
  // Black-level clip in frame units: values below it are written as 0 (>= 0).
  double noise_floor = 0.0;
  // Values at or above it are written as it (> noise_floor; at most 65504 for half output).
  double saturation = 65504.0;
  // Pixel type of the written frames.
  ExrPixelType output = ExrPixelType::kFloat;
  // Adds the direct first-surface reflection of the laser spot.
  bool first_surface = true;
  // Multiplies the first-surface reflection's energy (>= 0). 1 is a smooth dielectric seen in
  // its mirror direction (Fresnel's reflectance, ~2 % for eta 1.3); a real rig's lit pixel is
  // far brighter than the glow around it (a rough surface's specular lobe, the laser's power
  // density), which is what locates the spot to a fraction of a pixel. Scenes set it so.
  double reflection_gain = 1.0;
  // Turns every noise source off (shot and read noise), for the noise-free twin of a sweep;
  // clipping stays.
  bool noise_free = false;

  // True when every field is in range; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const CameraOptions& options);

// The direct reflection of the laser spot off the first surface.
struct SpotReflection {
  // Centre of the spot in pixels of the frame (pixel (c, r) covers [c, c+1) x [r, r+1)).
  double x_px = 0.0;
  double y_px = 0.0;
  // Standard deviation of the Gaussian spot in pixels (0 = all in the pixel holding the centre).
  double sigma_px = 0.5;
  // Sum of the reflection's pixel values over an unbounded frame, in radiance units (before
  // exposure and gain); the same in every channel.
  double energy = 0.0;
};

std::ostream& operator<<(std::ostream& os, const SpotReflection& spot);

// energy = fresnel * power / (pi * pixel_pitch_mm^2): the reflection energy in RenderSpot's units
// for a reflected fraction `fresnel` of a beam of `power`.
double SpotReflectionEnergy(double fresnel, double power, double pixel_pitch_mm);

// The reflection's value in pixel (x, y): energy * Fx(x) * Fy(y) of the header comment.
double SpotReflectionAt(const SpotReflection& spot, int x, int y);

// What the camera did to one frame.
struct CameraStats {
  // Values written as the saturation value.
  int64_t saturated = 0;
  // Values written as 0 by the black-level clip.
  int64_t clipped_black = 0;
};

std::ostream& operator<<(std::ostream& os, const CameraStats& stats);

// The frame the camera writes for this radiance (same size, origin and channels) and this spot;
// deterministic for (radiance, spot, options, seed). Options must pass Check(). Fills *stats
// when not null. Non-finite radiance stays non-finite.
Frame ApplyCamera(const Frame& radiance,
                  const SpotReflection& spot,
                  const CameraOptions& options,
                  uint64_t seed,
                  CameraStats* stats = nullptr);

}  // namespace lucent
