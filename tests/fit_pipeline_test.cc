// `lucent fit`, `lucent render --spots` and `lucent export spots` end to end on small sweeps of
// the test generator (tests/sweep_fixture.h): 16 x 16 px, RGB, every pixel lit, with repeated
// off-centre positions and blank frames, shuffled. What the run file holds, what the summary
// counts, how close the fits come to the noise, the held-out error against the noise-free twin
// (the issue's Done-when) and the detected spots against truth/spots.csv.

#include "graph/fit_run.h"
#include "model/error_metric.h"
#include "nodes/fit_config.h"
#include "storage/exr_io.h"
#include "storage/run_file.h"
#include "storage/sweep_manifest.h"
#include "tests/run_lucent.h"
#include "tests/sweep_fixture.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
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

// The variants of these tests: the paper's isotropic and 8-segment models, per channel and with
// a shared fall-off (the dipole baseline has its own tests).
constexpr char kConfig[] =
    "variants: [iso_channel, iso_shared, seg8_channel, seg8_shared]\n"
    "pipeline: {commit_every: 16}\n";

// Fraction of lit pixels with a second, off-centre frame, and frames without a spot.
constexpr double kRepeatFraction = 0.25;
constexpr int kBlankFrames = 3;

// The anisotropic sweep has marble's better dipole (not a sum of exponentials: the fits keep a
// model error, which the held-out criterion needs); the isotropic one a glow of two exponentials
// per channel, which the models represent exactly.
testing::TestSweepOptions SweepOptions(bool anisotropic) {
  testing::TestSweepOptions o =
      anisotropic ? testing::SmallMarbleSweep(true) : testing::SmallExpSweep(false);
  o.plan.repeat_fraction = kRepeatFraction;
  o.plan.repeat_offset_px = 0.3;
  o.plan.blank_frames = kBlankFrames;
  o.plan.shuffle = true;
  return o;
}

// Mean logE over channels of one variant in a run file's summary.
double MeanLogError(const VariantSummary& s) {
  double sum = 0.0;
  for (double e : s.mean_log_error) sum += e;
  return sum / static_cast<double>(s.mean_log_error.size());
}

// Held-out error (SPEC.md §4) of the frames in `rendered` (NNNN.exr) against the sweep's
// truth/heldout/NNNN.exr: the mean over held-out spots of the RMS pooled over channels.
double HeldOutLogRms(const testing::TestSweep& sweep, const std::string& rendered) {
  double sum = 0.0;
  const std::vector<HeldOutError> errors = testing::ScoreHeldOutFiles(sweep, rendered);
  for (const HeldOutError& e : errors) {
    EXPECT_GT(e.overall.num_scored, 100) << e;
    EXPECT_EQ(e.overall.num_bad_prediction, 0) << e;
    sum += e.overall.log_rms;
  }
  return sum / static_cast<double>(errors.size());
}

