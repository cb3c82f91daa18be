#include "synth/sweep_plan.h"

#include "synth/split_mix.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>

namespace lucent {
namespace {

// Frame file names have 6 digits, held-out ones 4.
constexpr int64_t kMaxFrames = 1000000;
constexpr int kMaxHeldout = 10000;
// Draws per held-out spot before giving up.
constexpr int kHeldoutAttempts = 100000;

// Independent streams of random numbers of one seed.
enum Stream : uint64_t {
  kJitter = 1,
  kRepeatPick,
  kRepeatAngle,
  kOrder,
  kHeldout,
  kBadPlace,
  kBadOrder
};

// A uniform number in [0, 1) of (seed, stream, counter).
double Uniform(uint64_t seed, Stream stream, uint64_t counter) {
  // 0x73776565702d: "sweep-".
  return SplitMixUniform(seed, 0x73776565702dULL, stream, counter);
}

// An index in [0, n) of (seed, stream, counter).
size_t Pick(uint64_t seed, Stream stream, uint64_t counter, size_t n) {
  return std::min(n - 1, static_cast<size_t>(Uniform(seed, stream, counter) * n));
}

// Fisher-Yates with the counter-based numbers.
template <typename T>
void Shuffle(std::vector<T>* items, uint64_t seed, Stream stream) {
  for (size_t i = items->size(); i > 1; --i) {
    std::swap((*items)[i - 1], (*items)[Pick(seed, stream, i, i)]);
  }
}

int LitCount(int size, int margin, int step) { return (size - 2 * margin + step - 1) / step; }

}  // namespace

bool SweepOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (width_px < 1 || height_px < 1 || width_px > 16384 || height_px > 16384) {
    return fail("width_px and height_px must be in [1, 16384]");
  }
  if (!(std::isfinite(pixel_pitch_mm) && pixel_pitch_mm > 0.0)) {
    return fail("pixel_pitch_mm must be > 0");
  }
  if (step_px < 1) return fail("step_px must be at least 1");
  if (margin_px < 0 || 2 * margin_px >= std::min(width_px, height_px)) {
    return fail("margin_px must be >= 0 and leave at least one pixel");
  }
  if (!(jitter_px >= 0.0 && jitter_px < 0.5)) return fail("jitter_px must be in [0, 0.5)");
  if (!(repeat_fraction >= 0.0 && repeat_fraction <= 1.0)) {
    return fail("repeat_fraction must be in [0, 1]");
  }
  if (!(repeat_offset_px >= 0.0 && repeat_offset_px < 0.5)) {
    return fail("repeat_offset_px must be in [0, 0.5)");
  }
  if (blank_frames < 0) return fail("blank_frames must be >= 0");
  if (decoy_frames < 0) return fail("decoy_frames must be >= 0");
  if (double_spot_frames < 0) return fail("double_spot_frames must be >= 0");
  if (off_field_frames < 0) return fail("off_field_frames must be >= 0");
  // A double spot needs room for its second spot (only checked when there are any).
  if (!(double_spot_min_distance_px >= 1.0) ||
      (double_spot_frames > 0 &&
       !(double_spot_min_distance_px <= 0.5 * std::max(width_px, height_px)))) {
    return fail("double_spot_min_distance_px must be in [1, half the field's larger side]");
  }
  if (!(off_field_max_px > 0.5 && off_field_max_px <= 64.0)) {
    return fail("off_field_max_px must be in (0.5, 64]");
  }
  if (heldout < 0 || heldout > kMaxHeldout) return fail("heldout must be in [0, 10000]");
  if (!(heldout_min_distance_px >= 0.0 && heldout_min_distance_px < 0.5)) {
    return fail("heldout_min_distance_px must be in [0, 0.5)");
  }
  const int64_t lit =
      int64_t{LitCount(width_px, margin_px, step_px)} * LitCount(height_px, margin_px, step_px);
  const double bad =
      static_cast<double>(blank_frames) + decoy_frames + double_spot_frames + off_field_frames;
  if (static_cast<double>(lit) * (1.0 + repeat_fraction) + bad >= kMaxFrames) {
    return fail("the sweep would have more than 999999 frames");
  }
  return true;
}

std::ostream& operator<<(std::ostream& os, const SweepOptions& o) {
  return os << "SweepOptions{" << o.width_px << "x" << o.height_px << " px, " << o.pixel_pitch_mm
            << " mm/px, step " << o.step_px << ", margin " << o.margin_px << ", jitter "
            << o.jitter_px << ", repeat " << o.repeat_fraction << " at " << o.repeat_offset_px
            << " px, blank " << o.blank_frames << ", heldout " << o.heldout
            << " (>= " << o.heldout_min_distance_px << " px), shuffle " << o.shuffle << ", seed "
            << o.seed << "}";
}

