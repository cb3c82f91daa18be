// A sweep with adversarial content through `lucent fit` end to end: hot pixels, a frame with two
// spots, saturated rows, a region of zeros, an extreme over- and under-exposure. Nothing may be
// lost but what is reported as skipped: every frame is listed by `lucent export spots` with a
// status, the counts of the fit's summary line add up to the frames, every used frame's pixel is
// lit and fitted, the frames whose damage the detector can see past are used with their spot in
// the right place, and the others are skipped for the reason that fits them. The last two tests
// hold two detector bugs this sweep found, fixed since: a frame with two spots whose glows touch
// was used as one spot, and saturated rows were taken for the spot.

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
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

namespace lucent {
namespace {

namespace fs = std::filesystem;
using testing::ErrorLines;
using ::testing::HasSubstr;
using testing::RunLucent;
using testing::RunResult;

// Values at or above this are saturated (the camera of the test sweep clips there).
constexpr double kSaturation = 50.0;
// A spot the detector located despite the damage lies this close to where the plan put it.
constexpr double kMaxSpotErrorPx = 0.15;

// The frames of the sweep that get damaged, each at a different, interior spot.
struct Damage {
  int hot_pixels = -1;
  int two_spots = -1;
  int saturated_rows = -1;
  int zero_region = -1;
  int over_exposed = -1;
  int under_exposed = -1;
};

// The damaged sweep, fitted and exported.
struct AdversarialRun {
  testing::TestSweep sweep;
  Damage damage;
  // `lucent fit` and the rows of `lucent export spots` by frame index (frame, x, y, status).
  RunResult fit;
  std::map<int, std::vector<std::string>> rows;
  std::map<std::string, int> count;
  // What became of each damaged frame, for the messages.
  std::string outcome;

  const SweepFrame& Planned(int k) const { return sweep.plan.frames[k]; }
  const std::string& Status(int k) const { return rows.at(k)[3]; }
  double X(int k) const { return std::stod(rows.at(k)[1]); }
  double Y(int k) const { return std::stod(rows.at(k)[2]); }
};

class AdversarialTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = testing::FreshTempDir(std::string("adversarial_") +
                                  ::testing::UnitTest::GetInstance()->current_test_info()->name());
    config_ = (fs::path(root_) / "fit.yaml").string();
    std::ofstream(config_) << "variants: [iso_shared, iso_channel]\n";
    run_ = (fs::path(root_) / "RUN.h5").string();
  }
  void TearDown() override { fs::remove_all(root_); }

  // Writes the 12 x 12 test sweep, damages six frames, fits and exports.
  AdversarialRun Run();

  std::string root_;
  std::string config_;
  std::string run_;
};

Frame Read(const testing::TestSweep& s, int k) {
  return ReadExrFrame(s.manifest.frames[k], s.manifest.channels);
}

void Write(const testing::TestSweep& s, int k, const Frame& f) {
  WriteExrFrame(s.manifest.frames[k], f);
}

// Pixel (x, y) of every channel set to v.
void SetPixel(Frame* f, int x, int y, float v) {
  for (int ch = 0; ch < f->num_channels(); ++ch) f->at(x, y, ch) = v;
}

