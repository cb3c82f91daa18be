// The Christensen-Burley profile against its closed forms: the worked example of the header,
// normalisation to the albedo (numerically, over many albedos and lengths), the enclosed power
// (C3) against quadrature of (C1), and the scale's known values.

#include "model/burley.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

namespace lucent {
namespace {

// 2 pi int_a^b R(r) r dr by composite Simpson in log r (the profile spans decades).
double EnclosedByQuadrature(double albedo, double d_mm, double a_mm, double b_mm) {
  const int n = 4000;
  const double la = std::log(a_mm), lb = std::log(b_mm), h = (lb - la) / n;
  double sum = 0.0;
  for (int i = 0; i <= n; ++i) {
    const double r = std::exp(la + i * h);
    // d(r) = r d(log r): the integrand 2 pi R r times r.
    const double f = 2.0 * std::numbers::pi * BurleyRd(albedo, d_mm, r) * r * r;
    sum += f * (i == 0 || i == n ? 1.0 : (i % 2 == 1 ? 4.0 : 2.0));
  }
  return sum * h / 3.0;
}

TEST(Burley, WorkedExampleOfTheHeader) {
  EXPECT_NEAR(BurleyScale(0.8), 1.05, 1e-12);
  const double d = BurleyShapeMm(0.8, 1.0);
  EXPECT_NEAR(d, 0.952381, 1e-6);
  EXPECT_NEAR(BurleyRd(0.8, d, 1.0), 0.0352483, 1e-7);
  EXPECT_NEAR(BurleyEnclosed(0.8, d, 1.0), 0.307200, 1e-6);
}

TEST(Burley, ScaleHasItsPublishedShape) {
  // s(A) = 1.85 - A + 7 |A - 0.8|^3: 1.85 + 7 * 0.512 at A = 0, 0.85 + 7 * 0.008 at A = 1.
  EXPECT_NEAR(BurleyScale(0.0), 1.85 + 7.0 * 0.512, 1e-12);
  EXPECT_NEAR(BurleyScale(1.0), 0.85 + 7.0 * 0.008, 1e-12);
  // ds/dA = -1 + 21 (A - 0.8)^2 < 0 on [0, 1]: a brighter surface has a wider profile.
  for (double a = 0.0; a < 1.0; a += 0.01) EXPECT_GT(BurleyScale(a), BurleyScale(a + 0.01)) << a;
}

TEST(Burley, TotalReflectanceIsTheAlbedo) {
  for (double albedo : {0.05, 0.3, 0.55, 0.8, 0.97}) {
    for (double length : {0.1, 1.0, 8.5}) {
      SCOPED_TRACE(testing::Message() << "A " << albedo << ", l " << length << " mm");
      const double d = BurleyShapeMm(albedo, length);
      // (C1) integrated over [1e-7 d, 200 d]: the rest holds < 1e-6 of A.
      const double total = EnclosedByQuadrature(albedo, d, 1e-7 * d, 200.0 * d);
      EXPECT_NEAR(total / albedo, 1.0, /*max_rel_error=*/1e-5);
      EXPECT_NEAR(BurleyEnclosed(albedo, d, 1e9 * d), albedo, 1e-12);
    }
  }
}

TEST(Burley, EnclosedPowerMatchesQuadrature) {
  for (double albedo : {0.2, 0.9}) {
    const double d = BurleyShapeMm(albedo, 2.0);
    for (double r : {0.01, 0.3, 2.0, 10.0}) {
      SCOPED_TRACE(testing::Message() << "A " << albedo << ", r " << r << " mm");
      const double expected = BurleyEnclosed(albedo, d, r) - BurleyEnclosed(albedo, d, 1e-9);
      EXPECT_NEAR(EnclosedByQuadrature(albedo, d, 1e-9, r) / expected, 1.0, 1e-5);
    }
  }
}

TEST(Burley, FallsOffMonotonicallyAndIsSingularAtTheSpot) {
  const double d = BurleyShapeMm(0.7, 1.5);
  double previous = BurleyRd(0.7, d, 1e-6);
  EXPECT_GT(previous * 1e-6, 0.9 * 0.7 * 2.0 / (8.0 * std::numbers::pi * d));  // ~ 2A/(8 pi d r)
  for (double r = 1e-3; r < 50.0; r *= 1.3) {
    const double v = BurleyRd(0.7, d, r);
    EXPECT_LT(v, previous) << "r " << r;
    previous = v;
  }
}

}  // namespace
}  // namespace lucent
