// `lucent render --diffuse / --pattern / --spots` and `lucent export params` end to end on a
// small model-based sweep (tests/sweep_fixture.h), fitted once: the renders against ground
// truth (held-out spots, SPEC.md §4; the diffuse image against the sum of the noise-free glow),
// each variant with its own texture, the parameter maps, and bad input (SPEC.md §5: one line,
// the exit status, nothing written).
//
// LUCENT_RENDER_TEST_SEED (default 1) changes the sweep's plan and camera seeds; the bounds
// below were measured over seeds 1-5.
#include "model/error_metric.h"
#include "nodes/predict.h"
#include "nodes/render.h"
#include "nodes/test_frames.h"
#include "storage/exr_io.h"
#include "storage/run_file.h"
#include "tests/run_lucent.h"
#include "tests/sweep_fixture.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

namespace lucent {
namespace {

namespace fs = std::filesystem;
using testing::ErrorLines;
using ::testing::HasSubstr;
using testing::RunLucent;
using testing::RunResult;

// Two variants whose models (and so textures) differ: per-channel and shared fall-off.
constexpr const char* kConfig =
    "variants: [iso_channel, iso_shared]\n"
    "fitting: {max_terms: 2}\n";

// Held-out error (SPEC.md §4, pooled over the held-out spots) of the best variant on this sweep,
// whose glow the model can represent exactly (two exponentials per channel) under 1-2 % camera
// noise: measured 0.0165 to 0.0191 over seeds 1-5 (docs/performance.md). The bound is 1.6 times
// the worst; the test checks that a prediction one pixel off exceeds it.
constexpr double kHeldOutBound = 0.03;
// The diffuse render against the sum of the noise-free glow over every pixel centre: RMS over
// pixels and channels of ln(render / truth). Measured 0.0161 to 0.0164 over seeds 1-5 (the fit's
// error plus the self term: the model clamped at 1 px where the glow peaks at r = 0, render.h).
// The bound is 1.8 times the worst.
constexpr double kDiffuseBound = 0.03;

uint64_t Seed() {
  const char* s = std::getenv("LUCENT_RENDER_TEST_SEED");
  return s ? std::strtoull(s, nullptr, 10) : 1;
}

class RenderCliTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = new fs::path(testing::FreshTempDir("render_cli"));
    options_ = new testing::TestSweepOptions(testing::SmallExpSweep(false));
    options_->plan.seed = 3 + Seed();
    options_->seed = Seed();
    sweep_ =
        new testing::TestSweep(testing::WriteTestSweep((*root_ / "sweep").string(), *options_));
    std::ofstream(*root_ / "fit.yaml") << kConfig;
    fit_ = new RunResult(RunLucent(
        {"fit", sweep_->dir, "--out", Path("run.h5"), "--config", (*root_ / "fit.yaml").string()}));
  }
  static void TearDownTestSuite() {
    fs::remove_all(*root_);
    delete fit_;
    delete sweep_;
    delete options_;
    delete root_;
  }
  void SetUp() override { ASSERT_EQ(fit_->exit_code, 0) << *fit_; }

  static std::string Path(const std::string& name) { return (*root_ / name).string(); }

  static fs::path* root_;
  static testing::TestSweepOptions* options_;
  static testing::TestSweep* sweep_;
  static RunResult* fit_;
};

fs::path* RenderCliTest::root_ = nullptr;
testing::TestSweepOptions* RenderCliTest::options_ = nullptr;
testing::TestSweep* RenderCliTest::sweep_ = nullptr;
RunResult* RenderCliTest::fit_ = nullptr;

// One error line, the exit status, and `out` not written.
void ExpectCleanFailure(const RunResult& r,
                        int status,
                        const std::string& message,
                        const std::string& out) {
  EXPECT_EQ(r.exit_code, status) << r;
  const std::vector<std::string> errors = ErrorLines(r.err);
  ASSERT_EQ(errors.size(), 1u) << r;
  EXPECT_THAT(errors[0], HasSubstr(message)) << r;
  EXPECT_FALSE(fs::exists(out)) << out;
}

