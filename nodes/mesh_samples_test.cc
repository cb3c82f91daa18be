#include "nodes/mesh_samples.h"

#include "nodes/test_mesh_sweep.h"
#include "storage/errors.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace lucent {
namespace {

TEST(MeshSamples, SelectionTakesTheClosestUsableLight) {
  const MeshSurface s = MeshSurface::Of(IcoSphere(1.0, 1));
  const std::vector<Vec3> spots = {s.mesh.positions[0], s.mesh.positions[5], s.mesh.positions[5]};
  std::vector<int32_t> sel = SelectClosestLights(s, {true, true, true}, spots);
  EXPECT_EQ(sel[0], 0);
  EXPECT_EQ(sel[5], 1);  // a tie goes to the lower frame
  for (int v = 0; v < s.num_vertices(); ++v) {
    const double d0 = Norm(s.mesh.positions[v] - spots[0]);
    const double d1 = Norm(s.mesh.positions[v] - spots[1]);
    // Equidistant vertices of the symmetric sphere may go either way by rounding.
    if (std::abs(d0 - d1) > 1e-12) {
      EXPECT_EQ(sel[v], d0 < d1 ? 0 : 1) << v;
    }
  }
  sel = SelectClosestLights(s, {false, false, true}, spots);
  for (int32_t f : sel) EXPECT_EQ(f, 2);
  sel = SelectClosestLights(s, {false, false, false}, spots);
  for (int32_t f : sel) EXPECT_EQ(f, -1);
}

TEST(MeshSamples, BinsChordDistancesTangentAnglesAndSkipsTheLitVertex) {
  TestMeshSweepOptions o;
  o.subdivisions = 2;
  const MeshSurface s = MeshSurface::Of(IcoSphere(o.radius_mm, o.subdivisions));
  const int lit = 17;
  Frame f = Frame::Zeros(s.num_vertices(), 1, o.channels);
  for (int v = 0; v < s.num_vertices(); ++v)
    for (int ch = 0; ch < 3; ++ch)
      f.at(v, 0, ch) = static_cast<float>(TestMeshValue(o, s.mesh, s.frames, lit, v, ch));
  // Two vertices near the lit one, bright in every channel: one loses channel 1 to a NaN, the
  // other channel 2 to saturation.
  std::vector<int> near;
  for (int v = 0; v < s.num_vertices(); ++v)
    if (v != lit) near.push_back(v);
  std::sort(near.begin(), near.end(), [&](int a, int c) {
    return Norm(s.mesh.positions[a] - s.mesh.positions[lit]) <
           Norm(s.mesh.positions[c] - s.mesh.positions[lit]);
  });
  const int nan_vertex = near[0], saturated_vertex = near[1];
  f.at(nan_vertex, 0, 1) = NAN;
  f.at(saturated_vertex, 0, 2) = 1e9;
  SampleBinningOptions b;
  b.noise_floor = 1e-4;
  b.saturation = 1e8;
  b.num_segments = 8;
  const BinnedSamples out = BinMeshSamples(f, s, lit, s.mesh.positions[lit], b);
  EXPECT_EQ(out.excluded, 1);
  // Every channel has its own samples: nan_vertex stays a sample of channels 0 and 2,
  // saturated_vertex of 0 and 1 (issue 13); a vertex is dropped only when no channel is valid.
  EXPECT_EQ(out.non_finite, 0);
  EXPECT_EQ(out.saturated, 0);
  EXPECT_GE(out.partial, 2);
  EXPECT_EQ(out.considered, s.num_vertices());
  EXPECT_EQ(out.size() + out.below_noise + 1, s.num_vertices());
  int expected = 0;
  for (int v = 0; v < s.num_vertices(); ++v) {
    bool valid = false;
    for (int ch = 0; ch < 3; ++ch)
      valid = valid || (std::isfinite(f.at(v, 0, ch)) && f.at(v, 0, ch) > b.noise_threshold * b.noise_floor &&
                        f.at(v, 0, ch) < b.saturation);
    expected += v != lit && valid ? 1 : 0;
  }
  EXPECT_EQ(out.size(), expected);
  EXPECT_GT(out.size(), 50);
  int seen = 0;
  for (int i = 0; i < out.size(); ++i) {
    if (out.pixel[i] == nan_vertex) {
      EXPECT_TRUE(std::isnan(out.samples.value[i * 3 + 1]));
      EXPECT_EQ(out.samples.value[i * 3 + 2], f.at(nan_vertex, 0, 2));
      ++seen;
    }
    if (out.pixel[i] == saturated_vertex) {
      EXPECT_TRUE(std::isnan(out.samples.value[i * 3 + 2]));
      EXPECT_EQ(out.samples.value[i * 3 + 1], f.at(saturated_vertex, 0, 1));
      ++seen;
    }
  }
  EXPECT_EQ(seen, 2);
  for (int i = 0; i < out.size(); ++i) {
    const int v = out.pixel[i];
    ASSERT_NE(v, lit);
    const Vec3 d = s.mesh.positions[v] - s.mesh.positions[lit];
    EXPECT_DOUBLE_EQ(out.samples.r_mm[i], Norm(d));
    EXPECT_DOUBLE_EQ(out.samples.theta[i], TangentAngle(s.frames[lit], d));
    const float g = f.at(v, 0, 1);
    if (std::isfinite(g) && g > b.noise_threshold * b.noise_floor) {
      EXPECT_EQ(out.samples.value[i * 3 + 1], g);
    } else {
      EXPECT_TRUE(std::isnan(out.samples.value[i * 3 + 1])) << "vertex " << v;
    }
    if (i > 0) {
      EXPECT_GE(out.segment[i], out.segment[i - 1]);
    }
  }
  Frame wrong = Frame::Zeros(s.num_vertices() + 1, 1, o.channels);
  EXPECT_THROW(BinMeshSamples(wrong, s, lit, s.mesh.positions[lit], b), DataError);
  EXPECT_THROW(BinMeshSamples(f, s, s.num_vertices(), s.mesh.positions[lit], b), DataError);
}

TEST(MeshSamples, UnstableFitsReduceTheOrderThenFail) {
  // Two terms whose fast one decays within a tenth of an edge: the mesh cannot see it, so the
  // stable fit has one term.
  const MeshSurface s = MeshSurface::Of(IcoSphere(5.0, 3));
  PointSamples samples;
  samples.num_channels = 1;
  for (int i = 1; i <= 60; ++i) {
    const double r = 0.2 * i;
    samples.r_mm.push_back(r);
    samples.theta.push_back(0.0);
    samples.value.push_back(std::exp(-0.7 * r) + 40.0 * std::exp(-60.0 * r));
  }
  const std::vector<VariantSpec> variants = {ParseVariantName("iso_shared", 3)};
  FitStageOptions options;
  MeshStabilityOptions stability;
  stability.max_falloff_edges = 4.0;
  FitStageCounters counters;
  const auto results =
      FitMeshVariants(samples, variants, options, s.mean_edge_mm, stability, &counters);
  ASSERT_EQ(results[0].status, PointStatus::kFitted);
  const ExpProfile& p = results[0].model.profiles[0];
  for (double d : p.falloff_per_mm) EXPECT_LE(d, 4.0 / s.mean_edge_mm);
  EXPECT_GE(counters.profiles_reduced_order, 1);
  // Pure noise has no stable fit at any order.
  PointSamples noise = samples;
  for (int i = 0; i < noise.size(); ++i) noise.value[i] = 1.0 + 0.9 * std::sin(37.0 * i);
  stability.max_log_error = 0.1;
  FitStageCounters c2;
  EXPECT_EQ(FitMeshVariants(noise, variants, options, s.mean_edge_mm, stability, &c2)[0].status,
            PointStatus::kFailed);
  EXPECT_EQ(c2.fits_failed, 1);
}

TEST(MeshSamples, NearestFittedVertexWalksTheMesh) {
  const MeshSurface s = MeshSurface::Of(IcoSphere(1.0, 2));
  std::vector<bool> fitted(s.num_vertices(), false);
  EXPECT_EQ(NearestFittedVertex(s, fitted, 0, 3), -1);
  const int far = s.neighbours[s.neighbours[0][0]].back();
  fitted[far] = true;
  const int found = NearestFittedVertex(s, fitted, 0, 3);
  EXPECT_EQ(found, far);
  // A direct neighbour wins over anything two edges away.
  fitted[s.neighbours[0][2]] = true;
  EXPECT_EQ(NearestFittedVertex(s, fitted, 0, 3), s.neighbours[0][2]);
  EXPECT_EQ(NearestFittedVertex(s, std::vector<bool>(s.num_vertices(), false), 0, 0), -1);
}

}  // namespace
}  // namespace lucent
