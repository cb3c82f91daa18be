#include "synth/volume.h"

#include "storage/errors.h"
#include "synth/scene_volumes.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

namespace lucent {
namespace {

VolumeOptions Parse(const std::string& text) {
  const YamlMap map = YamlMap::FromString(text, "scene.yaml");
  YamlMap section;
  map.Require("volume", &section);
  return ParseVolumeOptions(section);
}

// The message of the ConfigError that parsing throws, or "no error".
std::string ParseError(const std::string& text) {
  try {
    Parse(text);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "no error";
}

std::filesystem::path TempDir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / ("lucent_volume_test_" + name);
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

TEST(VolumeOptions, ParsesNamedAndExplicitMedia) {
  const VolumeOptions o = Parse(
      "volume:\n"
      "  generator: veins\n"
      "  medium: marble\n"
      "  second_medium: {sigma_s: [1, 2, 3], sigma_a: [0.1, 0.2, 0.3], g: 0.4}\n"
      "  eta: 1.4\n"
      "  thickness_mm: 2\n"
      "  voxel_mm: 0.1\n"
      "  extent_mm: [3, 4, 2]\n"
      "  seed: 9\n"
      "  veins: {angle_deg: 45, period_mm: 1.5, stretch: 3}\n");
  EXPECT_EQ(o.generator, VolumeGenerator::kVeins);
  EXPECT_EQ(o.medium.name, "marble");
  EXPECT_DOUBLE_EQ(o.medium.sigma_s_per_mm[1], 2.62);  // Jensen's table gives sigma_s' (g = 0)
  EXPECT_DOUBLE_EQ(o.medium.sigma_a_per_mm[2], 0.0071);
  EXPECT_EQ(o.second_medium.sigma_s_per_mm, (std::vector<double>{1, 2, 3}));
  EXPECT_DOUBLE_EQ(o.second_medium.g, 0.4);
  EXPECT_DOUBLE_EQ(o.eta, 1.4);
  EXPECT_DOUBLE_EQ(o.veins.period_mm, 1.5);
  EXPECT_EQ(o.seed, 9u);
  // A named medium with g keeps its reduced scattering coefficient.
  const VolumeOptions p = Parse("volume: {medium: {name: apple, g: 0.5}}");
  EXPECT_NEAR(p.medium.sigma_s_per_mm[0] * (1.0 - p.medium.g), 2.29, 1e-12);
}

TEST(VolumeOptions, BadSectionsFailWithTheKeyBeforeAnyWork) {
  EXPECT_EQ(ParseError("volume: {generater: veins}"),
            "scene.yaml: key 'volume.generater': unknown key");
  EXPECT_EQ(ParseError("volume: {veins: {angel_deg: 3}}"),
            "scene.yaml: key 'volume.veins.angel_deg': unknown key");
  EXPECT_NE(ParseError("volume: {medium: {sigma_s: [1], sigma_a: [-0.1]}}")
                .find("key 'volume.medium.sigma_a'"),
            std::string::npos);
  EXPECT_NE(ParseError("volume: {medium: {name: marble, g: 1.0}}").find("key 'volume.medium.g'"),
            std::string::npos);
  EXPECT_NE(ParseError("volume: {second_medium: {sigma_s: [1], sigma_a: [0], g: -1.5}}")
                .find("key 'volume.second_medium.g'"),
            std::string::npos);
  EXPECT_NE(ParseError("volume: {medium: jelly}").find("key 'volume.medium': unknown medium"),
            std::string::npos);
  EXPECT_NE(ParseError("volume: {generator: clouds}").find("key 'volume.generator'"),
            std::string::npos);
  EXPECT_NE(ParseError("volume: {eta: 0.5}").find("key 'volume.eta'"), std::string::npos);
  EXPECT_NE(ParseError("volume: {extent_mm: [1, 2]}").find("key 'volume.extent_mm'"),
            std::string::npos);
  // A .vdb that is not one, and one that is missing.
  const auto dir = TempDir("bad_vdb");
  std::ofstream((dir / "fake.vdb").string()) << "not a vdb";
  EXPECT_NE(ParseError("volume: {generator: file, path: " + (dir / "fake.vdb").string() + "}")
                .find("key 'volume.path': unreadable .vdb"),
            std::string::npos);
  EXPECT_NE(ParseError("volume: {generator: file, path: " + (dir / "none.vdb").string() + "}")
                .find("key 'volume.path': unreadable .vdb"),
            std::string::npos);
  EXPECT_NE(ParseError("volume: {generator: file}").find("key 'volume.path'"), std::string::npos);
}

TEST(Volume, HomogeneousMediaAreHomogeneous) {
  VolumeOptions o;
  const Volume v = Volume::Build(o);
  EXPECT_TRUE(v.homogeneous()) << v;
  EXPECT_EQ(v.num_channels(), 3);
  EXPECT_FALSE(v.same_channels(0, 1));
  const VolumeSample s = v.Sample(1, 100.0, -5.0, -20.0);  // anywhere: the slab is unbounded
  EXPECT_NEAR(s.sigma_t_per_mm, 2.62 + 0.0041, 1e-6) << s;
  EXPECT_NEAR(s.albedo, 2.62 / (2.62 + 0.0041), 1e-6) << s;
  EXPECT_NEAR(v.max_sigma_t_per_mm(1), 2.62 + 0.0041, 1e-6);
  EXPECT_NEAR(v.min_sigma_tr_per_mm(1), std::sqrt(3.0 * 0.0041 * (2.62 + 0.0041)), 1e-5);  // floats
}

// Counts changes of the medium along a line of n points from (x, y) in steps (dx, dy).
int Changes(const Volume& v, double x, double y, double dx, double dy, int n) {
  int changes = 0;
  double last = v.Sample(0, x, y, -0.3).sigma_t_per_mm;
  for (int i = 1; i < n; ++i) {
    const double s = v.Sample(0, x + i * dx, y + i * dy, -0.3).sigma_t_per_mm;
    if (std::abs(s - last) > 0.5) ++changes;
    last = s;
  }
  return changes;
}

TEST(Volume, VeinsAreSeededAndRunAlongTheirDirection) {
  VolumeOptions o;
  o.generator = VolumeGenerator::kVeins;
  o.voxel_mm = 0.05;
  o.extent_mm = {10.0, 10.0, 1.0};
  o.veins.angle_deg = 0.0;  // along x
  const Volume a = Volume::Build(o);
  const Volume b = Volume::Build(o);
  EXPECT_FALSE(a.homogeneous());
  o.seed = 2;
  const Volume c = Volume::Build(o);
  int differ = 0;
  for (int i = 0; i < 200; ++i) {
    const double x = 0.05 * i, y = 0.047 * i, z = -0.004 * i;
    EXPECT_EQ(a.Sample(0, x, y, z).sigma_t_per_mm, b.Sample(0, x, y, z).sigma_t_per_mm);
    differ += a.Sample(0, x, y, z).sigma_t_per_mm != c.Sample(0, x, y, z).sigma_t_per_mm;
  }
  EXPECT_GT(differ, 10);
  // Lines across the veins (along y) cross many more vein edges than lines along them.
  int across = 0, along = 0;
  for (int l = 0; l < 10; ++l) {
    across += Changes(a, 0.5 + l * 0.9, 0.0, 0.0, 0.05, 200);
    along += Changes(a, 0.0, 0.5 + l * 0.9, 0.05, 0.0, 200);
  }
  EXPECT_GT(across, 40);
  EXPECT_GT(across, 3 * along) << "across " << across << " along " << along;
}

// The vertical optical depth of the next-event transmittances (Volume::Impl::ColumnOpticalDepth:
// the brick table, the table of depths above each brick) against the integral of Sample()'s
// sigma_t by the midpoint rule, whose error is at most sigma_max times a step per voxel edge.
// Grids of sizes that are not multiples of a brick, whose top voxel reaches above the surface;
// columns inside, beside and below the grid; up to the surface and between two depths.
TEST(Volume, ColumnOpticalDepthIsTheIntegralOfSigmaT) {
  for (const uint64_t seed : {3u, 11u}) {
    VolumeOptions o;
    o.generator = seed == 3 ? VolumeGenerator::kVeins : VolumeGenerator::kInclusions;
    o.second_medium = NamedMedium("skin1");
    o.inclusions.count = 30;
    o.veins.period_mm = 0.6;
    o.voxel_mm = 0.1;
    o.extent_mm = {2.3 + 0.1 * seed, 1.9, 1.25};
    o.origin_mm = {-0.4, 0.3};
    o.seed = seed;
    const Volume volume = Volume::Build(o);
    ASSERT_FALSE(volume.homogeneous()) << volume;
    const Volume::Impl& impl = volume.impl();
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    int mixed = 0;
    for (int n = 0; n < 300; ++n) {
      const double x = -1.0 + u(rng) * 4.5, y = u(rng) * 3.0;
      const double z0 = -1.6 * u(rng);
      const double z1 = n % 2 == 0 ? 0.0 : -1.6 * u(rng);
      for (int c = 0; c < volume.num_channels(); ++c) {
        uint64_t steps = 0;
        const double depth = impl.ColumnOpticalDepth(impl.index8.data(), c, x, y, z0, z1, &steps);
        const double lo = std::min(z0, z1), hi = std::max(z0, z1);
        const double h = impl.voxel_mm / 256.0;
        const int m = std::max(1, static_cast<int>(std::ceil((hi - lo) / h)));
        double integral = 0.0, sigma_max = 0.0;
        for (int i = 0; i < m; ++i) {
          const double z = lo + (i + 0.5) * (hi - lo) / m;
          const double sigma = volume.Sample(c, x, y, z).sigma_t_per_mm;
          integral += sigma * (hi - lo) / m;
          sigma_max = std::max(sigma_max, sigma);
        }
        const double edges = (hi - lo) / impl.voxel_mm + 2.0;
        EXPECT_NEAR(depth, integral, edges * sigma_max * (hi - lo) / m + 1e-6)
            << "column (" << x << ", " << y << ") from " << z0 << " to " << z1 << ", channel " << c;
        EXPECT_LE(steps, static_cast<uint64_t>(edges) + 1);
        mixed += std::abs(integral - sigma_max * (hi - lo)) > 0.05;
      }
    }
    // A third of the columns cross both media (else a misplaced voxel would go unseen).
    EXPECT_GT(mixed, 300) << "seed " << seed;
  }
}

TEST(Volume, LayeredAndInclusionsPlaceTheSecondMedium) {
  VolumeOptions o;
  o.generator = VolumeGenerator::kLayered;
  o.voxel_mm = 0.05;
  o.extent_mm = {1.0, 1.0, 1.0};
  o.layered.layer_thickness_mm = 0.2;
  const Volume layered = Volume::Build(o);
  const double ketchup_g = 0.07 + 0.97;  // sigma_t of ketchup, G channel
  EXPECT_NEAR(layered.Sample(1, 0.5, 0.5, -0.1).sigma_t_per_mm, ketchup_g, 1e-5);
  EXPECT_NEAR(layered.Sample(1, 0.5, 0.5, -0.5).sigma_t_per_mm, 2.62 + 0.0041, 1e-5);

  o.generator = VolumeGenerator::kInclusions;
  o.extent_mm = {4.0, 4.0, 2.0};
  o.inclusions.count = 20;
  const Volume inclusions = Volume::Build(o);
  int inside = 0, total = 0;
  for (double x = 0.025; x < 4.0; x += 0.1)
    for (double y = 0.025; y < 4.0; y += 0.1)
      for (double z = -0.025; z > -2.0; z -= 0.1) {
        inside += std::abs(inclusions.Sample(1, x, y, z).sigma_t_per_mm - ketchup_g) < 1e-5;
        ++total;
      }
  // 20 spheres of mean radius 0.4 mm fill at most 5.4 mm^3 of the 32 mm^3 block.
  EXPECT_GT(inside, 0);
  EXPECT_LT(inside, total / 5);
}

TEST(Volume, SavedGridsBuildTheSameVolume) {
  VolumeOptions o;
  o.generator = VolumeGenerator::kVeins;
  o.voxel_mm = 0.1;
  o.extent_mm = {3.0, 2.0, 1.0};
  o.origin_mm = {0.5, -0.5};
  o.medium.g = 0.2;
  const Volume v = Volume::Build(o);
  const auto dir = TempDir("roundtrip");
  const std::string path = v.Save(dir.string());
  EXPECT_EQ(path, (dir / "volume.vdb").string());
  const VolumeOptions f = Parse("volume: {generator: file, path: " + path + "}");
  const Volume w = Volume::Build(f);
  EXPECT_EQ(w.num_channels(), 3);
  EXPECT_FALSE(w.homogeneous());
  for (int c = 0; c < 3; ++c) {
    for (int i = 0; i < 300; ++i) {
      const double x = 0.3 + 0.011 * i, y = -0.7 + 0.0083 * i, z = -0.0035 * i;
      const VolumeSample a = v.Sample(c, x, y, z), b = w.Sample(c, x, y, z);
      EXPECT_NEAR(a.sigma_t_per_mm, b.sigma_t_per_mm, 1e-5 * a.sigma_t_per_mm) << a << " " << b;
      EXPECT_NEAR(a.albedo, b.albedo, 1e-5) << a << " " << b;
      EXPECT_NEAR(a.g, b.g, 1e-6) << a << " " << b;
    }
  }
  // A homogeneous volume saves as constant grids and comes back homogeneous.
  const Volume h = Volume::Build(VolumeOptions{});
  const Volume h2 =
      Volume::Build(Parse("volume: {generator: file, path: " + h.Save((dir / "h").string()) + "}"));
  EXPECT_TRUE(h2.homogeneous()) << h2;
  EXPECT_NEAR(h2.Sample(2, 0, 0, -1).sigma_t_per_mm, 3.0 + 0.0071, 1e-5);
}

}  // namespace
}  // namespace lucent
