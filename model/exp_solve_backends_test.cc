// The three solver back-ends (ExpFitOptions::solver) must reach the same optimum: the same final
// cost and the same profiles, on pixel-grid profiles with and without noise, a shared-fall-off
// fit of three channels, an anisotropic fit and the NIST Lanczos3 problem. Each case also checks
// the reference against the truth, so a case where every back-end fails alike still fails.

#include "model/exp_fitter.h"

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

const char* SolverName(FitSolver solver) {
  switch (solver) {
    case FitSolver::kTinySolver: return "TinySolver";
    case FitSolver::kCeresProblem: return "CeresProblem";
    case FitSolver::kVariableProjection: return "VariableProjection";
  }
  return "?";
}

// Every pixel centre of a grid with the given pitch within radius_mm of the lit pixel (at the
// origin), the lit pixel excluded: distances repeat up to 8 times, as on a camera.
PointSamples GridSamples(double pitch_mm, double radius_mm, int channels) {
  PointSamples s;
  s.num_channels = channels;
  const int half = static_cast<int>(radius_mm / pitch_mm);
  for (int y = -half; y <= half; ++y)
    for (int x = -half; x <= half; ++x) {
      const double dx = x * pitch_mm, dy = y * pitch_mm;
      const double r = std::hypot(dx, dy);
      if ((x == 0 && y == 0) || r > radius_mm) continue;
      s.r_mm.push_back(r);
      s.theta.push_back(DirectionAngle(dx, dy));
    }
  s.value.assign(s.r_mm.size() * channels, 0.0);
  return s;
}

// The layout of every case: pitch 0.12 mm within 1.5 mm, about 500 samples.
PointSamples CameraGrid(int channels) {
  return GridSamples(/*pitch_mm=*/0.12, /*radius_mm=*/1.5, channels);
}

// Fills the values of s from a model, with lognormal multiplicative noise of std `noise`.
void Synthesize(const PointModel& truth, double noise, uint32_t seed, PointSamples* s) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  for (int i = 0; i < s->size(); ++i)
    for (int ch = 0; ch < s->num_channels; ++ch)
      s->value[i * s->num_channels + ch] =
          truth.Eval(ch, s->r_mm[i], s->theta[i]) * std::exp(noise * gauss(rng));
}

// Largest |ln(a / b)| of two models over the sample positions and channels.
double MaxLogDifference(const PointModel& a, const PointModel& b, const PointSamples& s) {
  double worst = 0.0;
  for (int i = 0; i < s.size(); ++i)
    for (int ch = 0; ch < s.num_channels; ++ch)
      worst = std::max(worst, std::abs(std::log(a.Eval(ch, s.r_mm[i], s.theta[i]) /
                                                b.Eval(ch, s.r_mm[i], s.theta[i]))));
  return worst;
}

// Largest relative difference of the c_k and d_k of two profiles with the same number of terms.
double MaxParameterDifference(const ExpProfile& a, const ExpProfile& b) {
  double worst = 0.0;
  for (int k = 0; k < a.num_terms(); ++k)
    worst = std::max({worst, std::abs(a.c[k] - b.c[k]) / std::abs(b.c[k]),
                      std::abs(a.falloff_per_mm[k] - b.falloff_per_mm[k]) /
                          std::abs(b.falloff_per_mm[k])});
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
void ExpectSameOptimum(const PointFit& fit, const PointFit& reference, const PointSamples& s,
                       const Agreement& agree, FitSolver solver) {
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
    ASSERT_EQ(got.num_terms(), want.num_terms()) << "profile " << j << ": " << got << " vs "
                                                 << want;
    EXPECT_LE(MaxParameterDifference(got, want), agree.max_rel_param_diff)
        << "profile " << j << ": " << got << " vs " << want;
  }
  for (size_t ch = 0; ch < reference.model.channel_scale.size(); ++ch)
    EXPECT_NEAR(fit.model.channel_scale[ch], reference.model.channel_scale[ch],
                agree.max_rel_param_diff * reference.model.channel_scale[ch]);
  EXPECT_LE(MaxLogDifference(fit.model, reference.model, s), agree.max_log_diff);
}

