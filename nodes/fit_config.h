#pragma once

// The fit config of `lucent fit --config FIT.yaml` (configs/fit/*.yaml): one section per stage
// whose keys mirror the fields of that stage's Options struct, so a preset reads like the code.
// Unknown keys are errors (storage/yaml_config.h). A key that is absent keeps the default.
//
//   variants: [iso_channel, iso_shared, seg8_shared, dipole_jensen]   # nodes/fit_variants.h
//   detection: {min_snr: 10, ...}        # SpotDetectorOptions (saturation/noise from the sweep)
//   noise:     {min_distance_px: 12}     # NoiseFloorOptions, used when sweep.yaml has none
//   binning:   {noise_threshold: 1.5, max_radius_mm: 5}  # SampleBinningOptions
//   fitting:   {max_terms: 3, outlier_sigmas: 5, isotropy_test: true, ...}
//                                        # ExpFitOptions + the FitStageOptions switches
//   dipole:    {eta: 1.3}                # DipoleFitOptions
//   texture:   {min_noise_multiple: 10, max_saturation_fraction: 0.5, min_radius_px: 2}
//   pipeline:  {frames_in_flight: 8, threads: 0, commit_every: 64}
//
// The canonical text lists every effective value in a fixed order: two configs that mean the
// same (a preset and the defaults it spells out) have the same text, which is the run file's
// config fingerprint.

#include "nodes/fit_variants.h"
#include "nodes/mesh_samples.h"
#include "nodes/noise_floor.h"
#include "nodes/sample_binning.h"
#include "nodes/spot_detector.h"

#include <string>
#include <vector>

namespace lucent {

// Which samples enter the modulation texture (Eq. 6): medium intensities only.
struct TextureStageOptions {
  // t2 = this many noise floors: below it camera noise dominates.
  double min_noise_multiple = 10.0;
  // t1 = this fraction of the saturation (when the sweep has one).
  double max_saturation_fraction = 0.5;
  // Samples closer than this to the spot (single scattering, the spot's reflection) stay out.
  double min_radius_px = 2.0;

  bool Check(std::string* why) const;
};

// How the flow graph runs.
struct PipelineOptions {
  // Frames decoded at once (the limiter of the graph); bounds memory.
  int frames_in_flight = 8;
  // Worker threads; 0 = all cores.
  int threads = 0;
  // Points (or 4x as many frames) between two commits of the run file.
  int commit_every = 64;

  bool Check(std::string* why) const;
};

// Everything `lucent fit` is configured with.
struct FitConfig {
  // The model variants to fit, in report order.
  std::vector<std::string> variants = {
      "iso_channel", "iso_shared", "seg8_shared", "seg12_channel", "dipole_jensen"};
  SpotDetectorOptions detection;
  NoiseFloorOptions noise;
  SampleBinningOptions binning;
  FitStageOptions fitting;
  TextureStageOptions texture;
  // Mesh sweeps only: when a per-vertex fit counts as stable (nodes/mesh_samples.h).
  MeshStabilityOptions mesh;
  PipelineOptions pipeline;

  // The variants as specs (ConfigError for an unknown name).
  std::vector<VariantSpec> VariantSpecs() const;
  // Every effective value, one "section.key: value" per line in a fixed order.
  std::string CanonicalText() const;
  // True when every section passes its Check() and the variants are known and distinct.
  bool Check(std::string* why) const;
};

// Reads a fit config file; ConfigError naming the file and key for unknown or mistyped keys and
// for values that fail Check().
// The config a mesh sweep is fitted with when none is given (configs/fit/mesh.yaml): the
// variants Eq. 9 (iso_shared, the paper's Section 5 model), its per-channel twin, the
// tangent-frame 8-segment variant and the dipole baseline; samples above 3 noise floors
// (kMeshNoiseThreshold: the mesh binning has no reach test, so a lower threshold would pass
// the vertices of pure noise far from the light that the planar reach test cuts).
FitConfig MeshDefaultFitConfig();
inline constexpr double kMeshNoiseThreshold = 3.0;

FitConfig LoadFitConfig(const std::string& path);
// As LoadFitConfig from text; `where` names it in messages.
FitConfig ParseFitConfig(const std::string& text, const std::string& where);

}  // namespace lucent
