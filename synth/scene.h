#pragma once

// A synthetic scene (configs/scenes/*.yaml): everything `lucent synth` needs to build a volume,
// simulate the laser sweep through it and write the sweep directory. The file's top level has
// one section per stage, whose keys mirror the Options fields, and an optional seed:
//
//   seed: 1                 # seeds the per-frame light transport and camera noise
//   volume:    {...}        # VolumeOptions    (synth/volume.h, ParseVolumeOptions)
//   laser:     {...}        # LaserOptions     (synth/transport.h, ParseLaserOptions)
//   transport: {...}        # TransportOptions (synth/transport.h, ParseTransportOptions)
//   camera:                 # CameraOptions    (synth/camera.h)
//     exposure: 1.0
//     gain: 1.0
//     photons_per_unit: 1e4
//     read_noise: 1e-4
//     noise_floor: 0
//     saturation: 65504
//     output: half          # half | float
//     first_surface: true
//     noise_free: false
//   sweep:                  # SweepOptions     (synth/sweep_plan.h)
//     width_px: 32          # ... every field of SweepOptions by its name
//   truth:                  # TruthOptions     (synth/truth.h): diffuse and pattern truth
//     diffuse: true
//     patterns: [edge]
//     paths: 1000000
//
// Every section is optional (absent = the defaults). A scene is configuration: every problem is a
// ConfigError (exit status 2) whose message names the file and the key, raised before any work:
//   "scene.yaml: key 'camera.exposure': expected a number, got 'bright'"
//   "scene.yaml: key 'sweep.step': unknown key"
//   "scene.yaml: camera: saturation must be at most 65504 for half output"

#include "storage/sweep_manifest.h"
#include "storage/yaml_config.h"
#include "synth/camera.h"
#include "synth/sweep_plan.h"
#include "synth/sweep_writer.h"
#include "synth/transport.h"
#include "synth/truth.h"
#include "synth/volume.h"

#include <atomic>
#include <cstdint>
#include <ostream>
#include <string>

namespace lucent {

// Everything a scene file says.
struct SceneOptions {
  // Seed of the per-frame seeds (light transport and camera noise).
  uint64_t seed = 1;
  // The material volume.
  VolumeOptions volume;
  // The laser beam.
  LaserOptions laser;
  // How the light transport runs.
  TransportOptions transport;
  // The camera model.
  CameraOptions camera;
  // Where the laser goes.
  SweepOptions sweep;
  // Which truth images under extended light to render (none by default).
  TruthOptions truth;

  // True when every section passes its own Check(); otherwise says which and why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const SceneOptions& scene);

// Reads a scene's `camera:` section; ConfigError naming the key when bad.
CameraOptions ParseCameraOptions(const YamlMap& section);

// Reads a scene's `sweep:` section; ConfigError naming the key when bad.
SweepOptions ParseSweepOptions(const YamlMap& section);

// Reads a whole scene from its top-level mapping; ConfigError naming the key when bad.
SceneOptions ParseScene(const YamlMap& scene);

// A volume sized to its light (checked by ParseScene): the diffuse light of a spot decays over
// the diffusion length 1 / sigma_tr, sigma_tr = sqrt(3 sigma_a (sigma_a + sigma_s (1 - g))), of
// its medium; beyond the grid the outermost voxels repeat, so a generator whose material varies
// along the surface (veins, inclusions) needs a grid that reaches kCoveredDiffusionLengths of the
// longest-reaching channel of its two media beyond the field (x in [0, width_px * pitch], y
// likewise) on every side and as deep (or the whole finite slab). Homogeneous volumes need no
// grid, a layered one only its top layer; a `file` volume's grid and media are read from its
// .vdb and held to the same reach. False with the reason (starting "key 'volume.extent_mm': ",
// or 'volume.path' for a file), naming the grid that would do, otherwise.
inline constexpr double kCoveredDiffusionLengths = 3.0;
bool VolumeCoversItsLight(const SceneOptions& scene, std::string* why);

// The diffusion length 1 / sigma_tr of channel `channel` of a medium in mm (infinity without
// absorption); with `which`, names it ("skin1's R").
double DiffusionLengthMm(const MediumOptions& medium, int channel, std::string* which = nullptr);

// Reads a scene file; ConfigError when it cannot be read or is bad.
SceneOptions LoadScene(const std::string& path);

// The scene with one seed for everything seeded (volume, sweep, frames): `lucent synth --seed N`.
SceneOptions WithSeed(SceneOptions scene, uint64_t seed);

// The first-surface reflection and seed of the scene's writer: the beam's width in pixels
// (sigma_mm / pixel_pitch_mm; the oblique stretch of the footprint is not modelled) and the
// Fresnel-reflected part of its power at the incidence angle, in RenderSpot's units. The other
// fields keep their defaults.
SweepWriterOptions SceneWriterOptions(const SceneOptions& scene);

// What the frames' Monte Carlo transport did, added up by the frames' threads.
struct TransportTally {
  std::atomic<uint64_t> scattering_events{0};
  // Seconds of the RenderSpot calls, summed over frames (each runs on one thread).
  std::atomic<uint64_t> nanoseconds{0};
};

// A RenderSpotFn over RenderSpot for this volume and scene (the frame is the sweep's field).
// Frames are the unit of parallelism of WriteSweep, so each RenderSpot runs on one thread.
// The volume is copied (it is shared and immutable). With a tally, every frame adds its
// counts to it (the tally must outlive the function's calls).
RenderSpotFn SceneRenderer(const Volume& volume,
                           const SceneOptions& scene,
                           TransportTally* tally = nullptr);

// What `lucent synth` runs once the scene is parsed: builds the volume, plans the sweep and writes
// it into out_dir with WriteSweep, adding truth/volume.vdb (Volume::Save), truth/scene.yaml
// (scene_text, verbatim: pass the scene as used) and the truth images of scene.truth
// (synth/truth.h, WriteTruthImages with writer.threads and writer.stop; the pattern files are
// read first, before any work). `writer` supplies threads, overwrite, stop and render_truth; its
// seed and reflection are replaced by SceneWriterOptions(scene). Throws as LoadTruthPattern,
// Volume::Build and WriteSweep do.
SweepWriteSummary SynthesizeSweep(const SceneOptions& scene,
                                  const std::string& scene_text,
                                  const std::string& out_dir,
                                  SweepWriterOptions writer,
                                  const SweepProgressFn& progress = {});

}  // namespace lucent
