// Relighting against Monte Carlo ground truth, end to end: `lucent synth` on a small veined scene
// (the default scene's media and camera, 10 x 10 px) writes truth/diffuse.exr and
// truth/pattern_edge.exr (synth/truth.h: the superposition of the noise-free frames, first-surface
// reflection included, as the held-out frames); `lucent fit` with the default config; `lucent
// render --diffuse` and `--pattern` of each default variant, scored as the held-out spots are
// (SPEC.md §4): RMS over pixels and channels of ln(render / truth) where the truth is above 3
// noise floors, and the ratio of the totals; `lucent report` puts the same figures into
// report.json.
//
// LUCENT_SYNTH_RENDER_TEST_SEED (default 1) changes the scene's seed; the bounds below were
// measured over seeds 1-4 (docs/performance.md, "Relighting").
#include "nodes/fit_config.h"
#include "storage/exr_io.h"
#include "tests/run_lucent.h"
#include "tests/sweep_fixture.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

namespace lucent {
namespace {

namespace fs = std::filesystem;
using testing::ErrorLines;
using testing::RunLucent;
using testing::RunResult;

// The default scene's media, beam and camera (configs/scenes/default.yaml) on a 10 x 10 px field
// with fewer paths (20,000 per frame: ~0.1 logE of Monte Carlo noise per frame) so that synth
// takes ~15 CPU-s; the truth images have 300,000 paths (~2 % per pixel).
std::string SceneText(uint64_t seed) {
  return "seed: " + std::to_string(seed) +
         "\n"
         "volume:\n"
         "  generator: veins\n"
         "  medium: {sigma_s: [2.2, 2.6, 3.0], sigma_a: [0.15, 0.2, 0.3], g: 0.0}\n"
         "  second_medium: {sigma_s: [0.8, 0.9, 1.0], sigma_a: [0.5, 0.6, 0.7], g: 0.0}\n"
         "  eta: 1.3\n"
         "  voxel_mm: 0.1\n"
         "  origin_mm: [-3.0, -3.0]\n"  // 3 diffusion lengths of red (0.97 mm) around the field
         "  extent_mm: [8.5, 8.5, 3.0]\n"
         "  veins: {angle_deg: 30, period_mm: 1.2, width: 0.3, turbulence: 0.5,\n"
         "          noise_scale_mm: 1.0, stretch: 4}\n"
         "laser: {incidence_deg: 0, sigma_mm: 0.2, power: 1.0}\n"
         "transport: {paths: 20000}\n"
         "camera: {read_noise: 2.0e-4, photons_per_unit: 1.0e6,\n"
         "         saturation: 60000, output: half}\n"
         "sweep: {width_px: 10, height_px: 10, pixel_pitch_mm: 0.25, jitter_px: 0.05, heldout: 1}\n"
         "truth: {diffuse: true, patterns: [edge], paths: 300000}\n";
}

// The noise floor of the scene's camera (its read noise): pixels of the truth below 3 of them are
// not scored, as in the held-out error.
constexpr double kNoiseFloor = 2.0e-4;

// The exponential variants iso_channel and seg12_channel against the truth, log RMS over the
// scored pixels (LUCENT_SYNTH_RENDER_TEST_SEED=1..5, 2026-12-22, with the physical first-surface
// reflection): diffuse 0.068-0.077 (iso) and 0.072-0.17 (seg12, 0.17 on seed 3), edge
// 0.108-0.126, about the Monte Carlo noise of the 20,000-path frames the model was fitted to;
// the bounds are at least 1.06 times the worst. The totals are 0.961-0.972 (iso) and 0.940-0.968
// (seg12) of the truth's, the same with the next-event transmittances by ratio tracking and by
// the exact column: the renders' self term (nodes/render.h, the model clamped at 1 px) misses
// part of the lit pixel's own light, which the truth has (with reflection_gain 50 the spill of
// the rig-bright reflection into the neighbours made it up: 0.976-1.005). The bound is 1.4 times
// the worst shortfall.
constexpr double kDiffuseLogRmsBound = 0.18;
constexpr double kEdgeLogRmsBound = 0.22;
constexpr double kMaxTotalRelError = 0.085;

uint64_t Seed() {
  const char* s = std::getenv("LUCENT_SYNTH_RENDER_TEST_SEED");
  return s ? std::strtoull(s, nullptr, 10) : 1;
}

// A render scored against its truth.
struct Score {
  double log_rms = 0.0;
  double total_ratio = 0.0;
  int scored = 0;
};

Score Compare(const Frame& render, const Frame& truth) {
  Score s;
  double sum = 0.0, total_render = 0.0, total_truth = 0.0;
  for (size_t i = 0; i < truth.pixels.size(); ++i) {
    total_render += render.pixels[i];
    total_truth += truth.pixels[i];
    if (!(truth.pixels[i] > 3.0 * kNoiseFloor)) continue;
    const double l = std::log(static_cast<double>(render.pixels[i]) / truth.pixels[i]);
    sum += l * l;
    ++s.scored;
  }
  s.log_rms = s.scored ? std::sqrt(sum / s.scored) : INFINITY;
  s.total_ratio = total_render / total_truth;
  return s;
}

class SynthRenderTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = new fs::path(testing::FreshTempDir("synth_render"));
    std::ofstream(*root_ / "scene.yaml") << SceneText(Seed());
    synth_ = new RunResult(RunLucent(
        {"synth", (*root_ / "scene.yaml").string(), "--out", (*root_ / "sweep").string()}));
    if (synth_->exit_code == 0) {
      fit_ = new RunResult(
          RunLucent({"fit", (*root_ / "sweep").string(), "--out", (*root_ / "run.h5").string()}));
    }
  }
  static void TearDownTestSuite() {
    fs::remove_all(*root_);
    delete fit_;
    delete synth_;
    delete root_;
  }
  void SetUp() override {
    ASSERT_EQ(synth_->exit_code, 0) << *synth_;
    ASSERT_NE(fit_, nullptr);
    ASSERT_EQ(fit_->exit_code, 0) << *fit_;
  }

