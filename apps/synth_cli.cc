// The options of `lucent synth`; the work itself is RunSynthCommand() in synth_command.cc.
#include <CLI/CLI.hpp>

#include <memory>

#include "apps/commands.h"
#include "apps/synth_command.h"

namespace lucent {

Command RegisterSynth(CLI::App* app) {
  auto args = std::make_shared<SynthArgs>();
  CLI::App* sub = app->add_subcommand(
      "synth", "Simulate a laser sweep through a heterogeneous volume, write a sweep directory");
  sub->add_option("SCENE.yaml", args->scene_path, "Scene file; without one the built-in default")
      ->type_name("FILE");
  sub->add_option("--out", args->out_dir, "Sweep directory to write")->type_name("DIR")->required();
  sub->add_option("--seed", args->seed, "Seed of the volume, the sweep and the camera noise")
      ->type_name("N")
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--threads", args->threads, "Worker threads; 0 uses every core")
      ->type_name("N")
      ->capture_default_str();
  sub->add_flag("--force", args->force, "Replace an existing sweep directory at --out");
  sub->footer(
      "Scenes: configs/scenes/*.yaml (homogeneous, veins, layered, inclusions, file; mesh "
      "scenes with a geometry: section: pig, mesh_test).");
  return {sub,
          "lucent synth [SCENE.yaml] --out DIR [--seed N]",
          CheckThenRun<SynthArgs>("synth", args, RunSynthCommand)};
}

}  // namespace lucent
