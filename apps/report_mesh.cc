// `lucent report` for a mesh run (docs/mesh.md "Render and report"): the planar report's tables
// (Table 1 per variant, outcomes, held-out error, Fig. 3) with its maps drawn on the mesh by the
// rasteriser of nodes/mesh_render.h (logE, the texture rho, model order, slowest fall-off, the
// interpolated vertices), and the relit object against the sweep's truth/relight frames.
//
// Pictures: one view (DefaultMeshView, from +z) for every map, so they line up; each pixel's
// colour is the Gouraud-interpolated value, darkened by a Lambert term 0.55 + 0.45 |n . v| so
// the shape reads; grey where a corner has no value (a failed vertex, a NaN). Relit images are
// linear on one scale for model and truth. Scores are on the vertex frames, not the pictures:
// log RMS of ln(model / truth) over the vertices (and channels) whose truth lies between 3 noise
// floors and saturation, as docs/mesh.md's held-out error without the distance mask.

#include "apps/report_draw.h"
#include "nodes/mesh_render.h"
#include "nodes/predict.h"
#include "nodes/report_figures.h"
#include "storage/errors.h"
#include "storage/exr_io.h"
#include "storage/mesh_sweep.h"

#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#ifndef LUCENT_VERSION
#error "LUCENT_VERSION must be defined by the build (apps/CMakeLists.txt)"
#endif