const char* FrameKindName(FrameKind kind) {
  switch (kind) {
    case FrameKind::kSpot:
      return "spot";
    case FrameKind::kBlank:
      return "blank";
    case FrameKind::kDecoy:
      return "decoy";
    case FrameKind::kDoubleSpot:
      return "double_spot";
    case FrameKind::kOffField:
      return "off_field";
  }
  return "?";
}

std::ostream& operator<<(std::ostream& os, const SweepFrame& f) {
  os << "SweepFrame{" << f.index << ", ";
  if (f.kind == FrameKind::kBlank) return os << "no spot}";
  if (f.kind != FrameKind::kSpot) os << FrameKindName(f.kind) << " ";
  os << "(" << f.x_px << ", " << f.y_px << ") px";
  if (std::isfinite(f.x2_px)) os << ", (" << f.x2_px << ", " << f.y2_px << ") px";
  return os << "}";
}

std::ostream& operator<<(std::ostream& os, const HeldoutSpot& s) {
  return os << "HeldoutSpot{" << s.id << ", (" << s.x_px << ", " << s.y_px << ") px}";
}

std::ostream& operator<<(std::ostream& os, const SweepPlan& p) {
  int spots = 0;
  for (const SweepFrame& f : p.frames) spots += f.has_spot;
  return os << "SweepPlan{" << p.width_px << "x" << p.height_px << " px, " << p.frames.size()
            << " frames (" << spots << " with a spot), " << p.heldout.size() << " held out}";
}

