// Scattering events per second of the Monte Carlo transport (synth/transport.h) on the three
// procedural scenes, and the cost of one property lookup through the dense copy that the walk
// uses versus OpenVDB's ValueAccessor and trilinear GridSampler (measured before the walk settled
// on the dense copy).
//
//   <build>/synth/transport_benchmark                          # everything, ~30 s on 2 cores
//   <build>/synth/transport_benchmark --benchmark_filter=transport/
//
// Scenes: marble (RGB, three walks per path) over a 12.8 x 12.8 mm field of 128 x 128 pixels,
// the spot in the middle, normal incidence, Gaussian beam of 0.05 mm:
//   homogeneous  marble, closed-form free flights;
//   veins        marble with veins of skin1 (period 2.5 mm, 30 degrees), 0.1 mm voxels, 4 mm deep;
//   inclusions   marble with 60 spheres of apple (0.2-0.6 mm), 0.1 mm voxels, 4 mm deep.
//
// Measured 2026-12-14 on the 2-core development machine while four other engineers were building
// (load average 3-4), Release build, 8192 paths per frame, with the exit estimator (before
// next_event existed):
//   scene        events/CPU-s   events/s wall, 2 threads         events/walk  nulls/event
//   homogeneous  18-23 M        12-23 M                          243          0
//   veins        10.5-13.5 M    7.6-11.7 M loaded, 23-25 M when  66           0.18
//                               both cores were free
//   inclusions   14-18 M        9-15 M                           241          0.02
// and with next_event (the default now; 03:02 UTC, load average 4-5, two runs each):
//   homogeneous  11.3-15.2 M    12.0-15.1 M                      243          0
//   veins        4.7-5.2 M      5.3-5.5 M                        66           0.18
//   inclusions   9.7-11.8 M     10.2-22.6 M                      241          0.02
// next_event costs per event: an exp and the phase function at every vertex under the field,
// and in heterogeneous volumes residual ratio tracking up to the surface. That is cheap in
// inclusions (marble and apple have nearly the same sigma_t, so the residual majorant is small)
// and dear in veins (skin1's sigma_t is a third of marble's: ~1.5 tracking steps per mm of
// depth, each a voxel lookup), which falls well short of the 20 M/s target; the variance per
// pixel is ~9x lower for the same paths (transport_test), which more than pays for it.
// With two free cores the wall rate is ~2x the CPU rate (the reduction is serial but tiny).
// 2026-12-22 (issue 14 item 4; quiet machine, load ~1, Release; the commit before and after
// alternating, two runs each): next-event transmittances summed exactly over the voxel columns
// (synth/scene_volumes.h ColumnOpticalDepth: the brick table, and a table of the optical depth
// above each brick) instead of ratio tracking, the blocks' frame buffers in a pipeline that
// reuses them warm, and each block's counters on their own cache lines (two threads updated
// neighbouring blocks' counters at every event):
//   scene        events/s wall, 2 threads   events/CPU-s, 1 thread   column steps/event
//   homogeneous  35.0 M -> 41.4 M            -                        0
//   veins        12.6 M -> 21.8 M            7.15 M -> 11.15 M        6.2 (no table) -> 1.5
//   inclusions   27.3 M -> 33.5 M            -                        -
//   veins_exit   30.8 M (the exit estimator: what the walk costs without next-event estimates)
// Tried and dropped: skipping the acceptance number where a voxel is at the majorant (fewer
// random numbers, but 12 % slower on configs/scenes/veins.yaml), the depth table alone without
// the brick table (17.4 M/s).
// lookup/: dense copy 9 ns, ValueAccessor 85 ns, trilinear BoxSampler 87 ns (CPU per lookup).
// perf record of veins, 2 threads, exit estimator: Walk 58 % (of that the voxel lookups
// ~15-20 %: the brick table and, in mixed bricks, the byte index), Rotate (HG direction) 14 %,
// logf 9 %, page faults and copies of the per-frame buffers ~7 %, the rest set-up outside the
// timed loop.
//
// scene_noise (LUCENT_SCENE=FILE, default configs/scenes/default.yaml): the Monte Carlo noise of
// a scene's frames, see SceneNoise below. The default scene: 0.054 logE between two renders,
// 0.87-0.89 CPU-s per frame.
//
// truth_noise (LUCENT_SCENE as scene_noise, LUCENT_TRUTH_PATHS, default the scene's truth.paths):
// the Monte Carlo noise of the scene's diffuse truth image (synth/truth.h), see TruthNoise below.
//
// Counters: events_per_s (real scattering events per wall-clock second), events_per_cpu_s (per
// CPU second of the whole process, all threads), nulls_per_event (the
// fictitious collisions of delta tracking per real one), events_per_walk, steps_per_event (bricks
// and voxels the next-event columns visit per real event).

