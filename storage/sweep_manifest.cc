#include "storage/sweep_manifest.h"

#include "storage/errors.h"
#include "storage/yaml_config.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <glob.h>
#include <set>
#include <stdexcept>
#include <system_error>
#include <tuple>
#include <unistd.h>

namespace lucent {
namespace {

namespace fs = std::filesystem;

constexpr char kPitchInMesh[] = "not used by a mesh sweep (positions are in mm): remove it";

// Shortest text that reads back as the same double.
std::string ShortestDouble(double v) {
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), v);
  return std::string(buffer, result.ptr);
}

// The first problem of the values (not the frames) as {key, what}; {"", ""} when all is well.
std::pair<std::string, std::string> FirstProblem(const SweepManifest& m) {
  if (m.format != kSweepFormat) {
    return {"format", std::string("expected '") + kSweepFormat + "', got '" + m.format + "'"};
  }
  if (m.kind == SweepKind::kPlanar &&
      !(std::isfinite(m.pixel_pitch_mm) && m.pixel_pitch_mm > 0.0)) {
    return {"pixel_pitch_mm",
            "must be a finite number > 0, got " + ShortestDouble(m.pixel_pitch_mm)};
  }
  if (m.kind == SweepKind::kMesh) {
    if (m.pixel_pitch_mm != 0.0) {
      return {"pixel_pitch_mm", kPitchInMesh};
    }
    if (m.mesh.empty()) return {"mesh", "missing required key (the PLY file of a mesh sweep)"};
    if (m.lights.empty())
      return {"lights", "missing required key (the lights CSV of a mesh sweep)"};
  }
  if (m.channels.empty()) return {"channels", "the list is empty, give 1-3 channel names"};
  if (m.channels.size() > 3) {
    return {"channels",
            std::to_string(m.channels.size()) + " channels given, at most 3 are allowed"};
  }
  std::set<std::string> seen;
  for (const std::string& c : m.channels) {
    if (c.empty()) return {"channels", "a channel name is empty"};
    if (!seen.insert(c).second) return {"channels", "channel '" + c + "' is listed twice"};
  }
  if (m.noise_floor && !(std::isfinite(*m.noise_floor) && *m.noise_floor >= 0.0)) {
    return {"noise_floor", "must be a finite number >= 0, got " + ShortestDouble(*m.noise_floor)};
  }
  if (m.saturation && !(std::isfinite(*m.saturation) && *m.saturation > 0.0)) {
    return {"saturation", "must be a finite number > 0, got " + ShortestDouble(*m.saturation)};
  }
  if (m.noise_floor && m.saturation && !(*m.saturation > *m.noise_floor)) {
    return {"saturation",
            "must be above noise_floor (" + ShortestDouble(*m.noise_floor) + "), got " +
                ShortestDouble(*m.saturation)};
  }
  return {"", ""};
}

// The glob's matches that are regular files, sorted by name (byte order, whatever the locale).
std::vector<std::string> Glob(const std::string& sweep_dir, const std::string& pattern) {
  std::string full;
  if (!pattern.empty() && pattern[0] == '/') {
    full = pattern;
  } else {
    // The directory part is taken literally: escape what glob(3) would read as a pattern.
    const std::string dir = sweep_dir.empty() ? std::string(".") : sweep_dir;
    for (char c : dir) {
      if (c == '*' || c == '?' || c == '[' || c == '\\') full.push_back('\\');
      full.push_back(c);
    }
    if (dir.back() != '/') full.push_back('/');
    full.append(pattern);
  }
  glob_t matches{};
  const int rc = glob(full.c_str(), GLOB_NOSORT, nullptr, &matches);
  std::vector<std::string> out;
  if (rc == 0) {
    for (size_t i = 0; i < matches.gl_pathc; ++i) {
      std::error_code ec;
      if (fs::is_regular_file(matches.gl_pathv[i], ec)) out.emplace_back(matches.gl_pathv[i]);
    }
  }
  globfree(&matches);
  std::sort(out.begin(), out.end());
  return out;
}