namespace lucent::report {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// Size of every mesh picture in pixels.
constexpr int kMeshPictureWidth = 320;
constexpr int kMeshPictureHeight = 240;
// Maps are scaled between these quantiles of their values (the rest clip), as the planar maps.
constexpr double kMeshScaleQuantile = 0.98;

const cv::Scalar kGrey(190, 190, 190);

// The camera, its fragments and a shading factor per pixel, shared by every picture.
struct MeshCanvas {
  MeshView view;
  MeshFragments fragments;
  std::vector<float> shade;
};

MeshCanvas MakeCanvas(const TriangleMesh& mesh) {
  MeshCanvas c;
  c.view = DefaultMeshView(mesh, kMeshPictureWidth, kMeshPictureHeight);
  c.fragments = RasteriseFragments(mesh, c.view);
  const std::vector<Vec3> normals = VertexNormals(mesh);
  const Vec3 to_eye = Normalized(c.view.eye_mm - c.view.target_mm);
  c.shade.assign(c.fragments.triangle.size(), 1.0f);
  for (size_t k = 0; k < c.fragments.triangle.size(); ++k) {
    const int t = c.fragments.triangle[k];
    if (t < 0) continue;
    Vec3 n{0, 0, 0};
    for (int j = 0; j < 3; ++j)
      n = n + double(c.fragments.weight[k][j]) * normals[mesh.triangles[t][j]];
    c.shade[k] = static_cast<float>(0.55 + 0.45 * std::abs(Dot(Normalized(n), to_eye)));
  }
  return c;
}

// A scalar per vertex drawn in false colour with a title and a colour bar; grey = no value.
cv::Mat MeshMapPicture(const TriangleMesh& mesh,
                       const MeshCanvas& canvas,
                       const std::vector<double>& value,
                       double lo,
                       double hi,
                       int colormap,
                       const std::string& title,
                       const std::string& unit) {
  if (!(hi > lo)) hi = lo + 1.0;
  const MeshFragments& f = canvas.fragments;
  cv::Mat index(f.height, f.width, CV_8UC1, cv::Scalar(0));
  cv::Mat colour;
  std::vector<int> state(f.triangle.size(), 0);  // 0 background, 1 value, 2 no value
  for (int y = 0; y < f.height; ++y)
    for (int x = 0; x < f.width; ++x) {
      const size_t k = static_cast<size_t>(y) * f.width + x;
      const int t = f.triangle[k];
      if (t < 0) continue;
      double v = 0.0;
      for (int j = 0; j < 3; ++j) v += f.weight[k][j] * value[mesh.triangles[t][j]];
      if (!std::isfinite(v)) {
        state[k] = 2;
        continue;
      }
      state[k] = 1;
      index.at<uint8_t>(y, x) =
          static_cast<uint8_t>(std::lround(255.0 * std::clamp((v - lo) / (hi - lo), 0.0, 1.0)));
    }
  cv::applyColorMap(index, colour, colormap);
  for (int y = 0; y < f.height; ++y)
    for (int x = 0; x < f.width; ++x) {
      const size_t k = static_cast<size_t>(y) * f.width + x;
      cv::Vec3b& p = colour.at<cv::Vec3b>(y, x);
      if (state[k] == 0) {
        p = cv::Vec3b(255, 255, 255);
      } else {
        const cv::Scalar base = state[k] == 2 ? kGrey : cv::Scalar(p[0], p[1], p[2]);
        for (int c = 0; c < 3; ++c)
          p[c] = static_cast<uint8_t>(std::lround(base[c] * canvas.shade[k]));
      }
    }
  const int top = 30, left = 10;
  cv::Mat img(top + f.height + 28,
              std::max(left + f.width + 110, TextWidth(title, 0.45) + 2 * left),
              CV_8UC3,
              cv::Scalar(255, 255, 255));
  Text(img, title, left, 18, 0.45);
  colour.copyTo(img(cv::Rect(left, top, f.width, f.height)));
  DrawColourBar(img, left + f.width + 10, top, f.height, colormap, lo, hi, false);
  Text(
      img, unit + "   grey: no value; view from +z", left, top + f.height + 18, 0.38, {90, 90, 90});
  return img;
}

// The vertex outcomes as categories (each pixel takes its nearest corner's), with counts.
cv::Mat MeshStatusPicture(const TriangleMesh& mesh,
                          const MeshCanvas& canvas,
                          const VariantPoints& points,
                          const std::string& title) {
  static const cv::Scalar kColours[5] = {
      {215, 215, 215}, {90, 170, 60}, {40, 40, 220}, {0, 160, 250}, {40, 40, 40}};
  static const char* kNames[5] = {"not lit", "fitted", "failed", "interpolated", "no samples"};
  const std::vector<int64_t> counts = CountStatuses(points);
  const MeshFragments& f = canvas.fragments;
  const int top = 30, left = 10;
  cv::Mat img(top + std::max(f.height, 5 * 20) + 12,
              left + f.width + 170,
              CV_8UC3,
              cv::Scalar(255, 255, 255));
  Text(img, title, left, 18, 0.45);
  for (int y = 0; y < f.height; ++y)
    for (int x = 0; x < f.width; ++x) {
      const size_t k = static_cast<size_t>(y) * f.width + x;
      const int t = f.triangle[k];
      if (t < 0) continue;
      const auto& w = f.weight[k];
      const int j = static_cast<int>(std::max_element(w.begin(), w.end()) - w.begin());
      const int s = std::clamp(static_cast<int>(points.status[mesh.triangles[t][j]]), 0, 4);
      cv::Vec3b& p = img.at<cv::Vec3b>(top + y, left + x);
      for (int c = 0; c < 3; ++c)
        p[c] = static_cast<uint8_t>(std::lround(kColours[s][c] * canvas.shade[k]));
    }
  for (int s = 0; s < 5; ++s) {
    const int y = top + 20 * s;
    cv::rectangle(img, cv::Rect(left + f.width + 10, y, 14, 14), kColours[s], cv::FILLED);
    cv::rectangle(img, cv::Rect(left + f.width + 10, y, 14, 14), cv::Scalar(0, 0, 0), 1);
    Text(
        img, std::string(kNames[s]) + " " + std::to_string(counts[s]), left + f.width + 30, y + 11);
  }
  return img;
}

// A picture (ShadeFragments of a vertex frame) as linear RGB from 0 to `high`, white background.
cv::Mat LinearMeshPicture(const MeshCanvas& canvas, const Frame& img, double high) {
  cv::Mat out(img.height, img.width, CV_8UC3, cv::Scalar(255, 255, 255));
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < img.width; ++x) {
      if (canvas.fragments.triangle[static_cast<size_t>(y) * img.width + x] < 0) continue;
      for (int c = 0; c < 3; ++c) {
        const int ch = std::min(c, img.num_channels() - 1);
        const double t = std::clamp(img.at(x, y, ch) / high, 0.0, 1.0);
        out.at<cv::Vec3b>(y, x)[2 - c] = static_cast<uint8_t>(std::lround(255 * t));  // BGR
      }
    }
  return out;
}

