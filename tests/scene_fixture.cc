#include "tests/scene_fixture.h"

#include <cstdlib>
#include <filesystem>

namespace lucent::testing {

std::string SourcePath(const std::string& relative) {
  const char* dir = std::getenv("LUCENT_SOURCE_DIR");
  return (std::filesystem::path(dir == nullptr ? "." : dir) / relative).string();
}

YAML::Node ShrunkScene(const std::string& relative, int field_px, unsigned seed) {
  YAML::Node root = YAML::LoadFile(SourcePath(relative));
  root["sweep"]["width_px"] = field_px;
  root["sweep"]["height_px"] = field_px;
  if (seed != 0) root["seed"] = seed;
  return root;
}

std::string YamlText(const YAML::Node& node) {
  YAML::Emitter out;
  out << node;
  return std::string(out.c_str()) + "\n";
}

}  // namespace lucent::testing
