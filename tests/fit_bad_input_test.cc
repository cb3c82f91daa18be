// The bad input of SPEC.md §5 through the `lucent fit` binary. Single bad frames (truncated,
// NaN/Inf pixels, another data window, no spot) are skipped and counted and the run succeeds;
// everything else is refused with exit status 1 (the data) or 2 (the config) and one message
// `lucent: error: fit: WHERE: WHAT` naming the file or key, and leaves no run file behind (or an
// existing one byte-identical). None crashes or hangs (ctest's TIMEOUT guards the hang).

#include "storage/exr_io.h"
#include "storage/run_file.h"
#include "tests/run_lucent.h"
#include "tests/sweep_fixture.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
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
using testing::ReadBytes;
using testing::RunLucent;
using testing::RunResult;

constexpr char kConfig[] = "variants: [iso_shared]\n";
constexpr int kExitBadData = 1;
constexpr int kExitUsage = 2;

// A manifest as a user writes it, for the tests that break it.
constexpr char kManifest[] =
    "format: lucent-sweep/1\n"
    "pixel_pitch_mm: 0.1\n"
    "channels: [R, G, B]\n"
    "frames: frames/*.exr\n"
    "noise_floor: 0.0002\n"
    "saturation: 1000\n";

class FitBadInputTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = testing::FreshTempDir(std::string("fit_bad_input_") +
                                  ::testing::UnitTest::GetInstance()->current_test_info()->name());
    config_ = (fs::path(root_) / "fit.yaml").string();
    std::ofstream(config_) << kConfig;
    run_ = (fs::path(root_) / "RUN.h5").string();
  }
  void TearDown() override { fs::remove_all(root_); }

  // A 12 x 12 sweep of the test generator with one blank frame.
  testing::TestSweep Sweep(const std::string& name = "sweep") {
    testing::TestSweepOptions o = testing::SmallMarbleSweep(false);
    o.scene.width = 12;
    o.scene.height = 12;
    o.plan.heldout = 1;
    o.plan.blank_frames = 1;
    return testing::WriteTestSweep((fs::path(root_) / name).string(), o);
  }
  RunResult Fit(const std::string& sweep, const std::vector<std::string>& extra = {}) {
    std::vector<std::string> args = {"fit", sweep, "--out", run_, "--config", config_};
    args.insert(args.end(), extra.begin(), extra.end());
    return RunLucent(args);
  }
  // A refusal: the exit status, one message of the form "lucent: error: fit: ..." holding every
  // `names`, and no run file or half-made one left (unless `run_before` says what was there).
  void ExpectRefused(const RunResult& r,
                     int exit_code,
                     const std::vector<std::string>& names,
                     const std::string* run_before = nullptr) {
    EXPECT_EQ(r.exit_code, exit_code) << r;
    const std::vector<std::string> errors = ErrorLines(r.err);
    ASSERT_EQ(errors.size(), 1u) << r;
    EXPECT_THAT(errors[0], ::testing::StartsWith("lucent: error: fit: ")) << r;
    for (const std::string& n : names) EXPECT_THAT(errors[0], HasSubstr(n)) << r;
    if (run_before) {
      EXPECT_EQ(ReadBytes(run_), *run_before) << "the existing file at --out was changed";
    } else {
      EXPECT_FALSE(fs::exists(run_)) << "a refused run left " << run_;
    }
    EXPECT_FALSE(fs::exists(run_ + ".partial"));
  }
  // A run that skipped bad frames: it succeeds, and the summary line counts them.
  void ExpectSkipped(const RunResult& r, const std::string& count) {
    EXPECT_EQ(r.exit_code, 0) << r;
    EXPECT_TRUE(ErrorLines(r.err).empty()) << r;
    EXPECT_THAT(r.err, HasSubstr(count)) << r;
    EXPECT_NO_THROW(RunFile::OpenReadOnly(run_));
  }
  // Status of frame `index` in `lucent export RUN spots`.
  std::string ExportedStatus(int index) {
    const std::string csv = (fs::path(root_) / "spots.csv").string();
    const RunResult r = RunLucent({"export", run_, "spots", "--out", csv});
    EXPECT_EQ(r.exit_code, 0) << r;
    for (const std::vector<std::string>& row : testing::ReadCsv(csv))
      if (row.size() >= 4 && row[0] == std::to_string(index)) return row[3];
    return "(not listed)";
  }
  // The index of a frame with a spot that no other frame repeats, away from frame 0.
  static int SpotFrame(const testing::TestSweep& s) {
    for (const SweepFrame& f : s.plan.frames)
      if (f.index >= 5 && f.has_spot) return f.index;
    return -1;
  }
  static void WriteText(const std::string& path, const std::string& text) {
    std::ofstream(path, std::ios::binary | std::ios::trunc) << text;
  }

  std::string root_;
  std::string config_;
  std::string run_;
};

