#include "nodes/mesh_samples.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>

#include "model/error_metric.h"
#include "storage/errors.h"

namespace lucent {

MeshSurface MeshSurface::Of(TriangleMesh mesh) {
  MeshSurface s;
  s.mesh = std::move(mesh);
  s.normals = VertexNormals(s.mesh);
  s.areas = VertexAreas(s.mesh);
  s.frames = VertexTangentFrames(s.normals);
  s.neighbours = VertexNeighbours(s.mesh);
  s.mean_edge_mm = MeanEdgeLength(s.mesh);
  return s;
}

int MeshSpotVertex(double spot_x_px) {
  if (!std::isfinite(spot_x_px) || spot_x_px < 0.0 || spot_x_px > 2.0e9) return -1;
  return static_cast<int>(std::floor(spot_x_px));
}

std::vector<int32_t> SelectClosestLights(const MeshSurface& surface,
                                         const std::vector<bool>& usable,
                                         const std::vector<Vec3>& spot_mm) {
  std::vector<int32_t> frame_of(surface.num_vertices(), -1);
  std::vector<double> best(surface.num_vertices(), std::numeric_limits<double>::infinity());
  for (size_t f = 0; f < usable.size() && f < spot_mm.size(); ++f) {
    if (!usable[f]) continue;
    for (int v = 0; v < surface.num_vertices(); ++v) {
      const Vec3 d = surface.mesh.positions[v] - spot_mm[f];
      const double d2 = Dot(d, d);
      // Strictly closer: ties keep the lower frame index.
      if (d2 < best[v]) {
        best[v] = d2;
        frame_of[v] = static_cast<int32_t>(f);
      }
    }
  }
  return frame_of;
}

BinnedSamples BinMeshSamples(const Frame& frame,
                             const MeshSurface& surface,
                             int lit_vertex,
                             const Vec3& spot_mm,
                             const SampleBinningOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw ConfigError("sample binning: " + why);
  const int n = surface.num_vertices();
  const int channels = frame.num_channels();
  if (frame.width != n || frame.height != 1 || channels < 1 ||
      frame.pixels.size() != static_cast<size_t>(n) * channels)
    throw DataError("mesh sample binning: a vertex frame of " + std::to_string(frame.width) + "x" +
                    std::to_string(frame.height) + " pixels for a mesh of " + std::to_string(n) +
                    " vertices (expected " + std::to_string(n) + "x1)");
  if (lit_vertex < 0 || lit_vertex >= n)
    throw DataError("mesh sample binning: lit vertex " + std::to_string(lit_vertex) +
                    " out of range (" + std::to_string(n) + " vertices)");
  for (int k = 0; k < 3; ++k)
    if (!std::isfinite(spot_mm[k])) throw DataError("mesh sample binning: spot is not finite");

  const TangentFrame& tangent = surface.frames[lit_vertex];
  BinnedSamples out;
  out.samples.num_channels = channels;
  SampleCollector collector(channels, options);
  for (int v = 0; v < n; ++v) {
    const Vec3 d = surface.mesh.positions[v] - spot_mm;
    const double r = Norm(d);
    if (r > options.max_radius_mm) continue;
    ++out.considered;
    // The lit vertex, and any other vertex at the spot itself (a duplicate position: no
    // distance to fit).
    if ((options.exclude_lit_pixel && v == lit_vertex) || !(r > 0.0)) {
      ++out.excluded;
      continue;
    }
    collector.Offer(&frame.pixels[static_cast<size_t>(v) * channels], r, TangentAngle(tangent, d),
                    v, &out);
  }
  collector.Finish(&out);
  return out;
}

bool MeshStabilityOptions::Check(std::string* why) const {
  if (!(max_falloff_edges > 0.0) || !std::isfinite(max_falloff_edges)) {
    if (why) *why = "max_falloff_edges must be > 0 and finite";
    return false;
  }
  if (!(max_log_error > 0.0)) {
    if (why) *why = "max_log_error must be > 0";
    return false;
  }
  return true;
}

std::ostream& operator<<(std::ostream& os, const MeshStabilityOptions& o) {
  return os << "MeshStabilityOptions{max_falloff_edges=" << o.max_falloff_edges
            << ", max_log_error=" << o.max_log_error << "}";
}

bool IsStableMeshFit(const VariantSpec& spec,
                     const PointResult& result,
                     double mean_edge_mm,
                     const MeshStabilityOptions& options) {
  if (result.status != PointStatus::kFitted) return false;
  if (spec.kind != VariantKind::kExponential) return true;
  const double max_falloff = options.max_falloff_edges / std::max(mean_edge_mm, 1e-12);
  for (const ExpProfile& p : result.model.profiles) {
    if (p.num_terms() == 0) return false;
    for (int k = 0; k < p.num_terms(); ++k)
      if (!(p.falloff_per_mm[k] <= max_falloff) || !std::isfinite(p.c[k])) return false;
  }
  for (double s : result.model.channel_scale)
    if (!std::isfinite(s)) return false;
  return true;
}

namespace {

// logE of an exponential result over its own samples, without texture (rho = 1), the worst
// channel.
double OwnLogError(const VariantSpec& spec, const PointResult& r, const PointSamples& s) {
  const int channels = s.num_channels;
  double worst = 0.0;
  std::vector<double> predicted(s.size()), measured(s.size());
  for (int ch = 0; ch < channels; ++ch) {
    for (int i = 0; i < s.size(); ++i) {
      predicted[i] = EvalVariant(spec, r, ch, s.r_mm[i], s.theta.empty() ? 0.0 : s.theta[i]);
      measured[i] = s.value[i * channels + ch];
    }
    const double e = ComputeLogError(predicted.data(), measured.data(), s.size()).log_error;
    worst = std::max(worst, std::isfinite(e) ? e : std::numeric_limits<double>::infinity());
  }
  return worst;
}

}  // namespace

std::vector<PointResult> FitMeshVariants(const PointSamples& samples,
                                         const std::vector<VariantSpec>& variants,
                                         const FitStageOptions& options,
                                         double mean_edge_mm,
                                         const MeshStabilityOptions& stability,
                                         FitStageCounters* counters,
                                         std::vector<double>* variant_seconds) {
  FitStageCounters local;
  std::vector<PointResult> results =
      FitVariants(samples, variants, options, &local, variant_seconds);
  if (samples.size() == 0) {
    if (counters) counters->Add(local);
    return results;
  }
  auto stable = [&](size_t v) {
    return IsStableMeshFit(variants[v], results[v], mean_edge_mm, stability) &&
           (variants[v].kind != VariantKind::kExponential ||
            OwnLogError(variants[v], results[v], samples) <= stability.max_log_error);
  };
  for (int terms = options.exp.max_terms - 1; terms >= 1; --terms) {
    std::vector<VariantSpec> again;
    std::vector<size_t> index;
    for (size_t v = 0; v < variants.size(); ++v) {
      if (variants[v].kind == VariantKind::kExponential && !stable(v)) {
        again.push_back(variants[v]);
        index.push_back(v);
      }
    }
    if (again.empty()) break;
    FitStageOptions fewer = options;
    fewer.exp.max_terms = terms;
    FitStageCounters extra;
    std::vector<double> seconds(again.size(), 0.0);
    std::vector<PointResult> refit = FitVariants(samples, again, fewer, &extra, &seconds);
    local.fits += extra.fits;
    for (size_t j = 0; j < again.size(); ++j) {
      results[index[j]] = refit[j];
      if (variant_seconds) (*variant_seconds)[index[j]] += seconds[j];
      if (refit[j].status == PointStatus::kFitted) ++local.profiles_reduced_order;
    }
  }
  // Whatever is still unstable fails (and is interpolated from the neighbours by the pipeline).
  for (size_t v = 0; v < variants.size(); ++v) {
    if (results[v].status == PointStatus::kFitted && !stable(v)) {
      results[v].status = PointStatus::kFailed;
      ++local.fits_failed;
    }
  }
  if (counters) counters->Add(local);
  return results;
}

int NearestFittedVertex(const MeshSurface& surface,
                        const std::vector<bool>& fitted,
                        int vertex,
                        int max_hops) {
  const int n = surface.num_vertices();
  std::vector<int> hops(n, -1);
  std::vector<int> ring{vertex}, next;
  hops[vertex] = 0;
  for (int h = 1; h <= max_hops && !ring.empty(); ++h) {
    next.clear();
    for (int v : ring)
      for (int w : surface.neighbours[v])
        if (hops[w] < 0) {
          hops[w] = h;
          next.push_back(w);
        }
    int best = -1;
    double best_d = std::numeric_limits<double>::infinity();
    for (int w : next) {
      if (!fitted[w]) continue;
      const double d = Norm(surface.mesh.positions[w] - surface.mesh.positions[vertex]);
      if (d < best_d || (d == best_d && w < best)) {
        best = w;
        best_d = d;
      }
    }
    if (best >= 0) return best;
    ring.swap(next);
  }
  return -1;
}

}  // namespace lucent
