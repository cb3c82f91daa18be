#include "nodes/spot_detector.h"

#include "nodes/test_frames.h"
#include "storage/errors.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>
#include <random>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

namespace lucent {
namespace {

// Errors of the detector over `count` random sub-pixel positions in the middle of the frame.
struct PositionErrors {
  double rms_px = 0.0;
  double max_px = 0.0;
  double bias_x_px = 0.0;
  double bias_y_px = 0.0;
  int not_found = 0;
};

PositionErrors MeasurePositionErrors(const SpotSceneOptions& scene,
                                     const SpotDetectorOptions& options,
                                     int count,
                                     uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> ux(scene.width * 0.3, scene.width * 0.7);
  std::uniform_real_distribution<double> uy(scene.height * 0.3, scene.height * 0.7);
  PositionErrors e;
  double sum2 = 0.0;
  int found = 0;
  for (int i = 0; i < count; ++i) {
    const double x = ux(rng), y = uy(rng);
    const SpotDetection d = DetectSpot(RenderSpotFrame(scene, x, y, seed + i), options);
    if (!d.found()) {
      ++e.not_found;
      continue;
    }
    ++found;
    const double ex = d.x_px - x, ey = d.y_px - y;
    sum2 += ex * ex + ey * ey;
    e.max_px = std::max(e.max_px, std::hypot(ex, ey));
    e.bias_x_px += ex;
    e.bias_y_px += ey;
  }
  if (found > 0) {
    e.rms_px = std::sqrt(sum2 / found);
    e.bias_x_px /= found;
    e.bias_y_px /= found;
  }
  return e;
}

std::ostream& operator<<(std::ostream& os, const PositionErrors& e) {
  return os << "rms " << e.rms_px << " px, max " << e.max_px << " px, bias (" << e.bias_x_px << ", "
            << e.bias_y_px << ") px, not found " << e.not_found;
}

// RGB frames of marble (better dipole glow) with read noise: the sweep's typical frame.
SpotSceneOptions MarbleScene() {
  SpotSceneOptions scene;
  scene.dipole_medium = "marble";
  scene.glow_power = 1.0;
  scene.read_noise = 1e-3;
  return scene;
}

TEST(SpotDetector, UnsaturatedSpotsWithinTargetRms) {
  const PositionErrors e = MeasurePositionErrors(MarbleScene(), {}, 300, 1);
  std::cout << "unsaturated, marble glow, read noise 1e-3: " << e << "\n";
  EXPECT_EQ(e.not_found, 0);
  EXPECT_LT(e.rms_px, /*max_rms_px=*/0.05) << e;
}

TEST(SpotDetector, LowSnrSpotsStillWithinTargetRms) {
  SpotSceneOptions scene = MarbleScene();
  scene.read_noise = 1e-2;  // peak SNR about 20 per channel
  const PositionErrors e = MeasurePositionErrors(scene, {}, 300, 11);
  std::cout << "unsaturated, read noise 1e-2: " << e << "\n";
  EXPECT_EQ(e.not_found, 0);
  EXPECT_LT(e.rms_px, /*max_rms_px=*/0.05) << e;
}

TEST(SpotDetector, NarrowAndWideSpotsWithinTargetRms) {
  for (double sigma : {0.6, 2.5}) {
    SpotSceneOptions scene = MarbleScene();
    scene.reflection_sigma_px = sigma;
    const PositionErrors e = MeasurePositionErrors(scene, {}, 200, 12);
    std::cout << "reflection sigma " << sigma << " px: " << e << "\n";
    EXPECT_EQ(e.not_found, 0);
    EXPECT_LT(e.rms_px, /*max_rms_px=*/0.05) << "sigma " << sigma << ": " << e;
  }
}

TEST(SpotDetector, AnisotropicGlowDoesNotBiasTheCentre) {
  SpotSceneOptions scene = MarbleScene();
  scene.stretch = 2.0;
  scene.stretch_angle = 0.6;
  scene.glow_power = 4.0;
  const PositionErrors e = MeasurePositionErrors(scene, {}, 300, 2);
  std::cout << "anisotropic glow (a = 2, x4 power): " << e << "\n";
  EXPECT_EQ(e.not_found, 0);
  EXPECT_LT(e.rms_px, /*max_rms_px=*/0.05) << e;
  EXPECT_LT(std::abs(e.bias_x_px), /*max_bias_px=*/0.01) << e;
  EXPECT_LT(std::abs(e.bias_y_px), /*max_bias_px=*/0.01) << e;
}

TEST(SpotDetector, NoiseFreeSpotsAreExactToSamplingError) {
  SpotSceneOptions scene = MarbleScene();
  scene.read_noise = 0.0;
  scene.stretch = 1.6;
  scene.stretch_angle = 2.0;
  const PositionErrors e = MeasurePositionErrors(scene, {}, 100, 3);
  std::cout << "noise-free, anisotropic: " << e << "\n";
  EXPECT_LT(e.max_px, /*max_error_px=*/0.01) << e;
}

TEST(SpotDetector, MonochromeFrameWithExponentialGlowAndDarkOffset) {
  SpotSceneOptions scene;
  scene.channels = {"Y"};
  scene.glow_profiles = {ExpProfile{{0.5, 0.05}, {8.0, 1.5}}};
  scene.background = 0.01;
  scene.read_noise = 1e-3;
  scene.reflection_sigma_px = 1.1;
  const PositionErrors e = MeasurePositionErrors(scene, {}, 200, 4);
  std::cout << "monochrome, exponential glow, dark offset: " << e << "\n";
  EXPECT_EQ(e.not_found, 0);
  EXPECT_LT(e.rms_px, /*max_rms_px=*/0.05) << e;
}

TEST(SpotDetector, SaturatedSpotsLocatedFromTheBlob) {
  SpotSceneOptions scene = MarbleScene();
  scene.reflection_power = 10.0;  // peak about 2.2
  scene.saturation = 0.5;
  SpotDetectorOptions options;
  options.saturation = scene.saturation;
  const PositionErrors e = MeasurePositionErrors(scene, options, 300, 5);
  std::cout << "saturated (peak ~4x saturation): " << e << "\n";
  EXPECT_EQ(e.not_found, 0);
  EXPECT_LT(e.rms_px, /*max_rms_px=*/0.05) << e;

  // A plateau of about 40 px (peak ~40x saturation) with a strong, stretched glow.
  SpotSceneOptions heavy = scene;
  heavy.reflection_power = 100.0;
  heavy.glow_power = 4.0;
  heavy.stretch = 2.0;
  const PositionErrors h = MeasurePositionErrors(heavy, options, 200, 6);
  std::cout << "heavily saturated (peak ~40x saturation), stretched glow: " << h << "\n";
  EXPECT_EQ(h.not_found, 0);
  EXPECT_LT(h.rms_px, /*max_rms_px=*/0.05) << h;

  const SpotDetection d = DetectSpot(RenderSpotFrame(scene, 20.3, 22.7, 9), options);
  ASSERT_TRUE(d.found()) << d;
  EXPECT_TRUE(d.saturated) << d;
  EXPECT_GE(d.saturated_area_px, 4) << d;
}

// A spot d px from one of the four edges (the i-th in turn: left, right, top, bottom), at a px
// along it.
std::pair<double, double> NearAnEdge(const SpotSceneOptions& scene, int i, double d, double a) {
  switch (i % 4) {
    case 0:
      return {d, a};
    case 1:
      return {scene.width - d, a};
    case 2:
      return {a, d};
    default:
      return {a, scene.height - d};
  }
}

TEST(SpotDetector, SaturatedSpotsByTheEdgeStayOnTheirPlateau) {
  // Saturated spots 0.5..3 px from an edge, a narrow reflection on a glow as bright as it (as in
  // the saturating sweep of tests/spot_accuracy_benchmark): the rim that the edge cuts is no
  // bell, and its fit put centres off the plateau, some outside the frame. A bell's plateau
  // surrounds its centre, so the centre must lie within the saturated pixels' bounding box.
  SpotSceneOptions scene = MarbleScene();
  scene.reflection_power = 4.0;
  scene.reflection_sigma_px = 0.5;
  scene.glow_power = 100.0;
  scene.read_noise = 2e-4;
  scene.saturation = 1.0;
  SpotDetectorOptions options;
  options.saturation = scene.saturation;
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> near(0.5, 3.0), along(10.0, 38.0);
  double sum2 = 0.0;
  int off_plateau = 0;
  constexpr int kSpots = 100;
  for (int i = 0; i < kSpots; ++i) {
    const double d = near(rng), a = along(rng);
    const auto [x, y] = NearAnEdge(scene, i, d, a);
    const Frame frame = RenderSpotFrame(scene, x, y, i);
    const SpotDetection det = DetectSpot(frame, options);
    ASSERT_TRUE(det.found()) << det;
    ASSERT_TRUE(det.saturated) << det;
    sum2 += std::pow(det.x_px - x, 2) + std::pow(det.y_px - y, 2);
    int x0 = frame.width, y0 = frame.height, x1 = -1, y1 = -1;
    for (int r = 0; r < frame.height; ++r)
      for (int c = 0; c < frame.width; ++c)
        for (int ch = 0; ch < frame.num_channels(); ++ch)
          if (frame.at(c, r, ch) >= scene.saturation) {
            x0 = std::min(x0, c), x1 = std::max(x1, c), y0 = std::min(y0, r), y1 = std::max(y1, r);
          }
    if (det.x_px < x0 || det.x_px > x1 + 1 || det.y_px < y0 || det.y_px > y1 + 1) ++off_plateau;
  }
  // Not a target, the figure this test keeps an eye on (0.49 px before the plateau rule).
  std::cout << "saturated by the edge: rms " << std::sqrt(sum2 / kSpots) << " px\n";
  EXPECT_EQ(off_plateau, 0);
}

// Physical brightness: the first-surface reflection (Fresnel, no rig gain) only 1-5x the glow
// next to it. The scene's reflection_power that puts the reflection's peak (a spot on a pixel
// centre) `ratio` times the glow at the four neighbouring pixel centres (1 px away; channel
// mean, as the detector sees it).
double ReflectionPowerForGlowRatio(const SpotSceneOptions& scene, double ratio) {
  const double pitch = scene.pixel_pitch_mm;
  double glow = 0.0;
  const int channels = static_cast<int>(scene.channels.size());
  for (int ch = 0; ch < channels; ++ch)
    for (int k = 0; k < 4; ++k)
      glow += SceneGlowRd(scene, ch, pitch, k * std::numbers::pi / 2.0) / (4.0 * channels);
  glow *= scene.glow_power * pitch * pitch;
  const double m = std::erf(0.5 / (scene.reflection_sigma_px * std::numbers::sqrt2));
  return ratio * glow / (m * m);
}

// Peak signal-to-noise of the physical-brightness frames: read noise 1/300 of the peak value,
// shot-like noise 1/100 of it at the peak (together about 1/95 there, 1/300 far from the spot).
constexpr double kPhysicalReadNoiseFraction = 1.0 / 300.0;
constexpr double kPhysicalShotNoiseFraction = 1.0 / 100.0;

// A 32 x 32 RGB scene of `medium` (better dipole) with the reflection at `ratio` times the glow
// beside it (sigma 0.8 px), its noise as above; `saturate_peak` > 0 sets the saturation to the
// peak value over it (a plateau).
SpotSceneOptions PhysicalScene(const std::string& medium,
                               double ratio,
                               double saturate_peak = 0.0,
                               double stretch = 1.0) {
  SpotSceneOptions scene;
  scene.width = scene.height = 32;
  scene.dipole_medium = medium;
  scene.stretch = stretch;
  scene.stretch_angle = 0.4;
  // The anisotropic glow of test_frames.h is discontinuous at the spot (q^2 there depends on
  // the direction); a camera integrates it over each pixel.
  if (stretch > 1.0) scene.glow_supersampling = 3;
  scene.reflection_power = ReflectionPowerForGlowRatio(scene, ratio);
  const Frame clean = RenderSpotFrame(scene, 16.5, 16.5, 1);
  double peak = 0.0;
  for (int ch = 0; ch < clean.num_channels(); ++ch) peak += clean.at(16, 16, ch) / 3.0;
  scene.read_noise = kPhysicalReadNoiseFraction * peak;
  scene.shot_noise = kPhysicalShotNoiseFraction * std::sqrt(peak);
  if (saturate_peak > 0.0) scene.saturation = peak / saturate_peak;
  return scene;
}

// Errors of spots at uniformly random positions over the whole frame (the outermost pixels
// included), split into interior (at least kBorderPx from every edge) and border.
constexpr double kBorderPx = 2.0;
struct SplitErrors {
  PositionErrors interior, border, outermost;
};

std::ostream& operator<<(std::ostream& os, const SplitErrors& e) {
  return os << "interior " << e.interior << "; border " << e.border << "; outermost pixel "
            << e.outermost;
}

// beam_sigma_px: SpotDetectorOptions::beam_sigma_px (0: fitted in each frame).
SplitErrors MeasureOverTheFrame(const SpotSceneOptions& scene,
                                int count,
                                uint64_t seed,
                                double beam_sigma_px = 0.0) {
  SpotDetectorOptions options;
  options.saturation = scene.saturation;
  options.beam_sigma_px = beam_sigma_px;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> ux(0.0, scene.width), uy(0.0, scene.height);
  struct Sums {
    double sum2 = 0.0;
    int found = 0;
  } sums[3];
  SplitErrors e;
  PositionErrors* groups[3] = {&e.interior, &e.border, &e.outermost};
  for (int i = 0; i < count; ++i) {
    const double x = ux(rng), y = uy(rng);
    const double edge = std::min({x, y, scene.width - x, scene.height - y});
    const SpotDetection d = DetectSpot(RenderSpotFrame(scene, x, y, seed * 1000 + i), options);
    std::vector<int> in{edge >= kBorderPx ? 0 : 1};
    if (edge < 1.0) in.push_back(2);
    for (int g : in) {
      if (!d.found()) {
        ++groups[g]->not_found;
        continue;
      }
      const double ex = d.x_px - x, ey = d.y_px - y;
      sums[g].sum2 += ex * ex + ey * ey;
      ++sums[g].found;
      groups[g]->max_px = std::max(groups[g]->max_px, std::hypot(ex, ey));
    }
  }
  for (int g = 0; g < 3; ++g)
    if (sums[g].found > 0) groups[g]->rms_px = std::sqrt(sums[g].sum2 / sums[g].found);
  return e;
}

// The targets at physical brightness (reflection peak 1-5x the glow beside it).
constexpr double kPhysicalInteriorRmsPx = 0.05;
constexpr double kPhysicalBorderRmsPx = 0.08;
constexpr double kPhysicalSaturatedRmsPx = 0.08;

TEST(SpotDetector, PhysicalBrightnessSpotsWithinTargetRms) {
  for (const std::string medium : {"marble", "skin1", "apple"}) {
    for (double ratio : {1.0, 2.0, 5.0}) {
      const SpotSceneOptions scene = PhysicalScene(medium, ratio);
      const SplitErrors e = MeasureOverTheFrame(scene, 150, 31);
      std::cout << medium << ", reflection " << ratio << "x glow: " << e << "\n";
      EXPECT_LT(e.interior.rms_px, kPhysicalInteriorRmsPx) << medium << " " << ratio << ": " << e;
      EXPECT_LT(e.border.rms_px, kPhysicalBorderRmsPx) << medium << " " << ratio << ": " << e;
      EXPECT_LT(e.outermost.rms_px, kPhysicalBorderRmsPx) << medium << " " << ratio << ": " << e;
      // Only spots whose centre lies in the frame are drawn, and every one is found.
      EXPECT_EQ(e.interior.not_found + e.border.not_found, 0)
          << medium << " " << ratio << ": " << e;
    }
  }
}

TEST(SpotDetector, PhysicalBrightnessAnisotropicGlowWithinTargetRms) {
  for (double ratio : {1.0, 2.0, 5.0}) {
    const SpotSceneOptions scene = PhysicalScene("marble", ratio, 0.0, /*stretch=*/2.0);
    const SplitErrors e = MeasureOverTheFrame(scene, 150, 37);
    std::cout << "marble stretched 2x, reflection " << ratio << "x glow: " << e << "\n";
    EXPECT_LT(e.interior.rms_px, kPhysicalInteriorRmsPx) << ratio << ": " << e;
    EXPECT_LT(e.border.rms_px, kPhysicalBorderRmsPx) << ratio << ": " << e;
    EXPECT_EQ(e.interior.not_found + e.border.not_found, 0) << ratio << ": " << e;
  }
}

TEST(SpotDetector, PhysicalBrightnessSaturatedSpotsWithinTargetRms) {
  // Saturation at the peak value over 2 (4 for a reflection 5x the glow): the plateau is the
  // reflection's, the glow beside it stays below saturation.
  for (const std::string medium : {"marble", "skin1"}) {
    for (auto [ratio, over] : {std::pair{1.0, 2.0}, {2.0, 2.0}, {5.0, 2.0}, {5.0, 4.0}}) {
      const SpotSceneOptions scene = PhysicalScene(medium, ratio, over);
      const SplitErrors e = MeasureOverTheFrame(scene, 100, 41);
      std::cout << medium << ", reflection " << ratio << "x glow, peak " << over
                << "x saturation: " << e << "\n";
      EXPECT_LT(e.interior.rms_px, kPhysicalSaturatedRmsPx) << medium << " " << ratio << ": " << e;
      EXPECT_LT(e.border.rms_px, kPhysicalSaturatedRmsPx) << medium << " " << ratio << ": " << e;
      EXPECT_EQ(e.interior.not_found, 0) << medium << " " << ratio << ": " << e;
      // A spot within noise of the edge may come out just beyond it (outside).
      EXPECT_LE(e.border.not_found, 1) << medium << " " << ratio << ": " << e;
    }
  }
}

TEST(SpotDetector, PhysicalBrightnessWithTheSweepsBeamSigmaWithinTargetRms) {
  // As `lucent fit` detects: the refinement holds the reflection to the beam's sigma, known from
  // the sweep (here the scenes' 0.8 px), unsaturated and saturated alike.
  for (const std::string medium : {"marble", "skin1"}) {
    for (auto [ratio, over] : {std::pair{1.0, 0.0}, {5.0, 0.0}, {1.0, 2.0}, {5.0, 4.0}}) {
      const SpotSceneOptions scene = PhysicalScene(medium, ratio, over);
      const SplitErrors e = MeasureOverTheFrame(scene, 100, 43, scene.reflection_sigma_px);
      std::cout << medium << ", reflection " << ratio << "x glow, saturation " << over
                << ", beam sigma given: " << e << "\n";
      const double interior = over > 0.0 ? kPhysicalSaturatedRmsPx : kPhysicalInteriorRmsPx;
      EXPECT_LT(e.interior.rms_px, interior) << medium << " " << ratio << ": " << e;
      EXPECT_LT(e.border.rms_px, kPhysicalBorderRmsPx) << medium << " " << ratio << ": " << e;
      EXPECT_EQ(e.interior.not_found, 0) << medium << " " << ratio << ": " << e;
      EXPECT_LE(e.border.not_found, 1) << medium << " " << ratio << ": " << e;
    }
  }
}

TEST(SpotDetector, SweepBeamSigmaIsTheMedianOfCleanSpots) {
  // Found, unsaturated spots inside the frame give the reflection's sigma (0.8 px)...
  const SpotSceneOptions scene = PhysicalScene("marble", 2.0);
  std::vector<SpotDetection> spots;
  std::mt19937_64 rng(59);
  std::uniform_real_distribution<double> u(6.0, 26.0);
  for (int i = 0; i < 9; ++i) {
    spots.push_back(DetectSpot(RenderSpotFrame(scene, u(rng), u(rng), 200 + i), {}));
    ASSERT_TRUE(spots.back().found()) << spots.back();
    EXPECT_NEAR(spots.back().beam_sigma_px, scene.reflection_sigma_px, 0.1) << spots.back();
  }
  EXPECT_NEAR(SweepBeamSigma(spots), scene.reflection_sigma_px, 0.05);
  // ... and, their reflection being the same in every frame, the least reflection of a spot is
  // half of it ...
  std::vector<double> fluxes;
  for (const SpotDetection& d : spots) fluxes.push_back(d.reflection_flux);
  std::sort(fluxes.begin(), fluxes.end());
  double spread = 0.0;
  const double min_flux = SweepMinReflectionFlux(spots, &spread);
  EXPECT_DOUBLE_EQ(min_flux, kMinReflectionFraction * fluxes[fluxes.size() / 2]);
  EXPECT_LT(spread, 0.05);
  EXPECT_LT(fluxes.back() / fluxes.front(), 1.2) << "a reflection of one flux in every frame";
  // ... saturated ones, those the edge cuts and those not found do not count for the sigma (so
  // nine wild ones leave the median where it was); for the reflection, spots the edge cuts do
  // (their fitted flux is the reflection's whole flux; a small sweep's interior spots may all
  // lie on one medium), saturated and missing ones not ...
  SpotDetection saturated = spots[0], by_the_edge = spots[0], outside = spots[0];
  saturated.saturated = true;
  by_the_edge.clipped_by_edge = true;
  outside.status = SpotStatus::kOutside;
  for (SpotDetection* d : {&saturated, &by_the_edge, &outside}) {
    d->beam_sigma_px = 3.5;
    d->reflection_flux = 1e-6;
  }
  std::vector<SpotDetection> mixed = spots;
  for (int i = 0; i < 3; ++i) mixed.insert(mixed.end(), {saturated, by_the_edge, outside});
  EXPECT_DOUBLE_EQ(SweepBeamSigma(mixed), SweepBeamSigma(spots));
  std::vector<SpotDetection> not_counted = spots;
  for (int i = 0; i < 3; ++i) not_counted.insert(not_counted.end(), {saturated, outside});
  EXPECT_DOUBLE_EQ(SweepMinReflectionFlux(not_counted), min_flux);
  std::vector<SpotDetection> with_edge = spots;
  for (int i = 0; i < 9; ++i) with_edge.push_back(by_the_edge);
  EXPECT_EQ(SweepMinReflectionFlux(with_edge), -1.0)
      << "half the spots' flux 1e-6: no constant reflection";
  // ... a reflection that varies from frame to frame more than kMaxReflectionSpread gives none
  // (fluxes 10 e^d for d = -x (4 spots), 0, +x (4): the median absolute deviation of ln flux x,
  // the spread 1.4826 x) ...
  std::vector<SpotDetection> varied = spots;
  for (double x : {0.09, 0.11}) {
    for (size_t i = 0; i < varied.size(); ++i)
      varied[i].reflection_flux = 10.0 * std::exp(i < 4 ? -x : i == 4 ? 0.0 : x);
    EXPECT_NEAR(SweepMinReflectionFlux(varied, &spread),
                1.4826 * x <= kMaxReflectionSpread ? 5.0 : -1.0,
                1e-12)
        << x;
    EXPECT_NEAR(spread, 1.4826 * x, 1e-12);
  }
  // ... and fewer than kMinBeamSigmaSpots clean spots give none (fitted per frame).
  spots.resize(kMinBeamSigmaSpots - 1);
  EXPECT_EQ(SweepBeamSigma(spots), 0.0);
  EXPECT_EQ(SweepBeamSigma({}), 0.0);
  EXPECT_EQ(SweepMinReflectionFlux(spots), -1.0);
}

TEST(SpotDetector, PhysicalBrightnessGlowSaturatedInteriorWithinTargetRms) {
  // Saturation at the peak value over 4 with a reflection 1-2x the glow: the glow beside the spot
  // saturates too (plateaus of 20-170 px), the reflection is hidden, and the glow's shoulder alone
  // places the centre. Inside the frame that still meets the target; by the edge it does not
  // (0.06-0.19 px RMS, docs/performance.md): printed, not a target.
  for (const std::string medium : {"marble", "skin1"}) {
    for (double ratio : {1.0, 2.0}) {
      const SpotSceneOptions scene = PhysicalScene(medium, ratio, 4.0);
      const SplitErrors e = MeasureOverTheFrame(scene, 100, 41);
      std::cout << medium << ", reflection " << ratio << "x glow, peak 4x saturation: " << e
                << "\n";
      EXPECT_LT(e.interior.rms_px, kPhysicalSaturatedRmsPx) << medium << " " << ratio << ": " << e;
      EXPECT_EQ(e.interior.not_found, 0) << medium << " " << ratio << ": " << e;
    }
  }
}

TEST(SpotDetector, GlowSaturatedSpotsInACornerAreSkippedNotMisplaced) {
  // A glow saturated at a quarter of the peak (plateaus of 60-130 px) within 1.5 px of a corner:
  // two edges cut the plateau, and where the beam fit fails its centroid lies pixels inwards
  // (4.7 px was seen). Such a spot is refused as saturated_blob_too_large, not misplaced.
  for (const std::string medium : {"skin1", "marble"}) {
    const SpotSceneOptions scene = PhysicalScene(medium, 1.0, 4.0);
    SpotDetectorOptions options;
    options.saturation = scene.saturation;
    options.beam_sigma_px = scene.reflection_sigma_px;
    std::mt19937 rng(83);
    std::uniform_real_distribution<double> near(0.05, 1.5);
    int located = 0, refused = 0;
    double max_error = 0.0;
    for (int i = 0; i < 40; ++i) {
      const double dx = near(rng), dy = near(rng);
      const double x = i % 2 ? dx : scene.width - dx, y = (i / 2) % 2 ? dy : scene.height - dy;
      const SpotDetection d = DetectSpot(RenderSpotFrame(scene, x, y, 900 + i), options);
      ASSERT_TRUE(d.saturated) << d;
      // (A fit that ends more than 0.2 px beyond an edge says outside: skipped too.)
      if (d.status == SpotStatus::kSaturatedBlobTooLarge || d.status == SpotStatus::kOutside) {
        ++refused;
        continue;
      }
      ASSERT_TRUE(d.found()) << medium << " (" << x << ", " << y << "): " << d;
      ++located;
      max_error = std::max(max_error, std::hypot(d.x_px - x, d.y_px - y));
      // Every spot located comes from a beam fit (the fallback is what misplaced them).
      EXPECT_TRUE(std::isfinite(d.beam_sigma_px)) << medium << " (" << x << ", " << y << "): " << d;
    }
    // Placed from the shoulder that the edges leave, a corner spot still errs by up to ~1 px
    // (docs/performance.md): printed, the bound only against the fallback's pixels.
    std::cout << medium << ": " << located << " corner spots located (max error " << max_error
              << " px), " << refused << " refused\n";
    EXPECT_LT(max_error, 2.0) << medium;
    EXPECT_GT(located, refused) << medium;
  }
}

TEST(SpotDetector, SpotOutsideTheFieldIsOutside) {
  // Spots 0.3-2 px beyond an edge (3 px with the sweep's beam known): only their glow (and the
  // reflection's tail) is in the frame. They used to be placed in the border pixel.
  for (double ratio : {1.0, 5.0}) {
    const SpotSceneOptions scene = PhysicalScene("marble", ratio);
    // The options of a sweep whose beam is known, as `lucent fit` estimates them: the sigma and
    // the least reflection by the edge from spots inside the frame.
    std::vector<Frame> inside;
    for (int i = 0; i < 9; ++i)
      inside.push_back(RenderSpotFrame(scene, 8.3 + 2 * i, 16.6 - i, 300 + i));
    const SweepBeam sweep = EstimateSweepBeam({}, inside);
    const SpotDetectorOptions& known = sweep.options;
    EXPECT_TRUE(sweep.beam_sigma_estimated && sweep.min_reflection_flux_estimated) << known;
    EXPECT_NEAR(known.beam_sigma_px, scene.reflection_sigma_px, 0.1);
    EXPECT_GT(known.min_reflection_flux, 0.0);
    for (const SpotDetectorOptions& options : {SpotDetectorOptions{}, known}) {
      const bool beam = options.beam_sigma_px > 0.0;
      std::mt19937 rng(53);
      std::uniform_real_distribution<double> beyond(0.3, beam ? 3.0 : 2.0), along(4.0, 28.0);
      for (int i = 0; i < 40; ++i) {
        const double d = beyond(rng), a = along(rng);
        const auto [x, y] = NearAnEdge(scene, i, -d, a);
        const SpotDetection det = DetectSpot(RenderSpotFrame(scene, x, y, i), options);
        EXPECT_TRUE(det.status == SpotStatus::kOutside || det.status == SpotStatus::kNoSpot)
            << "ratio " << ratio << ", beam known " << beam << ", spot at (" << x << ", " << y
            << "): " << det;
      }
      // The same spots in the outermost pixel are found there.
      for (int i = 0; i < 40; ++i) {
        const double d = 0.05 + 0.9 * i / 39.0, a = 4.0 + 0.6 * i;
        const auto [x, y] = NearAnEdge(scene, i, d, a);
        const SpotDetection det = DetectSpot(RenderSpotFrame(scene, x, y, 100 + i), options);
        ASSERT_TRUE(det.found()) << "ratio " << ratio << ", beam known " << beam << ", spot at ("
                                 << x << ", " << y << "): " << det;
        EXPECT_LT(std::hypot(det.x_px - x, det.y_px - y), /*max_error_px=*/0.25)
            << "ratio " << ratio << ", beam known " << beam << ", spot at (" << x << ", " << y
            << "): " << det;
      }
    }
  }
  EXPECT_EQ(ToString(SpotStatus::kOutside), "outside");
}

TEST(SpotDetector, FrameWithoutSpot) {
  SpotSceneOptions scene = MarbleScene();
  scene.reflection_power = 0.0;
  scene.glow_power = 0.0;
  const SpotDetection noise_only = DetectSpot(RenderSpotFrame(scene, 20, 20, 1), {});
  EXPECT_EQ(noise_only.status, SpotStatus::kNoSpot) << noise_only;
  EXPECT_TRUE(std::isnan(noise_only.x_px));

  scene.read_noise = 0.0;
  const SpotDetection black = DetectSpot(RenderSpotFrame(scene, 20, 20, 1), {});
  EXPECT_EQ(black.status, SpotStatus::kNoSpot) << black;

  scene.background = 0.3;
  const SpotDetection flat = DetectSpot(RenderSpotFrame(scene, 20, 20, 1), {});
  EXPECT_EQ(flat.status, SpotStatus::kNoSpot) << flat;
}

TEST(SpotDetector, FaintSpotBelowMinSnrIsNoSpot) {
  SpotSceneOptions scene = MarbleScene();
  scene.glow_power = 0.0;
  scene.reflection_power = 0.01;  // peak about 2e-3 over noise 1e-3 (mean of 3 channels)
  const SpotDetection d = DetectSpot(RenderSpotFrame(scene, 20.5, 20.5, 3), {});
  EXPECT_EQ(d.status, SpotStatus::kNoSpot) << d;
}

TEST(SpotDetector, TwoSpots) {
  const SpotSceneOptions scene = MarbleScene();
  Frame frame = RenderSpotFrame(scene, 15.2, 16.8, 1);
  AddReflection(scene, 30.6, 28.1, 0.5, &frame);
  const SpotDetection d = DetectSpot(frame, {});
  EXPECT_EQ(d.status, SpotStatus::kTwoSpots) << d;
  EXPECT_EQ(d.num_blobs, 2) << d;

  // A reflection far below second_spot_ratio of the main one is not a second spot.
  Frame faint = RenderSpotFrame(scene, 15.2, 16.8, 1);
  AddReflection(scene, 30.6, 28.1, 0.05, &faint);
  const SpotDetection f = DetectSpot(faint, {});
  EXPECT_EQ(f.status, SpotStatus::kFound) << f;
}

TEST(SpotDetector, TwoSpotsWhoseGlowsJoinAreTwoSpots) {
  // Two whole spots (reflection and glow) a few pixels apart: their glows join above
  // second_spot_ratio of the peak, so they form one blob, but with two peaks and a dip between.
  const SpotSceneOptions scene = MarbleScene();
  for (const double distance_px : {3.5, 5.0, 7.0}) {
    Frame frame = RenderSpotFrame(scene, 20.3, 22.6, 1);
    const Frame other = RenderSpotFrame(scene, 20.3 + distance_px, 22.6 + 0.4, 2);
    for (size_t i = 0; i < frame.pixels.size(); ++i) frame.pixels[i] += other.pixels[i];
    const SpotDetection d = DetectSpot(frame, {});
    EXPECT_EQ(d.status, SpotStatus::kTwoSpots) << "distance " << distance_px << ": " << d;
    EXPECT_EQ(d.num_blobs, 2) << d;
  }
  // A second spot of a tenth of the main one's light is below second_spot_ratio of its peak.
  Frame faint = RenderSpotFrame(scene, 20.3, 22.6, 1);
  SpotSceneOptions dim = scene;
  dim.reflection_power = 0.1;
  dim.glow_power = 0.1;
  dim.read_noise = 0.0;
  const Frame other = RenderSpotFrame(dim, 23.8, 23.0, 2);
  for (size_t i = 0; i < faint.pixels.size(); ++i) faint.pixels[i] += other.pixels[i];
  const SpotDetection f = DetectSpot(faint, {});
  EXPECT_EQ(f.status, SpotStatus::kFound) << f;
}

TEST(SpotDetector, NoisySpotsAreNeverTakenForTwo) {
  // Read noise 1e-2 (peak SNR 20-40 on the channel mean) makes local maxima on the spot's flank;
  // none may count as a second spot, for narrow, wider and stretched spots.
  for (const double sigma_px : {0.6, 0.8, 1.2}) {
    SpotSceneOptions scene = MarbleScene();
    scene.read_noise = 1e-2;
    scene.reflection_sigma_px = sigma_px;
    scene.stretch = 2.0;
    scene.glow_power = 4.0;
    const PositionErrors e = MeasurePositionErrors(scene, {}, 200, 21);
    EXPECT_EQ(e.not_found, 0) << "sigma " << sigma_px << ": " << e;
  }
}

TEST(SpotDetector, SaturatedLinesAreBadPixelsNotSpots) {
  // Two saturated rows and a saturated column (a sensor's clipped lines), brighter than the
  // spot: the spot is still found where it is, and the lines are counted.
  const SpotSceneOptions scene = MarbleScene();
  const double x = 20.4, y = 27.3;
  Frame frame = RenderSpotFrame(scene, x, y, 3);
  const float saturation = 1.0f;
  for (int c = 0; c < frame.width; ++c)
    for (int row : {3, 4})
      for (int ch = 0; ch < 3; ++ch) frame.at(c, row, ch) = saturation;
  for (int r = 10; r < frame.height; ++r)
    for (int ch = 0; ch < 3; ++ch) frame.at(40, r, ch) = saturation;
  SpotDetectorOptions options;
  options.saturation = saturation;
  const SpotDetection d = DetectSpot(frame, options);
  ASSERT_TRUE(d.found()) << d;
  EXPECT_FALSE(d.saturated) << d;
  EXPECT_EQ(d.saturated_line_px, 2 * frame.width + (frame.height - 10)) << d;
  EXPECT_LT(std::hypot(d.x_px - x, d.y_px - y), /*max_error_px=*/0.05) << d;

  // A saturated column through the spot's window, 3 px from it: its pixels and their mirror
  // images are left out of the refinement, so the centre does not move.
  Frame near = RenderSpotFrame(scene, x, y, 4);
  for (int r = 0; r < near.height; ++r)
    for (int ch = 0; ch < 3; ++ch) near.at(23, r, ch) = saturation;
  const SpotDetection n = DetectSpot(near, options);
  ASSERT_TRUE(n.found()) << n;
  EXPECT_EQ(n.saturated_line_px, near.height) << n;
  EXPECT_LT(std::hypot(n.x_px - x, n.y_px - y), /*max_error_px=*/0.05) << n;

  // A compact saturated spot is a spot, not a line (max_saturated_elongation).
  SpotSceneOptions bright = scene;
  bright.reflection_power = 10.0;
  bright.saturation = 0.5;
  options.saturation = 0.5;
  const SpotDetection s = DetectSpot(RenderSpotFrame(bright, x, y, 5), options);
  ASSERT_TRUE(s.found()) << s;
  EXPECT_TRUE(s.saturated) << s;
  EXPECT_EQ(s.saturated_line_px, 0) << s;
}

TEST(SpotDetector, HotPixelsAreNeitherSpotsNorSecondSpots) {
  SpotSceneOptions scene = MarbleScene();
  Frame frame = RenderSpotFrame(scene, 18.3, 27.9, 1);
  for (int ch = 0; ch < 3; ++ch) {
    frame.at(40, 6, ch) = 1.0f;  // five times the spot's peak
    frame.at(5, 40, ch) = 0.15f;
  }
  const SpotDetection d = DetectSpot(frame, {});
  ASSERT_TRUE(d.found()) << d;
  EXPECT_EQ(d.hot_pixels, 1) << d;  // the fainter one stands below second_spot_ratio
  EXPECT_EQ(d.num_blobs, 1) << d;
  EXPECT_LT(std::hypot(d.x_px - 18.3, d.y_px - 27.9), /*max_error_px=*/0.05) << d;

  scene.reflection_power = 0.0;
  scene.glow_power = 0.0;
  Frame dark = RenderSpotFrame(scene, 18.3, 27.9, 1);
  for (int ch = 0; ch < 3; ++ch) dark.at(40, 6, ch) = 1.0f;
  const SpotDetection none = DetectSpot(dark, {});
  EXPECT_EQ(none.status, SpotStatus::kNoSpot) << none;
  EXPECT_EQ(none.hot_pixels, 1) << none;

  SpotDetectorOptions strict;
  strict.max_hot_pixels = 0;
  const SpotDetection refused = DetectSpot(dark, strict);
  EXPECT_EQ(refused.status, SpotStatus::kTooManyBadPixels) << refused;
}

TEST(SpotDetector, TwoSaturatedSpots) {
  SpotSceneOptions scene = MarbleScene();
  scene.reflection_power = 10.0;
  scene.saturation = 0.5;
  Frame frame = RenderSpotFrame(scene, 12.5, 14.5, 1);
  AddReflection(scene, 33.0, 30.0, 1.0, &frame);
  for (float& v : frame.pixels) v = std::min(v, 0.5f);
  SpotDetectorOptions options;
  options.saturation = 0.5;
  const SpotDetection d = DetectSpot(frame, options);
  EXPECT_EQ(d.status, SpotStatus::kTwoSpots) << d;
}

TEST(SpotDetector, SaturatedBlobTooLarge) {
  SpotSceneOptions scene = MarbleScene();
  scene.reflection_power = 2000.0;
  scene.reflection_sigma_px = 3.0;
  scene.saturation = 1.0;
  SpotDetectorOptions options;
  options.saturation = 1.0;
  options.max_saturated_area_px = 50;
  const SpotDetection d = DetectSpot(RenderSpotFrame(scene, 24.0, 24.0, 1), options);
  EXPECT_EQ(d.status, SpotStatus::kSaturatedBlobTooLarge) << d;
  EXPECT_GT(d.saturated_area_px, 50) << d;
}

TEST(SpotDetector, FewNonFinitePixelsAreCountedAndIgnored) {
  const SpotSceneOptions scene = MarbleScene();
  Frame frame = RenderSpotFrame(scene, 21.3, 25.6, 7);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  frame.at(3, 4, 0) = nan;
  frame.at(40, 10, 2) = inf;
  frame.at(10, 40, 1) = -inf;
  frame.at(22, 25, 1) = nan;  // next to the spot's peak: left out with its mirror image
  const SpotDetection d = DetectSpot(frame, {});
  ASSERT_TRUE(d.found()) << d;
  EXPECT_EQ(d.non_finite_values, 4);
  std::cout << "NaN next to the peak: error " << std::hypot(d.x_px - 21.3, d.y_px - 25.6)
            << " px\n";
  EXPECT_LT(std::hypot(d.x_px - 21.3, d.y_px - 25.6), /*max_error_px=*/0.02) << d;
}

TEST(SpotDetector, TooManyBadPixels) {
  const SpotSceneOptions scene = MarbleScene();
  Frame frame = RenderSpotFrame(scene, 21.3, 25.6, 7);
  // Every 20th value: 5 % of the values, over the 1 % limit.
  for (size_t i = 0; i < frame.pixels.size(); i += 20)
    frame.pixels[i] = std::numeric_limits<float>::quiet_NaN();
  const SpotDetection d = DetectSpot(frame, {});
  EXPECT_EQ(d.status, SpotStatus::kTooManyBadPixels) << d;

  for (float& v : frame.pixels) v = std::numeric_limits<float>::infinity();
  const SpotDetection all = DetectSpot(frame, {});
  EXPECT_EQ(all.status, SpotStatus::kTooManyBadPixels) << all;
  EXPECT_EQ(all.non_finite_values, static_cast<int>(frame.pixels.size()));
}

TEST(SpotDetector, SpotAtTheFrameEdgeDoesNotCrash) {
  const SpotSceneOptions scene = MarbleScene();
  for (double x : {0.1, 0.5, 47.9}) {
    const SpotDetection d = DetectSpot(RenderSpotFrame(scene, x, 47.7, 1), {});
    ASSERT_TRUE(d.found()) << d;
    EXPECT_TRUE(d.clipped_by_edge) << d;
    EXPECT_LT(std::hypot(d.x_px - x, d.y_px - 47.7), /*max_error_px=*/1.0) << d;
  }
  const SpotDetection inside = DetectSpot(RenderSpotFrame(scene, 24.2, 23.9, 1), {});
  EXPECT_FALSE(inside.clipped_by_edge) << inside;
}

TEST(SpotDetector, SpotsNearTheFrameEdgeAreNotPulledInwards) {
  // Spots 0.5..2 px from an edge: the window is cut symmetrically there, so the glow that the
  // frame cuts off on one side does not drag the centre inwards (it did, by up to a pixel).
  const SpotSceneOptions scene = MarbleScene();
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> near(0.5, 2.0), along(10.0, 38.0);
  double sum2 = 0.0;
  constexpr int kSpots = 40;
  for (int i = 0; i < kSpots; ++i) {
    const double d = near(rng), a = along(rng);
    const auto [x, y] = NearAnEdge(scene, i, d, a);
    const SpotDetection det = DetectSpot(RenderSpotFrame(scene, x, y, i), {});
    ASSERT_TRUE(det.found()) << det;
    sum2 += std::pow(det.x_px - x, 2) + std::pow(det.y_px - y, 2);
  }
  EXPECT_LT(std::sqrt(sum2 / kSpots), /*max_rms_px=*/0.1);
}

TEST(SpotDetector, TinyFrames) {
  SpotSceneOptions scene = MarbleScene();
  scene.width = scene.height = 3;
  const SpotDetection d = DetectSpot(RenderSpotFrame(scene, 1.4, 1.6, 1), {});
  ASSERT_TRUE(d.found()) << d;
  EXPECT_LT(std::hypot(d.x_px - 1.4, d.y_px - 1.6), /*max_error_px=*/0.5) << d;
  scene.width = scene.height = 1;
  const SpotDetection one = DetectSpot(RenderSpotFrame(scene, 0.5, 0.5, 1), {});
  EXPECT_EQ(one.status, SpotStatus::kNoSpot) << one;  // the peak is the median itself
}

TEST(SpotDetector, KnownNoiseFloorIsUsed) {
  SpotDetectorOptions options;
  options.noise_floor = 0.002;
  const SpotDetection d = DetectSpot(RenderSpotFrame(MarbleScene(), 20.5, 21.5, 1), options);
  ASSERT_TRUE(d.found()) << d;
  EXPECT_EQ(d.noise_sigma, 0.002);
  EXPECT_NEAR(d.quality, (d.peak - d.background) / 0.002, 1e-9);
}

TEST(SpotDetector, EstimatedNoiseMatchesTheMeanImage) {
  // Three channels of independent noise 1e-3: the mean image has 1e-3 / sqrt(3).
  const SpotDetection d = DetectSpot(RenderSpotFrame(MarbleScene(), 20.5, 21.5, 1), {});
  EXPECT_NEAR(d.noise_sigma, 1e-3 / std::sqrt(3.0), /*abs_error=*/0.1e-3) << d;
}

TEST(SpotDetector, BadOptionsAndMalformedFramesThrow) {
  std::string why;
  SpotDetectorOptions options;
  EXPECT_TRUE(options.Check(&why)) << why;
  options.second_spot_ratio = 1.5;
  EXPECT_FALSE(options.Check(&why));
  EXPECT_NE(why.find("second_spot_ratio"), std::string::npos) << why;
  const Frame frame = RenderSpotFrame(MarbleScene(), 20.5, 21.5, 1);
  EXPECT_THROW(DetectSpot(frame, options), ConfigError);
  for (double sigma : {-1.0, 0.1, 5.0, std::numeric_limits<double>::quiet_NaN()}) {
    options = {};
    options.beam_sigma_px = sigma;
    EXPECT_FALSE(options.Check(&why)) << sigma;
    EXPECT_NE(why.find("beam_sigma_px"), std::string::npos) << why;
  }
  for (double flux : {-0.5,
                      -2.0,
                      std::numeric_limits<double>::infinity(),
                      std::numeric_limits<double>::quiet_NaN()}) {
    options = {};
    options.min_reflection_flux = flux;
    EXPECT_FALSE(options.Check(&why)) << flux;
    EXPECT_NE(why.find("min_reflection_flux"), std::string::npos) << why;
  }
  options = {};
  options.beam_sigma_px = 0.7;
  options.min_reflection_flux = 0.8;
  EXPECT_TRUE(options.Check(&why)) << why;
  options.min_reflection_flux = -1.0;  // off
  EXPECT_TRUE(options.Check(&why)) << why;

  Frame truncated = frame;
  truncated.pixels.resize(10);
  EXPECT_THROW(DetectSpot(truncated, {}), DataError);
  EXPECT_THROW(DetectSpot(Frame{}, {}), DataError);
}

TEST(SpotDetector, PrintsItself) {
  std::ostringstream os;
  os << DetectSpot(RenderSpotFrame(MarbleScene(), 20.5, 21.5, 1), {}) << " "
     << SpotStatus::kSaturatedBlobTooLarge << " " << SpotDetectorOptions{};
  EXPECT_NE(os.str().find("SpotDetection{found at ("), std::string::npos) << os.str();
  EXPECT_NE(os.str().find("saturated_blob_too_large"), std::string::npos) << os.str();
  EXPECT_NE(os.str().find("SpotDetectorOptions{"), std::string::npos) << os.str();
}

}  // namespace
}  // namespace lucent
