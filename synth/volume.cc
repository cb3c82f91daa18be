#include "synth/volume.h"

#include "model/dipole.h"
#include "storage/errors.h"
#include "storage/vdb_volume.h"
#include "synth/scene_volumes.h"
#include "synth/split_mix.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <map>
#include <sstream>

namespace lucent {

namespace {

constexpr double kPi = 3.14159265358979323846;

// A uniform value in [0, 1) from a hash.
double Unit(uint64_t h) { return static_cast<double>(h >> 11) * 0x1.0p-53; }

// Value noise on the integer lattice, smoothly interpolated, in [-1, 1].
double ValueNoise(double x, double y, double z, uint64_t seed) {
  const double fx = std::floor(x), fy = std::floor(y), fz = std::floor(z);
  const int64_t ix = static_cast<int64_t>(fx), iy = static_cast<int64_t>(fy),
                iz = static_cast<int64_t>(fz);
  auto smooth = [](double t) { return t * t * t * (t * (t * 6.0 - 15.0) + 10.0); };
  const double tx = smooth(x - fx), ty = smooth(y - fy), tz = smooth(z - fz);
  auto lattice = [&](int64_t a, int64_t b, int64_t c) {
    const uint64_t bc = SplitMix64(static_cast<uint64_t>(b) * 0xd8163841ULL ^
                                   static_cast<uint64_t>(c) * 0xcb1ab31fULL);
    const uint64_t h = SplitMix64(seed ^ SplitMix64(static_cast<uint64_t>(a) * 0x8da6b343ULL ^ bc));
    return 2.0 * Unit(h) - 1.0;
  };
  double v[2][2][2];
  for (int a = 0; a < 2; ++a)
    for (int b = 0; b < 2; ++b)
      for (int c = 0; c < 2; ++c) v[a][b][c] = lattice(ix + a, iy + b, iz + c);
  auto lerp = [](double a, double b, double t) { return a + (b - a) * t; };
  const double x00 = lerp(v[0][0][0], v[1][0][0], tx), x10 = lerp(v[0][1][0], v[1][1][0], tx);
  const double x01 = lerp(v[0][0][1], v[1][0][1], tx), x11 = lerp(v[0][1][1], v[1][1][1], tx);
  return lerp(lerp(x00, x10, ty), lerp(x01, x11, ty), tz);
}

// Fractal (turbulent) sum of value noise octaves, roughly in [-1, 1].
double FractalNoise(double x, double y, double z, int octaves, uint64_t seed) {
  double sum = 0.0, amplitude = 1.0, norm = 0.0, scale = 1.0;
  for (int o = 0; o < octaves; ++o) {
    sum += amplitude * ValueNoise(x * scale, y * scale, z * scale, SplitMix64(seed + o));
    norm += amplitude;
    amplitude *= 0.5;
    scale *= 2.0;
  }
  return sum / norm;
}

double SmoothStep(double edge0, double edge1, double x) {
  const double t = std::clamp((x - edge0) / (edge1 - edge0), 0.0, 1.0);
  return t * t * (3.0 - 2.0 * t);
}

bool CheckMediumValues(const MediumOptions& m, std::string* why) {
  auto fail = [&](const std::string& what) {
    if (why) *why = what;
    return false;
  };
  if (m.sigma_s_per_mm.size() != 1 && m.sigma_s_per_mm.size() != 3) {
    return fail("sigma_s needs 1 or 3 values, got " + std::to_string(m.sigma_s_per_mm.size()));
  }
  if (m.sigma_a_per_mm.size() != m.sigma_s_per_mm.size()) {
    return fail("sigma_a needs as many values as sigma_s (" +
                std::to_string(m.sigma_s_per_mm.size()) + "), got " +
                std::to_string(m.sigma_a_per_mm.size()));
  }
  for (size_t c = 0; c < m.sigma_s_per_mm.size(); ++c) {
    const double s = m.sigma_s_per_mm[c], a = m.sigma_a_per_mm[c];
    if (!std::isfinite(s) || s < 0.0) return fail("sigma_s must be finite and >= 0");
    if (!std::isfinite(a) || a < 0.0) return fail("sigma_a must be finite and >= 0");
    if (s + a <= 0.0) return fail("sigma_s + sigma_a must be > 0");
  }
  if (!(m.g > -1.0 && m.g < 1.0)) return fail("g must lie in (-1, 1)");
  return true;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Options.

bool MediumOptions::Check(std::string* why) const { return CheckMediumValues(*this, why); }

std::ostream& operator<<(std::ostream& os, const MediumOptions& m) {
  os << "Medium{" << (m.name.empty() ? "custom" : m.name) << " sigma_s";
  for (double v : m.sigma_s_per_mm) os << " " << v;
  os << " sigma_a";
  for (double v : m.sigma_a_per_mm) os << " " << v;
  return os << " g " << m.g << "}";
}

MediumOptions NamedMedium(std::string_view name, double g) {
  const MeasuredMedium* measured = FindMeasuredMedium(name);
  if (!measured) {
    std::string known;
    for (const MeasuredMedium& m : MeasuredMedia())
      known += (known.empty() ? "" : ", ") + std::string(m.name);
    throw ConfigError(std::string(name) + ": unknown medium (known: " + known + ")");
  }
  MediumOptions m;
  m.name = std::string(name);
  m.g = g;
  for (int c = 0; c < 3; ++c) {
    m.sigma_s_per_mm.push_back(measured->sigma_s_prime_per_mm[c] / (1.0 - g));
    m.sigma_a_per_mm.push_back(measured->sigma_a_per_mm[c]);
  }
  return m;
}

std::string_view VolumeGeneratorName(VolumeGenerator generator) {
  switch (generator) {
    case VolumeGenerator::kHomogeneous:
      return "homogeneous";
    case VolumeGenerator::kVeins:
      return "veins";
    case VolumeGenerator::kLayered:
      return "layered";
    case VolumeGenerator::kInclusions:
      return "inclusions";
    case VolumeGenerator::kFile:
      return "file";
  }
  return "?";
}

bool VolumeOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& what) {
    if (why) *why = what;
    return false;
  };
  std::string w;
  if (!medium.Check(&w)) return fail("medium: " + w);
  if (generator != VolumeGenerator::kHomogeneous && generator != VolumeGenerator::kFile) {
    if (!second_medium.Check(&w)) return fail("second_medium: " + w);
  }
  if (!(eta >= 1.0 && eta <= 2.5)) return fail("eta must lie in [1, 2.5]");
  if (!(thickness_mm >= 0.0) || !std::isfinite(thickness_mm)) {
    return fail("thickness_mm must be >= 0 (0 = semi-infinite)");
  }
  if (!(voxel_mm > 0.0) || !std::isfinite(voxel_mm)) return fail("voxel_mm must be > 0");
  for (double e : extent_mm) {
    if (!(e > 0.0) || !std::isfinite(e)) return fail("extent_mm must be 3 values > 0");
  }
  double voxels = 1.0;
  for (double e : extent_mm) voxels *= std::ceil(e / voxel_mm);
  if (generator != VolumeGenerator::kHomogeneous && generator != VolumeGenerator::kFile &&
      voxels > 2e8) {
    return fail("extent_mm / voxel_mm gives " + std::to_string(voxels) + " voxels, more than 2e8");
  }
  if (generator == VolumeGenerator::kVeins) {
    if (!(veins.period_mm > 0.0)) return fail("veins.period_mm must be > 0");
    if (!(veins.width > 0.0 && veins.width < 1.0)) return fail("veins.width must lie in (0, 1)");
    if (!(veins.turbulence >= 0.0)) return fail("veins.turbulence must be >= 0");
    if (!(veins.noise_scale_mm > 0.0)) return fail("veins.noise_scale_mm must be > 0");
    if (!(veins.stretch >= 1.0)) return fail("veins.stretch must be >= 1");
    if (veins.octaves < 1 || veins.octaves > 8) return fail("veins.octaves must lie in 1..8");
  }
  if (generator == VolumeGenerator::kLayered && !(layered.layer_thickness_mm > 0.0)) {
    return fail("layered.layer_thickness_mm must be > 0");
  }
  if (generator == VolumeGenerator::kInclusions) {
    if (inclusions.count < 0) return fail("inclusions.count must be >= 0");
    if (!(inclusions.min_radius_mm > 0.0 && inclusions.max_radius_mm >= inclusions.min_radius_mm)) {
      return fail("inclusions radii need 0 < min_radius_mm <= max_radius_mm");
    }
  }
  if (generator == VolumeGenerator::kFile && path.empty()) return fail("path is required for file");
  return true;
}

std::ostream& operator<<(std::ostream& os, const VolumeOptions& o) {
  os << "VolumeOptions{" << VolumeGeneratorName(o.generator) << " " << o.medium;
  if (o.generator != VolumeGenerator::kHomogeneous) os << " second " << o.second_medium;
  os << " eta " << o.eta << " thickness " << o.thickness_mm << " mm, voxel " << o.voxel_mm
     << " mm, extent " << o.extent_mm[0] << "x" << o.extent_mm[1] << "x" << o.extent_mm[2]
     << " mm, seed " << o.seed;
  if (!o.path.empty()) os << " path " << o.path;
  return os << "}";
}

namespace {

// A medium is a name or a mapping {name, sigma_s, sigma_a, g}.
MediumOptions ParseMedium(const YamlMap& section, const std::string& key) {
  // A string fails Get(YamlMap) and a mapping fails Get(std::string); Has() does not mark read.
  std::string name;
  YamlMap map;
  bool is_map = false;
  try {
    if (!section.Get(key, &name)) return {};
  } catch (const ConfigError&) {
    is_map = section.Get(key, &map);
  }
  if (!is_map) {
    if (!FindMeasuredMedium(name)) {
      std::string known;
      for (const MeasuredMedium& m : MeasuredMedia()) {
        known += (known.empty() ? "" : ", ") + std::string(m.name);
      }
      section.Fail(key, "unknown medium '" + name + "' (known: " + known + ")");
    }
    return NamedMedium(name);
  }
  MediumOptions m;
  double g = 0.0;
  if (map.Get("g", &g) && !(g > -1.0 && g < 1.0)) {
    map.Fail("g", "must lie in (-1, 1), got " + std::to_string(g));
  }
  if (map.Get("name", &name)) {
    if (!FindMeasuredMedium(name)) map.Fail("name", "unknown medium '" + name + "'");
    if (map.Has("sigma_s") || map.Has("sigma_a")) {
      map.Fail("name", "give either a name or sigma_s and sigma_a, not both");
    }
    m = NamedMedium(name, g);
  } else {
    map.Require("sigma_s", &m.sigma_s_per_mm);
    map.Require("sigma_a", &m.sigma_a_per_mm);
    m.g = g;
    for (double v : m.sigma_s_per_mm) {
      if (!(v >= 0.0) || !std::isfinite(v)) map.Fail("sigma_s", "coefficients must be >= 0");
    }
    for (double v : m.sigma_a_per_mm) {
      if (!(v >= 0.0) || !std::isfinite(v)) map.Fail("sigma_a", "coefficients must be >= 0");
    }
    std::string why;
    if (!m.Check(&why)) map.Fail("sigma_s", why);
  }
  return m;
}

// Directory of the scene file a YamlMap came from ("" for a string).
std::filesystem::path SceneDir(const YamlMap& section) {
  const std::string& where = section.where();
  if (where.empty() || where.front() == '<') return {};
  return std::filesystem::path(where).parent_path();
}

}  // namespace

VolumeOptions ParseVolumeOptions(const YamlMap& section) {
  VolumeOptions o;
  std::string generator;
  if (section.Get("generator", &generator)) {
    if (generator == "homogeneous") {
      o.generator = VolumeGenerator::kHomogeneous;
    } else if (generator == "veins") {
      o.generator = VolumeGenerator::kVeins;
    } else if (generator == "layered") {
      o.generator = VolumeGenerator::kLayered;
    } else if (generator == "inclusions") {
      o.generator = VolumeGenerator::kInclusions;
    } else if (generator == "file") {
      o.generator = VolumeGenerator::kFile;
    } else {
      section.Fail("generator",
                   "unknown generator '" + generator +
                       "' (homogeneous, veins, layered, inclusions or file)");
    }
  }
  if (section.Has("medium")) o.medium = ParseMedium(section, "medium");
  if (section.Has("second_medium")) o.second_medium = ParseMedium(section, "second_medium");
  if (section.Get("eta", &o.eta) && !(o.eta >= 1.0 && o.eta <= 2.5)) {
    section.Fail("eta", "must lie in [1, 2.5]");
  }
  if (section.Get("thickness_mm", &o.thickness_mm) && !(o.thickness_mm >= 0.0)) {
    section.Fail("thickness_mm", "must be >= 0 (0 = semi-infinite)");
  }
  if (section.Get("voxel_mm", &o.voxel_mm) && !(o.voxel_mm > 0.0)) {
    section.Fail("voxel_mm", "must be > 0");
  }
  std::vector<double> list;
  if (section.Get("extent_mm", &list)) {
    if (list.size() != 3 || !(list[0] > 0 && list[1] > 0 && list[2] > 0)) {
      section.Fail("extent_mm", "expected 3 values > 0 (x, y, depth)");
    }
    o.extent_mm = {list[0], list[1], list[2]};
  }
  if (section.Get("origin_mm", &list)) {
    if (list.size() != 2) section.Fail("origin_mm", "expected 2 values (x, y)");
    o.origin_mm = {list[0], list[1]};
  }
  section.Get("seed", &o.seed);
  YamlMap sub;
  if (section.Get("veins", &sub)) {
    sub.Get("angle_deg", &o.veins.angle_deg);
    if (sub.Get("period_mm", &o.veins.period_mm) && !(o.veins.period_mm > 0.0)) {
      sub.Fail("period_mm", "must be > 0");
    }
    if (sub.Get("width", &o.veins.width) && !(o.veins.width > 0.0 && o.veins.width < 1.0)) {
      sub.Fail("width", "must lie in (0, 1)");
    }
    if (sub.Get("turbulence", &o.veins.turbulence) && !(o.veins.turbulence >= 0.0)) {
      sub.Fail("turbulence", "must be >= 0");
    }
    if (sub.Get("noise_scale_mm", &o.veins.noise_scale_mm) && !(o.veins.noise_scale_mm > 0.0)) {
      sub.Fail("noise_scale_mm", "must be > 0");
    }
    if (sub.Get("stretch", &o.veins.stretch) && !(o.veins.stretch >= 1.0)) {
      sub.Fail("stretch", "must be >= 1");
    }
    if (sub.Get("octaves", &o.veins.octaves) && (o.veins.octaves < 1 || o.veins.octaves > 8)) {
      sub.Fail("octaves", "must lie in 1..8");
    }
  }
  if (section.Get("layered", &sub)) {
    if (sub.Get("layer_thickness_mm", &o.layered.layer_thickness_mm) &&
        !(o.layered.layer_thickness_mm > 0.0)) {
      sub.Fail("layer_thickness_mm", "must be > 0");
    }
  }
  if (section.Get("inclusions", &sub)) {
    if (sub.Get("count", &o.inclusions.count) && o.inclusions.count < 0) {
      sub.Fail("count", "must be >= 0");
    }
    sub.Get("min_radius_mm", &o.inclusions.min_radius_mm);
    sub.Get("max_radius_mm", &o.inclusions.max_radius_mm);
    if (!(o.inclusions.min_radius_mm > 0.0)) sub.Fail("min_radius_mm", "must be > 0");
    if (!(o.inclusions.max_radius_mm >= o.inclusions.min_radius_mm)) {
      sub.Fail("max_radius_mm", "must be >= min_radius_mm");
    }
  }
  if (section.Get("path", &o.path)) {
    std::filesystem::path p(o.path);
    if (p.is_relative() && !SceneDir(section).empty()) p = SceneDir(section) / p;
    o.path = p.string();
  }
  if (o.generator == VolumeGenerator::kFile) {
    if (o.path.empty()) section.Fail("path", "missing required key for generator 'file'");
    std::vector<std::string> names;
    try {
      names = VdbGridNames(o.path);
    } catch (const DataError& e) {
      section.Fail("path", std::string("unreadable .vdb: ") + e.what());
    }
    const bool rgb = std::count(names.begin(), names.end(), "sigma_s_R") > 0;
    const std::vector<std::string> channels =
        rgb ? std::vector<std::string>{"R", "G", "B"} : std::vector<std::string>{"Y"};
    for (const std::string& ch : channels) {
      for (const std::string& grid : {"sigma_s_" + ch, "sigma_a_" + ch}) {
        if (std::count(names.begin(), names.end(), grid) == 0) {
          section.Fail("path", "'" + o.path + "' has no float grid '" + grid + "'");
        }
      }
    }
  }
  section.CheckAllUsed();
  std::string why;
  if (!o.Check(&why)) throw ConfigError(section.where() + ": volume: " + why);
  return o;
}

std::ostream& operator<<(std::ostream& os, const VolumeSample& s) {
  return os << "VolumeSample{sigma_t " << s.sigma_t_per_mm << "/mm, albedo " << s.albedo << ", g "
            << s.g << "}";
}

// ---------------------------------------------------------------------------------------------
// Building.

namespace {

// The per-channel value of a medium (a 1-channel medium serves every channel).
double ChannelValue(const std::vector<double>& values, int channel) {
  return values.size() == 1 ? values[0] : values[channel];
}

// Fraction of the second medium at a voxel centre, by generator.
class MixField {
 public:
  explicit MixField(const VolumeOptions& o) : o_(o) {
    const double a = o.veins.angle_deg * kPi / 180.0;
    along_x_ = std::cos(a);
    along_y_ = std::sin(a);
    if (o.generator == VolumeGenerator::kInclusions) {
      uint64_t state = SplitMix64(o.seed ^ 0x1c105e5ULL);
      auto next = [&]() {
        state = SplitMix64(state);
        return Unit(state);
      };
      for (int i = 0; i < o.inclusions.count; ++i) {
        Sphere s;
        s.x = o.origin_mm[0] + next() * o.extent_mm[0];
        s.y = o.origin_mm[1] + next() * o.extent_mm[1];
        s.z = -next() * o.extent_mm[2];
        s.r = o.inclusions.min_radius_mm +
              next() * (o.inclusions.max_radius_mm - o.inclusions.min_radius_mm);
        spheres_.push_back(s);
      }
      // A grid of cells of at least the largest diameter, each listing the spheres that overlap
      // it: a voxel tests only its own cell's (a grid sized to the light holds thousands).
      cell_mm_ = std::max(2.0 * o.inclusions.max_radius_mm, 1e-3);
      for (int a = 0; a < 3; ++a)
        cells_[a] = std::max(1, static_cast<int>(std::ceil(o.extent_mm[a] / cell_mm_)));
      buckets_.resize(static_cast<size_t>(cells_[0]) * cells_[1] * cells_[2]);
      for (size_t i = 0; i < spheres_.size(); ++i) {
        const Sphere& s = spheres_[i];
        const std::array<double, 3> c{s.x - o.origin_mm[0], s.y - o.origin_mm[1], -s.z};
        std::array<int, 3> lo, hi;
        for (int a = 0; a < 3; ++a) {
          lo[a] =
              std::clamp(static_cast<int>(std::floor((c[a] - s.r) / cell_mm_)), 0, cells_[a] - 1);
          hi[a] =
              std::clamp(static_cast<int>(std::floor((c[a] + s.r) / cell_mm_)), 0, cells_[a] - 1);
        }
        for (int k = lo[2]; k <= hi[2]; ++k)
          for (int j = lo[1]; j <= hi[1]; ++j)
            for (int l = lo[0]; l <= hi[0]; ++l) buckets_[Bucket(l, j, k)].push_back(i);
      }
    }
  }

