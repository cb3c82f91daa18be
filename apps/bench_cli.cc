// The options of `lucent bench`; the work itself is RunBench() in bench_command.cc.
#include "apps/bench_command.h"
#include "apps/commands.h"

#include <CLI/CLI.hpp>

#include <memory>

namespace lucent {

Command RegisterBench(CLI::App* app) {
  auto args = std::make_shared<BenchArgs>();
  CLI::App* sub = app->add_subcommand(
      "bench", "Run time against error: a grid of fit settings on synthetic sweeps with truth");
  // The last of a repeated option wins, so scripts/bench.sh's defaults can be overridden.
  sub->option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  sub->add_option("--set", args->set, "Which set: smoke (seconds) or standard (scripts/bench.sh)")
      ->type_name("smoke|standard")
      ->capture_default_str();
  sub->add_option("--out", args->out_dir, "Directory for the sweeps (cached), runs and results")
      ->type_name("DIR")
      ->capture_default_str();
  sub->add_option("--threads", args->threads, "Worker threads where a setting sets none; 0 = all")
      ->type_name("N")
      ->capture_default_str();
  sub->add_option("--presets", args->presets_dir, "Directory of the fit presets to place")
      ->type_name("DIR")
      ->capture_default_str();
  sub->add_option("--scipy", args->scipy_script, "scipy baseline script; \"\" skips it")
      ->type_name("FILE")
      ->capture_default_str();
  sub->add_option("--python", args->python, "Python that runs the baseline (needs scipy, h5py)")
      ->type_name("EXE")
      ->capture_default_str();
  // The child process of one setting (internal, not in --help).
  sub->add_option("--child-sweep", args->child_sweep)->group("");
  sub->add_option("--child-config", args->child_config)->group("");
  sub->add_option("--child-run", args->child_run)->group("");
  sub->add_option("--child-times", args->child_times)->group("");
  return {sub,
          "lucent bench [--set smoke|standard] [--out DIR] [--threads N]",
          CheckThenRun<BenchArgs>("bench", args, RunBench)};
}

}  // namespace lucent
