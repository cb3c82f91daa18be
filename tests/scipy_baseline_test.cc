// Lucent against the scipy baseline on the same held-out metric (issue 13, docs/performance.md
// "The scipy baseline"): for every scene of kScenes, a copy of the scene shrunk to a smaller
// field and simulated with another seed than the shipped one (`lucent synth`), fitted (`lucent
// fit`, the default config), its held-out spots rendered (`lucent render --spots`, the default
// variant), and scripts/scipy_fit.py --sweep fits the baseline to the same sweep and scores
// both predictions with one scorer (SPEC.md §4), which must agree with Lucent's own held-out
// error (`lucent report --sweep`). Issue 13 asks Lucent to beat the baseline by 0.9 on a smaller
// size of each analytic scene: the test asserts that on the pooled and on the mean per-spot
// held-out error (kTargetErrorRatio; measured 0.57-0.78 at 24 px, docs/performance.md "Lucent
// against the scipy baseline").
//
// Also checks scripts/exr.py, the script's EXR reader, against Lucent's own writer and reader
// (storage/exr_io.h): HALF and FLOAT, ZIP and no compression, a data window off the origin; ZIPS
// files written with OpenEXR directly; and its errors for tiled, PIZ, truncated and non-EXR files.
//
// The scripts run with LUCENT_PYTHON when set, else /usr/bin/python3 (Debian's, with numpy and
// scipy from scripts/setup.sh) when it exists, else python3 from PATH.
#include "storage/exr_io.h"
#include "storage/frame.h"
#include "tests/run_lucent.h"
#include "tests/scene_fixture.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <yaml-cpp/yaml.h>

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfOutputFile.h>
#include <ImfTiledOutputFile.h>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <half.h>
#include <iostream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

