#include "nodes/selection.h"

#include "storage/errors.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>

namespace lucent {

std::ostream& operator<<(std::ostream& os, SelectionOutcome outcome) {
  switch (outcome) {
    case SelectionOutcome::kWon:
      return os << "won";
    case SelectionOutcome::kLost:
      return os << "lost";
    case SelectionOutcome::kOutside:
      return os << "outside";
  }
  return os << "unknown";
}

std::ostream& operator<<(std::ostream& os, const SelectionUpdate& u) {
  os << "SelectionUpdate{" << u.outcome;
  if (u.outcome != SelectionOutcome::kOutside)
    os << " pixel (" << u.pixel_x << ", " << u.pixel_y << ") at " << u.distance_px << " px";
  if (u.superseded_frame >= 0) os << ", superseded frame " << u.superseded_frame;
  return os << "}";
}

double SpotDistanceToPixelCentre(double x_px, double y_px) {
  return std::hypot(x_px - (std::floor(x_px) + 0.5), y_px - (std::floor(y_px) + 0.5));
}

SelectionTable::SelectionTable(int width, int height) : width_(width), height_(height) {
  if (width < 0 || height < 0)
    throw std::invalid_argument("SelectionTable: negative size " + std::to_string(width) + "x" +
                                std::to_string(height));
  frame_.assign(static_cast<size_t>(width) * height, -1);
  distance_px_.assign(frame_.size(), 0.0);
}

SelectionTable SelectionTable::FromArrays(int width,
                                          int height,
                                          std::vector<int64_t> frame,
                                          std::vector<double> distance_px) {
  const std::string where = "selection table";
  if (width < 0 || height < 0)
    throw DataError(where + ": negative size " + std::to_string(width) + "x" +
                    std::to_string(height));
  const size_t n = static_cast<size_t>(width) * height;
  if (frame.size() != n || distance_px.size() != n)
    throw DataError(where + ": arrays of " + std::to_string(frame.size()) + " and " +
                    std::to_string(distance_px.size()) + " entries for a " + std::to_string(width) +
                    "x" + std::to_string(height) + " field");
  // A spot is at most sqrt(0.5) px from the centre of the pixel that contains it.
  constexpr double kMaxDistance = 0.7071067811865476;
  for (size_t i = 0; i < n; ++i) {
    const bool bad_frame = frame[i] < -1;
    const bool bad_distance =
        frame[i] >= 0 && !(distance_px[i] >= 0.0 && distance_px[i] <= kMaxDistance);
    if (bad_frame || bad_distance)
      throw DataError(where + ": pixel (" + std::to_string(i % std::max(width, 1)) + ", " +
                      std::to_string(i / std::max(width, 1)) + ") holds frame " +
                      std::to_string(frame[i]) + " at distance " + std::to_string(distance_px[i]));
  }
  SelectionTable table(0, 0);
  table.width_ = width;
  table.height_ = height;
  table.frame_ = std::move(frame);
  table.distance_px_ = std::move(distance_px);
  return table;
}

SelectionUpdate SelectionTable::Offer(int64_t frame_index, double x_px, double y_px) {
  if (frame_index < 0)
    throw std::invalid_argument("SelectionTable::Offer: negative frame index " +
                                std::to_string(frame_index));
  SelectionUpdate update;
  if (!std::isfinite(x_px) || !std::isfinite(y_px) || x_px < 0.0 || y_px < 0.0 || x_px >= width_ ||
      y_px >= height_)
    return update;
  update.pixel_x = static_cast<int>(std::floor(x_px));
  update.pixel_y = static_cast<int>(std::floor(y_px));
  update.distance_px = SpotDistanceToPixelCentre(x_px, y_px);
  const size_t i = Index(update.pixel_x, update.pixel_y);
  const int64_t current = frame_[i];
  if (current == frame_index) {
    // A replayed offer: the frame keeps the pixel (a frame has one spot, so one distance).
    update.outcome = SelectionOutcome::kWon;
    return update;
  }
  const bool better = current < 0 || update.distance_px < distance_px_[i] ||
                      (update.distance_px == distance_px_[i] && frame_index < current);
  if (!better) {
    update.outcome = SelectionOutcome::kLost;
    return update;
  }
  update.outcome = SelectionOutcome::kWon;
  update.superseded_frame = current;
  frame_[i] = frame_index;
  distance_px_[i] = update.distance_px;
  return update;
}

int64_t SelectionTable::num_selected() const {
  return std::count_if(frame_.begin(), frame_.end(), [](int64_t f) { return f >= 0; });
}

std::ostream& operator<<(std::ostream& os, const SelectionTable& t) {
  os << "SelectionTable{" << t.width() << "x" << t.height() << ", " << t.num_selected()
     << " pixels selected";
  // Small tables print their winners, so a failing test shows them.
  if (t.width() * static_cast<int64_t>(t.height()) <= 64) {
    os << ":";
    for (int y = 0; y < t.height(); ++y) {
      os << (y ? " /" : "");
      for (int x = 0; x < t.width(); ++x) os << " " << t.Winner(x, y);
    }
  }
  return os << "}";
}

}  // namespace lucent
