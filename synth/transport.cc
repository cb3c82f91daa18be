#include "synth/transport.h"
#include "synth/split_mix.h"

#include "storage/errors.h"
#include "synth/scene_volumes.h"

#include <tbb/parallel_pipeline.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

namespace lucent {

namespace {

constexpr double kPi = 3.14159265358979323846;
// Paths per block: the unit of the deterministic partition and reduction.
constexpr uint64_t kBlockPaths = 256;
// Blocks per round: early stopping is checked after each round (a thread-independent count).
constexpr uint64_t kRoundBlocks = 64;
// A free flight longer than this (mm) has left any sample for good.
constexpr double kEscapeMm = 1e4;
// How often (in real collisions) the field-of-view cut-off is tested.
constexpr int kFovCheckEvery = 4;
// Offset of the walk index for the random streams of the next-event roulette.
constexpr uint64_t kNeeStream = uint64_t{1} << 32;
// Next-event estimates whose transmittance is bounded by less than this (deep vertices) are
// made with probability bound / kNeeRouletteT and then weighted up: unbiased, and most deep
// vertices skip their long column.
constexpr double kNeeRouletteT = 0.02;
// The most split levels (TransportOptions::split_levels).
constexpr int kMaxSplitLevels = 12;

// Counter-based random numbers: SplitMix64 over a state derived from (seed, path, walk), so a
// path's stream does not depend on which thread runs it.
class PathRng {
 public:
  PathRng() : state_(0) {}
  PathRng(uint64_t seed, uint64_t path, uint64_t walk)
      : state_(SplitMix64(SplitMix64(seed) ^ SplitMix64(path * 0xd1342543de82ef95ULL + walk))) {}
  // Uniform in [0, 1).
  double Next() {
    state_ += kSplitMixGamma;
    return static_cast<double>(SplitMixFinalise(state_) >> 11) * 0x1.0p-53;
  }
  // Uniform in (0, 1]: safe for -log.
  double NextOpen() { return 1.0 - Next(); }
  // An independent stream for a split copy of the path; advances this one.
  PathRng Fork() {
    PathRng child = *this;
    child.state_ = SplitMix64(state_ ^ 0x5851f42d4c957f2dULL);
    state_ += kSplitMixGamma;
    return child;
  }

