#include "synth/camera.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace lucent {
namespace {

// A smooth, positive radiance pattern that differs per channel.
Frame Radiance(int width, int height) {
  Frame f = Frame::Zeros(width, height, {"R", "G", "B"});
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      for (int ch = 0; ch < 3; ++ch) {
        f.at(x, y, ch) = static_cast<float>(0.3 * std::exp(-0.05 * (x + 2 * y)) * (1 + ch));
      }
  return f;
}

// Every value of a constant frame.
Frame Constant(int width, int height, int channels, float value) {
  Frame f = Frame::Zeros(
      width,
      height,
      channels == 1 ? std::vector<std::string>{"Y"} : std::vector<std::string>{"R", "G", "B"});
  for (float& v : f.pixels) v = value;
  return f;
}

struct Moments {
  double mean = 0.0;
  double variance = 0.0;
};

Moments MomentsOf(const Frame& f) {
  double sum = 0.0, sum2 = 0.0;
  for (float v : f.pixels) sum += v;
  const double mean = sum / f.pixels.size();
  for (float v : f.pixels) sum2 += (v - mean) * (v - mean);
  return {mean, sum2 / (f.pixels.size() - 1)};
}

TEST(Camera, NoiseFreeTwinIsRadianceTimesExposureAndGainPlusReflection) {
  CameraOptions o;
  o.exposure = 2.5;
  o.gain = 1.75;
  o.read_noise = 0.01;
  o.photons_per_unit = 100.0;
  o.noise_free = true;
  ASSERT_TRUE(o.Check(nullptr));
  const Frame radiance = Radiance(24, 16);
  const SpotReflection spot{10.3, 7.8, 0.6, 40.0};
  const Frame out = ApplyCamera(radiance, spot, o, /*seed=*/7);
  ASSERT_EQ(out.width, 24);
  ASSERT_EQ(out.channels, radiance.channels);
  for (int y = 0; y < 16; ++y)
    for (int x = 0; x < 24; ++x)
      for (int ch = 0; ch < 3; ++ch) {
        const double expected =
            (static_cast<double>(radiance.at(x, y, ch)) + SpotReflectionAt(spot, x, y)) *
            o.exposure * o.gain;
        ASSERT_EQ(out.at(x, y, ch), static_cast<float>(expected)) << x << "," << y << "," << ch;
      }
  // The lit pixel is much brighter than its neighbours, and without first_surface it is not.
  EXPECT_GT(out.at(10, 7, 1), 10 * out.at(12, 7, 1));
  o.first_surface = false;
  const Frame plain = ApplyCamera(radiance, spot, o, 7);
  for (size_t i = 0; i < plain.pixels.size(); ++i) {
    ASSERT_EQ(plain.pixels[i],
              static_cast<float>(static_cast<double>(radiance.pixels[i]) * o.exposure * o.gain));
  }
}

TEST(Camera, ReflectionHoldsItsEnergyCentredOnTheSpot) {
  for (double sigma : {0.7, 1.0, 2.5}) {
    for (const auto& [x, y] : {std::pair{32.5, 32.5}, {31.27, 33.81}, {30.0, 29.999}}) {
      const SpotReflection spot{x, y, sigma, 123.0};
      double total = 0.0, mx = 0.0, my = 0.0;
      for (int r = 0; r < 64; ++r)
        for (int c = 0; c < 64; ++c) {
          const double v = SpotReflectionAt(spot, c, r);
          total += v;
          mx += v * (c + 0.5);
          my += v * (r + 0.5);
        }
      EXPECT_NEAR(total / spot.energy, 1.0, /*max_rel_error=*/1e-12) << spot;
      // Pixel centres weighted by the pixel integrals: exact up to aliasing, which is of order
      // exp(-2 pi^2 sigma^2) and below 1e-3 px from sigma = 0.7 px on.
      EXPECT_NEAR(mx / total, x, /*max_error_px=*/1e-3) << spot;
      EXPECT_NEAR(my / total, y, /*max_error_px=*/1e-3) << spot;
    }
  }
  // Through the camera (float pixels) the frame holds the energy too.
  CameraOptions o;
  o.noise_free = true;
  const SpotReflection spot{20.2, 19.6, 0.8, 50.0};
  const Frame out = ApplyCamera(Constant(40, 40, 1, 0.0f), spot, o, 1);
  double total = 0.0;
  for (float v : out.pixels) total += v;
  EXPECT_NEAR(total / spot.energy, 1.0, /*max_rel_error=*/1e-6);
  // A pencil beam (sigma 0) puts everything into the pixel holding the centre.
  const SpotReflection pencil{5.25, 6.75, 0.0, 3.0};
  EXPECT_EQ(SpotReflectionAt(pencil, 5, 6), 3.0);
  EXPECT_EQ(SpotReflectionAt(pencil, 6, 6), 0.0);
}

TEST(Camera, SpotReflectionEnergyMatchesRenderSpotUnits) {
  // F = 0.04 of a unit beam over 0.1 mm pixels: 0.04 / (pi * 0.01).
  EXPECT_NEAR(SpotReflectionEnergy(0.04, 1.0, 0.1), 1.2732395447351628, 1e-12);
}

TEST(Camera, NoiseVarianceMatchesTheModel) {
  // 120,000 values per case: the sample variance is within about 1 % of the true one (rel. SE
  // sqrt(2 / n) for Gaussian noise, a little more for Poisson at small lambda).
  struct Case {
    float value;
    double photons_per_unit;
    double read_noise;
  };
  for (const Case& c : {Case{1.0f, 400.0, 0.03},   // Gaussian shot noise + read noise
                        Case{0.01f, 300.0, 0.0},   // 3 photons: exact Poisson
                        Case{2.0f, 0.0, 0.05}}) {  // read noise only
    CameraOptions o;
    o.exposure = 2.0;
    o.gain = 0.5;
    o.photons_per_unit = c.photons_per_unit;
    o.read_noise = c.read_noise;
    o.first_surface = false;
    const Frame out = ApplyCamera(Constant(200, 200, 3, c.value), SpotReflection{}, o, 11);
    const Moments m = MomentsOf(out);
    const double v = c.value * o.exposure * o.gain;
    const double shot = c.photons_per_unit > 0 ? v / c.photons_per_unit : 0.0;
    const double expected = shot + c.read_noise * c.read_noise;
    EXPECT_NEAR(m.mean / v, 1.0, /*max_rel_error=*/0.005) << c.value;
    EXPECT_NEAR(m.variance / expected, 1.0, /*max_rel_error=*/0.03) << c.value;
  }
}

TEST(Camera, NoiseIsDeterministicPerSeed) {
  CameraOptions o;
  o.photons_per_unit = 50.0;
  o.read_noise = 0.01;
  const Frame radiance = Constant(32, 32, 3, 1.0f);
  const SpotReflection spot{16.5, 16.5, 0.7, 10.0};
  const Frame a = ApplyCamera(radiance, spot, o, 5);
  const Frame b = ApplyCamera(radiance, spot, o, 5);
  const Frame c = ApplyCamera(radiance, spot, o, 6);
  EXPECT_EQ(a.pixels, b.pixels);
  int same = 0;
  for (size_t i = 0; i < a.pixels.size(); ++i) same += a.pixels[i] == c.pixels[i];
  EXPECT_LT(same, static_cast<int>(a.pixels.size() / 100));
  // Channels and pixels get independent numbers: neighbouring values do not move together.
  double corr = 0.0;
  const Frame flat = ApplyCamera(Constant(100, 100, 3, 1.0f), SpotReflection{}, o, 9);
  for (size_t i = 0; i + 1 < flat.pixels.size(); ++i) {
    corr += (flat.pixels[i] - 1.0) * (flat.pixels[i + 1] - 1.0);
  }
  corr /= (flat.pixels.size() - 1) * MomentsOf(flat).variance;
  EXPECT_LT(std::abs(corr), /*max_correlation=*/0.02);
}

TEST(Camera, SaturationAndTheBlackLevelClip) {
  CameraOptions o;
  o.noise_free = true;
  o.saturation = 5.0;
  o.noise_floor = 0.1;
  Frame radiance = Constant(16, 16, 1, 0.05f);
  radiance.at(3, 3) = 0.2f;
  radiance.at(4, 3) = std::numeric_limits<float>::quiet_NaN();
  const SpotReflection spot{8.5, 8.5, 0.5, 100.0};
  CameraStats stats;
  const Frame out = ApplyCamera(radiance, spot, o, 1, &stats);
  EXPECT_EQ(out.at(8, 8), 5.0f);  // the lit pixel saturates
  EXPECT_EQ(out.at(0, 0), 0.0f);  // below the floor
  EXPECT_EQ(out.at(3, 3), 0.2f);  // in between, untouched
  EXPECT_TRUE(std::isnan(out.at(4, 3)));
  float highest = 0.0f;
  for (float v : out.pixels)
    if (std::isfinite(v)) highest = std::max(highest, v);
  EXPECT_EQ(highest, 5.0f);
  EXPECT_GE(stats.saturated, 1) << stats;
  EXPECT_LE(stats.saturated, 9) << stats;
  EXPECT_GT(stats.clipped_black, 200) << stats;
  // With noise the saturated pixel stays at the saturation value.
  o.noise_free = false;
  o.read_noise = 0.5;
  EXPECT_EQ(ApplyCamera(radiance, spot, o, 2).at(8, 8), 5.0f);
}

TEST(Camera, CheckRejectsOutOfRangeOptions) {
  std::string why;
  CameraOptions o;
  EXPECT_TRUE(o.Check(&why)) << why;
  o.exposure = 0.0;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_EQ(why, "exposure must be > 0");
  o = CameraOptions();
  o.read_noise = -1.0;
  EXPECT_FALSE(o.Check(&why));
  o = CameraOptions();
  o.saturation = 1e6;
  EXPECT_TRUE(o.Check(&why)) << why;
  o.output = ExrPixelType::kHalf;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_EQ(why, "saturation must be at most 65504 for half output");
  o = CameraOptions();
  o.noise_floor = 10.0;
  o.saturation = 5.0;
  EXPECT_FALSE(o.Check(&why));
}

}  // namespace
}  // namespace lucent