SweepPlan PlanSweep(const SweepOptions& o) {
  SweepPlan plan;
  plan.width_px = o.width_px;
  plan.height_px = o.height_px;
  plan.pixel_pitch_mm = o.pixel_pitch_mm;

  // The first pass: one jittered spot per lit pixel, in raster order.
  std::vector<SweepFrame> spots;
  for (int r = o.margin_px; r < o.height_px - o.margin_px; r += o.step_px) {
    for (int c = o.margin_px; c < o.width_px - o.margin_px; c += o.step_px) {
      const uint64_t k = 2 * spots.size();
      SweepFrame f;
      f.x_px = c + 0.5 + o.jitter_px * (2.0 * Uniform(o.seed, kJitter, k) - 1.0);
      f.y_px = r + 0.5 + o.jitter_px * (2.0 * Uniform(o.seed, kJitter, k + 1) - 1.0);
      spots.push_back(f);
    }
  }
  // The repeats: a random subset of the lit pixels, off-centre, in raster order.
  const size_t lit = spots.size();
  std::vector<size_t> picked(lit);
  for (size_t i = 0; i < lit; ++i) picked[i] = i;
  Shuffle(&picked, o.seed, kRepeatPick);
  picked.resize(static_cast<size_t>(std::llround(o.repeat_fraction * lit)));
  std::sort(picked.begin(), picked.end());
  for (size_t i : picked) {
    const double angle = 2.0 * std::numbers::pi * Uniform(o.seed, kRepeatAngle, i);
    SweepFrame f;
    f.x_px = std::floor(spots[i].x_px) + 0.5 + o.repeat_offset_px * std::cos(angle);
    f.y_px = std::floor(spots[i].y_px) + 0.5 + o.repeat_offset_px * std::sin(angle);
    spots.push_back(f);
  }
  // The bad frames in a random order, spread evenly (or shuffled in with the rest).
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::vector<SweepFrame> bad;
  SweepFrame blank;
  blank.has_spot = false;
  blank.kind = FrameKind::kBlank;
  blank.x_px = blank.y_px = nan;
  bad.assign(o.blank_frames, blank);
  uint64_t place = 0;
  auto uniform_x = [&] { return o.width_px * Uniform(o.seed, kBadPlace, place++); };
  auto uniform_y = [&] { return o.height_px * Uniform(o.seed, kBadPlace, place++); };
  for (int i = 0; i < o.decoy_frames; ++i) {
    SweepFrame f = blank;
    f.kind = FrameKind::kDecoy;
    f.x2_px = uniform_x();
    f.y2_px = uniform_y();
    if (i % 2 == 1) {
      f.x_px = uniform_x();
      f.y_px = uniform_y();
    }
    bad.push_back(f);
  }
  const double apart2 = o.double_spot_min_distance_px * o.double_spot_min_distance_px;
  for (int i = 0; i < o.double_spot_frames; ++i) {
    SweepFrame f = blank;
    f.kind = FrameKind::kDoubleSpot;
    f.x_px = uniform_x();
    f.y_px = uniform_y();
    // Check() keeps the distance below half the larger side, so a place is found quickly.
    do {
      f.x2_px = uniform_x();
      f.y2_px = uniform_y();
    } while ((f.x2_px - f.x_px) * (f.x2_px - f.x_px) + (f.y2_px - f.y_px) * (f.y2_px - f.y_px) <
             apart2);
    bad.push_back(f);
  }
  for (int i = 0; i < o.off_field_frames; ++i) {
    SweepFrame f = blank;
    f.kind = FrameKind::kOffField;
    const size_t side = Pick(o.seed, kBadPlace, place++, 4);
    // Beyond the border by (0.5, off_field_max_px]: the spot's own pixel is outside.
    const double beyond =
        0.5 + (o.off_field_max_px - 0.5) * (1.0 - Uniform(o.seed, kBadPlace, place++));
    f.x_px = uniform_x();
    f.y_px = uniform_y();
    if (side == 0) f.x_px = -beyond;
    if (side == 1) f.x_px = o.width_px + beyond;
    if (side == 2) f.y_px = -beyond;
    if (side == 3) f.y_px = o.height_px + beyond;
    bad.push_back(f);
  }
  // Only blanks: their order does not matter (and the plan stays as it was before the other kinds).
  if (bad.size() > static_cast<size_t>(o.blank_frames)) Shuffle(&bad, o.seed, kBadOrder);
  const size_t with_spot = spots.size();
  const size_t num_bad = bad.size();
  plan.frames.reserve(with_spot + num_bad);
  for (size_t i = 0, b = 0; i < with_spot || b < num_bad;) {
    // Bad frame b goes after (b + 1) * with_spot / (bad + 1) spot frames.
    const size_t due = (b + 1) * with_spot / (num_bad + 1);
    if (b < num_bad && i >= due) {
      plan.frames.push_back(bad[b++]);
    } else {
      plan.frames.push_back(spots[i++]);
    }
  }
  if (o.shuffle) Shuffle(&plan.frames, o.seed, kOrder);
  for (size_t i = 0; i < plan.frames.size(); ++i) plan.frames[i].index = static_cast<int>(i);

  // Held-out spots anywhere in the pixels the lit grid spans (inside the margins, and not beyond
  // the last lit row or column of a sparse sweep, where the fit has no model to predict them
  // with), far enough from every spot of the sweep. The spots are bucketed by pixel; a held-out
  // spot need only look at the 3 x 3 pixels around it.
  const double min_d2 = o.heldout_min_distance_px * o.heldout_min_distance_px;
  std::vector<std::vector<std::pair<double, double>>> bucket(static_cast<size_t>(o.width_px) *
                                                             o.height_px);
  for (const SweepFrame& f : spots) {
    const int c = std::clamp(static_cast<int>(std::floor(f.x_px)), 0, o.width_px - 1);
    const int r = std::clamp(static_cast<int>(std::floor(f.y_px)), 0, o.height_px - 1);
    bucket[static_cast<size_t>(r) * o.width_px + c].emplace_back(f.x_px, f.y_px);
  }
  // The last lit column (row) is margin + step k for the largest k inside the margins.
  auto span = [&](int size) {
    const int inner = size - 2 * o.margin_px;
    return inner < 1 ? static_cast<double>(inner)
                     : static_cast<double>((inner - 1) / o.step_px * o.step_px + 1);
  };
  const double span_x = span(o.width_px), span_y = span(o.height_px);
  uint64_t counter = 0;
  for (int id = 0; id < o.heldout; ++id) {
    bool placed = false;
    for (int attempt = 0; attempt < kHeldoutAttempts && !placed; ++attempt) {
      const double x = o.margin_px + span_x * Uniform(o.seed, kHeldout, counter++);
      const double y = o.margin_px + span_y * Uniform(o.seed, kHeldout, counter++);
      const int c = static_cast<int>(std::floor(x)), r = static_cast<int>(std::floor(y));
      bool clear = true;
      for (int rr = std::max(0, r - 1); clear && rr <= std::min(o.height_px - 1, r + 1); ++rr) {
        for (int cc = std::max(0, c - 1); clear && cc <= std::min(o.width_px - 1, c + 1); ++cc) {
          for (const auto& [sx, sy] : bucket[static_cast<size_t>(rr) * o.width_px + cc]) {
            if ((sx - x) * (sx - x) + (sy - y) * (sy - y) < min_d2) {
              clear = false;
              break;
            }
          }
        }
      }
      if (clear) {
        plan.heldout.push_back(HeldoutSpot{id, x, y});
        placed = true;
      }
    }
    if (!placed) {
      throw std::runtime_error("PlanSweep: no place for held-out spot " + std::to_string(id) +
                               " at least " + std::to_string(o.heldout_min_distance_px) +
                               " px from every spot of the sweep");
    }
  }
  return plan;
}

}  // namespace lucent