#include "storage/vdb_volume.h"
#include "synth/scene.h"
#include "synth/transport.h"
#include "synth/truth.h"

#include <benchmark/benchmark.h>
#include <openvdb/openvdb.h>
#include <openvdb/tools/Interpolation.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <string>

namespace lucent {
namespace {

VolumeOptions Scene(const std::string& name) {
  VolumeOptions o;
  o.voxel_mm = 0.1;
  o.extent_mm = {12.8, 12.8, 4.0};
  if (name == "veins") {
    o.generator = VolumeGenerator::kVeins;
    o.second_medium = NamedMedium("skin1");
  } else if (name == "inclusions") {
    o.generator = VolumeGenerator::kInclusions;
    o.second_medium = NamedMedium("apple");
    o.inclusions.count = 60;
  }
  return o;
}

void Transport(benchmark::State& state,
               const std::string& scene,
               int threads,
               TransportEstimator estimator = TransportEstimator::kNextEvent) {
  const Volume volume = Volume::Build(Scene(scene));
  LaserOptions laser;
  laser.sigma_mm = 0.05;
  TransportOptions options;
  options.paths = 8192;
  options.threads = threads;
  options.estimator = estimator;
  const SpotGeometry geometry{64.0, 64.0, 128, 128, 0.1};
  uint64_t events = 0, nulls = 0, walks = 0, steps = 0;
  uint64_t seed = 1;
  const std::clock_t cpu_start = std::clock();
  for (auto _ : state) {
    TransportStats stats;
    benchmark::DoNotOptimize(RenderSpot(volume, laser, options, geometry, seed++, &stats));
    events += stats.scattering_events;
    nulls += stats.null_collisions;
    walks += stats.walks;
    steps += stats.transmittance_steps;
  }
  state.counters["events_per_s"] =
      benchmark::Counter(static_cast<double>(events), benchmark::Counter::kIsRate);
  // Per second of CPU time summed over the threads: what a loaded (shared) machine still
  // measures fairly; on an idle machine events_per_s ~ threads * events_per_cpu_s.
  const double cpu_s = static_cast<double>(std::clock() - cpu_start) / CLOCKS_PER_SEC;
  state.counters["events_per_cpu_s"] = static_cast<double>(events) / cpu_s;
  state.counters["nulls_per_event"] = static_cast<double>(nulls) / static_cast<double>(events);
  state.counters["events_per_walk"] = static_cast<double>(events) / static_cast<double>(walks);
  state.counters["steps_per_event"] = static_cast<double>(steps) / static_cast<double>(events);
}

// The scene file of scene_noise and truth_noise: LUCENT_SCENE, else configs/scenes/default.yaml
// under LUCENT_SOURCE_DIR or the working directory.
std::string BenchmarkScenePath() {
  if (const char* scene = std::getenv("LUCENT_SCENE")) return scene;
  const char* root = std::getenv("LUCENT_SOURCE_DIR");
  return (std::filesystem::path(root ? root : ".") / "configs/scenes/default.yaml").string();
}

// The Monte Carlo noise of a scene's diffuse truth (synth/truth.h): rendered twice with
// different seeds on 2 threads, as `lucent synth` does. log_e_two_renders = sqrt(mean ln^2(a /
// b)) over every pixel and channel (the noise of one render is that / sqrt(2)); image_s: wall
// seconds per image; paths: per image (LUCENT_TRUTH_PATHS, else the scene's truth.paths).
void TruthNoise(benchmark::State& state) {
  const SceneOptions scene = LoadScene(BenchmarkScenePath());
  const Volume volume = Volume::Build(scene.volume);
  uint64_t paths = scene.truth.paths;
  if (const char* p = std::getenv("LUCENT_TRUTH_PATHS")) paths = std::strtoull(p, nullptr, 10);
  const SpotGeometry field{
      0.0, 0.0, scene.sweep.width_px, scene.sweep.height_px, scene.sweep.pixel_pitch_mm};
  double sum_sq = 0.0, seconds = 0.0;
  int values = 0, images = 0;
  uint64_t seed = 1;
  for (auto _ : state) {
    const auto start = std::chrono::steady_clock::now();
    const Frame a = RenderTruth(volume,
                                scene.laser,
                                scene.transport,
                                scene.camera,
                                field,
                                IrradianceSource{},
                                paths,
                                2,
                                seed++);
    const Frame b = RenderTruth(volume,
                                scene.laser,
                                scene.transport,
                                scene.camera,
                                field,
                                IrradianceSource{},
                                paths,
                                2,
                                seed++);
    seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    images += 2;
    for (size_t i = 0; i < a.pixels.size(); ++i) {
      if (!(a.pixels[i] > 0.0f && b.pixels[i] > 0.0f)) continue;
      const double l = std::log(static_cast<double>(a.pixels[i]) / b.pixels[i]);
      sum_sq += l * l;
      ++values;
    }
  }
  state.counters["log_e_two_renders"] = std::sqrt(sum_sq / std::max(values, 1));
  state.counters["image_s"] = seconds / images;
  state.counters["paths"] = static_cast<double>(paths);
}

// The Monte Carlo noise of a scene file's frames (LUCENT_SCENE, else configs/scenes/default.yaml
// under LUCENT_SOURCE_DIR or the working directory): the spot near the field's centre rendered
// twice with different seeds, as `lucent synth` renders a frame (one thread, the scene's
// transport options), without camera noise. log_e_two_renders = sqrt(mean ln^2(a / b)) over the
// pixels (lit pixel excluded) where both exceed 3 noise floors (3 x the camera's read noise, or
// its noise_floor when larger); the noise of one render is that / sqrt(2). shot_noise is the
// camera's relative shot noise, 1 / sqrt(value * exposure * gain * photons_per_unit), averaged
// over the same pixels. frame_cpu_s: CPU seconds per frame; events_per_cpu_s: its rate.
void SceneNoise(benchmark::State& state) {
  const SceneOptions scene = LoadScene(BenchmarkScenePath());
  const Volume volume = Volume::Build(scene.volume);
  TransportOptions transport = scene.transport;
  transport.threads = 1;
  const int w = scene.sweep.width_px, h = scene.sweep.height_px;
  const SpotGeometry geometry{w / 2 + 0.3, h / 2 + 0.3, w, h, scene.sweep.pixel_pitch_mm};
  const double threshold = 3.0 * std::max(scene.camera.read_noise, scene.camera.noise_floor);
  double sum_sq = 0.0, shot = 0.0, cpu_s = 0.0;
  uint64_t events = 0;
  // The same per distance from the spot: rings of 0.5 mm.
  constexpr int kRings = 5;
  double ring_sq[kRings] = {}, ring_value[kRings] = {};
  int ring_n[kRings] = {};
  int pixels = 0, frames = 0;
  const double a_channels = volume.num_channels();
  uint64_t seed = 1;
  for (auto _ : state) {
    const std::clock_t start = std::clock();
    TransportStats sa, sb;
    const Frame a = RenderSpot(volume, scene.laser, transport, geometry, seed++, &sa);
    const Frame b = RenderSpot(volume, scene.laser, transport, geometry, seed++, &sb);
    events += sa.scattering_events + sb.scattering_events;
    cpu_s += static_cast<double>(std::clock() - start) / CLOCKS_PER_SEC;
    frames += 2;
    const int lit_x = static_cast<int>(geometry.x_px), lit_y = static_cast<int>(geometry.y_px);
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        if (x == lit_x && y == lit_y) continue;
        for (int c = 0; c < a.num_channels(); ++c) {
          const double va = a.at(x, y, c), vb = b.at(x, y, c);
          if (!(va > threshold && vb > threshold)) continue;
          sum_sq += std::log(va / vb) * std::log(va / vb);
          shot += 1.0 / std::sqrt(va * scene.camera.exposure * scene.camera.gain *
                                  scene.camera.photons_per_unit);
          ++pixels;
          const double r_mm = std::hypot(x + 0.5 - geometry.x_px, y + 0.5 - geometry.y_px) *
                              geometry.pixel_pitch_mm;
          const int ring = std::min(kRings - 1, static_cast<int>(r_mm / 0.5));
          ring_sq[ring] += std::log(va / vb) * std::log(va / vb);
          ring_value[ring] += va;
          ++ring_n[ring];
        }
      }
    }
  }
  state.counters["log_e_two_renders"] = std::sqrt(sum_sq / std::max(pixels, 1));
  state.counters["shot_noise"] = shot / std::max(pixels, 1);
  state.counters["pixel_share"] =
      static_cast<double>(pixels) / (static_cast<double>(frames) / 2.0 * w * h * a_channels);
  state.counters["frame_cpu_s"] = cpu_s / frames;
  state.counters["events_per_cpu_s"] = static_cast<double>(events) / cpu_s;
  for (int i = 0; i < kRings; ++i) {
    const std::string ring = "r" + std::to_string(i) + "_";  // r0_: 0-0.5 mm, ... r4_: >= 2 mm
    state.counters[ring + "log_e"] = std::sqrt(ring_sq[i] / std::max(ring_n[i], 1));
    state.counters[ring + "value"] = ring_value[i] / std::max(ring_n[i], 1);
  }
}

