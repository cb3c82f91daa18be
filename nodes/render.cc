#include "nodes/render.h"

#include "model/exp_profile.h"
#include "nodes/fit_variants.h"
#include "storage/errors.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace lucent {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// RunInfo::Check allows 1 to 3 channels.
constexpr int kMaxChannels = 3;
// Bisection steps of the cut-off radius (the bracket shrinks by 2^-60).
constexpr int kBisectionSteps = 60;
// Beyond this a radius counts as "does not fall off" (1 m on the sample).
constexpr double kMaxRadiusMm = 1e3;

// The largest r in [lo, hi] with ratio(r) > cutoff, for a ratio that decreases in r, given
// ratio(hi) <= cutoff.
template <typename Ratio>
double Bisect(double lo, double hi, double cutoff, const Ratio& ratio) {
  for (int i = 0; i < kBisectionSteps && hi - lo > 1e-12 * hi; ++i) {
    const double mid = 0.5 * (lo + hi);
    (ratio(mid) > cutoff ? lo : hi) = mid;
  }
  return hi;
}

// The radius where the profile has fallen to `cutoff` of its value at r_min: the profile is a
// sum of decaying exponentials, so profile(r) <= profile(r_min) exp(-d_min (r - r_min)) brackets
// it at r_min + ln(1 / cutoff) / d_min.
double ProfileRadius(const ExpProfile& p, double r_min, double cutoff) {
  if (p.num_terms() == 0) return 0.0;
  const double d_min = *std::min_element(p.falloff_per_mm.begin(), p.falloff_per_mm.end());
  if (!(d_min > 0.0)) return kInf;
  const double at_min = p.Eval(r_min);
  if (!(at_min > 0.0)) return 0.0;
  const double hi = r_min + std::log(1.0 / cutoff) / d_min;
  return Bisect(r_min, hi, cutoff, [&](double r) { return p.Eval(r) / at_min; });
}

// A general decreasing model (the dipole): bracketed by doubling.
template <typename Eval>
double DecreasingRadius(double r_min, double cutoff, const Eval& eval) {
  const double at_min = eval(r_min);
  if (!(at_min > 0.0) || !std::isfinite(at_min)) return 0.0;
  auto ratio = [&](double r) { return eval(r) / at_min; };
  double lo = r_min, hi = 2.0 * r_min;
  while (!(ratio(hi) <= cutoff)) {
    lo = hi;
    hi *= 2.0;
    if (hi > kMaxRadiusMm) return kInf;
  }
  return Bisect(lo, hi, cutoff, ratio);
}

// The self term of the pixel (x, y), lit with the model of point p: the model at the smallest
// sampled distance, averaged over the axis directions in which the samples reach that distance,
// i.e. towards the neighbours inside the field (render.h).
void SelfResponse(const FittedField& field, int p, int x, int y, double* rd) {
  const int channels = static_cast<int>(field.channels.size());
  constexpr int kAxes[4][2] = {{1, 0}, {0, 1}, {-1, 0}, {0, -1}};
  double sum[kMaxChannels] = {0.0, 0.0, 0.0};
  int n = 0;
  for (const auto& axis : kAxes) {
    const int u = x + axis[0], v = y + axis[1];
    if (u < 0 || v < 0 || u >= field.width || v >= field.height) continue;
    double value[kMaxChannels];
    PointResponse(field,
                  p,
                  axis[0] * kSmallestSampledDistancePx,
                  axis[1] * kSmallestSampledDistancePx,
                  value);
    for (int ch = 0; ch < channels; ++ch) sum[ch] += value[ch];
    ++n;
  }
  for (int ch = 0; ch < channels; ++ch) rd[ch] = n > 0 ? sum[ch] / n : 0.0;
}

void CheckOptions(const RenderOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw ConfigError("render: " + why);
}

