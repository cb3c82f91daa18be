#include "model/exp_profile.h"

#include "model/exp_batch.h"

#include <gtest/gtest.h>

#include <random>
#include <stdexcept>

namespace lucent {
namespace {

TEST(ExpProfile, WorkedExample) {
  const ExpProfile p{{2.0, 1.0}, {3.0, 0.5}};
  EXPECT_NEAR(p.Eval(1.0), 2 * std::exp(-3.0) + std::exp(-0.5), 1e-15);
  EXPECT_NEAR(p.Eval(1.0), 0.7061, 1e-4);
  EXPECT_NEAR(p.LogEval(1.0), std::log(p.Eval(1.0)), 1e-14);
  EXPECT_TRUE(p.IsValid());
}

TEST(ExpProfile, LogEvalWithCachedLogCoefficientsIsLogEval) {
  const ExpProfile p{{2.0, 0.3, 1e-4}, {9.0, 2.5, 0.4}};
  const std::vector<double> log_c = p.LogCoefficients();
  for (double r : {0.0, 0.3, 2.0, 40.0}) EXPECT_EQ(p.LogEval(r, log_c), p.LogEval(r)) << r;
}

TEST(ExpProfile, LogEvalDoesNotUnderflow) {
  const ExpProfile p{{1e-8, 1e-12}, {50.0, 40.0}};
  // exp(-40 * 30) underflows to 0 in double; the log form stays finite.
  EXPECT_EQ(p.Eval(30.0), 0.0);
  EXPECT_NEAR(p.LogEval(30.0), std::log(1e-12) - 40.0 * 30.0, 1e-9);
}

TEST(ExpProfile, InvalidProfilesAreRecognised) {
  EXPECT_FALSE((ExpProfile{{1.0, 1.0}, {1.0, 2.0}}.IsValid()));  // not decreasing
  EXPECT_FALSE((ExpProfile{{-1.0}, {1.0}}.IsValid()));
  EXPECT_FALSE((ExpProfile{{1.0}, {0.0}}.IsValid()));
  EXPECT_FALSE((ExpProfile{{}, {}}.IsValid()));
}

TEST(DirectionAngle, FollowsPixelAxes) {
  EXPECT_DOUBLE_EQ(DirectionAngle(1, 0), 0.0);
  EXPECT_DOUBLE_EQ(DirectionAngle(0, 1), kTwoPi / 4);  // y down: "below" is a quarter turn
  EXPECT_DOUBLE_EQ(DirectionAngle(-1, 0), kTwoPi / 2);
  EXPECT_DOUBLE_EQ(DirectionAngle(0, -1), 3 * kTwoPi / 4);
  EXPECT_GE(DirectionAngle(1, -1e-300), 0.0);
  EXPECT_LT(DirectionAngle(1, -1e-300), kTwoPi);
}

TEST(HatWeights, SumToOneAndPeakAtCentres) {
  for (int L : {1, 2, 4, 8, 16}) {
    for (int i = 0; i < 1000; ++i) {
      const double theta = kTwoPi * i / 1000.0;
      double sum = 0.0;
      for (int l = 0; l < L; ++l) {
        const double w = HatWeight(theta, l, L);
        EXPECT_GE(w, 0.0);
        EXPECT_LE(w, 1.0);
        sum += w;
      }
      EXPECT_NEAR(sum, 1.0, 1e-12) << "L=" << L << " theta=" << theta;
    }
    for (int l = 0; l < L; ++l) EXPECT_NEAR(HatWeight(kTwoPi * l / L, l, L), 1.0, 1e-12);
  }
  // Half-way between centres 0 and 1 of L = 8 both weigh 1/2; segment 2 weighs nothing.
  EXPECT_NEAR(HatWeight(kTwoPi / 16, 0, 8), 0.5, 1e-12);
  EXPECT_NEAR(HatWeight(kTwoPi / 16, 1, 8), 0.5, 1e-12);
  EXPECT_EQ(HatWeight(kTwoPi / 16, 2, 8), 0.0);
  // The last segment wraps to segment 0.
  EXPECT_NEAR(HatWeight(kTwoPi * 15 / 16, 7, 8), 0.5, 1e-12);
  EXPECT_NEAR(HatWeight(kTwoPi * 15 / 16, 0, 8), 0.5, 1e-12);
}

TEST(PointModel, SharedFalloffScalesChannelsAndBlendsSegments) {
  PointModel m;
  m.num_segments = 4;
  m.num_channels = 3;
  m.shared_falloff = true;
  m.channel_scale = {1.0, 0.5, 0.25};
  for (int l = 0; l < 4; ++l) m.profiles.push_back(ExpProfile{{1.0 + l}, {1.0}});
  const double r = 0.7;
  // theta half-way between segments 1 and 2: the mean of profiles 2 and 3.
  const double theta = kTwoPi * 1.5 / 4;
  const double expected = 0.5 * (2.0 + 3.0) * std::exp(-r);
  EXPECT_NEAR(m.Eval(0, r, theta), expected, 1e-14);
  EXPECT_NEAR(m.Eval(1, r, theta), 0.5 * expected, 1e-14);
  EXPECT_NEAR(m.Eval(2, r, theta), 0.25 * expected, 1e-14);
}

TEST(ExpBatch, EqualsThePerSampleModelToRounding) {
  // Random per-channel and shared-fall-off models of 1, 8 and 12 segments with 1-4 terms, at
  // random samples (directions beyond [0, 2 pi) and on segment centres included).
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int L : {1, 8, 12}) {
    for (bool shared : {false, true}) {
      PointModel model;
      model.num_segments = L;
      model.num_channels = 3;
      model.shared_falloff = shared;
      model.channel_scale =
          shared ? std::vector<double>{0.7, 1.0, 1.9} : std::vector<double>{1, 1, 1};
      for (int k = 0; k < (shared ? L : 3 * L); ++k) {
        ExpProfile p;
        const int terms = 1 + k % kMaxTerms;
        double d = 20.0;
        for (int t = 0; t < terms; ++t) {
          p.c.push_back(std::exp(8.0 * unit(rng) - 4.0));
          p.falloff_per_mm.push_back(d *= 0.2 + 0.7 * unit(rng));
        }
        model.profiles.push_back(p);
      }
      std::vector<double> r, theta;
      for (int i = 0; i < 500; ++i) {
        r.push_back(i == 0 ? 0.0 : 6.0 * unit(rng));
        theta.push_back(i % 7 == 0 ? kTwoPi * (i % L) / L : 15.0 * unit(rng) - 5.0);
      }
      const SegmentRows rows(r.data(), theta.data(), static_cast<int>(r.size()), L);
      std::vector<double> rd(r.size() * 3);
      EvalPointModel(model, rows, rd.data());
      for (size_t i = 0; i < r.size(); ++i)
        for (int ch = 0; ch < 3; ++ch) {
          const double expected = model.Eval(ch, r[i], theta[i]);
          EXPECT_NEAR(rd[i * 3 + ch], expected, 1e-14 * std::abs(expected))
              << "L " << L << ", shared " << shared << ", sample " << i << ", channel " << ch;
        }
    }
  }
  // A profile that underflows at a sample is 0 there (a prediction the error metric skips), not
  // Eigen's smallest normal double: c = 1e17, d = 300 / mm at 3 mm is e^-900 c.
  const ExpProfile fast{{1e17}, {300.0}};
  const std::vector<double> far_r{0.1, 2.3, 3.0}, far_theta{0.0, 0.0, 0.0};
  const SegmentRows far_rows(far_r.data(), far_theta.data(), 3, 1);
  Eigen::ArrayXd far_rd;
  EvalProfileSet(std::span<const ExpProfile>(&fast, 1), far_rows, &far_rd);
  EXPECT_NEAR(far_rd[0], fast.Eval(0.1), 1e-14 * fast.Eval(0.1));
  EXPECT_NEAR(far_rd[1], fast.Eval(2.3), 1e-14 * fast.Eval(2.3));  // 1e17 e^-690 = 5e-283
  EXPECT_EQ(far_rd[2], 0.0);
  EXPECT_EQ(fast.Eval(3.0), 0.0);
  // Profiles of another L than the rows' are refused.
  const std::vector<double> r{1.0}, theta{0.5};
  const SegmentRows rows(r.data(), theta.data(), 1, 8);
  Eigen::ArrayXd out;
  const std::vector<ExpProfile> one{ExpProfile{{1.0}, {1.0}}};
  EXPECT_THROW(EvalProfileSet(one, rows, &out), std::invalid_argument);
}

}  // namespace
}  // namespace lucent
