#include "synth/mesh_scene.h"
#include "synth/staged_directory.h"

#include "storage/errors.h"
#include "storage/exr_io.h"
#include "storage/mesh_sweep.h"
#include "storage/ply.h"
#include "storage/sweep_manifest.h"
#include "synth/scene.h"
#include "synth/split_mix.h"
#include "synth/transport.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <system_error>
#include <unistd.h>

namespace lucent {

namespace {

namespace fs = std::filesystem;

// The seeds of one frame: the transport's and the camera noise's.
enum SeedKind : uint64_t { kFrameRender = 1, kFrameCamera, kHeldoutRender, kRelightRender };

uint64_t SeedOf(uint64_t seed, SeedKind kind, uint64_t index) {
  const uint64_t key = SplitMixFinalise(seed ^ (0x3e5b0000ULL + kind));
  return SplitMixFinalise(key + kSplitMixGamma * (index + 1));
}

std::string Padded(int value, int digits) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%0*d", digits, value);
  return buffer;
}



}  // namespace

bool MeshSweepOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (light_stride < 1) return fail("light_stride must be >= 1");
  if (heldout < 0 || heldout > 9999) return fail("heldout must lie in [0, 9999]");
  if (!(relight_distance > 1.0) || !std::isfinite(relight_distance)) {
    return fail("relight_distance must be > 1 (half diagonals of the bounds)");
  }
  return true;
}

std::ostream& operator<<(std::ostream& os, const MeshSweepOptions& o) {
  return os << "MeshSweepOptions{light_stride " << o.light_stride << ", heldout " << o.heldout
            << ", relight_distance " << o.relight_distance << "}";
}

bool MeshSceneOptions::Check(std::string* why) const {
  std::string reason;
  auto fail = [&](const char* section) {
    if (why) *why = std::string(section) + ": " + reason;
    return false;
  };
  if (!geometry.Check(&reason)) return fail("geometry");
  if (!volume.Check(&reason)) return fail("volume");
  if (!(laser_power > 0.0) || !std::isfinite(laser_power)) {
    reason = "power must be > 0";
    return fail("laser");
  }
  if (!transport.Check(&reason)) return fail("transport");
  if (!camera.Check(&reason)) return fail("camera");
  if (!sweep.Check(&reason)) return fail("mesh_sweep");
  return true;
}

std::ostream& operator<<(std::ostream& os, const MeshSceneOptions& s) {
  return os << "MeshSceneOptions{seed " << s.seed << ", " << s.geometry << ", " << s.volume
            << ", laser power " << s.laser_power << ", " << s.transport << ", " << s.camera << ", "
            << s.sweep << "}";
}

bool IsMeshScene(const YamlMap& scene) { return scene.Has("geometry"); }

MeshSceneOptions ParseMeshScene(const YamlMap& scene) {
  MeshSceneOptions s;
  scene.Get("seed", &s.seed);
  YamlMap section;
  scene.Require("geometry", &section);
  s.geometry = ParseLevelSetOptions(section);
  s.volume.medium = NamedMedium("skin1");
  s.volume.voxel_mm = 0.5 * s.geometry.voxel_mm;
  if (scene.Get("volume", &section)) {
    for (const char* key : {"extent_mm", "origin_mm", "thickness_mm"}) {
      if (section.Has(key)) section.Fail(key, "set from the object's bounds in a mesh scene");
    }
    const bool has_medium = section.Has("medium");
    const bool has_voxel = section.Has("voxel_mm");
    VolumeOptions v = ParseVolumeOptions(section);
    if (!has_medium) v.medium = s.volume.medium;
    if (!has_voxel) v.voxel_mm = s.volume.voxel_mm;
    s.volume = v;
  }
  if (scene.Get("laser", &section)) {
    if (section.Get("power", &s.laser_power) &&
        !(s.laser_power > 0.0 && std::isfinite(s.laser_power))) {
      section.Fail("power", "must be > 0");
    }
    section.CheckAllUsed();
  }
  if (scene.Get("transport", &section)) s.transport = ParseMeshTransportOptions(section);
  if (scene.Get("camera", &section)) s.camera = ParseCameraOptions(section);
  if (scene.Get("mesh_sweep", &section)) {
    section.Get("light_stride", &s.sweep.light_stride);
    section.Get("heldout", &s.sweep.heldout);
    section.Get("relight_distance", &s.sweep.relight_distance);
    section.CheckAllUsed();
    std::string why;
    if (!s.sweep.Check(&why)) throw ConfigError(section.where() + ": mesh_sweep: " + why);
  }
  scene.CheckAllUsed();
  std::string why;
  if (!s.Check(&why)) throw ConfigError(scene.where() + ": " + why);
  return s;
}

