#include "storage/sweep_manifest.h"

#include "storage/errors.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <unistd.h>

namespace lucent {
namespace {

namespace fs = std::filesystem;

class SweepManifestTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = (fs::temp_directory_path() /
            ("lucent_manifest_" + std::to_string(getpid()) + "_" +
             ::testing::UnitTest::GetInstance()->current_test_info()->name()))
               .string();
    fs::remove_all(dir_);
    fs::create_directories(fs::path(dir_) / "frames");
    // Created out of order: the glob must sort them.
    for (const char* name : {"000002.exr", "000000.exr", "000001.exr", "notes.txt"}) {
      std::ofstream(fs::path(dir_) / "frames" / name) << "x";
    }
  }
  void TearDown() override { fs::remove_all(dir_); }

  void WriteYaml(const std::string& text) const {
    std::ofstream(fs::path(dir_) / "sweep.yaml") << text;
  }
  std::string Frame(const std::string& name) const {
    return (fs::path(dir_) / "frames" / name).string();
  }
  // The message of the DataError that loading throws ("no DataError" when none).
  std::string ErrorOf(const std::string& yaml) const {
    WriteYaml(yaml);
    try {
      LoadSweepManifest(dir_);
    } catch (const DataError& e) {
      return e.what();
    }
    return "no DataError";
  }
  std::string Where() const { return dir_ + "/sweep.yaml: "; }

  std::string dir_;
};

constexpr char kGood[] =
    "format: lucent-sweep/1\n"
    "pixel_pitch_mm: 0.1\n"
    "channels: [R, G, B]\n"
    "frames: frames/*.exr\n";

TEST_F(SweepManifestTest, ReadsAGlobSortedByName) {
  WriteYaml(std::string(kGood) + "noise_floor: 0.002\nsaturation: 60000\n");
  const SweepManifest m = LoadSweepManifest(dir_);
  EXPECT_EQ(m.format, "lucent-sweep/1");
  EXPECT_EQ(m.pixel_pitch_mm, 0.1);
  EXPECT_EQ(m.channels, (std::vector<std::string>{"R", "G", "B"}));
  EXPECT_EQ(m.frames_glob, "frames/*.exr");
  EXPECT_EQ(
      m.frames,
      (std::vector<std::string>{Frame("000000.exr"), Frame("000001.exr"), Frame("000002.exr")}))
      << m;
  ASSERT_TRUE(m.noise_floor.has_value());
  EXPECT_EQ(*m.noise_floor, 0.002);
  ASSERT_TRUE(m.saturation.has_value());
  EXPECT_EQ(*m.saturation, 60000.0);
}

TEST_F(SweepManifestTest, ReadsAnExplicitListInItsOrder) {
  WriteYaml(
      "format: lucent-sweep/1\npixel_pitch_mm: 0.25\nchannels: [Y]\n"
      "frames: [frames/000002.exr, frames/000000.exr]\n");
  const SweepManifest m = LoadSweepManifest(dir_);
  EXPECT_TRUE(m.frames_glob.empty());
  EXPECT_EQ(m.channels, (std::vector<std::string>{"Y"}));
  EXPECT_EQ(m.frames, (std::vector<std::string>{Frame("000002.exr"), Frame("000000.exr")}));
  EXPECT_FALSE(m.noise_floor.has_value());
  EXPECT_FALSE(m.saturation.has_value());
}

TEST_F(SweepManifestTest, WriteThenLoadGivesTheSameManifest) {
  SweepManifest m;
  m.pixel_pitch_mm = 0.1;  // not exact in binary: must still come back bit for bit
  m.channels = {"R", "G"};
  m.frames_glob = "frames/*.exr";
  m.noise_floor = 1.0 / 3.0;
  m.saturation = 65504.0;
  WriteSweepManifest(dir_, m);
  SweepManifest back = LoadSweepManifest(dir_);
  EXPECT_EQ(back.pixel_pitch_mm, m.pixel_pitch_mm);
  EXPECT_EQ(back.channels, m.channels);
  EXPECT_EQ(back.frames_glob, m.frames_glob);
  EXPECT_EQ(back.frames.size(), 3u);
  EXPECT_EQ(back.noise_floor, m.noise_floor);
  EXPECT_EQ(back.saturation, m.saturation);
  // An explicit list is written relative to the sweep directory and keeps its order.
  m.frames_glob.clear();
  m.frames = {Frame("000001.exr"), Frame("000000.exr")};
  m.noise_floor.reset();
  WriteSweepManifest(dir_, m);
  back = LoadSweepManifest(dir_);
  EXPECT_EQ(back.frames, m.frames) << back;
  EXPECT_FALSE(back.noise_floor.has_value());
  std::ifstream in(fs::path(dir_) / "sweep.yaml");
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("frames/000001.exr"), std::string::npos) << text;
  EXPECT_EQ(text.find(dir_), std::string::npos) << text;
}