TEST_F(FitBadInputTest, ATruncatedFrameIsSkippedAndCounted) {
  const testing::TestSweep s = Sweep();
  const int k = SpotFrame(s);
  const std::string frame = s.manifest.frames[k];
  fs::resize_file(frame, fs::file_size(frame) / 2);
  ExpectSkipped(Fit(s.dir), "1 unreadable");
  EXPECT_EQ(ExportedStatus(k), "unreadable");
}

TEST_F(FitBadInputTest, ATruncatedFirstFrameIsSkippedAndCounted) {
  const testing::TestSweep s = Sweep();
  const std::string frame = s.manifest.frames[0];
  fs::resize_file(frame, 100);
  ExpectSkipped(Fit(s.dir), "1 unreadable");
  EXPECT_EQ(ExportedStatus(0), "unreadable");
}

TEST_F(FitBadInputTest, AFrameWithNanAndInfPixelsIsSkippedAndCounted) {
  const testing::TestSweep s = Sweep();
  const int k = SpotFrame(s);
  Frame f = ReadExrFrame(s.manifest.frames[k], s.manifest.channels);
  for (size_t i = 0; i < f.pixels.size(); i += 7)
    f.pixels[i] =
        (i % 2) ? std::numeric_limits<float>::quiet_NaN() : std::numeric_limits<float>::infinity();
  WriteExrFrame(s.manifest.frames[k], f);
  ExpectSkipped(Fit(s.dir), "1 bad data");
  EXPECT_EQ(ExportedStatus(k), "bad_data");
}

TEST_F(FitBadInputTest, AFrameWithAnotherDataWindowIsSkippedAndCounted) {
  const testing::TestSweep s = Sweep();
  const int k = SpotFrame(s);
  Frame f = ReadExrFrame(s.manifest.frames[k], s.manifest.channels);
  f.origin_x = 3;
  f.origin_y = -2;
  WriteExrFrame(s.manifest.frames[k], f);
  ExpectSkipped(Fit(s.dir), "1 bad data");
  EXPECT_EQ(ExportedStatus(k), "bad_data");
}

TEST_F(FitBadInputTest, AFirstFrameWithASmallerDataWindowIsSkippedNotTakenForTheField) {
  // The field is the window most frames share: the odd first frame (5 x 6 pixels) is skipped,
  // named with its window, and every other frame is fitted on the 12 x 12 field.
  const testing::TestSweep s = Sweep();
  const std::string first = s.manifest.frames[0];
  const Frame f = ReadExrFrame(first, s.manifest.channels);
  Frame small = Frame::Zeros(5, 6, s.manifest.channels);
  for (int y = 0; y < 6; ++y)
    for (int x = 0; x < 5; ++x)
      for (int ch = 0; ch < 3; ++ch) small.at(x, y, ch) = f.at(x, y, ch);
  WriteExrFrame(first, small);
  const RunResult r = Fit(s.dir);
  ExpectSkipped(r, "1 bad data");
  EXPECT_THAT(r.err,
              HasSubstr("fit: skipped frames/000000.exr: bad_data: data window 5 x 6 at (0, 0), "
                        "not the sweep's 12 x 12 at (0, 0)"))
      << r;
  EXPECT_EQ(ExportedStatus(0), "bad_data");
  const RunFile run = RunFile::OpenReadOnly(run_);
  EXPECT_EQ(run.info().width, 12);
  EXPECT_EQ(run.info().height, 12);
  int spots = 0;
  for (const FrameRecord& record : run.ReadFrames()) spots += record.status == FrameStatus::kSpot;
  int planned = 0;
  for (const SweepFrame& frame : s.plan.frames) planned += frame.has_spot && frame.index != 0;
  EXPECT_EQ(spots, planned);
}

