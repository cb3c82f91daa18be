#include "storage/yaml_config.h"

#include <gtest/gtest.h>

#include <functional>

namespace lucent {
namespace {

TEST(YamlMap, ReadsTypedValuesAndNestedMaps) {
  const YamlMap map = YamlMap::FromString(
      "pitch: 0.25\ncount: 3\nname: marble\nflags: true\nlist: [1, 2.5]\n"
      "channels: [R, G]\nvolume:\n  g: 0.8\n",
      "test.yaml");
  double pitch = 0;
  int count = 0;
  std::string name;
  bool flags = false;
  std::vector<double> list;
  std::vector<std::string> channels;
  YamlMap volume;
  double g = 0;
  map.Require("pitch", &pitch);
  map.Require("count", &count);
  map.Require("name", &name);
  map.Require("flags", &flags);
  map.Require("list", &list);
  map.Require("channels", &channels);
  map.Require("volume", &volume);
  volume.Require("g", &g);
  EXPECT_EQ(pitch, 0.25);
  EXPECT_EQ(count, 3);
  EXPECT_EQ(name, "marble");
  EXPECT_TRUE(flags);
  EXPECT_EQ(list, (std::vector<double>{1.0, 2.5}));
  EXPECT_EQ(channels, (std::vector<std::string>{"R", "G"}));
  EXPECT_EQ(g, 0.8);
  EXPECT_NO_THROW(map.CheckAllUsed());
  double absent = 7.0;
  EXPECT_FALSE(map.Get("absent", &absent));
  EXPECT_EQ(absent, 7.0);
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "no error";
}

TEST(YamlMap, UnknownKeysAreErrorsNamingTheKeyPath) {
  const YamlMap map = YamlMap::FromString("a: 1\nvolume:\n  g: 0.8\n  sigmaa: 2\n", "s.yaml");
  int a = 0;
  YamlMap volume;
  double g = 0;
  map.Get("a", &a);
  map.Get("volume", &volume);
  volume.Get("g", &g);
  EXPECT_EQ(ErrorOf([&] { map.CheckAllUsed(); }), "s.yaml: key 'volume.sigmaa': unknown key");
}

TEST(YamlMap, MistypedAndMissingKeysAreErrors) {
  const YamlMap map = YamlMap::FromString("n: three\nx: [1, a]\nm: 5\n", "f.yaml");
  int n = 0;
  std::vector<double> x;
  YamlMap m;
  double y = 0;
  EXPECT_EQ(ErrorOf([&] { map.Get("n", &n); }),
            "f.yaml: key 'n': expected an integer, got 'three'");
  EXPECT_EQ(ErrorOf([&] { map.Get("x", &x); }),
            "f.yaml: key 'x': expected a list of numbers, got an element 'a'");
  EXPECT_EQ(ErrorOf([&] { map.Get("m", &m); }),
            "f.yaml: key 'm': expected a mapping of keys, got '5'");
  EXPECT_EQ(ErrorOf([&] { map.Require("y", &y); }), "f.yaml: key 'y': missing required key");
  uint64_t u = 0;
  const YamlMap neg = YamlMap::FromString("seed: -1\n", "g.yaml");
  EXPECT_EQ(ErrorOf([&] { neg.Get("seed", &u); }),
            "g.yaml: key 'seed': expected a non-negative integer, got '-1'");
}

TEST(YamlMap, BadDocumentsAreErrors) {
  EXPECT_EQ(ErrorOf([] { YamlMap::FromString("", "e.yaml"); }),
            "e.yaml: expected a YAML mapping of keys, got an empty document");
  EXPECT_EQ(ErrorOf([] { YamlMap::FromString("- 1\n- 2\n", "l.yaml"); }),
            "l.yaml: expected a YAML mapping of keys, got a list");
  EXPECT_NE(ErrorOf([] { YamlMap::FromString("a: [1, 2\n", "b.yaml"); }).find("b.yaml: not valid YAML"),
            std::string::npos);
  EXPECT_EQ(ErrorOf([] { YamlMap::LoadFile("/nonexistent/x.yaml"); }),
            "/nonexistent/x.yaml: cannot be read");
}

}  // namespace
}  // namespace lucent
