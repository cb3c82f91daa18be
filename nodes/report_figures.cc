#include "nodes/report_figures.h"

#include "model/error_metric.h"
#include "model/exp_profile.h"
#include "nodes/fit_variants.h"
#include "storage/errors.h"
#include "storage/exr_io.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace lucent {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The mean of the finite entries of `values`; NaN when there is none.
double FiniteMean(const std::vector<double>& values) {
  double sum = 0.0;
  int n = 0;
  for (double v : values)
    if (std::isfinite(v)) {
      sum += v;
      ++n;
    }
  return n > 0 ? sum / n : kNaN;
}

}  // namespace

FieldMap FieldMap::Empty(int width, int height) {
  FieldMap map;
  map.width = width;
  map.height = height;
  map.value.assign(static_cast<size_t>(width) * height, kNaN);
  return map;
}

double FieldMap::Min() const {
  double m = kNaN;
  for (double v : value)
    if (std::isfinite(v) && !(v >= m)) m = v;
  return m;
}

double FieldMap::Max() const {
  double m = kNaN;
  for (double v : value)
    if (std::isfinite(v) && !(v <= m)) m = v;
  return m;
}

double FieldMap::Mean() const { return FiniteMean(value); }

int FieldMap::NumFinite() const {
  return static_cast<int>(
      std::count_if(value.begin(), value.end(), [](double v) { return std::isfinite(v); }));
}

std::ostream& operator<<(std::ostream& os, const FieldMap& map) {
  return os << "FieldMap{" << map.width << "x" << map.height << ", finite=" << map.NumFinite()
            << ", min=" << map.Min() << ", max=" << map.Max() << ", mean=" << map.Mean() << "}";
}

std::ostream& operator<<(std::ostream& os, const VariantPoints& points) {
  const std::vector<int64_t> counts = CountStatuses(points);
  os << "VariantPoints{" << points.spec << ", " << points.width << "x" << points.height
     << ", statuses";
  for (int64_t c : counts) os << " " << c;
  return os << "}";
}

VariantPoints ReadVariantPoints(const RunFile& run, int variant) {
  const RunInfo& info = run.info();
  VariantPoints points;
  points.spec = info.variants.at(variant);
  points.width = info.width;
  points.height = info.height;
  points.num_channels = info.num_channels();
  points.status = run.ReadPointStatuses(variant);
  points.result.resize(points.status.size());
  for (size_t p = 0; p < points.status.size(); ++p)
    if (points.HasModel(static_cast<int>(p)))
      points.result[p] = run.ReadPointResult(variant, static_cast<int>(p));
  return points;
}

std::ostream& operator<<(std::ostream& os, const Table1Row& row) {
  os << "Table1Row{" << row.spec.name << ", stored " << row.summary << ", recomputed";
  for (size_t c = 0; c < row.recomputed_mean_log_error.size(); ++c)
    os << " " << row.recomputed_mean_log_error[c] << " (" << row.points_in_mean[c] << " pts)";
  return os << "}";
}

Table1Row ComputeTable1Row(const VariantPoints& points, const VariantSummary& summary) {
  Table1Row row;
  row.spec = points.spec;
  row.summary = summary;
  for (int ch = 0; ch < points.num_channels; ++ch) {
    // The same sum in the same (point) order as the fit's summary, so the two agree to rounding.
    LogErrorSummary mean;
    for (size_t p = 0; p < points.result.size(); ++p) {
      if (!points.HasModel(static_cast<int>(p))) continue;
      const std::vector<double>& e = points.result[p].log_error;
      if (ch < static_cast<int>(e.size())) mean.Add(e[ch]);
    }
    row.recomputed_mean_log_error.push_back(mean.mean());
    row.points_in_mean.push_back(mean.count());
  }
  return row;
}

FieldMap LogErrorMap(const VariantPoints& points, int channel) {
  FieldMap map = FieldMap::Empty(points.width, points.height);
  for (size_t p = 0; p < map.value.size(); ++p) {
    if (!points.HasModel(static_cast<int>(p))) continue;
    const std::vector<double>& e = points.result[p].log_error;
    if (channel < 0) {
      map.value[p] = FiniteMean(e);
    } else if (channel < static_cast<int>(e.size())) {
      map.value[p] = e[channel];
    }
  }
  return map;
}

