#include "synth/mesh_transport.h"

#include "storage/errors.h"
#include "synth/split_mix.h"
#include "synth/transport.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <string>
#include <time.h>

namespace lucent {

namespace {

// Paths per block (the unit of the deterministic partition and reduction) and blocks per round.
constexpr uint64_t kBlockPaths = 256;
constexpr uint64_t kRoundBlocks = 64;
// The smallest step of the boundary search, in voxels: a thin sliver of outside narrower than
// this along a flight may be missed.
constexpr double kMinStepVoxels = 0.05;
// The search for the crossing ends when its bracket is shorter than this, in voxels.
constexpr double kBisectVoxels = 1e-4;

// A path mirrored at the surface leaves at least at this cosine to the inward normal (the
// gradient of the trilinear distance and the flight can disagree at grazing incidence).
constexpr double kMinInwardCos = 0.01;
// A mirrored path restarts this far (in voxels) inside the surface along the normal. Restarting
// right at the crossing (1e-5 voxels inside) let grazing paths bounce between the facets of
// creases of the trilinear surface with ever shorter flights: 0.1 % of the weight on a 2 mm
// sphere of 0.25 mm voxels ran into max_bounces.
constexpr double kInsetVoxels = 1e-3;
// A path that hits the surface this many times without a real collision in between is ended
// and counted as lost (a backstop for such traps).
constexpr int kMaxHitsInARow = 1000;

// Counter-based random numbers as synth/transport.cc's: SplitMix64 over (seed, path, walk).
class PathRng {
 public:
  PathRng(uint64_t seed, uint64_t path, uint64_t walk)
      : state_(SplitMix64(SplitMix64(seed) ^ SplitMix64(path * 0xd1342543de82ef95ULL + walk))) {}
  // Uniform in [0, 1).
  double Next() {
    state_ += kSplitMixGamma;
    return static_cast<double>(SplitMixFinalise(state_) >> 11) * 0x1.0p-53;
  }
  // Uniform in (0, 1].
  double NextOpen() { return 1.0 - Next(); }

 private:
  uint64_t state_;
};

// A direction with cosine mu to the unit vector d and a uniform azimuth (Duff et al. 2017 basis).
Vec3 Rotate(const Vec3& d, double mu, PathRng& rng) {
  double p, q, r2;
  do {
    p = 2.0 * rng.Next() - 1.0;
    q = 2.0 * rng.Next() - 1.0;
    r2 = p * p + q * q;
  } while (r2 > 1.0 || r2 < 1e-300);
  const double sign = std::copysign(1.0, d[2]);
  const double a = -1.0 / (sign + d[2]);
  const double b = d[0] * d[1] * a;
  const Vec3 t1{1.0 + sign * d[0] * d[0] * a, sign * b, -sign * d[0]};
  const Vec3 t2{b, sign + d[1] * d[1] * a, -d[1]};
  const double s = std::sqrt(std::max(0.0, 1.0 - mu * mu) / r2);
  return (s * p) * t1 + (s * q) * t2 + mu * d;
}

// Cosine of the scattering angle drawn from Henyey-Greenstein with mean cosine g.
double SampleHg(double g, double u) {
  if (std::abs(g) < 1e-4) return 1.0 - 2.0 * u;
  const double q = (1.0 - g * g) / (1.0 - g + 2.0 * g * u);
  return std::clamp((1.0 + g * g - q * q) / (2.0 * g), -1.0, 1.0);
}

// CPU time of the calling thread in seconds.
double ThreadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// p + s d, inline (the hot path of the boundary search).
inline Vec3 Along(const Vec3& p, double s, const Vec3& d) {
  return {p[0] + s * d[0], p[1] + s * d[1], p[2] + s * d[2]};
}

// The closest point to p on triangle abc (Ericson, Real-Time Collision Detection 5.1.5) and its
// barycentric weights w (of a, b, c; >= 0, summing to 1).
Vec3 ClosestOnTriangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c, double* w) {
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = Dot(ab, ap), d2 = Dot(ac, ap);
  auto set = [&](double wa, double wb, double wc) {
    w[0] = wa;
    w[1] = wb;
    w[2] = wc;
    return wa * a + wb * b + wc * c;
  };
  if (d1 <= 0.0 && d2 <= 0.0) return set(1, 0, 0);
  const Vec3 bp = p - b;
  const double d3 = Dot(ab, bp), d4 = Dot(ac, bp);
  if (d3 >= 0.0 && d4 <= d3) return set(0, 1, 0);
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
    const double v = d1 / (d1 - d3);
    return set(1 - v, v, 0);
  }
  const Vec3 cp = p - c;
  const double d5 = Dot(ab, cp), d6 = Dot(ac, cp);
  if (d6 >= 0.0 && d5 <= d6) return set(0, 0, 1);
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
    const double v = d2 / (d2 - d6);
    return set(1 - v, 0, v);
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
    const double v = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return set(0, 1 - v, v);
  }
  const double denom = 1.0 / (va + vb + vc);
  const double v = vb * denom, u = vc * denom;
  return set(1 - v - u, v, u);
}

