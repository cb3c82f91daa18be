#include "nodes/render.h"

#include "model/exp_profile.h"
#include "storage/errors.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

namespace lucent {
namespace {

using ::testing::HasSubstr;

constexpr double kPitchMm = 0.1;

// A field whose every pixel holds the model `model(x, y)`; texture all ones.
template <typename ModelAt>
FittedField MakeField(int width, int height, int channels, const ModelAt& model) {
  FittedField f;
  f.width = width;
  f.height = height;
  f.channels =
      channels == 1 ? std::vector<std::string>{"Y"} : std::vector<std::string>{"R", "G", "B"};
  f.pixel_pitch_mm = kPitchMm;
  f.variant = VariantSpec{"iso", VariantKind::kExponential, 1, false, 3};
  f.points.resize(static_cast<size_t>(width) * height);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      PointResult& r = f.points[y * width + x];
      r.status = PointStatus::kFitted;
      r.model = model(x, y);
    }
  f.texture.width = width;
  f.texture.height = height;
  f.texture.num_channels = channels;
  f.texture.rho.assign(static_cast<size_t>(width) * height * channels, 1.0);
  f.texture.count.assign(f.texture.rho.size(), 1);
  return f;
}

// Every point: Rd = c exp(-d r), d in 1/mm; one channel.
FittedField UniformField(int size, double c, double falloff_per_mm) {
  return MakeField(size, size, 1, [&](int, int) {
    return MakeIsotropicModel({ExpProfile{{c}, {falloff_per_mm}}});
  });
}

RenderOptions NoCutoff() {
  RenderOptions o;
  o.relative_cutoff = 0.0;
  return o;
}

Frame Ones(int width, int height, std::vector<std::string> channels) {
  Frame f = Frame::Zeros(width, height, std::move(channels));
  for (float& v : f.pixels) v = 1.0f;
  return f;
}

// A field of identical points c exp(-d r) lit uniformly: an interior pixel gathers
// sum over the lattice of Rd ~ 2 pi Int Rd(r) r dr = 2 pi c / d^2 (d in 1/px, dA = 1 px^2).
// With d = 0.5 / px on a 41 x 41 field, seen from its centre, the sum differs from the integral by
//   the self term: Rd(1 px) = 0.607 c instead of the pixel average 0.828 c: -0.88 % of the total;
//   the truncation at the field edge (20 px): below e^-10 (1 + 10) = 0.05 %;
//   the lattice sum against the integral near the cusp at r = 0: 0.24 % (computed once).
// kAnalyticTolerance = 1.5 % covers the 1.13 % these add up to, and fails for any other dA (a
// dA in mm^2 is off by 100x) or a self term of Rd(0) (+2.7 %).
constexpr double kAnalyticTolerance = 0.015;

TEST(RenderDiffuse, MatchesTheAnalyticIntegralOnAnInteriorPixel) {
  const double c = 2.0, d_px = 0.5;
  const FittedField field = UniformField(41, c, d_px / kPitchMm);
  RenderStats stats;
  const Frame out = RenderDiffuse(field, NoCutoff(), &stats);
  const double analytic = 2.0 * M_PI * c / (d_px * d_px);
  std::printf("render / analytic = %.5f, self share %.4f\n",
              out.at(20, 20) / analytic,
              stats.self_fraction);
  EXPECT_NEAR(out.at(20, 20) / analytic, 1.0, kAnalyticTolerance) << out.at(20, 20);
  // Without a cut-off every pair is evaluated.
  EXPECT_EQ(stats.pairs_skipped, 0) << stats;
  EXPECT_EQ(stats.pairs_evaluated, 41LL * 41 * 41 * 41) << stats;
  EXPECT_EQ(stats.lit_points, 41 * 41);
  // The self term's share at the centre is Rd(1 px) / total ~ 1.2 c / 49.7 c; over the image a
  // little more (edge pixels gather less).
  EXPECT_GT(stats.self_fraction, 0.024) << stats;
  EXPECT_LT(stats.self_fraction, 0.06) << stats;
  // A corner gathers about a quarter of it.
  EXPECT_NEAR(out.at(0, 0) / out.at(20, 20), 0.25, 0.1);
}

// The cut-off drops pairs beyond R, where Rd(R) = eps Rd(r_min); for one exponential the tail of
// the integral beyond R is eps e^(-d r_min) (1 + d R) of the total (render.h). The lattice sum
// beyond R differs from that integral by the lattice's discreteness: change / bound measured
// 0.97, 1.01 and 0.65 for eps = 1e-2, 1e-3, 1e-4 (the last also cut by the field's edge at
// 20 px), so the test allows kTailSlack = 1.5 times the continuous bound.
constexpr double kTailSlack = 1.5;

TEST(RenderDiffuse, CutoffChangesTheResultByLessThanItsTail) {
  const double c = 2.0, d_px = 0.5;
  const FittedField field = UniformField(41, c, d_px / kPitchMm);
  const Frame exact = RenderDiffuse(field, NoCutoff());
  for (double eps : {1e-2, 1e-3, 1e-4}) {
    RenderOptions o;
    o.relative_cutoff = eps;
    RenderStats stats;
    const Frame cut = RenderDiffuse(field, o, &stats);
    const double r_min_px = kSmallestSampledDistancePx;
    const double radius_px = r_min_px + std::log(1.0 / eps) / d_px;
    EXPECT_NEAR(stats.cutoff_radius_mm_max, radius_px * kPitchMm, 1e-9) << stats;
    EXPECT_NEAR(CutoffRadiusMm(field, 0, eps), radius_px * kPitchMm, 1e-9);
    const double bound = eps * std::exp(-d_px * r_min_px) * (1.0 + d_px * radius_px);
    const double change = (exact.at(20, 20) - cut.at(20, 20)) / exact.at(20, 20);
    std::printf("cut-off %g: radius %.2f px, relative change %.3g, bound %.3g\n",
                eps,
                radius_px,
                change,
                bound);
    EXPECT_GT(change, 0.0) << "eps " << eps;
    EXPECT_LT(change, kTailSlack * bound) << "eps " << eps << ", bound " << bound;
    EXPECT_GT(stats.pairs_skipped, 0) << stats;
    EXPECT_EQ(stats.pairs_skipped + stats.pairs_evaluated, 41LL * 41 * 41 * 41) << stats;
  }
}

// A heterogeneous three-channel field: the diffuse render is the sum of the predicted spot frames
// at every pixel centre, except at the self pixel, where it uses Rd(1 px) (isotropic). A pixel
// without a fit lights the field with the model PredictSpot borrows for it.
TEST(RenderDiffuse, IsTheSumOfPredictedSpotsWithTheStatedSelfTerm) {
  const int W = 9, H = 7;
  FittedField field = MakeField(W, H, 3, [](int x, int y) {
    std::vector<ExpProfile> per_channel;
    for (int ch = 0; ch < 3; ++ch)
      per_channel.push_back(
          ExpProfile{{1.0 + 0.1 * x, 0.2 + 0.05 * ch}, {20.0 + y + ch, 4.0 + 0.3 * x}});
    return MakeIsotropicModel(per_channel);
  });
  for (size_t i = 0; i < field.texture.rho.size(); ++i) field.texture.rho[i] = 0.5 + 0.01 * i;
  field.points[3].status = PointStatus::kNotDone;  // borrows the model of pixel 2
  RenderStats stats;
  const Frame diffuse = RenderDiffuse(field, NoCutoff(), &stats);
  EXPECT_EQ(stats.lit_points, W * H) << stats;
  EXPECT_EQ(stats.borrowed_points, 1) << stats;
  std::vector<double> sum(diffuse.pixels.size(), 0.0);
  for (int p = 0; p < W * H; ++p) {
    const std::vector<SpotNeighbour> used = SpotNeighbours(field, p % W + 0.5, p / W + 0.5);
    ASSERT_EQ(used.size(), 1u) << p;
    const int model = used.front().point;
    EXPECT_EQ(model, p == 3 ? 2 : p);
    const Frame spot = PredictSpot(field, p % W + 0.5, p / W + 0.5);
    for (int ch = 0; ch < 3; ++ch) {
      const size_t self = static_cast<size_t>(p) * 3 + ch;
      for (size_t i = ch; i < sum.size(); i += 3)
        if (i != self) sum[i] += spot.pixels[i];
      sum[self] += field.texture.rho[self] * field.points[model].model.Profile(ch, 0).Eval(
                                                 kSmallestSampledDistancePx * kPitchMm);
    }
  }
  for (size_t i = 0; i < sum.size(); ++i)
    EXPECT_NEAR(diffuse.pixels[i], sum[i], 1e-5 * sum[i]) << "value " << i;
}

TEST(PredictSpot, BetweenTheLitPixelsOfASparseSweepUsesTheNearestLitPoint) {
  // A 32 x 32 field fitted only at every fourth pixel from 2 (a sparse sweep, configs/scenes/
  // veins.yaml's layout): a spot 1.4-2.8 px from every lit pixel takes the nearest one's model
  // (it used to be refused: `lucent demo` of that scene failed on its held-out spots).
  FittedField field = MakeField(32, 32, 1, [](int x, int y) {
    return MakeIsotropicModel({ExpProfile{{1.0 + x + 100.0 * y}, {5.0}}});
  });
  for (int y = 0; y < 32; ++y)
    for (int x = 0; x < 32; ++x)
      if (x % 4 != 2 || y % 4 != 2) field.points[y * 32 + x].status = PointStatus::kNotDone;
  // (26.36, 4.07): lit pixels (26, 2) at 1.58 px, (26, 6) at 2.43 px.
  const std::vector<SpotNeighbour> used = SpotNeighbours(field, 26.36, 4.07);
  ASSERT_EQ(used.size(), 1u);
  EXPECT_EQ(used[0].point, 2 * 32 + 26);
  EXPECT_EQ(used[0].weight, 1.0);
  const Frame spot = PredictSpot(field, 26.36, 4.07);
  const double r_mm = kPitchMm * std::hypot(10.5 - 26.36, 20.5 - 4.07);
  EXPECT_NEAR(spot.at(10, 20, 0), (1.0 + 26 + 200.0) * std::exp(-5.0 * r_mm), 1e-9);
  // In the middle of four lit pixels, a tie: the lowest index.
  EXPECT_EQ(SpotNeighbours(field, 8.5, 8.5).at(0).point, 6 * 32 + 6);
  // Farther than kMaxNeighbourRing pixels from every lit pixel: nothing to predict from.
  FittedField lone = MakeField(32, 32, 1, [](int, int) {
    return MakeIsotropicModel({ExpProfile{{1.0}, {5.0}}});
  });
  for (size_t p = 1; p < lone.points.size(); ++p) lone.points[p].status = PointStatus::kNotDone;
  EXPECT_EQ(SpotNeighbours(lone, 8.0, 8.0).size(), 1u);
  EXPECT_TRUE(SpotNeighbours(lone, 9.6, 1.0).empty());
  EXPECT_THROW(PredictSpot(lone, 9.6, 1.0), DataError);
}

TEST(RenderDiffuse, DoesNotDependOnTheThreadCount) {
  const FittedField field = UniformField(24, 1.0, 3.0);
  RenderOptions one;
  one.threads = 1;
  RenderOptions two;
  two.threads = 2;
  EXPECT_EQ(RenderDiffuse(field, one).pixels, RenderDiffuse(field, two).pixels);
}

TEST(RenderPattern, AllOnesEqualsDiffuse) {
  const FittedField field = UniformField(20, 1.5, 4.0);
  const RenderOptions o;
  EXPECT_EQ(RenderPattern(field, Ones(20, 20, {"Y"}), o).pixels, RenderDiffuse(field, o).pixels);
  // Three channels, per channel or one for all.
  const FittedField rgb = MakeField(12, 10, 3, [](int x, int) {
    return MakeIsotropicModel(
        {ExpProfile{{1.0}, {5.0 + x}}, ExpProfile{{2.0}, {6.0}}, ExpProfile{{0.5}, {7.0}}});
  });
  const std::vector<float> diffuse = RenderDiffuse(rgb, o).pixels;
  EXPECT_EQ(RenderPattern(rgb, Ones(12, 10, {"R", "G", "B"}), o).pixels, diffuse);
  EXPECT_EQ(RenderPattern(rgb, Ones(12, 10, {"L"}), o).pixels, diffuse);
}

// Irradiance 1 left of the edge (x < 20), 0 right of it: along a row the response falls
// monotonically across the edge (from 10 px before it to the far border), equals the diffuse render
// deep in the light, is near half of it at the edge and near zero deep in the shadow.
TEST(RenderPattern, ShadowEdgeGivesAMonotoneProfile) {
  const int N = 40, edge = 20, row = 20;
  const FittedField field = UniformField(N, 1.0, 5.0);  // 0.5 / px
  Frame irradiance = Frame::Zeros(N, N, {"Y"});
  for (int y = 0; y < N; ++y)
    for (int x = 0; x < edge; ++x) irradiance.at(x, y) = 1.0f;
  const RenderOptions o;
  RenderStats stats;
  const Frame out = RenderPattern(field, irradiance, o, &stats);
  const Frame diffuse = RenderDiffuse(field, o);
  // From 10 px left of the edge on (nearer the field's left border the response rises, as the
  // diffuse render does, since fewer lit points surround it).
  for (int x = edge - 9; x < N; ++x) EXPECT_LE(out.at(x, row), out.at(x - 1, row)) << "x " << x;
  for (int x = edge - 6; x < edge + 6; ++x)
    EXPECT_LT(out.at(x, row), out.at(x - 1, row)) << "x " << x << " (strictly near the edge)";
  EXPECT_NEAR(out.at(3, row) / diffuse.at(3, row), 1.0, 0.01);
  // Pixel centres 19 and 20 straddle the edge: their mean is half the diffuse value.
  EXPECT_NEAR(0.5 * (out.at(edge - 1, row) + out.at(edge, row)) / diffuse.at(edge, row), 0.5, 0.02);
  EXPECT_LT(out.at(N - 3, row) / diffuse.at(N - 3, row), 1e-3);
  // The shadowed half lights nothing: its pairs are skipped.
  EXPECT_GE(stats.pairs_skipped, static_cast<int64_t>(N) * (N - edge) * N * N) << stats;
}

TEST(RenderPattern, RefusesIrradianceThatDoesNotFit) {
  const FittedField field = MakeField(6, 5, 3, [](int, int) {
    return MakeIsotropicModel(
        {ExpProfile{{1.0}, {5.0}}, ExpProfile{{1.0}, {5.0}}, ExpProfile{{1.0}, {5.0}}});
  });
  const RenderOptions o;
  auto message = [&](const Frame& irradiance) {
    try {
      RenderPattern(field, irradiance, o);
    } catch (const DataError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(message(Ones(5, 6, {"Y"})), "irradiance: irradiance image is 5x6, the field is 6x5");
  EXPECT_EQ(message(Ones(6, 5, {"R", "G"})),
            "irradiance: irradiance needs one channel or the field's channels R, G, B (has R, G)");
  Frame negative = Ones(6, 5, {"Y"});
  negative.at(2, 3) = -1.0f;
  EXPECT_THAT(message(negative), HasSubstr("irradiance: pixel 2,3: irradiance must be finite"));
  Frame nan = Ones(6, 5, {"Y"});
  nan.at(4, 1) = std::nanf("");
  EXPECT_THAT(message(nan), HasSubstr("irradiance: pixel 4,1:"));
  EXPECT_THAT([&] { CheckIrradiance(field, Ones(7, 5, {"Y"}), "irr.exr"); },
              ::testing::ThrowsMessage<DataError>(HasSubstr("irr.exr: irradiance image is 7x5")));
}

TEST(RenderOptions, ChecksItsFields) {
  std::string why;
  EXPECT_TRUE(RenderOptions{}.Check(&why));
  RenderOptions o;
  o.relative_cutoff = 1.0;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_THAT(why, HasSubstr("relative_cutoff must be in [0, 1)"));
  o.relative_cutoff = std::nan("");
  EXPECT_FALSE(o.Check(&why));
  o = RenderOptions{};
  o.threads = -1;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_THAT(why, HasSubstr("threads"));
  const FittedField field = UniformField(4, 1.0, 5.0);
  EXPECT_THROW(RenderDiffuse(field, o), ConfigError);
}

}  // namespace
}  // namespace lucent
