#include "synth/sweep_plan.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

namespace lucent {
namespace {

SweepOptions Dense() {
  SweepOptions o;
  o.width_px = 16;
  o.height_px = 12;
  o.jitter_px = 0.1;
  o.heldout = 10;
  return o;
}

// The pixel holding a spot.
std::pair<int, int> PixelOf(const SweepFrame& f) {
  return {static_cast<int>(std::floor(f.x_px)), static_cast<int>(std::floor(f.y_px))};
}

TEST(SweepPlan, LightsEveryPixelOnceWithinTheJitter) {
  const SweepOptions o = Dense();
  ASSERT_TRUE(o.Check(nullptr));
  const SweepPlan plan = PlanSweep(o);
  ASSERT_EQ(plan.frames.size(), 16u * 12u) << plan;
  std::set<std::pair<int, int>> lit;
  for (size_t i = 0; i < plan.frames.size(); ++i) {
    const SweepFrame& f = plan.frames[i];
    EXPECT_EQ(f.index, static_cast<int>(i));
    ASSERT_TRUE(f.has_spot) << f;
    const auto [c, r] = PixelOf(f);
    EXPECT_TRUE(lit.insert({c, r}).second) << "twice: " << f;
    EXPECT_LE(std::abs(f.x_px - (c + 0.5)), o.jitter_px) << f;
    EXPECT_LE(std::abs(f.y_px - (r + 0.5)), o.jitter_px) << f;
  }
  EXPECT_EQ(lit.size(), 16u * 12u);
  // The jitter is used: not every spot sits on its centre.
  double largest = 0.0;
  for (const SweepFrame& f : plan.frames)
    largest = std::max(largest, std::abs(f.x_px - std::floor(f.x_px) - 0.5));
  EXPECT_GT(largest, 0.5 * o.jitter_px);
}

TEST(SweepPlan, SparseSweepsLightEveryKthPixelInsideTheMargin) {
  SweepOptions o = Dense();
  o.step_px = 3;
  o.margin_px = 1;
  const SweepPlan plan = PlanSweep(o);
  std::set<std::pair<int, int>> lit;
  for (const SweepFrame& f : plan.frames) lit.insert(PixelOf(f));
  std::set<std::pair<int, int>> expected;
  for (int r = 1; r < 11; r += 3)
    for (int c = 1; c < 15; c += 3) expected.insert({c, r});
  EXPECT_EQ(lit, expected);
  EXPECT_EQ(plan.frames.size(), expected.size());
}

TEST(SweepPlan, RepeatsAreOffCentreSecondFramesOfLitPixels) {
  SweepOptions o = Dense();
  o.repeat_fraction = 0.25;
  o.repeat_offset_px = 0.3;
  o.jitter_px = 0.02;
  const SweepPlan plan = PlanSweep(o);
  const size_t lit = 16 * 12;
  ASSERT_EQ(plan.frames.size(), lit + lit / 4);
  std::map<std::pair<int, int>, std::vector<SweepFrame>> by_pixel;
  for (const SweepFrame& f : plan.frames) by_pixel[PixelOf(f)].push_back(f);
  EXPECT_EQ(by_pixel.size(), lit);
  int repeated = 0;
  for (const auto& [pixel, frames] : by_pixel) {
    ASSERT_LE(frames.size(), 2u);
    if (frames.size() < 2) continue;
    ++repeated;
    const SweepFrame& again = frames[1];  // the repeat comes after the first pass
    EXPECT_GT(again.index, frames[0].index);
    EXPECT_NEAR(std::hypot(again.x_px - pixel.first - 0.5, again.y_px - pixel.second - 0.5),
                o.repeat_offset_px,
                1e-12)
        << again;
  }
  EXPECT_EQ(repeated, static_cast<int>(lit / 4));
}

TEST(SweepPlan, BlankFramesAndShuffleKeepTheSpots) {
  SweepOptions o = Dense();
  o.blank_frames = 5;
  const SweepPlan ordered = PlanSweep(o);
  ASSERT_EQ(ordered.frames.size(), 16u * 12u + 5u);
  int blanks = 0;
  for (const SweepFrame& f : ordered.frames) {
    if (f.has_spot) continue;
    ++blanks;
    EXPECT_TRUE(std::isnan(f.x_px) && std::isnan(f.y_px)) << f;
  }
  EXPECT_EQ(blanks, 5);
  EXPECT_TRUE(ordered.frames.front().has_spot);  // spread out, not all at one end
  EXPECT_TRUE(ordered.frames.back().has_spot);
  o.shuffle = true;
  const SweepPlan shuffled = PlanSweep(o);
  ASSERT_EQ(shuffled.frames.size(), ordered.frames.size());
  auto positions = [](const SweepPlan& p) {
    std::multiset<std::pair<double, double>> out;
    for (const SweepFrame& f : p.frames)
      if (f.has_spot) out.insert({f.x_px, f.y_px});
    return out;
  };
  EXPECT_EQ(positions(shuffled), positions(ordered));
  int moved = 0;
  for (size_t i = 0; i < shuffled.frames.size(); ++i) {
    EXPECT_EQ(shuffled.frames[i].index, static_cast<int>(i));
    moved += ordered.frames[i].has_spot != shuffled.frames[i].has_spot ||
             ordered.frames[i].x_px != shuffled.frames[i].x_px;
  }
  EXPECT_GT(moved, static_cast<int>(shuffled.frames.size() / 2));
}

TEST(SweepPlan, IsDeterministicPerSeed) {
  SweepOptions o = Dense();
  o.repeat_fraction = 0.3;
  o.blank_frames = 3;
  o.shuffle = true;
  const SweepPlan a = PlanSweep(o), b = PlanSweep(o);
  ASSERT_EQ(a.frames.size(), b.frames.size());
  for (size_t i = 0; i < a.frames.size(); ++i) {
    EXPECT_EQ(a.frames[i].has_spot, b.frames[i].has_spot);
    if (a.frames[i].has_spot) {
      EXPECT_EQ(a.frames[i].x_px, b.frames[i].x_px);
      EXPECT_EQ(a.frames[i].y_px, b.frames[i].y_px);
    }
  }
  ASSERT_EQ(a.heldout.size(), b.heldout.size());
  for (size_t i = 0; i < a.heldout.size(); ++i) EXPECT_EQ(a.heldout[i].x_px, b.heldout[i].x_px);
  o.seed = 2;
  const SweepPlan c = PlanSweep(o);
  int same = 0;
  for (size_t i = 0; i < a.frames.size(); ++i) same += a.frames[i].x_px == c.frames[i].x_px;
  EXPECT_LT(same, 5);
}

TEST(SweepPlan, HeldOutSpotsStayAwayFromEverySweepSpot) {
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    SweepOptions o = Dense();
    o.seed = seed;
    o.margin_px = 2;
    o.repeat_fraction = 0.5;
    o.heldout = 12;
    o.heldout_min_distance_px = 0.25;
    const SweepPlan plan = PlanSweep(o);
    ASSERT_EQ(plan.heldout.size(), 12u) << plan;
    for (size_t i = 0; i < plan.heldout.size(); ++i) {
      const HeldoutSpot& h = plan.heldout[i];
      EXPECT_EQ(h.id, static_cast<int>(i));
      EXPECT_GE(h.x_px, 2.0) << h;
      EXPECT_LT(h.x_px, 14.0) << h;
      EXPECT_GE(h.y_px, 2.0) << h;
      EXPECT_LT(h.y_px, 10.0) << h;
      double nearest = 1e9;
      for (const SweepFrame& f : plan.frames) {
        nearest = std::min(nearest, std::hypot(f.x_px - h.x_px, f.y_px - h.y_px));
      }
      EXPECT_GE(nearest, o.heldout_min_distance_px) << h << " seed " << seed;
    }
  }
}

TEST(SweepPlan, HeldOutSpotsOfASparseSweepStayWithinItsLitGrid) {
  // 32 x 32 px, margin 2, every fourth pixel: lit columns and rows 2, 6, ..., 26, so the lit grid
  // spans the pixels [2, 27) and a held-out spot at 29 px (which the margins allow) would have no
  // lit point to be predicted from (`lucent demo` of configs/scenes/veins.yaml failed on one).
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    SweepOptions o = Dense();
    o.width_px = o.height_px = 32;
    o.step_px = 4;
    o.margin_px = 2;
    o.seed = seed;
    o.heldout = 16;
    const SweepPlan plan = PlanSweep(o);
    double last = 0.0;
    for (const SweepFrame& f : plan.frames) last = std::max(last, std::floor(f.x_px));
    ASSERT_EQ(last, 26.0) << plan;
    ASSERT_EQ(plan.heldout.size(), 16u) << plan;
    for (const HeldoutSpot& h : plan.heldout) {
      EXPECT_GE(h.x_px, 2.0) << h << " seed " << seed;
      EXPECT_LT(h.x_px, 27.0) << h << " seed " << seed;
      EXPECT_GE(h.y_px, 2.0) << h << " seed " << seed;
      EXPECT_LT(h.y_px, 27.0) << h << " seed " << seed;
    }
  }
}