// Pseudo-random points inside the veins grid (a cheap LCG; the lookups are what is timed).
struct Points {
  uint64_t state = 12345;
  double Next(double scale) {
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(state >> 11) * 0x1.0p-53 * scale;
  }
};

void LookupDense(benchmark::State& state) {
  const Volume volume = Volume::Build(Scene("veins"));
  Points p;
  double sum = 0.0;
  for (auto _ : state) {
    sum += volume.Sample(1, p.Next(12.8), p.Next(12.8), -p.Next(4.0)).sigma_t_per_mm;
  }
  benchmark::DoNotOptimize(sum);
  state.SetItemsProcessed(state.iterations());
}

// The same grid as OpenVDB holds it (written by Volume::Save and read back).
openvdb::FloatGrid::Ptr VeinsGrid() {
  const Volume volume = Volume::Build(Scene("veins"));
  const auto dir = std::filesystem::temp_directory_path() / "lucent_transport_benchmark";
  const std::string path = volume.Save(dir.string());
  openvdb::initialize();
  openvdb::io::File file(path);
  file.open();
  auto grid = openvdb::gridPtrCast<openvdb::FloatGrid>(file.readGrid("sigma_s_G"));
  file.close();
  return grid;
}

void LookupVdbAccessor(benchmark::State& state) {
  const openvdb::FloatGrid::Ptr grid = VeinsGrid();
  auto accessor = grid->getConstAccessor();
  const openvdb::math::Transform& xform = grid->transform();
  Points p;
  double sum = 0.0;
  for (auto _ : state) {
    const openvdb::Vec3d world(p.Next(12.8), p.Next(12.8), -p.Next(4.0));
    sum += accessor.getValue(xform.worldToIndexNodeCentered(world));
  }
  benchmark::DoNotOptimize(sum);
  state.SetItemsProcessed(state.iterations());
}