// Where an exit's light goes: three vertices and their shares.
struct Splat {
  int vertex[3] = {0, 0, 0};
  double weight[3] = {1.0, 0.0, 0.0};
};

// What one block of paths produced.
struct BlockResult {
  // Flux per vertex and channel group: frame[vertex * groups + group].
  std::vector<double> frame;
  uint64_t events = 0, nulls = 0, boundary = 0;
  double specular = 0.0, exited = 0.0, dropped = 0.0, absorbed = 0.0, lost = 0.0;
};

}  // namespace

struct MeshTransport::Impl {
  const LevelSet* level_set = nullptr;
  const TriangleMesh* mesh = nullptr;
  const Volume* volume = nullptr;
  Vec3 offset{0, 0, 0};
  std::vector<double> areas;
  std::vector<Vec3> normals;
  double voxel = 1.0;
  double eta = 1.3;
  double f_entry = 0.0;
  // Channel groups: one walk serves every channel identical to its group's first.
  std::vector<int> group_of, group_channel;
  std::vector<double> majorant;
  bool homogeneous = true;
  // Uniform grid of the vertices: cell (x, y, z) holds items[start[c] .. start[c + 1]).
  Vec3 grid_min{0, 0, 0};
  double cell = 1.0;
  int gx = 1, gy = 1, gz = 1;
  std::vector<int> start, items;
  // The triangles around each vertex: tri_items[tri_start[v] .. tri_start[v + 1]).
  std::vector<int> tri_start, tri_items;

  int CellIndex(int x, int y, int z) const { return (z * gy + y) * gx + x; }
  void CellOf(const Vec3& p, int* c) const {
    const int n[3] = {gx, gy, gz};
    for (int a = 0; a < 3; ++a) {
      const double v = std::floor((p[a] - grid_min[a]) / cell);
      c[a] = static_cast<int>(std::clamp(v, 0.0, n[a] - 1.0));
    }
  }