MeshSceneOptions WithSeed(MeshSceneOptions scene, uint64_t seed) {
  scene.seed = seed;
  scene.volume.seed = seed;
  return scene;
}

std::vector<PointLight> RelightLights(const TriangleMesh& mesh,
                                      const std::vector<Vec3>& normals,
                                      const std::vector<double>& areas,
                                      const MeshRayCaster& caster,
                                      double relight_distance) {
  const std::array<Vec3, 2> bounds = Bounds(mesh);
  const Vec3 centre = 0.5 * (bounds[0] + bounds[1]);
  const double reach = relight_distance * 0.5 * Norm(bounds[1] - bounds[0]);
  std::vector<PointLight> lights;
  for (const Vec3& dir : {Vec3{0, 0, -1}, Vec3{1, 0, 0}}) {
    PointLight light{centre + reach * dir, 1.0};
    double received = 0.0;
    for (double e : PointLightPower(mesh, normals, areas, caster, light)) received += e;
    if (received > 0.0) light.power = 1.0 / received;
    lights.push_back(light);
  }
  return lights;
}

std::vector<int> SpreadVertices(const TriangleMesh& mesh, int count) {
  const int n = mesh.num_vertices();
  std::vector<int> chosen;
  if (n == 0 || count <= 0) return chosen;
  int first = 0;
  for (int i = 1; i < n; ++i) {
    if (mesh.positions[i][0] > mesh.positions[first][0]) first = i;
  }
  std::vector<double> d2(n, HUGE_VAL);
  int next = first;
  while (static_cast<int>(chosen.size()) < std::min(count, n)) {
    chosen.push_back(next);
    int far = -1;
    for (int i = 0; i < n; ++i) {
      const Vec3 e = mesh.positions[i] - mesh.positions[next];
      d2[i] = std::min(d2[i], Dot(e, e));
      if (far < 0 || d2[i] > d2[far]) far = i;
    }
    next = far;
  }
  return chosen;
}

namespace {

// The medium's options placed over the mesh's bounds grown by a voxel; *offset receives the
// volume offset (the slab's z = 0 at the top).
VolumeOptions PlacedVolume(const VolumeOptions& options, const TriangleMesh& mesh, Vec3* offset) {
  const std::array<Vec3, 2> bounds = Bounds(mesh);
  VolumeOptions placed = options;
  const double margin = placed.voxel_mm;
  placed.origin_mm = {bounds[0][0] - margin, bounds[0][1] - margin};
  for (int a = 0; a < 3; ++a) placed.extent_mm[a] = bounds[1][a] - bounds[0][a] + 2 * margin;
  placed.thickness_mm = 0.0;
  *offset = Vec3{0.0, 0.0, bounds[1][2] + margin};
  return placed;
}

}  // namespace

std::unique_ptr<const MeshObject> MeshObject::Build(const MeshSceneOptions& scene) {
  std::string why;
  if (!scene.Check(&why)) throw ConfigError("mesh scene: " + why);
  LevelSet level_set = LevelSet::Build(scene.geometry);
  TriangleMesh mesh = level_set.ExtractMesh(scene.geometry.adaptivity);
  if (!mesh.Check(&why)) throw DataError("geometry: the extracted mesh is invalid: " + why);
  Vec3 offset;
  const VolumeOptions placed = PlacedVolume(scene.volume, mesh, &offset);
  if (!placed.Check(&why)) throw ConfigError("volume: " + why);
  Volume volume = Volume::Build(placed);
  auto object = std::unique_ptr<MeshObject>(
      new MeshObject{std::move(level_set), std::move(mesh), std::move(volume), offset, nullptr});
  object->transport = std::make_unique<MeshTransport>(
      object->level_set, object->mesh, object->volume, object->volume_offset_mm);
  return object;
}

