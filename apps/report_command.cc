// `lucent report`: the figures of nodes/report_figures.h drawn as PNG with OpenCV, an HTML page
// that shows them, and report.json with the same numbers (apps/report_command.h).
//
// Plots are drawn in C++ (cv::applyColorMap for the maps, cv::putText for axes and labels) rather
// than by a matplotlib script: the set-up stays at two commands with no Python packages, and
// the report is one step of the binary (docs/architecture.md).

#include "apps/report_command.h"

#include "apps/commands.h"
#include "apps/report_draw.h"
#include "graph/fit_run.h"
#include "nodes/predict.h"
#include "nodes/render.h"
#include "nodes/report_figures.h"
#include "storage/errors.h"
#include "storage/exr_io.h"
#include "storage/run_file.h"
#include "storage/sweep_manifest.h"

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <unistd.h>
#include <vector>

#ifndef LUCENT_VERSION
#error "LUCENT_VERSION must be defined by the build (apps/CMakeLists.txt)"
#endif

namespace lucent {
// Named (not anonymous) so that the mesh report (apps/report_mesh.cc) shares the drawing helpers
// of apps/report_draw.h.
namespace report {

namespace fs = std::filesystem;
using nlohmann::json;

// Pictures of maps are enlarged to about this many pixels along their longer side.
constexpr int kMapSidePx = 240;
// The anisotropy map is taken at this many pixel pitches from the lit point.
constexpr double kAnisotropyRadiusPx = 3.0;
// logE maps share one colour scale up to this quantile of all their values (the rest clip).
constexpr double kLogErrorScaleQuantile = 0.98;
// Maps other than logE are scaled from the (1 - q)- to the q-quantile of their values.
constexpr double kScaleQuantile = 0.98;

const cv::Scalar kWhite(255, 255, 255);
const cv::Scalar kBlack(0, 0, 0);
const cv::Scalar kNoValue(190, 190, 190);
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;

// "%.3g" of a number; "-" for NaN.
std::string Num(double v, const char* format) {
  if (!std::isfinite(v)) return "-";
  char text[32];
  std::snprintf(text, sizeof text, format, v);
  return text;
}

void Text(cv::Mat& img,
          const std::string& text,
          int x,
          int y,
          double scale,
          const cv::Scalar& colour) {
  cv::putText(img, text, {x, y}, kFont, scale, colour, 1, cv::LINE_AA);
}

int TextWidth(const std::string& text, double scale) {
  int baseline = 0;
  return cv::getTextSize(text, kFont, scale, 1, &baseline).width;
}

// The q-quantile of the finite values (NaN when none).
double Quantile(std::vector<double> values, double q) {
  values.erase(
      std::remove_if(values.begin(), values.end(), [](double v) { return !std::isfinite(v); }),
      values.end());
  if (values.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(values.begin(), values.end());
  return values[static_cast<size_t>(std::lround(q * (values.size() - 1)))];
}

// The colour scale of a map: its kScaleQuantile and 1 - kScaleQuantile quantiles, so that a few
// wild points (an unconstrained segment at the field's edge) do not wash out the rest; what
// lies outside is clipped and the colour bar says so.
struct Scale {
  double lo = 0.0;
  double hi = 1.0;
  bool clipped_bottom = false;
  bool clipped_top = false;
};

Scale RobustScale(const FieldMap& map) {
  Scale s;
  s.lo = Quantile(map.value, 1.0 - kScaleQuantile);
  s.hi = Quantile(map.value, kScaleQuantile);
  if (!std::isfinite(s.lo)) return Scale{};
  s.clipped_bottom = map.Min() < s.lo;
  s.clipped_top = map.Max() > s.hi;
  return s;
}

int Zoom(int width, int height) { return std::max(1, kMapSidePx / std::max(width, height)); }

// A vertical colour bar of `colormap` (top = high) with its low, middle and high labels.
void DrawColourBar(cv::Mat& img,
                   int x,
                   int y,
                   int h,
                   int colormap,
                   double lo,
                   double hi,
                   bool clipped_top,
                   bool clipped_bottom) {
  cv::Mat ramp(h, 1, CV_8UC1);
  for (int i = 0; i < h; ++i)
    ramp.at<uint8_t>(i, 0) =
        static_cast<uint8_t>(std::lround(255.0 * (h - 1 - i) / std::max(1, h - 1)));
  cv::Mat colour, wide;
  cv::applyColorMap(ramp, colour, colormap);
  cv::resize(colour, wide, {14, h}, 0, 0, cv::INTER_NEAREST);
  wide.copyTo(img(cv::Rect(x, y, 14, h)));
  cv::rectangle(img, cv::Rect(x, y, 14, h), kBlack, 1);
  Text(img, (clipped_top ? ">=" : "") + Num(hi), x + 18, y + 10);
  Text(img, Num(0.5 * (lo + hi)), x + 18, y + h / 2 + 4);
  Text(img, (clipped_bottom ? "<=" : "") + Num(lo), x + 18, y + h);
}

// A map in false colour with a title, a colour bar from lo to hi and a note; grey = no value.
cv::Mat MapPicture(const FieldMap& map,
                   double lo,
                   double hi,
                   int colormap,
                   const std::string& title,
                   const std::string& unit,
                   bool clipped_top = false,
                   bool clipped_bottom = false) {
  if (!(hi > lo)) hi = lo + 1.0;
  const int zoom = Zoom(map.width, map.height);
  const int mw = map.width * zoom, mh = map.height * zoom;
  cv::Mat index(map.height, map.width, CV_8UC1), none(map.height, map.width, CV_8UC1);
  for (int y = 0; y < map.height; ++y)
    for (int x = 0; x < map.width; ++x) {
      const double v = map.At(x, y);
      const double t = std::isfinite(v) ? std::clamp((v - lo) / (hi - lo), 0.0, 1.0) : 0.0;
      index.at<uint8_t>(y, x) = static_cast<uint8_t>(std::lround(255.0 * t));
      none.at<uint8_t>(y, x) = std::isfinite(v) ? 0 : 255;
    }
  cv::Mat colour, big;
  cv::applyColorMap(index, colour, colormap);
  colour.setTo(kNoValue, none);
  cv::resize(colour, big, {mw, mh}, 0, 0, cv::INTER_NEAREST);
  const int top = 30, left = 10;
  const int width = std::max(left + mw + 110, TextWidth(title, 0.45) + 2 * left);
  cv::Mat img(top + mh + 28, width, CV_8UC3, kWhite);
  Text(img, title, left, 18, 0.45);
  big.copyTo(img(cv::Rect(left, top, mw, mh)));
  DrawColourBar(img, left + mw + 10, top, mh, colormap, lo, hi, clipped_top, clipped_bottom);
  Text(img, unit + "   grey: no value", left, top + mh + 18, 0.38, {90, 90, 90});
  return img;
}

// The point statuses as categories with a legend and counts.
cv::Mat StatusPicture(const VariantPoints& points, const std::string& title) {
  static const cv::Scalar kColours[5] = {
      {215, 215, 215}, {90, 170, 60}, {40, 40, 220}, {0, 160, 250}, {40, 40, 40}};
  static const char* kNames[5] = {"not lit", "fitted", "failed", "interpolated", "no samples"};
  const std::vector<int64_t> counts = CountStatuses(points);
  const int zoom = Zoom(points.width, points.height);
  const int mw = points.width * zoom, mh = points.height * zoom;
  const int top = 30, left = 10;
  cv::Mat img(top + std::max(mh, 5 * 20) + 12, left + mw + 170, CV_8UC3, kWhite);
  Text(img, title, left, 18, 0.45);
  for (int y = 0; y < points.height; ++y)
    for (int x = 0; x < points.width; ++x) {
      const int s = std::clamp(static_cast<int>(points.status[y * points.width + x]), 0, 4);
      cv::rectangle(
          img, cv::Rect(left + x * zoom, top + y * zoom, zoom, zoom), kColours[s], cv::FILLED);
    }
  for (int s = 0; s < 5; ++s) {
    const int y = top + 20 * s;
    cv::rectangle(img, cv::Rect(left + mw + 10, y, 14, 14), kColours[s], cv::FILLED);
    cv::rectangle(img, cv::Rect(left + mw + 10, y, 14, 14), kBlack, 1);
    Text(img, std::string(kNames[s]) + " " + std::to_string(counts[s]), left + mw + 30, y + 11);
  }
  return img;
}

// The largest finite value of a frame (0 when none).
float FrameMax(const Frame& f) {
  float high = 0.0f;
  for (float v : f.pixels)
    if (std::isfinite(v)) high = std::max(high, v);
  return high;
}

// A linear RGB picture of a frame from 0 to `high` (a diffusely lit field varies by a factor of a
// few, which a log scale would hide), enlarged like the maps.
cv::Mat LinearRgb(const Frame& f, double high) {
  cv::Mat out(f.height, f.width, CV_8UC3);
  for (int y = 0; y < f.height; ++y)
    for (int x = 0; x < f.width; ++x)
      for (int c = 0; c < 3; ++c) {
        const int ch = std::min(c, f.num_channels() - 1);
        const double t = std::clamp(f.at(x, y, ch) / high, 0.0, 1.0);
        out.at<cv::Vec3b>(y, x)[2 - c] = static_cast<uint8_t>(std::lround(255 * t));  // BGR
      }
  cv::Mat big;
  const int zoom = Zoom(f.width, f.height);
  cv::resize(out, big, {f.width * zoom, f.height * zoom}, 0, 0, cv::INTER_NEAREST);
  return big;
}

// Two frames side by side on one linear scale, with a grey bar in frame units.
cv::Mat PairPicture(const Frame& left_frame,
                    const std::string& left_title,
                    const Frame& right_frame,
                    const std::string& right_title) {
  // One wild pixel must not darken the rest: the scale's top is the kScaleQuantile quantile.
  std::vector<double> values;
  for (const Frame* f : {&left_frame, &right_frame})
    for (float v : f->pixels)
      if (v > 0.0f) values.push_back(v);
  const double high = values.empty() ? 1.0 : Quantile(values, kScaleQuantile + 0.01);
  const bool clipped = std::max(FrameMax(left_frame), FrameMax(right_frame)) > high;
  const cv::Mat a = LinearRgb(left_frame, high), b = LinearRgb(right_frame, high);
  const int top = 30, gap = 14, h = std::max(a.rows, b.rows);
  const int width = std::max(10 + a.cols + gap + b.cols + 100,
                             10 + a.cols + gap + TextWidth(right_title, 0.45) + 10);
  cv::Mat img(top + h + 28, width, CV_8UC3, kWhite);
  a.copyTo(img(cv::Rect(10, top, a.cols, a.rows)));
  b.copyTo(img(cv::Rect(10 + a.cols + gap, top, b.cols, b.rows)));
  Text(img, left_title, 10, 18, 0.45);
  Text(img, right_title, 10 + a.cols + gap, 18, 0.45);
  DrawColourBar(
      img, 10 + a.cols + gap + b.cols + 10, top, h, cv::COLORMAP_BONE, 0.0, high, clipped);
  Text(img, "frame units, one scale for both, per channel", 10, top + h + 18, 0.38, {90, 90, 90});
  return img;
}

// The sum of a frame's values over pixels and channels.
double FrameSum(const Frame& f) {
  double sum = 0.0;
  for (float v : f.pixels) sum += v;
  return sum;
}

// A render scored against a truth image of the same size and channels (SPEC.md section 4's
// held-out metric applied to extended light): RMS over pixels and channels of ln(render /
// truth) where the truth lies above 3 noise floors (all positive pixels without one), and the
// ratio of the totals.
json ScoreAgainstTruth(const Frame& render, const Frame& truth, std::optional<double> noise_floor) {
  const double floor = 3.0 * noise_floor.value_or(0.0);
  double sum_sq = 0.0;
  int64_t scored = 0;
  for (size_t i = 0; i < truth.pixels.size(); ++i) {
    const double t = truth.pixels[i], r = render.pixels[i];
    if (!(t > floor) || !(r > 0.0) || !std::isfinite(r)) continue;
    const double l = std::log(r / t);
    sum_sq += l * l;
    ++scored;
  }
  return {{"log_rms", scored ? std::sqrt(sum_sq / scored) : -1.0},
          {"total_ratio", FrameSum(render) / FrameSum(truth)},
          {"scored", scored}};
}

// The BGR colour of a channel in plots: R red, G green, B blue, anything else dark grey.
cv::Scalar ChannelColour(const std::string& name, bool light) {
  cv::Scalar c = name == "R"   ? cv::Scalar(30, 30, 210)
                 : name == "G" ? cv::Scalar(30, 150, 30)
                 : name == "B" ? cv::Scalar(200, 60, 20)
                               : cv::Scalar(60, 60, 60);
  if (light)
    for (int i = 0; i < 3; ++i) c[i] = 0.45 * c[i] + 0.55 * 255;
  return c;
}

// The paper's Fig. 3: samples against distance on a log scale, the chosen model solid and the
// dipoles dashed over them.
cv::Mat Fig3Picture(const Fig3Point& f,
                    const std::vector<std::string>& channels,
                    const std::string& title) {
  const int W = 600, H = 400, L = 70, R = W - 170, T = 34, B = H - 46;
  cv::Mat img(H, W, CV_8UC3, kWhite);
  const int nc = f.samples.num_channels;
  double vmin = std::numeric_limits<double>::infinity(), vmax = 0.0, rmax = 0.0;
  for (int i = 0; i < f.samples.size(); ++i) {
    rmax = std::max(rmax, f.samples.r_mm[i]);
    for (int ch = 0; ch < nc; ++ch) {
      const double v = f.samples.value[i * nc + ch];
      if (v > 0.0) {
        vmin = std::min(vmin, v);
        vmax = std::max(vmax, v);
      }
    }
  }
  // The axes fit the samples; a model that leaves them is cut at the frame.
  if (!(vmax > 0.0)) vmax = 1.0;
  if (!(vmin < vmax)) vmin = vmax / 100.0;
  const double ytop = std::ceil(std::log10(vmax));
  const double ybot = std::max(std::floor(std::log10(vmin)), ytop - 8.0);
  if (!(rmax > 0.0)) rmax = 1.0;
  const auto px = [&](double r) { return L + static_cast<int>(std::lround((R - L) * r / rmax)); };
  const auto py = [&](double v) {
    const double t = (std::log10(v) - ybot) / (ytop - ybot);
    return B - static_cast<int>(std::lround((B - T) * std::clamp(t, -0.02, 1.02)));
  };
  Text(img, title, L, 20, 0.45);
  // Samples first, lightly, so the models stay readable over them.
  for (int i = 0; i < f.samples.size(); ++i)
    for (int ch = 0; ch < nc; ++ch) {
      const double v = f.samples.value[i * nc + ch];
      if (v > 0.0)
        cv::circle(img,
                   {px(f.samples.r_mm[i]), py(v)},
                   1,
                   ChannelColour(ch < static_cast<int>(channels.size()) ? channels[ch] : "", true),
                   cv::FILLED,
                   cv::LINE_AA);
    }
  for (const Fig3Curve& c : f.curves)
    for (size_t ch = 0; ch < c.value.size(); ++ch) {
      const cv::Scalar colour = ChannelColour(ch < channels.size() ? channels[ch] : "", false);
      for (size_t i = 1; i < f.r_mm.size(); ++i) {
        if (c.dipole && i % 2 == 0) continue;  // dashed
        const double v0 = c.value[ch][i - 1], v1 = c.value[ch][i];
        if (!(v0 > 0.0) || !(v1 > 0.0)) continue;
        const double l0 = std::log10(v0), l1 = std::log10(v1);
        if (std::max(l0, l1) > ytop || std::min(l0, l1) < ybot) continue;
        cv::line(img,
                 {px(f.r_mm[i - 1]), py(v0)},
                 {px(f.r_mm[i]), py(v1)},
                 colour,
                 c.dipole ? 1 : 2,
                 cv::LINE_AA);
      }
    }
  cv::rectangle(img, cv::Rect(L, T, R - L, B - T), kBlack, 1);
  for (int k = 0; k <= 4; ++k) {
    const double r = rmax * k / 4.0;
    cv::line(img, {px(r), B}, {px(r), B + 4}, kBlack);
    const std::string label = Num(r, "%.2g");
    Text(img, label, px(r) - TextWidth(label) / 2, B + 18);
  }
  const int step = ytop - ybot > 5 ? 2 : 1;
  for (int d = static_cast<int>(ybot); d <= static_cast<int>(ytop); d += step) {
    const int y = py(std::pow(10.0, d));
    cv::line(img, {L - 4, y}, {L, y}, kBlack);
    const std::string label = "1e" + std::to_string(d);
    Text(img, label, L - 8 - TextWidth(label), y + 4);
  }
  Text(img, "distance |xo - xi| (mm)", (L + R) / 2 - 70, H - 10);
  Text(img, "value", 8, T - 8);
  // Legend.
  int y = T + 10;
  for (size_t ch = 0; ch < channels.size(); ++ch, y += 18) {
    cv::circle(img, {R + 16, y - 4}, 3, ChannelColour(channels[ch], true), cv::FILLED);
    Text(img, "samples " + channels[ch], R + 26, y);
  }
  for (const Fig3Curve& c : f.curves) {
    y += 4;
    for (int x = 0; x < 20; x += c.dipole ? 6 : 20)
      cv::line(img,
               {R + 8 + x, y - 4},
               {R + 8 + std::min(20, x + (c.dipole ? 3 : 20)), y - 4},
               kBlack,
               c.dipole ? 1 : 2);
    Text(img, c.variant, R + 34, y);
    y += 16;
  }
  if (!f.log_error.empty()) {
    std::string e = "logE";
    for (double v : f.log_error) {
      e += ' ';  // not " " + Num(v): GCC 12 warns falsely (-Wrestrict) on that operator+
      e += Num(v);
    }
    Text(img, e, R + 8, y + 10, 0.38);
  }
  return img;
}

// Writes a picture into dir/name; DataError when it cannot.
void WritePng(const fs::path& dir,
              const std::string& name,
              const cv::Mat& img,
              std::vector<std::string>* files) {
  const std::string path = (dir / name).string();
  if (!cv::imwrite(path, img, {cv::IMWRITE_PNG_COMPRESSION, 9}))
    throw DataError(path + ": cannot be written");
  files->push_back(name);
}

std::string Html(const std::string& text) {
  std::string out;
  for (char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

json MapJson(const FieldMap& map,
             const std::string& name,
             const std::string& title,
             const std::string& unit,
             const std::string& variant,
             double lo,
             double hi,
             const std::string& file) {
  return {{"name", name},
          {"title", title},
          {"unit", unit},
          {"variant", variant},
          {"file", file},
          {"width", map.width},
          {"height", map.height},
          {"min", map.Min()},
          {"max", map.Max()},
          {"mean", map.Mean()},
          {"scale", {lo, hi}},
          {"values", map.value}};
}

SweepState CheckSweep(const std::string& sweep_dir, const RunInfo& info) {
  SweepState s;
  if (sweep_dir.empty()) {
    s.note = "no sweep given (lucent report RUN.h5 --out DIR --sweep SWEEP adds it)";
    return s;
  }
  if (!fs::is_directory(sweep_dir)) {
    s.note = "the sweep " + sweep_dir + " is gone (not a directory)";
    return s;
  }
  try {
    s.manifest = LoadSweepManifest(sweep_dir);
  } catch (const DataError& e) {
    s.note = std::string("the sweep cannot be read: ") + e.what();
    return s;
  }
  if (SweepFingerprint(sweep_dir, s.manifest) != info.sweep_fingerprint) {
    s.note = "the sweep " + sweep_dir + " is not this run's sweep (its fingerprint differs)";
    return s;
  }
  s.usable = true;
  return s;
}

// The diffusely lit render of the field (uniform unit irradiance, the paper's Fig. 5), or why
// there is none.
std::optional<Frame> DiffuseRender(const FittedField& field, RenderStats* stats, std::string* why) {
  try {
    return RenderDiffuse(field, RenderOptions{}, stats);
  } catch (const DataError& e) {
    *why = std::string("the diffuse render failed: ") + e.what();
  }
  return std::nullopt;
}

// The files a previous report in `dir` wrote (its report.json "files"), or a DataError when
// `dir` holds anything else and no report of ours: foreign files are never overwritten.
std::vector<std::string> PreviousReportFiles(const fs::path& dir) {
  if (!fs::exists(dir)) return {};
  if (!fs::is_directory(dir)) throw DataError(dir.string() + ": exists and is not a directory");
  if (fs::is_empty(dir)) return {};
  const fs::path previous = dir / "report.json";
  try {
    std::ifstream in(previous);
    const json j = json::parse(in);
    if (j.at("format").get<std::string>() == kReportFormat) {
      std::vector<std::string> files = j.at("files").get<std::vector<std::string>>();
      // Only plain names inside dir.
      files.erase(std::remove_if(files.begin(),
                                 files.end(),
                                 [](const std::string& f) {
                                   return f.empty() || f.find('/') != std::string::npos ||
                                          f == "." || f == "..";
                                 }),
                  files.end());
      return files;
    }
  } catch (const std::exception&) {
  }
  throw DataError(dir.string() +
                  ": holds files that are not a Lucent report; choose an empty or new --out");
}

// Moves the finished report from `tmp` into `dir`: a rename when dir does not exist, otherwise
// the previous report's files are removed and the new ones moved in (other files stay).
void MoveIntoPlace(const fs::path& tmp,
                   const fs::path& dir,
                   const std::vector<std::string>& previous) {
  if (!fs::exists(dir)) {
    fs::rename(tmp, dir);
    return;
  }
  for (const std::string& f : previous) fs::remove(dir / f);
  for (const fs::directory_entry& e : fs::directory_iterator(tmp))
    fs::rename(e.path(), dir / e.path().filename());
  fs::remove(tmp);
}

// Everything the report shows, written into `dir`.
void WriteReport(const RunFile& run,
                 const ReportArgs& args,
                 const fs::path& dir,
                 std::vector<std::string>* files) {
  if (run.IsMeshRun()) {
    WriteMeshReport(run, args, dir, files);
    return;
  }
  const RunInfo& info = run.info();
  const std::vector<VariantSummary> summary = run.ReadSummary();
  const int nv = static_cast<int>(info.variants.size());
  std::vector<VariantPoints> points;
  for (int v = 0; v < nv; ++v) points.push_back(ReadVariantPoints(run, v));
  const std::string best = BestVariant(run);
  const int best_index = run.VariantIndex(best);
  // The exponential variant with the lowest mean error: the maps of terms and fall-offs.
  const int best_exp = BestExponentialVariant(info, summary);

  json report = {
      {"format", kReportFormat},
      {"lucent_version", LUCENT_VERSION},
      {"run", run.path()},
      {"field",
       {{"width", info.width},
        {"height", info.height},
        {"channels", info.channels},
        {"pixel_pitch_mm", info.pixel_pitch_mm},
        {"noise_floor", info.noise_floor},
        {"saturation", std::isfinite(info.saturation) ? json(info.saturation) : json()}}},
      {"best_variant", best}};

  // Table 1.
  std::vector<Table1Row> rows;
  for (int v = 0; v < nv; ++v) rows.push_back(ComputeTable1Row(points[v], summary[v]));
  report["table1"] = Table1Json(rows);

  // Maps.
  json maps = json::array();
  std::vector<double> all_errors;
  std::vector<FieldMap> error_maps;
  for (int v = 0; v < nv; ++v) {
    error_maps.push_back(LogErrorMap(points[v], -1));
    all_errors.insert(
        all_errors.end(), error_maps.back().value.begin(), error_maps.back().value.end());
  }
  const double error_hi = Quantile(all_errors, kLogErrorScaleQuantile);
  bool error_clipped = false;
  for (double e : all_errors) error_clipped = error_clipped || (std::isfinite(e) && e > error_hi);
  for (int v = 0; v < nv; ++v) {
    const std::string file = "logE_" + info.variants[v].name + ".png";
    const std::string title = "logE(xi) of " + info.variants[v].name + " (mean over channels)";
    WritePng(dir,
             file,
             MapPicture(
                 error_maps[v], 0.0, error_hi, cv::COLORMAP_INFERNO, title, "logE", error_clipped),
             files);
    maps.push_back(MapJson(
        error_maps[v], "log_error", title, "logE", info.variants[v].name, 0.0, error_hi, file));
  }
  if (run.HasTexture(best_index)) {
    const FieldMap rho = TextureMeanMap(run.ReadTexture(best_index));
    const std::string title =
        "modulation texture rho(xo) of " + best + " (Eq. 6, mean of channels)";
    const Scale ts = RobustScale(rho);
    WritePng(dir,
             "texture.png",
             MapPicture(rho,
                        ts.lo,
                        ts.hi,
                        cv::COLORMAP_VIRIDIS,
                        title,
                        "rho",
                        ts.clipped_top,
                        ts.clipped_bottom),
             files);
    maps.push_back(MapJson(rho, "texture", title, "rho", best, ts.lo, ts.hi, "texture.png"));
  }
  if (best_exp >= 0) {
    const std::string& name = info.variants[best_exp].name;
    const FieldMap order = ModelOrderMap(points[best_exp]);
    const std::string order_title = "model order n of " + name + " (terms per profile)";
    WritePng(dir,
             "order.png",
             MapPicture(order,
                        0.0,
                        info.variants[best_exp].max_terms,
                        cv::COLORMAP_VIRIDIS,
                        order_title,
                        "terms"),
             files);
    maps.push_back(MapJson(order,
                           "model_order",
                           order_title,
                           "terms",
                           name,
                           0.0,
                           info.variants[best_exp].max_terms,
                           "order.png"));
    const FieldMap falloff = SlowestFalloffMap(points[best_exp]);
    const std::string falloff_title = "slowest fall-off min d_k of " + name;
    const Scale fall_scale = RobustScale(falloff);
    WritePng(dir,
             "falloff.png",
             MapPicture(falloff,
                        fall_scale.lo,
                        fall_scale.hi,
                        cv::COLORMAP_VIRIDIS,
                        falloff_title,
                        "1/mm",
                        fall_scale.clipped_top,
                        fall_scale.clipped_bottom),
             files);
    maps.push_back(MapJson(falloff,
                           "slowest_falloff",
                           falloff_title,
                           "1/mm",
                           name,
                           fall_scale.lo,
                           fall_scale.hi,
                           "falloff.png"));
  }
  // Anisotropy: the variant with the most segments against an isotropic one of the same
  // fall-off sharing (any isotropic one otherwise).
  int seg = -1, iso = -1;
  for (int v = 0; v < nv; ++v) {
    const VariantSpec& s = info.variants[v];
    if (s.kind != VariantKind::kExponential) continue;
    if (s.num_segments > 1 && (seg < 0 || s.num_segments > info.variants[seg].num_segments))
      seg = v;
  }
  for (int v = 0; v < nv && seg >= 0; ++v) {
    const VariantSpec& s = info.variants[v];
    if (s.kind != VariantKind::kExponential || s.num_segments != 1) continue;
    if (iso < 0 || s.shared_falloff == info.variants[seg].shared_falloff) iso = v;
  }
  if (seg >= 0) {
    const double r_mm = kAnisotropyRadiusPx * info.pixel_pitch_mm;
    const FieldMap aniso = AnisotropyMap(points[seg], iso >= 0 ? &points[iso] : nullptr, r_mm);
    const std::string title = "anisotropy of " + info.variants[seg].name + " at r = " + Num(r_mm) +
                              " mm: std of segments / " +
                              (iso >= 0 ? info.variants[iso].name : std::string("their mean"));
    const double hi = std::max(Quantile(aniso.value, kScaleQuantile), 1e-3);
    WritePng(dir,
             "anisotropy.png",
             MapPicture(
                 aniso, 0.0, hi, cv::COLORMAP_VIRIDIS, title, "relative spread", aniso.Max() > hi),
             files);
    json m = MapJson(aniso,
                     "anisotropy",
                     title,
                     "relative spread",
                     info.variants[seg].name,
                     0.0,
                     hi,
                     "anisotropy.png");
    m["r_mm"] = r_mm;
    m["reference"] = iso >= 0 ? info.variants[iso].name : "";
    maps.push_back(m);
  }
  report["maps"] = maps;

  // Point outcomes.
  WritePng(
      dir, "status.png", StatusPicture(points[best_index], "point outcomes of " + best), files);
  json statuses = json::object();
  for (int v = 0; v < nv; ++v) {
    const std::vector<int64_t> c = CountStatuses(points[v]);
    statuses[info.variants[v].name] = {{"not_lit", c[0]},
                                       {"fitted", c[1]},
                                       {"failed", c[2]},
                                       {"interpolated", c[3]},
                                       {"no_samples", c[4]}};
  }
  report["statuses"] = {{"file", "status.png"}, {"variant", best}, {"counts", statuses}};

  // Fig. 3 of the best variant.
  json fig3 = json::array();
  for (const Fig3Choice& choice : ChooseFig3Points(error_maps[best_index])) {
    const Fig3Point f =
        ComputeFig3Point(choice, run.ReadPointSamples(choice.point), points, best_index);
    Fig3Point shown = f;
    shown.curves.clear();
    for (const Fig3Curve& c : f.curves)
      if (c.variant == best || c.dipole) shown.curves.push_back(c);
    const std::string file = "fig3_" + choice.label + ".png";
    std::string title = "Fig. 3, " + choice.label + " point of " + best + ": pixel (" +
                        std::to_string(f.x) + ", " + std::to_string(f.y) + ")";
    WritePng(dir, file, Fig3Picture(shown, info.channels, title), files);
    json curves = json::array();
    for (const Fig3Curve& c : shown.curves)
      curves.push_back({{"variant", c.variant}, {"dipole", c.dipole}, {"value", c.value}});
    fig3.push_back({{"label", choice.label},
                    {"variant", best},
                    {"point", f.point},
                    {"x", f.x},
                    {"y", f.y},
                    {"log_error", f.log_error},
                    {"file", file},
                    {"samples", {{"r_mm", f.samples.r_mm}, {"value", f.samples.value}}},
                    {"r_mm", f.r_mm},
                    {"curves", curves}});
  }
  report["fig3"] = fig3;

  // The sweep: measured mean, diffuse render, held-out errors.
  const SweepState sweep = CheckSweep(args.sweep_dir, info);
  const FittedField field = LoadFittedField(run, best);
  std::string diffuse_why;
  RenderStats render_stats;
  const std::optional<Frame> diffuse = DiffuseRender(field, &render_stats, &diffuse_why);
  std::optional<Frame> measured;
  std::string measured_note = sweep.note;
  if (sweep.usable && run.HasSelection()) {
    // One winning frame per lit pixel: their sum is the field under one beam power per pixel
    // area, the measured counterpart of the render's unit irradiance (nodes/render.h).
    std::vector<std::string> paths;
    for (int32_t frame : run.ReadSelection())
      if (frame >= 0 && frame < static_cast<int32_t>(sweep.manifest.frames.size()))
        paths.push_back(sweep.manifest.frames[frame]);
    try {
      measured = MeanOfFrames(paths, info.channels);
      for (float& v : measured->pixels) v *= static_cast<float>(paths.size());
      measured_note = "sum of the " + std::to_string(paths.size()) +
                      " frames the selection chose, one per lit pixel";
    } catch (const DataError& e) {
      measured_note = std::string("the measured frames cannot be read: ") + e.what();
    }
  }
  json diffuse_json = {{"render", diffuse ? "uniform unit irradiance" : diffuse_why},
                       {"measured", measured_note}};
  if (diffuse) {
    diffuse_json["render_sum"] = FrameSum(*diffuse);
    diffuse_json["render_self_fraction"] = render_stats.self_fraction;
    diffuse_json["render_cutoff_radius_mm_max"] = render_stats.cutoff_radius_mm_max;
  }
  if (measured) diffuse_json["measured_sum"] = FrameSum(*measured);
  if (diffuse || measured) {
    const Frame blank = Frame::Zeros(info.width, info.height, info.channels);
    WritePng(dir,
             "diffuse.png",
             PairPicture(diffuse ? *diffuse : blank,
                         diffuse ? "diffuse render of " + best : "diffuse render: none",
                         measured ? *measured : blank,
                         measured ? "measured: the chosen frames summed" : "measured: no sweep"),
             files);
    diffuse_json["file"] = "diffuse.png";
  }
  // Against the sweep's Monte Carlo truth (truth/diffuse.exr of `lucent synth`), every variant.
  const fs::path truth_path = fs::path(args.sweep_dir) / "truth" / "diffuse.exr";
  json truth_json = {{"available", false}, {"variants", json::array()}};
  if (!sweep.usable) {
    truth_json["note"] = sweep.note;
  } else if (!fs::exists(truth_path)) {
    truth_json["note"] = "the sweep has no truth/diffuse.exr";
  } else {
    try {
      const Frame truth = ReadExrFrame(truth_path.string(), info.channels);
      if (truth.width != info.width || truth.height != info.height)
        throw DataError(truth_path.string() + ": not the run's size");
      for (const auto& variant : info.variants) {
        // The best variant's render is the picture's, already made.
        json score = ScoreAgainstTruth(
            diffuse && variant.name == best
                ? *diffuse
                : RenderDiffuse(LoadFittedField(run, variant.name), RenderOptions{}, nullptr),
            truth,
            sweep.manifest.noise_floor);
        score["variant"] = variant.name;
        truth_json["variants"].push_back(score);
      }
      truth_json["available"] = true;
      truth_json["note"] =
          "each variant's diffuse render against truth/diffuse.exr: log RMS over the pixels "
          "above 3 noise floors, and the ratio of the totals";
      if (diffuse) {
        WritePng(dir,
                 "diffuse_truth.png",
                 PairPicture(*diffuse, "diffuse render of " + best, truth, "truth/diffuse.exr"),
                 files);
        truth_json["file"] = "diffuse_truth.png";
      }
    } catch (const std::exception& e) {
      truth_json["variants"] = json::array();
      truth_json["note"] = std::string("the diffuse truth cannot be scored: ") + e.what();
    }
  }
  diffuse_json["truth"] = truth_json;
  report["diffuse"] = diffuse_json;

  json heldout = {{"available", false}, {"note", sweep.note}, {"variants", json::array()}};
  if (sweep.usable) {
    if (!fs::exists(fs::path(args.sweep_dir) / "truth" / "heldout.csv")) {
      heldout["note"] = "the sweep has no truth/heldout.csv";
    } else {
      HeldOutOptions options;
      options.noise_floor = info.noise_floor;
      options.saturation = info.saturation;
      try {
        for (int v = 0; v < nv; ++v) {
          const HeldOutSummary h =
              EvaluateHeldOut(LoadFittedField(run, info.variants[v].name), args.sweep_dir, options);
          heldout["variants"].push_back({{"variant", info.variants[v].name},
                                         {"log_rms", h.log_rms},
                                         {"channel_log_rms", h.channel_log_rms},
                                         {"frames", h.frames},
                                         {"scored", h.num_scored},
                                         {"bad_predictions", h.num_bad_prediction}});
        }
        heldout["available"] = true;
        heldout["note"] = "SPEC.md section 4, against the sweep's noise-free held-out frames";
      } catch (const DataError& e) {
        heldout["variants"] = json::array();
        heldout["note"] = std::string("the held-out frames cannot be scored: ") + e.what();
      }
    }
  }
  report["heldout"] = heldout;

  // Provenance.
  report["provenance"] = ProvenanceJson(run, args.sweep_dir);

  WriteReportJson(dir, &report, files);

  // The page.
  std::ostringstream h;
  HtmlHead(h, run.path());
  h << "<h1>Lucent report</h1>\n<p>Run file <code>" << Html(run.path()) << "</code>: " << info.width
    << " &times; " << info.height << " px at " << Num(info.pixel_pitch_mm) << " mm, channels";
  for (const std::string& c : info.channels) h << " " << Html(c);
  h << ", noise floor " << Num(info.noise_floor) << ". Best variant: <b>" << Html(best)
    << "</b>. Lucent " << LUCENT_VERSION << ". The same numbers are in "
    << "<a href=\"report.json\">report.json</a>.</p>\n";
  h << "<h2>Table 1: mean logE per variant</h2>\n<p class=\"note\">logE(xi) of SPEC.md &sect;4, "
       "the mean over the lit points; &ldquo;stored&rdquo; is the run file's summary, "
       "&ldquo;recomputed&rdquo; the mean of the per-point values; ms/point is the fitting "
       "time per point (&ldquo;-&rdquo;: the run did not record it).</p>\n"
       "<table><tr><th>variant</th>";
  for (const std::string& c : info.channels) h << "<th>" << Html(c) << "</th>";
  for (const std::string& c : info.channels) h << "<th>" << Html(c) << " recomputed</th>";
  h << "<th>fitted</th><th>interpolated</th><th>failed</th><th>no samples</th><th>terms</th>"
       "<th>ms/point</th></tr>\n";
  for (const Table1Row& r : rows) {
    h << "<tr><td>" << Html(r.spec.name) << "</td>";
    for (double e : r.summary.mean_log_error) h << "<td>" << Num(e, "%.4f") << "</td>";
    for (double e : r.recomputed_mean_log_error) h << "<td>" << Num(e, "%.4f") << "</td>";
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
        << Num(v["log_rms"].is_number() ? v["log_rms"].get<double>() : NAN, "%.4f") << "</td>";
      for (const json& e : v["channel_log_rms"])
        h << "<td>" << Num(e.is_number() ? e.get<double>() : NAN, "%.4f") << "</td>";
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
  h << "<h2>Error maps (the paper's Figs. 4&ndash;5)</h2>\n";
  for (const json& m : maps)
    if (m["name"] == "log_error") figure(m["file"], m["title"]);
  h << "<h2>Texture, model order, fall-off, anisotropy, point outcomes</h2>\n";
  for (const json& m : maps)
    if (m["name"] != "log_error") figure(m["file"], m["title"]);
  figure("status.png",
         "point outcomes of " + best +
             " (interpolated: a failed fit that took "
             "its nearest fitted neighbour's parameters)");
  h << "<h2>Diffuse light</h2>\n";
  if (diffuse_json.contains("file")) figure("diffuse.png", "left: diffuse render; right: measured");
  h << "<p class=\"note\">Render: " << Html(diffuse ? "uniform unit irradiance" : diffuse_why)
    << ". Measured: " << Html(measured_note) << ".</p>\n";
  if (truth_json["available"].get<bool>()) {
    if (truth_json.contains("file"))
      figure("diffuse_truth.png", "left: diffuse render; right: the sweep's Monte Carlo truth");
    h << "<p class=\"note\">" << Html(truth_json["note"].get<std::string>())
      << ".</p>\n<table><tr><th>variant</th><th>log RMS</th><th>total / truth</th>"
         "<th>pixels</th></tr>\n";
    for (const json& v : truth_json["variants"]) {
      char row[160];
      std::snprintf(row,
                    sizeof row,
                    "<td>%.4f</td><td>%.4f</td><td>%lld</td>",
                    v["log_rms"].get<double>(),
                    v["total_ratio"].get<double>(),
                    static_cast<long long>(v["scored"].get<int64_t>()));
      h << "<tr><td>" << Html(v["variant"].get<std::string>()) << "</td>" << row << "</tr>\n";
    }
    h << "</table>\n";
  } else {
    h << "<p class=\"note\">Against truth: none: " << Html(truth_json["note"].get<std::string>())
      << ".</p>\n";
  }
  h << "<h2>Fig. 3: samples and models at chosen points</h2>\n<p class=\"note\">The samples of "
       "the lit point (dots) against distance, the fitted model of "
    << Html(best) << " (solid, averaged over 16 directions) and the dipoles (dashed).</p>\n";
  for (const json& f : fig3) figure(f["file"], f["label"].get<std::string>() + " logE point");
  h << "<h2>Provenance</h2>\n<table>";
  HtmlProvenanceRows(h, report["provenance"]);
  h << "</table>\n";
  h << "<h3>Sweep" << (args.sweep_dir.empty() ? "" : " " + Html(args.sweep_dir))
    << "</h3>\n<details><summary>its fingerprint: manifest, every frame's name and size"
    << "</summary><pre>" << Html(info.sweep_fingerprint)
    << "</pre></details>\n<h3>Fit config</h3>\n<pre>" << Html(info.config_fingerprint)
    << "</pre>\n</body></html>\n";
  std::ofstream out(dir / "report.html");
  out << h.str();
  if (!out) throw DataError((dir / "report.html").string() + ": cannot be written");
}

int BestExponentialVariant(const RunInfo& info, const std::vector<VariantSummary>& summary) {
  int best = -1;
  double best_error = std::numeric_limits<double>::infinity();
  for (size_t v = 0; v < info.variants.size(); ++v) {
    if (info.variants[v].kind != VariantKind::kExponential) continue;
    double e = 0.0;
    for (double x : summary[v].mean_log_error) e += x;
    if (best < 0 || e < best_error) {
      best = static_cast<int>(v);
      best_error = e;
    }
  }
  return best;
}

json Table1Json(const std::vector<Table1Row>& rows) {
  json table = json::array();
  for (const Table1Row& r : rows) {
    std::ostringstream kind;
    kind << r.spec.kind;
    table.push_back({{"variant", r.spec.name},
                     {"kind", kind.str()},
                     {"num_segments", r.spec.num_segments},
                     {"shared_falloff", r.spec.shared_falloff},
                     {"mean_log_error", r.summary.mean_log_error},
                     {"recomputed_mean_log_error", r.recomputed_mean_log_error},
                     {"points_in_mean", r.points_in_mean},
                     {"fitted", r.summary.num_fitted},
                     {"failed", r.summary.num_failed},
                     {"interpolated", r.summary.num_interpolated},
                     {"no_samples", r.summary.num_no_samples},
                     {"mean_terms", r.summary.mean_num_terms},
                     {"ms_per_point", r.summary.ms_per_point}});
  }
  return table;
}

json ProvenanceJson(const RunFile& run, const std::string& sweep_dir) {
  const RunInfo& info = run.info();
  json counters = json::object();
  for (const std::string& name : info.counter_names) counters[name] = run.GetCounter(name);
  json frames = json::object();
  for (const FrameRecord& r : run.ReadFrames()) {
    const std::string s = ToString(r.status);
    frames[s] = frames.value(s, 0) + 1;
  }
  return {{"sweep_dir", sweep_dir},
          {"sweep_fingerprint", info.sweep_fingerprint},
          {"config", info.config_fingerprint},
          {"lucent_version", LUCENT_VERSION},
          {"run_commits", run.commit_count()},
          {"counters", counters},
          {"frames", frames}};
}

void WriteReportJson(const std::filesystem::path& dir,
                     json* report,
                     std::vector<std::string>* files) {
  files->push_back("report.json");
  files->push_back("report.html");
  (*report)["files"] = *files;
  std::ofstream out(dir / "report.json");
  out << report->dump(1) << "\n";
  if (!out) throw DataError((dir / "report.json").string() + ": cannot be written");
}

void HtmlProvenanceRows(std::ostream& h, const json& provenance) {
  for (const auto& [name, value] : provenance["counters"].items())
    h << "<tr><td>" << Html(name) << "</td><td>" << value.get<int64_t>() << "</td></tr>";
  for (const auto& [name, value] : provenance["frames"].items())
    h << "<tr><td>frames " << Html(name) << "</td><td>" << value.get<int64_t>() << "</td></tr>";
  h << "<tr><td>commits</td><td>" << provenance["run_commits"].get<int64_t>() << "</td></tr>";
}

void HtmlHead(std::ostream& h, const std::string& run_path) {
  h << "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>Lucent report: "
    << Html(run_path) << "</title>\n<style>body{font-family:sans-serif;max-width:1300px;"
    << "margin:1em auto;padding:0 1em}table{border-collapse:collapse}td,th{border:1px solid #bbb;"
    << "padding:2px 8px;text-align:right}th{background:#eee}td:first-child{text-align:left}"
    << "figure{display:inline-block;margin:6px;vertical-align:top}pre{background:#f4f4f4;"
    << "padding:6px;white-space:pre-wrap}.note{color:#555}</style></head><body>\n";
}

}  // namespace report

int RunReportCommand(const ReportArgs& args) {
  namespace fs = std::filesystem;
  fs::path tmp;
  try {
    const RunFile run = RunFile::OpenReadOnly(args.run_path);
    if (!run.HasSummary())
      throw DataError(args.run_path +
                      ": the run is not finished (no summary); finish it with lucent fit --resume");
    const fs::path dir = fs::absolute(args.out_dir).lexically_normal();
    const fs::path target = dir.filename().empty() ? dir.parent_path() : dir;
    const std::vector<std::string> previous = report::PreviousReportFiles(target);
    fs::create_directories(target.parent_path());
    tmp = target.parent_path() /
          ("." + target.filename().string() + ".partial-" + std::to_string(::getpid()));
    fs::remove_all(tmp);
    fs::create_directory(tmp);
    std::vector<std::string> files;
    report::WriteReport(run, args, tmp, &files);
    report::MoveIntoPlace(tmp, target, previous);
    std::printf("Report: %s\n", (target / "report.html").string().c_str());
    std::fflush(stdout);
    return kExitOk;
  } catch (const DataError& e) {
    PrintError("report", e.what());
  } catch (const std::exception& e) {
    // A file system failure or a broken run file the readers did not expect: still one line.
    PrintError("report", e.what());
  }
  if (!tmp.empty()) {
    std::error_code ec;
    fs::remove_all(tmp, ec);
  }
  return kExitBadData;
}

}  // namespace lucent