 private:
  uint64_t state_;
};

// An exponential variate of mean 1, -ln(u). The float logarithm is about twice as fast as the
// double one and its 1e-7 relative error is far below the noise of any frame.
inline double FreeFlight(PathRng& rng) {
  return -static_cast<double>(std::log(static_cast<float>(rng.NextOpen())));
}

struct Vec3 {
  double x, y, z;
};

// A direction with cosine mu to d and a uniformly random azimuth (Duff et al. 2017 orthonormal
// basis). The azimuth comes from a point drawn uniformly in the unit disc, which is cheaper than
// sin and cos of a random angle.
Vec3 Rotate(const Vec3& d, double mu, PathRng& rng) {
  double p, q, r2;
  do {
    p = 2.0 * rng.Next() - 1.0;
    q = 2.0 * rng.Next() - 1.0;
    r2 = p * p + q * q;
  } while (r2 > 1.0 || r2 < 1e-300);
  const double sign = std::copysign(1.0, d.z);
  const double a = -1.0 / (sign + d.z);
  const double b = d.x * d.y * a;
  const Vec3 t1{1.0 + sign * d.x * d.x * a, sign * b, -sign * d.x};
  const Vec3 t2{b, sign + d.y * d.y * a, -d.y};
  const double s = std::sqrt(std::max(0.0, 1.0 - mu * mu) / r2);
  const double c = s * p, e = s * q;
  return {c * t1.x + e * t2.x + mu * d.x,
          c * t1.y + e * t2.y + mu * d.y,
          c * t1.z + e * t2.z + mu * d.z};
}

// Cosine of the scattering angle drawn from Henyey-Greenstein with mean cosine g.
double SampleHg(double g, double u) {
  if (std::abs(g) < 1e-4) return 1.0 - 2.0 * u;
  const double q = (1.0 - g * g) / (1.0 - g + 2.0 * g * u);
  return std::clamp((1.0 + g * g - q * q) / (2.0 * g), -1.0, 1.0);
}

// Henyey-Greenstein phase function times 4 pi, for the cosine mu between the directions of
// travel before and after scattering.
inline double HgTimes4Pi(double g, double mu) {
  if (g == 0.0) return 1.0;  // isotropic (the measured media's default)
  const double q = 1.0 + g * g - 2.0 * g * mu;
  return (1.0 - g * g) / (q * std::sqrt(q));
}

// What one block of paths produced. Blocks walked at once on different threads sit side by side
// in RenderSpot's buffers and their counters change at every event: a cache line (two, for the
// adjacent-line prefetcher) each.
struct alignas(128) BlockResult {
  // Sum of the block's contributions per pixel and channel group: frame[pixel * groups + group],
  // in exit units (flux; next-event contributions carry a factor pi to share the scale).
  std::vector<double> frame;
  uint64_t events = 0;
  uint64_t nulls = 0;
  uint64_t transmittance_steps = 0;
  double specular = 0.0, reflected = 0.0, transmitted = 0.0, absorbed = 0.0, lost = 0.0;
  double in_frame = 0.0;
  // Sum of what went into `frame` (the early-stopping signal).
  double signal = 0.0;
};

// Everything a walk needs, fixed for one RenderSpot call.
struct WalkSetup {
  const Volume::Impl* volume;
  double eta;
  double thickness;  // 0 = semi-infinite
  int max_bounces;
  double roulette;
  double fov_cutoff;
  // Field of view in mm: its far corner, centre and half-diagonal.
  double fov_x1, fov_y1;
  double fov_cx, fov_cy, fov_radius;
  double inv_pitch;
  int width, height;
  int groups;
  // Estimator.
  bool next_event;
  // Exit estimator: the largest sin^2 inside the material that leaves within the cone (sin^2 of
  // the cone / eta^2), and 1 / sin^2 of the cone (pi over its projected solid angle).
  double exit_sin2_max, exit_cone_scale;
  // Next-event estimator: F(1) and pi (1 - F(1)) / (4 pi eta^2), the factor of a vertex's
  // contribution besides w albedo p_HG * 4 pi and T (pi: the exit estimator's scale).
  double f_normal, nee_scale;
  // Per channel: the smallest sigma_t anywhere (the next-event roulette's bound), and the depth
  // below which that bound exp(sigma_c z) is under kNeeRouletteT (-inf: no roulette).
  const double* min_sigma_t;
  const double* roulette_depth;
  // Splitting: every split_mm of lateral distance from the spot, up to split_levels times.
  double split_mm;
  int split_levels;
  // Beam.
  double spot_x, spot_y;  // mm
  Vec3 beam_dir;          // travel direction (z < 0)
  double cos_i;           // of the beam
  double sigma_mm, square_mm;
  bool diffuse;
  // Area source (RenderIrradiance) instead of the spot: uniform over the field, or by the
  // cumulative irradiance per pixel (cdf[i] = sum of pixels 0..i, cdf_total the last).
  bool area = false;
  const double* cdf = nullptr;
  double cdf_total = 0.0;
  // Area source: the beam on the pixel's centre instead of a uniform point in it.
  bool pixel_centres = true;
};

// Traces one walk of one channel (group) and adds what it produced to *out; IndexT is the type
// of the volume's palette index (Volume::Impl::index8 or index).
template <typename IndexT>
void Walk(const WalkSetup& s,
          const IndexT* index,
          int channel,
          uint32_t group,
          PathRng& path_rng,
          PathRng& nee_rng,
          BlockResult* out) {
  PathRng rng = path_rng;
  const Volume::Impl& vol = *s.volume;
  // Channel `channel` of palette entry p is palette[p * stride].
  const int stride = vol.channels;
  const Voxel* palette = vol.palette.data() + channel;
  const bool homogeneous = vol.homogeneous;
  const double majorant = vol.max_sigma_t[channel];
  const double inv_majorant = 1.0 / majorant;
  const double sigma_tr = vol.min_sigma_tr[channel];
  const double sigma_c = s.min_sigma_t[channel];
  const double roulette_depth = s.roulette_depth[channel];
  double* frame = out->frame.data();

  // Entry point on the surface: the spot's centre, or a point drawn over the field.
  double x = s.spot_x, y = s.spot_y;
  if (s.area) {
    // The pixel, by its share of the irradiance (uniformly without a map), then the point in it.
    const int n = s.width * s.height;
    const double u = rng.Next();
    const int i =
        s.cdf == nullptr
            ? std::min(static_cast<int>(u * n), n - 1)
            : std::min(
                  static_cast<int>(std::upper_bound(s.cdf, s.cdf + n, u * s.cdf_total) - s.cdf),
                  n - 1);
    const double pitch = s.fov_x1 / s.width;
    const double fx = s.pixel_centres ? 0.5 : rng.Next();
    const double fy = s.pixel_centres ? 0.5 : rng.Next();
    x = ((i % s.width) + fx) * pitch;
    y = ((i / s.width) + fy) * pitch;
  }
  // Splitting measures the lateral distance from here.
  const double origin_x = x, origin_y = y;
  Vec3 in = s.beam_dir;
  double cos_i = s.cos_i;
  if (s.square_mm > 0.0) {
    x += (rng.Next() - 0.5) * s.square_mm;
    y += (rng.Next() - 0.5) * s.square_mm;
  } else if (s.sigma_mm > 0.0) {
    // Box-Muller: a Gaussian across the beam, stretched by 1 / cos_i along its azimuth.
    const double r = s.sigma_mm * std::sqrt(-2.0 * std::log(rng.NextOpen()));
    const double phi = 2.0 * kPi * rng.Next();
    const double g1 = r * std::cos(phi) / std::max(s.cos_i, 1e-6), g2 = r * std::sin(phi);
    const double hx = s.beam_dir.x, hy = s.beam_dir.y;
    const double hn = std::hypot(hx, hy);
    const double ax = hn > 0.0 ? hx / hn : 1.0, ay = hn > 0.0 ? hy / hn : 0.0;
    x += g1 * ax - g2 * ay;
    y += g1 * ay + g2 * ax;
  }
  if (s.diffuse) {
    // Cosine-distributed incidence from the upper hemisphere.
    const double u = rng.Next();
    const double phi = 2.0 * kPi * rng.Next();
    cos_i = std::sqrt(1.0 - u);
    const double sin_i = std::sqrt(u);
    in = {sin_i * std::cos(phi), sin_i * std::sin(phi), -cos_i};
  }
  const double f_in = FresnelDielectric(cos_i, s.eta);
  out->specular += f_in;
  double w = 1.0 - f_in;
  // Refraction into the material (normal +z, relative index 1 / eta).
  const double inv_eta = 1.0 / s.eta;
  const double sin2_t = (1.0 - cos_i * cos_i) * inv_eta * inv_eta;
  const double cos_t = std::sqrt(std::max(0.0, 1.0 - sin2_t));
  Vec3 d{in.x * inv_eta, in.y * inv_eta, -cos_t};
  double z = 0.0;

  const double thickness = s.thickness;
  int bounces = 0;
  // Splitting: the copies still to trace (depth first; their levels rise from bottom to top, so
  // there are at most split_levels), and the current path's level and roulette threshold.
  struct Pending {
    double x, y, z;
    Vec3 d;
    double w;
    int bounces, level;
    PathRng rng;
  };
  std::array<Pending, kMaxSplitLevels> pending;
  int num_pending = 0;
  int level = 0;
  double roulette = s.roulette;
  // Traces the current path until it ends.
  auto trace = [&] {
    while (true) {
      // Free flight to the next real collision or to a boundary.
      double t;
      bool collided = false;
      // The voxel of the real collision (found by the tracking).
      const Voxel* voxel = palette;
      // Whether a flight of length t along d would reach the top (or the bottom of a slab):
      // tested on the depth it would reach, so the distance to the boundary (a division) is
      // only worked out where the path gets there.
      const double z_limit = d.z > 0.0 ? 0.0 : (thickness > 0.0 && d.z < 0.0) ? -thickness
                                                                              : -HUGE_VAL;
      const double z_sign = d.z > 0.0 ? 1.0 : -1.0;
      auto beyond = [&](double length) { return z_sign * (z + length * d.z - z_limit) >= 0.0; };
      if (homogeneous) {
        t = FreeFlight(rng) * inv_majorant;
        collided = !beyond(t);
      } else {
        t = 0.0;
        while (true) {
          t += FreeFlight(rng) * inv_majorant;
          if (beyond(t)) break;
          if (t > kEscapeMm) {
            // Only through a void (sigma_t = 0) that the clamped grid extends without end.
            out->lost += w;
            return;
          }
          voxel = &palette[vol.Entry(x + t * d.x, y + t * d.y, z + t * d.z, index) * stride];
          if (rng.Next() * majorant < voxel->sigma_t) {
            collided = true;
            break;
          }
          ++out->nulls;
        }
      }
      if (!collided) {
        // Reached the top surface or the bottom of the slab: the Fresnel-transmitted part leaves.
        const double t_boundary = (z_limit - z) / d.z;
        x += t_boundary * d.x;
        y += t_boundary * d.y;
        const bool top = d.z > 0.0;
        z = top ? 0.0 : -thickness;
        const double f = FresnelDielectric(std::abs(d.z), inv_eta);
        const double leaving = w * (1.0 - f);
        if (top) {
          out->reflected += leaving;
          if (leaving > 0.0 && x >= 0.0 && y >= 0.0 && x < s.fov_x1 && y < s.fov_y1) {
            out->in_frame += leaving;
            // Inside the exit cone: (eta sin_inside)^2 <= sin^2 of the cone.
            if (!s.next_event && (1.0 - d.z * d.z) <= s.exit_sin2_max) {
              const int c = std::min(static_cast<int>(x * s.inv_pitch), s.width - 1);
              const int r = std::min(static_cast<int>(y * s.inv_pitch), s.height - 1);
              const double value = leaving * s.exit_cone_scale;
              frame[static_cast<size_t>(r * s.width + c) * s.groups + group] += value;
              out->signal += value;
            }
          }
        } else {
          out->transmitted += leaving;
        }
        w *= f;
        d.z = -d.z;
      } else {
        x += t * d.x;
        y += t * d.y;
        z += t * d.z;
        const Voxel& v = *voxel;
        ++out->events;
        if (s.next_event && x >= 0.0 && y >= 0.0 && x < s.fov_x1 && y < s.fov_y1) {
          // Next-event estimate of the radiance straight up (header comment).
          const double ws = w * v.albedo;
          double up, down = 0.0;
          if (homogeneous) {
            const double t_up = std::exp(majorant * z);
            up = HgTimes4Pi(v.g, d.z) * t_up;
            if (thickness > 0.0) {
              const double t_slab = std::exp(-majorant * thickness);
              const double t_down = std::exp(-majorant * (thickness + z));
              // Every further pair of reflections (top, then bottom) multiplies by F^2 T_slab^2.
              const double series = 1.0 / (1.0 - s.f_normal * s.f_normal * t_slab * t_slab);
              up *= series;
              down = HgTimes4Pi(v.g, -d.z) * t_down * s.f_normal * t_slab * series;
            }
          } else {
            uint64_t steps = 0;
            // Roulette on deep vertices (kNeeRouletteT), semi-infinite volumes only.
            double keep = 1.0;
            if (z < roulette_depth) {
              const double bound = std::exp(sigma_c * z);
              keep = nee_rng.Next() * kNeeRouletteT < bound ? kNeeRouletteT / bound : 0.0;
            }
            auto transmittance = [&](double z0, double z1) {
              return std::exp(-vol.ColumnOpticalDepth(index, channel, x, y, z0, z1, &steps));
            };
            up = keep > 0.0 ? keep * HgTimes4Pi(v.g, d.z) * transmittance(z, 0.0) : 0.0;
            if (thickness > 0.0 && s.f_normal > 0.0) {
              // Down to the bottom, reflected there, and up through the whole slab.
              down = HgTimes4Pi(v.g, -d.z) * s.f_normal * transmittance(z, -thickness) *
                     transmittance(-thickness, 0.0);
            }
            out->transmittance_steps += steps;
          }
          const double value = ws * (up + down) * s.nee_scale;
          if (value > 0.0) {
            const int c = std::min(static_cast<int>(x * s.inv_pitch), s.width - 1);
            const int r = std::min(static_cast<int>(y * s.inv_pitch), s.height - 1);
            frame[static_cast<size_t>(r * s.width + c) * s.groups + group] += value;
            out->signal += value;
          }
        }
        out->absorbed += w * (1.0 - v.albedo);
        w *= v.albedo;
        d = Rotate(d, SampleHg(v.g, rng.Next()), rng);
        if (++bounces >= s.max_bounces) {
          out->lost += w;
          return;
        }
        if (s.fov_cutoff > 0.0 && bounces % kFovCheckEvery == 0) {
          // The chance that diffuse light at distance D from the centre of the field of view
          // (half-diagonal a) still reaches it is about the ratio of diffusion Green's functions,
          // (a / D) e^(-sigma_tr (D - a)) for D > a, with the smallest sigma_tr of the volume.
          const double dx = x - s.fov_cx, dy = y - s.fov_cy;
          const double dist = std::sqrt(dx * dx + dy * dy + z * z);
          if (dist > s.fov_radius &&
              w * s.fov_radius / dist * std::exp(-sigma_tr * (dist - s.fov_radius)) <
                  s.fov_cutoff) {
            out->lost += w;
            return;
          }
        }
        if (level < s.split_levels) {
          // Split in two (half the weight each) on first passing the next distance from the spot,
          // so that the far pixels, which few paths reach, get more vertices.
          const double dx = x - origin_x, dy = y - origin_y;
          const double next = (level + 1) * s.split_mm;
          if (dx * dx + dy * dy > next * next) {
            ++level;
            w *= 0.5;
            roulette *= 0.5;
            pending[num_pending++] = Pending{x, y, z, d, w, bounces, level, rng.Fork()};
          }
        }
      }
      if (w < roulette) {
        if (w <= 0.0) return;
        const double survive = w / roulette;
        if (rng.Next() >= survive) return;
        w = roulette;
      }
    }
  };
  trace();
  while (num_pending > 0) {
    const Pending& p = pending[--num_pending];
    x = p.x;
    y = p.y;
    z = p.z;
    d = p.d;
    w = p.w;
    bounces = p.bounces;
    level = p.level;
    rng = p.rng;
    roulette = s.roulette * std::ldexp(1.0, -level);
    trace();
  }
}

}  // namespace

double FresnelDielectric(double cos_i, double eta) {
  cos_i = std::clamp(cos_i, 0.0, 1.0);
  const double sin2_t = (1.0 - cos_i * cos_i) / (eta * eta);
  if (sin2_t >= 1.0) return 1.0;
  const double cos_t = std::sqrt(1.0 - sin2_t);
  const double r_par = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
  const double r_perp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
  return 0.5 * (r_par * r_par + r_perp * r_perp);
}

bool LaserOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& what) {
    if (why) *why = what;
    return false;
  };
  if (!(incidence_deg >= 0.0 && incidence_deg < 90.0))
    return fail("incidence_deg must lie in [0, 90)");
  if (!std::isfinite(azimuth_deg)) return fail("azimuth_deg must be finite");
  if (!(sigma_mm >= 0.0) || !std::isfinite(sigma_mm)) return fail("sigma_mm must be >= 0");
  if (!(square_px >= 0.0) || !std::isfinite(square_px)) return fail("square_px must be >= 0");
  if (!(power > 0.0) || !std::isfinite(power)) return fail("power must be > 0");
  return true;
}

