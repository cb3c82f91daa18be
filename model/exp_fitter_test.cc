// Recovery tests: profiles synthesised from known parameters on a camera-like pixel grid, with
// and without multiplicative noise, fitted and compared with named tolerances; and the bad input
// every fitter must survive.

#include "model/exp_fitter.h"

#include "model/fit_fixtures.h"
#include "model/stress_profiles.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <string>

namespace lucent {
namespace {

using fixtures::GridSamples;
using fixtures::Synthesize;

// RMS of ln(fit / truth) over the sample positions and channels: logE against the truth.
double LogErrorAgainstTruth(const PointModel& fit, const PointModel& truth, const PointSamples& s) {
  double sum = 0.0;
  int count = 0;
  for (int i = 0; i < s.size(); ++i)
    for (int ch = 0; ch < s.num_channels; ++ch) {
      const double e =
          std::log(fit.Eval(ch, s.r_mm[i], s.theta[i]) / truth.Eval(ch, s.r_mm[i], s.theta[i]));
      sum += e * e;
      ++count;
    }
  return std::sqrt(sum / count);
}

void ExpectProfileNear(const ExpProfile& fit, const ExpProfile& truth, double max_rel_error) {
  ASSERT_EQ(fit.num_terms(), truth.num_terms()) << "fit " << fit << " truth " << truth;
  for (int k = 0; k < truth.num_terms(); ++k) {
    EXPECT_NEAR(fit.c[k], truth.c[k], max_rel_error * truth.c[k]) << fit << " vs " << truth;
    EXPECT_NEAR(
        fit.falloff_per_mm[k], truth.falloff_per_mm[k], max_rel_error * truth.falloff_per_mm[k])
        << fit << " vs " << truth;
  }
}

const ExpProfile kOneTerm{{1.0}, {2.0}};
const ExpProfile kTwoTerms{{3.0, 0.5}, {8.0, 1.5}};
const ExpProfile kThreeTerms{{10.0, 2.0, 0.3}, {12.0, 3.0, 0.8}};

struct RecoveryCase {
  const ExpProfile* truth;
  double noise;
  // Tolerance on every c_k and d_k.
  double max_rel_error;
  // Bound on logE of the fitted model against the generating one.
  double max_log_error;
};

class IsotropicRecovery : public ::testing::TestWithParam<RecoveryCase> {};

TEST_P(IsotropicRecovery, RecoversParameters) {
  const RecoveryCase& c = GetParam();
  for (uint32_t seed = 1; seed <= 5; ++seed) {
    PointSamples s = GridSamples(/*pitch_mm=*/0.15, /*radius_mm=*/3.0, /*channels=*/1);
    const PointModel truth = MakeIsotropicModel({*c.truth});
    Synthesize(truth, c.noise, seed, &s);
    ExpFitOptions options;
    options.max_terms = c.truth->num_terms();
    const PointFit fit = FitPointModel(s, options);
    ASSERT_TRUE(fit.report.converged) << fit.report;
    ASSERT_EQ(fit.model.profiles.size(), 1u);
    EXPECT_EQ(fit.report.num_terms, c.truth->num_terms()) << fit.report;
    ExpectProfileNear(fit.model.profiles[0], *c.truth, c.max_rel_error);
    EXPECT_LT(LogErrorAgainstTruth(fit.model, truth, s), c.max_log_error) << "seed " << seed;
  }
}

INSTANTIATE_TEST_SUITE_P(
    Profiles,
    IsotropicRecovery,
    ::testing::Values(
        RecoveryCase{&kOneTerm, 0.0, /*max_rel_error=*/1e-8, /*max_log_error=*/1e-9},
        RecoveryCase{&kTwoTerms, 0.0, /*max_rel_error=*/1e-6, /*max_log_error=*/1e-8},
        RecoveryCase{&kThreeTerms, 0.0, /*max_rel_error=*/1e-5, /*max_log_error=*/1e-7},
        RecoveryCase{&kOneTerm, 0.02, /*max_rel_error=*/0.01, /*max_log_error=*/0.004},
        RecoveryCase{&kTwoTerms, 0.02, /*max_rel_error=*/0.05, /*max_log_error=*/0.004},
        RecoveryCase{&kThreeTerms, 0.02, /*max_rel_error=*/0.25, /*max_log_error=*/0.005}));

TEST(ExpFitter, SharedFalloffRecoversScalesAndShape) {
  for (double noise : {0.0, 0.02}) {
    PointSamples s = GridSamples(0.15, 3.0, 3);
    PointModel truth;
    truth.num_channels = 3;
    truth.shared_falloff = true;
    truth.channel_scale = {1.0, 0.7, 0.4};
    truth.profiles = {kTwoTerms};
    Synthesize(truth, noise, 7, &s);
    ExpFitOptions options;
    options.max_terms = 2;
    options.shared_falloff = true;
    const PointFit fit = FitPointModel(s, options);
    ASSERT_TRUE(fit.report.converged) << fit.report;
    ASSERT_EQ(fit.model.profiles.size(), 1u);
    const double tol = noise == 0.0 ? 1e-6 : 0.03;
    ExpectProfileNear(fit.model.profiles[0], kTwoTerms, tol);
    for (int ch = 0; ch < 3; ++ch)
      EXPECT_NEAR(fit.model.channel_scale[ch],
                  truth.channel_scale[ch],
                  (noise == 0.0 ? 1e-8 : 0.005) * truth.channel_scale[ch]);
    EXPECT_LT(LogErrorAgainstTruth(fit.model, truth, s), noise == 0.0 ? 1e-7 : 0.004);
  }
}

TEST(ExpFitter, PerChannelFitsEachChannel) {
  PointSamples s = GridSamples(0.15, 3.0, 3);
  const PointModel truth = MakeIsotropicModel({kOneTerm, kTwoTerms, ExpProfile{{2.0}, {0.7}}});
  Synthesize(truth, 0.0, 3, &s);
  ExpFitOptions options;
  options.max_terms = 3;
  const PointFit fit = FitPointModel(s, options);
  ASSERT_TRUE(fit.report.converged) << fit.report;
  ASSERT_EQ(fit.model.profiles.size(), 3u);
  // max_terms = 3 on one- and two-term data: the redundant terms are removed.
  ExpectProfileNear(fit.model.profiles[0], kOneTerm, 1e-6);
  ExpectProfileNear(fit.model.profiles[1], kTwoTerms, 1e-5);
  ExpectProfileNear(fit.model.profiles[2], ExpProfile{{2.0}, {0.7}}, 1e-6);
}

PointModel AnisotropicTruthForMasks();

// Marks the values of channel ch beyond r_max as "not a sample of this channel" (NaN), as the
// binning does for a channel that has fallen below its noise threshold.
void DropTail(int ch, double r_max, PointSamples* s) {
  for (int i = 0; i < s->size(); ++i)
    if (s->r_mm[i] > r_max)
      s->value[i * s->num_channels + ch] = std::numeric_limits<double>::quiet_NaN();
}

TEST(ExpFitter, EveryChannelFitsItsOwnSamples) {
  // Channel 2 ends at 1 mm, channel 1 at 2 mm, channel 0 reaches 3 mm: each per-channel fit sees
  // its own range, exactly, and channel 0 keeps its tail (a sample of another channel's NaN is
  // still channel 0's sample).
  PointSamples s = GridSamples(0.15, 3.0, 3);
  const ExpProfile slow{{2.0}, {0.7}};
  const PointModel truth = MakeIsotropicModel({slow, kTwoTerms, kOneTerm});
  Synthesize(truth, 0.0, 3, &s);
  DropTail(2, 1.0, &s);
  DropTail(1, 2.0, &s);
  ExpFitOptions options;
  options.max_terms = 3;
  for (SampleBudget budget : {SampleBudget::kAll, SampleBudget::kRadialBins}) {
    options.sample_budget = budget;
    const PointFit fit = FitPointModel(s, options);
    ASSERT_TRUE(fit.report.converged) << fit.report;
    ASSERT_EQ(fit.model.profiles.size(), 3u);
    const double tol = budget == SampleBudget::kAll ? 1e-6 : 2e-3;
    ExpectProfileNear(fit.model.profiles[0], slow, tol);
    ExpectProfileNear(fit.model.profiles[1], kTwoTerms, 10 * tol);
    ExpectProfileNear(fit.model.profiles[2], kOneTerm, tol);
    // The samples not valid in every channel are counted, not lost.
    int partial = 0;
    for (int i = 0; i < s.size(); ++i) partial += s.r_mm[i] > 1.0 ? 1 : 0;
    EXPECT_EQ(fit.report.num_invalid, partial);
  }
}

TEST(ExpFitter, SharedFalloffUsesEveryChannelsOwnSamples) {
  // Eq. 5 on samples whose channels end at different distances: each channel's residuals run
  // over its own samples, so the shared profile and the scales come back exactly, and the fit
  // equals the one of the complete data (noise-free) to the solver's precision.
  for (double noise : {0.0, 0.02}) {
    PointSamples s = GridSamples(0.15, 3.0, 3);
    PointModel truth;
    truth.num_channels = 3;
    truth.shared_falloff = true;
    truth.channel_scale = {1.0, 0.7, 0.4};
    truth.profiles = {kTwoTerms};
    Synthesize(truth, noise, 11, &s);
    PointSamples cut = s;
    DropTail(2, 0.8, &cut);
    DropTail(1, 1.6, &cut);
    for (SampleBudget budget : {SampleBudget::kAll, SampleBudget::kRadialBins}) {
      ExpFitOptions options;
      options.max_terms = 2;
      options.shared_falloff = true;
      options.sample_budget = budget;
      const PointFit fit = FitPointModel(cut, options);
      ASSERT_TRUE(fit.report.converged) << fit.report;
      ASSERT_EQ(fit.model.profiles.size(), 1u);
      const double tol = noise == 0.0 ? (budget == SampleBudget::kAll ? 1e-6 : 3e-3) : 0.05;
      ExpectProfileNear(fit.model.profiles[0], kTwoTerms, tol);
      for (int ch = 0; ch < 3; ++ch)
        EXPECT_NEAR(fit.model.channel_scale[ch],
                    truth.channel_scale[ch],
                    (noise == 0.0 ? 10 * tol : 0.01) * truth.channel_scale[ch]);
      // The tail (samples beyond 1.6 mm hold channel 0 alone) is used: its samples are inliers.
      EXPECT_EQ(fit.report.num_samples + fit.report.num_outliers, cut.size()) << fit.report;
      EXPECT_LT(LogErrorAgainstTruth(fit.model, truth, s), noise == 0.0 ? 1e-5 : 0.006);
    }
  }
}

TEST(ExpFitter, SharedFalloffOnSamplesOfEveryChannelOnly) {
  // shared_every_channel: the old rule, only the samples valid in every channel enter Eq. 5.
  PointSamples s = GridSamples(0.15, 3.0, 3);
  PointModel truth;
  truth.num_channels = 3;
  truth.shared_falloff = true;
  truth.channel_scale = {1.0, 0.7, 0.4};
  truth.profiles = {kTwoTerms};
  Synthesize(truth, 0.0, 13, &s);
  DropTail(2, 1.2, &s);
  int every = 0;
  for (int i = 0; i < s.size(); ++i) every += s.r_mm[i] <= 1.2 ? 1 : 0;
  ExpFitOptions options;
  options.max_terms = 2;
  options.shared_falloff = true;
  const PointFit own = FitPointModel(s, options);
  options.shared_every_channel = true;
  const PointFit old_rule = FitPointModel(s, options);
  ASSERT_TRUE(own.report.converged && old_rule.report.converged);
  EXPECT_EQ(own.report.num_samples + own.report.num_outliers, s.size());
  EXPECT_EQ(old_rule.report.num_samples + old_rule.report.num_outliers, every);
  EXPECT_LT(every, s.size());
  ExpectProfileNear(old_rule.model.profiles[0], kTwoTerms, 1e-5);
}

TEST(ExpFitter, SharedAnisotropicFitUsesEveryChannelsOwnSamples) {
  // Eq. 5 with 8 segments (the recovery test's settings) on samples whose blue ends at 1 mm and
  // green at 2 mm: as accurate as the fit of the complete samples.
  PointSamples full = GridSamples(0.1, 3.0, 3);
  const PointModel truth = AnisotropicTruthForMasks();
  Synthesize(truth, 0.0, 5, &full);
  PointSamples cut = full;
  DropTail(2, 1.0, &cut);
  DropTail(1, 2.0, &cut);
  ExpFitOptions options;
  options.max_terms = 2;
  options.num_segments = 8;
  options.shared_falloff = true;
  options.segment_sweeps = 8;
  const PointFit fit = FitPointModel(cut, options);
  ASSERT_TRUE(fit.report.converged) << fit.report;
  const PointFit reference = FitPointModel(full, options);
  ASSERT_TRUE(reference.report.converged) << reference.report;
  for (int ch = 0; ch < 3; ++ch)
    EXPECT_NEAR(fit.model.channel_scale[ch], truth.channel_scale[ch], 1e-3);
  const double error = LogErrorAgainstTruth(fit.model, truth, full);
  const double reference_error = LogErrorAgainstTruth(reference.model, truth, full);
  EXPECT_LT(error, /*max_log_error=*/1e-4) << "complete samples: " << reference_error;
}

// An anisotropic truth: segment l has a profile of 1..3 terms with direction-dependent scales
// and fall-offs (a preferred direction, as in veined marble).
PointModel AnisotropicTruth(int num_segments, int channels, bool shared, int terms = 2) {
  PointModel m;
  m.num_segments = num_segments;
  m.num_channels = channels;
  m.shared_falloff = shared;
  m.channel_scale = shared ? std::vector<double>{1.0, 0.6, 0.3} : std::vector<double>{1.0};
  m.channel_scale.resize(channels);
  const int sets = shared ? 1 : channels;
  for (int set = 0; set < sets; ++set)
    for (int l = 0; l < num_segments; ++l) {
      const double theta = kTwoPi * l / num_segments;
      const double stretch = 1.0 + 0.4 * std::cos(theta - 0.5) + 0.1 * set;
      ExpProfile p{{3.0 * (1.0 + 0.3 * std::sin(theta)), 0.5 * stretch},
                   {8.0 / stretch, 1.5 / stretch}};
      if (terms == 1) p = ExpProfile{{p.c[0]}, {p.falloff_per_mm[1]}};
      if (terms == 3) {
        p.c.insert(p.c.begin(), 12.0 * (1.0 + 0.2 * std::cos(theta)));
        p.falloff_per_mm.insert(p.falloff_per_mm.begin(), 20.0 / stretch);
      }
      m.profiles.push_back(p);
    }
  return m;
}

class AnisotropicRecovery : public ::testing::TestWithParam<std::tuple<bool, double, int>> {};

PointModel AnisotropicTruthForMasks() { return AnisotropicTruth(8, 3, /*shared=*/true); }

TEST_P(AnisotropicRecovery, RecoversEverySegment) {
  const auto [shared, noise, terms] = GetParam();
  const int channels = 3;
  // The fast third term (14..33/mm) lives within 0.3 mm of the spot: a finer grid shows it to
  // more than a few pixels per direction.
  PointSamples s = terms == 3 ? GridSamples(0.05, 2.0, channels) : GridSamples(0.1, 3.0, channels);
  const PointModel truth = AnisotropicTruth(8, channels, shared, terms);
  Synthesize(truth, noise, 11, &s);
  ExpFitOptions options;
  options.max_terms = terms;
  options.num_segments = 8;
  options.shared_falloff = shared;
  options.segment_sweeps = 8;
  const PointFit fit = FitPointModel(s, options);
  ASSERT_TRUE(fit.report.converged) << fit.report;
  ASSERT_EQ(fit.model.profiles.size(), truth.profiles.size()) << fit.report;
  SCOPED_TRACE(::testing::Message() << fit.report);
  for (const FitReport& r : fit.segment_reports) EXPECT_TRUE(r.converged) << r;
  // Parameters, except for three terms under noise: at 2 % noise and fall-offs 2.5x apart,
  // eight directions' worth of three-term parameters are not determined by any fit (some
  // segments rightly settle for two terms), so there only the curve is compared.
  if (noise == 0.0 || terms < 3) {
    const double max_rel_error = noise == 0.0 ? 2e-3 : 0.15;
    for (size_t p = 0; p < truth.profiles.size(); ++p)
      ExpectProfileNear(fit.model.profiles[p], truth.profiles[p], max_rel_error);
  }
  EXPECT_LT(LogErrorAgainstTruth(fit.model, truth, s), noise == 0.0 ? 1e-4 : 0.006);
  // The anisotropic model must explain the data better than the isotropic one.
  ExpFitOptions iso = options;
  iso.num_segments = 1;
  const PointFit iso_fit = FitPointModel(s, iso);
  ASSERT_TRUE(iso_fit.report.converged);
  EXPECT_LT(fit.report.final_cost, 0.5 * iso_fit.report.final_cost);
}

INSTANTIATE_TEST_SUITE_P(Variants,
                         AnisotropicRecovery,
                         ::testing::Combine(::testing::Bool(),
                                            ::testing::Values(0.0, 0.02),
                                            ::testing::Values(1, 2, 3)));

// The sample budgets against every sample, on the same data: radial bins lose a little
// information, not the answer; subsampling loses what it drops. Bounds are the measured values
// (in the instantiation's comments) with a margin of about 1.5x.
struct BudgetCase {
  SampleBudget budget;
  // logE against the truth: noise-free isotropic (the bias of binning), noisy isotropic and
  // noisy anisotropic, each relative to the fit of every sample on the same data (noisy) or
  // absolute (noise-free).
  double max_noise_free_log_error;
  double max_noisy_ratio;
  double max_anisotropic_ratio;
};

class SampleBudgetRecovery : public ::testing::TestWithParam<BudgetCase> {};

TEST_P(SampleBudgetRecovery, StaysCloseToEverySample) {
  const BudgetCase c = GetParam();
  ExpFitOptions all;
  all.max_terms = 3;
  ExpFitOptions budget = all;
  budget.sample_budget = c.budget;
  // A fine grid: 5,000 samples, far more rows than the budget keeps.
  PointSamples s = GridSamples(0.04, 2.0, 1);
  ASSERT_GT(s.size(), 20 * budget.radial_bins);
  const PointModel truth = MakeIsotropicModel({kThreeTerms});
  Synthesize(truth, 0.0, 3, &s);
  const PointFit exact = FitPointModel(s, budget);
  ASSERT_TRUE(exact.report.converged) << exact.report;
  EXPECT_LT(LogErrorAgainstTruth(exact.model, truth, s), c.max_noise_free_log_error);

  Synthesize(truth, 0.02, 5, &s);
  const PointFit noisy_all = FitPointModel(s, all);
  const PointFit noisy = FitPointModel(s, budget);
  ASSERT_TRUE(noisy_all.report.converged && noisy.report.converged) << noisy.report;
  EXPECT_LT(LogErrorAgainstTruth(noisy.model, truth, s),
            c.max_noisy_ratio * LogErrorAgainstTruth(noisy_all.model, truth, s));
  // The reported cost is Eq. 4 over the samples, whichever rows the solver saw: never below
  // the optimum over every sample (up to the solver's tolerance).
  EXPECT_GE(noisy.report.final_cost, noisy_all.report.final_cost * (1.0 - 1e-6));

  PointSamples a = GridSamples(0.05, 2.5, 1);
  const PointModel anisotropic = AnisotropicTruth(8, 1, false, 2);
  Synthesize(anisotropic, 0.02, 7, &a);
  all.num_segments = budget.num_segments = 8;
  all.max_terms = budget.max_terms = 2;
  const PointFit aniso_all = FitPointModel(a, all);
  const PointFit aniso = FitPointModel(a, budget);
  ASSERT_TRUE(aniso_all.report.converged && aniso.report.converged) << aniso.report;
  EXPECT_LT(LogErrorAgainstTruth(aniso.model, anisotropic, a),
            c.max_anisotropic_ratio * LogErrorAgainstTruth(aniso_all.model, anisotropic, a));
  std::printf(
      "budget %s: logE vs truth noise-free %.3g, noisy %.4g (all samples %.4g), "
      "anisotropic %.4g (all samples %.4g)\n",
      std::string(ToString(c.budget)).c_str(),
      LogErrorAgainstTruth(exact.model, truth, s),
      LogErrorAgainstTruth(noisy.model, truth, s),
      LogErrorAgainstTruth(noisy_all.model, truth, s),
      LogErrorAgainstTruth(aniso.model, anisotropic, a),
      LogErrorAgainstTruth(aniso_all.model, anisotropic, a));
}

INSTANTIATE_TEST_SUITE_P(Budgets,
                         SampleBudgetRecovery,
                         ::testing::Values(
                             // measured 7.8e-5 (the bins' second-order bias), 0.99, 1.31
                             BudgetCase{SampleBudget::kRadialBins, 2e-4, 1.2, 2.0},
                             // measured 2.5e-9 (exact samples), 1.97 (noise: sqrt(5000 / 512)
                             // = 3.1 expected), 13.6 (512 random samples keep about 7 within
                             // the fast terms' 0.3 mm: their extrapolation is the error)
                             BudgetCase{SampleBudget::kSubsample, 1e-6, 3.0, 20.0}));

TEST(ExpFitter, ReducesOrderForNearlyEqualFalloffs) {
  PointSamples s = GridSamples(0.15, 3.0, 1);
  const ExpProfile truth{{1.0, 1.0}, {2.02, 2.0}};
  Synthesize(MakeIsotropicModel({truth}), 0.01, 5, &s);
  ExpFitOptions options;
  options.max_terms = 3;
  const PointFit fit = FitPointModel(s, options);
  ASSERT_TRUE(fit.report.converged) << fit.report;
  EXPECT_EQ(fit.report.num_terms, 1) << fit.model;
  EXPECT_TRUE(fit.model.profiles[0].IsValid());
  EXPECT_LT(LogErrorAgainstTruth(fit.model, MakeIsotropicModel({truth}), s), 0.003);
}

TEST(ExpFitter, RejectsOutliers) {
  PointSamples s = GridSamples(0.15, 3.0, 1);
  Synthesize(MakeIsotropicModel({kTwoTerms}), 0.02, 9, &s);
  std::mt19937 rng(4);
  int planted = 0;
  for (int i = 0; i < s.size(); i += 20) {  // 5 % hot pixels
    s.value[i] *= 10.0;
    ++planted;
  }
  ExpFitOptions options;
  options.max_terms = 2;
  const PointFit fit = FitPointModel(s, options);
  ASSERT_TRUE(fit.report.converged) << fit.report;
  EXPECT_EQ(fit.report.num_outliers, planted);
  ExpectProfileNear(fit.model.profiles[0], kTwoTerms, 0.05);
  options.outlier_sigmas = 0.0;
  const PointFit naive = FitPointModel(s, options);
  ASSERT_TRUE(naive.report.converged);
  EXPECT_EQ(naive.report.num_outliers, 0);
  EXPECT_GT(std::abs(naive.model.profiles[0].c[1] / kTwoTerms.c[1] - 1.0), 0.05)
      << "outliers should bias the fit without rejection: " << naive.model;
}

TEST(ExpFitter, AnisotropicFitRejectsOutliersButNotAnisotropy) {
  PointSamples s = GridSamples(0.1, 3.0, 1);
  const PointModel truth = AnisotropicTruth(8, 1, false, 2);
  Synthesize(truth, 0.01, 5, &s);
  ExpFitOptions options;
  options.max_terms = 2;
  options.num_segments = 8;
  // Strong anisotropy, no outliers: nothing may be rejected.
  const PointFit clean = FitPointModel(s, options);
  ASSERT_TRUE(clean.report.converged) << clean.report;
  EXPECT_EQ(clean.report.num_outliers, 0);
  int planted = 0;
  for (int i = 7; i < s.size(); i += 20, ++planted) s.value[i] *= 8.0;  // 5 % hot pixels
  const PointFit fit = FitPointModel(s, options);
  ASSERT_TRUE(fit.report.converged) << fit.report;
  EXPECT_EQ(fit.report.num_outliers, planted);
  for (size_t p = 0; p < truth.profiles.size(); ++p)
    ExpectProfileNear(fit.model.profiles[p], truth.profiles[p], /*max_rel_error=*/0.1);
}

TEST(ExpFitter, IsDeterministic) {
  PointSamples s = GridSamples(0.15, 3.0, 3);
  Synthesize(AnisotropicTruth(4, 3, false), 0.05, 21, &s);
  ExpFitOptions options;
  options.num_segments = 4;
  const PointFit a = FitPointModel(s, options);
  const PointFit b = FitPointModel(s, options);
  ASSERT_EQ(a.model.profiles.size(), b.model.profiles.size());
  for (size_t p = 0; p < a.model.profiles.size(); ++p) {
    EXPECT_EQ(a.model.profiles[p].c, b.model.profiles[p].c);
    EXPECT_EQ(a.model.profiles[p].falloff_per_mm, b.model.profiles[p].falloff_per_mm);
  }
}

// Equal models, parameter by parameter and bit for bit.
void ExpectSameModel(const PointModel& a, const PointModel& b) {
  ASSERT_EQ(a.profiles.size(), b.profiles.size());
  EXPECT_EQ(a.channel_scale, b.channel_scale);
  for (size_t p = 0; p < a.profiles.size(); ++p) {
    EXPECT_EQ(a.profiles[p].c, b.profiles[p].c) << p;
    EXPECT_EQ(a.profiles[p].falloff_per_mm, b.profiles[p].falloff_per_mm) << p;
  }
}

TEST(ExpFitter, AnFitStartGivesTheSameFitAsAFreshOne) {
  PointSamples s = GridSamples(0.15, 3.0, 3);
  Synthesize(AnisotropicTruth(8, 3, false), 0.03, 22, &s);
  for (const bool shared : {false, true}) {
    SCOPED_TRACE(shared ? "shared fall-off" : "per channel");
    ExpFitOptions iso;
    iso.shared_falloff = shared;
    ExpFitOptions seg8 = iso;
    seg8.num_segments = 8;
    FitStart start;
    const PointFit iso_fit = FitPointModel(s, iso, &start);
    ASSERT_TRUE(iso_fit.report.converged) << iso_fit.report;
    ASSERT_EQ(start.sets.size(), shared ? 1u : 3u);
    EXPECT_EQ(start.shared_falloff, shared);
    ExpectSameModel(iso_fit.model, FitPointModel(s, iso).model);
    // The 8-segment fit from the kept isotropic fits equals a fresh one, with fewer iterations.
    const PointFit fresh = FitPointModel(s, seg8);
    const PointFit reused = FitPointModel(s, seg8, &start);
    ASSERT_TRUE(reused.report.converged) << reused.report;
    ExpectSameModel(reused.model, fresh.model);
    EXPECT_EQ(reused.report.num_outliers, fresh.report.num_outliers);
    EXPECT_EQ(reused.report.final_cost, fresh.report.final_cost);
    EXPECT_LT(reused.report.iterations, fresh.report.iterations);
    // A start of the other kind is not used but replaced.
    ExpFitOptions other = seg8;
    other.shared_falloff = !shared;
    const PointFit switched = FitPointModel(s, other, &start);
    ExpectSameModel(switched.model, FitPointModel(s, other).model);
    EXPECT_EQ(start.shared_falloff, !shared);
  }
}

// A 12-segment fit started from an 8-segment one of the same samples (FitStart) lands where a
// fresh 12-segment fit from the isotropic one does, on a truth of 12 segments the 8 cannot
// represent, in fewer iterations; the start then holds the finer fit.
TEST(ExpFitter, AFinerFitFromACoarserOneMatchesAFreshOne) {
  for (const bool shared : {false, true}) {
    SCOPED_TRACE(shared ? "shared fall-off" : "per channel");
    PointSamples s = GridSamples(0.1, 3.0, 3);
    const PointModel truth = AnisotropicTruth(12, 3, shared);
    Synthesize(truth, 0.02, 31, &s);
    ExpFitOptions seg8;
    seg8.max_terms = 2;
    seg8.num_segments = 8;
    seg8.shared_falloff = shared;
    ExpFitOptions seg12 = seg8;
    seg12.num_segments = 12;
    FitStart start;
    const PointFit coarse = FitPointModel(s, seg8, &start);
    ASSERT_TRUE(coarse.report.converged) << coarse.report;
    for (const FitStart::Set& set : start.sets) EXPECT_EQ(set.segments.size(), 8u);
    const PointFit fresh = FitPointModel(s, seg12);
    const PointFit refined = FitPointModel(s, seg12, &start);
    ASSERT_TRUE(fresh.report.converged) << fresh.report;
    ASSERT_TRUE(refined.report.converged) << refined.report;
    for (const FitStart::Set& set : start.sets) EXPECT_EQ(set.segments.size(), 12u);
    const double coarse_error = LogErrorAgainstTruth(coarse.model, truth, s);
    const double fresh_error = LogErrorAgainstTruth(fresh.model, truth, s);
    const double refined_error = LogErrorAgainstTruth(refined.model, truth, s);
    // Measured (coarse / fresh / refined): per channel 0.059 / 0.0062 / 0.0048, shared 0.076 /
    // 0.0019 / 0.0017; iterations 498 / 413 and 246 / 207.
    EXPECT_LT(fresh_error, 0.6 * coarse_error);
    EXPECT_LT(refined_error, 1.1 * fresh_error) << "fresh " << fresh_error;
    EXPECT_LT(refined.report.iterations, fresh.report.iterations);
    // A coarser fit after a finer one starts from the isotropic fit as before.
    ExpectSameModel(FitPointModel(s, seg8, &start).model, FitPointModel(s, seg8).model);
  }
}

// --- Bad input: a reported failure, never NaN parameters, never an exception. ---

void ExpectCleanFailure(const PointFit& fit, FitFailure expected) {
  EXPECT_FALSE(fit.report.converged);
  EXPECT_EQ(fit.report.failure, expected) << fit.report;
  for (const ExpProfile& p : fit.model.profiles)
    for (size_t k = 0; k < p.c.size(); ++k) {
      EXPECT_TRUE(std::isfinite(p.c[k]));
      EXPECT_TRUE(std::isfinite(p.falloff_per_mm[k]));
    }
}

TEST(ExpFitterBadInput, NoSamples) {
  PointSamples s;
  ExpectCleanFailure(FitPointModel(s, ExpFitOptions{}), FitFailure::kTooFewSamples);
}

TEST(ExpFitterBadInput, FewerSamplesThanParameters) {
  PointSamples s;
  s.r_mm = {0.5};
  s.theta = {0.0};
  s.value = {1.0};
  ExpectCleanFailure(FitPointModel(s, ExpFitOptions{}), FitFailure::kTooFewSamples);
  // Three samples cannot carry three terms: the order drops to what they determine.
  s.r_mm = {0.5, 1.0, 1.5};
  s.theta = {0.0, 0.0, 0.0};
  s.value = {std::exp(-1.0), std::exp(-2.0), std::exp(-3.0)};
  const PointFit fit = FitPointModel(s, ExpFitOptions{});
  ASSERT_TRUE(fit.report.converged) << fit.report;
  EXPECT_EQ(fit.report.num_terms, 1);
  EXPECT_NEAR(fit.model.profiles[0].falloff_per_mm[0], 2.0, 1e-6);
}

TEST(ExpFitterBadInput, NonPositiveAndNonFiniteValues) {
  PointSamples s = GridSamples(0.15, 3.0, 1);
  Synthesize(MakeIsotropicModel({kOneTerm}), 0.0, 1, &s);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  s.value[0] = 0.0;
  s.value[1] = -1.0;
  s.value[2] = nan;
  s.value[3] = inf;
  s.r_mm[4] = nan;
  s.r_mm[5] = -inf;
  const PointFit fit = FitPointModel(s, ExpFitOptions{});
  ASSERT_TRUE(fit.report.converged) << fit.report;
  EXPECT_EQ(fit.report.num_invalid, 6);
  ExpectProfileNear(fit.model.profiles[0], kOneTerm, 1e-6);

  for (double bad : {0.0, -2.0, nan, inf}) {
    for (double& v : s.value) v = bad;
    ExpectCleanFailure(FitPointModel(s, ExpFitOptions{}), FitFailure::kNoValidSamples);
  }
}

TEST(ExpFitterBadInput, AllSamplesAtOneDistance) {
  PointSamples s;
  for (int i = 0; i < 50; ++i) {
    s.r_mm.push_back(1.25);
    s.theta.push_back(kTwoPi * i / 50);
    s.value.push_back(0.3 + 0.01 * i);
  }
  ExpectCleanFailure(FitPointModel(s, ExpFitOptions{}), FitFailure::kSingleDistance);
}

TEST(ExpFitterBadInput, DirectionWithNoSamples) {
  PointSamples all = GridSamples(0.15, 3.0, 1);
  Synthesize(AnisotropicTruth(8, 1, false), 0.0, 2, &all);
  // Keep only directions within 80 degrees of theta = 0: the hat supports of segments 3, 4 and 5
  // (90..270 degrees) see nothing.
  PointSamples s;
  for (int i = 0; i < all.size(); ++i) {
    const double t = all.theta[i];
    if (t < 1.4 || t > kTwoPi - 1.4) {
      s.r_mm.push_back(all.r_mm[i]);
      s.theta.push_back(t);
      s.value.push_back(all.value[i]);
    }
  }
  ExpFitOptions options;
  options.num_segments = 8;
  const PointFit fit = FitPointModel(s, options);
  ASSERT_TRUE(fit.report.converged) << fit.report;
  ASSERT_EQ(fit.segment_reports.size(), 8u);
  for (int l : {3, 4, 5}) {
    EXPECT_FALSE(fit.segment_reports[l].converged);
    EXPECT_EQ(fit.segment_reports[l].failure, FitFailure::kNoSamplesInDirection);
  }
  for (int l : {0, 1, 7}) EXPECT_TRUE(fit.segment_reports[l].converged) << fit.segment_reports[l];
  // Empty segments fall back to the isotropic profile: the model stays valid everywhere.
  for (const ExpProfile& p : fit.model.profiles) EXPECT_TRUE(p.IsValid()) << p;
}

TEST(ExpFitterBadInput, BorderPointSegmentsStayBounded) {
  // A lit point on the field's edge or corner: the segments facing the border see a few
  // grazing samples. No segment may
  // extrapolate to a value far from the truth at the point's nearest distance (renders
  // evaluate there) - the failure seen on sweeps was a term of c = 4e17, d = 324 / mm.
  for (const uint32_t seed : {1u, 2u, 3u, 4u, 5u, 6u}) {
    PointSamples all = GridSamples(0.1, 2.0, 1);
    const PointModel truth = AnisotropicTruth(8, 1, false, 3);
    Synthesize(truth, 0.03, seed, &all);
    PointSamples s;
    // Odd seeds: an edge point (the half-plane x >= 0 and a sliver beyond); even seeds: a
    // corner point of a small field (the quadrant x, y >= 0 within 1 mm), whose other wedges
    // hold a sample or two - the case of the failure.
    int strays = 0;
    for (int i = 0; i < all.size(); ++i) {
      const double x = all.r_mm[i] * std::cos(all.theta[i]);
      const double y = all.r_mm[i] * std::sin(all.theta[i]);
      if (seed % 2 == 1) {
        if (x < -0.1 - 0.01 * seed) continue;
      } else {
        const bool quadrant = x >= -1e-9 && y >= -1e-9 && all.r_mm[i] <= 1.0;
        const bool stray = !quadrant && all.r_mm[i] <= 0.3 && strays < static_cast<int>(seed);
        if (!quadrant && !stray) continue;
        strays += stray ? 1 : 0;
      }
      s.r_mm.push_back(all.r_mm[i]);
      s.theta.push_back(all.theta[i]);
      s.value.push_back(all.value[i]);
    }
    ExpFitOptions options;
    options.num_segments = 8;
    options.max_terms = 3;
    for (const SampleBudget budget : {SampleBudget::kAll, SampleBudget::kRadialBins}) {
      options.sample_budget = budget;
      const PointFit fit = FitPointModel(s, options);
      ASSERT_TRUE(fit.report.converged) << fit.report;
      const double r_min = *std::min_element(s.r_mm.begin(), s.r_mm.end());
      for (int l = 0; l < 8; ++l) {
        const double theta = kTwoPi * l / 8;
        const double ratio = fit.model.Eval(0, r_min, theta) / truth.Eval(0, r_min, theta);
        // Segments without data keep the isotropic fit, which may be a few times off the
        // anisotropic truth; a blow-up is 100x and more.
        EXPECT_LT(std::abs(std::log(ratio)), std::log(10.0))
            << "seed " << seed << " segment " << l << " budget " << budget << ": "
            << fit.model.profiles[l] << " vs " << truth.profiles[l];
      }
    }
  }
}

TEST(ExpFitterBadInput, AFitWorseThanTheBestSingleTermIsNotConverged) {
  // Stress profiles of 4-7 samples (outliers among them) on which TinySolver and variable
  // projection "converged" to 3.9e210*exp(-35659 r) (cost 1e12), 4.9e6*exp(-1261 r) and
  // 1.0e-6*exp(-530 r): the log-line fit of the same samples costs less and rises, so the data
  // show no decay (Ceres failed them too). fit_stress_benchmark --show I prints them.
  for (const uint64_t index : {703126u, 10664u, 39482u}) {
    const StressProfile p = MakeStressProfile(/*seed=*/2026, index);  // the benchmark's default
    for (const FitSolver solver : {FitSolver::kTinySolver, FitSolver::kVariableProjection}) {
      ExpFitOptions options;
      options.solver = solver;
      const ProfileFit fit =
          FitProfile(p.r_mm.data(), p.value.data(), static_cast<int>(p.r_mm.size()), options);
      EXPECT_FALSE(fit.report.converged) << index << " " << solver << ": " << fit.profile;
      EXPECT_EQ(fit.report.failure, FitFailure::kNoDecay) << index << " " << fit.report;
    }
  }
}

TEST(ExpFitterBadInput, MalformedSamplesAndOptions) {
  PointSamples s = GridSamples(0.15, 3.0, 1);
  Synthesize(MakeIsotropicModel({kOneTerm}), 0.0, 1, &s);
  PointSamples short_values = s;
  short_values.value.pop_back();
  ExpectCleanFailure(FitPointModel(short_values, ExpFitOptions{}), FitFailure::kMalformedSamples);
  PointSamples no_theta = s;
  no_theta.theta.clear();
  ExpFitOptions aniso;
  aniso.num_segments = 4;
  ExpectCleanFailure(FitPointModel(no_theta, aniso), FitFailure::kMalformedSamples);
  ExpFitOptions bad;
  bad.max_terms = 7;
  std::string why;
  EXPECT_FALSE(bad.Check(&why));
  EXPECT_NE(why.find("max_terms"), std::string::npos);
  ExpectCleanFailure(FitPointModel(s, bad), FitFailure::kInvalidOptions);
}

TEST(ExpFitterBadInput, ExtremeScalesStayFinite) {
  for (double scale : {1e-30, 1e-8, 1e8, 1e30}) {
    PointSamples s = GridSamples(0.15, 3.0, 1);
    Synthesize(
        MakeIsotropicModel({ExpProfile{{3.0 * scale, 0.5 * scale}, {8.0, 1.5}}}), 0.01, 3, &s);
    ExpFitOptions options;
    options.max_terms = 2;
    const PointFit fit = FitPointModel(s, options);
    ASSERT_TRUE(fit.report.converged) << "scale " << scale << " " << fit.report;
    EXPECT_TRUE(fit.model.profiles[0].IsValid());
    EXPECT_NEAR(fit.model.profiles[0].c[0] / scale, 3.0, 0.15) << fit.model;
  }
}

}  // namespace
}  // namespace lucent
