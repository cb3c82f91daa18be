#include "synth/scene.h"

#include "storage/errors.h"
#include "storage/exr_io.h"
#include "storage/sweep_manifest.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <numbers>
#include <sstream>
#include <string>
#include <unistd.h>

namespace lucent {
namespace {

namespace fs = std::filesystem;

SceneOptions Parse(const std::string& text) {
  return ParseScene(YamlMap::FromString(text, "scene.yaml"));
}

std::string ConfigErrorOf(const std::string& text) {
  try {
    Parse(text);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "no ConfigError";
}

constexpr char kScene[] = R"(seed: 7
volume:
  generator: homogeneous
  medium: marble
laser:
  incidence_deg: 0
  sigma_mm: 0.03
  power: 2.0
transport:
  paths: 1000
camera:
  exposure: 2.0
  gain: 0.5
  photons_per_unit: 5e4
  read_noise: 1e-4
  noise_floor: 2e-4
  saturation: 60000
  output: half
  first_surface: true
  noise_free: false
sweep:
  width_px: 10
  height_px: 8
  pixel_pitch_mm: 0.1
  step_px: 4
  margin_px: 1
  jitter_px: 0.05
  repeat_fraction: 0.5
  repeat_offset_px: 0.25
  blank_frames: 1
  heldout: 2
  heldout_min_distance_px: 0.2
  shuffle: true
  seed: 3
)";

TEST(Scene, ReadsEverySection) {
  const SceneOptions s = Parse(kScene);
  EXPECT_EQ(s.seed, 7u);
  EXPECT_EQ(s.volume.generator, VolumeGenerator::kHomogeneous);
  EXPECT_EQ(s.laser.sigma_mm, 0.03);
  EXPECT_EQ(s.laser.power, 2.0);
  EXPECT_EQ(s.transport.paths, 1000u);
  EXPECT_EQ(s.camera.exposure, 2.0);
  EXPECT_EQ(s.camera.gain, 0.5);
  EXPECT_EQ(s.camera.photons_per_unit, 5e4);
  EXPECT_EQ(s.camera.read_noise, 1e-4);
  EXPECT_EQ(s.camera.noise_floor, 2e-4);
  EXPECT_EQ(s.camera.saturation, 60000.0);
  EXPECT_EQ(s.camera.output, ExrPixelType::kHalf);
  EXPECT_TRUE(s.camera.first_surface);
  EXPECT_FALSE(s.camera.noise_free);
  EXPECT_EQ(s.sweep.width_px, 10);
  EXPECT_EQ(s.sweep.height_px, 8);
  EXPECT_EQ(s.sweep.step_px, 4);
  EXPECT_EQ(s.sweep.margin_px, 1);
  EXPECT_EQ(s.sweep.jitter_px, 0.05);
  EXPECT_EQ(s.sweep.repeat_fraction, 0.5);
  EXPECT_EQ(s.sweep.repeat_offset_px, 0.25);
  EXPECT_EQ(s.sweep.blank_frames, 1);
  EXPECT_EQ(s.sweep.heldout, 2);
  EXPECT_EQ(s.sweep.heldout_min_distance_px, 0.2);
  EXPECT_TRUE(s.sweep.shuffle);
  EXPECT_EQ(s.sweep.seed, 3u);
  // Absent sections are the defaults.
  const SceneOptions d = Parse("seed: 2\n");
  EXPECT_EQ(d.camera.exposure, CameraOptions().exposure);
  EXPECT_EQ(d.sweep.width_px, SweepOptions().width_px);
  const SceneOptions seeded = WithSeed(s, 11);
  EXPECT_EQ(seeded.seed, 11u);
  EXPECT_EQ(seeded.volume.seed, 11u);
  EXPECT_EQ(seeded.sweep.seed, 11u);
}

TEST(Scene, BadScenesNameTheFileAndKey) {
  EXPECT_EQ(ConfigErrorOf("camera:\n  exposur: 2\n"),
            "scene.yaml: key 'camera.exposur': unknown key");
  EXPECT_EQ(ConfigErrorOf("sweep:\n  step: 2\n"), "scene.yaml: key 'sweep.step': unknown key");
  EXPECT_EQ(ConfigErrorOf("cameras:\n  gain: 2\n"), "scene.yaml: key 'cameras': unknown key");
  EXPECT_EQ(ConfigErrorOf("camera:\n  exposure: bright\n"),
            "scene.yaml: key 'camera.exposure': expected a number, got 'bright'");
  EXPECT_EQ(ConfigErrorOf("camera:\n  output: png\n"),
            "scene.yaml: key 'camera.output': expected 'half' or 'float', got 'png'");
  EXPECT_EQ(ConfigErrorOf("camera:\n  output: half\n  saturation: 1e6\n"),
            "scene.yaml: camera: saturation must be at most 65504 for half output");
  EXPECT_EQ(ConfigErrorOf("sweep:\n  step_px: 0\n"),
            "scene.yaml: sweep: step_px must be at least 1");
  EXPECT_EQ(ConfigErrorOf("sweep:\n  shuffle: maybe\n"),
            "scene.yaml: key 'sweep.shuffle': expected true or false, got 'maybe'");
  // The physics sections report through their own parsers, with the same form.
  EXPECT_EQ(ConfigErrorOf("laser:\n  sigma_mm: -1\n"),
            "scene.yaml: key 'laser.sigma_mm': must be >= 0");
  EXPECT_NE(ConfigErrorOf("volume:\n  generator: marble-ish\n"), "no ConfigError");
}

// A veined scene of skin1 and ketchup over a 12 x 12 px field of 0.25 mm (3 mm), its grid given.
std::string VeinsScene(const std::string& grid) {
  return "volume:\n  generator: veins\n  medium: skin1\n  second_medium: ketchup\n"
         "  voxel_mm: 0.5\n" +
         grid + "sweep: {width_px: 12, height_px: 12, pixel_pitch_mm: 0.25}\n";
}

TEST(Scene, AVolumeReachesThreeDiffusionLengthsBeyondTheField) {
  // The longest reach of the two media is ketchup's red: sigma_tr = sqrt(3 sa (sa + ss)) with
  // sa 0.061, ss 0.18 (g 0), 1 / sigma_tr = 4.757 mm, so the grid needs 14.27 mm around the
  // 3 mm field and as much depth.
  const MediumOptions ketchup = NamedMedium("ketchup");
  const double length = 1.0 / std::sqrt(3.0 * 0.061 * (0.061 + 0.18));
  std::string which;
  EXPECT_NEAR(DiffusionLengthMm(ketchup, 0, &which), length, 1e-3);
  EXPECT_EQ(which, "ketchup's R");
  EXPECT_GT(DiffusionLengthMm(NamedMedium("skin1"), 0), 3.6);
  EXPECT_LT(DiffusionLengthMm(NamedMedium("skin1"), 0), length);
  const double reach = 3.0 * length;
  auto grid = [](double x0, double y0, double ex, double ey, double depth) {
    std::ostringstream os;
    os << "  origin_mm: [" << x0 << ", " << y0 << "]\n  extent_mm: [" << ex << ", " << ey << ", "
       << depth << "]\n";
    return os.str();
  };
  const double d = 0.01;  // a hundredth of a mm more or less than needed
  EXPECT_NO_THROW(Parse(VeinsScene(
      grid(-reach - d, -reach - d, 3 + 2 * reach + 2 * d, 3 + 2 * reach + 2 * d, reach + d))));
  // Short on any side, or in depth, by a hundredth of a mm: refused, naming the key and the reach.
  for (const std::string& short_grid :
       {grid(-reach + d, -reach - d, 3 + 2 * reach + 2 * d, 3 + 2 * reach + 2 * d, reach + d),
        grid(-reach - d, -reach + d, 3 + 2 * reach + 2 * d, 3 + 2 * reach + 2 * d, reach + d),
        grid(-reach - d, -reach - d, 3 + 2 * reach, 3 + 2 * reach + 2 * d, reach + d),
        grid(-reach - d, -reach - d, 3 + 2 * reach + 2 * d, 3 + 2 * reach, reach + d),
        grid(-reach - d, -reach - d, 3 + 2 * reach + 2 * d, 3 + 2 * reach + 2 * d, reach - d),
        grid(0, 0, 3, 3, 2)}) {
    const std::string e = ConfigErrorOf(VeinsScene(short_grid));
    EXPECT_EQ(
        e.rfind("scene.yaml: key 'volume.extent_mm': the grid must reach 3 diffusion lengths", 0),
        0u)
        << e;
    EXPECT_NE(e.find("ketchup's R"), std::string::npos) << e;
    EXPECT_NE(e.find("14.3 mm deep"), std::string::npos) << e;
    // The grid it suggests does.
    EXPECT_NE(e.find("origin_mm: [-14.3, -14.3], extent_mm: [31.6, 31.6, 14.3] would do"),
              std::string::npos)
        << e;
  }
  EXPECT_NO_THROW(Parse(VeinsScene(grid(-14.3, -14.3, 31.6, 31.6, 14.3))));
  // A finite slab needs its own depth only.
  EXPECT_NO_THROW(Parse(
      VeinsScene("  thickness_mm: 2.0\n" +
                 grid(-reach - d, -reach - d, 3 + 2 * reach + 2 * d, 3 + 2 * reach + 2 * d, 2.0))));
  // Inclusions like veins; a homogeneous volume needs no grid, a layered one only its layer.
  EXPECT_NE(
      ConfigErrorOf("volume: {generator: inclusions, medium: skin1, second_medium: ketchup}\n")
          .find("key 'volume.extent_mm'"),
      std::string::npos);
  EXPECT_NO_THROW(
      Parse("volume: {generator: homogeneous, medium: marble, extent_mm: [1, 1, 1]}\n"));
  EXPECT_NO_THROW(
      Parse("volume: {generator: layered, medium: marble, second_medium: ketchup,\n"
            "  layered: {layer_thickness_mm: 0.2}, extent_mm: [1, 1, 0.2]}\n"));
  EXPECT_EQ(ConfigErrorOf("volume: {generator: layered, medium: marble, second_medium: ketchup,\n"
                          "  layered: {layer_thickness_mm: 0.5}, extent_mm: [1, 1, 0.4]}\n"),
            "scene.yaml: key 'volume.extent_mm': the grid (0.4 mm deep) must hold the whole top "
            "layer (0.5 mm)");
  // A medium that does not absorb reaches beyond any grid.
  EXPECT_NE(ConfigErrorOf("volume: {generator: veins, medium: {sigma_s: [1], sigma_a: [0]},\n"
                          "  second_medium: skin1}\n")
                .find("does not absorb"),
            std::string::npos);
}

// A `file` volume is held to the same reach: its grid and media are read from the .vdb.
TEST(Scene, AFileVolumeReachesThreeDiffusionLengthsBeyondTheField) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("lucent_scene_file_" + std::to_string(getpid()));
  std::filesystem::remove_all(dir);
  // Ketchup with skin1 veins (the base, ketchup, in every grid: its red reaches 3 x 4.757 mm;
  // the reach is that of the media the voxels hold), saved on a grid of `extent`.
  auto save = [&](const std::string& name, double origin, double extent, double depth) {
    VolumeOptions o;
    o.generator = VolumeGenerator::kVeins;
    o.medium = NamedMedium("ketchup");
    o.second_medium = NamedMedium("skin1");
    o.voxel_mm = 1.0;
    o.origin_mm = {origin, origin};
    o.extent_mm = {extent, extent, depth};
    const std::filesystem::path sub = dir / name;
    return Volume::Build(o).Save(sub.string());
  };
  auto scene = [](const std::string& vdb) {
    return "volume: {generator: file, path: '" + vdb +
           "'}\nsweep: {width_px: 12, height_px: 12, pixel_pitch_mm: 0.25}\n";
  };
  const std::string small = save("small", 0.0, 3.0, 2.0);
  const std::string e = ConfigErrorOf(scene(small));
  EXPECT_EQ(e.rfind("scene.yaml: key 'volume.path': the grid must reach 3 diffusion lengths "
                    "(3 x 4.76 mm, its media's R)",
                    0),
            0u)
      << e;
  EXPECT_NE(e.find("'" + small + "' covers x [0, 3), y [0, 3) mm and 2 mm deep"),
            std::string::npos)
      << e;
  EXPECT_NE(e.find("a grid over x [-14.3, 17.3), y [-14.3, 17.3) mm and 14.3 mm deep would do"),
            std::string::npos)
      << e;
  // The grid it suggests does (whole voxels of 1 mm: 32 x 32 x 15).
  EXPECT_NO_THROW(Parse(scene(save("enough", -14.3, 31.6, 14.3))));
  // An unreadable grid names the key.
  std::ofstream(dir / "broken.vdb") << "not a vdb";
  EXPECT_NE(ConfigErrorOf(scene((dir / "broken.vdb").string())).find("key 'volume.path'"),
            std::string::npos);
  std::filesystem::remove_all(dir);
}

TEST(Scene, WriterOptionsCarryTheFresnelReflectionOfTheBeam) {
  const SceneOptions s = Parse(kScene);
  const SweepWriterOptions w = SceneWriterOptions(s);
  EXPECT_EQ(w.seed, 7u);
  EXPECT_NEAR(w.reflection_sigma_px, 0.3, 1e-12);
  // At normal incidence F = ((eta - 1) / (eta + 1))^2.
  const double eta = s.volume.eta;
  const double fresnel = std::pow((eta - 1) / (eta + 1), 2);
  EXPECT_NEAR(w.reflection_energy,
              fresnel * 2.0 / (std::numbers::pi * 0.01),
              /*max_abs_error=*/1e-9);
}

TEST(Scene, SynthesizesASmallSweepThroughTheMonteCarloRenderer) {
  const SceneOptions s = Parse(kScene);
  const fs::path root = fs::temp_directory_path() / ("lucent_scene_" + std::to_string(getpid()));
  fs::remove_all(root);
  const SweepPlan plan = PlanSweep(s.sweep);
  SweepWriterOptions w;
  w.threads = 2;
  const SweepWriteSummary summary = SynthesizeSweep(s, kScene, (root / "sweep").string(), w);
  EXPECT_EQ(summary.frames, static_cast<int>(plan.frames.size())) << summary;
  // The frames' transport is counted: every path that enters scatters at least once, and the
  // 1,000 paths of a frame take time.
  EXPECT_GE(summary.scattering_events, static_cast<uint64_t>(summary.spot_frames) * 1000 / 2)
      << summary;
  EXPECT_GT(summary.transport_seconds, 0.0) << summary;
  const SweepManifest m = LoadSweepManifest((root / "sweep").string());
  EXPECT_EQ(m.channels, (std::vector<std::string>{"R", "G", "B"}));
  ASSERT_EQ(m.frames.size(), plan.frames.size());
  // The ground truth: the volume and the scene as used.
  EXPECT_TRUE(fs::is_regular_file(root / "sweep" / "truth" / "volume.vdb"));
  std::ifstream scene_in(root / "sweep" / "truth" / "scene.yaml");
  const std::string scene_text((std::istreambuf_iterator<char>(scene_in)),
                               std::istreambuf_iterator<char>());
  EXPECT_EQ(scene_text, kScene);
  // A lit frame shows light around its spot, brightest at the spot.
  for (const SweepFrame& f : plan.frames) {
    if (!f.has_spot) continue;
    char name[32];
    std::snprintf(name, sizeof(name), "%06d.exr", f.index);
    const Frame frame = ReadExrFrame((root / "sweep" / "frames" / name).string(), m.channels);
    const int cx = static_cast<int>(f.x_px), cy = static_cast<int>(f.y_px);
    float brightest = 0.0f;
    int bx = -1, by = -1;
    for (int y = 0; y < frame.height; ++y)
      for (int x = 0; x < frame.width; ++x)
        if (frame.at(x, y, 1) > brightest) {
          brightest = frame.at(x, y, 1);
          bx = x;
          by = y;
        }
    EXPECT_EQ(bx, cx) << f;
    EXPECT_EQ(by, cy) << f;
    EXPECT_GT(frame.at(std::min(cx + 2, frame.width - 1), cy, 1), 0.0f) << f;
    break;
  }
  fs::remove_all(root);
}

}  // namespace
}  // namespace lucent