// Model and truth of one light side by side on one linear scale: the 99th percentile of what
// the camera sees of both (a light behind the object leaves only the dim scattered light in
// view, which a scale from every vertex would show black).
cv::Mat RelitPairPicture(const TriangleMesh& mesh,
                         const MeshCanvas& canvas,
                         const Frame& model,
                         const Frame& truth,
                         const std::string& left_title,
                         const std::string& right_title,
                         const std::string& note) {
  const Frame model_img = ShadeFragments(mesh, canvas.fragments, model);
  const Frame truth_img = ShadeFragments(mesh, canvas.fragments, truth);
  std::vector<double> values;
  for (const Frame* f : {&model_img, &truth_img})
    for (float v : f->pixels)
      if (v > 0.0f && std::isfinite(v)) values.push_back(v);
  const double high = values.empty() ? 1.0 : Quantile(values, 0.99);
  const cv::Mat a = LinearMeshPicture(canvas, model_img, high);
  const cv::Mat b = LinearMeshPicture(canvas, truth_img, high);
  const int top = 30, gap = 14;
  cv::Mat img(top + a.rows + 28,
              std::max(10 + a.cols + gap + b.cols + 100,
                       10 + a.cols + gap + TextWidth(right_title, 0.45) + 10),
              CV_8UC3,
              cv::Scalar(255, 255, 255));
  a.copyTo(img(cv::Rect(10, top, a.cols, a.rows)));
  b.copyTo(img(cv::Rect(10 + a.cols + gap, top, b.cols, b.rows)));
  Text(img, left_title, 10, 18, 0.45);
  Text(img, right_title, 10 + a.cols + gap, 18, 0.45);
  cv::rectangle(img, cv::Rect(10, top, a.cols, a.rows), cv::Scalar(200, 200, 200), 1);
  cv::rectangle(
      img, cv::Rect(10 + a.cols + gap, top, b.cols, b.rows), cv::Scalar(200, 200, 200), 1);
  DrawColourBar(
      img, 10 + a.cols + gap + b.cols + 10, top, a.rows, cv::COLORMAP_BONE, 0.0, high, true);
  Text(img, note, 10, top + a.rows + 18, 0.38, {90, 90, 90});
  return img;
}

// ln(model / truth) RMS over the vertices and channels whose truth lies in [3 noise floors,
// saturation) (ComputeMeshHeldOutError without the distance mask), and the totals' ratio.
json ScoreVertexFrames(const TriangleMesh& mesh,
                       const Frame& model,
                       const Frame& truth,
                       const RunInfo& info) {
  HeldOutOptions options;
  options.noise_floor = info.noise_floor;
  options.saturation = info.saturation;
  const HeldOutError e = ComputeMeshHeldOutError(mesh, model, truth, -1, options);
  double model_sum = 0.0, truth_sum = 0.0;
  for (size_t i = 0; i < truth.pixels.size(); ++i) {
    if (std::isfinite(model.pixels[i])) model_sum += model.pixels[i];
    if (std::isfinite(truth.pixels[i])) truth_sum += truth.pixels[i];
  }
  return {{"log_rms", std::isfinite(e.overall.log_rms) ? json(e.overall.log_rms) : json()},
          {"total_ratio", truth_sum > 0.0 ? json(model_sum / truth_sum) : json()},
          {"scored", e.overall.num_scored},
          {"bad_predictions", e.overall.num_bad_prediction}};
}

std::vector<double> Values(const FieldMap& map) { return map.value; }

// The robust colour scale of a map (as the planar report's).
std::pair<double, double> ScaleOf(const std::vector<double>& v) {
  double lo = Quantile(v, 1.0 - kMeshScaleQuantile), hi = Quantile(v, kMeshScaleQuantile);
  if (!std::isfinite(lo)) return {0.0, 1.0};
  if (!(hi > lo)) hi = lo + std::max(1e-6, std::abs(lo) * 1e-3);
  return {lo, hi};
}

std::string JsonNum(const json& j, const char* format = "%.4f") {
  return j.is_number() ? Num(j.get<double>(), format) : "-";
}

}  // namespace

