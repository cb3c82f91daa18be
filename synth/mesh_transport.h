#pragma once

// Monte Carlo light transport inside the level set of a mesh scene (issue 7): the planar walk of
// synth/transport.h with the level set (synth/level_set.h) as the boundary.
//   - The laser enters at a vertex along its inward normal (VertexNormals of model/mesh.h): the
//     Fresnel-reflected part F(1) is the first-surface reflection (not in the frame; the camera
//     adds it), the rest w = 1 - F(1) walks.
//   - Free flights by delta tracking against the channel's majorant in the scene's Volume
//     (closed form when homogeneous); the volume's point for p is p - volume_offset_mm (the
//     slab's coordinates, z <= 0 at and below the object's top).
//   - A flight that reaches the surface: the first sign change of the trilinear distance along
//     it, found by stepping |distance| at a time (at least voxel / 20) and then bisection. There
//     the weight w (1 - F) leaves (F: Fresnel for the cosine to the distance's gradient, total
//     internal reflection included) and w F is mirrored back inside.
//   - At a real collision the weight is multiplied by the albedo and the direction is drawn from
//     Henyey-Greenstein; Russian roulette below roulette_weight.
// The light that leaves is shared among the corners of the mesh triangle nearest to the exit
// point by the barycentric weights of the point's projection on it (the triangles around the
// nearest vertex, found in a uniform hash grid of the vertices), and the vertex frame's value is
//   value_i = power * (flux given to vertex i) / (paths * A_i),
// A_i the vertex area (VertexAreas): the radiant exitance around vertex i per unit area, in
// units of the laser's power per mm^2 (docs/mesh.md's vertex frames; no 1 / pi, unlike the
// planar frames' radiance). The barycentric weights are vertex i's hat function, whose integral
// over the surface is A_i, so a uniform exitance E gives E at every vertex (scoring at the
// nearest vertex instead would divide the flux of its Voronoi cell by A_i, a vertex-to-vertex
// pattern on volumeToMesh's irregular meshes that a fit would read as modulation). Either way a
// vertex value averages the exitance over about an edge around the vertex, and near the lit
// vertex the profile is steep: vertices one or two edges away collect some of the near field's
// light (mesh_transport_test compares with the slab through the same hat functions).
//
// Channels with identical properties share one walk. Random numbers are counter-based (the
// stream of path i depends only on (seed, i, channel group)) and paths are summed in fixed
// blocks, so a frame is bit-identical for any thread count.

#include "model/mesh.h"
#include "storage/frame.h"
#include "storage/yaml_config.h"
#include "synth/level_set.h"
#include "synth/volume.h"

#include <cstdint>
#include <memory>
#include <ostream>
#include <string>
#include <vector>

namespace lucent {

// The keys of a mesh scene's `transport:` section.
struct MeshTransportOptions {
  // Paths per sweep frame (one laser at one vertex); >= 1.
  uint64_t paths = 4000;
  // Paths per truth frame (held-out lasers and relit point lights; noise-free in the camera's
  // sense, so more of them); >= 1.
  uint64_t truth_paths = 100000;
  // A path is ended after this many real scattering events (its weight counted as lost).
  int max_bounces = 100000;
  // Russian roulette starts when a path's weight falls below this, in (0, 1].
  double roulette_weight = 0.1;
  // Whether light that leaves after exactly one real scattering event is scored. On (the
  // default): the frame is the physical exitance, all orders, as the planar scenes' frames and
  // the paper's measurements; off: the single-scattering part is dropped (counted in
  // MeshTransportStats::dropped), the multiply scattered light that a diffusion-like model
  // describes, to see how much of the fits' trouble single scattering causes.
  bool single_scattering = true;
  // Worker threads; 0 = oneTBB's default, 1 = run on the calling thread. The result does not
  // depend on it.
  int threads = 0;

  // True when every field is in range; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const MeshTransportOptions& options);

// Reads a mesh scene's `transport:` section; ConfigError naming the key when bad.
MeshTransportOptions ParseMeshTransportOptions(const YamlMap& section);

// Counters of one render; energies are fractions of the entering power, averaged over walks.
struct MeshTransportStats {
  // Paths started and walks run (paths times the distinct channel groups).
  uint64_t paths = 0;
  uint64_t walks = 0;
  // Real scattering events and null collisions of delta tracking.
  uint64_t scattering_events = 0;
  uint64_t null_collisions = 0;
  // Boundary crossings (exits and internal reflections).
  uint64_t boundary_hits = 0;
  // Wall-clock seconds, and CPU seconds of the calling thread (threads = 1 only, else 0): on a
  // shared machine the rate per CPU-second is the one to compare.
  double seconds = 0.0;
  double cpu_seconds = 0.0;
  // First-surface reflection at the entry (not in the frame), light that left and was scored,
  // light that left after one scattering and was dropped (single_scattering off), absorbed,
  // ended by max_bounces.
  double specular = 0.0;
  double exited = 0.0;
  double dropped = 0.0;
  double absorbed = 0.0;
  double lost = 0.0;
};

std::ostream& operator<<(std::ostream& os, const MeshTransportStats& stats);

// The object of a mesh scene: level set, mesh and medium, with what the walk precomputes
// (normals, areas, the vertex grid). Immutable after construction, safe from many threads; the
// level set, mesh and volume must outlive it.
class MeshTransport {
 public:
  MeshTransport(const LevelSet& level_set,
                const TriangleMesh& mesh,
                const Volume& volume,
                const Vec3& volume_offset_mm);
  ~MeshTransport();

  // The vertex frame (N x 1, the volume's channels) of a laser of `power` entering at `vertex`
  // along its inward normal. Options must pass Check(). Fills *stats when not null.
  Frame RenderVertex(int vertex,
                     double power,
                     const MeshTransportOptions& options,
                     uint64_t seed,
                     MeshTransportStats* stats = nullptr) const;

  // The superposition sum_i vertex_power[i] * s_i of unit-laser vertex frames s_i (docs/mesh.md,
  // a relit object with vertex_power = PointLightPower): every path enters at a vertex drawn in
  // proportion to vertex_power, and the frame is scaled by its sum. vertex_power has one finite
  // value >= 0 per vertex with a positive sum (std::invalid_argument otherwise).
  Frame RenderSources(const std::vector<double>& vertex_power,
                      const MeshTransportOptions& options,
                      uint64_t seed,
                      MeshTransportStats* stats = nullptr) const;

  // The vertex nearest to p.
  int NearestVertex(const Vec3& p) const;
  // Fresnel reflectance of the laser at normal incidence, F(1) for the volume's eta.
  double EntryReflectance() const;
  const std::vector<double>& areas() const;
  const std::vector<Vec3>& normals() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace lucent
