// The NIST StRD Lanczos problems: y = b1 e^{-b2 x} + b3 e^{-b4 x} + b5 e^{-b6 x}, 24 points,
// x = 0, 0.05, ..., 1.15; the data of Lanczos1, 2, 3 are one function rounded to 13, 6 and 5
// digits. Certified values are for plain least squares, so these fits use the absolute
// objective, from both NIST starting points.

#include <gtest/gtest.h>

#include <array>
#include <cmath>

#include "model/exp_fitter.h"

namespace lucent {
namespace {

using Values = std::array<double, 24>;
using Certified = std::array<double, 6>;  // b1..b6

constexpr Values kLanczos1 = {
    2.513400000000E+00, 2.044333373291E+00, 1.668404436564E+00, 1.366418021208E+00,
    1.123232487372E+00, 9.268897180037E-01, 7.679338563728E-01, 6.388775523106E-01,
    5.337835317402E-01, 4.479363617347E-01, 3.775847884350E-01, 3.197393199326E-01,
    2.720130773746E-01, 2.324965529032E-01, 1.996589546065E-01, 1.722704126914E-01,
    1.493405660168E-01, 1.300700206922E-01, 1.138119324644E-01, 1.000415587559E-01,
    8.833209084540E-02, 7.833544019350E-02, 6.976693743449E-02, 6.239312536719E-02};
constexpr Values kLanczos2 = {
    2.51340E+00, 2.04433E+00, 1.66840E+00, 1.36642E+00, 1.12323E+00, 9.26890E-01,
    7.67934E-01, 6.38878E-01, 5.33784E-01, 4.47936E-01, 3.77585E-01, 3.19739E-01,
    2.72013E-01, 2.32497E-01, 1.99659E-01, 1.72270E-01, 1.49341E-01, 1.30070E-01,
    1.13812E-01, 1.00042E-01, 8.83321E-02, 7.83354E-02, 6.97669E-02, 6.23931E-02};
constexpr Values kLanczos3 = {
    2.5134, 2.0443, 1.6684, 1.3664, 1.1232, 0.9269, 0.7679, 0.6389, 0.5338, 0.4479, 0.3776, 0.3197,
    0.2720, 0.2325, 0.1997, 0.1723, 0.1493, 0.1301, 0.1138, 0.1000, 0.0883, 0.0783, 0.0698, 0.0624};

constexpr Certified kCertified1 = {9.5100000027E-02, 1.0000000001E+00, 8.6070000013E-01,
                                   3.0000000002E+00, 1.5575999998E+00, 5.0000000001E+00};
constexpr Certified kCertified2 = {9.6251029939E-02, 1.0057332849E+00, 8.6424689056E-01,
                                   3.0078283915E+00, 1.5529016879E+00, 5.0028798100E+00};
constexpr Certified kCertified3 = {8.6816414977E-02, 9.5498101505E-01, 8.4400777463E-01,
                                   2.9515951832E+00, 1.5825685901E+00, 4.9863565084E+00};

constexpr Certified kStart1 = {1.2, 0.3, 5.6, 5.5, 6.5, 7.6};
constexpr Certified kStart2 = {0.5, 0.7, 3.6, 4.2, 4.0, 6.3};

// b1..b6 as a profile ordered by decreasing fall-off.
ExpProfile ToProfile(const Certified& b) {
  return ExpProfile{{b[4], b[2], b[0]}, {b[5], b[3], b[1]}};
}

// Log relative error (LRE), the number of agreeing significant digits NIST uses.
double Lre(double value, double certified) {
  const double rel = std::abs(value - certified) / std::abs(certified);
  return rel == 0.0 ? 16.0 : -std::log10(rel);
}

struct LanczosCase {
  const char* name;
  const Values* values;
  const Certified* certified;
  // Digits every parameter must agree to (LRE). The certified values carry 11 digits, computed
  // in 128-bit arithmetic; in double precision the parameters are resolved to about
  // eps * cond(J)^2 * |r| ~ 1e-8 (at the optimum the cost agrees with NIST's RSS to 10 digits,
  // but the cost surface is that flat); measured 7.2..9 digits depending on start, problem and
  // whether the compiler fuses multiply-adds, so the bound is 7 digits everywhere.
  double min_lre;
};

class NistLanczos : public ::testing::TestWithParam<std::tuple<LanczosCase, int>> {};

TEST_P(NistLanczos, ReachesCertifiedValues) {
  const auto& [c, start_index] = GetParam();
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
  const ExpProfile start = ToProfile(start_index == 1 ? kStart1 : kStart2);
  const ProfileFit fit = FitProfile(x.data(), c.values->data(), 24, options, &start);
  ASSERT_TRUE(fit.report.converged) << c.name << " " << fit.report;
  ASSERT_EQ(fit.profile.num_terms(), 3) << fit.report;
  const ExpProfile want = ToProfile(*c.certified);
  double worst = 16.0;
  for (int k = 0; k < 3; ++k)
    worst = std::min({worst, Lre(fit.profile.c[k], want.c[k]),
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
    Lanczos, NistLanczos,
    ::testing::Combine(::testing::Values(LanczosCase{"Lanczos1", &kLanczos1, &kCertified1, 7.0},
                                         LanczosCase{"Lanczos2", &kLanczos2, &kCertified2, 7.0},
                                         LanczosCase{"Lanczos3", &kLanczos3, &kCertified3, 7.0}),
                       ::testing::Values(1, 2)),
    [](const auto& info) {
      return std::string(std::get<0>(info.param).name) + "_start" +
             std::to_string(std::get<1>(info.param));
    });

}  // namespace
}  // namespace lucent