std::ostream& operator<<(std::ostream& os, const LaserOptions& o) {
  return os << "LaserOptions{incidence " << o.incidence_deg << " deg, azimuth " << o.azimuth_deg
            << " deg, sigma " << o.sigma_mm << " mm, square " << o.square_px << " px"
            << (o.diffuse ? ", diffuse" : "") << ", power " << o.power << "}";
}

LaserOptions ParseLaserOptions(const YamlMap& section) {
  LaserOptions o;
  if (section.Get("incidence_deg", &o.incidence_deg) &&
      !(o.incidence_deg >= 0.0 && o.incidence_deg < 90.0)) {
    section.Fail("incidence_deg", "must lie in [0, 90)");
  }
  section.Get("azimuth_deg", &o.azimuth_deg);
  if (section.Get("sigma_mm", &o.sigma_mm) && !(o.sigma_mm >= 0.0)) {
    section.Fail("sigma_mm", "must be >= 0");
  }
  if (section.Get("square_px", &o.square_px) && !(o.square_px >= 0.0)) {
    section.Fail("square_px", "must be >= 0");
  }
  section.Get("diffuse", &o.diffuse);
  if (section.Get("power", &o.power) && !(o.power > 0.0)) section.Fail("power", "must be > 0");
  section.CheckAllUsed();
  std::string why;
  if (!o.Check(&why)) throw ConfigError(section.where() + ": laser: " + why);
  return o;
}