  static std::string Path(const std::string& name) { return (*root_ / name).string(); }

  // `lucent render run.h5 ARGS --variant VARIANT --out OUT`, read back.
  static Frame Render(const std::vector<std::string>& args, const std::string& variant) {
    const std::string out = Path(variant + "_" + std::to_string(counter_++) + ".exr");
    std::vector<std::string> all{"render", Path("run.h5")};
    all.insert(all.end(), args.begin(), args.end());
    all.insert(all.end(), {"--variant", variant, "--out", out});
    const RunResult r = RunLucent(all);
    EXPECT_EQ(r.exit_code, 0) << r;
    EXPECT_TRUE(ErrorLines(r.err).empty()) << r;
    return ReadExrFrame(out, {"R", "G", "B"});
  }

  static fs::path* root_;
  static RunResult* synth_;
  static RunResult* fit_;
  static int counter_;
};

fs::path* SynthRenderTest::root_ = nullptr;
RunResult* SynthRenderTest::synth_ = nullptr;
RunResult* SynthRenderTest::fit_ = nullptr;
int SynthRenderTest::counter_ = 0;

TEST_F(SynthRenderTest, DiffuseAndPatternRendersMatchTheMonteCarloTruth) {
  const Frame diffuse_truth = ReadExrFrame(Path("sweep/truth/diffuse.exr"), {"R", "G", "B"});
  const Frame edge_truth = ReadExrFrame(Path("sweep/truth/pattern_edge.exr"), {"R", "G", "B"});
  const std::string edge = Path("sweep/truth/pattern_edge_irradiance.exr");
  std::map<std::string, Score> diffuse, pattern;
  for (const char* variant : {"iso_channel",
                              "iso_shared",
                              "seg8_shared",
                              "seg12_channel",
                              "dipole_jensen"}) {
    diffuse[variant] = Compare(Render({"--diffuse"}, variant), diffuse_truth);
    pattern[variant] = Compare(Render({"--pattern", edge}, variant), edge_truth);
    std::printf("seed %llu %-14s diffuse log RMS %.4f total %.4f | edge log RMS %.4f total %.4f\n",
                static_cast<unsigned long long>(Seed()),
                variant,
                diffuse[variant].log_rms,
                diffuse[variant].total_ratio,
                pattern[variant].log_rms,
                pattern[variant].total_ratio);
    EXPECT_GT(diffuse[variant].scored, 90) << variant;
  }
  for (const char* variant : {"iso_channel", "seg12_channel"}) {
    SCOPED_TRACE(variant);
    EXPECT_LT(diffuse[variant].log_rms, kDiffuseLogRmsBound);
    EXPECT_LT(pattern[variant].log_rms, kEdgeLogRmsBound);
    EXPECT_NEAR(diffuse[variant].total_ratio, 1.0, kMaxTotalRelError);
    EXPECT_NEAR(pattern[variant].total_ratio, 1.0, kMaxTotalRelError);
    // The paper's finding, relit: the sum of exponentials beats the dipole (measured 0.49 log
    // RMS diffuse, 0.63 of the total: the dipole cannot follow the near field).
    EXPECT_LT(diffuse[variant].log_rms, diffuse["dipole_jensen"].log_rms);
  }
}

