#include "storage/run_file.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <hdf5.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace lucent {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// A fresh path in the test's working directory.
std::string TempPath(const std::string& name) {
  const std::string path = (fs::current_path() / ("run_file_test_" + name + ".h5")).string();
  fs::remove(path);
  fs::remove(path + ".partial");
  return path;
}

RunInfo SmallInfo() {
  RunInfo info;
  info.sweep_fingerprint = "sweep: manifest=abc, frames=000000.exr..000009.exr, 5x4";
  info.config_fingerprint = "fitting:\n  max_terms: 3\n";
  info.width = 5;
  info.height = 4;
  info.channels = {"R", "G", "B"};
  info.pixel_pitch_mm = 0.125;
  info.noise_floor = 0.002;
  info.saturation = 60.0;
  info.variants = {{"iso_n3", VariantKind::kExponential, 1, false, 3},
                   {"aniso8_shared", VariantKind::kExponential, 8, true, 3},
                   {"dipole", VariantKind::kDipole, 1, false, 1}};
  info.counter_names = {"frames_read", "frames_no_spot", "points_fitted"};
  return info;
}

PointSamples MakeSamples(int point, int n) {
  PointSamples s;
  s.num_channels = 3;
  for (int i = 0; i < n; ++i) {
    s.r_mm.push_back(0.1 * i + 0.013 * point);
    s.theta.push_back(std::fmod(0.37 * i, 6.2));
    for (int ch = 0; ch < 3; ++ch) s.value.push_back(std::exp(-0.3 * i) * (1.0 + 0.1 * ch) + 1e-9);
  }
  return s;
}

PointResult MakeIsoResult(int point) {
  PointResult r;
  r.status = PointStatus::kFitted;
  std::vector<ExpProfile> per_channel;
  for (int ch = 0; ch < 3; ++ch) {
    ExpProfile p;
    for (int k = 0; k <= (point + ch) % 3; ++k) {
      p.c.push_back(1.0 / (k + 1) + 0.01 * point);
      p.falloff_per_mm.push_back(5.0 / (k + 1));
    }
    per_channel.push_back(p);
  }
  r.model = MakeIsotropicModel(per_channel);
  r.log_error = {0.03, 0.04 + 0.001 * point, 0.05};
  return r;
}

PointResult MakeSharedResult(int point) {
  PointResult r;
  r.status = PointStatus::kInterpolated;
  r.model.num_segments = 8;
  r.model.num_channels = 3;
  r.model.shared_falloff = true;
  r.model.channel_scale = {1.0, 0.8, 0.6 + 0.01 * point};
  for (int l = 0; l < 8; ++l) r.model.profiles.push_back(ExpProfile{{2.0, 0.5 + l}, {3.0, 0.25}});
  r.log_error = {0.1, 0.02, kNaN};
  return r;
}

PointResult MakeDipoleResult(int point) {
  PointResult r;
  r.status = PointStatus::kFitted;
  for (int ch = 0; ch < 3; ++ch)
    r.dipole.push_back(DipoleParams{Medium{2.0 + ch, 0.01 * (point + 1), 0.0, 1.3}, -0.5 * ch});
  r.log_error = {0.05, 0.06, 0.07};
  return r;
}

// A texture that differs per variant (rho and counts both depend on `variant`).
TextureMap MakeTexture(int variant = 0) {
  TextureMap t;
  t.width = 5;
  t.height = 4;
  t.num_channels = 3;
  for (int i = 0; i < 60; ++i) {
    t.rho.push_back(0.5 + 0.01 * i + 0.25 * variant);
    t.count.push_back((i + variant) % 7);
  }
  t.num_empty = static_cast<int>(std::count(t.count.begin(), t.count.end(), 0));
  return t;
}

