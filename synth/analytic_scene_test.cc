// Analytic scenes end to end: the written frame of a noise-free homogeneous isotropic scene
// against an independent evaluation of the closed form (the beam's Gaussian convolved with the
// profile exactly, through the Bessel kernel, and the pixel by Gauss-Legendre), the
// reflection / glow ratio and the saturation of every shipped scene, determinism for a seed and
// across thread counts, the bad frames of each kind in the frames and in truth/bad_frames.csv,
// and bad scene keys refused with one-line messages naming file and key.

#include "synth/analytic_scene.h"

#include "model/burley.h"
#include "model/dipole.h"
#include "storage/errors.h"
#include "storage/exr_io.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <sstream>
#include <string>
#include <unistd.h>
#include <vector>

namespace lucent {
namespace {

namespace fs = std::filesystem;

std::string Slurp(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// The rows of a CSV file after its header, split at commas (empty fields kept).
std::vector<std::vector<std::string>> CsvRows(const fs::path& path) {
  std::istringstream in(Slurp(path));
  std::string line;
  std::getline(in, line);
  std::vector<std::vector<std::string>> rows;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    std::vector<std::string> fields;
    std::string field;
    std::istringstream cells(line);
    while (std::getline(cells, field, ',')) fields.push_back(field);
    if (!line.empty() && line.back() == ',') fields.push_back("");
    rows.push_back(fields);
  }
  return rows;
}

fs::path SceneDir() {
  const char* root = std::getenv("LUCENT_SOURCE_DIR");
  return root == nullptr ? fs::path() : fs::path(root) / "configs" / "scenes";
}

AnalyticSceneOptions LoadShipped(const std::string& name) {
  return ParseAnalyticScene(YamlMap::LoadFile((SceneDir() / (name + ".yaml")).string()));
}

class AnalyticSceneTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() /
            ("lucent_analytic_" + std::to_string(getpid()) + "_" +
             ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(root_);
    fs::create_directories(root_);
  }
  void TearDown() override { fs::remove_all(root_); }

