#include "synth/sweep_writer.h"
#include "synth/staged_directory.h"
#include "synth/split_mix.h"

#include "storage/errors.h"
#include "storage/exr_io.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <stdexcept>
#include <system_error>
#include <unistd.h>

namespace lucent {
namespace {

namespace fs = std::filesystem;

// The seeds of one frame: what the renderer gets, and the camera's noise.
enum SeedKind : uint64_t { kSweepRender = 1, kSweepCamera, kHeldoutRender };

uint64_t SeedOf(uint64_t seed, SeedKind kind, uint64_t index) {
  const uint64_t key = SplitMixFinalise(seed ^ (0x5eed0000ULL + kind));
  return SplitMixFinalise(key + kSplitMixGamma * (index + 1));
}

std::string Number(double v) {
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), v);
  return std::string(buffer, result.ptr);
}

std::string Padded(int value, int digits) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%0*d", digits, value);
  return buffer;
}


void WriteText(const fs::path& path, const std::string& text) {
  std::ofstream file(path, std::ios::trunc);
  file << text;
  file.close();
  if (!file) throw DataError(path.string() + ": cannot write");
}


void CheckRendered(const Frame& f,
                   const SweepPlan& plan,
                   const SweepManifest& manifest,
                   const std::string& what) {
  if (f.width != plan.width_px || f.height != plan.height_px || f.channels != manifest.channels ||
      f.pixels.size() != static_cast<size_t>(f.width) * f.height * f.channels.size()) {
    std::string channels;
    for (const std::string& c : f.channels) channels += " " + c;
    throw std::logic_error("WriteSweep: the renderer returned " + std::to_string(f.width) + "x" +
                           std::to_string(f.height) + " with channels" + channels + " for " + what +
                           ", the plan is " + std::to_string(plan.width_px) + "x" +
                           std::to_string(plan.height_px));
  }
}

}  // namespace

bool SweepWriterOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (threads < 0) return fail("threads must be >= 0 (0 = all cores)");
  if (!(std::isfinite(reflection_sigma_px) && reflection_sigma_px >= 0.0)) {
    return fail("reflection_sigma_px must be >= 0");
  }
  if (!(std::isfinite(reflection_energy) && reflection_energy >= 0.0)) {
    return fail("reflection_energy must be >= 0");
  }
  return true;
}

std::ostream& operator<<(std::ostream& os, const SweepWriteSummary& s) {
  return os << "SweepWriteSummary{" << s.frames << " frames (" << s.spot_frames << " with a spot), "
            << s.heldout << " held out, " << s.saturated_values << " saturated values"
            << (s.stopped ? ", stopped" : "") << "}";
}

SweepManifest SweepManifestFor(const SweepPlan& plan,
                               const CameraOptions& camera,
                               const std::vector<std::string>& channels) {
  SweepManifest m;
  m.pixel_pitch_mm = plan.pixel_pitch_mm;
  m.channels = channels;
  const double floor = std::max(camera.noise_floor, camera.noise_free ? 0.0 : camera.read_noise);
  if (floor > 0.0) m.noise_floor = floor;
  m.saturation = camera.saturation;
  return m;
}

