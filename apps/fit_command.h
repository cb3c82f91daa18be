#pragma once

// `lucent fit SWEEP --out RUN.h5 [--config FIT.yaml] [--resume]`: streams a sweep through the
// pipeline (graph/fit_run.h) into one HDF5 run file, with progress on stderr, the Table-1 style
// summary on stdout and a one-line summary on stderr at the end.

#include <string>

#include "apps/cli_util.h"

namespace lucent {

// Exit status of a run stopped by Ctrl-C (128 + SIGINT, the shell's convention): the run file
// is committed and `--resume` continues it.
inline constexpr int kExitInterrupted = 130;

// Options of `lucent fit`.
struct FitArgs {
  // Sweep directory holding sweep.yaml.
  std::string sweep_dir;
  // Run file (HDF5) to write.
  std::string run_path;
  // Fit preset; empty uses the built-in defaults (configs/fit/default.yaml spells them out).
  std::string config_path;
  // Continue an interrupted run from what the run file already holds.
  bool resume = false;
  // Replace a file at --out that is not a Lucent run file.
  bool force = false;
  // Worker threads; 0 keeps the config's (which defaults to every core).
  int threads = 0;

  // Explains in `why` and returns false when an option cannot work.
  bool Check(std::string* why) const {
    if (threads < 0) {
      *why = "--threads: must be 0 (every core) or more, got " + std::to_string(threads);
      return false;
    }
    return CheckNotEmpty(sweep_dir, "SWEEP", why) && CheckNotEmpty(run_path, "--out", why);
  }
};

// Runs the fit with options that passed Check(); returns the exit status of SPEC.md §3.
int RunFitCommand(const FitArgs& args);

}  // namespace lucent
