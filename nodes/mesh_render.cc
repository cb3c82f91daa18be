#include "nodes/mesh_render.h"

#include "model/exp_profile.h"
#include "nodes/fit_variants.h"
#include "storage/errors.h"
#include "storage/exr_io.h"
#include "storage/mesh_sweep.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <stdexcept>

namespace lucent {
namespace {

constexpr double kPi = 3.14159265358979323846;
// Rings of the midpoint quadrature of a dipole's disc mean.
constexpr int kDiscRings = 32;

int NumChannels(const FittedField& field) { return static_cast<int>(field.channels.size()); }

void CheckField(const TriangleMesh& mesh, const FittedField& field, const char* who) {
  if (field.height != 1 || field.width != mesh.num_vertices() ||
      static_cast<int>(field.points.size()) != mesh.num_vertices())
    throw std::invalid_argument(std::string(who) + ": the field is " + std::to_string(field.width) +
                                "x" + std::to_string(field.height) + ", the mesh has " +
                                std::to_string(mesh.num_vertices()) +
                                " vertices (a mesh run's field is N x 1)");
  if (NumChannels(field) < 1 || NumChannels(field) > 3)
    throw std::invalid_argument(std::string(who) + ": 1 to 3 channels expected");
}

double Rho(const FittedField& field, int vertex, int ch) {
  const size_t k = static_cast<size_t>(vertex) * NumChannels(field) + ch;
  return k < field.texture.rho.size() ? field.texture.rho[k] : 1.0;
}

// G(x) = 1 - (1 + x) e^{-x} (d^2 / 2 times the integral of r e^{-d r} from 0 to x / d), by its
// series where the subtraction would cancel.
double G(double x) {
  if (x < 1e-2) return x * x * (0.5 - x / 3.0 + x * x / 8.0 - x * x * x / 30.0);
  return -std::expm1(-x) - x * std::exp(-x);
}

// The distance beyond which every channel of the point's model is below `cutoff` times its value
// at r = 0: sum_k c_k e^{-d_k r} <= e^{-d_min r} sum_k c_k. Infinity for dipoles or no cut-off.
double CutoffRadius(const FittedField& field, const PointResult& point, double cutoff) {
  if (!(cutoff > 0.0) || field.variant.kind != VariantKind::kExponential)
    return std::numeric_limits<double>::infinity();
  double d_min = std::numeric_limits<double>::infinity();
  for (const ExpProfile& p : point.model.profiles)
    if (!p.falloff_per_mm.empty()) d_min = std::min(d_min, p.falloff_per_mm.back());
  if (!(d_min > 0.0) || !std::isfinite(d_min)) return std::numeric_limits<double>::infinity();
  return std::log(1.0 / cutoff) / d_min;
}

// The model's direction argument: the angle of d in the source's tangent frame (model/mesh.h;
// only segmented models use it).
double Theta(const FittedField& field, const TangentFrame& frame, const Vec3& d) {
  return field.variant.num_segments > 1 ? TangentAngle(frame, d) : 0.0;
}

}  // namespace

bool MeshRenderOptions::Check(std::string* why) const {
  if (!(relative_cutoff >= 0.0 && relative_cutoff < 1.0)) {
    *why = "relative_cutoff: must be in [0, 1), got " + std::to_string(relative_cutoff);
    return false;
  }
  if (!(shadow_epsilon_edges >= 0.0 && shadow_epsilon_edges < 0.5)) {
    *why = "shadow_epsilon_edges: must be in [0, 0.5), got " + std::to_string(shadow_epsilon_edges);
    return false;
  }
  return true;
}

std::ostream& operator<<(std::ostream& os, const MeshRenderOptions& o) {
  return os << "MeshRenderOptions{relative_cutoff=" << o.relative_cutoff << ", self_term="
            << (o.self_term == MeshSelfTerm::kClampedDiscMean ? "clamped_disc_mean"
                : o.self_term == MeshSelfTerm::kDiscMean      ? "disc_mean"
                                                              : "zero_distance")
            << ", shadow_epsilon_edges=" << o.shadow_epsilon_edges << "}";
}

std::ostream& operator<<(std::ostream& os, const MeshRenderStats& s) {
  return os << "MeshRenderStats{sources=" << s.sources
            << ", lit_without_model=" << s.lit_without_model
            << ", vertices_without_model=" << s.vertices_without_model
            << ", pairs_evaluated=" << s.pairs_evaluated << ", pairs_skipped=" << s.pairs_skipped
            << ", self_fraction=" << s.self_fraction << ", received_power=" << s.received_power
            << "}";
}

double MeshSelfResponse(const FittedField& field,
                        int vertex,
                        int channel,
                        double area_mm2,
                        double min_distance_mm,
                        MeshSelfTerm self_term) {
  const PointResult& point = field.points[vertex];
  if (!HasModel(point)) return std::numeric_limits<double>::quiet_NaN();
  if (self_term == MeshSelfTerm::kZeroDistance || !(area_mm2 > 0.0))
    return EvalVariant(field.variant, point, channel, 0.0, 0.0);
  const double radius_mm = std::sqrt(area_mm2 / kPi);
  // The clamp: below r_min the model takes its value at r_min (none for the unclamped mean).
  const double clamp_mm = self_term == MeshSelfTerm::kClampedDiscMean && min_distance_mm > 0.0 &&
                                  std::isfinite(min_distance_mm)
                              ? min_distance_mm
                              : 0.0;
  if (clamp_mm >= radius_mm) return EvalVariant(field.variant, point, channel, clamp_mm, 0.0);
  if (field.variant.kind == VariantKind::kExponential) {
    // Over the disc every direction appears equally, so each segment's hat weight averages 1/L.
    const PointModel& m = point.model;
    double sum = 0.0;
    for (int l = 0; l < m.num_segments; ++l) {
      const ExpProfile& p = m.Profile(channel, l);
      double ring = clamp_mm * clamp_mm * p.Eval(clamp_mm);  // the clamped core, times R^2
      for (int k = 0; k < p.num_terms(); ++k) {
        const double d = p.falloff_per_mm[k];
        ring += 2.0 * p.c[k] * (G(d * radius_mm) - G(d * clamp_mm)) / (d * d);
      }
      sum += ring / (radius_mm * radius_mm);
    }
    sum /= m.num_segments;
    return m.shared_falloff ? m.channel_scale[channel] * sum : sum;
  }
  double sum = 0.0;
  for (int j = 0; j < kDiscRings; ++j) {
    const double r = radius_mm * (j + 0.5) / kDiscRings;
    const double weight = (2.0 * j + 1.0) / (kDiscRings * kDiscRings);  // ring area / disc area
    sum += weight * EvalVariant(field.variant, point, channel, std::max(r, clamp_mm), 0.0);
  }
  return sum;
}

std::vector<double> NearestNeighbourDistances(const TriangleMesh& mesh) {
  const std::vector<std::vector<int>> neighbours = VertexNeighbours(mesh);
  std::vector<double> out(mesh.num_vertices(), std::numeric_limits<double>::infinity());
  for (int i = 0; i < mesh.num_vertices(); ++i)
    for (int j : neighbours[i])
      out[i] = std::min(out[i], Norm(mesh.positions[j] - mesh.positions[i]));
  return out;
}

Frame RelightMesh(const TriangleMesh& mesh,
                  const FittedField& field,
                  const PointLight& light,
                  const MeshRenderOptions& options,
                  MeshRenderStats* stats) {
  CheckField(mesh, field, "RelightMesh");
  std::string why;
  if (!options.Check(&why)) throw std::invalid_argument("RelightMesh: " + why);
  const int n = mesh.num_vertices(), channels = NumChannels(field);
  const std::vector<double> areas = VertexAreas(mesh);
  const std::vector<Vec3> normals = VertexNormals(mesh);
  const std::vector<TangentFrame> frames = VertexTangentFrames(normals);
  const MeshRayCaster caster(mesh);
  const std::vector<double> power = PointLightPower(mesh, normals, areas, caster, light);
  const std::vector<double> r_min = NearestNeighbourDistances(mesh);

  // The sources: lit vertices with a model, their cut-off radius and self terms.
  struct Source {
    int vertex;
    double power;
    double radius_mm;
  };
  std::vector<Source> sources;
  MeshRenderStats s;
  for (int i = 0; i < n; ++i) {
    const bool model = HasModel(field.points[i]);
    s.vertices_without_model += !model;
    s.received_power += power[i];
    if (!(power[i] > 0.0)) continue;
    if (!model) {
      ++s.lit_without_model;
      continue;
    }
    sources.push_back({i, power[i], CutoffRadius(field, field.points[i], options.relative_cutoff)});
  }
  s.sources = static_cast<int64_t>(sources.size());

  Frame out = Frame::Zeros(n, 1, field.channels);
  std::vector<double> self(static_cast<size_t>(n) * channels, 0.0);
  std::vector<int64_t> evaluated(n, 0);
  tbb::parallel_for(tbb::blocked_range<int>(0, n), [&](const tbb::blocked_range<int>& range) {
    for (int o = range.begin(); o < range.end(); ++o) {
      double sum[3] = {0.0, 0.0, 0.0};
      for (const Source& src : sources) {
        const int i = src.vertex;
        if (i == o) {
          for (int ch = 0; ch < channels; ++ch) {
            const double v =
                src.power * MeshSelfResponse(field, i, ch, areas[i], r_min[i], options.self_term);
            sum[ch] += v;
            self[static_cast<size_t>(o) * channels + ch] = v;
          }
          ++evaluated[o];
          continue;
        }
        const Vec3 d = mesh.positions[o] - mesh.positions[i];
        const double r = Norm(d);
        if (r > src.radius_mm) continue;
        double rd[3];
        EvalVariantChannels(
            field.variant, field.points[i], channels, r, Theta(field, frames[i], d), rd);
        for (int ch = 0; ch < channels; ++ch) sum[ch] += src.power * rd[ch];
        ++evaluated[o];
      }
      for (int ch = 0; ch < channels; ++ch) {
        const double rho = Rho(field, o, ch);
        self[static_cast<size_t>(o) * channels + ch] *= rho;
        out.at(o, 0, ch) = static_cast<float>(rho * sum[ch]);
      }
    }
  });
  double total = 0.0, self_total = 0.0;
  for (int o = 0; o < n; ++o) {
    s.pairs_evaluated += evaluated[o];
    for (int ch = 0; ch < channels; ++ch) {
      total += out.at(o, 0, ch);
      self_total += self[static_cast<size_t>(o) * channels + ch];
    }
  }
  s.pairs_skipped = s.sources * n - s.pairs_evaluated;
  s.self_fraction = total > 0.0 ? self_total / total : 0.0;
  if (stats) *stats = s;
  return out;
}

int MeshModelVertex(const TriangleMesh& mesh, const FittedField& field, int vertex) {
  if (HasModel(field.points[vertex])) return vertex;
  int best = -1;
  double best_sq = std::numeric_limits<double>::infinity();
  for (int i = 0; i < mesh.num_vertices(); ++i) {
    if (!HasModel(field.points[i])) continue;
    const Vec3 d = mesh.positions[i] - mesh.positions[vertex];
    const double sq = Dot(d, d);
    if (sq < best_sq) {
      best_sq = sq;
      best = i;
    }
  }
  return best;
}

Frame PredictMeshHeldOut(const TriangleMesh& mesh,
                         const FittedField& field,
                         int vertex,
                         const MeshRenderOptions& options) {
  CheckField(mesh, field, "PredictMeshHeldOut");
  if (vertex < 0 || vertex >= mesh.num_vertices())
    throw std::invalid_argument("PredictMeshHeldOut: vertex " + std::to_string(vertex) +
                                " out of range");
  const int m = MeshModelVertex(mesh, field, vertex);
  if (m < 0)
    throw DataError("vertex " + std::to_string(vertex) + ": no vertex holds a model (variant '" +
                    field.variant.name + "')");
  const int n = mesh.num_vertices(), channels = NumChannels(field);
  const std::vector<double> areas = VertexAreas(mesh);
  const double r_min = NearestNeighbourDistances(mesh)[vertex];
  const TangentFrame frame =
      field.variant.num_segments > 1 ? VertexTangentFrames(VertexNormals(mesh))[m] : TangentFrame{};
  Frame out = Frame::Zeros(n, 1, field.channels);
  for (int o = 0; o < n; ++o) {
    const Vec3 d = mesh.positions[o] - mesh.positions[vertex];
    const double r = Norm(d);
    double rd[3];
    if (o == vertex) {
      for (int ch = 0; ch < channels; ++ch)
        rd[ch] = MeshSelfResponse(field, m, ch, areas[vertex], r_min, options.self_term);
    } else {
      EvalVariantChannels(field.variant, field.points[m], channels, r, Theta(field, frame, d), rd);
    }
    for (int ch = 0; ch < channels; ++ch)
      out.at(o, 0, ch) = static_cast<float>(Rho(field, o, ch) * rd[ch]);
  }
  return out;
}

HeldOutError ComputeMeshHeldOutError(const TriangleMesh& mesh,
                                     const Frame& predicted,
                                     const Frame& truth,
                                     int lit_vertex,
                                     const HeldOutOptions& options) {
  const int n = mesh.num_vertices();
  if (predicted.width != n || truth.width != n || predicted.height != 1 || truth.height != 1 ||
      predicted.num_channels() != truth.num_channels() || truth.num_channels() < 1)
    throw std::invalid_argument("ComputeMeshHeldOutError: frames must be N x 1 for " +
                                std::to_string(n) + " vertices with equal channels");
  if (lit_vertex < -1 || lit_vertex >= n)
    throw std::invalid_argument("ComputeMeshHeldOutError: lit vertex out of range");
  std::string why;
  if (!options.Check(&why)) throw std::invalid_argument("ComputeMeshHeldOutError: " + why);
  const double min_dist = kMeshHeldOutMinDistanceEdges * MeanEdgeLength(mesh);
  std::vector<bool> near(n, false);
  if (lit_vertex >= 0)
    for (int o = 0; o < n; ++o)
      near[o] = Norm(mesh.positions[o] - mesh.positions[lit_vertex]) < min_dist;
  return ComputeHeldOutError(
      predicted.pixels.data(), truth.pixels.data(), near, truth.num_channels(), options);
}

HeldOutSummary EvaluateMeshHeldOut(const TriangleMesh& mesh,
                                   const FittedField& field,
                                   const std::string& sweep_dir,
                                   const HeldOutOptions& options) {
  CheckField(mesh, field, "EvaluateMeshHeldOut");
  const std::filesystem::path truth = std::filesystem::path(sweep_dir) / "truth";
  const std::vector<MeshLightRow> rows =
      ReadMeshLightsCsv((truth / "heldout.csv").string(), "id", mesh.num_vertices());
  HeldOutPool pool(NumChannels(field));
  for (const MeshLightRow& row : rows) {
    char name[16];
    std::snprintf(name, sizeof name, "%04d.exr", row.frame);
    const std::string path = (truth / "heldout" / name).string();
    const Frame true_frame = ReadExrFrame(path, field.channels);
    if (true_frame.width != field.width || true_frame.height != 1)
      throw DataError(path + ": " + std::to_string(true_frame.width) + "x" +
                      std::to_string(true_frame.height) + " frame, the mesh has " +
                      std::to_string(field.width) + " vertices (N x 1 expected)");
    const Frame predicted = PredictMeshHeldOut(mesh, field, row.vertex);
    const HeldOutError e =
        ComputeMeshHeldOutError(mesh, predicted, true_frame, row.vertex, options);
    pool.Add(e);
  }
  return pool.Summary();
}

// --- the rasteriser ---

bool MeshView::Check(std::string* why) const {
  if (width < 1 || height < 1 || width > 8192 || height > 8192) {
    *why = "view: width and height must be 1..8192, got " + std::to_string(width) + "x" +
           std::to_string(height);
    return false;
  }
  if (!(vertical_fov_deg > 0.0 && vertical_fov_deg < 179.0)) {
    *why = "view: vertical field of view must be in (0, 179) degrees, got " +
           std::to_string(vertical_fov_deg);
    return false;
  }
  for (const Vec3* v : {&eye_mm, &target_mm, &up})
    for (double x : *v)
      if (!std::isfinite(x)) {
        *why = "view: eye, target and up must be finite";
        return false;
      }
  const Vec3 forward = target_mm - eye_mm;
  if (!(Norm(forward) > 0.0)) {
    *why = "view: the eye is at the target";
    return false;
  }
  if (!(Norm(Cross(forward, up)) > 1e-9 * Norm(forward) * Norm(up))) {
    *why = "view: up is parallel to the view direction (or zero)";
    return false;
  }
  return true;
}

std::ostream& operator<<(std::ostream& os, const MeshView& v) {
  return os << "MeshView{eye=(" << v.eye_mm[0] << "," << v.eye_mm[1] << "," << v.eye_mm[2]
            << "), target=(" << v.target_mm[0] << "," << v.target_mm[1] << "," << v.target_mm[2]
            << "), up=(" << v.up[0] << "," << v.up[1] << "," << v.up[2]
            << "), fov=" << v.vertical_fov_deg << ", " << v.width << "x" << v.height << "}";
}

MeshView DefaultMeshView(const TriangleMesh& mesh, int width, int height) {
  const std::array<Vec3, 2> b = Bounds(mesh);
  const Vec3 centre = 0.5 * (b[0] + b[1]);
  // The smallest sphere about the bounds' centre that holds every vertex.
  double radius = 1e-6;
  for (const Vec3& p : mesh.positions) radius = std::max(radius, Norm(p - centre));
  MeshView view;
  view.width = width;
  view.height = height;
  view.target_mm = centre;
  // The bounding sphere fills about 80 % of the shorter side.
  const double half_fov = 0.5 * view.vertical_fov_deg * kPi / 180.0;
  const double aspect = std::min(1.0, static_cast<double>(width) / height);
  const double distance = radius / std::sin(std::atan(0.8 * aspect * std::tan(half_fov)));
  view.eye_mm = centre + Vec3{0.0, 0.0, distance};
  view.up = {0.0, 1.0, 0.0};
  return view;
}

int64_t MeshFragments::NumCovered() const {
  int64_t covered = 0;
  for (int32_t t : triangle) covered += t >= 0;
  return covered;
}

MeshFragments RasteriseFragments(const TriangleMesh& mesh, const MeshView& view) {
  std::string why;
  if (!view.Check(&why)) throw std::invalid_argument("RasteriseFragments: " + why);
  if (!mesh.Check(&why)) throw std::invalid_argument("RasteriseFragments: " + why);
  const int W = view.width, H = view.height;
  const Vec3 forward = Normalized(view.target_mm - view.eye_mm);
  const Vec3 right = Normalized(Cross(forward, view.up));
  const Vec3 up = Cross(right, forward);
  const double focal_px = 0.5 * H / std::tan(0.5 * view.vertical_fov_deg * kPi / 180.0);
  const double near_mm = 1e-6 * Norm(view.target_mm - view.eye_mm);
  // Camera space per vertex: screen x, y in pixels and the depth along the view direction.
  struct Projected {
    double x, y, z;
  };
  std::vector<Projected> p(mesh.num_vertices());
  for (int i = 0; i < mesh.num_vertices(); ++i) {
    const Vec3 d = mesh.positions[i] - view.eye_mm;
    const double z = Dot(d, forward);
    p[i] = {0.5 * W + focal_px * Dot(d, right) / z, 0.5 * H - focal_px * Dot(d, up) / z, z};
  }
  MeshFragments f;
  f.width = W;
  f.height = H;
  f.triangle.assign(static_cast<size_t>(W) * H, -1);
  f.weight.assign(static_cast<size_t>(W) * H, {0.0f, 0.0f, 0.0f});
  // 1 / depth of the front surface per pixel (larger is nearer).
  std::vector<double> inv_depth(static_cast<size_t>(W) * H, 0.0);
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    const std::array<int32_t, 3>& tri = mesh.triangles[t];
    const Projected &a = p[tri[0]], &b = p[tri[1]], &c = p[tri[2]];
    if (a.z <= near_mm || b.z <= near_mm || c.z <= near_mm) continue;
    const double area = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
    if (!(std::abs(area) > 0.0)) continue;
    const int x0 = std::max(0, static_cast<int>(std::floor(std::min({a.x, b.x, c.x}) - 0.5)));
    const int x1 = std::min(W - 1, static_cast<int>(std::ceil(std::max({a.x, b.x, c.x}) - 0.5)));
    const int y0 = std::max(0, static_cast<int>(std::floor(std::min({a.y, b.y, c.y}) - 0.5)));
    const int y1 = std::min(H - 1, static_cast<int>(std::ceil(std::max({a.y, b.y, c.y}) - 0.5)));
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        const double px = x + 0.5, py = y + 0.5;
        // Screen-space barycentrics (both orientations: no back-face culling, the z-buffer
        // decides).
        const double l0 = ((b.x - px) * (c.y - py) - (b.y - py) * (c.x - px)) / area;
        const double l1 = ((c.x - px) * (a.y - py) - (c.y - py) * (a.x - px)) / area;
        const double l2 = 1.0 - l0 - l1;
        if (l0 < 0.0 || l1 < 0.0 || l2 < 0.0) continue;
        // Perspective-correct weights: screen barycentrics over depth, renormalised.
        const double w0 = l0 / a.z, w1 = l1 / b.z, w2 = l2 / c.z;
        const double inv_z = w0 + w1 + w2;
        const size_t k = static_cast<size_t>(y) * W + x;
        if (!(inv_z > inv_depth[k])) continue;
        inv_depth[k] = inv_z;
        f.triangle[k] = t;
        f.weight[k] = {static_cast<float>(w0 / inv_z),
                       static_cast<float>(w1 / inv_z),
                       static_cast<float>(w2 / inv_z)};
      }
  }
  return f;
}