TEST_F(FitBadInputTest, ADeclaredDataWindowIsTheField) {
  // sweep.yaml declares the window: a frame of another is skipped even where most frames are so.
  const testing::TestSweep s = Sweep();
  std::string text = kManifest;
  WriteText(SweepManifestPath(s.dir), text + "data_window: [0, 0, 11, 11]\n");
  const int k = SpotFrame(s);
  Frame f = ReadExrFrame(s.manifest.frames[k], s.manifest.channels);
  f.origin_x = 1;
  WriteExrFrame(s.manifest.frames[k], f);
  ExpectSkipped(Fit(s.dir), "1 bad data");
  EXPECT_EQ(ExportedStatus(k), "bad_data");
  // A declared window no frame has leaves nothing to fit: refused with one line (the run file
  // keeps the frames table, every frame skipped as bad_data with its window, for export).
  fs::remove(run_);
  WriteText(SweepManifestPath(s.dir), text + "data_window: [0, 0, 15, 15]\n");
  const RunResult none = Fit(s.dir);
  EXPECT_EQ(none.exit_code, kExitBadData) << none;
  ASSERT_EQ(ErrorLines(none.err).size(), 1u) << none;
  EXPECT_THAT(ErrorLines(none.err)[0], HasSubstr("no frame shows a laser spot")) << none;
  fs::remove(run_);
  // A malformed one is the manifest's fault, named by key.
  WriteText(SweepManifestPath(s.dir), text + "data_window: [0, 0, 11]\n");
  ExpectRefused(Fit(s.dir), kExitBadData, {"sweep.yaml", "data_window", "four integers"});
  WriteText(SweepManifestPath(s.dir), text + "data_window: [4, 0, 2, 11]\n");
  ExpectRefused(Fit(s.dir), kExitBadData, {"sweep.yaml", "data_window"});
}

TEST_F(FitBadInputTest, SkippedFramesAreListedByNameAndReason) {
  // A truncated frame and a frame missing a channel: the summary names each file and why, and
  // the run file keeps the reason (lucent export spots).
  const testing::TestSweep s = Sweep();
  std::vector<int> spot_frames;
  for (const SweepFrame& f : s.plan.frames)
    if (f.has_spot && f.index >= 3) spot_frames.push_back(f.index);
  ASSERT_GE(spot_frames.size(), 2u);
  const int truncated = spot_frames[0], missing = spot_frames[1];
  fs::resize_file(s.manifest.frames[truncated], fs::file_size(s.manifest.frames[truncated]) / 2);
  WriteExrFrame(s.manifest.frames[missing], ReadExrFrame(s.manifest.frames[missing], {"R", "G"}));
  const RunResult r = Fit(s.dir);
  ExpectSkipped(r, "1 unreadable, 1 bad data");
  auto name = [&](int index) {
    return fs::path(s.manifest.frames[index]).lexically_relative(s.dir).generic_string();
  };
  EXPECT_THAT(r.err, HasSubstr("fit: skipped " + name(truncated) + ": unreadable: ")) << r;
  EXPECT_THAT(r.err,
              HasSubstr("fit: skipped " + name(missing) +
                        ": bad_data: missing channel 'B' named in sweep.yaml (has G, R)"))
      << r;
  EXPECT_THAT(r.err, HasSubstr(": no_spot: no spot")) << r;  // the blank frame
  const RunFile run = RunFile::OpenReadOnly(run_);
  const std::vector<FrameRecord> frames = run.ReadFrames();
  EXPECT_EQ(frames[missing].reason, "missing channel 'B' named in sweep.yaml (has G, R)");
  EXPECT_FALSE(frames[truncated].reason.empty());
  EXPECT_EQ(frames[truncated].reason.find(s.manifest.frames[truncated]), std::string::npos)
      << "the reason repeats the path: " << frames[truncated].reason;
  const std::string csv = (fs::path(root_) / "spots.csv").string();
  ASSERT_EQ(RunLucent({"export", run_, "spots", "--out", csv}).exit_code, 0);
  const std::string text = ReadBytes(csv);
  EXPECT_THAT(text, HasSubstr("\"" + name(missing) + "\",\"missing channel 'B' named in"));
}

