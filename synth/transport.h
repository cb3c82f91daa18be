#pragma once

// Monte Carlo light transport through a Volume (synth/volume.h): the ground truth of the
// synthetic sweeps. A laser beam hits the surface z = 0; the part that the surface does not
// reflect (Fresnel) refracts into the material and random-walks through it:
//   - free flights by delta (Woodcock) tracking against the channel's majorant sigma_t, or in
//     closed form t = -ln(u) / sigma_t where the volume is homogeneous;
//   - at a real collision the weight is multiplied by the albedo (the rest is absorbed) and the
//     direction is drawn from the Henyey-Greenstein phase function;
//   - at the top surface (and the bottom of a finite slab) the weight w (1 - F) leaves the
//     material and w F is reflected back (F: unpolarised Fresnel reflectance, total internal
//     reflection included);
//   - Russian roulette below a weight threshold, so the estimate stays unbiased.
// Channels with identical properties share one walk; others get a walk each.
//
// Random numbers are counter-based: the stream of path i depends only on (seed, i), and the
// paths are summed in a fixed block order, so a frame is bit-identical for any thread count.
//
// The frame holds the subsurface light only (the camera model adds the first-surface reflection
// of the spot, F(cos_i) * power, with FresnelDielectric below). Two estimators fill it
// (TransportOptions::estimator):
//   - exit: each path deposits w (1 - F) in the pixel where it leaves the top surface. Pixel
//     value = power * (flux leaving through the pixel) / (pixel area in mm^2 * pi): the radiance
//     of a Lambertian emitter with that exitance, so pi * value / power is Rd averaged over the
//     pixel in 1/mm^2, directly comparable with model/dipole.h. With exit_cone_deg < 90 only
//     light leaving within that angle of the normal (in air) counts, scaled by the cone's
//     projected solid angle pi sin^2: the mean radiance over the cone, which tends to the
//     radiance straight up as the cone closes (a check of next_event, not for sweeps).
//   - next_event (the default): the radiance that the orthographic camera looking straight down
//     sees, per unit of beam power, averaged over the pixel. At every real scattering vertex v
//     the walk adds, in the pixel directly above v,
//       w albedo(v) p_HG(d . z) T(v -> surface along +z) (1 - F(1)) / eta^2 / pixel area,
//     w the weight arriving at v, d its direction of travel, T the transmittance (closed form
//     in a homogeneous volume; in a heterogeneous one exp of the optical depth summed over the
//     voxels of the column, exact for the piecewise constant grid: synth/scene_volumes.h
//     ColumnOpticalDepth), F(1) the
//     Fresnel reflectance at normal exit and 1 / eta^2 the radiance change on refraction into
//     the lower index (L / n^2 is invariant). On a finite slab the path down to the bottom,
//     reflected there (F(1)) and up through the slab is added too (closed form with every
//     further pair of reflections when homogeneous; heterogeneous slabs stop after the first,
//     a relative error <= F(1)^2 = 3e-4 at eta 1.3). The walk itself goes on as before; its
//     exits only feed the stats. Every vertex under the field contributes, not just the few
//     paths that leave through a far pixel: transport_test measured 9x lower per-pixel variance
//     1-3 mm from the spot for the same paths, at 1.4x the cost per event of the exit
//     estimator in the veins of transport_benchmark. Exitant light is not Lambertian, so this
//     radiance differs from the exit estimator's pi-scaled exitance: 10 % below it within 1 mean
//     free path of the spot, 3-4 % above it at 2-5 (albedo 0.99, eta 1.3; transport_test prints
//     it).
// Both are unbiased for their quantity; transport_test checks that they agree (next_event
// against a narrow exit cone) on homogeneous and heterogeneous volumes.

#include "storage/frame.h"
#include "storage/yaml_config.h"
#include "synth/volume.h"

#include <cstdint>
#include <ostream>
#include <string>
#include <string_view>
#include <vector>