std::string_view TransportEstimatorName(TransportEstimator estimator) {
  return estimator == TransportEstimator::kExit ? "exit" : "next_event";
}

bool TransportOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& what) {
    if (why) *why = what;
    return false;
  };
  if (estimator != TransportEstimator::kExit && estimator != TransportEstimator::kNextEvent) {
    return fail("estimator must be exit or next_event");
  }
  if (!(exit_cone_deg > 0.0 && exit_cone_deg <= 90.0)) {
    return fail("exit_cone_deg must lie in (0, 90]");
  }
  if (!(split_distance_mm >= 0.0) || !std::isfinite(split_distance_mm)) {
    return fail("split_distance_mm must be >= 0 (0 = no splitting)");
  }
  if (split_levels < 0 || split_levels > kMaxSplitLevels) {
    return fail("split_levels must lie in [0, " + std::to_string(kMaxSplitLevels) + "]");
  }
  if (paths < 1) return fail("paths must be >= 1");
  if (max_bounces < 1) return fail("max_bounces must be >= 1");
  if (!(roulette_weight > 0.0 && roulette_weight <= 1.0)) {
    return fail("roulette_weight must lie in (0, 1]");
  }
  if (threads < 0) return fail("threads must be >= 0 (0 = default)");
  if (!(target_rel_noise >= 0.0)) return fail("target_rel_noise must be >= 0");
  if (!(fov_cutoff_weight >= 0.0 && fov_cutoff_weight < 1.0)) {
    return fail("fov_cutoff_weight must lie in [0, 1)");
  }
  return true;
}