std::ostream& operator<<(std::ostream& os, const MeshSweepSummary& s) {
  return os << "MeshSweepSummary{" << s.vertices << " vertices, " << s.triangles
            << " triangles, mean edge " << s.mean_edge_mm << " mm; " << s.frames << " frames, "
            << s.heldout << " held out, " << s.relights << " relit; " << s.saturated_values
            << " saturated; " << s.events << " events in " << s.transport_cpu_seconds << " CPU s"
            << (s.stopped ? ", stopped" : "") << "}";
}

MeshSweepSummary SynthesizeMeshSweep(const MeshSceneOptions& scene,
                                     const std::string& scene_text,
                                     const std::string& out_dir,
                                     const SweepWriterOptions& writer,
                                     const SweepProgressFn& progress) {
  std::string why;
  if (!scene.Check(&why)) throw ConfigError("mesh scene: " + why);
  if (writer.threads < 0) throw std::invalid_argument("SynthesizeMeshSweep: threads must be >= 0");
  StagedDirectory::CheckTarget(out_dir, writer.overwrite);

  const std::unique_ptr<const MeshObject> object = MeshObject::Build(scene);
  const LevelSet& level_set = object->level_set;
  const TriangleMesh& mesh = object->mesh;
  const Volume& volume = object->volume;
  const MeshTransport& transport = *object->transport;
  const std::vector<double>& areas = transport.areas();
  const std::vector<Vec3>& normals = transport.normals();
  const int n = mesh.num_vertices();
  if (scene.sweep.heldout >= n) {
    throw ConfigError("mesh_sweep: heldout " + std::to_string(scene.sweep.heldout) +
                      " must be fewer than the mesh's " + std::to_string(n) + " vertices");
  }

  // Held-out vertices, then the lights among the others.
  const std::vector<int> heldout = SpreadVertices(mesh, scene.sweep.heldout);
  std::vector<char> is_heldout(n, 0);
  for (int v : heldout) is_heldout[v] = 1;
  std::vector<int> lit;
  for (int v = 0, k = 0; v < n; ++v) {
    if (is_heldout[v]) continue;
    if (k++ % scene.sweep.light_stride == 0) lit.push_back(v);
  }
  const MeshRayCaster caster(mesh);
  const std::vector<PointLight> relights =
      RelightLights(mesh, normals, areas, caster, scene.sweep.relight_distance);

  StagedDirectory staged(out_dir, {"frames", "truth/heldout", "truth/relight"});
  const fs::path& temp = staged.path();

  MeshTransportOptions frame_transport = scene.transport;
  frame_transport.threads = 1;  // frames are the unit of parallelism
  MeshTransportOptions truth_transport = frame_transport;
  truth_transport.paths = scene.transport.truth_paths;
  CameraOptions truth_camera = scene.camera;
  truth_camera.noise_free = true;
  truth_camera.output = ExrPixelType::kFloat;
  CameraOptions relight_camera = truth_camera;
  relight_camera.first_surface = false;  // a point light's specular depends on the viewpoint
  const double f_entry = transport.EntryReflectance();
  auto reflection = [&](int v) {
    // The laser's Fresnel-reflected power spread over the lit vertex's area (exitance units).
    return SpotReflection{
        v + 0.5, 0.5, 0.0, scene.camera.reflection_gain * f_entry * scene.laser_power / areas[v]};
  };

  // Jobs: the truth frames first (the longest), then the sweep frames.
  const int num_relights = static_cast<int>(relights.size());
  const int num_heldout = static_cast<int>(heldout.size());
  const int num_frames = static_cast<int>(lit.size());
  const int total = num_relights + num_heldout + num_frames;
  std::vector<int64_t> saturated(num_frames, 0);
  std::vector<uint64_t> events(num_frames, 0);
  std::vector<double> seconds(num_frames, 0.0);
  std::mutex progress_mutex;
  int done = 0;
  auto stopping = [&] { return writer.stop != nullptr && writer.stop->load(); };
  auto job = [&](int j) {
    if (stopping()) return;
    if (j < num_relights) {
      const std::vector<double> power = PointLightPower(mesh, normals, areas, caster, relights[j]);
      const Frame radiance =
          transport.RenderSources(power, truth_transport, SeedOf(scene.seed, kRelightRender, j));
      const Frame frame = ApplyCamera(radiance, SpotReflection{}, relight_camera, 0);
      WriteExrFrame((temp / "truth" / "relight" / (Padded(j, 4) + ".exr")).string(),
                    frame,
                    ExrPixelType::kFloat);
    } else if (j < num_relights + num_heldout) {
      const int id = j - num_relights;
      const int v = heldout[id];
      const Frame radiance = transport.RenderVertex(
          v, scene.laser_power, truth_transport, SeedOf(scene.seed, kHeldoutRender, id));
      const Frame frame = ApplyCamera(radiance, reflection(v), truth_camera, 0);
      WriteExrFrame((temp / "truth" / "heldout" / (Padded(id, 4) + ".exr")).string(),
                    frame,
                    ExrPixelType::kFloat);
    } else {
      const int f = j - num_relights - num_heldout;
      const int v = lit[f];
      MeshTransportStats stats;
      const Frame radiance = transport.RenderVertex(
          v, scene.laser_power, frame_transport, SeedOf(scene.seed, kFrameRender, f), &stats);
      CameraStats camera_stats;
      const Frame frame = ApplyCamera(radiance,
                                      reflection(v),
                                      scene.camera,
                                      SeedOf(scene.seed, kFrameCamera, f),
                                      &camera_stats);
      saturated[f] = camera_stats.saturated;
      events[f] = stats.scattering_events;
      seconds[f] = stats.cpu_seconds;
      WriteExrFrame(
          (temp / "frames" / (Padded(f, 6) + ".exr")).string(), frame, scene.camera.output);
    }
    if (progress) {
      std::lock_guard<std::mutex> lock(progress_mutex);
      progress(++done, total);
    }
  };
  tbb::task_arena arena(writer.threads > 0 ? writer.threads : tbb::task_arena::automatic);
  arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<int>(0, total, 1), [&](const tbb::blocked_range<int>& r) {
      for (int j = r.begin(); j != r.end(); ++j) job(j);
    });
  });
  MeshSweepSummary summary;
  if (stopping()) {
    summary.stopped = true;
    return summary;  // the guard removes the temporary tree
  }

  WritePly((temp / "mesh.ply").string(), mesh);
  std::vector<MeshLightRow> light_rows;
  for (int f = 0; f < num_frames; ++f) light_rows.push_back({f, lit[f], mesh.positions[lit[f]]});
  WriteMeshLightsCsv((temp / "lights.csv").string(), "frame", light_rows);
  std::vector<MeshLightRow> heldout_rows;
  for (int id = 0; id < num_heldout; ++id) {
    heldout_rows.push_back({id, heldout[id], mesh.positions[heldout[id]]});
  }
  WriteMeshLightsCsv((temp / "truth" / "heldout.csv").string(), "id", heldout_rows);
  std::vector<RelightRow> relight_rows;
  for (int id = 0; id < num_relights; ++id) relight_rows.push_back({id, relights[id]});
  WriteRelightCsv((temp / "truth" / "relight.csv").string(), relight_rows);
  level_set.Save((temp / "truth" / "level_set.vdb").string());
  volume.Save((temp / "truth").string());
  {
    const fs::path path = temp / "truth" / "scene.yaml";
    std::ofstream file(path, std::ios::trunc);
    file << scene_text;
    file.close();
    if (!file) throw DataError(path.string() + ": cannot write");
  }
  SweepManifest manifest;
  manifest.format = kSweepFormat;
  manifest.kind = SweepKind::kMesh;
  manifest.mesh = "mesh.ply";
  manifest.lights = "lights.csv";
  manifest.channels = volume.channel_names();
  manifest.frames_glob = "frames/*.exr";
  const double floor =
      std::max(scene.camera.noise_floor, scene.camera.noise_free ? 0.0 : scene.camera.read_noise);
  if (floor > 0.0) manifest.noise_floor = floor;
  manifest.saturation = scene.camera.saturation;
  WriteSweepManifest(temp.string(), manifest);

  staged.Commit();

  summary.vertices = n;
  summary.triangles = mesh.num_triangles();
  summary.mean_edge_mm = MeanEdgeLength(mesh);
  summary.frames = num_frames;
  summary.heldout = num_heldout;
  summary.relights = num_relights;
  for (int f = 0; f < num_frames; ++f) {
    summary.saturated_values += saturated[f];
    summary.events += events[f];
    summary.transport_cpu_seconds += seconds[f];
  }
  return summary;
}

}  // namespace lucent
