#pragma once

// `lucent render RUN.h5 --spot X,Y --out IMG.exr` and `--spots LIST.csv --out DIR`: the frame a
// fitted model predicts for a laser spot (nodes/predict.h), in the sweep's frame units, size and
// channels. `--diffuse` and `--pattern IRR.exr`: the response to uniform unit irradiance or to an
// irradiance image (nodes/render.h), with a relative cut-off (`--cutoff`).
// A mesh run (docs/mesh.md "Render and report", apps/render_mesh.h): `--light X,Y,Z[,POWER]
// --out IMG.exr|OBJ.ply`, `--relight LIST.csv --out DIR` and `--spots heldout.csv --out DIR`.
// `lucent export RUN.h5 spots|params|texture`: the run file's contents as CSV and EXR maps.

#include <cmath>
#include <string>
#include <vector>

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
  // Mesh runs: a point light "X,Y,Z[,POWER]" in mm (power in laser powers, default 1).
  std::string light;
  // Mesh runs: point lights as truth/relight.csv (id,x_mm,y_mm,z_mm,power) into a directory.
  std::string relight_path;
  // Mesh runs, the camera of the pictures: "EYE_X,EYE_Y,EYE_Z[,TARGET_X,TARGET_Y,TARGET_Z]" in mm
  // (default: from +z framing the mesh; target default: the centre of its bounds).
  std::string view;
  // Mesh runs: the picture's up direction "X,Y,Z".
  std::string up = "0,1,0";
  // Mesh runs: vertical field of view in degrees.
  double fov_deg = 30.0;
  // Mesh runs: picture size "WIDTHxHEIGHT" in pixels.
  std::string size = "320x240";
  // Output image, or directory with --spots.
  std::string out_path;
  // Model variant; empty picks the one with the lowest error.
  std::string variant;
  // --diffuse/--pattern: skip pairs where the model fell below this fraction of its value at the
  // smallest sampled distance (RenderOptions::relative_cutoff); 0 keeps every pair.
  double cutoff = 1e-4;
  // --diffuse/--pattern: worker threads; 0 uses every core.
  int threads = 0;

  // Explains in `why` and returns false when an option cannot work.
  bool Check(std::string* why) const {
    if (!CheckNotEmpty(run_path, "RUN.h5", why) || !CheckNotEmpty(out_path, "--out", why)) {
      return false;
    }
    if (!(cutoff >= 0.0 && cutoff < 1.0)) {
      *why = "--cutoff: must be in [0, 1), got " + std::to_string(cutoff);
      return false;
    }
    if (threads < 0) {
      *why = "--threads: must be 0 (every core) or more, got " + std::to_string(threads);
      return false;
    }
    const int lights = !spot_px.empty() + !spots_path.empty() + diffuse + !pattern_path.empty() +
                       !light.empty() + !relight_path.empty();
    if (lights != 1) {
      *why = "give exactly one of --spot, --spots, --diffuse, --pattern, --light, --relight";
      return false;
    }
    std::vector<double> numbers;
    if (!light.empty() && (!ParseNumberList(light, 3, 4, &numbers) ||
                           (numbers.size() == 4 && !(numbers[3] > 0.0)))) {
      *why = "--light: expected X,Y,Z[,POWER] in mm with POWER > 0 (e.g. 0,0,-60,2), got '" +
             light + "'";
      return false;
    }
    if (!view.empty() && (!ParseNumberList(view, 3, 6, &numbers) ||
                          (numbers.size() != 3 && numbers.size() != 6))) {
      *why = "--view: expected EYE_X,EYE_Y,EYE_Z[,TARGET_X,TARGET_Y,TARGET_Z] in mm, got '" +
             view + "'";
      return false;
    }
    if (!ParseNumberList(up, 3, 3, &numbers)) {
      *why = "--up: expected X,Y,Z, got '" + up + "'";
      return false;
    }
    if (!(fov_deg > 0.0 && fov_deg < 179.0)) {
      *why = "--fov: must be in (0, 179) degrees, got " + std::to_string(fov_deg);
      return false;
    }
    int width = 0, height = 0;
    if (!ParseImageSize(size, &width, &height)) {
      *why = "--size: expected WIDTHxHEIGHT, each 1..8192 (e.g. 320x240), got '" + size + "'";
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
  // File to write (a directory for params).
  std::string out_path;
  // texture: the variant whose texture to write; empty picks the one with the lowest error.
  // params: only this variant; empty writes every variant.
  std::string variant;

  // Explains in `why` and returns false when an option cannot work.
  bool Check(std::string* why) const {
    return CheckNotEmpty(run_path, "RUN.h5", why) && CheckNotEmpty(out_path, "--out", why);
  }
};

// Exports with options that passed Check(); returns the exit status of SPEC.md §3.
int RunExportCommand(const ExportArgs& args);

}  // namespace lucent