// Writes frames, a selection, samples, one result of each kind, the texture, counters and the
// summary, and commits.
void WriteEverything(RunFile& run) {
  run.AppendFrame({0, "frames/000000.exr", FrameStatus::kSpot, 1.25, 2.5, 0.9, ""});
  run.AppendFrame({1, "frames/000001.exr", FrameStatus::kNoSpot, kNaN, kNaN, kNaN, ""});
  run.AppendFrame({2, "frames/000002.exr", FrameStatus::kMultipleSpots, kNaN, kNaN, 0.1, ""});
  std::vector<int32_t> selection(20, -1);
  selection[7] = 0;
  selection[3] = 2;
  run.WriteSelection(selection);
  run.WritePointSamples(7, MakeSamples(7, 300));
  run.WritePointSamples(3, MakeSamples(3, 0));
  run.WritePointSamples(12, MakeSamples(12, 1500));
  run.WritePointResult(0, 7, MakeIsoResult(7));
  run.WritePointResult(0, 3, PointResult{PointStatus::kNoSamples, {}, {}, {}});
  run.WritePointResult(1, 7, MakeSharedResult(7));
  run.WritePointResult(2, 7, MakeDipoleResult(7));
  run.WritePointResult(2, 12, PointResult{PointStatus::kFailed, {}, {}, {0.5, 0.6, 0.7}});
  for (int v = 0; v < 3; ++v) run.WriteTexture(v, MakeTexture(v));
  run.SetCounter("frames_read", 3);
  run.SetCounter("frames_no_spot", 1);
  run.WriteSummary({{1, 0, 0, 1, {0.03, 0.04, 0.05}, 2.0, 1.5},
                    {0, 0, 1, 0, {0.1, 0.02, kNaN}, 2.0, 9.0},
                    {1, 1, 0, 0, {0.05, 0.06, 0.07}, 1.0, 4.0}});
  run.Commit();
}

