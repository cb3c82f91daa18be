#include "synth/sweep_writer.h"

#include "storage/errors.h"
#include "storage/exr_io.h"
#include "synth/split_mix.h"
#include "synth/staged_directory.h"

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
enum SeedKind : uint64_t { kSweepRender = 1, kSweepCamera, kHeldoutRender, kSecondSpotRender };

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

// Adds a pixel-integrated Gaussian (SpotReflectionAt) of energy * colour[ch] to every channel.
void AddGaussian(Frame* frame, const SpotReflection& blob, const std::vector<double>& colour) {
  for (int y = 0; y < frame->height; ++y) {
    for (int x = 0; x < frame->width; ++x) {
      const double v = SpotReflectionAt(blob, x, y);
      if (v == 0.0) continue;
      for (int ch = 0; ch < frame->num_channels(); ++ch) {
        frame->at(x, y, ch) += static_cast<float>(v * (colour.empty() ? 1.0 : colour[ch]));
      }
    }
  }
}

// One row of truth/bad_frames.csv.
std::string BadRow(const SweepFrame& f, const char* object, double x, double y) {
  std::string row = std::to_string(f.index) + "," + FrameKindName(f.kind) + "," + object + ",";
  if (std::isfinite(x))
    row += Number(x) + "," + Number(y);
  else
    row += ",";
  return row + "\n";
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
  if (!(std::isfinite(decoy_sigma_px) && decoy_sigma_px > 0.0)) {
    return fail("decoy_sigma_px must be > 0");
  }
  if (!(std::isfinite(decoy_energy) && decoy_energy >= 0.0)) {
    return fail("decoy_energy must be >= 0");
  }
  for (double c : decoy_colour) {
    if (!(std::isfinite(c) && c >= 0.0)) return fail("decoy_colour must be >= 0");
  }
  return true;
}

std::ostream& operator<<(std::ostream& os, const SweepWriteSummary& s) {
  return os << "SweepWriteSummary{" << s.frames << " frames (" << s.spot_frames << " with a spot, "
            << s.bad_frames << " bad), " << s.heldout << " held out, " << s.saturated_values
            << " saturated values, " << s.scattering_events << " scattering events in "
            << s.transport_seconds << " s" << (s.stopped ? ", stopped" : "") << "}";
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
  bool has_bad = false;
  for (const SweepFrame& f : plan.frames) {
    if (f.kind == FrameKind::kDecoy && !(options.decoy_energy > 0.0)) {
      throw std::invalid_argument(
          "WriteSweep: the plan has decoy frames: decoy_energy must be > 0");
    }
    has_bad = has_bad || (f.kind != FrameKind::kSpot && f.kind != FrameKind::kBlank);
  }
  if (!options.decoy_colour.empty() &&
      options.decoy_colour.size() != manifest_info.channels.size()) {
    throw std::invalid_argument("WriteSweep: decoy_colour needs one value per channel");
  }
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
      const bool first_spot = f.kind != FrameKind::kBlank && std::isfinite(f.x_px);
      Frame radiance;
      SpotReflection spot;
      if (first_spot) {
        radiance = render(f.x_px, f.y_px, SeedOf(options.seed, kSweepRender, j));
        CheckRendered(radiance, plan, manifest, "frame " + std::to_string(j));
        spot =
            SpotReflection{f.x_px, f.y_px, options.reflection_sigma_px, options.reflection_energy};
      } else {
        radiance = Frame::Zeros(plan.width_px, plan.height_px, manifest.channels);
      }
      if (f.kind == FrameKind::kDoubleSpot) {
        const Frame second = render(f.x2_px, f.y2_px, SeedOf(options.seed, kSecondSpotRender, j));
        CheckRendered(second, plan, manifest, "frame " + std::to_string(j));
        for (size_t i = 0; i < radiance.pixels.size(); ++i) radiance.pixels[i] += second.pixels[i];
        if (camera.first_surface) {
          AddGaussian(&radiance,
                      SpotReflection{
                          f.x2_px, f.y2_px, options.reflection_sigma_px, options.reflection_energy},
                      {});
        }
      }
      if (f.kind == FrameKind::kDecoy) {
        AddGaussian(&radiance,
                    SpotReflection{f.x2_px, f.y2_px, options.decoy_sigma_px, options.decoy_energy},
                    options.decoy_colour);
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
  std::string bad = "frame,kind,object,x_px,y_px\n";
  for (const SweepFrame& f : plan.frames) {
    if (f.kind == FrameKind::kSpot) {
      spots += std::to_string(f.index) + "," + Number(f.x_px) + "," + Number(f.y_px) + "\n";
      ++summary.spot_frames;
      continue;
    }
    if (f.kind != FrameKind::kBlank) ++summary.bad_frames;
    if (std::isfinite(f.x_px)) bad += BadRow(f, "spot", f.x_px, f.y_px);
    if (f.kind == FrameKind::kDoubleSpot) bad += BadRow(f, "spot", f.x2_px, f.y2_px);
    if (f.kind == FrameKind::kDecoy) bad += BadRow(f, "glint", f.x2_px, f.y2_px);
    if (f.kind == FrameKind::kBlank) bad += BadRow(f, "none", f.x_px, f.y_px);
  }
  WriteText(temp / "truth" / "spots.csv", spots);
  if (has_bad) WriteText(temp / "truth" / "bad_frames.csv", bad);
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