TEST_F(SynthRenderTest, TheReportScoresEveryVariantsDiffuseRenderAgainstTheTruth) {
  const std::string out = Path("report");
  const RunResult r = RunLucent({"report", Path("run.h5"), "--out", out, "--sweep", Path("sweep")});
  ASSERT_EQ(r.exit_code, 0) << r;
  std::ifstream in(fs::path(out) / "report.json");
  const nlohmann::json report = nlohmann::json::parse(in);
  const nlohmann::json& truth = report["diffuse"]["truth"];
  ASSERT_TRUE(truth["available"].get<bool>()) << truth.dump();
  EXPECT_TRUE(fs::exists(fs::path(out) / "diffuse_truth.png"));
  const Frame diffuse_truth = ReadExrFrame(Path("sweep/truth/diffuse.exr"), {"R", "G", "B"});
  ASSERT_EQ(truth["variants"].size(), FitConfig{}.variants.size()) << truth.dump();
  for (const nlohmann::json& v : truth["variants"]) {
    const std::string variant = v["variant"].get<std::string>();
    // The report's figures are this test's scoring of the CLI's render (written as FLOAT).
    const Score s = Compare(Render({"--diffuse"}, variant), diffuse_truth);
    EXPECT_NEAR(v["log_rms"].get<double>(), s.log_rms, 1e-9) << variant;
    EXPECT_NEAR(v["total_ratio"].get<double>(), s.total_ratio, 1e-9) << variant;
    EXPECT_EQ(v["scored"].get<int>(), s.scored) << variant;
  }
}

TEST_F(SynthRenderTest, ARenderOfTheWrongLightFailsTheBound) {
  // The bound can fail: the edge pattern's render scored against the diffuse truth (half the
  // field dark) and the diffuse render one pixel shifted are far outside it.
  const Frame diffuse_truth = ReadExrFrame(Path("sweep/truth/diffuse.exr"), {"R", "G", "B"});
  const Frame edge_render =
      Render({"--pattern", Path("sweep/truth/pattern_edge_irradiance.exr")}, "iso_channel");
  EXPECT_GT(Compare(edge_render, diffuse_truth).log_rms, kDiffuseLogRmsBound);
  Frame shifted = Render({"--diffuse"}, "iso_channel");
  const Frame original = shifted;
  const int w = shifted.width, c = shifted.num_channels();
  for (int y = 0; y < shifted.height; ++y)
    for (int x = 0; x < w; ++x)
      for (int ch = 0; ch < c; ++ch)
        shifted.pixels[(y * w + x) * c + ch] = original.pixels[(y * w + (x + 1) % w) * c + ch];
  EXPECT_GT(Compare(shifted, diffuse_truth).log_rms, kDiffuseLogRmsBound);
}

}  // namespace
}  // namespace lucent