TEST(RunFile, RoundTripsEverything) {
  const std::string path = TempPath("round_trip");
  const RunInfo info = SmallInfo();
  RunFileOptions options;
  options.sample_chunk_rows = 256;
  {
    RunFile run = RunFile::Create(path, info, options);
    WriteEverything(run);
  }
  EXPECT_FALSE(fs::exists(path + ".partial"));
  const RunFile run = RunFile::OpenReadOnly(path);
  EXPECT_EQ(run.info().sweep_fingerprint, info.sweep_fingerprint);
  EXPECT_EQ(run.info().config_fingerprint, info.config_fingerprint);
  EXPECT_EQ(run.info().channels, info.channels);
  EXPECT_EQ(run.info().width, 5);
  EXPECT_EQ(run.info().height, 4);
  EXPECT_EQ(run.info().pixel_pitch_mm, 0.125);
  EXPECT_EQ(run.info().noise_floor, 0.002);
  EXPECT_EQ(run.info().saturation, 60.0);
  ASSERT_EQ(run.info().variants.size(), 3u);
  EXPECT_EQ(run.info().variants[1].num_segments, 8);
  EXPECT_TRUE(run.info().variants[1].shared_falloff);
  EXPECT_EQ(run.info().variants[2].kind, VariantKind::kDipole);
  EXPECT_EQ(run.info().counter_names, info.counter_names);
  EXPECT_EQ(run.commit_count(), 2);

  const std::vector<FrameRecord> frames = run.ReadFrames();
  ASSERT_EQ(frames.size(), 3u);
  EXPECT_EQ(frames[0],
            (FrameRecord{0, "frames/000000.exr", FrameStatus::kSpot, 1.25, 2.5, 0.9, ""}));
  EXPECT_EQ(frames[1],
            (FrameRecord{1, "frames/000001.exr", FrameStatus::kNoSpot, kNaN, kNaN, kNaN, ""}));
  EXPECT_EQ(frames[2].status, FrameStatus::kMultipleSpots);
  EXPECT_EQ(run.NumFramesDone(), 3);

  ASSERT_TRUE(run.HasSelection());
  const std::vector<int32_t> selection = run.ReadSelection();
  EXPECT_EQ(selection[7], 0);
  EXPECT_EQ(selection[3], 2);
  EXPECT_EQ(selection[0], -1);

  for (int point : {7, 12}) {
    PointSamples expected = MakeSamples(point, point == 7 ? 300 : 1500);
    RunFile::RoundToStored(&expected);
    const PointSamples got = run.ReadPointSamples(point);
    EXPECT_EQ(got.num_channels, 3);
    EXPECT_EQ(got.r_mm, expected.r_mm) << "point " << point;
    EXPECT_EQ(got.theta, expected.theta) << "point " << point;
    EXPECT_EQ(got.value, expected.value) << "point " << point;
    EXPECT_EQ(run.GetSampleRange(point).first_row % 256, 0) << run.GetSampleRange(point);
  }
  EXPECT_TRUE(run.HasSamples(3));
  EXPECT_EQ(run.GetSampleRange(3).count, 0);
  EXPECT_EQ(run.ReadPointSamples(3).size(), 0);
  EXPECT_FALSE(run.HasSamples(0));
  // 300 rows pad to 256 * 2, 1500 to 256 * 6.
  EXPECT_EQ(run.NumSampleRows(), 256 * 8);

  EXPECT_EQ(run.ReadPointResult(0, 7), MakeIsoResult(7)) << run.ReadPointResult(0, 7);
  EXPECT_EQ(run.GetPointStatus(0, 3), PointStatus::kNoSamples);
  EXPECT_EQ(run.ReadPointResult(1, 7), MakeSharedResult(7)) << run.ReadPointResult(1, 7);
  EXPECT_EQ(run.ReadPointResult(2, 7), MakeDipoleResult(7)) << run.ReadPointResult(2, 7);
  const PointResult failed = run.ReadPointResult(2, 12);
  EXPECT_EQ(failed.status, PointStatus::kFailed);
  EXPECT_TRUE(failed.dipole.empty());
  EXPECT_EQ(failed.log_error, (std::vector<double>{0.5, 0.6, 0.7}));
  EXPECT_EQ(run.GetPointStatus(1, 0), PointStatus::kNotDone);
  const std::vector<PointStatus> statuses = run.ReadPointStatuses(0);
  EXPECT_EQ(std::count(statuses.begin(), statuses.end(), PointStatus::kNotDone), 18);

  ASSERT_TRUE(run.HasTexture());
  for (int v = 0; v < 3; ++v) {
    ASSERT_TRUE(run.HasTexture(v));
    const TextureMap texture = run.ReadTexture(v);
    EXPECT_EQ(texture.rho, MakeTexture(v).rho) << "variant " << v;
    EXPECT_EQ(texture.count, MakeTexture(v).count) << "variant " << v;
    EXPECT_EQ(texture.num_empty, MakeTexture(v).num_empty) << "variant " << v;
  }

  EXPECT_EQ(run.GetCounter("frames_read"), 3);
  EXPECT_EQ(run.GetCounter("frames_no_spot"), 1);
  EXPECT_EQ(run.GetCounter("points_fitted"), 0);
  ASSERT_TRUE(run.HasSummary());
  const std::vector<VariantSummary> summary = run.ReadSummary();
  ASSERT_EQ(summary.size(), 3u);
  EXPECT_EQ(summary[1], (VariantSummary{0, 0, 1, 0, {0.1, 0.02, kNaN}, 2.0, 9.0})) << summary[1];
  EXPECT_EQ(summary[2].ms_per_point, 4.0);
}

TEST(RunFile, FramesOutsideTheFieldKeepTheirStatusAndPosition) {
  // A spot detected beyond the frame's edge (only its glow in the frame) is `outside`, with the
  // fitted centre outside the field.
  const std::string path = TempPath("outside");
  {
    RunFile run = RunFile::Create(path, SmallInfo());
    run.AppendFrame({0, "frames/000000.exr", FrameStatus::kOutside, -1.25, 2.5, 40.0, ""});
    run.AppendFrame({1, "frames/000001.exr", FrameStatus::kBadData, kNaN, kNaN, kNaN, ""});
    run.Commit();
  }
  const RunFile run = RunFile::OpenReadOnly(path);
  const std::vector<FrameRecord> frames = run.ReadFrames();
  ASSERT_EQ(frames.size(), 2u);
  EXPECT_EQ(frames[0],
            (FrameRecord{0, "frames/000000.exr", FrameStatus::kOutside, -1.25, 2.5, 40.0, ""}));
  EXPECT_EQ(frames[1].status, FrameStatus::kBadData);
  EXPECT_STREQ(ToString(FrameStatus::kOutside), "outside");
}

