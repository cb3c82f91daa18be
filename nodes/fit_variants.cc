#include "nodes/fit_variants.h"

#include "model/exp_batch.h"
#include "model/exp_profile.h"
#include "storage/errors.h"

#include <Eigen/Dense>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>
#include <sstream>

namespace lucent {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

struct KnownVariant {
  const char* name;
  VariantKind kind;
  int num_segments;
  bool shared_falloff;
};

constexpr KnownVariant kKnown[] = {
    {"iso_channel", VariantKind::kExponential, 1, false},
    {"iso_shared", VariantKind::kExponential, 1, true},
    {"seg4_channel", VariantKind::kExponential, 4, false},
    {"seg4_shared", VariantKind::kExponential, 4, true},
    {"seg8_channel", VariantKind::kExponential, 8, false},
    {"seg8_shared", VariantKind::kExponential, 8, true},
    {"seg12_channel", VariantKind::kExponential, 12, false},
    {"seg12_shared", VariantKind::kExponential, 12, true},
    {"seg16_channel", VariantKind::kExponential, 16, false},
    {"seg16_shared", VariantKind::kExponential, 16, true},
    {"dipole_jensen", VariantKind::kDipole, 1, false},
    {"dipole_better", VariantKind::kDipole, 1, false},
};

// True when every sample has the same value in every channel (NaN, not a sample, equals NaN).
bool ChannelsIdentical(const PointSamples& s) {
  if (s.num_channels < 2) return false;
  for (int i = 0; i < s.size(); ++i)
    for (int ch = 1; ch < s.num_channels; ++ch)
      if (const double a = s.value[i * s.num_channels + ch], b = s.value[i * s.num_channels];
          a != b && !(std::isnan(a) && std::isnan(b)))
        return false;
  return true;
}

// The samples of channel 0 only.
PointSamples FirstChannel(const PointSamples& s) {
  PointSamples out;
  out.r_mm = s.r_mm;
  out.theta = s.theta;
  out.num_channels = 1;
  out.value.resize(s.size());
  for (int i = 0; i < s.size(); ++i) out.value[i] = s.value[i * s.num_channels];
  return out;
}

// A one-channel model widened to `channels` identical channels of the variant's layout.
PointModel WidenChannels(const PointModel& one, int channels) {
  PointModel m = one;
  m.num_channels = channels;
  if (one.shared_falloff) {
    m.channel_scale.assign(channels, 1.0);
  } else {
    m.profiles.clear();
    for (int ch = 0; ch < channels; ++ch)
      m.profiles.insert(m.profiles.end(), one.profiles.begin(), one.profiles.end());
  }
  return m;
}

// The isotropic model copied into every one of L segments.
PointModel ReplicateSegments(const PointModel& iso, int num_segments) {
  PointModel m = iso;
  m.num_segments = num_segments;
  m.profiles.clear();
  const int sets = iso.shared_falloff ? 1 : iso.num_channels;
  for (int set = 0; set < sets; ++set)
    for (int l = 0; l < num_segments; ++l) m.profiles.push_back(iso.profiles[set]);
  return m;
}

// Mean over channels of ln(model) - ln(sample), per sample; NaN where either is not positive.
std::vector<double> LogResiduals(const PointModel& model, const PointSamples& s) {
  std::vector<double> e(s.size(), kNaN);
  for (int i = 0; i < s.size(); ++i) {
    double sum = 0.0;
    int n = 0;
    const double theta = s.theta.empty() ? 0.0 : s.theta[i];
    for (int ch = 0; ch < s.num_channels; ++ch) {
      const double m = model.Eval(ch, s.r_mm[i], theta), v = s.value[i * s.num_channels + ch];
      if (m > 0.0 && v > 0.0 && std::isfinite(m) && std::isfinite(v)) {
        sum += std::log(m) - std::log(v);
        ++n;
      }
    }
    if (n > 0) e[i] = sum / n;
  }
  return e;
}

int CountReduced(const PointModel& model, int max_terms) {
  int reduced = 0;
  for (const ExpProfile& p : model.profiles) reduced += p.num_terms() < max_terms ? 1 : 0;
  return reduced;
}

}  // namespace

const std::vector<std::string>& KnownVariantNames() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> v;
    for (const KnownVariant& k : kKnown) v.push_back(k.name);
    return v;
  }();
  return names;
}

