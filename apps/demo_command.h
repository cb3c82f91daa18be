#pragma once

// `lucent demo`: the main job on the built-in default, so that a fresh checkout shows what Lucent
// does with one command: `lucent synth` of the default scene (configs/scenes/default.yaml, a
// marble patch with veins) into DIR/sweep, `lucent fit` of it into DIR/run.h5 with the default
// variants, then the honest check: every variant predicts the sweep's held-out spots and is scored
// against their noise-free truth (SPEC.md §4). Tables on stdout, DIR/demo_table.json.

#include <cstdint>
#include <string>

namespace lucent {

// Options of `lucent demo`.
struct DemoArgs {
  // Directory that receives everything the demo writes; the CLI passes `demo-out` by default.
  std::string out_dir;
  // Scene file; empty uses the built-in default scene.
  std::string scene_path;
  // Seed of the synthetic data; negative keeps the scene's. Same seed, same result.
  int64_t seed = -1;
  // Worker threads; 0 lets the library pick (every core).
  int threads = 0;

  // Explains in `why` and returns false when an option cannot work.
  bool Check(std::string* why) const {
    if (out_dir.empty()) {
      *why = "--out: must not be empty";
      return false;
    }
    if (threads < 0) {
      *why = "--threads: must be 0 (every core) or more, got " + std::to_string(threads);
      return false;
    }
    return true;
  }
};

// Runs the demo with options that passed Check(); returns the exit status of SPEC.md §3.
int RunDemo(const DemoArgs& args);

}  // namespace lucent
