#pragma once

// Where the laser goes in a synthetic sweep, frame by frame, and where the held-out spots are.
//
// The lit pixels are every step_px-th pixel of the field in x and y, starting at margin_px from
// the border (step 1 lights every pixel; step k a sparse sweep whose gaps the fit interpolates).
// Each lit pixel (c, r) gets one frame with the spot at its centre plus a uniform jitter:
//   x_px = c + 0.5 + jitter_px * (2u - 1),  y_px = r + 0.5 + jitter_px * (2u' - 1).
// A fraction repeat_fraction of the lit pixels get a second frame, repeat_offset_px off the centre
// in a random direction, so that the fit's choice of the best-centred frame matters. blank_frames
// frames show no spot (laser off). The frames are in raster order, repeats after the first pass,
// blanks spread evenly, unless shuffle permutes them all; a frame's index is its place in that
// order (the file frames/NNNNNN.exr).
//
// The bad frames a new user's rig produces join the blanks (all default to none):
//   decoy        a bright stray glint that is not a laser spot (a Gaussian blob without glow,
//                centre uniform in the field); every second decoy frame also shows a laser spot
//   double_spot  two laser spots in one frame, at least double_spot_min_distance_px apart
//   off_field    one laser spot whose centre lies outside the field, up to off_field_max_px beyond
//                a border chosen at random, so that only its glow crosses into the field
// Their positions are uniform in the field (the spot of a decoy frame too); they and the blanks
// are spread evenly in a random order among the spot frames. Only frames with exactly one laser
// spot inside the field (kind kSpot) have has_spot set.
//
// Held-out spots are sub-pixel positions inside the margins, within the pixels the lit grid spans
// (a sparse sweep's last lit row and column end it: beyond them the fit has no lit point to
// predict from), that are at least heldout_min_distance_px from every spot of the sweep: the
// honest test of SPEC.md §4.
//
// Everything is drawn from counter-based random numbers of the seed: the same options give the
// same plan.

#include <cstdint>
#include <limits>
#include <ostream>
#include <string>
#include <vector>

namespace lucent {

// Options of a synthetic sweep's laser positions.
struct SweepOptions {
  // Width and height of the camera's field in pixels.
  int width_px = 32;
  int height_px = 32;
  // Size of one pixel on the sample in mm (written to sweep.yaml).
  double pixel_pitch_mm = 0.1;
  // Light every step_px-th pixel in x and y (1 = every pixel).
  int step_px = 1;
  // Pixels at the border that get no spot and no held-out spot.
  int margin_px = 0;
  // Largest sub-pixel jitter of a spot from its pixel centre, per axis, in pixels, in [0, 0.5).
  double jitter_px = 0.05;
  // Fraction of the lit pixels that get a second, off-centre frame, in [0, 1].
  double repeat_fraction = 0.0;
  // Distance of a repeated spot from its pixel centre in pixels, in [0, 0.5).
  double repeat_offset_px = 0.3;
  // Frames without a spot.
  int blank_frames = 0;
  // Frames with a decoy glint (every second one with a laser spot too).
  int decoy_frames = 0;
  // Frames with two laser spots.
  int double_spot_frames = 0;
  // Frames whose one laser spot is centred outside the field.
  int off_field_frames = 0;
  // Smallest distance of the two spots of a double-spot frame in pixels, >= 1 (and at most half
  // the field's larger side when there are double spots).
  double double_spot_min_distance_px = 4.0;
  // Largest distance of an off-field spot's centre beyond the border in pixels, in (0.5, 64].
  double off_field_max_px = 3.0;
  // Held-out spot positions (not in the sweep), at most 10000.
  int heldout = 8;
  // Smallest distance of a held-out spot from every spot of the sweep in pixels, in [0, 0.5).
  double heldout_min_distance_px = 0.2;
  // Permutes the frames (the fit must not rely on raster order).
  bool shuffle = false;
  // Seed of the jitter, the repeats, the blanks' places, the order and the held-out spots.
  uint64_t seed = 1;

  // True when every field is in range; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const SweepOptions& options);

// What a frame shows.
enum class FrameKind {
  // Exactly one laser spot, centred inside the field: the frames of truth/spots.csv.
  kSpot,
  // No spot (laser off).
  kBlank,
  // A stray glint at (x2_px, y2_px), and a laser spot at (x_px, y_px) unless those are NaN.
  kDecoy,
  // Two laser spots, at (x_px, y_px) and (x2_px, y2_px).
  kDoubleSpot,
  // One laser spot centred at (x_px, y_px) outside the field.
  kOffField,
};

// "spot", "blank", "decoy", "double_spot", "off_field" (the names of truth/bad_frames.csv).
const char* FrameKindName(FrameKind kind);

// One frame of the sweep.
struct SweepFrame {
  // Place in the sweep: the frame file frames/NNNNNN.exr.
  int index = 0;
  // True only for kind kSpot: exactly one laser spot, inside the field.
  bool has_spot = true;
  // What the frame shows.
  FrameKind kind = FrameKind::kSpot;
  // Centre of the (first) laser spot in pixels; NaN when the frame shows none.
  double x_px = 0.0;
  double y_px = 0.0;
  // The second spot of a double-spot frame or a decoy's glint in pixels; NaN otherwise.
  double x2_px = std::numeric_limits<double>::quiet_NaN();
  double y2_px = std::numeric_limits<double>::quiet_NaN();
};

std::ostream& operator<<(std::ostream& os, const SweepFrame& frame);

// One held-out spot.
struct HeldoutSpot {
  // 0, 1, ...: the file truth/heldout/NNNN.exr.
  int id = 0;
  // Spot centre in pixels.
  double x_px = 0.0;
  double y_px = 0.0;
};

std::ostream& operator<<(std::ostream& os, const HeldoutSpot& spot);

// The planned sweep.
struct SweepPlan {
  // Field size in pixels and pixel pitch, as in the options.
  int width_px = 0;
  int height_px = 0;
  double pixel_pitch_mm = 0.0;
  // Frames in index order (frames[i].index == i).
  std::vector<SweepFrame> frames;
  // Held-out spots in id order.
  std::vector<HeldoutSpot> heldout;
};

std::ostream& operator<<(std::ostream& os, const SweepPlan& plan);

// Plans the sweep; options must pass Check(). Throws std::runtime_error in the rare case that a
// held-out spot finds no place far enough from the sweep's spots.
SweepPlan PlanSweep(const SweepOptions& options);

}  // namespace lucent
