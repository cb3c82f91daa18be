#pragma once

// Sweep directories with known truth for the end-to-end tests of `lucent fit` and `lucent
// render` (the library `lucent_test_sweeps`; the product never links it). The "test generator":
// synth/sweep_writer.h's WriteSweep with a render callback that returns the model-based glow of
// nodes/test_frames.h (an ExpProfile per channel, or the better dipole of a measured medium,
// optionally stretched), and the camera of synth/camera.h on top (first-surface reflection, shot
// and read noise, clipping):
//
//   frame(x_s, y_s) = Camera( glow_power * pitch^2 * Rd_ch(|xo - spot| in mm, theta) ,
//                             reflection(spot, sigma_px, energy) )
//
// A sweep and its noise-free twin share the plan (spots, frame order, held-out spots) and the
// manifest (noise floor and saturation of the noisy camera, so the fit keeps the same samples);
// only the camera's noise differs. The twin's fit is the "same variant fitted to noise-free
// data" of the issue's held-out criterion.

#include "model/error_metric.h"
#include "nodes/test_frames.h"
#include "storage/frame.h"
#include "storage/sweep_manifest.h"
#include "synth/camera.h"
#include "synth/sweep_plan.h"
#include "synth/sweep_writer.h"

#include <cstdint>
#include <ostream>
#include <string>
#include <vector>

namespace lucent::testing {

// Everything about a synthetic test sweep.
struct TestSweepOptions {
  // The glow: size, channels, pitch and the profiles or medium, stretch. Its reflection,
  // background, read noise and saturation are not used (the camera adds those).
  SpotSceneOptions scene;
  // Where the spots go; width, height and pitch are taken from the scene.
  SweepOptions plan;
  // The camera: noise, saturation, pixel type (noise_free is set for the twin).
  CameraOptions camera;
  // Standard deviation of the first-surface reflection in pixels.
  double reflection_sigma_px = 0.6;
  // Sum of the reflection over the frame, in frame units.
  double reflection_energy = 0.05;
  // Seed of the camera noise (the plan has its own).
  uint64_t seed = 1;
  // The plan's frames repeated this many times in a row (the same positions swept again).
  int copies = 1;

  // True when every part passes its Check(); otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const TestSweepOptions& options);

// A sweep written to disk.
struct TestSweep {
  // The sweep directory.
  std::string dir;
  // Its plan (spots in frame order, held-out spots).
  SweepPlan plan;
  // The manifest as written (frames resolved).
  SweepManifest manifest;
  // What the writer reported.
  SweepWriteSummary written;
};

std::ostream& operator<<(std::ostream& os, const TestSweep& sweep);

// 16 x 16 px at 0.1 mm, RGB, every pixel lit, the better dipole of marble (stretched 2x along
// 30 degrees when `anisotropic`; 0.37 at the spot, 0.05 at 1 mm), a first-surface reflection of
// energy 1 and sigma 0.5 px, shot noise of 1e5 photons per unit and read noise 2e-4 (about
// 1-2 % on the samples), no saturation.
TestSweepOptions SmallMarbleSweep(bool anisotropic);

// SmallMarbleSweep with a glow that the model can represent exactly: two exponential terms per
// channel (Eq. 1) with other fall-offs in R, G and B, about as broad as marble's.
TestSweepOptions SmallExpSweep(bool anisotropic);

// Writes the sweep of `options` into `dir` (which must not exist or be empty); throws what
// WriteSweep throws, std::invalid_argument when the options fail Check().
TestSweep WriteTestSweep(const std::string& dir, const TestSweepOptions& options);

// Writes the noise-free twin of WriteTestSweep(options) into `dir`: the same plan and manifest,
// the camera's noise off.
TestSweep WriteNoiseFreeTwin(const std::string& dir, const TestSweepOptions& options);

// The noise of a sweep against its twin as the fit sees it: for every spot frame, the RMS over
// the valid samples (every channel above 3 noise floors and below saturation, outside the lit
// pixel) of ln(noisy / noise-free), pooled over channels; then the mean over frames. A model
// that equals the truth reaches about this logE on the noisy sweep.
double NoiseLogError(const TestSweep& noisy, const TestSweep& twin);

// The held-out errors (SPEC.md §4, the sweep's noise floor and saturation) of the frames
// `rendered`/NNNN.exr (as `lucent render --spots` writes them) against the sweep's
// truth/heldout/NNNN.exr, one per held-out spot in plan order. Throws when a file is missing.
std::vector<HeldOutError> ScoreHeldOutFiles(const TestSweep& sweep, const std::string& rendered);

// The HeldOutOptions of a sweep: its manifest's noise floor and saturation.
HeldOutOptions HeldOutOptionsOf(const TestSweep& sweep);

// A fresh, empty directory under the system's temporary folder, unique to this process and
// `name`.
std::string FreshTempDir(const std::string& name);

// The rows of a CSV file split at commas (header included); empty when it cannot be read.
std::vector<std::vector<std::string>> ReadCsv(const std::string& path);

// The bytes of a file; empty when it cannot be read.
std::string ReadBytes(const std::string& path);

}  // namespace lucent::testing
