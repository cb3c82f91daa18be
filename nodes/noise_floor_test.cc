#include "nodes/noise_floor.h"

#include "nodes/test_frames.h"
#include "storage/errors.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <sstream>

namespace lucent {
namespace {

// Marble frames with a dark offset: spot, glow and noise, as a sweep's frames are.
SpotSceneOptions MarbleScene(double read_noise) {
  SpotSceneOptions scene;
  scene.width = 64;
  scene.height = 64;
  scene.dipole_medium = "marble";
  scene.glow_power = 2.0;
  scene.background = 0.05;
  scene.read_noise = read_noise;
  return scene;
}

TEST(NoiseFloor, PureNoise) {
  SpotSceneOptions scene = MarbleScene(0.01);
  scene.reflection_power = 0.0;
  scene.glow_power = 0.0;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (uint64_t seed = 1; seed <= 5; ++seed) {
    const NoiseFloorEstimate e =
        EstimateNoiseFloor(RenderSpotFrame(scene, 0, 0, seed), nan, nan, {});
    EXPECT_NEAR(e.noise_floor / 0.01, 1.0, /*max_rel_error=*/0.06) << e;
    ASSERT_EQ(e.sigma_per_channel.size(), 3u);
    EXPECT_EQ(e.num_frames, 1);
  }
}

TEST(NoiseFloor, FramesWithSpotGlowAndDarkOffset) {
  const SpotSceneOptions scene = MarbleScene(1e-3);
  const NoiseFloorEstimate one =
      EstimateNoiseFloor(RenderSpotFrame(scene, 30.2, 33.7, 1), 30.2, 33.7, {});
  EXPECT_NEAR(one.noise_floor / 1e-3, 1.0, /*max_rel_error=*/0.1) << one;

  std::vector<Frame> frames;
  std::vector<std::pair<double, double>> spots;
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(8.0, 56.0);
  for (int i = 0; i < 8; ++i) {
    spots.push_back({u(rng), u(rng)});
    frames.push_back(RenderSpotFrame(scene, spots.back().first, spots.back().second, 10 + i));
  }
  const NoiseFloorEstimate pooled = EstimateNoiseFloor(frames, spots, {});
  EXPECT_NEAR(pooled.noise_floor / 1e-3, 1.0, /*max_rel_error=*/0.05) << pooled;
  EXPECT_EQ(pooled.num_frames, 8);
  for (double s : pooled.sigma_per_channel)
    EXPECT_NEAR(s / 1e-3, 1.0, /*max_rel_error=*/0.05) << pooled;
}

TEST(NoiseFloor, StrongGlowAroundTheSpotBarelyMovesTheEstimate) {
  // A small frame whose glow is 100x the noise 8 px from the spot: the fourth differences and
  // the MAD keep the estimate close even with the spot in it; leaving the spot out helps.
  SpotSceneOptions scene = MarbleScene(1e-4);
  scene.width = scene.height = 24;
  scene.glow_power = 20.0;
  const Frame frame = RenderSpotFrame(scene, 12.3, 11.6, 1);
  NoiseFloorOptions everything;
  everything.min_distance_px = 0.0;
  const NoiseFloorEstimate all = EstimateNoiseFloor(frame, 12.3, 11.6, everything);
  NoiseFloorOptions far;
  far.min_distance_px = 8.0;
  const NoiseFloorEstimate away = EstimateNoiseFloor(frame, 12.3, 11.6, far);
  std::cout << "with the spot: " << all << "\nwithout: " << away << "\n";
  EXPECT_NEAR(all.noise_floor / 1e-4, 1.0, /*max_rel_error=*/0.2) << all;
  EXPECT_NEAR(away.noise_floor / 1e-4, 1.0, /*max_rel_error=*/0.15) << away;
  EXPECT_LT(away.num_samples, all.num_samples);
}

TEST(NoiseFloor, PerChannelSigmaAndTheLargestIsTheFloor) {
  Frame frame = Frame::Zeros(64, 64, {"R", "G", "B"});
  std::mt19937_64 rng(5);
  std::normal_distribution<double> normal(0.0, 1.0);
  const double sigma[3] = {0.002, 0.004, 0.001};
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x)
      for (int ch = 0; ch < 3; ++ch) frame.at(x, y, ch) = 1.0 + sigma[ch] * normal(rng);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const NoiseFloorEstimate e = EstimateNoiseFloor(frame, nan, nan, {});
  for (int ch = 0; ch < 3; ++ch)
    EXPECT_NEAR(e.sigma_per_channel[ch] / sigma[ch], 1.0, /*max_rel_error=*/0.05) << e;
  EXPECT_EQ(e.noise_floor, e.sigma_per_channel[1]);
}

TEST(NoiseFloor, RobustToHotPixelsAndIgnoresBadValues) {
  SpotSceneOptions scene = MarbleScene(1e-3);
  Frame frame = RenderSpotFrame(scene, 30.5, 30.5, 2);
  std::mt19937_64 rng(9);
  std::uniform_int_distribution<size_t> any(0, frame.pixels.size() - 1);
  for (int i = 0; i < 100; ++i) frame.pixels[any(rng)] = 50.0f;  // about 1 % hot values
  for (int i = 0; i < 20; ++i) frame.pixels[any(rng)] = std::numeric_limits<float>::quiet_NaN();
  NoiseFloorOptions options;
  options.saturation = 40.0;
  const NoiseFloorEstimate e = EstimateNoiseFloor(frame, 30.5, 30.5, options);
  EXPECT_NEAR(e.noise_floor / 1e-3, 1.0, /*max_rel_error=*/0.1) << e;
  EXPECT_TRUE(std::isfinite(e.noise_floor));
}

TEST(NoiseFloor, MemoryIsBounded) {
  SpotSceneOptions scene = MarbleScene(1e-3);
  NoiseFloorOptions options;
  options.max_frames = 2;
  options.max_samples_per_frame = 500;
  NoiseFloorEstimator estimator(options);
  for (int i = 0; i < 5; ++i) estimator.Add(RenderSpotFrame(scene, 20.5, 20.5, i), 20.5, 20.5);
  const NoiseFloorEstimate e = estimator.Estimate();
  EXPECT_EQ(e.num_frames, 2) << e;
  EXPECT_EQ(e.num_frames_ignored, 3) << e;
  EXPECT_LE(e.num_samples, 2 * 500) << e;
  EXPECT_GE(e.num_samples, 2 * 400) << e;
  EXPECT_NEAR(e.noise_floor / 1e-3, 1.0, /*max_rel_error=*/0.1) << e;
}

TEST(NoiseFloor, BadInput) {
  NoiseFloorOptions bad;
  bad.max_frames = 0;
  std::string why;
  EXPECT_FALSE(bad.Check(&why));
  EXPECT_NE(why.find("max_frames"), std::string::npos) << why;
  EXPECT_THROW(NoiseFloorEstimator{bad}, ConfigError);

  NoiseFloorEstimator empty{NoiseFloorOptions{}};
  EXPECT_THROW(empty.Estimate(), DataError);

  // The spot's exclusion covers the whole frame: nothing to estimate from.
  const Frame small = RenderSpotFrame(MarbleScene(1e-3), 2.0, 2.0, 1);
  NoiseFloorOptions wide;
  wide.min_distance_px = 1000.0;
  EXPECT_THROW(EstimateNoiseFloor(small, 2.0, 2.0, wide), DataError);

  NoiseFloorEstimator estimator{NoiseFloorOptions{}};
  estimator.Add(small, 2.0, 2.0);
  EXPECT_THROW(estimator.Add(Frame::Zeros(8, 8, {"Y"}), 1.0, 1.0), DataError);
  Frame truncated = small;
  truncated.pixels.pop_back();
  EXPECT_THROW(estimator.Add(truncated, 1.0, 1.0), DataError);
  EXPECT_THROW(EstimateNoiseFloor({small}, {}, {}), DataError);
}

TEST(NoiseFloor, PrintsItself) {
  std::ostringstream os;
  const NoiseFloorEstimate e =
      EstimateNoiseFloor(RenderSpotFrame(MarbleScene(1e-3), 30.5, 30.5, 2), 30.5, 30.5, {});
  os << e << " " << NoiseFloorOptions{};
  EXPECT_NE(os.str().find("NoiseFloorEstimate{noise_floor=0.00"), std::string::npos) << os.str();
  EXPECT_NE(os.str().find("NoiseFloorOptions{min_distance_px=12"), std::string::npos) << os.str();
}

}  // namespace
}  // namespace lucent
