#pragma once

// A mesh scene (issue 7; docs/mesh.md "Mesh scenes"): a scene file with a `geometry:` section.
// `lucent synth` builds the object's level set, extracts its mesh, fills it with the scene's
// heterogeneous medium, shoots the laser at the vertices by Monte Carlo (synth/mesh_transport.h)
// and writes a mesh sweep (docs/mesh.md) with its truth:
//
//   seed: 1
//   geometry:   {shape: sphere, radius_mm: 5, voxel_mm: 0.5, adaptivity: 0}   LevelSetOptions
//   volume:     {...}    VolumeOptions without extent_mm, origin_mm, thickness_mm (the object's
//                        bounds give them); medium skin1 and voxel_mm = geometry voxel / 2 when
//                        absent (skin1's diffusion lengths, 1-4 mm, span a few edges)
//   laser:      {power: 1}                      the laser enters along the inward normal
//   transport:  {paths: 4000, truth_paths: 100000, single_scattering: true}  MeshTransportOptions
//   camera:     {...}    CameraOptions (synth/camera.h); first_surface and reflection_gain as in
//                        planar scenes, the reflection put into the lit vertex
//   mesh_sweep: {light_stride: 1, heldout: 4, relight_distance: 3}           MeshSweepOptions
//
// Every problem is a ConfigError naming the file and the key, raised before any work.

#include "model/mesh.h"
#include "storage/yaml_config.h"
#include "synth/camera.h"
#include "synth/level_set.h"
#include "synth/mesh_transport.h"
#include "synth/sweep_writer.h"
#include "synth/volume.h"

#include <cstdint>
#include <ostream>
#include <string>
#include <vector>

namespace lucent {

// Which vertices are lit, held out and how the object is relit (`mesh_sweep:`).
struct MeshSweepOptions {
  // Every light_stride-th vertex (in index order) of those not held out gets a sweep frame.
  int light_stride = 1;
  // Held-out laser positions (truth/heldout/), vertices spread over the mesh by farthest-point
  // sampling from the vertex of largest x; 0..9999 and fewer than the vertices.
  int heldout = 4;
  // Distance of the relight point lights from the centre of the object's bounds, in half
  // diagonals of the bounds (> 1, so that they are outside): one behind (-z), one beside (+x).
  double relight_distance = 3.0;

  // True when every field is in range; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const MeshSweepOptions& options);

// Everything a mesh scene file says.
struct MeshSceneOptions {
  // Seed of the volume's generator and of the per-frame transport and camera noise.
  uint64_t seed = 1;
  // The object.
  LevelSetOptions geometry;
  // The medium inside it (extent and origin are set from the object when it is built).
  VolumeOptions volume;
  // Power of the laser in frame units.
  double laser_power = 1.0;
  // How the light transport runs.
  MeshTransportOptions transport;
  // The camera model.
  CameraOptions camera;
  // Lights, held-out vertices and relighting.
  MeshSweepOptions sweep;

  // True when every section passes its own Check(); otherwise says which and why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const MeshSceneOptions& scene);

// True when the scene's top level has a `geometry:` section (a mesh scene).
bool IsMeshScene(const YamlMap& scene);

// Reads a mesh scene from its top-level mapping; ConfigError naming the key when bad.
MeshSceneOptions ParseMeshScene(const YamlMap& scene);

// The scene with one seed for everything seeded: `lucent synth --seed N`.
MeshSceneOptions WithSeed(MeshSceneOptions scene, uint64_t seed);

// The point lights of truth/relight.csv for a mesh (behind it on -z, beside it on +x, at
// relight_distance half diagonals from the centre of its bounds), each with the power that puts
// one laser power on the object in total (sum of PointLightPower = 1).
std::vector<PointLight> RelightLights(const TriangleMesh& mesh,
                                      const std::vector<Vec3>& normals,
                                      const std::vector<double>& areas,
                                      const MeshRayCaster& caster,
                                      double relight_distance);

// `count` vertices spread over the mesh: farthest-point sampling (Euclidean) from the vertex of
// largest x (lowest index on ties), in the order chosen.
std::vector<int> SpreadVertices(const TriangleMesh& mesh, int count);

// What SynthesizeMeshSweep did.
struct MeshSweepSummary {
  // The mesh.
  int vertices = 0;
  int triangles = 0;
  double mean_edge_mm = 0.0;
  // Frames (lights), held-out and relit truth frames written.
  int frames = 0;
  int heldout = 0;
  int relights = 0;
  // Values the camera clipped at saturation, over all sweep frames.
  int64_t saturated_values = 0;
  // Scattering events and thread CPU seconds of the sweep frames' transport (summed over
  // frames).
  uint64_t events = 0;
  double transport_cpu_seconds = 0.0;
  // True when the stop flag ended the run (and nothing was left behind).
  bool stopped = false;
};

std::ostream& operator<<(std::ostream& os, const MeshSweepSummary& summary);

// Writes the mesh sweep of the scene into out_dir (docs/mesh.md), truth/ included
// (level_set.vdb, volume.vdb, scene.yaml = scene_text verbatim, heldout and relight tables and
// frames). Built in a hidden sibling directory renamed into place, so an interrupted or failed
// synth leaves nothing. Uses writer.threads, writer.overwrite and writer.stop only. Throws
// ConfigError when out_dir exists and overwrite is off (before any work), DataError when a file
// cannot be written or the geometry's PLY cannot be read.
MeshSweepSummary SynthesizeMeshSweep(const MeshSceneOptions& scene,
                                     const std::string& scene_text,
                                     const std::string& out_dir,
                                     const SweepWriterOptions& writer,
                                     const SweepProgressFn& progress = {});

}  // namespace lucent
