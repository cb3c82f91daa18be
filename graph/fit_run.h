#pragma once

// `lucent fit` as oneTBB flow graphs over the stage bodies of nodes/, with the run file
// (storage/run_file.h) as the single source of truth.
//
//   0. set-up      the first frames give the field, channels and, when sweep.yaml has none,
//                  the noise floor (nodes/noise_floor.h); when the config sets none, the laser
//                  beam's sigma and the least reflection of a spot
//                  (SweepBeamSigma, SweepMinReflectionFlux of nodes/spot_detector.h); the run
//                  file is created or resumed.
//   1. detection   input (frame index) -> limiter -> decode + DetectSpot (parallel)
//                  -> sequencer (frame order) -> writer (frames table, commits) -> decrement.
//   2. selection   every frame with a spot is offered in index order (nodes/selection.h): the
//                  best-centred frame per pixel wins; written once.
//   3. fitting     input (lit point) -> limiter -> decode the winner + BinSamples + FitVariants
//                  (parallel) -> sequencer (point order) -> writer (samples, models, commits).
//                  Frames that lost the selection are never decoded again.
//   4. texture     Eq. 6 per variant from the stored samples (read back, never all in memory).
//   5. error       logE(xi) per variant and channel with that variant's texture (SPEC.md §4),
//                  the Table-1 summary.
//
// Memory: at most frames_in_flight frames (or points' samples) are alive in a graph, whatever
// the number of frames; the selection and textures are per pixel. Resume: every stage starts
// where the run file's last commit left it, and since every stage is deterministic (ordered
// writers, order-independent sums, samples rounded to their stored precision before fitting),
// a resumed run ends with the same parameters as an uninterrupted one.

#include "nodes/fit_config.h"
#include "storage/run_file.h"
#include "storage/sweep_manifest.h"

#include <atomic>
#include <cstdint>
#include <functional>
#include <limits>
#include <ostream>
#include <string>
#include <vector>

namespace lucent {

// Where a run stands, for progress reports.
struct FitProgress {
  // "detection", "fitting", "texture" or "error".
  std::string stage;
  // Items done and in all in this stage (frames or points).
  int64_t done = 0;
  int64_t total = 0;
};

// What `lucent fit` does.
struct FitRunOptions {
  // The sweep directory (SPEC.md §2), its manifest already loaded.
  std::string sweep_dir;
  SweepManifest manifest;
  // The run file to write.
  std::string run_path;
  // Continue the run in run_path instead of starting a new one.
  bool resume = false;
  // Replace a file at run_path that is not a Lucent run file.
  bool overwrite_foreign = false;
  FitConfig config;
  // Set by a signal handler: the graphs stop taking new work, commit and return.
  const std::atomic<bool>* stop = nullptr;
  // Called from the writer thread as work completes.
  std::function<void(const FitProgress&)> progress;
};

// Counts of one run (this invocation and what the run file held before, together).
// How many skipped frames FitRunSummary lists by name and reason (the summary of `lucent fit`).
inline constexpr int kListedSkippedFrames = 10;

struct FitRunSummary {
  int64_t frames = 0;
  // Frames per detection outcome, and of those with a spot: used, superseded; outside the field:
  // detected outside the frame (FrameStatus::kOutside) or found in the frame but outside the
  // field.
  int64_t frames_spot = 0;
  int64_t frames_no_spot = 0;
  int64_t frames_multiple_spots = 0;
  int64_t frames_saturated_blob = 0;
  int64_t frames_unreadable = 0;
  int64_t frames_bad_data = 0;
  int64_t frames_used = 0;
  int64_t frames_superseded = 0;
  int64_t frames_outside = 0;
  // Frames skipped (every status but a spot), and the first kListedSkippedFrames of them in
  // sweep order, each with its name and reason (the run file's frames table has them all).
  int64_t frames_skipped = 0;
  std::vector<FrameRecord> skipped_frames;
  // Lit points (pixels with a winning frame) and the field size.
  int64_t points = 0;
  int64_t pixels = 0;
  // Samples stored.
  int64_t samples = 0;
  // The fit stage's counters of this invocation.
  FitStageCounters fitting;
  // The noise floor used, and whether it was estimated.
  double noise_floor = 0.0;
  bool noise_floor_estimated = false;
  // The laser beam's sigma (pixels) the detector held its fits to, and whether it was estimated
  // from frames spread over the sweep; 0 when fitted per frame (too few clean spots; meshes).
  double beam_sigma_px = 0.0;
  bool beam_sigma_estimated = false;
  // The least reflection flux of a spot the detector used (SweepMinReflectionFlux of
  // nodes/spot_detector.h, frame units), and whether it was estimated; 0 when off.
  double min_reflection_flux = 0.0;
  bool min_reflection_flux_estimated = false;
  // The spread of the reflection over the sweep's clean spots, where it was estimated (NaN else):
  // above kMaxReflectionSpread the detector used no least reflection.
  double reflection_spread = std::numeric_limits<double>::quiet_NaN();
  // Per variant, in config order.
  std::vector<VariantSpec> variants;
  std::vector<VariantSummary> variant_summary;
  // Wall time of this invocation.
  double seconds = 0.0;
  // True when the stop flag ended the run early (the run file is resumable).
  bool stopped = false;
};

std::ostream& operator<<(std::ostream& os, const FitRunSummary& summary);

// The sweep's identity: format, pitch, channels, and every frame's name and size in bytes.
std::string SweepFingerprint(const std::string& sweep_dir, const SweepManifest& manifest);

// Runs (or resumes) the fit. Throws DataError for bad data that stops the whole run (no
// readable frame, no frame with a spot, a run file that is not ours or of another sweep or
// config) and ConfigError for a bad config. Single bad frames are skipped and counted.
FitRunSummary RunFit(const FitRunOptions& options);

}  // namespace lucent