std::ostream& operator<<(std::ostream& os, const TransportOptions& o) {
  return os << "TransportOptions{" << TransportEstimatorName(o.estimator);
  if (o.estimator == TransportEstimator::kExit) os << " (cone " << o.exit_cone_deg << " deg)";
  if (o.split_distance_mm > 0.0) {
    os << ", split every " << o.split_distance_mm << " mm x" << o.split_levels;
  }
  return os << ", paths " << o.paths << ", max_bounces " << o.max_bounces << ", roulette "
            << o.roulette_weight << ", threads " << o.threads << ", target_rel_noise "
            << o.target_rel_noise << ", fov_cutoff " << o.fov_cutoff_weight << "}";
}

TransportOptions ParseTransportOptions(const YamlMap& section) {
  TransportOptions o;
  std::string estimator;
  if (section.Get("estimator", &estimator)) {
    if (estimator == "exit") {
      o.estimator = TransportEstimator::kExit;
    } else if (estimator == "next_event") {
      o.estimator = TransportEstimator::kNextEvent;
    } else {
      section.Fail("estimator", "expected 'exit' or 'next_event', got '" + estimator + "'");
    }
  }
  if (section.Get("exit_cone_deg", &o.exit_cone_deg) &&
      !(o.exit_cone_deg > 0.0 && o.exit_cone_deg <= 90.0)) {
    section.Fail("exit_cone_deg", "must lie in (0, 90]");
  }
  if (section.Get("split_distance_mm", &o.split_distance_mm) && !(o.split_distance_mm >= 0.0)) {
    section.Fail("split_distance_mm", "must be >= 0 (0 = no splitting)");
  }
  if (section.Get("split_levels", &o.split_levels) &&
      (o.split_levels < 0 || o.split_levels > kMaxSplitLevels)) {
    section.Fail("split_levels", "must lie in [0, " + std::to_string(kMaxSplitLevels) + "]");
  }
  if (section.Get("paths", &o.paths) && o.paths < 1) section.Fail("paths", "must be >= 1");
  if (section.Get("max_bounces", &o.max_bounces) && o.max_bounces < 1) {
    section.Fail("max_bounces", "must be >= 1");
  }
  if (section.Get("roulette_weight", &o.roulette_weight) &&
      !(o.roulette_weight > 0.0 && o.roulette_weight <= 1.0)) {
    section.Fail("roulette_weight", "must lie in (0, 1]");
  }
  if (section.Get("threads", &o.threads) && o.threads < 0) {
    section.Fail("threads", "must be >= 0 (0 = default)");
  }
  if (section.Get("target_rel_noise", &o.target_rel_noise) && !(o.target_rel_noise >= 0.0)) {
    section.Fail("target_rel_noise", "must be >= 0");
  }
  if (section.Get("fov_cutoff_weight", &o.fov_cutoff_weight) &&
      !(o.fov_cutoff_weight >= 0.0 && o.fov_cutoff_weight < 1.0)) {
    section.Fail("fov_cutoff_weight", "must lie in [0, 1)");
  }
  section.CheckAllUsed();
  return o;
}

