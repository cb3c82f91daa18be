#include "synth/sweep_writer.h"

#include "model/dipole.h"
#include "storage/errors.h"
#include "storage/exr_io.h"
#include "storage/sweep_manifest.h"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>
#include <unistd.h>

namespace lucent {
namespace {

namespace fs = std::filesystem;

constexpr double kPitchMm = 0.1;

// A cheap analytic renderer: the better dipole of marble per channel, sampled at pixel centres,
// in RenderSpot's units (pi * value = Rd in 1/mm^2 for unit power). Counts its calls.
struct DipoleRenderer {
  int width = 20;
  int height = 16;
  std::atomic<int>* calls = nullptr;

  Frame operator()(double x_px, double y_px, uint64_t /*seed*/) const {
    if (calls) ++*calls;
    const MeasuredMedium& marble = *FindMeasuredMedium("marble");
    Frame f = Frame::Zeros(width, height, {"R", "G", "B"});
    for (int y = 0; y < height; ++y)
      for (int x = 0; x < width; ++x) {
        const double r_mm = std::hypot(x + 0.5 - x_px, y + 0.5 - y_px) * kPitchMm;
        for (int ch = 0; ch < 3; ++ch) {
          f.at(x, y, ch) =
              static_cast<float>(BetterDipoleRd(marble.Channel(ch), r_mm) / std::numbers::pi);
        }
      }
    return f;
  }
};

class SweepWriterTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() /
            ("lucent_sweep_writer_" + std::to_string(getpid()) + "_" +
             ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(root_);
    fs::create_directories(root_);
    options_.width_px = 20;
    options_.height_px = 16;
    options_.pixel_pitch_mm = kPitchMm;
    options_.step_px = 2;
    options_.margin_px = 2;
    options_.repeat_fraction = 0.2;
    options_.blank_frames = 3;
    options_.heldout = 4;
    options_.shuffle = true;
    camera_.photons_per_unit = 2e4;
    camera_.read_noise = 1e-4;
    camera_.saturation = 0.25;
    writer_.reflection_sigma_px = 0.6;
    writer_.reflection_energy = SpotReflectionEnergy(0.02, 1.0, kPitchMm);
  }
  void TearDown() override { fs::remove_all(root_); }

  SweepWriteSummary Write(const std::string& name, int threads, const RenderSpotFn& render) {
    SweepWriterOptions w = writer_;
    w.threads = threads;
    const SweepPlan plan = PlanSweep(options_);
    return WriteSweep((root_ / name).string(),
                      plan,
                      camera_,
                      SweepManifestFor(plan, camera_, {"R", "G", "B"}),
                      render,
                      w);
  }
  // Names in root_, so a test can see that nothing temporary is left.
  std::vector<std::string> Entries() const {
    std::vector<std::string> out;
    for (const auto& e : fs::directory_iterator(root_)) out.push_back(e.path().filename());
    std::sort(out.begin(), out.end());
    return out;
  }

