#pragma once

// Scenes of the source tree rewritten for end-to-end tests: another field size and seed, so that
// a test judges Lucent on sweeps its choices were not measured on.

#include <yaml-cpp/yaml.h>

#include <string>

namespace lucent::testing {

// `relative` (e.g. "configs/scenes/analytic_fruit.yaml") under the source tree: LUCENT_SOURCE_DIR,
// which lucent_add_test sets, else the working directory.
std::string SourcePath(const std::string& relative);

// The scene file `relative` with sweep.width_px = sweep.height_px = field_px and, unless 0, its
// seed set to `seed`.
YAML::Node ShrunkScene(const std::string& relative, int field_px, unsigned seed);

// `node` as YAML text ending with a line break.
std::string YamlText(const YAML::Node& node);

}  // namespace lucent::testing
