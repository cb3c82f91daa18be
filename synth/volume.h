#pragma once

// The scattering volume of a synthetic scene (issue 3): a slab of material under the flat surface
// z = 0 (material at z < 0), of thickness thickness_mm or semi-infinite, with relative index of
// refraction eta. Its properties are per-voxel grids: scattering sigma_s and absorption sigma_a
// per colour channel (1/mm) and the Henyey-Greenstein mean cosine g.
//
// Coordinates are millimetres on the sample: x to the right and y down as the image axes of
// SPEC.md §1 (x_mm = x_px * pixel_pitch_mm), z up. The grid covers
// [origin_x, origin_x + extent_x) x [origin_y, origin_y + extent_y) x [-extent_z, 0); outside it
// the material continues with the value of the nearest voxel (the slab is laterally unbounded), so
// a scene's grid must reach as far as its light does (synth/scene.h VolumeCoversItsLight: three
// diffusion lengths beyond the field, checked when the scene is read).
//
// Generators (all seeded and deterministic: same options, same volume):
//   homogeneous  one medium everywhere;
//   veins        marble: a base medium crossed by sheets of a second medium where the phase
//                u / period + turbulence * noise lies within width / 2 of a half-integer; u runs
//                across the preferred direction and the noise is fractal value noise stretched
//                along it, so the subsurface highlight is elongated along the veins;
//   layered      a layer of the second medium of layer_thickness_mm over a bulk of the first;
//   inclusions   random spheres of the second medium inside the first;
//   file         a .vdb written by Volume::Save (or by hand with the same grid names).
// OpenVDB stays in storage/vdb_volume.cc (the .vdb files): Volume is a pimpl that keeps a
// compact dense copy for sampling (a palette of distinct voxels and a bricked index, see
// synth/scene_volumes.h), which transport_benchmark measured faster than a ValueAccessor.

#include "storage/yaml_config.h"

#include <array>
#include <cstdint>
#include <memory>
#include <ostream>
#include <string>
#include <string_view>
#include <vector>

namespace lucent {

// One homogeneous medium: a named one of Jensen et al.'s table (model/dipole.h) or explicit
// coefficients.
struct MediumOptions {
  // Name of a medium of Jensen et al.'s table (model/dipole.h MeasuredMedia: "marble", "apple",
  // "skin1", "whole milk", "ketchup", "potato", ...), or empty
  // when the coefficients were given explicitly; informative only once resolved.
  std::string name;
  // Scattering coefficient sigma_s per channel in 1/mm (1 or 3 values, >= 0).
  std::vector<double> sigma_s_per_mm;
  // Absorption coefficient sigma_a per channel in 1/mm (as many values as sigma_s, >= 0).
  std::vector<double> sigma_a_per_mm;
  // Henyey-Greenstein mean cosine g in (-1, 1).
  double g = 0.0;

  // True when the coefficients are consistent and in range; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const MediumOptions& medium);

// The medium of Jensen et al.'s table (model/dipole.h) with this name, with g; the table gives sigma_s' so that
// sigma_s = sigma_s' / (1 - g) keeps the reduced coefficient. Throws ConfigError("NAME: unknown
// medium ...") for another name.
MediumOptions NamedMedium(std::string_view name, double g = 0.0);

// Which procedural generator builds the volume.
enum class VolumeGenerator { kHomogeneous, kVeins, kLayered, kInclusions, kFile };

// "homogeneous", "veins", "layered", "inclusions" or "file".
std::string_view VolumeGeneratorName(VolumeGenerator generator);

// Parameters of the veins generator.
struct VeinsOptions {
  // Direction of the veins in the image plane, degrees from the +x axis towards +y.
  double angle_deg = 30.0;
  // Distance between neighbouring veins across their direction in mm.
  double period_mm = 2.5;
  // Fraction of each period filled by the vein medium, in (0, 1).
  double width = 0.3;
  // Amplitude of the noise displacement in periods (0 = straight parallel veins).
  double turbulence = 0.6;
  // Feature size of the noise across the veins in mm.
  double noise_scale_mm = 2.0;
  // The noise is stretched by this factor along the vein direction (>= 1).
  double stretch = 4.0;
  // Octaves of fractal noise (1..8).
  int octaves = 4;
};

// Parameters of the layered generator.
struct LayeredOptions {
  // Thickness of the top layer (second medium) in mm; the first medium fills the rest.
  double layer_thickness_mm = 0.2;
};

// Parameters of the inclusions generator.
struct InclusionsOptions {
  // Number of spheres of the second medium.
  int count = 40;
  // Their radii are uniform in [min_radius_mm, max_radius_mm].
  double min_radius_mm = 0.2;
  double max_radius_mm = 0.6;
};

// Everything that defines a volume; the keys of a scene's `volume:` section mirror the fields.
struct VolumeOptions {
  // Which generator builds the volume.
  VolumeGenerator generator = VolumeGenerator::kHomogeneous;
  // The (base) medium.
  MediumOptions medium = NamedMedium("marble");
  // The second medium: the veins, the top layer or the inclusions.
  MediumOptions second_medium = NamedMedium("ketchup");
  // Relative index of refraction of the material, in [1, 2.5].
  double eta = 1.3;
  // Thickness of the slab in mm; 0 means semi-infinite.
  double thickness_mm = 0.0;
  // Edge of one voxel in mm.
  double voxel_mm = 0.05;
  // Size of the grid in mm: x, y and depth (z from -extent_mm[2] to 0).
  std::array<double, 3> extent_mm = {12.8, 12.8, 4.0};
  // Corner of the grid on the surface in mm (x, y).
  std::array<double, 2> origin_mm = {0.0, 0.0};
  // Seed of the procedural generators.
  uint64_t seed = 1;
  // Per-generator parameters (only the selected generator's are used).
  VeinsOptions veins;
  LayeredOptions layered;
  InclusionsOptions inclusions;
  // The .vdb of the `file` generator (relative paths are resolved against the scene file).
  std::string path;

