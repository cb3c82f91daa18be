// `lucent demo` end to end on a tiny scene: synth, fit and the held-out check run, the tables
// are printed, the JSON table is written atomically; and it fails cleanly where it cannot.

#include "tests/run_lucent.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <map>
#include <string>

namespace lucent {
namespace {

using testing::ErrorLines;
using testing::RunLucent;
using testing::RunResult;

std::filesystem::path TempDir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("lucent_demo_test_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  return dir;
}

// A small scene of skin1 with ketchup veins (a few seconds of Monte Carlo), on a grid that reaches
// 3 diffusion lengths around its field, written as DIR/NAME: `extent` is the grid's lateral size
// in mm, `sweep` the sweep section's keys.
std::filesystem::path WriteVeinsScene(const std::filesystem::path& dir,
                                      const std::string& name,
                                      int seed,
                                      const std::string& extent,
                                      int paths,
                                      const std::string& sweep) {
  std::filesystem::create_directories(dir);
  const auto path = dir / name;
  std::ofstream(path) << "seed: " << seed << "\n"
                      << "volume: {generator: veins, medium: skin1, second_medium: ketchup,\n"
                         "         voxel_mm: 0.2, origin_mm: [-14.5, -14.5],\n"
                         "         extent_mm: ["
                      << extent << ", " << extent << ", 14.5]}\n"
                      << "transport: {paths: " << paths << "}\n"
                      << "camera: {read_noise: 1.0e-4}\n"
                      << "sweep: {" << sweep << "}\n";
  return path;
}

// The demo's scene: it runs every stage on it.
std::filesystem::path WriteTinyScene(const std::filesystem::path& dir) {
  return WriteVeinsScene(dir,
                         "tiny.yaml",
                         3,
                         "30",
                         4000,
                         "width_px: 10, height_px: 10, pixel_pitch_mm: 0.1, heldout: 3");
}

TEST(Demo, SynthesizesFitsAndScoresTheHeldOutSpots) {
  const auto dir = TempDir("ok");
  const auto scene = WriteTinyScene(dir.string() + "_scene");
  const RunResult r = RunLucent({"demo", "--out", dir.string(), "--scene", scene.string()});
  ASSERT_EQ(r.exit_code, 0) << r;
  EXPECT_THAT(r.out, ::testing::HasSubstr("| variant"));
  EXPECT_THAT(r.out, ::testing::HasSubstr("Held-out error"));
  EXPECT_TRUE(ErrorLines(r.err).empty()) << r;
  EXPECT_TRUE(std::filesystem::exists(dir / "sweep" / "sweep.yaml"));
  EXPECT_TRUE(std::filesystem::exists(dir / "run.h5"));
  ASSERT_TRUE(std::filesystem::exists(dir / "demo_table.json"));
  EXPECT_FALSE(std::filesystem::exists(dir / "demo_table.json.tmp"));

  std::ifstream in(dir / "demo_table.json");
  const nlohmann::json table = nlohmann::json::parse(in);
  EXPECT_EQ(table["width"].get<int>(), 10);
  std::map<std::string, double> heldout, fitted;
  for (const auto& v : table["variants"]) {
    const std::string name = v["variant"].get<std::string>();
    EXPECT_GT(v["fitted"].get<int>(), 0) << v.dump();
    EXPECT_GT(v["heldout_scored"].get<int>(), 0) << v.dump();
    for (const auto& e : v["mean_log_error"]) {
      EXPECT_TRUE(e.is_number_float()) << v.dump();
      fitted[name] += e.get<double>();
    }
    heldout[name] = v["heldout_log_rms"].get<double>();
    // A prediction within a factor e of the truth on average (log RMS below 1): a broken model,
    // texture or render (wrong units, wrong spot, wrong pixels) is far off.
    EXPECT_GT(heldout[name], 0.0) << name;
    EXPECT_LT(heldout[name], 1.0) << name;
  }
  // The default variants, each scored.
  for (const char* name :
       {"iso_channel", "iso_shared", "seg8_shared", "seg12_channel", "dipole_jensen"})
    EXPECT_EQ(heldout.count(name), 1u) << name;
  // The paper's finding: the sums of exponentials explain the samples better than the dipole,
  // and the segmented one predicts unseen spots better. (Held out, iso_channel and the dipole
  // tie on this scene within its Monte Carlo noise: 0.406-0.418 against 0.411-0.417 at these
  // 4,000 paths, 0.237-0.254 against 0.245-0.257 at 20,000, seeds 3 and 4; seg12_channel
  // 0.365-0.379 and 0.187-0.192. On the README's default scene iso_channel 0.093, dipole 0.095.)
  EXPECT_LT(fitted.at("iso_channel"), fitted.at("dipole_jensen"));
  EXPECT_LT(fitted.at("seg12_channel"), fitted.at("dipole_jensen"));
  EXPECT_LT(heldout.at("seg12_channel"), heldout.at("dipole_jensen"));
  std::filesystem::remove_all(dir);
  std::filesystem::remove_all(dir.string() + "_scene");
}

TEST(Demo, ScoresTheHeldOutSpotsOfASparseSweep) {
  // Every fourth pixel lit (as configs/scenes/veins.yaml): held-out spots fall between the lit
  // pixels, up to 2 px from the nearest, and are predicted from it; the demo used to stop at the
  // first one ("no fitted lit point near it").
  const auto dir = TempDir("sparse");
  const auto scene_dir = std::filesystem::path(dir.string() + "_scene");
  const auto scene = WriteVeinsScene(
      scene_dir,
      "sparse.yaml",
      5,
      "30.5",
      3000,
      "width_px: 15, height_px: 15, pixel_pitch_mm: 0.1, step_px: 4, margin_px: 1, heldout: 6");
  const RunResult r = RunLucent({"demo", "--out", dir.string(), "--scene", scene.string()});
  ASSERT_EQ(r.exit_code, 0) << r;
  std::ifstream in(dir / "demo_table.json");
  const nlohmann::json table = nlohmann::json::parse(in);
  for (const auto& v : table["variants"]) {
    EXPECT_GT(v["heldout_scored"].get<int>(), 0) << v.dump();
    EXPECT_LT(v["heldout_log_rms"].get<double>(), 1.0) << v.dump();
  }
  std::filesystem::remove_all(dir);
  std::filesystem::remove_all(scene_dir);
}

TEST(Demo, UnwritableOutputIsADataErrorNotACrash) {
  const auto dir = TempDir("file");
  std::filesystem::create_directories(dir.parent_path());
  { std::ofstream(dir.string()) << "a file, not a directory\n"; }
  const RunResult r = RunLucent({"demo", "--out", (dir / "sub").string()});
  EXPECT_EQ(r.exit_code, 1) << r;
  const auto errors = ErrorLines(r.err);
  ASSERT_EQ(errors.size(), 1u) << r;
  EXPECT_THAT(errors[0], ::testing::HasSubstr((dir / "sub").string()));
  std::filesystem::remove(dir);
}

TEST(Demo, BadSeedAndUnreadableSceneAreUsageErrors) {
  RunResult r = RunLucent({"demo", "--seed", "-3"});
  EXPECT_EQ(r.exit_code, 2) << r;
  ASSERT_EQ(ErrorLines(r.err).size(), 1u) << r;
  EXPECT_THAT(ErrorLines(r.err)[0], ::testing::StartsWith("lucent: error: demo: --seed"));
  const auto dir = TempDir("noscene");
  r = RunLucent({"demo", "--out", dir.string(), "--scene", "/nonexistent/scene.yaml"});
  EXPECT_EQ(r.exit_code, 2) << r;
  ASSERT_EQ(ErrorLines(r.err).size(), 1u) << r;
  EXPECT_THAT(ErrorLines(r.err)[0], ::testing::HasSubstr("/nonexistent/scene.yaml"));
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace lucent