// Sweeps and runs shared by the tests (written and fitted once).
class FitPipelineTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = new std::string(testing::FreshTempDir("fit_pipeline_test"));
    const fs::path root(*root_);
    config_path_ = new std::string((root / "fit.yaml").string());
    std::ofstream(*config_path_) << kConfig;
    aniso_ = new testing::TestSweep(
        testing::WriteTestSweep((root / "aniso").string(), SweepOptions(true)));
    twin_ = new testing::TestSweep(
        testing::WriteNoiseFreeTwin((root / "aniso_twin").string(), SweepOptions(true)));
    iso_ = new testing::TestSweep(
        testing::WriteTestSweep((root / "iso").string(), SweepOptions(false)));
    iso_twin_ = new testing::TestSweep(
        testing::WriteNoiseFreeTwin((root / "iso_twin").string(), SweepOptions(false)));
    aniso_run_ = new RunResult(Fit(*aniso_, "aniso.h5"));
    twin_run_ = new RunResult(Fit(*twin_, "aniso_twin.h5"));
  }
  static void TearDownTestSuite() {
    fs::remove_all(*root_);
    delete aniso_run_;
    delete twin_run_;
    delete aniso_;
    delete twin_;
    delete iso_;
    delete iso_twin_;
    delete config_path_;
    delete root_;
  }

  static std::string Path(const std::string& name) { return (fs::path(*root_) / name).string(); }
  static RunResult Fit(const testing::TestSweep& sweep, const std::string& run) {
    return RunLucent({"fit", sweep.dir, "--out", Path(run), "--config", *config_path_});
  }
  // Repeated frames and blanks of a plan.
  static int Repeats(const SweepPlan& plan) {
    int spots = 0;
    for (const SweepFrame& f : plan.frames) spots += f.has_spot;
    return spots - plan.width_px * plan.height_px;
  }

  static std::string* root_;
  static std::string* config_path_;
  static testing::TestSweep* aniso_;
  static testing::TestSweep* twin_;
  static testing::TestSweep* iso_;
  static testing::TestSweep* iso_twin_;
  static RunResult* aniso_run_;
  static RunResult* twin_run_;
};

std::string* FitPipelineTest::root_ = nullptr;
std::string* FitPipelineTest::config_path_ = nullptr;
testing::TestSweep* FitPipelineTest::aniso_ = nullptr;
testing::TestSweep* FitPipelineTest::twin_ = nullptr;
testing::TestSweep* FitPipelineTest::iso_ = nullptr;
testing::TestSweep* FitPipelineTest::iso_twin_ = nullptr;
RunResult* FitPipelineTest::aniso_run_ = nullptr;
RunResult* FitPipelineTest::twin_run_ = nullptr;

TEST_F(FitPipelineTest, TheBinaryFitsEveryLitPointAndCountsTheFrames) {
  const RunResult& r = *aniso_run_;
  ASSERT_EQ(r.exit_code, 0) << r;
  EXPECT_TRUE(ErrorLines(r.err).empty()) << r;
  EXPECT_THAT(r.out, ::testing::HasSubstr("| seg8_shared"));
  const SweepPlan& plan = aniso_->plan;
  const int pixels = plan.width_px * plan.height_px;
  const int repeats = Repeats(plan);
  ASSERT_GT(repeats, 0);
  const std::string counts = std::to_string(plan.frames.size()) + " frames (" +
                             std::to_string(pixels) + " used, " + std::to_string(repeats) +
                             " superseded, " + std::to_string(kBlankFrames) +
                             " skipped: " + std::to_string(kBlankFrames) + " no spot,";
  EXPECT_THAT(r.err, ::testing::HasSubstr(counts)) << r;
  EXPECT_THAT(r.err,
              ::testing::HasSubstr(std::to_string(pixels) + " of " + std::to_string(pixels) +
                                   " pixels lit"));

  const RunFile run = RunFile::OpenReadOnly(Path("aniso.h5"));
  ASSERT_TRUE(run.HasSelection());
  ASSERT_TRUE(run.HasSummary());
  ASSERT_TRUE(run.HasTexture());
  const std::vector<int32_t> selection = run.ReadSelection();
  const int variants = static_cast<int>(run.info().variants.size());
  ASSERT_EQ(variants, 4);
  for (int p = 0; p < pixels; ++p) {
    EXPECT_GE(selection[p], 0) << "pixel " << p;
    EXPECT_TRUE(run.HasSamples(p)) << "pixel " << p;
    EXPECT_GT(run.GetSampleRange(p).count, 100) << "pixel " << p;
  }
  for (int v = 0; v < variants; ++v) {
    const std::vector<PointStatus> statuses = run.ReadPointStatuses(v);
    int fitted = 0;
    for (int p = 0; p < pixels; ++p) {
      fitted += statuses[p] == PointStatus::kFitted || statuses[p] == PointStatus::kInterpolated;
      // A model the error stage and `render` can evaluate: finite, a scale per channel.
      const PointResult r = run.ReadPointResult(v, p);
      bool finite = !r.model.shared_falloff || r.model.channel_scale.size() == 3u;
      for (double s : r.model.channel_scale) finite = finite && std::isfinite(s);
      for (const ExpProfile& prof : r.model.profiles)
        for (int k = 0; k < prof.num_terms(); ++k)
          finite = finite && std::isfinite(prof.c[k]) && std::isfinite(prof.falloff_per_mm[k]);
      EXPECT_TRUE(finite) << run.info().variants[v].name << " pixel " << p << ": " << r;
    }
    EXPECT_EQ(fitted, pixels) << run.info().variants[v].name;
  }
}

