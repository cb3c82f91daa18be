// The three solver back-ends (ExpFitOptions::solver) must reach the same optimum: the same final
// cost and the same profiles, on pixel-grid profiles with and without noise, a shared-fall-off
// fit of three channels, an anisotropic fit and the NIST Lanczos3 problem. Each case also checks
// the reference against the truth, so a case where every back-end fails alike still fails.

#include "model/exp_fitter.h"
#include "model/fit_fixtures.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <string>

namespace lucent {
namespace {

constexpr std::array<FitSolver, 3> kSolvers = {
    FitSolver::kTinySolver, FitSolver::kCeresProblem, FitSolver::kVariableProjection};

using fixtures::GridSamples;
using fixtures::Synthesize;

// The back-end's name for failure messages.
std::string SolverName(FitSolver solver) { return std::string(ToString(solver)); }

// The layout of every case: pitch 0.12 mm within 1.5 mm, about 500 samples.
PointSamples CameraGrid(int channels) {
  return GridSamples(/*pitch_mm=*/0.12, /*radius_mm=*/1.5, channels);
}

// Largest |ln(a / b)| of two models over the sample positions and channels.
double MaxLogDifference(const PointModel& a, const PointModel& b, const PointSamples& s) {
  double worst = 0.0;
  for (int i = 0; i < s.size(); ++i)
    for (int ch = 0; ch < s.num_channels; ++ch)
      worst = std::max(worst,
                       std::abs(std::log(a.Eval(ch, s.r_mm[i], s.theta[i]) /
                                         b.Eval(ch, s.r_mm[i], s.theta[i]))));
  return worst;
}

// Largest relative difference of the c_k and d_k of two profiles with the same number of terms.
double MaxParameterDifference(const ExpProfile& a, const ExpProfile& b) {
  double worst = 0.0;
  for (int k = 0; k < a.num_terms(); ++k)
    worst = std::max(
        {worst,
         std::abs(a.c[k] - b.c[k]) / std::abs(b.c[k]),
         std::abs(a.falloff_per_mm[k] - b.falloff_per_mm[k]) / std::abs(b.falloff_per_mm[k])});
  return worst;
}

// How closely a back-end must reproduce the reference (TinySolver) fit.
struct Agreement {
  // On the final cost, relative to the larger of the two...
  double max_rel_cost_diff = 1e-6;
  // ... or absolutely, for noise-free data whose optimum is zero: TinySolver stops once a step
  // gains less than function_tolerance (1e-10) of the starting cost, Ceres (relative to the
  // current cost) and the projection go on to ~1e-25.
  double max_abs_cost_diff = 0.0;
  // On every c_k and d_k of every profile.
  double max_rel_param_diff = 0.0;
  // On ln Rd at every sample.
  double max_log_diff = 0.0;
};

// Checks that `fit` (from `solver`) and the reference fit are the same optimum.
void ExpectSameOptimum(const PointFit& fit,
                       const PointFit& reference,
                       const PointSamples& s,
                       const Agreement& agree,
                       FitSolver solver) {
  SCOPED_TRACE(SolverName(solver));
  ASSERT_TRUE(fit.report.converged) << fit.report;
  const double a = fit.report.final_cost, b = reference.report.final_cost;
  EXPECT_TRUE(std::abs(a - b) <= agree.max_rel_cost_diff * std::max(a, b) ||
              std::abs(a - b) <= agree.max_abs_cost_diff)
      << "final_cost " << a << " vs reference " << b;
  ASSERT_EQ(fit.model.profiles.size(), reference.model.profiles.size());
  for (size_t j = 0; j < fit.model.profiles.size(); ++j) {
    const ExpProfile& got = fit.model.profiles[j];
    const ExpProfile& want = reference.model.profiles[j];
    ASSERT_EQ(got.num_terms(), want.num_terms())
        << "profile " << j << ": " << got << " vs " << want;
    EXPECT_LE(MaxParameterDifference(got, want), agree.max_rel_param_diff)
        << "profile " << j << ": " << got << " vs " << want;
  }
  for (size_t ch = 0; ch < reference.model.channel_scale.size(); ++ch)
    EXPECT_NEAR(fit.model.channel_scale[ch],
                reference.model.channel_scale[ch],
                agree.max_rel_param_diff * reference.model.channel_scale[ch]);
  EXPECT_LE(MaxLogDifference(fit.model, reference.model, s), agree.max_log_diff);
}

// Fits s with every back-end and compares each with TinySolver's fit; returns that fit.
PointFit FitWithEveryBackEnd(const PointSamples& s, ExpFitOptions options, const Agreement& agree) {
  options.solver = FitSolver::kTinySolver;
  const PointFit reference = FitPointModel(s, options);
  EXPECT_TRUE(reference.report.converged) << reference.report;
  for (FitSolver solver : kSolvers) {
    if (solver == FitSolver::kTinySolver) continue;
    options.solver = solver;
    ExpectSameOptimum(FitPointModel(s, options), reference, s, agree, solver);
  }
  return reference;
}

// The truths: fall-offs 4 to 5x apart, so that each term dominates somewhere within 1.5 mm.
const ExpProfile kOneTerm{{1.0}, {2.0}};
const ExpProfile kTwoTerms{{3.0, 0.5}, {8.0, 1.5}};
const ExpProfile kThreeTerms{{10.0, 2.0, 0.3}, {20.0, 5.0, 1.2}};

// One isotropic case: a truth, its noise and how closely the back-ends must agree.
struct IsotropicCase {
  const char* name;
  const ExpProfile* truth;
  double noise;
  Agreement agree;
  // Bound on the largest |ln(fit / truth)| of the reference fit at the samples.
  double max_log_error_vs_truth;
};

class BackEndsIsotropic : public ::testing::TestWithParam<IsotropicCase> {};

TEST_P(BackEndsIsotropic, ReachSameOptimum) {
  const IsotropicCase& c = GetParam();
  PointSamples s = CameraGrid(1);
  ASSERT_GT(s.size(), 450);
  ASSERT_LT(s.size(), 550);
  const PointModel truth = MakeIsotropicModel({*c.truth});
  // Noise-free data is the same for every seed.
  const uint32_t seeds = c.noise > 0.0 ? 4 : 1;
  for (uint32_t seed = 1; seed <= seeds; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    Synthesize(truth, c.noise, seed, &s);
    ExpFitOptions options;
    options.max_terms = c.truth->num_terms();
    const PointFit reference = FitWithEveryBackEnd(s, options, c.agree);
    ASSERT_EQ(reference.report.num_terms, c.truth->num_terms()) << reference.report;
    EXPECT_LE(MaxLogDifference(reference.model, truth, s), c.max_log_error_vs_truth);
  }
}

INSTANTIATE_TEST_SUITE_P(Profiles,
                         BackEndsIsotropic,
                         ::testing::Values(IsotropicCase{"n1_exact",
                                                         &kOneTerm,
                                                         0.0,
                                                         {/*max_rel_cost_diff=*/1e-6,
                                                          /*max_abs_cost_diff=*/1e-12,
                                                          /*max_rel_param_diff=*/1e-10,
                                                          /*max_log_diff=*/1e-10},
                                                         /*max_log_error_vs_truth=*/1e-10},
                                           IsotropicCase{"n2_exact",
                                                         &kTwoTerms,
                                                         0.0,
                                                         {/*max_rel_cost_diff=*/1e-6,
                                                          /*max_abs_cost_diff=*/1e-12,
                                                          /*max_rel_param_diff=*/1e-8,
                                                          /*max_log_diff=*/1e-9},
                                                         /*max_log_error_vs_truth=*/1e-8},
                                           IsotropicCase{"n3_exact",
                                                         &kThreeTerms,
                                                         0.0,
                                                         {/*max_rel_cost_diff=*/1e-6,
                                                          /*max_abs_cost_diff=*/1e-12,
                                                          /*max_rel_param_diff=*/1e-6,
                                                          /*max_log_diff=*/1e-8},
                                                         /*max_log_error_vs_truth=*/1e-7},
                                           IsotropicCase{"n1_noise2pct",
                                                         &kOneTerm,
                                                         0.02,
                                                         {/*max_rel_cost_diff=*/1e-6,
                                                          /*max_abs_cost_diff=*/0.0,
                                                          /*max_rel_param_diff=*/1e-8,
                                                          /*max_log_diff=*/1e-8},
                                                         /*max_log_error_vs_truth=*/0.01},
                                           IsotropicCase{"n2_noise2pct",
                                                         &kTwoTerms,
                                                         0.02,
                                                         {/*max_rel_cost_diff=*/1e-6,
                                                          /*max_abs_cost_diff=*/0.0,
                                                          /*max_rel_param_diff=*/5e-6,
                                                          /*max_log_diff=*/1e-6},
                                                         /*max_log_error_vs_truth=*/0.02},
                                           IsotropicCase{"n3_noise2pct",
                                                         &kThreeTerms,
                                                         0.02,
                                                         {/*max_rel_cost_diff=*/1e-6,
                                                          /*max_abs_cost_diff=*/0.0,
                                                          /*max_rel_param_diff=*/1e-4,
                                                          /*max_log_diff=*/5e-6},
                                                         /*max_log_error_vs_truth=*/0.03}),
                         [](const auto& info) { return std::string(info.param.name); });

TEST(BackEnds, SharedFalloffThreeChannels) {
  PointSamples s = CameraGrid(3);
  PointModel truth;
  truth.num_channels = 3;
  truth.shared_falloff = true;
  truth.channel_scale = {1.0, 0.7, 0.4};
  truth.profiles = {kTwoTerms};
  Synthesize(truth, /*noise=*/0.02, /*seed=*/7, &s);
  ExpFitOptions options;
  options.max_terms = 2;
  options.shared_falloff = true;
  const PointFit reference = FitWithEveryBackEnd(s,
                                                 options,
                                                 {/*max_rel_cost_diff=*/1e-6,
                                                  /*max_abs_cost_diff=*/0.0,
                                                  /*max_rel_param_diff=*/1e-7,
                                                  /*max_log_diff=*/1e-7});
  ASSERT_EQ(reference.model.profiles.size(), 1u);
  EXPECT_LE(MaxLogDifference(reference.model, truth, s), /*max_log_error_vs_truth=*/0.02);
}

TEST(BackEnds, AnisotropicEightSegments) {
  constexpr int kSegments = 8;
  PointSamples s = CameraGrid(1);
  PointModel truth;
  truth.num_segments = kSegments;
  for (int l = 0; l < kSegments; ++l) {
    // Fall-offs 30% slower towards theta = 0 than towards theta = pi (a tilted light).
    const double stretch = 1.0 + 0.15 * std::cos(kTwoPi * l / kSegments);
    truth.profiles.push_back({{3.0, 0.5}, {8.0 / stretch, 1.5 / stretch}});
  }
  Synthesize(truth, /*noise=*/0.02, /*seed=*/11, &s);
  ExpFitOptions options;
  options.max_terms = 2;
  options.num_segments = kSegments;
  const PointFit reference = FitWithEveryBackEnd(s,
                                                 options,
                                                 {/*max_rel_cost_diff=*/1e-6,
                                                  /*max_abs_cost_diff=*/0.0,
                                                  /*max_rel_param_diff=*/5e-5,
                                                  /*max_log_diff=*/1e-5});
  ASSERT_EQ(reference.model.profiles.size(), size_t(kSegments));
  EXPECT_LE(MaxLogDifference(reference.model, truth, s), /*max_log_error_vs_truth=*/0.03);
}

using fixtures::kLanczos3;
using fixtures::kLanczosCertified3;
using fixtures::kLanczosCertifiedRss3;
using fixtures::kLanczosStart1;
using fixtures::kLanczosStart2;
using fixtures::LanczosProfile;

TEST(BackEnds, NistLanczos3AbsoluteObjective) {
  const fixtures::LanczosValues x = fixtures::LanczosX();
  // One plain LM run to the certified digits: the certified optimum lies at the end of a flat
  // valley that the default stall rule would cut short (TinySolver stopped 1 % off in b1).
  ExpFitOptions options = fixtures::LanczosOptions();
  const ExpProfile certified = LanczosProfile(kLanczosCertified3);
  for (const auto* start_values : {&kLanczosStart1, &kLanczosStart2}) {
    const ExpProfile start = LanczosProfile(*start_values);
    for (FitSolver solver : kSolvers) {
      SCOPED_TRACE(std::string(SolverName(solver)) +
                   (start_values == &kLanczosStart1 ? " start 1" : " start 2"));
      options.solver = solver;
      const ProfileFit fit = FitProfile(x.data(), kLanczos3.data(), 24, options, &start);
      ASSERT_TRUE(fit.report.converged) << fit.report;
      ASSERT_EQ(fit.profile.num_terms(), 3) << fit.profile;
      EXPECT_NEAR(fit.report.final_cost,
                  0.5 * kLanczosCertifiedRss3,
                  /*max_rel_cost_diff=*/1e-6 * 0.5 * kLanczosCertifiedRss3);
      // 6.5 digits: what rounding leaves of the flat valley (nist_lanczos_test.cc; ceres::Problem
      // from start 1 measured 1.7e-7 here under ctest and on CI's CPU, below 1e-7 elsewhere).
      EXPECT_LE(MaxParameterDifference(fit.profile, certified), /*max_rel_param_diff=*/3.2e-7)
          << fit.profile;
      // With the c_k projected out the fall-offs converge in tens of steps (45 and 62 measured)
      // where LM on all six parameters creeps along the valley for hundreds (210 to 600); a
      // broken projection falls back to that and fails here, though its result would not.
      if (solver == FitSolver::kVariableProjection) {
        EXPECT_LE(fit.report.iterations, /*max_iterations=*/100) << fit.report;
      }
    }
  }
}

}  // namespace
}  // namespace lucent