TEST(SweepPlan, BadFramesOfEveryKindAreWhereTheirKindSays) {
  for (uint64_t seed : {1u, 7u, 42u}) {
    SweepOptions o = Dense();
    o.seed = seed;
    o.blank_frames = 2;
    o.decoy_frames = 5;
    o.double_spot_frames = 3;
    o.off_field_frames = 4;
    o.double_spot_min_distance_px = 5.0;
    o.off_field_max_px = 2.5;
    o.shuffle = seed == 7;
    ASSERT_TRUE(o.Check(nullptr));
    const SweepPlan plan = PlanSweep(o);
    ASSERT_EQ(plan.frames.size(), 16u * 12u + 14u) << plan;
    std::map<FrameKind, int> count;
    int decoys_with_spot = 0;
    auto inside = [&](double x, double y) {
      return x >= 0 && x < o.width_px && y >= 0 && y < o.height_px;
    };
    for (const SweepFrame& f : plan.frames) {
      SCOPED_TRACE(testing::Message() << "seed " << seed << ": " << f);
      ++count[f.kind];
      EXPECT_EQ(f.has_spot, f.kind == FrameKind::kSpot);
      switch (f.kind) {
        case FrameKind::kSpot:
          EXPECT_TRUE(inside(f.x_px, f.y_px));
          EXPECT_TRUE(std::isnan(f.x2_px));
          break;
        case FrameKind::kBlank:
          EXPECT_TRUE(std::isnan(f.x_px) && std::isnan(f.x2_px));
          break;
        case FrameKind::kDecoy:
          EXPECT_TRUE(inside(f.x2_px, f.y2_px));
          if (std::isfinite(f.x_px)) {
            EXPECT_TRUE(inside(f.x_px, f.y_px));
            ++decoys_with_spot;
          }
          break;
        case FrameKind::kDoubleSpot:
          EXPECT_TRUE(inside(f.x_px, f.y_px) && inside(f.x2_px, f.y2_px));
          EXPECT_GE(std::hypot(f.x2_px - f.x_px, f.y2_px - f.y_px), 5.0);
          break;
        case FrameKind::kOffField: {
          EXPECT_FALSE(inside(f.x_px, f.y_px));
          // Beyond one border by (0.5, 2.5] px, inside the field's span along it.
          const double beyond =
              std::max({-f.x_px, f.x_px - o.width_px, -f.y_px, f.y_px - o.height_px});
          EXPECT_GT(beyond, 0.5);
          EXPECT_LE(beyond, 2.5);
          break;
        }
      }
    }
    EXPECT_EQ(count[FrameKind::kBlank], 2);
    EXPECT_EQ(count[FrameKind::kDecoy], 5);
    EXPECT_EQ(decoys_with_spot, 2);
    EXPECT_EQ(count[FrameKind::kDoubleSpot], 3);
    EXPECT_EQ(count[FrameKind::kOffField], 4);
    // Without the new kinds the plan is the one of blanks alone.
    SweepOptions plain = o;
    plain.decoy_frames = plain.double_spot_frames = plain.off_field_frames = 0;
    int spots = 0;
    for (const SweepFrame& f : PlanSweep(plain).frames) spots += f.has_spot;
    EXPECT_EQ(spots, count[FrameKind::kSpot]);
  }
}

