// `lucent render` (spots, diffuse, pattern) and `lucent export` (spots, params, texture): read a
// run file, predict or convert, write files that are never left half-written.

#include "apps/render_command.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>
#include <stdexcept>
#include <utility>
#include <vector>

#include "apps/commands.h"
#include "apps/render_mesh.h"
#include "nodes/predict.h"
#include "nodes/render.h"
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

// Reads an irradiance image for --pattern: the field's channels when it has them all, else its
// only channel; CheckIrradiance then checks size and values (DataError naming the file).
Frame ReadIrradiance(const std::string& path, const FittedField& field) {
  const ExrHeaderInfo header = ReadExrHeader(path);
  bool has_all = true;
  for (const std::string& c : field.channels) {
    bool found = false;
    for (const std::string& h : header.channels) found = found || h == c;
    has_all = has_all && found;
  }
  if (!has_all && header.channels.size() != 1) {
    std::string has, want;
    for (const std::string& c : header.channels) has += (has.empty() ? "" : ", ") + c;
    for (const std::string& c : field.channels) want += (want.empty() ? "" : ", ") + c;
    throw DataError(path + ": irradiance needs one channel or the field's channels " + want +
                    " (has " + has + ")");
  }
  const Frame frame =
      ReadExrFrame(path, has_all ? field.channels : std::vector<std::string>{header.channels[0]});
  CheckIrradiance(field, frame, path);
  return frame;
}

// --diffuse and --pattern: render, write, print the one-line summary.
int RenderLight(const RenderArgs& args, const FittedField& field) {
  RenderOptions options;
  options.relative_cutoff = args.cutoff;
  options.threads = args.threads;
  const auto start = std::chrono::steady_clock::now();
  RenderStats stats;
  Frame out;
  if (args.diffuse) {
    out = RenderDiffuse(field, options, &stats);
  } else {
    out = RenderPattern(field, ReadIrradiance(args.pattern_path, field), options, &stats);
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  WriteExrFrame(args.out_path, out, ExrPixelType::kFloat);
  const int64_t pairs = stats.pairs_evaluated + stats.pairs_skipped;
  char radius[96];
  if (std::isfinite(stats.cutoff_radius_mm_max))
    std::snprintf(radius,
                  sizeof radius,
                  "<= %.3g mm, mean %.3g mm",
                  stats.cutoff_radius_mm_max,
                  stats.cutoff_radius_mm_mean);
  else
    std::snprintf(radius, sizeof radius, "none");
  std::fprintf(stderr,
               "render: %s %dx%d with variant %s -> %s: %lld lit points (%lld borrow a "
               "neighbour's model), %lld pairs evaluated, %lld skipped (%.1f %%; cut-off %g, "
               "radius %s), self term %.1f %%, %.3f s\n",
               args.diffuse ? "diffuse" : args.pattern_path.c_str(),
               field.width,
               field.height,
               field.variant.name.c_str(),
               args.out_path.c_str(),
               static_cast<long long>(stats.lit_points),
               static_cast<long long>(stats.borrowed_points),
               static_cast<long long>(stats.pairs_evaluated),
               static_cast<long long>(stats.pairs_skipped),
               pairs > 0 ? 100.0 * stats.pairs_skipped / pairs : 0.0,
               args.cutoff,
               radius,
               100.0 * stats.self_fraction,
               seconds);
  return kExitOk;
}

// One EXR map per quantity of one variant (docs/run-file.md, `lucent export --help`).
std::vector<std::pair<std::string, Frame>> ParamMaps(const RunFile& run, int v) {
  const RunInfo& info = run.info();
  const VariantSpec& spec = info.variants[v];
  const int W = info.width, H = info.height;
  const std::vector<std::string> one = {"Y"};
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const std::vector<PointStatus> statuses = run.ReadPointStatuses(v);
  std::vector<PointResult> results(statuses.size());
  for (size_t p = 0; p < statuses.size(); ++p)
    if (statuses[p] != PointStatus::kNotDone)
      results[p] = run.ReadPointResult(v, static_cast<int>(p));
  std::vector<std::pair<std::string, Frame>> maps;
  auto add = [&](const std::string& name, const std::vector<std::string>& channels, auto value) {
    Frame f = Frame::Zeros(W, H, channels);
    for (int p = 0; p < W * H; ++p)
      for (int ch = 0; ch < f.num_channels(); ++ch)
        f.pixels[static_cast<size_t>(p) * f.num_channels() + ch] =
            static_cast<float>(value(results[p], ch));
    maps.emplace_back(name, std::move(f));
  };
  auto has_model = [](const PointResult& r) { return HasModel(r); };
  if (spec.kind == VariantKind::kExponential) {
    const std::vector<std::string>& channels = spec.shared_falloff ? one : info.channels;
    for (int l = 0; l < spec.num_segments; ++l) {
      const std::string seg = "_seg" + std::to_string(l);
      for (int k = 0; k < spec.max_terms; ++k) {
        auto term = [&](bool scale) {
          return [&, scale, k, l](const PointResult& r, int ch) {
            if (!has_model(r) || r.model.profiles.empty()) return 0.0;
            const ExpProfile& prof = r.model.Profile(ch, l);
            if (k >= prof.num_terms()) return 0.0;
            return scale ? prof.c[k] : prof.falloff_per_mm[k];
          };
        };
        const std::string suffix = std::to_string(k + 1) + seg;
        add(std::string("c") + suffix, channels, term(true));
        add(std::string("d") + suffix, channels, term(false));
      }
      add("n" + seg, channels, [&, l](const PointResult& r, int ch) {
        return has_model(r) && !r.model.profiles.empty() ? r.model.Profile(ch, l).num_terms() : 0;
      });
    }
    if (spec.shared_falloff)
      add("scale", info.channels, [&](const PointResult& r, int ch) {
        return has_model(r) && ch < static_cast<int>(r.model.channel_scale.size())
                   ? r.model.channel_scale[ch]
                   : 0.0;
      });
  } else {
    // One map per dipole field, 0 where the point holds no dipole.
    auto dipole = [](auto get) {
      return [get](const PointResult& r, int ch) {
        return ch < static_cast<int>(r.dipole.size()) ? get(r.dipole[ch]) : 0.0;
      };
    };
    add("sigma_s", info.channels, dipole([](const DipoleParams& d) {
          return d.medium.sigma_s_per_mm;
        }));
    add("sigma_a", info.channels, dipole([](const DipoleParams& d) {
          return d.medium.sigma_a_per_mm;
        }));
    add("eta", info.channels, dipole([](const DipoleParams& d) { return d.medium.eta; }));
    add("log_scale", info.channels, dipole([](const DipoleParams& d) { return d.log_scale; }));
  }
  add("status", one, [](const PointResult& r, int) { return static_cast<int>(r.status); });
  add("log_error", info.channels, [&](const PointResult& r, int ch) {
    return ch < static_cast<int>(r.log_error.size()) ? r.log_error[ch] : nan;
  });
  const TextureMap t = run.ReadTexture(v);
  Frame rho = Frame::Zeros(W, H, info.channels);
  for (size_t i = 0; i < t.rho.size() && i < rho.pixels.size(); ++i)
    rho.pixels[i] = static_cast<float>(t.rho[i]);
  maps.emplace_back("rho", std::move(rho));
  return maps;
}

// `export params`: every map of every (or the chosen) variant is computed before anything is
// written, so a bad run file leaves nothing behind.
int ExportParams(const ExportArgs& args, const RunFile& run) {
  std::vector<int> variants;
  if (!args.variant.empty()) {
    const int v = run.VariantIndex(args.variant);
    if (v < 0) throw DataError(args.run_path + ": no model variant '" + args.variant + "'");
    variants.push_back(v);
  } else {
    for (int v = 0; v < static_cast<int>(run.info().variants.size()); ++v) variants.push_back(v);
  }
  std::vector<std::pair<std::string, std::vector<std::pair<std::string, Frame>>>> all;
  for (int v : variants) all.emplace_back(run.info().variants[v].name, ParamMaps(run, v));
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::exists(args.out_path, ec) && !fs::is_directory(args.out_path, ec))
    throw DataError(args.out_path + ": exists and is not a directory");
  int files = 0;
  for (const auto& [name, maps] : all) {
    const fs::path dir = fs::path(args.out_path) / name;
    fs::create_directories(dir, ec);
    if (ec) throw DataError(dir.string() + ": cannot create directory: " + ec.message());
    for (const auto& [map, frame] : maps) {
      WriteExrFrame((dir / (map + ".exr")).string(), frame, ExrPixelType::kFloat);
      ++files;
    }
  }
  std::fprintf(stderr,
               "export: params of %zu variant%s, %d maps -> %s/\n",
               all.size(),
               all.size() == 1 ? "" : "s",
               files,
               args.out_path.c_str());
  return kExitOk;
}

}  // namespace

