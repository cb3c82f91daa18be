// Mesh scenes (synth/mesh_scene.h): the keys, the sweep directory of docs/mesh.md as the
// storage readers load it, determinism, interruption, and the scene files of configs/scenes/
// with a `geometry:` section.

#include "synth/mesh_scene.h"

#include "storage/errors.h"
#include "storage/exr_io.h"
#include "storage/mesh_sweep.h"
#include "storage/ply.h"
#include "storage/sweep_manifest.h"
#include "synth/transport.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <unistd.h>
#include <vector>

namespace lucent {
namespace {

namespace fs = std::filesystem;

std::string ReadText(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// A small valid mesh scene: a 2.5 mm sphere (~150 vertices), few paths.
constexpr char kSmallScene[] = R"(seed: 5
geometry: {shape: sphere, radius_mm: 2.5, voxel_mm: 0.6}
volume: {generator: homogeneous, medium: skin1}
laser: {power: 2}
transport: {paths: 300, truth_paths: 3000}
camera: {photons_per_unit: 1.0e6, read_noise: 1.0e-5, output: half, reflection_gain: 100}
mesh_sweep: {heldout: 3}
)";

MeshSceneOptions Parse(const std::string& text) {
  return ParseMeshScene(YamlMap::FromString(text, "scene.yaml"));
}

class MeshSceneTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() / ("lucent_mesh_scene_" + std::to_string(getpid()));
    fs::remove_all(root_);
    fs::create_directories(root_);
  }
  void TearDown() override { fs::remove_all(root_); }
  fs::path root_;
};

TEST_F(MeshSceneTest, DefaultsAndDetection) {
  EXPECT_TRUE(IsMeshScene(YamlMap::FromString(kSmallScene, "s")));
  EXPECT_FALSE(IsMeshScene(YamlMap::FromString("volume: {medium: marble}", "s")));
  const MeshSceneOptions s = Parse("geometry: {shape: sphere, voxel_mm: 0.4}");
  // No volume section: skin1 at half the level set's voxel.
  EXPECT_EQ(s.volume.medium.name, "skin1") << s;
  EXPECT_DOUBLE_EQ(s.volume.voxel_mm, 0.2);
  EXPECT_TRUE(s.transport.single_scattering);
  const MeshSceneOptions t = Parse(kSmallScene);
  EXPECT_DOUBLE_EQ(t.laser_power, 2.0);
  EXPECT_EQ(t.transport.paths, 300u);
  EXPECT_EQ(t.sweep.heldout, 3);
  EXPECT_EQ(Parse(std::string(kSmallScene) + "").volume.seed, 1u);  // its own, as planar scenes
  EXPECT_EQ(WithSeed(t, 9).volume.seed, 9u);
  EXPECT_EQ(WithSeed(t, 9).seed, 9u);
}

TEST_F(MeshSceneTest, EveryBadKeyIsAConfigErrorNamingIt) {
  const std::string base = "geometry: {shape: sphere, radius_mm: 3, voxel_mm: 0.5}\n";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"geometry: {shape: cube}\n", "'geometry.shape'"},
      {"geometry: {shape: sphere, radius_mm: -2}\n", "'geometry.radius_mm'"},
      {"geometry: {shape: sphere, length_mm: 30}\n", "'geometry.length_mm'"},
      {base + "volume: {extent_mm: [1, 1, 1]}\n", "'volume.extent_mm'"},
      {base + "volume: {thickness_mm: 2}\n", "'volume.thickness_mm'"},
      {base + "volume: {medium: jelly}\n", "jelly"},
      {base + "laser: {incidence_deg: 10}\n", "'laser.incidence_deg'"},
      {base + "laser: {power: 0}\n", "'laser.power'"},
      {base + "transport: {estimator: exit}\n", "'transport.estimator'"},
      {base + "transport: {paths: 0}\n", "'transport.paths'"},
      {base + "transport: {single_scattering: maybe}\n", "'transport.single_scattering'"},
      {base + "camera: {output: jpeg}\n", "'camera.output'"},
      {base + "mesh_sweep: {light_stride: 0}\n", "light_stride"},
      {base + "mesh_sweep: {relight_distance: 0.5}\n", "relight_distance"},
      {base + "mesh_sweep: {lights: 4}\n", "'mesh_sweep.lights'"},
      {base + "sweep: {width_px: 4}\n", "'sweep'"},
      {base + "truth: {diffuse: true}\n", "'truth'"},
  };
  for (const auto& [text, key] : cases) {
    try {
      Parse(text);
      ADD_FAILURE() << "no error for:\n" << text;
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("scene.yaml"), std::string::npos) << e.what();
    }
  }
}

