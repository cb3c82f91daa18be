// Bounded memory of `lucent fit` (issue 4): the peak memory of a fit must not grow with the
// number of frames. The same field of view is swept once and four times over (the same spot
// positions repeated); the peak resident set of the child process (wait4's ru_maxrss) of the
// second run stays within 10 % of the first.

#include "synth/camera.h"
#include "tests/run_lucent.h"
#include "tests/sweep_fixture.h"

#include <gtest/gtest.h>

#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <string>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>
#include <vector>

namespace lucent {
namespace {

namespace fs = std::filesystem;

// The bound: 4x the frames stays within 10 % of the peak.
constexpr double kMaxPeakGrowth = 0.10;
// Copies of the sweep in the long run.
constexpr int kCopies = 4;

// A sparse model-based sweep of a 48 x 48 px field (a spot every 4th pixel inside a 4 px margin:
// 100 lit points), the frames repeated `copies` times in a row. A frame is 27 KiB of floats, so
// keeping the frames of the long run alive would add about 11 MiB, beyond the bound.
void WriteTestSweep(const fs::path& dir, int copies) {
  testing::TestSweepOptions o;
  o.scene.width = 48;
  o.scene.height = 48;
  o.scene.pixel_pitch_mm = 0.1;
  o.scene.dipole_medium = "marble";
  o.plan.step_px = 4;
  o.plan.margin_px = 4;
  o.plan.blank_frames = 2;
  o.plan.heldout = 1;
  o.plan.seed = 3;
  o.copies = copies;
  o.camera.photons_per_unit = 2e4;
  o.camera.read_noise = 1e-4;
  o.camera.saturation = 1e4;
  o.seed = 3;
  o.reflection_sigma_px = 0.6;
  o.reflection_energy = SpotReflectionEnergy(0.02, 1.0, o.scene.pixel_pitch_mm);
  testing::WriteTestSweep(dir.string(), o);
}

// What one child run gave.
struct ChildRun {
  int exit_code = -1;
  // Peak resident set in KiB (ru_maxrss of this child only).
  long peak_kib = 0;
  std::string err;
};

// Runs `lucent` with args, stdout to /dev/null, stderr to err_path; wait4 gives this child's own
// peak memory (RUSAGE_CHILDREN would be the largest of all children so far).
ChildRun RunChild(const std::vector<std::string>& args, const fs::path& err_path) {
  ChildRun result;
  const std::string binary = testing::Binary();
  if (binary.empty()) return result;
  std::vector<char*> argv;
  argv.push_back(const_cast<char*>(binary.c_str()));
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  const pid_t pid = fork();
  if (pid == 0) {
    const int null_fd = open("/dev/null", O_RDWR);
    const int err_fd = open(err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (null_fd >= 0) {
      dup2(null_fd, STDIN_FILENO);
      dup2(null_fd, STDOUT_FILENO);
    }
    if (err_fd >= 0) dup2(err_fd, STDERR_FILENO);
    execv(binary.c_str(), argv.data());
    _exit(127);
  }
  if (pid < 0) return result;
  int status = 0;
  rusage usage{};
  if (wait4(pid, &status, 0, &usage) != pid) return result;
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  result.peak_kib = usage.ru_maxrss;
  std::ifstream in(err_path);
  result.err.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  return result;
}

TEST(FitMemory, PeakDoesNotGrowWithTheNumberOfFrames) {
  const fs::path root =
      fs::temp_directory_path() / ("lucent_fit_memory_" + std::to_string(getpid()));
  fs::remove_all(root);
  fs::create_directories(root);
  WriteTestSweep(root / "once", 1);
  WriteTestSweep(root / "four_times", kCopies);
  // One cheap variant: the figure is about the stream of frames, not the fitters.
  std::ofstream(root / "fit.yaml") << "variants: [iso_shared]\nfitting:\n  max_terms: 2\n";
  auto fit = [&](const std::string& sweep) {
    return RunChild({"fit",
                     (root / sweep).string(),
                     "--out",
                     (root / (sweep + ".h5")).string(),
                     "--config",
                     (root / "fit.yaml").string()},
                    root / (sweep + ".err"));
  };
  const ChildRun once = fit("once");
  ASSERT_EQ(once.exit_code, 0) << once.err;
  const ChildRun four = fit("four_times");
  ASSERT_EQ(four.exit_code, 0) << four.err;
  const size_t frames_once =
      std::distance(fs::directory_iterator(root / "once" / "frames"), fs::directory_iterator());
  const size_t frames_four = std::distance(fs::directory_iterator(root / "four_times" / "frames"),
                                           fs::directory_iterator());
  EXPECT_EQ(frames_four, kCopies * frames_once);
  const double growth = static_cast<double>(four.peak_kib) / once.peak_kib - 1.0;
  std::cerr << "peak memory of lucent fit, 48 x 48 px field: " << frames_once << " frames "
            << once.peak_kib / 1024.0 << " MiB, " << frames_four << " frames "
            << four.peak_kib / 1024.0 << " MiB (" << 100.0 * growth << " %)\n";
  EXPECT_LE(growth, kMaxPeakGrowth) << once.peak_kib << " KiB -> " << four.peak_kib << " KiB";
  fs::remove_all(root);
}

}  // namespace
}  // namespace lucent
