#pragma once

// Ground truth of a synthetic sweep under extended light: what the sample looks like lit
// uniformly (`lucent render RUN.h5 --diffuse`) or by an irradiance pattern (`lucent render
// RUN.h5 --pattern IRR.exr`), so that those renders can be scored as the held-out spots are.
//
// The unit (the same as `lucent render`'s). Irradiance is measured in beam powers per pixel
// area: E = 1 is the sweep's laser power (laser.power) spread over each pixel of the field; an
// irradiance image holds one value E(c, r) per pixel. A truth image is, with the sweep's camera
// (the same exposure and gain), noise-free and without clipping at saturation or the noise floor,
// the superposition of the noise-free frames of a laser spot at every pixel, weighted by E:
//
//   T(xo) = sum over every pixel (c, r) of the field of E(c, r) * S((c + 0.5, r + 0.5); xo)
//
// where S(x; xo) = exposure * gain * (RenderSpot(spot centred at x)(xo) + R(x; xo)) is the
// noise-free frame of a laser spot of the sweep (its beam, estimator and transport options):
// its subsurface light and its first-surface reflection R (synth/camera.h; none when the
// camera's first_surface is off). The held-out truth frames are the same S, so the diffuse and
// pattern truths and the held-out spots are scored against one convention: what the camera sees.
// The model has no term for the reflection, but the samples beyond the lit pixel hold what of it
// spills there and the fit learns it, as on a real rig; leaving it out of the truth made the
// default scene's diffuse render 5x its truth (reflection_gain 50: ~80 % of the light).
// So the diffuse truth (E = 1) is exactly the sum of the noise-free spot frames over every
// lit-point grid position (the pixel centres), light entering outside the field not included.
// This is the default, truth.pixel_centres: true. With pixel_centres: false the spots sit
// uniformly within their pixels instead, the continuous irradiance:
//
//   T(xo) = (1 / pitch^2) * integral over the field of E(x) S(x; xo) dx.
//
// The two differ by where inside each pixel the spot sits (the midpoint rule): on truth_test's
// slab (beam sigma 0.4 px, mean free path 1.8 px) by 3 % RMS over the pixels, the centres
// brighter, since a spot on its pixel's centre puts the most light into that pixel.
//
// The reflection part is analytic: sum over pixels of E(c, r) * R((c + 0.5, r + 0.5); xo), or
// with pixel_centres: false the mean of R over a 16 x 16 grid of spot positions in each pixel.
//
// How the subsurface part is made exact by construction (RenderIrradiance of
// synth/transport.h): each path draws a pixel with probability E(c, r) / sum E (uniformly for the
// diffuse truth: importance sampling, every path of the same weight) and centres the beam on the
// pixel's centre (or on a uniform point in it), then goes on exactly as a laser spot's path: the
// beam's Gaussian profile offset, its direction of incidence and its Fresnel transmission, the same
// random walk and estimator; the frame is scaled by power * sum E / (paths * pixel area * pi).
//
// Written by `lucent synth` (SynthesizeSweep) into the sweep's truth/ folder, inside the
// writer's temporary directory, so an interrupted synth leaves none of it:
//
//   truth/diffuse.exr                      T under E = 1 (scene truth.diffuse)
//   truth/diffuse_irradiance.exr           E = 1 everywhere
//   truth/pattern_NAME.exr                 T under pattern NAME (scene truth.patterns)
//   truth/pattern_NAME_irradiance.exr      its E, the input of `lucent render --pattern`
//
// All FLOAT, the sweep's size and channels; an irradiance image holds the same E in every
// channel. Built-in patterns (E in {0, 1}):
//   edge     the half-plane shadow edge: pixels with column c < width / 2 (rounded down) lit;
//   stripes  vertical stripes of 4 px: pixels with (c / 2) even lit (columns 0-1, 4-5, ...).
// Any other entry of truth.patterns is the path of an irradiance EXR (a relative one is resolved
// against the scene file's folder, as volume.path is) of the sweep's size; its pattern NAME is the
// file's stem. It has one channel, or several that are equal in every pixel (the light is grey); a
// file that cannot be read, has another size, or holds a negative, non-finite or all-zero
// irradiance is a DataError naming the file.
//
// Scene section (configs/scenes/*.yaml; absent = no truth images):
//   truth:
//     diffuse: true            # render truth/diffuse.exr
//     patterns: [edge]         # built-in names or EXR paths
//     paths: 1000000           # paths per truth image
//     pixel_centres: true      # spots on the pixel centres (false: the continuous irradiance)
//
// Worked example (truth_test's slab): laser power 2, exposure 1.5, gain 2, a 6 x 6 px field of
// 0.25 mm. The 36 noise-free spot frames at the pixel centres, times exposure * gain, sum to
// ~188 over the field (~5.2 each); the diffuse truth image sums to the same ~188 (and its
// pixels match the summed frames' to the 1 % Monte Carlo noise); with pixel_centres: false it
// sums to ~184. A pattern lighting only pixel (2, 3) with E = 1 is that one spot's frame.

