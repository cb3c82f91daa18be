#pragma once

// The drawing and file helpers of `lucent report` (defined in apps/report_command.cc) that the
// mesh report (apps/report_mesh.cc) shares, so both pages look and behave alike.

#include "apps/report_command.h"
#include "nodes/report_figures.h"
#include "storage/run_file.h"
#include "storage/sweep_manifest.h"

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include <filesystem>
#include <ostream>
#include <string>
#include <vector>

namespace lucent::report {

// "%.3g" of a number; "-" for NaN.
std::string Num(double v, const char* format = "%.3g");
// Text at (x, y) (baseline) in the report's font.
void Text(cv::Mat& img,
          const std::string& text,
          int x,
          int y,
          double scale = 0.4,
          const cv::Scalar& colour = cv::Scalar(0, 0, 0));
int TextWidth(const std::string& text, double scale = 0.4);
// The q-quantile of the finite values (NaN when none).
double Quantile(std::vector<double> values, double q);
// A vertical colour bar of `colormap` (top = high) with its low, middle and high labels.
void DrawColourBar(cv::Mat& img,
                   int x,
                   int y,
                   int h,
                   int colormap,
                   double lo,
                   double hi,
                   bool clipped_top,
                   bool clipped_bottom = false);
// Writes a picture into dir/name and appends name to files; DataError when it cannot.
void WritePng(const std::filesystem::path& dir,
              const std::string& name,
              const cv::Mat& img,
              std::vector<std::string>* files);
// The paper's Fig. 3: samples against distance on a log scale, the chosen model solid and the
// dipoles dashed over them.
cv::Mat Fig3Picture(const Fig3Point& f,
                    const std::vector<std::string>& channels,
                    const std::string& title);
// Text escaped for HTML.
std::string Html(const std::string& text);

// The exponential variant with the lowest mean logE over its channels (the maps of terms and
// fall-offs show it); -1 when the run has none.
int BestExponentialVariant(const RunInfo& info, const std::vector<VariantSummary>& summary);
// report["table1"]: one record per variant (the paper's Table 1 and its counts).
nlohmann::json Table1Json(const std::vector<Table1Row>& rows);
// report["provenance"]: the sweep, fingerprints, version, commits, counters, frames per status.
nlohmann::json ProvenanceJson(const RunFile& run, const std::string& sweep_dir);
// Adds report.json and report.html to `files`, stores the list in report["files"] and writes
// dir/report.json; DataError when it cannot.
void WriteReportJson(const std::filesystem::path& dir,
                     nlohmann::json* report,
                     std::vector<std::string>* files);
// The provenance table's rows (counters, frames per status, commits) of ProvenanceJson's record.
void HtmlProvenanceRows(std::ostream& h, const nlohmann::json& provenance);
// The page's head and style, up to and including <body>.
void HtmlHead(std::ostream& h, const std::string& run_path);

// The state of the optional --sweep: usable (readable and the run's own), or why not.
struct SweepState {
  bool usable = false;
  std::string note;
  SweepManifest manifest;
};

SweepState CheckSweep(const std::string& sweep_dir, const RunInfo& info);

// The whole report of a mesh run (tables, maps drawn on the mesh, relit pictures against the
// sweep's truth, held-out errors), report.json and report.html, into `dir`
// (apps/report_mesh.cc).
void WriteMeshReport(const RunFile& run,
                     const ReportArgs& args,
                     const std::filesystem::path& dir,
                     std::vector<std::string>* files);

}  // namespace lucent::report
