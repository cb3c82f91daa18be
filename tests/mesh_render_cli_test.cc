// `lucent render` and `lucent report` on a mesh run end to end, on a run file written through the
// RunFile API (no mesh fit needed) with known models, and a mesh sweep whose truth comes from a
// "true" model 5 % brighter than the fitted one: every held-out and relit log RMS must then be
// ln 1.05 exactly (up to float rounding), which checks the whole chain of the CLI (which model,
// which distances, which mask, which light) against numbers known in advance. Bad input: one
// line, the exit status of SPEC.md §3, nothing written.
#include "graph/fit_run.h"
#include "model/mesh.h"
#include "nodes/mesh_render.h"
#include "nodes/predict.h"
#include "storage/exr_io.h"
#include "storage/mesh_sweep.h"
#include "storage/ply.h"
#include "storage/run_file.h"
#include "storage/sweep_manifest.h"
#include "tests/run_lucent.h"
#include "tests/sweep_fixture.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace lucent {
namespace {

namespace fs = std::filesystem;
using testing::ErrorLines;
using ::testing::HasSubstr;
using testing::RunLucent;
using testing::RunResult;

// The truth is this much brighter than the fitted model everywhere: log RMS = ln 1.05.
constexpr double kTruthFactor = 1.05;
// float32 frames and EXR round trips: the log RMS is exact to ~1e-6.
constexpr double kLogRmsTolerance = 1e-4;
constexpr double kNoiseFloor = 1e-5;

// Vertex v's model: two terms, fall-off varying over the sphere; RGB by channel scale.
PointResult VertexModel(const TriangleMesh& mesh, int v, double factor) {
  PointResult r;
  r.status = PointStatus::kFitted;
  const double z = mesh.positions[v][2] / 10.0;
  r.model.num_segments = 1;
  r.model.num_channels = 3;
  r.model.shared_falloff = true;
  r.model.channel_scale = {1.0, 0.8, 0.5};
  r.model.profiles = {ExpProfile{{factor * 2.0, factor * 0.4}, {2.0 + 0.5 * z, 0.3}}};
  r.log_error = {0.01, 0.02, 0.03};
  return r;
}

FittedField FieldOf(const TriangleMesh& mesh, double factor) {
  FittedField f;
  f.width = mesh.num_vertices();
  f.height = 1;
  f.channels = {"R", "G", "B"};
  f.pixel_pitch_mm = 1.0;
  f.variant = {"iso_shared", VariantKind::kExponential, 1, true, 3};
  for (int v = 0; v < mesh.num_vertices(); ++v) f.points.push_back(VertexModel(mesh, v, factor));
  f.texture.width = mesh.num_vertices();
  f.texture.height = 1;
  f.texture.num_channels = 3;
  f.texture.rho.assign(static_cast<size_t>(mesh.num_vertices()) * 3, 1.0);
  f.texture.count.assign(f.texture.rho.size(), 1);
  return f;
}

std::string Numbered(int id) {
  char name[16];
  std::snprintf(name, sizeof name, "%04d.exr", id);
  return name;
}

class MeshRenderCliTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = new std::string(testing::FreshTempDir("mesh_render_cli"));
    mesh_ = new TriangleMesh(IcoSphere(10.0, 3));
    const TriangleMesh& mesh = *mesh_;
    const FittedField truth = FieldOf(mesh, kTruthFactor);
    // The sweep: frames of a few lit vertices, the truth of two held-out lasers and two lights.
    const fs::path sweep = Sweep();
    fs::create_directories(sweep / "frames");
    fs::create_directories(sweep / "truth" / "heldout");
    fs::create_directories(sweep / "truth" / "relight");
    WritePly((sweep / "mesh.ply").string(), mesh);
    std::vector<MeshLightRow> lit;
    for (int f = 0; f < 4; ++f) {
      const int v = 40 * f + 3;
      lit.push_back({f, v, mesh.positions[v]});
      char name[32];
      std::snprintf(name, sizeof name, "%06d.exr", f);
      WriteExrFrame((sweep / "frames" / name).string(), PredictMeshHeldOut(mesh, truth, v));
    }
    WriteMeshLightsCsv((sweep / "lights.csv").string(), "frame", lit);
    std::ofstream(sweep / "sweep.yaml")
        << "format: lucent-sweep/1\nkind: mesh\nmesh: mesh.ply\nlights: lights.csv\n"
           "channels: [R, G, B]\nframes: frames/*.exr\nnoise_floor: "
        << kNoiseFloor << "\n";
    const std::vector<MeshLightRow> heldout = {{0, 17, mesh.positions[17]},
                                               {1, 300, mesh.positions[300]}};
    WriteMeshLightsCsv((sweep / "truth" / "heldout.csv").string(), "id", heldout);
    for (const MeshLightRow& h : heldout)
      WriteExrFrame((sweep / "truth" / "heldout" / Numbered(h.frame)).string(),
                    PredictMeshHeldOut(mesh, truth, h.vertex));
    // Behind the sphere (seen from +z) and beside it.
    lights_ =
        new std::vector<RelightRow>{{0, {{0.0, 0.0, -40.0}, 2.0}}, {1, {{45.0, 5.0, 10.0}, 1.0}}};
    WriteRelightCsv((sweep / "truth" / "relight.csv").string(), *lights_);
    for (const RelightRow& r : *lights_)
      WriteExrFrame((sweep / "truth" / "relight" / Numbered(r.id)).string(),
                    RelightMesh(mesh, truth, r.light));

