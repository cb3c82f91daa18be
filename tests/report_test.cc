// `lucent report` end to end on a small fitted run of the test generator: the page and
// report.json are written, the JSON's Table 1 equals the run file's summary and its per-point
// recomputation, every picture the page shows exists and decodes; without the sweep the report
// says so; bad input (missing, foreign, unfinished run file; an --out with foreign files) gets
// one line, exit status 1 and leaves --out as it was.

#include "storage/run_file.h"
#include "tests/run_lucent.h"
#include "tests/sweep_fixture.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <regex>
#include <set>
#include <string>
#include <vector>

namespace lucent {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::ErrorLines;
using ::testing::HasSubstr;
using testing::ReadBytes;
using testing::RunLucent;
using testing::RunResult;

constexpr int kExitBadData = 1;
// The variants of the run: isotropic, segmented (for the anisotropy map) and a dipole.
constexpr char kConfig[] = "variants: [iso_shared, seg4_shared, dipole_jensen]\n";
// The report prints what it read: equal to the stored summary up to the JSON's round trip.
constexpr double kTableTolerance = 1e-12;

class ReportTest : public ::testing::Test {
 protected:
  // One 12 x 12 sweep and its fit, shared by every test.
  static void SetUpTestSuite() {
    root_ = new std::string(testing::FreshTempDir("report"));
    testing::TestSweepOptions o = testing::SmallExpSweep(false);
    o.scene.width = 12;
    o.scene.height = 12;
    o.plan.heldout = 2;
    sweep_ = new std::string(testing::WriteTestSweep(Path("sweep"), o).dir);
    std::ofstream(Path("fit.yaml")) << kConfig;
    fit_ = new RunResult(
        RunLucent({"fit", *sweep_, "--out", Path("run.h5"), "--config", Path("fit.yaml")}));
  }
  static void TearDownTestSuite() {
    fs::remove_all(*root_);
    delete fit_;
    delete sweep_;
    delete root_;
  }
  void SetUp() override { ASSERT_EQ(fit_->exit_code, 0) << *fit_; }

  static std::string Path(const std::string& name) { return (fs::path(*root_) / name).string(); }
  static json ReadJson(const std::string& path) {
    std::ifstream in(path);
    return json::parse(in);
  }
  // The one error line of a refused report, with exit status 1, naming every `names`.
  static void ExpectRefused(const RunResult& r, const std::vector<std::string>& names) {
    EXPECT_EQ(r.exit_code, kExitBadData) << r;
    const std::vector<std::string> errors = ErrorLines(r.err);
    ASSERT_EQ(errors.size(), 1u) << r;
    EXPECT_THAT(errors[0], ::testing::StartsWith("lucent: error: report: ")) << r;
    for (const std::string& n : names) EXPECT_THAT(errors[0], HasSubstr(n)) << r;
  }
  // No half-made report directory (".NAME.partial-PID") beside `dir`.
  static void ExpectNoPartial(const std::string& dir) {
    for (const fs::directory_entry& e : fs::directory_iterator(fs::path(dir).parent_path()))
      EXPECT_EQ(e.path().filename().string().find(".partial-"), std::string::npos) << e.path();
  }