  double operator()(double x, double y, double z) const {
    switch (o_.generator) {
      case VolumeGenerator::kVeins: {
        const VeinsOptions& v = o_.veins;
        // u across the veins, w along them.
        const double u = -along_y_ * x + along_x_ * y;
        const double w = along_x_ * x + along_y_ * y;
        const double n = FractalNoise(u / v.noise_scale_mm,
                                      w / (v.noise_scale_mm * v.stretch),
                                      z / v.noise_scale_mm,
                                      v.octaves,
                                      o_.seed);
        const double phase = u / v.period_mm + v.turbulence * n;
        // Distance from the nearest vein centre in periods, in [0, 0.5].
        const double dist = std::abs(phase - std::floor(phase) - 0.5);
        const double half = 0.5 * v.width;
        const double edge = std::max(0.5 * o_.voxel_mm / v.period_mm, 1e-6);
        return SmoothStep(half + edge, half - edge, dist);
      }
      case VolumeGenerator::kLayered:
        return z > -o_.layered.layer_thickness_mm ? 1.0 : 0.0;
      case VolumeGenerator::kInclusions: {
        auto cell = [&](double v, int a) {
          return std::clamp(static_cast<int>(std::floor(v / cell_mm_)), 0, cells_[a] - 1);
        };
        const size_t b =
            Bucket(cell(x - o_.origin_mm[0], 0), cell(y - o_.origin_mm[1], 1), cell(-z, 2));
        for (size_t i : buckets_[b]) {
          const Sphere& s = spheres_[i];
          const double dx = x - s.x, dy = y - s.y, dz = z - s.z;
          if (dx * dx + dy * dy + dz * dz < s.r * s.r) return 1.0;
        }
        return 0.0;
      }
      default:
        return 0.0;
    }
  }

