// Every planar scene file in configs/scenes/ (found through LUCENT_SOURCE_DIR, which
// lucent_add_test sets) parses, and a shrunken copy of it (6 x 6 px, 2 held-out spots, a few
// hundred paths) simulates into a valid sweep directory: the manifest loads, every frame and
// held-out frame reads back with the field's size and channels, and truth/spots.csv has one row per
// spot frame. A scene file with a bad key fails the test (LoadScene throws a ConfigError naming
// it).

#include "storage/errors.h"
#include "storage/exr_io.h"
#include "storage/sweep_manifest.h"
#include "synth/analytic_scene.h"
#include "synth/mesh_scene.h"
#include "synth/scene.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <unistd.h>
#include <vector>

namespace lucent {
namespace {

namespace fs = std::filesystem;

// Shrunken size of every scene.
constexpr int kFieldPx = 6;
constexpr int kHeldout = 2;
constexpr uint64_t kPaths = 200;
constexpr int kMaxBounces = 200;

// The planar scene files (a file with a `geometry:` section is a mesh scene, which
// mesh_scene_test covers; one of `kind: analytic`, analytic_scene_test).
std::vector<fs::path> SceneFiles() {
  const char* root = std::getenv("LUCENT_SOURCE_DIR");
  if (root == nullptr) return {};
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(fs::path(root) / "configs" / "scenes")) {
    if (entry.is_regular_file() && entry.path().extension() == ".yaml" &&
        !IsMeshScene(YamlMap::LoadFile(entry.path().string())) &&
        !IsAnalyticScene(YamlMap::LoadFile(entry.path().string()))) {
      files.push_back(entry.path());
    }
  }
  std::sort(files.begin(), files.end());
  return files;
}

std::string ReadText(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

int CountDataRows(const fs::path& csv) {
  std::ifstream in(csv);
  std::string line;
  int rows = -1;  // the header
  while (std::getline(in, line)) {
    if (!line.empty()) ++rows;
  }
  return rows;
}

class SceneConfigs : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() / ("lucent_scene_configs_" + std::to_string(getpid()));
    fs::remove_all(root_);
    fs::create_directories(root_);
  }
  void TearDown() override { fs::remove_all(root_); }
  fs::path root_;
};

TEST_F(SceneConfigs, TheDirectoryHasOneSceneForEveryGenerator) {
  ASSERT_NE(std::getenv("LUCENT_SOURCE_DIR"), nullptr) << "lucent_add_test sets LUCENT_SOURCE_DIR";
  std::vector<std::string> names;
  for (const fs::path& p : SceneFiles()) names.push_back(p.stem().string());
  for (const char* name : {"default", "homogeneous", "veins", "layered", "inclusions", "file"}) {
    EXPECT_NE(std::find(names.begin(), names.end(), name), names.end()) << name << ".yaml";
  }
}

TEST_F(SceneConfigs, EverySceneSimulatesIntoAValidSweep) {
  const std::vector<fs::path> files = SceneFiles();
  ASSERT_FALSE(files.empty());
  for (const fs::path& path : files) {
    SCOPED_TRACE(path.string());
    SceneOptions scene;
    try {
      scene = LoadScene(path.string());
    } catch (const ConfigError& e) {
      ADD_FAILURE() << "does not load: " << e.what();
      continue;
    }
    // The generator named by the file name is the one it uses (default.yaml: any).
    if (path.stem() != "default") {
      EXPECT_EQ(VolumeGeneratorName(scene.volume.generator), path.stem().string()) << scene.volume;
    }
    scene.sweep.width_px = kFieldPx;
    scene.sweep.height_px = kFieldPx;
    scene.sweep.margin_px = 0;
    scene.sweep.step_px = 1;
    scene.sweep.heldout = kHeldout;
    scene.transport.paths = kPaths;
    scene.truth.paths = kPaths;
    // Long walks (marble absorbs little) only cost time here: the sweep's format is under test.
    scene.transport.max_bounces = kMaxBounces;
    std::string why;
    ASSERT_TRUE(scene.Check(&why)) << why;
    SweepWriterOptions writer;
    writer.threads = 2;
    const fs::path out = root_ / path.stem();
    const SweepWriteSummary summary = SynthesizeSweep(scene, ReadText(path), out.string(), writer);
    EXPECT_GE(summary.spot_frames, 1) << summary;
    EXPECT_EQ(summary.heldout, kHeldout) << summary;

    const SweepManifest manifest = LoadSweepManifest(out.string());
    EXPECT_EQ(static_cast<int>(manifest.frames.size()), summary.frames) << manifest;
    for (const std::string& frame_path : manifest.frames) {
      const Frame f = ReadExrFrame(frame_path, manifest.channels);
      EXPECT_EQ(f.width, kFieldPx) << frame_path;
      EXPECT_EQ(f.height, kFieldPx) << frame_path;
      EXPECT_EQ(f.pixels.size(), static_cast<size_t>(kFieldPx * kFieldPx) * f.channels.size());
    }
    EXPECT_EQ(CountDataRows(out / "truth" / "spots.csv"), summary.spot_frames);
    EXPECT_EQ(CountDataRows(out / "truth" / "heldout.csv"), kHeldout);
    int heldout_frames = 0;
    for (const auto& entry : fs::directory_iterator(out / "truth" / "heldout")) {
      const Frame f = ReadExrFrame(entry.path().string(), manifest.channels);
      EXPECT_EQ(f.width, kFieldPx);
      EXPECT_EQ(f.height, kFieldPx);
      ++heldout_frames;
    }
    EXPECT_EQ(heldout_frames, kHeldout);
    EXPECT_TRUE(fs::exists(out / "truth" / "volume.vdb"));
    EXPECT_EQ(ReadText(out / "truth" / "scene.yaml"), ReadText(path));
    // The truth images the scene asks for (synth/truth.h; default.yaml: the diffuse one).
    EXPECT_EQ(fs::exists(out / "truth" / "diffuse.exr"), scene.truth.diffuse) << path;
    if (path.stem() == "default") {
      EXPECT_TRUE(scene.truth.diffuse);
    }
    if (scene.truth.diffuse) {
      const Frame f = ReadExrFrame((out / "truth" / "diffuse.exr").string(), manifest.channels);
      EXPECT_EQ(f.width, kFieldPx);
      EXPECT_EQ(f.height, kFieldPx);
    }
  }
}

// The check above relies on LoadScene refusing a bad key: a copy of each scene with one unknown
// key in its transport section must not load.
TEST_F(SceneConfigs, ABadKeyInASceneFileFails) {
  for (const fs::path& path : SceneFiles()) {
    SCOPED_TRACE(path.string());
    std::string text = ReadText(path);
    // Relative paths (file.yaml's .vdb) resolve against the original's folder in the copy.
    const std::string key = "path: ";
    const size_t at = text.find(key);
    if (at != std::string::npos && text.compare(at + key.size(), 1, "/") != 0) {
      text.insert(at + key.size(), path.parent_path().string() + "/");
    }
    text += "\nbogus_section: {pathz: 5}\n";
    const fs::path bad = root_ / path.filename();
    {
      std::ofstream out(bad);
      out << text;
    }
    try {
      LoadScene(bad.string());
      ADD_FAILURE() << "a scene with an unknown key loaded";
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find("bogus_section"), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace lucent
