#pragma once

// `lucent synth [SCENE.yaml] --out DIR [--seed N]`: builds the scene's volume (OpenVDB),
// simulates the laser sweep through it by Monte Carlo and writes the sweep directory of SPEC.md
// §2 with its truth/ (synth/scene.h), including the diffuse and pattern truth images that the
// scene's `truth:` section asks for (synth/truth.h). Without a scene file it uses the built-in
// default (configs/scenes/default.yaml, compiled in). A scene with a `geometry:` section is a
// mesh scene (synth/mesh_scene.h): it writes the mesh sweep of docs/mesh.md instead.

#include <string>

#include "apps/cli_util.h"

namespace lucent {

// Options of `lucent synth`.
struct SynthArgs {
  // Scene file; empty uses the built-in default scene.
  std::string scene_path;
  // Sweep directory to write.
  std::string out_dir;
  // Seed of the volume, the sweep and the camera noise; negative keeps the scene's.
  int64_t seed = -1;
  // Worker threads; 0 uses every core. The sweep does not depend on it.
  int threads = 0;
  // Replace an existing sweep directory at --out.
  bool force = false;

  // Explains in `why` and returns false when an option cannot work.
  bool Check(std::string* why) const {
    if (threads < 0) {
      *why = "--threads: must be 0 (every core) or more, got " + std::to_string(threads);
      return false;
    }
    return CheckNotEmpty(out_dir, "--out", why);
  }
};

// Runs synth with options that passed Check(); returns the exit status of SPEC.md §3.
int RunSynthCommand(const SynthArgs& args);

}  // namespace lucent
