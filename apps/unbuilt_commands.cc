// The sub-commands whose work is not built yet. Each parses and checks its options exactly as
// SPEC.md §3 gives them, so that `lucent CMD --help` already documents the contract, and then
// says which issue builds it. When an issue builds a command, its Args move to CMD_command.h,
// its registration to CMD_cli.cc and its work to CMD_command.cc (as for demo).
#include "apps/commands.h"

#include <CLI/CLI.hpp>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <memory>
#include <string>
#include <utility>

namespace lucent {
namespace {

// Says on stderr that `name` is not built yet and which issue builds it; a usage error.
int NotBuiltYet(const std::string& name, int issue) {
  PrintError(name, "not built yet (issue " + std::to_string(issue) + ")");
  return kExitUsage;
}

// Returns false and explains in `why` when a required path option was given as "".
bool CheckNotEmpty(const std::string& value, const std::string& option, std::string* why) {
  if (value.empty()) {
    *why = option + ": must not be empty";
    return false;
  }
  return true;
}

// Parses a spot position "X,Y" in pixel units into finite numbers.
bool ParseSpotPx(const std::string& text, double* x_px, double* y_px) {
  const std::string::size_type comma = text.find(',');
  if (comma == std::string::npos) return false;
  const std::string parts[2] = {text.substr(0, comma), text.substr(comma + 1)};
  double values[2];
  for (int i = 0; i < 2; ++i) {
    const char* begin = parts[i].c_str();
    char* end = nullptr;
    errno = 0;
    values[i] = std::strtod(begin, &end);
    if (parts[i].empty() || end == begin || *end != '\0' || errno != 0 ||
        !std::isfinite(values[i])) {
      return false;
    }
  }
  *x_px = values[0];
  *y_px = values[1];
  return true;
}

// Options of `lucent synth`.
struct SynthArgs {
  // Scene file; empty uses the built-in default scene.
  std::string scene_path;
  // Sweep directory to write.
  std::string out_dir;
  // Seed of the volume, the sweep and the camera noise.
  int seed = 1;

  // Explains in `why` and returns false when an option cannot work.
  bool Check(std::string* why) const { return CheckNotEmpty(out_dir, "--out", why); }
};

// Options of `lucent fit`.
struct FitArgs {
  // Sweep directory holding sweep.yaml.
  std::string sweep_dir;
  // Run file (HDF5) to write.
  std::string run_path;
  // Fit preset; empty uses the built-in defaults.
  std::string config_path;
  // Continue an interrupted run from what the run file already holds.
  bool resume = false;

  // Explains in `why` and returns false when an option cannot work.
  bool Check(std::string* why) const {
    return CheckNotEmpty(sweep_dir, "SWEEP", why) && CheckNotEmpty(run_path, "--out", why);
  }
};

// Options of `lucent render`.
struct RenderArgs {
  // Run file written by `lucent fit`.
  std::string run_path;
  // One laser spot "X,Y" in pixels.
  std::string spot_px;
  // CSV of spots (`id,x_px,y_px`) to render into a directory.
  std::string spots_path;
  // Predict uniform illumination instead of a spot.
  bool diffuse = false;
  // Incident irradiance image to predict the response to.
  std::string pattern_path;
  // Output image, or directory with --spots.
  std::string out_path;
  // Model variant; empty picks the one with the lowest error.
  std::string variant;

  // Explains in `why` and returns false when an option cannot work.
  bool Check(std::string* why) const {
    if (!CheckNotEmpty(run_path, "RUN.h5", why) || !CheckNotEmpty(out_path, "--out", why)) {
      return false;
    }
    const int lights = !spot_px.empty() + !spots_path.empty() + diffuse + !pattern_path.empty();
    if (lights != 1) {
      *why = "give exactly one of --spot, --spots, --diffuse, --pattern";
      return false;
    }
    double x_px = 0.0;
    double y_px = 0.0;
    if (!spot_px.empty() && !ParseSpotPx(spot_px, &x_px, &y_px)) {
      *why = "--spot: expected X,Y in pixels (e.g. 120.5,64), got '" + spot_px + "'";
      return false;
    }
    return true;
  }
};

// Options of `lucent report`.
struct ReportArgs {
  // Run file written by `lucent fit`.
  std::string run_path;
  // Directory that receives the HTML page and the JSON figures.
  std::string out_dir;

  // Explains in `why` and returns false when an option cannot work.
  bool Check(std::string* why) const {
    return CheckNotEmpty(run_path, "RUN.h5", why) && CheckNotEmpty(out_dir, "--out", why);
  }
};

// Options of `lucent export`.
struct ExportArgs {
  // Run file written by `lucent fit`.
  std::string run_path;
  // What to export: spots (CSV), params or texture (EXR maps).
  std::string what;
  // File to write.
  std::string out_path;

  // Explains in `why` and returns false when an option cannot work.
  bool Check(std::string* why) const {
    return CheckNotEmpty(run_path, "RUN.h5", why) && CheckNotEmpty(out_path, "--out", why);
  }
};

// Options of `lucent bench`.
struct BenchArgs {
  // Directory for the benchmark's results; empty prints them only.
  std::string out_dir;
  // Worker threads; 0 uses every core.
  int threads = 0;