  static std::string* root_;
  static std::string* sweep_;
  static RunResult* fit_;
};

std::string* ReportTest::root_ = nullptr;
std::string* ReportTest::sweep_ = nullptr;
RunResult* ReportTest::fit_ = nullptr;

TEST_F(ReportTest, TheTableEqualsTheRunFileAndEveryPictureDecodes) {
  const std::string out = Path("report_full");
  const RunResult r = RunLucent({"report", Path("run.h5"), "--out", out, "--sweep", *sweep_});
  ASSERT_EQ(r.exit_code, 0) << r;
  EXPECT_TRUE(ErrorLines(r.err).empty()) << r;
  EXPECT_THAT(r.out, HasSubstr("report.html")) << r;
  ExpectNoPartial(out);

  const json report = ReadJson(out + "/report.json");
  EXPECT_EQ(report["format"], "lucent-report/1");
  const RunFile run = RunFile::OpenReadOnly(Path("run.h5"));
  const std::vector<VariantSummary> summary = run.ReadSummary();
  const RunInfo& info = run.info();
  ASSERT_EQ(report["table1"].size(), info.variants.size()) << report["table1"].dump();
  for (size_t v = 0; v < info.variants.size(); ++v) {
    const json& row = report["table1"][v];
    EXPECT_EQ(row["variant"], info.variants[v].name);
    EXPECT_EQ(row["fitted"].get<int64_t>(), summary[v].num_fitted);
    EXPECT_EQ(row["failed"].get<int64_t>(), summary[v].num_failed);
    EXPECT_EQ(row["interpolated"].get<int64_t>(), summary[v].num_interpolated);
    ASSERT_EQ(row["mean_log_error"].size(), info.channels.size()) << row.dump();
    ASSERT_EQ(row["recomputed_mean_log_error"].size(), info.channels.size()) << row.dump();
    EXPECT_GT(summary[v].num_fitted, 0) << info.variants[v];
    for (size_t c = 0; c < info.channels.size(); ++c) {
      const double stored = summary[v].mean_log_error[c];
      ASSERT_TRUE(std::isfinite(stored)) << info.variants[v] << " " << info.channels[c];
      EXPECT_NEAR(row["mean_log_error"][c].get<double>(), stored, kTableTolerance * stored);
      // The per-point logE averaged again: the summary is what the points hold.
      EXPECT_NEAR(
          row["recomputed_mean_log_error"][c].get<double>(), stored, kTableTolerance * stored)
          << info.variants[v] << " " << info.channels[c];
    }
  }
  // Held-out errors: the sweep has truth/, so every variant is scored.
  EXPECT_TRUE(report["heldout"]["available"].get<bool>()) << report["heldout"].dump();
  EXPECT_EQ(report["heldout"]["variants"].size(), info.variants.size());
  for (const json& h : report["heldout"]["variants"]) EXPECT_GT(h["scored"].get<int64_t>(), 0);
  // The measured sum of the chosen frames is there, so is the diffuse picture.
  EXPECT_GT(report["diffuse"].value("measured_sum", 0.0), 0.0) << report["diffuse"].dump();
  ASSERT_EQ(report["fig3"].size(), 3u);
  for (const json& f : report["fig3"]) EXPECT_FALSE(f["curves"].empty()) << f["label"];

  // Every picture of the page exists and decodes; every file the JSON lists exists.
  const std::string html = ReadBytes(out + "/report.html");
  const std::regex src("<img src=\"([^\"]+)\"");
  std::set<std::string> shown;
  for (auto it = std::sregex_iterator(html.begin(), html.end(), src); it != std::sregex_iterator();
       ++it)
    shown.insert((*it)[1]);
  for (const char* name : {"texture.png",
                           "order.png",
                           "falloff.png",
                           "anisotropy.png",
                           "status.png",
                           "diffuse.png",
                           "fig3_best.png",
                           "logE_iso_shared.png"})
    EXPECT_EQ(shown.count(name), 1u) << name;
  for (const std::string& name : shown) {
    const cv::Mat img = cv::imread(out + "/" + name, cv::IMREAD_COLOR);
    EXPECT_FALSE(img.empty()) << name << " does not decode";
    EXPECT_GT(img.cols, 50) << name;
  }
  for (const json& f : report["files"])
    EXPECT_TRUE(fs::exists(out + "/" + f.get<std::string>())) << f;
}

TEST_F(ReportTest, WithoutItsSweepTheReportSaysSo) {
  const std::string out = Path("report_nosweep");
  const RunResult r = RunLucent({"report", Path("run.h5"), "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r;
  json report = ReadJson(out + "/report.json");
  EXPECT_FALSE(report["heldout"]["available"].get<bool>());
  EXPECT_THAT(report["heldout"]["note"].get<std::string>(), HasSubstr("no sweep"));
  EXPECT_THAT(ReadBytes(out + "/report.html"), HasSubstr("no sweep given"));

  const RunResult gone =
      RunLucent({"report", Path("run.h5"), "--out", out, "--sweep", Path("no_such_sweep")});
  ASSERT_EQ(gone.exit_code, 0) << gone;
  report = ReadJson(out + "/report.json");
  EXPECT_FALSE(report["heldout"]["available"].get<bool>());
  EXPECT_THAT(report["heldout"]["note"].get<std::string>(), HasSubstr("is gone"));
}

TEST_F(ReportTest, AMissingForeignOrUnfinishedRunFileIsRefused) {
  const std::string out = Path("report_bad");
  ExpectRefused(RunLucent({"report", Path("missing.h5"), "--out", out}), {"missing.h5"});
  EXPECT_FALSE(fs::exists(out));

  std::ofstream(Path("foreign.h5")) << "not an HDF5 file\n";
  ExpectRefused(RunLucent({"report", Path("foreign.h5"), "--out", out}), {"foreign.h5"});
  EXPECT_FALSE(fs::exists(out));

  RunInfo info;
  info.sweep_fingerprint = "sweep";
  info.config_fingerprint = "config";
  info.width = 2;
  info.height = 2;
  info.channels = {"Y"};
  info.pixel_pitch_mm = 0.1;
  info.noise_floor = 1e-3;
  info.variants = {{"iso", VariantKind::kExponential, 1, false, 3}};
  info.counter_names = {"frames"};
  {
    RunFile unfinished = RunFile::Create(Path("unfinished.h5"), info);
    unfinished.Commit();
  }
  ExpectRefused(RunLucent({"report", Path("unfinished.h5"), "--out", out}),
                {"unfinished.h5", "not finished"});
  EXPECT_FALSE(fs::exists(out));
  ExpectNoPartial(out);
}

TEST_F(ReportTest, APreviousReportIsReplacedAndForeignFilesAreKept) {
  // An --out that holds someone else's files and no report: refused, untouched.
  const std::string foreign = Path("report_foreign");
  fs::create_directories(foreign);
  std::ofstream(foreign + "/report.html") << "mine\n";
  ExpectRefused(RunLucent({"report", Path("run.h5"), "--out", foreign}), {"report_foreign"});
  EXPECT_EQ(ReadBytes(foreign + "/report.html"), "mine\n");
  EXPECT_FALSE(fs::exists(foreign + "/report.json"));
  ExpectNoPartial(foreign);

  // A previous report with a user's note beside it and a picture the new one no longer writes.
  const std::string out = Path("report_again");
  ASSERT_EQ(RunLucent({"report", Path("run.h5"), "--out", out}).exit_code, 0);
  json previous = ReadJson(out + "/report.json");
  previous["files"].push_back("old.png");
  std::ofstream(out + "/report.json") << previous.dump();
  std::ofstream(out + "/old.png") << "stale";
  std::ofstream(out + "/notes.txt") << "keep me\n";
  const RunResult r = RunLucent({"report", Path("run.h5"), "--out", out, "--sweep", *sweep_});
  ASSERT_EQ(r.exit_code, 0) << r;
  EXPECT_FALSE(fs::exists(out + "/old.png"));
  EXPECT_EQ(ReadBytes(out + "/notes.txt"), "keep me\n");
  EXPECT_TRUE(ReadJson(out + "/report.json")["heldout"]["available"].get<bool>());
  ExpectNoPartial(out);
}

}  // namespace
}  // namespace lucent
