#include "model/mesh.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <random>

namespace lucent {
namespace {

constexpr double kPi = 3.14159265358979323846;

TEST(Mesh, IcoSphereIsClosedOutwardAndRound) {
  const TriangleMesh m = IcoSphere(2.0, 3);
  std::string why;
  ASSERT_TRUE(m.Check(&why)) << why;
  EXPECT_EQ(m.num_vertices(), 10 * 64 + 2);
  // Closed: every edge in exactly two triangles, once in each direction (consistent winding).
  std::map<std::pair<int, int>, int> directed;
  for (const auto& t : m.triangles)
    for (int k = 0; k < 3; ++k) ++directed[{t[k], t[(k + 1) % 3]}];
  for (const auto& [edge, count] : directed) {
    EXPECT_EQ(count, 1);
    EXPECT_EQ(directed.count({edge.second, edge.first}), 1u);
  }
  const std::vector<Vec3> normals = VertexNormals(m);
  double area = 0.0;
  for (double a : VertexAreas(m)) area += a;
  // An inscribed polyhedron of 1280 faces has 0.4 % less area than the sphere.
  EXPECT_NEAR(area / (4 * kPi * 4.0), 1.0, /*max_rel_error=*/0.01);
  for (int i = 0; i < m.num_vertices(); ++i) {
    EXPECT_GT(Dot(normals[i], Normalized(m.positions[i])), 0.999) << "vertex " << i;
  }
  const auto nb = VertexNeighbours(m);
  EXPECT_EQ(nb[0].size(), 5u);  // an icosahedron corner
  EXPECT_EQ(nb[m.num_vertices() - 1].size(), 6u);
  // Nearly equilateral triangles: the edge of an equilateral triangle of the mean area.
  const double equilateral = std::sqrt(4.0 * area / (std::sqrt(3.0) * m.num_triangles()));
  EXPECT_NEAR(MeanEdgeLength(m) / equilateral, 1.0, /*max_rel_error=*/0.05);
}

TEST(Mesh, CheckNamesTheFirstBadElement) {
  TriangleMesh m = IcoSphere(1.0, 0);
  std::string why;
  m.triangles[3][1] = 12;
  EXPECT_FALSE(m.Check(&why));
  EXPECT_EQ(why, "triangle 3: vertex index 12 out of range (12 vertices)");
  m.triangles[3][1] = m.triangles[3][0];
  EXPECT_FALSE(m.Check(&why));
  EXPECT_EQ(why, "triangle 3: repeats a vertex");
  m = IcoSphere(1.0, 0);
  m.positions[4][2] = NAN;
  EXPECT_FALSE(m.Check(&why));
  EXPECT_EQ(why, "vertex 4: position is not finite");
  EXPECT_FALSE(TriangleMesh{}.Check(&why));
}

TEST(Mesh, TangentFramesAreOrthonormalAndAnglesFollowSpecConvention) {
  const TriangleMesh m = IcoSphere(1.0, 2);
  const auto frames = VertexTangentFrames(VertexNormals(m));
  for (const TangentFrame& f : frames) {
    EXPECT_NEAR(Dot(f.normal, f.tangent), 0.0, 1e-12) << f;
    EXPECT_NEAR(Dot(f.tangent, f.bitangent), 0.0, 1e-12) << f;
    EXPECT_NEAR(Norm(f.tangent), 1.0, 1e-12) << f;
    const Vec3 c = Cross(f.tangent, f.bitangent);
    EXPECT_NEAR(Dot(c, f.normal), 1.0, 1e-12) << f;
  }
  // On the plane z = 0 with the normal +z the frame is the image's: theta of +y is pi/2.
  const TangentFrame flat = VertexTangentFrames({Vec3{0, 0, 1}})[0];
  EXPECT_NEAR(TangentAngle(flat, {0, 1, 0}), kPi / 2, 1e-12);
  EXPECT_NEAR(TangentAngle(flat, {-1, 0, 0.3}), kPi, 1e-12);
  EXPECT_NEAR(TangentAngle(flat, {1, -1e-9, 0}), 2 * kPi - 1e-9, 1e-12);
}

TEST(Mesh, RayCasterAgreesWithBruteForce) {
  const TriangleMesh m = IcoSphere(1.0, 3);
  const MeshRayCaster caster(m);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int hits = 0;
  for (int i = 0; i < 300; ++i) {
    const Vec3 o{3 * u(rng), 3 * u(rng), 3 * u(rng)};
    const Vec3 d = Normalized(Vec3{u(rng), u(rng), u(rng)} - 0.3 * o);
    const auto hit = caster.Intersect(o, d, 0.0, 100.0);
    // Brute force: the nearest of all triangles by the same intersection routine on a one-
    // triangle mesh.
    double best = INFINITY;
    for (const auto& t : m.triangles) {
      TriangleMesh one;
      one.positions = {m.positions[t[0]], m.positions[t[1]], m.positions[t[2]]};
      one.triangles = {{0, 1, 2}};
      if (auto h = MeshRayCaster(one).Intersect(o, d, 0.0, 100.0)) best = std::min(best, h->t);
    }
    ASSERT_EQ(hit.has_value(), std::isfinite(best)) << i;
    if (hit) {
      ++hits;
      EXPECT_NEAR(hit->t, best, 1e-12) << i;
      // The hit lies on the unit sphere's inscribed polyhedron.
      const double radius = Norm(o + hit->t * d);
      EXPECT_GT(radius, 0.99);
      EXPECT_LE(radius, 1.0 + 1e-12);
    }
  }
  EXPECT_GT(hits, 50);
}

TEST(Mesh, PointLightLightsTheNearHalfWithInverseSquareFallOff) {
  const TriangleMesh m = IcoSphere(1.0, 3);
  const MeshRayCaster caster(m);
  const auto normals = VertexNormals(m);
  const auto areas = VertexAreas(m);
  const PointLight light{{0, 0, 10.0}, 2.0};
  const std::vector<double> power = PointLightPower(m, normals, areas, caster, light);
  double total = 0.0;
  for (int i = 0; i < m.num_vertices(); ++i) {
    total += power[i];
    if (m.positions[i][2] < -0.05) {
      EXPECT_EQ(power[i], 0.0) << "vertex " << i;
    }
  }
  // A unit sphere seen from 10 mm intercepts P * (1 - cos(asin(1/10))) / 2 of the light.
  const double expected = 2.0 * (1.0 - std::cos(std::asin(0.1))) / 2.0;
  EXPECT_NEAR(total / expected, 1.0, /*max_rel_error=*/0.03);
  // The top vertex gets E = P / (4 pi 9^2) per area.
  int top = 0;
  for (int i = 0; i < m.num_vertices(); ++i)
    if (m.positions[i][2] > m.positions[top][2]) top = i;
  EXPECT_NEAR(power[top] / areas[top], 2.0 / (4 * kPi * 81.0), 1e-3 * 2.0 / (4 * kPi * 81.0));
  // A second sphere between light and the first shadows its top.
  TriangleMesh two = m;
  for (const Vec3& p : m.positions) two.positions.push_back(0.5 * p + Vec3{0, 0, 5});
  for (const auto& t : m.triangles)
    two.triangles.push_back({t[0] + m.num_vertices(), t[1] + m.num_vertices(),
                             t[2] + m.num_vertices()});
  const MeshRayCaster caster2(two);
  const auto p2 = PointLightPower(two, VertexNormals(two), VertexAreas(two), caster2, light);
  EXPECT_EQ(p2[top], 0.0);
}

}  // namespace
}  // namespace lucent