// Fits s with every back-end and compares each with TinySolver's fit; returns that fit.
PointFit FitWithEveryBackEnd(const PointSamples& s, ExpFitOptions options,
                             const Agreement& agree) {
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

const ExpProfile kOneTerm{{1.0}, {2.0}};
const ExpProfile kTwoTerms{{3.0, 0.5}, {8.0, 1.5}};
const ExpProfile kThreeTerms{{10.0, 2.0, 0.3}, {20.0, 5.0, 1.2}};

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

INSTANTIATE_TEST_SUITE_P(
    Profiles, BackEndsIsotropic,
    ::testing::Values(
        IsotropicCase{"n1_exact", &kOneTerm, 0.0,
                      {/*max_rel_cost_diff=*/1e-6, /*max_abs_cost_diff=*/1e-12,
                       /*max_rel_param_diff=*/1e-9, /*max_log_diff=*/1e-9},
                      /*max_log_error_vs_truth=*/1e-9},
        IsotropicCase{"n2_exact", &kTwoTerms, 0.0,
                      {/*max_rel_cost_diff=*/1e-6, /*max_abs_cost_diff=*/1e-12,
                       /*max_rel_param_diff=*/1e-6, /*max_log_diff=*/1e-8},
                      /*max_log_error_vs_truth=*/1e-8},
        IsotropicCase{"n3_exact", &kThreeTerms, 0.0,
                      {/*max_rel_cost_diff=*/1e-6, /*max_abs_cost_diff=*/1e-12,
                       /*max_rel_param_diff=*/1e-5, /*max_log_diff=*/1e-7},
                      /*max_log_error_vs_truth=*/1e-7},
        IsotropicCase{"n1_noise2pct", &kOneTerm, 0.02,
                      {/*max_rel_cost_diff=*/1e-6, /*max_abs_cost_diff=*/0.0,
                       /*max_rel_param_diff=*/1e-5, /*max_log_diff=*/1e-6},
                      /*max_log_error_vs_truth=*/0.01},
        IsotropicCase{"n2_noise2pct", &kTwoTerms, 0.02,
                      {/*max_rel_cost_diff=*/1e-6, /*max_abs_cost_diff=*/0.0,
                       /*max_rel_param_diff=*/1e-4, /*max_log_diff=*/1e-5},
                      /*max_log_error_vs_truth=*/0.02},
        IsotropicCase{"n3_noise2pct", &kThreeTerms, 0.02,
                      {/*max_rel_cost_diff=*/1e-6, /*max_abs_cost_diff=*/0.0,
                       /*max_rel_param_diff=*/1e-3, /*max_log_diff=*/1e-4},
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
  const PointFit reference =
      FitWithEveryBackEnd(s, options,
                          {/*max_rel_cost_diff=*/1e-6, /*max_abs_cost_diff=*/0.0,
                           /*max_rel_param_diff=*/1e-4, /*max_log_diff=*/1e-5});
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
  const PointFit reference =
      FitWithEveryBackEnd(s, options,
                          {/*max_rel_cost_diff=*/1e-6, /*max_abs_cost_diff=*/0.0,
                           /*max_rel_param_diff=*/1e-3, /*max_log_diff=*/1e-4});
  ASSERT_EQ(reference.model.profiles.size(), size_t(kSegments));
  EXPECT_LE(MaxLogDifference(reference.model, truth, s), /*max_log_error_vs_truth=*/0.03);
}

// NIST StRD Lanczos3 (model/nist_lanczos_test.cc): 24 points rounded to 5 digits, certified
// for plain least squares.
constexpr std::array<double, 24> kLanczos3 = {
    2.5134, 2.0443, 1.6684, 1.3664, 1.1232, 0.9269, 0.7679, 0.6389, 0.5338, 0.4479, 0.3776, 0.3197,
    0.2720, 0.2325, 0.1997, 0.1723, 0.1493, 0.1301, 0.1138, 0.1000, 0.0883, 0.0783, 0.0698, 0.0624};
// b1..b6 of y = b1 e^{-b2 x} + b3 e^{-b4 x} + b5 e^{-b6 x}.
constexpr std::array<double, 6> kCertified3 = {8.6816414977E-02, 9.5498101505E-01,
                                               8.4400777463E-01, 2.9515951832E+00,
                                               1.5825685901E+00, 4.9863565084E+00};
// Certified residual sum of squares; final_cost is half of it.
constexpr double kCertifiedRss3 = 1.6117193594E-08;
constexpr std::array<double, 6> kStart1 = {1.2, 0.3, 5.6, 5.5, 6.5, 7.6};
constexpr std::array<double, 6> kStart2 = {0.5, 0.7, 3.6, 4.2, 4.0, 6.3};

ExpProfile LanczosProfile(const std::array<double, 6>& b) {
  return ExpProfile{{b[4], b[2], b[0]}, {b[5], b[3], b[1]}};
}

TEST(BackEnds, NistLanczos3AbsoluteObjective) {
  std::array<double, 24> x;
  for (int i = 0; i < 24; ++i) x[i] = 0.05 * i;
  ExpFitOptions options;
  options.objective = FitObjective::kAbsolute;
  options.max_terms = 3;
  options.max_iterations = 1000;
  options.function_tolerance = 0.0;
  options.gradient_tolerance = 0.0;
  options.parameter_tolerance = 1e-15;
  options.stall_tolerance = 0.0;
  options.stall_iterations = options.max_iterations;  // one plain LM run, no chunks
  options.min_term_fraction = 0.0;
  options.min_falloff_ratio = 1.0;
  options.polish_iterations = 10;
  // The certified optimum lies at the end of a flat valley that the stall rule would cut short
  // (TinySolver stopped 1% off in b1 with the default).
  options.stall_tolerance = 0.0;
  const ExpProfile certified = LanczosProfile(kCertified3);
  for (const auto* start_values : {&kStart1, &kStart2}) {
    const ExpProfile start = LanczosProfile(*start_values);
    for (FitSolver solver : kSolvers) {
      SCOPED_TRACE(std::string(SolverName(solver)) +
                   (start_values == &kStart1 ? " start 1" : " start 2"));
      options.solver = solver;
      const ProfileFit fit = FitProfile(x.data(), kLanczos3.data(), 24, options, &start);
      ASSERT_TRUE(fit.report.converged) << fit.report;
      ASSERT_EQ(fit.profile.num_terms(), 3) << fit.profile;
      EXPECT_NEAR(fit.report.final_cost, 0.5 * kCertifiedRss3,
                  /*max_rel_cost_diff=*/1e-6 * 0.5 * kCertifiedRss3);
      // The parameters are resolved to about eps * cond(J) ~ 1e-8 (nist_lanczos_test.cc).
      EXPECT_LE(MaxParameterDifference(fit.profile, certified), /*max_rel_param_diff=*/1e-7)
          << fit.profile;
    }
  }
}

}  // namespace
}  // namespace lucent