  // The first point where the flight p + s d, s in (0, t_max], leaves the object, given
  // f0 = Distance(p): false when it stays inside (*f_end is then the distance at its end); else
  // *inside (the last point inside) and *outside bracket the crossing. The distance changes by
  // at most the distance travelled, so the flight cannot leave where s - t_max > ... : a stretch
  // [s, t_max] is safe once t_max - s < -f(s) - f(t_max), and from s the next possible exit is
  // -f(s) further (sphere tracing, at least kMinStepVoxels).
  bool Crossing(const Vec3& p,
                double f0,
                const Vec3& d,
                double t_max,
                Vec3* inside,
                Vec3* outside,
                double* f_end) const {
    double lo = 0.0, hi = 0.0;
    if (f0 < 0.0) {
      const double fe = level_set->Distance(Along(p, t_max, d));
      *f_end = fe;
      const double min_step = kMinStepVoxels * voxel;
      double s = 0.0, f = f0;
      double f_hi = fe;
      if (fe < 0.0) {
        // Both ends inside: look for an excursion outside in between.
        while (true) {
          if (t_max - s < -f - fe) return false;
          const double next = s + std::max(-f, min_step);
          if (next >= t_max) return false;
          const double fn = level_set->Distance(Along(p, next, d));
          if (fn >= 0.0) {
            hi = next;
            f_hi = fn;
            break;
          }
          s = next;
          f = fn;
        }
      } else {
        // The end is outside: the first crossing, stepping up to it.
        hi = t_max;
        while (true) {
          const double next = s + std::max(-f, min_step);
          if (next >= t_max) break;
          const double fn = level_set->Distance(Along(p, next, d));
          if (fn >= 0.0) {
            hi = next;
            f_hi = fn;
            break;
          }
          s = next;
          f = fn;
        }
      }
      lo = s;
      // Regula falsi with the Illinois modification: the distance is nearly linear across the
      // bracket, so a few steps reach the tolerance that bisection needs ~17 for.
      const double tol = kBisectVoxels * voxel;
      double f_lo = f;
      int side = 0;
      for (int it = 0; it < 60 && hi - lo > tol; ++it) {
        double mid = lo + (hi - lo) * (-f_lo) / (f_hi - f_lo);
        if (!(mid > lo && mid < hi)) mid = 0.5 * (lo + hi);
        const double fm = level_set->Distance(Along(p, mid, d));
        if (fm >= 0.0) {
          hi = mid;
          f_hi = fm;
          if (side > 0) f_lo *= 0.5;
          side = 1;
        } else {
          lo = mid;
          f_lo = fm;
          if (side < 0) f_hi *= 0.5;
          side = -1;
        }
      }
    }
    *inside = Along(p, lo, d);
    *outside = Along(p, hi, d);
    return true;
  }

  // One walk of channel group `group` (channel `channel`) entering at `vertex`.
  void Walk(int vertex,
            int channel,
            int group,
            int groups,
            const MeshTransportOptions& o,
            PathRng& rng,
            BlockResult* out) const {
    const double sigma_max = majorant[channel];
    const double inv_majorant = sigma_max > 0.0 ? 1.0 / sigma_max : HUGE_VAL;
    const Vec3 in = -1.0 * normals[vertex];
    out->specular += f_entry;
    double w = 1.0 - f_entry;
    // Start just inside the surface (a vertex lies on the mesh, within a fraction of a voxel of
    // the level set's zero).
    Vec3 p = mesh->positions[vertex];
    for (int i = 0; i < 8; ++i) {
      const double f = level_set->Distance(p);
      if (f < 0.0) break;
      p = p + (f + 0.01 * voxel) * in;
    }
    Vec3 d = in;
    // The distance at p (negative: inside).
    double f_p = level_set->Distance(p);
    int scatterings = 0;
    int steps = 0;
    // Boundary hits since the last real collision (a path caught at grazing incidence).
    int hits_in_a_row = 0;
    const double inv_eta = 1.0 / eta;
    while (true) {
      if (++steps > o.max_bounces) {
        out->lost += w;
        return;
      }
      const double t = -std::log(rng.NextOpen()) * inv_majorant;
      Vec3 inside, outside;
      double f_end = 0.0;
      if (Crossing(p, f_p, d, t, &inside, &outside, &f_end)) {
        ++out->boundary;
        if (++hits_in_a_row > kMaxHitsInARow) {
          out->lost += w;
          return;
        }
        const Vec3 n = level_set->Normal(outside);
        const double cos_out = std::max(Dot(d, n), 1e-6);
        const double f = FresnelDielectric(cos_out, inv_eta);
        const double leaving = w * (1.0 - f);
        if (leaving > 0.0) {
          if (!o.single_scattering && scatterings == 1) {
            out->dropped += leaving;
          } else {
            // Shared among the corners of the nearest triangle (header comment).
            const Splat splat = SplatAt(outside);
            for (int k = 0; k < 3; ++k) {
              out->frame[static_cast<size_t>(splat.vertex[k]) * groups + group] +=
                  leaving * splat.weight[k];
            }
            out->exited += leaving;
          }
        }
        w *= f;
        // Mirrored about the tangent plane, and made to point inwards where the gradient and
        // the flight disagree (a grazing crossing).
        d = d - (2.0 * Dot(d, n)) * n;
        const double dn = Dot(d, n);
        if (dn > -kMinInwardCos) d = Normalized(d - (dn + kMinInwardCos) * n);
        // Restart a little deeper (kInsetVoxels), where that is still inside.
        const Vec3 deeper = inside - (kInsetVoxels * voxel) * n;
        const double f_deeper = level_set->Distance(deeper);
        if (f_deeper < 0.0) {
          p = deeper;
          f_p = f_deeper;
        } else {
          p = inside;
          f_p = level_set->Distance(inside);
        }
      } else {
        p = Along(p, t, d);
        f_p = f_end;
        double albedo, g;
        if (homogeneous) {
          const VolumeSample v = volume->Sample(channel, 0.0, 0.0, 0.0);
          albedo = v.albedo;
          g = v.g;
        } else {
          const VolumeSample v =
              volume->Sample(channel, p[0] - offset[0], p[1] - offset[1], p[2] - offset[2]);
          if (rng.Next() * sigma_max >= v.sigma_t_per_mm) {
            ++out->nulls;
            continue;
          }
          albedo = v.albedo;
          g = v.g;
        }
        ++out->events;
        ++scatterings;
        hits_in_a_row = 0;
        out->absorbed += w * (1.0 - albedo);
        w *= albedo;
        d = Rotate(d, SampleHg(g, rng.Next()), rng);
      }
      if (w < o.roulette_weight) {
        if (!(w > 0.0)) return;
        if (rng.Next() * o.roulette_weight >= w) return;
        w = o.roulette_weight;
      }
    }
  }

