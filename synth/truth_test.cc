#include "synth/truth.h"

#include "storage/errors.h"
#include "storage/exr_io.h"
#include "synth/scene.h"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <string>
#include <unistd.h>
#include <vector>

namespace lucent {
namespace {

namespace fs = std::filesystem;

// The tiny field of these tests: 6 x 6 px of 0.25 mm.
constexpr int kWidth = 6;
constexpr int kHeight = 6;
constexpr double kPitchMm = 0.25;

// A one-channel homogeneous marble-like medium whose light decays over ~1 mm: mean free path
// 0.45 mm, albedo 0.91.
VolumeOptions Slab() {
  VolumeOptions o;
  o.generator = VolumeGenerator::kHomogeneous;
  o.medium.name.clear();
  o.medium.sigma_s_per_mm = {2.0};
  o.medium.sigma_a_per_mm = {0.2};
  o.eta = 1.3;
  o.extent_mm = {2.0, 2.0, 2.0};
  return o;
}

const Volume& SlabVolume() {
  static const Volume volume = Volume::Build(Slab());
  return volume;
}

// The beam of the frames: a Gaussian of 0.1 mm (0.4 px).
LaserOptions Beam() {
  LaserOptions l;
  l.sigma_mm = 0.1;
  l.power = 2.0;
  return l;
}

TransportOptions Transport(uint64_t paths, int threads = 2) {
  TransportOptions t;
  t.paths = paths;
  t.threads = threads;
  return t;
}

// A camera with exposure and gain, so the truth must carry them as the frames do.
CameraOptions Camera() {
  CameraOptions c;
  c.exposure = 1.5;
  c.gain = 2.0;
  return c;
}

SpotGeometry Field(int width = kWidth, int height = kHeight) {
  return SpotGeometry{0.0, 0.0, width, height, kPitchMm};
}

// Where the spot of each pixel sits in the sums of spot frames below.
enum class SpotPlace { kCentre, kUniform };

// Sub-pixel strata per axis of SpotPlace::kUniform.
constexpr int kStrata = 4;

// The sum over every pixel (c, r) of the noise-free frame (exposure * gain * RenderSpot, no
// reflection) of a spot at the pixel's centre, or the mean of kStrata^2 spots at random points
// of a kStrata x kStrata stratification of the pixel (whose expectation is the pixel's mean).
std::vector<double> SpotSum(uint64_t paths_per_spot, uint64_t seed, SpotPlace place) {
  std::vector<double> sum(kWidth * kHeight, 0.0);
  const double scale = Camera().exposure * Camera().gain;
  uint64_t state = seed;
  auto uniform = [&] {
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(state >> 11) * 0x1.0p-53;
  };
  const int strata = place == SpotPlace::kCentre ? 1 : kStrata;
  uint64_t frame_seed = seed;
  for (int r = 0; r < kHeight; ++r) {
    for (int c = 0; c < kWidth; ++c) {
      for (int k = 0; k < strata * strata; ++k) {
        SpotGeometry g = Field();
        g.x_px = c + (place == SpotPlace::kCentre ? 0.5 : (k % strata + uniform()) / strata);
        g.y_px = r + (place == SpotPlace::kCentre ? 0.5 : (k / strata + uniform()) / strata);
        const Frame f =
            RenderSpot(SlabVolume(), Beam(), Transport(paths_per_spot), g, ++frame_seed, nullptr);
        const double weight = scale / (strata * strata);
        for (size_t i = 0; i < sum.size(); ++i) sum[i] += weight * f.pixels[i];
      }
    }
  }
  return sum;
}

IrradianceSource Uniform(bool pixel_centres = true) {
  IrradianceSource s;
  s.pixel_centres = pixel_centres;
  return s;
}

std::vector<double> Truth(const IrradianceSource& irradiance,
                          uint64_t paths,
                          uint64_t seed,
                          int threads = 2,
                          int width = kWidth,
                          int height = kHeight) {
  const Frame f = RenderTruth(SlabVolume(),
                              Beam(),
                              Transport(1),
                              Camera(),
                              Field(width, height),
                              irradiance,
                              paths,
                              threads,
                              seed);
  return std::vector<double>(f.pixels.begin(), f.pixels.end());
}

// RMS over pixels of (a - b) / reference.
double RelRms(const std::vector<double>& a,
              const std::vector<double>& b,
              const std::vector<double>& reference) {
  double s = 0.0;
  for (size_t i = 0; i < a.size(); ++i) {
    const double d = (a[i] - b[i]) / reference[i];
    s += d * d;
  }
  return std::sqrt(s / a.size());
}

std::vector<double> Mean(const std::vector<double>& a, const std::vector<double>& b) {
  std::vector<double> m(a.size());
  for (size_t i = 0; i < a.size(); ++i) m[i] = 0.5 * (a[i] + b[i]);
  return m;
}

// How far apart two Monte Carlo estimates of one image may be: the RMS relative difference of
// their means at most this many times its expected value from the measured noise.
constexpr double kMaxNoiseMultiple = 3.0;
// The renders below must be this precise for the comparison to mean something.
constexpr double kMaxMeanNoise = 0.02;

// Compares the truth (two seeds) with a sum of spot frames (two seeds): two independent renders
// of each side measure their noise, the RMS relative difference d of two renders being
// sqrt(2) sigma, so the mean of the two has sigma = d / 2.
void ExpectSameImage(const std::vector<double>& t1,
                     const std::vector<double>& t2,
                     const std::vector<double>& s1,
                     const std::vector<double>& s2,
                     const std::string& what) {
  const std::vector<double> truth = Mean(t1, t2), spots = Mean(s1, s2);
  const double sigma_truth = RelRms(t1, t2, truth) / 2.0;
  const double sigma_spots = RelRms(s1, s2, spots) / 2.0;
  const double noise = std::hypot(sigma_truth, sigma_spots);
  const double diff = RelRms(truth, spots, spots);
  std::cout << what << ": RMS relative difference " << diff << ", expected from the noise " << noise
            << " (truth " << sigma_truth << ", spot sum " << sigma_spots << ")\n";
  EXPECT_LT(sigma_truth, kMaxMeanNoise) << what;
  EXPECT_LT(sigma_spots, kMaxMeanNoise) << what;
  EXPECT_LE(diff, kMaxNoiseMultiple * noise) << what;
}

TEST(Truth, DiffuseEqualsTheSumOfTheSpotFramesAtEveryPixelCentre) {
  ExpectSameImage(Truth(Uniform(), 250000, 1),
                  Truth(Uniform(), 250000, 2),
                  SpotSum(6000, 100, SpotPlace::kCentre),
                  SpotSum(6000, 2000, SpotPlace::kCentre),
                  "diffuse truth vs the spot frames at the 6 x 6 pixel centres");
}

TEST(Truth, ContinuousDiffuseEqualsTheSpotFramesAnywhereInTheirPixels) {
  const std::vector<double> t1 = Truth(Uniform(false), 250000, 1);
  const std::vector<double> t2 = Truth(Uniform(false), 250000, 2);
  ExpectSameImage(t1,
                  t2,
                  SpotSum(6000 / (kStrata * kStrata), 3000, SpotPlace::kUniform),
                  SpotSum(6000 / (kStrata * kStrata), 4000, SpotPlace::kUniform),
                  "continuous diffuse truth vs spot frames uniform in their pixels");
  // The midpoint rule's share (truth.h quotes it): the centres are brighter.
  const std::vector<double> continuous = Mean(t1, t2);
  const std::vector<double> centres =
      Mean(Truth(Uniform(), 250000, 1), Truth(Uniform(), 250000, 2));
  double sum_centres = 0.0, sum_continuous = 0.0;
  for (size_t i = 0; i < centres.size(); ++i) {
    sum_centres += centres[i];
    sum_continuous += continuous[i];
  }
  std::cout << "pixel centres vs continuous: RMS relative difference "
            << RelRms(centres, continuous, continuous) << ", totals " << sum_centres << " vs "
            << sum_continuous << "\n";
  EXPECT_GT(sum_centres, sum_continuous);
}

TEST(Truth, APatternOfOnesIsTheDiffuseTruthAndScalesWithTheIrradiance) {
  IrradianceSource ones, twos;
  ones.per_pixel.assign(kWidth * kHeight, 1.0f);
  twos.per_pixel.assign(kWidth * kHeight, 2.0f);
  const std::vector<double> diffuse = Truth(Uniform(), 50000, 5);
  const std::vector<double> one = Truth(ones, 50000, 5);
  const std::vector<double> two = Truth(twos, 50000, 5);
  double total = 0.0;
  for (size_t i = 0; i < diffuse.size(); ++i) {
    // Drawing a pixel by its share of a flat map picks the same pixel as the uniform draw.
    EXPECT_NEAR(one[i], diffuse[i], 1e-6 * diffuse[i]) << "pixel " << i;
    EXPECT_NEAR(two[i], 2.0 * diffuse[i], 2e-6 * diffuse[i]) << "pixel " << i;
    total += diffuse[i];
  }
  EXPECT_GT(total, 0.0);
}

// The noise-free camera's reflection of a spot at (x, y) (ApplyCamera on a dark frame: what the
// held-out truth frames and the sweep's frames hold besides the subsurface light), times weight,
// added to *sum.
void AddCameraReflection(const SpotReflection& reflection,
                         double x,
                         double y,
                         double weight,
                         int width,
                         int height,
                         std::vector<double>* sum) {
  CameraOptions camera = Camera();
  camera.noise_free = true;
  SpotReflection spot = reflection;
  spot.x_px = x;
  spot.y_px = y;
  const Frame f = ApplyCamera(Frame::Zeros(width, height, {"Y"}), spot, camera, 0);
  for (size_t i = 0; i < sum->size(); ++i) (*sum)[i] += weight * f.pixels[i];
}

TEST(Truth, TheReflectionIsTheCamerasReflectionOfASpotAtEveryLitPixel) {
  // 9 x 7 px, the reflection wider than a pixel, a pattern with zeros and a weight of 2.
  constexpr int kW = 9, kH = 7;
  const SpotReflection reflection{0.0, 0.0, /*sigma_px=*/0.8, /*energy=*/3.0};
  IrradianceSource pattern;
  pattern.per_pixel.assign(kW * kH, 0.0f);
  for (int i = 0; i < kW * kH; i += 3) pattern.per_pixel[i] = (i % 2) ? 2.0f : 1.0f;
  const double scale = Camera().exposure * Camera().gain;
  for (const bool centres : {true, false}) {
    pattern.pixel_centres = centres;
    Frame image = Frame::Zeros(kW, kH, {"Y"});
    AddTruthReflection(pattern, reflection, scale, &image);
    // The expectation: the camera's reflection of spots at the centres, or averaged over a
    // 40 x 40 midpoint grid in each pixel (the truth uses 16 x 16).
    const int grid = centres ? 1 : 40;
    std::vector<double> expected(kW * kH, 0.0);
    for (int r = 0; r < kH; ++r) {
      for (int c = 0; c < kW; ++c) {
        const double e = pattern.per_pixel[r * kW + c];
        if (e == 0.0) continue;
        for (int k = 0; k < grid * grid; ++k) {
          AddCameraReflection(reflection,
                              c + (k % grid + 0.5) / grid,
                              r + (k / grid + 0.5) / grid,
                              e / (grid * grid),
                              kW,
                              kH,
                              &expected);
        }
      }
    }
    // Float images; the midpoint rule's 16 x 16 grid against 40 x 40 differs by ~1e-4 relative.
    const double max_rel_error = centres ? 1e-6 : 1e-3;
    double total = 0.0;
    for (size_t i = 0; i < expected.size(); ++i) {
      EXPECT_NEAR(image.pixels[i], expected[i], max_rel_error * expected[i] + 1e-9)
          << (centres ? "centres" : "uniform") << ", pixel " << i;
      total += expected[i];
    }
    EXPECT_GT(total, 0.0);
  }
  // Nothing without energy.
  Frame dark = Frame::Zeros(kW, kH, {"Y"});
  AddTruthReflection(pattern, SpotReflection{0.0, 0.0, 0.8, 0.0}, scale, &dark);
  for (float v : dark.pixels) EXPECT_EQ(v, 0.0f);
}

TEST(Truth, AHalfPlaneEdgeIsDiffuseOnTheLitSideAndDarkOnTheOther) {
  // 20 x 3 px, lit where c < 10: columns 0-3 and 16-19 are 6+ px (1.5 mm, ~2 diffusion lengths)
  // from the edge.
  constexpr int kW = 20, kH = 3;
  const TruthPattern edge = LoadTruthPattern("edge", kW, kH);
  EXPECT_EQ(edge.name, "edge");
  const std::vector<double> truth = Truth(edge.irradiance, 400000, 7, 2, kW, kH);
  const std::vector<double> diffuse = Truth(Uniform(), 800000, 8, 2, kW, kH);
  for (int r = 0; r < kH; ++r) {
    for (int c = 0; c < kW; ++c) {
      const size_t i = static_cast<size_t>(r) * kW + c;
      EXPECT_EQ(edge.irradiance.per_pixel[i], c < 10 ? 1.0f : 0.0f);
      const double ratio = truth[i] / diffuse[i];
      std::cout << (c ? " " : "") << ratio << (c == kW - 1 ? "\n" : "");
      if (c <= 3) {
        EXPECT_NEAR(ratio, 1.0, /*max_rel_error=*/0.05) << "lit pixel (" << c << ", " << r << ")";
      }
      if (c >= 16) {
        EXPECT_LT(ratio, /*max_dark_ratio=*/0.02) << "dark pixel (" << c << ", " << r << ")";
      }
    }
  }
}

TEST(Truth, IsTheSameForOneAndTwoThreads) {
  const TruthPattern stripes = LoadTruthPattern("stripes", kWidth, kHeight);
  EXPECT_EQ(stripes.irradiance.per_pixel[0], 1.0f);
  EXPECT_EQ(stripes.irradiance.per_pixel[2], 0.0f);
  EXPECT_EQ(stripes.irradiance.per_pixel[4], 1.0f);
  EXPECT_EQ(Truth(Uniform(), 20000, 3, 1), Truth(Uniform(), 20000, 3, 2));
  EXPECT_EQ(Truth(stripes.irradiance, 20000, 3, 1), Truth(stripes.irradiance, 20000, 3, 2));
  EXPECT_NE(Truth(Uniform(), 20000, 3, 1), Truth(Uniform(), 20000, 4, 1));
}

std::string ConfigErrorOf(const std::string& truth_section) {
  try {
    ParseScene(YamlMap::FromString("truth: " + truth_section + "\n", "scene.yaml"));
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "no ConfigError";
}

TEST(Truth, BadKeysAreConfigErrorsNamingTheKey) {
  const SceneOptions ok = ParseScene(YamlMap::FromString(
      "truth: {diffuse: true, patterns: [edge, stripes], paths: 1000, pixel_centres: false}\n",
      "scene.yaml"));
  EXPECT_TRUE(ok.truth.diffuse) << ok.truth;
  EXPECT_EQ(ok.truth.patterns, (std::vector<std::string>{"edge", "stripes"}));
  EXPECT_EQ(ok.truth.paths, 1000u);
  EXPECT_FALSE(ok.truth.pixel_centres);
  EXPECT_FALSE(ParseScene(YamlMap::FromString("seed: 1\n", "scene.yaml")).truth.diffuse);
  EXPECT_NE(ConfigErrorOf("{difuse: true}").find("key 'truth.difuse'"), std::string::npos);
  EXPECT_NE(ConfigErrorOf("{paths: 0}").find("key 'truth.paths'"), std::string::npos);
  EXPECT_NE(ConfigErrorOf("{diffuse: maybe}").find("key 'truth.diffuse'"), std::string::npos);
  EXPECT_NE(ConfigErrorOf("{patterns: [spiral]}").find("key 'truth.patterns'"), std::string::npos);
  EXPECT_NE(ConfigErrorOf("{patterns: [edge, edge]}").find("appears twice"), std::string::npos);
  EXPECT_NE(ConfigErrorOf("{patterns: ['my pattern.exr']}").find("key 'truth.patterns'"),
            std::string::npos);
  EXPECT_NE(ConfigErrorOf("{patterns: edge}").find("key 'truth.patterns'"), std::string::npos);
}

// A temporary folder removed on scope exit.
struct TempDir {
  fs::path path;
  explicit TempDir(const std::string& name)
      : path(fs::temp_directory_path() / (name + "_" + std::to_string(getpid()))) {
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() { fs::remove_all(path); }
};

std::string DataErrorOfPattern(const std::string& path, int width, int height) {
  try {
    LoadTruthPattern(path, width, height);
  } catch (const DataError& e) {
    return e.what();
  }
  return "no DataError";
}

TEST(Truth, BadPatternFilesAreDataErrorsNamingTheFile) {
  TempDir dir("lucent_truth_bad");
  const std::string small = (dir.path / "small.exr").string();
  Frame f = Frame::Zeros(kWidth - 1, kHeight, {"Y"});
  for (float& v : f.pixels) v = 1.0f;
  WriteExrFrame(small, f);
  EXPECT_EQ(DataErrorOfPattern(small, kWidth, kHeight).rfind(small + ": ", 0), 0u)
      << DataErrorOfPattern(small, kWidth, kHeight);
  // Coloured light, a negative irradiance, none at all, no file.
  Frame rgb = Frame::Zeros(kWidth, kHeight, {"R", "G", "B"});
  for (float& v : rgb.pixels) v = 1.0f;
  rgb.at(2, 3, 1) = 0.5f;
  const std::string coloured = (dir.path / "coloured.exr").string();
  WriteExrFrame(coloured, rgb);
  EXPECT_NE(DataErrorOfPattern(coloured, kWidth, kHeight).find("pixel (2, 3)"), std::string::npos);
  Frame dark = Frame::Zeros(kWidth, kHeight, {"Y"});
  const std::string zero = (dir.path / "zero.exr").string();
  WriteExrFrame(zero, dark);
  EXPECT_EQ(DataErrorOfPattern(zero, kWidth, kHeight).rfind(zero + ": ", 0), 0u);
  dark.at(1, 1) = -1.0f;
  const std::string negative = (dir.path / "negative.exr").string();
  WriteExrFrame(negative, dark);
  EXPECT_EQ(DataErrorOfPattern(negative, kWidth, kHeight).rfind(negative + ": ", 0), 0u);
  const std::string missing = (dir.path / "missing.exr").string();
  EXPECT_NE(DataErrorOfPattern(missing, kWidth, kHeight).find(missing), std::string::npos);
  // A grey file of the right size is read as it is.
  Frame grey = Frame::Zeros(kWidth, kHeight, {"Y"});
  grey.at(4, 5) = 3.0f;
  const std::string good = (dir.path / "spot_light.exr").string();
  WriteExrFrame(good, grey);
  const TruthPattern p = LoadTruthPattern(good, kWidth, kHeight);
  EXPECT_EQ(p.name, "spot_light");
  EXPECT_EQ(p.irradiance.per_pixel[5 * kWidth + 4], 3.0f) << p;
}

// A tiny scene with every kind of truth image.
std::string SceneText(const std::string& pattern_file) {
  return "seed: 3\n"
         "volume: {generator: homogeneous, medium: {sigma_s: [2.0], sigma_a: [0.2]},\n"
         "         extent_mm: [2.0, 2.0, 2.0]}\n"
         "laser: {sigma_mm: 0.1}\n"
         "transport: {paths: 500}\n"
         "camera: {exposure: 2.0, output: float, reflection_gain: 100}\n"
         "sweep: {width_px: 6, height_px: 4, pixel_pitch_mm: 0.25, step_px: 2, heldout: 1}\n"
         "truth: {diffuse: true, patterns: [edge, stripes, '" +
         pattern_file + "'], paths: 20000}\n";
}

TEST(Truth, SynthWritesTheTruthImagesIntoTheSweep) {
  TempDir dir("lucent_truth_synth");
  Frame grey = Frame::Zeros(6, 4, {"Y"});
  grey.at(1, 2) = 2.0f;
  const std::string pattern = (dir.path / "dot.exr").string();
  WriteExrFrame(pattern, grey);
  const std::string text = SceneText(pattern);
  const SceneOptions scene = ParseScene(YamlMap::FromString(text, "scene.yaml"));
  SweepWriterOptions w;
  w.threads = 2;
  const fs::path out = dir.path / "sweep";
  SynthesizeSweep(scene, text, out.string(), w);
  const fs::path truth = out / "truth";
  const std::vector<std::string> channels{"Y"};
  const Frame diffuse = ReadExrFrame((truth / "diffuse.exr").string(), channels);
  const Frame ones = ReadExrFrame((truth / "diffuse_irradiance.exr").string(), channels);
  EXPECT_EQ(diffuse.width, 6);
  EXPECT_EQ(diffuse.height, 4);
  for (size_t i = 0; i < diffuse.pixels.size(); ++i) {
    EXPECT_GT(diffuse.pixels[i], 0.0f) << "pixel " << i;
    EXPECT_EQ(ones.pixels[i], 1.0f) << "pixel " << i;
  }
  for (const std::string name : {"edge", "stripes", "dot"}) {
    const Frame t = ReadExrFrame((truth / ("pattern_" + name + ".exr")).string(), channels);
    const Frame e =
        ReadExrFrame((truth / ("pattern_" + name + "_irradiance.exr")).string(), channels);
    EXPECT_EQ(t.pixels.size(), diffuse.pixels.size()) << name;
    EXPECT_EQ(e.pixels, LoadTruthPattern(name == "dot" ? pattern : name, 6, 4).irradiance.per_pixel)
        << name;
  }
  // The same as rendering it here: the synth's diffuse truth is RenderTruth's plus the
  // reflection of the sweep's frames (SceneWriterOptions), at gain 100 ~60 % of the light.
  Frame expected = RenderTruth(Volume::Build(scene.volume),
                               scene.laser,
                               scene.transport,
                               scene.camera,
                               SpotGeometry{0.0, 0.0, 6, 4, 0.25},
                               IrradianceSource{},
                               20000,
                               1,
                               0);
  double subsurface = 0.0;
  for (float v : expected.pixels) subsurface += v;
  const SweepWriterOptions derived = SceneWriterOptions(scene);
  AddTruthReflection(
      IrradianceSource{},
      SpotReflection{0.0, 0.0, derived.reflection_sigma_px, derived.reflection_energy},
      scene.camera.exposure * scene.camera.gain,
      &expected);
  double a = 0.0, b = 0.0;
  for (size_t i = 0; i < expected.pixels.size(); ++i) {
    a += diffuse.pixels[i];
    b += expected.pixels[i];
  }
  EXPECT_NEAR(a, b, /*max_rel_error=*/0.05 * b);
  std::cout << "synth diffuse truth " << a << ", of which subsurface ~" << subsurface << "\n";
  EXPECT_LT(subsurface, 0.6 * b) << "the reflection must be a large share for this test to see it";
}

TEST(Truth, AWrongSizedPatternStopsTheSynthBeforeAnyWork) {
  TempDir dir("lucent_truth_wrong");
  const std::string pattern = (dir.path / "wide.exr").string();
  WriteExrFrame(pattern, Frame::Zeros(7, 4, {"Y"}));
  const std::string text = SceneText(pattern);
  const SceneOptions scene = ParseScene(YamlMap::FromString(text, "scene.yaml"));
  const fs::path out = dir.path / "sweep";
  try {
    SynthesizeSweep(scene, text, out.string(), SweepWriterOptions{});
    ADD_FAILURE() << "no DataError";
  } catch (const DataError& e) {
    EXPECT_EQ(std::string(e.what()).rfind(pattern + ": ", 0), 0u) << e.what();
  }
  EXPECT_FALSE(fs::exists(out));
}

TEST(Truth, AStopFlagWritesNoTruthImage) {
  TempDir dir("lucent_truth_stop");
  TruthOptions options;
  options.diffuse = true;
  options.paths = 1000;
  const std::atomic<bool> stop{true};
  WriteTruthImages(dir.path.string(),
                   options,
                   {LoadTruthPattern("edge", kWidth, kHeight)},
                   SlabVolume(),
                   Beam(),
                   Transport(1),
                   Camera(),
                   SpotReflection{0.0, 0.0, 0.5, 1.0},
                   Field(),
                   1,
                   1,
                   &stop);
  EXPECT_TRUE(fs::is_empty(dir.path));
}

}  // namespace
}  // namespace lucent
