// The `lucent` binary: builds the CLI11 app, registers the sub-commands of SPEC.md §3, parses,
// and turns every way out (help, usage error, bad data, exception) into one exit status and at
// most one `lucent: error:` line.
#include "apps/commands.h"

#include <CLI/CLI.hpp>

#include <exception>
#include <iostream>
#include <malloc.h>
#include <string>
#include <vector>

#ifndef LUCENT_VERSION
#error "LUCENT_VERSION must be defined by the build (apps/CMakeLists.txt)"
#endif

namespace lucent {
namespace {

// Where a command-line problem outside any sub-command is reported.
constexpr char kCommandLine[] = "command line";

// The top-level help's footer: how each sub-command is called, and the exit statuses.
std::string Footer(const std::vector<Command>& commands) {
  std::string footer = "Synopsis:\n";
  for (const Command& command : commands) footer += "  " + command.synopsis + "\n";
  footer +=
      "\nRun 'lucent CMD --help' for the options of one sub-command.\n"
      "Exit status: 0 done, 1 bad data or file (the message names it), 2 usage or config error.";
  return footer;
}

// The names of the sub-commands, comma separated, for messages.
std::string CommandNames(const std::vector<Command>& commands) {
  std::string names;
  for (const Command& command : commands) {
    if (!names.empty()) names += ", ";
    names += command.parser->get_name();
  }
  return names;
}

// Prints a usage error and the hint where to find the usage; returns kExitUsage.
int UsageError(const std::string& where, const std::string& what, const std::string& help) {
  PrintError(where, what);
  std::cerr << "Run '" << help << " --help' for usage." << std::endl;
  return kExitUsage;
}

// Handles what app.parse() threw: help and version go to stdout with status 0, everything else
// is a usage error that names the sub-command it happened in.
int HandleParseError(const CLI::App& app,
                     const std::vector<Command>& commands,
                     const CLI::ParseError& error) {
  if (error.get_exit_code() == static_cast<int>(CLI::ExitCodes::Success)) {
    app.exit(error, std::cout, std::cerr);
    return kExitOk;
  }
  const std::vector<CLI::App*> parsed = app.get_subcommands();
  if (!parsed.empty()) {
    const std::string name = parsed.front()->get_name();
    return UsageError(name, error.what(), "lucent " + name);
  }
  const std::vector<std::string> extras = app.remaining();
  if (dynamic_cast<const CLI::ExtrasError*>(&error) != nullptr && !extras.empty() &&
      extras.front().rfind("-", 0) != 0) {
    return UsageError(
        kCommandLine,
        "unknown sub-command '" + extras.front() + "' (one of " + CommandNames(commands) + ")",
        "lucent");
  }
  return UsageError(kCommandLine, error.what(), "lucent");
}

int Main(int argc, char** argv) {
  CLI::App app{
      "Lucent fits empirical subsurface-scattering models to laser-sweep HDR images\n"
      "(after Fuchs et al., MPI-I-2005-4-006).",
      "lucent"};
  app.set_version_flag("--version", "lucent " LUCENT_VERSION);
  app.require_subcommand(0, 1);
  app.get_formatter()->column_width(26);

  // The order of SPEC.md §3, which is also the order of the help.
  const std::vector<Command> commands = {
      RegisterSynth(&app),
      RegisterFit(&app),
      RegisterRender(&app),
      RegisterReport(&app),
      RegisterExport(&app),
      RegisterBench(&app),
      RegisterDemo(&app),
  };
  app.footer(Footer(commands));

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    return HandleParseError(app, commands, error);
  }
  for (const Command& command : commands) {
    if (command.parser->parsed()) return command.run();
  }
  return UsageError(
      kCommandLine, "no sub-command given (one of " + CommandNames(commands) + ")", "lucent");
}

}  // namespace
}  // namespace lucent

int main(int argc, char** argv) {
  // The fitters allocate solver buffers of a few hundred KiB per lit point. With glibc's
  // defaults such blocks are mmap'd and unmapped every time, and the page faults took 60 % of
  // the demo's time (20.6 s -> 8.0 s wall with these settings, docs/performance.md). Keeping
  // them in the heap costs no more than the largest working set, which stays bounded.
  mallopt(M_MMAP_THRESHOLD, 64 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  // Nothing may escape: bad data that was not caught closer to its source still gets the
  // one-line message and exit status 1.
  try {
    return lucent::Main(argc, argv);
  } catch (const std::exception& error) {
    lucent::PrintError("", error.what());
  } catch (...) {
    lucent::PrintError("", "unexpected exception of unknown type");
  }
  return lucent::kExitBadData;
}
