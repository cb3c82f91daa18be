#include "synth/level_set.h"

#include "storage/errors.h"
#include "storage/ply.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <map>
#include <numbers>
#include <string>
#include <unistd.h>
#include <utility>

namespace lucent {
namespace {

constexpr double kPi = std::numbers::pi;

double SurfaceArea(const TriangleMesh& mesh) {
  double area = 0.0;
  for (const auto& t : mesh.triangles) {
    const Vec3& a = mesh.positions[t[0]];
    area += 0.5 * Norm(Cross(mesh.positions[t[1]] - a, mesh.positions[t[2]] - a));
  }
  return area;
}

// Enclosed volume by the divergence theorem: positive when the triangles face outwards.
double SignedVolume(const TriangleMesh& mesh) {
  double v = 0.0;
  for (const auto& t : mesh.triangles) {
    v += Dot(mesh.positions[t[0]], Cross(mesh.positions[t[1]], mesh.positions[t[2]])) / 6.0;
  }
  return v;
}

// Edges used by other than exactly two triangles, and edges used twice in the same direction
// (neighbours with opposite orientations).
std::pair<int, int> EdgeDefects(const TriangleMesh& mesh) {
  std::map<std::pair<int, int>, int> directed;
  for (const auto& t : mesh.triangles) {
    for (int k = 0; k < 3; ++k) ++directed[{t[k], t[(k + 1) % 3]}];
  }
  int open = 0, flipped = 0;
  for (const auto& [edge, count] : directed) {
    if (count > 1) ++flipped;
    const auto back = directed.find({edge.second, edge.first});
    if (back == directed.end() || back->second != count) ++open;
  }
  return {open, flipped};
}

LevelSetOptions Sphere(double radius_mm, double voxel_mm) {
  LevelSetOptions o;
  o.shape = LevelSetShape::kSphere;
  o.radius_mm = radius_mm;
  o.voxel_mm = voxel_mm;
  return o;
}

TEST(LevelSetTest, SphereMeshIsClosedOutwardAndHasTheSphereArea) {
  const LevelSet level_set = LevelSet::Build(Sphere(5.0, 0.5));
  const TriangleMesh mesh = level_set.ExtractMesh(0.0);
  std::string why;
  ASSERT_TRUE(mesh.Check(&why)) << why;
  EXPECT_GT(mesh.num_vertices(), 300) << mesh;
  // The facets cut the sphere's chords: the area of a voxel-scale mesh of radius 10 voxels
  // falls short of 4 pi r^2 by about (edge / r)^2 / 4 ~ 0.3 %; 3 % is "a few %" of the brief.
  EXPECT_NEAR(SurfaceArea(mesh) / (4.0 * kPi * 25.0), 1.0, /*max_rel_error=*/0.03);
  EXPECT_NEAR(SignedVolume(mesh) / (4.0 / 3.0 * kPi * 125.0), 1.0, /*max_rel_error=*/0.03);
  const auto [open, flipped] = EdgeDefects(mesh);
  EXPECT_EQ(open, 0) << "edges not shared by exactly two triangles";
  EXPECT_EQ(flipped, 0) << "neighbouring triangles with opposite orientation";
  // Every triangle faces away from the centre.
  int inward = 0;
  for (const auto& t : mesh.triangles) {
    const Vec3& a = mesh.positions[t[0]];
    const Vec3 n = Cross(mesh.positions[t[1]] - a, mesh.positions[t[2]] - a);
    if (Dot(n, a + mesh.positions[t[1]] + mesh.positions[t[2]]) <= 0.0) ++inward;
  }
  EXPECT_EQ(inward, 0);
  // Vertices lie on the sphere to a small fraction of a voxel.
  for (const Vec3& p : mesh.positions) ASSERT_NEAR(Norm(p), 5.0, 0.1 * 0.5) << p[0];
}

TEST(LevelSetTest, DistanceAndNormalOfASphere) {
  const LevelSet level_set = LevelSet::Build(Sphere(5.0, 0.5));
  EXPECT_DOUBLE_EQ(level_set.band_mm(), 1.5);
  // Deep inside the band's floor, on the surface zero, outside positive; within a tenth of a
  // voxel (the rebuild's distances are first-order accurate near the surface).
  EXPECT_NEAR(level_set.Distance({0.0, 0.0, 0.0}), -1.5, 1e-6);
  EXPECT_NEAR(level_set.Distance({5.0, 0.0, 0.0}), 0.0, 0.05);
  EXPECT_NEAR(level_set.Distance({0.0, -4.6, 0.0}), -0.4, 0.05);
  EXPECT_NEAR(level_set.Distance({3.0, 3.0, 3.0}), std::sqrt(27.0) - 5.0, 0.05);
  EXPECT_DOUBLE_EQ(level_set.Distance({100.0, 0.0, 0.0}), 1.5);
  const Vec3 n = level_set.Normal({0.0, 0.0, -5.0});
  EXPECT_NEAR(n[2], -1.0, 0.01);
  const Vec3 m = level_set.Normal(Vec3{3.0, 4.0, 0.0});
  EXPECT_NEAR(Dot(m, Vec3{0.6, 0.8, 0.0}), 1.0, 0.01);
}

TEST(LevelSetTest, TorusAndPigAreClosedAndOutward) {
  LevelSetOptions torus;
  torus.shape = LevelSetShape::kTorus;
  torus.major_radius_mm = 6.0;
  torus.minor_radius_mm = 2.0;
  torus.voxel_mm = 0.4;
  const TriangleMesh t = LevelSet::Build(torus).ExtractMesh(0.0);
  EXPECT_NEAR(SurfaceArea(t) / (4.0 * kPi * kPi * 6.0 * 2.0), 1.0, /*max_rel_error=*/0.03);
  EXPECT_NEAR(SignedVolume(t) / (2.0 * kPi * kPi * 6.0 * 4.0), 1.0, /*max_rel_error=*/0.03);
  EXPECT_EQ(EdgeDefects(t), std::make_pair(0, 0));

  LevelSetOptions pig;
  pig.shape = LevelSetShape::kPig;
  pig.length_mm = 40.0;
  pig.voxel_mm = 1.0;
  const TriangleMesh p = LevelSet::Build(pig).ExtractMesh(0.0);
  EXPECT_GT(SignedVolume(p), 0.0);
  EXPECT_EQ(EdgeDefects(p), std::make_pair(0, 0));
  const std::array<Vec3, 2> b = Bounds(p);
  // Tail tip to snout tip of the layout: -17.5 .. 19.7 units of 1 mm.
  EXPECT_NEAR(b[1][0] - b[0][0], 37.2, 1.0);
  EXPECT_GT(p.num_vertices(), 500);
  EXPECT_LT(p.num_vertices(), 4000);
}

TEST(LevelSetTest, AdaptivityKeepsTheShapeWithFewerVertices) {
  const LevelSet level_set = LevelSet::Build(Sphere(5.0, 0.5));
  const TriangleMesh fine = level_set.ExtractMesh(0.0);
  const TriangleMesh coarse = level_set.ExtractMesh(0.1);
  EXPECT_LT(coarse.num_vertices(), fine.num_vertices() / 2);
  // Merged polygons span several voxels and their chords cut deeper into the sphere: 3.6 % of
  // the area at adaptivity 0.1 with 0.4 mm voxels (measured with 0.2-0.8 mm: 1.4-4.9 %);
  // 6 % bounds the chord loss of polygons up to 4 voxels across, (4 h)^2 / (4 r^2) ~ 6 %.
  EXPECT_NEAR(SurfaceArea(coarse) / (4.0 * kPi * 25.0), 1.0, /*max_rel_error=*/0.06);
  EXPECT_GT(SignedVolume(coarse), 0.0);
}

TEST(LevelSetTest, AFileMeshRoundTripsThroughMeshToLevelSet) {
  const TriangleMesh sphere = LevelSet::Build(Sphere(4.0, 0.4)).ExtractMesh(0.0);
  const std::string path = (std::filesystem::temp_directory_path() /
                            ("lucent_level_set_" + std::to_string(getpid()) + ".ply"))
                               .string();
  WritePly(path, sphere);
  LevelSetOptions o;
  o.shape = LevelSetShape::kFile;
  o.path = path;
  o.voxel_mm = 0.4;
  const TriangleMesh again = LevelSet::Build(o).ExtractMesh(0.0);
  std::filesystem::remove(path);
  // Two chord losses of voxel-scale facets on a 10-voxel radius, ~0.5 % each: within 3 %.
  EXPECT_NEAR(SurfaceArea(again) / (4.0 * kPi * 16.0), 1.0, /*max_rel_error=*/0.03);
  EXPECT_GT(SignedVolume(again), 0.0);
  EXPECT_EQ(EdgeDefects(again), std::make_pair(0, 0));
}

TEST(LevelSetTest, ParseNamesTheBadKey) {
  auto parse = [](const std::string& text) {
    return ParseLevelSetOptions(YamlMap::FromString(text, "scene.yaml"));
  };
  const LevelSetOptions ok = parse("{shape: torus, major_radius_mm: 5, minor_radius_mm: 1}");
  EXPECT_EQ(ok.shape, LevelSetShape::kTorus);
  EXPECT_DOUBLE_EQ(ok.major_radius_mm, 5.0);
  auto expect_error = [&](const std::string& text, const std::string& key) {
    try {
      parse(text);
      ADD_FAILURE() << "no error for " << text;
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
    }
  };
  expect_error("{shape: cube}", "'shape'");
  expect_error("{radius_mm: 3}", "'shape'");
  expect_error("{shape: sphere, radius_mm: -1}", "'radius_mm'");
  expect_error("{shape: sphere, minor_radius_mm: 1}", "'minor_radius_mm'");
  expect_error("{shape: torus, major_radius_mm: 1, minor_radius_mm: 2}", "'major_radius_mm'");
  expect_error("{shape: sphere, adaptivity: 2}", "'adaptivity'");
  expect_error("{shape: sphere, voxel_mm: 0}", "'voxel_mm'");
  expect_error("{shape: sphere, radius_mm: 1, voxel_mm: 1}", "voxel_mm");
  expect_error("{shape: file}", "'path'");
  expect_error("{shape: file, path: /nonexistent/mesh.ply}", "'path'");
  expect_error("{shape: sphere, half_width_voxels: 2}", "'half_width_voxels'");
}

}  // namespace
}  // namespace lucent
