#include "synth/level_set.h"

#include "storage/errors.h"
#include "storage/ply.h"

#include <openvdb/io/File.h>
#include <openvdb/openvdb.h>
#include <openvdb/tools/MeshToVolume.h>
#include <openvdb/tools/VolumeToMesh.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <mutex>
#include <vector>

namespace lucent {

namespace {

// openvdb::initialize() registers the grid types; once per process is enough.
void InitOpenVdb() {
  static std::once_flag once;
  std::call_once(once, [] { openvdb::initialize(); });
}

// A sphere of the pig, in units of length_mm / 40.
struct Ball {
  double x, y, z, r;
};

// The pig of the header comment: about 37 units from tail to snout, snout at +x, back at +z.
constexpr Ball kPigBalls[] = {
    {-7.0, 0.0, 0.0, 8.5},
    {3.0, 0.0, 0.5, 8.5},   // body
    {12.0, 0.0, 3.0, 6.0},  // head
    {16.5, 0.0, 2.0, 3.2},  // snout
    {12.0, 3.5, 8.5, 2.2},
    {12.0, -3.5, 8.5, 2.2},  // ears
    {7.0, 4.5, -7.5, 2.8},
    {7.0, -4.5, -7.5, 2.8},  // front legs
    {-9.0, 4.5, -7.5, 2.8},
    {-9.0, -4.5, -7.5, 2.8},  // hind legs
    {-16.0, 0.0, 3.0, 1.5},   // tail
};
// The blend radius of the pig's smooth union, in the same units.
constexpr double kPigBlend = 2.0;

// Polynomial smooth minimum (Quilez): min(a, b) rounded over a width k.
double SmoothMin(double a, double b, double k) {
  const double h = std::max(k - std::abs(a - b), 0.0) / k;
  return std::min(a, b) - h * h * k * 0.25;
}

// The procedural shape's (approximate) signed distance at p in mm.
double ShapeDistance(const LevelSetOptions& o, const Vec3& p) {
  switch (o.shape) {
    case LevelSetShape::kSphere:
      return Norm(p) - o.radius_mm;
    case LevelSetShape::kTorus: {
      const double q = std::hypot(p[0], p[1]) - o.major_radius_mm;
      return std::hypot(q, p[2]) - o.minor_radius_mm;
    }
    case LevelSetShape::kPig: {
      const double unit = o.length_mm / 40.0;
      double d = HUGE_VAL;
      for (const Ball& b : kPigBalls) {
        const double db =
            Norm(Vec3{p[0] - b.x * unit, p[1] - b.y * unit, p[2] - b.z * unit}) - b.r * unit;
        d = d == HUGE_VAL ? db : SmoothMin(d, db, kPigBlend * unit);
      }
      return d;
    }
    case LevelSetShape::kFile:
      break;
  }
  return HUGE_VAL;
}

// Bounds of the procedural shape in mm.
std::array<Vec3, 2> ShapeBounds(const LevelSetOptions& o) {
  switch (o.shape) {
    case LevelSetShape::kSphere:
      return {Vec3{-o.radius_mm, -o.radius_mm, -o.radius_mm},
              Vec3{o.radius_mm, o.radius_mm, o.radius_mm}};
    case LevelSetShape::kTorus: {
      const double a = o.major_radius_mm + o.minor_radius_mm;
      return {Vec3{-a, -a, -o.minor_radius_mm}, Vec3{a, a, o.minor_radius_mm}};
    }
    case LevelSetShape::kPig: {
      const double unit = o.length_mm / 40.0;
      Vec3 lo{HUGE_VAL, HUGE_VAL, HUGE_VAL}, hi{-HUGE_VAL, -HUGE_VAL, -HUGE_VAL};
      for (const Ball& b : kPigBalls) {
        const Vec3 c{b.x * unit, b.y * unit, b.z * unit};
        for (int a = 0; a < 3; ++a) {
          lo[a] = std::min(lo[a], c[a] - b.r * unit);
          hi[a] = std::max(hi[a], c[a] + b.r * unit);
        }
      }
      return {lo, hi};
    }
    case LevelSetShape::kFile:
      break;
  }
  return {Vec3{0, 0, 0}, Vec3{0, 0, 0}};
}

}  // namespace

struct LevelSet::Impl {
  LevelSetOptions options;
  openvdb::FloatGrid::Ptr grid;
  double voxel = 1.0;
  double inv_voxel = 1.0;
  double band = 3.0;
  // Dense copy of the grid over its active bounding box grown by two voxels: value of index
  // coordinate (i0 + i, j0 + j, k0 + k) at [(k * ny + j) * nx + i]; index (i, j, k) sits at
  // (i, j, k) * voxel in mm (OpenVDB's cell-centred linear transform).
  int i0 = 0, j0 = 0, k0 = 0;
  int nx = 0, ny = 0, nz = 0;
  std::vector<float> dense;

