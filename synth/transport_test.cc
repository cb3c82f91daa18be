#include "synth/transport.h"

#include "model/dipole.h"

#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <numeric>
#include <vector>

namespace lucent {
namespace {

constexpr double kPi = 3.14159265358979323846;

// A single-channel homogeneous medium of sigma_t = 1/mm (so lengths are in mean free paths).
VolumeOptions UnitMedium(double albedo, double eta, double thickness_mm = 0.0) {
  VolumeOptions o;
  o.generator = VolumeGenerator::kHomogeneous;
  o.medium.name.clear();
  o.medium.sigma_s_per_mm = {albedo};
  o.medium.sigma_a_per_mm = {1.0 - albedo};
  o.eta = eta;
  o.thickness_mm = thickness_mm;
  return o;
}

// Unbiased settings: no field-of-view cut-off, no bounce limit in practice. The validation tests
// below check the walk through the exit estimator (the exitance); next_event is checked against
// it further down.
TransportOptions Exact(uint64_t paths,
                       int threads = 2,
                       TransportEstimator estimator = TransportEstimator::kExit) {
  TransportOptions t;
  t.estimator = estimator;
  t.paths = paths;
  t.fov_cutoff_weight = 0.0;
  t.max_bounces = 1000000;
  t.threads = threads;
  return t;
}

LaserOptions Pencil() {
  LaserOptions l;
  l.sigma_mm = 0.0;
  return l;
}

// Mean and standard error of the mean of independent estimates.
struct Estimate {
  double mean = 0.0;
  double std_error = 0.0;
};

Estimate MeanOf(const std::vector<double>& v) {
  Estimate e;
  const double n = static_cast<double>(v.size());
  e.mean = std::accumulate(v.begin(), v.end(), 0.0) / n;
  double var = 0.0;
  for (double x : v) var += (x - e.mean) * (x - e.mean);
  e.std_error = std::sqrt(var / (n - 1.0) / n);
  return e;
}

std::ostream& operator<<(std::ostream& os, const Estimate& e) {
  return os << e.mean << " +- " << e.std_error;
}

TEST(Fresnel, MatchesNormalIncidenceAndTotalInternalReflection) {
  // ((eta - 1) / (eta + 1))^2 at normal incidence.
  EXPECT_NEAR(FresnelDielectric(1.0, 1.5), 0.04, 1e-12);
  EXPECT_NEAR(FresnelDielectric(1.0, 1.0 / 1.5), 0.04, 1e-12);
  EXPECT_DOUBLE_EQ(FresnelDielectric(0.5, 1.0), 0.0);
  // Critical angle from inside glass: sin = 1 / 1.5, cos = 0.745.
  EXPECT_EQ(FresnelDielectric(0.70, 1.0 / 1.5), 1.0);
  EXPECT_LT(FresnelDielectric(0.76, 1.0 / 1.5), 1.0);
  EXPECT_NEAR(FresnelDielectric(1e-9, 1.5), 1.0, 1e-6);
}

// Exact transport theory: a semi-infinite, index-matched, isotropically scattering half-space of
// albedo 0.99 lit at normal incidence reflects R = 1 - H(1) sqrt(1 - albedo) (Chandrasekhar's
// H-function; H(1) = 2.472793 from its non-linear integral equation by midpoint quadrature,
// where 200, 400 and 800 nodes agree to 1e-6, so R = 0.752721 and 1e-4 is a generous bound).
TEST(Transport, TotalReflectanceMatchesTheHFunction) {
  const Volume volume = Volume::Build(UnitMedium(0.99, 1.0));
  std::vector<double> r;
  for (uint64_t seed = 1; seed <= 6; ++seed) {
    TransportStats stats;
    RenderSpot(volume, Pencil(), Exact(25000), {8, 8, 16, 16, 1.0}, seed, &stats);
    r.push_back(stats.reflected);
  }
  const Estimate e = MeanOf(r);
  // The MC standard error is measured from the six runs (~0.0013); 4 of them bound it.
  EXPECT_NEAR(e.mean, 0.75272, 4.0 * e.std_error + /*reference error=*/1e-4) << e;
  EXPECT_LT(e.std_error, 0.005) << e;
}

// The closed forms of Jensen 2001 (J2, model/dipole.h) and of the better dipole (B8) against the walk
// in the diffusion regime (albedo >= 0.99, eta = 1.3). Both are diffusion approximations: at
// albedo 0.99 they come out 1.3 % (better) and 1.9 % (Jensen) below this walk (1.6 M paths;
// the H-function test above shows the walk is exact to 0.1 %), so the tolerance is the
// diffusion error, 3 %, plus 4 measured MC standard errors.
TEST(Transport, TotalDiffuseReflectanceMatchesTheDipoles) {
  const double eta = 1.3;
  for (double albedo : {0.99, 0.995}) {
    const Volume volume = Volume::Build(UnitMedium(albedo, eta));
    std::vector<double> r;
    for (uint64_t seed = 1; seed <= 4; ++seed) {
      TransportStats stats;
      RenderSpot(volume, Pencil(), Exact(20000), {8, 8, 16, 16, 1.0}, seed, &stats);
      // Per unit power that entered (the dipoles start inside the medium).
      r.push_back(stats.reflected / (1.0 - FresnelDielectric(1.0, eta)));
    }
    const Estimate e = MeanOf(r);
    const double tolerance = /*max_rel_error=*/0.03 * e.mean + 4.0 * e.std_error;
    EXPECT_NEAR(e.mean, JensenDipoleTotalReflectance(albedo, JensenBoundaryA(eta)), tolerance)
        << "albedo " << albedo << ": " << e;
    EXPECT_NEAR(e.mean, BetterDipoleTotalReflectance(albedo, eta), tolerance)
        << "albedo " << albedo << ": " << e;
  }
}

// The radial profile against the better dipole for r >= 2 mean free paths. The dipole is a
// diffusion approximation with one point source at depth 1 mfp; this walk comes out below it by
// 17 % at 2 mfp, 13 % at 4 mfp and 6-9 % at 6-7.5 mfp (ring means of 1.6 M paths, albedo 0.99,
// eta 1.3), the known near-field error of the classical dipole that photon beam diffusion
// corrects (the H-function test above pins the walk itself to 0.1 %). The tolerance is that
// diffusion error (25 % below 4 mfp, 15 % from 4 to 8 mfp) plus 4 MC standard errors measured
// per ring over 4 seeds.
TEST(Transport, RadialProfileFollowsTheBetterDipoleBeyondTwoMeanFreePaths) {
  const double eta = 1.3, albedo = 0.99, pitch = 0.25;
  const int size = 64;
  const Volume volume = Volume::Build(UnitMedium(albedo, eta));
  const Medium medium{albedo, 1.0 - albedo, 0.0, eta};
  const double entered = 1.0 - FresnelDielectric(1.0, eta);
  const int rings = 12;  // 0.5 mm rings from 2 to 8 mm
  std::vector<std::vector<double>> mc(rings);
  std::vector<double> dipole(rings, 0.0);
  std::vector<int> count(rings, 0);
  for (uint64_t seed = 1; seed <= 4; ++seed) {
    const Frame f =
        RenderSpot(volume, Pencil(), Exact(40000), {32, 32, size, size, pitch}, seed, nullptr);
    std::vector<double> sum(rings, 0.0);
    for (int y = 0; y < size; ++y) {
      for (int x = 0; x < size; ++x) {
        const double dx = (x + 0.5) * pitch - 8.0, dy = (y + 0.5) * pitch - 8.0;
        const int ring = static_cast<int>((std::hypot(dx, dy) - 2.0) / 0.5);
        if (ring < 0 || ring >= rings) continue;
        sum[ring] += kPi * f.at(x, y) / entered;
        if (seed == 1) {
          // The dipole averaged over the pixel (4 x 4 points).
          double d = 0.0;
          for (int a = 0; a < 4; ++a)
            for (int b = 0; b < 4; ++b)
              d += BetterDipoleRd(
                  medium, std::hypot(dx + (a - 1.5) * pitch / 4, dy + (b - 1.5) * pitch / 4));
          dipole[ring] += d / 16.0;
          ++count[ring];
        }
      }
    }
    for (int i = 0; i < rings; ++i) mc[i].push_back(sum[i]);
  }
  for (int i = 0; i < rings; ++i) {
    const Estimate e = MeanOf(mc[i]);
    const double r_mm = 2.0 + 0.5 * i;
    const double model_error = r_mm < 4.0 ? 0.25 : 0.15;
    EXPECT_NEAR(e.mean / dipole[i], 1.0, model_error + 4.0 * e.std_error / dipole[i])
        << "ring at " << r_mm << " mm: MC " << e.mean / count[i] << " +- " << e.std_error / count[i]
        << ", dipole " << dipole[i] / count[i];
  }
}

// A measured medium, skin1 (Jensen et al. 2001), channel by channel (reduced albedo 0.96, 0.84,
// 0.68), against photon beam diffusion (model/dipole.h) at r >= 4 mean free paths. Measured
// (8 x 60,000 paths): beyond 6 mfp the walk and PBD agree within 2.3 MC standard errors in
// every channel (walk / PBD 0.999, 0.988, 0.956); from 4 to 6 mfp PBD's diffusion error shows
// (0.966, 0.943, 0.890, standard errors 0.3-1.2 %), and the better dipole is much farther off
// (walk / dipole 0.84, 0.71, 0.54). So the test asserts: 6-8 mfp pooled per channel within 4 standard
// errors of PBD (the bound is the MC error alone); 4-6 mfp within PBD's measured error for that
// albedo (4 %, 7 %, 15 %) plus 4 standard errors; and PBD at least twice as close to the walk as
// the better dipole over 4-8 mfp. (Single scattering, which PBD's multiple-scattering part leaves
// out, would only add to PBD.)
TEST(Transport, Skin1FollowsPhotonBeamDiffusionBeyondFourMeanFreePaths) {
  const MeasuredMedium& skin1 = *FindMeasuredMedium("skin1");
  const double eta = 1.3, pitch = 0.25;  // lengths in mean free paths 1 / sigma_t'
  const int size = 64, rings = 8;        // 0.5 mfp rings from 4 to 8 mfp
  const double max_near_error[3] = {0.04, 0.07, 0.15};
  for (int ch = 0; ch < 3; ++ch) {
    SCOPED_TRACE(testing::Message() << "skin1 channel " << ch);
    const Medium m = skin1.Channel(ch, eta);
    const double albedo = m.sigma_s_per_mm / (m.sigma_s_per_mm + m.sigma_a_per_mm);
    const Volume volume = Volume::Build(UnitMedium(albedo, eta));
    const Medium unit{albedo, 1.0 - albedo, 0.0, eta};
    const double entered = 1.0 - FresnelDielectric(1.0, eta);
    // Per seed, the walk's Rd summed over the pixels of the near (4-6 mfp) and far (6-8 mfp)
    // rings; PBD and the dipole summed over the same pixels (each averaged over 4 x 4 points).
    std::vector<double> near, far;
    double pbd_near = 0.0, pbd_far = 0.0, dipole_near = 0.0, dipole_far = 0.0;
    for (uint64_t seed = 1; seed <= 8; ++seed) {
      const Frame f =
          RenderSpot(volume, Pencil(), Exact(60000), {32, 32, size, size, pitch}, seed, nullptr);
      double sum_near = 0.0, sum_far = 0.0;
      for (int y = 0; y < size; ++y)
        for (int x = 0; x < size; ++x) {
          const double dx = (x + 0.5) * pitch - 8.0, dy = (y + 0.5) * pitch - 8.0;
          const int ring = static_cast<int>((std::hypot(dx, dy) - 4.0) / 0.5);
          if (ring < 0 || ring >= rings) continue;
          const bool is_near = ring < rings / 2;
          (is_near ? sum_near : sum_far) += kPi * f.at(x, y) / entered;
          if (seed != 1) continue;
          double p = 0.0, d = 0.0;
          for (int a = 0; a < 4; ++a)
            for (int b = 0; b < 4; ++b) {
              const double r = std::hypot(dx + (a - 1.5) * pitch / 4, dy + (b - 1.5) * pitch / 4);
              p += PhotonBeamDiffusionRd(unit, r) / 16.0;
              d += BetterDipoleRd(unit, r) / 16.0;
            }
          (is_near ? pbd_near : pbd_far) += p;
          (is_near ? dipole_near : dipole_far) += d;
        }
      near.push_back(sum_near);
      far.push_back(sum_far);
    }
    const Estimate n = MeanOf(near), fa = MeanOf(far);
    std::printf("skin1 channel %d (albedo %.3f): walk / PBD %.4f at 4-6 mfp, %.4f at 6-8 mfp "
                "(rel SE %.4f, %.4f); walk / dipole %.4f, %.4f\n",
                ch, albedo, n.mean / pbd_near, fa.mean / pbd_far, n.std_error / n.mean,
                fa.std_error / fa.mean, n.mean / dipole_near, fa.mean / dipole_far);
    EXPECT_NEAR(fa.mean, pbd_far, 4.0 * fa.std_error) << "6-8 mfp: walk " << fa << ", PBD " << pbd_far;
    EXPECT_NEAR(n.mean, pbd_near, max_near_error[ch] * pbd_near + 4.0 * n.std_error)
        << "4-6 mfp: walk " << n << ", PBD " << pbd_near;
    const double walk = n.mean + fa.mean;
    EXPECT_LT(2.0 * std::abs(walk - (pbd_near + pbd_far)),
              std::abs(walk - (dipole_near + dipole_far)));
  }
}

// On a finite heterogeneous slab every path ends reflected, transmitted or absorbed: their sum
// is 1 in expectation (Russian roulette only adds noise), within 4 MC standard errors measured
// over 4 seeds.
TEST(Transport, EnergyIsConservedOnAFiniteSlab) {
  VolumeOptions o;
  o.generator = VolumeGenerator::kInclusions;
  o.medium.name.clear();
  o.medium.sigma_s_per_mm = {2.0};
  o.medium.sigma_a_per_mm = {0.1};
  o.medium.g = 0.5;
  o.second_medium.name.clear();
  o.second_medium.sigma_s_per_mm = {0.5};
  o.second_medium.sigma_a_per_mm = {0.8};
  o.second_medium.g = -0.3;
  o.inclusions.count = 30;
  o.eta = 1.4;
  o.thickness_mm = 1.5;
  o.voxel_mm = 0.1;
  o.extent_mm = {4.0, 4.0, 1.5};
  const Volume volume = Volume::Build(o);
  ASSERT_FALSE(volume.homogeneous()) << volume;
  LaserOptions laser = Pencil();
  laser.incidence_deg = 30.0;
  std::vector<double> sum, transmitted;
  for (uint64_t seed = 1; seed <= 4; ++seed) {
    TransportStats stats;
    RenderSpot(volume, laser, Exact(20000), {20, 20, 40, 40, 0.1}, seed, &stats);
    EXPECT_EQ(stats.lost, 0.0) << stats;
    sum.push_back(stats.specular + stats.reflected + stats.transmitted + stats.absorbed);
    transmitted.push_back(stats.transmitted);
  }
  const Estimate e = MeanOf(sum);
  EXPECT_NEAR(e.mean, 1.0, 4.0 * e.std_error + 1e-9) << e;
  // The slab is thin enough to transmit a sizeable share: the bottom boundary is exercised.
  EXPECT_GT(MeanOf(transmitted).mean, 0.05);
}

// Reciprocity: with a pixel-sized source of diffuse light and a pixel as detector, the light
// from pixel a into pixel b equals that from b into a, on a veined (heterogeneous, anisotropic)
// volume, within 4 MC standard errors of the difference measured over 4 seeds.
TEST(Transport, IsReciprocalOnAHeterogeneousVolume) {
  VolumeOptions o;
  o.generator = VolumeGenerator::kVeins;
  o.medium.name.clear();
  o.medium.sigma_s_per_mm = {3.0};
  o.medium.sigma_a_per_mm = {0.05};
  o.second_medium.name.clear();
  o.second_medium.sigma_s_per_mm = {0.6};
  o.second_medium.sigma_a_per_mm = {0.4};
  o.veins.period_mm = 1.5;
  o.veins.width = 0.35;
  o.eta = 1.3;
  o.voxel_mm = 0.05;
  o.extent_mm = {6.0, 6.0, 3.0};
  o.seed = 7;
  const Volume volume = Volume::Build(o);
  ASSERT_FALSE(volume.homogeneous()) << volume;
  LaserOptions laser;
  laser.diffuse = true;
  laser.square_px = 1.0;
  const double pitch = 0.5;
  const int size = 12;
  // a = pixel (4, 5), b = pixel (6, 6): 1.1 mm apart, across a vein boundary.
  const int ax = 4, ay = 5, bx = 6, by = 6;
  std::vector<double> diff, ab_values;
  for (uint64_t seed = 1; seed <= 4; ++seed) {
    const Frame from_a = RenderSpot(
        volume, laser, Exact(30000), {ax + 0.5, ay + 0.5, size, size, pitch}, seed, nullptr);
    const Frame from_b = RenderSpot(
        volume, laser, Exact(30000), {bx + 0.5, by + 0.5, size, size, pitch}, seed + 100, nullptr);
    diff.push_back(from_a.at(bx, by) - from_b.at(ax, ay));
    ab_values.push_back(from_a.at(bx, by));
  }
  const Estimate d = MeanOf(diff);
  const Estimate ab = MeanOf(ab_values);
  ASSERT_GT(ab.mean, 20.0 * ab.std_error) << ab;
  EXPECT_NEAR(d.mean, 0.0, 4.0 * d.std_error) << "a->b " << ab << ", a->b - b->a " << d;
}

// Ring sums of a frame around (cx, cy) mm: rings of width `width` mm starting at r0 mm.
std::vector<double> RingSums(
    const Frame& f, double pitch, double cx, double cy, double r0, double width, int rings) {
  std::vector<double> sum(rings, 0.0);
  for (int y = 0; y < f.height; ++y) {
    for (int x = 0; x < f.width; ++x) {
      const double r = std::hypot((x + 0.5) * pitch - cx, (y + 0.5) * pitch - cy);
      const int ring = static_cast<int>(std::floor((r - r0) / width));
      if (ring >= 0 && ring < rings) sum[ring] += f.at(x, y);
    }
  }
  return sum;
}

// The exit estimator counting only light that leaves within this cone of the normal measures the
// mean radiance over the cone; for a narrow cone that is the radiance straight up, which
// next_event measures. Exitant radiance falls off slowly with the angle (diffusion theory at eta
// 1.3: ~3 % at 30 degrees in air), so a 20-degree cone reads at most ~1 % low: kConeBias.
constexpr double kConeDeg = 20.0;
constexpr double kConeBias = 0.01;

struct RingComparison {
  std::vector<Estimate> nee, cone, full;
};

RingComparison CompareRings(const Volume& volume,
                            const LaserOptions& laser,
                            const SpotGeometry& geometry,
                            uint64_t nee_paths,
                            uint64_t cone_paths,
                            double r0,
                            double width,
                            int rings,
                            int seeds) {
  const double pitch = geometry.pixel_pitch_mm;
  const double cx = geometry.x_px * pitch, cy = geometry.y_px * pitch;
  std::vector<std::vector<double>> nee(rings), cone(rings), full(rings);
  for (int seed = 1; seed <= seeds; ++seed) {
    const Frame a = RenderSpot(volume,
                               laser,
                               Exact(nee_paths, 2, TransportEstimator::kNextEvent),
                               geometry,
                               seed,
                               nullptr);
    TransportOptions t = Exact(cone_paths);
    t.exit_cone_deg = kConeDeg;
    const Frame b = RenderSpot(volume, laser, t, geometry, 1000 + seed, nullptr);
    const Frame c = RenderSpot(volume, laser, Exact(nee_paths), geometry, seed, nullptr);
    const auto ra = RingSums(a, pitch, cx, cy, r0, width, rings);
    const auto rb = RingSums(b, pitch, cx, cy, r0, width, rings);
    const auto rc = RingSums(c, pitch, cx, cy, r0, width, rings);
    for (int i = 0; i < rings; ++i) {
      nee[i].push_back(ra[i]);
      cone[i].push_back(rb[i]);
      full[i].push_back(rc[i]);
    }
  }
  RingComparison out;
  for (int i = 0; i < rings; ++i) {
    out.nee.push_back(MeanOf(nee[i]));
    out.cone.push_back(MeanOf(cone[i]));
    out.full.push_back(MeanOf(full[i]));
  }
  return out;
}

void ExpectRingsAgree(const RingComparison& c, double r0, double width) {
  for (size_t i = 0; i < c.nee.size(); ++i) {
    const Estimate& a = c.nee[i];
    const Estimate& b = c.cone[i];
    const double sigma = std::hypot(a.std_error, b.std_error);
    std::cout << "ring at " << r0 + width * i << " mm: next_event " << a << ", exit cone " << b
              << " (difference " << (a.mean - b.mean) / sigma << " sigma), next_event / whole "
              << "exitance " << a.mean / c.full[i].mean << "\n";
    EXPECT_NEAR(a.mean, b.mean, 4.0 * sigma + kConeBias * a.mean)
        << "ring at " << r0 + width * i << " mm: next_event " << a << ", exit cone " << b
        << ", whole exitance / pi " << c.full[i] << " (next_event / that "
        << a.mean / c.full[i].mean << ")";
  }
}

// next_event against a narrow exit cone on the radial profile of a homogeneous semi-infinite
// medium (albedo 0.99, eta 1.3), ring by ring within 4 measured standard errors of the
// difference (8 seeds) plus the cone's bias.
TEST(NextEvent, AgreesWithANarrowExitConeOnAHomogeneousMedium) {
  const Volume volume = Volume::Build(UnitMedium(0.99, 1.3));
  const SpotGeometry geometry{24, 24, 48, 48, 0.25};
  const RingComparison c = CompareRings(volume, Pencil(), geometry, 5000, 20000, 0.5, 1.0, 6, 8);
  ExpectRingsAgree(c, 0.5, 1.0);
}

// The same on a veined (heterogeneous) volume, where next_event sums optical depths through the
// grid's columns.
TEST(NextEvent, AgreesWithANarrowExitConeOnAHeterogeneousVolume) {
  VolumeOptions o;
  o.generator = VolumeGenerator::kVeins;
  o.medium.name.clear();
  o.medium.sigma_s_per_mm = {3.0};
  o.medium.sigma_a_per_mm = {0.03};
  o.second_medium.name.clear();
  o.second_medium.sigma_s_per_mm = {0.8};
  o.second_medium.sigma_a_per_mm = {0.3};
  o.veins.period_mm = 1.5;
  o.veins.width = 0.35;
  o.eta = 1.3;
  o.voxel_mm = 0.05;
  o.extent_mm = {6.0, 6.0, 3.0};
  o.seed = 7;
  const Volume volume = Volume::Build(o);
  ASSERT_FALSE(volume.homogeneous()) << volume;
  const SpotGeometry geometry{15, 15, 30, 30, 0.2};
  const RingComparison c = CompareRings(volume, Pencil(), geometry, 5000, 20000, 0.2, 0.6, 4, 8);
  ExpectRingsAgree(c, 0.2, 0.6);
}

// The same paths (seeds, counts) give next_event a much lower per-pixel variance than the exit
// estimator away from the spot: compared as relative variance (variance / mean^2) per pixel over
// 8 seeds, averaged over the pixels 1-3 mm from the spot of a marble-like medium.
TEST(NextEvent, HasLowerPixelVarianceThanTheExitEstimator) {
  VolumeOptions o = UnitMedium(0.99, 1.3);
  o.medium.sigma_s_per_mm = {2.5};
  o.medium.sigma_a_per_mm = {0.01};
  const Volume volume = Volume::Build(o);
  const SpotGeometry geometry{16, 16, 32, 32, 0.2};
  const int seeds = 8;
  const size_t n = 32 * 32;
  std::vector<std::vector<double>> values[2];
  for (int e = 0; e < 2; ++e) {
    values[e].assign(n, {});
    for (int seed = 1; seed <= seeds; ++seed) {
      const Frame f = RenderSpot(
          volume,
          Pencil(),
          Exact(4000, 2, e == 0 ? TransportEstimator::kExit : TransportEstimator::kNextEvent),
          geometry,
          seed,
          nullptr);
      for (size_t i = 0; i < n; ++i) values[e][i].push_back(f.pixels[i]);
    }
  }
  double rel_var[2] = {0.0, 0.0};
  int pixels = 0;
  for (int y = 0; y < 32; ++y) {
    for (int x = 0; x < 32; ++x) {
      const double r = std::hypot((x + 0.5) * 0.2 - 3.2, (y + 0.5) * 0.2 - 3.2);
      if (r < 1.0 || r > 3.0) continue;
      ++pixels;
      for (int e = 0; e < 2; ++e) {
        const Estimate est = MeanOf(values[e][static_cast<size_t>(y) * 32 + x]);
        const double var = est.std_error * est.std_error * seeds;
        rel_var[e] += est.mean > 0.0 ? var / (est.mean * est.mean) : 1.0;
      }
    }
  }
  const double factor = rel_var[0] / rel_var[1];
  std::cout << "per-pixel relative variance at 1-3 mm over " << pixels << " pixels: exit "
            << rel_var[0] / pixels << ", next_event " << rel_var[1] / pixels << ", factor "
            << factor << "\n";
  EXPECT_GT(factor, /*min_variance_reduction=*/5.0);
}

// Splitting by distance from the spot (TransportOptions::split_distance_mm) leaves the frame's
// expectation alone: ring by ring within 4 measured standard errors of the difference (8 seeds)
// on the veined volume, and it lowers the far ring's standard error for the same paths.
TEST(NextEvent, SplittingIsUnbiasedAndHelpsTheFarPixels) {
  VolumeOptions o;
  o.generator = VolumeGenerator::kVeins;
  o.medium.name.clear();
  o.medium.sigma_s_per_mm = {2.5};
  o.medium.sigma_a_per_mm = {0.05};
  o.second_medium.name.clear();
  o.second_medium.sigma_s_per_mm = {1.0};
  o.second_medium.sigma_a_per_mm = {0.3};
  o.veins.period_mm = 1.0;
  o.eta = 1.3;
  o.voxel_mm = 0.05;
  o.extent_mm = {3.2, 3.2, 2.0};
  const Volume volume = Volume::Build(o);
  const SpotGeometry geometry{8, 8, 16, 16, 0.2};
  const int rings = 4, seeds = 8;
  std::vector<std::vector<double>> plain(rings), split(rings);
  for (int seed = 1; seed <= seeds; ++seed) {
    TransportOptions t = Exact(3000, 2, TransportEstimator::kNextEvent);
    const Frame a = RenderSpot(volume, Pencil(), t, geometry, seed, nullptr);
    t.split_distance_mm = 0.4;
    t.split_levels = 4;
    const Frame b = RenderSpot(volume, Pencil(), t, geometry, 100 + seed, nullptr);
    const auto ra = RingSums(a, 0.2, 1.6, 1.6, 0.0, 0.4, rings);
    const auto rb = RingSums(b, 0.2, 1.6, 1.6, 0.0, 0.4, rings);
    for (int i = 0; i < rings; ++i) {
      plain[i].push_back(ra[i]);
      split[i].push_back(rb[i]);
    }
  }
  for (int i = 0; i < rings; ++i) {
    const Estimate a = MeanOf(plain[i]), b = MeanOf(split[i]);
    std::cout << "ring at " << 0.4 * i << " mm: plain " << a << ", split " << b << "\n";
    EXPECT_NEAR(a.mean, b.mean, 4.0 * std::hypot(a.std_error, b.std_error)) << "ring " << i;
  }
  EXPECT_LT(MeanOf(split[rings - 1]).std_error, MeanOf(plain[rings - 1]).std_error);
}

// Determinism: the same frame, bit for bit, on 1 and on 2 threads (and another seed differs).
TEST(Transport, FramesAreIdenticalForAnyThreadCount) {
  VolumeOptions o;
  o.generator = VolumeGenerator::kVeins;
  o.voxel_mm = 0.1;
  o.extent_mm = {3.2, 3.2, 2.0};
  const Volume volume = Volume::Build(o);
  LaserOptions laser;
  laser.incidence_deg = 20.0;
  TransportOptions t;
  t.paths = 3000;
  const SpotGeometry geometry{16, 16, 32, 32, 0.1};
  t.threads = 1;
  TransportStats s1, s2;
  const Frame one = RenderSpot(volume, laser, t, geometry, 5, &s1);
  t.threads = 2;
  const Frame two = RenderSpot(volume, laser, t, geometry, 5, &s2);
  ASSERT_EQ(one.channels, (std::vector<std::string>{"R", "G", "B"}));
  EXPECT_EQ(one.pixels, two.pixels);
  EXPECT_EQ(s1.scattering_events, s2.scattering_events);
  // The default estimator, next_event, tracks transmittances through the veins.
  EXPECT_GT(s1.transmittance_steps, 0u) << s1;
  EXPECT_EQ(s1.transmittance_steps, s2.transmittance_steps);
  EXPECT_EQ(s1.walks, 3u * s1.paths) << s1;  // marble's channels differ: a walk each
  const Frame other = RenderSpot(volume, laser, t, geometry, 6, nullptr);
  EXPECT_NE(one.pixels, other.pixels);
  // And with splitting.
  t.split_distance_mm = 0.3;
  t.threads = 1;
  const Frame split_one = RenderSpot(volume, laser, t, geometry, 5, nullptr);
  t.threads = 2;
  EXPECT_EQ(split_one.pixels, RenderSpot(volume, laser, t, geometry, 5, nullptr).pixels);
}

// Channels with equal properties share one walk, so they come out identical.
TEST(Transport, EqualChannelsShareOneWalk) {
  VolumeOptions o = UnitMedium(0.95, 1.3);
  o.medium.sigma_s_per_mm = {0.95, 0.95, 0.95};
  o.medium.sigma_a_per_mm = {0.05, 0.05, 0.05};
  const Volume volume = Volume::Build(o);
  TransportStats stats;
  const Frame f = RenderSpot(volume, Pencil(), Exact(2000), {8, 8, 16, 16, 0.5}, 3, &stats);
  EXPECT_EQ(stats.walks, stats.paths);
  double total = 0.0;
  for (size_t i = 0; i < f.pixels.size(); i += 3) {
    EXPECT_EQ(f.pixels[i], f.pixels[i + 1]);
    EXPECT_EQ(f.pixels[i], f.pixels[i + 2]);
    total += f.pixels[i];
  }
  EXPECT_GT(total, 0.0);
}

// Early stopping ends a frame once its measured noise reaches the target, and then says so.
TEST(Transport, StopsEarlyAtTheTargetNoise) {
  const Volume volume = Volume::Build(UnitMedium(0.9, 1.3));
  TransportOptions t = Exact(1000000);
  t.target_rel_noise = 0.01;
  TransportStats stats;
  RenderSpot(volume, Pencil(), t, {8, 8, 16, 16, 0.5}, 1, &stats);
  EXPECT_TRUE(stats.stopped_early) << stats;
  EXPECT_LT(stats.paths, 1000000u);
  EXPECT_LE(stats.rel_noise, 0.01) << stats;
  // At the same round, whatever the threads (blocks walked past the stop are dropped).
  TransportStats one, two;
  t.threads = 1;
  const Frame a = RenderSpot(volume, Pencil(), t, {8, 8, 16, 16, 0.5}, 3, &one);
  t.threads = 2;
  const Frame b = RenderSpot(volume, Pencil(), t, {8, 8, 16, 16, 0.5}, 3, &two);
  EXPECT_TRUE(one.stopped_early) << one;
  EXPECT_EQ(one.paths, two.paths);
  EXPECT_EQ(one.scattering_events, two.scattering_events);
  EXPECT_EQ(a.pixels, b.pixels);
}

// The field-of-view cut-off ends paths that wander off and keeps the light in the frame. The
// walks use the same random streams with and without it, so a cut path that would have come back
// into the frame is the only difference: the bias, not noise.
TEST(Transport, FieldOfViewCutOffKeepsTheFrame) {
  const Volume volume = Volume::Build(UnitMedium(0.95, 1.3));
  const SpotGeometry geometry{2, 2, 4, 4, 0.25};
  TransportStats exact, cut;
  RenderSpot(volume, Pencil(), Exact(20000), geometry, 2, &exact);
  TransportOptions t = Exact(20000);
  t.fov_cutoff_weight = 1e-2;
  RenderSpot(volume, Pencil(), t, geometry, 2, &cut);
  EXPECT_GT(cut.lost, 0.0) << cut;
  EXPECT_LT(cut.scattering_events, 0.8 * exact.scattering_events) << exact << " vs " << cut;
  EXPECT_NEAR(cut.in_frame, exact.in_frame, /*max_rel_error=*/0.01 * exact.in_frame)
      << exact << " vs " << cut;
}

TEST(TransportOptions, BadSectionsFailWithTheKey) {
  auto parse = [](const std::string& text) {
    const YamlMap map = YamlMap::FromString(text, "scene.yaml");
    YamlMap section;
    map.Require("transport", &section);
    return ParseTransportOptions(section);
  };
  EXPECT_EQ(parse("transport: {paths: 500, threads: 2}").paths, 500u);
  EXPECT_EQ(parse("transport: {}").estimator, TransportEstimator::kNextEvent);
  EXPECT_EQ(parse("transport: {estimator: exit}").estimator, TransportEstimator::kExit);
  EXPECT_EQ(parse("transport: {estimator: exit, exit_cone_deg: 30}").exit_cone_deg, 30.0);
  auto message = [&](const std::string& text) {
    try {
      parse(text);
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(message("transport: {pathz: 5}"), "scene.yaml: key 'transport.pathz': unknown key");
  EXPECT_NE(message("transport: {roulette_weight: 0}").find("'transport.roulette_weight'"),
            std::string::npos);
  EXPECT_NE(message("transport: {paths: -3}").find("'transport.paths'"), std::string::npos);
  EXPECT_NE(message("transport: {estimator: photon}").find("'transport.estimator'"),
            std::string::npos);
  EXPECT_NE(message("transport: {exit_cone_deg: 0}").find("'transport.exit_cone_deg'"),
            std::string::npos);
  EXPECT_NE(message("transport: {split_levels: 13}").find("'transport.split_levels'"),
            std::string::npos);
  EXPECT_NE(message("transport: {split_distance_mm: -1}").find("'transport.split_distance_mm'"),
            std::string::npos);
  const YamlMap map = YamlMap::FromString("laser: {incidence_deg: 95}", "scene.yaml");
  YamlMap laser;
  map.Require("laser", &laser);
  EXPECT_THROW(ParseLaserOptions(laser), ConfigError);
}

}  // namespace
}  // namespace lucent
