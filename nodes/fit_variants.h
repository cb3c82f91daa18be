#pragma once

// The fitting stage of `lucent fit`: every model variant the fit config asks for, for one lit
// point xi, from its valid samples (nodes/sample_binning.h). A node body: no graph, no file.
//
// Variants are named as in the run file and the report:
//   iso_channel, iso_shared          Eq. 1 per channel / Eq. 5 (one fall-off, channel scales)
//   seg4_channel, seg4_shared        Eq. 3 / Eq. 5 with L = 4 direction segments
//   seg8_channel, seg8_shared        the same with L = 8
//   seg12_..., seg16_...             L = 12, 16; segL_channel / segL_shared parse for any
//                                    L in 2..kMaxVariantSegments
//   dipole_jensen, dipole_better     the dipole baselines (model/dipole_fitter.h), per channel
//
// What the stage skips because the samples do not need it (each counted in FitStageCounters):
//   - channels whose values are identical in every sample are fitted once and the result copied;
//   - anisotropic variants are not fitted when an isotropy test on the residuals of the
//     isotropic fit finds no direction dependence beyond noise: the isotropic profiles are then
//     copied into every segment (the anisotropic fit could not lower the error);
//   - terms that do not pay are dropped by the fitter itself (model/exp_fitter.h: merged
//     fall-offs, negligible or unsupported terms), counted as reduced order;
//   - a point without valid samples is recorded as such, without a fit.
//
// Isotropy test: with e_i the log residuals of the isotropic shared fit and sigma^2 their
// variance about those fits, the residuals of each of 2L direction wedges are regressed on
// (1, r); what these regressions explain beyond one pooled (1, r) regression, divided by
// sigma^2, is chi^2 with dof = 4L - 2 degrees of freedom when the profile does not depend on
// direction. The point counts as isotropic when (chi^2 - dof) / sqrt(2 dof) < isotropy_z.

#include "model/dipole_fitter.h"
#include "model/exp_fitter.h"
#include "storage/run_file.h"

#include <cstdint>
#include <memory>
#include <ostream>
#include <string>
#include <utility>
#include <vector>

namespace lucent {

class SegmentRows;  // model/exp_batch.h

// The most direction segments a variant may have (the run file's limit).
inline constexpr int kMaxVariantSegments = 64;

// The variant names the fit stage lists, in the order of the paper's Table 1 (segL of other L
// parse too).
const std::vector<std::string>& KnownVariantNames();

// The VariantSpec of a listed name or of segL_channel / segL_shared (2 <= L <=
// kMaxVariantSegments, no leading zeros); ConfigError "unknown model variant 'NAME' (known: ...)"
// otherwise. `max_terms` sets the room for terms of exponential variants.
VariantSpec ParseVariantName(const std::string& name, int max_terms);

// True for the dipole variants named dipole_better (d'Eon 2012); false for Jensen's.
DipoleModel DipoleModelOf(const VariantSpec& spec);

// How the fit stage runs.
struct FitStageOptions {
  // The exponential fitter (max_terms, outliers, solver ...); num_segments and shared_falloff
  // are set per variant. The pipeline fits radial bins of the samples (docs/fitters.md: about
  // 4x faster for +0.2..1 % in logE), where the fitter alone defaults to every sample.
  // Three more pipeline choices, measured on the analytic validation scenes (docs/fitters.md
  // "Per-channel samples"): no slowest term is dropped for decaying little over the samples
  // (min_decay 0: a Burley-like 1/r tail is fitted with one, and the reach test of the binning
  // keeps noise floors out), no term for being visible at few samples (min_term_samples 0: an
  // 8-segment fit sees its fast near-field term at one or two samples per segment), and the
  // wedge restart only when more than 2 % of the samples stay rejected.
  ExpFitOptions exp = [] {
    ExpFitOptions o;
    o.sample_budget = SampleBudget::kRadialBins;
    o.min_decay = 0.0;
    o.min_term_samples = 0.0;
    o.wedge_restart_fraction = 0.02;
    return o;
  }();
  // The dipole fitter; its model is set per variant. Radial bins as for exp.
  DipoleFitOptions dipole = [] {
    DipoleFitOptions o;
    o.radial_bins = 64;
    return o;
  }();
  // Fit channels with identical values once.
  bool merge_identical_channels = true;
  // Skip anisotropic fits where the isotropy test finds no direction dependence.
  bool isotropy_test = true;
  // Standard deviations of the chi^2 statistic above its mean that count as anisotropic.
  double isotropy_z = 4.0;

  // True when every field is in range; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const FitStageOptions& options);

// What the fit stage did, summed over points.
struct FitStageCounters {
  // Points seen, and points without valid samples.
  int64_t points = 0;
  int64_t points_without_samples = 0;
  // Fits run (one per variant and point, except the skipped ones) and fits that failed.
  int64_t fits = 0;
  int64_t fits_failed = 0;
  // Fits of identical channels done once.
  int64_t channel_fits_merged = 0;
  // Anisotropic fits not run because the point tested isotropic.
  int64_t anisotropic_fits_skipped = 0;
  // Profiles with fewer terms than max_terms.
  int64_t profiles_reduced_order = 0;

  void Add(const FitStageCounters& other);
};

std::ostream& operator<<(std::ostream& os, const FitStageCounters& counters);

// Fits every variant to one point's samples. The results (in the order of `variants`) have
// status kFitted, kFailed or kNoSamples; log_error is left empty (the error stage fills it once
// the texture is known). Deterministic. Options must pass Check(). With `variant_seconds`
// (sized as variants), each variant's wall time is added to its entry (an isotropic fit shared
// with the isotropy test counts for the variant that first needs it).
std::vector<PointResult> FitVariants(const PointSamples& samples,
                                     const std::vector<VariantSpec>& variants,
                                     const FitStageOptions& options,
                                     FitStageCounters* counters,
                                     std::vector<double>* variant_seconds = nullptr);

// Rd of a fitted point for one channel at distance r_mm in direction theta (the model of the
// variant: Eq. 1/3/5, or the dipole with its scale); NaN unless the status is kFitted or
// kInterpolated.
double EvalVariant(
    const VariantSpec& spec, const PointResult& result, int channel, double r_mm, double theta);
// EvalVariant of channels 0..channels-1 into rd (the same values), each profile evaluated once.
void EvalVariantChannels(const VariantSpec& spec,
                         const PointResult& result,
                         int channels,
                         double r_mm,
                         double theta,
                         double* rd);

// EvalVariantChannels at every sample of one lit point, for variant after variant: the
// exponential variants' at once (model/exp_batch.h, vectorised; the samples' segment rows built
// once per L and shared by the variants that have it), the dipole's sample by sample. The
// values equal EvalVariantChannels' to rounding.
class PointEvaluator {
 public:
  PointEvaluator(const PointSamples& samples, int channels);
  ~PointEvaluator();
  // rd[i * channels + ch] for every sample i and channel ch.
  void Eval(const VariantSpec& spec, const PointResult& result, double* rd);

 private:
  const PointSamples& samples_;
  int channels_;
  std::vector<std::pair<int, std::unique_ptr<SegmentRows>>> rows_;  // by L
};

// The isotropy statistic of the header comment, (chi^2 - dof) / sqrt(2 dof), for the residuals
// e (per sample; NaN entries are skipped) at distances r_mm and directions theta, with L
// segments; 0 when there are too few samples to tell.
double IsotropyScore(const std::vector<double>& e,
                     const std::vector<double>& r_mm,
                     const std::vector<double>& theta,
                     int num_segments);

}  // namespace lucent