TEST_F(SweepManifestTest, WriteRefusesAManifestThatWouldNotLoad) {
  SweepManifest m;
  m.pixel_pitch_mm = 0.1;
  m.frames_glob = "frames/*.exr";
  EXPECT_THROW(WriteSweepManifest(dir_, m), std::invalid_argument);  // no channels
  EXPECT_FALSE(fs::exists(fs::path(dir_) / "sweep.yaml"));
}

TEST_F(SweepManifestTest, MissingFile) {
  EXPECT_EQ(ErrorOf(kGood), "no DataError");
  fs::remove(fs::path(dir_) / "sweep.yaml");
  try {
    LoadSweepManifest(dir_);
    FAIL() << "no error";
  } catch (const DataError& e) {
    EXPECT_EQ(std::string(e.what()), Where() + "cannot be read");
  }
}

TEST_F(SweepManifestTest, WrongFormat) {
  EXPECT_EQ(ErrorOf("format: lucent-sweep/2\npixel_pitch_mm: 0.1\nchannels: [R]\nframes: f\n"),
            Where() + "key 'format': expected 'lucent-sweep/1', got 'lucent-sweep/2'");
}

TEST_F(SweepManifestTest, MissingKeys) {
  EXPECT_EQ(ErrorOf("format: lucent-sweep/1\nchannels: [R]\nframes: frames/*.exr\n"),
            Where() + "key 'pixel_pitch_mm': missing required key");
  EXPECT_EQ(ErrorOf("format: lucent-sweep/1\npixel_pitch_mm: 0.1\nchannels: [R]\n"),
            Where() + "key 'frames': missing required key");
  EXPECT_EQ(ErrorOf("pixel_pitch_mm: 0.1\nchannels: [R]\nframes: frames/*.exr\n"),
            Where() + "key 'format': missing required key");
}

TEST_F(SweepManifestTest, UnknownKeys) {
  EXPECT_EQ(ErrorOf(std::string(kGood) + "noise_flor: 0.1\n"),
            Where() + "key 'noise_flor': unknown key");
}

TEST_F(SweepManifestTest, BadTypes) {
  EXPECT_EQ(ErrorOf("format: lucent-sweep/1\npixel_pitch_mm: small\nchannels: [R]\n"
                    "frames: frames/*.exr\n"),
            Where() + "key 'pixel_pitch_mm': expected a number, got 'small'");
  EXPECT_EQ(ErrorOf("format: lucent-sweep/1\npixel_pitch_mm: 0.1\nchannels: R\n"
                    "frames: frames/*.exr\n"),
            Where() + "key 'channels': expected a list, got 'R'");
  EXPECT_EQ(ErrorOf("format: lucent-sweep/1\npixel_pitch_mm: 0.1\nchannels: [R]\n"
                    "frames: {a: 1}\n"),
            Where() + "key 'frames': expected a glob or a list of paths");
  EXPECT_EQ(ErrorOf(std::string(kGood) + "saturation: [1]\n"),
            Where() + "key 'saturation': expected a number, got 'a list'");
}

TEST_F(SweepManifestTest, BadChannelLists) {
  const std::string head = "format: lucent-sweep/1\npixel_pitch_mm: 0.1\nframes: frames/*.exr\n";
  EXPECT_EQ(ErrorOf(head + "channels: []\n"),
            Where() + "key 'channels': the list is empty, give 1-3 channel names");
  EXPECT_EQ(ErrorOf(head + "channels: [R, G, B, A]\n"),
            Where() + "key 'channels': 4 channels given, at most 3 are allowed");
  EXPECT_EQ(ErrorOf(head + "channels: [R, G, R]\n"),
            Where() + "key 'channels': channel 'R' is listed twice");
}

TEST_F(SweepManifestTest, FramesThatDoNotExist) {
  const std::string head = "format: lucent-sweep/1\npixel_pitch_mm: 0.1\nchannels: [R]\n";
  EXPECT_EQ(ErrorOf(head + "frames: frames/*.tif\n"),
            Where() + "key 'frames': 'frames/*.tif' matches no file");
  EXPECT_EQ(ErrorOf(head + "frames: [frames/000000.exr, frames/000009.exr]\n"),
            Where() + "key 'frames': listed frame 'frames/000009.exr' does not exist");
  EXPECT_EQ(ErrorOf(head + "frames: []\n"), Where() + "key 'frames': the list of frames is empty");
  // A folder matching the glob is not a frame.
  EXPECT_EQ(ErrorOf(head + "frames: fram*\n"), Where() + "key 'frames': 'fram*' matches no file");
}

