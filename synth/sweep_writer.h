#pragma once

// Writes a synthetic sweep directory exactly as SPEC.md §2 describes it:
//
//   OUT/sweep.yaml                  format, pixel pitch, channels, frames: frames/*.exr,
//                                   noise_floor and saturation of the camera
//   OUT/frames/000000.exr ...       one frame per SweepPlan frame, in index order
//   OUT/truth/spots.csv             frame,x_px,y_px   (frames with exactly one laser spot inside
//                                                      the field: kind kSpot of sweep_plan.h)
//   OUT/truth/bad_frames.csv        frame,kind,object,x_px,y_px: only when the plan has decoy,
//                                   double-spot or off-field frames; then one row per thing each
//                                   frame that is not in spots.csv shows (object `spot` or
//                                   `glint`; a blank frame has one row with object `none` and
//                                   empty coordinates). Without it, a frame missing from
//                                   spots.csv shows no spot.
//   OUT/truth/heldout.csv           id,x_px,y_px
//   OUT/truth/heldout/0000.exr ...  the noise-free frames of the held-out spots
//   OUT/truth/...                   whatever the caller's truth hook adds (volumes, the scene;
//                                   SynthesizeSweep's diffuse and pattern truth images,
//                                   synth/truth.h)
//
// Each frame is render(x_px, y_px, frame_seed) (the exitant subsurface light of the laser at that
// spot, e.g. RenderSpot of synth/transport.h) through ApplyCamera with the spot's first-surface
// reflection; a frame without a spot is the camera's dark frame (nothing rendered). A double-spot
// frame is the sum of two renders and their reflections; an off-field frame renders its spot
// outside the field (the renderer must accept such centres); a decoy frame adds a glint, a
// Gaussian of decoy_sigma_px holding decoy_energy * decoy_colour[ch], to its spot's frame or to
// the dark frame. Held-out
// frames go through the same camera with every noise source off and are written as FLOAT.
//
// Everything is written into a hidden sibling directory (.OUT.tmp-PID) that is renamed to OUT
// once complete, so an interrupted or failed synth leaves no half sweep. Frames render in
// parallel with oneTBB; the seeds of a frame depend only on the writer's seed and the frame's
// index, so the output is bit-identical for any thread count.

#include "storage/frame.h"
#include "storage/sweep_manifest.h"
#include "synth/camera.h"
#include "synth/sweep_plan.h"

#include <atomic>
#include <cstdint>
#include <functional>
#include <ostream>
#include <string>
#include <vector>

namespace lucent {

// Renders the exitant light of the laser centred at (x_px, y_px): a Frame of the plan's size with
// the manifest's channels, in radiance units before the camera. Called from several threads at
// once; must be deterministic for its arguments.
using RenderSpotFn = std::function<Frame(double x_px, double y_px, uint64_t frame_seed)>;

// Progress: `done` of `total` frames (sweep and held-out) written; called under a lock.
using SweepProgressFn = std::function<void(int done, int total)>;

// Options of the writer.
struct SweepWriterOptions {
  // Worker threads; 0 = oneTBB's default. The output does not depend on it.
  int threads = 0;
  // Seed of the per-frame seeds given to the renderer and the camera noise.
  uint64_t seed = 1;
  // Standard deviation of the first-surface reflection in pixels (the beam's width on the
  // sample); used when the camera's first_surface is on.
  double reflection_sigma_px = 0.5;
  // Energy of the first-surface reflection in radiance units (see SpotReflectionEnergy).
  double reflection_energy = 0.0;
  // Standard deviation of a decoy's glint in pixels (> 0).
  double decoy_sigma_px = 1.0;
  // Energy of a decoy's glint in radiance units, as reflection_energy (> 0 when the plan has
  // decoy frames).
  double decoy_energy = 0.0;
  // Per-channel factor of the glint's energy (empty = 1 in every channel; else one per channel).
  std::vector<double> decoy_colour;
  // Replaces an existing, non-empty OUT (once the new sweep is complete); otherwise that is an
  // error before any work starts.
  bool overwrite = false;
  // Renders the held-out truth frames when set (e.g. with more paths); `render` otherwise.
  RenderSpotFn render_truth;
  // Called with the temporary truth/ folder before the rename, to add more ground truth; the
  // stop flag is checked again after it, so a long hook can end early and leave nothing.
  std::function<void(const std::string& truth_dir)> add_truth;
  // When set and true, the writer stops as soon as it can, removes what it wrote and returns a
  // summary with stopped = true.
  const std::atomic<bool>* stop = nullptr;

  // True when every field is in range; otherwise says why.
  bool Check(std::string* why) const;
};

// What WriteSweep did.
struct SweepWriteSummary {
  // Frames written, of which with a spot, and held-out frames written.
  int frames = 0;
  int spot_frames = 0;
  int heldout = 0;
  // Frames of the kinds decoy, double_spot and off_field (blanks are frames - spot_frames - these).
  int bad_frames = 0;
  // Values the camera clipped at saturation, over all sweep frames.
  int64_t saturated_values = 0;
  // True when the stop flag ended the run (and nothing was left behind).
  bool stopped = false;
  // Monte Carlo sweeps only (SynthesizeSweep of synth/scene.h fills them; 0 otherwise): the sweep
  // frames' real scattering events, and the seconds their transport took summed over the frames
  // (each frame's walks run on one thread, so events / seconds is the rate of one thread).
  uint64_t scattering_events = 0;
  double transport_seconds = 0.0;
};

std::ostream& operator<<(std::ostream& os, const SweepWriteSummary& summary);

// The manifest of a sweep of this plan and camera: the plan's pixel pitch, the channels, the
// camera's saturation, and as noise_floor the larger of the camera's noise_floor and read_noise
// (absent when both are 0, so that the fit estimates it).
SweepManifest SweepManifestFor(const SweepPlan& plan,
                               const CameraOptions& camera,
                               const std::vector<std::string>& channels);

// Writes the sweep directory out_dir (see the header comment). `manifest` gives the pitch,
// channels, noise_floor and saturation; its format and frames are set here. Throws
// std::invalid_argument when camera or options fail Check(), ConfigError when out_dir exists and
// overwrite is off (both before any work), DataError when a file cannot be written,
// std::logic_error when render returns a frame of another size or channels, and whatever render
// throws; in every case nothing is left behind.
SweepWriteSummary WriteSweep(const std::string& out_dir,
                             const SweepPlan& plan,
                             const CameraOptions& camera,
                             const SweepManifest& manifest,
                             const RenderSpotFn& render,
                             const SweepWriterOptions& options,
                             const SweepProgressFn& progress = {});

}  // namespace lucent