SweepWriteSummary WriteSweep(const std::string& out_dir,
                             const SweepPlan& plan,
                             const CameraOptions& camera,
                             const SweepManifest& manifest_info,
                             const RenderSpotFn& render,
                             const SweepWriterOptions& options,
                             const SweepProgressFn& progress) {
  std::string why;
  if (!camera.Check(&why)) throw std::invalid_argument("WriteSweep: camera: " + why);
  if (!options.Check(&why)) throw std::invalid_argument("WriteSweep: " + why);
  StagedDirectory::CheckTarget(out_dir, options.overwrite);
  StagedDirectory staged(out_dir, {"frames", "truth/heldout"});
  const fs::path& temp = staged.path();

  SweepManifest manifest = manifest_info;
  manifest.format = kSweepFormat;
  manifest.frames_glob = "frames/*.exr";
  manifest.frames.clear();

  CameraOptions truth_camera = camera;
  truth_camera.noise_free = true;
  truth_camera.output = ExrPixelType::kFloat;
  const RenderSpotFn& render_truth = options.render_truth ? options.render_truth : render;

  const int num_frames = static_cast<int>(plan.frames.size());
  const int num_heldout = static_cast<int>(plan.heldout.size());
  const int total = num_frames + num_heldout;
  std::vector<int64_t> saturated(num_frames, 0);
  std::mutex progress_mutex;
  int done = 0;
  auto stopping = [&] { return options.stop != nullptr && options.stop->load(); };

  // One job per sweep frame, then one per held-out frame.
  auto job = [&](int j) {
    if (stopping()) return;
    if (j < num_frames) {
      const SweepFrame& f = plan.frames[j];
      Frame radiance;
      SpotReflection spot;
      if (f.has_spot) {
        radiance = render(f.x_px, f.y_px, SeedOf(options.seed, kSweepRender, j));
        CheckRendered(radiance, plan, manifest, "frame " + std::to_string(j));
        spot =
            SpotReflection{f.x_px, f.y_px, options.reflection_sigma_px, options.reflection_energy};
      } else {
        radiance = Frame::Zeros(plan.width_px, plan.height_px, manifest.channels);
      }
      CameraStats stats;
      const Frame frame =
          ApplyCamera(radiance, spot, camera, SeedOf(options.seed, kSweepCamera, j), &stats);
      saturated[j] = stats.saturated;
      WriteExrFrame((temp / "frames" / (Padded(j, 6) + ".exr")).string(), frame, camera.output);
    } else {
      const HeldoutSpot& h = plan.heldout[j - num_frames];
      const Frame radiance =
          render_truth(h.x_px, h.y_px, SeedOf(options.seed, kHeldoutRender, h.id));
      CheckRendered(radiance, plan, manifest, "held-out spot " + std::to_string(h.id));
      const SpotReflection spot{
          h.x_px, h.y_px, options.reflection_sigma_px, options.reflection_energy};
      const Frame frame = ApplyCamera(radiance, spot, truth_camera, 0);
      WriteExrFrame((temp / "truth" / "heldout" / (Padded(h.id, 4) + ".exr")).string(),
                    frame,
                    ExrPixelType::kFloat);
    }
    if (progress) {
      std::lock_guard<std::mutex> lock(progress_mutex);
      progress(++done, total);
    }
  };
  tbb::task_arena arena(options.threads > 0 ? options.threads : tbb::task_arena::automatic);
  arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<int>(0, total, 1), [&](const tbb::blocked_range<int>& r) {
      for (int j = r.begin(); j != r.end(); ++j) job(j);
    });
  });

  SweepWriteSummary summary;
  if (stopping()) {
    summary.stopped = true;
    return summary;  // the guard removes the temporary tree
  }

  std::string spots = "frame,x_px,y_px\n";
  for (const SweepFrame& f : plan.frames) {
    if (!f.has_spot) continue;
    spots += std::to_string(f.index) + "," + Number(f.x_px) + "," + Number(f.y_px) + "\n";
    ++summary.spot_frames;
  }
  WriteText(temp / "truth" / "spots.csv", spots);
  std::string heldout = "id,x_px,y_px\n";
  for (const HeldoutSpot& h : plan.heldout) {
    heldout += std::to_string(h.id) + "," + Number(h.x_px) + "," + Number(h.y_px) + "\n";
  }
  WriteText(temp / "truth" / "heldout.csv", heldout);
  if (options.add_truth) options.add_truth((temp / "truth").string());
  if (stopping()) {
    summary.stopped = true;
    return summary;  // the hook may render for a while (truth images): stop there too
  }
  WriteSweepManifest(temp.string(), manifest);

  staged.Commit();

  summary.frames = num_frames;
  summary.heldout = num_heldout;
  for (int64_t s : saturated) summary.saturated_values += s;
  return summary;
}

}  // namespace lucent
