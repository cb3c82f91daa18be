#include "synth/profile_set.h"

#include <gtest/gtest.h>

#include <cmath>

namespace lucent {
namespace {

ProfileSetOptions SmallSet() {
  ProfileSetOptions o;
  o.points_x = 4;
  o.points_y = 3;
  o.radius_px = 12;
  return o;
}

TEST(ProfileSet, IsDeterministicForASeed) {
  const auto a = MakeProfileSet(SmallSet());
  const auto b = MakeProfileSet(SmallSet());
  ASSERT_EQ(a.size(), 12u);
  for (size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].samples.value, b[i].samples.value);
  ProfileSetOptions other = SmallSet();
  other.seed = 2;
  EXPECT_NE(MakeProfileSet(other)[0].samples.value, a[0].samples.value);
}

TEST(ProfileSet, NoiseFreeSamplesAreTheTruthAboveTheFloor) {
  ProfileSetOptions o = SmallSet();
  o.noise = 0.0;
  for (const ProfileSetPoint& p : MakeProfileSet(o)) {
    ASSERT_GT(p.samples.size(), 100) << p;
    ASSERT_EQ(p.samples.value.size(), 3u * p.samples.size());
    for (int i = 0; i < p.samples.size(); ++i)
      for (int ch = 0; ch < 3; ++ch) {
        const double v = p.samples.value[3 * i + ch];
        EXPECT_DOUBLE_EQ(v, p.TruthRd(ch, p.samples.r_mm[i], p.samples.theta[i]));
        EXPECT_GT(v, 0.0);
      }
  }
}

TEST(ProfileSet, StretchMakesTheProfileAnisotropicAndKeepsEnergy) {
  ProfileSetPoint p;
  p.medium = {FindMeasuredMedium("marble")->Channel(0),
              FindMeasuredMedium("marble")->Channel(1),
              FindMeasuredMedium("marble")->Channel(2)};
  p.stretch = 1.5;
  p.stretch_angle = 0.3;
  // Along the stretch the light reaches further than across it, the more the further out.
  const double near = p.TruthRd(1, 2.0, 0.3) / p.TruthRd(1, 2.0, 0.3 + kTwoPi / 4);
  const double far = p.TruthRd(1, 8.0, 0.3) / p.TruthRd(1, 8.0, 0.3 + kTwoPi / 4);
  EXPECT_GT(near, 1.05);
  EXPECT_GT(far, 1.5 * near);
  p.stretch = 1.0;
  EXPECT_DOUBLE_EQ(p.TruthRd(1, 2.0, 0.3), p.TruthRd(1, 2.0, 1.9));
  // Total reflectance: the integral over the plane equals that of the unstretched profile.
  auto total = [&](double stretch) {
    p.stretch = stretch;
    double sum = 0.0;
    const int nr = 4000, nt = 256;
    const double r_max = 60.0;
    for (int it = 0; it < nt; ++it) {
      const double theta = kTwoPi * (it + 0.5) / nt;
      for (int ir = 0; ir < nr; ++ir) {
        // r = u^2 concentrates nodes near the peaked origin; dr = 2u du.
        const double u = std::sqrt(r_max) * (ir + 0.5) / nr;
        const double r = u * u;
        sum += p.TruthRd(1, r, theta) * r * 2.0 * u * (std::sqrt(r_max) / nr) * (kTwoPi / nt);
      }
    }
    return sum;
  };
  EXPECT_NEAR(total(1.5) / total(1.0), 1.0, /*max_rel_error=*/2e-3);
}

TEST(ProfileSet, BadOptionsFailCheck) {
  ProfileSetOptions o;
  std::string why;
  o.medium = "granite";
  EXPECT_FALSE(o.Check(&why));
  EXPECT_NE(why.find("granite"), std::string::npos);
  o = ProfileSetOptions{};
  o.radius_px = 1;
  EXPECT_FALSE(o.Check(&why));
  o = ProfileSetOptions{};
  EXPECT_TRUE(o.Check(&why));
}

}  // namespace
}  // namespace lucent