  // The triangles around the vertex nearest to p, the one nearest to p and the barycentric
  // weights of p's closest point on it.
  Splat SplatAt(const Vec3& p) const {
    const int v = NearestVertex(p);
    Splat best;
    double best_d2 = HUGE_VAL;
    for (int k = tri_start[v]; k < tri_start[v + 1]; ++k) {
      const auto& t = mesh->triangles[tri_items[k]];
      double w[3];
      const Vec3 q = ClosestOnTriangle(p, mesh->positions[t[0]], mesh->positions[t[1]],
                                       mesh->positions[t[2]], w);
      const Vec3 e = q - p;
      const double d2 = Dot(e, e);
      if (d2 < best_d2) {
        best_d2 = d2;
        for (int c = 0; c < 3; ++c) {
          best.vertex[c] = t[c];
          best.weight[c] = w[c];
        }
      }
    }
    return best;
  }

  int NearestVertex(const Vec3& p) const {
    int c[3];
    CellOf(p, c);
    int best = -1;
    double best_d2 = HUGE_VAL;
    const int max_ring = std::max({gx, gy, gz});
    for (int r = 0; r <= max_ring; ++r) {
      for (int z = c[2] - r; z <= c[2] + r; ++z) {
        if (z < 0 || z >= gz) continue;
        for (int y = c[1] - r; y <= c[1] + r; ++y) {
          if (y < 0 || y >= gy) continue;
          for (int x = c[0] - r; x <= c[0] + r; ++x) {
            if (x < 0 || x >= gx) continue;
            // Only the shell of the ring: the inside was searched before.
            if (std::max({std::abs(x - c[0]), std::abs(y - c[1]), std::abs(z - c[2])}) != r) {
              continue;
            }
            const int cell_index = CellIndex(x, y, z);
            for (int k = start[cell_index]; k < start[cell_index + 1]; ++k) {
              const Vec3 e = mesh->positions[items[k]] - p;
              const double d2 = Dot(e, e);
              if (d2 < best_d2 || (d2 == best_d2 && items[k] < best)) {
                best_d2 = d2;
                best = items[k];
              }
            }
          }
        }
      }
      // Vertices beyond ring r are at least r cells away.
      if (best >= 0 && std::sqrt(best_d2) <= r * cell) break;
    }
    return best;
  }

