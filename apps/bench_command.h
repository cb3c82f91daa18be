#pragma once

// `lucent bench [--set smoke|standard] [--out DIR] [--threads N]`: run time against error on
// synthetic sweeps with known truth (issue 6).
//
//   1. sweeps    every scene of the set (homogeneous, veins, layered, inclusions; two field
//                sizes) is simulated with the `lucent synth` machinery into DIR/sweeps/NAME,
//                or reused when DIR/sweeps/NAME/truth/scene.yaml holds the same scene text;
//   2. grid      every fit setting of the set (a YAML text: n, variants L = 1/4/8 per-channel
//                or shared, solver, sample budget, tolerances, threads; plus configs/fit's
//                presets) runs over every sweep in a child process (`lucent bench --child-*`,
//                RunFit in-process): per stage wall and CPU time from the fit's own progress
//                reports, peak memory from the child's rusage (wait4), then the mean logE of
//                the run's summary and the held-out error against the truth (SPEC.md §4) of the
//                setting's best variant (the one `lucent render` uses);
//   3. scaling   fit time and peak memory against frames (the sweep's frames 1x, 2x, 4x) and
//                field size, synth events per second, prediction time against field size;
//   4. baseline  scripts/scipy_fit.py (scipy.optimize.least_squares, Eq. 4, n = 3, iso per
//                channel) on the samples of one run file per sweep, timed the same way.
//
// Out: DIR/bench.csv (one row per sweep and setting), DIR/scaling.csv, DIR/scipy.csv,
// DIR/bench.md (tables with the Pareto front) and DIR/bench.png (held-out error against fit
// time, front and presets marked). A setting whose YAML the fit config does not know (a key not
// built yet) is listed as skipped, not run.

#include "apps/cli_util.h"

#include <string>

namespace lucent {

// Options of `lucent bench`.
struct BenchArgs {
  // Which set: "smoke" (seconds, the CI test) or "standard" (scripts/bench.sh).
  std::string set = "smoke";
  // Directory for the sweeps (a cache), the run files and the results.
  std::string out_dir = "bench-out";
  // Worker threads of the synth and of the settings that do not set pipeline.threads; 0 = every
  // core.
  int threads = 0;
  // The fit presets (default.yaml, fast.yaml, accurate.yaml); missing files are left out.
  std::string presets_dir = "configs/fit";
  // The scipy baseline script and the Python that runs it; an empty script skips the baseline.
  std::string scipy_script = "scripts/scipy_fit.py";
  std::string python = "python3";

  // Internal: the child process of one setting (`--child-sweep` etc., hidden options).
  std::string child_sweep;
  std::string child_config;
  std::string child_run;
  std::string child_times;

  // Explains in `why` and returns false when an option cannot work.
  bool Check(std::string* why) const {
    if (set != "smoke" && set != "standard") {
      *why = "--set: must be smoke or standard, got '" + set + "'";
      return false;
    }
    if (threads < 0) {
      *why = "--threads: must be 0 (every core) or more, got " + std::to_string(threads);
      return false;
    }
    return CheckNotEmpty(out_dir, "--out", why);
  }
};

// Runs the benchmark (or, with the child options, one setting) with options that passed
// Check(); returns the exit status of SPEC.md §3.
int RunBench(const BenchArgs& args);

}  // namespace lucent