TEST_F(FitPipelineTest, RenderPredictsAFrameOfTheSweepWithTheBestVariant) {
  ASSERT_EQ(aniso_run_->exit_code, 0) << *aniso_run_;
  const std::string out = Path("spot.exr");
  const RunResult r = RunLucent({"render", Path("aniso.h5"), "--spot", "7.3,8.6", "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r;
  // The lowest mean error of the summary is the default.
  const RunFile run = RunFile::OpenReadOnly(Path("aniso.h5"));
  const std::vector<VariantSummary> summary = run.ReadSummary();
  size_t best = 0;
  for (size_t v = 1; v < summary.size(); ++v)
    if (MeanLogError(summary[v]) < MeanLogError(summary[best])) best = v;
  EXPECT_THAT(r.err, ::testing::HasSubstr("variant " + run.info().variants[best].name));
  const Frame f = ReadExrFrame(out, {"R", "G", "B"});
  EXPECT_EQ(f.width, 16);
  EXPECT_EQ(f.height, 16);
  // Positive everywhere and falling off away from the spot: the far corner (15, 0), 1.1 mm
  // away, holds less than a fifth of the brightest pixel (marble's glow: about a tenth).
  float peak = 0.0f;
  for (int y = 0; y < f.height; ++y)
    for (int x = 0; x < f.width; ++x)
      for (int ch = 0; ch < 3; ++ch) {
        EXPECT_GT(f.at(x, y, ch), 0.0f) << x << "," << y;
        EXPECT_TRUE(std::isfinite(f.at(x, y, ch))) << x << "," << y;
        peak = std::max(peak, f.at(x, y, ch));
      }
  constexpr float kMaxFarCornerFraction = 0.2f;
  EXPECT_LT(f.at(15, 0, 1), kMaxFarCornerFraction * peak);
}

TEST_F(FitPipelineTest, RunFitCountsTheFramesAndSkipsAnisotropicFitsOfAnIsotropicSweep) {
  FitRunOptions options;
  options.sweep_dir = iso_->dir;
  options.manifest = LoadSweepManifest(iso_->dir);
  options.run_path = Path("iso.h5");
  options.config = ParseFitConfig(kConfig, "kConfig");
  const FitRunSummary s = RunFit(options);
  std::cout << s << "\n";
  const SweepPlan& plan = iso_->plan;
  const int pixels = plan.width_px * plan.height_px;
  EXPECT_EQ(s.frames, static_cast<int64_t>(plan.frames.size()));
  EXPECT_EQ(s.frames_spot, pixels + Repeats(plan));
  EXPECT_EQ(s.frames_no_spot, kBlankFrames);
  EXPECT_EQ(s.frames_used, pixels);
  EXPECT_EQ(s.frames_superseded, Repeats(plan));
  EXPECT_EQ(s.frames_outside + s.frames_unreadable + s.frames_bad_data + s.frames_multiple_spots +
                s.frames_saturated_blob,
            0);
  EXPECT_EQ(s.points, pixels);
  EXPECT_EQ(s.fitting.points, pixels);
  EXPECT_EQ(s.fitting.fits_failed, 0);
  EXPECT_FALSE(s.stopped);

  // Two anisotropic variants per point; the isotropy test may let a few through by chance
  // (z = 4: about 3e-5 per point for Gaussian noise), so nearly all must be skipped.
  constexpr double kMinSkippedFraction = 0.95;
  EXPECT_GE(s.fitting.anisotropic_fits_skipped, kMinSkippedFraction * 2 * pixels) << s.fitting;
  // Skipped fits copy the isotropic profiles into every segment: the same error, up to the few
  // points the test lets through (measured: 4 of 256, which moved seg8_channel by 1.9 %).
  constexpr double kMaxRelDifference = 0.05;
  ASSERT_EQ(s.variant_summary.size(), 4u);
  const double iso_channel = MeanLogError(s.variant_summary[0]);
  const double iso_shared = MeanLogError(s.variant_summary[1]);
  const double seg8_channel = MeanLogError(s.variant_summary[2]);
  const double seg8_shared = MeanLogError(s.variant_summary[3]);
  std::cout << "isotropic sweep: mean logE iso_channel " << iso_channel << ", seg8_channel "
            << seg8_channel << ", iso_shared " << iso_shared << ", seg8_shared " << seg8_shared
            << "\n";
  EXPECT_NEAR(seg8_channel, iso_channel, kMaxRelDifference * iso_channel);
  EXPECT_NEAR(seg8_shared, iso_shared, kMaxRelDifference * iso_shared);
  // The per-channel model is the truth's family: it reaches the noise (the texture absorbs a
  // little of it, so a little below).
  const double noise = testing::NoiseLogError(*iso_, *iso_twin_);
  std::cout << "isotropic sweep: noise " << noise << "\n";
  constexpr double kMinNoiseRatio = 0.8;
  constexpr double kMaxNoiseRatio = 1.2;
  EXPECT_GT(iso_channel, kMinNoiseRatio * noise);
  EXPECT_LT(iso_channel, kMaxNoiseRatio * noise);
}

TEST_F(FitPipelineTest, FitsComeCloseToTheNoiseAndSegmentsBeatIsotropyOnAnAnisotropicSweep) {
  ASSERT_EQ(aniso_run_->exit_code, 0) << *aniso_run_;
  ASSERT_EQ(twin_run_->exit_code, 0) << *twin_run_;
  const double noise = testing::NoiseLogError(*aniso_, *twin_);
  const RunFile run = RunFile::OpenReadOnly(Path("aniso.h5"));
  const RunFile twin = RunFile::OpenReadOnly(Path("aniso_twin.h5"));
  const std::vector<VariantSummary> summary = run.ReadSummary();
  const std::vector<VariantSummary> twin_summary = twin.ReadSummary();
  ASSERT_EQ(summary.size(), twin_summary.size());
  // The dipole leaves a model error m (the twin's logE); noise n adds in quadrature, so a fit
  // that loses nothing to the noise reaches sqrt(m^2 + n^2). The texture absorbs a little.
  constexpr double kMinRatio = 0.8;
  constexpr double kMaxRatio = 1.2;
  std::map<std::string, double> error;
  for (size_t v = 0; v < summary.size(); ++v) {
    const std::string& name = run.info().variants[v].name;
    const double e = MeanLogError(summary[v]);
    const double m = MeanLogError(twin_summary[v]);
    const double expected = std::hypot(m, noise);
    error[name] = e;
    std::cout << name << ": mean logE " << e << ", noise-free twin " << m << ", noise " << noise
              << ", expected " << expected << "\n";
    EXPECT_GT(e, kMinRatio * expected) << name;
    EXPECT_LT(e, kMaxRatio * expected) << name;
    // Every variant's fitting time is recorded (the report's timing column).
    EXPECT_GT(summary[v].ms_per_point, 0.0) << name;
  }
  // Eight segments follow the stretched glow that one isotropic profile cannot.
  constexpr double kMaxSegmentToIsoRatio = 0.7;
  EXPECT_LT(error.at("seg8_shared"), kMaxSegmentToIsoRatio * error.at("iso_shared"));
  EXPECT_LT(error.at("seg8_channel"), kMaxSegmentToIsoRatio * error.at("iso_channel"));
  EXPECT_EQ(run.GetCounter("fit_anisotropic_fits_skipped"), 0);
}

TEST_F(FitPipelineTest, BorderPointsGetFiniteModelsOrAreInterpolated) {
  // An anisotropic glow of exponentials: Eq. 5 with eight segments once "converged" on border
  // points to a segment of inf terms and a single channel scale (mean logE of B 3.1).
  const std::string dir = Path("aniso_exp");
  const testing::TestSweep sweep = testing::WriteTestSweep(dir, testing::SmallExpSweep(true));
  FitRunOptions options;
  options.sweep_dir = sweep.dir;
  options.manifest = sweep.manifest;
  options.run_path = Path("aniso_exp.h5");
  options.config = ParseFitConfig("variants: [seg8_shared]\n", "seg8_shared only");
  const FitRunSummary s = RunFit(options);
  std::cout << s << "\n";
  const RunFile run = RunFile::OpenReadOnly(options.run_path);
  const std::vector<PointStatus> statuses = run.ReadPointStatuses(0);
  for (int p = 0; p < run.info().num_points(); ++p) {
    EXPECT_TRUE(statuses[p] == PointStatus::kFitted || statuses[p] == PointStatus::kInterpolated)
        << p;
    const PointResult r = run.ReadPointResult(0, p);
    bool finite = r.model.channel_scale.size() == 3u;
    for (double c : r.model.channel_scale) finite = finite && std::isfinite(c);
    for (const ExpProfile& prof : r.model.profiles)
      for (int k = 0; k < prof.num_terms(); ++k)
        finite = finite && std::isfinite(prof.c[k]) && std::isfinite(prof.falloff_per_mm[k]);
    EXPECT_TRUE(finite) << "pixel " << p << ": " << r;
  }
  // With the bad models filtered out seg8_shared reaches about 0.21 (R), 0.08 (G) and 0.24 (B):
  // R and B fall off otherwise than the shared fall-off.
  constexpr double kMaxMeanLogError = 0.4;
  ASSERT_EQ(s.variant_summary.size(), 1u);
  for (double e : s.variant_summary[0].mean_log_error) EXPECT_LT(e, kMaxMeanLogError);
}

TEST_F(FitPipelineTest, HeldOutErrorIsWithinTenPercentOfTheNoiseFreeTwins) {
  ASSERT_EQ(aniso_run_->exit_code, 0) << *aniso_run_;
  ASSERT_EQ(twin_run_->exit_code, 0) << *twin_run_;
  const std::string heldout = (fs::path(aniso_->dir) / "truth" / "heldout.csv").string();
  // The issue's Done-when: within 10 % of the same variant fitted to the noise-free twin.
  constexpr double kMaxRatioToTwin = 1.10;
  for (const std::string variant : {"iso_channel", "iso_shared", "seg8_channel", "seg8_shared"}) {
    const std::string noisy_dir = Path("render_" + variant);
    const std::string twin_dir = Path("render_twin_" + variant);
    const RunResult a = RunLucent(
        {"render", Path("aniso.h5"), "--spots", heldout, "--out", noisy_dir, "--variant", variant});
    ASSERT_EQ(a.exit_code, 0) << a;
    const RunResult b = RunLucent({"render",
                                   Path("aniso_twin.h5"),
                                   "--spots",
                                   heldout,
                                   "--out",
                                   twin_dir,
                                   "--variant",
                                   variant});
    ASSERT_EQ(b.exit_code, 0) << b;
    const double noisy = HeldOutLogRms(*aniso_, noisy_dir);
    const double twin = HeldOutLogRms(*twin_, twin_dir);
    std::cout << "held-out error " << variant << ": " << noisy << " (noise-free twin " << twin
              << ", ratio " << noisy / twin << ")\n";
    EXPECT_LT(noisy, kMaxRatioToTwin * twin) << variant;
  }
}

TEST_F(FitPipelineTest, ExportListsEveryFrameAndTheSpotsMatchTheTruth) {
  ASSERT_EQ(aniso_run_->exit_code, 0) << *aniso_run_;
  const std::string csv = Path("spots.csv");
  const RunResult r = RunLucent({"export", Path("aniso.h5"), "spots", "--out", csv});
  ASSERT_EQ(r.exit_code, 0) << r;
  const std::vector<std::vector<std::string>> rows = testing::ReadCsv(csv);
  const SweepPlan& plan = aniso_->plan;
  ASSERT_EQ(rows.size(), plan.frames.size() + 1);
  EXPECT_EQ(rows[0],
            (std::vector<std::string>{"frame", "x_px", "y_px", "status", "name", "reason"}));
  const std::vector<std::vector<std::string>> truth_rows =
      testing::ReadCsv((fs::path(aniso_->dir) / "truth" / "spots.csv").string());
  std::map<int, std::pair<double, double>> truth;  // frame -> spot
  for (size_t i = 1; i < truth_rows.size(); ++i)
    truth[std::stoi(truth_rows[i][0])] = {std::stod(truth_rows[i][1]), std::stod(truth_rows[i][2])};
  std::map<std::string, int> statuses;
  double sum_sq = 0.0, sum_sq_inner = 0.0;
  int n = 0, n_inner = 0;
  // Spots whose detection window (sigma 1 px) stays clear of the border.
  constexpr double kInnerMarginPx = 3.0;
  for (size_t i = 1; i < rows.size(); ++i) {
    ASSERT_GE(rows[i].size(), 6u) << i;
    const SweepFrame& f = plan.frames[i - 1];
    EXPECT_EQ(rows[i][0], std::to_string(f.index));
    ++statuses[rows[i][3]];
    if (!f.has_spot) {
      EXPECT_EQ(rows[i][3], "no_spot") << f;
      EXPECT_EQ(truth.count(f.index), 0u) << f;
      continue;
    }
    ASSERT_FALSE(rows[i][1].empty()) << f;
    ASSERT_EQ(truth.count(f.index), 1u) << f;
    const auto [x_px, y_px] = truth.at(f.index);
    const double dx = std::stod(rows[i][1]) - x_px, dy = std::stod(rows[i][2]) - y_px;
    sum_sq += dx * dx + dy * dy;
    ++n;
    if (x_px > kInnerMarginPx && y_px > kInnerMarginPx && x_px < plan.width_px - kInnerMarginPx &&
        y_px < plan.height_px - kInnerMarginPx) {
      sum_sq_inner += dx * dx + dy * dy;
      ++n_inner;
    }
  }
  const int pixels = plan.width_px * plan.height_px;
  EXPECT_EQ(statuses["used"], pixels);
  EXPECT_EQ(statuses["superseded"], Repeats(plan));
  EXPECT_EQ(statuses["no_spot"], kBlankFrames);
  EXPECT_EQ(truth.size(), static_cast<size_t>(pixels + Repeats(plan)));
  const double rms = std::sqrt(sum_sq / n), rms_inner = std::sqrt(sum_sq_inner / n_inner);
  std::cout << "spot detection: " << rms << " px RMS over " << n << " spots, " << rms_inner
            << " px over the " << n_inner << " at least " << kInnerMarginPx
            << " px from the border\n";
  // The issue's target for unsaturated spots.
  constexpr double kMaxSpotRmsPx = 0.05;
  EXPECT_LT(rms_inner, kMaxSpotRmsPx);
}

}  // namespace
}  // namespace lucent
