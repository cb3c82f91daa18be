#pragma once

// `lucent demo`: the main job (synth with the built-in scene, fit, report) on an embedded
// default, so that a fresh checkout shows what Lucent does with one command.

#include <string>

namespace lucent {

// Options of `lucent demo`.
struct DemoArgs {
  // Directory that receives everything the demo writes; the CLI passes `demo-out` by default.
  std::string out_dir;
  // Seed of the synthetic data: the same seed gives the same data and the same fit.
  int seed = 1;
  // Worker threads; 0 lets the library pick (every core).
  int threads = 0;
  // Lit points along each side of the built-in patch (the default patch is 12 x 12).
  int points = 12;

  // Explains in `why` and returns false when an option cannot work.
  bool Check(std::string* why) const {
    if (out_dir.empty()) {
      *why = "--out: must not be empty";
      return false;
    }
    if (points < 1 || points > 64) {
      *why = "--points: must be in 1..64, got " + std::to_string(points);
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