VariantSpec ParseVariantName(const std::string& name, int max_terms) {
  VariantSpec spec;
  spec.name = name;
  spec.max_terms = max_terms;
  for (const KnownVariant& k : kKnown) {
    if (name != k.name) continue;
    spec.kind = k.kind;
    spec.num_segments = k.num_segments;
    spec.shared_falloff = k.shared_falloff;
    if (k.kind == VariantKind::kDipole) spec.max_terms = 1;
    return spec;
  }
  // segL_channel / segL_shared for any L of kMaxVariantSegments and below: the name must be the
  // canonical spelling of what it scans to (no sign, leading zeros or trailing characters).
  int segments = 0;
  char kind[8] = {};
  if (std::sscanf(name.c_str(), "seg%d_%7[a-z]", &segments, kind) == 2 && segments >= 2 &&
      segments <= kMaxVariantSegments && name == "seg" + std::to_string(segments) + "_" + kind &&
      (std::string(kind) == "channel" || std::string(kind) == "shared")) {
    spec.kind = VariantKind::kExponential;
    spec.num_segments = segments;
    spec.shared_falloff = std::string(kind) == "shared";
    return spec;
  }
  std::string known;
  for (const std::string& n : KnownVariantNames()) known += (known.empty() ? "" : ", ") + n;
  throw ConfigError("unknown model variant '" + name + "' (known: " + known +
                    "; segL_channel and segL_shared for any L in 2.." +
                    std::to_string(kMaxVariantSegments) + ")");
}

DipoleModel DipoleModelOf(const VariantSpec& spec) {
  return spec.name == "dipole_better" ? DipoleModel::kBetter : DipoleModel::kJensen;
}

bool FitStageOptions::Check(std::string* why) const {
  std::string inner;
  if (!exp.Check(&inner)) {
    if (why) *why = "fitting: " + inner;
    return false;
  }
  if (!dipole.Check(&inner)) {
    if (why) *why = "dipole: " + inner;
    return false;
  }
  if (!(isotropy_z > 0.0 && std::isfinite(isotropy_z))) {
    if (why) *why = "isotropy_z must be a positive number";
    return false;
  }
  return true;
}

std::ostream& operator<<(std::ostream& os, const FitStageOptions& o) {
  return os << "FitStageOptions{" << o.exp << ", " << o.dipole
            << ", merge_identical_channels=" << o.merge_identical_channels
            << ", isotropy_test=" << o.isotropy_test << ", isotropy_z=" << o.isotropy_z << "}";
}

void FitStageCounters::Add(const FitStageCounters& o) {
  points += o.points;
  points_without_samples += o.points_without_samples;
  fits += o.fits;
  fits_failed += o.fits_failed;
  channel_fits_merged += o.channel_fits_merged;
  anisotropic_fits_skipped += o.anisotropic_fits_skipped;
  profiles_reduced_order += o.profiles_reduced_order;
}

std::ostream& operator<<(std::ostream& os, const FitStageCounters& c) {
  return os << "FitStageCounters{points=" << c.points
            << ", without_samples=" << c.points_without_samples << ", fits=" << c.fits
            << ", failed=" << c.fits_failed << ", channels_merged=" << c.channel_fits_merged
            << ", anisotropic_skipped=" << c.anisotropic_fits_skipped
            << ", reduced_order=" << c.profiles_reduced_order << "}";
}