AdversarialRun AdversarialTest::Run() {
  AdversarialRun a;
  testing::TestSweepOptions o = testing::SmallMarbleSweep(false);
  o.scene.width = 12;
  o.scene.height = 12;
  o.plan.heldout = 1;
  o.camera.saturation = kSaturation;
  a.sweep = testing::WriteTestSweep((fs::path(root_) / "sweep").string(), o);
  const testing::TestSweep& s = a.sweep;
  const int width = s.plan.width_px, height = s.plan.height_px;

  // Frames with interior spots (3 px from every border), spread over the sweep.
  std::vector<int> interior;
  for (const SweepFrame& f : s.plan.frames)
    if (f.has_spot && f.x_px > 3 && f.x_px < width - 3 && f.y_px > 3 && f.y_px < height - 3)
      interior.push_back(f.index);
  EXPECT_GE(interior.size(), 12u);
  if (interior.size() < 12u) return a;
  Damage& d = a.damage;
  d.hot_pixels = interior[0];
  d.two_spots = interior[2];
  d.saturated_rows = interior[4];
  d.zero_region = interior[6];
  d.over_exposed = interior[8];
  d.under_exposed = interior[10];
  auto spot = [&](int k) { return s.plan.frames[k]; };
  // A pixel column and row far from the frame's spot.
  auto far_x = [&](int k) { return spot(k).x_px < width / 2 ? width - 2 : 1; };
  auto far_y = [&](int k) { return spot(k).y_px < height / 2 ? height - 2 : 1; };

  {  // Hot pixels: three isolated pixels far brighter than the spot (not saturated).
    Frame f = Read(s, d.hot_pixels);
    SetPixel(&f, far_x(d.hot_pixels), far_y(d.hot_pixels), 30.0f);
    SetPixel(&f, far_x(d.hot_pixels), height / 2, 30.0f);
    SetPixel(&f, width / 2, far_y(d.hot_pixels), 30.0f);
    Write(s, d.hot_pixels, f);
  }
  {  // Two spots: the frame of another spot more than 5 px away added in.
    Frame f = Read(s, d.two_spots);
    int other = -1;
    for (int k : interior)
      if (std::hypot(spot(k).x_px - spot(d.two_spots).x_px, spot(k).y_px - spot(d.two_spots).y_px) >
          5.0)
        other = k;
    EXPECT_GE(other, 0);
    if (other >= 0) {
      const Frame g = Read(s, other);
      for (size_t i = 0; i < f.pixels.size(); ++i) f.pixels[i] += g.pixels[i];
      Write(s, d.two_spots, f);
    }
  }
  {  // Saturated rows: the two rows farthest from the spot clipped at the saturation.
    Frame f = Read(s, d.saturated_rows);
    const int y = far_y(d.saturated_rows);
    for (int x = 0; x < width; ++x)
      for (int row : {y, y + (y == 1 ? -1 : 1)})
        SetPixel(&f, x, row, static_cast<float>(kSaturation));
    Write(s, d.saturated_rows, f);
  }
  {  // A region of zeros: a 4 x 4 block of dead pixels in the far corner.
    Frame f = Read(s, d.zero_region);
    const int x0 = far_x(d.zero_region) == 1 ? 0 : width - 4;
    const int y0 = far_y(d.zero_region) == 1 ? 0 : height - 4;
    for (int y = y0; y < y0 + 4; ++y)
      for (int x = x0; x < x0 + 4; ++x) SetPixel(&f, x, y, 0.0f);
    Write(s, d.zero_region, f);
  }
  {  // Over-exposed 1000x: a saturated plateau over most of the frame.
    Frame f = Read(s, d.over_exposed);
    for (float& v : f.pixels) v = std::min<float>(1000.0f * v, kSaturation);
    Write(s, d.over_exposed, f);
  }
  {  // Under-exposed 1e-6x: nothing above the noise.
    Frame f = Read(s, d.under_exposed);
    for (float& v : f.pixels) v *= 1e-6f;
    Write(s, d.under_exposed, f);
  }

  a.fit = RunLucent({"fit", s.dir, "--out", run_, "--config", config_});
  const std::string csv = (fs::path(root_) / "spots.csv").string();
  const RunResult e = RunLucent({"export", run_, "spots", "--out", csv});
  EXPECT_EQ(e.exit_code, 0) << e;
  for (const std::vector<std::string>& row : testing::ReadCsv(csv))
    if (row.size() >= 4 && row[0] != "frame") a.rows[std::stoi(row[0])] = row;
  for (const auto& [k, row] : a.rows) ++a.count[row[3]];
  for (const auto& [name, k] : {std::pair{"hot pixels", d.hot_pixels},
                                std::pair{"two spots", d.two_spots},
                                std::pair{"saturated rows", d.saturated_rows},
                                std::pair{"zero region", d.zero_region},
                                std::pair{"over-exposed", d.over_exposed},
                                std::pair{"under-exposed", d.under_exposed}}) {
    std::ostringstream line;
    line << name << ": frame " << k << " planned at " << spot(k) << ", exported as ";
    if (a.rows.count(k))
      line << a.rows[k][1] << "," << a.rows[k][2] << " " << a.rows[k][3];
    else
      line << "(not listed)";
    a.outcome += line.str() + "\n";
  }
  return a;
}