// The render behind both entry points; `irradiance` is null for uniform unit irradiance.
// Every pixel of the field is a light source with the model a spot at its centre uses
// (SpotNeighbours: its own, or for a pixel without a fit a neighbour's); a pixel without any
// model nearby lights nothing.
Frame Render(const FittedField& field,
             const Frame* irradiance,
             const RenderOptions& options,
             RenderStats* stats_out) {
  CheckOptions(options);
  const int W = field.width, H = field.height;
  const int channels = static_cast<int>(field.channels.size());
  const int P = W * H;
  const int irr_channels = irradiance ? irradiance->num_channels() : 1;
  // Per source pixel: the point whose model it uses (-1: none), its cut-off radius in pixels
  // squared, its irradiance per channel and whether it lights anything.
  std::vector<int> model(P, -1);
  std::vector<double> radius2_px(P, -1.0);
  std::vector<double> light(static_cast<size_t>(P) * channels, 0.0);
  std::vector<char> lights(P, 0);
  RenderStats stats;
  double radius_sum = 0.0;
  double max_radius_px = 0.0;
  for (int p = 0; p < P; ++p) {
    // At a pixel centre a spot uses one point with weight 1.
    const std::vector<SpotNeighbour> used = SpotNeighbours(field, p % W + 0.5, p / W + 0.5);
    if (used.empty()) continue;
    model[p] = used.front().point;
    ++stats.lit_points;
    if (model[p] != p) ++stats.borrowed_points;
    const double r_mm = CutoffRadiusMm(field, model[p], options.relative_cutoff);
    stats.cutoff_radius_mm_max = std::max(stats.cutoff_radius_mm_max, r_mm);
    radius_sum += r_mm;
    const double r_px = r_mm / field.pixel_pitch_mm;
    radius2_px[p] = std::isfinite(r_px) ? r_px * r_px : kInf;
    bool any = false;
    for (int ch = 0; ch < channels; ++ch) {
      const double e =
          irradiance
              ? irradiance
                    ->pixels[static_cast<size_t>(p) * irr_channels + (irr_channels == 1 ? 0 : ch)]
              : 1.0;
      light[static_cast<size_t>(p) * channels + ch] = e;
      any = any || e > 0.0;
    }
    lights[p] = any;
    if (any) max_radius_px = std::max(max_radius_px, r_px);
  }
  stats.cutoff_radius_mm_mean = stats.lit_points ? radius_sum / stats.lit_points : 0.0;
  // The gather window: every lit point within the largest radius (never beyond the field).
  const int reach = static_cast<int>(std::min<double>(std::ceil(max_radius_px), std::max(W, H)));

  Frame out = Frame::Zeros(W, H, field.channels);
  std::vector<int64_t> row_pairs(H, 0);
  std::vector<double> row_self(H, 0.0), row_total(H, 0.0);
  auto render_rows = [&](const tbb::blocked_range<int>& rows) {
    for (int y = rows.begin(); y != rows.end(); ++y) {
      int64_t pairs = 0;
      double self_sum = 0.0, total_sum = 0.0;
      for (int x = 0; x < W; ++x) {
        double sum[kMaxChannels] = {0.0, 0.0, 0.0};
        double self[kMaxChannels] = {0.0, 0.0, 0.0};
        const int v0 = std::max(0, y - reach), v1 = std::min(H - 1, y + reach);
        const int u0 = std::max(0, x - reach), u1 = std::min(W - 1, x + reach);
        for (int v = v0; v <= v1; ++v)
          for (int u = u0; u <= u1; ++u) {
            const int p = v * W + u;
            if (!lights[p]) continue;
            const double dx = x - u, dy = y - v;
            if (dx * dx + dy * dy > radius2_px[p]) continue;
            ++pairs;
            double rd[kMaxChannels];
            if (p == y * W + x) {
              SelfResponse(field, model[p], x, y, rd);
              for (int ch = 0; ch < channels; ++ch)
                self[ch] = light[static_cast<size_t>(p) * channels + ch] * rd[ch];
              continue;
            }
            PointResponse(field, model[p], dx, dy, rd);
            for (int ch = 0; ch < channels; ++ch)
              sum[ch] += light[static_cast<size_t>(p) * channels + ch] * rd[ch];
          }
        for (int ch = 0; ch < channels; ++ch) {
          const double rho = field.texture.rho[(static_cast<size_t>(y) * W + x) * channels + ch];
          out.at(x, y, ch) = static_cast<float>(rho * (sum[ch] + self[ch]));
          self_sum += rho * self[ch];
          total_sum += rho * (sum[ch] + self[ch]);
        }
      }
      row_pairs[y] = pairs;
      row_self[y] = self_sum;
      row_total[y] = total_sum;
    }
  };
  if (options.threads > 0) {
    tbb::task_arena arena(options.threads);
    arena.execute([&] { tbb::parallel_for(tbb::blocked_range<int>(0, H), render_rows); });
  } else {
    tbb::parallel_for(tbb::blocked_range<int>(0, H), render_rows);
  }
  double self_sum = 0.0, total_sum = 0.0;
  for (int y = 0; y < H; ++y) {
    stats.pairs_evaluated += row_pairs[y];
    self_sum += row_self[y];
    total_sum += row_total[y];
  }
  stats.pairs_skipped = stats.lit_points * static_cast<int64_t>(P) - stats.pairs_evaluated;
  stats.self_fraction = total_sum > 0.0 ? self_sum / total_sum : 0.0;
  if (stats_out) *stats_out = stats;
  return out;
}

}  // namespace