FieldMap ModelOrderMap(const VariantPoints& points) {
  FieldMap map = FieldMap::Empty(points.width, points.height);
  if (points.spec.kind != VariantKind::kExponential) return map;
  for (size_t p = 0; p < map.value.size(); ++p) {
    if (!points.HasModel(static_cast<int>(p))) continue;
    const std::vector<ExpProfile>& profiles = points.result[p].model.profiles;
    if (profiles.empty()) continue;
    double terms = 0.0;
    for (const ExpProfile& prof : profiles) terms += prof.num_terms();
    map.value[p] = terms / static_cast<double>(profiles.size());
  }
  return map;
}

FieldMap SlowestFalloffMap(const VariantPoints& points) {
  FieldMap map = FieldMap::Empty(points.width, points.height);
  if (points.spec.kind != VariantKind::kExponential) return map;
  for (size_t p = 0; p < map.value.size(); ++p) {
    if (!points.HasModel(static_cast<int>(p))) continue;
    std::vector<double> slowest;
    for (const ExpProfile& prof : points.result[p].model.profiles)
      if (!prof.falloff_per_mm.empty())
        slowest.push_back(
            *std::min_element(prof.falloff_per_mm.begin(), prof.falloff_per_mm.end()));
    map.value[p] = FiniteMean(slowest);
  }
  return map;
}

FieldMap AnisotropyMap(const VariantPoints& segmented, const VariantPoints* iso, double r_mm) {
  FieldMap map = FieldMap::Empty(segmented.width, segmented.height);
  const int segments = segmented.spec.num_segments;
  if (segments < 2 || segmented.spec.kind != VariantKind::kExponential) return map;
  std::vector<double> rd(segments);
  for (size_t p = 0; p < map.value.size(); ++p) {
    const int point = static_cast<int>(p);
    if (!segmented.HasModel(point)) continue;
    std::vector<double> per_channel;
    for (int ch = 0; ch < segmented.num_channels; ++ch) {
      for (int l = 0; l < segments; ++l)
        rd[l] = EvalVariant(segmented.spec,
                            segmented.result[p],
                            ch,
                            r_mm,
                            kTwoPi * l / static_cast<double>(segments));
      const double mean = std::accumulate(rd.begin(), rd.end(), 0.0) / segments;
      double var = 0.0;
      for (double v : rd) var += (v - mean) * (v - mean);
      const double spread = std::sqrt(var / segments);
      double reference = mean;
      if (iso != nullptr) {
        reference =
            iso->HasModel(point) ? EvalVariant(iso->spec, iso->result[p], ch, r_mm, 0.0) : kNaN;
      }
      if (std::isfinite(spread) && reference > 0.0) per_channel.push_back(spread / reference);
    }
    map.value[p] = FiniteMean(per_channel);
  }
  return map;
}

FieldMap StatusMap(const VariantPoints& points) {
  FieldMap map = FieldMap::Empty(points.width, points.height);
  for (size_t p = 0; p < map.value.size(); ++p) map.value[p] = static_cast<int>(points.status[p]);
  return map;
}

std::vector<int64_t> CountStatuses(const VariantPoints& points) {
  std::vector<int64_t> counts(5, 0);
  for (PointStatus s : points.status) {
    const int i = static_cast<int>(s);
    if (i >= 0 && i < static_cast<int>(counts.size())) ++counts[i];
  }
  return counts;
}

FieldMap TextureMeanMap(const TextureMap& texture) {
  FieldMap map = FieldMap::Empty(texture.width, texture.height);
  for (int y = 0; y < texture.height; ++y)
    for (int x = 0; x < texture.width; ++x) {
      double sum = 0.0;
      int n = 0;
      for (int ch = 0; ch < texture.num_channels; ++ch)
        if (texture.Count(x, y, ch) > 0) {
          sum += texture.Rho(x, y, ch);
          ++n;
        }
      if (n > 0) map.value[static_cast<size_t>(y) * texture.width + x] = sum / n;
    }
  return map;
}