  // The frame of paths entering at vertices drawn by `cdf` (one vertex when cdf is null).
  Frame Render(int vertex,
               const std::vector<double>* cdf,
               double power,
               const MeshTransportOptions& o,
               uint64_t seed,
               MeshTransportStats* stats) const {
    const auto t0 = std::chrono::steady_clock::now();
    const double cpu0 = ThreadCpuSeconds();
    std::string why;
    if (!o.Check(&why)) throw ConfigError("transport: " + why);
    const int n = mesh->num_vertices();
    const int groups = static_cast<int>(group_channel.size());
    const uint64_t num_blocks = (o.paths + kBlockPaths - 1) / kBlockPaths;
    std::vector<double> sums(static_cast<size_t>(n) * groups, 0.0);
    BlockResult total;
    std::vector<BlockResult> results(std::min(num_blocks, kRoundBlocks));
    auto run_block = [&](uint64_t b, BlockResult* out) {
      const uint64_t first = b * kBlockPaths;
      const uint64_t last = std::min(o.paths, first + kBlockPaths);
      for (uint64_t path = first; path < last; ++path) {
        for (int gi = 0; gi < groups; ++gi) {
          PathRng rng(seed, path, static_cast<uint64_t>(gi));
          int entry = vertex;
          if (cdf != nullptr) {
            const double u = rng.Next() * cdf->back();
            entry = static_cast<int>(std::upper_bound(cdf->begin(), cdf->end(), u) - cdf->begin());
            entry = std::min(entry, n - 1);
          }
          Walk(entry, group_channel[gi], gi, groups, o, rng, out);
        }
      }
    };
    std::unique_ptr<tbb::task_arena> arena;
    if (o.threads != 1) {
      arena = std::make_unique<tbb::task_arena>(o.threads > 0 ? o.threads
                                                              : tbb::task_arena::automatic);
    }
    for (uint64_t round = 0; round < num_blocks; round += kRoundBlocks) {
      const uint64_t end = std::min(num_blocks, round + kRoundBlocks);
      for (uint64_t b = round; b < end; ++b) {
        BlockResult& r = results[b - round];
        std::vector<double> keep = std::move(r.frame);
        keep.assign(sums.size(), 0.0);
        r = BlockResult{};
        r.frame = std::move(keep);
      }
      if (arena) {
        arena->execute([&] {
          tbb::parallel_for(tbb::blocked_range<uint64_t>(round, end, 1),
                            [&](const tbb::blocked_range<uint64_t>& range) {
                              for (uint64_t b = range.begin(); b != range.end(); ++b) {
                                run_block(b, &results[b - round]);
                              }
                            });
        });
      } else {
        for (uint64_t b = round; b < end; ++b) run_block(b, &results[b - round]);
      }
      // Deterministic reduction: blocks in index order.
      for (uint64_t b = round; b < end; ++b) {
        const BlockResult& r = results[b - round];
        for (size_t i = 0; i < sums.size(); ++i) sums[i] += r.frame[i];
        total.events += r.events;
        total.nulls += r.nulls;
        total.boundary += r.boundary;
        total.specular += r.specular;
        total.exited += r.exited;
        total.dropped += r.dropped;
        total.absorbed += r.absorbed;
        total.lost += r.lost;
      }
    }
    Frame frame = Frame::Zeros(n, 1, volume->channel_names());
    const int channels = volume->num_channels();
    const double scale = power / static_cast<double>(o.paths);
    for (int i = 0; i < n; ++i) {
      for (int c = 0; c < channels; ++c) {
        frame.pixels[static_cast<size_t>(i) * channels + c] = static_cast<float>(
            sums[static_cast<size_t>(i) * groups + group_of[c]] * scale / areas[i]);
      }
    }
    if (stats) {
      const double walks = static_cast<double>(o.paths) * groups;
      stats->paths = o.paths;
      stats->walks = o.paths * static_cast<uint64_t>(groups);
      stats->scattering_events = total.events;
      stats->null_collisions = total.nulls;
      stats->boundary_hits = total.boundary;
      stats->specular = total.specular / walks;
      stats->exited = total.exited / walks;
      stats->dropped = total.dropped / walks;
      stats->absorbed = total.absorbed / walks;
      stats->lost = total.lost / walks;
      stats->seconds =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      stats->cpu_seconds = o.threads == 1 ? ThreadCpuSeconds() - cpu0 : 0.0;
    }
    return frame;
  }
};

