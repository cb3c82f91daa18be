#pragma once

// Selection (issue 4, stage 3): which frame lights each pixel xi. The paper samples the surface
// nearly regularly by keeping, for every pixel, the frame whose laser spot lies closest to the
// pixel's centre. A frame competes only for the pixel that contains its spot (pixel
// (floor x, floor y), SPEC.md §1), with the distance of the spot to that pixel's centre
// (c + 0.5, r + 0.5); the smaller distance wins, an equal distance goes to the smaller frame
// index. That is a total order on (distance, frame), so the winners do not depend on the order
// in which frames arrive, and a replayed offer (resume) changes nothing.
//
// The table is two flat row-major arrays (winning frame, its distance) that the run file can
// store as they are and hand back through FromArrays().
//
// Worked example: in a 4 x 4 field, frame 7 at (1.875, 2.5) takes pixel (1, 2) at distance
// 0.375; frame 3 at (1.25, 2.5) then takes it at 0.25 and reports frame 7 as superseded; frame 9
// at (1.75, 2.5) ties with frame 3 and loses.

#include <cstdint>
#include <ostream>
#include <vector>

namespace lucent {

// What an offer did.
enum class SelectionOutcome {
  kWon,      // The frame now lights its pixel (possibly superseding another).
  kLost,     // The pixel keeps a better-centred (or equally centred, lower-index) frame.
  kOutside,  // The spot lies outside the field, or its position is not finite.
};

std::ostream& operator<<(std::ostream& os, SelectionOutcome outcome);

// The answer to one offer.
struct SelectionUpdate {
  // Won, lost or outside.
  SelectionOutcome outcome = SelectionOutcome::kOutside;
  // The pixel the spot falls in (-1 when outside).
  int pixel_x = -1;
  int pixel_y = -1;
  // The frame this one replaced, or -1 (also -1 when the same frame was offered again).
  int64_t superseded_frame = -1;
  // Distance of the spot to the pixel centre in pixels.
  double distance_px = 0.0;
};

std::ostream& operator<<(std::ostream& os, const SelectionUpdate& update);

// Distance of a spot at (x_px, y_px) to the centre of the pixel containing it; the one function
// every comparison uses, so stored and recomputed distances agree bit for bit.
double SpotDistanceToPixelCentre(double x_px, double y_px);

// The winning frame of every pixel of a width x height field.
class SelectionTable {
 public:
  // No frame anywhere.
  SelectionTable(int width, int height);

  // Rebuilds a table from its arrays (as stored in a run file). Throws DataError when the sizes
  // disagree, a frame index is below -1, or a distance is negative or not finite where a frame
  // is set.
  static SelectionTable FromArrays(int width,
                                   int height,
                                   std::vector<int64_t> frame,
                                   std::vector<double> distance_px);

  // Offers frame `frame_index` (>= 0) with its spot at (x_px, y_px).
  SelectionUpdate Offer(int64_t frame_index, double x_px, double y_px);

  int width() const { return width_; }
  int height() const { return height_; }
  // The winning frame of pixel (x, y), or -1.
  int64_t Winner(int x, int y) const { return frame_[Index(x, y)]; }
  // Its spot's distance to the pixel centre (0 where no frame won).
  double Distance(int x, int y) const { return distance_px_[Index(x, y)]; }
  // Pixels that have a frame.
  int64_t num_selected() const;
  // Row-major arrays: winning frame per pixel (-1 = none) and its distance in pixels.
  const std::vector<int64_t>& frame() const { return frame_; }
  const std::vector<double>& distance_px() const { return distance_px_; }

  friend bool operator==(const SelectionTable& a, const SelectionTable& b) {
    return a.width_ == b.width_ && a.height_ == b.height_ && a.frame_ == b.frame_ &&
           a.distance_px_ == b.distance_px_;
  }

 private:
  size_t Index(int x, int y) const { return static_cast<size_t>(y) * width_ + x; }

  int width_ = 0;
  int height_ = 0;
  std::vector<int64_t> frame_;
  std::vector<double> distance_px_;
};

std::ostream& operator<<(std::ostream& os, const SelectionTable& table);

}  // namespace lucent