  // Explains in `why` and returns false when an option cannot work.
  bool Check(std::string* why) const {
    if (threads < 0) {
      *why = "--threads: must be 0 (every core) or more, got " + std::to_string(threads);
      return false;
    }
    return true;
  }
};

// The run of a command that is not built yet: checks the options, then names the issue.
template <typename Args>
std::function<int()> NotBuiltRun(const std::string& name, std::shared_ptr<Args> args, int issue) {
  return CheckThenRun<Args>(
      name, std::move(args), [name, issue](const Args&) { return NotBuiltYet(name, issue); });
}

}  // namespace

Command RegisterSynth(CLI::App* app) {
  auto args = std::make_shared<SynthArgs>();
  CLI::App* sub = app->add_subcommand(
      "synth", "Simulate a laser sweep through a heterogeneous volume [not built yet]");
  sub->add_option("SCENE.yaml", args->scene_path, "Scene file; without one the built-in default")
      ->type_name("FILE");
  sub->add_option("--out", args->out_dir, "Sweep directory to write")->type_name("DIR")->required();
  sub->add_option("--seed", args->seed, "Seed of the volume, the sweep and the camera noise")
      ->type_name("N")
      ->capture_default_str();
  return {sub, "lucent synth [SCENE.yaml] --out DIR [--seed N]", NotBuiltRun("synth", args, 3)};
}

Command RegisterFit(CLI::App* app) {
  auto args = std::make_shared<FitArgs>();
  CLI::App* sub = app->add_subcommand(
      "fit", "Fit the models to a sweep, write an HDF5 run file [not built yet]");
  sub->add_option("SWEEP", args->sweep_dir, "Sweep directory holding sweep.yaml")
      ->type_name("DIR")
      ->required();
  sub->add_option("--out", args->run_path, "Run file (HDF5) to write")
      ->type_name("RUN.h5")
      ->required();
  sub->add_option("--config", args->config_path, "Fit preset; without one the built-in defaults")
      ->type_name("FIT.yaml");
  sub->add_flag(
      "--resume", args->resume, "Continue an interrupted run from what the run file holds");
  return {sub,
          "lucent fit SWEEP --out RUN.h5 [--config FIT.yaml] [--resume]",
          NotBuiltRun("fit", args, 4)};
}

Command RegisterRender(CLI::App* app) {
  auto args = std::make_shared<RenderArgs>();
  CLI::App* sub = app->add_subcommand(
      "render", "Predict the frame for a laser spot or other light [not built yet]");
  sub->add_option("RUN.h5", args->run_path, "Run file written by `lucent fit`")
      ->type_name("FILE")
      ->required();
  sub->add_option("--spot",
                  args->spot_px,
                  "Laser spot at sub-pixel X,Y; --out is one EXR image like a frame")
      ->type_name("X,Y");
  sub->add_option("--spots",
                  args->spots_path,
                  "CSV id,x_px,y_px (as truth/heldout.csv); --out is a dir of NNNN.exr")
      ->type_name("LIST.csv");
  sub->add_flag("--diffuse", args->diffuse, "Predict uniform illumination instead of a spot");
  sub->add_option(
         "--pattern", args->pattern_path, "Predict the response to an incident irradiance image")
      ->type_name("IRR.exr");
  sub->add_option("--out", args->out_path, "Image to write, or directory with --spots")
      ->type_name("IMG.exr|DIR")
      ->required();
  sub->add_option(
         "--variant", args->variant, "Model variant; default: the one with the lowest error")
      ->type_name("NAME");
  sub->footer("Give exactly one of --spot, --spots, --diffuse, --pattern.");
  return {sub,
          "lucent render RUN.h5 (--spot X,Y | --spots LIST.csv | --diffuse | --pattern IRR.exr)\n"
          "                --out IMG.exr|DIR [--variant NAME]",
          NotBuiltRun("render", args, 5)};
}

Command RegisterReport(CLI::App* app) {
  auto args = std::make_shared<ReportArgs>();
  CLI::App* sub =
      app->add_subcommand("report", "Write an HTML + JSON report of a run file [not built yet]");
  sub->add_option("RUN.h5", args->run_path, "Run file written by `lucent fit`")
      ->type_name("FILE")
      ->required();
  sub->add_option("--out", args->out_dir, "Directory that receives the page and the figures")
      ->type_name("DIR")
      ->required();
  return {sub, "lucent report RUN.h5 --out DIR", NotBuiltRun("report", args, 5)};
}

Command RegisterExport(CLI::App* app) {
  auto args = std::make_shared<ExportArgs>();
  CLI::App* sub = app->add_subcommand(
      "export", "Write what a run file holds as CSV and EXR files [not built yet]");
  sub->add_option("RUN.h5", args->run_path, "Run file written by `lucent fit`")
      ->type_name("FILE")
      ->required();
  sub->add_option(
         "WHAT", args->what, "spots (CSV frame,x_px,y_px,status), params or texture (EXR maps)")
      ->required()
      ->check(CLI::IsMember({"spots", "params", "texture"}));
  sub->add_option("--out", args->out_path, "File to write (SPOTS.csv, or an .exr for the maps)")
      ->type_name("PATH")
      ->required();
  return {
      sub, "lucent export RUN.h5 spots|params|texture --out PATH", NotBuiltRun("export", args, 4)};
}

Command RegisterBench(CLI::App* app) {
  auto args = std::make_shared<BenchArgs>();
  CLI::App* sub =
      app->add_subcommand("bench", "Run the accuracy and run-time benchmark [not built yet]");
  sub->add_option("--out", args->out_dir, "Directory for the results")->type_name("DIR");
  sub->add_option("--threads", args->threads, "Worker threads; 0 uses every core")
      ->type_name("N")
      ->capture_default_str();
  return {sub, "lucent bench [--out DIR] [--threads N]", NotBuiltRun("bench", args, 6)};
}

}  // namespace lucent