TEST_F(SweepManifestTest, OutOfRangeValues) {
  const std::string tail = "channels: [R]\nframes: frames/*.exr\n";
  EXPECT_EQ(ErrorOf("format: lucent-sweep/1\npixel_pitch_mm: -0.1\n" + tail),
            Where() + "key 'pixel_pitch_mm': must be a finite number > 0, got -0.1");
  EXPECT_EQ(ErrorOf("format: lucent-sweep/1\npixel_pitch_mm: 0\n" + tail),
            Where() + "key 'pixel_pitch_mm': must be a finite number > 0, got 0");
  EXPECT_EQ(ErrorOf(std::string(kGood) + "noise_floor: -1\n"),
            Where() + "key 'noise_floor': must be a finite number >= 0, got -1");
  EXPECT_EQ(ErrorOf(std::string(kGood) + "noise_floor: 5\nsaturation: 2\n"),
            Where() + "key 'saturation': must be above noise_floor (5), got 2");
}

constexpr char kGoodMesh[] =
    "format: lucent-sweep/1\n"
    "kind: mesh\n"
    "mesh: mesh.ply\n"
    "lights: lights.csv\n"
    "channels: [R, G, B]\n"
    "frames: frames/*.exr\n";

TEST_F(SweepManifestTest, MeshSweepsNameTheirMeshAndLights) {
  std::ofstream(fs::path(dir_) / "mesh.ply") << "x";
  std::ofstream(fs::path(dir_) / "lights.csv") << "x";
  WriteYaml(kGoodMesh);
  const SweepManifest m = LoadSweepManifest(dir_);
  EXPECT_EQ(m.kind, SweepKind::kMesh);
  EXPECT_EQ(m.mesh_path, (fs::path(dir_) / "mesh.ply").string());
  EXPECT_EQ(m.lights_path, (fs::path(dir_) / "lights.csv").string());
  EXPECT_EQ(m.pixel_pitch_mm, 0.0);
  EXPECT_EQ(m.frames.size(), 3u);
  // It writes back as it reads.
  fs::remove(fs::path(dir_) / "sweep.yaml");
  WriteSweepManifest(dir_, m);
  const SweepManifest again = LoadSweepManifest(dir_);
  EXPECT_EQ(again.kind, SweepKind::kMesh);
  EXPECT_EQ(again.mesh, "mesh.ply");
  EXPECT_EQ(again.lights, "lights.csv");
  // A planar manifest stays planar.
  WriteYaml(kGood);
  EXPECT_EQ(LoadSweepManifest(dir_).kind, SweepKind::kPlanar);
}

TEST_F(SweepManifestTest, BadMeshManifestsNameTheKey) {
  std::ofstream(fs::path(dir_) / "mesh.ply") << "x";
  EXPECT_EQ(ErrorOf(kGoodMesh), Where() + "key 'lights': 'lights.csv' does not exist");
  std::ofstream(fs::path(dir_) / "lights.csv") << "x";
  EXPECT_EQ(ErrorOf(kGoodMesh), "no DataError");
  EXPECT_EQ(ErrorOf(std::string(kGoodMesh) + "pixel_pitch_mm: 0.1\n"),
            Where() + "key 'pixel_pitch_mm': not used by a mesh sweep (positions are in mm): "
                      "remove it");
  EXPECT_EQ(ErrorOf("format: lucent-sweep/1\nkind: mesh\nlights: lights.csv\nchannels: [R]\n"
                    "frames: frames/*.exr\n"),
            Where() + "key 'mesh': missing required key");
  EXPECT_EQ(ErrorOf("format: lucent-sweep/1\nkind: sphere\nchannels: [R]\nframes: f\n"),
            Where() + "key 'kind': expected 'planar' or 'mesh', got 'sphere'");
  EXPECT_EQ(ErrorOf("format: lucent-sweep/1\nkind: planar\nmesh: mesh.ply\npixel_pitch_mm: 0.1\n"
                    "channels: [R]\nframes: frames/*.exr\n"),
            Where() + "key 'mesh': unknown key");
}

}  // namespace
}  // namespace lucent
