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
