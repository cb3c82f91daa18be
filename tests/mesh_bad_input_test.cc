// The bad input of SPEC.md §5 for mesh sweeps (docs/mesh.md) through the `lucent fit` binary: a
// missing or corrupt mesh, bad lights tables and manifest keys are refused with exit status 1 and
// one message naming the file (and line or key), leaving no run file; single bad vertex frames
// (another size, truncated, NaN values) are skipped and counted and the run succeeds.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "nodes/test_mesh_sweep.h"
#include "storage/exr_io.h"
#include "storage/ply.h"
#include "storage/run_file.h"
#include "tests/run_lucent.h"

namespace lucent {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using testing::ErrorLines;
using testing::RunLucent;
using testing::RunResult;

constexpr int kExitBadData = 1;

class MeshBadInputTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = (fs::current_path() /
             ("mesh_bad_input_" +
              std::string(::testing::UnitTest::GetInstance()->current_test_info()->name())))
                .string();
    fs::remove_all(root_);
    fs::create_directories(root_);
    sweep_ = (fs::path(root_) / "sweep").string();
    TestMeshSweepOptions o;
    o.subdivisions = 1;
    o.heldout_stride = 0;
    WriteTestMeshSweep(sweep_, o);
    config_ = (fs::path(root_) / "fit.yaml").string();
    std::ofstream(config_) << "variants: [iso_shared]\n";
    run_ = (fs::path(root_) / "RUN.h5").string();
  }
  void TearDown() override { fs::remove_all(root_); }

  std::string In(const std::string& name) const { return (fs::path(sweep_) / name).string(); }
  RunResult Fit(const std::vector<std::string>& extra = {}) {
    std::vector<std::string> args = {"fit", sweep_, "--out", run_, "--config", config_};
    args.insert(args.end(), extra.begin(), extra.end());
    return RunLucent(args);
  }
  void ExpectRefused(const RunResult& r, const std::vector<std::string>& names) {
    EXPECT_EQ(r.exit_code, kExitBadData) << r;
    const std::vector<std::string> errors = ErrorLines(r.err);
    ASSERT_EQ(errors.size(), 1u) << r;
    EXPECT_THAT(errors[0], ::testing::StartsWith("lucent: error: fit: ")) << r;
    for (const std::string& n : names) EXPECT_THAT(errors[0], HasSubstr(n)) << r;
    EXPECT_FALSE(fs::exists(run_)) << r;
    EXPECT_FALSE(fs::exists(run_ + ".partial")) << r;
  }
  void Rewrite(const std::string& name, const std::string& text) {
    std::ofstream(In(name), std::ios::trunc) << text;
  }
  std::string Read(const std::string& name) {
    std::ifstream in(In(name));
    return std::string(std::istreambuf_iterator<char>(in), {});
  }

  std::string root_, sweep_, config_, run_;
};

TEST_F(MeshBadInputTest, TheGoodSweepFits) {
  const RunResult r = Fit();
  EXPECT_EQ(r.exit_code, 0) << r;
  EXPECT_THAT(r.err, HasSubstr("42 of 42 vertices lit")) << r;
}

TEST_F(MeshBadInputTest, MissingOrCorruptMeshIsRefused) {
  const std::string whole = Read("mesh.ply");
  fs::remove(In("mesh.ply"));
  ExpectRefused(Fit(), {"sweep.yaml", "key 'mesh'", "'mesh.ply' does not exist"});
  Rewrite("mesh.ply", whole.substr(0, whole.size() / 2));
  ExpectRefused(Fit(), {"mesh.ply: truncated"});
  Rewrite("mesh.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                      "property float y\nproperty float z\nelement face 1\n"
                      "property list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n"
                      "3 0 1 7\n");
  ExpectRefused(Fit(), {"mesh.ply: face 0: vertex index 7 out of range (3 vertices)"});
}

TEST_F(MeshBadInputTest, BadLightsAreRefusedNamingTheLine) {
  const std::string good = Read("lights.csv");
  Rewrite("lights.csv", good + "3,99,0,0,0\n");
  ExpectRefused(Fit(), {"lights.csv: line 44: vertex 99 out of range (the mesh has 42 vertices)"});
  Rewrite("lights.csv", good + "42,3,0,0,0\n");
  ExpectRefused(Fit(), {"lights.csv: frame 42 is not in the sweep (42 frames)"});
  Rewrite("lights.csv", "frame,vertex,x_mm,y_mm,z_mm\n");
  ExpectRefused(Fit(), {"lights.csv: no lights listed"});
  Rewrite("lights.csv", "frame,vertex\n0,1\n");
  ExpectRefused(Fit(), {"lights.csv: line 1: expected the header"});
}

TEST_F(MeshBadInputTest, PlanarKeysInAMeshManifestAreRefused) {
  const std::string good = Read("sweep.yaml");
  Rewrite("sweep.yaml", good + "pixel_pitch_mm: 0.1\n");
  ExpectRefused(Fit(), {"sweep.yaml: key 'pixel_pitch_mm': not used by a mesh sweep"});
}

TEST_F(MeshBadInputTest, SingleBadVertexFramesAreSkippedAndCounted) {
  // Frame 3 has another size, frame 7 is truncated, frame 9 has NaN values at two vertices.
  Frame wide = ReadExrFrame(In("frames/000003.exr"), {"R", "G", "B"});
  Frame wider = Frame::Zeros(wide.width + 1, 1, wide.channels);
  WriteExrFrame(In("frames/000003.exr"), wider);
  const std::string truncated = Read("frames/000007.exr");
  Rewrite("frames/000007.exr", truncated.substr(0, truncated.size() / 3));
  Frame nan = ReadExrFrame(In("frames/000009.exr"), {"R", "G", "B"});
  nan.at(0, 0, 1) = NAN;
  nan.at(5, 0, 0) = INFINITY;
  WriteExrFrame(In("frames/000009.exr"), nan);
  const RunResult r = Fit();
  EXPECT_EQ(r.exit_code, 0) << r;
  EXPECT_THAT(r.err, HasSubstr("1 unreadable, 1 bad data")) << r;
  // The two skipped frames' vertices take the closest other light: every vertex is still lit.
  EXPECT_THAT(r.err, HasSubstr("42 of 42 vertices lit")) << r;
  const RunFile run = RunFile::OpenReadOnly(run_);
  const std::vector<FrameRecord> frames = run.ReadFrames();
  EXPECT_EQ(frames[3].status, FrameStatus::kBadData);
  EXPECT_EQ(frames[7].status, FrameStatus::kUnreadable);
  EXPECT_EQ(frames[9].status, FrameStatus::kSpot);
}

TEST_F(MeshBadInputTest, ResumeRefusesARunOfAnotherMesh) {
  ASSERT_EQ(Fit().exit_code, 0);
  const std::uintmax_t size = fs::file_size(run_);
  PlyMesh moved = ReadPly(In("mesh.ply"));
  moved.mesh.positions[0][0] += 0.5;
  WritePly(In("mesh.ply"), moved.mesh);
  const RunResult r = Fit({"--resume"});
  EXPECT_EQ(r.exit_code, kExitBadData) << r;
  ASSERT_EQ(ErrorLines(r.err).size(), 1u) << r;
  EXPECT_THAT(ErrorLines(r.err)[0], HasSubstr("differ")) << r;
  EXPECT_EQ(fs::file_size(run_), size);
}

}  // namespace
}  // namespace lucent
