// The figures of `lucent report` on fields with known truth: each map of a hand-made field equals
// what the field was made of, the Table-1 recomputation equals the per-point mean, the anisotropy
// of cos(2 theta) profiles is a / sqrt(2), and the Fig. 3 picks and curves are the right ones.

#include "nodes/report_figures.h"

#include "model/exp_profile.h"
#include "storage/errors.h"
#include "storage/exr_io.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <string>
#include <unistd.h>
#include <vector>

namespace lucent {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// A single-term profile c exp(-d r).
ExpProfile OneTerm(double c, double d) {
  ExpProfile p;
  p.c = {c};
  p.falloff_per_mm = {d};
  return p;
}

// An exponential variant over a width x height field with no point lit.
VariantPoints EmptyField(
    const std::string& name, int segments, int width, int height, int channels) {
  VariantPoints v;
  v.spec.name = name;
  v.spec.kind = VariantKind::kExponential;
  v.spec.num_segments = segments;
  v.width = width;
  v.height = height;
  v.num_channels = channels;
  v.status.assign(static_cast<size_t>(width) * height, PointStatus::kNotDone);
  v.result.resize(v.status.size());
  return v;
}

// A per-channel model with `segments` profiles per channel, each from `make(channel, segment)`.
template <typename Make>
PointModel Model(int segments, int channels, Make make) {
  PointModel m;
  m.num_segments = segments;
  m.num_channels = channels;
  m.shared_falloff = false;
  m.channel_scale = {1.0};
  for (int ch = 0; ch < channels; ++ch)
    for (int l = 0; l < segments; ++l) m.profiles.push_back(make(ch, l));
  return m;
}

// Marks point p fitted with `model` and per-channel logE `log_error`.
void Fit(VariantPoints* v, int p, PointModel model, std::vector<double> log_error) {
  v->status[p] = PointStatus::kFitted;
  v->result[p].status = PointStatus::kFitted;
  v->result[p].model = std::move(model);
  v->result[p].log_error = std::move(log_error);
}

TEST(ReportFigures, LogErrorMapAndTable1RowRecomputeThePerPointErrors) {
  // 3 x 2, two channels: points 0, 1, 4 fitted, 2 failed, 3 and 5 not lit.
  VariantPoints v = EmptyField("iso", 1, 3, 2, 2);
  const auto iso = [](int, int) { return OneTerm(1.0, 2.0); };
  Fit(&v, 0, Model(1, 2, iso), {0.1, 0.3});
  Fit(&v, 1, Model(1, 2, iso), {0.2, kNaN});
  Fit(&v, 4, Model(1, 2, iso), {0.6, 0.5});
  v.status[2] = PointStatus::kFailed;

  const FieldMap mean = LogErrorMap(v, -1);
  EXPECT_NEAR(mean.At(0, 0), 0.2, 1e-15) << mean;
  EXPECT_NEAR(mean.At(1, 0), 0.2, 1e-15) << mean;  // the NaN channel is left out
  EXPECT_NEAR(mean.At(1, 1), 0.55, 1e-15) << mean;
  EXPECT_TRUE(std::isnan(mean.At(2, 0)));
  EXPECT_TRUE(std::isnan(mean.At(0, 1)));
  EXPECT_EQ(mean.NumFinite(), 3);
  EXPECT_NEAR(mean.Min(), 0.2, 1e-15);
  EXPECT_NEAR(mean.Max(), 0.55, 1e-15);
  EXPECT_NEAR(LogErrorMap(v, 1).At(1, 1), 0.5, 0.0);

  VariantSummary stored;
  stored.mean_log_error = {0.3, 0.4};
  const Table1Row row = ComputeTable1Row(v, stored);
  ASSERT_EQ(row.recomputed_mean_log_error.size(), 2u) << row;
  EXPECT_NEAR(row.recomputed_mean_log_error[0], 0.3, 1e-15) << row;
  EXPECT_NEAR(row.recomputed_mean_log_error[1], 0.4, 1e-15) << row;
  EXPECT_EQ(row.points_in_mean[0], 3);
  EXPECT_EQ(row.points_in_mean[1], 2);
  EXPECT_EQ(row.summary.mean_log_error, stored.mean_log_error);
}

TEST(ReportFigures, ModelOrderAndSlowestFalloffOfAKnownField) {
  // Point (x, y) of a 4 x 3 field has x + 1 terms with fall-offs 1 + y, 2 + y, ... per mm.
  VariantPoints v = EmptyField("iso", 1, 4, 3, 1);
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 4; ++x) {
      ExpProfile p;
      for (int k = 0; k <= x; ++k) {
        p.c.push_back(1.0);
        p.falloff_per_mm.push_back(1.0 + y + k);
      }
      Fit(&v, y * 4 + x, Model(1, 1, [&](int, int) { return p; }), {0.1});
    }
  const FieldMap order = ModelOrderMap(v);
  const FieldMap falloff = SlowestFalloffMap(v);
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 4; ++x) {
      EXPECT_EQ(order.At(x, y), x + 1.0) << order;
      EXPECT_EQ(falloff.At(x, y), 1.0 + y) << falloff;
    }
  VariantPoints dipole = v;
  dipole.spec.kind = VariantKind::kDipole;
  EXPECT_EQ(ModelOrderMap(dipole).NumFinite(), 0);
  EXPECT_EQ(SlowestFalloffMap(dipole).NumFinite(), 0);
}