void WriteMeshReport(const RunFile& run,
                     const ReportArgs& args,
                     const fs::path& dir,
                     std::vector<std::string>* files) {
  const RunInfo& info = run.info();
  const std::vector<VariantSummary> summary = run.ReadSummary();
  const int nv = static_cast<int>(info.variants.size());
  const MeshRunGeometry& geometry = *run.info().mesh;
  const TriangleMesh& mesh = geometry.mesh;
  std::vector<VariantPoints> points;
  for (int v = 0; v < nv; ++v) points.push_back(ReadVariantPoints(run, v));
  const std::string best = BestVariant(run);
  const int best_index = run.VariantIndex(best);
  const int best_exp = BestExponentialVariant(info, summary);
  const MeshCanvas canvas = MakeCanvas(mesh);
  const std::array<Vec3, 2> bounds = Bounds(mesh);

  json report = {
      {"format", kReportFormat},
      {"lucent_version", LUCENT_VERSION},
      {"run", run.path()},
      {"kind", "mesh"},
      {"mesh",
       {{"vertices", mesh.num_vertices()},
        {"triangles", mesh.num_triangles()},
        {"mean_edge_mm", MeanEdgeLength(mesh)},
        {"bounds_mm", {bounds[0], bounds[1]}}}},
      {"field",
       {{"width", info.width},
        {"height", info.height},
        {"channels", info.channels},
        {"noise_floor", info.noise_floor},
        {"saturation", std::isfinite(info.saturation) ? json(info.saturation) : json()}}},
      {"view",
       {{"eye_mm", canvas.view.eye_mm},
        {"target_mm", canvas.view.target_mm},
        {"up", canvas.view.up},
        {"vertical_fov_deg", canvas.view.vertical_fov_deg},
        {"width", canvas.view.width},
        {"height", canvas.view.height}}},
      {"best_variant", best}};

  // Table 1 (per vertex: the lit points of a mesh run are its vertices).
  std::vector<Table1Row> rows;
  for (int v = 0; v < nv; ++v) rows.push_back(ComputeTable1Row(points[v], summary[v]));
  report["table1"] = Table1Json(rows);

  // Maps on the mesh.
  json maps = json::array();
  const auto add_map = [&](const std::string& name,
                           const std::string& file,
                           const std::string& title,
                           const std::string& unit,
                           const std::string& variant,
                           const std::vector<double>& value,
                           double lo,
                           double hi,
                           int colormap) {
    WritePng(dir, file, MeshMapPicture(mesh, canvas, value, lo, hi, colormap, title, unit), files);
    FieldMap m;
    m.width = static_cast<int>(value.size());
    m.height = 1;
    m.value = value;
    maps.push_back({{"name", name},
                    {"title", title},
                    {"unit", unit},
                    {"variant", variant},
                    {"file", file},
                    {"min", m.Min()},
                    {"max", m.Max()},
                    {"mean", m.Mean()},
                    {"scale", {lo, hi}},
                    {"values", value}});
  };
  std::vector<std::vector<double>> errors;
  std::vector<double> all_errors;
  for (int v = 0; v < nv; ++v) {
    errors.push_back(Values(LogErrorMap(points[v], -1)));
    all_errors.insert(all_errors.end(), errors.back().begin(), errors.back().end());
  }
  const double error_hi = std::max(Quantile(all_errors, kMeshScaleQuantile), 1e-6);
  for (int v = 0; v < nv; ++v)
    add_map("log_error",
            "logE_" + info.variants[v].name + ".png",
            "logE per vertex of " + info.variants[v].name + " (mean over channels)",
            "logE",
            info.variants[v].name,
            errors[v],
            0.0,
            std::isfinite(error_hi) ? error_hi : 1.0,
            cv::COLORMAP_INFERNO);
  if (run.HasTexture(best_index)) {
    const std::vector<double> rho = Values(TextureMeanMap(run.ReadTexture(best_index)));
    const auto [lo, hi] = ScaleOf(rho);
    add_map("texture",
            "texture.png",
            "modulation texture rho per vertex of " + best + " (Eq. 6)",
            "rho",
            best,
            rho,
            lo,
            hi,
            cv::COLORMAP_VIRIDIS);
  }
  if (best_exp >= 0) {
    const std::string& name = info.variants[best_exp].name;
    add_map("model_order",
            "order.png",
            "model order n of " + name + " (terms per profile)",
            "terms",
            name,
            Values(ModelOrderMap(points[best_exp])),
            0.0,
            info.variants[best_exp].max_terms,
            cv::COLORMAP_VIRIDIS);
    const std::vector<double> falloff = Values(SlowestFalloffMap(points[best_exp]));
    const auto [lo, hi] = ScaleOf(falloff);
    add_map("slowest_falloff",
            "falloff.png",
            "slowest fall-off min d_k of " + name,
            "1/mm",
            name,
            falloff,
            lo,
            hi,
            cv::COLORMAP_VIRIDIS);
  }
  report["maps"] = maps;

  WritePng(dir,
           "status.png",
           MeshStatusPicture(mesh, canvas, points[best_index], "vertex outcomes of " + best),
           files);
  json statuses = json::object();
  for (int v = 0; v < nv; ++v) {
    const std::vector<int64_t> c = CountStatuses(points[v]);
    std::vector<int> interpolated;
    for (int p = 0; p < static_cast<int>(points[v].status.size()); ++p)
      if (points[v].status[p] == PointStatus::kInterpolated) interpolated.push_back(p);
    statuses[info.variants[v].name] = {{"not_lit", c[0]},
                                       {"fitted", c[1]},
                                       {"failed", c[2]},
                                       {"interpolated", c[3]},
                                       {"no_samples", c[4]},
                                       {"interpolated_vertices", interpolated}};
  }
  report["statuses"] = {{"file", "status.png"}, {"variant", best}, {"counts", statuses}};

  // Fig. 3 of the best variant: the samples of the best, median and worst vertex against the
  // chord distance from their light.
  json fig3 = json::array();
  for (const Fig3Choice& choice : ChooseFig3Points(LogErrorMap(points[best_index], -1))) {
    const Fig3Point f =
        ComputeFig3Point(choice, run.ReadPointSamples(choice.point), points, best_index);
    Fig3Point shown = f;
    shown.curves.clear();
    for (const Fig3Curve& c : f.curves)
      if (c.variant == best || c.dipole) shown.curves.push_back(c);
    const std::string file = "fig3_" + choice.label + ".png";
    WritePng(dir,
             file,
             Fig3Picture(shown,
                         info.channels,
                         "Fig. 3, " + choice.label + " vertex of " + best + ": vertex " +
                             std::to_string(f.point)),
             files);
    fig3.push_back({{"label", choice.label},
                    {"variant", best},
                    {"vertex", f.point},
                    {"log_error", f.log_error},
                    {"file", file},
                    {"samples", {{"r_mm", f.samples.r_mm}, {"value", f.samples.value}}}});
  }
  report["fig3"] = fig3;

  // The sweep's truth: relit frames and held-out lasers.
  const SweepState sweep = CheckSweep(args.sweep_dir, info);
  const fs::path truth_dir = fs::path(args.sweep_dir) / "truth";
  json relight = {{"available", false}, {"note", sweep.note}, {"lights", json::array()}};
  if (sweep.usable && !fs::exists(truth_dir / "relight.csv")) {
    relight["note"] = "the sweep has no truth/relight.csv";
  } else if (sweep.usable) {
    try {
      const std::vector<RelightRow> lights = ReadRelightCsv((truth_dir / "relight.csv").string());
      std::vector<FittedField> fields;
      for (int v = 0; v < nv; ++v) fields.push_back(LoadFittedField(run, info.variants[v].name));
      const Vec3 to_eye = canvas.view.eye_mm - canvas.view.target_mm;
      json out = json::array();
      for (const RelightRow& row : lights) {
        char name[32];
        std::snprintf(name, sizeof name, "%04d", row.id);
        const std::string path = (truth_dir / "relight" / (std::string(name) + ".exr")).string();
        const Frame truth = ReadExrFrame(path, info.channels);
        if (truth.width != mesh.num_vertices() || truth.height != 1)
          throw DataError(path + ": " + std::to_string(truth.width) + "x" +
                          std::to_string(truth.height) + " frame, the mesh has " +
                          std::to_string(mesh.num_vertices()) + " vertices (N x 1 expected)");
        const bool behind = Dot(row.light.position_mm - canvas.view.target_mm, to_eye) < 0.0;
        json light = {{"id", row.id},
                      {"position_mm", row.light.position_mm},
                      {"power", row.light.power},
                      {"where", behind ? "behind" : "front/side"},
                      {"variants", json::array()}};
        Frame best_frame;
        for (int v = 0; v < nv; ++v) {
          MeshRenderStats stats;
          const Frame model = RelightMesh(mesh, fields[v], row.light, {}, &stats);
          json score = ScoreVertexFrames(mesh, model, truth, info);
          score["variant"] = info.variants[v].name;
          score["self_fraction"] = stats.self_fraction;
          light["variants"].push_back(score);
          if (v == best_index) {
            best_frame = model;
            light["log_rms"] = score["log_rms"];
          }
        }
        const std::string file = "relight_" + std::string(name) + ".png";
        WritePng(dir,
                 file,
                 RelitPairPicture(mesh,
                                  canvas,
                                  best_frame,
                                  truth,
                                  "model " + best + ", light " + std::to_string(row.id) + " (" +
                                      (behind ? "behind" : "front/side") + ")",
                                  "truth/relight/" + std::string(name) + ".exr",
                                  "log RMS " + JsonNum(light["log_rms"]) +
                                      " over the vertices; frame units, one linear scale, view "
                                      "from +z"),
                 files);
        light["file"] = file;
        out.push_back(light);
      }
      relight["lights"] = out;
      relight["available"] = true;
      relight["note"] =
          "each variant's relight against the sweep's noise-free truth/relight frames: log RMS of "
          "ln(model / truth) over the vertices between 3 noise floors and saturation, and the "
          "ratio of the totals";
    } catch (const std::exception& e) {
      relight["lights"] = json::array();
      relight["note"] = std::string("the relit truth cannot be scored: ") + e.what();
    }
  }
  report["relight"] = relight;

  json heldout = {{"available", false}, {"note", sweep.note}, {"variants", json::array()}};
  if (sweep.usable && !fs::exists(truth_dir / "heldout.csv")) {
    heldout["note"] = "the sweep has no truth/heldout.csv";
  } else if (sweep.usable) {
    HeldOutOptions options;
    options.noise_floor = info.noise_floor;
    options.saturation = info.saturation;
    try {
      for (int v = 0; v < nv; ++v) {
        const HeldOutSummary h = EvaluateMeshHeldOut(
            mesh, LoadFittedField(run, info.variants[v].name), args.sweep_dir, options);
        heldout["variants"].push_back({{"variant", info.variants[v].name},
                                       {"log_rms", h.log_rms},
                                       {"channel_log_rms", h.channel_log_rms},
                                       {"frames", h.frames},
                                       {"scored", h.num_scored},
                                       {"bad_predictions", h.num_bad_prediction}});
      }
      heldout["available"] = true;
      heldout["note"] =
          "docs/mesh.md: against the sweep's noise-free held-out vertex frames, over the vertices "
          "between 3 noise floors and saturation and at least 1.5 mean edge lengths from the laser";
    } catch (const std::exception& e) {
      heldout["variants"] = json::array();
      heldout["note"] = std::string("the held-out frames cannot be scored: ") + e.what();
    }
  }
  report["heldout"] = heldout;

  report["provenance"] = ProvenanceJson(run, args.sweep_dir);
  WriteReportJson(dir, &report, files);

  std::ostringstream h;
  HtmlHead(h, run.path());
  h << "<h1>Lucent report (mesh run)</h1>\n<p>Run file <code>" << Html(run.path())
    << "</code>: " << mesh.num_vertices() << " vertices, " << mesh.num_triangles()
    << " triangles, mean edge " << Num(MeanEdgeLength(mesh)) << " mm, channels";
  for (const std::string& c : info.channels) h << " " << Html(c);
  h << ", noise floor " << Num(info.noise_floor) << ". Best variant: <b>" << Html(best)
    << "</b>. Lucent " << LUCENT_VERSION << ". The same numbers are in "
    << "<a href=\"report.json\">report.json</a>.</p>\n";
  h << "<h2>Table 1: mean logE per variant</h2>\n<p class=\"note\">logE of SPEC.md &sect;4 per "
       "lit vertex, the mean over the vertices; &ldquo;interpolated&rdquo; vertices had no "
       "stable fit and were filtered out and interpolated from their mesh neighbours (the "
       "paper's Section 5).</p>\n<table><tr><th>variant</th>";
  for (const std::string& c : info.channels) h << "<th>" << Html(c) << "</th>";
  h << "<th>fitted</th><th>interpolated</th><th>failed</th><th>no samples</th><th>terms</th>"
       "<th>ms/vertex</th></tr>\n";
  for (const Table1Row& r : rows) {
    h << "<tr><td>" << Html(r.spec.name) << "</td>";
    for (double e : r.summary.mean_log_error) h << "<td>" << Num(e, "%.4f") << "</td>";
    h << "<td>" << r.summary.num_fitted << "</td><td>" << r.summary.num_interpolated << "</td><td>"
      << r.summary.num_failed << "</td><td>" << r.summary.num_no_samples << "</td><td>"
      << Num(r.summary.mean_num_terms, "%.2f") << "</td><td>" << Num(r.summary.ms_per_point, "%.2f")
      << "</td></tr>\n";
  }
  h << "</table>\n<h2>Held-out error</h2>\n";
  if (heldout["available"].get<bool>()) {
    h << "<p class=\"note\">" << Html(heldout["note"].get<std::string>())
      << ": RMS of ln(prediction / truth).</p>\n<table><tr><th>variant</th><th>all</th>";
    for (const std::string& c : info.channels) h << "<th>" << Html(c) << "</th>";
    h << "<th>scored</th></tr>\n";
    for (const json& v : heldout["variants"]) {
      h << "<tr><td>" << Html(v["variant"].get<std::string>()) << "</td><td>"
        << JsonNum(v["log_rms"]) << "</td>";
      for (const json& e : v["channel_log_rms"]) h << "<td>" << JsonNum(e) << "</td>";
      h << "<td>" << v["scored"].get<int64_t>() << "</td></tr>\n";
    }
    h << "</table>\n";
  } else {
    h << "<p class=\"note\">None: " << Html(heldout["note"].get<std::string>()) << ".</p>\n";
  }
  const auto figure = [&](const std::string& file, const std::string& caption) {
    h << "<figure><img src=\"" << Html(file) << "\" alt=\"" << Html(caption)
      << "\"><figcaption class=\"note\">" << Html(caption) << "</figcaption></figure>\n";
  };
  h << "<h2>Relit by point lights: model against truth</h2>\n";
  if (relight["available"].get<bool>()) {
    h << "<p class=\"note\">" << Html(relight["note"].get<std::string>()) << ".</p>\n"
      << "<table><tr><th>light</th><th>where</th><th>variant</th><th>log RMS</th>"
         "<th>total / truth</th><th>vertex values</th></tr>\n";
    for (const json& l : relight["lights"])
      for (const json& v : l["variants"])
        h << "<tr><td>" << l["id"].get<int>() << "</td><td>" << Html(l["where"].get<std::string>())
          << "</td><td>" << Html(v["variant"].get<std::string>()) << "</td><td>"
          << JsonNum(v["log_rms"]) << "</td><td>" << JsonNum(v["total_ratio"]) << "</td><td>"
          << v["scored"].get<int64_t>() << "</td></tr>\n";
    h << "</table>\n";
    for (const json& l : relight["lights"])
      figure(l["file"],
             "left: the relight of " + best + "; right: truth (light " +
                 std::to_string(l["id"].get<int>()) + ", " + l["where"].get<std::string>() + ")");
  } else {
    h << "<p class=\"note\">None: " << Html(relight["note"].get<std::string>()) << ".</p>\n";
  }
  h << "<h2>Maps on the mesh</h2>\n";
  for (const json& m : maps) figure(m["file"], m["title"]);
  figure("status.png",
         "vertex outcomes of " + best +
             " (interpolated: filtered out and interpolated from its "
             "mesh neighbours)");
  h << "<h2>Fig. 3: samples and models at chosen vertices</h2>\n<p class=\"note\">The samples "
       "of the vertex (dots) against the chord distance from its light, the fitted model of "
    << Html(best) << " (solid) and the dipoles (dashed).</p>\n";
  for (const json& f : fig3) figure(f["file"], f["label"].get<std::string>() + " logE vertex");
  h << "<h2>Provenance</h2>\n<table>";
  HtmlProvenanceRows(h, report["provenance"]);
  h << "</table>\n";
  h << "<h3>Sweep";
  if (!args.sweep_dir.empty()) h << " " << Html(args.sweep_dir);
  h << "</h3>\n<details><summary>its fingerprint</summary><pre>" << Html(info.sweep_fingerprint)
    << "</pre></details>\n<h3>Fit config</h3>\n<pre>" << Html(info.config_fingerprint)
    << "</pre>\n</body></html>\n";
  std::ofstream out(dir / "report.html");
  out << h.str();
  if (!out) throw DataError((dir / "report.html").string() + ": cannot be written");
}

}  // namespace lucent::report
