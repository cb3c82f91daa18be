// The spot detector through `lucent fit`, on sweeps it was not tuned on (issue 13, item 2: "<=
// 0.05 px RMS on interior unsaturated spots, <= 0.08 px on border and saturated spots; a spot
// whose centre lies outside the field is skipped as `outside`"). Each analytic scene of kScenes
// (docs/analytic.md: a Gaussian beam of sigma 0.6 px reflected at its physical strength, a few
// times the glow around it, the brightest spots saturating) is shrunk to another field size and
// simulated with a seed none of the detector's choices was measured on (`lucent synth`), fitted
// with the default config (`lucent fit`, which estimates the beam's sigma and its least
// reflection by the edge from frames spread over the sweep),
// and the spots the run file holds (`lucent export RUN spots`) are compared with truth/spots.csv.
// A spot is "border" when its true centre lies within kBorderPx of an edge (as
// nodes/spot_detector_test.cc splits them), "saturated" when its frame has a value at or above
// the sweep's saturation.
#include "storage/exr_io.h"
#include "storage/sweep_manifest.h"
#include "tests/run_lucent.h"
#include "tests/scene_fixture.h"
#include "tests/sweep_fixture.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <string>
#include <vector>

namespace lucent {
namespace {

namespace fs = std::filesystem;
using testing::RunResult;

// A scene: its file (relative to the source tree), the field it is shrunk to and the seed it is
// simulated with.
struct AccuracyScene {
  const char* path;
  int field_px;
  unsigned seed;
};

// Sizes and seeds that none of the detector's choices was measured on (those were: the shipped
// scenes at 32 px, seeds 3-11, and 18-30 px sweeps of seeds 7-59, docs/performance.md); the
// veined marble, whose glow is the least point-symmetric, twice.
constexpr AccuracyScene kScenes[] = {
    {"configs/scenes/analytic_marble.yaml", 30, 67},
    {"configs/scenes/analytic_marble.yaml", 24, 61},
    {"configs/scenes/analytic_fruit.yaml", 22, 71},
    {"configs/scenes/analytic_isotropic.yaml", 26, 73},
};

// Issue 13's targets (px RMS).
constexpr double kInteriorRmsPx = 0.05;
constexpr double kBorderRmsPx = 0.08;
constexpr double kSaturatedRmsPx = 0.08;
// A true centre within this many pixels of an edge is a border spot.
constexpr double kBorderPx = 2.0;
// At most this share of the frames whose spot lies in the field may be refused (any status):
// a spot the detector cannot tell from its glow is skipped, never misplaced, but skipping many
// would leave the fit without lit points.
constexpr double kMaxRefusedShare = 0.01;

// Squared errors of one group of spots.
struct Errors {
  int count = 0;
  double sum_sq_px = 0.0;
  double max_px = 0.0;
  void Add(double dx, double dy) {
    ++count;
    sum_sq_px += dx * dx + dy * dy;
    max_px = std::max(max_px, std::hypot(dx, dy));
  }
  double rms_px() const { return count > 0 ? std::sqrt(sum_sq_px / count) : 0.0; }
};

std::ostream& operator<<(std::ostream& os, const Errors& e) {
  return os << e.rms_px() << " px RMS over " << e.count << " spots (max " << e.max_px << ")";
}

class SpotAccuracyTest : public ::testing::TestWithParam<AccuracyScene> {};

TEST_P(SpotAccuracyTest, FitPlacesPhysicalSpotsWithinTargets) {
  const AccuracyScene& scene = GetParam();
  const std::string name = fs::path(scene.path).stem().string() + "_" +
                           std::to_string(scene.field_px) + "px_seed" + std::to_string(scene.seed);
  const fs::path dir = testing::FreshTempDir("spot_accuracy_" + name);
  const fs::path scene_path = dir / "scene.yaml";
  std::ofstream(scene_path) << testing::YamlText(
      testing::ShrunkScene(scene.path, scene.field_px, scene.seed));
  const std::string sweep = (dir / "sweep").string();
  const std::string spots = (dir / "spots.csv").string();
  RunResult r = testing::RunLucent({"synth", scene_path.string(), "--out", sweep});
  ASSERT_EQ(r.exit_code, 0) << r;
  // The default fit.
  {
    const std::string& label = name;
    const std::string run = (dir / "run.h5").string();
    r = testing::RunLucent({"fit", sweep, "--out", run});
    ASSERT_EQ(r.exit_code, 0) << r;
    // The sweep's beam sigma (0.6 px) and its least reflection were estimated, not left to each
    // frame: "beam sigma 0.6xx px (estimated), reflection >= F (estimated); ".
    EXPECT_NE(r.err.find("beam sigma 0.6"), std::string::npos) << r.err;
    const std::string flux = " px (estimated), reflection >= ";
    const size_t at = r.err.find(flux);
    ASSERT_NE(at, std::string::npos) << r.err;
    EXPECT_EQ(r.err.find(" (estimated); ", at + flux.size()),
              r.err.find_first_of(" ", at + flux.size()))
        << r.err;
    r = testing::RunLucent({"export", run, "spots", "--out", spots});
    ASSERT_EQ(r.exit_code, 0) << r;

    const SweepManifest manifest = LoadSweepManifest(sweep);
    ASSERT_TRUE(manifest.saturation.has_value());
    // truth/spots.csv: frame,x_px,y_px (frames with one spot in the field); truth/bad_frames.csv:
    // frame,kind,object,x_px,y_px (kind off_field: one spot beyond the field).
    // (kind decoy: a glint, and in every second such frame a laser spot, then in the same file.)
    std::map<int, std::pair<double, double>> truth, beyond, glint;
    std::map<int, int> laser_spots;  // per frame of bad_frames.csv, its laser spots
    for (const std::vector<std::string>& row : testing::ReadCsv(sweep + "/truth/spots.csv"))
      if (row.size() == 3 && row[0] != "frame")
        truth[std::stoi(row[0])] = {std::stod(row[1]), std::stod(row[2])};
    for (const std::vector<std::string>& row : testing::ReadCsv(sweep + "/truth/bad_frames.csv")) {
      if (row.size() != 5 || row[0] == "frame") continue;
      const int frame = std::stoi(row[0]);
      laser_spots[frame] += row[2] == "spot";
      if (row[1] == "off_field") beyond[frame] = {std::stod(row[3]), std::stod(row[4])};
      if (row[1] == "decoy" && row[2] == "glint")
        glint[frame] = {std::stod(row[3]), std::stod(row[4])};
    }
    std::erase_if(glint, [&](const auto& g) { return laser_spots[g.first] > 0; });
    ASSERT_FALSE(truth.empty());
    ASSERT_FALSE(beyond.empty());
    ASSERT_FALSE(glint.empty());
    // The export: frame,x_px,y_px,status,name,reason.
    std::map<int, std::vector<std::string>> found;
    for (const std::vector<std::string>& row : testing::ReadCsv(spots))
      if (row.size() >= 4 && row[0] != "frame") found[std::stoi(row[0])] = row;
    ASSERT_EQ(found.size(), manifest.frames.size());

    // A located spot is used or superseded (by a better-centred frame of the same pixel).
    const auto located = [](const std::string& status) {
      return status == "used" || status == "superseded";
    };
    const double w = scene.field_px, h = scene.field_px;
    Errors interior, border, saturated;
    int in_field = 0;
    std::map<std::string, int> refused;  // in-field spots not located, by status
    for (const auto& [frame, xy] : truth) {
      const auto [x, y] = xy;
      ASSERT_TRUE(found.count(frame)) << frame;
      ASSERT_TRUE(x >= 0.0 && y >= 0.0 && x <= w && y <= h) << frame << ": " << x << ", " << y;
      const std::vector<std::string>& row = found[frame];
      const std::string& status = row[3];
      ++in_field;
      if (!located(status)) {
        ++refused[status];
        continue;
      }
      const double dx = std::stod(row[1]) - x, dy = std::stod(row[2]) - y;
      const Frame image = ReadExrFrame(manifest.frames[frame], manifest.channels);
      const bool is_saturated = std::any_of(image.pixels.begin(), image.pixels.end(), [&](float v) {
        return v >= *manifest.saturation;
      });
      const bool is_border = std::min({x, y, w - x, h - y}) < kBorderPx;
      (is_saturated ? saturated : is_border ? border : interior).Add(dx, dy);
    }
    int refused_total = 0;
    for (const auto& [status, n] : refused) {
      std::cout << label << ": " << n << " in-field spots refused as " << status << "\n";
      refused_total += n;
    }
    // A spot beyond the field, only its glow inside, is skipped as outside, not placed by the edge.
    int beyond_located = 0;
    for (const auto& [frame, xy] : beyond) {
      ASSERT_TRUE(found.count(frame)) << frame;
      const std::vector<std::string>& row = found[frame];
      if (located(row[3])) {
        ++beyond_located;
        std::cout << label << ": frame " << frame << " at (" << xy.first << ", " << xy.second
                  << "), beyond the field, was located at (" << row[1] << ", " << row[2] << ")\n";
      } else {
        EXPECT_EQ(row[3], "outside") << label << ": frame " << frame;
      }
    }
    // A stray glint without the laser (no reflection of the beam, no glow) is no laser spot.
    int glints_located = 0;
    for (const auto& [frame, xy] : glint) {
      ASSERT_TRUE(found.count(frame)) << frame;
      const std::vector<std::string>& row = found[frame];
      if (!located(row[3])) continue;
      ++glints_located;
      std::cout << label << ": frame " << frame << ", a glint at (" << xy.first << ", " << xy.second
                << ") without the laser, was located at (" << row[1] << ", " << row[2] << ")\n";
    }
    std::cout << label << ": interior " << interior << "; border " << border << "; saturated "
              << saturated << "; " << beyond_located << " of " << beyond.size()
              << " spots beyond the field located, " << glints_located << " of " << glint.size()
              << " glints\n";
    EXPECT_EQ(glints_located, 0) << label;
    // Enough spots of each kind for the RMS to mean something.
    ASSERT_GT(interior.count, 100) << label;
    ASSERT_GT(border.count, 20) << label;
    EXPECT_LT(interior.rms_px(), kInteriorRmsPx) << label << ": " << interior;
    EXPECT_LT(border.rms_px(), kBorderRmsPx) << label << ": " << border;
    if (saturated.count > 0) {
      EXPECT_LT(saturated.rms_px(), kSaturatedRmsPx) << label << ": " << saturated;
    }
    EXPECT_LE(refused_total, kMaxRefusedShare * in_field)
        << label << ": " << refused_total << " of " << in_field;
    EXPECT_EQ(beyond_located, 0) << label;
  }
  fs::remove_all(dir);
}

INSTANTIATE_TEST_SUITE_P(Scenes,
                         SpotAccuracyTest,
                         ::testing::ValuesIn(kScenes),
                         [](const ::testing::TestParamInfo<AccuracyScene>& info) {
                           return fs::path(info.param.path).stem().string() + "_" +
                                  std::to_string(info.param.field_px) + "px";
                         });

}  // namespace
}  // namespace lucent