TEST(ReportFigures, AnisotropyOfCos2ThetaProfilesIsAOverSqrt2) {
  // Segment l of 8 has c_l = 1 + a_x cos(2 theta_l) at point x; the isotropic model is c = 1, so
  // std_l Rd_l(r) / Rd_iso(r) = a_x std_l cos(2 theta_l) = a_x / sqrt(2) at every r.
  const double a[3] = {0.0, 0.2, 0.5};
  constexpr double kFalloffPerMm = 3.0;
  VariantPoints seg = EmptyField("seg8", 8, 3, 1, 2);
  VariantPoints iso = EmptyField("iso", 1, 3, 1, 2);
  for (int x = 0; x < 3; ++x) {
    Fit(&seg,
        x,
        Model(8,
              2,
              [&](int, int l) {
                return OneTerm(1.0 + a[x] * std::cos(2.0 * kTwoPi * l / 8.0), kFalloffPerMm);
              }),
        {0.1, 0.1});
    Fit(&iso, x, Model(1, 2, [&](int, int) { return OneTerm(1.0, kFalloffPerMm); }), {0.1, 0.1});
  }
  for (double r_mm : {0.1, 0.4}) {
    const FieldMap map = AnisotropyMap(seg, &iso, r_mm);
    for (int x = 0; x < 3; ++x)
      EXPECT_NEAR(map.At(x, 0), a[x] / std::sqrt(2.0), /*max_abs_error=*/1e-12) << map;
    // Without the isotropic variant the reference is the segments' mean, which is exp(-d r).
    const FieldMap own = AnisotropyMap(seg, nullptr, r_mm);
    for (int x = 0; x < 3; ++x)
      EXPECT_NEAR(own.At(x, 0), a[x] / std::sqrt(2.0), /*max_abs_error=*/1e-12) << own;
  }
  // An isotropic variant has no anisotropy map; a point without an iso model gets none either.
  EXPECT_EQ(AnisotropyMap(iso, nullptr, 0.1).NumFinite(), 0);
  iso.status[1] = PointStatus::kFailed;
  const FieldMap partial = AnisotropyMap(seg, &iso, 0.1);
  EXPECT_TRUE(std::isnan(partial.At(1, 0))) << partial;
  EXPECT_EQ(partial.NumFinite(), 2);
}

TEST(ReportFigures, StatusMapCountsEveryOutcome) {
  VariantPoints v = EmptyField("iso", 1, 5, 1, 1);
  v.status = {PointStatus::kNotDone,
              PointStatus::kFitted,
              PointStatus::kFailed,
              PointStatus::kInterpolated,
              PointStatus::kNoSamples};
  const FieldMap map = StatusMap(v);
  for (int x = 0; x < 5; ++x) EXPECT_EQ(map.At(x, 0), x);
  EXPECT_EQ(CountStatuses(v), (std::vector<int64_t>{1, 1, 1, 1, 1}));
}