TEST(RunFile, MeshRunsKeepTheirGeometry) {
  const std::string path = TempPath("mesh");
  RunInfo info = SmallInfo();
  MeshRunGeometry geometry;
  geometry.mesh = IcoSphere(2.0, 1);
  info.width = geometry.mesh.num_vertices();
  info.height = 1;
  info.pixel_pitch_mm = 1.0;
  geometry.frame_vertex = {3, -1, 7};
  geometry.frame_position_mm = {
      geometry.mesh.positions[3], {kNaN, kNaN, kNaN}, geometry.mesh.positions[7]};
  info.mesh = geometry;
  {
    RunFile run = RunFile::Create(path, info);
    EXPECT_TRUE(run.IsMeshRun());
    run.WritePointSamples(41, MakeSamples(41, 10));
    run.Commit();
  }
  {
    const RunFile read = RunFile::OpenReadOnly(path);
    ASSERT_TRUE(read.IsMeshRun());
    EXPECT_EQ(*read.info().mesh, geometry) << *read.info().mesh;
    EXPECT_EQ(read.ReadPointSamples(41).size(), 10);
  }
  // Resuming with another mesh is refused; with the same one it continues.
  EXPECT_NO_THROW(RunFile::Resume(path, info));
  RunInfo moved = info;
  moved.mesh->mesh.positions[0][0] += 1e-6;
  EXPECT_THAT([&] { RunFile::Resume(path, moved); },
              ::testing::ThrowsMessage<DataError>(HasSubstr("differ from this run's")));
  // A planar file is no mesh run; a mesh geometry that does not match the field is refused.
  const std::string planar = TempPath("planar");
  RunFile::Create(planar, SmallInfo());
  EXPECT_FALSE(RunFile::OpenReadOnly(planar).IsMeshRun());
  RunInfo bad = info;
  bad.width += 1;
  std::string why;
  EXPECT_FALSE(bad.Check(&why));
  EXPECT_EQ(why, "a mesh run's field must be its vertex count x 1");
  bad = info;
  bad.mesh->frame_vertex[0] = info.width;
  EXPECT_FALSE(bad.Check(&why));
  EXPECT_EQ(why, "mesh: a frame's lit vertex is out of range");
}

