// `lucent demo` end to end on a small patch: it runs, prints the error table, writes the JSON
// table atomically, and the table says what the paper says (anisotropic fits beat isotropic
// ones on an anisotropic material; the exponential model beats the Jensen dipole). And it fails
// cleanly where it cannot write.

#include "tests/run_lucent.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <map>
#include <string>

namespace lucent {
namespace {

using testing::ErrorLines;
using testing::RunLucent;
using testing::RunResult;

std::filesystem::path TempDir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("lucent_demo_test_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  return dir;
}

TEST(Demo, FitsTheBuiltInSetAndWritesTheTable) {
  const auto dir = TempDir("ok");
  const RunResult r = RunLucent({"demo", "--out", dir.string(), "--points", "3"});
  ASSERT_EQ(r.exit_code, 0) << r;
  EXPECT_THAT(r.out, ::testing::HasSubstr("| model variant"));
  EXPECT_THAT(r.out, ::testing::HasSubstr("8 segments, per channel (Eq. 3)"));
  EXPECT_TRUE(ErrorLines(r.err).empty()) << r;
  ASSERT_TRUE(std::filesystem::exists(dir / "demo_table.json"));
  EXPECT_FALSE(std::filesystem::exists(dir / "demo_table.json.tmp"));

  std::ifstream in(dir / "demo_table.json");
  const nlohmann::json table = nlohmann::json::parse(in);
  EXPECT_EQ(table["lit_points"].get<int>(), 9);
  std::map<std::string, double> green;  // mean logE of the G channel per variant
  for (const auto& v : table["variants"]) {
    EXPECT_EQ(v["failed_points"].get<int>(), 0) << v.dump();
    green[v["variant"].get<std::string>()] = v["mean_log_error"][1].get<double>();
  }
  ASSERT_EQ(green.size(), 8u);
  const double noise = table["noise"].get<double>();
  const double iso = green.at("isotropic, per channel (Eq. 3)");
  const double l8 = green.at("8 segments, per channel (Eq. 3)");
  const double jensen = green.at("dipole (Jensen 2001), per channel");
  // Nothing fits better than the noise allows, and L = 8 comes close to it.
  for (const auto& [name, e] : green) EXPECT_GT(e, 0.9 * noise) << name;
  EXPECT_LT(l8, 1.3 * noise);
  EXPECT_LT(l8, 0.8 * iso);
  EXPECT_LT(iso, jensen);
  std::filesystem::remove_all(dir);
}

TEST(Demo, UnwritableOutputIsADataErrorNotACrash) {
  const auto dir = TempDir("file");
  std::filesystem::create_directories(dir.parent_path());
  { std::ofstream(dir.string()) << "a file, not a directory\n"; }
  const RunResult r = RunLucent({"demo", "--out", (dir / "sub").string(), "--points", "1"});
  EXPECT_EQ(r.exit_code, 1) << r;
  const auto errors = ErrorLines(r.err);
  ASSERT_EQ(errors.size(), 1u) << r;
  EXPECT_THAT(errors[0], ::testing::HasSubstr((dir / "sub").string()));
  std::filesystem::remove(dir);
}

TEST(Demo, BadPointsIsAUsageError) {
  const RunResult r = RunLucent({"demo", "--points", "0"});
  EXPECT_EQ(r.exit_code, 2) << r;
  ASSERT_EQ(ErrorLines(r.err).size(), 1u) << r;
  EXPECT_THAT(ErrorLines(r.err)[0], ::testing::StartsWith("lucent: error: demo: --points"));
}

}  // namespace
}  // namespace lucent
