// The NIST StRD Lanczos problems: y = b1 e^{-b2 x} + b3 e^{-b4 x} + b5 e^{-b6 x}, 24 points,
// x = 0, 0.05, ..., 1.15; the data of Lanczos1, 2, 3 are one function rounded to 13, 6 and 5
// digits. Certified values are for plain least squares, so these fits use the absolute
// objective, from both NIST starting points.

#include "model/exp_fitter.h"
#include "model/fit_fixtures.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>

namespace lucent {
namespace {

using fixtures::LanczosParameters;
using fixtures::LanczosProfile;
using fixtures::LanczosValues;

// Log relative error (LRE), the number of agreeing significant digits NIST uses.
double Lre(double value, double certified) {
  const double rel = std::abs(value - certified) / std::abs(certified);
  return rel == 0.0 ? 16.0 : -std::log10(rel);
}

struct LanczosCase {
  const char* name;
  const LanczosValues* values;
  const LanczosParameters* certified;
  // Digits every parameter must agree to (LRE). The certified values carry 11 digits, computed
  // in 128-bit arithmetic; in double precision the parameters are resolved to about
  // eps * cond(J)^2 * |r| ~ 1e-8 (at the optimum the cost agrees with NIST's RSS to 10 digits,
  // but the cost surface is that flat); measured: Lanczos1 10.6 digits from both starts,
  // Lanczos2 and 3 6.8..9.9 depending on start, on whether the compiler fuses multiply-adds and
  // even on the heap alignment of Eigen's vectorised sums (the same binary gave 6.76 digits for
  // ceres::Problem on Lanczos3 under ctest and > 7 run by hand; a QR Gauss-Newton step no longer
  // lowers the cost there), so the bound for them is 6.5 digits and for Lanczos1 10.
  double min_lre;
};

class NistLanczos : public ::testing::TestWithParam<std::tuple<LanczosCase, int>> {};

TEST_P(NistLanczos, ReachesCertifiedValues) {
  const auto& [c, start_index] = GetParam();
  const fixtures::LanczosValues x = fixtures::LanczosX();
  const ExpFitOptions options = fixtures::LanczosOptions();
  const ExpProfile start =
      LanczosProfile(start_index == 1 ? fixtures::kLanczosStart1 : fixtures::kLanczosStart2);
  const ProfileFit fit = FitProfile(x.data(), c.values->data(), 24, options, &start);
  ASSERT_TRUE(fit.report.converged) << c.name << " " << fit.report;
  ASSERT_EQ(fit.profile.num_terms(), 3) << fit.report;
  const ExpProfile want = LanczosProfile(*c.certified);
  double worst = 16.0;
  for (int k = 0; k < 3; ++k)
    worst = std::min({worst,
                      Lre(fit.profile.c[k], want.c[k]),
                      Lre(fit.profile.falloff_per_mm[k], want.falloff_per_mm[k])});
  RecordProperty("min_lre", std::to_string(worst));
  for (int k = 0; k < 3; ++k) {
    EXPECT_GE(Lre(fit.profile.c[k], want.c[k]), c.min_lre)
        << c.name << " start " << start_index << " c" << k << " " << fit.profile;
    EXPECT_GE(Lre(fit.profile.falloff_per_mm[k], want.falloff_per_mm[k]), c.min_lre)
        << c.name << " start " << start_index << " d" << k << " " << fit.profile;
  }
}

INSTANTIATE_TEST_SUITE_P(
    Lanczos,
    NistLanczos,
    ::testing::Combine(
        ::testing::Values(
            LanczosCase{"Lanczos1", &fixtures::kLanczos1, &fixtures::kLanczosCertified1, 10.0},
            LanczosCase{"Lanczos2", &fixtures::kLanczos2, &fixtures::kLanczosCertified2, 6.5},
            LanczosCase{"Lanczos3", &fixtures::kLanczos3, &fixtures::kLanczosCertified3, 6.5}),
        ::testing::Values(1, 2)),
    [](const auto& info) {
      return std::string(std::get<0>(info.param).name) + "_start" +
             std::to_string(std::get<1>(info.param));
    });

}  // namespace
}  // namespace lucent
