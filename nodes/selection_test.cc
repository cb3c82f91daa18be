#include "nodes/selection.h"

#include "storage/errors.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <sstream>
#include <vector>

namespace lucent {
namespace {

struct Spot {
  int64_t frame;
  double x_px, y_px;
};

// `count` spots scattered over a width x height field, several per pixel, some exactly tied.
std::vector<Spot> RandomSpots(int width, int height, int count, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> ux(0.0, width), uy(0.0, height);
  std::vector<Spot> spots;
  for (int i = 0; i < count; ++i) spots.push_back({i, ux(rng), uy(rng)});
  // Exact ties: the mirror image of a spot about its pixel centre has the same distance.
  for (int i = 0; i < count / 10; ++i) {
    const Spot& s = spots[i];
    const double cx = std::floor(s.x_px) + 0.5, cy = std::floor(s.y_px) + 0.5;
    spots.push_back({count + i, 2.0 * cx - s.x_px, 2.0 * cy - s.y_px});
  }
  return spots;
}

TEST(Selection, WorkedExampleOfTheHeader) {
  SelectionTable table(4, 4);
  const SelectionUpdate first = table.Offer(7, 1.875, 2.5);
  EXPECT_EQ(first.outcome, SelectionOutcome::kWon) << first;
  EXPECT_EQ(first.pixel_x, 1);
  EXPECT_EQ(first.pixel_y, 2);
  EXPECT_EQ(first.superseded_frame, -1);
  EXPECT_EQ(first.distance_px, 0.375);

  const SelectionUpdate better = table.Offer(3, 1.25, 2.5);
  EXPECT_EQ(better.outcome, SelectionOutcome::kWon) << better;
  EXPECT_EQ(better.superseded_frame, 7) << better;

  const SelectionUpdate tie = table.Offer(9, 1.75, 2.5);
  EXPECT_EQ(tie.outcome, SelectionOutcome::kLost) << tie;
  EXPECT_EQ(table.Winner(1, 2), 3) << table;
  EXPECT_EQ(table.Distance(1, 2), 0.25);
  EXPECT_EQ(table.num_selected(), 1);
}

TEST(Selection, TieGoesToTheLowerFrameIndexWhateverTheOrder) {
  SelectionTable table(2, 2);
  EXPECT_EQ(table.Offer(9, 0.75, 0.5).outcome, SelectionOutcome::kWon);
  const SelectionUpdate tie = table.Offer(3, 0.25, 0.5);
  EXPECT_EQ(tie.outcome, SelectionOutcome::kWon) << tie;
  EXPECT_EQ(tie.superseded_frame, 9);
  EXPECT_EQ(table.Winner(0, 0), 3);
}

TEST(Selection, ShuffledArrivalGivesTheSameWinners) {
  const std::vector<Spot> spots = RandomSpots(16, 12, 800, 1);
  SelectionTable reference(16, 12);
  for (const Spot& s : spots) reference.Offer(s.frame, s.x_px, s.y_px);
  // The winner of each pixel is the minimum of (distance, frame) over its spots.
  for (int y = 0; y < 12; ++y) {
    for (int x = 0; x < 16; ++x) {
      int64_t best = -1;
      double best_d = std::numeric_limits<double>::infinity();
      for (const Spot& s : spots) {
        if (std::floor(s.x_px) != x || std::floor(s.y_px) != y) continue;
        const double d = SpotDistanceToPixelCentre(s.x_px, s.y_px);
        if (d < best_d || (d == best_d && s.frame < best)) {
          best = s.frame;
          best_d = d;
        }
      }
      EXPECT_EQ(reference.Winner(x, y), best) << "pixel " << x << "," << y;
    }
  }
  std::mt19937_64 rng(7);
  for (int trial = 0; trial < 20; ++trial) {
    std::vector<Spot> shuffled = spots;
    std::shuffle(shuffled.begin(), shuffled.end(), rng);
    SelectionTable table(16, 12);
    for (const Spot& s : shuffled) table.Offer(s.frame, s.x_px, s.y_px);
    EXPECT_EQ(table, reference) << "trial " << trial;
  }
}

TEST(Selection, SupersededFramesAreReportedExactlyOnce) {
  // Every frame but the final winners is reported as lost on arrival or superseded later.
  const std::vector<Spot> spots = RandomSpots(8, 8, 400, 2);
  SelectionTable table(8, 8);
  std::vector<int> times_out(spots.size(), 0);
  for (const Spot& s : spots) {
    const SelectionUpdate u = table.Offer(s.frame, s.x_px, s.y_px);
    if (u.outcome == SelectionOutcome::kLost) ++times_out[s.frame];
    if (u.superseded_frame >= 0) ++times_out[u.superseded_frame];
  }
  for (const Spot& s : spots) {
    const bool winner = table.Winner(static_cast<int>(s.x_px), static_cast<int>(s.y_px)) == s.frame;
    EXPECT_EQ(times_out[s.frame], winner ? 0 : 1) << "frame " << s.frame;
  }
}

TEST(Selection, ReplayedOfferChangesNothing) {
  SelectionTable table(4, 4);
  table.Offer(5, 2.4, 1.6);
  const SelectionTable before = table;
  const SelectionUpdate again = table.Offer(5, 2.4, 1.6);
  EXPECT_EQ(again.outcome, SelectionOutcome::kWon) << again;
  EXPECT_EQ(again.superseded_frame, -1) << again;
  EXPECT_EQ(table, before);
}

TEST(Selection, SpotsOutsideTheFieldOrNotFinite) {
  SelectionTable table(4, 3);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (auto [x, y] : {std::pair{-0.01, 1.0},
                      {4.0, 1.0},
                      {1.0, 3.0},
                      {nan, 1.0},
                      {1.0, nan},
                      {std::numeric_limits<double>::infinity(), 1.0}}) {
    const SelectionUpdate u = table.Offer(1, x, y);
    EXPECT_EQ(u.outcome, SelectionOutcome::kOutside) << u;
  }
  EXPECT_EQ(table.num_selected(), 0);
  EXPECT_EQ(table.Offer(2, 3.999, 2.999).outcome, SelectionOutcome::kWon);
  EXPECT_THROW(table.Offer(-1, 1.0, 1.0), std::invalid_argument);
}

TEST(Selection, ArraysRoundTrip) {
  const std::vector<Spot> spots = RandomSpots(10, 7, 200, 3);
  SelectionTable table(10, 7);
  for (const Spot& s : spots) table.Offer(s.frame, s.x_px, s.y_px);
  const SelectionTable copy = SelectionTable::FromArrays(10, 7, table.frame(), table.distance_px());
  EXPECT_EQ(copy, table);
  // The restored table decides later offers as the original does.
  SelectionTable a = table, b = copy;
  for (const Spot& s : RandomSpots(10, 7, 100, 4)) {
    const SelectionUpdate ua = a.Offer(s.frame + 1000, s.x_px, s.y_px);
    const SelectionUpdate ub = b.Offer(s.frame + 1000, s.x_px, s.y_px);
    EXPECT_EQ(ua.outcome, ub.outcome);
    EXPECT_EQ(ua.superseded_frame, ub.superseded_frame);
  }
  EXPECT_EQ(a, b);
}

TEST(Selection, FromArraysRejectsBadData) {
  EXPECT_THROW(SelectionTable::FromArrays(2, 2, {-1, -1, -1}, {0, 0, 0, 0}), DataError);
  EXPECT_THROW(SelectionTable::FromArrays(2, 2, {-1, -2, -1, -1}, {0, 0, 0, 0}), DataError);
  EXPECT_THROW(SelectionTable::FromArrays(2, 2, {-1, 4, -1, -1}, {0, -0.1, 0, 0}), DataError);
  EXPECT_THROW(SelectionTable::FromArrays(
                   2, 2, {-1, 4, -1, -1}, {0, std::numeric_limits<double>::quiet_NaN(), 0, 0}),
               DataError);
  EXPECT_NO_THROW(SelectionTable::FromArrays(2, 2, {-1, 4, -1, -1}, {0, 0.5, 0, 0}));
}

TEST(Selection, PrintsItself) {
  SelectionTable table(2, 1);
  table.Offer(4, 1.5, 0.5);
  std::ostringstream os;
  os << table << " " << table.Offer(6, 1.2, 0.5);
  EXPECT_EQ(
      os.str(),
      "SelectionTable{2x1, 1 pixels selected: -1 4} SelectionUpdate{lost pixel (1, 0) at 0.3 px}");
}

}  // namespace
}  // namespace lucent