  float At(int i, int j, int k) const {
    return dense[(static_cast<size_t>(k) * ny + j) * static_cast<size_t>(nx) + i];
  }
};

std::string_view LevelSetShapeName(LevelSetShape shape) {
  switch (shape) {
    case LevelSetShape::kSphere:
      return "sphere";
    case LevelSetShape::kTorus:
      return "torus";
    case LevelSetShape::kPig:
      return "pig";
    case LevelSetShape::kFile:
      return "file";
  }
  return "?";
}

bool LevelSetOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  auto positive = [](double v) { return std::isfinite(v) && v > 0.0; };
  if (!positive(voxel_mm)) return fail("voxel_mm must be > 0");
  if (!(adaptivity >= 0.0 && adaptivity <= 1.0)) return fail("adaptivity must lie in [0, 1]");
  if (half_width_voxels < 3 || half_width_voxels > 16) {
    return fail("half_width_voxels must lie in [3, 16]");
  }
  double size = 0.0;
  switch (shape) {
    case LevelSetShape::kSphere:
      if (!positive(radius_mm)) return fail("radius_mm must be > 0");
      size = radius_mm;
      break;
    case LevelSetShape::kTorus:
      if (!positive(minor_radius_mm)) return fail("minor_radius_mm must be > 0");
      if (!(major_radius_mm > minor_radius_mm) || !std::isfinite(major_radius_mm)) {
        return fail("major_radius_mm must be > minor_radius_mm");
      }
      size = minor_radius_mm;
      break;
    case LevelSetShape::kPig:
      if (!positive(length_mm)) return fail("length_mm must be > 0");
      // Its ears have a radius of 2.2 units of length / 40 (the tail, 1.5 units, may come out
      // as a stub at coarse voxels).
      size = 2.2 * length_mm / 40.0;
      break;
    case LevelSetShape::kFile:
      if (path.empty()) return fail("path is required for shape 'file'");
      size = HUGE_VAL;
      break;
  }
  if (!(size >= 1.5 * voxel_mm)) {
    return fail("voxel_mm must be at most 2/3 of the shape's smallest radius");
  }
  return true;
}

std::ostream& operator<<(std::ostream& os, const LevelSetOptions& o) {
  os << "LevelSetOptions{" << LevelSetShapeName(o.shape);
  switch (o.shape) {
    case LevelSetShape::kSphere:
      os << " radius " << o.radius_mm << " mm";
      break;
    case LevelSetShape::kTorus:
      os << " radii " << o.major_radius_mm << "/" << o.minor_radius_mm << " mm";
      break;
    case LevelSetShape::kPig:
      os << " length " << o.length_mm << " mm";
      break;
    case LevelSetShape::kFile:
      os << " " << o.path;
      break;
  }
  return os << ", voxel " << o.voxel_mm << " mm, adaptivity " << o.adaptivity << ", band "
            << o.half_width_voxels << " voxels}";
}

