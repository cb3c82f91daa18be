// The options of `lucent demo`; the work itself is RunDemo() in demo_command.cc.
#include "apps/commands.h"
#include "apps/demo_command.h"

#include <CLI/CLI.hpp>

#include <memory>

namespace lucent {

Command RegisterDemo(CLI::App* app) {
  auto args = std::make_shared<DemoArgs>();
  args->out_dir = "demo-out";
  CLI::App* sub = app->add_subcommand(
      "demo", "The main job on a built-in default: synth, fit, held-out error table");
  sub->add_option("--out", args->out_dir, "Directory that receives everything the demo writes")
      ->type_name("DIR")
      ->capture_default_str();
  sub->add_option("--scene", args->scene_path, "Scene file; without one the built-in default")
      ->type_name("SCENE.yaml");
  sub->add_option("--seed", args->seed, "Seed of the synthetic data (same seed, same result)")
      ->type_name("N")
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--threads", args->threads, "Worker threads; 0 uses every core")
      ->type_name("N")
      ->capture_default_str();
  return {sub,
          "lucent demo [--out DIR] [--scene SCENE.yaml] [--seed N] [--threads N]",
          CheckThenRun<DemoArgs>("demo", args, RunDemo)};
}

}  // namespace lucent