TEST_F(MeshSceneTest, SpreadVerticesAreFarApart) {
  const TriangleMesh mesh = LevelSet::Build(Parse(kSmallScene).geometry).ExtractMesh(0.0);
  const std::vector<int> spread = SpreadVertices(mesh, 6);
  ASSERT_EQ(spread.size(), 6u);
  // Six points spread over a sphere of radius 2.5 mm (an octahedron at best, 3.5 mm apart): all
  // more than a radius apart.
  for (size_t i = 0; i < spread.size(); ++i) {
    for (size_t j = i + 1; j < spread.size(); ++j) {
      EXPECT_GT(Norm(mesh.positions[spread[i]] - mesh.positions[spread[j]]), 2.5);
    }
  }
  EXPECT_EQ(SpreadVertices(mesh, 6), spread);
}

TEST_F(MeshSceneTest, WritesTheDocumentedLayout) {
  const MeshSceneOptions scene = Parse(kSmallScene);
  SweepWriterOptions writer;
  writer.threads = 2;
  const fs::path out = root_ / "sweep";
  const MeshSweepSummary summary = SynthesizeMeshSweep(scene, kSmallScene, out.string(), writer);
  ASSERT_FALSE(summary.stopped);
  const int n = summary.vertices;
  EXPECT_GT(n, 100) << summary;
  EXPECT_EQ(summary.frames, n - 3) << summary;
  EXPECT_EQ(summary.heldout, 3);
  EXPECT_EQ(summary.relights, 2);

  const SweepManifest manifest = LoadSweepManifest(out.string());
  EXPECT_EQ(manifest.kind, SweepKind::kMesh) << manifest;
  EXPECT_EQ(manifest.mesh, "mesh.ply");
  EXPECT_EQ(manifest.lights, "lights.csv");
  EXPECT_EQ(manifest.channels, (std::vector<std::string>{"R", "G", "B"}));
  ASSERT_EQ(static_cast<int>(manifest.frames.size()), summary.frames);
  ASSERT_TRUE(manifest.saturation.has_value());
  const PlyMesh ply = ReadPly(manifest.mesh_path);
  ASSERT_EQ(ply.mesh.num_vertices(), n);
  const std::vector<double> areas = VertexAreas(ply.mesh);

  const std::vector<MeshLightRow> lights = ReadMeshLightsCsv(manifest.lights_path, "frame", n);
  const std::vector<MeshLightRow> heldout =
      ReadMeshLightsCsv((out / "truth" / "heldout.csv").string(), "id", n);
  ASSERT_EQ(static_cast<int>(lights.size()), summary.frames);
  ASSERT_EQ(heldout.size(), 3u);
  std::set<int> lit, held;
  for (const MeshLightRow& h : heldout) held.insert(h.vertex);
  for (size_t f = 0; f < lights.size(); ++f) {
    EXPECT_EQ(lights[f].frame, static_cast<int>(f));
    EXPECT_EQ(held.count(lights[f].vertex), 0u) << "a held-out vertex is lit";
    lit.insert(lights[f].vertex);
    // The position is the vertex's (float PLY positions).
    EXPECT_LT(Norm(lights[f].position_mm - ply.mesh.positions[lights[f].vertex]), 1e-4);
  }
  EXPECT_EQ(static_cast<int>(lit.size()), summary.frames) << "a vertex lit twice";
  for (size_t f = 0; f < manifest.frames.size(); f += 17) {
    const Frame frame = ReadExrFrame(manifest.frames[f], manifest.channels);
    ASSERT_EQ(frame.width, n);
    ASSERT_EQ(frame.height, 1);
    // The lit vertex holds the near field and the first-surface reflection: the brightest.
    const int v = lights[f].vertex;
    for (int i = 0; i < n; ++i) ASSERT_LE(frame.at(i, 0, 1), frame.at(v, 0, 1)) << f << " " << i;
  }
  for (int id = 0; id < 3; ++id) {
    const Frame frame =
        ReadExrFrame((out / "truth" / "heldout" / ("000" + std::to_string(id) + ".exr")).string(),
                     manifest.channels);
    EXPECT_EQ(frame.width, n);
    // The lit vertex holds the first-surface reflection, F(1) x power x reflection_gain / A_v
    // (~50 here), plus the subsurface light of the near field (a few % of it).
    const int v = heldout[id].vertex;
    const double reflection = FresnelDielectric(1.0, 1.3) * 2.0 * 100.0 / areas[v];
    for (int c = 0; c < 3; ++c) {
      EXPECT_GT(frame.at(v, 0, c), reflection) << id;
      EXPECT_LT(frame.at(v, 0, c), 1.2 * reflection) << id;
    }
  }

  // Relight: one light behind (-z, beyond the object), one beside (+x); each puts one laser
  // power on the object in total.
  const std::vector<RelightRow> relight = ReadRelightCsv((out / "truth" / "relight.csv").string());
  ASSERT_EQ(relight.size(), 2u);
  const std::array<Vec3, 2> bounds = Bounds(ply.mesh);
  EXPECT_LT(relight[0].light.position_mm[2], bounds[0][2]);
  EXPECT_GT(relight[1].light.position_mm[0], bounds[1][0]);
  const MeshRayCaster caster(ply.mesh);
  const std::vector<Vec3> normals = VertexNormals(ply.mesh);
  for (const RelightRow& r : relight) {
    double received = 0.0;
    for (double e : PointLightPower(ply.mesh, normals, areas, caster, r.light)) received += e;
    // PLY positions are floats: the power is 1 to their rounding.
    EXPECT_NEAR(received, 1.0, 1e-4) << r;
  }
  const Frame behind =
      ReadExrFrame((out / "truth" / "relight" / "0000.exr").string(), manifest.channels);
  ASSERT_EQ(behind.width, n);
  // Behind the object, the light reaches the camera side (+z, facing away from it) only through
  // the material: lit there, but dimmer than on the lit side.
  double front = 0.0, back = 0.0, front_area = 0.0, back_area = 0.0;
  for (int i = 0; i < n; ++i) {
    const double z = ply.mesh.positions[i][2];
    if (z > 1.5) {
      front += behind.at(i, 0, 0) * areas[i];
      front_area += areas[i];
    } else if (z < -1.5) {
      back += behind.at(i, 0, 0) * areas[i];
      back_area += areas[i];
    }
  }
  EXPECT_GT(front, 0.0);
  EXPECT_LT(front / front_area, back / back_area);

  EXPECT_TRUE(fs::exists(out / "truth" / "level_set.vdb"));
  EXPECT_TRUE(fs::exists(out / "truth" / "volume.vdb"));
  EXPECT_EQ(ReadText(out / "truth" / "scene.yaml"), kSmallScene);
  // Nothing else is left beside the sweep.
  int siblings = 0;
  for (const auto& entry : fs::directory_iterator(root_)) siblings += entry.path() != out;
  EXPECT_EQ(siblings, 0);
}