SweepManifest Parse(const std::string& sweep_dir, const YamlMap& map) {
  SweepManifest m;
  map.Require("format", &m.format);
  if (m.format != kSweepFormat) map.Fail("format", FirstProblem(m).second);
  std::string kind;
  if (map.Get("kind", &kind)) {
    if (kind == "mesh") {
      m.kind = SweepKind::kMesh;
    } else if (kind != "planar") {
      map.Fail("kind", "expected 'planar' or 'mesh', got '" + kind + "'");
    }
  }
  if (m.kind == SweepKind::kPlanar) {
    map.Require("pixel_pitch_mm", &m.pixel_pitch_mm);
  } else {
    if (map.Has("pixel_pitch_mm")) map.Fail("pixel_pitch_mm", kPitchInMesh);
    map.Require("mesh", &m.mesh);
    map.Require("lights", &m.lights);
    for (const auto& [key, entry, path] : {std::tuple{"mesh", &m.mesh, &m.mesh_path},
                                           std::tuple{"lights", &m.lights, &m.lights_path}}) {
      if (entry->empty()) map.Fail(key, "the path is empty");
      *path = (fs::path(sweep_dir) / *entry).string();
      std::error_code ec;
      if (!fs::is_regular_file(*path, ec)) map.Fail(key, "'" + *entry + "' does not exist");
    }
  }
  map.Require("channels", &m.channels);
  double value = 0.0;
  if (map.Get("noise_floor", &value)) m.noise_floor = value;
  if (map.Get("saturation", &value)) m.saturation = value;
  if (map.Has("data_window")) {
    std::vector<double> numbers;
    try {
      map.Get("data_window", &numbers);
    } catch (const ConfigError&) {
      map.Fail("data_window", "expected [x_min, y_min, x_max, y_max], four integers");
    }
    if (numbers.size() != 4)
      map.Fail("data_window",
               "expected [x_min, y_min, x_max, y_max], four integers, got " +
                   std::to_string(numbers.size()) + " numbers");
    std::vector<int> window;
    for (double v : numbers) {
      if (!(std::abs(v) < 1e9) || v != std::floor(v))
        map.Fail("data_window", "expected integers, got " + ShortestDouble(v));
      window.push_back(static_cast<int>(v));
    }
    if (window[2] < window[0] || window[3] < window[1])
      map.Fail("data_window", "x_max and y_max must not lie below x_min and y_min");
    if (static_cast<int64_t>(window[2] - window[0] + 1) * (window[3] - window[1] + 1) > (1 << 28))
      map.Fail("data_window", "the window is larger than 2^28 pixels");
    if (m.kind == SweepKind::kMesh) map.Fail("data_window", "a mesh sweep's frames are N x 1");
    m.data_window = window;
  }
  if (!map.Has("frames")) map.Fail("frames", "missing required key");
  std::vector<std::string> listed;
  bool is_glob = false;
  try {
    is_glob = map.Get("frames", &m.frames_glob);
  } catch (const ConfigError&) {
    try {
      map.Get("frames", &listed);
    } catch (const ConfigError&) {
      map.Fail("frames", "expected a glob or a list of paths");
    }
  }
  map.CheckAllUsed();
  if (const auto [key, what] = FirstProblem(m); !key.empty()) map.Fail(key, what);
  if (is_glob) {
    if (m.frames_glob.empty()) map.Fail("frames", "the glob is empty");
    m.frames = Glob(sweep_dir, m.frames_glob);
    if (m.frames.empty()) map.Fail("frames", "'" + m.frames_glob + "' matches no file");
  } else {
    if (listed.empty()) map.Fail("frames", "the list of frames is empty");
    for (const std::string& entry : listed) {
      const std::string path = (fs::path(sweep_dir) / entry).string();
      std::error_code ec;
      if (!fs::is_regular_file(path, ec)) {
        map.Fail("frames", "listed frame '" + entry + "' does not exist");
      }
      m.frames.push_back(path);
    }
  }
  return m;
}

}  // namespace

const char* ToString(SweepKind kind) { return kind == SweepKind::kMesh ? "mesh" : "planar"; }