LevelSetOptions ParseLevelSetOptions(const YamlMap& section) {
  LevelSetOptions o;
  std::string shape;
  section.Require("shape", &shape);
  if (shape == "sphere") {
    o.shape = LevelSetShape::kSphere;
  } else if (shape == "torus") {
    o.shape = LevelSetShape::kTorus;
  } else if (shape == "pig") {
    o.shape = LevelSetShape::kPig;
  } else if (shape == "file") {
    o.shape = LevelSetShape::kFile;
  } else {
    section.Fail("shape", "expected 'sphere', 'torus', 'pig' or 'file', got '" + shape + "'");
  }
  // Only the keys of the chosen shape are read, so another shape's key is an unknown key.
  auto positive = [&](const char* key, double* value) {
    if (section.Get(key, value) && !(std::isfinite(*value) && *value > 0.0)) {
      section.Fail(key, "must be > 0");
    }
  };
  switch (o.shape) {
    case LevelSetShape::kSphere:
      positive("radius_mm", &o.radius_mm);
      break;
    case LevelSetShape::kTorus:
      positive("major_radius_mm", &o.major_radius_mm);
      positive("minor_radius_mm", &o.minor_radius_mm);
      if (!(o.major_radius_mm > o.minor_radius_mm)) {
        section.Fail("major_radius_mm", "must be > minor_radius_mm");
      }
      break;
    case LevelSetShape::kPig:
      positive("length_mm", &o.length_mm);
      break;
    case LevelSetShape::kFile: {
      section.Require("path", &o.path);
      std::filesystem::path p(o.path);
      const std::string& where = section.where();
      if (p.is_relative() && !where.empty() && where.front() != '<') {
        p = std::filesystem::path(where).parent_path() / p;
      }
      o.path = p.string();
      try {
        ReadPly(o.path);
      } catch (const DataError& e) {
        section.Fail("path", std::string("unreadable PLY: ") + e.what());
      }
      break;
    }
  }
  positive("voxel_mm", &o.voxel_mm);
  if (section.Get("adaptivity", &o.adaptivity) && !(o.adaptivity >= 0.0 && o.adaptivity <= 1.0)) {
    section.Fail("adaptivity", "must lie in [0, 1]");
  }
  if (section.Get("half_width_voxels", &o.half_width_voxels) &&
      (o.half_width_voxels < 3 || o.half_width_voxels > 16)) {
    section.Fail("half_width_voxels", "must lie in [3, 16]");
  }
  section.CheckAllUsed();
  std::string why;
  if (!o.Check(&why)) throw ConfigError(section.where() + ": geometry: " + why);
  return o;
}

LevelSet::LevelSet(std::shared_ptr<const Impl> impl) : impl_(std::move(impl)) {}

LevelSet LevelSet::Build(const LevelSetOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw ConfigError("geometry: " + why);
  InitOpenVdb();
  auto impl = std::make_shared<Impl>();
  impl->options = options;
  impl->voxel = options.voxel_mm;
  impl->inv_voxel = 1.0 / options.voxel_mm;
  const float half_width = static_cast<float>(options.half_width_voxels);
  impl->band = half_width * options.voxel_mm;
  const openvdb::math::Transform::Ptr xform =
      openvdb::math::Transform::createLinearTransform(options.voxel_mm);

  if (options.shape == LevelSetShape::kFile) {
    const PlyMesh ply = ReadPly(options.path);
    std::vector<openvdb::Vec3s> points;
    std::vector<openvdb::Vec3I> triangles;
    points.reserve(ply.mesh.positions.size());
    for (const Vec3& p : ply.mesh.positions) {
      points.emplace_back(
          static_cast<float>(p[0]), static_cast<float>(p[1]), static_cast<float>(p[2]));
    }
    for (const auto& t : ply.mesh.triangles) {
      triangles.emplace_back(
          static_cast<uint32_t>(t[0]), static_cast<uint32_t>(t[1]), static_cast<uint32_t>(t[2]));
    }
    impl->grid =
        openvdb::tools::meshToLevelSet<openvdb::FloatGrid>(*xform, points, triangles, half_width);
  } else {
    // The shape's distance on every voxel of its bounds grown by the band (header comment).
    const float background = static_cast<float>(impl->band);
    openvdb::FloatGrid::Ptr raw = openvdb::FloatGrid::create(background);
    raw->setTransform(xform);
    raw->setGridClass(openvdb::GRID_LEVEL_SET);
    const std::array<Vec3, 2> bounds = ShapeBounds(options);
    const int pad = options.half_width_voxels + 2;
    openvdb::Coord lo, hi;
    for (int a = 0; a < 3; ++a) {
      lo[a] = static_cast<int>(std::floor(bounds[0][a] * impl->inv_voxel)) - pad;
      hi[a] = static_cast<int>(std::ceil(bounds[1][a] * impl->inv_voxel)) + pad;
    }
    auto acc = raw->getAccessor();
    for (int k = lo[2]; k <= hi[2]; ++k) {
      for (int j = lo[1]; j <= hi[1]; ++j) {
        for (int i = lo[0]; i <= hi[0]; ++i) {
          const Vec3 p{i * impl->voxel, j * impl->voxel, k * impl->voxel};
          const double d = ShapeDistance(options, p);
          const openvdb::Coord c(i, j, k);
          if (std::abs(d) < impl->band) {
            acc.setValue(c, static_cast<float>(d));
          } else if (d < 0.0) {
            acc.setValueOff(c, -background);
          }
        }
      }
    }
    impl->grid = raw;
  }
  impl->grid->setName("level_set");
  impl->grid->setGridClass(openvdb::GRID_LEVEL_SET);
  if (impl->grid->activeVoxelCount() == 0) {
    throw DataError(
        (options.shape == LevelSetShape::kFile ? options.path : std::string("geometry")) +
        ": the level set is empty (is the mesh closed and larger than a voxel?)");
  }
  impl->band = impl->grid->background();

  const openvdb::CoordBBox box = impl->grid->evalActiveVoxelBoundingBox();
  impl->i0 = box.min().x() - 2;
  impl->j0 = box.min().y() - 2;
  impl->k0 = box.min().z() - 2;
  impl->nx = box.max().x() + 3 - impl->i0;
  impl->ny = box.max().y() + 3 - impl->j0;
  impl->nz = box.max().z() + 3 - impl->k0;
  impl->dense.resize(static_cast<size_t>(impl->nx) * impl->ny * impl->nz);
  auto acc = impl->grid->getConstAccessor();
  size_t n = 0;
  for (int k = 0; k < impl->nz; ++k) {
    for (int j = 0; j < impl->ny; ++j) {
      for (int i = 0; i < impl->nx; ++i) {
        impl->dense[n++] = acc.getValue(openvdb::Coord(impl->i0 + i, impl->j0 + j, impl->k0 + k));
      }
    }
  }
  return LevelSet(std::move(impl));
}

