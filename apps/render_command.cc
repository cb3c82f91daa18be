// `lucent render` (spots) and `lucent export` (spots, texture): read a run file, predict or
// convert, write files that are never left half-written.

#include "apps/render_command.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "apps/commands.h"
#include "nodes/predict.h"
#include "storage/errors.h"
#include "storage/exr_io.h"
#include "storage/run_file.h"
#include "storage/spots_csv.h"

namespace lucent {
namespace {

// Writes text to `path` through a temporary file in the same folder and a rename.
void WriteTextAtomically(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".partial";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << text;
    out.flush();
    if (!out) throw DataError(path + ": cannot be written");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::filesystem::remove(tmp, ec);
    throw DataError(path + ": cannot be written (" + ec.message() + ")");
  }
}

int Fail(const std::string& name, const std::string& what, int status) {
  PrintError(name, what);
  return status;
}

}  // namespace

int RunRenderCommand(const RenderArgs& args) {
  if (args.diffuse) return Fail("render", "--diffuse: not built yet (issue 5)", kExitUsage);
  if (!args.pattern_path.empty())
    return Fail("render", "--pattern: not built yet (issue 5)", kExitUsage);
  try {
    const RunFile run = RunFile::OpenReadOnly(args.run_path);
    if (!args.variant.empty() && run.VariantIndex(args.variant) < 0) {
      std::string has;
      for (const VariantSpec& s : run.info().variants) has += (has.empty() ? "" : ", ") + s.name;
      return Fail("render",
                  "--variant: " + args.run_path + " has no variant '" + args.variant +
                      "' (has: " + has + ")",
                  kExitUsage);
    }
    const FittedField field = LoadFittedField(run, args.variant);
    if (!args.spot_px.empty()) {
      double x = 0.0, y = 0.0;
      ParseSpotPx(args.spot_px, &x, &y);
      WriteExrFrame(args.out_path, PredictSpot(field, x, y), ExrPixelType::kFloat);
      std::fprintf(stderr,
                   "render: spot %s with variant %s -> %s\n",
                   args.spot_px.c_str(),
                   field.variant.name.c_str(),
                   args.out_path.c_str());
      return kExitOk;
    }
    const std::vector<SpotRow> rows = ReadSpotsCsv(args.spots_path);
    std::error_code ec;
    std::filesystem::create_directories(args.out_path, ec);
    if (ec) return Fail("render", args.out_path + ": cannot create directory: " + ec.message(), 1);
    for (const SpotRow& row : rows) {
      char name[16];
      std::snprintf(name, sizeof name, "%04d.exr", row.id);
      WriteExrFrame((std::filesystem::path(args.out_path) / name).string(),
                    PredictSpot(field, row.x_px, row.y_px),
                    ExrPixelType::kFloat);
    }
    std::fprintf(stderr,
                 "render: %zu spots with variant %s -> %s/\n",
                 rows.size(),
                 field.variant.name.c_str(),
                 args.out_path.c_str());
    return kExitOk;
  } catch (const DataError& e) {
    return Fail("render", e.what(), kExitBadData);
  } catch (const ConfigError& e) {
    return Fail("render", e.what(), kExitUsage);
  }
}

int RunExportCommand(const ExportArgs& args) {
  if (args.what == "params") return Fail("export", "params: not built yet (issue 5)", kExitUsage);
  try {
    const RunFile run = RunFile::OpenReadOnly(args.run_path);
    const RunInfo& info = run.info();
    if (args.what == "texture") {
      if (!run.HasTexture())
        return Fail("export", args.run_path + ": holds no texture yet (the fit did not finish)", 1);
      const TextureMap t = run.ReadTexture();
      Frame frame = Frame::Zeros(t.width, t.height, info.channels);
      for (size_t i = 0; i < t.rho.size(); ++i) frame.pixels[i] = static_cast<float>(t.rho[i]);
      WriteExrFrame(args.out_path, frame, ExrPixelType::kFloat);
      std::fprintf(stderr, "export: texture %dx%d -> %s\n", t.width, t.height, args.out_path.c_str());
      return kExitOk;
    }
    const std::vector<FrameRecord> frames = run.ReadFrames();
    std::vector<char> used(frames.size(), 0);
    if (run.HasSelection())
      for (int32_t f : run.ReadSelection())
        if (f >= 0 && f < static_cast<int32_t>(used.size())) used[f] = 1;
    std::ostringstream csv;
    csv.precision(9);
    csv << "frame,x_px,y_px,status\n";
    for (const FrameRecord& f : frames) {
      std::string status = ToString(f.status);
      if (f.status == FrameStatus::kSpot) {
        const bool inside = f.spot_x_px >= 0 && f.spot_y_px >= 0 && f.spot_x_px < info.width &&
                            f.spot_y_px < info.height;
        status = used[f.index] ? "used" : (inside ? "superseded" : "outside");
        if (!run.HasSelection()) status = "detected";
      }
      csv << f.index << ",";
      if (std::isfinite(f.spot_x_px)) csv << f.spot_x_px;
      csv << ",";
      if (std::isfinite(f.spot_y_px)) csv << f.spot_y_px;
      csv << "," << status << "\n";
    }
    WriteTextAtomically(args.out_path, csv.str());
    std::fprintf(stderr, "export: %zu frames -> %s\n", frames.size(), args.out_path.c_str());
    return kExitOk;
  } catch (const DataError& e) {
    return Fail("export", e.what(), kExitBadData);
  }
}

}  // namespace lucent
