// A mesh scene end to end through the `lucent` binary, as a user runs it (issue 7's Done-when):
// `lucent synth configs/scenes/mesh_test.yaml` (a 416-vertex sphere of an alabaster-like medium,
// Monte Carlo), `lucent fit` with the mesh defaults, `lucent render --spots` of the held-out
// lasers and `--relight` of the truth's point lights (behind and beside the sphere), and
// `lucent report --sweep`. Each prediction is scored here, independently of the report, against
// the sweep's noise-free truth (docs/mesh.md's held-out error; SPEC.md §4) with stated bounds,
// and the report's JSON must carry the same numbers.

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "model/mesh.h"
#include "storage/exr_io.h"
#include "storage/mesh_sweep.h"
#include "storage/ply.h"
#include "storage/run_file.h"
#include "storage/sweep_manifest.h"
#include "tests/run_lucent.h"

namespace lucent {
namespace {

namespace fs = std::filesystem;
using testing::RunLucent;
using testing::RunResult;

// Bounds on the paper's Eq. 9 model (iso_shared). Measured on seeds 1-2 (docs/mesh.md
// "Measured"): held-out 0.18, relit 0.17-0.18 log RMS, totals 0.93-0.95 of the truth; what is
// left is mostly the Monte Carlo noise of 8000 paths per lit vertex (logE 0.33). The synth is
// deterministic for a seed, so CI sees seed 1's numbers; a model 25 % too bright or too dark
// everywhere (ln 1.25 = 0.22 on top of the noise) fails these.
constexpr double kMaxHeldOutLogRms = 0.22;
constexpr double kMaxRelightLogRms = 0.22;
constexpr double kMaxRelightTotalError = 0.10;

std::string Name4(int id) {
  char name[16];
  std::snprintf(name, sizeof name, "%04d.exr", id);
  return name;
}

// RMS of ln(predicted / truth) pooled over channels and vertices where the truth lies above 3
// noise floors (and below saturation) and that are at least 1.5 mean edge lengths from `lit`
// (-1: every vertex); adds to *sum2 and *count.
void Score(const TriangleMesh& mesh, double mean_edge, const Frame& predicted, const Frame& truth,
           int lit, double noise_floor, double saturation, double* sum2, int64_t* count) {
  ASSERT_EQ(predicted.width, mesh.num_vertices());
  ASSERT_EQ(truth.width, mesh.num_vertices());
  ASSERT_EQ(predicted.num_channels(), truth.num_channels());
  for (int v = 0; v < mesh.num_vertices(); ++v) {
    if (lit >= 0 && Norm(mesh.positions[v] - mesh.positions[lit]) < 1.5 * mean_edge) continue;
    for (int ch = 0; ch < truth.num_channels(); ++ch) {
      const double t = truth.at(v, 0, ch), p = predicted.at(v, 0, ch);
      if (!(t > 3 * noise_floor) || !(t < saturation)) continue;
      ASSERT_GT(p, 0.0) << "vertex " << v;
      const double e = std::log(p / t);
      *sum2 += e * e;
      ++*count;
    }
  }
}

class MeshPipelineTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = new std::string((fs::current_path() / "mesh_pipeline").string());
    fs::remove_all(*root_);
    fs::create_directories(*root_);
    const std::string scene =
        std::string(std::getenv("LUCENT_SOURCE_DIR")) + "/configs/scenes/mesh_test.yaml";
    synth_ = new RunResult(RunLucent({"synth", scene, "--out", Sweep(), "--seed", "1"}));
    fit_ = new RunResult(RunLucent({"fit", Sweep(), "--out", Run()}));
  }
  static void TearDownTestSuite() {
    delete synth_;
    delete fit_;
    delete root_;
  }
  static std::string Sweep() { return *root_ + "/sweep"; }
  static std::string Run() { return *root_ + "/run.h5"; }
  static std::string In(const std::string& name) { return *root_ + "/" + name; }

  static std::string* root_;
  static RunResult* synth_;
  static RunResult* fit_;
};

std::string* MeshPipelineTest::root_ = nullptr;
RunResult* MeshPipelineTest::synth_ = nullptr;
RunResult* MeshPipelineTest::fit_ = nullptr;

TEST_F(MeshPipelineTest, SynthThenFitGiveAMeshRun) {
  ASSERT_EQ(synth_->exit_code, 0) << *synth_;
  ASSERT_EQ(fit_->exit_code, 0) << *fit_;
  const SweepManifest manifest = LoadSweepManifest(Sweep());
  EXPECT_EQ(manifest.kind, SweepKind::kMesh);
  const RunFile run = RunFile::OpenReadOnly(Run());
  ASSERT_TRUE(run.IsMeshRun());
  const int vertices = run.info().mesh->mesh.num_vertices();
  EXPECT_EQ(vertices, ReadPly(manifest.mesh_path).mesh.num_vertices());
  // Every vertex has a model: fitted, or filtered out and interpolated from a neighbour.
  const std::vector<VariantSummary> summary = run.ReadSummary();
  for (size_t v = 0; v < summary.size(); ++v) {
    EXPECT_EQ(summary[v].num_fitted + summary[v].num_interpolated, vertices)
        << run.info().variants[v] << summary[v];
    EXPECT_EQ(summary[v].num_failed, 0) << summary[v];
  }
  EXPECT_EQ(run.info().variants[0].name, "iso_shared");
}

