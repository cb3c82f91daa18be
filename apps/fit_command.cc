// `lucent fit`: loads the sweep and the config, runs graph/fit_run.h, reports.

#include "apps/fit_command.h"

#include "apps/commands.h"
#include "graph/fit_run.h"
#include "nodes/fit_config.h"
#include "nodes/spot_detector.h"
#include "storage/errors.h"
#include "storage/sweep_manifest.h"

#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <string>
#include <unistd.h>

namespace lucent {

namespace {

std::atomic<bool> g_stop{false};

// The first Ctrl-C asks the run to stop after committing; a second one kills as usual.
extern "C" void OnInterrupt(int) {
  g_stop.store(true);
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
}

// Progress on stderr: a line rewritten in place on a terminal, a line every 5 s otherwise.
class ProgressPrinter {
 public:
  ProgressPrinter() : tty_(isatty(STDERR_FILENO) != 0) {}
  void operator()(const FitProgress& p) {
    const auto now = std::chrono::steady_clock::now();
    if (p.stage != stage_) {
      if (tty_ && !stage_.empty()) std::fputc('\n', stderr);
      stage_ = p.stage;
      stage_start_ = now;
      first_done_ = p.done;
      last_line_ = {};
    }
    const bool end = p.done >= p.total;
    if (!tty_ && !end && now - last_line_ < std::chrono::seconds(5)) return;
    last_line_ = now;
    const double seconds = std::chrono::duration<double>(now - stage_start_).count();
    const double rate = seconds > 0 ? (p.done - first_done_) / seconds : 0.0;
    const char* unit = p.stage == "detection" ? "frames" : "points";
    char eta[32] = "";
    if (rate > 0 && !end) std::snprintf(eta, sizeof eta, ", ETA %.0f s", (p.total - p.done) / rate);
    std::fprintf(stderr,
                 "%sfit: %-9s %lld/%lld %s (%.0f/s%s)%s",
                 tty_ ? "\r" : "",
                 p.stage.c_str(),
                 static_cast<long long>(p.done),
                 static_cast<long long>(p.total),
                 unit,
                 rate,
                 eta,
                 tty_ ? "   " : "\n");
    if (tty_ && end) std::fputc('\n', stderr);
    if (tty_ && end) stage_.clear();
    std::fflush(stderr);
  }

