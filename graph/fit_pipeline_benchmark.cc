// The run-time benchmark of `lucent fit` (issue 4, docs/performance.md): a 32 x 32 px sweep of
// about 1,200 frames (every pixel lit once plus repeated, slightly off-centre positions) made
// with the model-based test generator (nodes/test_frames.h: pixel-integrated first-surface
// reflection plus an anisotropic better-dipole marble glow, camera noise), then
//   1. decode-only: every frame read with ReadExrFrame, one after the other, as the pipeline's
//      decode nodes do (in parallel over the limiter, so this is the serial upper bound);
//   2. fit-only: FitVariants of every lit point on samples binned beforehand, in parallel;
//   3. end to end: RunFit with the default config (wall, CPU, peak memory);
//   4. spot detection accuracy against the plan's positions: over the run file's spots, and split
//      (interior / edge / saturated, nodes/spot_accuracy.h) over DetectSpot run on the frames
//      of step 1 with the run's options, timed apart from the decoding (thread CPU).
// Not a test: timings vary with the machine's load; compare within one run.
//
//   build/graph/fit_pipeline_benchmark [DIR] [--config FIT.yaml] [--reuse-sweep] [--fit-only] [--no-outliers]
//                                      [--repeat-fraction F]

#include <sys/resource.h>
#include <tbb/parallel_for.h>

#include <chrono>
#include <ctime>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <numbers>
#include <string>
#include <vector>

#include "graph/fit_run.h"
#include "model/error_metric.h"
#include "nodes/fit_variants.h"
#include "nodes/sample_binning.h"
#include "nodes/spot_accuracy.h"
#include "nodes/spot_detector.h"
#include "nodes/test_frames.h"
#include "storage/exr_io.h"
#include "storage/run_file.h"
#include "synth/camera.h"
#include "synth/sweep_plan.h"
#include "synth/sweep_writer.h"

namespace {

using namespace lucent;
using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

double CpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_utime.tv_sec + 1e-6 * u.ru_utime.tv_usec + u.ru_stime.tv_sec +
         1e-6 * u.ru_stime.tv_usec;
}

// CPU seconds of the calling thread: per-variant probes on a shared machine.
double ThreadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

double PeakMiB() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_maxrss / 1024.0;
}

}  // namespace

