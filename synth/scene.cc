#include "synth/scene.h"

#include "model/dipole.h"
#include "storage/errors.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <numbers>
#include <optional>
#include <sstream>

namespace lucent {

bool SceneOptions::Check(std::string* why) const {
  std::string reason;
  auto fail = [&](const char* section) {
    if (why) *why = std::string(section) + ": " + reason;
    return false;
  };
  if (!volume.Check(&reason)) return fail("volume");
  if (!laser.Check(&reason)) return fail("laser");
  if (!transport.Check(&reason)) return fail("transport");
  if (!camera.Check(&reason)) return fail("camera");
  if (!sweep.Check(&reason)) return fail("sweep");
  if (!truth.Check(&reason)) return fail("truth");
  return true;
}

std::ostream& operator<<(std::ostream& os, const SceneOptions& s) {
  return os << "SceneOptions{seed " << s.seed << ", " << s.volume << ", " << s.laser << ", "
            << s.transport << ", " << s.camera << ", " << s.sweep << ", " << s.truth << "}";
}

CameraOptions ParseCameraOptions(const YamlMap& section) {
  CameraOptions o;
  section.Get("exposure", &o.exposure);
  section.Get("gain", &o.gain);
  section.Get("photons_per_unit", &o.photons_per_unit);
  section.Get("read_noise", &o.read_noise);
  section.Get("noise_floor", &o.noise_floor);
  section.Get("saturation", &o.saturation);
  std::string output;
  if (section.Get("output", &output)) {
    if (output == "half") {
      o.output = ExrPixelType::kHalf;
    } else if (output == "float") {
      o.output = ExrPixelType::kFloat;
    } else {
      section.Fail("output", "expected 'half' or 'float', got '" + output + "'");
    }
  }
  section.Get("first_surface", &o.first_surface);
  section.Get("reflection_gain", &o.reflection_gain);
  section.Get("noise_free", &o.noise_free);
  section.CheckAllUsed();
  std::string why;
  if (!o.Check(&why)) throw ConfigError(section.where() + ": camera: " + why);
  return o;
}

SweepOptions ParseSweepOptions(const YamlMap& section) {
  SweepOptions o;
  section.Get("width_px", &o.width_px);
  section.Get("height_px", &o.height_px);
  section.Get("pixel_pitch_mm", &o.pixel_pitch_mm);
  section.Get("step_px", &o.step_px);
  section.Get("margin_px", &o.margin_px);
  section.Get("jitter_px", &o.jitter_px);
  section.Get("repeat_fraction", &o.repeat_fraction);
  section.Get("repeat_offset_px", &o.repeat_offset_px);
  section.Get("blank_frames", &o.blank_frames);
  section.Get("decoy_frames", &o.decoy_frames);
  section.Get("double_spot_frames", &o.double_spot_frames);
  section.Get("off_field_frames", &o.off_field_frames);
  section.Get("double_spot_min_distance_px", &o.double_spot_min_distance_px);
  section.Get("off_field_max_px", &o.off_field_max_px);
  section.Get("heldout", &o.heldout);
  section.Get("heldout_min_distance_px", &o.heldout_min_distance_px);
  section.Get("shuffle", &o.shuffle);
  section.Get("seed", &o.seed);
  section.CheckAllUsed();
  std::string why;
  if (!o.Check(&why)) throw ConfigError(section.where() + ": sweep: " + why);
  return o;
}

SceneOptions ParseScene(const YamlMap& scene) {
  SceneOptions s;
  scene.Get("seed", &s.seed);
  YamlMap section;
  if (scene.Get("volume", &section)) s.volume = ParseVolumeOptions(section);
  if (scene.Get("laser", &section)) s.laser = ParseLaserOptions(section);
  if (scene.Get("transport", &section)) s.transport = ParseTransportOptions(section);
  if (scene.Get("camera", &section)) s.camera = ParseCameraOptions(section);
  if (scene.Get("sweep", &section)) s.sweep = ParseSweepOptions(section);
  if (scene.Get("truth", &section)) s.truth = ParseTruthOptions(section);
  scene.CheckAllUsed();
  std::string why;
  if (!s.Check(&why)) throw ConfigError(scene.where() + ": " + why);
  if (!VolumeCoversItsLight(s, &why)) throw ConfigError(scene.where() + ": " + why);
  return s;
}

double DiffusionLengthMm(const MediumOptions& medium, int channel, std::string* which) {
  const int n = static_cast<int>(medium.sigma_s_per_mm.size());
  const int c = n == 1 ? 0 : channel;
  const double sigma_tr =
      SigmaTr(medium.sigma_s_per_mm[c], medium.sigma_a_per_mm[c], medium.g);
  if (which) {
    const char* names[] = {"R", "G", "B"};
    *which = (medium.name.empty() ? std::string("the medium") : medium.name) +
             (n == 1 ? std::string() : std::string("'s ") + names[c]);
  }
  return sigma_tr > 0.0 ? 1.0 / sigma_tr : std::numeric_limits<double>::infinity();
}

namespace {

// Whether the grid box x [x0, x1), y [y0, y1), z [-depth_mm, 0) reaches kCoveredDiffusionLengths
// of `length` (the longest diffusion length, of `longest`) beyond the scene's field on every side
// and as deep (or the whole finite slab). Otherwise *why says so, with what the grid has
// (`have`) and, from would_do(margin, depth), what would do.
template <class WouldDo>
bool BoxCoversLight(const SceneOptions& scene,
                    double x0,
                    double y0,
                    double x1,
                    double y1,
                    double depth_mm,
                    double length,
                    const std::string& longest,
                    const std::string& key,
                    const std::string& have,
                    WouldDo would_do,
                    std::string* why) {
  const VolumeOptions& v = scene.volume;
  const double reach = kCoveredDiffusionLengths * length;
  const double field_x = scene.sweep.width_px * scene.sweep.pixel_pitch_mm;
  const double field_y = scene.sweep.height_px * scene.sweep.pixel_pitch_mm;
  const double depth = v.thickness_mm > 0.0 ? std::min(reach, v.thickness_mm) : reach;
  constexpr double kSlackMm = 1e-6;
  const bool covered = x0 <= -reach + kSlackMm && y0 <= -reach + kSlackMm &&
                       x1 >= field_x + reach - kSlackMm && y1 >= field_y + reach - kSlackMm &&
                       depth_mm >= depth - kSlackMm;
  if (covered) return true;
  std::ostringstream os;
  os << "key '" << key << "': ";
  if (!std::isfinite(reach)) {
    os << longest << " does not absorb, so its light reaches beyond any grid (give it some "
       << "absorption, or use the homogeneous generator)";
  } else {
    // What would do, rounded outwards to 0.1 mm.
    auto up = [](double mm) { return std::ceil(mm * 10.0 - 1e-9) / 10.0; };
    os.precision(3);
    os << "the grid must reach " << kCoveredDiffusionLengths << " diffusion lengths ("
       << kCoveredDiffusionLengths << " x " << length << " mm, " << longest << ") beyond the "
       << field_x << " x " << field_y << " mm field on every side and " << depth << " mm deep; "
       << have << " (beyond the grid the outermost voxels repeat); "
       << would_do(up(reach), up(depth), field_x, field_y) << " would do";
  }
  *why = os.str();
  return false;
}

}  // namespace

bool VolumeCoversItsLight(const SceneOptions& scene, std::string* why) {
  const VolumeOptions& v = scene.volume;
  // A homogeneous volume is the same everywhere, a layered one the same along the surface and,
  // below its layer, in depth: the outermost voxels that continue them are the material itself.
  if (v.generator == VolumeGenerator::kLayered) {
    if (v.extent_mm[2] + 1e-9 < v.layered.layer_thickness_mm) {
      std::ostringstream os;
      os << "key 'volume.extent_mm': the grid (" << v.extent_mm[2]
         << " mm deep) must hold the whole top layer (" << v.layered.layer_thickness_mm
         << " mm)";
      *why = os.str();
      return false;
    }
    return true;
  }
  if (v.generator == VolumeGenerator::kFile) {
    // The grid and the media are the file's: read them (a second read of the file, as the
    // scene is checked before any work).
    std::optional<Volume> read;
    try {
      read.emplace(Volume::Build(v));
    } catch (const DataError& e) {
      *why = std::string("key 'volume.path': ") + e.what();
      return false;
    }
    const Volume& volume = *read;
    double length = 0.0;
    std::string longest;
    const std::vector<std::string> names = volume.channel_names();
    for (int c = 0; c < volume.num_channels(); ++c) {
      const double sigma_tr = volume.min_sigma_tr_per_mm(c);
      const double l = sigma_tr > 0.0 ? 1.0 / sigma_tr : std::numeric_limits<double>::infinity();
      if (l > length) {
        length = l;
        longest = "its media's " + names[c];
      }
    }
    const Volume::GridBox box = volume.grid_box();
    std::ostringstream have;
    have.precision(3);
    have << "'" << v.path << "' covers x [" << box.x0 << ", " << box.x1 << "), y [" << box.y0
         << ", " << box.y1 << ") mm and " << -box.z0 << " mm deep";
    return BoxCoversLight(
        scene, box.x0, box.y0, box.x1, box.y1, -box.z0, length, longest, "volume.path",
        have.str(),
        [](double margin, double depth, double field_x, double field_y) {
          std::ostringstream os;
          os << "a grid over x [" << -margin << ", " << field_x + margin << "), y [" << -margin
             << ", " << field_y + margin << ") mm and " << depth << " mm deep";
          return os.str();
        },
        why);
  }
  if (v.generator != VolumeGenerator::kVeins && v.generator != VolumeGenerator::kInclusions)
    return true;
  // The longest-reaching channel of the media: the largest diffusion length 1 / sigma_tr.
  double length = 0.0;
  std::string longest;
  const int channels = static_cast<int>(
      std::max(v.medium.sigma_s_per_mm.size(), v.second_medium.sigma_s_per_mm.size()));
  for (const MediumOptions* m : {&v.medium, &v.second_medium}) {
    for (int c = 0; c < channels; ++c) {
      std::string which;
      const double l = DiffusionLengthMm(*m, c, &which);
      if (l > length) {
        length = l;
        longest = which;
      }
    }
  }
  std::ostringstream have;
  have.precision(3);
  have << "it has origin_mm [" << v.origin_mm[0] << ", " << v.origin_mm[1] << "], extent_mm ["
       << v.extent_mm[0] << ", " << v.extent_mm[1] << ", " << v.extent_mm[2] << "]";
  return BoxCoversLight(
      scene, v.origin_mm[0], v.origin_mm[1], v.origin_mm[0] + v.extent_mm[0],
      v.origin_mm[1] + v.extent_mm[1], v.extent_mm[2], length, longest, "volume.extent_mm",
      have.str(),
      [](double margin, double depth, double field_x, double field_y) {
        std::ostringstream os;
        os << "origin_mm: [" << -margin << ", " << -margin << "], extent_mm: ["
           << field_x + 2.0 * margin << ", " << field_y + 2.0 * margin << ", " << depth << "]";
        return os.str();
      },
      why);
}

SceneOptions LoadScene(const std::string& path) { return ParseScene(YamlMap::LoadFile(path)); }

SceneOptions WithSeed(SceneOptions scene, uint64_t seed) {
  scene.seed = seed;
  scene.volume.seed = seed;
  scene.sweep.seed = seed;
  return scene;
}

SweepWriterOptions SceneWriterOptions(const SceneOptions& scene) {
  SweepWriterOptions w;
  w.seed = scene.seed;
  const double pitch = scene.sweep.pixel_pitch_mm;
  // A square source has the variance of a uniform distribution, side^2 / 12.
  w.reflection_sigma_px = scene.laser.square_px > 0.0 ? scene.laser.square_px / std::sqrt(12.0)
                                                      : scene.laser.sigma_mm / pitch;
  if (scene.laser.diffuse) {
    w.reflection_energy = 0.0;  // light from the whole hemisphere has no spot to reflect
  } else {
    const double cos_i = std::cos(scene.laser.incidence_deg * std::numbers::pi / 180.0);
    w.reflection_energy =
        scene.camera.reflection_gain *
        SpotReflectionEnergy(FresnelDielectric(cos_i, scene.volume.eta), scene.laser.power, pitch);
  }
  return w;
}

RenderSpotFn SceneRenderer(const Volume& volume, const SceneOptions& scene, TransportTally* tally) {
  TransportOptions transport = scene.transport;
  transport.threads = 1;
  const LaserOptions laser = scene.laser;
  const int width = scene.sweep.width_px, height = scene.sweep.height_px;
  const double pitch = scene.sweep.pixel_pitch_mm;
  return [volume, laser, transport, width, height, pitch, tally](
             double x_px, double y_px, uint64_t seed) {
    const SpotGeometry geometry{x_px, y_px, width, height, pitch};
    TransportStats stats;
    Frame frame = RenderSpot(volume, laser, transport, geometry, seed, &stats);
    if (tally) {
      tally->scattering_events += stats.scattering_events;
      tally->nanoseconds += static_cast<uint64_t>(stats.seconds * 1e9);
    }
    return frame;
  };
}

SweepWriteSummary SynthesizeSweep(const SceneOptions& scene,
                                  const std::string& scene_text,
                                  const std::string& out_dir,
                                  SweepWriterOptions writer,
                                  const SweepProgressFn& progress) {
  std::vector<TruthPattern> patterns;
  for (const std::string& entry : scene.truth.patterns) {
    patterns.push_back(LoadTruthPattern(entry, scene.sweep.width_px, scene.sweep.height_px));
  }
  const Volume volume = Volume::Build(scene.volume);
  const SweepPlan plan = PlanSweep(scene.sweep);
  const SweepWriterOptions derived = SceneWriterOptions(scene);
  writer.seed = derived.seed;
  writer.reflection_sigma_px = derived.reflection_sigma_px;
  writer.reflection_energy = derived.reflection_energy;
  auto add_truth = writer.add_truth;
  writer.add_truth = [&](const std::string& truth_dir) {
    volume.Save(truth_dir);
    const std::string path = (std::filesystem::path(truth_dir) / "scene.yaml").string();
    std::ofstream file(path, std::ios::trunc);
    file << scene_text;
    file.close();
    if (!file) throw DataError(path + ": cannot write");
    const SpotGeometry field{
        0.0, 0.0, scene.sweep.width_px, scene.sweep.height_px, scene.sweep.pixel_pitch_mm};
    WriteTruthImages(truth_dir,
                     scene.truth,
                     patterns,
                     volume,
                     scene.laser,
                     scene.transport,
                     scene.camera,
                     SpotReflection{0.0, 0.0, writer.reflection_sigma_px, writer.reflection_energy},
                     field,
                     writer.threads,
                     scene.seed,
                     writer.stop);
    if (add_truth) add_truth(truth_dir);
  };
  TransportTally tally;
  SweepWriteSummary summary = WriteSweep(out_dir,
                                         plan,
                                         scene.camera,
                                         SweepManifestFor(plan, scene.camera, volume.channel_names()),
                                         SceneRenderer(volume, scene, &tally),
                                         writer,
                                         progress);
  summary.scattering_events = tally.scattering_events;
  summary.transport_seconds = static_cast<double>(tally.nanoseconds) * 1e-9;
  return summary;
}

}  // namespace lucent