  // True when every field is in range; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const VolumeOptions& options);

// Reads a scene's `volume:` section. A medium is a name (`medium: marble`) or a mapping
// (`medium: {sigma_s: [..], sigma_a: [..], g: 0.1}` or `{name: apple, g: 0.5}`). Throws
// ConfigError naming the key for unknown keys, wrong types, negative coefficients, g outside
// (-1, 1), an unknown medium or generator, and a `file` whose .vdb cannot be read.
VolumeOptions ParseVolumeOptions(const YamlMap& section);

// The scattering properties at one point, for one channel.
struct VolumeSample {
  // Extinction sigma_t = sigma_s + sigma_a in 1/mm.
  double sigma_t_per_mm = 0.0;
  // Single-scattering albedo sigma_s / sigma_t (0 where sigma_t = 0).
  double albedo = 0.0;
  // Henyey-Greenstein mean cosine.
  double g = 0.0;
};

std::ostream& operator<<(std::ostream& os, const VolumeSample& sample);

// A built volume: immutable, cheap to copy (shared), safe to sample from many threads.
class Volume {
 public:
  // Builds the volume of the options (which must pass Check()); throws DataError when the
  // `file` generator's .vdb is unreadable or lacks the grids.
  static Volume Build(const VolumeOptions& options);

  // Writes the grids sigma_s_<CH>, sigma_a_<CH> per channel and g into DIR/volume.vdb and returns
  // that path; throws DataError when it cannot be written.
  std::string Save(const std::string& dir) const;

  // Number of colour channels (1 or 3) and their names ("Y" or "R", "G", "B").
  int num_channels() const;
  std::vector<std::string> channel_names() const;
  // True when every voxel has the same properties (closed-form free flights).
  bool homogeneous() const;
  // True when channel a and channel b have identical properties everywhere (one walk serves both).
  bool same_channels(int a, int b) const;
  // Relative index of refraction and slab thickness in mm (0 = semi-infinite).
  double eta() const;
  double thickness_mm() const;
  // The largest extinction of a channel anywhere: the majorant of delta tracking.
  double max_sigma_t_per_mm(int channel) const;
  // The smallest effective transport coefficient sqrt(3 sigma_a sigma_t') of a channel anywhere
  // (a lower bound on how fast diffuse light decays with distance).
  double min_sigma_tr_per_mm(int channel) const;
  // The box the grid's voxels cover in mm (from the file for the `file` generator): x in
  // [x0, x1), y in [y0, y1), z from z0 (< 0) up to the surface; beyond it the outermost voxels
  // repeat. A homogeneous volume has no grid (its box is a single voxel).
  struct GridBox {
    double x0, y0, z0, x1, y1;
  };
  GridBox grid_box() const;
  // Properties of a channel at (x, y, z) in mm, z <= 0 (nearest voxel, clamped to the grid).
  VolumeSample Sample(int channel, double x_mm, double y_mm, double z_mm) const;
  // The options it was built from.
  const VolumeOptions& options() const;

  // The dense grids (synth/volume.cc); the transport reads them directly.
  struct Impl;
  const Impl& impl() const { return *impl_; }

 private:
  explicit Volume(std::shared_ptr<const Impl> impl);
  std::shared_ptr<const Impl> impl_;
};

std::ostream& operator<<(std::ostream& os, const Volume& volume);

}  // namespace lucent