TEST_F(MeshSceneTest, TheSameFilesForAnyThreadCount) {
  MeshSceneOptions scene = Parse(kSmallScene);
  scene.transport.paths = 100;
  scene.transport.truth_paths = 500;
  SweepWriterOptions writer;
  writer.threads = 1;
  SynthesizeMeshSweep(scene, kSmallScene, (root_ / "a").string(), writer);
  writer.threads = 2;
  SynthesizeMeshSweep(scene, kSmallScene, (root_ / "b").string(), writer);
  for (const char* file : {"frames/000000.exr",
                           "frames/000042.exr",
                           "truth/heldout/0001.exr",
                           "truth/relight/0001.exr",
                           "lights.csv",
                           "mesh.ply"}) {
    EXPECT_EQ(ReadText(root_ / "a" / file), ReadText(root_ / "b" / file)) << file;
  }
}

TEST_F(MeshSceneTest, StoppedOrRefusedLeavesNothing) {
  MeshSceneOptions scene = Parse(kSmallScene);
  std::atomic<bool> stop{true};
  SweepWriterOptions writer;
  writer.stop = &stop;
  const MeshSweepSummary summary =
      SynthesizeMeshSweep(scene, kSmallScene, (root_ / "stopped").string(), writer);
  EXPECT_TRUE(summary.stopped);
  EXPECT_TRUE(fs::is_empty(root_));

  fs::create_directories(root_ / "full");
  std::ofstream(root_ / "full" / "x") << "x";
  writer.stop = nullptr;
  EXPECT_THROW(SynthesizeMeshSweep(scene, kSmallScene, (root_ / "full").string(), writer),
               ConfigError);
  EXPECT_EQ(ReadText(root_ / "full" / "x"), "x");
}