double LevelSet::Distance(const Vec3& p) const {
  const Impl& m = *impl_;
  const double u = p[0] * m.inv_voxel - m.i0;
  const double v = p[1] * m.inv_voxel - m.j0;
  const double w = p[2] * m.inv_voxel - m.k0;
  const double fu = std::floor(u), fv = std::floor(v), fw = std::floor(w);
  const int i = static_cast<int>(fu), j = static_cast<int>(fv), k = static_cast<int>(fw);
  if (!(u >= 0.0 && v >= 0.0 && w >= 0.0) || i + 1 >= m.nx || j + 1 >= m.ny || k + 1 >= m.nz) {
    return m.band;
  }
  const double a = u - fu, b = v - fv, c = w - fw;
  const double c00 = m.At(i, j, k) * (1 - a) + m.At(i + 1, j, k) * a;
  const double c10 = m.At(i, j + 1, k) * (1 - a) + m.At(i + 1, j + 1, k) * a;
  const double c01 = m.At(i, j, k + 1) * (1 - a) + m.At(i + 1, j, k + 1) * a;
  const double c11 = m.At(i, j + 1, k + 1) * (1 - a) + m.At(i + 1, j + 1, k + 1) * a;
  return (c00 * (1 - b) + c10 * b) * (1 - c) + (c01 * (1 - b) + c11 * b) * c;
}