    // The run file: the fitted models (truth / 1.05), their texture and summary.
    RunInfo info;
    const SweepManifest manifest = LoadSweepManifest(sweep.string());
    info.sweep_fingerprint = SweepFingerprint(sweep.string(), manifest);
    info.config_fingerprint = "test";
    info.width = mesh.num_vertices();
    info.height = 1;
    info.channels = {"R", "G", "B"};
    info.pixel_pitch_mm = 1.0;
    MeshRunGeometry geometry;
    geometry.mesh = mesh;
    for (const MeshLightRow& l : lit) {
      geometry.frame_vertex.push_back(l.vertex);
      geometry.frame_position_mm.push_back(l.position_mm);
    }
    info.mesh = geometry;
    info.noise_floor = kNoiseFloor;
    info.variants = {{"iso_shared", VariantKind::kExponential, 1, true, 3}};
    info.counter_names = {"frames_read"};
    RunFile run = RunFile::Create(RunPath(), info);
    const FittedField fitted = FieldOf(mesh, 1.0);
    for (int v = 0; v < mesh.num_vertices(); ++v) {
      PointResult r = fitted.points[v];
      if (v % 50 == 7) r.status = PointStatus::kInterpolated;
      run.WritePointResult(0, v, r);
    }
    run.WriteTexture(0, fitted.texture);
    VariantSummary s;
    s.num_fitted = mesh.num_vertices();
    s.mean_log_error = {0.01, 0.02, 0.03};
    s.mean_num_terms = 2.0;
    run.WriteSummary({s});
    run.Commit();
  }
  static void TearDownTestSuite() {
    fs::remove_all(*root_);
    delete root_;
    delete mesh_;
    delete lights_;
  }
  static fs::path Sweep() { return fs::path(*root_) / "sweep"; }
  static std::string RunPath() { return (fs::path(*root_) / "run.h5").string(); }
  static std::string Path(const std::string& name) { return (fs::path(*root_) / name).string(); }

  static std::string* root_;
  static TriangleMesh* mesh_;
  static std::vector<RelightRow>* lights_;
};

std::string* MeshRenderCliTest::root_ = nullptr;
TriangleMesh* MeshRenderCliTest::mesh_ = nullptr;
std::vector<RelightRow>* MeshRenderCliTest::lights_ = nullptr;

