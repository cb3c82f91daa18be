#include "tests/sweep_fixture.h"

#include "storage/exr_io.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <unistd.h>

namespace lucent::testing {
namespace {

namespace fs = std::filesystem;

// The plan of the options, its size and pitch taken from the scene.
SweepPlan PlanOf(const TestSweepOptions& options) {
  SweepOptions plan = options.plan;
  plan.width_px = options.scene.width;
  plan.height_px = options.scene.height;
  plan.pixel_pitch_mm = options.scene.pixel_pitch_mm;
  SweepPlan swept = PlanSweep(plan);
  const std::vector<SweepFrame> once = swept.frames;
  for (int c = 1; c < options.copies; ++c)
    for (SweepFrame f : once) {
      f.index = static_cast<int>(swept.frames.size());
      swept.frames.push_back(f);
    }
  return swept;
}

// The glow alone: the camera adds reflection, noise and clipping.
RenderSpotFn GlowRenderer(const SpotSceneOptions& scene) {
  SpotSceneOptions glow = scene;
  glow.reflection_power = 0.0;
  glow.background = 0.0;
  glow.read_noise = 0.0;
  glow.saturation = std::numeric_limits<double>::infinity();
  return [glow](double x_px, double y_px, uint64_t seed) {
    return RenderSpotFrame(glow, x_px, y_px, seed);
  };
}

TestSweep Write(const std::string& dir, const TestSweepOptions& options, bool noise_free) {
  std::string why;
  if (!options.Check(&why)) throw std::invalid_argument("TestSweepOptions: " + why);
  TestSweep sweep;
  sweep.dir = dir;
  sweep.plan = PlanOf(options);
  // Both twins get the noisy camera's manifest, so the fit keeps the same samples.
  const SweepManifest manifest =
      SweepManifestFor(sweep.plan, options.camera, options.scene.channels);
  CameraOptions camera = options.camera;
  camera.noise_free = noise_free;
  SweepWriterOptions writer;
  writer.threads = 2;
  writer.seed = options.seed;
  writer.reflection_sigma_px = options.reflection_sigma_px;
  writer.reflection_energy = options.reflection_energy;
  sweep.written =
      WriteSweep(dir, sweep.plan, camera, manifest, GlowRenderer(options.scene), writer);
  sweep.manifest = LoadSweepManifest(dir);
  return sweep;
}

}  // namespace

bool TestSweepOptions::Check(std::string* why) const {
  if (!scene.Check(why)) return false;
  SweepOptions p = plan;
  p.width_px = scene.width;
  p.height_px = scene.height;
  p.pixel_pitch_mm = scene.pixel_pitch_mm;
  if (!p.Check(why)) return false;
  if (!camera.Check(why)) return false;
  if (!(reflection_sigma_px >= 0.0) || !(reflection_energy >= 0.0)) {
    if (why) *why = "reflection_sigma_px and reflection_energy must be >= 0";
    return false;
  }
  if (copies < 1) {
    if (why) *why = "copies must be >= 1";
    return false;
  }
  return true;
}

std::ostream& operator<<(std::ostream& os, const TestSweepOptions& o) {
  return os << "TestSweepOptions{" << o.scene << ", " << o.plan << ", " << o.camera
            << ", reflection sigma_px=" << o.reflection_sigma_px
            << " energy=" << o.reflection_energy << ", seed=" << o.seed << ", copies=" << o.copies
            << "}";
}

std::ostream& operator<<(std::ostream& os, const TestSweep& s) {
  return os << "TestSweep{" << s.dir << ", " << s.written << ", " << s.manifest << "}";
}

TestSweepOptions SmallMarbleSweep(bool anisotropic) {
  TestSweepOptions o;
  o.scene.width = 16;
  o.scene.height = 16;
  o.scene.channels = {"R", "G", "B"};
  o.scene.pixel_pitch_mm = 0.1;
  o.scene.dipole_medium = "marble";
  // Frame value = glow_power * pitch^2 * Rd: about 3 next to the spot, 1e-2 at the far corner.
  o.scene.glow_power = 100.0;
  o.scene.stretch = anisotropic ? 2.0 : 1.0;
  o.scene.stretch_angle = std::numbers::pi / 6.0;
  o.plan.step_px = 1;
  o.plan.jitter_px = 0.05;
  o.plan.heldout = 6;
  o.plan.seed = 3;
  o.camera.photons_per_unit = 1e5;
  o.camera.read_noise = 2e-4;
  o.camera.saturation = 1000.0;
  o.camera.output = ExrPixelType::kFloat;
  // The glow of marble is broad on this field (it only halves within 0.5 mm), so the spot is
  // located by the reflection: a peak of 0.47 over the glow's 0.3 above its background. Its
  // first ring leaks about 15 % (side) and 4 % (corner) of the glow into the four and four
  // nearest samples, as on a real rig.
  o.reflection_sigma_px = 0.5;
  o.reflection_energy = 1.0;
  return o;
}

TestSweepOptions SmallExpSweep(bool anisotropic) {
  TestSweepOptions o = SmallMarbleSweep(anisotropic);
  o.scene.dipole_medium.clear();
  o.scene.glow_profiles = {ExpProfile{{0.2, 0.2}, {2.5, 0.5}},
                           ExpProfile{{0.25, 0.12}, {3.0, 0.8}},
                           ExpProfile{{0.3, 0.06}, {4.0, 1.2}}};
  return o;
}

TestSweep WriteTestSweep(const std::string& dir, const TestSweepOptions& options) {
  return Write(dir, options, /*noise_free=*/false);
}

TestSweep WriteNoiseFreeTwin(const std::string& dir, const TestSweepOptions& options) {
  return Write(dir, options, /*noise_free=*/true);
}

HeldOutOptions HeldOutOptionsOf(const TestSweep& sweep) {
  HeldOutOptions options;
  options.noise_floor = sweep.manifest.noise_floor.value_or(0.0);
  options.saturation = sweep.manifest.saturation.value_or(options.saturation);
  return options;
}

std::vector<HeldOutError> ScoreHeldOutFiles(const TestSweep& sweep, const std::string& rendered) {
  const HeldOutOptions options = HeldOutOptionsOf(sweep);
  std::vector<HeldOutError> errors;
  for (const HeldoutSpot& h : sweep.plan.heldout) {
    char name[16];
    std::snprintf(name, sizeof name, "%04d.exr", h.id);
    const Frame predicted =
        ReadExrFrame((fs::path(rendered) / name).string(), sweep.manifest.channels);
    const Frame truth = ReadExrFrame((fs::path(sweep.dir) / "truth" / "heldout" / name).string(),
                                     sweep.manifest.channels);
    errors.push_back(ComputeHeldOutError(predicted.pixels.data(),
                                         truth.pixels.data(),
                                         truth.width,
                                         truth.height,
                                         truth.num_channels(),
                                         h.x_px,
                                         h.y_px,
                                         options));
  }
  return errors;
}

double NoiseLogError(const TestSweep& noisy, const TestSweep& twin) {
  const double floor = 3.0 * noisy.manifest.noise_floor.value_or(0.0);
  const double saturation =
      noisy.manifest.saturation.value_or(std::numeric_limits<double>::infinity());
  double sum_rms = 0.0;
  int frames = 0;
  for (const SweepFrame& f : noisy.plan.frames) {
    if (!f.has_spot) continue;
    const Frame a = ReadExrFrame(noisy.manifest.frames[f.index], noisy.manifest.channels);
    const Frame b = ReadExrFrame(twin.manifest.frames[f.index], twin.manifest.channels);
    const int lit_x = static_cast<int>(std::floor(f.x_px));
    const int lit_y = static_cast<int>(std::floor(f.y_px));
    double sum = 0.0;
    int n = 0;
    for (int y = 0; y < a.height; ++y)
      for (int x = 0; x < a.width; ++x) {
        if (x == lit_x && y == lit_y) continue;
        bool valid = true;
        for (int ch = 0; ch < a.num_channels(); ++ch) {
          const double v = a.at(x, y, ch);
          valid = valid && std::isfinite(v) && v > floor && v < saturation && b.at(x, y, ch) > 0;
        }
        if (!valid) continue;
        for (int ch = 0; ch < a.num_channels(); ++ch) {
          const double e = std::log(static_cast<double>(a.at(x, y, ch)) / b.at(x, y, ch));
          sum += e * e;
          ++n;
        }
      }
    if (n == 0) continue;
    sum_rms += std::sqrt(sum / n);
    ++frames;
  }
  return frames > 0 ? sum_rms / frames : std::numeric_limits<double>::quiet_NaN();
}

std::string FreshTempDir(const std::string& name) {
  const fs::path dir =
      fs::temp_directory_path() / ("lucent_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir.string();
}

std::vector<std::vector<std::string>> ReadCsv(const std::string& path) {
  std::vector<std::vector<std::string>> rows;
  std::ifstream in(path);
  for (std::string line; std::getline(in, line);) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::vector<std::string> cells;
    std::string cell;
    std::istringstream fields(line);
    while (std::getline(fields, cell, ',')) cells.push_back(cell);
    if (!line.empty() && line.back() == ',') cells.push_back("");
    rows.push_back(cells);
  }
  return rows;
}

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

}  // namespace lucent::testing