void LookupVdbBoxSampler(benchmark::State& state) {
  const openvdb::FloatGrid::Ptr grid = VeinsGrid();
  auto accessor = grid->getConstAccessor();
  openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler>
      sampler(accessor, grid->transform());
  Points p;
  double sum = 0.0;
  for (auto _ : state) {
    sum += sampler.wsSample(openvdb::Vec3d(p.Next(12.8), p.Next(12.8), -p.Next(4.0)));
  }
  benchmark::DoNotOptimize(sum);
  state.SetItemsProcessed(state.iterations());
}

// clang-format off
BENCHMARK_CAPTURE(Transport, transport/homogeneous/threads:2, "homogeneous", 2)
    ->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(Transport, transport/veins/threads:2, "veins", 2)
    ->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(Transport, transport/inclusions/threads:2, "inclusions", 2)
    ->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(Transport, transport/veins/threads:1, "veins", 1)
    ->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(Transport, transport/veins_exit/threads:2, "veins", 2, TransportEstimator::kExit)
    ->Unit(benchmark::kMillisecond)->UseRealTime();
// clang-format on
BENCHMARK(TruthNoise)->Name("truth_noise")->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime();
BENCHMARK(SceneNoise)->Name("scene_noise")->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime();
BENCHMARK(LookupDense)->Name("lookup/dense");
BENCHMARK(LookupVdbAccessor)->Name("lookup/vdb_accessor");
BENCHMARK(LookupVdbBoxSampler)->Name("lookup/vdb_box_sampler");

}  // namespace
}  // namespace lucent

BENCHMARK_MAIN();