TEST_F(MeshRenderCliTest, LightWritesAPictureAndAColouredMesh) {
  const RunResult r = RunLucent({"render",
                                 RunPath(),
                                 "--light",
                                 "0,0,-40,2",
                                 "--out",
                                 Path("behind.exr"),
                                 "--size",
                                 "160x120"});
  ASSERT_EQ(r.exit_code, 0) << r;
  const Frame img = ReadExrFrame(Path("behind.exr"), {"R", "G", "B"});
  EXPECT_EQ(img.width, 160);
  EXPECT_EQ(img.height, 120);
  // The light is behind: what faces the camera shows only scattered light, dimmer towards the
  // centre (farther from the lit back) than at the rim.
  const float centre = img.at(80, 60, 0), rim_side = img.at(80 + 22, 60, 0);
  EXPECT_GT(centre, 0.0f);
  EXPECT_GT(rim_side, centre);
  EXPECT_EQ(img.at(0, 0, 0), 0.0f);  // background

  const RunResult p =
      RunLucent({"render", RunPath(), "--light", "45,5,0", "--out", Path("side.ply")});
  ASSERT_EQ(p.exit_code, 0) << p;
  const PlyMesh ply = ReadPly(Path("side.ply"));
  ASSERT_EQ(ply.colours.size(), mesh_->positions.size());
  // The lit side (+x) is brighter than the far side (-x).
  int lit = 0, dark = 0;
  for (int v = 0; v < mesh_->num_vertices(); ++v) {
    if (mesh_->positions[v][0] > 8.0) lit += ply.colours[v][0];
    if (mesh_->positions[v][0] < -8.0) dark += ply.colours[v][0];
  }
  EXPECT_GT(lit, 4 * dark);
}

TEST_F(MeshRenderCliTest, RelightAndSpotsMatchTheTruthWithinTheKnownFactor) {
  const RunResult r = RunLucent({"render",
                                 RunPath(),
                                 "--relight",
                                 (Sweep() / "truth" / "relight.csv").string(),
                                 "--out",
                                 Path("relit")});
  ASSERT_EQ(r.exit_code, 0) << r;
  // The list lies in the sweep's truth/: each light is scored against its truth frame.
  EXPECT_THAT(r.err, HasSubstr("render: 0001 against ")) << r;
  EXPECT_THAT(r.err, HasSubstr("log RMS 0.0488 pooled")) << r;  // ln 1.05
  for (const RelightRow& row : *lights_) {
    const std::string id = Numbered(row.id).substr(0, 4);
    const Frame model = ReadExrFrame(Path("relit/" + id + ".exr"), {"R", "G", "B"});
    const Frame truth =
        ReadExrFrame((Sweep() / "truth" / "relight" / (id + ".exr")).string(), {"R", "G", "B"});
    ASSERT_EQ(model.width, mesh_->num_vertices());
    for (size_t i = 0; i < truth.pixels.size(); ++i)
      if (truth.pixels[i] > 3 * kNoiseFloor) {
        ASSERT_NEAR(std::log(truth.pixels[i] / model.pixels[i]), std::log(kTruthFactor), 1e-5)
            << "light " << id << " value " << i;
      }
    EXPECT_TRUE(fs::exists(Path("relit/" + id + "_image.exr")));
    EXPECT_EQ(ReadPly(Path("relit/" + id + ".ply")).colours.size(), mesh_->positions.size());
  }

  const RunResult s = RunLucent({"render",
                                 RunPath(),
                                 "--spots",
                                 (Sweep() / "truth" / "heldout.csv").string(),
                                 "--out",
                                 Path("heldout")});
  ASSERT_EQ(s.exit_code, 0) << s;
  EXPECT_THAT(s.err, HasSubstr("log RMS 0.0488 pooled")) << s;
  const Frame model = ReadExrFrame(Path("heldout/0001.exr"), {"R", "G", "B"});
  const Frame truth =
      ReadExrFrame((Sweep() / "truth" / "heldout" / "0001.exr").string(), {"R", "G", "B"});
  HeldOutOptions options;
  options.noise_floor = kNoiseFloor;
  const HeldOutError e = ComputeMeshHeldOutError(*mesh_, model, truth, 300, options);
  EXPECT_NEAR(e.overall.log_rms, std::log(kTruthFactor), kLogRmsTolerance) << e;
}