TEST(RunFile, ResumeKeepsCommittedWorkAndDropsTheRest) {
  const std::string path = TempPath("resume");
  const RunInfo info = SmallInfo();
  RunFileOptions options;
  options.sample_chunk_rows = 64;
  SampleRange uncommitted_range;
  {
    RunFile run = RunFile::Create(path, info, options);
    for (int f = 0; f < 5; ++f)
      run.AppendFrame(
          {f, "frames/" + std::to_string(f) + ".exr", FrameStatus::kSpot, f + 0.5, 1.5, 1.0, ""});
    run.SetCounter("frames_read", 5);
    run.Commit();
    run.AppendFrame({5, "frames/5.exr", FrameStatus::kNoSpot, kNaN, kNaN, kNaN, ""});
    run.WritePointSamples(2, MakeSamples(2, 100));
    run.WritePointResult(0, 2, MakeIsoResult(2));
    run.SetCounter("frames_read", 6);
    run.Commit();
    // Everything below is never committed: the destructor closes the file as a crash would
    // leave it, except that HDF5 gets to flush.
    run.AppendFrame({6, "frames/6.exr", FrameStatus::kSpot, 3.0, 3.0, 1.0, ""});
    run.WritePointSamples(4, MakeSamples(4, 70));
    uncommitted_range = run.GetSampleRange(4);
    run.WritePointResult(0, 4, MakeIsoResult(4));
    run.WritePointResult(2, 2, MakeDipoleResult(2));
    run.WriteSelection(std::vector<int32_t>(20, 1));
    run.WriteTexture(1, MakeTexture(1));
    run.SetCounter("frames_read", 7);
  }
  RunFile run = RunFile::Resume(path, info);
  EXPECT_EQ(run.commit_count(), 3);
  EXPECT_EQ(run.NumFramesDone(), 6);
  EXPECT_EQ(run.NumFrames(), 6);
  EXPECT_EQ(run.ReadFrames().back().status, FrameStatus::kNoSpot);
  EXPECT_EQ(run.GetCounter("frames_read"), 6);
  EXPECT_TRUE(run.HasSamples(2));
  EXPECT_FALSE(run.HasSamples(4));
  EXPECT_EQ(run.NumSampleRows(), 128);
  EXPECT_EQ(run.GetPointStatus(0, 2), PointStatus::kFitted);
  EXPECT_EQ(run.GetPointStatus(0, 4), PointStatus::kNotDone);
  EXPECT_EQ(run.GetPointStatus(2, 2), PointStatus::kNotDone);
  EXPECT_FALSE(run.HasSelection());
  EXPECT_FALSE(run.HasTexture());
  EXPECT_FALSE(run.HasTexture(1));
  EXPECT_EQ(run.ReadTexture(1).rho, std::vector<double>(60, 1.0));
  EXPECT_EQ(run.ReadPointResult(0, 2), MakeIsoResult(2));

  // Redoing the dropped work lands exactly where it was.
  run.AppendFrame({6, "frames/6.exr", FrameStatus::kSpot, 3.0, 3.0, 1.0, ""});
  run.WritePointSamples(4, MakeSamples(4, 70));
  EXPECT_EQ(run.GetSampleRange(4).first_row, uncommitted_range.first_row);
  EXPECT_EQ(run.GetSampleRange(4).count, 70);
  run.WritePointResult(0, 4, MakeIsoResult(4));
  run.Commit();
  EXPECT_EQ(run.NumFramesDone(), 7);
  PointSamples expected = MakeSamples(4, 70);
  RunFile::RoundToStored(&expected);
  EXPECT_EQ(run.ReadPointSamples(4).value, expected.value);
}

TEST(RunFile, KeepsOneTexturePerVariantAcrossResume) {
  const std::string path = TempPath("textures");
  const RunInfo info = SmallInfo();
  {
    RunFile run = RunFile::Create(path, info);
    run.WriteTexture(0, MakeTexture(0));
    EXPECT_THROW(run.WriteTexture(0, MakeTexture(0)), std::logic_error);
    EXPECT_THROW(run.WriteTexture(3, MakeTexture(0)), std::invalid_argument);
    EXPECT_THROW(run.HasTexture(-1), std::invalid_argument);
    TextureMap small = MakeTexture(1);
    small.width = 4;
    EXPECT_THROW(run.WriteTexture(1, small), std::invalid_argument);
    run.WriteTexture(1, MakeTexture(1));
    run.Commit();
    // Not committed: a kill here loses it.
    run.WriteTexture(2, MakeTexture(5));
  }
  {
    RunFile run = RunFile::Resume(path, info);
    EXPECT_TRUE(run.HasTexture(0));
    EXPECT_TRUE(run.HasTexture(1));
    EXPECT_FALSE(run.HasTexture(2));
    EXPECT_FALSE(run.HasTexture());
    run.WriteTexture(2, MakeTexture(2));
    run.Commit();
  }
  const RunFile run = RunFile::OpenReadOnly(path);
  ASSERT_TRUE(run.HasTexture());
  const std::vector<TextureMap> textures = run.ReadTextures();
  ASSERT_EQ(textures.size(), 3u);
  for (int v = 0; v < 3; ++v) {
    EXPECT_EQ(textures[v].rho, MakeTexture(v).rho) << "variant " << v;
    EXPECT_EQ(textures[v].count, MakeTexture(v).count) << "variant " << v;
  }
  EXPECT_NE(textures[0].rho, textures[1].rho);
}