  fs::path root_;
  SweepOptions options_;
  CameraOptions camera_;
  SweepWriterOptions writer_;
};

std::string Slurp(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

std::vector<std::vector<std::string>> Csv(const fs::path& path) {
  std::vector<std::vector<std::string>> rows;
  std::istringstream in(Slurp(path));
  for (std::string line; std::getline(in, line);) {
    std::vector<std::string> cells;
    std::istringstream l(line);
    for (std::string cell; std::getline(l, cell, ',');) cells.push_back(cell);
    rows.push_back(cells);
  }
  return rows;
}

TEST_F(SweepWriterTest, WritesTheSweepDirectoryOfTheSpec) {
  std::atomic<int> calls{0};
  const SweepPlan plan = PlanSweep(options_);
  const SweepWriteSummary summary = Write("sweep", 2, DipoleRenderer{20, 16, &calls});
  const fs::path dir = root_ / "sweep";
  EXPECT_EQ(summary.frames, static_cast<int>(plan.frames.size())) << summary;
  EXPECT_EQ(summary.spot_frames, summary.frames - 3) << summary;
  EXPECT_EQ(summary.heldout, 4) << summary;
  EXPECT_EQ(calls.load(), summary.spot_frames + 4);   // blank frames are not rendered
  EXPECT_GT(summary.saturated_values, 0) << summary;  // the lit pixels of the reflection
  EXPECT_EQ(Entries(), std::vector<std::string>{"sweep"});

  const SweepManifest m = LoadSweepManifest(dir.string());
  EXPECT_EQ(m.pixel_pitch_mm, kPitchMm);
  EXPECT_EQ(m.channels, (std::vector<std::string>{"R", "G", "B"}));
  EXPECT_EQ(m.frames_glob, "frames/*.exr");
  ASSERT_EQ(m.frames.size(), plan.frames.size()) << m;
  EXPECT_EQ(m.frames.front(), (dir / "frames" / "000000.exr").string());
  EXPECT_EQ(m.saturation, 0.25);
  EXPECT_EQ(m.noise_floor, 1e-4);

  const auto spots = Csv(dir / "truth" / "spots.csv");
  ASSERT_EQ(spots.size(), 1u + summary.spot_frames);
  EXPECT_EQ(spots[0], (std::vector<std::string>{"frame", "x_px", "y_px"}));
  size_t row = 1;
  for (const SweepFrame& f : plan.frames) {
    if (!f.has_spot) continue;
    ASSERT_EQ(spots[row].size(), 3u);
    EXPECT_EQ(std::stoi(spots[row][0]), f.index);
    EXPECT_EQ(std::stod(spots[row][1]), f.x_px);  // exact: shortest round-trip text
    EXPECT_EQ(std::stod(spots[row][2]), f.y_px);
    ++row;
  }
  const auto heldout = Csv(dir / "truth" / "heldout.csv");
  ASSERT_EQ(heldout.size(), 5u);
  EXPECT_EQ(heldout[0], (std::vector<std::string>{"id", "x_px", "y_px"}));
  EXPECT_EQ(std::stod(heldout[4][1]), plan.heldout[3].x_px);
  for (int id = 0; id < 4; ++id) {
    const std::string name = "000" + std::to_string(id) + ".exr";
    const Frame f = ReadExrFrame((dir / "truth" / "heldout" / name).string(), {"R", "G", "B"});
    EXPECT_EQ(f.width, 20);
    EXPECT_EQ(f.height, 16);
  }
  const Frame first = ReadExrFrame(m.frames.front(), m.channels);
  EXPECT_EQ(first.width, 20);
  EXPECT_EQ(first.height, 16);
}

TEST_F(SweepWriterTest, NoiseFreeFramesAreTheCameraOfTheRenderedSpot) {
  camera_.noise_free = true;
  options_.blank_frames = 1;
  Write("twin", 2, DipoleRenderer{});
  const SweepPlan plan = PlanSweep(options_);
  const fs::path dir = root_ / "twin";
  for (const SweepFrame& f : plan.frames) {
    char name[32];
    std::snprintf(name, sizeof(name), "%06d.exr", f.index);
    const Frame got = ReadExrFrame((dir / "frames" / name).string(), {"R", "G", "B"});
    Frame expected;
    if (f.has_spot) {
      expected = ApplyCamera(
          DipoleRenderer{}(f.x_px, f.y_px, 0),
          SpotReflection{f.x_px, f.y_px, writer_.reflection_sigma_px, writer_.reflection_energy},
          camera_,
          0);
    } else {
      expected = Frame::Zeros(20, 16, {"R", "G", "B"});
    }
    ASSERT_EQ(got.pixels, expected.pixels) << f;
  }
  // Held-out truth: the same camera, noise-free, at the held-out spots.
  const HeldoutSpot& h = plan.heldout[2];
  const Frame truth = ReadExrFrame((dir / "truth" / "heldout" / "0002.exr").string(), {});
  const Frame expected = ApplyCamera(
      DipoleRenderer{}(h.x_px, h.y_px, 0),
      SpotReflection{h.x_px, h.y_px, writer_.reflection_sigma_px, writer_.reflection_energy},
      camera_,
      0);
  EXPECT_EQ(truth.channels, (std::vector<std::string>{"B", "G", "R"}));
  EXPECT_EQ(truth.at(5, 7, 2), expected.at(5, 7, 0));
}

TEST_F(SweepWriterTest, OutputIsBitIdenticalForOneAndTwoThreads) {
  camera_.output = ExrPixelType::kHalf;
  Write("one", 1, DipoleRenderer{});
  Write("two", 2, DipoleRenderer{});
  int files = 0;
  for (const auto& e : fs::recursive_directory_iterator(root_ / "one")) {
    if (!e.is_regular_file()) continue;
    const fs::path rel = fs::relative(e.path(), root_ / "one");
    ASSERT_TRUE(fs::exists(root_ / "two" / rel)) << rel;
    EXPECT_EQ(Slurp(e.path()), Slurp(root_ / "two" / rel)) << rel;
    ++files;
  }
  const int expected = static_cast<int>(PlanSweep(options_).frames.size()) + 4 + 3;
  EXPECT_EQ(files, expected);
  // And the noise differs between seeds.
  writer_.seed = 99;
  Write("other", 2, DipoleRenderer{});
  EXPECT_NE(Slurp(root_ / "one" / "frames" / "000001.exr"),
            Slurp(root_ / "other" / "frames" / "000001.exr"));
}

TEST_F(SweepWriterTest, AFailingRenderLeavesNothingBehind) {
  std::atomic<int> calls{0};
  auto failing = [&](double x, double y, uint64_t seed) {
    if (++calls == 7) throw std::runtime_error("renderer broke");
    return DipoleRenderer{}(x, y, seed);
  };
  EXPECT_THROW(Write("broken", 2, failing), std::runtime_error);
  EXPECT_TRUE(Entries().empty());
  // A frame of the wrong size is a logic error, and leaves nothing either.
  EXPECT_THROW(Write("small", 1, DipoleRenderer{8, 8}), std::logic_error);
  EXPECT_TRUE(Entries().empty());
}

TEST_F(SweepWriterTest, AnExistingSweepIsKeptUnlessOverwriteIsOn) {
  fs::create_directories(root_ / "sweep");
  std::ofstream(root_ / "sweep" / "mine.txt") << "keep";
  std::atomic<int> calls{0};
  EXPECT_THROW(Write("sweep", 1, DipoleRenderer{20, 16, &calls}), ConfigError);
  EXPECT_EQ(calls.load(), 0);  // refused before any work
  EXPECT_TRUE(fs::exists(root_ / "sweep" / "mine.txt"));
  writer_.overwrite = true;
  Write("sweep", 1, DipoleRenderer{});
  EXPECT_FALSE(fs::exists(root_ / "sweep" / "mine.txt"));
  EXPECT_TRUE(fs::exists(root_ / "sweep" / "sweep.yaml"));
  EXPECT_EQ(Entries(), std::vector<std::string>{"sweep"});
  // An empty folder is fine without overwrite.
  fs::create_directories(root_ / "empty");
  writer_.overwrite = false;
  EXPECT_NO_THROW(Write("empty", 1, DipoleRenderer{}));
}

TEST_F(SweepWriterTest, StopFlagAndTruthHookAndProgress) {
  std::atomic<bool> stop{false};
  std::atomic<int> calls{0};
  writer_.stop = &stop;
  auto stopping = [&](double x, double y, uint64_t seed) {
    if (++calls == 3) stop = true;
    return DipoleRenderer{}(x, y, seed);
  };
  SweepWriterOptions w = writer_;
  const SweepPlan plan = PlanSweep(options_);
  const SweepWriteSummary stopped = WriteSweep((root_ / "s").string(),
                                               plan,
                                               camera_,
                                               SweepManifestFor(plan, camera_, {"R", "G", "B"}),
                                               stopping,
                                               w);
  EXPECT_TRUE(stopped.stopped);
  EXPECT_TRUE(Entries().empty());

  stop = false;
  w.add_truth = [](const std::string& truth_dir) {
    std::ofstream(fs::path(truth_dir) / "volume.txt") << "truth";
  };
  int last_done = 0, last_total = 0;
  const SweepWriteSummary s = WriteSweep((root_ / "s").string(),
                                         plan,
                                         camera_,
                                         SweepManifestFor(plan, camera_, {"R", "G", "B"}),
                                         DipoleRenderer{},
                                         w,
                                         [&](int done, int total) {
                                           EXPECT_EQ(done, last_done + 1);
                                           last_done = done;
                                           last_total = total;
                                         });
  EXPECT_FALSE(s.stopped);
  EXPECT_EQ(last_done, last_total);
  EXPECT_EQ(last_total, s.frames + s.heldout);
  EXPECT_EQ(Slurp(root_ / "s" / "truth" / "volume.txt"), "truth");

  // A stop while the truth hook runs (the truth images are long) leaves nothing either.
  w.add_truth = [&](const std::string& truth_dir) {
    std::ofstream(fs::path(truth_dir) / "diffuse.txt") << "half done";
    stop = true;
  };
  const SweepWriteSummary late = WriteSweep((root_ / "t").string(),
                                            plan,
                                            camera_,
                                            SweepManifestFor(plan, camera_, {"R", "G", "B"}),
                                            DipoleRenderer{},
                                            w);
  EXPECT_TRUE(late.stopped);
  EXPECT_FALSE(fs::exists(root_ / "t"));
  EXPECT_EQ(Entries(), std::vector<std::string>{"s"});  // no hidden temporary either
}

}  // namespace
}  // namespace lucent