namespace lucent {

// The laser beam.
struct LaserOptions {
  // Angle of the beam from the surface normal in degrees, in [0, 90).
  double incidence_deg = 0.0;
  // Direction the beam travels along the surface, degrees from +x towards +y.
  double azimuth_deg = 0.0;
  // Standard deviation of the Gaussian beam profile (perpendicular to the beam) in mm; 0 = a
  // pencil beam.
  double sigma_mm = 0.02;
  // When > 0 the beam is instead uniform over a square of this side in pixels centred on the
  // spot (a pixel-sized source makes source and detector interchangeable: reciprocity tests).
  double square_px = 0.0;
  // When true the light arrives from the whole hemisphere, cosine-distributed, instead of along
  // the beam direction (uniform illumination; reciprocity tests).
  bool diffuse = false;
  // Total power of the beam in frame units.
  double power = 1.0;

  // True when every field is in range; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const LaserOptions& options);

// Reads a scene's `laser:` section (keys as the fields); ConfigError naming the key when bad.
LaserOptions ParseLaserOptions(const YamlMap& section);

// What the frame estimates (see the header comment).
enum class TransportEstimator { kExit, kNextEvent };

// "exit" or "next_event".
std::string_view TransportEstimatorName(TransportEstimator estimator);

// How the light transport is run.
struct TransportOptions {
  // How the frame is scored: next_event (the camera's radiance, low variance) or exit.
  TransportEstimator estimator = TransportEstimator::kNextEvent;
  // Exit estimator only: count the light leaving within this angle of the normal in air, in
  // degrees, (0, 90]; 90 = all of it (the exitance).
  double exit_cone_deg = 90.0;
  // Splitting (0 = off): a path splits into two of half the weight each time it first gets
  // another split_distance_mm further from the spot (laterally), at most split_levels times, so
  // that the far pixels, which few paths reach, get more vertices. Unbiased, but the copies'
  // vertices are correlated and cost a whole walk each: on a 16 x 16 px marble scene, 0.5 mm
  // and 4 levels were 2.4x less efficient (variance x time) than plain paths, so no scene in
  // configs/scenes/ uses it.
  double split_distance_mm = 0.0;
  int split_levels = 4;
  // Paths traced per frame (the most, when early stopping is on); >= 1.
  uint64_t paths = 200000;
  // A path is ended after this many real scattering events (its weight counted as lost).
  int max_bounces = 100000;
  // Russian roulette starts when a path's weight falls below this, in (0, 1].
  double roulette_weight = 0.1;
  // Worker threads; 0 = oneTBB's default. The result does not depend on it.
  int threads = 0;
  // Stop early once the relative standard error of the frame's total (the in-frame flux, or
  // the sum of the next-event contributions) is below this (checked after each round of paths;
  // 0 = never stop early).
  double target_rel_noise = 0.0;
  // A path is ended when its weight times the chance that diffuse light reaches the field of
  // view from where it is, (a / D) exp(-sigma_tr (D - a)) at distance D from the centre of a
  // field of half-diagonal a, falls below this (0 = follow every path to its end).
  double fov_cutoff_weight = 1e-4;