 private:
  struct Sphere {
    double x, y, z, r;
  };
  size_t Bucket(int i, int j, int k) const {
    return (static_cast<size_t>(k) * cells_[1] + j) * cells_[0] + i;
  }

  const VolumeOptions& o_;
  double along_x_ = 1.0, along_y_ = 0.0;
  std::vector<Sphere> spheres_;
  // The inclusions' cells: their edge, count per axis (x, y, depth) and spheres.
  double cell_mm_ = 1.0;
  std::array<int, 3> cells_{1, 1, 1};
  std::vector<std::vector<size_t>> buckets_;
};

std::vector<std::string> ChannelNames(int channels) {
  return channels == 1 ? std::vector<std::string>{"Y"} : std::vector<std::string>{"R", "G", "B"};
}

// Per channel, nx * ny * nz voxels: what the file builder produces before Compress.
using DenseVoxels = std::vector<std::vector<Voxel>>;

// The palette of distinct voxels as it is built: a voxel's key (sigma_t, albedo, g per channel)
// to its entry. Throws DataError (naming `where`) at more than 65536 entries.
class PaletteBuilder {
 public:
  PaletteBuilder(const std::string& where, Volume::Impl* impl) : where_(where), impl_(impl) {
    impl_->palette.clear();
  }
  // The entry of the voxel whose channel c is voxel(c), added when new.
  template <class VoxelOf>
  uint16_t Entry(VoxelOf voxel) {
    const int channels = impl_->channels;
    key_.resize(3 * channels);
    for (int c = 0; c < channels; ++c) {
      const Voxel v = voxel(c);
      key_[3 * c] = v.sigma_t;
      key_[3 * c + 1] = v.albedo;
      key_[3 * c + 2] = v.g;
    }
    auto it = entries_.find(key_);
    if (it == entries_.end()) {
      if (entries_.size() >= 65536) {
        throw DataError(where_ + ": more than 65536 distinct voxel values; quantize the grids");
      }
      it = entries_.emplace(key_, static_cast<uint16_t>(entries_.size())).first;
      for (int c = 0; c < channels; ++c) impl_->palette.push_back(voxel(c));
    }
    return it->second;
  }
  size_t size() const { return entries_.size(); }