 private:
  bool tty_;
  std::string stage_;
  std::chrono::steady_clock::time_point stage_start_{};
  std::chrono::steady_clock::time_point last_line_{};
  int64_t first_done_ = 0;
};

void PrintTable(const FitRunSummary& s, const std::vector<std::string>& channels) {
  std::printf(
      "\nMean reconstruction error logE per lit point (SPEC.md section 4; the paper's "
      "Table 1 reads so), %lld lit points\n\n",
      static_cast<long long>(s.points));
  std::printf("| %-14s |", "variant");
  for (const std::string& c : channels) std::printf(" %8s |", c.c_str());
  std::printf(" %6s | %6s | %6s | %5s |\n", "fitted", "failed", "interp", "n");
  std::printf("|%s|", std::string(16, '-').c_str());
  for (size_t c = 0; c < channels.size(); ++c) std::printf("%s|", std::string(10, '-').c_str());
  std::printf("%s|%s|%s|%s|\n",
              std::string(8, '-').c_str(),
              std::string(8, '-').c_str(),
              std::string(8, '-').c_str(),
              std::string(7, '-').c_str());
  for (size_t v = 0; v < s.variants.size(); ++v) {
    const VariantSummary& vs = s.variant_summary[v];
    std::printf("| %-14s |", s.variants[v].name.c_str());
    for (double e : vs.mean_log_error) std::printf(" %8.4f |", e);
    std::printf(" %6lld | %6lld | %6lld | %5.2f |\n",
                static_cast<long long>(vs.num_fitted),
                static_cast<long long>(vs.num_failed),
                static_cast<long long>(vs.num_interpolated),
                vs.mean_num_terms);
  }
  std::printf("\n");
  std::fflush(stdout);
}

}  // namespace

int RunFitCommand(const FitArgs& args) {
  FitRunOptions options;
  options.sweep_dir = args.sweep_dir;
  options.run_path = args.run_path;
  options.resume = args.resume;
  options.overwrite_foreign = args.force;
  try {
    options.config = args.config_path.empty() ? FitConfig{} : LoadFitConfig(args.config_path);
  } catch (const ConfigError& e) {
    PrintError("fit", e.what());
    return kExitUsage;
  } catch (const DataError& e) {
    PrintError("fit", e.what());
    return kExitUsage;
  }
  try {
    options.manifest = LoadSweepManifest(args.sweep_dir);
    // Without a config a mesh sweep gets the paper's Section 5 variants (docs/mesh.md).
    if (args.config_path.empty() && options.manifest.kind == SweepKind::kMesh)
      options.config = MeshDefaultFitConfig();
  } catch (const ConfigError& e) {
    PrintError("fit", e.what());
    return kExitBadData;
  } catch (const DataError& e) {
    PrintError("fit", e.what());
    return kExitBadData;
  }
  if (args.threads > 0) options.config.pipeline.threads = args.threads;
  ProgressPrinter printer;
  options.progress = [&printer](const FitProgress& p) { printer(p); };
  g_stop.store(false);
  options.stop = &g_stop;
  auto previous_int = std::signal(SIGINT, OnInterrupt);
  auto previous_term = std::signal(SIGTERM, OnInterrupt);
  FitRunSummary summary;
  int status = kExitOk;
  try {
    summary = RunFit(options);
  } catch (const ConfigError& e) {
    PrintError("fit", e.what());
    status = kExitUsage;
  } catch (const DataError& e) {
    PrintError("fit", e.what());
    status = kExitBadData;
  }
  std::signal(SIGINT, previous_int);
  std::signal(SIGTERM, previous_term);
  if (status != kExitOk) return status;
  if (summary.stopped) {
    std::fprintf(stderr,
                 "fit: interrupted after %.1f s; %s holds everything committed, continue with "
                 "`lucent fit %s --out %s --resume`\n",
                 summary.seconds,
                 args.run_path.c_str(),
                 args.sweep_dir.c_str(),
                 args.run_path.c_str());
    return kExitInterrupted;
  }
  PrintTable(summary, options.manifest.channels);
  // The skipped frames by name and reason (SPEC.md §5: listed, so the user knows which file to
  // fix), the first few and then a count; `lucent export RUN.h5 spots` lists them all.
  for (const FrameRecord& f : summary.skipped_frames)
    std::fprintf(stderr,
                 "fit: skipped %s: %s%s%s\n",
                 f.name.c_str(),
                 std::string(ToString(f.status)).c_str(),
                 f.reason.empty() ? "" : ": ",
                 f.reason.c_str());
  if (summary.frames_skipped > static_cast<int64_t>(summary.skipped_frames.size()))
    std::fprintf(stderr,
                 "fit: ... and %lld more skipped frames (lucent export %s spots lists them)\n",
                 static_cast<long long>(summary.frames_skipped -
                                        static_cast<int64_t>(summary.skipped_frames.size())),
                 args.run_path.c_str());
  char sigma_text[96];
  std::snprintf(sigma_text,
                sizeof(sigma_text),
                "%.3g px%s",
                summary.beam_sigma_px,
                summary.beam_sigma_estimated ? " (estimated)" : "");
  // The least reflection of a spot (nodes/spot_detector.h, step 6), or why there is none.
  char flux_text[96] = "";
  if (summary.min_reflection_flux > 0.0)
    std::snprintf(flux_text,
                  sizeof(flux_text),
                  ", reflection >= %.3g%s",
                  summary.min_reflection_flux,
                  summary.min_reflection_flux_estimated ? " (estimated)" : "");
  else if (std::isfinite(summary.reflection_spread))
    std::snprintf(flux_text,
                  sizeof(flux_text),
                  ", reflection varies (spread %.2f > %.2f), not checked",
                  summary.reflection_spread,
                  kMaxReflectionSpread);
  const std::string beam_sigma =
      (summary.beam_sigma_px > 0.0 ? sigma_text : "fitted per frame") + std::string(flux_text);
  const int64_t skipped = summary.frames_no_spot + summary.frames_multiple_spots +
                          summary.frames_saturated_blob + summary.frames_unreadable +
                          summary.frames_bad_data + summary.frames_outside;
  std::fprintf(stderr,
               "fit: %lld frames (%lld used, %lld superseded, %lld skipped: %lld no spot, %lld "
               "several spots, %lld saturated blob, %lld unreadable, %lld bad data, %lld "
               "outside); %lld of %lld %s lit, %lld samples; %lld fits (%lld failed, %lld "
               "anisotropic skipped as isotropic, %lld channel fits merged); noise floor %.4g%s; "
               "beam sigma %s; %.1f s, peak memory %.0f MiB -> %s\n",
               static_cast<long long>(summary.frames),
               static_cast<long long>(summary.frames_used),
               static_cast<long long>(summary.frames_superseded),
               static_cast<long long>(skipped),
               static_cast<long long>(summary.frames_no_spot),
               static_cast<long long>(summary.frames_multiple_spots),
               static_cast<long long>(summary.frames_saturated_blob),
               static_cast<long long>(summary.frames_unreadable),
               static_cast<long long>(summary.frames_bad_data),
               static_cast<long long>(summary.frames_outside),
               static_cast<long long>(summary.points),
               static_cast<long long>(summary.pixels),
               options.manifest.kind == SweepKind::kMesh ? "vertices" : "pixels",
               static_cast<long long>(summary.samples),
               static_cast<long long>(summary.fitting.fits),
               static_cast<long long>(summary.fitting.fits_failed),
               static_cast<long long>(summary.fitting.anisotropic_fits_skipped),
               static_cast<long long>(summary.fitting.channel_fits_merged),
               summary.noise_floor,
               summary.noise_floor_estimated ? " (estimated)" : "",
               beam_sigma.c_str(),
               summary.seconds,
               PeakMemoryMiB(),
               args.run_path.c_str());
  return kExitOk;
}

}  // namespace lucent