  // True when every field is in range; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const TransportOptions& options);

// Reads a scene's `transport:` section (keys as the fields); ConfigError naming the key when bad.
TransportOptions ParseTransportOptions(const YamlMap& section);

// Where the spot is and what the camera sees: pixel (c, r) covers [c, c+1) x [r, r+1) in pixel
// units, x_mm = x_px * pixel_pitch_mm (the volume's coordinates).
struct SpotGeometry {
  // Centre of the beam on the surface in pixels.
  double x_px = 0.0;
  double y_px = 0.0;
  // Size of the frame in pixels.
  int width = 0;
  int height = 0;
  // Size of one pixel on the sample in mm.
  double pixel_pitch_mm = 0.1;
};

std::ostream& operator<<(std::ostream& os, const SpotGeometry& geometry);

// Counters of one RenderSpot call; energies are fractions of the beam power, averaged over the
// walks (one per group of identical channels).
struct TransportStats {
  // Paths started (per channel group: a frame with 3 distinct channels runs 3 walks per path).
  uint64_t paths = 0;
  // Walks run (paths times the number of distinct channel groups).
  uint64_t walks = 0;
  // Real scattering events and null (fictitious) collisions of delta tracking.
  uint64_t scattering_events = 0;
  uint64_t null_collisions = 0;
  // Bricks and voxels visited by the next-event estimator's columns (heterogeneous volumes only).
  uint64_t transmittance_steps = 0;
  // Wall-clock seconds spent.
  double seconds = 0.0;
  // Reflected by the first surface (not in the frame), left through the top (anywhere, not only
  // in the field of view), left through the bottom of a finite slab, absorbed inside.
  double specular = 0.0;
  double reflected = 0.0;
  double transmitted = 0.0;
  double absorbed = 0.0;
  // Weight of paths ended by max_bounces or the field-of-view cut-off.
  double lost = 0.0;
  // Share of the flux that left through the top inside the frame.
  double in_frame = 0.0;
  // Relative standard error of the frame's total (see target_rel_noise), from per-block sums.
  double rel_noise = 0.0;
  // True when target_rel_noise ended the frame before all paths were traced.
  bool stopped_early = false;
};

std::ostream& operator<<(std::ostream& os, const TransportStats& stats);

// Unpolarised Fresnel reflectance of a dielectric interface for light arriving with cosine cos_i
// (> 0) to the normal, eta = n_transmitted / n_incident; 1 under total internal reflection.
double FresnelDielectric(double cos_i, double eta);

// Renders the subsurface light of one laser spot: a Frame of geometry.width x height with the
// volume's channels (units: see the header comment). Deterministic for (volume, options, seed)
// whatever options.threads. Fills *stats when not null. Options must pass Check().
Frame RenderSpot(const Volume& volume,
                 const LaserOptions& laser,
                 const TransportOptions& options,
                 const SpotGeometry& geometry,
                 uint64_t seed,
                 TransportStats* stats);

// Where the paths of RenderIrradiance start: an irradiance over the whole field instead of one
// spot. The irradiance is monochrome (the same in every channel) and constant over each pixel.
struct IrradianceSource {
  // Irradiance per pixel, row-major (value of pixel (c, r) at [r * width + c]), in beam powers
  // per pixel area (1 = one laser spot's power spread over each pixel); finite and >= 0, with a
  // positive sum. Empty = 1 everywhere (uniform irradiance over the field).
  std::vector<float> per_pixel;
  // True: every path's beam is centred on the centre of its pixel (the frame is then the sum
  // over pixels of irradiance times the spot frame at the pixel's centre, exactly); false: on a
  // point uniform within the pixel (the continuous irradiance).
  bool pixel_centres = true;
};

// Renders the subsurface light under an irradiance over the field (synth/truth.h's truth
// images): every path draws a pixel with probability proportional to its irradiance (uniformly
// when per_pixel is empty) and centres its beam on the pixel's centre (pixel_centres) or on a
// point uniform within the pixel; then it gets the beam's profile offset (sigma_mm or
// square_px), its direction and Fresnel transmission exactly as a laser spot's paths; the walk
// and the estimator are RenderSpot's. The frame is scaled by power * sum(irradiance) /
// (paths * pixel area * pi), so that its expectation is
//   pixel_centres: sum over pixels p of E(p) * RenderSpot(spot at the centre of p)(xo),
//   otherwise:     (1 / pitch^2) * integral over the field of E(x) * RenderSpot(spot at x)(xo) dx.
// geometry.x_px and y_px are not used. Splitting, when on, is measured from each path's entry
// point. Deterministic for (volume, options, source, seed) whatever options.threads. Throws
// ConfigError when options fail Check() and std::invalid_argument when the source's size is not
// width * height or its values are negative, non-finite or all 0.
Frame RenderIrradiance(const Volume& volume,
                       const LaserOptions& laser,
                       const TransportOptions& options,
                       const SpotGeometry& geometry,
                       const IrradianceSource& source,
                       uint64_t seed,
                       TransportStats* stats);

}  // namespace lucent
