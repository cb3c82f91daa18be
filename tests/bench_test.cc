// `lucent bench --set smoke` end to end (seconds), so that the harness cannot rot: it writes
// bench.csv with the columns scripts/bench.sh and docs/performance.md rely on, every row of
// every setting with finite times, memory and errors, a Pareto front, the scaling curves, the
// markdown table and the PNG plot; and it refuses a set it does not know.

#include "tests/run_lucent.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

namespace lucent {
namespace {

using testing::ErrorLines;
using testing::Lines;
using testing::RunLucent;
using testing::RunResult;

std::filesystem::path TempDir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("lucent_bench_test_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  return dir;
}

std::string ReadFile(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// Splits one CSV line at commas (the bench's cells hold no commas, except quoted notes at the
// end of scaling.csv rows, which the callers do not read).
std::vector<std::string> Cells(const std::string& line) {
  std::vector<std::string> cells;
  std::string cell;
  std::istringstream in(line);
  while (std::getline(in, cell, ',')) cells.push_back(cell);
  if (!line.empty() && line.back() == ',') cells.push_back("");
  return cells;
}

bool IsFiniteNumber(const std::string& text) {
  if (text.empty()) return false;
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  return *end == '\0' && std::isfinite(v);
}

// The smoke set's three grid settings, one setting for each multi-variant preset's variant set
// (default and accurate) and configs/fit's three presets (bench_command.cc).
constexpr int kSmokeSettings = 8;

// The variants of a bench.csv cell (space-separated), sorted: the variant set.
std::vector<std::string> VariantSet(const std::string& cell) {
  std::vector<std::string> variants;
  std::istringstream in(cell);
  for (std::string v; in >> v;) variants.push_back(v);
  std::sort(variants.begin(), variants.end());
  return variants;
}

TEST(Bench, SmokeSetWritesFiniteRowsForEverySetting) {
  const auto dir = TempDir("smoke");
  const char* source = std::getenv("LUCENT_SOURCE_DIR");
  ASSERT_NE(source, nullptr) << "lucent_add_test sets LUCENT_SOURCE_DIR";
  const std::string presets = (std::filesystem::path(source) / "configs" / "fit").string();
  // A relative --out, as scripts/bench.sh passes (the child inherits the working directory).
  const std::filesystem::path cwd = std::filesystem::current_path();
  std::filesystem::create_directories(dir.parent_path());
  std::filesystem::current_path(dir.parent_path());
  const RunResult r = RunLucent({"bench",
                                 "--set",
                                 "smoke",
                                 "--out",
                                 dir.filename().string(),
                                 "--presets",
                                 presets,
                                 "--scipy",
                                 ""});
  std::filesystem::current_path(cwd);
  ASSERT_EQ(r.exit_code, 0) << r;
  EXPECT_TRUE(ErrorLines(r.err).empty()) << r;

  const std::vector<std::string> lines = Lines(ReadFile(dir / "bench.csv"));
  ASSERT_FALSE(lines.empty());
  const std::vector<std::string> header = Cells(lines[0]);
  const std::vector<std::string> expected = {"set",
                                             "sweep",
                                             "scene",
                                             "size_px",
                                             "frames",
                                             "setting",
                                             "kind",
                                             "variants",
                                             "max_terms",
                                             "solver",
                                             "tolerance",
                                             "budget",
                                             "threads",
                                             "best_variant",
                                             "wall_s",
                                             "cpu_s",
                                             "peak_mib",
                                             "run_wall_s",
                                             "run_cpu_s",
                                             "detection_wall_s",
                                             "detection_cpu_s",
                                             "fitting_wall_s",
                                             "fitting_cpu_s",
                                             "texture_wall_s",
                                             "texture_cpu_s",
                                             "error_wall_s",
                                             "error_cpu_s",
                                             "points",
                                             "samples",
                                             "fits",
                                             "fits_failed",
                                             "reduced_order",
                                             "mean_log_error",
                                             "heldout_log_rms",
                                             "heldout_scored",
                                             "pareto",
                                             "pareto_any"};
  ASSERT_EQ(header, expected);
  const std::set<std::string> text_columns = {"set",
                                              "sweep",
                                              "scene",
                                              "setting",
                                              "kind",
                                              "variants",
                                              "solver",
                                              "tolerance",
                                              "budget",
                                              "best_variant"};
  std::set<std::string> settings;
  int on_front = 0, on_any_front = 0, presets_seen = 0;
  // Per sweep, the variant sets of the grid settings and of the presets.
  std::set<std::pair<std::string, std::vector<std::string>>> grid_sets, preset_sets;
  for (size_t i = 1; i < lines.size(); ++i) {
    const std::vector<std::string> cells = Cells(lines[i]);
    ASSERT_EQ(cells.size(), header.size()) << lines[i];
    for (size_t c = 0; c < header.size(); ++c) {
      if (text_columns.count(header[c])) continue;
      EXPECT_TRUE(IsFiniteNumber(cells[c]))
          << header[c] << " = '" << cells[c] << "' in " << lines[i];
    }
    settings.insert(cells[5]);
    on_front += cells[35] == "1";
    on_any_front += cells[36] == "1";
    presets_seen += cells[6] == "preset";
    (cells[6] == "preset" ? preset_sets : grid_sets).insert({cells[1], VariantSet(cells[7])});
    // The front over every setting is a subset of the union of the variant sets' fronts.
    if (cells[36] == "1") {
      EXPECT_EQ(cells[35], "1") << lines[i];
    }
    // Memory and time were measured, and the held-out error scored some pixels.
    EXPECT_GT(std::strtod(cells[16].c_str(), nullptr), 1.0) << lines[i];
    EXPECT_GT(std::strtod(cells[17].c_str(), nullptr), 0.0) << lines[i];
    EXPECT_GT(std::strtol(cells[34].c_str(), nullptr, 10), 0) << lines[i];
    EXPECT_FALSE(cells[13].empty()) << lines[i];
  }
  EXPECT_EQ(static_cast<int>(settings.size()), kSmokeSettings);
  EXPECT_EQ(presets_seen, 3);
  EXPECT_GE(on_any_front, 1);
  EXPECT_GE(on_front, on_any_front);
  // Every preset is judged against grid settings of its own variant set on the same sweep.
  for (const auto& preset : preset_sets)
    EXPECT_TRUE(grid_sets.count(preset)) << "no grid setting with the variants of a preset on "
                                         << preset.first;

  // The scaling curves: fit against size and frames, prediction, synth events per second.
  const std::vector<std::string> scaling = Lines(ReadFile(dir / "scaling.csv"));
  ASSERT_GT(scaling.size(), 1u);
  std::set<std::string> curves;
  for (size_t i = 1; i < scaling.size(); ++i) {
    const std::vector<std::string> cells = Cells(scaling[i]);
    ASSERT_GE(cells.size(), 8u) << scaling[i];
    curves.insert(cells[0]);
    EXPECT_TRUE(IsFiniteNumber(cells[4])) << scaling[i];
    EXPECT_TRUE(IsFiniteNumber(cells[7])) << scaling[i];
  }
  EXPECT_EQ(
      curves,
      (std::set<std::string>{"fit_vs_size", "fit_vs_frames", "render_vs_size", "synth_events"}));

  const std::string md = ReadFile(dir / "bench.md");
  EXPECT_THAT(md, ::testing::HasSubstr("| setting | variants |"));
  EXPECT_THAT(md, ::testing::HasSubstr("preset_default"));
  const std::string png = ReadFile(dir / "bench.png");
  ASSERT_GT(png.size(), 8u);
  EXPECT_EQ(png.substr(1, 3), "PNG");
  std::filesystem::remove_all(dir);
}

TEST(Bench, RefusesAnUnknownSet) {
  const RunResult r = RunLucent({"bench", "--set", "huge", "--out", TempDir("bad").string()});
  EXPECT_EQ(r.exit_code, 2) << r;
  EXPECT_THAT(
      ErrorLines(r.err),
      ::testing::ElementsAre(::testing::HasSubstr("bench: --set: must be smoke or standard")));
}

}  // namespace
}  // namespace lucent
