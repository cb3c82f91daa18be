#include "nodes/sample_binning.h"

#include "model/exp_profile.h"
#include "nodes/test_frames.h"
#include "storage/errors.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <limits>
#include <sstream>

namespace lucent {
namespace {

Frame Constant(int width, int height, int channels, float value) {
  std::vector<std::string> names = {"R", "G", "B"};
  names.resize(channels);
  Frame f = Frame::Zeros(width, height, names);
  for (float& v : f.pixels) v = value;
  return f;
}

// Every pixel is counted exactly once: kept or dropped for one reason.
void ExpectCountersAddUp(const BinnedSamples& b) {
  EXPECT_EQ(b.considered, b.size() + b.non_finite + b.saturated + b.below_noise + b.excluded) << b;
}

TEST(SampleBinning, WorkedExampleOfTheHeader) {
  SampleBinningOptions options;
  options.num_segments = 8;
  const Frame frame = Constant(21, 21, 1, 1.0f);
  const BinnedSamples b = BinSamples(frame, 10.5, 10.5, 10, 10, options);
  EXPECT_EQ(b.considered, 21 * 21);
  EXPECT_EQ(b.excluded, 1);
  EXPECT_EQ(b.size(), 21 * 21 - 1) << b;
  ExpectCountersAddUp(b);
  int found = 0;
  for (int i = 0; i < b.size(); ++i) {
    if (b.pixel[i] != 14 * 21 + 13) continue;
    ++found;
    EXPECT_NEAR(b.samples.r_mm[i], 0.5, 1e-12);
    EXPECT_NEAR(b.samples.theta[i], 0.9272952180016122, 1e-12);
    EXPECT_EQ(b.segment[i], 1);
  }
  EXPECT_EQ(found, 1);
}

TEST(SampleBinning, GeometryMatchesThePixelCentres) {
  SampleBinningOptions options;
  options.pixel_pitch_mm = 0.05;
  options.num_segments = 4;
  const Frame frame = Constant(17, 13, 3, 2.0f);
  const double sx = 6.3, sy = 8.85;
  const BinnedSamples b = BinSamples(frame, sx, sy, 6, 8, options);
  ASSERT_EQ(b.size(), 17 * 13 - 1);
  EXPECT_EQ(b.samples.num_channels, 3);
  ASSERT_EQ(b.segment_begin.size(), 5u);
  EXPECT_EQ(b.segment_begin.front(), 0);
  EXPECT_EQ(b.segment_begin.back(), b.size());
  for (int l = 0; l < 4; ++l) {
    EXPECT_LE(b.segment_begin[l], b.segment_begin[l + 1]);
    for (int i = b.segment_begin[l]; i < b.segment_begin[l + 1]; ++i) {
      const int x = b.pixel[i] % 17, y = b.pixel[i] / 17;
      const double dx = x + 0.5 - sx, dy = y + 0.5 - sy;
      EXPECT_NEAR(b.samples.r_mm[i], 0.05 * std::hypot(dx, dy), 1e-12);
      EXPECT_NEAR(b.samples.theta[i], DirectionAngle(dx, dy), 1e-12);
      EXPECT_EQ(b.segment[i], l);
      EXPECT_GE(b.samples.theta[i], kTwoPi * l / 4);
      EXPECT_LT(b.samples.theta[i], kTwoPi * (l + 1) / 4);
      if (i > b.segment_begin[l]) {
        EXPECT_LT(b.pixel[i - 1], b.pixel[i]) << "pixel order kept";
      }
      for (int ch = 0; ch < 3; ++ch) EXPECT_EQ(b.samples.value[i * 3 + ch], 2.0);
    }
  }
}

TEST(SampleBinning, ValuesRecoverTheGlowProfile) {
  // A noise-free frame of a stretched exponential glow without reflection: every sample is
  // glow_power x pitch^2 x Rd(r, theta) of the scene at its pixel centre.
  SpotSceneOptions scene;
  scene.width = 40;
  scene.height = 36;
  scene.reflection_power = 0.0;
  scene.glow_profiles = {ExpProfile{{2.0, 0.2}, {12.0, 2.0}},
                         ExpProfile{{1.0, 0.3}, {9.0, 1.5}},
                         ExpProfile{{0.5, 0.4}, {6.0, 1.0}}};
  scene.stretch = 1.5;
  scene.stretch_angle = 0.4;
  scene.glow_power = 10.0;
  const Frame frame = RenderSpotFrame(scene, 17.3, 19.6, 1);
  SampleBinningOptions options;
  options.pixel_pitch_mm = scene.pixel_pitch_mm;
  options.num_segments = 8;
  const BinnedSamples b = BinSamples(frame, 17.3, 19.6, 17, 19, options);
  ASSERT_EQ(b.size(), 40 * 36 - 1) << b;
  const double scale = scene.glow_power * scene.pixel_pitch_mm * scene.pixel_pitch_mm;
  for (int i = 0; i < b.size(); ++i)
    for (int ch = 0; ch < 3; ++ch)
      EXPECT_NEAR(b.samples.value[i * 3 + ch] /
                      (scale * SceneGlowRd(scene, ch, b.samples.r_mm[i], b.samples.theta[i])),
                  1.0,
                  /*max_rel_error=*/1e-6)
          << "sample " << i << " channel " << ch;
}

TEST(SampleBinning, RadiusLimitsInPixelsAndMillimetres) {
  const Frame frame = Constant(30, 30, 1, 1.0f);
  const double sx = 14.2, sy = 15.7;
  auto count_within = [&](double radius_px) {
    int n = 0;
    for (int y = 0; y < 30; ++y)
      for (int x = 0; x < 30; ++x) n += std::hypot(x + 0.5 - sx, y + 0.5 - sy) <= radius_px;
    return n;
  };
  SampleBinningOptions options;
  options.max_radius_px = 5.0;
  const BinnedSamples by_px = BinSamples(frame, sx, sy, 14, 15, options);
  EXPECT_EQ(by_px.considered, count_within(5.0)) << by_px;
  for (double r : by_px.samples.r_mm) EXPECT_LE(r, 0.5 + 1e-12);

  options.max_radius_mm = 0.3;  // 3 px at 0.1 mm: the smaller limit applies
  const BinnedSamples by_mm = BinSamples(frame, sx, sy, 14, 15, options);
  EXPECT_EQ(by_mm.considered, count_within(3.0)) << by_mm;
  ExpectCountersAddUp(by_mm);
}

TEST(SampleBinning, EveryChannelHasItsOwnSamples) {
  SampleBinningOptions options;
  options.noise_floor = 0.01;
  options.noise_threshold = 3.0;  // values must exceed 0.03
  options.saturation = 10.0;
  options.exclude_lit_pixel = false;
  Frame frame = Constant(7, 1, 3, 1.0f);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  frame.at(0, 0, 1) = 0.03f;  // at the threshold: below, in channel 1 alone
  frame.at(1, 0, 2) = 10.0f;  // at saturation, channel 2 alone
  frame.at(2, 0, 0) = nan;    // non-finite in 0, saturated in 1: channel 2 is left
  frame.at(2, 0, 1) = 20.0f;
  for (int ch = 0; ch < 3; ++ch) {
    frame.at(4, 0, ch) = ch == 0 ? nan : 20.0f;   // no valid channel: counted as non-finite
    frame.at(5, 0, ch) = ch == 0 ? 20.0f : 0.0f;  // ... as saturated
    frame.at(6, 0, ch) = 0.01f;                   // ... as below noise
  }
  const BinnedSamples b = BinSamples(frame, 3.5, 0.5, 3, 0, options);
  EXPECT_EQ(b.size(), 4) << b;
  EXPECT_EQ(b.partial, 3) << b;
  EXPECT_EQ(b.non_finite, 1) << b;
  EXPECT_EQ(b.saturated, 1) << b;
  EXPECT_EQ(b.below_noise, 1) << b;
  EXPECT_EQ(b.excluded, 0) << b;
  ASSERT_EQ(b.pixel.size(), 4u);
  const std::vector<int32_t> pixels{0, 1, 2, 3};
  EXPECT_EQ(b.pixel, pixels);
  const std::vector<std::array<bool, 3>> valid{
      {true, false, true}, {true, true, false}, {false, false, true}, {true, true, true}};
  for (int i = 0; i < 4; ++i)
    for (int ch = 0; ch < 3; ++ch) {
      const double v = b.samples.value[i * 3 + ch];
      EXPECT_EQ(std::isfinite(v), valid[i][ch]) << "pixel " << i << " channel " << ch;
      if (valid[i][ch]) {
        EXPECT_EQ(v, frame.at(i, 0, ch));
      }
    }
  ExpectCountersAddUp(b);
}

TEST(SampleBinning, NoChannelLosesItsTailToADarkerOne) {
  // Red reaches four times as far as blue: red's samples must reach as far as red stands above
  // the threshold, whatever blue does (issue 13: the all-channels rule cut red at blue's reach).
  SpotSceneOptions scene;
  scene.width = 64;
  scene.height = 8;
  scene.reflection_power = 0.0;
  scene.read_noise = 0.0;
  scene.glow_power = 10.0;
  scene.glow_profiles = {
      ExpProfile{{1.0}, {2.0}}, ExpProfile{{1.0}, {4.0}}, ExpProfile{{1.0}, {8.0}}};
  const Frame frame = RenderSpotFrame(scene, 4.5, 4.5, 1);
  SampleBinningOptions options;
  options.noise_floor = 1e-4;
  const BinnedSamples b = BinSamples(frame, 4.5, 4.5, 4, 4, options);
  double reach[3] = {0.0, 0.0, 0.0};
  for (int i = 0; i < b.size(); ++i)
    for (int ch = 0; ch < 3; ++ch)
      if (std::isfinite(b.samples.value[i * 3 + ch]))
        reach[ch] = std::max(reach[ch], b.samples.r_mm[i]);
  // Each channel reaches where its glow crosses the threshold (ln(c pitch^2 / t) / d, less
  // than a pixel's pitch short of it).
  const double pitch2 = scene.pixel_pitch_mm * scene.pixel_pitch_mm;
  const double threshold = options.noise_threshold * options.noise_floor;
  for (int ch = 0; ch < 3; ++ch) {
    const double d = scene.glow_profiles[ch].falloff_per_mm[0];
    const double expected = std::log(scene.glow_power * pitch2 / threshold) / d;
    EXPECT_NEAR(reach[ch], std::min(expected, 5.95), /*max_abs_error=*/0.1) << "channel " << ch;
  }
  EXPECT_GT(reach[0], 3.0 * reach[2]);
  ExpectCountersAddUp(b);
}

TEST(SampleBinning, AChannelsSamplesEndAtItsReach) {
  // Blue's glow falls below the threshold within ~1 mm; beyond, only read noise passes it, pixel
  // by pixel. Without the reach test those pixels are blue "samples" all over the field; with it
  // blue's samples end where its rings' mean does, and red keeps its whole tail.
  SpotSceneOptions scene;
  scene.width = 48;
  scene.height = 48;
  scene.reflection_power = 0.0;
  scene.glow_power = 10.0;
  scene.read_noise = 1e-4;
  scene.glow_profiles = {
      ExpProfile{{1.0}, {1.0}}, ExpProfile{{1.0}, {3.0}}, ExpProfile{{1.0}, {6.0}}};
  for (uint64_t seed : {1u, 2u, 3u}) {
    const Frame frame = RenderSpotFrame(scene, 24.3, 23.8, seed);
    SampleBinningOptions options;
    options.noise_floor = 1e-4;
    options.cut_at_reach = false;
    const BinnedSamples plain = BinSamples(frame, 24.3, 23.8, 24, 23, options);
    options.cut_at_reach = true;
    const BinnedSamples cut = BinSamples(frame, 24.3, 23.8, 24, 23, options);
    auto reach = [](const BinnedSamples& b, int ch) {
      double r = 0.0;
      for (int i = 0; i < b.size(); ++i)
        if (std::isfinite(b.samples.value[i * 3 + ch])) r = std::max(r, b.samples.r_mm[i]);
      return r;
    };
    // Blue's glow meets the threshold t where 10 pitch^2 e^(-6 r) = t (r = 1.08 mm at 1.5e-4).
    const double blue_reach =
        std::log(10.0 * 0.01 / (options.noise_threshold * options.noise_floor)) / 6.0;
    EXPECT_GT(reach(plain, 2), blue_reach + 0.25) << "seed " << seed << ": noise passes far out";
    EXPECT_LT(reach(cut, 2), blue_reach + /*two rings=*/0.2) << "seed " << seed;
    EXPECT_GT(reach(cut, 2), blue_reach - 0.15) << "seed " << seed;
    EXPECT_GT(cut.beyond_reach, 0) << cut;
    // Red stays above the threshold over the whole field: nothing of it is cut.
    EXPECT_DOUBLE_EQ(reach(cut, 0), reach(plain, 0)) << "seed " << seed;
    ExpectCountersAddUp(cut);
  }
}

TEST(SampleBinning, ZeroAndNegativeValuesAreNeverSamples) {
  SampleBinningOptions options;  // noise floor 0: the threshold is 0
  Frame frame = Constant(3, 1, 1, 0.5f);
  frame.at(0, 0) = 0.0f;
  frame.at(1, 0) = -1e-3f;
  const BinnedSamples b = BinSamples(frame, 2.5, 0.5, 0, 0, options);
  EXPECT_EQ(b.size(), 1) << b;
  EXPECT_EQ(b.below_noise, 1) << b;
  EXPECT_EQ(b.excluded, 1) << b;
}

TEST(SampleBinning, NoisyFrameSamplesLieBetweenThresholdAndSaturation) {
  SpotSceneOptions scene;
  scene.dipole_medium = "marble";
  scene.read_noise = 1e-4;
  scene.saturation = 0.05;
  const Frame frame = RenderSpotFrame(scene, 23.4, 22.1, 3);
  SampleBinningOptions options;
  options.noise_floor = 1e-4;
  options.saturation = 0.05;
  const BinnedSamples b = BinSamples(frame, 23.4, 22.1, 23, 22, options);
  EXPECT_GT(b.size(), 100) << b;
  EXPECT_GT(b.below_noise, 0) << b;
  EXPECT_GT(b.saturated, 0) << b;
  ExpectCountersAddUp(b);
  for (int i = 0; i < b.size(); ++i) {
    int valid = 0;
    for (int ch = 0; ch < 3; ++ch) {
      const double v = b.samples.value[i * 3 + ch];
      if (std::isnan(v)) continue;  // not a sample of this channel
      ++valid;
      EXPECT_GT(v, options.noise_threshold * options.noise_floor);
      EXPECT_LT(v, 0.05);
    }
    EXPECT_GT(valid, 0) << "sample " << i << " holds no channel";
  }
}

TEST(SampleBinning, OptionsAndBadInput) {
  std::string why;
  SampleBinningOptions options;
  EXPECT_TRUE(options.Check(&why)) << why;
  options.pixel_pitch_mm = 0.0;
  EXPECT_FALSE(options.Check(&why));
  EXPECT_NE(why.find("pixel_pitch_mm"), std::string::npos) << why;
  const Frame frame = Constant(4, 4, 1, 1.0f);
  EXPECT_THROW(BinSamples(frame, 1.5, 1.5, 1, 1, options), ConfigError);
  options = {};
  options.noise_floor = 1.0;
  options.saturation = 1.4;  // below 1.5 x noise floor: nothing could ever be valid
  EXPECT_FALSE(options.Check(&why));
  options = {};
  options.num_segments = 0;
  EXPECT_FALSE(options.Check(&why));
  options = {};
  EXPECT_THROW(BinSamples(frame, 1.5, 1.5, 4, 1, options), DataError);
  EXPECT_THROW(BinSamples(frame, std::nan(""), 1.5, 1, 1, options), DataError);
  Frame truncated = frame;
  truncated.pixels.pop_back();
  EXPECT_THROW(BinSamples(truncated, 1.5, 1.5, 1, 1, options), DataError);
}

TEST(SampleBinning, PrintsItself) {
  std::ostringstream os;
  SampleBinningOptions options;
  options.num_segments = 2;
  os << BinSamples(Constant(3, 3, 1, 1.0f), 1.5, 1.5, 1, 1, options) << " " << options;
  EXPECT_NE(os.str().find("BinnedSamples{8 samples x 1 channels of 9 pixels"), std::string::npos)
      << os.str();
  EXPECT_NE(os.str().find("per segment 4 4}"), std::string::npos) << os.str();
  EXPECT_NE(os.str().find("SampleBinningOptions{pixel_pitch_mm=0.1"), std::string::npos)
      << os.str();
}

}  // namespace
}  // namespace lucent
