#pragma once

// The sub-commands of `lucent` (SPEC.md §3). Each one registers its options with the top-level
// CLI11 app and hands back what runs it: main.cc parses, then the command checks its options
// (Check(), a usage or config error gives exit status 2), builds what it needs and runs.

#include <cstdio>
#include <functional>
#include <memory>
#include <string>
#include <utility>

namespace CLI {
class App;
}  // namespace CLI

namespace lucent {

// Exit status when the work is done (SPEC.md §3).
inline constexpr int kExitOk = 0;
// Exit status when the data or a file was bad; the message names it.
inline constexpr int kExitBadData = 1;
// Exit status of a usage or config error.
inline constexpr int kExitUsage = 2;

// One sub-command as main.cc sees it.
struct Command {
  // The sub-command's parser, owned by the top-level app.
  CLI::App* parser = nullptr;
  // How the sub-command is called, as in SPEC.md §3, for the top-level help.
  std::string synopsis;
  // Checks the parsed options and does the work; returns the exit status.
  std::function<int()> run;
};

// Prints the one-line message `lucent: error: WHERE: WHAT` of SPEC.md §3 on stderr; line breaks
// inside `what` become spaces so that the message stays one line. An empty `where` is left out.
inline void PrintError(const std::string& where, std::string what) {
  for (char& c : what) {
    if (c == '\n' || c == '\r') c = ' ';
  }
  if (where.empty()) {
    std::fprintf(stderr, "lucent: error: %s\n", what.c_str());
  } else {
    std::fprintf(stderr, "lucent: error: %s: %s\n", where.c_str(), what.c_str());
  }
  std::fflush(stderr);
}

// Wraps `run` so that it only starts after `args->Check()` passed; a failed check prints
// `lucent: error: NAME: WHY` and gives kExitUsage.
template <typename Args>
std::function<int()> CheckThenRun(std::string name,
                                  std::shared_ptr<const Args> args,
                                  std::function<int(const Args&)> run) {
  return [name = std::move(name), args = std::move(args), run = std::move(run)]() {
    std::string why;
    if (!args->Check(&why)) {
      PrintError(name, why);
      return kExitUsage;
    }
    return run(*args);
  };
}

// `lucent synth [SCENE.yaml] --out DIR [--seed N]`.
Command RegisterSynth(CLI::App* app);
// `lucent fit SWEEP --out RUN.h5 [--config FIT.yaml] [--resume]`.
Command RegisterFit(CLI::App* app);
// `lucent render RUN.h5 (--spot X,Y | --spots LIST.csv | --diffuse | --pattern IRR.exr) --out
// PATH [--variant NAME]`.
Command RegisterRender(CLI::App* app);
// `lucent report RUN.h5 --out DIR [--sweep SWEEP]`.
Command RegisterReport(CLI::App* app);
// `lucent export RUN.h5 spots|params|texture --out PATH`.
Command RegisterExport(CLI::App* app);
// `lucent bench [--set smoke|standard] [--out DIR] [--threads N]`.
Command RegisterBench(CLI::App* app);
// `lucent demo [--out DIR] [--seed N] [--threads N]`: the main job on the built-in default.
Command RegisterDemo(CLI::App* app);

}  // namespace lucent