TEST(RunFile, UpdatesKeepWhenCommittedAndRollBackWhenNot) {
  const std::string path = TempPath("update");
  const RunInfo info = SmallInfo();
  PointResult failed{PointStatus::kFailed, {}, {}, {}};
  PointResult interpolated = MakeIsoResult(9);
  interpolated.status = PointStatus::kInterpolated;
  {
    RunFile run = RunFile::Create(path, info);
    run.WritePointSamples(2, MakeSamples(2, 50));
    run.WritePointResult(0, 2, failed);
    run.WritePointSamples(3, MakeSamples(3, 50));
    run.WritePointResult(0, 3, MakeIsoResult(3));
    run.Commit();
    // Nothing recorded yet: an update is a logic error, as a second write is.
    EXPECT_THROW(run.UpdatePointResult(0, 4, interpolated), std::logic_error);
    EXPECT_THROW(run.WritePointResult(0, 2, interpolated), std::logic_error);
    run.UpdatePointResult(0, 2, interpolated);
    run.Commit();
    EXPECT_EQ(run.ReadPointResult(0, 2), interpolated);
    // An update that is never committed: the point must come back as not done, not with the
    // new parameters under the old state, nor with the old ones.
    PointResult with_error = MakeIsoResult(3);
    with_error.log_error = {0.5, 0.5, 0.5};
    run.UpdatePointResult(0, 3, with_error);
  }
  RunFile run = RunFile::Resume(path, info);
  EXPECT_EQ(run.GetPointStatus(0, 2), PointStatus::kInterpolated);
  EXPECT_EQ(run.ReadPointResult(0, 2), interpolated);
  EXPECT_EQ(run.GetPointStatus(0, 3), PointStatus::kNotDone);
  EXPECT_TRUE(run.HasSamples(3));
}