TEST_F(FitBadInputTest, ManySkippedFramesAreListedTenThenCounted) {
  const testing::TestSweep s = Sweep();
  int truncated = 0;
  for (const SweepFrame& f : s.plan.frames)
    if (f.has_spot && f.index >= 3 && truncated < 12) {
      fs::resize_file(s.manifest.frames[f.index], 64);
      ++truncated;
    }
  const RunResult r = Fit(s.dir);
  ExpectSkipped(r, "12 unreadable");
  int listed = 0;
  for (size_t at = r.err.find("fit: skipped "); at != std::string::npos;
       at = r.err.find("fit: skipped ", at + 1))
    ++listed;
  EXPECT_EQ(listed, 10) << r;
  EXPECT_THAT(r.err, HasSubstr("fit: ... and 3 more skipped frames")) << r;  // 12 + 1 blank
}

TEST_F(FitBadInputTest, AFrameWithoutASpotIsSkippedAndCounted) {
  const testing::TestSweep s = Sweep();
  int blank = -1;
  for (const SweepFrame& f : s.plan.frames)
    if (!f.has_spot) blank = f.index;
  ASSERT_GE(blank, 0);
  ExpectSkipped(Fit(s.dir), "1 no spot");
  EXPECT_EQ(ExportedStatus(blank), "no_spot");
}

TEST_F(FitBadInputTest, AFrameWhoseSpotLiesOutsideTheFieldIsSkippedAsOutside) {
  // A spot in the first column, its frame moved 2 px to the left: the spot's centre lies 1.5 px
  // beyond the edge and only its glow is in the frame. It must not be placed in the border pixel.
  const testing::TestSweep s = Sweep();
  int k = -1;
  for (const SweepFrame& f : s.plan.frames)
    if (f.has_spot && f.x_px < 1.0 && f.y_px > 4.0 && f.y_px < 8.0) k = f.index;
  ASSERT_GE(k, 0);
  const Frame f = ReadExrFrame(s.manifest.frames[k], s.manifest.channels);
  Frame moved = f;
  for (int y = 0; y < f.height; ++y)
    for (int x = 0; x < f.width; ++x)
      for (int ch = 0; ch < f.num_channels(); ++ch)
        moved.at(x, y, ch) = f.at(std::min(x + 2, f.width - 1), y, ch);
  WriteExrFrame(s.manifest.frames[k], moved);
  ExpectSkipped(Fit(s.dir), "1 outside");
  EXPECT_EQ(ExportedStatus(k), "outside");
  const std::vector<FrameRecord> frames = RunFile::OpenReadOnly(run_).ReadFrames();
  ASSERT_GT(frames.size(), static_cast<size_t>(k));
  EXPECT_EQ(frames[k].status, FrameStatus::kOutside) << frames[k];
  EXPECT_LT(frames[k].spot_x_px, 0.0) << frames[k];
}

TEST_F(FitBadInputTest, AChannelMissingFromEveryFrameIsRefused) {
  const testing::TestSweep s = Sweep();
  for (const std::string& path : s.manifest.frames)
    WriteExrFrame(path, ReadExrFrame(path, {"R", "G"}));
  ExpectRefused(Fit(s.dir), kExitBadData, {"000000.exr", "'B'"});
}

TEST_F(FitBadInputTest, AnEmptyFrameListIsRefused) {
  const testing::TestSweep s = Sweep();
  std::string text = kManifest;
  text.replace(text.find("frames/*.exr"), 12, "[]");
  WriteText(SweepManifestPath(s.dir), text);
  ExpectRefused(Fit(s.dir), kExitBadData, {"sweep.yaml", "frames"});
}