std::ostream& operator<<(std::ostream& os, const SpotGeometry& g) {
  return os << "SpotGeometry{spot (" << g.x_px << ", " << g.y_px << ") px, " << g.width << "x"
            << g.height << " px of " << g.pixel_pitch_mm << " mm}";
}

std::ostream& operator<<(std::ostream& os, const TransportStats& s) {
  return os << "TransportStats{" << s.paths << " paths, " << s.walks << " walks, "
            << s.scattering_events << " events, " << s.null_collisions << " null, "
            << s.transmittance_steps << " transmittance steps, " << s.seconds << " s; specular "
            << s.specular << ", reflected " << s.reflected << ", transmitted " << s.transmitted
            << ", absorbed " << s.absorbed << ", lost " << s.lost << ", in frame " << s.in_frame
            << " (rel noise " << s.rel_noise << ")" << (s.stopped_early ? ", stopped early" : "")
            << "}";
}

namespace {

// RenderSpot, or RenderIrradiance when source is not null.
Frame Render(const Volume& volume,
             const LaserOptions& laser,
             const TransportOptions& options,
             const SpotGeometry& geometry,
             const IrradianceSource* source,
             uint64_t seed,
             TransportStats* stats) {
  const auto start = std::chrono::steady_clock::now();
  std::string why;
  if (!laser.Check(&why)) throw ConfigError("laser: " + why);
  if (!options.Check(&why)) throw ConfigError("transport: " + why);
  if (geometry.width < 1 || geometry.height < 1 || !(geometry.pixel_pitch_mm > 0.0)) {
    throw ConfigError("transport: the frame needs width, height >= 1 and pixel_pitch_mm > 0");
  }
  const Volume::Impl& vol = volume.impl();
  const int channels = vol.channels;

  // Channel groups: one walk serves every channel identical to the group's first.
  std::vector<int> group_of(channels, -1);
  std::vector<int> group_channel;
  for (int c = 0; c < channels; ++c) {
    for (size_t gi = 0; gi < group_channel.size() && group_of[c] < 0; ++gi) {
      if (volume.same_channels(group_channel[gi], c)) group_of[c] = static_cast<int>(gi);
    }
    if (group_of[c] < 0) {
      group_of[c] = static_cast<int>(group_channel.size());
      group_channel.push_back(c);
    }
  }
  const int groups = static_cast<int>(group_channel.size());

  WalkSetup s;
  s.volume = &vol;
  s.eta = vol.options.eta;
  s.thickness = vol.options.thickness_mm;
  s.max_bounces = options.max_bounces;
  s.roulette = options.roulette_weight;
  s.fov_cutoff = options.fov_cutoff_weight;
  s.fov_x1 = geometry.width * geometry.pixel_pitch_mm;
  s.fov_y1 = geometry.height * geometry.pixel_pitch_mm;
  s.fov_cx = 0.5 * s.fov_x1;
  s.fov_cy = 0.5 * s.fov_y1;
  s.fov_radius = std::hypot(s.fov_cx, s.fov_cy);
  s.inv_pitch = 1.0 / geometry.pixel_pitch_mm;
  s.width = geometry.width;
  s.height = geometry.height;
  s.groups = groups;
  s.next_event = options.estimator == TransportEstimator::kNextEvent;
  const double sin_cone = std::sin(options.exit_cone_deg * kPi / 180.0);
  s.exit_sin2_max = options.exit_cone_deg >= 90.0 ? 2.0 : sin_cone * sin_cone / (s.eta * s.eta);
  s.exit_cone_scale = options.exit_cone_deg >= 90.0 ? 1.0 : 1.0 / (sin_cone * sin_cone);
  s.f_normal = FresnelDielectric(1.0, 1.0 / s.eta);
  s.nee_scale = (1.0 - s.f_normal) / (4.0 * s.eta * s.eta);
  std::vector<double> min_sigma_t(channels, HUGE_VAL);
  for (size_t e = 0; e < vol.palette.size(); ++e) {
    const int c = static_cast<int>(e % channels);
    min_sigma_t[c] = std::min(min_sigma_t[c], static_cast<double>(vol.palette[e].sigma_t));
  }
  for (int c = 0; c < channels; ++c) {
    // Keep the control at or below every voxel (float rounding) and the majorant.
    min_sigma_t[c] = std::max(0.0, std::min(min_sigma_t[c], vol.max_sigma_t[c]));
  }
  s.min_sigma_t = min_sigma_t.data();
  // The next-event roulette's depth, semi-infinite volumes only.
  std::vector<double> roulette_depth(channels, -HUGE_VAL);
  for (int c = 0; c < channels; ++c) {
    if (s.thickness <= 0.0 && min_sigma_t[c] > 0.0) {
      roulette_depth[c] = std::log(kNeeRouletteT) / min_sigma_t[c];
    }
  }
  s.roulette_depth = roulette_depth.data();
  s.split_mm = options.split_distance_mm;
  s.split_levels = options.split_distance_mm > 0.0 ? options.split_levels : 0;
  s.spot_x = geometry.x_px * geometry.pixel_pitch_mm;
  s.spot_y = geometry.y_px * geometry.pixel_pitch_mm;
  const double theta = laser.incidence_deg * kPi / 180.0;
  const double phi = laser.azimuth_deg * kPi / 180.0;
  s.beam_dir = {std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), -std::cos(theta)};
  s.cos_i = std::cos(theta);
  s.sigma_mm = laser.sigma_mm;
  s.square_mm = laser.square_px * geometry.pixel_pitch_mm;
  s.diffuse = laser.diffuse;
  // Total power of the source in beam powers: the sum over pixels of the irradiance (beam powers
  // per pixel area); 1 for a spot.
  double power_scale = 1.0;
  std::vector<double> cdf;
  if (source != nullptr) {
    s.area = true;
    s.pixel_centres = source->pixel_centres;
    const size_t n = static_cast<size_t>(geometry.width) * geometry.height;
    if (source->per_pixel.empty()) {
      power_scale = static_cast<double>(n);
    } else {
      if (source->per_pixel.size() != n) {
        throw std::invalid_argument("RenderIrradiance: the irradiance has " +
                                    std::to_string(source->per_pixel.size()) +
                                    " pixels, the frame " + std::to_string(n));
      }
      cdf.resize(n);
      double sum = 0.0;
      for (size_t i = 0; i < n; ++i) {
        const double e = source->per_pixel[i];
        if (!(e >= 0.0) || !std::isfinite(e)) {
          throw std::invalid_argument("RenderIrradiance: irradiance of pixel " + std::to_string(i) +
                                      " is negative or not finite");
        }
        sum += e;
        cdf[i] = sum;
      }
      if (!(sum > 0.0)) throw std::invalid_argument("RenderIrradiance: the irradiance is all 0");
      s.cdf = cdf.data();
      s.cdf_total = sum;
      power_scale = sum;
    }
  }

