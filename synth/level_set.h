#pragma once

// The object of a mesh scene (issue 7, docs/mesh.md "Mesh scenes"): an OpenVDB narrow-band level
// set (a FloatGrid of signed distances in mm, negative inside) of a procedural shape or of a
// user's PLY, and the surface mesh extracted from it.
//
//   sphere  radius_mm around the origin;
//   torus   a tube of minor_radius_mm around a circle of major_radius_mm in the xy plane;
//   pig     a blobby pig of length_mm along x (snout at +x, back up at +z): a smooth union of
//           spheres (body, head, snout, ears, legs, tail), polynomial smooth minimum of their
//           distances with a blend radius of length_mm / 20;
//   file    a PLY (storage/ply.h) converted by openvdb::tools::meshToLevelSet.
// The procedural shapes' distances are sampled at the voxel centres within the band (the
// active voxels; inside beyond it -band, outside +band): exact for sphere and torus, within
// blend / 4 of a distance in the pig's blends (see level_set.cc).
//
// The mesh is openvdb::tools::volumeToMesh at isovalue 0 (quads split into two triangles; every
// triangle turned so that its normal points along the distance's gradient, i.e. out; vertices in
// no triangle dropped), positions in mm. OpenVDB stays in level_set.cc: LevelSet keeps a dense
// copy of the band for the transport's trilinear lookups (synth/mesh_transport.h).

#include "model/mesh.h"
#include "storage/yaml_config.h"

#include <array>
#include <memory>
#include <ostream>
#include <string>
#include <string_view>

namespace lucent {

// Which shape the level set holds.
enum class LevelSetShape { kSphere, kTorus, kPig, kFile };

// "sphere", "torus", "pig" or "file".
std::string_view LevelSetShapeName(LevelSetShape shape);

// The keys of a mesh scene's `geometry:` section.
struct LevelSetOptions {
  // The shape.
  LevelSetShape shape = LevelSetShape::kSphere;
  // sphere: radius in mm.
  double radius_mm = 5.0;
  // torus: radius of the centre circle and of the tube in mm (minor < major).
  double major_radius_mm = 6.0;
  double minor_radius_mm = 2.5;
  // pig: length from tail to snout in mm (the other sizes scale with it).
  double length_mm = 40.0;
  // file: the PLY (relative paths are resolved against the scene file).
  std::string path;
  // Edge of a voxel of the level set in mm; the mesh's edges come out about this long.
  double voxel_mm = 0.5;
  // volumeToMesh's adaptivity in [0, 1]: 0 keeps one vertex per surface voxel, more merges
  // flat regions into larger triangles (fewer vertices).
  double adaptivity = 0.0;
  // Half-width of the narrow band in voxels (>= 3; the transport needs distances near the
  // surface only).
  int half_width_voxels = 3;

  // True when every field is in range; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const LevelSetOptions& options);

// Reads a mesh scene's `geometry:` section; ConfigError naming the key when bad (an unreadable
// PLY for `file` included).
LevelSetOptions ParseLevelSetOptions(const YamlMap& section);

// A built level set: immutable, cheap to copy (shared), safe to query from many threads.
class LevelSet {
 public:
  // Builds the grid of the options (which must pass Check()); throws DataError when the `file`
  // PLY cannot be read or gives an empty level set.
  static LevelSet Build(const LevelSetOptions& options);

  // Signed distance at p in mm (negative inside), trilinear between voxel centres; +band
  // outside the stored block.
  double Distance(const Vec3& p) const;
  // The unit outward normal at p: the normalised gradient of Distance's trilinear interpolant
  // in p's cell; (0, 0, 1) where it vanishes or p is outside the stored block.
  Vec3 Normal(const Vec3& p) const;
  // Edge of a voxel and half-width of the band in mm.
  double voxel_mm() const;
  double band_mm() const;
  // The surface mesh (see the header comment), with `adaptivity`.
  TriangleMesh ExtractMesh(double adaptivity) const;
  // Writes the grid (named "level_set") to a .vdb file; DataError when it cannot.
  void Save(const std::string& path) const;
  // Active voxels of the grid.
  int64_t active_voxels() const;
  const LevelSetOptions& options() const;

  struct Impl;

 private:
  explicit LevelSet(std::shared_ptr<const Impl> impl);
  std::shared_ptr<const Impl> impl_;
};

std::ostream& operator<<(std::ostream& os, const LevelSet& level_set);

}  // namespace lucent