std::vector<fs::path> MeshSceneFiles() {
  const char* root = std::getenv("LUCENT_SOURCE_DIR");
  if (root == nullptr) return {};
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(fs::path(root) / "configs" / "scenes")) {
    if (entry.is_regular_file() && entry.path().extension() == ".yaml" &&
        IsMeshScene(YamlMap::LoadFile(entry.path().string()))) {
      files.push_back(entry.path());
    }
  }
  std::sort(files.begin(), files.end());
  return files;
}

TEST_F(MeshSceneTest, TheSceneFilesLoadAndABadKeyFails) {
  const std::vector<fs::path> files = MeshSceneFiles();
  std::vector<std::string> names;
  for (const fs::path& p : files) names.push_back(p.stem().string());
  EXPECT_NE(std::find(names.begin(), names.end(), "mesh_test"), names.end());
  EXPECT_NE(std::find(names.begin(), names.end(), "pig"), names.end());
  for (const fs::path& path : files) {
    SCOPED_TRACE(path.string());
    const MeshSceneOptions scene = ParseMeshScene(YamlMap::LoadFile(path.string()));
    std::string why;
    EXPECT_TRUE(scene.Check(&why)) << why;
    const fs::path bad = root_ / path.filename();
    std::ofstream(bad) << ReadText(path) << "\nbogus_section: {pathz: 5}\n";
    try {
      ParseMeshScene(YamlMap::LoadFile(bad.string()));
      ADD_FAILURE() << "a scene with an unknown key loaded";
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find("bogus_section"), std::string::npos) << e.what();
    }
  }
}

// The pig, shrunken to a few paths: its level set, mesh and veins build and write a sweep.
TEST_F(MeshSceneTest, ThePigSynthesizes) {
  const char* root = std::getenv("LUCENT_SOURCE_DIR");
  ASSERT_NE(root, nullptr) << "lucent_add_test sets LUCENT_SOURCE_DIR";
  const fs::path path = fs::path(root) / "configs" / "scenes" / "pig.yaml";
  MeshSceneOptions scene = ParseMeshScene(YamlMap::LoadFile(path.string()));
  scene.transport.paths = 4;
  scene.transport.truth_paths = 200;
  scene.sweep.light_stride = 50;
  SweepWriterOptions writer;
  writer.threads = 2;
  const MeshSweepSummary summary =
      SynthesizeMeshSweep(scene, ReadText(path), (root_ / "pig").string(), writer);
  // The brief's size: a few hundred to ~2000 vertices.
  EXPECT_GT(summary.vertices, 500) << summary;
  EXPECT_LT(summary.vertices, 2000) << summary;
  const SweepManifest manifest = LoadSweepManifest((root_ / "pig").string());
  EXPECT_EQ(static_cast<int>(manifest.frames.size()), summary.frames);
}

// configs/scenes/mesh_test.yaml with a tenth of its paths (tests/mesh_pipeline runs it in full,
// synth -> fit -> render -> report): every vertex but the held-out ones gets a frame.
TEST_F(MeshSceneTest, TheTestSceneSynthesizes) {
  const char* root = std::getenv("LUCENT_SOURCE_DIR");
  ASSERT_NE(root, nullptr) << "lucent_add_test sets LUCENT_SOURCE_DIR";
  const fs::path path = fs::path(root) / "configs" / "scenes" / "mesh_test.yaml";
  MeshSceneOptions scene = ParseMeshScene(YamlMap::LoadFile(path.string()));
  scene.transport.paths /= 10;
  scene.transport.truth_paths /= 10;
  SweepWriterOptions writer;
  const MeshSweepSummary summary =
      SynthesizeMeshSweep(scene, ReadText(path), (root_ / "mesh_test").string(), writer);
  // "A sphere of a few hundred vertices" (issue 7's CI scene).
  EXPECT_GT(summary.vertices, 200) << summary;
  EXPECT_LT(summary.vertices, 800) << summary;
  EXPECT_EQ(summary.frames, summary.vertices - 4);
  const SweepManifest manifest = LoadSweepManifest((root_ / "mesh_test").string());
  EXPECT_EQ(static_cast<int>(manifest.frames.size()), summary.frames);
  std::printf("mesh_test: %s\n", (std::ostringstream() << summary).str().c_str());
}

}  // namespace
}  // namespace lucent
