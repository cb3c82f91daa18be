#pragma once

// The spot detector's error against known spot positions, split the way its accuracy differs
// (for the tests and benchmarks of nodes/ and graph/; in lucent_nodes_fixtures, never in the
// product): unsaturated and saturated spots (SpotDetection::saturated), each either "interior"
// (the window the centre comes from stays inside the frame) or "edge" (the frame's border cuts
// it, SpotDetection::clipped_by_edge). Frames with a true spot that the detector does not find
// are counted by status.

#include "nodes/spot_detector.h"

#include <array>
#include <map>
#include <ostream>
#include <string>

namespace lucent {

// Error statistics of one group of spots, in pixels.
struct SpotErrorStats {
  int count = 0;
  double sum_sq_px = 0.0;
  double max_px = 0.0;
  double sum_dx_px = 0.0;
  double sum_dy_px = 0.0;

  // Adds one located spot's error (detected minus true).
  void Add(double dx_px, double dy_px);
  // Root mean square of the error distance (NaN when empty).
  double rms_px() const;
};

std::ostream& operator<<(std::ostream& os, const SpotErrorStats& stats);

// The split of a whole set of frames.
class SpotAccuracy {
 public:
  enum Group { kInterior = 0, kEdge = 1, kSaturatedInterior = 2, kSaturatedEdge = 3 };
  static constexpr int kNumGroups = 4;

  // Adds a frame whose true spot lies at (x_px, y_px).
  void Add(const SpotDetection& detection, double x_px, double y_px);

  const SpotErrorStats& group(Group g) const { return groups_[g]; }
  // Every located spot.
  const SpotErrorStats& all() const { return all_; }
  // Frames with a true spot that were not located, by status name.
  const std::map<std::string, int>& missed() const { return missed_; }

  // "unsaturated interior", "unsaturated edge", "saturated interior", "saturated edge".
  static const char* Name(Group g);

 private:
  std::array<SpotErrorStats, kNumGroups> groups_;
  SpotErrorStats all_;
  std::map<std::string, int> missed_;
};

// One line per group: "unsaturated interior: 0.0123 px RMS over 456 spots, ...".
std::ostream& operator<<(std::ostream& os, const SpotAccuracy& accuracy);

}  // namespace lucent