TEST(RunFile, RefusesMissingForeignAndCorruptFiles) {
  const RunInfo info = SmallInfo();
  auto resume_error = [&](const std::string& path, const RunInfo& with) -> std::string {
    try {
      RunFile::Resume(path, with);
    } catch (const DataError& e) {
      return e.what();
    }
    return "(no error)";
  };

  const std::string missing = TempPath("missing");
  EXPECT_THAT(resume_error(missing, info), HasSubstr(missing + ": no such run file"));

  const std::string text = TempPath("text");
  std::ofstream(text) << "width: 5\n";
  EXPECT_THAT(resume_error(text, info), HasSubstr(text + ": not a Lucent run file (not an HDF5"));

  const std::string foreign = TempPath("foreign");
  {
    hid_t f = H5Fcreate(foreign.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    ASSERT_GE(f, 0);
    hid_t g = H5Gcreate2(f, "data", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    H5Gclose(g);
    H5Fclose(f);
  }
  EXPECT_THAT(resume_error(foreign, info),
              HasSubstr(foreign + ": not a Lucent run file (no attribute 'format')"));
  EXPECT_THAT([&] { RunFile::Create(foreign, info); },
              testing::ThrowsMessage<DataError>(
                  HasSubstr(foreign + ": exists and is not a Lucent run file")));
  RunFileOptions force;
  force.overwrite_foreign = true;
  RunFile::Create(foreign, info, force);  // The caller said so.
  EXPECT_EQ(RunFile::OpenReadOnly(foreign).commit_count(), 1);

  // A run file of the older format (lucent-run/2 kept a sample only when every channel was
  // valid): named as such, and a new run may replace it.
  const std::string older = TempPath("older");
  { RunFile::Create(older, info).Commit(); }
  {
    hid_t f = H5Fopen(older.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    ASSERT_GE(f, 0);
    hid_t a = H5Aopen(f, "format", H5P_DEFAULT);
    hid_t t = H5Aget_type(a);
    const char* v1 = "lucent-run/2";
    EXPECT_GE(H5Awrite(a, t, &v1), 0);
    H5Tclose(t);
    H5Aclose(a);
    H5Fclose(f);
  }
  EXPECT_THAT([&] { RunFile::OpenReadOnly(older); },
              testing::ThrowsMessage<DataError>(HasSubstr(
                  older + ": run file of another format version ('lucent-run/2', expected "
                          "'lucent-run/3'); fit the sweep again")));
  RunFile::Create(older, info);
  EXPECT_EQ(RunFile::OpenReadOnly(older).commit_count(), 1);

  const std::string ours = TempPath("ours");
  { RunFile::Create(ours, info).Commit(); }
  RunInfo other_sweep = info;
  other_sweep.sweep_fingerprint += " (one more frame)";
  auto bytes = [](const std::string& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  const std::string before = bytes(ours);
  EXPECT_THAT(resume_error(ours, other_sweep),
              HasSubstr(ours + ": the run file belongs to another sweep"));
  EXPECT_EQ(bytes(ours), before) << "a refused resume changed the file";
  RunInfo other_config = info;
  other_config.config_fingerprint = "fitting:\n  max_terms: 2\n";
  EXPECT_THAT(resume_error(ours, other_config),
              HasSubstr(ours + ": the run file was made with another fit config"));
  RunInfo other_variants = info;
  other_variants.variants.pop_back();
  EXPECT_THAT(resume_error(ours, other_variants), HasSubstr("variants or counters differ"));
  // A new run may replace our own file.
  { RunFile::Create(ours, info); }
  EXPECT_EQ(RunFile::Resume(ours, info).commit_count(), 1);

  const std::string truncated = TempPath("truncated");
  fs::copy_file(ours, truncated);
  fs::resize_file(truncated, fs::file_size(truncated) / 2);
  EXPECT_THAT(resume_error(truncated, info), HasSubstr(truncated + ": cannot open the run file"));

  const std::string garbled = TempPath("garbled");
  fs::copy_file(ours, garbled);
  {
    std::fstream io(garbled, std::ios::in | std::ios::out | std::ios::binary);
    io.seekp(8);
    const std::string junk(40, '\x5a');
    io.write(junk.data(), static_cast<std::streamsize>(junk.size()));
  }
  EXPECT_THAT(resume_error(garbled, info), HasSubstr(garbled + ": cannot open the run file"));
  EXPECT_THROW(RunFile::OpenReadOnly(garbled), DataError);
}

TEST(RunFile, ChecksItsInputs) {
  const std::string path = TempPath("checks");
  RunInfo bad = SmallInfo();
  bad.variants.push_back(bad.variants.front());
  EXPECT_THROW(RunFile::Create(path, bad), ConfigError);
  // Each variant's texture has a done bit: at most kMaxRunVariants variants.
  RunInfo many = SmallInfo();
  many.variants.clear();
  for (int v = 0; v <= kMaxRunVariants; ++v)
    many.variants.push_back(
        {std::string("v") + std::to_string(v), VariantKind::kExponential, 1, false, 1});
  std::string why;
  EXPECT_FALSE(many.Check(&why));
  EXPECT_THAT(why, HasSubstr("at most 48 variants"));
  many.variants.pop_back();
  EXPECT_TRUE(many.Check(&why)) << why;
  RunFileOptions bad_options;
  bad_options.deflate_level = 0;
  EXPECT_THROW(RunFile::Create(path, SmallInfo(), bad_options), ConfigError);

  RunFile run = RunFile::Create(path, SmallInfo());
  EXPECT_THROW(run.AppendFrame({1, "f", FrameStatus::kSpot, 0, 0, 0, ""}), std::invalid_argument);
  EXPECT_THROW(run.AppendFrame(
                   {0, std::string(kMaxFrameNameBytes + 1, 'x'), FrameStatus::kSpot, 0, 0, 0, ""}),
               DataError);
  run.WritePointSamples(1, MakeSamples(1, 10));
  EXPECT_THROW(run.WritePointSamples(1, MakeSamples(1, 10)), std::logic_error);
  EXPECT_THROW(run.WritePointSamples(20, MakeSamples(1, 10)), std::invalid_argument);
  run.WritePointResult(0, 1, MakeIsoResult(1));
  EXPECT_THROW(run.WritePointResult(0, 1, MakeIsoResult(1)), std::logic_error);
  EXPECT_THROW(run.WritePointResult(0, 2, MakeSharedResult(2)), std::invalid_argument);
  EXPECT_THROW(run.SetCounter("no_such_counter", 1), std::invalid_argument);
  EXPECT_EQ(run.VariantIndex("dipole"), 2);
  EXPECT_EQ(run.VariantIndex("nope"), -1);
}

// Every object and attribute the run file ever holds exists once Create returns: nothing is made
// after H5Fstart_swmr_write, where SWMR does not cover it. (HDF5 1.10.8 on this machine does not
// refuse such calls: the probe below sees H5Gcreate2 and H5Acreate2 succeed in SWMR mode, so the
// library would not catch a mistake; hence this check.)
herr_t CollectObject(hid_t, const char* name, const H5O_info_t* info, void* data) {
  static_cast<std::vector<std::string>*>(data)->push_back(
      std::string(name) + " attrs=" + std::to_string(info->num_attrs));
  return 0;
}

std::vector<std::string> ListObjects(const std::string& path) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  std::vector<std::string> names;
  hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  EXPECT_GE(f, 0);
  H5Ovisit2(
      f, H5_INDEX_NAME, H5_ITER_INC, CollectObject, &names, H5O_INFO_BASIC | H5O_INFO_NUM_ATTRS);
  H5Fclose(f);
  return names;
}

TEST(RunFile, CreatesEveryObjectBeforeSwmrStarts) {
  const std::string path = TempPath("skeleton");
  { RunFile::Create(path, SmallInfo()); }
  const std::vector<std::string> fresh = ListObjects(path);
  EXPECT_GE(fresh.size(), 15u);
  {
    RunFile run = RunFile::Create(path, SmallInfo());
    WriteEverything(run);
  }
  EXPECT_EQ(ListObjects(path), fresh);
}

TEST(Hdf5Swmr, DoesNotRefuseCreatingObjectsAfterStart) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  const std::string path = TempPath("swmr_probe");
  hid_t fapl = H5Pcreate(H5P_FILE_ACCESS);
  H5Pset_libver_bounds(fapl, H5F_LIBVER_LATEST, H5F_LIBVER_LATEST);
  hid_t f = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl);
  ASSERT_GE(f, 0);
  const hsize_t dims = 0, maxdims = H5S_UNLIMITED, chunk = 16;
  hid_t space = H5Screate_simple(1, &dims, &maxdims);
  hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
  H5Pset_chunk(dcpl, 1, &chunk);
  hid_t d = H5Dcreate2(f, "rows", H5T_NATIVE_INT, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
  ASSERT_GE(d, 0);
  ASSERT_GE(H5Fstart_swmr_write(f), 0);
  // What this library version does; if a later HDF5 starts refusing, this test says so.
  hid_t g = H5Gcreate2(f, "late_group", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  EXPECT_GE(g, 0);
  hid_t scalar = H5Screate(H5S_SCALAR);
  hid_t a = H5Acreate2(d, "late_attr", H5T_NATIVE_INT, scalar, H5P_DEFAULT, H5P_DEFAULT);
  EXPECT_GE(a, 0);
  const hsize_t grown = 20;
  EXPECT_GE(H5Dset_extent(d, &grown), 0);
  std::vector<int> values(20, 7);
  EXPECT_GE(H5Dwrite(d, H5T_NATIVE_INT, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data()), 0);
  if (g >= 0) H5Gclose(g);
  if (a >= 0) H5Aclose(a);
  H5Sclose(scalar);
  H5Dclose(d);
  H5Pclose(dcpl);
  H5Sclose(space);
  H5Fclose(f);
  H5Pclose(fapl);
  H5Eclear2(H5E_DEFAULT);
}

}  // namespace
}  // namespace lucent
