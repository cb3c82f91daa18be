// kill -9 at random moments: a child process writes a run (frames, thousands of sample rows,
// fitted points, texture, summary, commits) and is killed; the run is resumed each time and
// finished, and the final contents must equal those of an uninterrupted run bit for bit.

#include "storage/run_file.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <hdf5.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <map>
#include <random>
#include <signal.h>
#include <string>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>
#include <vector>

namespace lucent {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

constexpr int kWidth = 16;
constexpr int kHeight = 12;
constexpr int kPoints = kWidth * kHeight;
constexpr int kFrames = 400;
// Commit cadence in items, counted from the start of each phase (never from a resume).
constexpr int kFramesPerCommit = 25;
constexpr int kPointsPerCommit = 8;

RunInfo CrashInfo() {
  RunInfo info;
  info.sweep_fingerprint = "crash-test sweep";
  info.config_fingerprint = "crash-test config";
  info.width = kWidth;
  info.height = kHeight;
  info.channels = {"R", "G", "B"};
  info.pixel_pitch_mm = 0.1;
  info.noise_floor = 0.001;
  info.saturation = 100.0;
  info.variants = {{"iso_n3", VariantKind::kExponential, 1, false, 3},
                   {"aniso8_shared", VariantKind::kExponential, 8, true, 3}};
  info.counter_names = {"frames_read", "points_with_samples", "points_fitted"};
  return info;
}

int NumSamples(int point) { return point % 11 == 5 ? 0 : 40 + (point * 37) % 160; }

PointSamples Samples(int point) {
  std::mt19937 rng(1000 + point);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  PointSamples s;
  s.num_channels = 3;
  for (int i = 0; i < NumSamples(point); ++i) {
    const double r = 3.0 * u(rng);
    s.r_mm.push_back(r);
    s.theta.push_back(6.283 * u(rng));
    for (int ch = 0; ch < 3; ++ch)
      s.value.push_back(std::exp(-(1.0 + ch) * r) * (1 + 0.02 * u(rng)));
  }
  return s;
}

// A deterministic stand-in for a fit: a function of the stored samples.
PointResult Fit(const RunFile& run, int variant, int point) {
  const PointSamples s = run.ReadPointSamples(point);
  PointResult r;
  if (s.size() == 0) {
    r.status = PointStatus::kNoSamples;
    return r;
  }
  double sum = 0;
  for (double v : s.value) sum += v;
  r.status = PointStatus::kFitted;
  if (variant == 0) {
    std::vector<ExpProfile> per_channel;
    for (int ch = 0; ch < 3; ++ch) per_channel.push_back(ExpProfile{{sum, 0.5}, {1.0 + ch, 0.2}});
    r.model = MakeIsotropicModel(per_channel);
  } else {
    r.model.num_segments = 8;
    r.model.num_channels = 3;
    r.model.shared_falloff = true;
    r.model.channel_scale = {1.0, 0.5, 0.25};
    for (int l = 0; l < 8; ++l) r.model.profiles.push_back(ExpProfile{{sum / (l + 1)}, {1.5}});
  }
  r.log_error = {sum * 1e-3, 0.02, 0.03};
  return r;
}

// Runs (or continues) the whole workload; commits at fixed item counts so that an interrupted
// and an uninterrupted run commit at the same places.
void RunWorkload(const std::string& path) {
  const RunInfo info = CrashInfo();
  RunFileOptions options;
  options.sample_chunk_rows = 64;
  RunFile run =
      fs::exists(path) ? RunFile::Resume(path, info) : RunFile::Create(path, info, options);
  // Commits only where an uninterrupted run commits: after every k-th item of a phase, and at
  // the end of a phase whose last items are not committed yet.
  bool dirty = false;
  auto commit_if_dirty = [&] {
    if (dirty) run.Commit();
    dirty = false;
  };
  for (int f = static_cast<int>(run.NumFrames()); f < kFrames; ++f) {
    const bool spot = f % 9 != 4;
    run.AppendFrame({f,
                     "frames/" + std::to_string(100000 + f).substr(1) + ".exr",
                     spot ? FrameStatus::kSpot : FrameStatus::kNoSpot,
                     spot ? (f % kWidth) + 0.25 : NAN,
                     spot ? (f / kWidth % kHeight) + 0.75 : NAN,
                     spot ? 1.0 / (1 + f) : NAN,
                     ""});
    run.SetCounter("frames_read", f + 1);
    dirty = true;
    if ((f + 1) % kFramesPerCommit == 0) commit_if_dirty();
  }
  commit_if_dirty();
  if (!run.HasSelection()) {
    std::vector<int32_t> selection(kPoints);
    for (int p = 0; p < kPoints; ++p) selection[p] = p % kFrames;
    run.WriteSelection(selection);
    run.Commit();
  }
  for (int p = 0; p < kPoints; ++p) {
    if (run.HasSamples(p)) continue;
    run.WritePointSamples(p, Samples(p));
    run.SetCounter("points_with_samples", p + 1);
    dirty = true;
    if ((p + 1) % kPointsPerCommit == 0) commit_if_dirty();
  }
  commit_if_dirty();
  for (int p = 0; p < kPoints; ++p) {
    for (int v = 0; v < 2; ++v) {
      if (run.GetPointStatus(v, p) != PointStatus::kNotDone) continue;
      run.WritePointResult(v, p, Fit(run, v, p));
      run.SetCounter("points_fitted", p + 1);
      dirty = true;
    }
    if ((p + 1) % kPointsPerCommit == 0) commit_if_dirty();
  }
  commit_if_dirty();
  for (int v = 0; v < 2; ++v) {
    if (run.HasTexture(v)) continue;
    TextureMap t;
    t.width = kWidth;
    t.height = kHeight;
    t.num_channels = 3;
    for (int i = 0; i < kPoints * 3; ++i) {
      t.rho.push_back(1.0 + 1e-3 * i + 0.5 * v);
      t.count.push_back((i + v) % 5);
    }
    run.WriteTexture(v, t);
    run.Commit();
  }
  if (!run.HasSummary()) {
    run.WriteSummary({{kPoints, 0, 0, 0, {0.1, 0.2, 0.3}, 2.0, 0.0},
                      {kPoints, 0, 0, 0, {0.01, 0.02, 0.03}, 1.0, 0.0}});
    run.Commit();
  }
}

// Compares every piece of two run files through the API.
void ExpectSameContents(const std::string& a_path, const std::string& b_path) {
  const RunFile a = RunFile::OpenReadOnly(a_path);
  const RunFile b = RunFile::OpenReadOnly(b_path);
  EXPECT_EQ(a.commit_count(), b.commit_count());
  EXPECT_EQ(a.ReadFrames(), b.ReadFrames());
  EXPECT_EQ(a.ReadSelection(), b.ReadSelection());
  EXPECT_EQ(a.NumSampleRows(), b.NumSampleRows());
  for (int p = 0; p < kPoints; ++p) {
    ASSERT_EQ(a.GetSampleRange(p).first_row, b.GetSampleRange(p).first_row) << "point " << p;
    ASSERT_EQ(a.GetSampleRange(p).count, b.GetSampleRange(p).count) << "point " << p;
    const PointSamples sa = a.ReadPointSamples(p);
    const PointSamples sb = b.ReadPointSamples(p);
    ASSERT_EQ(sa.r_mm, sb.r_mm) << "point " << p;
    ASSERT_EQ(sa.theta, sb.theta) << "point " << p;
    ASSERT_EQ(sa.value, sb.value) << "point " << p;
    for (int v = 0; v < 2; ++v)
      ASSERT_EQ(a.ReadPointResult(v, p), b.ReadPointResult(v, p))
          << "variant " << v << " point " << p;
  }
  for (int v = 0; v < 2; ++v) {
    const TextureMap ta = a.ReadTexture(v);
    const TextureMap tb = b.ReadTexture(v);
    EXPECT_EQ(ta.rho, tb.rho) << "variant " << v;
    EXPECT_EQ(ta.count, tb.count) << "variant " << v;
  }
  for (const std::string& c : a.info().counter_names)
    EXPECT_EQ(a.GetCounter(c), b.GetCounter(c)) << c;
  EXPECT_EQ(a.ReadSummary(), b.ReadSummary());
}

// Whether a plain read-only open (no status-flag clearing) succeeds.
bool PlainOpenWorks(const std::string& path) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (f < 0) {
    H5Eclear2(H5E_DEFAULT);
    return false;
  }
  H5Fclose(f);
  return true;
}

