// The options of `lucent report`; the work itself is RunReportCommand() in report_command.cc.
#include "apps/cli_util.h"
#include "apps/commands.h"
#include "apps/report_command.h"

#include <CLI/CLI.hpp>

#include <memory>
#include <string>

namespace lucent {

bool ReportArgs::Check(std::string* why) const {
  return CheckNotEmpty(run_path, "RUN.h5", why) && CheckNotEmpty(out_dir, "--out", why);
}

Command RegisterReport(CLI::App* app) {
  auto args = std::make_shared<ReportArgs>();
  CLI::App* sub = app->add_subcommand(
      "report", "Write an HTML page with pictures and report.json with the same figures");
  sub->add_option("RUN.h5", args->run_path, "Run file written by `lucent fit`")
      ->type_name("FILE")
      ->required();
  sub->add_option("--out", args->out_dir, "Directory that receives the page and the figures")
      ->type_name("DIR")
      ->required();
  sub->add_option("--sweep",
                  args->sweep_dir,
                  "The run's sweep directory: adds the measured frames and the held-out errors")
      ->type_name("SWEEP");
  return {sub,
          "lucent report RUN.h5 --out DIR [--sweep SWEEP]",
          CheckThenRun<ReportArgs>("report", args, RunReportCommand)};
}

}  // namespace lucent