TEST(ReportFigures, TextureMeanLeavesEmptyPixelsWithoutAValue) {
  TextureMap t;
  t.width = 2;
  t.height = 1;
  t.num_channels = 2;
  t.rho = {0.5, 1.5, 1.0, 1.0};
  t.count = {3, 4, 0, 0};
  const FieldMap map = TextureMeanMap(t);
  EXPECT_EQ(map.At(0, 0), 1.0);
  EXPECT_TRUE(std::isnan(map.At(1, 0))) << map;
}

TEST(ReportFigures, Fig3PicksBestMedianAndWorstAndDrawsTheModel) {
  FieldMap e = FieldMap::Empty(5, 1);
  e.value = {0.4, kNaN, 0.1, 0.9, 0.3};
  const std::vector<Fig3Choice> picks = ChooseFig3Points(e);
  ASSERT_EQ(picks.size(), 3u);
  EXPECT_EQ(picks[0].point, 2);
  EXPECT_EQ(picks[0].label, "best");
  EXPECT_EQ(picks[1].point, 4);  // sorted 0.1 0.3 0.4 0.9: the lower median
  EXPECT_EQ(picks[2].point, 3);
  FieldMap one = FieldMap::Empty(2, 1);
  one.value = {kNaN, 0.2};
  ASSERT_EQ(ChooseFig3Points(one).size(), 1u);
  EXPECT_TRUE(ChooseFig3Points(FieldMap::Empty(2, 2)).empty());

  // The curve of an isotropic two-term profile is the profile itself.
  VariantPoints v = EmptyField("iso", 1, 5, 1, 1);
  ExpProfile p;
  p.c = {2.0, 0.5};
  p.falloff_per_mm = {8.0, 1.5};
  Fit(&v, 3, Model(1, 1, [&](int, int) { return p; }), {0.25});
  PointSamples s;
  s.num_channels = 1;
  s.r_mm = {0.1, 0.7, 1.2};
  s.theta = {0.0, 1.0, 2.0};
  s.value = {1.0, 0.5, 0.2};
  const Fig3Point f = ComputeFig3Point({3, "worst"}, s, {v}, 0);
  EXPECT_EQ(f.x, 3);
  EXPECT_EQ(f.y, 0);
  EXPECT_EQ(f.log_error, std::vector<double>{0.25});
  ASSERT_EQ(f.r_mm.size(), static_cast<size_t>(kFig3CurvePoints));
  EXPECT_EQ(f.r_mm.front(), 0.1);  // the model is shown where samples are, not below them
  EXPECT_NEAR(f.r_mm.back(), 1.2, 1e-15);
  ASSERT_EQ(f.curves.size(), 1u) << f;
  for (size_t i = 0; i < f.r_mm.size(); ++i)
    EXPECT_NEAR(f.curves[0].value[0][i], p.Eval(f.r_mm[i]), 1e-12 * p.Eval(f.r_mm[i]));
  // A point without a model gets no curve.
  EXPECT_TRUE(ComputeFig3Point({0, "best"}, s, {v}, 0).curves.empty());
}

TEST(ReportFigures, MeanOfFramesAveragesAndNamesABadFrame) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() /
                                    ("lucent_report_figures_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  Frame a = Frame::Zeros(2, 1, {"R", "G"});
  a.pixels = {1.0f, 2.0f, 3.0f, 4.0f};
  Frame b = a;
  b.pixels = {3.0f, 0.0f, 1.0f, 8.0f};
  WriteExrFrame((dir / "a.exr").string(), a);
  WriteExrFrame((dir / "b.exr").string(), b);
  const Frame mean = MeanOfFrames({(dir / "a.exr").string(), (dir / "b.exr").string()}, {"R", "G"});
  EXPECT_EQ(mean.pixels, (std::vector<float>{2.0f, 1.0f, 2.0f, 6.0f})) << mean;
  const Frame c = Frame::Zeros(3, 1, {"R", "G"});
  WriteExrFrame((dir / "c.exr").string(), c);
  try {
    MeanOfFrames({(dir / "a.exr").string(), (dir / "c.exr").string()}, {"R", "G"});
    ADD_FAILURE() << "frames of two sizes were averaged";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("c.exr"), std::string::npos) << e.what();
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace lucent