namespace {

// Adds the time since `start` to (*seconds)[v] when it goes out of scope (a variant's loop body
// has several exits).
struct VariantTimer {
  std::vector<double>* seconds;
  size_t v;
  std::chrono::steady_clock::time_point start;
  ~VariantTimer() {
    if (seconds != nullptr && v < seconds->size())
      (*seconds)[v] +=
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
};

}  // namespace

double IsotropyScore(const std::vector<double>& e,
                     const std::vector<double>& r_mm,
                     const std::vector<double>& theta,
                     int num_segments) {
  const int wedges = 2 * num_segments;
  // Per wedge (and pooled, index `wedges`): the normal equations of e ~ a + b r.
  struct Sums {
    double n = 0, r = 0, rr = 0, e = 0, re = 0, ee = 0;
    void Add(double ri, double ei) {
      n += 1;
      r += ri;
      rr += ri * ri;
      e += ei;
      re += ri * ei;
      ee += ei * ei;
    }
    // Explained sum of squares of the (1, r) regression (about zero, not about the mean).
    double Explained() const {
      const double det = n * rr - r * r;
      if (n < 1) return 0.0;
      if (!(det > 1e-12 * n * rr)) return e * e / n;  // one distance only: the mean alone
      const double a = (rr * e - r * re) / det, b = (n * re - r * e) / det;
      return a * e + b * re;
    }
  };
  std::vector<Sums> sums(wedges + 1);
  for (size_t i = 0; i < e.size(); ++i) {
    if (!std::isfinite(e[i])) continue;
    int w = static_cast<int>(theta[i] / kTwoPi * wedges);
    w = std::clamp(w, 0, wedges - 1);
    sums[w].Add(r_mm[i], e[i]);
    sums[wedges].Add(r_mm[i], e[i]);
  }
  double explained = 0.0, total = 0.0;
  int used_wedges = 0;
  for (int w = 0; w < wedges; ++w) {
    explained += sums[w].Explained();
    total += sums[w].ee;
    used_wedges += sums[w].n >= 2 ? 1 : 0;
  }
  const double n = sums[wedges].n;
  const double dof = 2.0 * used_wedges - 2.0;
  const double residual_dof = n - 2.0 * used_wedges;
  if (dof < 1.0 || residual_dof < 1.0) return 0.0;  // too few samples to tell: isotropic
  const double sigma2 = std::max(total - explained, 0.0) / residual_dof;
  const double direction = std::max(explained - sums[wedges].Explained(), 0.0);
  if (!(sigma2 > 0.0)) return direction > 0.0 ? std::numeric_limits<double>::infinity() : 0.0;
  return (direction / sigma2 - dof) / std::sqrt(2.0 * dof);
}

std::vector<PointResult> FitVariants(const PointSamples& samples,
                                     const std::vector<VariantSpec>& variants,
                                     const FitStageOptions& options,
                                     FitStageCounters* counters,
                                     std::vector<double>* variant_seconds) {
  FitStageCounters local;
  local.points = 1;
  std::vector<PointResult> results(variants.size());
  if (samples.size() == 0) {
    local.points_without_samples = 1;
    for (PointResult& r : results) r.status = PointStatus::kNoSamples;
    if (counters) counters->Add(local);
    return results;
  }
  const int channels = samples.num_channels;
  const bool merge = options.merge_identical_channels && ChannelsIdentical(samples);
  const PointSamples first = merge ? FirstChannel(samples) : PointSamples{};
  const PointSamples& fit_samples = merge ? first : samples;

  // The isotropic fits inside the exponential fits, per channel [0] and shared [1]: the
  // anisotropic variants start from the isotropic variant's instead of fitting it again.
  FitStart starts[2];
  auto fit_exp = [&](int segments, bool shared, PointModel* model) -> bool {
    ExpFitOptions o = options.exp;
    o.num_segments = segments;
    o.shared_falloff = shared && fit_samples.num_channels > 1;
    PointFit fit = FitPointModel(fit_samples, o, &starts[shared ? 1 : 0]);
    ++local.fits;
    if (merge) local.channel_fits_merged += channels - 1;
    if (!fit.report.converged) {
      ++local.fits_failed;
      return false;
    }
    fit.model.shared_falloff = shared;
    if (shared && fit_samples.num_channels == 1) fit.model.channel_scale.assign(1, 1.0);
    *model = merge ? WidenChannels(fit.model, channels) : fit.model;
    local.profiles_reduced_order += CountReduced(*model, o.max_terms);
    return true;
  };

  // The isotropic fits, computed once and shared by the isotropy test and the copies.
  bool have_iso[2] = {false, false};
  bool iso_ok[2] = {false, false};
  PointModel iso[2];
  auto isotropic = [&](bool shared, PointModel** model) -> bool {
    const int k = shared ? 1 : 0;
    if (!have_iso[k]) {
      iso_ok[k] = fit_exp(1, shared, &iso[k]);
      have_iso[k] = true;
    }
    *model = &iso[k];
    return iso_ok[k];
  };
  int tested_segments = 0;
  bool is_isotropic = false;
  auto tests_isotropic = [&](int segments) -> bool {
    if (!options.isotropy_test || samples.theta.empty()) return false;
    if (tested_segments != segments) {
      PointModel* shared_iso = nullptr;
      tested_segments = segments;
      is_isotropic = false;
      if (isotropic(true, &shared_iso)) {
        const std::vector<double> e = LogResiduals(*shared_iso, samples);
        is_isotropic = IsotropyScore(e, samples.r_mm, samples.theta, segments) < options.isotropy_z;
      }
    }
    return is_isotropic;
  };

  // Fewer segments first, so that an anisotropic fit starts from the next coarser one
  // (FitStart) whatever the order of the config's list.
  std::vector<size_t> order(variants.size());
  std::iota(order.begin(), order.end(), size_t{0});
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return variants[a].num_segments < variants[b].num_segments;
  });
  for (const size_t v : order) {
    const auto start = std::chrono::steady_clock::now();
    const VariantTimer timer{variant_seconds, v, start};
    const VariantSpec& spec = variants[v];
    PointResult& result = results[v];
    result.status = PointStatus::kFailed;
    if (spec.kind == VariantKind::kDipole) {
      DipoleFitOptions o = options.dipole;
      o.model = DipoleModelOf(spec);
      std::vector<double> value(fit_samples.size());
      std::vector<DipoleParams> params;
      bool ok = true;
      for (int ch = 0; ch < fit_samples.num_channels && ok; ++ch) {
        for (int i = 0; i < fit_samples.size(); ++i)
          value[i] = fit_samples.value[i * fit_samples.num_channels + ch];
        const DipoleFit fit =
            FitDipole(fit_samples.r_mm.data(), value.data(), fit_samples.size(), o);
        ++local.fits;
        if (!fit.report.converged) {
          ++local.fits_failed;
          ok = false;
          break;
        }
        params.push_back({fit.medium, fit.log_scale});
      }
      if (!ok) continue;
      if (merge) {
        local.channel_fits_merged += channels - 1;
        params.assign(channels, params[0]);
      }
      result.dipole = std::move(params);
      result.status = PointStatus::kFitted;
      continue;
    }
    PointModel* iso_model = nullptr;
    if (spec.num_segments == 1) {
      if (isotropic(spec.shared_falloff, &iso_model)) {
        result.model = *iso_model;
        result.status = PointStatus::kFitted;
      }
      continue;
    }
    if (tests_isotropic(spec.num_segments) && isotropic(spec.shared_falloff, &iso_model)) {
      ++local.anisotropic_fits_skipped;
      result.model = ReplicateSegments(*iso_model, spec.num_segments);
      result.status = PointStatus::kFitted;
      continue;
    }
    if (fit_exp(spec.num_segments, spec.shared_falloff, &result.model))
      result.status = PointStatus::kFitted;
  }
  if (counters) counters->Add(local);
  return results;
}