std::vector<Fig3Choice> ChooseFig3Points(const FieldMap& log_error) {
  std::vector<int> order;
  for (size_t p = 0; p < log_error.value.size(); ++p)
    if (std::isfinite(log_error.value[p])) order.push_back(static_cast<int>(p));
  // Stable: equal values keep the lowest point id first.
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    return log_error.value[a] < log_error.value[b];
  });
  std::vector<Fig3Choice> choices;
  if (order.empty()) return choices;
  const int picks[3] = {order.front(), order[(order.size() - 1) / 2], order.back()};
  const char* labels[3] = {"best", "median", "worst"};
  for (int i = 0; i < 3; ++i) {
    bool repeat = false;
    for (const Fig3Choice& c : choices) repeat = repeat || c.point == picks[i];
    if (!repeat) choices.push_back({picks[i], labels[i]});
  }
  return choices;
}

std::ostream& operator<<(std::ostream& os, const Fig3Point& f) {
  os << "Fig3Point{" << f.label << " point " << f.point << " (" << f.x << "," << f.y << "), "
     << f.samples.size() << " samples, logE";
  for (double e : f.log_error) os << " " << e;
  os << ", curves";
  for (const Fig3Curve& c : f.curves) os << " " << c.variant;
  return os << "}";
}

Fig3Point ComputeFig3Point(const Fig3Choice& choice,
                           const PointSamples& samples,
                           const std::vector<VariantPoints>& variants,
                           int chosen) {
  Fig3Point figure;
  figure.point = choice.point;
  figure.label = choice.label;
  figure.samples = samples;
  const int width = variants.empty() ? 1 : std::max(1, variants[0].width);
  figure.x = choice.point % width;
  figure.y = choice.point / width;
  if (chosen >= 0 && chosen < static_cast<int>(variants.size()) &&
      variants[chosen].HasModel(choice.point))
    figure.log_error = variants[chosen].result[choice.point].log_error;
  // The curves span the sampled distances only: below the nearest sample (the lit pixel is
  // never sampled) a fast term is unconstrained and may climb without bound.
  double r_min = std::numeric_limits<double>::infinity(), r_max = 0.0;
  for (double r : samples.r_mm) {
    r_min = std::min(r_min, r);
    r_max = std::max(r_max, r);
  }
  if (!(r_min <= r_max)) r_min = r_max = 0.0;
  for (int i = 0; i < kFig3CurvePoints; ++i)
    figure.r_mm.push_back(r_min + (r_max - r_min) * i / static_cast<double>(kFig3CurvePoints - 1));
  for (const VariantPoints& v : variants) {
    if (!v.HasModel(choice.point)) continue;
    Fig3Curve curve;
    curve.variant = v.spec.name;
    curve.dipole = v.spec.kind == VariantKind::kDipole;
    curve.value.assign(v.num_channels, std::vector<double>(figure.r_mm.size(), 0.0));
    for (int ch = 0; ch < v.num_channels; ++ch)
      for (size_t i = 0; i < figure.r_mm.size(); ++i) {
        double sum = 0.0;
        for (int j = 0; j < kFig3Directions; ++j)
          sum += EvalVariant(
              v.spec, v.result[choice.point], ch, figure.r_mm[i], kTwoPi * j / kFig3Directions);
        curve.value[ch][i] = sum / kFig3Directions;
      }
    figure.curves.push_back(std::move(curve));
  }
  return figure;
}

Frame MeanOfFrames(const std::vector<std::string>& paths,
                   const std::vector<std::string>& channels) {
  if (paths.empty()) throw DataError("no frames to average");
  Frame mean;
  std::vector<double> sum;
  for (const std::string& path : paths) {
    const Frame f = ReadExrFrame(path, channels);
    if (sum.empty()) {
      mean = Frame::Zeros(f.width, f.height, f.channels);
      sum.assign(f.pixels.size(), 0.0);
    } else if (f.width != mean.width || f.height != mean.height) {
      throw DataError(path + ": " + std::to_string(f.width) + "x" + std::to_string(f.height) +
                      " px, the first frame has " + std::to_string(mean.width) + "x" +
                      std::to_string(mean.height));
    }
    for (size_t i = 0; i < sum.size(); ++i) sum[i] += f.pixels[i];
  }
  for (size_t i = 0; i < sum.size(); ++i)
    mean.pixels[i] = static_cast<float>(sum[i] / static_cast<double>(paths.size()));
  return mean;
}

}  // namespace lucent
