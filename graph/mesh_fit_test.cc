// `RunFit` on mesh sweeps of the model-based generator (nodes/test_mesh_sweep.h): the per-vertex
// Eq. 9 fits recover the known profile, channel scales and texture; the lit vertex's reflection
// is skipped; garbage frames are filtered out and interpolated from mesh neighbours; with an
// anisotropic medium the tangent-frame variant beats the isotropic one.

#include <gtest/gtest.h>

#include <atomic>
#include <functional>
#include <cmath>
#include <filesystem>
#include <random>

#include "graph/fit_run.h"
#include "nodes/fit_config.h"
#include "nodes/test_mesh_sweep.h"
#include "storage/exr_io.h"
#include "storage/mesh_sweep.h"
#include "storage/run_file.h"

namespace lucent {
namespace {

namespace fs = std::filesystem;

std::string TempDir(const std::string& name) {
  return (fs::current_path() / ("mesh_fit_test_" + name)).string();
}

FitRunSummary Fit(const std::string& sweep, const std::string& run,
                  std::vector<std::string> variants) {
  FitRunOptions o;
  o.sweep_dir = sweep;
  o.manifest = LoadSweepManifest(sweep);
  o.run_path = run;
  o.config.variants = std::move(variants);
  return RunFit(o);
}

TEST(MeshFit, RecoversTheProfileAndScalesExactly) {
  TestMeshSweepOptions o;
  o.texture_amplitude = 0.0;
  o.read_noise = 1e-9;
  const std::string dir = TempDir("exact");
  const TriangleMesh mesh = WriteTestMeshSweep(dir, o);
  const FitRunSummary s = Fit(dir, dir + ".h5", {"iso_shared"});
  EXPECT_EQ(s.points, mesh.num_vertices());
  EXPECT_EQ(s.frames_spot, s.frames);
  ASSERT_EQ(s.variant_summary.size(), 1u);
  const VariantSummary& v = s.variant_summary[0];
  EXPECT_EQ(v.num_fitted, mesh.num_vertices()) << v;
  // Noise-free data of the model itself (float32 frames: 1e-7 relative).
  for (double e : v.mean_log_error) EXPECT_LT(e, 0.01) << v;
  const RunFile run = RunFile::OpenReadOnly(dir + ".h5");
  ASSERT_TRUE(run.IsMeshRun());
  EXPECT_EQ(run.info().mesh->mesh.num_vertices(), mesh.num_vertices());
  const TextureMap texture = run.ReadTexture(0);
  double worst_rd = 0.0, worst_scale = 0.0, worst_rho = 0.0;
  for (int p = 0; p < mesh.num_vertices(); ++p) {
    const PointResult r = run.ReadPointResult(0, p);
    ASSERT_EQ(r.status, PointStatus::kFitted) << p;
    for (double rr : {0.8, 2.0, 4.0, 8.0})
      worst_rd = std::max(worst_rd, std::abs(std::log(r.model.Eval(0, rr, 0.0) /
                                                      o.profile.Eval(rr))));
    for (int ch = 0; ch < 3; ++ch) {
      worst_scale =
          std::max(worst_scale, std::abs(std::log(r.model.Eval(ch, 2.0, 0.0) /
                                                  r.model.Eval(0, 2.0, 0.0) / o.channel_scale[ch])));
      worst_rho = std::max(worst_rho, std::abs(std::log(texture.rho[p * 3 + ch])));
    }
  }
  EXPECT_LT(worst_rd, 0.02);
  EXPECT_LT(worst_scale, 0.01);
  EXPECT_LT(worst_rho, 0.02);
}

// RMS of ln(rho(xo) Rd_i(|xo - xi|) / truth) over pairs whose truth is 30 x above the noise.
double PredictionLogRms(const std::string& dir, const TestMeshSweepOptions& o,
                        const TriangleMesh& mesh) {
  const RunFile run = RunFile::OpenReadOnly(dir + ".h5");
  const TextureMap texture = run.ReadTexture(0);
  const std::vector<TangentFrame> frames = VertexTangentFrames(VertexNormals(mesh));
  double sum2 = 0.0;
  int n = 0;
  for (int i = 0; i < mesh.num_vertices(); i += 5) {
    const PointResult r = run.ReadPointResult(0, i);
    for (int xo = 0; xo < mesh.num_vertices(); ++xo) {
      if (xo == i) continue;
      const double rr = Norm(mesh.positions[xo] - mesh.positions[i]);
      for (int ch = 0; ch < 3; ++ch) {
        const double truth = TestMeshValue(o, mesh, frames, i, xo, ch);
        if (truth < 30 * 1e-5) continue;
        const double e = std::log(texture.rho[xo * 3 + ch] * r.model.Eval(ch, rr, 0.0) / truth);
        sum2 += e * e;
        ++n;
      }
    }
  }
  EXPECT_GT(n, 10000);
  return std::sqrt(sum2 / n);
}

TEST(MeshFit, NoisyTexturedSweepIsAsGoodAsItsNoiseFreeTwin) {
  TestMeshSweepOptions o;
  const std::string dir = TempDir("textured");
  const TriangleMesh mesh = WriteTestMeshSweep(dir, o);
  const FitRunSummary s = Fit(dir, dir + ".h5", {"iso_shared"});
  EXPECT_EQ(s.variant_summary[0].num_fitted, mesh.num_vertices());
  TestMeshSweepOptions twin = o;
  twin.read_noise = 1e-9;
  const std::string twin_dir = TempDir("textured_twin");
  WriteTestMeshSweep(twin_dir, twin);
  Fit(twin_dir, twin_dir + ".h5", {"iso_shared"});
  const double noisy = PredictionLogRms(dir, o, mesh);
  const double exact = PredictionLogRms(twin_dir, o, mesh);
  // What is left without noise is Eq. 2's own ambiguity: each Rd_i absorbs the texture around
  // xi (amplitude 0.3 here), which Eq. 6's mean over xi cannot give back to every pair.
  EXPECT_LT(exact, 0.1);
  // The noise (3 % at 30 x the floor, less above) adds little on top (the planar pipeline's
  // criterion: within 10 % of the noise-free twin).
  EXPECT_LT(noisy, 1.1 * exact) << "noisy " << noisy << ", noise-free " << exact;
}

TEST(MeshFit, GarbageFramesAreFilteredOutAndInterpolated) {
  TestMeshSweepOptions o;
  o.subdivisions = 2;
  o.heldout_stride = 0;
  const std::string dir = TempDir("garbage");
  const TriangleMesh mesh = WriteTestMeshSweep(dir, o);
  // Frames 5 and 40 become random noise of the signal's range: no stable fit at any order.
  std::mt19937 rng(3);
  // Log-uniform over four decades: the log spread (2.7) of no possible profile.
  std::uniform_real_distribution<float> u(-4.0f, 0.0f);
  for (int f : {5, 40}) {
    char name[32];
    std::snprintf(name, sizeof(name), "%06d.exr", f);
    const std::string path = (fs::path(dir) / "frames" / name).string();
    Frame frame = ReadExrFrame(path, o.channels);
    for (float& x : frame.pixels) x = std::pow(10.0f, u(rng));
    WriteExrFrame(path, frame);
  }
  const FitRunSummary s = Fit(dir, dir + ".h5", {"iso_shared"});
  const VariantSummary& v = s.variant_summary[0];
  EXPECT_EQ(v.num_interpolated, 2) << v;
  EXPECT_EQ(v.num_fitted, mesh.num_vertices() - 2) << v;
  const RunFile run = RunFile::OpenReadOnly(dir + ".h5");
  const std::vector<MeshLightRow> lights =
      ReadMeshLightsCsv((fs::path(dir) / "lights.csv").string(), "frame", mesh.num_vertices());
  for (int f : {5, 40}) {
    const int vertex = lights[f].vertex;
    const PointResult r = run.ReadPointResult(0, vertex);
    EXPECT_EQ(r.status, PointStatus::kInterpolated) << vertex;
    // The model is a copy of a fitted mesh neighbour's.
    const std::vector<std::vector<int>> nb = VertexNeighbours(mesh);
    bool copied = false;
    for (int w : nb[vertex]) {
      const PointResult n = run.ReadPointResult(0, w);
      copied = copied || (n.status == PointStatus::kFitted && n.model.Eval(0, 2.0, 0.0) ==
                                                                   r.model.Eval(0, 2.0, 0.0));
    }
    EXPECT_TRUE(copied) << vertex;
  }
}

TEST(MeshFit, TangentFrameSegmentsFollowAnAnisotropicMedium) {
  TestMeshSweepOptions o;
  o.subdivisions = 3;
  o.stretch = 1.6;
  o.texture_amplitude = 0.0;
  o.heldout_stride = 0;
  const std::string dir = TempDir("aniso");
  WriteTestMeshSweep(dir, o);
  const FitRunSummary s = Fit(dir, dir + ".h5", {"iso_shared", "seg8_shared"});
  const double iso = s.variant_summary[0].mean_log_error[0];
  const double seg8 = s.variant_summary[1].mean_log_error[0];
  // A 1.6x stretch is a 25 % log error at 1 mm along the tangent for the isotropic model; the
  // 8 segments of the tangent frame follow it.
  EXPECT_LT(seg8, 0.6 * iso) << "iso " << iso << ", seg8 " << seg8;
}

// Stops a mesh fit where `when` says (from the progress reports), resumes it, and compares
// every result with an uninterrupted run's.
void ExpectResumeIsExact(const std::string& name,
                         const std::function<bool(const FitProgress&)>& when,
                         int expected_not_done) {
  TestMeshSweepOptions o;
  o.subdivisions = 2;
  o.heldout_stride = 0;
  const std::string dir = TempDir(name);
  const TriangleMesh mesh = WriteTestMeshSweep(dir, o);
  const std::vector<std::string> variants = {"iso_shared", "seg8_shared"};
  Fit(dir, dir + "_whole.h5", variants);
  std::atomic<bool> stop{false};
  FitRunOptions opt;
  opt.sweep_dir = dir;
  opt.manifest = LoadSweepManifest(dir);
  opt.run_path = dir + "_resumed.h5";
  opt.config.variants = variants;
  opt.config.pipeline.commit_every = 16;
  opt.stop = &stop;
  opt.progress = [&](const FitProgress& p) {
    if (when(p)) stop = true;
  };
  ASSERT_TRUE(RunFit(opt).stopped);
  {
    const RunFile partial = RunFile::OpenReadOnly(opt.run_path);
    int not_done = 0;
    for (PointStatus s : partial.ReadPointStatuses(0)) not_done += s == PointStatus::kNotDone;
    if (expected_not_done >= 0) {
      EXPECT_EQ(not_done, expected_not_done);
    }
    EXPECT_FALSE(partial.HasSummary());
  }
  opt.stop = nullptr;
  opt.progress = nullptr;
  opt.resume = true;
  ASSERT_FALSE(RunFit(opt).stopped);
  const RunFile whole = RunFile::OpenReadOnly(dir + "_whole.h5");
  const RunFile resumed = RunFile::OpenReadOnly(opt.run_path);
  for (int v = 0; v < 2; ++v) {
    for (int p = 0; p < mesh.num_vertices(); ++p)
      EXPECT_EQ(whole.ReadPointResult(v, p), resumed.ReadPointResult(v, p)) << v << " " << p;
    EXPECT_EQ(whole.ReadTexture(v).rho, resumed.ReadTexture(v).rho);
  }
  EXPECT_EQ(whole.ReadSummary()[0].mean_log_error, resumed.ReadSummary()[0].mean_log_error);
}

TEST(MeshFit, ARunStoppedAfterDetectionResumesToTheSameResult) {
  // The detection stage's last report: nothing is fitted yet.
  ExpectResumeIsExact(
      "resume_detection",
      [](const FitProgress& p) { return p.stage == "detection" && p.done == p.total; },
      /*expected_not_done=*/162);
}

TEST(MeshFit, ARunStoppedWhileFittingOrLaterResumesToTheSameResult) {
  // Progress arrives at most every 0.5 s, so where the stop lands (fitting, texture) depends on
  // the machine; the result may not.
  ExpectResumeIsExact(
      "resume_fitting",
      [](const FitProgress& p) { return p.stage == "fitting" || p.stage == "texture"; },
      /*expected_not_done=*/-1);
}

}  // namespace
}  // namespace lucent