int RunRenderCommand(const RenderArgs& args) {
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
    if (run.IsMeshRun()) {
      try {
        return RunMeshRender(args, run);
      } catch (const std::invalid_argument& e) {
        throw DataError(args.run_path + ": " + e.what());
      }
    }
    std::string mesh_option;
    if (HasMeshOnlyOption(args, &mesh_option))
      return Fail("render",
                  mesh_option + ": only for a mesh run; " + args.run_path +
                      " is planar (use --spot, --spots, --diffuse or --pattern)",
                  kExitUsage);
    const FittedField field = LoadFittedField(run, args.variant);
    if (args.diffuse || !args.pattern_path.empty()) return RenderLight(args, field);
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
  try {
    const RunFile run = RunFile::OpenReadOnly(args.run_path);
    const RunInfo& info = run.info();
    if (!args.variant.empty() && run.VariantIndex(args.variant) < 0) {
      std::string has;
      for (const VariantSpec& s : info.variants) has += (has.empty() ? "" : ", ") + s.name;
      return Fail("export",
                  "--variant: " + args.run_path + " has no variant '" + args.variant +
                      "' (has: " + has + ")",
                  kExitUsage);
    }
    if (args.what == "params") return ExportParams(args, run);
    if (args.what == "texture") {
      const std::string name = args.variant.empty() ? BestVariant(run) : args.variant;
      const int v = run.VariantIndex(name);
      if (v < 0 || !run.HasTexture(v))
        return Fail("export", args.run_path + ": holds no texture yet (the fit did not finish)", 1);
      const TextureMap t = run.ReadTexture(v);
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
    // SPEC.md's four columns, then the frame's name and, for a skipped frame, why (quoted).
    csv << "frame,x_px,y_px,status,name,reason\n";
    auto quoted = [](const std::string& text) {
      std::string q = "\"";
      for (char c : text) q += c == '"' ? std::string("\"\"") : std::string(1, c);
      return q + "\"";
    };
    // Status: the frames table's (an `outside` frame's spot was detected beyond the frame), or
    // for a spot found in the frame used, superseded or outside (the field).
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
      csv << "," << status << "," << quoted(f.name) << "," << quoted(f.reason) << "\n";
    }
    WriteTextAtomically(args.out_path, csv.str());
    std::fprintf(stderr, "export: %zu frames -> %s\n", frames.size(), args.out_path.c_str());
    return kExitOk;
  } catch (const DataError& e) {
    return Fail("export", e.what(), kExitBadData);
  }
}

}  // namespace lucent
