// `lucent bench`: sweeps (cached) -> a grid of fit settings, each in a child process -> held-out
// error against the truth -> CSV, markdown, PNG (apps/bench_command.h).

#include "apps/bench_command.h"

#include "apps/commands.h"
#include "graph/fit_run.h"
#include "nodes/fit_config.h"
#include "nodes/predict.h"
#include "nodes/render.h"
#include "storage/errors.h"
#include "storage/run_file.h"
#include "storage/spots_csv.h"
#include "storage/sweep_manifest.h"
#include "storage/yaml_config.h"
#include "synth/scene.h"
#include "synth/transport.h"
#include "synth/volume.h"

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <spawn.h>
#include <sstream>
#include <string>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>
#include <vector>

extern char** environ;

namespace lucent {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The stages of graph/fit_run.h in order, as its progress reports name them.
const char* const kStages[] = {"detection", "fitting", "texture", "error"};
constexpr int kNumStages = 4;

// CPU seconds (user + system) of a rusage.
double CpuSeconds(const rusage& u) {
  return u.ru_utime.tv_sec + 1e-6 * u.ru_utime.tv_usec + u.ru_stime.tv_sec +
         1e-6 * u.ru_stime.tv_usec;
}

double SelfCpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return CpuSeconds(u);
}

std::string ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return {};
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

void WriteText(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary);
    out << text;
    if (!out) throw DataError(tmp + ": cannot be written");
  }
  fs::rename(tmp, path);
}

// ---------------------------------------------------------------------------------------------
// The scenes: the built-in default's absorbing marble-like media (short walks, so a frame takes
// ~0.1 s of CPU at 20,000 paths), one text per generator and field size, 0.25 mm pixels.

struct BenchScene {
  // "veins_12": generator and field size.
  std::string name;
  std::string generator;
  int size_px = 0;
  // The scene's YAML text (what truth/scene.yaml of its sweep holds).
  std::string text;
};

BenchScene MakeScene(const std::string& generator, int size_px, int paths, int heldout) {
  const double extent_mm = 0.25 * size_px + 6.0;
  std::string volume = "  generator: " + generator + "\n";
  volume +=
      "  medium: {sigma_s: [2.2, 2.6, 3.0], sigma_a: [0.15, 0.2, 0.3], g: 0.0}\n"
      "  second_medium: {sigma_s: [0.8, 0.9, 1.0], sigma_a: [0.5, 0.6, 0.7], g: 0.0}\n"
      "  eta: 1.3\n"
      "  voxel_mm: 0.05\n";
  // The grid reaches 3 diffusion lengths of the media's red (0.97 mm) beyond the field
  // (synth/scene.h VolumeCoversItsLight).
  char extent[128];
  std::snprintf(extent,
                sizeof extent,
                "  origin_mm: [-3.0, -3.0]\n  extent_mm: [%.2f, %.2f, 3.0]\n",
                extent_mm,
                extent_mm);
  volume += extent;
  if (generator == "veins")
    volume +=
        "  veins: {angle_deg: 30, period_mm: 1.2, width: 0.3, turbulence: 0.5, noise_scale_mm: "
        "1.0, stretch: 4}\n";
  if (generator == "layered") volume += "  layered: {layer_thickness_mm: 0.2}\n";
  if (generator == "inclusions")
    // About 0.8 spheres per mm^3 of grid.
    volume += "  inclusions: {count: " +
              std::to_string(std::max(4, static_cast<int>(0.8 * extent_mm * extent_mm * 3.0))) +
              ", min_radius_mm: 0.15, max_radius_mm: 0.35}\n";
  const int seed = generator == "homogeneous" ? 1
                   : generator == "veins"     ? 2
                   : generator == "layered"   ? 3
                                              : 4;
  std::string text = "# lucent bench scene (apps/bench_command.cc)\nseed: " + std::to_string(seed) +
                     "\nvolume:\n" + volume;
  text +=
      "laser: {incidence_deg: 0, sigma_mm: 0.2, power: 1.0}\n"
      "transport: {estimator: next_event, paths: " +
      std::to_string(paths) +
      "}\n"
      "camera: {exposure: 1.0, photons_per_unit: 1.0e6, read_noise: 2.0e-4, "
      "saturation: 60000, output: half}\n"
      "sweep: {width_px: " +
      std::to_string(size_px) + ", height_px: " + std::to_string(size_px) +
      ", pixel_pitch_mm: 0.25, jitter_px: 0.05, heldout: " + std::to_string(heldout) + "}\n";
  return {generator + "_" + std::to_string(size_px), generator, size_px, text};
}

// ---------------------------------------------------------------------------------------------
// The settings: YAML texts, so that keys the fit config adds later slot in.

struct BenchSetting {
  // Unique name ("iso_channel_n3_tiny", "preset_default").
  std::string name;
  // "grid" or "preset".
  std::string kind;
  // The fit config text.
  std::string yaml;
  // What the text sets, for the tables: the variants (space-separated, config order) and the
  // variant set (sorted, space-separated): settings of one variant set deliver the same models
  // and are judged on one front.
  std::string variants;
  std::string variant_set;
  int max_terms = 3;
  std::string solver = "tiny_solver";
  std::string tolerance = "default";
  std::string budget = "default";
  int threads = 0;
  // Filled by the probe: empty when the fit config accepts the text, else why not.
  std::string skipped;
};

// The fitting lines of each tolerance level.
std::string ToleranceLines(const std::string& tolerance) {
  if (tolerance == "loose")
    return "  max_iterations: 50\n  stall_tolerance: 0.003\n  segment_sweeps: 2\n";
  if (tolerance == "tight")
    return "  max_iterations: 200\n  stall_tolerance: 0.0001\n  segment_sweeps: 5\n"
           "  function_tolerance: 1.0e-12\n";
  return "";
}

// The fitting lines of each sample budget (`fitting.sample_budget`, docs/fitters.md; a setting
// whose key the config does not know is probed and skipped): "default" is the pipeline's
// (radial bins, 64), "all" every sample, "radial32" 32 bins, "subsample" 256 samples.
std::string BudgetLines(const std::string& budget) {
  if (budget == "all") return "  sample_budget: all\n";
  if (budget == "radial32") return "  sample_budget: radial_bins\n  radial_bins: 32\n";
  if (budget == "subsample") return "  sample_budget: subsample\n  max_samples: 256\n";
  return "";
}

// The variant set of a variant list: sorted, space-separated.
std::string VariantSetOf(std::vector<std::string> variants) {
  std::sort(variants.begin(), variants.end());
  std::string set;
  for (const std::string& v : variants) set += (set.empty() ? "" : " ") + v;
  return set;
}

// A grid setting: the variants (`label` names them in the setting's name), n, solver,
// tolerance, sample budget and threads; every other key at its default.
BenchSetting GridSetting(const std::string& label,
                         const std::vector<std::string>& variants,
                         int n,
                         const std::string& solver,
                         const std::string& tolerance,
                         const std::string& budget,
                         int threads) {
  BenchSetting s;
  s.kind = "grid";
  std::string list;
  for (const std::string& v : variants) {
    s.variants += (s.variants.empty() ? "" : " ") + v;
    list += (list.empty() ? "" : ", ") + v;
  }
  s.variant_set = VariantSetOf(variants);
  s.max_terms = n;
  s.solver = solver;
  s.tolerance = tolerance;
  s.budget = budget;
  s.threads = threads;
  s.name = label + "_n" + std::to_string(n);
  if (solver != "tiny_solver") s.name += solver == "ceres_problem" ? "_ceres" : "_varpro";
  if (tolerance != "default") s.name += "_" + tolerance;
  if (budget != "default") s.name += "_" + budget;
  s.name += "_t" + std::to_string(threads);
  s.yaml = "# lucent bench setting " + s.name + "\nvariants: [" + list + "]\nfitting:\n" +
           "  max_terms: " + std::to_string(n) + "\n  solver: " + solver + "\n" +
           ToleranceLines(tolerance) + BudgetLines(budget) +
           "pipeline:\n  threads: " + std::to_string(threads) + "\n";
  return s;
}