TEST(RunFileCrash, ResumesAfterKillNineAndEndsBitIdentical) {
  const std::string reference = (fs::current_path() / "run_file_crash_reference.h5").string();
  const std::string crashed = (fs::current_path() / "run_file_crash_killed.h5").string();
  for (const std::string& p : {reference, crashed, crashed + ".partial"}) fs::remove(p);

  const auto start = std::chrono::steady_clock::now();
  RunWorkload(reference);
  const double full_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  {
    const RunFile ref = RunFile::OpenReadOnly(reference);
    ASSERT_TRUE(ref.HasSummary());
    ASSERT_GT(ref.NumSampleRows(), 10000);
  }

  // Rounds: a fresh run is killed at a random moment, resumed by the next child, killed again,
  // and so on until one child finishes it; its file must then equal the reference. Delays are
  // drawn over the length of a whole run, so kills land in every phase, and a child that
  // resumes late may finish before its kill.
  std::mt19937 rng(20261214);
  std::uniform_real_distribution<double> delay(0.0, full_s);
  // LUCENT_CRASH_KILLS=N runs a longer version.
  const int kKills =
      std::getenv("LUCENT_CRASH_KILLS") ? std::atoi(std::getenv("LUCENT_CRASH_KILLS")) : 20;
  // Kills per phase, judged from what the resumed file holds.
  std::map<std::string, int> phase;
  int read_only_refused = 0;
  int killed = 0, rounds = 0, plain_open_failed = 0, files_after_kill = 0, no_file_yet = 0;
  for (int attempt = 0; killed < kKills && attempt < 20 * kKills; ++attempt) {
    // The child must not inherit an open HDF5 file (HDF5 would share its state with the child).
    ASSERT_EQ(H5Fget_obj_count(H5F_OBJ_ALL, H5F_OBJ_ALL), 0) << "an HDF5 object leaked";
    const pid_t child = fork();
    ASSERT_GE(child, 0);
    if (child == 0) {
      int status = 0;
      try {
        RunWorkload(crashed);
      } catch (const std::exception& e) {
        std::cerr << "child: " << e.what() << "\n";
        status = 3;
      }
      _exit(status);
    }
    std::this_thread::sleep_for(std::chrono::duration<double>(delay(rng)));
    kill(child, SIGKILL);
    int status = 0;
    waitpid(child, &status, 0);
    if (!WIFSIGNALED(status)) {
      ASSERT_EQ(WEXITSTATUS(status), 0) << "the child failed (see its message above)";
      ExpectSameContents(reference, crashed);
      fs::remove(crashed);
      ++rounds;
      continue;
    }
    ++killed;
    if (!fs::exists(crashed)) {
      ++no_file_yet;
      continue;
    }
    ++files_after_kill;
    if (!PlainOpenWorks(crashed)) ++plain_open_failed;
    // A reader (render, export) can open the killed run as it is, without recovery, except
    // when the kill landed in Resume's roll-back, outside SWMR: then it is told to resume.
    try {
      RunFile::OpenReadOnly(crashed);
    } catch (const DataError& e) {
      EXPECT_THAT(e.what(), HasSubstr("interrupted while it was being resumed")) << killed;
      ++read_only_refused;
    }
    // Resume must always succeed; the next child resumes again.
    try {
      const RunFile run = RunFile::Resume(crashed, CrashInfo());
      const std::vector<PointStatus> fitted = run.ReadPointStatuses(1);
      if (run.NumFramesDone() < kFrames)
        ++phase["frames"];
      else if (!run.HasSamples(kPoints - 1))
        ++phase["samples"];
      else if (fitted.back() == PointStatus::kNotDone)
        ++phase["fits"];
      else
        ++phase["texture/summary"];
    } catch (const std::exception& e) {
      FAIL() << "Resume failed after kill " << killed << ": " << e.what();
    }
  }
  RunWorkload(crashed);
  ExpectSameContents(reference, crashed);
  ++rounds;
  std::cout << "kills: " << killed << " (" << no_file_yet << " before the file existed) in "
            << rounds << " rounds; the raw file failed a plain HDF5 open after "
            << plain_open_failed << " of " << files_after_kill
            << " kills (the SWMR status flag); Resume recovered every one; OpenReadOnly asked to "
            << "resume first after " << read_only_refused << ". Kills by phase:";
  for (const auto& [name, count] : phase) std::cout << " " << name << " " << count;
  std::cout << "\n";
  RecordProperty("killed", killed);
  RecordProperty("plain_open_failed", plain_open_failed);
  EXPECT_EQ(killed, kKills);
}

}  // namespace
}  // namespace lucent
