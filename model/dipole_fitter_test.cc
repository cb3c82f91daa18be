#include "model/dipole_fitter.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>
#include <vector>

namespace lucent {
namespace {

// The samples of one channel of one lit point.
struct Profile {
  std::vector<double> r_mm;
  std::vector<double> value;
};

double ModelRd(DipoleModel model, const Medium& m, double r) {
  return model == DipoleModel::kJensen ? JensenDipoleRd(m, r) : BetterDipoleRd(m, r);
}

// scale * Rd at n log-spaced distances in [r_lo, r_hi].
Profile LogSpacedProfile(
    const Medium& m, DipoleModel model, double r_lo, double r_hi, int n, double scale) {
  Profile p;
  for (int i = 0; i < n; ++i) {
    const double r = r_lo * std::pow(r_hi / r_lo, i / (n - 1.0));
    p.r_mm.push_back(r);
    p.value.push_back(scale * ModelRd(model, m, r));
  }
  return p;
}

// What the planar set-up of the paper sees (Section 4): a camera pixel grid of pitch_mm over a
// square of 2 half_width_mm with the laser spot off the pixel centres, keeping the pixels within
// the dynamic range of the brightest one, each with multiplicative Gaussian noise.
Profile PixelGridProfile(const Medium& m,
                         DipoleModel model,
                         double pitch_mm,
                         double half_width_mm,
                         double dynamic_range,
                         double noise,
                         unsigned seed) {
  const double spot_x = 0.31 * pitch_mm, spot_y = -0.17 * pitch_mm;
  const int half = static_cast<int>(half_width_mm / pitch_mm);
  double peak = 0.0;
  for (int y = -half; y <= half; ++y)
    for (int x = -half; x <= half; ++x)
      peak = std::max(peak,
                      ModelRd(model, m, std::hypot(x * pitch_mm - spot_x, y * pitch_mm - spot_y)));
  std::mt19937 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  Profile p;
  for (int y = -half; y <= half; ++y) {
    for (int x = -half; x <= half; ++x) {
      const double r = std::hypot(x * pitch_mm - spot_x, y * pitch_mm - spot_y);
      const double rd = ModelRd(model, m, r);
      if (rd < peak / dynamic_range) continue;
      p.r_mm.push_back(r);
      p.value.push_back(rd * (1.0 + noise * gauss(rng)));
    }
  }
  return p;
}

void ExpectRecovered(const DipoleFit& fit, const Medium& truth, double max_rel_error) {
  ASSERT_TRUE(fit.report.converged) << fit;
  EXPECT_NEAR(fit.medium.sigma_a_per_mm / truth.sigma_a_per_mm, 1.0, max_rel_error)
      << "truth " << truth << "\nfit   " << fit;
  EXPECT_NEAR(fit.medium.sigma_s_prime_per_mm() / truth.sigma_s_prime_per_mm(), 1.0, max_rel_error)
      << "truth " << truth << "\nfit   " << fit;
}

// No NaN anywhere in a fit, whatever its outcome.
void ExpectFinite(const DipoleFit& fit) {
  EXPECT_TRUE(std::isfinite(fit.medium.sigma_s_per_mm)) << fit;
  EXPECT_TRUE(std::isfinite(fit.medium.sigma_a_per_mm)) << fit;
  EXPECT_TRUE(std::isfinite(fit.log_scale)) << fit;
  EXPECT_TRUE(std::isfinite(fit.report.final_cost)) << fit;
}

void ExpectFailure(const DipoleFit& fit, FitFailure failure) {
  EXPECT_FALSE(fit.report.converged) << fit;
  EXPECT_EQ(fit.report.failure, failure) << fit;
  EXPECT_EQ(fit.report.num_terms, 0) << fit;
  ExpectFinite(fit);
}

std::vector<Medium> RecoveryMedia() {
  std::vector<Medium> media;
  for (const char* name : {"marble", "skin1", "apple"})
    for (int c = 0; c < 3; ++c) media.push_back(FindMeasuredMedium(name)->Channel(c));
  return media;
}

TEST(DipoleFitOptions, CheckRejectsBadFields) {
  std::string why;
  EXPECT_TRUE(DipoleFitOptions{}.Check(&why)) << why;
  DipoleFitOptions o;
  o.eta = 0.5;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_NE(why.find("eta"), std::string::npos) << why;
  o = DipoleFitOptions{};
  o.max_iterations = 0;
  EXPECT_FALSE(o.Check(&why));
  o = DipoleFitOptions{};
  o.function_tolerance = NAN;
  EXPECT_FALSE(o.Check(&why));
  o = DipoleFitOptions{};
  o.init_grid_size = 0;
  EXPECT_FALSE(o.Check(&why));
  o = DipoleFitOptions{};
  o.init_min_sigma_t_prime_per_mm = 10.0;
  o.init_max_sigma_t_prime_per_mm = 1.0;
  EXPECT_FALSE(o.Check(&why));
  o = DipoleFitOptions{};
  o.init_max_absorption_ratio = 1.0;
  EXPECT_FALSE(o.Check(&why));
  o = DipoleFitOptions{};
  o.init_max_samples = 2;
  EXPECT_FALSE(o.Check(&why));
  std::ostringstream os;
  os << DipoleFitOptions{};
  EXPECT_NE(os.str().find("model=jensen"), std::string::npos) << os.str();
}

// Worked example of the header: exact recovery from noise-free samples, scale included.
TEST(FitDipole, RecoversNoiseFreeJensenProfiles) {
  for (const Medium& truth : RecoveryMedia()) {
    const Profile p = LogSpacedProfile(truth, DipoleModel::kJensen, 0.05, 10.0, 100, 7.5);
    const DipoleFit fit = FitDipole(p.r_mm, p.value, DipoleFitOptions{});
    ExpectRecovered(fit, truth, /*max_rel_error=*/1e-6);
    EXPECT_NEAR(fit.log_scale, std::log(7.5), 1e-6) << fit;
    EXPECT_EQ(fit.report.num_samples, 100);
    EXPECT_EQ(fit.report.num_invalid, 0);
    EXPECT_EQ(fit.report.num_terms, 1);
    EXPECT_LT(fit.report.final_cost, 1e-12) << fit;
    EXPECT_NEAR(fit.Eval(1.0), 7.5 * JensenDipoleRd(truth, 1.0), 1e-6 * fit.Eval(1.0));
  }
}

TEST(FitDipole, RecoversNoiseFreeBetterDipoleProfiles) {
  DipoleFitOptions options;
  options.model = DipoleModel::kBetter;
  for (const Medium& truth : RecoveryMedia()) {
    const Profile p = LogSpacedProfile(truth, DipoleModel::kBetter, 0.05, 10.0, 100, 0.02);
    const DipoleFit fit = FitDipole(p.r_mm, p.value, options);
    ExpectRecovered(fit, truth, /*max_rel_error=*/1e-6);
    EXPECT_NEAR(fit.log_scale, std::log(0.02), 1e-6) << fit;
    EXPECT_EQ(fit.model, DipoleModel::kBetter);
  }
}

// Other indices of refraction: eta is held at the true value.
TEST(FitDipole, RecoversNoiseFreeProfilesAtOtherIndices) {
  for (double eta : {1.0, 1.5, 2.0}) {
    DipoleFitOptions options;
    options.eta = eta;
    const Medium truth = FindMeasuredMedium("skin1")->Channel(1, eta);
    const Profile p = LogSpacedProfile(truth, DipoleModel::kJensen, 0.05, 10.0, 100, 1.0);
    const DipoleFit fit = FitDipole(p.r_mm, p.value, options);
    ExpectRecovered(fit, truth, /*max_rel_error=*/1e-6);
    EXPECT_EQ(fit.medium.eta, eta);
  }
}

// The planar acquisition of the paper: a 0.2 mm pixel grid over 20 x 20 mm, a 1 : 10,000
// dynamic range and 2% multiplicative noise.
TEST(FitDipole, RecoversNoisyPixelGridProfiles) {
  for (const Medium& truth : RecoveryMedia()) {
    for (unsigned seed : {1u, 2u, 3u}) {
      const Profile p = PixelGridProfile(truth, DipoleModel::kJensen, 0.2, 10.0, 1e4, 0.02, seed);
      const DipoleFit fit = FitDipole(p.r_mm, p.value, DipoleFitOptions{});
      ExpectRecovered(fit, truth, /*max_rel_error=*/0.02);
      EXPECT_NEAR(fit.log_scale, 0.0, 0.02) << fit;
      // The cost of pure 2% noise: half of sum (log(1 + 0.02 n))^2 ~ 0.0002 N.
      EXPECT_NEAR(fit.report.final_cost / fit.report.num_samples, 0.5 * 0.02 * 0.02, 5e-5) << fit;
    }
  }
}

// The same without noise: the pixel geometry alone must not bias the fit.
TEST(FitDipole, RecoversNoiseFreePixelGridProfiles) {
  for (const Medium& truth : RecoveryMedia()) {
    const Profile p = PixelGridProfile(truth, DipoleModel::kJensen, 0.2, 10.0, 1e4, 0.0, 0);
    ExpectRecovered(FitDipole(p.r_mm, p.value, DipoleFitOptions{}),
                    truth,
                    /*max_rel_error=*/1e-6);
  }
}

TEST(DipoleFit, EvalOfManyDistancesIsEvalOfEach) {
  // Both models, a near and a far medium; distances from 0 to 2 m (Rd down to underflow), the
  // output unaligned.
  for (const DipoleModel model : {DipoleModel::kJensen, DipoleModel::kBetter}) {
    for (const Medium& medium : {Medium{1.2, 0.02, 0.0, 1.3}, Medium{0.3, 0.9, 0.0, 1.5}}) {
      DipoleFit fit;
      fit.model = model;
      fit.medium = medium;
      fit.log_scale = 2.5;
      std::vector<double> r;
      for (int i = 0; i < 203; ++i) r.push_back(0.05 * i * i);
      std::vector<double> rd(r.size() + 1);
      fit.Eval(r.data(), static_cast<int>(r.size()), rd.data() + 1);
      // (In logs: an exponent of -280, whose value is 1e-122, carries 1e-12 of rounding. Values
      // below 1e-306 are 0, FlushUnderflow of model/exp_batch.h.)
      for (size_t i = 0; i < r.size(); ++i) {
        const double expected = fit.Eval(r[i]);
        if (expected < 1e-300) {
          EXPECT_LE(rd[i + 1], 1e-300) << model << " r " << r[i];
          if (expected < 1e-307) {
            EXPECT_EQ(rd[i + 1], 0.0) << model << " r " << r[i];
          }
          continue;
        }
        EXPECT_NEAR(std::log(rd[i + 1]),
                    std::log(expected),
                    1e-14 * std::max(1.0, std::abs(std::log(expected))))
            << model << " r " << r[i];
      }
    }
  }
}

TEST(FitDipole, IsDeterministic) {
  const Medium truth = FindMeasuredMedium("apple")->Channel(2);
  const Profile p = PixelGridProfile(truth, DipoleModel::kJensen, 0.2, 10.0, 1e4, 0.02, 7);
  const DipoleFit a = FitDipole(p.r_mm, p.value, DipoleFitOptions{});
  const DipoleFit b = FitDipole(p.r_mm, p.value, DipoleFitOptions{});
  EXPECT_EQ(a.medium.sigma_a_per_mm, b.medium.sigma_a_per_mm);
  EXPECT_EQ(a.medium.sigma_s_per_mm, b.medium.sigma_s_per_mm);
  EXPECT_EQ(a.log_scale, b.log_scale);
  EXPECT_EQ(a.report.iterations, b.report.iterations);
}

// Invalid samples are skipped and counted; the rest still gives the exact answer.
TEST(FitDipole, SkipsAndCountsInvalidSamples) {
  const Medium truth = FindMeasuredMedium("marble")->Channel(0);
  Profile p = LogSpacedProfile(truth, DipoleModel::kJensen, 0.05, 10.0, 60, 3.0);
  const double bad_values[] = {0.0, -1.0, NAN, INFINITY, -INFINITY};
  for (double v : bad_values) {
    p.r_mm.push_back(1.0);
    p.value.push_back(v);
  }
  const double bad_r[] = {-0.5, NAN, INFINITY, 1e300};
  for (double r : bad_r) {
    p.r_mm.push_back(r);
    p.value.push_back(1.0);
  }
  const DipoleFit fit = FitDipole(p.r_mm, p.value, DipoleFitOptions{});
  EXPECT_EQ(fit.report.num_invalid, 9);
  EXPECT_EQ(fit.report.num_samples, 60);
  ExpectRecovered(fit, truth, /*max_rel_error=*/1e-6);
}

TEST(FitDipole, ReportsBadInput) {
  const DipoleFitOptions options;
  // No samples at all.
  ExpectFailure(FitDipole(nullptr, nullptr, 0, options), FitFailure::kNoValidSamples);
  ExpectFailure(FitDipole(std::vector<double>{}, std::vector<double>{}, options),
                FitFailure::kNoValidSamples);
  // Fewer samples than the three parameters.
  {
    const DipoleFit fit =
        FitDipole(std::vector<double>{0.5, 1.0}, std::vector<double>{1.0, 0.5}, options);
    ExpectFailure(fit, FitFailure::kTooFewSamples);
    EXPECT_EQ(fit.report.num_samples, 2);
  }
  // Every value non-positive or non-finite.
  {
    const DipoleFit fit = FitDipole(std::vector<double>{0.1, 0.2, 0.3, 0.4},
                                    std::vector<double>{0.0, -1.0, NAN, INFINITY},
                                    options);
    ExpectFailure(fit, FitFailure::kNoValidSamples);
    EXPECT_EQ(fit.report.num_invalid, 4);
  }
  // Enough samples, but too few valid ones.
  {
    const DipoleFit fit = FitDipole(std::vector<double>{0.1, 0.2, 0.3, 0.4, 0.5},
                                    std::vector<double>{1.0, 0.5, NAN, -2.0, 0.0},
                                    options);
    ExpectFailure(fit, FitFailure::kTooFewSamples);
    EXPECT_EQ(fit.report.num_invalid, 3);
    EXPECT_EQ(fit.report.num_samples, 2);
  }
  // All samples at one distance: the fall-off is not identifiable.
  ExpectFailure(FitDipole(std::vector<double>(10, 1.5), std::vector<double>(10, 0.2), options),
                FitFailure::kSingleDistance);
  // Two distinct distances cannot fix three parameters.
  ExpectFailure(FitDipole(std::vector<double>{1.0, 1.0, 2.0, 2.0},
                          std::vector<double>{0.2, 0.21, 0.1, 0.11},
                          options),
                FitFailure::kTooFewSamples);
  // Arrays of different sizes.
  ExpectFailure(
      FitDipole(std::vector<double>{0.1, 0.2, 0.3}, std::vector<double>{1.0, 0.5}, options),
      FitFailure::kMalformedSamples);
  ExpectFailure(FitDipole(nullptr, nullptr, 3, options), FitFailure::kMalformedSamples);
  // Options that fail Check().
  DipoleFitOptions bad;
  bad.eta = 3.5;
  const Profile p = LogSpacedProfile(
      FindMeasuredMedium("apple")->Channel(0), DipoleModel::kJensen, 0.05, 10.0, 50, 1.0);
  ExpectFailure(FitDipole(p.r_mm, p.value, bad), FitFailure::kInvalidOptions);
}

TEST(FitDipole, ReportsTheIterationLimit) {
  DipoleFitOptions options;
  options.max_iterations = 1;
  const Profile p = LogSpacedProfile(
      FindMeasuredMedium("skin1")->Channel(0), DipoleModel::kJensen, 0.05, 10.0, 50, 1.0);
  const DipoleFit fit = FitDipole(p.r_mm, p.value, options);
  ExpectFailure(fit, FitFailure::kNotConverged);
  // The last iterate is still a usable medium.
  EXPECT_GT(fit.medium.sigma_a_per_mm, 0.0);
  EXPECT_GT(fit.medium.sigma_s_per_mm, 0.0);
}

// Data no dipole explains (noise, rising profiles, huge dynamic range) never give NaN, never
// throw, and a converged fit always has a valid medium.
TEST(FitDipole, NeverProducesNaNOnGarbage) {
  for (unsigned seed = 0; seed < 50; ++seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    Profile p;
    const int n = 3 + static_cast<int>(u(rng) * 200);
    for (int i = 0; i < n; ++i) {
      p.r_mm.push_back(u(rng) * 30.0);
      switch (seed % 3) {
        case 0:
          p.value.push_back(std::pow(10.0, 40.0 * u(rng) - 20.0));
          break;  // noise
        case 1:
          p.value.push_back(1.0 + p.r_mm.back());
          break;  // rising
        default:
          p.value.push_back(std::exp(-50.0 * p.r_mm.back()) + 1e-300);
          break;
      }
    }
    DipoleFit fit;
    EXPECT_NO_THROW(fit = FitDipole(p.r_mm, p.value, DipoleFitOptions{}));
    ExpectFinite(fit);
    if (fit.report.converged) {
      std::string why;
      EXPECT_TRUE(fit.medium.Check(&why)) << why << " " << fit;
    }
  }
}

TEST(DipoleFit, PrintsItself) {
  DipoleFit fit;
  fit.medium = Medium{1.0, 0.01, 0.0, 1.3};
  fit.log_scale = 0.5;
  std::ostringstream os;
  os << fit;
  EXPECT_NE(os.str().find("jensen"), std::string::npos) << os.str();
  EXPECT_NE(os.str().find("sigma_a=0.01/mm"), std::string::npos) << os.str();
  EXPECT_NE(os.str().find("log_scale=0.5"), std::string::npos) << os.str();
}

}  // namespace
}  // namespace lucent