BenchSetting GridSetting(const std::string& variant,
                         int n,
                         const std::string& solver,
                         const std::string& tolerance,
                         const std::string& budget,
                         int threads) {
  return GridSetting(variant, {variant}, n, solver, tolerance, budget, threads);
}

// The grid of a set. The full grid: n = 1..4 over the six exponential variants (L = 1, 4, 8,
// per-channel and shared); the other solvers, tolerances, budgets and one thread at n = 3 for a
// few variants. The reduced grid (the larger sweeps) keeps n = 3 and the axes around it.
std::vector<BenchSetting> Grid(const std::string& set, bool full) {
  std::vector<BenchSetting> grid;
  const std::vector<std::string> variants = {
      "iso_channel", "iso_shared", "seg4_channel", "seg4_shared", "seg8_channel", "seg8_shared"};
  if (set == "smoke") {
    grid.push_back(GridSetting("iso_channel", 1, "tiny_solver", "default", "default", 2));
    grid.push_back(GridSetting("iso_channel", 3, "tiny_solver", "default", "default", 1));
    grid.push_back(GridSetting("seg4_shared", 2, "variable_projection", "loose", "all", 2));
    return grid;
  }
  if (full) {
    for (const std::string& v : variants)
      for (int n = 1; n <= 4; ++n)
        grid.push_back(GridSetting(v, n, "tiny_solver", "default", "default", 2));
  } else {
    for (const char* v : {"iso_channel", "iso_shared", "seg8_channel", "seg8_shared"})
      grid.push_back(GridSetting(v, 3, "tiny_solver", "default", "default", 2));
  }
  for (const char* v : {"iso_channel", "iso_shared", "seg8_shared"})
    for (const char* solver : {"ceres_problem", "variable_projection"})
      grid.push_back(GridSetting(v, 3, solver, "default", "default", 2));
  for (const char* v : {"iso_channel", "seg8_shared"})
    for (const char* tolerance : {"loose", "tight"})
      grid.push_back(GridSetting(v, 3, "tiny_solver", tolerance, "default", 2));
  for (const char* v : {"iso_channel", "seg8_shared"})
    for (const char* budget : {"all", "radial32", "subsample"})
      grid.push_back(GridSetting(v, 3, "tiny_solver", "default", budget, 2));
  for (const char* v : {"iso_channel", "seg8_shared"})
    grid.push_back(GridSetting(v, 3, "tiny_solver", "default", "default", 1));
  return grid;
}

// configs/fit's presets, verbatim.
std::vector<BenchSetting> Presets(const std::string& dir) {
  std::vector<BenchSetting> presets;
  for (const char* name : {"default", "fast", "accurate"}) {
    const std::string path = (fs::path(dir) / (std::string(name) + ".yaml")).string();
    const std::string text = ReadText(path);
    if (text.empty()) {
      std::fprintf(stderr, "bench: %s: missing, preset left out\n", path.c_str());
      continue;
    }
    BenchSetting s;
    s.name = std::string("preset_") + name;
    s.kind = "preset";
    s.yaml = text;
    s.variants = "preset";
    s.solver = "";
    s.tolerance = name;
    s.budget = "";
    presets.push_back(s);
  }
  return presets;
}

// The grid around each multi-variant preset: settings that fit the preset's variant set (so
// deliver the same models), varying n, sample budget, solver, tolerance and threads, so that
// the preset is judged on the front of its own variant set (a single-variant setting reaches
// the best variant's error in a fraction of the time, and would dominate every multi-variant
// preset). Presets of one variant are judged against the single-variant grid above. Call after
// Probe(presets). The smoke set keeps one setting per set (n = 2), so that its fronts have two
// points.
std::vector<BenchSetting> VariantSetGrid(const std::string& set,
                                         bool full,
                                         const std::vector<BenchSetting>& presets) {
  std::vector<BenchSetting> grid;
  std::set<std::string> done;
  for (const BenchSetting& p : presets) {
    if (!p.skipped.empty() || p.variant_set.find(' ') == std::string::npos) continue;
    if (!done.insert(p.variant_set).second) continue;
    std::vector<std::string> variants;
    std::istringstream in(p.variants);
    for (std::string v; in >> v;) variants.push_back(v);
    // "preset_default" -> "default_variants".
    const std::string label = p.name.substr(p.name.find('_') + 1) + "_variants";
    if (set == "smoke") {
      grid.push_back(GridSetting(label, variants, 2, "tiny_solver", "default", "default", 2));
      continue;
    }
    for (int n = full ? 1 : 2; n <= (full ? 4 : 3); ++n)
      grid.push_back(GridSetting(label, variants, n, "tiny_solver", "default", "default", 2));
    for (const char* tolerance : {"loose", "tight"})
      grid.push_back(GridSetting(label, variants, 3, "tiny_solver", tolerance, "default", 2));
    for (const char* budget : {"all", "radial32"})
      grid.push_back(GridSetting(label, variants, 3, "tiny_solver", "default", budget, 2));
    if (full) {
      grid.push_back(GridSetting(label, variants, 3, "tiny_solver", "default", "subsample", 2));
      grid.push_back(
          GridSetting(label, variants, 3, "variable_projection", "default", "default", 2));
      grid.push_back(GridSetting(label, variants, 3, "tiny_solver", "default", "default", 1));
    }
  }
  return grid;
}