namespace lucent {
namespace {

namespace fs = std::filesystem;
using testing::RunProgram;
using testing::RunResult;

// A scene of the comparison: its file (relative to the source tree), the field it is shrunk
// to (sweep.width_px = sweep.height_px) and the seed it is simulated with (0: the file's).
struct BaselineScene {
  const char* path;
  int field_px;
  unsigned seed;
};

// The scenes Lucent is judged on: the three closed-form (analytic) scenes at 24 x 24 (at 16 x 16
// a held-out spot has too few lit points around it in some directions for the 12-segment model
// to be chosen by its in-sample error: docs/performance.md), with a seed that none of the
// pipeline's choices was measured on. Monte Carlo scenes would need shrinking to 10 x 10 px and
// fewer paths (kMaxPaths) to simulate in about half a minute on 2 cores.
constexpr BaselineScene kScenes[] = {
    {"configs/scenes/analytic_fruit.yaml", 24, 13},
    {"configs/scenes/analytic_isotropic.yaml", 24, 13},
    {"configs/scenes/analytic_marble.yaml", 24, 13},
};

// Issue 13's bound on Lucent's held-out error as a fraction of the baseline's.
constexpr double kTargetErrorRatio = 0.9;
// transport.paths and truth.paths of a scene that has them are capped at this (Monte Carlo).
constexpr long kMaxPaths = 30000;
constexpr long kMaxTruthPaths = 300000;

std::string Python() {
  if (const char* python = std::getenv("LUCENT_PYTHON")) return python;
  if (fs::exists("/usr/bin/python3")) return "/usr/bin/python3";
  return "python3";
}

std::string Script(const char* name) { return testing::SourcePath(std::string("scripts/") + name); }

std::string Slurp(const fs::path& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// The scene with its field set to field_px, its seed set, and its Monte Carlo path counts capped.
std::string ShrunkScene(const BaselineScene& scene) {
  YAML::Node root = testing::ShrunkScene(scene.path, scene.field_px, scene.seed);
  if (root["transport"] && root["transport"]["paths"])
    root["transport"]["paths"] = std::min(root["transport"]["paths"].as<long>(), kMaxPaths);
  if (root["truth"] && root["truth"]["paths"])
    root["truth"]["paths"] = std::min(root["truth"]["paths"].as<long>(), kMaxTruthPaths);
  if (root["truth"] && root["truth"]["diffuse"]) root["truth"]["diffuse"] = false;
  return testing::YamlText(root);
}

class ScipyBaselineTest : public ::testing::TestWithParam<BaselineScene> {};

TEST_P(ScipyBaselineTest, LucentBeatsTheBaselineOnHeldOutSpots) {
  const BaselineScene& scene = GetParam();
  const std::string name = fs::path(scene.path).stem().string();
  const fs::path dir = fs::temp_directory_path() / ("lucent_scipy_baseline_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path scene_path = dir / "scene.yaml";
  std::ofstream(scene_path) << ShrunkScene(scene);
  const std::string sweep = (dir / "sweep").string();
  const std::string run = (dir / "run.h5").string();
  const std::string renders = (dir / "lucent").string();
  const std::string result = (dir / "result.json").string();

  RunResult r = testing::RunLucent({"synth", scene_path.string(), "--out", sweep});
  ASSERT_EQ(r.exit_code, 0) << r;
  r = testing::RunLucent({"fit", sweep, "--out", run});
  ASSERT_EQ(r.exit_code, 0) << r;
  r = testing::RunLucent(
      {"render", run, "--spots", sweep + "/truth/heldout.csv", "--out", renders});
  ASSERT_EQ(r.exit_code, 0) << r;
  r = RunProgram(
      Python(),
      {Script("scipy_fit.py"), "--sweep", sweep, "--out", result, "--lucent-predictions", renders});
  ASSERT_EQ(r.exit_code, 0) << r;
  std::cout << name << ": " << r.out;

  const nlohmann::json j = nlohmann::json::parse(Slurp(result));
  EXPECT_EQ(j["width"].get<int>(), scene.field_px);
  EXPECT_GT(j["lit_points"].get<int>(), scene.field_px * scene.field_px / 2) << j.dump(1);
  const nlohmann::json& scipy = j["scipy"];
  const nlohmann::json& lucent = j["lucent"];
  ASSERT_GT(scipy["spots"].get<int>(), 0);
  EXPECT_EQ(lucent["spots"], scipy["spots"]);
  // One scorer: the same pixels are scored for both (the mask depends on the truth alone).
  EXPECT_EQ(lucent["scored"], scipy["scored"]);
  ASSERT_GT(scipy["scored"].get<int>(), 0);
  // The script's scorer is SPEC.md §4 as Lucent implements it (model/error_metric.h): on
  // Lucent's renders it gives the held-out error of `lucent report --sweep` for the variant that
  // `lucent render` used (the best one), pair for pair.
  r = testing::RunLucent({"report", run, "--out", (dir / "report").string(), "--sweep", sweep});
  ASSERT_EQ(r.exit_code, 0) << r;
  const nlohmann::json report = nlohmann::json::parse(Slurp(dir / "report" / "report.json"));
  bool found = false;
  for (const nlohmann::json& v : report["heldout"]["variants"]) {
    if (v["variant"] != report["best_variant"]) continue;
    found = true;
    EXPECT_EQ(v["scored"].get<int64_t>(), lucent["scored"].get<int64_t>()) << v.dump();
    EXPECT_NEAR(v["log_rms"].get<double>(), lucent["pooled_rms"].get<double>(), 1e-9) << v.dump();
  }
  EXPECT_TRUE(found) << report["heldout"].dump(1);

  for (const char* key : {"pooled_rms", "mean_spot_rms"}) {
    const double s = scipy[key].get<double>();
    const double l = lucent[key].get<double>();
    ASSERT_TRUE(std::isfinite(s) && std::isfinite(l)) << key << ": " << j.dump(1);
    EXPECT_LE(l, kTargetErrorRatio * s)
        << name << " " << key << ": lucent " << l << ", scipy " << s << ", ratio " << l / s;
    std::printf("%s %s: lucent/scipy %.3f (at most %.2f)\n", name.c_str(), key, l / s,
                kTargetErrorRatio);
  }
}

INSTANTIATE_TEST_SUITE_P(Scenes,
                         ScipyBaselineTest,
                         ::testing::ValuesIn(kScenes),
                         [](const ::testing::TestParamInfo<BaselineScene>& info) {
                           return fs::path(info.param.path).stem().string();
                         });

// Writes `frame` with OpenEXR directly, in what WriteExrFrame does not offer: another
// compression (ZIPS, PIZ) or tiles, HALF or FLOAT.
void WriteWithOpenExr(const std::string& path,
                      const Frame& frame,
                      Imf::Compression compression,
                      bool half,
                      bool tiled) {
  const Imath::Box2i window(
      Imath::V2i(frame.origin_x, frame.origin_y),
      Imath::V2i(frame.origin_x + frame.width - 1, frame.origin_y + frame.height - 1));
  Imf::Header header(window, window, 1.0f, Imath::V2f(0, 0), 1.0f, Imf::INCREASING_Y, compression);
  std::vector<Imath::half> halves(frame.pixels.begin(), frame.pixels.end());
  const size_t value_size = half ? sizeof(Imath::half) : sizeof(float);
  const size_t x_stride = value_size * frame.channels.size();
  Imf::FrameBuffer buffer;
  for (size_t ch = 0; ch < frame.channels.size(); ++ch) {
    header.channels().insert(frame.channels[ch], Imf::Channel(half ? Imf::HALF : Imf::FLOAT));
    const void* base = half ? static_cast<const void*>(halves.data() + ch)
                            : static_cast<const void*>(frame.pixels.data() + ch);
    buffer.insert(
        frame.channels[ch],
        Imf::Slice::Make(
            half ? Imf::HALF : Imf::FLOAT, base, window, x_stride, x_stride * frame.width));
  }
  if (tiled) {
    header.setTileDescription(Imf::TileDescription(16, 16, Imf::ONE_LEVEL));
    Imf::TiledOutputFile file(path.c_str(), header);
    file.setFrameBuffer(buffer);
    file.writeTiles(0, file.numXTiles() - 1, 0, file.numYTiles() - 1);
  } else {
    Imf::OutputFile file(path.c_str(), header);
    file.setFrameBuffer(buffer);
    file.writePixels(frame.height);
  }
}

// The number of values where scripts/exr.py's reading of `path` differs from Lucent's
// (ReadExrFrame), or -1 with a failure when the script or the data window disagree.
int ExrMismatches(const std::string& path, const Frame& frame) {
  const Frame expected = ReadExrFrame(path, frame.channels);
  const RunResult r = RunProgram(Python(), {Script("exr.py"), path, "R", "G", "B"});
  EXPECT_EQ(r.exit_code, 0) << path << ": " << r;
  if (r.exit_code != 0) return -1;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["width"].get<int>(), frame.width) << path;
  EXPECT_EQ(j["height"].get<int>(), frame.height) << path;
  EXPECT_EQ(j["origin"][0].get<int>(), frame.origin_x) << path;
  EXPECT_EQ(j["origin"][1].get<int>(), frame.origin_y) << path;
  int mismatches = 0;
  for (int ch = 0; ch < frame.num_channels(); ++ch) {
    const auto values = j["channels"][frame.channels[ch]].get<std::vector<double>>();
    EXPECT_EQ(values.size(), static_cast<size_t>(frame.width * frame.height)) << path;
    if (values.size() != static_cast<size_t>(frame.width * frame.height)) return -1;
    for (int y = 0; y < frame.height; ++y)
      for (int x = 0; x < frame.width; ++x)
        if (values[y * frame.width + x] != static_cast<double>(expected.at(x, y, ch))) ++mismatches;
  }
  return mismatches;
}

// scripts/exr.py reads back what WriteExrFrame wrote, every pixel type and compression.
TEST(ScipyBaselineExrTest, ReaderMatchesLucentsWriter) {
  const fs::path dir = fs::temp_directory_path() / "lucent_scipy_baseline_exr";
  fs::remove_all(dir);
  fs::create_directories(dir);
  // 37 x 21: a partial 16-line ZIP block and odd line lengths; a smooth glow (which compresses)
  // plus noise in B (which may not, so a block can be stored raw).
  Frame frame = Frame::Zeros(37, 21, {"R", "G", "B"});
  frame.origin_x = 3;
  frame.origin_y = -2;
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> noise(0.0f, 1.0f);
  for (int y = 0; y < frame.height; ++y)
    for (int x = 0; x < frame.width; ++x) {
      const float r2 = static_cast<float>((x - 18) * (x - 18) + (y - 10) * (y - 10));
      frame.at(x, y, 0) = 3.0f * std::exp(-0.05f * r2);
      frame.at(x, y, 1) = 1e-4f * static_cast<float>(x + 1) * static_cast<float>(y + 1);
      frame.at(x, y, 2) = noise(rng);
    }
  for (ExrPixelType type : {ExrPixelType::kHalf, ExrPixelType::kFloat})
    for (ExrCompression compression : {ExrCompression::kZip, ExrCompression::kNone}) {
      std::ostringstream label;
      label << type << (compression == ExrCompression::kZip ? "_zip" : "_none");
      const std::string path = (dir / (label.str() + ".exr")).string();
      WriteExrFrame(path, frame, type, compression);
      EXPECT_EQ(ExrMismatches(path, frame), 0) << label.str();
    }
  // ZIPS (one line per zlib block), which WriteExrFrame does not write.
  for (bool half : {true, false}) {
    const std::string path = (dir / (half ? "half_zips.exr" : "float_zips.exr")).string();
    WriteWithOpenExr(path, frame, Imf::ZIPS_COMPRESSION, half, /*tiled=*/false);
    EXPECT_EQ(ExrMismatches(path, frame), 0) << path;
  }

  // A clear error (one line, exit status 1), not a traceback, for what the reader does not read.
  const std::string garbage = (dir / "garbage.exr").string();
  std::ofstream(garbage) << "not an EXR";
  const std::string tiled = (dir / "tiled.exr").string();
  WriteWithOpenExr(tiled, frame, Imf::ZIP_COMPRESSION, true, /*tiled=*/true);
  const std::string piz = (dir / "piz.exr").string();
  WriteWithOpenExr(piz, frame, Imf::PIZ_COMPRESSION, true, /*tiled=*/false);
  const std::string truncated = (dir / "truncated.exr").string();
  {
    const std::string whole = Slurp(dir / "half_zip.exr");
    std::ofstream(truncated, std::ios::binary) << whole.substr(0, whole.size() - 40);
  }
  const std::pair<std::string, std::string> bad[] = {
      {garbage, "not an OpenEXR file"},
      {tiled, "tiled EXR"},
      {piz, "PIZ compression"},
      {truncated, "truncated or corrupt EXR"},
  };
  for (const auto& [path, message] : bad) {
    const RunResult r = RunProgram(Python(), {Script("exr.py"), path});
    EXPECT_EQ(r.exit_code, 1) << r;
    EXPECT_NE(r.err.find(message), std::string::npos) << r;
    EXPECT_EQ(r.err.find("Traceback"), std::string::npos) << r;
  }
}

}  // namespace
}  // namespace lucent
