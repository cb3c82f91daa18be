// The options of `lucent fit`; the work itself is RunFitCommand() in fit_command.cc.
#include <CLI/CLI.hpp>

#include <memory>

#include "apps/commands.h"
#include "apps/fit_command.h"

namespace lucent {

Command RegisterFit(CLI::App* app) {
  auto args = std::make_shared<FitArgs>();
  CLI::App* sub =
      app->add_subcommand("fit", "Fit the models to a sweep, write an HDF5 run file");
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
  sub->add_flag("--force", args->force, "Replace a file at --out that is not a Lucent run file");
  sub->add_option("--threads", args->threads, "Worker threads; 0 keeps the config's (every core)")
      ->type_name("N")
      ->capture_default_str();
  sub->footer(
      "Presets: configs/fit/{default,fast,accurate}.yaml. Ctrl-C stops after committing what is "
      "done (exit status 130); --resume continues it.");
  return {sub,
          "lucent fit SWEEP --out RUN.h5 [--config FIT.yaml] [--resume]",
          CheckThenRun<FitArgs>("fit", args, RunFitCommand)};
}

}  // namespace lucent
