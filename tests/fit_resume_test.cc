// End-to-end resume of `lucent fit` (issue 4, "Bounded memory and resume"): the binary is run as
// a child, killed with SIGKILL at many random moments (right after start, during detection,
// fitting, texture and error) and resumed each time until it finishes; the final run file must
// equal an uninterrupted run's bit for bit. Also Ctrl-C (exit 130, resumable), --resume against
// another sweep or config (exit 1, the file untouched) and --resume of a finished run.

#include "storage/run_file.h"
#include "synth/camera.h"
#include "tests/run_lucent.h"
#include "tests/sweep_fixture.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <signal.h>
#include <spawn.h>
#include <sstream>
#include <string>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>
#include <vector>

extern char** environ;

namespace lucent {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// Kills of the random-kill test (the issue asks for "many"; each costs one partial run).
constexpr int kMinKills = 15;
// Rounds after which the kill loop gives up (a run that never finishes is a failure).
constexpr int kMaxRounds = 80;
// A child that runs longer than this is hung (the whole uninterrupted run takes about 1 s).
constexpr double kHangSeconds = 60.0;

// Exit statuses of the contract (SPEC.md §3).
constexpr int kExitBadData = 1;
constexpr int kExitInterrupted = 130;

std::string Slurp(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// A small model-based sweep: 16 x 16 px, every pixel inside a 2 px margin lit once, a quarter of
// them twice (so the selection matters), a few blank frames, shuffled; marble's better dipole as
// the glow, through the synthetic camera (shot and read noise, the first-surface reflection).
void WriteTestSweep(const fs::path& dir, uint64_t seed) {
  testing::TestSweepOptions o;
  o.scene.width = 16;
  o.scene.height = 16;
  o.scene.pixel_pitch_mm = 0.1;
  o.scene.dipole_medium = "marble";
  o.scene.stretch = 1.5;
  o.scene.stretch_angle = 0.4;
  o.plan.step_px = 1;
  o.plan.margin_px = 2;
  o.plan.repeat_fraction = 0.25;
  o.plan.blank_frames = 4;
  o.plan.heldout = 2;
  o.plan.shuffle = true;
  o.plan.seed = seed;
  o.camera.photons_per_unit = 2e4;
  o.camera.read_noise = 1e-4;
  o.camera.saturation = 1e4;
  o.seed = seed;
  o.reflection_sigma_px = 0.6;
  o.reflection_energy = SpotReflectionEnergy(0.02, 1.0, o.scene.pixel_pitch_mm);
  testing::WriteTestSweep(dir.string(), o);
}

// A child `lucent` process whose stdout and stderr go to files.
class Child {
 public:
  Child(const std::vector<std::string>& args, const fs::path& log) : log_(log) {
    const std::string binary = testing::Binary();
    std::vector<char*> argv;
    argv.push_back(const_cast<char*>(binary.c_str()));
    for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
    const std::string out = log.string() + ".out", err = log.string() + ".err";
    posix_spawn_file_actions_addopen(
        &actions, STDOUT_FILENO, out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_addopen(
        &actions, STDERR_FILENO, err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (posix_spawn(&pid_, binary.c_str(), &actions, nullptr, argv.data(), environ) != 0) pid_ = -1;
    posix_spawn_file_actions_destroy(&actions);
    start_ = Clock::now();
  }
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;
  ~Child() {
    if (pid_ > 0 && !reaped_) {
      kill(pid_, SIGKILL);
      Wait();
    }
  }

  bool started() const { return pid_ > 0; }
  void Signal(int sig) const {
    if (pid_ > 0 && !reaped_) kill(pid_, sig);
  }
  // True once the child has exited (reaps it); false while it runs.
  bool Poll() {
    if (reaped_) return true;
    int status = 0;
    if (waitpid(pid_, &status, WNOHANG) != pid_) return false;
    Reap(status);
    return true;
  }
  // Waits for the exit (SIGKILL after kHangSeconds); the exit status, 128 + N for signal N.
  int Wait() {
    while (!Poll()) {
      if (Seconds() > kHangSeconds) {
        hung_ = true;
        kill(pid_, SIGKILL);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    return code_;
  }
  double Seconds() const { return std::chrono::duration<double>(Clock::now() - start_).count(); }
  bool hung() const { return hung_; }
  // True when a signal ended the child (Wait() then says 128 + N).
  bool signaled() const { return signaled_; }
  std::string err() const { return Slurp(log_.string() + ".err"); }
  std::string out() const { return Slurp(log_.string() + ".out"); }

 private:
  void Reap(int status) {
    reaped_ = true;
    signaled_ = WIFSIGNALED(status);
    code_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  }

  fs::path log_;
  pid_t pid_ = -1;
  bool reaped_ = false;
  bool hung_ = false;
  bool signaled_ = false;
  int code_ = -1;
  Clock::time_point start_;
};

bool SameBits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() &&
         (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0);
}

// Where a (killed) run file stands: the phase its next run starts in.
std::string Phase(const fs::path& run_path) {
  if (!fs::exists(run_path)) return "before the file";
  try {
    const RunFile run = RunFile::OpenReadOnly(run_path.string());
    if (!run.HasSelection()) return "detection";
    const std::vector<int32_t> selection = run.ReadSelection();
    const std::vector<PointStatus> last =
        run.ReadPointStatuses(static_cast<int>(run.info().variants.size()) - 1);
    for (size_t p = 0; p < selection.size(); ++p)
      if (selection[p] >= 0 && last[p] == PointStatus::kNotDone) return "fitting";
    if (!run.HasTexture() || !run.HasSummary()) return "texture/error";
    return "done";
  } catch (const DataError& e) {
    // A kill during Resume's roll-back leaves a file that only a resume may open (documented).
    if (std::string(e.what()).find("interrupted while it was being resumed") != std::string::npos)
      return "resume roll-back";
    return std::string("unreadable: ") + e.what();
  }
}

// The share of the lit points whose fit a (killed) run file holds, 0 without a selection.
double FittedShare(const fs::path& run_path) {
  try {
    const RunFile run = RunFile::OpenReadOnly(run_path.string());
    if (!run.HasSelection()) return 0.0;
    const std::vector<int32_t> selection = run.ReadSelection();
    const std::vector<PointStatus> last =
        run.ReadPointStatuses(static_cast<int>(run.info().variants.size()) - 1);
    int lit = 0, fitted = 0;
    for (size_t p = 0; p < selection.size(); ++p) {
      if (selection[p] < 0) continue;
      ++lit;
      fitted += last[p] != PointStatus::kNotDone;
    }
    return lit > 0 ? static_cast<double>(fitted) / lit : 0.0;
  } catch (const DataError&) {
    return 0.0;
  }
}

// Everything the run file holds that a resumed run must reproduce, compared bit for bit.
void ExpectSameRun(const fs::path& expected_path, const fs::path& actual_path, bool same_commits) {
  const RunFile a = RunFile::OpenReadOnly(expected_path.string());
  const RunFile b = RunFile::OpenReadOnly(actual_path.string());
  EXPECT_EQ(a.info().sweep_fingerprint, b.info().sweep_fingerprint);
  EXPECT_EQ(a.info().config_fingerprint, b.info().config_fingerprint);
  EXPECT_EQ(a.ReadFrames(), b.ReadFrames());
  ASSERT_TRUE(a.HasSelection());
  ASSERT_TRUE(b.HasSelection());
  EXPECT_EQ(a.ReadSelection(), b.ReadSelection());
  EXPECT_EQ(a.NumSampleRows(), b.NumSampleRows());
  const int points = a.info().num_points();
  int sample_mismatches = 0;
  for (int p = 0; p < points; ++p) {
    const SampleRange ra = a.GetSampleRange(p), rb = b.GetSampleRange(p);
    if (ra.first_row != rb.first_row || ra.count != rb.count) {
      ++sample_mismatches;
      continue;
    }
    if (ra.first_row < 0) continue;
    const PointSamples sa = a.ReadPointSamples(p), sb = b.ReadPointSamples(p);
    if (!SameBits(sa.r_mm, sb.r_mm) || !SameBits(sa.theta, sb.theta) ||
        !SameBits(sa.value, sb.value))
      ++sample_mismatches;
  }
  EXPECT_EQ(sample_mismatches, 0) << "points whose sample rows differ";
  const int variants = static_cast<int>(a.info().variants.size());
  ASSERT_EQ(variants, static_cast<int>(b.info().variants.size()));
  for (int v = 0; v < variants; ++v) {
    EXPECT_EQ(a.ReadPointStatuses(v), b.ReadPointStatuses(v)) << a.info().variants[v];
    // Parameters and logE apart: logE also depends on the texture, so it differs wherever any
    // point's parameters do.
    int model_mismatches = 0, log_error_mismatches = 0;
    for (int p = 0; p < points; ++p) {
      const PointResult x = a.ReadPointResult(v, p), y = b.ReadPointResult(v, p);
      PointResult x_model = x, y_model = y;
      x_model.log_error.clear();
      y_model.log_error.clear();
      if (!(x_model == y_model)) {
        if (model_mismatches == 0)
          ADD_FAILURE() << a.info().variants[v] << " point " << p << ": " << x << " vs " << y;
        ++model_mismatches;
      } else if (!SameBits(x.log_error, y.log_error)) {
        ++log_error_mismatches;
      }
    }
    EXPECT_EQ(model_mismatches, 0) << a.info().variants[v] << ": points whose model differs";
    EXPECT_EQ(log_error_mismatches, 0) << a.info().variants[v] << ": points whose logE differs";
  }
  ASSERT_TRUE(a.HasTexture());
  ASSERT_TRUE(b.HasTexture());
  for (int v = 0; v < static_cast<int>(a.info().variants.size()); ++v) {
    const TextureMap ta = a.ReadTexture(v), tb = b.ReadTexture(v);
    EXPECT_TRUE(SameBits(ta.rho, tb.rho)) << a.info().variants[v];
    EXPECT_EQ(ta.count, tb.count) << a.info().variants[v];
  }
  ASSERT_TRUE(a.HasSummary());
  ASSERT_TRUE(b.HasSummary());
  EXPECT_EQ(a.ReadSummary(), b.ReadSummary());
  for (const std::string& name : a.info().counter_names)
    EXPECT_EQ(a.GetCounter(name), b.GetCounter(name)) << name;
  if (same_commits) {
    EXPECT_EQ(a.commit_count(), b.commit_count());
  }
}

class FitResumeTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ =
        new fs::path(fs::temp_directory_path() / ("lucent_fit_resume_" + std::to_string(getpid())));
    fs::remove_all(*root_);
    fs::create_directories(*root_);
    WriteTestSweep(*root_ / "sweep", 7);
    WriteTestSweep(*root_ / "other_sweep", 8);
    // Three variants (isotropic, 4 segments with a shared fall-off, a dipole), small commits so
    // that a run has many.
    std::ofstream(*root_ / "fit.yaml") << "variants: [iso_channel, seg4_shared, dipole_jensen]\n"
                                          "fitting:\n  max_terms: 2\n"
                                          "pipeline:\n  frames_in_flight: 4\n"
                                          "  commit_every: 4\n";
    std::ofstream(*root_ / "other_fit.yaml") << "variants: [iso_channel]\n"
                                                "pipeline:\n  commit_every: 4\n";
    // The uninterrupted reference run.
    Child child(FitArgs(*root_ / "reference.h5", false), *root_ / "reference");
    while (!child.Poll()) {
      if (startup_seconds_ == 0.0 && fs::exists(*root_ / "reference.h5"))
        startup_seconds_ = child.Seconds();
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
    const int code = child.Wait();
    reference_seconds_ = child.Seconds();
    reference_ok_ = code == 0;
    if (!reference_ok_) std::cerr << "reference run: exit " << code << "\n" << child.err() << "\n";
    std::cerr << "reference run: " << reference_seconds_ << " s, the run file after "
              << startup_seconds_ << " s\n"
              << child.err();
  }
  static void TearDownTestSuite() {
    if (std::getenv("LUCENT_KEEP_TEST_FILES") == nullptr) fs::remove_all(*root_);
    delete root_;
  }
  void SetUp() override { ASSERT_TRUE(reference_ok_) << "the uninterrupted run failed"; }

  static std::vector<std::string> FitArgs(const fs::path& out,
                                          bool resume,
                                          const std::string& sweep = "sweep",
                                          const std::string& config = "fit.yaml") {
    std::vector<std::string> args = {"fit",
                                     (*root_ / sweep).string(),
                                     "--out",
                                     out.string(),
                                     "--config",
                                     (*root_ / config).string()};
    if (resume) args.push_back("--resume");
    return args;
  }
  static fs::path Path(const std::string& name) { return *root_ / name; }

  static fs::path* root_;
  static double reference_seconds_;
  // When the reference run's file appeared (start-up: manifest, noise floor, Create).
  static double startup_seconds_;
  static bool reference_ok_;
};

fs::path* FitResumeTest::root_ = nullptr;
double FitResumeTest::reference_seconds_ = 0.0;
double FitResumeTest::startup_seconds_ = 0.0;
bool FitResumeTest::reference_ok_ = false;

// The premise of the others: two uninterrupted runs of the same sweep and config are equal.
TEST_F(FitResumeTest, AnUninterruptedRunIsReproducible) {
  const fs::path run = Path("again.h5");
  Child child(FitArgs(run, false), Path("again"));
  ASSERT_EQ(child.Wait(), 0) << child.err();
  ExpectSameRun(Path("reference.h5"), run, /*same_commits=*/true);
}

TEST_F(FitResumeTest, ResumesAfterKillsAtRandomMomentsToTheSameRun) {
  const fs::path run = Path("killed.h5");
  std::mt19937_64 rng(20261214);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  // The kill moments, relative to when a child prints its first progress line (its graphs run;
  // the start-up of a resumed run is longer than a fresh one's): the first two children at
  // once (detection), then a share of up to 1/5 of the work of a whole run, 1/20 once 85 % of
  // the points are fitted (so that the end of the fit is approached in small steps), so that a
  // series of resumes walks through every phase with 15-30 kills. Every fifth child is
  // killed during its start-up instead (loading, manifest, noise floor, the creation or
  // roll-back of the file), and one that resumes in texture/error (which commits nothing until
  // it is done) at a random moment of that stage, three times at most.
  const double work = reference_seconds_ - startup_seconds_;
  std::map<std::string, int> phases;
  int kills = 0, rounds = 0, fresh_starts = 0, startup_kills = 0;
  std::string phase = "before the file";
  bool finished = false;
  while (!finished && rounds < kMaxRounds) {
    ++rounds;
    const bool resume = fs::exists(run);
    if (!resume) ++fresh_starts;
    Child child(FitArgs(run, resume), Path("killed"));
    ASSERT_TRUE(child.started());
    double delay = 0.0;
    if (rounds % 5 == 0) {
      delay = startup_seconds_ * uniform(rng);
      ++startup_kills;
    } else if (phase == "texture/error") {
      // Three kills there at most; then it may finish (each resume redoes the whole stage).
      delay = phases[phase] < 3 ? startup_seconds_ + 0.3 * work * uniform(rng) : kHangSeconds;
    } else {
      while (!child.Poll() && child.err().find("fit: ") == std::string::npos)
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
      const double share = rounds <= 2 ? 0.005 : FittedShare(run) < 0.85 ? 0.2 : 0.05;
      delay = child.Seconds() + share * work * uniform(rng);
    }
    while (!child.Poll() && child.Seconds() < delay)
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    // The child may end on its own just before the kill.
    if (!child.Poll()) child.Signal(SIGKILL);
    const int code = child.Wait();
    if (!child.signaled()) {
      ASSERT_EQ(code, 0) << "round " << rounds << ":\n" << child.err();
      finished = kills >= kMinKills;
      // Finished before enough kills: start a new run over the same file and go on.
      if (!finished) fs::remove(run);
      phase = "before the file";
      continue;
    }
    ASSERT_EQ(code, 128 + SIGKILL) << child.err();
    ++kills;
    phase = Phase(run);
    ++phases[phase];
  }
  std::cerr << kills << " kills in " << rounds << " rounds (" << fresh_starts << " fresh starts, "
            << startup_kills << " kills aimed at the start-up); the next run started in:";
  for (const auto& [name, n] : phases) std::cerr << " " << name << " " << n << ";";
  std::cerr << "\n";
  ASSERT_TRUE(finished) << "no finished run after " << rounds << " rounds";
  EXPECT_GE(kills, kMinKills);
  EXPECT_GT(phases["detection"], 0);
  EXPECT_GT(phases["fitting"], 0);
  EXPECT_GT(phases["texture/error"], 0);
  for (const auto& [name, n] : phases)
    EXPECT_EQ(name.rfind("unreadable", 0), std::string::npos) << name;
  // Not the commit count: a kill during the in-place updates after the fit (interpolation, logE)
  // rolls points back to not done, and their redo commits elsewhere than the first time.
  ExpectSameRun(Path("reference.h5"), run, /*same_commits=*/false);
}

TEST_F(FitResumeTest, CtrlCExitsWith130AndResumesToTheSameRun) {
  const fs::path run = Path("interrupted.h5");
  fs::remove(run);
  std::mt19937_64 rng(130);
  // Up to kCtrlCs interruptions, then a resume that runs to the end.
  constexpr int kCtrlCs = 6;
  int interrupted = 0;
  bool finished = false;
  for (int round = 0; round < kCtrlCs && !finished; ++round) {
    Child child(FitArgs(run, fs::exists(run)), Path("interrupted"));
    ASSERT_TRUE(child.started());
    // Ctrl-C once the graphs run (the first progress line is out; before its handler is
    // installed the signal just ends the process, which writes nothing), a random while later.
    while (!child.Poll() && child.err().find("fit: ") == std::string::npos)
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    const double delay = child.Seconds() + 0.2 * (reference_seconds_ - startup_seconds_) *
                                               std::uniform_real_distribution<double>()(rng);
    while (!child.Poll() && child.Seconds() < delay)
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    child.Signal(SIGINT);
    const int code = child.Wait();
    // Finished before the signal, or signalled after the run was done (the summary is out and
    // the handler gone), which just ends the process.
    finished =
        code == 0 || (child.signaled() && child.err().find("peak memory") != std::string::npos);
    if (finished) break;
    ASSERT_EQ(code, kExitInterrupted) << child.err();
    ASSERT_FALSE(child.signaled()) << "ended by the signal, not stopped:\n" << child.err();
    ++interrupted;
    const std::string err = child.err();
    EXPECT_NE(err.find("interrupted"), std::string::npos) << err;
    EXPECT_NE(err.find("--resume"), std::string::npos) << err;
    EXPECT_TRUE(testing::ErrorLines(err).empty()) << err;
  }
  if (!finished) {
    Child child(FitArgs(run, true), Path("interrupted"));
    ASSERT_EQ(child.Wait(), 0) << child.err();
  }
  std::cerr << interrupted << " runs stopped by Ctrl-C before one finished\n";
  EXPECT_GT(interrupted, 0);
  ExpectSameRun(Path("reference.h5"), run, /*same_commits=*/false);
}

TEST_F(FitResumeTest, RefusesToResumeARunOfAnotherSweepOrConfig) {
  const fs::path run = Path("foreign.h5");
  fs::copy_file(Path("reference.h5"), run, fs::copy_options::overwrite_existing);
  const std::string before = Slurp(run);
  {
    const testing::RunResult r = testing::RunLucent(FitArgs(run, true, "other_sweep", "fit.yaml"));
    EXPECT_EQ(r.exit_code, kExitBadData) << r;
    ASSERT_EQ(testing::ErrorLines(r.err).size(), 1u) << r;
    EXPECT_NE(r.err.find("another sweep"), std::string::npos) << r;
    EXPECT_NE(r.err.find(run.string()), std::string::npos) << r;
  }
  EXPECT_TRUE(Slurp(run) == before) << "the refused file was changed";
  {
    const testing::RunResult r = testing::RunLucent(FitArgs(run, true, "sweep", "other_fit.yaml"));
    EXPECT_EQ(r.exit_code, kExitBadData) << r;
    ASSERT_EQ(testing::ErrorLines(r.err).size(), 1u) << r;
    EXPECT_NE(r.err.find("config"), std::string::npos) << r;
  }
  EXPECT_TRUE(Slurp(run) == before) << "the refused file was changed";
}

TEST_F(FitResumeTest, ResumingAFinishedRunChangesNothing) {
  const fs::path run = Path("finished.h5");
  fs::copy_file(Path("reference.h5"), run, fs::copy_options::overwrite_existing);
  const testing::RunResult r = testing::RunLucent(FitArgs(run, true));
  ASSERT_EQ(r.exit_code, 0) << r;
  // The same Table-1 summary as the uninterrupted run printed.
  EXPECT_EQ(r.out, Slurp(Path("reference.out")));
  ExpectSameRun(Path("reference.h5"), run, /*same_commits=*/true);
}

// Threads and frames in flight do not change the results, so they are no part of the run's
// identity: a run started on every core resumes with --threads 1.
TEST_F(FitResumeTest, ResumesWithAnotherThreadCount) {
  const fs::path run = Path("threads.h5");
  fs::copy_file(Path("reference.h5"), run, fs::copy_options::overwrite_existing);
  std::vector<std::string> args = FitArgs(run, true);
  args.insert(args.end(), {"--threads", "1"});
  const testing::RunResult r = testing::RunLucent(args);
  ASSERT_EQ(r.exit_code, 0) << r;
  ExpectSameRun(Path("reference.h5"), run, /*same_commits=*/true);
}

}  // namespace
}  // namespace lucent