TEST_F(AdversarialTest, NothingIsLostButWhatIsReportedAsSkipped) {
  const AdversarialRun a = Run();
  SCOPED_TRACE(a.outcome);
  ASSERT_EQ(a.fit.exit_code, 0) << a.fit;
  EXPECT_TRUE(ErrorLines(a.fit.err).empty()) << a.fit;
  const Damage& d = a.damage;
  const int pixels = a.sweep.plan.width_px * a.sweep.plan.height_px;

  // Every frame is listed with a status, and the statuses account for every frame.
  ASSERT_EQ(a.rows.size(), a.sweep.manifest.frames.size());
  int accounted = 0;
  for (const char* status : {"used",
                             "superseded",
                             "no_spot",
                             "multiple_spots",
                             "saturated_blob",
                             "unreadable",
                             "bad_data",
                             "outside"})
    accounted += a.count.count(status) ? a.count.at(status) : 0;
  EXPECT_EQ(accounted, static_cast<int>(a.rows.size()));

  // What the detector can see past is used, with its spot where the plan put it.
  for (int k : {d.hot_pixels, d.zero_region}) {
    ASSERT_EQ(a.Status(k), "used") << "frame " << k;
    EXPECT_NEAR(a.X(k), a.Planned(k).x_px, kMaxSpotErrorPx) << "frame " << k;
    EXPECT_NEAR(a.Y(k), a.Planned(k).y_px, kMaxSpotErrorPx) << "frame " << k;
  }
  // No light, no spot; a saturated plateau over the frame is skipped as one reason or the other.
  EXPECT_EQ(a.Status(d.under_exposed), "no_spot");
  EXPECT_THAT(a.Status(d.over_exposed), ::testing::AnyOf("no_spot", "saturated_blob"));

  // The summary line says the same: each lit pixel has exactly one used frame, every used
  // frame's pixel is lit, and the skips are counted.
  const int used = a.count.count("used") ? a.count.at("used") : 0;
  EXPECT_THAT(a.fit.err,
              HasSubstr(std::to_string(used) + " used, " +
                        std::to_string(a.count.count("superseded") ? a.count.at("superseded") : 0) +
                        " superseded"))
      << a.fit;
  EXPECT_THAT(a.fit.err,
              HasSubstr(std::to_string(used) + " of " + std::to_string(pixels) + " pixels lit"))
      << a.fit;
  EXPECT_THAT(
      a.fit.err,
      HasSubstr(std::to_string(a.count.count("no_spot") ? a.count.at("no_spot") : 0) + " no spot"))
      << a.fit;

  // Every lit point holds a fit of every variant: none failed, none lost.
  const RunFile run = RunFile::OpenReadOnly(run_);
  const std::vector<VariantSummary> summary = run.ReadSummary();
  ASSERT_EQ(summary.size(), 2u);
  for (const VariantSummary& v : summary) {
    EXPECT_EQ(v.num_fitted + v.num_interpolated, used) << v;
    EXPECT_EQ(v.num_failed, 0) << v;
    for (double e : v.mean_log_error) EXPECT_TRUE(std::isfinite(e)) << v;
  }
}

// Two spots whose glows overlap above second_spot_ratio of the peak form ONE connected blob; the
// frame was "used" with its centre pulled towards the second spot (0.1-0.2 px) and its samples
// holding the second spot's light. The detector now looks for a second peak inside the blob
// (SpotDetectorOptions::second_spot_dip).
TEST_F(AdversarialTest, AFrameWithTwoSpotsIsSkipped) {
  const AdversarialRun a = Run();
  SCOPED_TRACE(a.outcome);
  ASSERT_EQ(a.fit.exit_code, 0) << a.fit;
  EXPECT_EQ(a.Status(a.damage.two_spots), "multiple_spots");
  EXPECT_THAT(a.fit.err, HasSubstr("1 several spots")) << a.fit;
}

// Two saturated rows far from the spot were taken for a saturated spot (a 24 px plateau, under
// max_saturated_area_px): the frame's spot was put on the rows, and the frame then counted as
// "superseded", lost without a skip reason. Saturated lines are now bad pixels
// (SpotDetectorOptions::max_saturated_elongation) and the true spot is found.
TEST_F(AdversarialTest, SaturatedRowsDoNotMoveTheSpot) {
  const AdversarialRun a = Run();
  SCOPED_TRACE(a.outcome);
  ASSERT_EQ(a.fit.exit_code, 0) << a.fit;
  const int k = a.damage.saturated_rows;
  EXPECT_THAT(a.Status(k), ::testing::AnyOf("used", "saturated_blob"));
  if (a.Status(k) == "used") {
    EXPECT_NEAR(a.X(k), a.Planned(k).x_px, kMaxSpotErrorPx);
    EXPECT_NEAR(a.Y(k), a.Planned(k).y_px, kMaxSpotErrorPx);
  }
}

}  // namespace
}  // namespace lucent