  AnalyticSweepSummary Synth(const AnalyticSceneOptions& scene,
                             const std::string& name,
                             int threads = 2) {
    SweepWriterOptions writer;
    writer.threads = threads;
    return SynthesizeAnalyticSweep(scene, "kind: analytic\n", (root_ / name).string(), writer);
  }
  fs::path root_;
};

// ---------------------------------------------------------------------------------------------
// The closed form, evaluated independently of the renderer.

// I0(z) e^(-z).
double ScaledBesselI0(double z) {
  if (z < 50.0) return std::cyl_bessel_i(0.0, z) * std::exp(-z);
  return (1.0 + 1.0 / (8.0 * z) + 9.0 / (128.0 * z * z)) / std::sqrt(2.0 * std::numbers::pi * z);
}

// (G * R)(rho) for an isotropic profile R and a Gaussian beam of sigma_mm: the ring integral
// int_0^inf R(r) r / sigma^2 exp(-(rho^2 + r^2) / (2 sigma^2)) I0(rho r / sigma^2) dr.
template <typename Profile>
double BeamConvolved(const Profile& profile, double rho, double sigma) {
  const double lo = std::max(0.0, rho - 9.0 * sigma), hi = rho + 9.0 * sigma;
  const int n = 4000;  // Simpson; R(r) r is finite at r = 0 for Burley's 1/r
  const double h = (hi - lo) / n;
  double sum = 0.0;
  for (int i = 0; i <= n; ++i) {
    const double r = std::max(lo + i * h, 1e-9);
    const double z = rho * r / (sigma * sigma);
    const double f = profile(r) * r / (sigma * sigma) *
                     std::exp(-(rho - r) * (rho - r) / (2.0 * sigma * sigma)) * ScaledBesselI0(z);
    sum += f * (i == 0 || i == n ? 1 : (i % 2 ? 4 : 2));
  }
  return sum * h / 3.0;
}

// The subsurface value of pixel (c, r) of a homogeneous isotropic scene lit at (x, y): the
// beam-convolved mixture averaged over the pixel by 8 x 8 Gauss-Legendre, in frame units.
std::array<double, 3> ClosedFormPixel(
    const AnalyticSceneOptions& scene, int c, int r, double x, double y) {
  static const double t[8] = {-0.9602898564975363,
                              -0.7966664774136267,
                              -0.5255324099163290,
                              -0.1834346424956498,
                              0.1834346424956498,
                              0.5255324099163290,
                              0.7966664774136267,
                              0.9602898564975363};
  static const double w[8] = {0.1012285362903763,
                              0.2223810344533745,
                              0.3137066458778873,
                              0.3626837833783620,
                              0.3626837833783620,
                              0.3137066458778873,
                              0.2223810344533745,
                              0.1012285362903763};
  const MeasuredMedium& m = *FindMeasuredMedium(scene.material.medium);
  const double eta = scene.material.eta, pitch = scene.sweep.pixel_pitch_mm;
  const double wd = scene.material.dipole_weight;
  std::array<double, 3> out{};
  for (int ch = 0; ch < 3; ++ch) {
    const double sa = m.sigma_a_per_mm[ch], ss = m.sigma_s_prime_per_mm[ch], st = sa + ss;
    const double albedo = BetterDipoleTotalReflectance(ss / st, eta);
    const double d = BurleyShapeMm(albedo, 1.0 / std::sqrt(3.0 * st * st * sa / (2.0 * sa + ss)));
    const auto profile = [&](double rr) {
      return wd * BetterDipoleRd(ss, sa, eta, rr) + (1.0 - wd) * BurleyRd(albedo, d, rr);
    };
    double sum = 0.0;
    for (int i = 0; i < 8; ++i) {
      for (int j = 0; j < 8; ++j) {
        const double xo = c + 0.5 + 0.5 * t[i], yo = r + 0.5 + 0.5 * t[j];
        const double rho = std::hypot(xo - x, yo - y) * pitch;
        sum += 0.25 * w[i] * w[j] * BeamConvolved(profile, rho, scene.laser.sigma_px * pitch);
      }
    }
    out[ch] = (1.0 - NormalFresnel(eta)) * scene.laser.power * sum / std::numbers::pi *
              scene.camera.exposure * scene.camera.gain;
  }
  return out;
}

AnalyticSceneOptions Homogeneous(const std::string& medium, double pitch, int width, int height) {
  AnalyticSceneOptions s;
  s.material.medium = medium;
  s.material.dipole_weight = 0.5;
  s.camera.noise_free = true;
  s.camera.output = ExrPixelType::kFloat;
  s.camera.gain = 100.0;
  s.sweep.width_px = width;
  s.sweep.height_px = height;
  s.sweep.pixel_pitch_mm = pitch;
  s.sweep.jitter_px = 0.45;
  s.sweep.heldout = 1;
  return s;
}

TEST_F(AnalyticSceneTest, HomogeneousIsotropicFramesMatchTheClosedForm) {
  struct Case {
    const char* medium;
    double pitch_mm;
    int width, height;
    uint64_t seed;
  };
  for (const Case& k : {Case{"apple", 0.1, 14, 12, 1}, Case{"skin1", 0.2, 11, 13, 4}}) {
    AnalyticSceneOptions scene = Homogeneous(k.medium, k.pitch_mm, k.width, k.height);
    scene = WithSeed(scene, k.seed);
    ASSERT_TRUE(scene.Check(nullptr));
    const std::string name = std::string(k.medium) + std::to_string(k.seed);
    Synth(scene, name);
    // The parameter maps of a homogeneous scene: the medium everywhere.
    const Frame fields =
        ReadExrFrame((root_ / name / "truth" / "fields.exr").string(),
                     {"sigma_a.R", "sigma_s_prime.B", "dipole_weight", "elongation", "rho.G"});
    const MeasuredMedium& medium = *FindMeasuredMedium(k.medium);
    for (int i = 0; i < fields.width * fields.height; ++i) {
      EXPECT_FLOAT_EQ(fields.pixels[5 * i], medium.sigma_a_per_mm[0]);
      EXPECT_FLOAT_EQ(fields.pixels[5 * i + 1], medium.sigma_s_prime_per_mm[2]);
      EXPECT_FLOAT_EQ(fields.pixels[5 * i + 2], 0.5f);
      EXPECT_FLOAT_EQ(fields.pixels[5 * i + 3], 1.0f);
      EXPECT_FLOAT_EQ(fields.pixels[5 * i + 4], 1.0f);
    }
    const auto spots = CsvRows(root_ / name / "truth" / "spots.csv");
    ASSERT_EQ(spots.size(), static_cast<size_t>(k.width * k.height));
    const SweepWriterOptions w = AnalyticWriterOptions(scene);
    for (size_t row : {size_t{5}, spots.size() / 2, spots.size() - 9}) {
      const int frame_index = std::stoi(spots[row][0]);
      const double x = std::stod(spots[row][1]), y = std::stod(spots[row][2]);
      char file[32];
      std::snprintf(file, sizeof(file), "%06d.exr", frame_index);
      const Frame frame = ReadExrFrame((root_ / name / "frames" / file).string(), {"R", "G", "B"});
      const int c0 = static_cast<int>(std::floor(x)), r0 = static_cast<int>(std::floor(y));
      // The lit pixel, a neighbour, and pixels 2 to 7 px away (inside the field).
      for (const auto& [dc, dr] : std::vector<std::pair<int, int>>{
               {0, 0}, {1, 0}, {0, -1}, {-2, 1}, {3, 2}, {-5, -4}, {7, 0}, {0, 7}}) {
        const int c = c0 + dc, r = r0 + dr;
        if (c < 0 || r < 0 || c >= k.width || r >= k.height) continue;
        const double reflection =
            scene.camera.gain *
            SpotReflectionAt(
                SpotReflection{x, y, w.reflection_sigma_px, w.reflection_energy}, c, r);
        const std::array<double, 3> expected = ClosedFormPixel(scene, c, r, x, y);
        // The renderer's sub-pixel grid and beam rule near the spot, where Burley's 1/r is
        // steep, are coarser than this reference; farther both are accurate.
        const double tolerance = std::hypot(dc, dr) < 1.5 ? 0.03 : 0.005;
        for (int ch = 0; ch < 3; ++ch) {
          EXPECT_NEAR((frame.at(c, r, ch) - reflection) / expected[ch], 1.0, tolerance)
              << k.medium << ", spot (" << x << ", " << y << "), pixel (" << c << ", " << r
              << "), channel " << ch;
        }
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// The shipped scenes.

TEST_F(AnalyticSceneTest, ShippedScenesHaveAPhysicalReflectionAndTheirCharacter) {
  ASSERT_FALSE(SceneDir().empty()) << "lucent_add_test sets LUCENT_SOURCE_DIR";
  for (const char* name : {"analytic_fruit", "analytic_isotropic", "analytic_marble"}) {
    SCOPED_TRACE(name);
    AnalyticSceneOptions scene;
    ASSERT_NO_THROW(scene = LoadShipped(name));
    EXPECT_EQ(scene.sweep.width_px, 32);
    EXPECT_EQ(scene.sweep.height_px, 32);
    EXPECT_GE(scene.sweep.heldout, 4);
    EXPECT_LE(scene.sweep.heldout, 16);
    const AnalyticMaterial material = BuildAnalyticMaterial(scene);
    // Reflection / glow at spots spread over the field: a physical Fresnel reflection is only a
    // few times the glow around it.
    for (int ch = 0; ch < 3; ++ch) {
      std::vector<double> ratios;
      for (int i = 0; i < 7; ++i) {
        const double x = 4.3 + 3.6 * i, y = 27.6 - 3.3 * i;
        ratios.push_back(ReflectionGlowRatio(material, scene, x, y)[ch]);
      }
      std::sort(ratios.begin(), ratios.end());
      EXPECT_GE(ratios[3], 1.0) << "channel " << ch;
      EXPECT_LE(ratios[3], 5.0) << "channel " << ch;
    }
    // Every kind of bad frame is there, and ~17 % repeats of one frame per pixel.
    EXPECT_GT(scene.sweep.blank_frames, 0);
    EXPECT_GT(scene.sweep.decoy_frames, 0);
    EXPECT_GT(scene.sweep.double_spot_frames, 0);
    EXPECT_GT(scene.sweep.off_field_frames, 0);
    EXPECT_NEAR(scene.sweep.repeat_fraction, 0.17, 0.02);
  }
  // The fruit's channels reach differently: red at least 3x as far as blue.
  const AnalyticSceneOptions fruit = LoadShipped("analytic_fruit");
  const MeasuredMedium& apple = *FindMeasuredMedium(fruit.material.medium);
  auto reach = [&](int ch) {
    const double sa = apple.sigma_a_per_mm[ch], st = sa + apple.sigma_s_prime_per_mm[ch];
    return 1.0 / std::sqrt(3.0 * sa * st);
  };
  EXPECT_GE(reach(0) / reach(2), 3.0);
  EXPECT_GT(fruit.material.anisotropy.elongation, 1.0);
  EXPECT_EQ(LoadShipped("analytic_isotropic").material.anisotropy.elongation, 1.0);
  const AnalyticSceneOptions marble = LoadShipped("analytic_marble");
  EXPECT_FALSE(marble.material.veins.medium.empty());
  EXPECT_GE(marble.material.anisotropy.elongation, 2.0);
}

TEST_F(AnalyticSceneTest, TheMarbleSaturatesSomeSpotsNotAll) {
  AnalyticSceneOptions scene = LoadShipped("analytic_marble");
  scene.sweep.width_px = 14;
  scene.sweep.height_px = 12;
  scene.sweep.heldout = 2;
  scene.sweep.decoy_frames = 0;  // a decoy's glint may saturate on its own
  const AnalyticSweepSummary s = Synth(scene, "marble");
  EXPECT_GT(s.sweep.saturated_values, 0) << s;
  // The lit pixel is the only one that saturates, and not in every frame or channel.
  EXPECT_LT(s.sweep.saturated_values, 3 * s.sweep.frames / 2) << s;
}

// ---------------------------------------------------------------------------------------------
// Determinism, bad frames, bad keys.

TEST_F(AnalyticSceneTest, OutputIsBitIdenticalForASeedAndAnyThreadCount) {
  for (const auto& [seed, width, height] :
       std::vector<std::tuple<uint64_t, int, int>>{{3, 10, 8}, {8, 9, 11}}) {
    AnalyticSceneOptions scene = WithSeed(LoadShipped("analytic_fruit"), seed);
    scene.sweep.width_px = width;
    scene.sweep.height_px = height;
    scene.sweep.heldout = 2;
    const std::string one = "one" + std::to_string(seed), two = "two" + std::to_string(seed);
    Synth(scene, one, 1);
    Synth(scene, two, 2);
    int files = 0;
    for (const auto& e : fs::recursive_directory_iterator(root_ / one)) {
      if (!e.is_regular_file()) continue;
      const fs::path rel = fs::relative(e.path(), root_ / one);
      ASSERT_TRUE(fs::exists(root_ / two / rel)) << rel;
      EXPECT_EQ(Slurp(e.path()), Slurp(root_ / two / rel)) << rel;
      ++files;
    }
    EXPECT_GT(files, width * height);
    // Another seed: other fields, noise and plan.
    Synth(WithSeed(scene, seed + 100), "other" + std::to_string(seed), 2);
    EXPECT_NE(Slurp(root_ / one / "frames" / "000001.exr"),
              Slurp(root_ / ("other" + std::to_string(seed)) / "frames" / "000001.exr"));
  }
}

TEST_F(AnalyticSceneTest, BadFramesOfEachKindAreInTheFramesAndListed) {
  AnalyticSceneOptions scene = LoadShipped("analytic_marble");
  scene.sweep.width_px = 16;
  scene.sweep.height_px = 14;
  scene.sweep.heldout = 2;
  scene.sweep.blank_frames = 2;
  scene.sweep.decoy_frames = 4;
  scene.sweep.double_spot_frames = 3;
  scene.sweep.off_field_frames = 3;
  scene.camera.noise_free = true;
  scene.camera.output = ExrPixelType::kFloat;
  scene.camera.saturation = 65504.0;
  const AnalyticSweepSummary s = Synth(scene, "bad");
  const fs::path dir = root_ / "bad";
  EXPECT_EQ(s.sweep.bad_frames, 10) << s;
  std::map<int, std::vector<std::vector<std::string>>> by_frame;
  for (const auto& row : CsvRows(dir / "truth" / "bad_frames.csv")) {
    ASSERT_EQ(row.size(), 5u);
    by_frame[std::stoi(row[0])].push_back(row);
  }
  EXPECT_EQ(by_frame.size(), 12u);
  for (const auto& row : CsvRows(dir / "truth" / "spots.csv")) {
    EXPECT_EQ(by_frame.count(std::stoi(row[0])), 0u) << "frame " << row[0] << " in both";
  }
  EXPECT_EQ(CsvRows(dir / "truth" / "spots.csv").size() + by_frame.size(),
            static_cast<size_t>(s.sweep.frames));
  std::map<std::string, int> kinds;
  for (const auto& [index, rows] : by_frame) {
    const std::string kind = rows[0][1];
    ++kinds[kind];
    SCOPED_TRACE(testing::Message() << "frame " << index << ", " << kind);
    char file[32];
    std::snprintf(file, sizeof(file), "%06d.exr", index);
    const Frame f = ReadExrFrame((dir / "frames" / file).string(), {"R", "G", "B"});
    auto value = [&](double x, double y) {
      const int c = std::clamp(static_cast<int>(std::floor(x)), 0, f.width - 1);
      const int r = std::clamp(static_cast<int>(std::floor(y)), 0, f.height - 1);
      return f.at(c, r, 1);
    };
    float brightest = 0.0f;
    int bx = 0, by = 0;
    for (int r = 0; r < f.height; ++r)
      for (int c = 0; c < f.width; ++c)
        if (f.at(c, r, 1) > brightest) brightest = f.at(c, r, 1), bx = c, by = r;
    if (kind == "blank") {
      ASSERT_EQ(rows.size(), 1u);
      EXPECT_EQ(rows[0][2], "none");
      EXPECT_EQ(brightest, 0.0f);
    } else if (kind == "double_spot") {
      ASSERT_EQ(rows.size(), 2u);
      for (const auto& row : rows) {
        EXPECT_EQ(row[2], "spot");
        // Each spot's pixel is far brighter than the frame's median glow.
        EXPECT_GT(value(std::stod(row[3]), std::stod(row[4])), 0.3f * brightest);
      }
    } else if (kind == "off_field") {
      ASSERT_EQ(rows.size(), 1u);
      const double x = std::stod(rows[0][3]), y = std::stod(rows[0][4]);
      EXPECT_TRUE(x < 0 || y < 0 || x >= f.width || y >= f.height);
      // The glow crosses in: the brightest pixel is on the border nearest the spot.
      EXPECT_GT(brightest, 0.0f);
      EXPECT_TRUE((x < 0 && bx == 0) || (y < 0 && by == 0) || (x >= f.width && bx == f.width - 1) ||
                  (y >= f.height && by == f.height - 1))
          << "brightest at " << bx << ", " << by << ", spot at " << x << ", " << y;
    } else if (kind == "decoy") {
      const auto glint =
          std::find_if(rows.begin(), rows.end(), [](const auto& row) { return row[2] == "glint"; });
      ASSERT_NE(glint, rows.end());
      const double gx = std::stod((*glint)[3]), gy = std::stod((*glint)[4]);
      const double expected =
          scene.camera.gain *
          SpotReflectionAt(SpotReflection{gx,
                                          gy,
                                          scene.decoy.sigma_px,
                                          scene.decoy.brightness *
                                              AnalyticWriterOptions(scene).reflection_energy},
                           static_cast<int>(gx),
                           static_cast<int>(gy));
      // The glint is there (alone, or over a spot's glow).
      EXPECT_GE(value(gx, gy), 0.999 * expected);
      if (rows.size() == 1) {
        EXPECT_NEAR(value(gx, gy) / expected, 1.0, 1e-4);
      }
    } else {
      ADD_FAILURE() << "unknown kind";
    }
  }
  EXPECT_EQ(kinds["blank"], 2);
  EXPECT_EQ(kinds["decoy"], 4);
  EXPECT_EQ(kinds["double_spot"], 3);
  EXPECT_EQ(kinds["off_field"], 3);
  // The marble's parameter maps: veins (sigma_a of red towards skin1's) and elongation >= 2.
  const Frame fields =
      ReadExrFrame((dir / "truth" / "fields.exr").string(), {"sigma_a.R", "elongation"});
  float a_min = 1e9f, a_max = 0.0f, e_min = 1e9f;
  for (int i = 0; i < fields.width * fields.height; ++i) {
    a_min = std::min(a_min, fields.pixels[2 * i]);
    a_max = std::max(a_max, fields.pixels[2 * i]);
    e_min = std::min(e_min, fields.pixels[2 * i + 1]);
  }
  EXPECT_GT(a_max / a_min, 3.0f);
  EXPECT_GE(e_min, 2.0f);
  // The truth file counts them too.
  const std::string truth = Slurp(dir / "truth" / "analytic.yaml");
  EXPECT_NE(truth.find("  decoy: 4\n"), std::string::npos) << truth;
  EXPECT_NE(truth.find("reflection_glow_ratio:"), std::string::npos) << truth;
}

TEST_F(AnalyticSceneTest, BadKeysAreRefusedWithOneLineMessages) {
  struct Case {
    const char* text;
    const char* says;
  };
  const Case cases[] = {
      {"kind: analytic\nmaterial: {colour: red}\n", "key 'material.colour': unknown key"},
      {"kind: analytic\ncamera: {reflection_gain: 50}\n", "key 'camera.reflection_gain'"},
      {"kind: analytic\nveins: {angle_deg: 10}\n", "key 'veins.medium'"},
      {"kind: analytic\nanisotropy: {elongation: 0.5}\n", "anisotropy: elongation"},
      {"kind: analytic\nmaterial: {medium: cheese}\n", "'cheese' is not one of"},
      {"kind: analytic\nmaterial: {medium: spectralon}\n", "'spectralon' does not absorb"},
      {"kind: analytic\nveins: {medium: spectralon}\n", "veins: medium 'spectralon' does not absorb"},
      {"kind: analytic\nsweep: {decoy_frames: -1}\n", "decoy_frames must be >= 0"},
      {"kind: analytic\nlaser: {sigma_px: 0}\n", "laser: sigma_px"},
      {"kind: analytic\nvolume: {medium: marble}\n", "key 'volume': unknown key"},
      {"kind: analytic\ndecoy: {colour: [1, 1]}\n", "key 'decoy.colour'"},
      {"kind: analytic\nsweep: {width_px: many}\n", "key 'sweep.width_px'"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.text);
    try {
      ParseAnalyticScene(YamlMap::FromString(c.text, "bad.yaml"));
      ADD_FAILURE() << "accepted";
    } catch (const ConfigError& e) {
      const std::string what = e.what();
      EXPECT_EQ(what.rfind("bad.yaml", 0), 0u) << what;
      EXPECT_NE(what.find(c.says), std::string::npos) << what;
      EXPECT_EQ(what.find('\n'), std::string::npos) << what;
    }
  }
  // The kind is what makes a scene analytic.
  EXPECT_TRUE(IsAnalyticScene(YamlMap::FromString("kind: analytic\n", "a.yaml")));
  EXPECT_FALSE(IsAnalyticScene(YamlMap::FromString("seed: 3\n", "a.yaml")));
}

}  // namespace
}  // namespace lucent