TEST_F(FitBadInputTest, AGlobThatMatchesNoFrameIsRefused) {
  const testing::TestSweep s = Sweep();
  std::string text = kManifest;
  text.replace(text.find("frames/*.exr"), 12, "frames/*.tiff");
  WriteText(SweepManifestPath(s.dir), text);
  ExpectRefused(Fit(s.dir), kExitBadData, {"sweep.yaml", "frames", "matches no file"});
}

TEST_F(FitBadInputTest, AMissingManifestIsRefused) {
  const testing::TestSweep s = Sweep();
  fs::remove(SweepManifestPath(s.dir));
  ExpectRefused(Fit(s.dir), kExitBadData, {"sweep.yaml"});
}

TEST_F(FitBadInputTest, AMalformedManifestIsRefused) {
  const testing::TestSweep s = Sweep();
  // Broken YAML, a mistyped value, an unknown key.
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"channels: [R, G, B]\n", "channels: [R, G, B\n"},
      {"pixel_pitch_mm: 0.1\n", "pixel_pitch_mm: a tenth\n"},
      {"saturation: 1000\n", "saturation: 1000\ncolour: red\n"},
  };
  for (const auto& [from, to] : cases) {
    std::string text = kManifest;
    text.replace(text.find(from), from.size(), to);
    WriteText(SweepManifestPath(s.dir), text);
    SCOPED_TRACE(to);
    std::vector<std::string> names = {"sweep.yaml"};
    if (to.find("pixel_pitch_mm") != std::string::npos) names.push_back("pixel_pitch_mm");
    if (to.find("colour") != std::string::npos) names.push_back("colour");
    ExpectRefused(Fit(s.dir), kExitBadData, names);
  }
}

TEST_F(FitBadInputTest, UnknownOrMistypedConfigKeysAreUsageErrors) {
  const testing::TestSweep s = Sweep();
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"variants: [iso_shared]\nfitting: {max_termz: 3}\n", "max_termz"},
      {"variants: [iso_shared]\nfitting: {max_terms: three}\n", "max_terms"},
      {"variantz: [iso_shared]\n", "variantz"},
      {"variants: [iso_sharp]\n", "iso_sharp"},
      {"variants: [iso_shared]\npipeline: {frames_in_flight: 0}\n", "frames_in_flight"},
  };
  for (const auto& [text, key] : cases) {
    SCOPED_TRACE(text);
    WriteText(config_, text);
    ExpectRefused(Fit(s.dir), kExitUsage, {"fit.yaml", key});
  }
}

TEST_F(FitBadInputTest, ResumeRefusesAFileThatIsNotARunFileAndLeavesItAlone) {
  const testing::TestSweep s = Sweep();
  const std::string text = "not a run file\n";
  WriteText(run_, text);
  ExpectRefused(Fit(s.dir, {"--resume"}), kExitBadData, {"RUN.h5"}, &text);

  // A real run file cut short is not HDF5 any more.
  fs::remove(run_);
  ASSERT_EQ(Fit(s.dir).exit_code, 0);
  fs::resize_file(run_, fs::file_size(run_) / 3);
  const std::string truncated = ReadBytes(run_);
  ExpectRefused(Fit(s.dir, {"--resume"}), kExitBadData, {"RUN.h5"}, &truncated);

  // Nothing there at all.
  fs::remove(run_);
  ExpectRefused(Fit(s.dir, {"--resume"}), kExitBadData, {"RUN.h5"});
}

TEST_F(FitBadInputTest, OutRefusesToReplaceAForeignFileWithoutForce) {
  const testing::TestSweep s = Sweep();
  const std::string text = "precious notes\n";
  WriteText(run_, text);
  ExpectRefused(Fit(s.dir), kExitBadData, {"RUN.h5"}, &text);
  const RunResult forced = Fit(s.dir, {"--force"});
  EXPECT_EQ(forced.exit_code, 0) << forced;
  EXPECT_NO_THROW(RunFile::OpenReadOnly(run_));
}

}  // namespace
}  // namespace lucent
