#include "model/dipole.h"

#include <ceres/jet.h>
#include <gtest/gtest.h>

#include <functional>
#include <random>
#include <sstream>
#include <vector>

namespace lucent {
namespace {

constexpr double kPi = 3.14159265358979323846;

// 2 pi int_0^inf rd(r) r dr by composite Simpson in u = log r, where the integrand
// 2 pi rd(e^u) e^(2u) is smooth and the peak near r ~ z_r gets as many nodes as the tail.
// Below r_lo the integrand is ~ rd(0) r^2 and above r_hi it is below e^-60 of its peak.
double TotalReflectanceNumerically(const std::function<double(double)>& rd,
                                   double r_lo,
                                   double r_hi,
                                   int intervals = 20000) {
  const double u_lo = std::log(r_lo), u_hi = std::log(r_hi);
  const double h = (u_hi - u_lo) / intervals;
  double sum = 0.0;
  for (int i = 0; i <= intervals; ++i) {
    const double r = std::exp(u_lo + i * h);
    const double w = (i == 0 || i == intervals) ? 1.0 : (i % 2 ? 4.0 : 2.0);
    sum += w * rd(r) * r * r;
  }
  return 2.0 * kPi * sum * h / 3.0;
}

// Upper integration limit: 60 decay lengths, and far enough that the 1/r^2 tail of a
// non-absorbing medium is negligible too.
double UpperLimit(const Medium& m) {
  const double sigma_t_prime = m.sigma_a_per_mm + m.sigma_s_prime_per_mm();
  const double sigma_tr = std::sqrt(3.0 * m.sigma_a_per_mm * sigma_t_prime);
  return std::max(60.0 / sigma_tr, 1e3 / sigma_t_prime);
}

double LowerLimit(const Medium& m) { return 1e-7 / (m.sigma_a_per_mm + m.sigma_s_prime_per_mm()); }

double AlphaPrime(const Medium& m) {
  return m.sigma_s_prime_per_mm() / (m.sigma_a_per_mm + m.sigma_s_prime_per_mm());
}

// Every channel of every measured medium (model/dipole.h) at several indices of refraction.
// Every channel of every table medium that absorbs (spectralon does not: its profile has no
// finite range to integrate, and ConserveEnergyWithoutAbsorption covers sigma_a = 0).
std::vector<Medium> TableMedia(std::initializer_list<double> etas) {
  std::vector<Medium> media;
  for (const MeasuredMedium& m : MeasuredMedia())
    for (int c = 0; c < 3; ++c)
      for (double eta : etas)
        if (m.sigma_a_per_mm[c] > 0.0) media.push_back(m.Channel(c, eta));
  return media;
}

// Random media over the range of the table and beyond: sigma_s' in [0.02, 20], sigma_a in
// [1e-4, 5] per mm (log-uniform), eta in [1, 2].
Medium RandomMedium(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  return Medium{0.02 * std::pow(1000.0, u(rng)), 1e-4 * std::pow(5e4, u(rng)), 0.0, 1.0 + u(rng)};
}

TEST(Medium, CheckAcceptsTheTableAndRejectsNonsense) {
  std::string why;
  for (const Medium& m : TableMedia({1.0, 1.3, 2.5})) EXPECT_TRUE(m.Check(&why)) << m << why;
  EXPECT_FALSE((Medium{-1.0, 0.1}.Check(&why)));
  EXPECT_NE(why.find("sigma_s"), std::string::npos) << why;
  EXPECT_FALSE((Medium{1.0, -0.1}.Check(&why)));
  EXPECT_FALSE((Medium{1.0, NAN}.Check(&why)));
  EXPECT_FALSE((Medium{INFINITY, 0.1}.Check(&why)));
  EXPECT_FALSE((Medium{1.0, 0.1, 1.0}.Check(&why)));
  EXPECT_FALSE((Medium{0.0, 0.0}.Check(&why)));
  EXPECT_FALSE((Medium{1.0, 0.1, 0.0, 0.9}.Check(&why)));
  EXPECT_FALSE((Medium{1.0, 0.1, 0.0, 3.0}.Check(&why)));
  EXPECT_TRUE((Medium{1.0, 0.0}.Check(&why))) << why;  // no absorption is still a dipole
  EXPECT_FALSE(Medium{}.Check(nullptr));
}

TEST(Medium, PrintsItselfAndReducesScattering) {
  const Medium m{2.0, 0.01, 0.5, 1.4};
  std::ostringstream os;
  os << m;
  EXPECT_EQ(os.str(), "Medium{sigma_s=2/mm, sigma_a=0.01/mm, g=0.5, eta=1.4}");
  EXPECT_DOUBLE_EQ(m.sigma_s_prime_per_mm(), 1.0);
  // Only sigma_s' enters: (sigma_s = 2, g = 0.5) and (sigma_s = 1, g = 0) are the same dipole.
  EXPECT_DOUBLE_EQ(JensenDipoleRd(m, 0.7), JensenDipoleRd(Medium{1.0, 0.01, 0.0, 1.4}, 0.7));
  EXPECT_DOUBLE_EQ(BetterDipoleRd(m, 0.7), BetterDipoleRd(Medium{1.0, 0.01, 0.0, 1.4}, 0.7));
}

TEST(MeasuredMedia, HoldJensensTable) {
  ASSERT_EQ(MeasuredMedia().size(), 12u);
  for (const MeasuredMedium& m : MeasuredMedia()) {
    SCOPED_TRACE(m.name);
    EXPECT_EQ(FindMeasuredMedium(m.name), &m);
    for (int ch = 0; ch < 3; ++ch) {
      std::string why;
      EXPECT_TRUE(m.Channel(ch).Check(&why)) << why;
    }
  }
  // Spot values of the table, and the diffusion lengths 1 / sigma_tr, sigma_tr = sqrt(3 sigma_a
  // (sigma_a + sigma_s')), that say how far light reaches (computed by hand).
  EXPECT_EQ(FindMeasuredMedium("chicken1")->sigma_a_per_mm[2], 0.19);
  EXPECT_EQ(FindMeasuredMedium("potato")->sigma_s_prime_per_mm[0], 0.68);
  EXPECT_EQ(FindMeasuredMedium("skin2")->sigma_a_per_mm[1], 0.070);
  EXPECT_EQ(FindMeasuredMedium("cream")->sigma_s_prime_per_mm[0], 7.38);
  EXPECT_EQ(FindMeasuredMedium("skim milk")->sigma_a_per_mm[2], 0.0142);
  EXPECT_EQ(FindMeasuredMedium("spectralon")->sigma_a_per_mm[0], 0.0);
  auto diffusion_length = [](const char* name, int ch) {
    const Medium m = FindMeasuredMedium(name)->Channel(ch);
    return 1.0 / std::sqrt(3.0 * m.sigma_a_per_mm * (m.sigma_a_per_mm + m.sigma_s_per_mm));
  };
  EXPECT_NEAR(diffusion_length("marble", 0), 8.509, 0.001);
  EXPECT_NEAR(diffusion_length("skin1", 0), 3.673, 0.001);
  EXPECT_NEAR(diffusion_length("ketchup", 2), 0.3941, 0.0001);
  EXPECT_NEAR(diffusion_length("chicken1", 0), 11.605, 0.001);
  const MeasuredMedium* skin = FindMeasuredMedium("skin1");
  ASSERT_NE(skin, nullptr);
  const Medium blue = skin->Channel(2);
  EXPECT_EQ(blue.sigma_s_per_mm, 1.01);
  EXPECT_EQ(blue.sigma_a_per_mm, 0.48);
  EXPECT_EQ(blue.g, 0.0);
  EXPECT_EQ(blue.eta, 1.3);
  EXPECT_EQ(FindMeasuredMedium("ketchup")->sigma_a_per_mm[1], 0.97);
  EXPECT_EQ(FindMeasuredMedium("whole milk")->sigma_s_prime_per_mm[0], 2.55);
  EXPECT_EQ(FindMeasuredMedium("jade"), nullptr);
}

// Reference values from a separate Python transcription of (J1), (J2), (B1)-(B8) (double
// precision, not sharing any code with dipole.h).
TEST(JensenDipole, WorkedExample) {
  const Medium marble_g = FindMeasuredMedium("marble")->Channel(1);
  EXPECT_NEAR(JensenDipoleRd(marble_g, 0.0), 0.5722214461827169, 1e-13);
  EXPECT_NEAR(JensenDipoleRd(marble_g, 1.0), 0.040991626612630803, 1e-14);
  EXPECT_NEAR(JensenDipoleRd(marble_g, 5.0), 0.0008782473569106467, 1e-16);
  EXPECT_NEAR(JensenDipoleTotalReflectance(AlphaPrime(marble_g), JensenBoundaryA(1.3)),
              0.8338041016474792,
              1e-13);

  // By hand at r = 0, where d_r = z_r and d_v = z_v:
  //   sigma_t' = 2.6241, alpha' = 2.62 / 2.6241 = 0.9984376,
  //   sigma_tr = sqrt(3 * 0.0041 * 2.6241) = 0.1796564,
  //   F_dr = -0.8520710 + 0.5461538 + 0.668 + 0.08268 = 0.4447628, A = 2.6020644,
  //   z_r = 0.3810830, z_v = z_r (1 + 4 A / 3) = 1.7032198,
  //   Rd(0) = alpha' / (4 pi) [(sigma_tr z_r + 1) e^(-sigma_tr z_r) / z_r^2
  //                            + (sigma_tr z_v + 1) e^(-sigma_tr z_v) / z_v^2]
  //         = 0.07945314 * (6.8704806 + 0.3315188) = 0.5722214.
  EXPECT_NEAR(JensenFdr(1.3), 0.4447628, 1e-7);
  EXPECT_NEAR(JensenBoundaryA(1.3), 2.6020644, 1e-7);
  EXPECT_NEAR(JensenDipoleRd(marble_g, 0.0), 0.07945314 * (6.8704806 + 0.3315188), 1e-7);
}

TEST(BetterDipole, WorkedExample) {
  const Medium marble_g = FindMeasuredMedium("marble")->Channel(1);
  EXPECT_NEAR(BetterDipoleRd(marble_g, 0.0), 0.3733058150273582, 1e-13);
  EXPECT_NEAR(BetterDipoleRd(marble_g, 1.0), 0.04851889951719548, 1e-14);
  EXPECT_NEAR(BetterDipoleRd(marble_g, 5.0), 0.0008672945079434374, 1e-16);
  EXPECT_NEAR(BetterDipoleTotalReflectance(AlphaPrime(marble_g), 1.3), 0.8406380525886942, 1e-13);
  // The intermediate quantities of (B1)-(B4), (B7) for eta = 1.3.
  EXPECT_NEAR(FresnelMoment1(1.3), 0.2226603298, 1e-9);
  EXPECT_NEAR(FresnelMoment2(1.3), 0.0991941305, 1e-9);
  EXPECT_NEAR(BetterDipoleBoundaryA(1.3), 2.3393378788, 1e-9);
}

// Exact dielectric Fresnel reflectance for light inside a medium of relative index eta hitting
// its boundary at cos(theta) = mu (total internal reflection beyond the critical angle).
double FresnelLeaving(double mu, double eta) {
  const double rel = 1.0 / eta;  // n_outside / n_inside
  const double sin2_t = (1.0 - mu * mu) / (rel * rel);
  if (sin2_t >= 1.0) return 1.0;
  const double cos_t = std::sqrt(1.0 - sin2_t);
  const double r_par = (rel * mu - cos_t) / (rel * mu + cos_t);
  const double r_perp = (mu - rel * cos_t) / (mu + rel * cos_t);
  return 0.5 * (r_par * r_par + r_perp * r_perp);
}

// The polynomial moments against the moments of the exact Fresnel formula, which pins down the
// convention: C_i are moments of light leaving the medium, and 2 C_1 is Jensen's F_dr.
TEST(BetterDipole, FresnelMomentsMatchExactFresnel) {
  for (double eta = 1.0; eta <= 2.5 + 1e-9; eta += 0.1) {
    const int n = 100000;
    double m1 = 0.0, m2 = 0.0;
    for (int i = 0; i < n; ++i) {
      const double mu = (i + 0.5) / n;
      const double f = FresnelLeaving(mu, eta);
      m1 += f * mu / n;
      m2 += f * mu * mu / n;
    }
    EXPECT_NEAR(FresnelMoment1(eta), m1, /*max_abs_error=*/3e-3) << "eta=" << eta;
    EXPECT_NEAR(FresnelMoment2(eta), m2, /*max_abs_error=*/3e-3) << "eta=" << eta;
    // Jensen's F_dr fit drifts beyond eta = 2 (by 0.005 at 2.5).
    if (eta <= 2.0 + 1e-9) {
      EXPECT_NEAR(JensenFdr(eta), 2.0 * m1, /*max_abs_error=*/3e-3) << "eta=" << eta;
    }
  }
}

// The required check: 2 pi int Rd r dr of (J1) equals the closed form (J2), relative error
// below 1e-4, for every channel of every table medium and four indices of refraction. Relative,
// because ketchup's green R_d is only 0.0063. (The quadrature itself agrees to about 2e-14.)
TEST(JensenDipole, IntegralMatchesClosedForm) {
  for (const Medium& m : TableMedia({1.0, 1.3, 1.5, 2.0})) {
    const double numeric = TotalReflectanceNumerically(
        [&](double r) { return JensenDipoleRd(m, r); }, LowerLimit(m), UpperLimit(m));
    const double closed = JensenDipoleTotalReflectance(AlphaPrime(m), JensenBoundaryA(m.eta));
    EXPECT_NEAR(numeric / closed, 1.0, /*max_rel_error=*/1e-4) << m;
  }
}

// The same for the better dipole: (B7) integrated numerically against (B8).
TEST(BetterDipole, IntegralMatchesClosedForm) {
  for (const Medium& m : TableMedia({1.0, 1.3, 1.5, 2.0})) {
    const double numeric = TotalReflectanceNumerically(
        [&](double r) { return BetterDipoleRd(m, r); }, LowerLimit(m), UpperLimit(m));
    const double closed = BetterDipoleTotalReflectance(AlphaPrime(m), m.eta);
    EXPECT_NEAR(numeric / closed, 1.0, /*max_rel_error=*/1e-4) << m;
  }
}

// Photon beam diffusion: converged in its depth quadrature, positive and finite from the spot
// to far out, and far from the spot of a nearly non-absorbing medium a point source at about
// one mean free path, as the better dipole (synth/transport_test checks it against the walk).
TEST(PhotonBeamDiffusion, ConvergesAndMeetsTheDipoleFarOut) {
  for (const MeasuredMedium& mm : MeasuredMedia()) {
    for (int ch = 0; ch < 3; ++ch) {
      const Medium m = mm.Channel(ch);
      if (!(m.sigma_a_per_mm > 0.0)) continue;
      SCOPED_TRACE(testing::Message() << mm.name << " channel " << ch);
      const double mfp = 1.0 / (m.sigma_s_per_mm + m.sigma_a_per_mm);
      for (double r : {0.01, 0.3, 1.0, 4.0, 10.0}) {
        const double rd = PhotonBeamDiffusionRd(m, r * mfp);
        EXPECT_TRUE(std::isfinite(rd) && rd > 0.0) << r << " mfp: " << rd;
        // 100 depths against 4,000: 0.93 % at 0.01 mfp (the integrand peaks at the shallowest
        // depths there), within 0.2 % from 0.3 mfp on, where the walk is compared.
        const double max_rel_error = r < 0.1 ? 0.015 : 2e-3;
        EXPECT_NEAR(PhotonBeamDiffusionRd(m, r * mfp, 4000) / rd, 1.0, max_rel_error)
            << r << " mfp";
      }
    }
  }
  const Medium white{0.999, 0.001, 0.0, 1.3};  // lengths in mean free paths
  for (double r : {15.0, 30.0}) {
    const double ratio = PhotonBeamDiffusionRd(white, r) / BetterDipoleRd(white, r);
    EXPECT_NEAR(ratio, 1.0, 0.03) << r << " mfp";
  }
}

// Without absorption every photon leaves again: both totals tend to 1. For the better dipole
// this holds only because 2 A_b C_phi + C_E = 1, so it checks C_phi, C_E, the 1/D of the
// fluence and z_v = z_r + 4 A_b D together, independently of the polynomial fits.
TEST(Dipoles, ConserveEnergyWithoutAbsorption) {
  for (double eta : {1.0, 1.3, 1.6, 2.0, 2.5}) {
    EXPECT_DOUBLE_EQ(JensenDipoleTotalReflectance(1.0, JensenBoundaryA(eta)), 1.0);
    EXPECT_DOUBLE_EQ(BetterDipoleTotalReflectance(1.0, eta), 1.0);
    // Nearly no absorption, integrated numerically: R_d = 1 - O(sqrt(sigma_a / sigma_s')).
    const Medium m{1.0, 1e-10, 0.0, eta};
    const double lo = LowerLimit(m), hi = UpperLimit(m);
    EXPECT_NEAR(
        TotalReflectanceNumerically([&](double r) { return JensenDipoleRd(m, r); }, lo, hi, 40000),
        1.0,
        /*max_abs_error=*/1e-3)
        << m;
    EXPECT_NEAR(
        TotalReflectanceNumerically([&](double r) { return BetterDipoleRd(m, r); }, lo, hi, 40000),
        1.0,
        /*max_abs_error=*/1e-3)
        << m;
  }
}

// Where the two dipoles should agree: at eta = 1 both boundary factors are ~1 (A = 1.0032,
// A_b = 0.9977 from the fits), with sigma_a << sigma_s' Grosjean's D -> 1/(3 sigma_t') and both
// sigma_tr coincide, and for r >> z_v the better dipole's fluence term equals 2 A_b times its
// flux term, so (B7) reduces to the flux alone, which is (J1). Near the source they differ
// (by 14% at r = 0), which the worked examples pin down.
TEST(Dipoles, AgreeFarFromTheSourceForAnIndexMatchedWeakAbsorber) {
  for (double sigma_s_prime : {0.5, 1.0, 3.0}) {
    const Medium m{sigma_s_prime, 1e-4 * sigma_s_prime, 0.0, 1.0};
    for (double r_mfp = 10.0; r_mfp <= 300.0; r_mfp *= 1.5) {
      const double r = r_mfp / sigma_s_prime;
      EXPECT_NEAR(BetterDipoleRd(m, r) / JensenDipoleRd(m, r), 1.0, /*max_rel_error=*/1e-2)
          << m << " r=" << r;
    }
    EXPECT_NEAR(BetterDipoleTotalReflectance(AlphaPrime(m), 1.0),
                JensenDipoleTotalReflectance(AlphaPrime(m), JensenBoundaryA(1.0)),
                /*max_abs_error=*/1e-3);
  }
}

// Positivity, monotone fall-off in r and finite logs, over random media.
TEST(Dipoles, PositiveAndDecreasingOverRandomMedia) {
  for (int seed = 0; seed < 200; ++seed) {
    std::mt19937 rng(seed);
    const Medium m = RandomMedium(rng);
    const double sp = m.sigma_s_prime_per_mm(), sa = m.sigma_a_per_mm;
    double last_j = INFINITY, last_b = INFINITY;
    for (double r = 0.0; r < 100.0; r = r == 0.0 ? 1e-4 : r * 1.1) {
      const double j = JensenDipoleRd(m, r), b = BetterDipoleRd(m, r);
      const double log_j = JensenDipoleLogRd(sp, sa, m.eta, r);
      const double log_b = BetterDipoleLogRd(sp, sa, m.eta, r);
      ASSERT_TRUE(std::isfinite(log_j) && std::isfinite(log_b)) << m << " r=" << r;
      // The logs keep falling where Rd itself has underflowed to 0.
      ASSERT_GE(j, 0.0);
      ASSERT_GE(b, 0.0);
      if (j > 1e-300) {
        ASSERT_GT(j, 0.0);
        ASSERT_NEAR(log_j, std::log(j), 1e-12 * std::max(1.0, std::abs(log_j)));
        ASSERT_LT(j, last_j) << m << " r=" << r;
      }
      if (b > 1e-300) {
        ASSERT_NEAR(log_b, std::log(b), 1e-12 * std::max(1.0, std::abs(log_b)));
        ASSERT_LT(b, last_b) << m << " r=" << r;
      }
      last_j = j;
      last_b = b;
    }
  }
}

// Rd has units 1/length^2 and depends on lengths only through sigma * length, so scaling every
// coefficient by k and every distance by 1/k scales Rd by k^2.
TEST(Dipoles, ScaleAsOneOverLengthSquared) {
  for (int seed = 0; seed < 100; ++seed) {
    std::mt19937 rng(1000 + seed);
    const Medium m = RandomMedium(rng);
    const double sp = m.sigma_s_prime_per_mm(), sa = m.sigma_a_per_mm;
    for (double k : {0.1, 3.0, 25.0}) {
      for (double r : {0.0, 0.01, 0.3, 2.0}) {
        const double r_s = r / k;
        EXPECT_NEAR(
            JensenDipoleRd(k * sp, k * sa, m.eta, r_s) / (k * k * JensenDipoleRd(sp, sa, m.eta, r)),
            1.0,
            1e-10)
            << m << " k=" << k << " r=" << r;
        EXPECT_NEAR(
            BetterDipoleRd(k * sp, k * sa, m.eta, r_s) / (k * k * BetterDipoleRd(sp, sa, m.eta, r)),
            1.0,
            1e-10)
            << m << " k=" << k << " r=" << r;
      }
    }
  }
}

// The closed forms are reflectances: in [0, 1] and increasing with the albedo.
TEST(Dipoles, TotalReflectanceIsBoundedAndIncreasingInAlbedo) {
  for (double eta : {1.0, 1.3, 2.0, 2.5}) {
    double last_j = 0.0, last_b = 0.0;
    for (double alpha_prime = 0.0; alpha_prime <= 1.0; alpha_prime += 1.0 / 64) {
      const double j = JensenDipoleTotalReflectance(alpha_prime, JensenBoundaryA(eta));
      const double b = BetterDipoleTotalReflectance(alpha_prime, eta);
      EXPECT_GE(j, last_j);
      EXPECT_GE(b, last_b);
      EXPECT_LE(j, 1.0 + 1e-15);
      EXPECT_LE(b, 1.0 + 1e-15);
      last_j = j;
      last_b = b;
    }
    // A larger index traps more light inside: less comes out.
    EXPECT_LT(BetterDipoleTotalReflectance(0.9, eta + 0.1), BetterDipoleTotalReflectance(0.9, eta));
    EXPECT_LT(JensenDipoleTotalReflectance(0.9, JensenBoundaryA(eta + 0.1)),
              JensenDipoleTotalReflectance(0.9, JensenBoundaryA(eta)));
  }
}

// Ceres Jets pass through the templates and carry the right derivatives.
TEST(Dipoles, JetsCarryDerivatives) {
  using Jet = ceres::Jet<double, 3>;
  const double sp = 0.88, sa = 0.17, eta = 1.3, r = 0.6;
  const Jet jsp(sp, 0), jsa(sa, 1), jr(r, 2);
  const double h = 1e-6;
  const std::function<double(double, double, double)> fns[] = {
      [&](double a, double b, double c) { return JensenDipoleLogRd(a, b, eta, c); },
      [&](double a, double b, double c) { return BetterDipoleLogRd(a, b, eta, c); },
      [&](double a, double b, double c) { return JensenDipoleRd(a, b, eta, c); },
      [&](double a, double b, double c) { return BetterDipoleRd(a, b, eta, c); },
  };
  const Jet jets[] = {JensenDipoleLogRd(jsp, jsa, eta, jr),
                      BetterDipoleLogRd(jsp, jsa, eta, jr),
                      JensenDipoleRd(jsp, jsa, eta, jr),
                      BetterDipoleRd(jsp, jsa, eta, jr)};
  for (int f = 0; f < 4; ++f) {
    EXPECT_DOUBLE_EQ(jets[f].a, fns[f](sp, sa, r));
    const double d_sp = (fns[f](sp + h, sa, r) - fns[f](sp - h, sa, r)) / (2 * h);
    const double d_sa = (fns[f](sp, sa + h, r) - fns[f](sp, sa - h, r)) / (2 * h);
    const double d_r = (fns[f](sp, sa, r + h) - fns[f](sp, sa, r - h)) / (2 * h);
    EXPECT_NEAR(jets[f].v[0], d_sp, 1e-6 * std::max(1.0, std::abs(d_sp))) << f;
    EXPECT_NEAR(jets[f].v[1], d_sa, 1e-6 * std::max(1.0, std::abs(d_sa))) << f;
    EXPECT_NEAR(jets[f].v[2], d_r, 1e-6 * std::max(1.0, std::abs(d_r))) << f;
  }
}

}  // namespace
}  // namespace lucent
