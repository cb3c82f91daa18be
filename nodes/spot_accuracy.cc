#include "nodes/spot_accuracy.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace lucent {

void SpotErrorStats::Add(double dx_px, double dy_px) {
  ++count;
  sum_sq_px += dx_px * dx_px + dy_px * dy_px;
  max_px = std::max(max_px, std::hypot(dx_px, dy_px));
  sum_dx_px += dx_px;
  sum_dy_px += dy_px;
}

double SpotErrorStats::rms_px() const {
  return count > 0 ? std::sqrt(sum_sq_px / count) : std::numeric_limits<double>::quiet_NaN();
}

std::ostream& operator<<(std::ostream& os, const SpotErrorStats& s) {
  if (s.count == 0) return os << "no spots";
  return os << s.rms_px() << " px RMS over " << s.count << " spots (max " << s.max_px
            << " px, bias " << s.sum_dx_px / s.count << ", " << s.sum_dy_px / s.count << " px)";
}

void SpotAccuracy::Add(const SpotDetection& d, double x_px, double y_px) {
  if (!d.found()) {
    ++missed_[std::string(ToString(d.status))];
    return;
  }
  const Group g = d.saturated ? (d.clipped_by_edge ? kSaturatedEdge : kSaturatedInterior)
                              : (d.clipped_by_edge ? kEdge : kInterior);
  groups_[g].Add(d.x_px - x_px, d.y_px - y_px);
  all_.Add(d.x_px - x_px, d.y_px - y_px);
}

const char* SpotAccuracy::Name(Group g) {
  switch (g) {
    case kInterior:
      return "unsaturated interior";
    case kEdge:
      return "unsaturated edge";
    case kSaturatedInterior:
      return "saturated interior";
    case kSaturatedEdge:
      return "saturated edge";
  }
  return "?";
}

std::ostream& operator<<(std::ostream& os, const SpotAccuracy& a) {
  for (int g = 0; g < SpotAccuracy::kNumGroups; ++g)
    os << SpotAccuracy::Name(static_cast<SpotAccuracy::Group>(g)) << ": "
       << a.group(static_cast<SpotAccuracy::Group>(g)) << "\n";
  os << "all located: " << a.all();
  for (const auto& [status, n] : a.missed()) os << "\nnot located (" << status << "): " << n;
  return os;
}

}  // namespace lucent
