// `lucent demo`: synth -> fit -> held-out error, through the same code as the commands.

#include "apps/demo_command.h"

#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "apps/commands.h"
#include "apps/fit_command.h"
#include "apps/synth_command.h"
#include "nodes/predict.h"
#include "storage/errors.h"
#include "storage/run_file.h"

namespace lucent {

int RunDemo(const DemoArgs& args) {
  const auto start = std::chrono::steady_clock::now();
  std::error_code ec;
  std::filesystem::create_directories(args.out_dir, ec);
  if (ec) {
    PrintError("demo", args.out_dir + ": cannot create directory: " + ec.message());
    return kExitBadData;
  }
  const std::string sweep = (std::filesystem::path(args.out_dir) / "sweep").string();
  const std::string run_path = (std::filesystem::path(args.out_dir) / "run.h5").string();

  SynthArgs synth;
  synth.scene_path = args.scene_path;
  synth.out_dir = sweep;
  synth.seed = args.seed;
  synth.threads = args.threads;
  synth.force = true;
  if (const int status = RunSynthCommand(synth); status != kExitOk) return status;

  FitArgs fit;
  fit.sweep_dir = sweep;
  fit.run_path = run_path;
  fit.threads = args.threads;
  if (const int status = RunFitCommand(fit); status != kExitOk) return status;

  nlohmann::json variants = nlohmann::json::array();
  try {
    const RunFile run = RunFile::OpenReadOnly(run_path);
    const RunInfo& info = run.info();
    const std::vector<VariantSummary> summary = run.ReadSummary();
    HeldOutOptions options;
    options.noise_floor = info.noise_floor;
    options.saturation = info.saturation;
    std::printf("Held-out error (SPEC.md section 4): each variant predicts the sweep's held-out "
                "spots, scored against their noise-free truth\n\n");
    std::printf("| %-14s | %9s |", "variant", "held-out");
    for (const std::string& c : info.channels) std::printf(" %8s |", c.c_str());
    std::printf(" %7s |\n|%s|%s|", "scored", std::string(16, '-').c_str(), std::string(11, '-').c_str());
    for (size_t c = 0; c < info.channels.size(); ++c) std::printf("%s|", std::string(10, '-').c_str());
    std::printf("%s|\n", std::string(9, '-').c_str());
    for (size_t v = 0; v < info.variants.size(); ++v) {
      const FittedField field = LoadFittedField(run, info.variants[v].name);
      const HeldOutSummary held = EvaluateHeldOut(field, sweep, options);
      std::printf("| %-14s | %9.4f |", info.variants[v].name.c_str(), held.log_rms);
      for (double e : held.channel_log_rms) std::printf(" %8.4f |", e);
      std::printf(" %7lld |\n", static_cast<long long>(held.num_scored));
      variants.push_back({{"variant", info.variants[v].name},
                          {"mean_log_error", summary[v].mean_log_error},
                          {"fitted", summary[v].num_fitted},
                          {"failed", summary[v].num_failed},
                          {"interpolated", summary[v].num_interpolated},
                          {"mean_terms", summary[v].mean_num_terms},
                          {"heldout_log_rms", held.log_rms},
                          {"heldout_channel_log_rms", held.channel_log_rms},
                          {"heldout_scored", held.num_scored}});
    }
    std::printf("\n");
    std::fflush(stdout);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const std::filesystem::path json_path =
        std::filesystem::path(args.out_dir) / "demo_table.json";
    const std::string tmp = json_path.string() + ".tmp";
    {
      std::ofstream out(tmp);
      out << nlohmann::json{{"sweep", sweep},
                            {"run", run_path},
                            {"channels", info.channels},
                            {"width", info.width},
                            {"height", info.height},
                            {"noise_floor", info.noise_floor},
                            {"variants", variants},
                            {"seconds", seconds}}
                 .dump(2)
          << "\n";
      if (!out) throw DataError(tmp + ": cannot be written");
    }
    std::filesystem::rename(tmp, json_path);
    std::fprintf(stderr,
                 "demo: synth + fit + held-out check in %.1f s -> %s\n",
                 seconds,
                 args.out_dir.c_str());
  } catch (const DataError& e) {
    PrintError("demo", e.what());
    return kExitBadData;
  } catch (const std::filesystem::filesystem_error& e) {
    PrintError("demo", e.what());
    return kExitBadData;
  }
  return kExitOk;
}

}  // namespace lucent
