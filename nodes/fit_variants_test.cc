#include "nodes/fit_variants.h"

#include "model/error_metric.h"
#include "model/fit_fixtures.h"
#include "storage/errors.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace lucent {
namespace {

using fixtures::GridSamples;
using fixtures::Synthesize;

const ExpProfile kTwoTerms{{3.0, 0.5}, {8.0, 1.5}};

ExpProfile Scaled(ExpProfile p, double s) {
  for (double& c : p.c) c *= s;
  return p;
}

std::vector<VariantSpec> AllVariants() {
  std::vector<VariantSpec> v;
  for (const std::string& name : KnownVariantNames()) v.push_back(ParseVariantName(name, 3));
  return v;
}

// A model whose fall-offs are 30 % slower towards theta = 0 than towards pi, per channel.
PointModel Anisotropic(int channels) {
  PointModel m;
  m.num_segments = 8;
  m.num_channels = channels;
  for (int ch = 0; ch < channels; ++ch)
    for (int l = 0; l < 8; ++l) {
      const double stretch = 1.0 + 0.15 * std::cos(kTwoPi * l / 8);
      m.profiles.push_back({{3.0 * (1.0 - 0.2 * ch), 0.5}, {8.0 / stretch, 1.5 / stretch}});
    }
  return m;
}

// Mean over channels of logE of the variant against the samples (rho = 1).
double LogE(const VariantSpec& spec, const PointResult& r, const PointSamples& s) {
  double sum = 0.0;
  for (int ch = 0; ch < s.num_channels; ++ch) {
    std::vector<double> predicted(s.size()), measured(s.size());
    for (int i = 0; i < s.size(); ++i) {
      predicted[i] = EvalVariant(spec, r, ch, s.r_mm[i], s.theta[i]);
      measured[i] = s.value[i * s.num_channels + ch];
    }
    sum += ComputeLogError(predicted.data(), measured.data(), s.size()).log_error;
  }
  return sum / s.num_channels;
}

TEST(FitVariants, IsotropicPointSkipsAnisotropicFitsAndFitsEveryVariant) {
  PointSamples s = GridSamples(0.15, 3.0, 3);
  Synthesize(
      MakeIsotropicModel({kTwoTerms, Scaled(kTwoTerms, 0.7), Scaled(kTwoTerms, 0.4)}), 0.02, 3, &s);
  const std::vector<VariantSpec> variants = AllVariants();
  FitStageCounters counters;
  const std::vector<PointResult> results = FitVariants(s, variants, {}, &counters);
  ASSERT_EQ(results.size(), variants.size());
  for (size_t v = 0; v < variants.size(); ++v) {
    ASSERT_EQ(results[v].status, PointStatus::kFitted) << variants[v].name;
    if (variants[v].kind == VariantKind::kExponential) {
      EXPECT_LE(LogE(variants[v], results[v], s), /*max_log_error=*/0.025) << variants[v].name;
    }
  }
  // seg4/8/12/16 x channel/shared: eight anisotropic fits not needed.
  EXPECT_EQ(counters.anisotropic_fits_skipped, 8) << counters;
  EXPECT_EQ(counters.points, 1);
  EXPECT_EQ(counters.fits_failed, 0);
  // A skipped anisotropic variant holds the isotropic profiles in every segment.
  const PointResult& seg8 = results[4];
  ASSERT_EQ(seg8.model.num_segments, 8);
  for (int l = 0; l < 8; ++l)
    EXPECT_EQ(seg8.model.Profile(1, l).c, results[0].model.Profile(1, 0).c);
}

TEST(FitVariants, AnisotropicPointIsFittedPerSegmentAndBeatsIsotropic) {
  PointSamples s = GridSamples(0.1, 3.0, 3);
  Synthesize(Anisotropic(3), 0.02, 5, &s);
  const std::vector<VariantSpec> variants = AllVariants();
  FitStageCounters counters;
  const std::vector<PointResult> results = FitVariants(s, variants, {}, &counters);
  EXPECT_EQ(counters.anisotropic_fits_skipped, 0) << counters;
  const double iso = LogE(variants[0], results[0], s);
  const double seg8 = LogE(variants[4], results[4], s);
  EXPECT_LE(seg8, /*max_log_error=*/0.03);
  EXPECT_LT(seg8, 0.5 * iso) << "iso " << iso << " seg8 " << seg8;
}

TEST(FitVariants, IdenticalChannelsAreFittedOnce) {
  PointSamples s = GridSamples(0.15, 3.0, 3);
  PointSamples one = GridSamples(0.15, 3.0, 1);
  Synthesize(MakeIsotropicModel({kTwoTerms}), 0.02, 7, &one);
  for (int i = 0; i < s.size(); ++i)
    for (int ch = 0; ch < 3; ++ch) s.value[3 * i + ch] = one.value[i];
  const std::vector<VariantSpec> variants = {ParseVariantName("iso_channel", 3),
                                             ParseVariantName("iso_shared", 3),
                                             ParseVariantName("dipole_jensen", 3)};
  FitStageCounters counters;
  const std::vector<PointResult> results = FitVariants(s, variants, {}, &counters);
  EXPECT_EQ(counters.fits, 3);
  EXPECT_EQ(counters.channel_fits_merged, 6);
  for (const PointResult& r : results) ASSERT_EQ(r.status, PointStatus::kFitted);
  for (int ch = 1; ch < 3; ++ch) {
    EXPECT_EQ(results[0].model.Profile(ch, 0).c, results[0].model.Profile(0, 0).c);
    EXPECT_EQ(results[1].model.channel_scale[ch], 1.0);
    EXPECT_EQ(results[2].dipole[ch].log_scale, results[2].dipole[0].log_scale);
  }
  // The merged fit is the one-channel fit.
  const std::vector<PointResult> single = FitVariants(one, {variants[0]}, {}, nullptr);
  EXPECT_EQ(single[0].model.Profile(0, 0).c, results[0].model.Profile(2, 0).c);
  // Switched off, the channels are fitted one by one (three profiles, each fitted).
  FitStageOptions no_merge;
  no_merge.merge_identical_channels = false;
  FitStageCounters unmerged;
  FitVariants(s, variants, no_merge, &unmerged);
  EXPECT_EQ(unmerged.channel_fits_merged, 0);
  EXPECT_EQ(unmerged.fits, 1 + 1 + 3);
}

TEST(FitVariants, PointWithoutSamples) {
  PointSamples s;
  s.num_channels = 3;
  FitStageCounters counters;
  const std::vector<PointResult> results = FitVariants(s, AllVariants(), {}, &counters);
  for (const PointResult& r : results) EXPECT_EQ(r.status, PointStatus::kNoSamples);
  EXPECT_EQ(counters.points_without_samples, 1);
  EXPECT_EQ(counters.fits, 0);
}

TEST(IsotropyScore, NoiseScoresLowDirectionDependenceHigh) {
  const PointSamples grid = GridSamples(0.1, 3.0, 1);
  std::mt19937 rng(1);
  std::normal_distribution<double> noise(0.0, 0.02);
  int above = 0;
  constexpr int kTrials = 200;
  for (int t = 0; t < kTrials; ++t) {
    std::vector<double> e(grid.size());
    for (double& x : e) x = noise(rng);
    above += IsotropyScore(e, grid.r_mm, grid.theta, 8) >= 4.0 ? 1 : 0;
  }
  // chi^2 with 30 dof: P(z >= 4) is far below 1 %.
  EXPECT_LE(above, /*max_false_alarms=*/2);
  // A 2 % fall-off difference between directions (a 0.02 r cos theta residual) is seen.
  std::vector<double> e(grid.size());
  for (int i = 0; i < grid.size(); ++i)
    e[i] = noise(rng) + 0.02 * grid.r_mm[i] * std::cos(grid.theta[i]);
  EXPECT_GT(IsotropyScore(e, grid.r_mm, grid.theta, 8), 10.0);
  // A profile shape the model misses equally in every direction is not anisotropy.
  for (int i = 0; i < grid.size(); ++i) e[i] = noise(rng) + 0.05 * std::sin(3.0 * grid.r_mm[i]);
  EXPECT_LT(IsotropyScore(e, grid.r_mm, grid.theta, 8), 4.0);
}

TEST(ParseVariantName, UnknownNameIsAConfigError) {
  EXPECT_EQ(ParseVariantName("seg8_shared", 3).num_segments, 8);
  EXPECT_TRUE(ParseVariantName("seg8_shared", 3).shared_falloff);
  EXPECT_EQ(ParseVariantName("dipole_better", 3).kind, VariantKind::kDipole);
  EXPECT_EQ(DipoleModelOf(ParseVariantName("dipole_better", 3)), DipoleModel::kBetter);
  try {
    ParseVariantName("seg16", 3);
    FAIL() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("unknown model variant 'seg16' (known: iso_channel"),
              std::string::npos)
        << e.what();
  }
  for (const char* bad : {"seg1_channel", "seg65_shared", "seg08_channel", "seg8_chan",
                          "seg8_channelx", "seg-8_shared", "seg_shared", "Seg8_shared"}) {
    try {
      ParseVariantName(bad, 3);
      ADD_FAILURE() << bad << ": no error";
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find("segL_channel and segL_shared for any L in 2..64"),
                std::string::npos)
          << e.what();
    }
  }
}

TEST(ParseVariantName, AnySegmentCountUpTo64) {
  for (const int segments : {2, 6, 12, 16, 64}) {
    for (const bool shared : {false, true}) {
      const std::string name =
          "seg" + std::to_string(segments) + (shared ? "_shared" : "_channel");
      const VariantSpec spec = ParseVariantName(name, 4);
      EXPECT_EQ(spec.name, name);
      EXPECT_EQ(spec.kind, VariantKind::kExponential);
      EXPECT_EQ(spec.num_segments, segments);
      EXPECT_EQ(spec.shared_falloff, shared);
      EXPECT_EQ(spec.max_terms, 4);
    }
  }
}

}  // namespace
}  // namespace lucent