#include "storage/frame.h"
#include "storage/yaml_config.h"
#include "synth/camera.h"
#include "synth/transport.h"
#include "synth/volume.h"

#include <atomic>
#include <cstdint>
#include <ostream>
#include <string>
#include <vector>

namespace lucent {

// Which truth images a synth renders (the scene's `truth:` section).
struct TruthOptions {
  // Render the diffuse truth (E = 1 over the field).
  bool diffuse = false;
  // Patterns to render: "edge", "stripes" or the path of an irradiance EXR.
  std::vector<std::string> patterns;
  // Paths traced per truth image; >= 1.
  uint64_t paths = 1000000;
  // Centre each path's beam on its pixel's centre (the sum over the lit-point grid); false: on a
  // uniform point in the pixel (the continuous irradiance).
  bool pixel_centres = true;

  // True when every field is in range and the pattern names are usable; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const TruthOptions& options);

// Reads a scene's `truth:` section (keys as the fields); ConfigError naming the key when bad.
TruthOptions ParseTruthOptions(const YamlMap& section);

// One irradiance pattern on the field.
struct TruthPattern {
  // The NAME of truth/pattern_NAME.exr.
  std::string name;
  // Irradiance per pixel in beam powers per pixel area (IrradianceSource::per_pixel).
  IrradianceSource irradiance;
};

std::ostream& operator<<(std::ostream& os, const TruthPattern& pattern);

// The pattern of a truth.patterns entry on a width x height field: a built-in one, or the EXR
// file read and checked (DataError naming the file when bad).
TruthPattern LoadTruthPattern(const std::string& entry, int width, int height);

// The irradiance as an image of that size with these channels (the same value in each).
Frame IrradianceImage(const IrradianceSource& irradiance,
                      int width,
                      int height,
                      const std::vector<std::string>& channels);

// The truth image under this irradiance (see the header comment): RenderIrradiance with the
// frames' laser and transport options but `paths` paths, `threads` threads and no early
// stopping, times the camera's exposure * gain. Deterministic for its arguments whatever `threads`.
Frame RenderTruth(const Volume& volume,
                  const LaserOptions& laser,
                  const TransportOptions& transport,
                  const CameraOptions& camera,
                  const SpotGeometry& field,
                  const IrradianceSource& irradiance,
                  uint64_t paths,
                  int threads,
                  uint64_t seed);

// Adds to *image (the field's size; every channel alike) the first-surface reflection of the
// truth under this irradiance: scale * sum over pixels (c, r) of E(c, r) * SpotReflectionAt of a
// spot at the pixel's centre (irradiance.pixel_centres) or averaged over the pixel, with the
// spot's sigma_px and energy (its x_px, y_px are ignored). Nothing when energy is 0.
void AddTruthReflection(const IrradianceSource& irradiance,
                        const SpotReflection& reflection,
                        double scale,
                        Frame* image);

// Renders and writes every truth image that `options` asks for into truth_dir (file names as in
// the header comment), the patterns already loaded; `reflection` is the sweep's first-surface
// reflection (sigma_px, energy; SweepWriterOptions), added when camera.first_surface is on. Image k
// (0 = diffuse, then the patterns in order) gets the seed derived from (seed, k). Returns early,
// with what was written, when *stop becomes true (checked between images). Throws DataError when a
// file cannot be written.
void WriteTruthImages(const std::string& truth_dir,
                      const TruthOptions& options,
                      const std::vector<TruthPattern>& patterns,
                      const Volume& volume,
                      const LaserOptions& laser,
                      const TransportOptions& transport,
                      const CameraOptions& camera,
                      const SpotReflection& reflection,
                      const SpotGeometry& field,
                      int threads,
                      uint64_t seed,
                      const std::atomic<bool>* stop);

}  // namespace lucent