TEST_F(MeshRenderCliTest, ReportShowsTablesMapsRelightsAndHeldOut) {
  const RunResult r =
      RunLucent({"report", RunPath(), "--out", Path("report"), "--sweep", Sweep().string()});
  ASSERT_EQ(r.exit_code, 0) << r;
  std::ifstream in(Path("report/report.json"));
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_EQ(j["kind"], "mesh");
  EXPECT_EQ(j["mesh"]["vertices"], mesh_->num_vertices());
  ASSERT_TRUE(j["heldout"]["available"].get<bool>()) << j["heldout"];
  EXPECT_NEAR(j["heldout"]["variants"][0]["log_rms"].get<double>(),
              std::log(kTruthFactor),
              kLogRmsTolerance);
  ASSERT_TRUE(j["relight"]["available"].get<bool>()) << j["relight"];
  ASSERT_EQ(j["relight"]["lights"].size(), 2u);
  EXPECT_EQ(j["relight"]["lights"][0]["where"], "behind");
  EXPECT_EQ(j["relight"]["lights"][1]["where"], "front/side");
  for (const auto& l : j["relight"]["lights"]) {
    EXPECT_NEAR(l["log_rms"].get<double>(), std::log(kTruthFactor), kLogRmsTolerance);
    EXPECT_TRUE(fs::exists(Path("report/" + l["file"].get<std::string>())));
  }
  // 642 / 50 rounded up: vertices 7, 57, ... are marked interpolated.
  EXPECT_EQ(j["statuses"]["counts"]["iso_shared"]["interpolated"], 13);
  // The samples of the fixture are not stored (no mesh fit ran): Fig. 3 shows the models alone.
  EXPECT_EQ(j["fig3"].size(), 3u);
  for (const char* f : {"logE_iso_shared.png",
                        "texture.png",
                        "order.png",
                        "falloff.png",
                        "status.png",
                        "fig3_best.png",
                        "report.html"})
    EXPECT_TRUE(fs::exists(Path(std::string("report/") + f))) << f;
}

TEST_F(MeshRenderCliTest, ReportWithoutTheSweepSaysSo) {
  const RunResult r = RunLucent({"report", RunPath(), "--out", Path("report_nosweep")});
  ASSERT_EQ(r.exit_code, 0) << r;
  std::ifstream in(Path("report_nosweep/report.json"));
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_FALSE(j["heldout"]["available"].get<bool>());
  EXPECT_FALSE(j["relight"]["available"].get<bool>());
  EXPECT_THAT(j["relight"]["note"].get<std::string>(), HasSubstr("no sweep given"));
  EXPECT_TRUE(fs::exists(Path("report_nosweep/logE_iso_shared.png")));
}

TEST_F(MeshRenderCliTest, BadInputFailsCleanly) {
  const auto expect_fail = [&](const std::vector<std::string>& args,
                               int code,
                               const std::string& what,
                               const std::string& out) {
    const RunResult r = RunLucent(args);
    EXPECT_EQ(r.exit_code, code) << r;
    ASSERT_EQ(ErrorLines(r.err).size(), 1u) << r;
    EXPECT_THAT(r.err, HasSubstr(what)) << r;
    EXPECT_FALSE(fs::exists(out)) << out;
  };
  expect_fail(
      {"render", RunPath(), "--diffuse", "--out", Path("d.exr")}, 2, "mesh run", Path("d.exr"));
  expect_fail(
      {"render", RunPath(), "--spot", "1,2", "--out", Path("s.exr")}, 2, "mesh run", Path("s.exr"));
  expect_fail(
      {"render", RunPath(), "--light", "0,0", "--out", Path("l.exr")}, 2, "--light", Path("l.exr"));
  expect_fail(
      {"render", RunPath(), "--light", "0,0,50", "--view", "1,2,3,1,2,3", "--out", Path("v.exr")},
      2,
      "view",
      Path("v.exr"));
  expect_fail({"render", RunPath(), "--relight", Path("missing.csv"), "--out", Path("rdir")},
              1,
              "missing.csv",
              Path("rdir"));
  // A planar held-out list on a mesh run: the header names what is wrong.
  std::ofstream(Path("planar.csv")) << "id,x_px,y_px\n0,1,2\n";
  expect_fail({"render", RunPath(), "--spots", Path("planar.csv"), "--out", Path("pdir")},
              1,
              "planar.csv",
              Path("pdir"));
}

}  // namespace
}  // namespace lucent