  const size_t num_pixels = static_cast<size_t>(geometry.width) * geometry.height;
  std::vector<double> sums(num_pixels * groups, 0.0);
  TransportStats total;
  std::vector<double> block_flux;  // frame total per block, for the noise estimate

  const uint64_t num_blocks = (options.paths + kBlockPaths - 1) / kBlockPaths;
  tbb::task_arena arena(options.threads > 0 ? options.threads : tbb::task_arena::automatic);
  uint64_t paths_done = 0;
  // Blocks stream through a pipeline: handed out in order, walked in parallel, added into the
  // frame in order. At most `slots` are in flight, and block b uses buffer b % slots: while b is
  // in flight so are b + 1 ... b + slots - 1 (they cannot be added before it), so b + slots is
  // not handed out yet. The frame buffers are reused warm, a few per thread, whatever the paths.
  const size_t slots = static_cast<size_t>(std::min<uint64_t>(
      num_blocks, 8 * static_cast<uint64_t>(std::max(1, arena.max_concurrency()))));
  std::vector<BlockResult> results(slots);
  uint64_t next_block = 0;
  // Set by the last stage once the frame may stop early; blocks handed out past it are dropped.
  std::atomic<bool> stop{false};
  uint64_t end_block = num_blocks;
  auto add = [&](uint64_t b) {
    if (b >= end_block) return;
    const BlockResult& r = results[b % slots];
    for (size_t i = 0; i < sums.size(); ++i) sums[i] += r.frame[i];
    total.scattering_events += r.events;
    total.null_collisions += r.nulls;
    total.transmittance_steps += r.transmittance_steps;
    total.specular += r.specular;
    total.reflected += r.reflected;
    total.transmitted += r.transmitted;
    total.absorbed += r.absorbed;
    total.lost += r.lost;
    total.in_frame += r.in_frame;
    block_flux.push_back(r.signal);
    paths_done += std::min(options.paths, (b + 1) * kBlockPaths) - b * kBlockPaths;
    if ((b + 1) % kRoundBlocks != 0 && b + 1 != num_blocks) return;
    // After each round: the relative standard error of the mean frame total per block.
    const double n = static_cast<double>(block_flux.size());
    double mean = 0.0, var = 0.0;
    for (double f : block_flux) mean += f;
    mean /= n;
    for (double f : block_flux) var += (f - mean) * (f - mean);
    var = n > 1 ? var / (n - 1) : 0.0;
    total.rel_noise = mean > 0.0 && n > 1 ? std::sqrt(var / n) / mean : 1.0;
    if (options.target_rel_noise > 0.0 && b + 1 < num_blocks && n > 1 &&
        total.rel_noise <= options.target_rel_noise) {
      total.stopped_early = true;
      end_block = b + 1;
      stop = true;
    }
  };
  auto walk = [&](uint64_t b) {
    BlockResult& out = results[b % slots];
    std::vector<double> keep = std::move(out.frame);
    keep.assign(num_pixels * groups, 0.0);
    out = BlockResult{};
    out.frame = std::move(keep);
    const uint64_t first = b * kBlockPaths;
    const uint64_t last = std::min(options.paths, first + kBlockPaths);
    for (uint64_t p = first; p < last; ++p) {
      for (int gi = 0; gi < groups; ++gi) {
        // The walk's stream is the same for both estimators; the next-event roulette draws
        // from a stream of its own.
        PathRng rng(seed, p, static_cast<uint64_t>(gi));
        PathRng nee_rng(seed, p, static_cast<uint64_t>(gi) + kNeeStream);
        const int ch = group_channel[gi];
        const uint32_t group = static_cast<uint32_t>(gi);
        if (!vol.index8.empty()) {
          Walk(s, vol.index8.data(), ch, group, rng, nee_rng, &out);
        } else {
          Walk(s, vol.index.data(), ch, group, rng, nee_rng, &out);
        }
      }
    }
    return b;
  };
  arena.execute([&] {
    tbb::parallel_pipeline(
        slots,
        tbb::make_filter<void, uint64_t>(tbb::filter_mode::serial_in_order,
                                         [&](tbb::flow_control& fc) -> uint64_t {
                                           if (next_block >= num_blocks || stop) {
                                             fc.stop();
                                             return 0;
                                           }
                                           return next_block++;
                                         }) &
            tbb::make_filter<uint64_t, uint64_t>(tbb::filter_mode::parallel, walk) &
            tbb::make_filter<uint64_t, void>(tbb::filter_mode::serial_in_order, add));
  });