Vec3 LevelSet::Normal(const Vec3& p) const {
  // The gradient of the trilinear interpolant in p's cell: one cell's 8 values, where central
  // differences would need 6 lookups of 8 (the transport asks at every boundary hit).
  const Impl& m = *impl_;
  const double u = p[0] * m.inv_voxel - m.i0;
  const double v = p[1] * m.inv_voxel - m.j0;
  const double w = p[2] * m.inv_voxel - m.k0;
  const double fu = std::floor(u), fv = std::floor(v), fw = std::floor(w);
  const int i = static_cast<int>(fu), j = static_cast<int>(fv), k = static_cast<int>(fw);
  if (!(u >= 0.0 && v >= 0.0 && w >= 0.0) || i + 1 >= m.nx || j + 1 >= m.ny || k + 1 >= m.nz) {
    return Vec3{0.0, 0.0, 1.0};
  }
  const double a = u - fu, b = v - fv, c = w - fw;
  const double v000 = m.At(i, j, k), v100 = m.At(i + 1, j, k);
  const double v010 = m.At(i, j + 1, k), v110 = m.At(i + 1, j + 1, k);
  const double v001 = m.At(i, j, k + 1), v101 = m.At(i + 1, j, k + 1);
  const double v011 = m.At(i, j + 1, k + 1), v111 = m.At(i + 1, j + 1, k + 1);
  const double gx = (v100 - v000) * (1 - b) * (1 - c) + (v110 - v010) * b * (1 - c) +
                    (v101 - v001) * (1 - b) * c + (v111 - v011) * b * c;
  const double gy = (v010 - v000) * (1 - a) * (1 - c) + (v110 - v100) * a * (1 - c) +
                    (v011 - v001) * (1 - a) * c + (v111 - v101) * a * c;
  const double gz = (v001 - v000) * (1 - a) * (1 - b) + (v101 - v100) * a * (1 - b) +
                    (v011 - v010) * (1 - a) * b + (v111 - v110) * a * b;
  return Normalized(Vec3{gx, gy, gz});
}

double LevelSet::voxel_mm() const { return impl_->voxel; }
double LevelSet::band_mm() const { return impl_->band; }
int64_t LevelSet::active_voxels() const {
  return static_cast<int64_t>(impl_->grid->activeVoxelCount());
}
const LevelSetOptions& LevelSet::options() const { return impl_->options; }

TriangleMesh LevelSet::ExtractMesh(double adaptivity) const {
  std::vector<openvdb::Vec3s> points;
  std::vector<openvdb::Vec3I> triangles;
  std::vector<openvdb::Vec4I> quads;
  openvdb::tools::volumeToMesh(*impl_->grid, points, triangles, quads, 0.0, adaptivity);
  std::vector<std::array<int32_t, 3>> faces;
  faces.reserve(triangles.size() + 2 * quads.size());
  for (const openvdb::Vec3I& t : triangles) {
    faces.push_back(
        {static_cast<int32_t>(t[0]), static_cast<int32_t>(t[1]), static_cast<int32_t>(t[2])});
  }
  for (const openvdb::Vec4I& q : quads) {
    faces.push_back(
        {static_cast<int32_t>(q[0]), static_cast<int32_t>(q[1]), static_cast<int32_t>(q[2])});
    faces.push_back(
        {static_cast<int32_t>(q[0]), static_cast<int32_t>(q[2]), static_cast<int32_t>(q[3])});
  }
  // Keep the triangles with three distinct corners, turned outwards, and the vertices they use.
  std::vector<int32_t> remap(points.size(), -1);
  TriangleMesh mesh;
  auto position = [&](int32_t i) { return Vec3{points[i].x(), points[i].y(), points[i].z()}; };
  for (std::array<int32_t, 3> f : faces) {
    if (f[0] == f[1] || f[1] == f[2] || f[0] == f[2]) continue;
    const Vec3 a = position(f[0]), b = position(f[1]), c = position(f[2]);
    const Vec3 n = Cross(b - a, c - a);
    if (!(Norm(n) > 0.0)) continue;
    const Vec3 centre = (1.0 / 3.0) * (a + b + c);
    if (Dot(n, Normal(centre)) < 0.0) std::swap(f[1], f[2]);
    for (int32_t& i : f) {
      if (remap[i] < 0) {
        remap[i] = static_cast<int32_t>(mesh.positions.size());
        mesh.positions.push_back(position(i));
      }
      i = remap[i];
    }
    mesh.triangles.push_back(f);
  }
  return mesh;
}

void LevelSet::Save(const std::string& path) const {
  try {
    openvdb::io::File file(path);
    openvdb::GridPtrVec grids{impl_->grid};
    file.write(grids);
    file.close();
  } catch (const openvdb::Exception& e) {
    throw DataError(path + ": cannot write (" + e.what() + ")");
  }
}

std::ostream& operator<<(std::ostream& os, const LevelSet& level_set) {
  return os << "LevelSet{" << level_set.options() << ", " << level_set.active_voxels()
            << " active voxels, band " << level_set.band_mm() << " mm}";
}

}  // namespace lucent