TEST_F(MeshPipelineTest, HeldOutLasersArePredictedWithinTheBound) {
  ASSERT_EQ(fit_->exit_code, 0) << *fit_;
  const std::string out = In("heldout_iso_shared");
  const RunResult r = RunLucent({"render", Run(), "--spots", Sweep() + "/truth/heldout.csv",
                                 "--variant", "iso_shared", "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r;
  const RunFile run = RunFile::OpenReadOnly(Run());
  const TriangleMesh& mesh = run.info().mesh->mesh;
  const double edge = MeanEdgeLength(mesh);
  const std::vector<MeshLightRow> heldout =
      ReadMeshLightsCsv(Sweep() + "/truth/heldout.csv", "id", mesh.num_vertices());
  ASSERT_GE(heldout.size(), 4u);
  double sum2 = 0.0;
  int64_t count = 0;
  for (const MeshLightRow& h : heldout) {
    const Frame truth = ReadExrFrame(Sweep() + "/truth/heldout/" + Name4(h.frame),
                                     run.info().channels);
    const Frame predicted = ReadExrFrame(out + "/" + Name4(h.frame), run.info().channels);
    Score(mesh, edge, predicted, truth, h.vertex, run.info().noise_floor, run.info().saturation,
          &sum2, &count);
  }
  ASSERT_GT(count, 1000);
  const double log_rms = std::sqrt(sum2 / count);
  EXPECT_LT(log_rms, kMaxHeldOutLogRms);
  RecordProperty("heldout_log_rms_iso_shared", std::to_string(log_rms));

  // The report scores the same frames the same way.
  const RunResult rep = RunLucent({"report", Run(), "--out", In("report"), "--sweep", Sweep()});
  ASSERT_EQ(rep.exit_code, 0) << rep;
  std::ifstream in(In("report") + "/report.json");
  const nlohmann::json json = nlohmann::json::parse(in);
  bool found = false;
  for (const auto& v : json["heldout"]["variants"]) {
    if (v["variant"] != "iso_shared") continue;
    found = true;
    EXPECT_NEAR(v["log_rms"].get<double>(), log_rms, 1e-6) << v;
    EXPECT_EQ(v["scored"].get<int64_t>(), count) << v;
  }
  EXPECT_TRUE(found) << json["heldout"];
  EXPECT_EQ(json["kind"], "mesh");
}

TEST_F(MeshPipelineTest, RelitObjectMatchesTheMonteCarloTruth) {
  ASSERT_EQ(fit_->exit_code, 0) << *fit_;
  const std::string out = In("relight_iso_shared");
  const RunResult r = RunLucent({"render", Run(), "--relight", Sweep() + "/truth/relight.csv",
                                 "--variant", "iso_shared", "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r;
  const RunFile run = RunFile::OpenReadOnly(Run());
  const TriangleMesh& mesh = run.info().mesh->mesh;
  const std::vector<RelightRow> lights = ReadRelightCsv(Sweep() + "/truth/relight.csv");
  ASSERT_GE(lights.size(), 2u);
  for (const RelightRow& light : lights) {
    SCOPED_TRACE("relight " + std::to_string(light.id));
    const Frame truth =
        ReadExrFrame(Sweep() + "/truth/relight/" + Name4(light.id), run.info().channels);
    const Frame predicted = ReadExrFrame(out + "/" + Name4(light.id), run.info().channels);
    double sum2 = 0.0, total_p = 0.0, total_t = 0.0;
    int64_t count = 0;
    Score(mesh, MeanEdgeLength(mesh), predicted, truth, -1, run.info().noise_floor,
          run.info().saturation, &sum2, &count);
    ASSERT_GT(count, 500);
    const double log_rms = std::sqrt(sum2 / count);
    EXPECT_LT(log_rms, kMaxRelightLogRms);
    const std::vector<double> areas = VertexAreas(mesh);
    for (int v = 0; v < mesh.num_vertices(); ++v)
      for (int ch = 0; ch < truth.num_channels(); ++ch) {
        total_p += areas[v] * predicted.at(v, 0, ch);
        total_t += areas[v] * truth.at(v, 0, ch);
      }
    EXPECT_NEAR(total_p / total_t, 1.0, kMaxRelightTotalError);
    // The picture and the coloured mesh are written beside the vertex frames.
    EXPECT_TRUE(fs::exists(out + "/" + Name4(light.id).substr(0, 4) + "_image.exr"));
    const PlyMesh ply = ReadPly(out + "/" + Name4(light.id).substr(0, 4) + ".ply");
    EXPECT_EQ(ply.colours.size(), static_cast<size_t>(mesh.num_vertices()));
    RecordProperty("relight_log_rms_" + std::to_string(light.id), std::to_string(log_rms));
  }
}

}  // namespace
}  // namespace lucent
