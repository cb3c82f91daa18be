#pragma once

// An analytic validation scene (`kind: analytic`, docs/analytic.md): the material of
// synth/analytic_material.h seen by the camera of synth/camera.h, written by WriteSweep as a
// standard planar sweep directory, without Monte Carlo. The file's top level:
//
//   kind: analytic          # what makes it an analytic scene
//   seed: 1                 # the fields, the sweep plan and the camera noise
//   laser:     {power: 1.0, sigma_px: 0.6}          # beam power, Gaussian beam sigma in pixels
//   material:  {medium: marble, eta: 1.3, dipole_weight: 0.5, dipole_weight_variation: 0.1,
//               sigma_a_variation: 0.3, sigma_s_variation: 0.2, wavelength_mm: 2.0}
//   anisotropy: {elongation: 1.5, elongation_variation: 0.2, angle_deg: 30,
//                angle_variation_deg: 10}
//   veins:     {medium: skin1, angle_deg: 30, period_mm: 1.0, width_mm: 0.1, turbulence: 0.3,
//               strength: 0.8}
//   texture:   {smooth: 0.1, fine: 0.05, fine_mm: 0.15}
//   decoy:     {sigma_px: 1.2, brightness: 2.0, colour: [1.0, 0.9, 0.7]}
//   camera:    {...}        # CameraOptions (synth/camera.h) except reflection_gain: the
//                           # reflection is physical here, F(0) of eta times the beam power
//   sweep:     {...}        # SweepOptions (synth/sweep_plan.h), bad frames included
//
// Every section but kind is optional. Every problem is a ConfigError naming the file and key.
//
// Units: a frame's value is the exitance / pi averaged over the pixel, for the beam's power
// (RenderSpot's units, synth/camera.h): value = (1 - F) P rho(xo) (G * R)(xo) / pi, integrated
// over the pixel; the first-surface reflection is F P / (pi pitch^2) spread by the beam's
// pixel-integrated Gaussian.

#include "storage/yaml_config.h"
#include "synth/analytic_material.h"
#include "synth/camera.h"
#include "synth/sweep_plan.h"
#include "synth/sweep_writer.h"

#include <array>
#include <cstdint>
#include <ostream>
#include <string>

namespace lucent {

// The laser of an analytic scene.
struct AnalyticLaser {
  // Beam power in the frame's units (> 0).
  double power = 1.0;
  // Standard deviation of the Gaussian beam on the sample in pixels, in (0, 4].
  double sigma_px = 0.6;
};

// What a decoy glint looks like (synth/sweep_writer.h).
struct AnalyticDecoy {
  // Standard deviation of the glint in pixels (> 0).
  double sigma_px = 1.2;
  // The glint's energy relative to the laser's first-surface reflection (> 0).
  double brightness = 2.0;
  // Per-channel factor of its energy, R, G, B (>= 0).
  std::array<double, 3> colour{1.0, 1.0, 1.0};
};

// Everything an analytic scene file says.
struct AnalyticSceneOptions {
  // Seed of the fields, the plan (when the sweep has none of its own) and the camera noise.
  uint64_t seed = 1;
  // The beam.
  AnalyticLaser laser;
  // The material.
  AnalyticMaterialOptions material;
  // The stray glints of decoy frames.
  AnalyticDecoy decoy;
  // The camera model.
  CameraOptions camera;
  // Where the laser goes and which bad frames there are.
  SweepOptions sweep;

  // True when every section passes its own Check(); otherwise says which and why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const AnalyticSceneOptions& scene);

// True when the scene's top level says `kind: analytic`.
bool IsAnalyticScene(const YamlMap& scene);

// Reads an analytic scene from its top-level mapping; ConfigError naming the key when bad.
AnalyticSceneOptions ParseAnalyticScene(const YamlMap& scene);

// The scene with one seed for everything seeded: `lucent synth --seed N`.
AnalyticSceneOptions WithSeed(AnalyticSceneOptions scene, uint64_t seed);

// The material of the scene tabulated over its field, with a margin for off-field spots.
AnalyticMaterial BuildAnalyticMaterial(const AnalyticSceneOptions& scene);

// The exitant subsurface light of the beam centred at (x_px, y_px) (anywhere, also outside the
// field) as a frame of the sweep's size with channels R, G, B: the beam by Gauss-Hermite
// quadrature (4 x 4 nodes near the spot, 3 x 3 or the 4-node degree-3 rule farther), each pixel
// by a grid of 6 x 6, 3 x 3, 2 x 2 or 1 sub-pixel samples by its distance from the spot. r_eff is
// floored at 0.28 sub-pixel sides (the mean of 1/r over a square of side h is 3.53 / h), which
// keeps Burley's integrable 1/r finite. Deterministic; thread-safe.
Frame RenderAnalyticSpot(const AnalyticMaterial& material,
                         const AnalyticSceneOptions& scene,
                         double x_px,
                         double y_px);

// The writer options of the scene: seed, the physical first-surface reflection (F(0) of eta,
// the beam's sigma) and the decoy glint.
SweepWriterOptions AnalyticWriterOptions(const AnalyticSceneOptions& scene);

// Reflection over glow at one spot, per channel: the first-surface reflection in the lit pixel
// over the mean subsurface light of its 8 neighbours (noise-free, before the camera).
std::array<double, 3> ReflectionGlowRatio(const AnalyticMaterial& material,
                                          const AnalyticSceneOptions& scene,
                                          double x_px,
                                          double y_px);

// The parameter fields at the pixel centres (truth/fields.exr): channels sigma_a.R/G/B and
// sigma_s_prime.R/G/B (1/mm), dipole_weight, angle_deg (of u), elongation, rho.R/G/B. A pair's
// parameters are these fields at its midpoint.
Frame AnalyticFieldMaps(const AnalyticMaterial& material, const AnalyticSceneOptions& scene);

// What SynthesizeAnalyticSweep did.
struct AnalyticSweepSummary {
  // The writer's summary.
  SweepWriteSummary sweep;
  // Reflection / glow over the held-out spots (the field's centre when there are none), per
  // channel: median, smallest and largest.
  std::array<double, 3> glow_ratio_median{};
  std::array<double, 3> glow_ratio_min{};
  std::array<double, 3> glow_ratio_max{};
};

std::ostream& operator<<(std::ostream& os, const AnalyticSweepSummary& summary);

// Plans the sweep, tabulates the material and writes the sweep directory with WriteSweep, adding
// truth/scene.yaml (scene_text verbatim), truth/analytic.yaml (the reflection / glow ratios,
// F, the base medium's diffusion lengths, the frame kinds' counts) and truth/fields.exr
// (AnalyticFieldMaps). `writer` supplies threads,
// overwrite and stop; its seed, reflection and decoy come from AnalyticWriterOptions. Throws as
// WriteSweep does.
AnalyticSweepSummary SynthesizeAnalyticSweep(const AnalyticSceneOptions& scene,
                                             const std::string& scene_text,
                                             const std::string& out_dir,
                                             SweepWriterOptions writer,
                                             const SweepProgressFn& progress = {});

}  // namespace lucent
