#include "synth/mesh_transport.h"

#include "synth/transport.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <vector>

namespace lucent {
namespace {

constexpr double kPi = std::numbers::pi;

LevelSetOptions Sphere(double radius_mm, double voxel_mm) {
  LevelSetOptions o;
  o.shape = LevelSetShape::kSphere;
  o.radius_mm = radius_mm;
  o.voxel_mm = voxel_mm;
  return o;
}

// A homogeneous grey medium: sigma_s and sigma_a in 1/mm, isotropic unless g is given.
VolumeOptions Homogeneous(double sigma_s, double sigma_a, double eta, double g = 0.0) {
  VolumeOptions v;
  v.generator = VolumeGenerator::kHomogeneous;
  v.medium = MediumOptions{"", {sigma_s}, {sigma_a}, g};
  v.eta = eta;
  v.voxel_mm = 1.0;
  v.extent_mm = {4.0, 4.0, 4.0};
  return v;
}

// The vertex nearest to the sphere's pole on +z.
int TopVertex(const TriangleMesh& mesh) {
  int best = 0;
  for (int i = 1; i < mesh.num_vertices(); ++i) {
    if (mesh.positions[i][2] > mesh.positions[best][2]) best = i;
  }
  return best;
}

struct Scene {
  explicit Scene(const LevelSetOptions& shape, const VolumeOptions& medium)
      : level_set(LevelSet::Build(shape)),
        mesh(level_set.ExtractMesh(0.0)),
        volume(Volume::Build(medium)),
        transport(level_set, mesh, volume, Vec3{0, 0, 0}) {}
  LevelSet level_set;
  TriangleMesh mesh;
  Volume volume;
  MeshTransport transport;
};

TEST(MeshTransportTest, EnergyBalanceAndFrameUnits) {
  const Scene scene(Sphere(3.0, 0.3), Homogeneous(2.0, 0.2, 1.4));
  MeshTransportOptions o;
  o.paths = 20000;
  MeshTransportStats stats;
  const int lit = TopVertex(scene.mesh);
  const double power = 2.5;
  const Frame frame = scene.transport.RenderVertex(lit, power, o, 7, &stats);
  ASSERT_EQ(frame.width, scene.mesh.num_vertices());
  ASSERT_EQ(frame.height, 1);
  EXPECT_NEAR(stats.specular, FresnelDielectric(1.0, 1.4), 1e-12) << stats;
  // Russian roulette conserves the weight in expectation only: the balance holds to the noise
  // of 20000 paths, ~0.3 % (1 sigma) of the weight near the roulette threshold; 2 % is > 5 sigma.
  EXPECT_NEAR(stats.specular + stats.exited + stats.absorbed + stats.lost, 1.0, 0.02) << stats;
  EXPECT_GT(stats.exited, 0.3) << stats;
  EXPECT_GT(stats.absorbed, 0.1) << stats;
  EXPECT_EQ(stats.dropped, 0.0);
  // The frame is exitance per unit area: sum_i value_i A_i = power x the scored flux (float
  // rounding of the values only).
  double flux = 0.0;
  for (int i = 0; i < frame.width; ++i) {
    ASSERT_GE(frame.at(i, 0), 0.0f);
    flux += frame.at(i, 0) * scene.transport.areas()[i];
  }
  EXPECT_NEAR(flux / (power * stats.exited), 1.0, 1e-5);
  // The light leaves mostly near the lit vertex: more at the pole than at the antipode.
  const int antipode = scene.transport.NearestVertex({0.0, 0.0, -3.0});
  EXPECT_GT(frame.at(lit, 0), 10.0 * frame.at(antipode, 0));
}

TEST(MeshTransportTest, NoAbsorptionLetsEverythingOut) {
  const Scene scene(Sphere(2.0, 0.25), Homogeneous(3.0, 0.0, 1.3, 0.5));
  MeshTransportOptions o;
  o.paths = 20000;
  MeshTransportStats stats;
  scene.transport.RenderVertex(TopVertex(scene.mesh), 1.0, o, 3, &stats);
  EXPECT_EQ(stats.absorbed, 0.0);
  // As above: roulette noise only (lost is 0: no path reaches max_bounces).
  EXPECT_NEAR(stats.specular + stats.exited, 1.0, 0.02) << stats;
  EXPECT_EQ(stats.lost, 0.0);
}

TEST(MeshTransportTest, DeterministicForAnyThreadCount) {
  const Scene scene(Sphere(3.0, 0.4), Homogeneous(2.0, 0.1, 1.3));
  MeshTransportOptions o;
  o.paths = 3000;
  o.threads = 1;
  const Frame a = scene.transport.RenderVertex(5, 1.0, o, 11);
  o.threads = 3;
  const Frame b = scene.transport.RenderVertex(5, 1.0, o, 11);
  EXPECT_EQ(a.pixels, b.pixels);
  const Frame c = scene.transport.RenderVertex(5, 1.0, o, 12);
  EXPECT_NE(a.pixels, c.pixels);
}

TEST(MeshTransportTest, SingleScatteringOffDropsExactlyTheOnceScattered) {
  const Scene scene(Sphere(3.0, 0.4), Homogeneous(1.0, 0.3, 1.3));
  MeshTransportOptions o;
  o.paths = 5000;
  MeshTransportStats on, off;
  const Frame all = scene.transport.RenderVertex(0, 1.0, o, 5, &on);
  o.single_scattering = false;
  const Frame multiple = scene.transport.RenderVertex(0, 1.0, o, 5, &off);
  // The same walks (the switch only changes the scoring): what is dropped is what is missing.
  EXPECT_GT(off.dropped, 0.01) << off;
  EXPECT_NEAR(off.exited + off.dropped, on.exited, 1e-12);
  for (int i = 0; i < all.width; ++i) ASSERT_LE(multiple.at(i, 0), all.at(i, 0));
}

TEST(MeshTransportTest, SourcesAreTheSuperpositionOfVertexFrames) {
  const Scene scene(Sphere(3.0, 0.4), Homogeneous(2.0, 0.3, 1.3));
  MeshTransportOptions o;
  o.paths = 40000;
  // Two vertices with powers 1 and 3: the frame's total flux is that of 1 x s_a + 3 x s_b.
  const int a = TopVertex(scene.mesh);
  const int b = scene.transport.NearestVertex({0.0, 0.0, -3.0});
  std::vector<double> power(scene.mesh.num_vertices(), 0.0);
  power[a] = 1.0;
  power[b] = 3.0;
  const Frame sum = scene.transport.RenderSources(power, o, 9);
  const Frame fa = scene.transport.RenderVertex(a, 1.0, o, 10);
  const Frame fb = scene.transport.RenderVertex(b, 3.0, o, 11);
  // Near each lit vertex one source dominates: its value is that frame's, to the Monte Carlo
  // noise of ~10000 (a) and ~30000 (b) paths there, a few %; 10 % is a wide margin.
  EXPECT_NEAR(sum.at(a, 0) / (fa.at(a, 0) + fb.at(a, 0)), 1.0, 0.1);
  EXPECT_NEAR(sum.at(b, 0) / (fa.at(b, 0) + fb.at(b, 0)), 1.0, 0.1);
  EXPECT_THROW(scene.transport.RenderSources(std::vector<double>(3, 1.0), o, 1),
               std::invalid_argument);
}

// The exitance of a planar frame (pi x the exit estimator's radiance, synth/transport.h) in
// rings of `bin` mm around the frame's centre: flux over ring area, by pixel centres.
std::vector<double> PlanarProfile(const Frame& frame, double pitch, double bin, int bins) {
  std::vector<double> flux(bins, 0.0);
  for (int y = 0; y < frame.height; ++y) {
    for (int x = 0; x < frame.width; ++x) {
      const double d =
          std::hypot((x + 0.5 - frame.width / 2.0) * pitch, (y + 0.5 - frame.height / 2.0) * pitch);
      const int b = static_cast<int>(d / bin);
      if (b < bins) flux[b] += kPi * frame.at(x, y) * pitch * pitch;
    }
  }
  for (int b = 0; b < bins; ++b) flux[b] /= kPi * bin * bin * (2 * b + 1);
  return flux;
}

TEST(MeshTransportTest, LargeSphereMatchesTheSemiInfiniteSlab) {
  // A sphere of radius 30 mm, a medium of diffusion length 1 / sqrt(3 sigma_a sigma_t') = 1.3 mm:
  // within 2 mm of the lit vertex the surface departs from its tangent plane by at most
  // 2^2 / (2 x 30) = 0.07 mm, so the exitance must match the planar transport's.
  const VolumeOptions medium = Homogeneous(2.0, 0.1, 1.3);
  const Scene scene(Sphere(30.0, 0.5), medium);
  MeshTransportOptions o;
  o.paths = 200000;
  const int lit = TopVertex(scene.mesh);
  const Frame mesh_frame = scene.transport.RenderVertex(lit, 1.0, o, 21);

  LaserOptions laser;
  laser.sigma_mm = 0.0;
  TransportOptions planar;
  planar.estimator = TransportEstimator::kExit;
  planar.paths = 200000;
  planar.fov_cutoff_weight = 0.0;
  const double pitch = 0.05;
  const SpotGeometry geometry{80.0, 80.0, 160, 160, pitch};
  const Frame slab = RenderSpot(Volume::Build(medium), laser, planar, geometry, 22, nullptr);
  const double bin = 0.05;
  const std::vector<double> profile = PlanarProfile(slab, pitch, bin, 80);
  auto exitance = [&](double r) {
    const int b = std::min(static_cast<int>(r / bin), 79);
    return profile[b];
  };

  // A vertex value averages the exitance over its hat function (synth/mesh_transport.h), and
  // vertices an edge (~0.5 mm) from the lit one reach into the steep near field. So the slab's
  // profile goes through the same hat functions: ring by ring, the flux the ring's vertices
  // hold, sum of value_i A_i, against the integral over the mesh of the ring's hat functions
  // times the slab's exitance at the same distance (the centroids of 8 x 8 sub-triangles of
  // each triangle).
  const std::vector<double>& areas = scene.transport.areas();
  const Vec3 x_lit = scene.mesh.positions[lit];
  for (double r0 : {1.0, 1.5}) {
    const double r1 = r0 + 0.5;
    auto in_ring = [&](int v) {
      const double d = Norm(scene.mesh.positions[v] - x_lit);
      return d >= r0 && d < r1;
    };
    double measured = 0.0;
    for (int i = 0; i < mesh_frame.width; ++i) {
      if (in_ring(i)) measured += mesh_frame.at(i, 0) * areas[i];
    }
    double predicted = 0.0;
    constexpr int kSub = 8;
    for (const auto& t : scene.mesh.triangles) {
      const Vec3 &a = scene.mesh.positions[t[0]], &b = scene.mesh.positions[t[1]],
                 &c = scene.mesh.positions[t[2]];
      if (Norm(a - x_lit) > r1 + 2.0) continue;
      const double in[3] = {
          in_ring(t[0]) ? 1.0 : 0.0, in_ring(t[1]) ? 1.0 : 0.0, in_ring(t[2]) ? 1.0 : 0.0};
      if (in[0] + in[1] + in[2] == 0.0) continue;
      const double area = 0.5 * Norm(Cross(b - a, c - a)) / (kSub * kSub);
      for (int i = 0; i < kSub; ++i) {
        for (int j = 0; i + j < kSub; ++j) {
          for (int up = 0; up < 2 && (up == 0 || i + j < kSub - 1); ++up) {
            const double u = (i + (up ? 2.0 : 1.0) / 3.0) / kSub;
            const double v = (j + (up ? 2.0 : 1.0) / 3.0) / kSub;
            const double w = 1.0 - u - v;
            const Vec3 x = w * a + u * b + v * c;
            predicted += (w * in[0] + u * in[1] + v * in[2]) * exitance(Norm(x - x_lit)) * area;
          }
        }
      }
    }
    // Tolerance: Monte Carlo noise of both, ~1 % per ring for 200000 paths; the sphere's
    // curvature, which brings the surface closer to the light below it (+6 % at 1.5-2 mm on a
    // 20 mm sphere, measured by exit distance, so ~4 % on 30 mm); the faceted level set's
    // normals (~1 %): 10 %.
    std::printf("ring %.1f-%.1f mm: mesh/slab %.4f\n", r0, r1, measured / predicted);
    EXPECT_NEAR(measured / predicted, 1.0, /*max_rel_error=*/0.10)
        << "ring " << r0 << "-" << r1 << " mm: mesh " << measured << ", slab " << predicted;
  }
}

}  // namespace
}  // namespace lucent