Frame ShadeFragments(const TriangleMesh& mesh,
                     const MeshFragments& fragments,
                     const Frame& vertex_values) {
  if (vertex_values.width != mesh.num_vertices() || vertex_values.height != 1)
    throw std::invalid_argument("ShadeFragments: vertex values must be N x 1 for " +
                                std::to_string(mesh.num_vertices()) + " vertices");
  Frame out = Frame::Zeros(fragments.width, fragments.height, vertex_values.channels);
  const int channels = out.num_channels();
  for (int y = 0; y < fragments.height; ++y)
    for (int x = 0; x < fragments.width; ++x) {
      const size_t k = static_cast<size_t>(y) * fragments.width + x;
      const int t = fragments.triangle[k];
      if (t < 0) continue;
      const std::array<int32_t, 3>& tri = mesh.triangles[t];
      for (int ch = 0; ch < channels; ++ch) {
        double v = 0.0;
        for (int j = 0; j < 3; ++j)
          v += static_cast<double>(fragments.weight[k][j]) * vertex_values.at(tri[j], 0, ch);
        out.at(x, y, ch) = static_cast<float>(v);
      }
    }
  return out;
}

Frame RasteriseMesh(const TriangleMesh& mesh, const Frame& vertex_values, const MeshView& view) {
  return ShadeFragments(mesh, RasteriseFragments(mesh, view), vertex_values);
}

std::vector<std::array<uint8_t, 3>> VertexColours(const Frame& vertex_values, double high) {
  if (!(high > 0.0)) {
    std::vector<float> positive;
    for (float v : vertex_values.pixels)
      if (v > 0.0f && std::isfinite(v)) positive.push_back(v);
    high = 1.0;
    if (!positive.empty()) {
      const size_t q = static_cast<size_t>(0.99 * (positive.size() - 1));
      std::nth_element(positive.begin(), positive.begin() + q, positive.end());
      high = positive[q];
    }
  }
  const int channels = vertex_values.num_channels();
  std::vector<std::array<uint8_t, 3>> colours(vertex_values.width * vertex_values.height);
  for (size_t i = 0; i < colours.size(); ++i)
    for (int c = 0; c < 3; ++c) {
      const double v = vertex_values.pixels[i * channels + std::min(c, channels - 1)];
      const double t = std::isfinite(v) ? std::clamp(v / high, 0.0, 1.0) : 0.0;
      colours[i][c] = static_cast<uint8_t>(std::lround(255.0 * std::pow(t, 1.0 / 2.2)));
    }
  return colours;
}

}  // namespace lucent
