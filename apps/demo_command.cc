// `lucent demo`: synth -> fit -> held-out error -> report, through the commands' own code.

#include "apps/demo_command.h"

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "apps/commands.h"
#include "apps/fit_command.h"
#include "apps/report_command.h"
#include "apps/synth_command.h"
#include "nodes/mesh_render.h"
#include "nodes/predict.h"
#include "storage/errors.h"
#include "storage/exr_io.h"
#include "storage/run_file.h"
#include "storage/spots_csv.h"

namespace lucent {
namespace {

// A log-scaled 8-bit picture of a frame (its first three channels, or one as grey): values from
// `low` to `high` over 0..255, enlarged `zoom` times with square pixels.
cv::Mat LogPicture(const Frame& f, double low, double high, int zoom) {
  cv::Mat out(f.height, f.width, CV_8UC3);
  const double a = std::log(low), b = std::log(high);
  for (int y = 0; y < f.height; ++y)
    for (int x = 0; x < f.width; ++x)
      for (int c = 0; c < 3; ++c) {
        const int ch = std::min(c, f.num_channels() - 1);
        const double v = std::max<double>(f.at(x, y, ch), low);
        const double t = std::clamp((std::log(v) - a) / (b - a), 0.0, 1.0);
        out.at<cv::Vec3b>(y, x)[2 - c] = static_cast<uint8_t>(std::lround(255 * t));  // BGR
      }
  cv::Mat big;
  cv::resize(out, big, {}, zoom, zoom, cv::INTER_NEAREST);
  return big;
}

// A held-out spot: its noise-free truth, the best variant's prediction and |ln ratio| (0 to
// 0.3, false colour; grey where the truth is below 3 noise floors), side by side, so a reader
// sees what was fitted and how well.
void WritePicture(const FittedField& field,
                  const std::string& sweep,
                  double noise_floor,
                  const std::string& path) {
  // The held-out spot nearest the field's centre.
  const std::vector<SpotRow> spots = ReadSpotsCsv(sweep + "/truth/heldout.csv");
  SpotRow spot = spots[0];
  for (const SpotRow& s : spots)
    if (std::hypot(s.x_px - 0.5 * field.width, s.y_px - 0.5 * field.height) <
        std::hypot(spot.x_px - 0.5 * field.width, spot.y_px - 0.5 * field.height))
      spot = s;
  char name[16];
  std::snprintf(name, sizeof name, "%04d.exr", spot.id);
  const Frame truth = ReadExrFrame(sweep + "/truth/heldout/" + name, field.channels);
  const Frame predicted = PredictSpot(field, spot.x_px, spot.y_px);
  float high = 0.0f;
  for (float v : truth.pixels) high = std::max(high, v);
  const double low = std::max(3.0 * noise_floor, 1e-4 * high);
  const int zoom = std::max(1, 256 / std::max(field.width, field.height));
  cv::Mat ratio(field.height, field.width, CV_8UC1);
  cv::Mat unscored(field.height, field.width, CV_8UC1, cv::Scalar(0));
  for (int y = 0; y < field.height; ++y)
    for (int x = 0; x < field.width; ++x) {
      double e = 0.0;
      int n = 0;
      for (int ch = 0; ch < truth.num_channels(); ++ch) {
        const double t = truth.at(x, y, ch), p = predicted.at(x, y, ch);
        if (t > low && p > 0.0) {
          e += std::abs(std::log(p / t));
          ++n;
        }
      }
      ratio.at<uint8_t>(y, x) =
          static_cast<uint8_t>(std::lround(255 * std::clamp(n ? e / n / 0.3 : 0.0, 0.0, 1.0)));
      unscored.at<uint8_t>(y, x) = n == 0 ? 255 : 0;
    }
  cv::Mat ratio_colour, ratio_big;
  cv::applyColorMap(ratio, ratio_colour, cv::COLORMAP_INFERNO);
  ratio_colour.setTo(cv::Scalar(96, 96, 96), unscored);  // grey: below 3 noise floors
  cv::resize(ratio_colour, ratio_big, {}, zoom, zoom, cv::INTER_NEAREST);
  const cv::Mat gap(ratio_big.rows, 8, CV_8UC3, cv::Scalar(255, 255, 255));
  cv::Mat row;
  cv::hconcat(std::vector<cv::Mat>{LogPicture(truth, low, high, zoom),
                                   gap,
                                   LogPicture(predicted, low, high, zoom),
                                   gap,
                                   ratio_big},
              row);
  if (!cv::imwrite(path, row)) throw DataError(path + ": cannot be written");
}

}  // namespace

int RunDemo(const DemoArgs& args) {
  const auto start = std::chrono::steady_clock::now();
  std::error_code ec;
  std::filesystem::create_directories(args.out_dir, ec);
  if (ec) {
    PrintError("demo", args.out_dir + ": cannot create directory: " + ec.message());
    return kExitBadData;
  }
  const std::string sweep = (std::filesystem::path(args.out_dir) / "sweep").string();
  const std::string run_path = (std::filesystem::path(args.out_dir) / "run.h5").string();

  SynthArgs synth;
  synth.scene_path = args.scene_path;
  synth.out_dir = sweep;
  synth.seed = args.seed;
  synth.threads = args.threads;
  synth.force = true;
  if (const int status = RunSynthCommand(synth); status != kExitOk) return status;

  FitArgs fit;
  fit.sweep_dir = sweep;
  fit.run_path = run_path;
  fit.threads = args.threads;
  if (const int status = RunFitCommand(fit); status != kExitOk) return status;

  nlohmann::json variants = nlohmann::json::array();
  try {
    const RunFile run = RunFile::OpenReadOnly(run_path);
    const RunInfo& info = run.info();
    const std::vector<VariantSummary> summary = run.ReadSummary();
    HeldOutOptions options;
    options.noise_floor = info.noise_floor;
    options.saturation = info.saturation;
    std::printf("Held-out error (SPEC.md section 4): each variant predicts the sweep's held-out "
                "spots, scored against their noise-free truth\n\n");
    std::printf("| %-14s | %9s |", "variant", "held-out");
    for (const std::string& c : info.channels) std::printf(" %8s |", c.c_str());
    std::printf(" %7s |\n|%s|%s|", "scored", std::string(16, '-').c_str(), std::string(11, '-').c_str());
    for (size_t c = 0; c < info.channels.size(); ++c) std::printf("%s|", std::string(10, '-').c_str());
    std::printf("%s|\n", std::string(9, '-').c_str());
    for (size_t v = 0; v < info.variants.size(); ++v) {
      const FittedField field = LoadFittedField(run, info.variants[v].name);
      // A mesh scene's held-out lasers are vertex frames (docs/mesh.md).
      const HeldOutSummary held =
          run.IsMeshRun() ? EvaluateMeshHeldOut(info.mesh->mesh, field, sweep, options)
                          : EvaluateHeldOut(field, sweep, options);
      std::printf("| %-14s | %9.4f |", info.variants[v].name.c_str(), held.log_rms);
      for (double e : held.channel_log_rms) std::printf(" %8.4f |", e);
      std::printf(" %7lld |\n", static_cast<long long>(held.num_scored));
      variants.push_back({{"variant", info.variants[v].name},
                          {"mean_log_error", summary[v].mean_log_error},
                          {"fitted", summary[v].num_fitted},
                          {"failed", summary[v].num_failed},
                          {"interpolated", summary[v].num_interpolated},
                          {"mean_terms", summary[v].mean_num_terms},
                          {"heldout_log_rms", held.log_rms},
                          {"heldout_channel_log_rms", held.channel_log_rms},
                          {"heldout_scored", held.num_scored}});
    }
    std::printf("\n");
    std::fflush(stdout);
    const std::string picture = (std::filesystem::path(args.out_dir) / "demo.png").string();
    if (!run.IsMeshRun()) {
      WritePicture(LoadFittedField(run, ""), sweep, info.noise_floor, picture);
      std::printf("Picture: %s (held-out spot: truth | prediction of %s | |ln ratio| 0..0.3)\n",
                  picture.c_str(),
                  BestVariant(run).c_str());
    }
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const std::filesystem::path json_path =
        std::filesystem::path(args.out_dir) / "demo_table.json";
    const std::string tmp = json_path.string() + ".tmp";
    {
      std::ofstream out(tmp);
      out << nlohmann::json{{"sweep", sweep},
                            {"run", run_path},
                            {"channels", info.channels},
                            {"width", info.width},
                            {"height", info.height},
                            {"noise_floor", info.noise_floor},
                            {"variants", variants},
                            {"seconds", seconds}}
                 .dump(2)
          << "\n";
      if (!out) throw DataError(tmp + ": cannot be written");
    }
    std::filesystem::rename(tmp, json_path);
    // Last, the report a newcomer opens (its path is the last line on stdout).
    ReportArgs report;
    report.run_path = run_path;
    report.out_dir = (std::filesystem::path(args.out_dir) / "report").string();
    report.sweep_dir = sweep;
    if (const int status = RunReportCommand(report); status != kExitOk) return status;
    if (run.IsMeshRun()) {
      // The mesh's picture is the report's: the object relit from behind, model | truth.
      std::filesystem::copy_file(std::filesystem::path(report.out_dir) / "relight_0000.png",
                                 picture,
                                 std::filesystem::copy_options::overwrite_existing);
      std::printf("Picture: %s (the object lit from behind: model | Monte Carlo truth)\n",
                  picture.c_str());
    }
    std::fprintf(stderr,
                 "demo: synth + fit + held-out check + report in %.1f s -> %s\n",
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(),
                 args.out_dir.c_str());
  } catch (const DataError& e) {
    PrintError("demo", e.what());
    return kExitBadData;
  } catch (const std::filesystem::filesystem_error& e) {
    PrintError("demo", e.what());
    return kExitBadData;
  }
  return kExitOk;
}

}  // namespace lucent
