#include "nodes/test_frames.h"

#include "model/dipole.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numeric>
#include <stdexcept>

namespace lucent {
namespace {

double Sum(const Frame& f, int ch) {
  double sum = 0.0;
  for (int y = 0; y < f.height; ++y)
    for (int x = 0; x < f.width; ++x) sum += f.at(x, y, ch);
  return sum;
}

TEST(TestFrames, WorkedExampleOfTheHeader) {
  SpotSceneOptions scene;
  scene.width = scene.height = 16;
  scene.channels = {"Y"};
  scene.reflection_sigma_px = 0.7;
  const Frame f = RenderSpotFrame(scene, 8.0, 8.0, 1);
  for (auto [x, y] : {std::pair{7, 7}, {8, 7}, {7, 8}, {8, 8}})
    EXPECT_NEAR(f.at(x, y), 0.1793, 1e-4);
  EXPECT_NEAR(Sum(f, 0), 1.0, 1e-5);
}

TEST(TestFrames, GlowKeepsTheDipolesTotalReflectanceWhenStretched) {
  // A frame large enough to hold the glow: its sum is glow_power x R_d (B8) per channel.
  SpotSceneOptions scene;
  scene.width = scene.height = 201;
  scene.pixel_pitch_mm = 0.25;
  scene.reflection_power = 0.0;
  scene.dipole_medium = "skin1";
  scene.glow_supersampling = 3;
  const MeasuredMedium* skin = FindMeasuredMedium("skin1");
  for (double stretch : {1.0, 1.8}) {
    scene.stretch = stretch;
    const Frame f = RenderSpotFrame(scene, 100.5, 100.5, 1);
    for (int ch = 0; ch < 3; ++ch) {
      const Medium m = skin->Channel(ch);
      const double alpha = m.sigma_s_prime_per_mm() / (m.sigma_s_prime_per_mm() + m.sigma_a_per_mm);
      EXPECT_NEAR(Sum(f, ch) / BetterDipoleTotalReflectance(alpha, m.eta),
                  1.0,
                  /*max_rel_error=*/0.02)
          << "stretch " << stretch << " channel " << ch;
    }
  }
}

TEST(TestFrames, AnisotropicGlowReachesFartherAlongTheStretch) {
  SpotSceneOptions scene;
  scene.reflection_power = 0.0;
  const ExpProfile profile{{1.0}, {5.0}};
  scene.glow_profiles = {profile, profile, profile};
  scene.stretch = 2.0;
  scene.stretch_angle = 0.0;  // along +x and -x
  const Frame f = RenderSpotFrame(scene, 24.5, 24.5, 1);
  // 1 mm along the stretch is Rd(0.5 mm) / 4 = e^-2.5 / 4, across it Rd(1 mm) = e^-5.
  EXPECT_NEAR(f.at(34, 24, 1) / f.at(24, 34, 1), std::exp(2.5) / 4.0, /*max_rel_error=*/1e-5);
  EXPECT_FLOAT_EQ(f.at(34, 24, 1), f.at(14, 24, 1));  // point-symmetric
}

TEST(TestFrames, NoiseBackgroundAndSaturation) {
  SpotSceneOptions scene;
  scene.width = scene.height = 64;
  scene.reflection_power = 0.0;
  scene.background = 0.5;
  scene.read_noise = 0.01;
  const Frame f = RenderSpotFrame(scene, 10, 10, 3);
  const double n = f.pixels.size();
  const double mean = std::accumulate(f.pixels.begin(), f.pixels.end(), 0.0) / n;
  double var = 0.0;
  for (float v : f.pixels) var += (v - mean) * (v - mean);
  EXPECT_NEAR(mean, 0.5, 1e-3);
  EXPECT_NEAR(std::sqrt(var / n) / 0.01, 1.0, /*max_rel_error=*/0.03);
  EXPECT_EQ(RenderSpotFrame(scene, 10, 10, 3).pixels, f.pixels) << "deterministic per seed";
  EXPECT_NE(RenderSpotFrame(scene, 10, 10, 4).pixels, f.pixels);

  scene.reflection_power = 10.0;
  scene.saturation = 0.6;
  const Frame s = RenderSpotFrame(scene, 30.5, 30.5, 3);
  EXPECT_EQ(s.at(30, 30, 0), 0.6f);
  for (float v : s.pixels) EXPECT_LE(v, 0.6f);
}

TEST(TestFrames, RasterSpotPositions) {
  SpotSceneOptions scene;
  scene.width = 10;
  scene.height = 6;
  const auto grid = RasterSpotPositions(scene, 0.5, 0.0, 1);
  ASSERT_EQ(grid.size(), 20u * 12u);
  EXPECT_EQ(grid[0], (std::array<double, 2>{0.25, 0.25}));
  EXPECT_EQ(grid[21], (std::array<double, 2>{0.75, 0.75}));
  const auto jittered = RasterSpotPositions(scene, 0.5, 0.3, 7);
  ASSERT_EQ(jittered.size(), grid.size());
  double moved = 0.0;
  for (size_t i = 0; i < grid.size(); ++i) {
    EXPECT_GE(jittered[i][0], 0.0);
    EXPECT_LT(jittered[i][0], 10.0);
    EXPECT_GE(jittered[i][1], 0.0);
    EXPECT_LT(jittered[i][1], 6.0);
    EXPECT_LE(std::abs(jittered[i][0] - grid[i][0]), 0.3);
    moved += std::abs(jittered[i][0] - grid[i][0]);
  }
  EXPECT_GT(moved / grid.size(), 0.1);
  EXPECT_EQ(RasterSpotPositions(scene, 0.5, 0.3, 7), jittered);
}

TEST(TestFrames, OptionsAreChecked) {
  std::string why;
  SpotSceneOptions scene;
  EXPECT_TRUE(scene.Check(&why)) << why;
  scene.dipole_medium = "granite";
  EXPECT_FALSE(scene.Check(&why));
  EXPECT_NE(why.find("granite"), std::string::npos) << why;
  EXPECT_THROW(RenderSpotFrame(scene, 1, 1, 1), std::invalid_argument);
  scene = {};
  scene.glow_profiles = {ExpProfile{{1.0}, {2.0}}};  // one profile for three channels
  EXPECT_FALSE(scene.Check(&why));
  scene = {};
  scene.stretch = 0.5;
  EXPECT_FALSE(scene.Check(&why));
}

}  // namespace
}  // namespace lucent