int main(int argc, char** argv) {
  std::string dir = (std::filesystem::temp_directory_path() / "lucent_fit_benchmark").string();
  double repeat_fraction = 0.17;  // 1024 + 174 = 1198 frames
  bool fit_only = false;           // --fit-only: stop after the per-variant timings
  bool no_outliers = false;        // --no-outliers: outlier rejection off (outlier_sigmas = 0)
  std::string config_path;         // --config FIT.yaml: another fit config than the default
  bool reuse_sweep = false;        // --reuse-sweep: keep the sweep an earlier run left in DIR
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--fit-only") {
      fit_only = true;
    } else if (a == "--no-outliers") {
      no_outliers = true;
    } else if (a == "--reuse-sweep") {
      reuse_sweep = true;
    } else if (a == "--config" && i + 1 < argc) {
      config_path = argv[++i];
    } else if (a == "--repeat-fraction" && i + 1 < argc) {
      repeat_fraction = std::atof(argv[++i]);
    } else {
      dir = a;
    }
  }
  SpotSceneOptions scene;
  scene.width = scene.height = 32;
  scene.channels = {"R", "G", "B"};
  scene.pixel_pitch_mm = 0.1;
  scene.dipole_medium = "marble";
  scene.glow_power = 100.0;
  scene.stretch = 1.5;
  scene.stretch_angle = std::numbers::pi / 6.0;
  scene.reflection_power = 0.0;
  scene.glow_supersampling = 3;  // pixel-integrated, as a camera sees it
  SweepOptions plan_options;
  plan_options.width_px = plan_options.height_px = 32;
  plan_options.pixel_pitch_mm = 0.1;
  plan_options.jitter_px = 0.05;
  plan_options.repeat_fraction = repeat_fraction;
  plan_options.repeat_offset_px = 0.3;
  plan_options.heldout = 4;
  const SweepPlan plan = PlanSweep(plan_options);
  CameraOptions camera;
  camera.photons_per_unit = 1e5;
  camera.read_noise = 2e-4;
  camera.saturation = 1000.0;
  camera.output = ExrPixelType::kHalf;
  SweepWriterOptions writer;
  writer.overwrite = true;
  writer.reflection_sigma_px = 0.6;
  writer.reflection_energy = 1.0;  // the lit pixel about as bright as the glow next to it
  const auto t_write = Clock::now();
  // The sweep is deterministic: --reuse-sweep keeps one that an earlier run wrote into DIR.
  if (!reuse_sweep || !std::filesystem::exists(std::filesystem::path(dir) / "sweep.yaml"))
    WriteSweep(dir,
               plan,
               camera,
               SweepManifestFor(plan, camera, scene.channels),
               [scene](double x, double y, uint64_t seed) { return RenderSpotFrame(scene, x, y, seed); },
               writer);
  std::printf("sweep: %zu frames of 32 x 32 px RGB HALF in %s (ready in %.1f s)\n",
              plan.frames.size(),
              dir.c_str(),
              Seconds(t_write));
  const SweepManifest manifest = LoadSweepManifest(dir);

  // 1. Decode only; and, timed apart, spot detection of every frame with the options the run
  // uses, against the plan's positions (split by nodes/spot_accuracy.h).
  FitConfig config = config_path.empty() ? FitConfig{} : LoadFitConfig(config_path);
  SpotDetectorOptions detect = config.detection;
  detect.saturation = manifest.saturation.value_or(INFINITY);
  detect.noise_floor = manifest.noise_floor.value_or(0.0);
  SpotAccuracy accuracy;
  double decode_s = 0.0, detect_cpu_s = 0.0;
  std::vector<Frame> first_of_pixel(32 * 32);
  for (size_t i = 0; i < manifest.frames.size(); ++i) {
    auto t = Clock::now();
    Frame f = ReadExrFrame(manifest.frames[i], manifest.channels);
    decode_s += Seconds(t);
    const double c = ThreadCpuSeconds();
    const SpotDetection d = DetectSpot(f, detect);
    detect_cpu_s += ThreadCpuSeconds() - c;
    if (plan.frames[i].has_spot) accuracy.Add(d, plan.frames[i].x_px, plan.frames[i].y_px);
    if (i < first_of_pixel.size()) first_of_pixel[i] = std::move(f);
  }

  // 2. Fit only: the first 1024 frames light every pixel once; bin them beforehand.
  if (no_outliers) config.fitting.exp.outlier_sigmas = 0.0;
  SampleBinningOptions binning = config.binning;
  binning.pixel_pitch_mm = manifest.pixel_pitch_mm;
  binning.noise_floor = manifest.noise_floor.value_or(0.0);
  binning.saturation = manifest.saturation.value_or(INFINITY);
  binning.num_segments = 8;
  std::vector<PointSamples> samples(first_of_pixel.size());
  for (size_t i = 0; i < samples.size(); ++i) {
    const SweepFrame& f = plan.frames[i];
    samples[i] = BinSamples(first_of_pixel[i],
                            f.x_px,
                            f.y_px,
                            static_cast<int>(f.x_px),
                            static_cast<int>(f.y_px),
                            binning)
                     .samples;
    RunFile::RoundToStored(&samples[i]);
  }
  first_of_pixel.clear();
  const std::vector<VariantSpec> variants = config.VariantSpecs();
  // Per variant on one thread, 64 points spread over the field (every 16th: border and
  // interior alike): where the fit time goes, and the mean logE (rho = 1, every valid sample,
  // all channels) the fits reach, so that a faster fitter shows what it costs in accuracy.
  constexpr int kProbePoints = 64;
  auto probe = [&](int i) { return samples[static_cast<size_t>(i) * (samples.size() / kProbePoints)]; };
  std::vector<double> variant_ms(variants.size(), 0.0), variant_log_error(variants.size(), 0.0);
  size_t rows = 0;
  for (size_t v = 0; v < variants.size(); ++v) {
    std::vector<PointResult> results(kProbePoints);
    const double tv = ThreadCpuSeconds();
    for (int i = 0; i < kProbePoints; ++i)
      results[i] = FitVariants(probe(i), {variants[v]}, config.fitting, nullptr)[0];
    variant_ms[v] = 1e3 * (ThreadCpuSeconds() - tv) / kProbePoints;
    double sum = 0.0;
    int count = 0;
    for (int i = 0; i < kProbePoints; ++i) {
      const PointSamples& s = probe(i);
      for (int ch = 0; ch < s.num_channels; ++ch) {
        std::vector<double> predicted(s.size()), measured(s.size());
        for (int j = 0; j < s.size(); ++j) {
          predicted[j] = EvalVariant(variants[v], results[i], ch, s.r_mm[j], s.theta[j]);
          measured[j] = s.value[j * s.num_channels + ch];
        }
        const double e = ComputeLogError(predicted.data(), measured.data(), s.size()).log_error;
        if (std::isfinite(e)) {
          sum += e;
          ++count;
        }
      }
    }
    variant_log_error[v] = count ? sum / count : NAN;
  }
  for (int i = 0; i < kProbePoints; ++i) rows += probe(i).size();
  if (fit_only) {
    for (size_t v = 0; v < variants.size(); ++v)
      std::printf("fit CPU time per point, %s, 1 thread: %.2f ms, mean logE %.5f\n",
                  variants[v].name.c_str(), variant_ms[v], variant_log_error[v]);
    std::printf("samples per point: %.0f\n", rows / double(kProbePoints));
    return 0;
  }
  auto t = Clock::now();
  double cpu = CpuSeconds();
  tbb::parallel_for(size_t{0}, samples.size(), [&](size_t i) {
    FitVariants(samples[i], variants, config.fitting, nullptr);
  });
  const double fit_s = Seconds(t), fit_cpu = CpuSeconds() - cpu;
  samples.clear();

  // 3. End to end.
  FitRunOptions run;
  run.sweep_dir = dir;
  run.manifest = manifest;
  run.run_path = dir + ".h5";
  run.config = config;
  t = Clock::now();
  cpu = CpuSeconds();
  const FitRunSummary summary = RunFit(run);
  const double run_s = Seconds(t), run_cpu = CpuSeconds() - cpu;

  // 4. Spot accuracy against the plan (spots unsaturated here).
  const RunFile file = RunFile::OpenReadOnly(run.run_path);
  double sum2 = 0.0;
  int n = 0;
  for (const FrameRecord& r : file.ReadFrames()) {
    const SweepFrame& f = plan.frames[r.index];
    if (!f.has_spot || r.status != FrameStatus::kSpot) continue;
    sum2 += std::pow(r.spot_x_px - f.x_px, 2) + std::pow(r.spot_y_px - f.y_px, 2);
    ++n;
  }

  std::printf("\n| measure | value |\n|---|---|\n");
  std::printf("| frames, lit points | %lld, %lld |\n",
              static_cast<long long>(summary.frames),
              static_cast<long long>(summary.points));
  std::printf("| variants | %zu (default config) |\n", variants.size());
  std::printf("| decode only (serial) | %.2f s |\n", decode_s);
  std::printf("| fit only (parallel) | %.2f s wall, %.2f s CPU (%.2fx) |\n", fit_s, fit_cpu,
              fit_cpu / fit_s);
  std::printf("| end to end (RunFit) | %.2f s wall, %.2f s CPU (%.2fx) |\n", run_s, run_cpu,
              run_cpu / run_s);
  std::printf("| end to end / (decode + fit) | %.2f |\n", run_s / (decode_s + fit_s));
  std::printf("| peak memory (whole program) | %.0f MiB |\n", PeakMiB());
  std::printf("| spot detection error (run file) | %.4f px RMS over %d frames |\n", std::sqrt(sum2 / n), n);
  for (int g = 0; g < SpotAccuracy::kNumGroups; ++g) {
    const SpotErrorStats& e = accuracy.group(static_cast<SpotAccuracy::Group>(g));
    std::printf("| spot detection error, %s | %.4f px RMS over %d frames (max %.3f px) |\n",
                SpotAccuracy::Name(static_cast<SpotAccuracy::Group>(g)), e.rms_px(), e.count,
                e.max_px);
  }
  std::printf("| spot detection speed (1 thread) | %.0f frames/s (%.1f us per frame) |\n",
              manifest.frames.size() / detect_cpu_s, 1e6 * detect_cpu_s / manifest.frames.size());
  std::printf("| superseded frames | %lld |\n", static_cast<long long>(summary.frames_superseded));
  std::printf("| samples per point (64 probe points) | %.0f |\n", rows / double(kProbePoints));
  for (size_t v = 0; v < variants.size(); ++v)
    std::printf("| fit CPU time per point, %s, 1 thread | %.2f ms (mean logE %.5f) |\n",
                variants[v].name.c_str(), variant_ms[v], variant_log_error[v]);
  for (size_t v = 0; v < summary.variants.size(); ++v)
    std::printf("| mean logE G, %s | %.4f |\n",
                summary.variants[v].name.c_str(),
                summary.variant_summary[v].mean_log_error[1]);
  return 0;
}