// Fills the descriptive fields of a preset from its parsed config and checks every setting's
// text with the fit config parser: an unknown key marks the setting skipped.
void Probe(std::vector<BenchSetting>* settings) {
  for (BenchSetting& s : *settings) {
    try {
      const FitConfig config = ParseFitConfig(s.yaml, s.name);
      if (s.kind == "preset") {
        s.variants.clear();
        for (const std::string& v : config.variants)
          s.variants += (s.variants.empty() ? "" : " ") + v;
        s.variant_set = VariantSetOf(config.variants);
        s.max_terms = config.fitting.exp.max_terms;
        s.threads = config.pipeline.threads;
        const std::string canonical = config.CanonicalText();
        const auto at = canonical.find("fitting.solver: ");
        if (at != std::string::npos)
          s.solver = canonical.substr(at + 16, canonical.find('\n', at) - at - 16);
      }
    } catch (const ConfigError& e) {
      s.skipped = e.what();
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Sweeps.

struct BenchSweep {
  BenchScene scene;
  std::string dir;
  int frames = 0;
  // Synth wall time (0 when reused from the cache).
  double synth_seconds = 0.0;
  bool cached = false;
};

// Simulates the scene into dir unless dir already holds a sweep of the same scene text.
BenchSweep EnsureSweep(const BenchScene& scene, const std::string& root, int threads) {
  BenchSweep sweep;
  sweep.scene = scene;
  sweep.dir = (fs::path(root) / scene.name).string();
  const std::string cached = ReadText(sweep.dir + "/truth/scene.yaml");
  if (cached == scene.text && fs::exists(SweepManifestPath(sweep.dir))) {
    sweep.cached = true;
  } else {
    const auto start = Clock::now();
    const SceneOptions options = ParseScene(YamlMap::FromString(scene.text, scene.name));
    std::string why;
    if (!options.Check(&why)) throw ConfigError(scene.name + ": " + why);
    SweepWriterOptions writer;
    writer.threads = threads;
    writer.overwrite = true;
    SynthesizeSweep(options, scene.text, sweep.dir, writer);
    sweep.synth_seconds = std::chrono::duration<double>(Clock::now() - start).count();
  }
  sweep.frames = static_cast<int>(LoadSweepManifest(sweep.dir).frames.size());
  std::fprintf(stderr,
               "bench: sweep %s: %d frames%s\n",
               scene.name.c_str(),
               sweep.frames,
               sweep.cached ? " (cached)" : "");
  return sweep;
}

// A copy of a sweep whose frames appear `repeats` times (hard links, or copies where links
// fail): the same data, `repeats` times the frames to decode and detect.
std::string RepeatedSweep(const BenchSweep& sweep, int repeats, const std::string& root) {
  const fs::path dir = fs::path(root) / (sweep.scene.name + "_x" + std::to_string(repeats));
  if (fs::exists(dir)) fs::remove_all(dir);
  fs::create_directories(dir / "frames");
  fs::copy(fs::path(sweep.dir) / "sweep.yaml", dir / "sweep.yaml");
  fs::copy(fs::path(sweep.dir) / "truth", dir / "truth", fs::copy_options::recursive);
  const SweepManifest manifest = LoadSweepManifest(sweep.dir);
  for (const std::string& frame : manifest.frames) {
    // The manifest's frame paths already hold the sweep directory (joining it again doubled a
    // relative one: scripts/bench.sh's `--out bench-out` failed here).
    const fs::path from(frame);
    for (int r = 0; r < repeats; ++r) {
      const fs::path to =
          dir / "frames" /
          (from.stem().string() + "_" + std::to_string(r) + from.extension().string());
      std::error_code ec;
      fs::create_hard_link(from, to, ec);
      if (ec) fs::copy_file(from, to);
    }
  }
  return dir.string();
}

// ---------------------------------------------------------------------------------------------
// One setting over one sweep, in a child process.

struct StageTime {
  double wall_s = kNaN;
  double cpu_s = kNaN;
};

struct RunMeasure {
  bool ok = false;
  std::string why;
  double wall_s = kNaN;
  double cpu_s = kNaN;
  double peak_mib = kNaN;
  // RunFit alone, in the child (the process's start-up left out).
  double run_wall_s = kNaN;
  double run_cpu_s = kNaN;
  StageTime stages[kNumStages];
  int64_t points = 0;
  int64_t samples = 0;
  int64_t fits = 0;
  int64_t fits_failed = 0;
  int64_t reduced_order = 0;
};

std::string SelfExe() {
  std::error_code ec;
  const fs::path p = fs::read_symlink("/proc/self/exe", ec);
  return ec ? std::string("lucent") : p.string();
}

// Runs argv as a child; fills wall, CPU and peak memory from wait4. Returns the exit status
// (-1 when it could not start or was killed).
int Spawn(const std::vector<std::string>& argv,
          const std::string& stdout_path,
          double* wall_s,
          double* cpu_s,
          double* peak_mib) {
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  if (!stdout_path.empty())
    posix_spawn_file_actions_addopen(
        &actions, STDOUT_FILENO, stdout_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  pid_t pid = 0;
  const auto start = Clock::now();
  const int spawned = posix_spawnp(&pid, args[0], &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (spawned != 0) return -1;
  int status = 0;
  rusage usage{};
  if (wait4(pid, &status, 0, &usage) != pid) return -1;
  *wall_s = std::chrono::duration<double>(Clock::now() - start).count();
  *cpu_s = CpuSeconds(usage);
  *peak_mib = usage.ru_maxrss / 1024.0;  // KiB on Linux
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

RunMeasure MeasureFit(const std::string& sweep_dir,
                      const std::string& config_path,
                      const std::string& run_path) {
  RunMeasure m;
  std::error_code ec;
  fs::remove(run_path, ec);
  const std::string times = run_path + ".times.json";
  fs::remove(times, ec);
  const int status = Spawn({SelfExe(),
                            "bench",
                            "--child-sweep",
                            sweep_dir,
                            "--child-config",
                            config_path,
                            "--child-run",
                            run_path,
                            "--child-times",
                            times},
                           "",
                           &m.wall_s,
                           &m.cpu_s,
                           &m.peak_mib);
  if (status != 0) {
    m.why = "child exit status " + std::to_string(status);
    return m;
  }
  const nlohmann::json j = nlohmann::json::parse(ReadText(times));
  for (int s = 0; s < kNumStages; ++s) {
    m.stages[s].wall_s = j["stages"][s]["wall_s"].get<double>();
    m.stages[s].cpu_s = j["stages"][s]["cpu_s"].get<double>();
  }
  m.run_wall_s = j["wall_s"].get<double>();
  m.run_cpu_s = j["cpu_s"].get<double>();
  m.points = j["points"].get<int64_t>();
  m.samples = j["samples"].get<int64_t>();
  m.fits = j["fits"].get<int64_t>();
  m.fits_failed = j["fits_failed"].get<int64_t>();
  m.reduced_order = j["reduced_order"].get<int64_t>();
  m.ok = true;
  return m;
}

// The child: RunFit in-process, the end of each stage timed from its (always forwarded) final
// progress report.
int RunChild(const BenchArgs& args) {
  const auto start = Clock::now();
  const double cpu0 = SelfCpuSeconds();
  double end_wall[kNumStages], end_cpu[kNumStages];
  std::fill(end_wall, end_wall + kNumStages, kNaN);
  std::fill(end_cpu, end_cpu + kNumStages, kNaN);
  FitRunOptions options;
  options.sweep_dir = args.child_sweep;
  options.run_path = args.child_run;
  FitRunSummary summary;
  try {
    options.manifest = LoadSweepManifest(args.child_sweep);
    options.config = LoadFitConfig(args.child_config);
    if (args.threads > 0 && options.config.pipeline.threads == 0)
      options.config.pipeline.threads = args.threads;
    options.progress = [&](const FitProgress& p) {
      for (int s = 0; s < kNumStages; ++s)
        if (p.stage == kStages[s]) {
          end_wall[s] = std::chrono::duration<double>(Clock::now() - start).count();
          end_cpu[s] = SelfCpuSeconds() - cpu0;
        }
    };
    summary = RunFit(options);
  } catch (const ConfigError& e) {
    PrintError("bench", e.what());
    return kExitUsage;
  } catch (const DataError& e) {
    PrintError("bench", e.what());
    return kExitBadData;
  }
  nlohmann::json stages = nlohmann::json::array();
  double wall_before = 0.0, cpu_before = 0.0;
  for (int s = 0; s < kNumStages; ++s) {
    // A stage that never reported took no time (e.g. no texture stage).
    const double w = std::isnan(end_wall[s]) ? wall_before : end_wall[s];
    const double c = std::isnan(end_cpu[s]) ? cpu_before : end_cpu[s];
    stages.push_back(
        {{"stage", kStages[s]}, {"wall_s", w - wall_before}, {"cpu_s", c - cpu_before}});
    wall_before = w;
    cpu_before = c;
  }
  const nlohmann::json out = {
      {"stages", stages},
      {"wall_s", std::chrono::duration<double>(Clock::now() - start).count()},
      {"cpu_s", SelfCpuSeconds() - cpu0},
      {"points", summary.points},
      {"samples", summary.samples},
      {"fits", summary.fitting.fits},
      {"fits_failed", summary.fitting.fits_failed},
      {"reduced_order", summary.fitting.profiles_reduced_order}};
  WriteText(args.child_times, out.dump(1) + "\n");
  return kExitOk;
}

// ---------------------------------------------------------------------------------------------
// Scores.

struct Score {
  std::string best_variant;
  double mean_log_error = kNaN;
  double heldout = kNaN;
  int64_t scored = 0;
};

double MeanOf(const std::vector<double>& v) {
  double s = 0.0;
  for (double x : v) s += x;
  return v.empty() ? kNaN : s / v.size();
}

Score ScoreRun(const std::string& run_path, const std::string& sweep_dir) {
  Score score;
  const RunFile run = RunFile::OpenReadOnly(run_path);
  score.best_variant = BestVariant(run);
  const std::vector<VariantSummary> summary = run.ReadSummary();
  for (size_t v = 0; v < run.info().variants.size(); ++v)
    if (run.info().variants[v].name == score.best_variant)
      score.mean_log_error = MeanOf(summary[v].mean_log_error);
  HeldOutOptions options;
  options.noise_floor = run.info().noise_floor;
  options.saturation = run.info().saturation;
  const FittedField field = LoadFittedField(run, score.best_variant);
  const HeldOutSummary held = EvaluateHeldOut(field, sweep_dir, options);
  score.heldout = held.log_rms;
  score.scored = held.num_scored;
  return score;
}

// ---------------------------------------------------------------------------------------------
// Results.

struct BenchRow {
  const BenchSweep* sweep = nullptr;
  const BenchSetting* setting = nullptr;
  RunMeasure measure;
  Score score;
  bool pareto = false;
  bool pareto_any = false;
};

// The aggregate of one setting over the sweeps of one size group.
struct Aggregate {
  std::string group;
  const BenchSetting* setting = nullptr;
  double wall_s = 0.0;
  double cpu_s = 0.0;
  double peak_mib = 0.0;
  double heldout = 0.0;
  double mean_log_error = 0.0;
  int sweeps = 0;
  // On the front of the settings with the same variant set (the comparison a preset gets).
  bool pareto = false;
  // On the front of every setting of the group (best variant against best variant).
  bool pareto_any = false;
  // Settings of the group with the same variant set, this one included.
  int set_size = 0;
  // The settings of the same variant set that dominate this one (as fast or faster and as
  // accurate or more, better in one), fastest first, as indices into the group (which is
  // copied: pointers into it would dangle).
  std::vector<size_t> dominated_by;
};

// What one bench run resolves. Held-out errors closer than kHeldoutResolution are the same
// (the mean over 16 held-out Monte Carlo spots per field size; settings that differ only in
// tolerances differ by up to 0.0007 at 0.13); fit times closer than kTimeResolution (relative)
// are the same: two identical settings, preset_default and default_variants_n3_t2, took 0.403
// and 0.480 s (19 %) as the best of two runs each on the loaded machine (docs/performance.md).
constexpr double kHeldoutResolution = 5e-4;
constexpr double kTimeResolution = 0.2;

// b dominates a: no slower and no less accurate beyond the resolution, and better in one by
// more than it.
bool Dominates(const Aggregate& b, const Aggregate& a) {
  const bool no_slower = b.wall_s <= a.wall_s * (1.0 + kTimeResolution);
  const bool no_worse = b.heldout <= a.heldout + kHeldoutResolution;
  const bool faster = b.wall_s < a.wall_s * (1.0 - kTimeResolution);
  const bool better = b.heldout < a.heldout - kHeldoutResolution;
  return no_slower && no_worse && (faster || better);
}

// Marks the Pareto fronts of (wall_s, heldout), lower is better in both: per variant set
// (pareto, dominated_by) and over the whole group (pareto_any).
void MarkPareto(std::vector<Aggregate>* points) {
  std::vector<Aggregate>& all = *points;
  for (size_t i = 0; i < all.size(); ++i) {
    Aggregate& a = all[i];
    a.pareto = a.pareto_any = true;
    a.set_size = 0;
    a.dominated_by.clear();
    for (size_t j = 0; j < all.size(); ++j) {
      const Aggregate& b = all[j];
      const bool same_set = b.setting->variant_set == a.setting->variant_set;
      a.set_size += same_set;
      if (i == j || !Dominates(b, a)) continue;
      a.pareto_any = false;
      if (same_set) {
        a.pareto = false;
        a.dominated_by.push_back(j);
      }
    }
    std::sort(a.dominated_by.begin(), a.dominated_by.end(), [&](size_t x, size_t y) {
      return all[x].wall_s < all[y].wall_s;
    });
  }
}

std::string Fixed(double v, int digits) {
  if (!std::isfinite(v)) return "nan";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

std::string General(double v) {
  if (!std::isfinite(v)) return "nan";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.4g", v);
  return buf;
}

// The CSV columns of bench.csv (tests/bench_test.cc checks them).
const char* const kCsvHeader =
    "set,sweep,scene,size_px,frames,setting,kind,variants,max_terms,solver,tolerance,budget,"
    "threads,best_variant,wall_s,cpu_s,peak_mib,run_wall_s,run_cpu_s,detection_wall_s,detection_"
    "cpu_s,fitting_wall_s,"
    "fitting_cpu_s,texture_wall_s,texture_cpu_s,error_wall_s,error_cpu_s,points,samples,fits,"
    "fits_failed,reduced_order,mean_log_error,heldout_log_rms,heldout_scored";

std::string CsvRow(const std::string& set, const BenchRow& r) {
  std::ostringstream out;
  const BenchSetting& s = *r.setting;
  const RunMeasure& m = r.measure;
  out << set << "," << r.sweep->scene.name << "," << r.sweep->scene.generator << ","
      << r.sweep->scene.size_px << "," << r.sweep->frames << "," << s.name << "," << s.kind << ","
      << s.variants << "," << s.max_terms << "," << s.solver << "," << s.tolerance << ","
      << s.budget << "," << s.threads << "," << r.score.best_variant << "," << Fixed(m.wall_s, 4)
      << "," << Fixed(m.cpu_s, 4) << "," << Fixed(m.peak_mib, 1) << "," << Fixed(m.run_wall_s, 4)
      << "," << Fixed(m.run_cpu_s, 4);
  for (const StageTime& t : m.stages) out << "," << Fixed(t.wall_s, 4) << "," << Fixed(t.cpu_s, 4);
  out << "," << m.points << "," << m.samples << "," << m.fits << "," << m.fits_failed << ","
      << m.reduced_order << "," << Fixed(r.score.mean_log_error, 5) << ","
      << Fixed(r.score.heldout, 5) << "," << r.score.scored;
  return out.str();
}

// bench.png: held-out error against fit wall time (log axes) per setting of one size group:
// each preset's variant set in its own colour with its Pareto front joined by a line, the
// presets as large squares with their names, the front over every setting as a thin black line.
void WritePlot(const std::vector<Aggregate>& points,
               const std::string& title,
               const std::string& path) {
  // The legend (one line per preset variant set, one more) sits below the axis label.
  const int W = 900, H = 680, left = 80, right = 30, top = 50, bottom = 140;
  cv::Mat img(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  double tmin = 1e30, tmax = 0, emin = 1e30, emax = 0;
  for (const Aggregate& a : points) {
    if (!std::isfinite(a.wall_s) || !std::isfinite(a.heldout) || a.wall_s <= 0) continue;
    tmin = std::min(tmin, a.wall_s);
    tmax = std::max(tmax, a.wall_s);
    emin = std::min(emin, a.heldout);
    emax = std::max(emax, a.heldout);
  }
  if (tmax <= 0) return;
  // Both axes logarithmic: times and errors span decades (n = 1 is far off the rest).
  const double lt0 = std::log10(tmin) - 0.05, lt1 = std::log10(tmax) + 0.05;
  const double e0 = std::log10(emin) - 0.03, e1 = std::log10(emax) + 0.03;
  auto px = [&](double t, double e) {
    const double u = (std::log10(t) - lt0) / (lt1 - lt0);
    const double v = (std::log10(e) - e0) / (e1 - e0);
    return cv::Point(left + static_cast<int>(u * (W - left - right)),
                     H - bottom - static_cast<int>(v * (H - top - bottom)));
  };
  const cv::Scalar black(0, 0, 0), grey(170, 170, 170), red(40, 40, 220), blue(200, 90, 20);
  cv::rectangle(img, {left, top}, {W - right, H - bottom}, black, 1);
  for (int k = static_cast<int>(std::floor(lt0)); k <= static_cast<int>(std::ceil(lt1)); ++k)
    for (int m : {1, 2, 5}) {
      const double t = m * std::pow(10.0, k);
      if (std::log10(t) < lt0 || std::log10(t) > lt1) continue;
      const cv::Point p = px(t, e0);
      cv::line(img, {p.x, top}, {p.x, H - bottom}, cv::Scalar(235, 235, 235), 1);
      char label[32];
      std::snprintf(label, sizeof label, "%g", t);
      cv::putText(
          img, label, {p.x - 12, H - bottom + 20}, cv::FONT_HERSHEY_SIMPLEX, 0.45, black, 1);
    }
  for (int k = 0; k <= 5; ++k) {
    const double e = std::pow(10.0, e0 + k * (e1 - e0) / 5);
    const cv::Point p = px(std::pow(10.0, lt0), e);
    cv::line(img, {left, p.y}, {W - right, p.y}, cv::Scalar(235, 235, 235), 1);
    cv::putText(img, Fixed(e, 3), {8, p.y + 4}, cv::FONT_HERSHEY_SIMPLEX, 0.45, black, 1);
  }
  cv::putText(img,
              "fit wall time per sweep [s] (RunFit, log scale)",
              {W / 2 - 140, H - bottom + 45},
              cv::FONT_HERSHEY_SIMPLEX,
              0.55,
              black,
              1);
  cv::putText(
      img, "held-out log RMS (log)", {8, top - 12}, cv::FONT_HERSHEY_SIMPLEX, 0.55, black, 1);
  cv::putText(img, title, {left + 150, top - 15}, cv::FONT_HERSHEY_SIMPLEX, 0.55, black, 1);
  // The variant sets that hold a preset, each with its colour; every other setting is grey.
  const cv::Scalar palette[] = {red, cv::Scalar(40, 140, 40), cv::Scalar(170, 40, 170), blue};
  std::vector<std::string> sets;
  std::vector<std::string> set_presets;
  for (const Aggregate& a : points)
    if (a.setting->kind == "preset") {
      const auto it = std::find(sets.begin(), sets.end(), a.setting->variant_set);
      if (it == sets.end()) {
        sets.push_back(a.setting->variant_set);
        set_presets.push_back(a.setting->name);
      } else {
        set_presets[it - sets.begin()] += ", " + a.setting->name;
      }
    }
  auto set_index = [&](const Aggregate& a) {
    const auto it = std::find(sets.begin(), sets.end(), a.setting->variant_set);
    return it == sets.end() ? -1 : static_cast<int>(std::min<ptrdiff_t>(it - sets.begin(), 3));
  };
  auto by_time = [](const Aggregate* x, const Aggregate* y) { return x->wall_s < y->wall_s; };
  auto finite = [](const Aggregate& a) {
    return std::isfinite(a.heldout) && std::isfinite(a.wall_s) && a.wall_s > 0;
  };
  // The front over every setting (best variant against best variant): a thin black line.
  std::vector<const Aggregate*> any_front;
  for (const Aggregate& a : points)
    if (a.pareto_any && finite(a)) any_front.push_back(&a);
  std::sort(any_front.begin(), any_front.end(), by_time);
  for (size_t i = 1; i < any_front.size(); ++i)
    cv::line(img,
             px(any_front[i - 1]->wall_s, any_front[i - 1]->heldout),
             px(any_front[i]->wall_s, any_front[i]->heldout),
             black,
             1);
  // Each preset's variant set: its front as a line in the set's colour.
  for (size_t k = 0; k < sets.size(); ++k) {
    std::vector<const Aggregate*> front;
    for (const Aggregate& a : points)
      if (a.pareto && finite(a) && set_index(a) == static_cast<int>(k)) front.push_back(&a);
    std::sort(front.begin(), front.end(), by_time);
    for (size_t i = 1; i < front.size(); ++i)
      cv::line(img,
               px(front[i - 1]->wall_s, front[i - 1]->heldout),
               px(front[i]->wall_s, front[i]->heldout),
               palette[std::min<size_t>(k, 3)],
               2);
  }
  // Labels only where they do not pile onto the previous one.
  std::vector<cv::Point> labelled;
  auto free_at = [&](cv::Point q) {
    for (const cv::Point& o : labelled)
      if (std::abs(o.x - q.x) < 170 && std::abs(o.y - q.y) < 14) return false;
    return true;
  };
  auto label = [&](const std::string& text, cv::Point p, const cv::Scalar& colour, double scale) {
    // Presets (the larger text) try straight above their square first, then below and the sides.
    const std::vector<cv::Point> offsets =
        scale > 0.45
            ? std::vector<cv::Point>{{-60, -12}, {-60, 26}, {9, -8}, {-180, -8}}
            : std::vector<cv::Point>{{9, 14}, {9, -8}, {-180, 14}, {-180, -8}, {9, 28}, {9, -22}};
    for (const cv::Point& offset : offsets) {
      cv::Point q = p + offset;
      const int width = cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, scale, 1, nullptr).width;
      q.x = std::max(left + 2, std::min(q.x, W - right - width - 2));
      if (!free_at(q)) continue;
      labelled.push_back(q);
      cv::putText(img, text, q, cv::FONT_HERSHEY_SIMPLEX, scale, colour, 1);
      return;
    }
  };
  // Points: grey outside the presets' sets; in a set, small when dominated, large on its front.
  for (const Aggregate& a : points) {
    if (!finite(a) || a.setting->kind == "preset") continue;
    const int k = set_index(a);
    if (k < 0)
      cv::circle(img, px(a.wall_s, a.heldout), 3, grey, cv::FILLED);
    else
      cv::circle(img, px(a.wall_s, a.heldout), a.pareto ? 6 : 3, palette[k], cv::FILLED);
  }
  for (const Aggregate& a : points) {
    if (!finite(a) || a.setting->kind != "preset") continue;
    const cv::Point p = px(a.wall_s, a.heldout);
    const cv::Scalar colour = palette[std::max(0, set_index(a))];
    cv::rectangle(img, p - cv::Point(7, 7), p + cv::Point(7, 7), colour, cv::FILLED);
    cv::rectangle(img, p - cv::Point(7, 7), p + cv::Point(7, 7), black, 1);
    label(a.setting->name + (a.pareto ? "" : " (dominated)"), p, colour, 0.5);
  }
  for (const Aggregate& a : points)
    if (finite(a) && a.pareto && a.setting->kind != "preset" && set_index(a) >= 0)
      label(a.setting->name, px(a.wall_s, a.heldout), palette[set_index(a)], 0.4);
  int y = H - bottom + 70;
  for (size_t k = 0; k < sets.size(); ++k, y += 16)
    cv::putText(img,
                "front of the variants of " + set_presets[k] + " (" +
                    [&] {
                      const auto v = std::count(sets[k].begin(), sets[k].end(), ' ') + 1;
                      return std::to_string(v) + (v == 1 ? " variant)" : " variants)");
                    }(),
                {left + 10, y},
                cv::FONT_HERSHEY_SIMPLEX,
                0.45,
                palette[std::min<size_t>(k, 3)],
                1);
  cv::putText(img,
              "squares: configs/fit presets   black line: front over every setting (best "
              "variant)   grey: other variants",
              {left + 10, y},
              cv::FONT_HERSHEY_SIMPLEX,
              0.4,
              black,
              1);
  if (!cv::imwrite(path, img)) throw DataError(path + ": cannot be written");
}

// ---------------------------------------------------------------------------------------------
// Scaling and the baseline.

struct ScalingRow {
  std::string curve;
  std::string sweep;
  int size_px = 0;
  int frames = 0;
  double wall_s = kNaN;
  double cpu_s = kNaN;
  double peak_mib = kNaN;
  // Curve-specific rate: scattering events per second (synth), ms per diffuse render.
  double rate = kNaN;
  std::string note;
};

// Scattering events per second of one spot of the scene (one thread, RenderSpot with stats).
ScalingRow SynthRate(const BenchScene& scene) {
  const SceneOptions options = ParseScene(YamlMap::FromString(scene.text, scene.name));
  const Volume volume = Volume::Build(options.volume);
  TransportOptions transport = options.transport;
  transport.threads = 1;
  SpotGeometry geometry;
  geometry.width = scene.size_px;
  geometry.height = scene.size_px;
  geometry.x_px = 0.5 * scene.size_px;
  geometry.y_px = 0.5 * scene.size_px;
  geometry.pixel_pitch_mm = options.sweep.pixel_pitch_mm;
  TransportStats stats;
  const double cpu0 = SelfCpuSeconds();
  RenderSpot(volume, options.laser, transport, geometry, 7, &stats);
  ScalingRow row;
  row.curve = "synth_events";
  row.sweep = scene.name;
  row.size_px = scene.size_px;
  row.frames = 1;
  row.wall_s = stats.seconds;
  row.cpu_s = SelfCpuSeconds() - cpu0;
  row.rate = stats.seconds > 0 ? stats.scattering_events / stats.seconds : kNaN;
  row.note = std::to_string(stats.scattering_events) + " events, " + std::to_string(stats.paths) +
             " paths, 1 thread";
  return row;
}

// Diffuse render (`lucent render --diffuse`, nodes/render.h) time of a fitted run's field.
ScalingRow RenderRate(const BenchSweep& sweep, const std::string& run_path) {
  ScalingRow row;
  row.curve = "render_vs_size";
  row.sweep = sweep.scene.name;
  row.size_px = sweep.scene.size_px;
  const RunFile run = RunFile::OpenReadOnly(run_path);
  const FittedField field = LoadFittedField(run, "");
  RenderOptions options;
  options.threads = 1;
  RenderStats stats;
  const auto start = Clock::now();
  const double cpu0 = SelfCpuSeconds();
  constexpr int kRepeats = 5;
  for (int repeat = 0; repeat < kRepeats; ++repeat) RenderDiffuse(field, options, &stats);
  row.wall_s = std::chrono::duration<double>(Clock::now() - start).count();
  row.cpu_s = SelfCpuSeconds() - cpu0;
  row.frames = kRepeats;
  row.rate = 1e3 * row.wall_s / kRepeats;
  row.note = "ms per diffuse render (" + field.variant.name + ", 1 thread, cut-off " +
             std::to_string(options.relative_cutoff) + ")";
  return row;
}

struct ScipyRow {
  std::string sweep;
  std::string run;
  bool ok = false;
  std::string why;
  int64_t points = 0;
  double scipy_wall_s = kNaN;
  double scipy_fit_s = kNaN;
  double scipy_log_rms = kNaN;
  double lucent_log_rms = kNaN;
  double lucent_fit_s = kNaN;
};

ScipyRow RunScipy(const BenchArgs& args,
                  const BenchSweep& sweep,
                  const std::string& run_path,
                  double lucent_fit_s) {
  ScipyRow row;
  row.sweep = sweep.scene.name;
  row.run = run_path;
  row.lucent_fit_s = lucent_fit_s;
  const std::string json = run_path + ".scipy.json";
  std::error_code ec;
  fs::remove(json, ec);
  double cpu = 0, peak = 0;
  const int status =
      Spawn({args.python, args.scipy_script, run_path, "--variant", "iso_channel", "--out", json},
            "",
            &row.scipy_wall_s,
            &cpu,
            &peak);
  if (status != 0) {
    row.why = "scipy_fit.py exit status " + std::to_string(status);
    return row;
  }
  const nlohmann::json j = nlohmann::json::parse(ReadText(json));
  row.points = j["points"].get<int64_t>();
  row.scipy_fit_s = j["fit_seconds"].get<double>();
  row.scipy_log_rms = j["scipy_log_rms"].get<double>();
  row.lucent_log_rms = j["lucent_log_rms"].get<double>();
  row.ok = true;
  return row;
}

// ---------------------------------------------------------------------------------------------

struct SetPlan {
  std::vector<std::string> generators;
  // Grid sizes: the first gets the full grid, the others the reduced one.
  std::vector<int> sizes;
  // Field sizes of the scaling curve (veins, or the first generator).
  std::vector<int> scaling_sizes;
  std::vector<int> repeats;
  // Runs of each setting in a preset's variant set (the best wall time counts): the verdict
  // on a preset should not be the machine's noise.
  int front_repeats = 1;
  int paths = 20000;
  int heldout = 4;
};

SetPlan PlanOf(const std::string& set) {
  SetPlan p;
  if (set == "smoke") {
    p.generators = {"homogeneous"};
    p.sizes = {5};
    p.scaling_sizes = {5};
    p.repeats = {1, 2};
    p.paths = 1000;
    p.heldout = 2;
  } else {
    p.generators = {"homogeneous", "veins", "layered", "inclusions"};
    p.sizes = {8, 12};
    p.scaling_sizes = {8, 12, 16};
    p.repeats = {1, 2, 4};
    p.paths = 15000;
    p.heldout = 4;
    p.front_repeats = 2;
  }
  return p;
}

int RunBenchSet(const BenchArgs& args) {
  const auto start = Clock::now();
  const SetPlan plan = PlanOf(args.set);
  const fs::path out(args.out_dir);
  fs::create_directories(out / "sweeps");
  fs::create_directories(out / "runs");
  fs::create_directories(out / "configs");

  // Settings: the grid(s) and the presets, probed against the fit config.
  std::vector<BenchSetting> full = Grid(args.set, true);
  std::vector<BenchSetting> reduced = Grid(args.set, false);
  std::vector<BenchSetting> presets = Presets(args.presets_dir);
  Probe(&presets);
  const std::vector<BenchSetting> full_sets = VariantSetGrid(args.set, true, presets);
  const std::vector<BenchSetting> reduced_sets = VariantSetGrid(args.set, false, presets);
  full.insert(full.end(), full_sets.begin(), full_sets.end());
  reduced.insert(reduced.end(), reduced_sets.begin(), reduced_sets.end());
  full.insert(full.end(), presets.begin(), presets.end());
  reduced.insert(reduced.end(), presets.begin(), presets.end());
  Probe(&full);
  Probe(&reduced);
  std::set<std::string> skipped_reported;
  for (const BenchSetting& s : full)
    if (!s.skipped.empty() && skipped_reported.insert(s.name).second)
      std::fprintf(stderr, "bench: setting %s skipped: %s\n", s.name.c_str(), s.skipped.c_str());

  auto config_path = [&](const BenchSetting& s) {
    const std::string path = (out / "configs" / (s.name + ".yaml")).string();
    WriteText(path, s.yaml);
    return path;
  };

  // Sweeps and the grid.
  std::vector<BenchSweep> sweeps;
  for (size_t z = 0; z < plan.sizes.size(); ++z)
    for (const std::string& g : plan.generators)
      sweeps.push_back(EnsureSweep(MakeScene(g, plan.sizes[z], plan.paths, plan.heldout),
                                   (out / "sweeps").string(),
                                   args.threads));
  std::set<std::string> preset_sets;
  for (const BenchSetting& p : presets)
    if (p.skipped.empty()) preset_sets.insert(p.variant_set);
  std::vector<BenchRow> rows;
  rows.reserve(sweeps.size() * (full.size() + reduced.size()));
  std::vector<ScipyRow> scipy;
  for (const BenchSweep& sweep : sweeps) {
    const bool is_full = sweep.scene.size_px == plan.sizes.front();
    const std::vector<BenchSetting>& settings = is_full ? full : reduced;
    for (const BenchSetting& s : settings) {
      if (!s.skipped.empty()) continue;
      BenchRow row;
      row.sweep = &sweep;
      row.setting = &s;
      const std::string run_path =
          (out / "runs" / (sweep.scene.name + "__" + s.name + ".h5")).string();
      row.measure = MeasureFit(sweep.dir, config_path(s), run_path);
      const int repeats = preset_sets.count(s.variant_set) ? plan.front_repeats : 1;
      for (int k = 1; k < repeats && row.measure.ok; ++k) {
        const RunMeasure again = MeasureFit(sweep.dir, config_path(s), run_path);
        if (again.ok && again.run_wall_s < row.measure.run_wall_s) row.measure = again;
      }
      if (!row.measure.ok) {
        std::fprintf(stderr,
                     "bench: %s on %s failed: %s\n",
                     s.name.c_str(),
                     sweep.scene.name.c_str(),
                     row.measure.why.c_str());
        continue;
      }
      row.score = ScoreRun(run_path, sweep.dir);
      std::fprintf(
          stderr,
          "bench: %-12s %-32s %7.2f s wall %7.2f s CPU %6.0f MiB  logE %.4f  held-out %.4f\n",
          sweep.scene.name.c_str(),
          s.name.c_str(),
          row.measure.wall_s,
          row.measure.cpu_s,
          row.measure.peak_mib,
          row.score.mean_log_error,
          row.score.heldout);
      rows.push_back(row);
      // The baseline runs on the samples of the one-thread iso_channel n = 3 run.
      if (!args.scipy_script.empty() && args.set != "smoke" && s.name == "iso_channel_n3_t1")
        scipy.push_back(RunScipy(args, sweep, run_path, row.measure.stages[1].wall_s));
    }
  }

  // Aggregates per size group and their fronts.
  std::vector<std::vector<Aggregate>> groups;
  for (int size : plan.sizes) {
    std::vector<Aggregate> group;
    std::map<std::string, size_t> index;
    for (const BenchRow& r : rows) {
      if (r.sweep->scene.size_px != size) continue;
      auto it = index.find(r.setting->name);
      if (it == index.end()) {
        it = index.emplace(r.setting->name, group.size()).first;
        Aggregate a;
        a.group = std::to_string(size) + "x" + std::to_string(size);
        a.setting = r.setting;
        group.push_back(a);
      }
      Aggregate& a = group[it->second];
      a.wall_s += r.measure.run_wall_s;
      a.cpu_s += r.measure.run_cpu_s;
      a.peak_mib = std::max(a.peak_mib, r.measure.peak_mib);
      a.heldout += r.score.heldout;
      a.mean_log_error += r.score.mean_log_error;
      ++a.sweeps;
    }
    for (Aggregate& a : group) {
      a.wall_s /= a.sweeps;
      a.cpu_s /= a.sweeps;
      a.heldout /= a.sweeps;
      a.mean_log_error /= a.sweeps;
    }
    MarkPareto(&group);
    for (BenchRow& r : rows)
      if (r.sweep->scene.size_px == size)
        for (const Aggregate& a : group)
          if (a.setting->name == r.setting->name) {
            r.pareto = a.pareto;
            r.pareto_any = a.pareto_any;
          }
    groups.push_back(group);
  }

  // Scaling curves.
  std::vector<ScalingRow> scaling;
  const std::string scaling_generator =
      std::find(plan.generators.begin(), plan.generators.end(), "veins") != plan.generators.end()
          ? "veins"
          : plan.generators.front();
  BenchSetting scaling_setting;
  for (const BenchSetting& s : presets)
    if (s.name == "preset_default") scaling_setting = s;
  if (scaling_setting.name.empty()) scaling_setting = full.front();
  const std::string scaling_config = config_path(scaling_setting);
  for (int size : plan.scaling_sizes) {
    const BenchSweep sweep =
        EnsureSweep(MakeScene(scaling_generator, size, plan.paths, plan.heldout),
                    (out / "sweeps").string(),
                    args.threads);
    const std::string run_path = (out / "runs" / (sweep.scene.name + "__scaling.h5")).string();
    const RunMeasure m = MeasureFit(sweep.dir, scaling_config, run_path);
    ScalingRow row;
    row.curve = "fit_vs_size";
    row.sweep = sweep.scene.name;
    row.size_px = size;
    row.frames = sweep.frames;
    row.wall_s = m.run_wall_s;
    row.cpu_s = m.run_cpu_s;
    row.peak_mib = m.peak_mib;
    row.rate = m.ok ? m.samples / std::max(1e-9, m.stages[1].wall_s) : kNaN;
    row.note =
        m.ok ? scaling_setting.name + "; rate = samples per second of the fitting stage" : m.why;
    scaling.push_back(row);
    if (m.ok) scaling.push_back(RenderRate(sweep, run_path));
    if (size == plan.scaling_sizes.front()) {
      for (int repeats : plan.repeats) {
        const std::string dir =
            repeats == 1 ? sweep.dir : RepeatedSweep(sweep, repeats, (out / "sweeps").string());
        const std::string rp =
            (out / "runs" / (sweep.scene.name + "__x" + std::to_string(repeats) + ".h5")).string();
        const RunMeasure r = MeasureFit(dir, scaling_config, rp);
        ScalingRow fr;
        fr.curve = "fit_vs_frames";
        fr.sweep = sweep.scene.name + "_x" + std::to_string(repeats);
        fr.size_px = size;
        fr.frames = sweep.frames * repeats;
        fr.wall_s = r.run_wall_s;
        fr.cpu_s = r.run_cpu_s;
        fr.peak_mib = r.peak_mib;
        fr.rate = r.ok ? fr.frames / std::max(1e-9, r.stages[0].wall_s) : kNaN;
        fr.note = r.ok ? "rate = frames per second of the detection stage" : r.why;
        scaling.push_back(fr);
        if (repeats != 1) fs::remove_all(dir);
      }
    }
  }
  for (const std::string& g : plan.generators)
    scaling.push_back(SynthRate(MakeScene(g, plan.sizes.front(), plan.paths, plan.heldout)));

  // bench.csv, scaling.csv, scipy.csv.
  {
    std::string csv = std::string(kCsvHeader) + ",pareto,pareto_any\n";
    for (const BenchRow& r : rows)
      csv += CsvRow(args.set, r) + "," + (r.pareto ? "1" : "0") + "," + (r.pareto_any ? "1" : "0") +
             "\n";
    WriteText((out / "bench.csv").string(), csv);
    std::string sc = "curve,sweep,size_px,frames,wall_s,cpu_s,peak_mib,rate,note\n";
    for (const ScalingRow& s : scaling)
      sc += s.curve + "," + s.sweep + "," + std::to_string(s.size_px) + "," +
            std::to_string(s.frames) + "," + Fixed(s.wall_s, 4) + "," + Fixed(s.cpu_s, 4) + "," +
            Fixed(s.peak_mib, 1) + "," + General(s.rate) + ",\"" + s.note + "\"\n";
    WriteText((out / "scaling.csv").string(), sc);
    std::string py =
        "sweep,points,scipy_wall_s,scipy_fit_s,lucent_fit_s,speedup,scipy_log_rms,lucent_log_rms,"
        "error_ratio,note\n";
    for (const ScipyRow& s : scipy)
      py += s.sweep + "," + std::to_string(s.points) + "," + Fixed(s.scipy_wall_s, 3) + "," +
            Fixed(s.scipy_fit_s, 3) + "," + Fixed(s.lucent_fit_s, 3) + "," +
            Fixed(s.scipy_fit_s / s.lucent_fit_s, 2) + "," + Fixed(s.scipy_log_rms, 5) + "," +
            Fixed(s.lucent_log_rms, 5) + "," + Fixed(s.lucent_log_rms / s.scipy_log_rms, 3) +
            ",\"" + s.why + "\"\n";
    WriteText((out / "scipy.csv").string(), py);
  }

  // bench.md.
  std::ostringstream md;
  md << "# lucent bench --set " << args.set << "\n\n";
  md << "Sweeps: ";
  for (const BenchSweep& s : sweeps) md << s.scene.name << " (" << s.frames << " frames) ";
  md << "\n\nPer setting, averaged over the sweeps of one field size: wall and CPU time of the "
        "fit (RunFit in a child process, its start-up left out), the child's peak RSS (wait4), "
        "mean logE of the best variant (SPEC.md "
        "§4, the run's summary) and its held-out log RMS against the noise-free truth. "
        "Settings are grouped by variant set (the models a run delivers): `front` marks the "
        "Pareto front of (wall time, held-out error) among the settings of the same variant "
        "set, which is where a preset is judged; `any` the front over every setting, best "
        "variant against best variant (a single-variant setting reaches the best variant's "
        "error in a fraction of a multi-variant run's time). A setting dominates another when "
        "it is no slower and no less accurate and better in one, each beyond what a run "
        "resolves (held-out "
     << kHeldoutResolution << ", time " << 100 * kTimeResolution
     << " %); the settings of a preset's variant set take the best wall time of "
     << plan.front_repeats << " runs.\n\n";
  for (const std::vector<Aggregate>& group : groups) {
    if (group.empty()) continue;
    md << "## " << group.front().group << " px\n\n";
    md << "| setting | variants | n | solver | wall s | CPU s | peak MiB | logE | held-out | front "
          "| any |\n";
    md << "|---|---|---|---|---:|---:|---:|---:|---:|---|---|\n";
    std::vector<const Aggregate*> sorted;
    for (const Aggregate& a : group) sorted.push_back(&a);
    std::sort(sorted.begin(), sorted.end(), [](const Aggregate* a, const Aggregate* b) {
      const size_t na = std::count(a->setting->variant_set.begin(), a->setting->variant_set.end(), ' ');
      const size_t nb = std::count(b->setting->variant_set.begin(), b->setting->variant_set.end(), ' ');
      if (na != nb) return na < nb;
      if (a->setting->variant_set != b->setting->variant_set)
        return a->setting->variant_set < b->setting->variant_set;
      return a->wall_s < b->wall_s;
    });
    for (const Aggregate* a : sorted)
      md << "| " << a->setting->name << " | " << a->setting->variants << " | "
         << a->setting->max_terms << " | " << a->setting->solver << " | " << Fixed(a->wall_s, 3)
         << " | " << Fixed(a->cpu_s, 3) << " | " << Fixed(a->peak_mib, 0) << " | "
         << Fixed(a->mean_log_error, 4) << " | " << Fixed(a->heldout, 4) << " | "
         << (a->pareto ? "**front**" : "") << " | " << (a->pareto_any ? "any" : "") << " |\n";
    md << "\n";
    for (const Aggregate& a : group)
      if (a.setting->kind == "preset") {
        md << "- " << a.setting->name << " (" << Fixed(a.wall_s, 3) << " s, "
           << Fixed(a.heldout, 4) << "): "
           << (a.pareto ? "on the front" : "NOT on the front") << " of its variant set ("
           << a.set_size << " settings)";
        if (!a.pareto) {
          md << ", dominated by";
          for (size_t k = 0; k < a.dominated_by.size() && k < 6; ++k) {
            const Aggregate& b = group[a.dominated_by[k]];
            md << (k ? ", " : " ") << b.setting->name << " (" << Fixed(b.wall_s, 3) << " s, "
               << Fixed(b.heldout, 4) << ")";
          }
          if (a.dominated_by.size() > 6) md << " (+" << a.dominated_by.size() - 6 << " more)";
        }
        md << "\n";
      }
    md << "\n";
  }
  bool any_skipped = false;
  for (const BenchSetting& s : full)
    if (!s.skipped.empty()) {
      if (!any_skipped) md << "Skipped settings (the fit config does not know a key yet):\n\n";
      any_skipped = true;
      md << "- " << s.name << ": " << s.skipped << "\n";
    }
  if (any_skipped) md << "\n";
  md << "## Scaling\n\n| curve | sweep | size px | frames | wall s | CPU s | peak MiB | rate | "
        "note |\n"
        "|---|---|---:|---:|---:|---:|---:|---:|---|\n";
  for (const ScalingRow& s : scaling)
    md << "| " << s.curve << " | " << s.sweep << " | " << s.size_px << " | " << s.frames << " | "
       << Fixed(s.wall_s, 3) << " | " << Fixed(s.cpu_s, 3) << " | " << Fixed(s.peak_mib, 0) << " | "
       << General(s.rate) << " | " << s.note << " |\n";
  if (!scipy.empty()) {
    md << "\n## scipy baseline (scripts/scipy_fit.py, least_squares, Eq. 4, n = 3, iso per "
          "channel)\n\n"
          "| sweep | points | scipy fit s | Lucent fitting stage s (1 thread) | speed-up | scipy "
          "log RMS | Lucent log RMS | error ratio |\n|---|---:|---:|---:|---:|---:|---:|---:|\n";
    for (const ScipyRow& s : scipy)
      md << "| " << s.sweep << " | " << s.points << " | " << Fixed(s.scipy_fit_s, 3) << " | "
         << Fixed(s.lucent_fit_s, 3) << " | " << Fixed(s.scipy_fit_s / s.lucent_fit_s, 1) << "x | "
         << Fixed(s.scipy_log_rms, 4) << " | " << Fixed(s.lucent_log_rms, 4) << " | "
         << Fixed(s.lucent_log_rms / s.scipy_log_rms, 3) << (s.ok ? "" : " (" + s.why + ")")
         << " |\n";
  }
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  md << "\nTotal bench time " << Fixed(seconds, 1) << " s.\n";
  WriteText((out / "bench.md").string(), md.str());
  // bench.png: the group with the full grid; bench_SIZE.png for the others.
  for (size_t g = 0; g < groups.size(); ++g)
    if (!groups[g].empty())
      WritePlot(
          groups[g],
          "lucent bench --set " + args.set + ", " + groups[g].front().group + " px sweeps",
          (out / (g == 0 ? std::string("bench.png") : "bench_" + groups[g].front().group + ".png"))
              .string());
  std::printf("%s", md.str().c_str());
  std::fflush(stdout);
  std::fprintf(
      stderr, "bench: %zu runs in %.1f s -> %s\n", rows.size(), seconds, args.out_dir.c_str());
  return kExitOk;
}

}  // namespace

int RunBench(const BenchArgs& args) {
  if (!args.child_sweep.empty()) return RunChild(args);
  try {
    return RunBenchSet(args);
  } catch (const ConfigError& e) {
    PrintError("bench", e.what());
    return kExitUsage;
  } catch (const DataError& e) {
    PrintError("bench", e.what());
    return kExitBadData;
  } catch (const std::exception& e) {
    PrintError("bench", e.what());
    return kExitBadData;
  }
}

}  // namespace lucent
