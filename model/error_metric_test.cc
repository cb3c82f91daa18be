#include "model/error_metric.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <sstream>
#include <stdexcept>
#include <vector>

namespace lucent {
namespace {

const double kNaN = std::numeric_limits<double>::quiet_NaN();
const double kInf = std::numeric_limits<double>::infinity();

TEST(LogError, ConstantFactorGivesItsLog) {
  // The header's worked example: 4 % too bright everywhere.
  std::vector<double> measured, predicted;
  for (int i = 0; i < 50; ++i) {
    measured.push_back(std::exp(-0.2 * i));
    predicted.push_back(1.04 * measured.back());
  }
  const LogError e = ComputeLogError(predicted.data(), measured.data(), 50);
  EXPECT_NEAR(e.log_error, std::log(1.04), 1e-14) << e;
  EXPECT_NEAR(e.log_error, 0.0392, 1e-4);
  EXPECT_EQ(e.num_valid, 50);
  EXPECT_EQ(e.num_skipped, 0);
  // 4 % too dark is as bad as 1/1.04 too bright, not as 4 % too bright.
  for (double& p : predicted) p /= 1.04 * 1.04;
  EXPECT_NEAR(
      ComputeLogError(predicted.data(), measured.data(), 50).log_error, std::log(1.04), 1e-14);
}

TEST(LogError, HandComputedMixedErrors) {
  // E = 2, 1/2, 1: (ln E)^2 = (ln 2)^2, (ln 2)^2, 0, so logE = ln 2 sqrt(2/3) = 0.565952.
  const double measured[] = {1.0, 4.0, 0.3};
  const double predicted[] = {2.0, 2.0, 0.3};
  const LogError e = ComputeLogError(predicted, measured, 3);
  EXPECT_NEAR(e.log_error, std::log(2.0) * std::sqrt(2.0 / 3.0), 1e-15) << e;
  EXPECT_NEAR(e.log_error, 0.565952, 1e-6);
}

TEST(LogError, PerfectModelGivesZero) {
  const double values[] = {1e-6, 0.5, 3.0, 1e4};
  const LogError e = ComputeLogError(values, values, 4);
  EXPECT_EQ(e.log_error, 0.0) << e;
  EXPECT_EQ(e.num_valid, 4);
  EXPECT_DOUBLE_EQ(PointwiseError(1.5, 1.5), 1.0);
  EXPECT_DOUBLE_EQ(PointwiseError(1.04, 1.0), 1.04);
}

TEST(LogError, InvalidPairsAreSkippedAndCounted) {
  // Two valid pairs with E = 1.1; the other six must not change that.
  const double measured[] = {1.0, 2.0, 0.0, -1.0, kNaN, 1.0, 1.0, kInf};
  const double predicted[] = {1.1, 2.2, 1.0, 1.0, 1.0, 0.0, -kInf, 1.0};
  const LogError e = ComputeLogError(predicted, measured, 8);
  EXPECT_NEAR(e.log_error, std::log(1.1), 1e-15) << e;
  EXPECT_EQ(e.num_valid, 2);
  EXPECT_EQ(e.num_skipped, 6);
  const LogError none = ComputeLogError(predicted + 2, measured + 2, 6);
  EXPECT_TRUE(std::isnan(none.log_error)) << none;
  EXPECT_EQ(none.num_valid, 0);
  EXPECT_EQ(none.num_skipped, 6);
  // A ratio that overflows a double still has a finite log error.
  const double big[] = {1e300}, small[] = {1e-300};
  EXPECT_NEAR(ComputeLogError(big, small, 1).log_error, 600 * std::log(10.0), 1e-9);
}

// A lit point with two channels and four direction segments (Eq. 5) and its samples.
struct LitPoint {
  PointModel model;
  PointSamples samples;
  std::vector<double> rho;
};

LitPoint MakeLitPoint(double factor_ch0, double factor_ch1) {
  LitPoint p;
  p.model.num_segments = 4;
  p.model.num_channels = 2;
  p.model.shared_falloff = true;
  p.model.channel_scale = {1.0, 0.6};
  for (int l = 0; l < 4; ++l) p.model.profiles.push_back(ExpProfile{{2.0 + l, 0.5}, {6.0, 1.0}});
  p.samples.num_channels = 2;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> r(0.05, 3.0), theta(0.0, kTwoPi), rho(0.5, 1.5);
  for (int i = 0; i < 200; ++i) {
    p.samples.r_mm.push_back(r(rng));
    p.samples.theta.push_back(theta(rng));
    for (int ch = 0; ch < 2; ++ch) {
      p.rho.push_back(rho(rng));
      const double sd = p.rho.back() * p.model.Eval(ch, p.samples.r_mm[i], p.samples.theta[i]);
      // E = rho Rd / s = factor.
      p.samples.value.push_back(sd / (ch == 0 ? factor_ch0 : factor_ch1));
    }
  }
  return p;
}

TEST(LogError, PointModelAndSamplesPerChannel) {
  const LitPoint p = MakeLitPoint(/*factor_ch0=*/1.04, /*factor_ch1=*/1.0);
  const std::vector<LogError> e = ComputeLogError(p.model, p.samples, p.rho.data());
  ASSERT_EQ(e.size(), 2u);
  EXPECT_NEAR(e[0].log_error, std::log(1.04), 1e-12) << e[0];
  EXPECT_NEAR(e[1].log_error, 0.0, 1e-12) << e[1];
  EXPECT_EQ(e[0].num_valid, 200);
  // Without the texture the rho variation (0.5..1.5) shows up as error.
  const std::vector<LogError> no_rho = ComputeLogError(p.model, p.samples);
  EXPECT_GT(no_rho[1].log_error, 0.1) << no_rho[1];
}

TEST(LogError, PointModelSkipsBadSamplesAndRejectsMismatches) {
  LitPoint p = MakeLitPoint(1.1, 1.1);
  p.samples.value[0] = 0.0;   // sample 0, channel 0
  p.samples.value[3] = kNaN;  // sample 1, channel 1
  p.samples.r_mm[2] = kNaN;   // sample 2, both channels
  const std::vector<LogError> e = ComputeLogError(p.model, p.samples, p.rho.data());
  EXPECT_NEAR(e[0].log_error, std::log(1.1), 1e-12);
  EXPECT_EQ(e[0].num_skipped, 2) << e[0];
  EXPECT_EQ(e[1].num_skipped, 2) << e[1];
  EXPECT_EQ(e[0].num_valid, 198);

  PointSamples no_theta = p.samples;
  no_theta.theta.clear();  // an anisotropic model needs directions
  EXPECT_THROW(ComputeLogError(p.model, no_theta), std::invalid_argument);
  PointSamples one_channel = p.samples;
  one_channel.num_channels = 1;
  EXPECT_THROW(ComputeLogError(p.model, one_channel), std::invalid_argument);
  PointSamples short_values = p.samples;
  short_values.value.pop_back();
  EXPECT_THROW(ComputeLogError(p.model, short_values), std::invalid_argument);
  PointModel missing_profile = p.model;
  missing_profile.profiles.pop_back();
  EXPECT_THROW(ComputeLogError(missing_profile, p.samples), std::invalid_argument);
}

TEST(LogErrorSummary, MeanMinMaxAndIgnoredNaN) {
  LogErrorSummary summary;
  EXPECT_TRUE(std::isnan(summary.mean()));
  EXPECT_TRUE(std::isnan(summary.min()));
  summary.Add(0.1);
  summary.Add(kNaN);
  summary.Add(0.3);
  summary.Add(0.2);
  EXPECT_NEAR(summary.mean(), 0.2, 1e-15) << summary;
  EXPECT_EQ(summary.min(), 0.1);
  EXPECT_EQ(summary.max(), 0.3);
  EXPECT_EQ(summary.count(), 3);
  EXPECT_EQ(summary.num_nan(), 1);

  LogErrorSummary other;
  other.Add(1.0);
  other.Add(kNaN);
  summary.Merge(other);
  EXPECT_NEAR(summary.mean(), 1.6 / 4, 1e-15) << summary;
  EXPECT_EQ(summary.max(), 1.0);
  EXPECT_EQ(summary.count(), 4);
  EXPECT_EQ(summary.num_nan(), 2);
  // Merging an empty summary changes nothing.
  summary.Merge(LogErrorSummary{});
  EXPECT_EQ(summary.min(), 0.1);
  EXPECT_EQ(summary.count(), 4);
}

// A W x H single-channel frame pair: truth = 10 exp(-0.5 distance to the spot), prediction
// 1.1 x truth.
struct FramePair {
  int width = 8;
  int height = 6;
  std::vector<double> truth, predicted;
  double& Truth(int c, int r) { return truth[r * width + c]; }
  double& Predicted(int c, int r) { return predicted[r * width + c]; }
};

FramePair MakeFrames(double spot_x, double spot_y) {
  FramePair f;
  for (int r = 0; r < f.height; ++r)
    for (int c = 0; c < f.width; ++c) {
      const double t = 10.0 * std::exp(-0.5 * std::hypot(c + 0.5 - spot_x, r + 0.5 - spot_y));
      f.truth.push_back(t);
      f.predicted.push_back(1.1 * t);
    }
  return f;
}

HeldOutError HeldOut(const FramePair& f, double x, double y, const HeldOutOptions& options) {
  return ComputeHeldOutError(
      f.predicted.data(), f.truth.data(), f.width, f.height, 1, x, y, options);
}

TEST(HeldOutError, ConstantFactorAndSubPixelSpotMask) {
  // Spot at (3.3, 2.7): the pixel centres closer than 1.5 px are, by hand, (c, r) = (2, 1),
  // (2, 2), (2, 3), (3, 1), (3, 2), (3, 3), (4, 2), (4, 3); (4, 1) is 1.70 px away.
  FramePair f = MakeFrames(3.3, 2.7);
  const int near[][2] = {{2, 1}, {2, 2}, {2, 3}, {3, 1}, {3, 2}, {3, 3}, {4, 2}, {4, 3}};
  for (const auto& p : near) f.Predicted(p[0], p[1]) = 1e3;  // would dominate the RMS
  const HeldOutOptions options{/*noise_floor=*/0.0, /*saturation=*/kInf};
  const HeldOutError e = HeldOut(f, 3.3, 2.7, options);
  EXPECT_NEAR(e.overall.log_rms, std::log(1.1), 1e-14) << e;
  EXPECT_EQ(e.overall.num_near_spot, 8);
  EXPECT_EQ(e.overall.num_scored, 8 * 6 - 8);
  ASSERT_EQ(e.channel.size(), 1u);
  EXPECT_EQ(e.channel[0].log_rms, e.overall.log_rms);

  // (4, 1) is outside the mask: spoiling it changes the answer.
  f.Predicted(4, 1) = 1e3;
  EXPECT_GT(HeldOut(f, 3.3, 2.7, options).overall.log_rms, 0.5);
  // The spot snapped to the centre of its pixel, (3.5, 2.5), masks the full 3 x 3 block and so
  // hides (4, 1): the sub-pixel position decides what is scored.
  const HeldOutError snapped = HeldOut(f, 3.5, 2.5, options);
  EXPECT_EQ(snapped.overall.num_near_spot, 9) << snapped;
  EXPECT_NEAR(snapped.overall.log_rms, std::log(1.1), 1e-14);
}

TEST(HeldOutError, MaskBoundaryIsAtLeastOneAndAHalfPixels) {
  // Spot at (2.0, 2.5): the centre of pixel (3, 2) is exactly 1.5 px away and is scored; that of
  // (2, 3) is 1.12 px away and is not.
  FramePair f = MakeFrames(2.0, 2.5);
  const HeldOutOptions options{/*noise_floor=*/0.0, /*saturation=*/kInf};
  const HeldOutError base = HeldOut(f, 2.0, 2.5, options);
  EXPECT_NEAR(base.overall.log_rms, std::log(1.1), 1e-14) << base;
  FramePair at_boundary = f;
  at_boundary.Predicted(3, 2) = at_boundary.Truth(3, 2);
  const HeldOutError scored = HeldOut(at_boundary, 2.0, 2.5, options);
  EXPECT_EQ(scored.overall.num_scored, base.overall.num_scored);
  EXPECT_LT(scored.overall.log_rms, base.overall.log_rms - 1e-4) << scored;
  FramePair inside = f;
  inside.Predicted(2, 3) = inside.Truth(2, 3);
  EXPECT_EQ(HeldOut(inside, 2.0, 2.5, options).overall.log_rms, base.overall.log_rms);
  // Moving the spot by a fraction of a pixel moves the mask: at (2.01, 2.5) pixel (3, 2) is
  // 1.49 px away and no longer scored.
  const HeldOutError moved = HeldOut(at_boundary, 2.01, 2.5, options);
  EXPECT_EQ(moved.overall.num_near_spot, base.overall.num_near_spot + 1) << moved;
}

TEST(HeldOutError, NoiseFloorMask) {
  FramePair f = MakeFrames(0.5, 0.5);
  // 3 noise floors = 0.375 exactly in binary, so the boundary case below is exact.
  const HeldOutOptions options{/*noise_floor=*/0.125, /*saturation=*/kInf};
  // Pixel (7, 5) just below 3 noise floors, with a prediction that is far off.
  f.Truth(7, 5) = 0.374;
  f.Predicted(7, 5) = 5.0;
  const HeldOutError below = HeldOut(f, 0.5, 0.5, options);
  EXPECT_NEAR(below.overall.log_rms, std::log(1.1), 1e-14) << below;
  const int64_t floor_count = below.overall.num_below_floor;
  EXPECT_GE(floor_count, 1);
  // At exactly 3 noise floors it is scored and changes the answer.
  f.Truth(7, 5) = 0.375;
  const HeldOutError at = HeldOut(f, 0.5, 0.5, options);
  EXPECT_EQ(at.overall.num_below_floor, floor_count - 1) << at;
  EXPECT_GT(at.overall.log_rms, 0.3);
  // With no noise floor every positive truth is scored.
  const HeldOutError no_floor = HeldOut(f, 0.5, 0.5, HeldOutOptions{});
  EXPECT_EQ(no_floor.overall.num_below_floor, 0) << no_floor;
  EXPECT_EQ(no_floor.overall.num_scored, at.overall.num_scored + floor_count - 1);
}

TEST(HeldOutError, SaturationMask) {
  FramePair f = MakeFrames(0.5, 0.5);
  const HeldOutOptions options{/*noise_floor=*/0.0, /*saturation=*/50.0};
  // Pixel (6, 4) saturated in the truth; the model predicts the unclipped value.
  f.Truth(6, 4) = 50.0;
  f.Predicted(6, 4) = 500.0;
  const HeldOutError saturated = HeldOut(f, 0.5, 0.5, options);
  EXPECT_NEAR(saturated.overall.log_rms, std::log(1.1), 1e-14) << saturated;
  EXPECT_EQ(saturated.overall.num_saturated, 1);
  // Just below saturation the pixel is scored and changes the answer.
  f.Truth(6, 4) = 49.99;
  const HeldOutError scored = HeldOut(f, 0.5, 0.5, options);
  EXPECT_EQ(scored.overall.num_saturated, 0) << scored;
  EXPECT_GT(scored.overall.log_rms, 0.3);
}

TEST(HeldOutError, BadPredictionsArePenalisedNotDropped) {
  // Four scored pixels: exact, exact, prediction -1, prediction NaN; plus a NaN truth.
  const double truth[] = {1.0, 2.0, 3.0, 4.0, kNaN};
  const double predicted[] = {1.0, 2.0, -1.0, kNaN, 1.0};
  const HeldOutOptions options{};
  // Spot far away so no pixel is masked by distance.
  const HeldOutError e = ComputeHeldOutError(predicted, truth, 5, 1, 1, 100.0, 100.0, options);
  EXPECT_EQ(e.overall.num_scored, 4) << e;
  EXPECT_EQ(e.overall.num_bad_prediction, 2);
  EXPECT_EQ(e.overall.num_invalid_truth, 1);
  EXPECT_NEAR(e.overall.log_rms, kBadPredictionLogError * std::sqrt(2.0 / 4.0), 1e-12);
  EXPECT_NEAR(kBadPredictionLogError, std::log(1e4), 1e-15);
  // Zero and infinite predictions are bad too.
  const double zero_inf[] = {0.0, kInf, 3.0, 4.0, 1.0};
  EXPECT_EQ(ComputeHeldOutError(zero_inf, truth, 5, 1, 1, 100.0, 100.0, options)
                .overall.num_bad_prediction,
            2);
}

TEST(HeldOutError, ChannelsAndOverallAndFloatFrames) {
  // Two channels, 3 x 2 pixels: channel 0 is 10 % high, channel 1 20 % low.
  const int w = 3, h = 2;
  std::vector<double> truth, predicted;
  std::vector<float> truth_f, predicted_f;
  for (int i = 0; i < w * h; ++i) {
    for (int ch = 0; ch < 2; ++ch) {
      const double t = 1.0 + i + ch;
      truth.push_back(t);
      predicted.push_back((ch == 0 ? 1.1 : 0.8) * t);
      truth_f.push_back(static_cast<float>(truth.back()));
      predicted_f.push_back(static_cast<float>(predicted.back()));
    }
  }
  const HeldOutOptions options{};
  const HeldOutError e =
      ComputeHeldOutError(predicted.data(), truth.data(), w, h, 2, -5.0, -5.0, options);
  ASSERT_EQ(e.channel.size(), 2u) << e;
  EXPECT_NEAR(e.channel[0].log_rms, std::log(1.1), 1e-14);
  EXPECT_NEAR(e.channel[1].log_rms, -std::log(0.8), 1e-14);
  const double l0 = std::log(1.1), l1 = std::log(0.8);
  EXPECT_NEAR(e.overall.log_rms, std::sqrt((l0 * l0 + l1 * l1) / 2), 1e-14);
  EXPECT_EQ(e.overall.num_scored, 12);
  const HeldOutError ef =
      ComputeHeldOutError(predicted_f.data(), truth_f.data(), w, h, 2, -5.0, -5.0, options);
  EXPECT_NEAR(ef.overall.log_rms, e.overall.log_rms, 1e-6) << ef;
}

TEST(HeldOutError, BadArgumentsThrowAndBadOptionsFailCheck) {
  struct Case {
    HeldOutOptions options;
    const char* reason;
  };
  for (const Case& c : {Case{{/*noise_floor=*/-1.0, /*saturation=*/kInf}, "noise_floor"},
                        Case{{/*noise_floor=*/kNaN, /*saturation=*/kInf}, "noise_floor"},
                        Case{{/*noise_floor=*/1.0, /*saturation=*/3.0}, "saturation"},
                        Case{{/*noise_floor=*/0.0, /*saturation=*/kNaN}, "saturation"},
                        Case{{/*noise_floor=*/0.0, /*saturation=*/0.0}, "saturation"}}) {
    std::string why;
    EXPECT_FALSE(c.options.Check(&why)) << c.options;
    EXPECT_NE(why.find(c.reason), std::string::npos) << c.options << ": " << why;
    const double v[] = {1.0};
    EXPECT_THROW(ComputeHeldOutError(v, v, 1, 1, 1, 0.0, 0.0, c.options), std::invalid_argument);
  }
  std::string why;
  EXPECT_TRUE((HeldOutOptions{/*noise_floor=*/0.01, /*saturation=*/100.0}.Check(&why))) << why;
  const double v[] = {1.0};
  EXPECT_THROW(ComputeHeldOutError(v, v, 1, 1, 1, kNaN, 0.0, HeldOutOptions{}),
               std::invalid_argument);
  EXPECT_THROW(ComputeHeldOutError(v, v, 1, 1, 0, 0.0, 0.0, HeldOutOptions{}),
               std::invalid_argument);
}

TEST(ErrorMetric, ValueTypesPrintThemselves) {
  std::ostringstream os;
  os << LogError{} << " " << LogErrorSummary{} << " " << HeldOutOptions{} << " " << HeldOutError{};
  EXPECT_NE(os.str().find("LogError{logE=nan"), std::string::npos) << os.str();
  EXPECT_NE(os.str().find("points=0"), std::string::npos) << os.str();
  EXPECT_NE(os.str().find("saturation=inf"), std::string::npos) << os.str();
  EXPECT_NE(os.str().find("HeldOutError{overall=HeldOutChannelError{"), std::string::npos)
      << os.str();
}

}  // namespace
}  // namespace lucent