TEST_F(RenderCliTest, EachVariantRendersWithItsOwnTexture) {
  const RunFile run = RunFile::OpenReadOnly(Path("run.h5"));
  ASSERT_EQ(run.info().variants.size(), 2u);
  ASSERT_TRUE(run.HasTexture(0) && run.HasTexture(1));
  const TextureMap t0 = run.ReadTexture(0), t1 = run.ReadTexture(1);
  EXPECT_NE(t0.rho, t1.rho) << "the two variants' models differ, so must their textures";
  for (int v = 0; v < 2; ++v) {
    const std::string name = run.info().variants[v].name;
    const FittedField field = LoadFittedField(run, name);
    EXPECT_EQ(field.texture.rho, (v == 0 ? t0 : t1).rho) << name;
    const std::string out = Path("spot_" + name + ".exr");
    const RunResult r =
        RunLucent({"render", Path("run.h5"), "--spot", "7.3,8.6", "--out", out, "--variant", name});
    ASSERT_EQ(r.exit_code, 0) << r;
    const Frame rendered = ReadExrFrame(out, run.info().channels);
    EXPECT_EQ(rendered.pixels, PredictSpot(field, 7.3, 8.6).pixels) << name;
  }
}

TEST_F(RenderCliTest, HeldOutSpotsMatchTheTruthWithinTheBound) {
  const std::string heldout = (fs::path(sweep_->dir) / "truth" / "heldout.csv").string();
  const std::string out = Path("heldout");
  const RunResult r = RunLucent({"render", Path("run.h5"), "--spots", heldout, "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r;
  const HeldOutOptions options = testing::HeldOutOptionsOf(*sweep_);
  // Score the files the binary wrote, pooled as EvaluateHeldOut pools them.
  double sum = 0.0;
  int64_t scored = 0;
  for (const HeldOutError& e : testing::ScoreHeldOutFiles(*sweep_, out)) {
    EXPECT_GT(e.overall.num_scored, 100) << e;
    EXPECT_EQ(e.overall.num_bad_prediction, 0) << e;
    sum += e.overall.log_rms * e.overall.log_rms * static_cast<double>(e.overall.num_scored);
    scored += e.overall.num_scored;
  }
  ASSERT_GT(scored, 0);
  const double files_rms = std::sqrt(sum / static_cast<double>(scored));
  const RunFile run = RunFile::OpenReadOnly(Path("run.h5"));
  const HeldOutSummary s = EvaluateHeldOut(LoadFittedField(run, ""), sweep_->dir, options);
  std::printf("held-out log RMS (seed %llu): %.5f over %lld values\n",
              static_cast<unsigned long long>(Seed()),
              s.log_rms,
              static_cast<long long>(s.num_scored));
  EXPECT_EQ(s.num_scored, scored);
  EXPECT_NEAR(files_rms, s.log_rms, 1e-6) << s;
  EXPECT_LT(s.log_rms, kHeldOutBound) << s;
  // The bound can fail: a prediction one pixel off the true spot is far beyond it.
  const HeldoutSpot& h = sweep_->plan.heldout.front();
  char name[16];
  std::snprintf(name, sizeof name, "%04d.exr", h.id);
  const Frame truth = ReadExrFrame((fs::path(sweep_->dir) / "truth" / "heldout" / name).string(),
                                   sweep_->manifest.channels);
  const Frame shifted = PredictSpot(LoadFittedField(run, ""), h.x_px + 1.0, h.y_px);
  const HeldOutError off = ComputeHeldOutError(shifted.pixels.data(),
                                               truth.pixels.data(),
                                               truth.width,
                                               truth.height,
                                               truth.num_channels(),
                                               h.x_px,
                                               h.y_px,
                                               options);
  std::printf("held-out log RMS one pixel off: %.4f\n", off.overall.log_rms);
  EXPECT_GT(off.overall.log_rms, 3.0 * kHeldOutBound) << off;
}

TEST_F(RenderCliTest, DiffuseMatchesTheSumOfTheNoiseFreeGlow) {
  const std::string out = Path("diffuse.exr");
  const RunResult r = RunLucent({"render", Path("run.h5"), "--diffuse", "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r;
  EXPECT_TRUE(ErrorLines(r.err).empty()) << r;
  EXPECT_THAT(r.err, HasSubstr("pairs evaluated"));
  EXPECT_THAT(r.err, HasSubstr("skipped"));
  EXPECT_THAT(r.err, HasSubstr("radius <="));
  const std::vector<std::string>& channels = sweep_->manifest.channels;
  const Frame rendered = ReadExrFrame(out, channels);
  // The truth in the render's unit (nodes/render.h, synth/truth.h): the noise-free glow of a
  // spot at every pixel centre, summed.
  SpotSceneOptions glow = options_->scene;
  glow.reflection_power = 0.0;
  glow.background = 0.0;
  glow.read_noise = 0.0;
  glow.saturation = std::numeric_limits<double>::infinity();
  std::vector<double> truth(rendered.pixels.size(), 0.0);
  for (int y = 0; y < rendered.height; ++y)
    for (int x = 0; x < rendered.width; ++x) {
      const Frame f = RenderSpotFrame(glow, x + 0.5, y + 0.5, 0);
      for (size_t i = 0; i < truth.size(); ++i) truth[i] += f.pixels[i];
    }
  // A truth/diffuse.exr of `lucent synth` (Monte Carlo) compares the same way when it exists.
  double sum = 0.0;
  for (size_t i = 0; i < truth.size(); ++i) {
    ASSERT_GT(rendered.pixels[i], 0.0f) << i;
    const double l = std::log(rendered.pixels[i] / truth[i]);
    sum += l * l;
  }
  const double rms = std::sqrt(sum / static_cast<double>(truth.size()));
  std::printf("diffuse log RMS against the glow sum (seed %llu): %.5f\n",
              static_cast<unsigned long long>(Seed()),
              rms);
  EXPECT_LT(rms, kDiffuseBound);

  // A pattern of ones is the diffuse render; one channel lights every channel.
  Frame ones = Frame::Zeros(rendered.width, rendered.height, {"Y"});
  for (float& v : ones.pixels) v = 1.0f;
  WriteExrFrame(Path("ones.exr"), ones, ExrPixelType::kFloat);
  const RunResult p = RunLucent(
      {"render", Path("run.h5"), "--pattern", Path("ones.exr"), "--out", Path("ones_out.exr")});
  ASSERT_EQ(p.exit_code, 0) << p;
  EXPECT_EQ(ReadExrFrame(Path("ones_out.exr"), channels).pixels, rendered.pixels);
  // No cut-off: nothing skipped, a (slightly) larger image.
  const RunResult all = RunLucent(
      {"render", Path("run.h5"), "--diffuse", "--cutoff", "0", "--out", Path("diffuse_all.exr")});
  ASSERT_EQ(all.exit_code, 0) << all;
  EXPECT_THAT(all.err, HasSubstr(" 0 skipped"));
  const Frame exact = ReadExrFrame(Path("diffuse_all.exr"), channels);
  for (size_t i = 0; i < exact.pixels.size(); ++i) {
    EXPECT_GE(exact.pixels[i], rendered.pixels[i]) << i;
    EXPECT_LT(exact.pixels[i], 1.01f * rendered.pixels[i]) << i;
  }
}

TEST_F(RenderCliTest, ExportParamsWritesOneMapPerQuantity) {
  const std::string out = Path("params");
  const RunResult r = RunLucent({"export", Path("run.h5"), "params", "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r;
  const RunFile run = RunFile::OpenReadOnly(Path("run.h5"));
  const std::vector<std::string>& channels = run.info().channels;
  for (const char* file :
       {"c1_seg0", "c2_seg0", "d1_seg0", "d2_seg0", "n_seg0", "status", "log_error", "rho"})
    EXPECT_TRUE(fs::exists(fs::path(out) / "iso_channel" / (std::string(file) + ".exr"))) << file;
  EXPECT_TRUE(fs::exists(fs::path(out) / "iso_shared" / "scale.exr"));
  EXPECT_FALSE(fs::exists(fs::path(out) / "iso_channel" / "scale.exr"));
  // The maps hold the run file's numbers (as float).
  const int p = 5 * run.info().width + 6;
  const PointResult result = run.ReadPointResult(0, p);
  const Frame c1 = ReadExrFrame((fs::path(out) / "iso_channel" / "c1_seg0.exr").string(), channels);
  const Frame d1 = ReadExrFrame((fs::path(out) / "iso_channel" / "d1_seg0.exr").string(), channels);
  for (int ch = 0; ch < 3; ++ch) {
    EXPECT_EQ(c1.at(6, 5, ch), static_cast<float>(result.model.Profile(ch, 0).c[0])) << ch;
    EXPECT_EQ(d1.at(6, 5, ch), static_cast<float>(result.model.Profile(ch, 0).falloff_per_mm[0]));
  }
  const Frame status = ReadExrFrame((fs::path(out) / "iso_shared" / "status.exr").string(), {"Y"});
  EXPECT_EQ(status.at(6, 5), static_cast<float>(run.GetPointStatus(1, p)));
  const Frame shared_c1 =
      ReadExrFrame((fs::path(out) / "iso_shared" / "c1_seg0.exr").string(), {"Y"});
  EXPECT_EQ(shared_c1.at(6, 5),
            static_cast<float>(run.ReadPointResult(1, p).model.Profile(0, 0).c[0]));
}

TEST_F(RenderCliTest, BadInputFailsCleanly) {
  const std::string run = Path("run.h5");
  const std::string out = Path("bad_out.exr");
  ExpectCleanFailure(
      RunLucent({"render", Path("missing.h5"), "--diffuse", "--out", out}), 1, "missing.h5", out);
  ExpectCleanFailure(RunLucent({"render", run, "--pattern", Path("missing.exr"), "--out", out}),
                     1,
                     "missing.exr",
                     out);
  // Another size.
  WriteExrFrame(Path("small.exr"), Frame::Zeros(4, 4, {"Y"}), ExrPixelType::kFloat);
  ExpectCleanFailure(RunLucent({"render", run, "--pattern", Path("small.exr"), "--out", out}),
                     1,
                     "small.exr: irradiance image is 4x4, the field is 16x16",
                     out);
  // Two channels that are not the field's.
  WriteExrFrame(Path("two.exr"), Frame::Zeros(16, 16, {"A", "B2"}), ExrPixelType::kFloat);
  ExpectCleanFailure(RunLucent({"render", run, "--pattern", Path("two.exr"), "--out", out}),
                     1,
                     "two.exr: irradiance needs one channel or the field's channels R, G, B",
                     out);
  // A negative irradiance.
  Frame negative = Frame::Zeros(16, 16, {"Y"});
  negative.at(3, 2) = -1.0f;
  WriteExrFrame(Path("negative.exr"), negative, ExrPixelType::kFloat);
  ExpectCleanFailure(RunLucent({"render", run, "--pattern", Path("negative.exr"), "--out", out}),
                     1,
                     "negative.exr: pixel 3,2: irradiance must be finite and >= 0",
                     out);
  // Options.
  ExpectCleanFailure(RunLucent({"render", run, "--diffuse", "--cutoff", "1.5", "--out", out}),
                     2,
                     "render: --cutoff: must be in [0, 1)",
                     out);
  ExpectCleanFailure(
      RunLucent({"render", run, "--diffuse", "--cutoff", "x", "--out", out}), 2, "--cutoff", out);
  ExpectCleanFailure(RunLucent({"render", run, "--diffuse", "--threads", "-1", "--out", out}),
                     2,
                     "render: --threads",
                     out);
  ExpectCleanFailure(
      RunLucent({"render", run, "--diffuse", "--variant", "nope", "--out", out}), 2, "nope", out);
  // The mesh options on a planar run.
  ExpectCleanFailure(RunLucent({"render", run, "--light", "0,0,50", "--out", out}),
                     2,
                     "render: --light: only for a mesh run",
                     out);
  ExpectCleanFailure(RunLucent({"render", run, "--diffuse", "--view", "0,0,50", "--out", out}),
                     2,
                     "render: --view: only for a mesh run",
                     out);
  // export params.
  const std::string dir = Path("bad_params");
  ExpectCleanFailure(
      RunLucent({"export", Path("missing.h5"), "params", "--out", dir}), 1, "missing.h5", dir);
  ExpectCleanFailure(
      RunLucent({"export", run, "params", "--variant", "nope", "--out", dir}), 2, "nope", dir);
  std::ofstream(Path("a_file")) << "x";
  const RunResult r = RunLucent({"export", run, "params", "--out", Path("a_file")});
  EXPECT_EQ(r.exit_code, 1) << r;
  EXPECT_THAT(r.err, HasSubstr("a_file: exists and is not a directory")) << r;
}

}  // namespace
}  // namespace lucent