std::ostream& operator<<(std::ostream& os, const SweepManifest& m) {
  os << "SweepManifest{" << m.format << ", ";
  if (m.kind == SweepKind::kMesh) {
    os << "mesh " << m.mesh << ", lights " << m.lights;
  } else {
    os << m.pixel_pitch_mm << " mm/px";
  }
  os << ", channels";
  for (const std::string& c : m.channels) os << " " << c;
  os << ", " << m.frames.size() << " frames";
  if (!m.frames_glob.empty()) os << " (" << m.frames_glob << ")";
  if (m.noise_floor) os << ", noise_floor " << *m.noise_floor;
  if (m.saturation) os << ", saturation " << *m.saturation;
  if (m.data_window)
    os << ", data_window [" << (*m.data_window)[0] << ", " << (*m.data_window)[1] << ", "
       << (*m.data_window)[2] << ", " << (*m.data_window)[3] << "]";
  return os << "}";
}

std::string SweepManifestPath(const std::string& sweep_dir) {
  return (fs::path(sweep_dir) / "sweep.yaml").string();
}

SweepManifest LoadSweepManifest(const std::string& sweep_dir) {
  const std::string path = SweepManifestPath(sweep_dir);
  try {
    return Parse(sweep_dir, YamlMap::LoadFile(path));
  } catch (const ConfigError& e) {
    // YamlMap reports configuration errors; in a sweep they are bad data (see the header).
    throw DataError(e.what());
  }
}

void WriteSweepManifest(const std::string& sweep_dir, const SweepManifest& m) {
  const std::string path = SweepManifestPath(sweep_dir);
  if (const auto [key, what] = FirstProblem(m); !key.empty()) {
    throw std::invalid_argument(path + ": key '" + key + "': " + what);
  }
  if (m.frames_glob.empty() && m.frames.empty()) {
    throw std::invalid_argument(path + ": key 'frames': no glob and no frames to write");
  }
  YAML::Emitter out;
  out << YAML::BeginMap;
  out << YAML::Key << "format" << YAML::Value << m.format;
  if (m.kind == SweepKind::kMesh) {
    out << YAML::Key << "kind" << YAML::Value << "mesh";
    out << YAML::Key << "mesh" << YAML::Value << m.mesh;
    out << YAML::Key << "lights" << YAML::Value << m.lights;
  } else {
    out << YAML::Key << "pixel_pitch_mm" << YAML::Value << ShortestDouble(m.pixel_pitch_mm);
  }
  out << YAML::Key << "channels" << YAML::Value << YAML::Flow << YAML::BeginSeq;
  for (const std::string& c : m.channels) out << c;
  out << YAML::EndSeq;
  out << YAML::Key << "frames" << YAML::Value;
  if (!m.frames_glob.empty()) {
    out << m.frames_glob;
  } else {
    out << YAML::BeginSeq;
    for (const std::string& f : m.frames) {
      const fs::path relative = fs::path(f).lexically_relative(sweep_dir);
      out << (relative.empty() ? f : relative.string());
    }
    out << YAML::EndSeq;
  }
  if (m.noise_floor)
    out << YAML::Key << "noise_floor" << YAML::Value << ShortestDouble(*m.noise_floor);
  if (m.saturation)
    out << YAML::Key << "saturation" << YAML::Value << ShortestDouble(*m.saturation);
  if (m.data_window) {
    out << YAML::Key << "data_window" << YAML::Value << YAML::Flow << YAML::BeginSeq;
    for (int v : *m.data_window) out << v;
    out << YAML::EndSeq;
  }
  out << YAML::EndMap;

  const std::string temp = path + ".tmp-" + std::to_string(getpid());
  {
    std::ofstream file(temp, std::ios::trunc);
    file << out.c_str() << "\n";
    file.close();
    if (!file) {
      std::error_code ignored;
      fs::remove(temp, ignored);
      throw DataError(path + ": cannot write");
    }
  }
  std::error_code ec;
  fs::rename(temp, path, ec);
  if (ec) {
    fs::remove(temp, ec);
    throw DataError(path + ": cannot write (" + ec.message() + ")");
  }
}

}  // namespace lucent