  Frame frame = Frame::Zeros(geometry.width, geometry.height, volume.channel_names());
  const double pixel_area = geometry.pixel_pitch_mm * geometry.pixel_pitch_mm;
  const double scale =
      laser.power * power_scale / (static_cast<double>(paths_done) * pixel_area * kPi);
  for (size_t i = 0; i < num_pixels; ++i) {
    for (int c = 0; c < channels; ++c) {
      frame.pixels[i * channels + c] = static_cast<float>(sums[i * groups + group_of[c]] * scale);
    }
  }
  if (stats) {
    const double walks = static_cast<double>(paths_done) * groups;
    total.paths = paths_done;
    total.walks = paths_done * groups;
    total.specular /= walks;
    total.reflected /= walks;
    total.transmitted /= walks;
    total.absorbed /= walks;
    total.lost /= walks;
    total.in_frame /= walks;
    total.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    *stats = total;
  }
  return frame;
}

}  // namespace

Frame RenderSpot(const Volume& volume,
                 const LaserOptions& laser,
                 const TransportOptions& options,
                 const SpotGeometry& geometry,
                 uint64_t seed,
                 TransportStats* stats) {
  return Render(volume, laser, options, geometry, nullptr, seed, stats);
}

Frame RenderIrradiance(const Volume& volume,
                       const LaserOptions& laser,
                       const TransportOptions& options,
                       const SpotGeometry& geometry,
                       const IrradianceSource& source,
                       uint64_t seed,
                       TransportStats* stats) {
  return Render(volume, laser, options, geometry, &source, seed, stats);
}

}  // namespace lucent