namespace {

// The fitted dipole of one channel of a dipole variant's result.
DipoleFit ChannelDipole(const VariantSpec& spec, const PointResult& result, int channel) {
  DipoleFit fit;
  fit.model = DipoleModelOf(spec);
  fit.medium = result.dipole[channel].medium;
  fit.log_scale = result.dipole[channel].log_scale;
  return fit;
}

}  // namespace

double EvalVariant(
    const VariantSpec& spec, const PointResult& result, int channel, double r_mm, double theta) {
  if (result.status != PointStatus::kFitted && result.status != PointStatus::kInterpolated)
    return kNaN;
  if (spec.kind == VariantKind::kDipole) {
    return ChannelDipole(spec, result, channel).Eval(r_mm);
  }
  return result.model.Eval(channel, r_mm, theta);
}

PointEvaluator::PointEvaluator(const PointSamples& samples, int channels)
    : samples_(samples), channels_(channels) {}

PointEvaluator::~PointEvaluator() = default;

void PointEvaluator::Eval(const VariantSpec& spec, const PointResult& result, double* rd) {
  const int n = samples_.size();
  const bool fitted =
      result.status == PointStatus::kFitted || result.status == PointStatus::kInterpolated;
  if (spec.kind == VariantKind::kDipole && fitted &&
      static_cast<int>(result.dipole.size()) == channels_) {
    // Each channel's dipole over every sample, its constants computed once.
    std::vector<double> channel_rd(n);
    for (int ch = 0; ch < channels_; ++ch) {
      ChannelDipole(spec, result, ch).Eval(samples_.r_mm.data(), n, channel_rd.data());
      for (int i = 0; i < n; ++i) rd[static_cast<size_t>(i) * channels_ + ch] = channel_rd[i];
    }
    return;
  }
  if (spec.kind == VariantKind::kDipole || !fitted || result.model.num_channels != channels_ ||
      static_cast<int>(samples_.theta.size()) != n) {
    for (int i = 0; i < n; ++i)
      EvalVariantChannels(spec,
                          result,
                          channels_,
                          samples_.r_mm[i],
                          samples_.theta.empty() ? 0.0 : samples_.theta[i],
                          rd + static_cast<size_t>(i) * channels_);
    return;
  }
  const int L = result.model.num_segments;
  auto it = std::find_if(rows_.begin(), rows_.end(), [L](const auto& e) { return e.first == L; });
  if (it == rows_.end()) {
    rows_.emplace_back(
        L, std::make_unique<SegmentRows>(samples_.r_mm.data(), samples_.theta.data(), n, L));
    it = rows_.end() - 1;
  }
  EvalPointModel(result.model, *it->second, rd);
}

void EvalVariantChannels(const VariantSpec& spec,
                         const PointResult& result,
                         int channels,
                         double r_mm,
                         double theta,
                         double* rd) {
  if (spec.kind == VariantKind::kDipole || result.model.num_channels != channels ||
      (result.status != PointStatus::kFitted && result.status != PointStatus::kInterpolated)) {
    for (int ch = 0; ch < channels; ++ch) rd[ch] = EvalVariant(spec, result, ch, r_mm, theta);
    return;
  }
  result.model.EvalChannels(r_mm, theta, rd);
}

}  // namespace lucent
