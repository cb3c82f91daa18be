// The command-line contract of SPEC.md §3, checked on the built binary: the help lists every
// sub-command, usage errors give exit status 2 and one `lucent: error:` line, and the commands
// that are not built yet say so with the number of the issue that builds them.
#include "tests/run_lucent.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <unistd.h>
#include <vector>

namespace lucent {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

using testing::Binary;
using testing::ErrorLines;
using testing::Lines;
using testing::RunLucent;
using testing::RunResult;

// Checks that `r` is a usage error: status 2, nothing on stdout, exactly one message line that
// starts with `prefix`, and at most a hint line besides.
void ExpectUsageError(const RunResult& r, const std::string& prefix) {
  EXPECT_EQ(r.exit_code, 2) << r;
  EXPECT_EQ(r.out, "") << r;
  const std::vector<std::string> errors = ErrorLines(r.err);
  ASSERT_EQ(errors.size(), 1u) << r;
  EXPECT_THAT(Lines(r.err).front(), StartsWith(prefix)) << r;
  EXPECT_LE(Lines(r.err).size(), 2u) << r;
}

const std::vector<std::string> kCommands = {
    "synth", "fit", "render", "report", "export", "bench", "demo"};

TEST(CliTest, BinaryIsThere) {
  ASSERT_FALSE(Binary().empty()) << "LUCENT_BINARY is not set; run the test through ctest";
  EXPECT_EQ(access(Binary().c_str(), X_OK), 0) << Binary();
}

TEST(CliTest, HelpListsEverySubCommandWithADescription) {
  const RunResult r = RunLucent({"--help"});
  ASSERT_EQ(r.exit_code, 0) << r;
  EXPECT_EQ(r.err, "") << r;
  for (const std::string& command : kCommands) {
    bool listed = false;
    for (const std::string& line : Lines(r.out)) {
      // A line of the sub-command list: indented name, then its description.
      if (line.rfind("  " + command + " ", 0) == 0 &&
          line.find_first_not_of(' ', command.size() + 2) != std::string::npos) {
        listed = true;
      }
    }
    EXPECT_TRUE(listed) << "sub-command " << command << " is not listed\n" << r;
    EXPECT_THAT(r.out, HasSubstr("lucent " + command + " ")) << "no synopsis for " << command;
  }
}

TEST(CliTest, VersionPrintsTheProjectVersion) {
  const RunResult r = RunLucent({"--version"});
  EXPECT_EQ(r.exit_code, 0) << r;
  EXPECT_EQ(r.out, "lucent " LUCENT_EXPECTED_VERSION "\n") << r;
}

// A sub-command's --help and the options it must document.
struct HelpCase {
  std::string command;
  std::vector<std::string> options;
};

std::ostream& operator<<(std::ostream& os, const HelpCase& c) { return os << c.command; }

class SubCommandHelpTest : public ::testing::TestWithParam<HelpCase> {};

TEST_P(SubCommandHelpTest, DocumentsEveryOption) {
  const RunResult r = RunLucent({GetParam().command, "--help"});
  ASSERT_EQ(r.exit_code, 0) << r;
  EXPECT_THAT(r.out, HasSubstr("Usage: lucent " + GetParam().command)) << r;
  for (const std::string& option : GetParam().options) {
    EXPECT_THAT(r.out, HasSubstr(option)) << r;
  }
}

INSTANTIATE_TEST_SUITE_P(
    AllCommands,
    SubCommandHelpTest,
    ::testing::Values(
        HelpCase{"synth", {"SCENE.yaml", "--out", "--seed"}},
        HelpCase{"fit", {"SWEEP", "--out", "--config", "--resume"}},
        HelpCase{"render",
                 {"RUN.h5", "--spot", "--spots", "--diffuse", "--pattern", "--out", "--variant"}},
        HelpCase{"report", {"RUN.h5", "--out"}},
        HelpCase{"export", {"RUN.h5", "WHAT", "spots", "params", "texture", "--out"}},
        HelpCase{"bench", {"--out", "--threads"}},
        HelpCase{"demo", {"--out", "--scene", "--seed", "--threads"}}),
    [](const ::testing::TestParamInfo<HelpCase>& info) { return info.param.command; });

// A sub-command that is not built yet, with valid arguments, and the issue that builds it.
TEST(CliTest, NoSubCommandIsAUsageError) { ExpectUsageError(RunLucent({}), "lucent: error: "); }

TEST(CliTest, UnknownSubCommandIsAUsageErrorThatNamesIt) {
  const RunResult r = RunLucent({"frobnicate"});
  ExpectUsageError(r, "lucent: error: ");
  EXPECT_THAT(r.err, HasSubstr("frobnicate")) << r;
}

TEST(CliTest, UnknownTopLevelOptionIsAUsageError) {
  const RunResult r = RunLucent({"--bogus"});
  ExpectUsageError(r, "lucent: error: ");
  EXPECT_THAT(r.err, HasSubstr("--bogus")) << r;
}

TEST(CliTest, UnknownSubCommandOptionNamesTheSubCommand) {
  const RunResult r = RunLucent({"fit", "sweep", "--out", "run.h5", "--bogus"});
  ExpectUsageError(r, "lucent: error: fit: ");
  EXPECT_THAT(r.err, HasSubstr("--bogus")) << r;
}

TEST(CliTest, MissingRequiredOptionNamesIt) {
  const RunResult r = RunLucent({"fit", "sweep"});
  ExpectUsageError(r, "lucent: error: fit: ");
  EXPECT_THAT(r.err, HasSubstr("--out")) << r;
}

TEST(CliTest, MissingRequiredPositionalIsAUsageError) {
  ExpectUsageError(RunLucent({"report", "--out", "report"}), "lucent: error: report: ");
}

TEST(CliTest, ExtraPositionalIsAUsageError) {
  ExpectUsageError(RunLucent({"report", "run.h5", "more.h5", "--out", "report"}),
                   "lucent: error: report: ");
}

TEST(CliTest, NonNumericSeedIsAUsageError) {
  ExpectUsageError(RunLucent({"synth", "--out", "sweep", "--seed", "many"}),
                   "lucent: error: synth: ");
}

TEST(CliTest, AnalyticSceneWithAnUnknownKeyIsAUsageErrorNamingIt) {
  const std::string dir = "/tmp/lucent_cli_analytic_" + std::to_string(getpid());
  const std::string scene = dir + ".yaml";
  {
    std::ofstream file(scene);
    file << "kind: analytic\nmaterial: {medium: apple, shine: 3}\n";
  }
  const RunResult r = RunLucent({"synth", scene, "--out", dir});
  ExpectUsageError(r, "lucent: error: synth: " + scene + ": key 'material.shine'");
  EXPECT_FALSE(std::filesystem::exists(dir)) << r;
  std::filesystem::remove(scene);
}

TEST(CliTest, ExportOfAnUnknownKindIsAUsageError) {
  ExpectUsageError(RunLucent({"export", "run.h5", "volume", "--out", "x"}),
                   "lucent: error: export: ");
}

TEST(CliTest, RenderNeedsExactlyOneLight) {
  ExpectUsageError(RunLucent({"render", "run.h5", "--out", "img.exr"}), "lucent: error: render: ");
  ExpectUsageError(
      RunLucent({"render", "run.h5", "--spot", "1,2", "--diffuse", "--out", "img.exr"}),
      "lucent: error: render: ");
}

TEST(CliTest, RenderRejectsAMalformedSpot) {
  for (const std::string spot : {"12", "12,", "a,b", "1,2,3", "nan,4", ",4"}) {
    const RunResult r = RunLucent({"render", "run.h5", "--spot", spot, "--out", "img.exr"});
    ExpectUsageError(r, "lucent: error: render: ");
    EXPECT_THAT(r.err, HasSubstr("--spot")) << spot << "\n" << r;
  }
}

TEST(CliTest, DemoRejectsNegativeThreads) {
  ExpectUsageError(RunLucent({"demo", "--threads", "-1"}), "lucent: error: demo: --threads");
}

TEST(CliTest, EmptyOutputPathIsAUsageError) {
  ExpectUsageError(RunLucent({"fit", "sweep", "--out", ""}), "lucent: error: fit: --out");
  ExpectUsageError(RunLucent({"demo", "--out", ""}), "lucent: error: demo: --out");
}

}  // namespace
}  // namespace lucent
