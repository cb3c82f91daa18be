// `lucent synth`: parse the scene (every error before any work), build, simulate, write.

#include "apps/synth_command.h"

#include "apps/commands.h"
#include "apps/default_scene.h"
#include "storage/errors.h"
#include "storage/yaml_config.h"
#include "synth/analytic_scene.h"
#include "synth/mesh_scene.h"
#include "synth/scene.h"

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <functional>
#include <memory>
#include <sstream>
#include <string>
#include <unistd.h>

namespace lucent {
namespace {

std::atomic<bool> g_stop{false};

extern "C" void OnSynthInterrupt(int) {
  g_stop.store(true);
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
}

// The writer options of both scene kinds: threads, --force, the stop flag of Ctrl-C.
SweepWriterOptions WriterOptions(const SynthArgs& args) {
  SweepWriterOptions writer;
  writer.threads = args.threads;
  writer.overwrite = args.force;
  g_stop.store(false);
  writer.stop = &g_stop;
  return writer;
}

// Progress on stderr: a bar on a terminal, a line every 5 s otherwise; `unit` names the frames.
SweepProgressFn ProgressPrinter(const char* unit, std::chrono::steady_clock::time_point start) {
  const bool tty = isatty(STDERR_FILENO) != 0;
  auto last = std::make_shared<std::chrono::steady_clock::time_point>();
  return [tty, last, unit, start](int done, int total) {
    const auto now = std::chrono::steady_clock::now();
    if (done < total && now - *last < std::chrono::milliseconds(tty ? 200 : 5000)) return;
    *last = now;
    const double s = std::chrono::duration<double>(now - start).count();
    std::fprintf(stderr,
                 "%ssynth: %d/%d %s (%.1f s)%s",
                 tty ? "\r" : "",
                 done,
                 total,
                 unit,
                 s,
                 tty ? (done >= total ? "\n" : "") : "\n");
    std::fflush(stderr);
  };
}

// Runs `synthesize` with Ctrl-C stopping it; the exit status of its errors (kExitOk otherwise).
int RunInterruptible(const std::function<void()>& synthesize) {
  auto previous_int = std::signal(SIGINT, OnSynthInterrupt);
  auto previous_term = std::signal(SIGTERM, OnSynthInterrupt);
  int status = kExitOk;
  try {
    synthesize();
  } catch (const ConfigError& e) {
    PrintError("synth", e.what());
    status = kExitUsage;
  } catch (const DataError& e) {
    PrintError("synth", e.what());
    status = kExitBadData;
  }
  std::signal(SIGINT, previous_int);
  std::signal(SIGTERM, previous_term);
  return status;
}

// Parses a scene with `parse`, applies --seed and checks it: kExitOk, or the exit status of a
// bad scene with its message printed (every scene error is a usage error, before any work).
template <typename Scene, typename ParseFn>
int ParseChecked(const ParseFn& parse,
                 const SynthArgs& args,
                 const std::string& where,
                 Scene* scene) {
  try {
    *scene = parse();
    if (args.seed >= 0) *scene = WithSeed(*scene, static_cast<uint64_t>(args.seed));
    std::string why;
    if (!scene->Check(&why)) {
      PrintError("synth", where + ": " + why);
      return kExitUsage;
    }
  } catch (const ConfigError& e) {
    PrintError("synth", e.what());
    return kExitUsage;
  } catch (const DataError& e) {
    PrintError("synth", e.what());
    return kExitUsage;
  }
  return kExitOk;
}

// `lucent synth` of a mesh scene (synth/mesh_scene.h), already parsed and checked.
int RunMeshSynth(const SynthArgs& args,
                 const MeshSceneOptions& scene,
                 const std::string& scene_text,
                 const std::string& where,
                 std::chrono::steady_clock::time_point start) {
  const SweepWriterOptions writer = WriterOptions(args);
  const SweepProgressFn progress = ProgressPrinter("vertex frames", start);
  std::fprintf(stderr,
               "synth: %s: mesh scene, %s level set at %.3g mm, %s volume, %llu paths per "
               "frame, %llu per truth frame\n",
               where.c_str(),
               std::string(LevelSetShapeName(scene.geometry.shape)).c_str(),
               scene.geometry.voxel_mm,
               std::string(VolumeGeneratorName(scene.volume.generator)).c_str(),
               static_cast<unsigned long long>(scene.transport.paths),
               static_cast<unsigned long long>(scene.transport.truth_paths));
  MeshSweepSummary summary;
  const int status = RunInterruptible(
      [&] { summary = SynthesizeMeshSweep(scene, scene_text, args.out_dir, writer, progress); });
  if (status != kExitOk) return status;
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (summary.stopped) {
    std::fprintf(stderr, "synth: interrupted after %.1f s; nothing was written\n", seconds);
    return 130;
  }
  std::fprintf(stderr,
               "synth: mesh of %d vertices (mean edge %.2f mm), %d vertex frames, %d held-out "
               "and %d relit truth frames, %lld saturated values, %.3g M events in the "
               "vertex frames at %.3g M per CPU-second, %.1f s, peak memory %.0f MiB -> %s\n",
               summary.vertices,
               summary.mean_edge_mm,
               summary.frames,
               summary.heldout,
               summary.relights,
               static_cast<long long>(summary.saturated_values),
               summary.events * 1e-6,
               summary.transport_cpu_seconds > 0.0
                   ? summary.events * 1e-6 / summary.transport_cpu_seconds
                   : 0.0,
               seconds,
               PeakMemoryMiB(),
               args.out_dir.c_str());
  return kExitOk;
}

// `lucent synth` of an analytic scene (synth/analytic_scene.h), already parsed and checked.
int RunAnalyticSynth(const SynthArgs& args,
                     const AnalyticSceneOptions& scene,
                     const std::string& scene_text,
                     const std::string& where,
                     std::chrono::steady_clock::time_point start) {
  const SweepWriterOptions writer = WriterOptions(args);
  const SweepProgressFn progress = ProgressPrinter("frames", start);
  const AnalyticMaterialOptions& m = scene.material;
  std::fprintf(stderr,
               "synth: %s: analytic scene, %s%s%s, %dx%d px at %.3g mm, beam sigma %.3g px, "
               "%d blank, %d decoy, %d double-spot and %d off-field frames\n",
               where.c_str(),
               m.medium.c_str(),
               m.veins.medium.empty() ? "" : " with veins of ",
               m.veins.medium.c_str(),
               scene.sweep.width_px,
               scene.sweep.height_px,
               scene.sweep.pixel_pitch_mm,
               scene.laser.sigma_px,
               scene.sweep.blank_frames,
               scene.sweep.decoy_frames,
               scene.sweep.double_spot_frames,
               scene.sweep.off_field_frames);
  AnalyticSweepSummary summary;
  const int status = RunInterruptible([&] {
    summary = SynthesizeAnalyticSweep(scene, scene_text, args.out_dir, writer, progress);
  });
  if (status != kExitOk) return status;
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (summary.sweep.stopped) {
    std::fprintf(stderr, "synth: interrupted after %.1f s; nothing was written\n", seconds);
    return 130;
  }
  const auto& q = summary.glow_ratio_median;
  std::fprintf(stderr,
               "synth: %d frames (%d with one spot, %d bad), %d held-out truth frames, %lld "
               "saturated values, reflection/glow %.2f/%.2f/%.2f (R/G/B median), %.1f s, peak "
               "memory %.0f MiB -> %s\n",
               summary.sweep.frames,
               summary.sweep.spot_frames,
               summary.sweep.bad_frames,
               summary.sweep.heldout,
               static_cast<long long>(summary.sweep.saturated_values),
               q[0],
               q[1],
               q[2],
               seconds,
               PeakMemoryMiB(),
               args.out_dir.c_str());
  return kExitOk;
}

}  // namespace

int RunSynthCommand(const SynthArgs& args) {
  const auto start = std::chrono::steady_clock::now();
  std::string scene_text;
  const std::string where = args.scene_path.empty() ? "<built-in default scene>" : args.scene_path;
  if (args.scene_path.empty()) {
    scene_text = kDefaultSceneYaml;
  } else {
    std::ifstream in(args.scene_path, std::ios::binary);
    if (!in) {
      PrintError("synth", args.scene_path + ": cannot be read");
      return kExitUsage;
    }
    std::ostringstream text;
    text << in.rdbuf();
    scene_text = text.str();
  }
  // The text is parsed once: the scene kind and its keys come from the same mapping.
  YamlMap map;
  try {
    map = YamlMap::FromString(scene_text, where);
  } catch (const ConfigError& e) {
    PrintError("synth", e.what());
    return kExitUsage;
  }
  if (IsAnalyticScene(map)) {
    AnalyticSceneOptions scene;
    if (const int status =
            ParseChecked([&] { return ParseAnalyticScene(map); }, args, where, &scene);
        status != kExitOk)
      return status;
    return RunAnalyticSynth(args, scene, scene_text, where, start);
  }
  if (IsMeshScene(map)) {
    MeshSceneOptions scene;
    if (const int status = ParseChecked([&] { return ParseMeshScene(map); }, args, where, &scene);
        status != kExitOk)
      return status;
    return RunMeshSynth(args, scene, scene_text, where, start);
  }
  SceneOptions scene;
  if (const int status = ParseChecked([&] { return ParseScene(map); }, args, where, &scene);
      status != kExitOk)
    return status;
  const SweepWriterOptions writer = WriterOptions(args);
  const SweepProgressFn progress = ProgressPrinter("frames", start);
  const int truth_images =
      static_cast<int>(scene.truth.diffuse) + static_cast<int>(scene.truth.patterns.size());
  std::string truth_note;
  if (truth_images > 0) {
    truth_note = ", then " + std::to_string(truth_images) + " truth image(s) (" +
                 (scene.truth.diffuse ? std::string("diffuse") : std::string()) +
                 (scene.truth.diffuse && !scene.truth.patterns.empty() ? " + " : "") +
                 (scene.truth.patterns.empty()
                      ? std::string()
                      : std::to_string(scene.truth.patterns.size()) + " pattern(s)") +
                 ") of " + std::to_string(scene.truth.paths) + " paths";
  }
  std::fprintf(stderr,
               "synth: %s: %s volume, %dx%d px at %.3g mm, %llu paths per frame%s\n",
               where.c_str(),
               std::string(VolumeGeneratorName(scene.volume.generator)).c_str(),
               scene.sweep.width_px,
               scene.sweep.height_px,
               scene.sweep.pixel_pitch_mm,
               static_cast<unsigned long long>(scene.transport.paths),
               truth_note.c_str());
  SweepWriteSummary summary;
  const int status = RunInterruptible(
      [&] { summary = SynthesizeSweep(scene, scene_text, args.out_dir, writer, progress); });
  if (status != kExitOk) return status;
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (summary.stopped) {
    std::fprintf(stderr, "synth: interrupted after %.1f s; nothing was written\n", seconds);
    return 130;
  }
  std::fprintf(stderr,
               "synth: %d frames (%d with a spot), %d held-out truth frames, %lld saturated "
               "values, %.4g M scattering events in the frames (%.3g M events/s per thread), "
               "%.1f s, peak memory %.0f MiB -> %s\n",
               summary.frames,
               summary.spot_frames,
               summary.heldout,
               static_cast<long long>(summary.saturated_values),
               summary.scattering_events * 1e-6,
               summary.transport_seconds > 0.0
                   ? summary.scattering_events * 1e-6 / summary.transport_seconds
                   : 0.0,
               seconds,
               PeakMemoryMiB(),
               args.out_dir.c_str());
  return kExitOk;
}

}  // namespace lucent
