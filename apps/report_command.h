#pragma once

// `lucent report RUN.h5 --out DIR [--sweep SWEEP]` (issue 5, SPEC.md §3): a self-contained
// directory with report.html, report.json (the same figures as numbers) and the PNG pictures the
// page shows. The figures come from nodes/report_figures.h; this file draws them with OpenCV and
// writes the page.
//
// The run file does not name its sweep (the sweep fingerprint holds frame names and sizes, not a
// path), so the parts that need the frames — the measured counterpart of the diffuse render (the
// sum of the frames the selection chose, one per lit pixel) and the held-out errors — use
// --sweep, checked against the fingerprint; without it, or when that sweep is gone or is not the
// run's, the report says so in their place and is still written.
//
// What is left in DIR: the report is built in a fresh hidden directory beside DIR and moved
// into place only when complete, so a refused or failed report leaves DIR as it was. An existing
// DIR is accepted when it is empty or holds a previous report (its report.json names the files
// it wrote: those are replaced, anything else is kept); a DIR with other files and no report of
// ours is refused, so foreign files are never overwritten.

#include <string>

namespace lucent {

// Options of `lucent report`.
struct ReportArgs {
  // Run file written by `lucent fit`.
  std::string run_path;
  // Directory that receives the HTML page, report.json and the pictures.
  std::string out_dir;
  // The run's sweep directory, for the measured frames and held-out errors; empty: none.
  std::string sweep_dir;

  // Explains in `why` and returns false when an option cannot work.
  bool Check(std::string* why) const;
};

// Writes the report of a run file with options that passed Check(); returns the exit status of
// SPEC.md §3 (1 for a run file that is missing, not ours or unfinished, or a DIR that holds
// foreign files).
int RunReportCommand(const ReportArgs& args);

// The format tag of report.json.
inline constexpr const char* kReportFormat = "lucent-report/1";

}  // namespace lucent