bool MeshTransportOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (paths < 1) return fail("paths must be >= 1");
  if (truth_paths < 1) return fail("truth_paths must be >= 1");
  if (max_bounces < 1) return fail("max_bounces must be >= 1");
  if (!(roulette_weight > 0.0 && roulette_weight <= 1.0)) {
    return fail("roulette_weight must lie in (0, 1]");
  }
  if (threads < 0) return fail("threads must be >= 0 (0 = default)");
  return true;
}

std::ostream& operator<<(std::ostream& os, const MeshTransportOptions& o) {
  return os << "MeshTransportOptions{paths " << o.paths << ", truth_paths " << o.truth_paths
            << ", max_bounces " << o.max_bounces << ", roulette " << o.roulette_weight
            << ", single_scattering " << (o.single_scattering ? "on" : "off") << ", threads "
            << o.threads << "}";
}

MeshTransportOptions ParseMeshTransportOptions(const YamlMap& section) {
  MeshTransportOptions o;
  if (section.Get("paths", &o.paths) && o.paths < 1) section.Fail("paths", "must be >= 1");
  if (section.Get("truth_paths", &o.truth_paths) && o.truth_paths < 1) {
    section.Fail("truth_paths", "must be >= 1");
  }
  if (section.Get("max_bounces", &o.max_bounces) && o.max_bounces < 1) {
    section.Fail("max_bounces", "must be >= 1");
  }
  if (section.Get("roulette_weight", &o.roulette_weight) &&
      !(o.roulette_weight > 0.0 && o.roulette_weight <= 1.0)) {
    section.Fail("roulette_weight", "must lie in (0, 1]");
  }
  section.Get("single_scattering", &o.single_scattering);
  if (section.Get("threads", &o.threads) && o.threads < 0) {
    section.Fail("threads", "must be >= 0 (0 = default)");
  }
  section.CheckAllUsed();
  return o;
}

std::ostream& operator<<(std::ostream& os, const MeshTransportStats& s) {
  return os << "MeshTransportStats{" << s.paths << " paths, " << s.walks << " walks, "
            << s.scattering_events << " events, " << s.null_collisions << " null, "
            << s.boundary_hits << " boundary hits, " << s.seconds << " s (" << s.cpu_seconds
            << " CPU s); specular "
            << s.specular << ", exited " << s.exited << ", dropped " << s.dropped << ", absorbed "
            << s.absorbed << ", lost " << s.lost << "}";
}

