// The sub-commands whose work is not built yet. Each parses and checks its options exactly as
// SPEC.md §3 gives them, so that `lucent CMD --help` already documents the contract, and then
// says which issue builds it. When an issue builds a command, its Args move to CMD_command.h,
// its registration to CMD_cli.cc and its work to CMD_command.cc (as for demo).
#include "apps/cli_util.h"
#include "apps/commands.h"

#include <CLI/CLI.hpp>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <memory>
#include <string>
#include <utility>

namespace lucent {
namespace {

// Says on stderr that `name` is not built yet and which issue builds it; a usage error.
int NotBuiltYet(const std::string& name, int issue) {
  PrintError(name, "not built yet (issue " + std::to_string(issue) + ")");
  return kExitUsage;
}

// Options of `lucent report`.
struct ReportArgs {
  // Run file written by `lucent fit`.
  std::string run_path;
  // Directory that receives the HTML page and the JSON figures.
  std::string out_dir;

  // Explains in `why` and returns false when an option cannot work.
  bool Check(std::string* why) const {
    return CheckNotEmpty(run_path, "RUN.h5", why) && CheckNotEmpty(out_dir, "--out", why);
  }
};

// Options of `lucent bench`.
struct BenchArgs {
  // Directory for the benchmark's results; empty prints them only.
  std::string out_dir;
  // Worker threads; 0 uses every core.
  int threads = 0;

  // Explains in `why` and returns false when an option cannot work.
  bool Check(std::string* why) const {
    if (threads < 0) {
      *why = "--threads: must be 0 (every core) or more, got " + std::to_string(threads);
      return false;
    }
    return true;
  }
};

// The run of a command that is not built yet: checks the options, then names the issue.
template <typename Args>
std::function<int()> NotBuiltRun(const std::string& name, std::shared_ptr<Args> args, int issue) {
  return CheckThenRun<Args>(
      name, std::move(args), [name, issue](const Args&) { return NotBuiltYet(name, issue); });
}

}  // namespace

Command RegisterReport(CLI::App* app) {
  auto args = std::make_shared<ReportArgs>();
  CLI::App* sub =
      app->add_subcommand("report", "Write an HTML + JSON report of a run file [not built yet]");
  sub->add_option("RUN.h5", args->run_path, "Run file written by `lucent fit`")
      ->type_name("FILE")
      ->required();
  sub->add_option("--out", args->out_dir, "Directory that receives the page and the figures")
      ->type_name("DIR")
      ->required();
  return {sub, "lucent report RUN.h5 --out DIR", NotBuiltRun("report", args, 5)};
}

Command RegisterBench(CLI::App* app) {
  auto args = std::make_shared<BenchArgs>();
  CLI::App* sub =
      app->add_subcommand("bench", "Run the accuracy and run-time benchmark [not built yet]");
  sub->add_option("--out", args->out_dir, "Directory for the results")->type_name("DIR");
  sub->add_option("--threads", args->threads, "Worker threads; 0 uses every core")
      ->type_name("N")
      ->capture_default_str();
  return {sub, "lucent bench [--out DIR] [--threads N]", NotBuiltRun("bench", args, 6)};
}

}  // namespace lucent
