#include "model/texture.h"

#include "model/exp_profile.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>
#include <stdexcept>
#include <vector>

namespace lucent {
namespace {

// One sample of the synthetic sweep: exit pixel, channel, measured s and predicted Rd.
struct Sample {
  int pixel;
  int channel;
  double measured;
  double rd;
};

// A small synthetic sweep: a known rho map, a known isotropic model and every pixel lit once.
struct Sweep {
  int width = 16;
  int height = 12;
  int channels = 3;
  double pixel_pitch_mm = 0.1;
  // t2 and t1 of Eq. 6 in frame units.
  TextureOptions options{/*max_value=*/3.0, /*min_value=*/0.15};
  std::vector<double> rho;  // (y * width + x) * channels + ch
  PointModel model;
  std::vector<Sample> samples;
  // Samples whose measurement lies inside the window (t2, t1).
  int64_t num_in_window = 0;
};

// Builds the sweep of s = rho Rd (times (1 + noise_sigma N(0, 1)) when noise_sigma > 0); samples
// at or above t1 are clipped to t1 (saturation) and samples at or below t2 replaced by noise in
// [0, t2], so both carry wrong values that Eq. 6 must exclude.
Sweep MakeSweep(double noise_sigma, uint32_t seed) {
  Sweep sweep;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> rho_dist(0.5, 1.5);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::uniform_real_distribution<double> floor_noise(0.0, sweep.options.min_value);
  sweep.rho.resize(static_cast<size_t>(sweep.width) * sweep.height * sweep.channels);
  for (double& v : sweep.rho) v = rho_dist(rng);
  sweep.model = MakeIsotropicModel({ExpProfile{{5.0, 1.0}, {8.0, 1.5}},
                                    ExpProfile{{4.0, 0.8}, {10.0, 1.2}},
                                    ExpProfile{{6.0, 1.2}, {6.0, 1.8}}});
  const int num_pixels = sweep.width * sweep.height;
  for (int lit = 0; lit < num_pixels; ++lit) {
    const double xi = lit % sweep.width, yi = lit / sweep.width;
    for (int p = 0; p < num_pixels; ++p) {
      const double dx = p % sweep.width - xi, dy = p / sweep.width - yi;
      const double r_mm = std::hypot(dx, dy) * sweep.pixel_pitch_mm;
      for (int ch = 0; ch < sweep.channels; ++ch) {
        const double rd = sweep.model.Eval(ch, r_mm, DirectionAngle(dx, dy));
        double s = sweep.rho[static_cast<size_t>(p) * sweep.channels + ch] * rd;
        if (noise_sigma > 0.0) s *= 1.0 + noise_sigma * noise(rng);
        if (s >= sweep.options.max_value) {
          s = sweep.options.max_value;
        } else if (s <= sweep.options.min_value) {
          s = floor_noise(rng);
        } else {
          ++sweep.num_in_window;
        }
        sweep.samples.push_back({p, ch, s, rd});
      }
    }
  }
  return sweep;
}

TextureMap Estimate(const Sweep& sweep,
                    const std::vector<Sample>& samples,
                    const TextureOptions& options) {
  TextureEstimator estimator(sweep.width, sweep.height, sweep.channels, options);
  for (const Sample& s : samples) estimator.Add(s.pixel, s.channel, s.measured, s.rd);
  return estimator.Finalize();
}

double MaxRelError(const TextureMap& map, const std::vector<double>& rho) {
  double worst = 0.0;
  for (size_t i = 0; i < rho.size(); ++i)
    worst = std::max(worst, std::abs(map.rho[i] - rho[i]) / rho[i]);
  return worst;
}

TEST(Texture, ModulatedRdIsEq2) {
  EXPECT_DOUBLE_EQ(ModulatedRd(1.25, 0.4), 0.5);
  EXPECT_DOUBLE_EQ(ModulatedRd(1.0, 0.7061), 0.7061);
}

TEST(Texture, WorkedExample) {
  TextureEstimator estimator(1, 1, 1, TextureOptions{/*max_value=*/10.0, /*min_value=*/0.1});
  EXPECT_TRUE(estimator.Add(0, 0, 2.0, 1.0));
  EXPECT_TRUE(estimator.Add(0, 0, 3.0, 2.0));
  EXPECT_FALSE(estimator.Add(0, 0, 20.0, 4.0));  // above t1
  EXPECT_FALSE(estimator.Add(0, 0, 0.05, 0.1));  // below t2
  const TextureMap map = estimator.Finalize();
  EXPECT_DOUBLE_EQ(map.Rho(0, 0, 0), 1.75) << map;
  EXPECT_EQ(map.Count(0, 0, 0), 2);
  EXPECT_EQ(map.num_empty, 0);
  EXPECT_EQ(estimator.counters().accepted, 2) << estimator.counters();
  EXPECT_EQ(estimator.counters().outside_window, 2);
}

TEST(Texture, WindowBoundsAreStrict) {
  // Eq. 6: t1 > s > t2, so samples exactly at either bound are excluded.
  TextureEstimator estimator(1, 1, 1, TextureOptions{/*max_value=*/2.0, /*min_value=*/0.5});
  EXPECT_FALSE(estimator.Add(0, 0, 2.0, 1.0));
  EXPECT_FALSE(estimator.Add(0, 0, 0.5, 1.0));
  EXPECT_TRUE(estimator.Add(0, 0, 1.999, 1.0));
  EXPECT_TRUE(estimator.Add(0, 0, 0.501, 1.0));
  EXPECT_DOUBLE_EQ(estimator.Finalize().Rho(0, 0, 0), (1.999 + 0.501) / 2);
}

TEST(Texture, RecoversKnownTextureWithoutNoise) {
  const Sweep sweep = MakeSweep(/*noise_sigma=*/0.0, /*seed=*/1);
  const TextureMap map = Estimate(sweep, sweep.samples, sweep.options);
  EXPECT_EQ(map.num_empty, 0) << map;
  EXPECT_LT(MaxRelError(map, sweep.rho), /*max_rel_error=*/1e-12) << map;
  int64_t total = 0;
  for (int c : map.count) total += c;
  EXPECT_EQ(total, sweep.num_in_window);
  // The wrong values exist and would spoil the estimate if they were not excluded.
  ASSERT_LT(sweep.num_in_window, static_cast<int64_t>(sweep.samples.size()));
  const TextureMap naive =
      Estimate(sweep, sweep.samples, TextureOptions{/*max_value=*/1e300, /*min_value=*/0.0});
  EXPECT_GT(MaxRelError(naive, sweep.rho), 0.1) << naive;
}

TEST(Texture, RecoversKnownTextureWithNoise) {
  for (uint32_t seed : {2u, 3u, 4u}) {
    const Sweep sweep = MakeSweep(/*noise_sigma=*/0.05, seed);
    const TextureMap map = Estimate(sweep, sweep.samples, sweep.options);
    EXPECT_EQ(map.num_empty, 0) << map;
    int min_count = map.count[0];
    for (int c : map.count) min_count = std::min(min_count, c);
    EXPECT_GE(min_count, 20) << "too few samples per pixel for the tolerance below";
    EXPECT_LT(MaxRelError(map, sweep.rho), /*max_rel_error=*/0.03) << "seed " << seed;
    const TextureMap naive =
        Estimate(sweep, sweep.samples, TextureOptions{/*max_value=*/1e300, /*min_value=*/0.0});
    EXPECT_GT(MaxRelError(naive, sweep.rho), 0.1) << "seed " << seed;
  }
}

TEST(Texture, ResultIsExactlyIndependentOfOrderAndMerging) {
  const Sweep sweep = MakeSweep(/*noise_sigma=*/0.05, /*seed=*/5);
  // Ratios over many magnitudes make a plain double sum order-dependent.
  std::vector<Sample> samples = sweep.samples;
  std::mt19937 rng(6);
  std::uniform_real_distribution<double> log_scale(-8.0, 8.0);
  const int num_pixels = sweep.width * sweep.height;
  for (int i = 0; i < 20000; ++i) {
    const int p = static_cast<int>(rng() % num_pixels);
    samples.push_back({p, 0, 1.0, std::exp(log_scale(rng))});
  }
  const TextureOptions window{/*max_value=*/3.0, /*min_value=*/1e-9};
  const TextureMap reference = Estimate(sweep, samples, window);

  std::vector<Sample> shuffled = samples;
  std::shuffle(shuffled.begin(), shuffled.end(), rng);
  const TextureMap reordered = Estimate(sweep, shuffled, window);
  EXPECT_EQ(reordered.count, reference.count);
  EXPECT_EQ(reordered.rho, reference.rho);  // bit for bit

  // Three partial estimators merged in either order give the same bits too.
  std::vector<TextureEstimator> parts(
      3, TextureEstimator(sweep.width, sweep.height, sweep.channels, window));
  for (size_t i = 0; i < shuffled.size(); ++i) {
    const Sample& s = shuffled[i];
    parts[i % 3].Add(s.pixel, s.channel, s.measured, s.rd);
  }
  TextureEstimator forward = parts[0];
  forward.Merge(parts[1]);
  forward.Merge(parts[2]);
  TextureEstimator backward = parts[2];
  backward.Merge(parts[1]);
  backward.Merge(parts[0]);
  EXPECT_EQ(forward.Finalize().rho, reference.rho);
  EXPECT_EQ(backward.Finalize().rho, reference.rho);
  int64_t total = 0;
  for (int c : reference.count) total += c;
  EXPECT_EQ(forward.counters().accepted, total) << forward.counters();

  // The data does separate the two: naive double sums in the two orders differ somewhere.
  auto naive = [&](const std::vector<Sample>& order) {
    std::vector<double> sum(reference.rho.size(), 0.0);
    for (const Sample& s : order)
      if (s.measured > window.min_value && s.measured < window.max_value)
        sum[static_cast<size_t>(s.pixel) * sweep.channels + s.channel] += s.measured / s.rd;
    return sum;
  };
  EXPECT_NE(naive(samples), naive(shuffled));
}

TEST(Texture, SmallRatiosKeepTheirPrecision) {
  TextureEstimator estimator(1, 1, 1, TextureOptions{});
  // Ratios below 2^-11 are rounded to 2^-64; their relative error stays near double precision.
  estimator.Add(0, 0, 1e-6, 1.0);
  estimator.Add(0, 0, 3e-6, 1.0);
  EXPECT_NEAR(estimator.Finalize().Rho(0, 0, 0), 2e-6, /*max_abs_error=*/1e-19);
}

TEST(Texture, EmptyPixelsGetRhoOneAndCountZero) {
  TextureEstimator estimator(4, 3, 2, TextureOptions{/*max_value=*/10.0, /*min_value=*/0.1});
  estimator.Add(1, 2, 0, 1.5, 1.0);   // pixel (1, 2) channel 0: rho 1.5
  estimator.Add(1, 2, 1, 50.0, 1.0);  // channel 1 only saturated: stays empty
  estimator.Add(3, 0, 1, 0.6, 2.0);   // pixel (3, 0) channel 1: rho 0.3
  estimator.Add(0, 0, 0, 0.01, 1.0);  // below the floor: stays empty
  const TextureMap map = estimator.Finalize();
  EXPECT_EQ(map.num_empty, 4 * 3 * 2 - 2) << map;
  EXPECT_DOUBLE_EQ(map.Rho(1, 2, 0), 1.5);
  EXPECT_EQ(map.Count(1, 2, 0), 1);
  EXPECT_DOUBLE_EQ(map.Rho(3, 0, 1), 0.3);
  EXPECT_EQ(map.Count(3, 0, 1), 1);
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 4; ++x)
      for (int ch = 0; ch < 2; ++ch) {
        if ((x == 1 && y == 2 && ch == 0) || (x == 3 && y == 0 && ch == 1)) continue;
        EXPECT_EQ(map.Rho(x, y, ch), 1.0) << x << "," << y << "," << ch;
        EXPECT_EQ(map.Count(x, y, ch), 0);
      }
}

TEST(Texture, InvalidSamplesAreRejectedAndCounted) {
  TextureEstimator estimator(2, 1, 1, TextureOptions{/*max_value=*/10.0, /*min_value=*/0.1});
  const double nan = std::nan("");
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(estimator.Add(0, 0, nan, 1.0));
  EXPECT_FALSE(estimator.Add(0, 0, 1.0, nan));
  EXPECT_FALSE(estimator.Add(0, 0, 1.0, inf));
  EXPECT_FALSE(estimator.Add(0, 0, 1.0, 0.0));
  EXPECT_FALSE(estimator.Add(0, 0, 1.0, -1.0));
  EXPECT_FALSE(estimator.Add(0, 0, 1.0, 1e-300));  // ratio beyond kMaxTextureRatio
  EXPECT_EQ(estimator.counters().invalid, 6) << estimator.counters();
  EXPECT_EQ(estimator.counters().accepted, 0);
  EXPECT_EQ(estimator.Finalize().num_empty, 2);
  EXPECT_THROW(estimator.Add(2, 0, 1.0, 1.0), std::out_of_range);
  EXPECT_THROW(estimator.Add(-1, 0, 1.0, 1.0), std::out_of_range);
  EXPECT_THROW(estimator.Add(0, 1, 1.0, 1.0), std::out_of_range);     // channel
  EXPECT_THROW(estimator.Add(0, 1, 0, 1.0, 1.0), std::out_of_range);  // row
}

TEST(Texture, BadOptionsFailCheckWithAReason) {
  const double nan = std::nan("");
  const double inf = std::numeric_limits<double>::infinity();
  struct Case {
    TextureOptions options;
    const char* reason;
  };
  for (const Case& c : {Case{{/*max_value=*/1.0, /*min_value=*/1.0}, "below max_value"},
                        Case{{/*max_value=*/1.0, /*min_value=*/2.0}, "below max_value"},
                        Case{{/*max_value=*/1.0, /*min_value=*/-0.1}, ">= 0"},
                        Case{{/*max_value=*/inf, /*min_value=*/0.0}, "finite"},
                        Case{{/*max_value=*/nan, /*min_value=*/0.0}, "finite"},
                        Case{{/*max_value=*/1.0, /*min_value=*/nan}, "finite"}}) {
    std::string why;
    EXPECT_FALSE(c.options.Check(&why)) << c.options;
    EXPECT_NE(why.find(c.reason), std::string::npos) << c.options << ": " << why;
    EXPECT_THROW(TextureEstimator(1, 1, 1, c.options), std::invalid_argument);
  }
  std::string why;
  EXPECT_TRUE(TextureOptions{}.Check(&why)) << why;
  EXPECT_THROW(TextureEstimator(-1, 1, 1, TextureOptions{}), std::invalid_argument);
  EXPECT_THROW(TextureEstimator(1, 1, 0, TextureOptions{}), std::invalid_argument);
}

TEST(Texture, MergeRejectsDifferentGridsAndOptions) {
  TextureEstimator a(2, 2, 1, TextureOptions{});
  EXPECT_THROW(a.Merge(TextureEstimator(2, 3, 1, TextureOptions{})), std::invalid_argument);
  EXPECT_THROW(a.Merge(TextureEstimator(2, 2, 1, TextureOptions{/*max_value=*/5.0})),
               std::invalid_argument);
}

TEST(Texture, ValueTypesPrintThemselves) {
  std::ostringstream os;
  os << TextureOptions{/*max_value=*/3.0, /*min_value=*/0.5} << " " << TextureCounters{} << " "
     << TextureEstimator(2, 2, 1, TextureOptions{}).Finalize();
  EXPECT_NE(os.str().find("t1=max_value=3"), std::string::npos) << os.str();
  EXPECT_NE(os.str().find("accepted=0"), std::string::npos) << os.str();
  EXPECT_NE(os.str().find("2x2x1, empty=4"), std::string::npos) << os.str();
}

}  // namespace
}  // namespace lucent