MeshTransport::MeshTransport(const LevelSet& level_set,
                             const TriangleMesh& mesh,
                             const Volume& volume,
                             const Vec3& volume_offset_mm)
    : impl_(std::make_unique<Impl>()) {
  std::string why;
  if (!mesh.Check(&why)) throw std::invalid_argument("MeshTransport: " + why);
  Impl& m = *impl_;
  m.level_set = &level_set;
  m.mesh = &mesh;
  m.volume = &volume;
  m.offset = volume_offset_mm;
  m.areas = VertexAreas(mesh);
  m.normals = VertexNormals(mesh);
  for (int i = 0; i < mesh.num_vertices(); ++i) {
    if (!(m.areas[i] > 0.0)) {
      throw std::invalid_argument("MeshTransport: vertex " + std::to_string(i) +
                                  " has no area (in no triangle)");
    }
  }
  m.voxel = level_set.voxel_mm();
  m.eta = volume.eta();
  m.f_entry = FresnelDielectric(1.0, m.eta);
  const int channels = volume.num_channels();
  m.group_of.assign(channels, -1);
  for (int c = 0; c < channels; ++c) {
    for (size_t gi = 0; gi < m.group_channel.size() && m.group_of[c] < 0; ++gi) {
      if (volume.same_channels(m.group_channel[gi], c)) m.group_of[c] = static_cast<int>(gi);
    }
    if (m.group_of[c] < 0) {
      m.group_of[c] = static_cast<int>(m.group_channel.size());
      m.group_channel.push_back(c);
    }
    m.majorant.push_back(volume.max_sigma_t_per_mm(c));
  }
  m.homogeneous = volume.homogeneous();

  // The vertex grid: cells of about the mean edge length.
  const std::array<Vec3, 2> bounds = Bounds(mesh);
  m.cell = std::max(MeanEdgeLength(mesh), 1e-6);
  m.grid_min = bounds[0];
  int* dims[3] = {&m.gx, &m.gy, &m.gz};
  for (int a = 0; a < 3; ++a) {
    *dims[a] = std::clamp(static_cast<int>((bounds[1][a] - bounds[0][a]) / m.cell) + 1, 1, 1024);
  }
  const size_t cells = static_cast<size_t>(m.gx) * m.gy * m.gz;
  m.start.assign(cells + 1, 0);
  std::vector<int> cell_of(mesh.num_vertices());
  for (int i = 0; i < mesh.num_vertices(); ++i) {
    int c[3];
    m.CellOf(mesh.positions[i], c);
    cell_of[i] = m.CellIndex(c[0], c[1], c[2]);
    ++m.start[cell_of[i] + 1];
  }
  for (size_t c = 0; c < cells; ++c) m.start[c + 1] += m.start[c];
  m.items.resize(mesh.num_vertices());
  std::vector<int> fill(m.start.begin(), m.start.end() - 1);
  for (int i = 0; i < mesh.num_vertices(); ++i) m.items[fill[cell_of[i]]++] = i;
  m.tri_start.assign(mesh.num_vertices() + 1, 0);
  for (const auto& t : mesh.triangles) {
    for (int v : t) ++m.tri_start[v + 1];
  }
  for (int v = 0; v < mesh.num_vertices(); ++v) m.tri_start[v + 1] += m.tri_start[v];
  m.tri_items.resize(m.tri_start.back());
  std::vector<int> tri_fill(m.tri_start.begin(), m.tri_start.end() - 1);
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    for (int v : mesh.triangles[t]) m.tri_items[tri_fill[v]++] = t;
  }
}

MeshTransport::~MeshTransport() = default;

Frame MeshTransport::RenderVertex(int vertex,
                                  double power,
                                  const MeshTransportOptions& options,
                                  uint64_t seed,
                                  MeshTransportStats* stats) const {
  if (vertex < 0 || vertex >= impl_->mesh->num_vertices()) {
    throw std::invalid_argument("RenderVertex: vertex " + std::to_string(vertex) +
                                " out of range");
  }
  return impl_->Render(vertex, nullptr, power, options, seed, stats);
}

Frame MeshTransport::RenderSources(const std::vector<double>& vertex_power,
                                   const MeshTransportOptions& options,
                                   uint64_t seed,
                                   MeshTransportStats* stats) const {
  if (vertex_power.size() != static_cast<size_t>(impl_->mesh->num_vertices())) {
    throw std::invalid_argument("RenderSources: " + std::to_string(vertex_power.size()) +
                                " powers for " + std::to_string(impl_->mesh->num_vertices()) +
                                " vertices");
  }
  std::vector<double> cdf(vertex_power.size());
  double sum = 0.0;
  for (size_t i = 0; i < vertex_power.size(); ++i) {
    if (!(vertex_power[i] >= 0.0) || !std::isfinite(vertex_power[i])) {
      throw std::invalid_argument("RenderSources: power of vertex " + std::to_string(i) +
                                  " is negative or not finite");
    }
    sum += vertex_power[i];
    cdf[i] = sum;
  }
  if (!(sum > 0.0)) throw std::invalid_argument("RenderSources: the powers are all 0");
  return impl_->Render(0, &cdf, sum, options, seed, stats);
}

int MeshTransport::NearestVertex(const Vec3& p) const { return impl_->NearestVertex(p); }
double MeshTransport::EntryReflectance() const { return impl_->f_entry; }
const std::vector<double>& MeshTransport::areas() const { return impl_->areas; }
const std::vector<Vec3>& MeshTransport::normals() const { return impl_->normals; }

}  // namespace lucent