 private:
  std::string where_;
  Volume::Impl* impl_;
  std::map<std::vector<float>, uint16_t> entries_;
  std::vector<float> key_;
};

void FinishIndex(size_t num_entries, const std::string& where, Volume::Impl* impl);

// Fills the palette and bricked index of the Impl from entry_of(i, palette), the palette entry
// of voxel i (x fastest) that PaletteBuilder `palette` gives, and the derived per-channel figures
// (majorant, sigma_tr bound, homogeneity). Throws DataError (naming `where`) when there are more
// than 65536 distinct voxels.
template <class EntryOf>
void Compress(size_t n, EntryOf entry_of, const std::string& where, Volume::Impl* impl) {
  PaletteBuilder palette(where, impl);
  impl->bricks_x = (impl->nx + 3) / 4;
  impl->bricks_y = (impl->ny + 3) / 4;
  impl->index.assign(impl->IndexSize(), 0);
  size_t i = 0;
  for (int z = 0; z < impl->nz; ++z)
    for (int y = 0; y < impl->ny; ++y)
      for (int x = 0; x < impl->nx; ++x, ++i)
        impl->index[impl->Offset(x, y, z)] = entry_of(i, palette);
  FinishIndex(palette.size(), where, impl);
}

// Compress for dense per-channel voxels.
void Compress(const DenseVoxels& dense, const std::string& where, Volume::Impl* impl) {
  Compress(
      dense[0].size(),
      [&](size_t i, PaletteBuilder& palette) {
        return palette.Entry([&](int c) { return dense[c][i]; });
      },
      where,
      impl);
}

// The rest of Compress, once the index holds num_entries distinct entries.
void FinishIndex(size_t num_entries, const std::string& where, Volume::Impl* impl) {
  const int channels = impl->channels;
  impl->homogeneous = num_entries == 1;
  if (impl->homogeneous) {
    // One voxel: the walk uses closed-form free flights and no grid.
    impl->nx = impl->ny = impl->nz = 1;
    impl->bricks_x = impl->bricks_y = 1;
    impl->index.assign(impl->IndexSize(), 0);
  }
  // Uniform bricks (the padding of edge bricks copies nothing, so only full ones qualify).
  const size_t bricks = impl->index.size() / 64;
  impl->brick_entry.assign(bricks, Volume::Impl::kMixedBrick);
  for (size_t b = 0; b < bricks; ++b) {
    const int bx = static_cast<int>(b % impl->bricks_x);
    const int by = static_cast<int>((b / impl->bricks_x) % impl->bricks_y);
    const int bz = static_cast<int>(b / (static_cast<size_t>(impl->bricks_x) * impl->bricks_y));
    // A brick that sticks out of the grid is uniform when its voxels inside the grid are.
    const uint16_t first = impl->index[impl->Offset(std::min(4 * bx, impl->nx - 1),
                                                    std::min(4 * by, impl->ny - 1),
                                                    std::min(4 * bz, impl->nz - 1))];
    bool uniform = true;
    for (int k = 4 * bz; k < std::min(4 * bz + 4, impl->nz) && uniform; ++k)
      for (int j = 4 * by; j < std::min(4 * by + 4, impl->ny) && uniform; ++j)
        for (int i = 4 * bx; i < std::min(4 * bx + 4, impl->nx) && uniform; ++i)
          uniform = impl->index[impl->Offset(i, j, k)] == first;
    if (uniform) impl->brick_entry[b] = first;
  }
  impl->index8.clear();
  if (num_entries <= 256) impl->index8.assign(impl->index.begin(), impl->index.end());
  impl->max_sigma_t.assign(channels, 0.0);
  impl->min_sigma_tr.assign(channels, std::numeric_limits<double>::infinity());
  for (size_t p = 0; p < num_entries; ++p) {
    for (int c = 0; c < channels; ++c) {
      const Voxel& v = impl->palette[p * channels + c];
      const double st = v.sigma_t, sa = st * (1.0 - v.albedo), ss = st - sa;
      impl->max_sigma_t[c] = std::max(impl->max_sigma_t[c], st);
      impl->min_sigma_tr[c] = std::min(impl->min_sigma_tr[c], SigmaTr(ss, sa, v.g));
    }
  }
  impl->depth_above.clear();
  impl->uniform_above.clear();
  if (!impl->homogeneous) {
    // From the top brick down, per column: the depth above a brick is the one above the brick
    // over it plus that brick's own (its top voxel ends at z = 0, where the grid may reach beyond).
    impl->depth_above.assign(bricks * 16 * channels, 0.0f);
    const int layers = (impl->nz + 3) / 4;
    const size_t layer = static_cast<size_t>(impl->bricks_x) * impl->bricks_y;
    impl->uniform_above.assign(bricks, 0);
    for (size_t column = 0; column < layer; ++column) {
      const uint16_t top = impl->brick_entry[(layers - 1) * layer + column];
      for (int bz = layers - 1; bz >= 0 && impl->brick_entry[bz * layer + column] == top &&
                                top != Volume::Impl::kMixedBrick;
           --bz) {
        impl->uniform_above[bz * layer + column] = 1;
      }
    }
    for (int j = 0; j < impl->ny; ++j) {
      for (int i = 0; i < impl->nx; ++i) {
        const size_t column = static_cast<size_t>(j >> 2) * impl->bricks_x + (i >> 2);
        for (int c = 0; c < channels; ++c) {
          double depth = 0.0;
          for (int bz = layers - 1; bz >= 0; --bz) {
            const size_t b = bz * layer + column;
            impl->depth_above[(b * 16 + Volume::Impl::Column(i, j)) * channels + c] =
                static_cast<float>(depth);
            for (int k = 4 * bz; k < std::min(4 * bz + 4, impl->nz); ++k) {
              const double bottom = impl->origin_mm[2] + k * impl->voxel_mm;
              const double top = k == impl->nz - 1 ? 0.0 : bottom + impl->voxel_mm;
              depth += impl->At(impl->Offset(i, j, k), c).sigma_t * std::max(0.0, top - bottom);
            }
          }
        }
      }
    }
  }
  for (int c = 0; c < channels; ++c) {
    if (!(impl->max_sigma_t[c] > 0.0)) {
      throw DataError(where + ": channel " + ChannelNames(channels)[c] +
                      " has sigma_s + sigma_a = 0 everywhere (nothing to scatter)");
    }
  }
  impl->inv_voxel = 1.0 / impl->voxel_mm;
  // The bytes say all that the 16-bit entries do: keep one copy.
  if (!impl->index8.empty()) std::vector<uint16_t>().swap(impl->index);
}

Voxel MakeVoxel(double sigma_s, double sigma_a, double g) {
  Voxel v;
  v.sigma_t = static_cast<float>(sigma_s + sigma_a);
  v.albedo = v.sigma_t > 0.0f ? static_cast<float>(sigma_s / (sigma_s + sigma_a)) : 0.0f;
  v.g = static_cast<float>(g);
  return v;
}

void BuildProcedural(const VolumeOptions& o, Volume::Impl* impl) {
  const MediumOptions& a = o.medium;
  const MediumOptions& b = o.second_medium;
  const bool two = o.generator != VolumeGenerator::kHomogeneous;
  impl->channels = static_cast<int>(
      std::max(a.sigma_s_per_mm.size(), two ? b.sigma_s_per_mm.size() : size_t{1}));
  impl->voxel_mm = o.voxel_mm;
  impl->origin_mm = {o.origin_mm[0], o.origin_mm[1], -o.extent_mm[2]};
  if (!two) {
    impl->nx = impl->ny = impl->nz = 1;
  } else {
    impl->nx = std::max(1, static_cast<int>(std::ceil(o.extent_mm[0] / o.voxel_mm - 1e-9)));
    impl->ny = std::max(1, static_cast<int>(std::ceil(o.extent_mm[1] / o.voxel_mm - 1e-9)));
    impl->nz = std::max(1, static_cast<int>(std::ceil(o.extent_mm[2] / o.voxel_mm - 1e-9)));
  }
  const size_t n = static_cast<size_t>(impl->nx) * impl->ny * impl->nz;
  // The mixing share of the second medium per voxel in 256 levels (a byte a voxel: a grid of
  // 3 diffusion lengths around the field holds tens of millions): only the edges of the veins,
  // layers and inclusions are mixed at all, so the palette stays small.
  std::vector<uint8_t> level(n, 0);
  if (two) {
    const MixField field(o);
    for (int k = 0; k < impl->nz; ++k) {
      const double z = impl->origin_mm[2] + (k + 0.5) * o.voxel_mm;
      for (int j = 0; j < impl->ny; ++j) {
        const double y = impl->origin_mm[1] + (j + 0.5) * o.voxel_mm;
        for (int i = 0; i < impl->nx; ++i) {
          const double x = impl->origin_mm[0] + (i + 0.5) * o.voxel_mm;
          level[(static_cast<size_t>(k) * impl->ny + j) * impl->nx + i] =
              static_cast<uint8_t>(std::lround(
                  std::clamp(static_cast<double>(static_cast<float>(field(x, y, z))), 0.0, 1.0) *
                  255.0));
        }
      }
    }
  }
  auto voxel = [&](int level_value, int c) {
    const double f = level_value / 255.0;
    const double sa0 = ChannelValue(a.sigma_a_per_mm, c), ss0 = ChannelValue(a.sigma_s_per_mm, c);
    const double sa1 = two ? ChannelValue(b.sigma_a_per_mm, c) : sa0;
    const double ss1 = two ? ChannelValue(b.sigma_s_per_mm, c) : ss0;
    return MakeVoxel(
        ss0 + f * (ss1 - ss0), sa0 + f * (sa1 - sa0), a.g + f * ((two ? b.g : a.g) - a.g));
  };
  // The palette entry of each level, found when first met (so entries are numbered in the
  // order of the voxels, as for dense voxels).
  std::array<int, 256> entry_of_level;
  entry_of_level.fill(-1);
  Compress(
      n,
      [&](size_t i, PaletteBuilder& palette) {
        int& entry = entry_of_level[level[i]];
        if (entry < 0) entry = palette.Entry([&](int c) { return voxel(level[i], c); });
        return static_cast<uint16_t>(entry);
      },
      "volume",
      impl);
}

void BuildFromFile(const VolumeOptions& o, Volume::Impl* impl) {
  const std::vector<DenseGrid> grids = ReadVdbGrids(o.path);
  auto find = [&](const std::string& name) -> const DenseGrid* {
    for (const DenseGrid& g : grids) {
      if (g.name == name) return &g;
    }
    return nullptr;
  };
  const bool rgb = find("sigma_s_R") != nullptr;
  const std::vector<std::string> names = ChannelNames(rgb ? 3 : 1);
  impl->channels = rgb ? 3 : 1;
  std::vector<const DenseGrid*> ss, sa;
  for (const std::string& ch : names) {
    ss.push_back(find("sigma_s_" + ch));
    sa.push_back(find("sigma_a_" + ch));
    if (!ss.back() || !sa.back()) {
      throw DataError(o.path + ": no float grids sigma_s_" + ch + " and sigma_a_" + ch);
    }
  }
  const DenseGrid* g = find("g");
  // Every grid must share the layout of the first, or be constant (background only).
  const DenseGrid* ref = ss[0];
  for (const DenseGrid* d : {ss[0], ss.back(), sa[0], sa.back(), g}) {
    if (d && d->nx > 0 && ref->nx == 0) ref = d;
  }
  impl->voxel_mm = ref->voxel_mm;
  impl->origin_mm = ref->origin_mm;
  impl->nx = std::max(ref->nx, 1);
  impl->ny = std::max(ref->ny, 1);
  impl->nz = std::max(ref->nz, 1);
  auto check = [&](const DenseGrid* d) {
    if (!d || d->nx == 0) return;
    if (d->nx != ref->nx || d->ny != ref->ny || d->nz != ref->nz ||
        std::abs(d->voxel_mm - ref->voxel_mm) > 1e-9 * ref->voxel_mm ||
        std::abs(d->origin_mm[0] - ref->origin_mm[0]) > 1e-6 ||
        std::abs(d->origin_mm[1] - ref->origin_mm[1]) > 1e-6 ||
        std::abs(d->origin_mm[2] - ref->origin_mm[2]) > 1e-6) {
      throw DataError(o.path + ": grid '" + d->name + "' does not share the layout of '" +
                      ref->name + "'");
    }
  };
  for (int c = 0; c < impl->channels; ++c) {
    check(ss[c]);
    check(sa[c]);
  }
  check(g);
  auto value = [](const DenseGrid* d, size_t i, float fallback) {
    if (!d) return fallback;
    return d->nx == 0 ? d->background : d->values[i];
  };
  const size_t n = static_cast<size_t>(impl->nx) * impl->ny * impl->nz;
  DenseVoxels dense(impl->channels, std::vector<Voxel>(n));
  for (int c = 0; c < impl->channels; ++c) {
    for (size_t i = 0; i < n; ++i) {
      const double s = value(ss[c], i, 0.0f), a = value(sa[c], i, 0.0f);
      const double gv = value(g, i, static_cast<float>(o.medium.g));
      if (!(s >= 0.0) || !(a >= 0.0) || !(gv > -1.0 && gv < 1.0) || !std::isfinite(s + a)) {
        throw DataError(o.path +
                        ": grid values out of range (sigma_s, sigma_a >= 0, g in (-1, 1))");
      }
      dense[c][i] = MakeVoxel(s, a, gv);
    }
  }
  Compress(dense, o.path, impl);
}

}  // namespace

Volume::Volume(std::shared_ptr<const Impl> impl) : impl_(std::move(impl)) {}

Volume Volume::Build(const VolumeOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw ConfigError("volume: " + why);
  auto impl = std::make_shared<Impl>();
  impl->options = options;
  if (options.generator == VolumeGenerator::kFile) {
    BuildFromFile(options, impl.get());
  } else {
    BuildProcedural(options, impl.get());
  }
  return Volume(std::move(impl));
}

std::string Volume::Save(const std::string& dir) const {
  const Impl& m = *impl_;
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  const std::string path = (std::filesystem::path(dir) / "volume.vdb").string();
  const size_t n = static_cast<size_t>(m.nx) * m.ny * m.nz;
  auto make = [&](const std::string& name, auto get) {
    DenseGrid d;
    d.name = name;
    d.voxel_mm = m.voxel_mm;
    d.origin_mm = m.origin_mm;
    // The background is voxel 0's value: a homogeneous volume stores no voxels at all, and the
    // base medium of the generators is mostly inactive.
    d.background = get(m.Offset(0, 0, 0));
    if (!m.homogeneous) {
      d.nx = m.nx;
      d.ny = m.ny;
      d.nz = m.nz;
      d.values.resize(n);
      size_t i = 0;
      for (int z = 0; z < m.nz; ++z)
        for (int y = 0; y < m.ny; ++y)
          for (int x = 0; x < m.nx; ++x) d.values[i++] = get(m.Offset(x, y, z));
    }
    return d;
  };
  const std::vector<std::string> names = channel_names();
  // sigma_s and sigma_a per channel, then g; one dense grid at a time.
  WriteVdbGrids(path, 2 * m.channels + 1, [&](int k) {
    const int c = k / 2;
    if (k == 2 * m.channels) return make("g", [&](size_t i) { return m.At(i, 0).g; });
    if (k % 2 == 0)
      return make("sigma_s_" + names[c],
                  [&](size_t i) { return m.At(i, c).sigma_t * m.At(i, c).albedo; });
    return make("sigma_a_" + names[c],
                [&](size_t i) { return m.At(i, c).sigma_t * (1.0f - m.At(i, c).albedo); });
  });
  return path;
}

int Volume::num_channels() const { return impl_->channels; }
std::vector<std::string> Volume::channel_names() const { return ChannelNames(impl_->channels); }
bool Volume::homogeneous() const { return impl_->homogeneous; }
double Volume::eta() const { return impl_->options.eta; }
double Volume::thickness_mm() const { return impl_->options.thickness_mm; }
double Volume::max_sigma_t_per_mm(int channel) const { return impl_->max_sigma_t[channel]; }
double Volume::min_sigma_tr_per_mm(int channel) const { return impl_->min_sigma_tr[channel]; }
const VolumeOptions& Volume::options() const { return impl_->options; }

Volume::GridBox Volume::grid_box() const {
  const Impl& m = *impl_;
  return {m.origin_mm[0],
          m.origin_mm[1],
          m.origin_mm[2],
          m.origin_mm[0] + m.nx * m.voxel_mm,
          m.origin_mm[1] + m.ny * m.voxel_mm};
}

bool Volume::same_channels(int a, int b) const {
  const int channels = impl_->channels;
  for (size_t p = 0; p < impl_->palette.size(); p += channels) {
    const Voxel& va = impl_->palette[p + a];
    const Voxel& vb = impl_->palette[p + b];
    if (va.sigma_t != vb.sigma_t || va.albedo != vb.albedo || va.g != vb.g) return false;
  }
  return true;
}

VolumeSample Volume::Sample(int channel, double x_mm, double y_mm, double z_mm) const {
  const Voxel& v = impl_->At(impl_->Index(x_mm, y_mm, z_mm), channel);
  return VolumeSample{v.sigma_t, v.albedo, v.g};
}

std::ostream& operator<<(std::ostream& os, const Volume& volume) {
  const Volume::Impl& m = volume.impl();
  os << "Volume{" << VolumeGeneratorName(m.options.generator) << ", " << m.channels << " channels, "
     << m.nx << "x" << m.ny << "x" << m.nz << " voxels of " << m.voxel_mm << " mm"
     << (m.homogeneous ? ", homogeneous" : "") << ", majorant";
  for (double s : m.max_sigma_t) os << " " << s;
  return os << "/mm}";
}

}  // namespace lucent
