#pragma once

// `lucent render RUN.h5 --spot X,Y --out IMG.exr` and `--spots LIST.csv --out DIR`: the frame a
// fitted model predicts for a laser spot (nodes/predict.h), in the sweep's frame units, size and
// channels. `--diffuse` and `--pattern` belong to issue 5 and say so.

#include <string>

#include "apps/cli_util.h"

namespace lucent {

// Options of `lucent render`.
struct RenderArgs {
  // Run file written by `lucent fit`.
  std::string run_path;
  // One laser spot "X,Y" in pixels.
  std::string spot_px;
  // CSV of spots (`id,x_px,y_px`) to render into a directory.
  std::string spots_path;
  // Predict uniform illumination instead of a spot.
  bool diffuse = false;
  // Incident irradiance image to predict the response to.
  std::string pattern_path;
  // Output image, or directory with --spots.
  std::string out_path;
  // Model variant; empty picks the one with the lowest error.
  std::string variant;

  // Explains in `why` and returns false when an option cannot work.
  bool Check(std::string* why) const {
    if (!CheckNotEmpty(run_path, "RUN.h5", why) || !CheckNotEmpty(out_path, "--out", why)) {
      return false;
    }
    const int lights = !spot_px.empty() + !spots_path.empty() + diffuse + !pattern_path.empty();
    if (lights != 1) {
      *why = "give exactly one of --spot, --spots, --diffuse, --pattern";
      return false;
    }
    double x_px = 0.0;
    double y_px = 0.0;
    if (!spot_px.empty() && !ParseSpotPx(spot_px, &x_px, &y_px)) {
      *why = "--spot: expected X,Y in pixels (e.g. 120.5,64), got '" + spot_px + "'";
      return false;
    }
    return true;
  }
};

// Renders with options that passed Check(); returns the exit status of SPEC.md §3.
int RunRenderCommand(const RenderArgs& args);

// Options of `lucent export`.
struct ExportArgs {
  // Run file written by `lucent fit`.
  std::string run_path;
  // What to export: spots (CSV), params or texture (EXR maps).
  std::string what;
  // File to write.
  std::string out_path;

  // Explains in `why` and returns false when an option cannot work.
  bool Check(std::string* why) const {
    return CheckNotEmpty(run_path, "RUN.h5", why) && CheckNotEmpty(out_path, "--out", why);
  }
};

// Exports with options that passed Check(); returns the exit status of SPEC.md §3.
int RunExportCommand(const ExportArgs& args);

}  // namespace lucent
