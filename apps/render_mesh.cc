// `lucent render` on a mesh run: relit pictures, coloured PLY meshes and held-out vertex frames
// (apps/render_mesh.h).

#include "apps/render_mesh.h"

#include "apps/cli_util.h"
#include "apps/commands.h"
#include "nodes/mesh_render.h"
#include "nodes/predict.h"
#include "storage/errors.h"
#include "storage/exr_io.h"
#include "storage/mesh_sweep.h"
#include "storage/ply.h"

#include <tbb/task_arena.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

namespace lucent {
namespace {

namespace fs = std::filesystem;

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// The camera of the options: --view's eye (and target, default the centre of the bounds), --up,
// --fov, --size; without --view the default view of nodes/mesh_render.h.
MeshView ViewOf(const RenderArgs& args, const TriangleMesh& mesh) {
  int width = 0, height = 0;
  ParseImageSize(args.size, &width, &height);
  MeshView view = DefaultMeshView(mesh, width, height);
  std::vector<double> v;
  ParseNumberList(args.up, 3, 3, &v);
  view.up = {v[0], v[1], v[2]};
  if (args.fov_deg != view.vertical_fov_deg) {
    // Keep the default framing: move the eye so the bounding sphere still fits.
    const double old_t = std::tan(0.5 * view.vertical_fov_deg * M_PI / 180.0);
    const double new_t = std::tan(0.5 * args.fov_deg * M_PI / 180.0);
    view.eye_mm = view.target_mm + (old_t / new_t) * (view.eye_mm - view.target_mm);
    view.vertical_fov_deg = args.fov_deg;
  }
  if (!args.view.empty()) {
    ParseNumberList(args.view, 3, 6, &v);
    view.eye_mm = {v[0], v[1], v[2]};
    if (v.size() == 6) view.target_mm = {v[3], v[4], v[5]};
  }
  return view;
}

// The files of one light: the vertex frame, its picture and the coloured mesh.
struct Relit {
  int id = 0;
  Frame vertex_frame;
  Frame image;
  std::vector<std::array<uint8_t, 3>> colours;
};

std::string Numbered(int id, const char* suffix) {
  char name[32];
  std::snprintf(name, sizeof name, "%04d%s", id, suffix);
  return name;
}

void MakeDirectory(const std::string& dir) {
  std::error_code ec;
  if (fs::exists(dir, ec) && !fs::is_directory(dir, ec))
    throw DataError(dir + ": exists and is not a directory");
  fs::create_directories(dir, ec);
  if (ec) throw DataError(dir + ": cannot create directory: " + ec.message());
}

// When the list lies in a synthetic sweep's truth/ (truth/relight.csv, truth/heldout.csv) and its
// frames are there too (truth/SUBDIR/NNNN.exr), prints each frame's log RMS against them and the
// pooled one (docs/mesh.md's held-out error; lit vertex -1: no distance mask). Prints nothing
// without them; a truth frame that cannot be read or has another size is said and skipped.
void PrintAgainstTruth(const std::string& list_path,
                       const std::string& subdir,
                       const std::vector<std::pair<int, const Frame*>>& frames,
                       const std::vector<int>& lit_vertex,
                       const TriangleMesh& mesh,
                       const RunInfo& info) {
  const fs::path dir = fs::path(list_path).parent_path() / subdir;
  for (const auto& [id, frame] : frames)
    if (!fs::exists(dir / Numbered(id, ".exr"))) return;
  HeldOutOptions options;
  options.noise_floor = info.noise_floor;
  options.saturation = info.saturation;
  double sum_sq = 0.0;
  int64_t scored = 0;
  for (size_t k = 0; k < frames.size(); ++k) {
    const std::string path = (dir / Numbered(frames[k].first, ".exr")).string();
    try {
      const Frame truth = ReadExrFrame(path, info.channels);
      if (truth.width != mesh.num_vertices() || truth.height != 1)
        throw DataError(path + ": not N x 1 for " + std::to_string(mesh.num_vertices()) +
                        " vertices");
      const HeldOutError e =
          ComputeMeshHeldOutError(mesh, *frames[k].second, truth, lit_vertex[k], options);
      std::fprintf(stderr,
                   "render: %04d against %s: log RMS %.4f over %lld vertex values\n",
                   frames[k].first,
                   path.c_str(),
                   e.overall.log_rms,
                   static_cast<long long>(e.overall.num_scored));
      if (e.overall.num_scored > 0) {
        sum_sq += e.overall.log_rms * e.overall.log_rms * e.overall.num_scored;
        scored += e.overall.num_scored;
      }
    } catch (const DataError& e) {
      std::fprintf(stderr, "render: %04d not scored: %s\n", frames[k].first, e.what());
    }
  }
  if (scored > 0)
    std::fprintf(stderr,
                 "render: against %s/: log RMS %.4f pooled over %lld vertex values\n",
                 dir.string().c_str(),
                 std::sqrt(sum_sq / scored),
                 static_cast<long long>(scored));
}

int Usage(const std::string& what) {
  PrintError("render", what);
  return kExitUsage;
}

}  // namespace

bool HasMeshOnlyOption(const RenderArgs& args, std::string* option) {
  const RenderArgs defaults;
  const std::pair<bool, const char*> checks[] = {{!args.light.empty(), "--light"},
                                                 {!args.relight_path.empty(), "--relight"},
                                                 {!args.view.empty(), "--view"},
                                                 {args.up != defaults.up, "--up"},
                                                 {args.fov_deg != defaults.fov_deg, "--fov"},
                                                 {args.size != defaults.size, "--size"}};
  for (const auto& [given, name] : checks)
    if (given) {
      *option = name;
      return true;
    }
  return false;
}

int RunMeshRender(const RenderArgs& args, const RunFile& run) {
  if (!args.spot_px.empty())
    return Usage(
        "--spot: " + args.run_path +
        " is a mesh run; use --spots with vertex rows (id,vertex,x_mm,y_mm,z_mm) or --light");
  if (args.diffuse || !args.pattern_path.empty())
    return Usage(std::string(args.diffuse ? "--diffuse" : "--pattern") + ": " + args.run_path +
                 " is a mesh run, which has no image field to light; use --light X,Y,Z[,POWER] or "
                 "--relight LIST.csv");
  const MeshRunGeometry& geometry = *run.info().mesh;
  const TriangleMesh& mesh = geometry.mesh;
  const MeshView view = ViewOf(args, mesh);
  std::string why;
  if (!view.Check(&why)) return Usage(why);
  const FittedField field = LoadFittedField(run, args.variant);
  MeshRenderOptions options;
  options.relative_cutoff = args.cutoff;
  tbb::task_arena arena(args.threads > 0 ? args.threads : tbb::task_arena::automatic);
  const auto start = std::chrono::steady_clock::now();
  const auto seconds = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  const auto relight = [&](int id, const PointLight& light, MeshRenderStats* stats) {
    Relit r;
    r.id = id;
    arena.execute([&] { r.vertex_frame = RelightMesh(mesh, field, light, options, stats); });
    r.image = RasteriseMesh(mesh, r.vertex_frame, view);
    r.colours = VertexColours(r.vertex_frame);
    return r;
  };

  if (!args.light.empty()) {
    std::vector<double> v;
    ParseNumberList(args.light, 3, 4, &v);
    const PointLight light{{v[0], v[1], v[2]}, v.size() == 4 ? v[3] : 1.0};
    MeshRenderStats stats;
    const Relit r = relight(0, light, &stats);
    if (EndsWith(args.out_path, ".ply")) {
      WritePly(args.out_path, mesh, r.colours);
    } else {
      WriteExrFrame(args.out_path, r.image, ExrPixelType::kFloat);
    }
    std::fprintf(stderr,
                 "render: light %s on %d vertices with variant %s -> %s: %lld sources (%lld lit "
                 "vertices without a model light nothing), %lld pairs evaluated, %lld skipped, "
                 "self term %.1f %%, %.3f s\n",
                 args.light.c_str(),
                 mesh.num_vertices(),
                 field.variant.name.c_str(),
                 args.out_path.c_str(),
                 static_cast<long long>(stats.sources),
                 static_cast<long long>(stats.lit_without_model),
                 static_cast<long long>(stats.pairs_evaluated),
                 static_cast<long long>(stats.pairs_skipped),
                 100.0 * stats.self_fraction,
                 seconds());
    return kExitOk;
  }

  if (!args.relight_path.empty()) {
    const std::vector<RelightRow> rows = ReadRelightCsv(args.relight_path);
    std::vector<Relit> all;
    for (const RelightRow& row : rows) all.push_back(relight(row.id, row.light, nullptr));
    MakeDirectory(args.out_path);
    for (const Relit& r : all) {
      const fs::path dir(args.out_path);
      WriteExrFrame((dir / Numbered(r.id, ".exr")).string(), r.vertex_frame, ExrPixelType::kFloat);
      WriteExrFrame((dir / Numbered(r.id, "_image.exr")).string(), r.image, ExrPixelType::kFloat);
      WritePly((dir / Numbered(r.id, ".ply")).string(), mesh, r.colours);
    }
    std::fprintf(stderr,
                 "render: %zu lights on %d vertices with variant %s -> %s/ (NNNN.exr vertex "
                 "frames, NNNN_image.exr %dx%d, NNNN.ply), %.3f s\n",
                 all.size(),
                 mesh.num_vertices(),
                 field.variant.name.c_str(),
                 args.out_path.c_str(),
                 view.width,
                 view.height,
                 seconds());
    std::vector<std::pair<int, const Frame*>> scored;
    for (const Relit& r : all) scored.emplace_back(r.id, &r.vertex_frame);
    PrintAgainstTruth(
        args.relight_path, "relight", scored, std::vector<int>(all.size(), -1), mesh, run.info());
    return kExitOk;
  }

  // --spots: held-out laser positions at vertices.
  const std::vector<MeshLightRow> rows =
      ReadMeshLightsCsv(args.spots_path, "id", mesh.num_vertices());
  std::vector<std::pair<int, Frame>> frames;
  for (const MeshLightRow& row : rows)
    frames.emplace_back(row.frame, PredictMeshHeldOut(mesh, field, row.vertex, options));
  MakeDirectory(args.out_path);
  for (const auto& [id, frame] : frames)
    WriteExrFrame(
        (fs::path(args.out_path) / Numbered(id, ".exr")).string(), frame, ExrPixelType::kFloat);
  std::fprintf(stderr,
               "render: %zu held-out vertex frames with variant %s -> %s/\n",
               frames.size(),
               field.variant.name.c_str(),
               args.out_path.c_str());
  std::vector<std::pair<int, const Frame*>> scored;
  std::vector<int> lit;
  for (size_t k = 0; k < frames.size(); ++k) {
    scored.emplace_back(frames[k].first, &frames[k].second);
    lit.push_back(rows[k].vertex);
  }
  PrintAgainstTruth(args.spots_path, "heldout", scored, lit, mesh, run.info());
  return kExitOk;
}

}  // namespace lucent