bool RenderOptions::Check(std::string* why) const {
  if (!(relative_cutoff >= 0.0 && relative_cutoff < 1.0)) {
    if (why) *why = "relative_cutoff must be in [0, 1), got " + std::to_string(relative_cutoff);
    return false;
  }
  if (threads < 0) {
    if (why) *why = "threads must be 0 (every core) or more, got " + std::to_string(threads);
    return false;
  }
  return true;
}

std::ostream& operator<<(std::ostream& os, const RenderOptions& o) {
  return os << "RenderOptions{relative_cutoff=" << o.relative_cutoff << ", threads=" << o.threads
            << "}";
}

std::ostream& operator<<(std::ostream& os, const RenderStats& s) {
  return os << "RenderStats{pairs_evaluated=" << s.pairs_evaluated
            << ", pairs_skipped=" << s.pairs_skipped
            << ", cutoff_radius_mm_max=" << s.cutoff_radius_mm_max
            << ", cutoff_radius_mm_mean=" << s.cutoff_radius_mm_mean
            << ", lit_points=" << s.lit_points << ", borrowed_points=" << s.borrowed_points
            << ", self_fraction=" << s.self_fraction << "}";
}

double CutoffRadiusMm(const FittedField& field, int point, double relative_cutoff) {
  const PointResult& r = field.points[point];
  if (!HasModel(r)) return std::numeric_limits<double>::quiet_NaN();
  if (!(relative_cutoff > 0.0)) return kInf;
  const double r_min = kSmallestSampledDistancePx * field.pixel_pitch_mm;
  double radius = 0.0;
  if (field.variant.kind == VariantKind::kExponential) {
    for (const ExpProfile& p : r.model.profiles)
      radius = std::max(radius, ProfileRadius(p, r_min, relative_cutoff));
  } else {
    const int channels = static_cast<int>(field.channels.size());
    for (int ch = 0; ch < channels; ++ch)
      radius = std::max(radius, DecreasingRadius(r_min, relative_cutoff, [&](double r_mm) {
                          return EvalVariant(field.variant, r, ch, r_mm, 0.0);
                        }));
  }
  return radius >= kMaxRadiusMm ? kInf : radius;
}

Frame RenderDiffuse(const FittedField& field, const RenderOptions& options, RenderStats* stats) {
  return Render(field, nullptr, options, stats);
}

void CheckIrradiance(const FittedField& field, const Frame& irradiance, const std::string& where) {
  if (irradiance.width != field.width || irradiance.height != field.height)
    throw DataError(where + ": irradiance image is " + std::to_string(irradiance.width) + "x" +
                    std::to_string(irradiance.height) + ", the field is " +
                    std::to_string(field.width) + "x" + std::to_string(field.height));
  const int n = irradiance.num_channels();
  if (n != 1 && irradiance.channels != field.channels) {
    std::string has, want;
    for (const std::string& c : irradiance.channels) has += (has.empty() ? "" : ", ") + c;
    for (const std::string& c : field.channels) want += (want.empty() ? "" : ", ") + c;
    throw DataError(where + ": irradiance needs one channel or the field's channels " + want +
                    " (has " + has + ")");
  }
  if (irradiance.pixels.size() != static_cast<size_t>(field.width) * field.height * n)
    throw DataError(where + ": irradiance pixel count does not match its size");
  for (size_t i = 0; i < irradiance.pixels.size(); ++i) {
    const float e = irradiance.pixels[i];
    if (!std::isfinite(e) || e < 0.0f) {
      const size_t px = i / n;
      throw DataError(where + ": pixel " + std::to_string(px % field.width) + "," +
                      std::to_string(px / field.width) +
                      ": irradiance must be finite and >= 0, got " + std::to_string(e));
    }
  }
}

Frame RenderPattern(const FittedField& field,
                    const Frame& irradiance,
                    const RenderOptions& options,
                    RenderStats* stats) {
  CheckIrradiance(field, irradiance, "irradiance");
  return Render(field, &irradiance, options, stats);
}

}  // namespace lucent
