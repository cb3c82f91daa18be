#include "nodes/mesh_render.h"

#include "model/mesh.h"
#include "storage/errors.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace lucent {
namespace {

constexpr double kPi = 3.14159265358979323846;

// A field of N x 1 vertices, each with a single-segment, shared-fall-off model (Eq. 9) made by
// `model_of(v)`, and rho from `rho_of(v, ch)`.
template <typename ModelOf, typename RhoOf>
FittedField MakeField(int n,
                      const std::vector<std::string>& channels,
                      ModelOf model_of,
                      RhoOf rho_of) {
  FittedField f;
  f.width = n;
  f.height = 1;
  f.channels = channels;
  f.variant = {"iso_n3", VariantKind::kExponential, 1, true, 3};
  f.points.resize(n);
  const int nc = static_cast<int>(channels.size());
  for (int v = 0; v < n; ++v) {
    PointResult& p = f.points[v];
    p.status = PointStatus::kFitted;
    p.model.num_segments = 1;
    p.model.num_channels = nc;
    p.model.shared_falloff = true;
    p.model.channel_scale.assign(nc, 1.0);
    for (int ch = 1; ch < nc; ++ch) p.model.channel_scale[ch] = 1.0 - 0.2 * ch;
    p.model.profiles = {model_of(v)};
  }
  f.texture.width = n;
  f.texture.height = 1;
  f.texture.num_channels = nc;
  for (int v = 0; v < n; ++v)
    for (int ch = 0; ch < nc; ++ch) {
      f.texture.rho.push_back(rho_of(v, ch));
      f.texture.count.push_back(1);
    }
  return f;
}

FittedField Homogeneous(int n, ExpProfile profile) {
  return MakeField(
      n, {"Y"}, [&](int) { return profile; }, [](int, int) { return 1.0; });
}

// The mean of profile(max(r, r_min)) over a disc of radius R, by 4000 rings (relative error
// ~1e-7).
double ClampedDiscMean(const ExpProfile& profile, double radius, double r_min) {
  constexpr int kRings = 4000;
  double mean = 0.0;
  for (int j = 0; j < kRings; ++j) {
    const double r = radius * (j + 0.5) / kRings;
    mean += (2.0 * j + 1.0) / (double(kRings) * kRings) * profile.Eval(std::max(r, r_min));
  }
  return mean;
}

// Each vertex's distance to its nearest neighbour, from the triangles' edges.
std::vector<double> NearestDistances(const TriangleMesh& mesh) {
  std::vector<double> d(mesh.num_vertices(), 1e300);
  for (const auto& t : mesh.triangles)
    for (int a = 0; a < 3; ++a) {
      const int i = t[a], j = t[(a + 1) % 3];
      const double e = Norm(mesh.positions[i] - mesh.positions[j]);
      d[i] = std::min(d[i], e);
      d[j] = std::min(d[j], e);
    }
  return d;
}

// The brute-force sum of the header of nodes/mesh_render.h, written out independently: the self
// term by a fine numerical disc average of the profile, clamped at the nearest neighbour.
std::vector<double> BruteForceRelight(const TriangleMesh& mesh,
                                      const FittedField& field,
                                      const PointLight& light) {
  const int n = mesh.num_vertices(), nc = static_cast<int>(field.channels.size());
  const std::vector<double> areas = VertexAreas(mesh);
  const std::vector<Vec3> normals = VertexNormals(mesh);
  const MeshRayCaster caster(mesh);
  const std::vector<double> power = PointLightPower(mesh, normals, areas, caster, light);
  const std::vector<double> r_min = NearestDistances(mesh);
  std::vector<double> out(static_cast<size_t>(n) * nc, 0.0);
  for (int o = 0; o < n; ++o)
    for (int i = 0; i < n; ++i) {
      if (!(power[i] > 0.0)) continue;
      const PointModel& m = field.points[i].model;
      double rd = 0.0;
      if (i == o) {
        rd = ClampedDiscMean(m.profiles[0], std::sqrt(areas[i] / kPi), r_min[i]);
      } else {
        rd = m.profiles[0].Eval(Norm(mesh.positions[o] - mesh.positions[i]));
      }
      for (int ch = 0; ch < nc; ++ch)
        out[o * nc + ch] += field.texture.rho[o * nc + ch] * power[i] * m.channel_scale[ch] * rd;
    }
  return out;
}

double Total(const Frame& f) {
  double s = 0.0;
  for (float v : f.pixels) s += v;
  return s;
}

TEST(MeshRender, RelightEqualsBruteForceSum) {
  const TriangleMesh mesh = IcoSphere(10.0, 2);  // 162 vertices
  const int n = mesh.num_vertices();
  // Heterogeneous two-term models and a varying texture, three channels.
  const FittedField field = MakeField(
      n,
      {"R", "G", "B"},
      [&](int v) {
        const double z = mesh.positions[v][2] / 10.0;
        return ExpProfile{{2.0 + z, 0.5}, {3.0 + z, 0.5 + 0.1 * z}};
      },
      [&](int v, int ch) { return 0.8 + 0.1 * ch + 0.1 * mesh.positions[v][0] / 10.0; });
  const PointLight light{{30.0, 5.0, 12.0}, 2.5};
  MeshRenderOptions exact;
  exact.relative_cutoff = 0.0;
  MeshRenderStats stats;
  const Frame out = RelightMesh(mesh, field, light, exact, &stats);
  const std::vector<double> truth = BruteForceRelight(mesh, field, light);
  ASSERT_EQ(out.width, n);
  ASSERT_EQ(out.height, 1);
  // float32 output and the 4000-ring quadrature of the self term (error ~1e-7 relative).
  constexpr double kMaxRelError = 1e-5;
  int lit = 0;
  for (int v = 0; v < n; ++v)
    for (int ch = 0; ch < 3; ++ch) {
      ASSERT_GT(truth[v * 3 + ch], 0.0) << v;
      EXPECT_NEAR(out.at(v, 0, ch), truth[v * 3 + ch], kMaxRelError * truth[v * 3 + ch])
          << "vertex " << v << " channel " << ch;
    }
  const std::vector<Vec3> normals = VertexNormals(mesh);
  for (int v = 0; v < n; ++v) lit += Dot(normals[v], light.position_mm - mesh.positions[v]) > 0;
  EXPECT_EQ(stats.sources, lit) << stats;  // every vertex facing the light (convex: no shadows)
  EXPECT_EQ(stats.pairs_skipped, 0) << stats;
  EXPECT_GT(stats.self_fraction, 0.0);
  EXPECT_LT(stats.self_fraction, 1.0);

  // A cut-off of 1e-3 skips the pairs beyond ln(1e3) / d_min (~10-15 mm here); what it drops is
  // bounded by sum over sources of E_i A_i 1e-3 Rd_i(0) rho(xo) (the header's bound).
  MeshRenderOptions cutoff;
  cutoff.relative_cutoff = 1e-3;
  MeshRenderStats cut_stats;
  const Frame cut = RelightMesh(mesh, field, light, cutoff, &cut_stats);
  EXPECT_GT(cut_stats.pairs_skipped, 0) << cut_stats;
  const std::vector<double> power =
      PointLightPower(mesh, VertexNormals(mesh), VertexAreas(mesh), MeshRayCaster(mesh), light);
  double bound = 0.0;
  for (int i = 0; i < n; ++i)
    if (power[i] > 0.0)
      bound += power[i] * 1e-3 *
               (field.points[i].model.profiles[0].c[0] + field.points[i].model.profiles[0].c[1]);
  for (int v = 0; v < n; ++v)
    for (int ch = 0; ch < 3; ++ch) {
      const double dropped = out.at(v, 0, ch) - cut.at(v, 0, ch);
      EXPECT_GE(dropped, -1e-6 * out.at(v, 0, ch));
      EXPECT_LE(dropped, bound * field.texture.rho[v * 3 + ch] + 1e-6 * out.at(v, 0, ch));
    }
}

TEST(MeshRender, SegmentedModelsTakeTheDirectionInTheSourceTangentFrame) {
  const TriangleMesh mesh = IcoSphere(10.0, 2);
  const int n = mesh.num_vertices();
  // Four segments of different strength (the tangent-frame attempt of docs/mesh.md).
  FittedField field = MakeField(
      n,
      {"Y"},
      [](int) {
        return ExpProfile{{1.0}, {0.4}};
      },
      [](int, int) { return 1.0; });
  field.variant = {"seg4_shared", VariantKind::kExponential, 4, true, 3};
  for (PointResult& p : field.points) {
    p.model.num_segments = 4;
    p.model.profiles = {ExpProfile{{1.0}, {0.4}},
                        ExpProfile{{3.0}, {0.4}},
                        ExpProfile{{0.5}, {0.3}},
                        ExpProfile{{2.0}, {0.5}}};
  }
  const PointLight light{{20.0, 25.0, 10.0}, 1.0};
  MeshRenderOptions exact;
  exact.relative_cutoff = 0.0;
  const Frame out = RelightMesh(mesh, field, light, exact);
  const std::vector<double> areas = VertexAreas(mesh);
  const std::vector<Vec3> normals = VertexNormals(mesh);
  const std::vector<TangentFrame> frames = VertexTangentFrames(normals);
  const std::vector<double> power =
      PointLightPower(mesh, normals, areas, MeshRayCaster(mesh), light);
  const std::vector<double> r_min = NearestDistances(mesh);
  double worst = 0.0;
  for (int o = 0; o < n; ++o) {
    double sum = 0.0;
    for (int i = 0; i < n; ++i) {
      if (!(power[i] > 0.0)) continue;
      const Vec3 d = mesh.positions[o] - mesh.positions[i];
      sum +=
          power[i] * (i == o ? MeshSelfResponse(
                                   field, i, 0, areas[i], r_min[i], MeshSelfTerm::kClampedDiscMean)
                             : field.points[i].model.Eval(0, Norm(d), TangentAngle(frames[i], d)));
    }
    worst = std::max(worst, std::abs(out.at(o, 0) - sum) / sum);
  }
  EXPECT_LT(worst, 1e-6);  // float32 output
  // Isotropic with the segments' mean would differ: the direction matters.
  FittedField iso = field;
  iso.variant.num_segments = 1;
  for (PointResult& p : iso.points) {
    p.model.num_segments = 1;
    p.model.profiles = {ExpProfile{{1.625}, {0.4}}};
  }
  const Frame flat = RelightMesh(mesh, iso, light, exact);
  double differ = 0.0;
  for (int o = 0; o < n; ++o)
    differ = std::max(differ, std::abs(flat.at(o, 0) / out.at(o, 0) - 1.0));
  EXPECT_GT(differ, 0.1);
}

TEST(MeshRender, SelfTermClampedDiscMeanAgainstDiscMeanAndZeroDistance) {
  const TriangleMesh mesh = IcoSphere(10.0, 2);
  const int n = mesh.num_vertices();
  // A steep first term (d = 4/mm against a vertex disc radius of ~1.3 mm) where r -> 0, the disc
  // mean and the clamp differ most.
  const ExpProfile profile{{5.0, 0.3}, {4.0, 0.15}};
  const FittedField field = Homogeneous(n, profile);
  const std::vector<double> areas = VertexAreas(mesh);
  const std::vector<double> r_min = NearestDistances(mesh);
  const double radius = std::sqrt(areas[0] / kPi);
  using S = MeshSelfTerm;
  // On this mesh the nearest neighbour lies outside the disc: the clamped mean is Rd(r_min).
  ASSERT_GT(r_min[0], radius);
  EXPECT_NEAR(MeshSelfResponse(field, 0, 0, areas[0], r_min[0], S::kClampedDiscMean),
              profile.Eval(r_min[0]),
              1e-12 * profile.Eval(r_min[0]));
  // A clamp inside the disc: the closed form against the ring quadrature.
  for (double f : {0.0, 0.05, 0.3, 0.9}) {
    const double q = ClampedDiscMean(profile, radius, f * radius);
    EXPECT_NEAR(
        MeshSelfResponse(field, 0, 0, areas[0], f * radius, S::kClampedDiscMean), q, 1e-6 * q)
        << f;
  }
  // The unclamped disc mean ignores r_min; Rd(0) is the sum of the c_k.
  const double disc = MeshSelfResponse(field, 0, 0, areas[0], r_min[0], S::kDiscMean);
  EXPECT_NEAR(disc, ClampedDiscMean(profile, radius, 0.0), 1e-6 * disc);
  EXPECT_DOUBLE_EQ(MeshSelfResponse(field, 0, 0, areas[0], r_min[0], S::kZeroDistance), 5.3);

  const PointLight light{{0.0, 0.0, 40.0}, 1.0};
  MeshRenderOptions zero, unclamped;
  zero.self_term = S::kZeroDistance;
  unclamped.self_term = S::kDiscMean;
  MeshRenderStats clamped_stats, disc_stats, zero_stats;
  const Frame a = RelightMesh(mesh, field, light, {}, &clamped_stats);
  const Frame b = RelightMesh(mesh, field, light, zero, &zero_stats);
  const Frame c = RelightMesh(mesh, field, light, unclamped, &disc_stats);
  // The renders differ exactly by sum_i E_i A_i (Rd(0) - clamped mean_i) at each lit vertex.
  const std::vector<Vec3> normals = VertexNormals(mesh);
  const std::vector<double> power =
      PointLightPower(mesh, normals, areas, MeshRayCaster(mesh), light);
  double diff_expected = 0.0;
  for (int v = 0; v < n; ++v) {
    const double self = MeshSelfResponse(field, v, 0, areas[v], r_min[v], S::kClampedDiscMean);
    const double d = power[v] * (5.3 - self);
    EXPECT_NEAR(b.at(v, 0) - a.at(v, 0), d, 1e-5 * b.at(v, 0)) << v;
    diff_expected += d;
  }
  std::printf(
      "self term at R = %.3f mm, r_min = %.3f mm: clamped %.4f, disc mean %.4f, Rd(0) %.4f; "
      "relit total x%.3f (disc mean), x%.3f (Rd(0)) of the clamped one; self share %.1f %%, "
      "%.1f %%, %.1f %%\n",
      radius,
      r_min[0],
      profile.Eval(r_min[0]),
      disc,
      5.3,
      Total(c) / Total(a),
      Total(b) / Total(a),
      100 * clamped_stats.self_fraction,
      100 * disc_stats.self_fraction,
      100 * zero_stats.self_fraction);
  EXPECT_NEAR(Total(b) - Total(a), diff_expected, 1e-4 * Total(b));
  // The extrapolation would brighten this object by more than 20 %, the disc mean by less.
  EXPECT_GT(Total(b) / Total(a), 1.2);
  EXPECT_GT(Total(c), Total(a));
  EXPECT_LT(Total(c), Total(b));
}

TEST(MeshRender, LightBehindShowsOnlyScatteredLight) {
  const TriangleMesh mesh = IcoSphere(10.0, 3);  // 642 vertices
  const int n = mesh.num_vertices();
  const PointLight behind{{0.0, 0.0, -60.0}, 1.0};
  // Long range: 1 / d = 20 mm reaches around a sphere of radius 10 mm; short range: 0.2 mm.
  const Frame far = RelightMesh(mesh, Homogeneous(n, ExpProfile{{1.0}, {0.05}}), behind);
  MeshRenderStats short_stats;
  const Frame near =
      RelightMesh(mesh, Homogeneous(n, ExpProfile{{1.0}, {5.0}}), behind, {}, &short_stats);
  const std::vector<double> areas = VertexAreas(mesh);
  const std::vector<double> power =
      PointLightPower(mesh, VertexNormals(mesh), areas, MeshRayCaster(mesh), behind);
  double lit_max_far = 0.0, front_min_far = 1e300, front_max_near = 0.0, lit_max_near = 0.0;
  int front = 0;
  for (int v = 0; v < n; ++v) {
    if (mesh.positions[v][2] > 0.0) {
      EXPECT_EQ(power[v], 0.0) << "camera-side vertex " << v << " is lit directly";
    }
    if (power[v] > 0.0) {
      lit_max_far = std::max(lit_max_far, double(far.at(v, 0)));
      lit_max_near = std::max(lit_max_near, double(near.at(v, 0)));
    }
    if (mesh.positions[v][2] > 5.0) {  // the cap facing the camera at +z
      ++front;
      front_min_far = std::min(front_min_far, double(far.at(v, 0)));
      front_max_near = std::max(front_max_near, double(near.at(v, 0)));
    }
  }
  ASSERT_GT(front, 50);
  // The lit vertices lie below z = -r^2 / 60 = -1.7 mm, so the cap z > 5 mm is 6.7 to 20 mm
  // from every one of them. Far-reaching model: e^{-0.05 * 20} ~ 0.37, so the scattered light
  // there is a sizeable fraction (> 1 %) of the brightest lit vertex's.
  EXPECT_GT(front_min_far, 0.01 * lit_max_far);
  // Short-range model: beyond its cut-off radius ln(1e6) / 5 = 2.8 mm nothing reaches the cap.
  EXPECT_LT(front_max_near, 1e-12 * lit_max_near);
  EXPECT_GT(short_stats.pairs_skipped, 0);
}

TEST(MeshRender, EnergyLinearInPowerAndInverseSquareFarAway) {
  const TriangleMesh mesh = IcoSphere(10.0, 3);
  const FittedField field = Homogeneous(mesh.num_vertices(), ExpProfile{{2.0, 0.4}, {2.0, 0.3}});
  const Vec3 dir = Normalized({0.3, -0.5, 0.8});
  const double d = 2000.0;  // 200 radii
  MeshRenderStats s1;
  const double t1 = Total(RelightMesh(mesh, field, {d * dir, 1.0}, {}, &s1));
  const double t3 = Total(RelightMesh(mesh, field, {d * dir, 3.0}));
  const double t_2d = Total(RelightMesh(mesh, field, {2.0 * d * dir, 1.0}));
  // Linear in power: only float rounding.
  EXPECT_NEAR(t3 / t1, 3.0, 1e-6);
  // Inverse square: the lit cap grows by O((r/d)^2) = 2.5e-5 from d to 2d, the rest is 1/d^2.
  EXPECT_NEAR(t1 / t_2d, 4.0, 4.0 * 1e-3);
  // The power the polyhedron receives against a sphere's P (1 - sqrt(1 - (r/D)^2)) / 2: the
  // 642-vertex icosphere's projected area is within 1 % of the sphere's.
  const double sphere = 0.5 * (1.0 - std::sqrt(1.0 - (10.0 / d) * (10.0 / d)));
  EXPECT_NEAR(s1.received_power, sphere, 0.01 * sphere) << s1;
}

TEST(MeshRender, VerticesWithoutModelLightNothingAndCount) {
  const TriangleMesh mesh = IcoSphere(10.0, 2);
  const int n = mesh.num_vertices();
  FittedField field = Homogeneous(n, ExpProfile{{1.0}, {0.3}});
  const PointLight light{{0.0, 0.0, 50.0}, 1.0};
  const Frame all = RelightMesh(mesh, field, light);
  int removed = 0;
  for (int v = 0; v < n; v += 3) {
    field.points[v].status = v % 2 ? PointStatus::kFailed : PointStatus::kNoSamples;
    field.points[v].model = PointModel{};  // what a failed fit holds: nothing usable
    ++removed;
  }
  MeshRenderStats stats;
  const Frame some = RelightMesh(mesh, field, light, {}, &stats);
  EXPECT_EQ(stats.vertices_without_model, removed);
  EXPECT_GT(stats.lit_without_model, 0);
  for (float v : some.pixels) EXPECT_TRUE(std::isfinite(v));
  EXPECT_LT(Total(some), Total(all));
  EXPECT_GT(Total(some), 0.0);
}

TEST(MeshRender, HeldOutPredictionAndBorrowedModel) {
  const TriangleMesh mesh = IcoSphere(10.0, 2);
  const int n = mesh.num_vertices();
  FittedField field = MakeField(
      n,
      {"Y"},
      [](int v) {
        return ExpProfile{{1.0 + v}, {0.5}};
      },
      [](int v, int) { return 1.0 + 0.01 * v; });
  const int h = 7;
  const Frame p = PredictMeshHeldOut(mesh, field, h);
  for (int o : {0, 20, 100})
    EXPECT_NEAR(
        p.at(o, 0),
        (1.0 + 0.01 * o) * (1.0 + h) * std::exp(-0.5 * Norm(mesh.positions[o] - mesh.positions[h])),
        1e-6 * p.at(o, 0));
  // Without its own model the laser at h uses its nearest vertex's, at distances from h.
  field.points[h].status = PointStatus::kFailed;
  const int m = MeshModelVertex(mesh, field, h);
  ASSERT_NE(m, h);
  ASSERT_GE(m, 0);
  const Frame q = PredictMeshHeldOut(mesh, field, h);
  EXPECT_NEAR(q.at(0, 0),
              1.0 * (1.0 + m) * std::exp(-0.5 * Norm(mesh.positions[0] - mesh.positions[h])),
              1e-6 * q.at(0, 0));
  for (PointResult& r : field.points) r.status = PointStatus::kFailed;
  EXPECT_THROW(PredictMeshHeldOut(mesh, field, h), DataError);
}

TEST(MeshRender, HeldOutMaskAsSpecified) {
  const TriangleMesh mesh = IcoSphere(10.0, 3);
  const int n = mesh.num_vertices();
  const int lit = 5;
  HeldOutOptions options;
  options.noise_floor = 0.01;
  options.saturation = 50.0;
  const double edge = MeanEdgeLength(mesh);
  // Truth: values that pass through every mask; predictions e^0.1 too high where they must be
  // scored and wildly wrong (x e^4) where they must not be.
  Frame truth = Frame::Zeros(n, 1, {"Y"}), pred = Frame::Zeros(n, 1, {"Y"});
  int near = 0, below = 0, saturated = 0, invalid = 0, scored = 0;
  for (int v = 0; v < n; ++v) {
    const double r = Norm(mesh.positions[v] - mesh.positions[lit]);
    double t = 1.0 + 0.1 * (v % 7);
    bool score = true;
    if (r < 1.5 * edge) {
      ++near;  // also the brightest part of a real frame, inside the saturation
      score = false;
    } else if (v % 11 == 0) {
      t = 0.029;  // just under 3 noise floors
      ++below;
      score = false;
    } else if (v % 13 == 0) {
      t = 50.0;  // at saturation
      ++saturated;
      score = false;
    } else if (v % 17 == 0) {
      t = 0.0;
      ++invalid;
      score = false;
    } else {
      ++scored;
    }
    truth.at(v, 0) = static_cast<float>(t);
    pred.at(v, 0) = static_cast<float>(score ? t * std::exp(0.1) : t * std::exp(4.0) + 1.0);
  }
  // 1.5 mean edge lengths take at least the lit vertex and its ring of neighbours.
  ASSERT_GE(near, 1 + static_cast<int>(VertexNeighbours(mesh)[lit].size()));
  const HeldOutError e = ComputeMeshHeldOutError(mesh, pred, truth, lit, options);
  EXPECT_NEAR(e.overall.log_rms, 0.1, 1e-6) << e;
  EXPECT_EQ(e.overall.num_scored, scored) << e;
  EXPECT_EQ(e.overall.num_near_spot, near) << e;
  EXPECT_EQ(e.overall.num_below_floor, below) << e;
  EXPECT_EQ(e.overall.num_saturated, saturated) << e;
  EXPECT_EQ(e.overall.num_invalid_truth, invalid) << e;
  // Without a lit vertex (a relit frame) nothing is masked by distance.
  const HeldOutError all = ComputeMeshHeldOutError(mesh, pred, truth, -1, options);
  EXPECT_EQ(all.overall.num_near_spot, 0);
  EXPECT_EQ(all.overall.num_scored + all.overall.num_below_floor + all.overall.num_saturated +
                all.overall.num_invalid_truth,
            n);
  EXPECT_GT(all.overall.log_rms, 0.1);  // the near vertices' wrong predictions now count
  // A prediction of 0 on a scored vertex enters as a bad prediction.
  int victim = -1;
  for (int v = 0; v < n && victim < 0; ++v)
    if (Norm(mesh.positions[v] - mesh.positions[lit]) > 3 * edge && v % 11 && v % 13 && v % 17)
      victim = v;
  pred.at(victim, 0) = 0.0f;
  const HeldOutError bad = ComputeMeshHeldOutError(mesh, pred, truth, lit, options);
  EXPECT_EQ(bad.overall.num_bad_prediction, 1);
  EXPECT_GT(bad.overall.log_rms, 0.1);
}

// The ray from the eye through pixel (x, y)'s centre, as the rasteriser's camera defines it.
Vec3 PixelRay(const MeshView& view, int x, int y) {
  const Vec3 f = Normalized(view.target_mm - view.eye_mm);
  const Vec3 r = Normalized(Cross(f, view.up));
  const Vec3 u = Cross(r, f);
  const double focal = 0.5 * view.height / std::tan(0.5 * view.vertical_fov_deg * kPi / 180.0);
  return Normalized(f + ((x + 0.5 - 0.5 * view.width) / focal) * r -
                    ((y + 0.5 - 0.5 * view.height) / focal) * u);
}

TEST(MeshRender, RasteriserSilhouetteArea) {
  const double radius = 10.0;
  const TriangleMesh mesh = IcoSphere(radius, 4);  // 2562 vertices
  MeshView view;
  view.eye_mm = {0.0, 0.0, 60.0};
  view.target_mm = {0.0, 0.0, 0.0};
  view.vertical_fov_deg = 30.0;
  view.width = 320;
  view.height = 240;
  const MeshFragments f = RasteriseFragments(mesh, view);
  // A sphere seen from distance D has angular radius asin(r / D); on the image plane its
  // silhouette is a circle of radius focal * tan(asin(r / D)).
  const double focal = 0.5 * view.height / std::tan(0.5 * view.vertical_fov_deg * kPi / 180.0);
  const double projected = focal * std::tan(std::asin(radius / 60.0));
  const double expected = kPi * projected * projected;
  // The inscribed polyhedron's silhouette is ~0.2 % smaller (faces sag by ~r theta^2 / 6 at a
  // 4-degree edge angle) and the pixel boundary adds ~0.3 % noise on a 4000-pixel disc.
  EXPECT_NEAR(f.NumCovered(), expected, 0.01 * expected);
  // Watertight: no background pixel inside the silhouette (a crack between two triangles whose
  // shared edge runs through a pixel centre).
  int cracks = 0;
  for (int y = 1; y + 1 < f.height; ++y)
    for (int x = 1; x + 1 < f.width; ++x)
      cracks += f.triangle[y * f.width + x] < 0 && f.triangle[y * f.width + x - 1] >= 0 &&
                f.triangle[y * f.width + x + 1] >= 0 && f.triangle[(y - 1) * f.width + x] >= 0 &&
                f.triangle[(y + 1) * f.width + x] >= 0;
  EXPECT_EQ(cracks, 0);
  // Centred: the disc's centroid lies at the image centre.
  double cx = 0.0, cy = 0.0;
  for (int y = 0; y < f.height; ++y)
    for (int x = 0; x < f.width; ++x)
      if (f.triangle[y * f.width + x] >= 0) {
        cx += x + 0.5;
        cy += y + 0.5;
      }
  EXPECT_NEAR(cx / f.NumCovered(), 160.0, 0.5);
  EXPECT_NEAR(cy / f.NumCovered(), 120.0, 0.5);
}

TEST(MeshRender, RasteriserInterpolatesALinearFieldExactly) {
  const TriangleMesh mesh = IcoSphere(10.0, 2);
  MeshView view;
  view.eye_mm = {25.0, 18.0, 30.0};
  view.target_mm = {1.0, -1.0, 0.5};
  view.up = {0.0, 0.0, 1.0};
  view.vertical_fov_deg = 40.0;
  view.width = 200;
  view.height = 150;
  // A field linear in position: Gouraud with perspective-correct weights reproduces it at the
  // visible surface point of every pixel (a wrong z-test would show the back of the sphere).
  auto field = [](const Vec3& p) { return 3.0 + 0.5 * p[0] - 0.25 * p[1] + 0.125 * p[2]; };
  Frame values = Frame::Zeros(mesh.num_vertices(), 1, {"Y"});
  for (int v = 0; v < mesh.num_vertices(); ++v) values.at(v, 0) = field(mesh.positions[v]);
  const Frame img = RasteriseMesh(mesh, values, view);
  const MeshFragments frags = RasteriseFragments(mesh, view);
  const MeshRayCaster caster(mesh);
  int compared = 0;
  double worst = 0.0;
  for (int y = 0; y < view.height; ++y)
    for (int x = 0; x < view.width; ++x) {
      const auto hit = caster.Intersect(view.eye_mm, PixelRay(view, x, y), 0.0, 1e9);
      const bool covered = frags.triangle[y * view.width + x] >= 0;
      if (!hit || !covered) {
        if (!covered) {
          EXPECT_EQ(img.at(x, y), 0.0f);
        }
        continue;
      }
      const Vec3 p = view.eye_mm + hit->t * PixelRay(view, x, y);
      worst = std::max(worst, std::abs(img.at(x, y) - field(p)));
      ++compared;
    }
  ASSERT_GT(compared, 5000);
  // float32 weights and values of magnitude ~10: a few ulps.
  EXPECT_LT(worst, 1e-5 * 10.0);
}

TEST(MeshRender, DefaultViewFramesTheMesh) {
  TriangleMesh mesh = IcoSphere(5.0, 2);
  for (Vec3& p : mesh.positions) p = p + Vec3{100.0, -40.0, 7.0};
  const MeshView view = DefaultMeshView(mesh, 160, 120);
  std::string why;
  ASSERT_TRUE(view.Check(&why)) << why;
  const MeshFragments f = RasteriseFragments(mesh, view);
  // The whole object is in the picture (no covered pixel on the border), and the sphere through
  // the farthest vertex spans 0.8 of the half height: a disc of radius 0.8 * 60 px.
  for (int x = 0; x < f.width; ++x) {
    EXPECT_LT(f.triangle[x], 0);
    EXPECT_LT(f.triangle[(f.height - 1) * f.width + x], 0);
  }
  const double disc = 0.8 * 60.0;
  // 162 vertices: the polyhedron's silhouette is a few per cent smaller than the sphere's.
  EXPECT_NEAR(f.NumCovered(), kPi * disc * disc, 0.06 * kPi * disc * disc);
}

TEST(MeshRender, VertexColoursAndBadOptions) {
  Frame v = Frame::Zeros(4, 1, {"Y"});
  v.pixels = {0.0f, 0.25f, 1.0f, 4.0f};
  const auto c = VertexColours(v, 1.0);
  EXPECT_EQ(c[0][0], 0);
  EXPECT_EQ(c[2][0], 255);
  EXPECT_EQ(c[3][0], 255);      // clipped
  EXPECT_EQ(c[1][0], c[1][2]);  // grey
  EXPECT_EQ(c[1][0], static_cast<int>(std::lround(255 * std::pow(0.25, 1 / 2.2))));

  MeshRenderOptions o;
  std::string why;
  o.relative_cutoff = 1.0;
  EXPECT_FALSE(o.Check(&why));
  MeshView view;
  view.up = {0.0, 0.0, 1.0};  // along the view direction
  EXPECT_FALSE(view.Check(&why));
  EXPECT_NE(why.find("parallel"), std::string::npos);
  const TriangleMesh mesh = IcoSphere(1.0, 0);
  EXPECT_THROW(RelightMesh(mesh, Homogeneous(5, ExpProfile{{1.0}, {1.0}}), {}),
               std::invalid_argument);
}

}  // namespace
}  // namespace lucent
