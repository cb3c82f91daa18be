// The analytic material's profile against its closed forms (model/dipole.h's better dipole and
// model/burley.h), the better dipole's total reflectance by quadrature, the energy kept by the
// elongation metric (and the stretch it makes), and the fields: in their ranges, seeded, read at
// a pair's midpoint.

#include "synth/analytic_material.h"

#include "model/burley.h"
#include "model/dipole.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

namespace lucent {
namespace {

// The local parameters of one measured medium, isotropic, share w of the dipole.
AnalyticLocal Homogeneous(const std::string& medium, double w) {
  const MeasuredMedium& m = *FindMeasuredMedium(medium);
  AnalyticLocal l;
  for (int ch = 0; ch < 3; ++ch) {
    l.sigma_a_per_mm[ch] = m.sigma_a_per_mm[ch];
    l.sigma_s_prime_per_mm[ch] = m.sigma_s_prime_per_mm[ch];
  }
  l.dipole_weight = w;
  return l;
}

// 2 pi int R(r) r dr of channel ch, isotropic, by Simpson in log r over [1e-6, 4000] mm (the
// Burley tail of skim milk's red falls by e over 57 mm).
double TotalOf(const AnalyticLocal& l, double eta, int ch) {
  const int n = 8000;
  const double la = std::log(1e-6), lb = std::log(4000.0), h = (lb - la) / n;
  double sum = 0.0;
  for (int i = 0; i <= n; ++i) {
    const double r = std::exp(la + i * h);
    double out[3];
    AnalyticProfile(l, eta, r, 0.0, 0.0, out);
    sum += 2.0 * std::numbers::pi * out[ch] * r * r * (i == 0 || i == n ? 1 : (i % 2 ? 4 : 2));
  }
  return sum * h / 3.0;
}

// int int R(r_eff(D)) dD over the plane in polar coordinates of D (not of the metric).
double PlaneIntegral(const AnalyticLocal& l, double eta, int ch) {
  const int n_r = 3000, n_t = 256;
  const double la = std::log(1e-6), lb = std::log(400.0), h = (lb - la) / n_r;
  double sum = 0.0;
  for (int t = 0; t < n_t; ++t) {
    const double theta = 2.0 * std::numbers::pi * (t + 0.5) / n_t;
    double ring = 0.0;
    for (int i = 0; i <= n_r; ++i) {
      const double r = std::exp(la + i * h);
      double out[3];
      AnalyticProfile(l, eta, r * std::cos(theta), r * std::sin(theta), 0.0, out);
      ring += out[ch] * r * r * (i == 0 || i == n_r ? 1 : (i % 2 ? 4 : 2));
    }
    sum += ring * h / 3.0;
  }
  return sum * 2.0 * std::numbers::pi / n_t;
}

TEST(AnalyticMaterial, ProfileIsTheMixtureOfTheClosedForms) {
  for (const char* medium : {"marble", "apple", "skin1", "ketchup"}) {
    for (double w : {0.0, 0.3, 1.0}) {
      const AnalyticLocal l = Homogeneous(medium, w);
      for (double r : {0.01, 0.2, 1.0, 4.0}) {
        SCOPED_TRACE(testing::Message() << medium << ", w " << w << ", r " << r << " mm");
        double out[3];
        AnalyticProfile(l, 1.3, 0.6 * r, -0.8 * r, 0.0, out);
        for (int ch = 0; ch < 3; ++ch) {
          const double sa = l.sigma_a_per_mm[ch], ss = l.sigma_s_prime_per_mm[ch];
          const double st = sa + ss;
          const double albedo = BetterDipoleTotalReflectance(ss / st, 1.3);
          const double sigma_tr = std::sqrt(3.0 * st * st * sa / (2.0 * sa + ss));
          const double expected =
              w * BetterDipoleRd(ss, sa, 1.3, r) +
              (1.0 - w) * BurleyRd(albedo, BurleyShapeMm(albedo, 1.0 / sigma_tr), r);
          EXPECT_NEAR(out[ch] / expected, 1.0, 1e-10) << "channel " << ch;
        }
      }
    }
  }
}

TEST(AnalyticMaterial, BetterDipoleTotalReflectanceByQuadrature) {
  // dipole.h's worked example: marble green, eta 1.3: R_d = 0.840638.
  const AnalyticLocal dipole = Homogeneous("marble", 1.0);
  EXPECT_NEAR(TotalOf(dipole, 1.3, 1), 0.840638, 2e-5);
  // And for every medium and channel the mixture carries the dipole's R_d, whatever w.
  for (const MeasuredMedium& m : MeasuredMedia()) {
    if (m.name == "spectralon") continue;  // no absorption: not an analytic scene's medium
    for (double w : {0.0, 0.5, 1.0}) {
      const AnalyticLocal l = Homogeneous(std::string(m.name), w);
      for (int ch = 0; ch < 3; ++ch) {
        SCOPED_TRACE(testing::Message() << m.name << ", w " << w << ", channel " << ch);
        const double alpha =
            m.sigma_s_prime_per_mm[ch] / (m.sigma_s_prime_per_mm[ch] + m.sigma_a_per_mm[ch]);
        EXPECT_NEAR(TotalOf(l, 1.3, ch) / BetterDipoleTotalReflectance(alpha, 1.3), 1.0, 2e-4);
      }
    }
  }
}

TEST(AnalyticMaterial, ElongationKeepsTheEnergyAndStretchesAlongU) {
  std::mt19937 rng(13);
  std::uniform_real_distribution<double> angle(0.0, std::numbers::pi);
  for (double a : {1.0, 1.7, 4.0}) {
    AnalyticLocal l = Homogeneous("apple", 0.4);
    const double iso = TotalOf(l, 1.3, 0);
    l.elongation = a;
    l.angle_rad = angle(rng);
    SCOPED_TRACE(testing::Message() << l);
    EXPECT_NEAR(PlaneIntegral(l, 1.3, 0) / iso, 1.0, 1e-3);
    // sqrt(a) longer along u: R(rho u) = R_iso(rho / sqrt(a)), R(rho v) = R_iso(rho sqrt(a)).
    const double rho = 0.7, c = std::cos(l.angle_rad), s = std::sin(l.angle_rad);
    double along[3], across[3], iso_along[3], iso_across[3];
    AnalyticProfile(l, 1.3, rho * c, rho * s, 0.0, along);
    AnalyticProfile(l, 1.3, -rho * s, rho * c, 0.0, across);
    AnalyticLocal round = l;
    round.elongation = 1.0;
    AnalyticProfile(round, 1.3, rho / std::sqrt(a), 0.0, 0.0, iso_along);
    AnalyticProfile(round, 1.3, rho * std::sqrt(a), 0.0, 0.0, iso_across);
    for (int ch = 0; ch < 3; ++ch) {
      EXPECT_NEAR(along[ch] / iso_along[ch], 1.0, 1e-12);
      EXPECT_NEAR(across[ch] / iso_across[ch], 1.0, 1e-12);
      if (a > 1.0) {
        EXPECT_GT(along[ch], across[ch]);
      }
    }
  }
}

AnalyticMaterialOptions Veined() {
  AnalyticMaterialOptions o;
  o.medium = "marble";
  o.dipole_weight = 0.5;
  o.dipole_weight_variation = 0.3;
  o.sigma_a_variation = 0.4;
  o.sigma_s_variation = 0.2;
  o.wavelength_mm = 1.5;
  o.anisotropy = {2.0, 0.3, 30.0, 15.0};
  o.veins.medium = "ketchup";
  o.veins.strength = 0.9;
  o.texture = {0.2, 0.1, 0.1};
  return o;
}

TEST(AnalyticMaterial, FieldsStayInTheirRangesAndDependOnTheSeed) {
  const AnalyticMaterialOptions o = Veined();
  ASSERT_TRUE(o.Check(nullptr));
  const MeasuredMedium& marble = *FindMeasuredMedium("marble");
  const MeasuredMedium& ketchup = *FindMeasuredMedium("ketchup");
  for (uint64_t seed : {1u, 2u, 99u}) {
    const AnalyticMaterial m(o, 20, 14, 0.1, 3.0, seed);
    const AnalyticMaterial other(o, 20, 14, 0.1, 3.0, seed + 1);
    double w_min = 1, w_max = 0, vein_max = 0;
    int differs = 0;
    for (int i = 0; i < 400; ++i) {
      const double x = -3.0 + 26.0 * ((i * 37) % 400) / 400.0, y = -3.0 + 20.0 * i / 400.0;
      const AnalyticLocal l = m.LocalAt(x, y);
      SCOPED_TRACE(testing::Message() << "seed " << seed << " at " << x << ", " << y << ": " << l);
      EXPECT_GE(l.dipole_weight, 0.2 - 1e-6);
      EXPECT_LE(l.dipole_weight, 0.8 + 1e-6);
      EXPECT_GE(l.elongation, 2.0 * std::exp(-0.3) - 1e-5);
      EXPECT_LE(l.elongation, 2.0 * std::exp(0.3) + 1e-5);
      EXPECT_NEAR(
          l.angle_rad, 30.0 * std::numbers::pi / 180.0, 15.0 * std::numbers::pi / 180 + 1e-6);
      w_min = std::min(w_min, l.dipole_weight);
      w_max = std::max(w_max, l.dipole_weight);
      // Red's sigma_a between marble's and ketchup's (times the absorption field).
      const double share = std::log(l.sigma_a_per_mm[0] / marble.sigma_a_per_mm[0]) /
                           std::log(ketchup.sigma_a_per_mm[0] / marble.sigma_a_per_mm[0]);
      vein_max = std::max(vein_max, share);
      for (double t : m.TextureAt(x, y)) {
        EXPECT_GE(t, std::exp(-0.3) - 1e-5);
        EXPECT_LE(t, std::exp(0.3) + 1e-5);
      }
      differs += m.LocalAt(x, y).sigma_a_per_mm[1] != other.LocalAt(x, y).sigma_a_per_mm[1];
    }
    // The fields do vary, veins do appear, and another seed gives other fields.
    EXPECT_GT(w_max - w_min, 0.1);
    EXPECT_GT(vein_max, 0.5);
    EXPECT_GT(differs, 390);
  }
}

TEST(AnalyticMaterial, PairsUseTheFieldsAtTheirMidpoint) {
  const AnalyticMaterial m(Veined(), 24, 24, 0.1, 3.0, 7);
  int unlike_xi = 0;
  for (int i = 0; i < 50; ++i) {
    // Midpoints on the 1/4 px grid of the tabulated fields, where the table is exact.
    const double xi = 2.0 + 0.5 * i, yi = 3.0 + 0.5 * i, xo = 20.0, yo = 4.0;
    double pair[3], mid[3], at_xi[3];
    m.PairProfile(xi, yi, xo, yo, 1e-4, pair);
    AnalyticProfile(m.LocalAt(0.5 * (xi + xo), 0.5 * (yi + yo)),
                    1.3,
                    (xo - xi) * 0.1,
                    (yo - yi) * 0.1,
                    1e-4,
                    mid);
    AnalyticProfile(m.LocalAt(xi, yi), 1.3, (xo - xi) * 0.1, (yo - yi) * 0.1, 1e-4, at_xi);
    for (int ch = 0; ch < 3; ++ch) {
      EXPECT_NEAR(pair[ch] / mid[ch], 1.0, 1e-4) << i << " channel " << ch;
      unlike_xi += std::abs(pair[ch] / at_xi[ch] - 1.0) > 0.05;
    }
  }
  // The fitted model's per-xi parameters would not give the truth.
  EXPECT_GT(unlike_xi, 30);
}

TEST(AnalyticMaterial, CheckRefusesOutOfRangeOptions) {
  std::string why;
  AnalyticMaterialOptions o;
  EXPECT_TRUE(o.Check(&why)) << why;
  o.medium = "cheese";
  EXPECT_FALSE(o.Check(&why));
  EXPECT_NE(why.find("'cheese'"), std::string::npos) << why;
  o = AnalyticMaterialOptions();
  o.anisotropy.elongation = 0.8;
  EXPECT_FALSE(o.Check(&why));
  o = AnalyticMaterialOptions();
  o.dipole_weight = 0.9;
  o.dipole_weight_variation = 0.2;
  EXPECT_FALSE(o.Check(&why));
  o = AnalyticMaterialOptions();
  o.veins.medium = "marble";
  o.veins.width_mm = 0.0;
  EXPECT_FALSE(o.Check(&why));
}

}  // namespace
}  // namespace lucent