TEST(SweepPlan, CheckRejectsOutOfRangeOptions) {
  std::string why;
  SweepOptions o;
  EXPECT_TRUE(o.Check(&why)) << why;
  o.step_px = 0;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_EQ(why, "step_px must be at least 1");
  o = SweepOptions();
  o.jitter_px = 0.5;
  EXPECT_FALSE(o.Check(&why));
  o = SweepOptions();
  o.margin_px = 16;
  EXPECT_FALSE(o.Check(&why));
  o = SweepOptions();
  o.repeat_fraction = 1.5;
  EXPECT_FALSE(o.Check(&why));
  o = SweepOptions();
  o.width_px = 2000;
  o.height_px = 1000;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_EQ(why, "the sweep would have more than 999999 frames");
  o = SweepOptions();
  o.decoy_frames = -1;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_EQ(why, "decoy_frames must be >= 0");
  o = SweepOptions();
  o.off_field_max_px = 0.5;
  EXPECT_FALSE(o.Check(&why));
  o = SweepOptions();
  o.double_spot_min_distance_px = 17.0;  // more than half of 32 px: fine without double spots
  EXPECT_TRUE(o.Check(&why)) << why;
  o.double_spot_frames = 1;
  EXPECT_FALSE(o.Check(&why));
}

}  // namespace
}  // namespace lucent
