#include "synth/analytic_scene.h"

#include "storage/errors.h"
#include "storage/exr_io.h"
#include "synth/scene.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <vector>

namespace lucent {
namespace {

// One node of a beam quadrature: offset in pixels and weight.
struct BeamNode {
  double dx = 0.0, dy = 0.0, w = 0.0;
};

// Tensor Gauss-Hermite rule of n = 3 or 4 nodes per axis for a Gaussian of sigma_px.
std::vector<BeamNode> GaussHermite(int n, double sigma_px) {
  // Nodes t and weights / sqrt(pi) of the physicists' rule; x = sqrt(2) sigma t.
  std::vector<double> t, w;
  if (n == 3) {
    t = {-std::sqrt(1.5), 0.0, std::sqrt(1.5)};
    w = {1.0 / 6.0, 2.0 / 3.0, 1.0 / 6.0};
  } else {
    t = {-1.6506801238857845, -0.5246476232752903, 0.5246476232752903, 1.6506801238857845};
    w = {0.0458758547680685, 0.4541241452319315, 0.4541241452319315, 0.0458758547680685};
  }
  std::vector<BeamNode> nodes;
  for (size_t i = 0; i < t.size(); ++i) {
    for (size_t j = 0; j < t.size(); ++j) {
      nodes.push_back(
          {std::sqrt(2.0) * sigma_px * t[i], std::sqrt(2.0) * sigma_px * t[j], w[i] * w[j]});
    }
  }
  return nodes;
}

// The 4-node rule exact for polynomials of degree 3 under the Gaussian: (+-sigma sqrt 2, 0),
// (0, +-sigma sqrt 2), weight 1/4 each.
std::vector<BeamNode> FourNodes(double sigma_px) {
  const double a = std::sqrt(2.0) * sigma_px;
  return {{a, 0.0, 0.25}, {-a, 0.0, 0.25}, {0.0, a, 0.25}, {0.0, -a, 0.25}};
}

std::string Number(double v) {
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), v);
  return std::string(buffer, result.ptr);
}

std::string Triple(const std::array<double, 3>& v) {
  std::string text = "[";
  for (int i = 0; i < 3; ++i) {
    text += Number(v[i]);
    text += i < 2 ? ", " : "]";
  }
  return text;
}

void ParseLaser(const YamlMap& section, AnalyticLaser* laser) {
  section.Get("power", &laser->power);
  section.Get("sigma_px", &laser->sigma_px);
  section.CheckAllUsed();
}

void ParseMaterial(const YamlMap& section, AnalyticMaterialOptions* m) {
  section.Get("medium", &m->medium);
  section.Get("eta", &m->eta);
  section.Get("dipole_weight", &m->dipole_weight);
  section.Get("dipole_weight_variation", &m->dipole_weight_variation);
  section.Get("sigma_a_variation", &m->sigma_a_variation);
  section.Get("sigma_s_variation", &m->sigma_s_variation);
  section.Get("wavelength_mm", &m->wavelength_mm);
  section.CheckAllUsed();
}

void ParseAnisotropy(const YamlMap& section, AnalyticAnisotropy* a) {
  section.Get("elongation", &a->elongation);
  section.Get("elongation_variation", &a->elongation_variation);
  section.Get("angle_deg", &a->angle_deg);
  section.Get("angle_variation_deg", &a->angle_variation_deg);
  section.CheckAllUsed();
}

void ParseVeins(const YamlMap& section, AnalyticVeins* v) {
  section.Require("medium", &v->medium);
  section.Get("angle_deg", &v->angle_deg);
  section.Get("period_mm", &v->period_mm);
  section.Get("width_mm", &v->width_mm);
  section.Get("turbulence", &v->turbulence);
  section.Get("strength", &v->strength);
  section.CheckAllUsed();
}

void ParseTexture(const YamlMap& section, AnalyticTexture* t) {
  section.Get("smooth", &t->smooth);
  section.Get("fine", &t->fine);
  section.Get("fine_mm", &t->fine_mm);
  section.CheckAllUsed();
}

void ParseDecoy(const YamlMap& section, AnalyticDecoy* d) {
  section.Get("sigma_px", &d->sigma_px);
  section.Get("brightness", &d->brightness);
  std::vector<double> colour;
  if (section.Get("colour", &colour)) {
    if (colour.size() != 3) section.Fail("colour", "expected 3 numbers (R, G, B)");
    std::copy(colour.begin(), colour.end(), d->colour.begin());
  }
  section.CheckAllUsed();
}

// Margin of the tabulated fields beyond the field in pixels: the farthest off-field spot and
// its beam, halved (the fields are read at midpoints), and some slack.
double FieldMarginPx(const AnalyticSceneOptions& scene) {
  return 0.5 * (scene.sweep.off_field_max_px + 4.0 * scene.laser.sigma_px) + 2.0;
}

}  // namespace

bool AnalyticSceneOptions::Check(std::string* why) const {
  std::string reason;
  auto fail = [&](const std::string& section) {
    if (why) *why = section + ": " + reason;
    return false;
  };
  if (!(std::isfinite(laser.power) && laser.power > 0.0)) {
    reason = "power must be > 0";
    return fail("laser");
  }
  if (!(laser.sigma_px > 0.0 && laser.sigma_px <= 4.0)) {
    reason = "sigma_px must be in (0, 4]";
    return fail("laser");
  }
  if (!material.Check(&reason)) return fail("material");
  if (!(std::isfinite(decoy.sigma_px) && decoy.sigma_px > 0.0 && std::isfinite(decoy.brightness) &&
        decoy.brightness > 0.0 &&
        std::all_of(decoy.colour.begin(), decoy.colour.end(), [](double c) {
          return std::isfinite(c) && c >= 0.0;
        }))) {
    reason = "sigma_px and brightness must be > 0, colour >= 0";
    return fail("decoy");
  }
  if (!camera.Check(&reason)) return fail("camera");
  if (!sweep.Check(&reason)) return fail("sweep");
  return true;
}

std::ostream& operator<<(std::ostream& os, const AnalyticSceneOptions& s) {
  return os << "AnalyticSceneOptions{seed " << s.seed << ", laser " << s.laser.power << " at "
            << s.laser.sigma_px << " px, " << s.material << ", decoy " << s.decoy.sigma_px
            << " px x " << s.decoy.brightness << ", " << s.camera << ", " << s.sweep << "}";
}

bool IsAnalyticScene(const YamlMap& scene) {
  if (!scene.Has("kind")) return false;
  std::string kind;
  scene.Get("kind", &kind);
  return kind == "analytic";
}

AnalyticSceneOptions ParseAnalyticScene(const YamlMap& scene) {
  AnalyticSceneOptions s;
  std::string kind;
  scene.Require("kind", &kind);
  if (kind != "analytic") scene.Fail("kind", "expected 'analytic', got '" + kind + "'");
  scene.Get("seed", &s.seed);
  s.sweep.seed = s.seed;
  YamlMap section;
  if (scene.Get("laser", &section)) ParseLaser(section, &s.laser);
  if (scene.Get("material", &section)) ParseMaterial(section, &s.material);
  if (scene.Get("anisotropy", &section)) ParseAnisotropy(section, &s.material.anisotropy);
  if (scene.Get("veins", &section)) ParseVeins(section, &s.material.veins);
  if (scene.Get("texture", &section)) ParseTexture(section, &s.material.texture);
  if (scene.Get("decoy", &section)) ParseDecoy(section, &s.decoy);
  if (scene.Get("camera", &section)) {
    if (section.Has("reflection_gain")) {
      section.Fail("reflection_gain",
                   "not in an analytic scene: its reflection is physical (Fresnel F(0) of eta)");
    }
    s.camera = ParseCameraOptions(section);
  }
  if (scene.Get("sweep", &section)) {
    const bool own_seed = section.Has("seed");
    s.sweep = ParseSweepOptions(section);
    if (!own_seed) s.sweep.seed = s.seed;
  }
  scene.CheckAllUsed();
  std::string why;
  if (!s.Check(&why)) throw ConfigError(scene.where() + ": " + why);
  return s;
}

AnalyticSceneOptions WithSeed(AnalyticSceneOptions scene, uint64_t seed) {
  scene.seed = seed;
  scene.sweep.seed = seed;
  return scene;
}

AnalyticMaterial BuildAnalyticMaterial(const AnalyticSceneOptions& scene) {
  return AnalyticMaterial(scene.material,
                          scene.sweep.width_px,
                          scene.sweep.height_px,
                          scene.sweep.pixel_pitch_mm,
                          FieldMarginPx(scene),
                          scene.seed);
}

namespace {

// Gauss-Legendre nodes and weights of n = 3, 4 or 10 points on [-1, 1].
void GaussLegendre(int n, std::vector<double>* t, std::vector<double>* w) {
  if (n == 3) {
    *t = {-std::sqrt(0.6), 0.0, std::sqrt(0.6)};
    *w = {5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0};
    return;
  }
  if (n == 4) {
    *t = {-0.8611363115940526, -0.3399810435848563, 0.3399810435848563, 0.8611363115940526};
    *w = {0.3478548451374538, 0.6521451548625461, 0.6521451548625461, 0.3478548451374538};
    return;
  }
  *t = {-0.9739065285171717,
        -0.8650633666889845,
        -0.6794095682990244,
        -0.4333953941292472,
        -0.1488743389816312,
        0.1488743389816312,
        0.4333953941292472,
        0.6794095682990244,
        0.8650633666889845,
        0.9739065285171717};
  *w = {0.0666713443086881,
        0.1494513491505806,
        0.2190863625159820,
        0.2692667193099963,
        0.2955242247147529,
        0.2955242247147529,
        0.2692667193099963,
        0.2190863625159820,
        0.1494513491505806,
        0.0666713443086881};
}

// Angles of the polar beam rule around an exit point.
constexpr int kPolarAngles = 16;

// (G * R)(xo) by a polar rule centred on the exit point xo: xi = xo + r (cos t, sin t), r by
// 10-point Gauss-Legendre over [rho0 - 4 sigma, rho0 + 4 sigma] (rho0 = |xo - spot|, clipped at
// 0), t by 16 equal steps starting towards the spot. The integrand R(r) r is finite at r = 0
// (Burley's 1/r cancels), so this is accurate where the beam overlaps the exit point.
void PolarBeam(const AnalyticMaterial& material,
               double x_px,
               double y_px,
               double sigma,
               double xo,
               double yo,
               const std::vector<double>& t10,
               const std::vector<double>& w10,
               double out[3]) {
  const double rho0 = std::hypot(xo - x_px, yo - y_px);
  const double lo = std::max(0.0, rho0 - 4.0 * sigma), hi = rho0 + 4.0 * sigma;
  const double theta0 = std::atan2(y_px - yo, x_px - xo);
  const double norm = 1.0 / (2.0 * std::numbers::pi * sigma * sigma);
  out[0] = out[1] = out[2] = 0.0;
  for (size_t i = 0; i < t10.size(); ++i) {
    const double r = 0.5 * (lo + hi) + 0.5 * (hi - lo) * t10[i];
    const double wr = 0.5 * (hi - lo) * w10[i] * r * (2.0 * std::numbers::pi / kPolarAngles);
    for (int k = 0; k < kPolarAngles; ++k) {
      const double theta = theta0 + 2.0 * std::numbers::pi * k / kPolarAngles;
      const double xi = xo + r * std::cos(theta), yi = yo + r * std::sin(theta);
      const double g = norm * std::exp(-((xi - x_px) * (xi - x_px) + (yi - y_px) * (yi - y_px)) /
                                       (2.0 * sigma * sigma));
      if (g < 1e-5 * norm) continue;  // beyond 4.8 sigma: below the rule's own error
      double profile[3];
      material.PairProfile(xi, yi, xo, yo, 1e-9, profile);
      for (int ch = 0; ch < 3; ++ch) out[ch] += wr * g * profile[ch];
    }
  }
}

}  // namespace

Frame RenderAnalyticSpot(const AnalyticMaterial& material,
                         const AnalyticSceneOptions& scene,
                         double x_px,
                         double y_px) {
  const int width = scene.sweep.width_px, height = scene.sweep.height_px;
  const double sigma = scene.laser.sigma_px;
  const double pitch = scene.sweep.pixel_pitch_mm;
  const std::vector<BeamNode> beam16 = GaussHermite(4, sigma), beam4 = FourNodes(sigma);
  std::vector<double> t3, w3, t4, w4, t10, w10;
  GaussLegendre(3, &t3, &w3);
  GaussLegendre(4, &t4, &w4);
  GaussLegendre(10, &t10, &w10);
  const double scale =
      (1.0 - NormalFresnel(scene.material.eta)) * scene.laser.power / std::numbers::pi;
  // Zones by the distance of the pixel centre from the spot (px): the polar rule on 4 x 4 or
  // 3 x 3 Gauss-Legendre sub-pixels where the beam overlaps the pixel, then Gauss-Hermite 4 x 4
  // on 3 x 3 sub-pixels, then the 4-node rule on 2 x 2 and on 1.
  const double near = 1.0 + 3.0 * sigma, ring = 3.5 + 2.0 * sigma, mid = 10.0 + 2.0 * sigma;
  Frame frame = Frame::Zeros(width, height, {"R", "G", "B"});
  for (int r = 0; r < height; ++r) {
    for (int c = 0; c < width; ++c) {
      const double d = std::hypot(c + 0.5 - x_px, r + 0.5 - y_px);
      double acc[3] = {0.0, 0.0, 0.0};
      if (d < near) {
        // 4 x 4 in the lit pixel and its 4-neighbours, 3 x 3 beyond.
        const std::vector<double>& t = d < 1.2 ? t4 : t3;
        const std::vector<double>& w = d < 1.2 ? w4 : w3;
        for (size_t sy = 0; sy < t.size(); ++sy) {
          for (size_t sx = 0; sx < t.size(); ++sx) {
            const double xo = c + 0.5 + 0.5 * t[sx], yo = r + 0.5 + 0.5 * t[sy];
            double sub[3];
            PolarBeam(material, x_px, y_px, sigma, xo, yo, t10, w10, sub);
            const std::array<double, 3> rho = material.TextureAt(xo, yo);
            const double wt = 0.25 * w[sx] * w[sy];
            for (int ch = 0; ch < 3; ++ch) acc[ch] += wt * rho[ch] * sub[ch];
          }
        }
      } else {
        const int n = d < ring ? 3 : (d < mid ? 2 : 1);
        const std::vector<BeamNode>& beam = d < ring ? beam16 : beam4;
        const double h = 1.0 / n;
        const double min_r_mm = 0.28 * h * pitch;
        for (int sy = 0; sy < n; ++sy) {
          for (int sx = 0; sx < n; ++sx) {
            const double xo = c + (sx + 0.5) * h, yo = r + (sy + 0.5) * h;
            double sub[3] = {0.0, 0.0, 0.0};
            for (const BeamNode& b : beam) {
              double out[3];
              material.PairProfile(x_px + b.dx, y_px + b.dy, xo, yo, min_r_mm, out);
              for (int ch = 0; ch < 3; ++ch) sub[ch] += b.w * out[ch];
            }
            const std::array<double, 3> rho = material.TextureAt(xo, yo);
            for (int ch = 0; ch < 3; ++ch) acc[ch] += rho[ch] * sub[ch] / (n * n);
          }
        }
      }
      for (int ch = 0; ch < 3; ++ch) frame.at(c, r, ch) = static_cast<float>(scale * acc[ch]);
    }
  }
  return frame;
}

SweepWriterOptions AnalyticWriterOptions(const AnalyticSceneOptions& scene) {
  SweepWriterOptions w;
  w.seed = scene.seed;
  w.reflection_sigma_px = scene.laser.sigma_px;
  w.reflection_energy = SpotReflectionEnergy(
      NormalFresnel(scene.material.eta), scene.laser.power, scene.sweep.pixel_pitch_mm);
  w.decoy_sigma_px = scene.decoy.sigma_px;
  w.decoy_energy = scene.decoy.brightness * w.reflection_energy;
  w.decoy_colour.assign(scene.decoy.colour.begin(), scene.decoy.colour.end());
  return w;
}

std::array<double, 3> ReflectionGlowRatio(const AnalyticMaterial& material,
                                          const AnalyticSceneOptions& scene,
                                          double x_px,
                                          double y_px) {
  const Frame glow = RenderAnalyticSpot(material, scene, x_px, y_px);
  const SweepWriterOptions w = AnalyticWriterOptions(scene);
  const int c = static_cast<int>(std::floor(x_px)), r = static_cast<int>(std::floor(y_px));
  const double reflection = SpotReflectionAt(
      SpotReflection{x_px, y_px, w.reflection_sigma_px, w.reflection_energy}, c, r);
  std::array<double, 3> ratio{};
  for (int ch = 0; ch < 3; ++ch) {
    double sum = 0.0;
    int count = 0;
    for (int dr = -1; dr <= 1; ++dr) {
      for (int dc = -1; dc <= 1; ++dc) {
        const int cc = c + dc, rr = r + dr;
        if ((dc == 0 && dr == 0) || cc < 0 || rr < 0 || cc >= glow.width || rr >= glow.height) {
          continue;
        }
        sum += glow.at(cc, rr, ch);
        ++count;
      }
    }
    ratio[ch] = count > 0 && sum > 0.0 ? reflection / (sum / count) : 0.0;
  }
  return ratio;
}

Frame AnalyticFieldMaps(const AnalyticMaterial& material, const AnalyticSceneOptions& scene) {
  Frame maps = Frame::Zeros(scene.sweep.width_px,
                            scene.sweep.height_px,
                            {"sigma_a.R",
                             "sigma_a.G",
                             "sigma_a.B",
                             "sigma_s_prime.R",
                             "sigma_s_prime.G",
                             "sigma_s_prime.B",
                             "dipole_weight",
                             "angle_deg",
                             "elongation",
                             "rho.R",
                             "rho.G",
                             "rho.B"});
  for (int r = 0; r < maps.height; ++r) {
    for (int c = 0; c < maps.width; ++c) {
      const AnalyticLocal l = material.LocalAt(c + 0.5, r + 0.5);
      const std::array<double, 3> rho = material.TextureAt(c + 0.5, r + 0.5);
      float* v = &maps.pixels[maps.index(c, r)];
      for (int ch = 0; ch < 3; ++ch) {
        v[ch] = static_cast<float>(l.sigma_a_per_mm[ch]);
        v[3 + ch] = static_cast<float>(l.sigma_s_prime_per_mm[ch]);
        v[9 + ch] = static_cast<float>(rho[ch]);
      }
      v[6] = static_cast<float>(l.dipole_weight);
      v[7] = static_cast<float>(l.angle_rad * 180.0 / std::numbers::pi);
      v[8] = static_cast<float>(l.elongation);
    }
  }
  return maps;
}

std::ostream& operator<<(std::ostream& os, const AnalyticSweepSummary& s) {
  return os << "AnalyticSweepSummary{" << s.sweep << ", reflection/glow median "
            << Triple(s.glow_ratio_median) << " in " << Triple(s.glow_ratio_min) << ".."
            << Triple(s.glow_ratio_max) << "}";
}

AnalyticSweepSummary SynthesizeAnalyticSweep(const AnalyticSceneOptions& scene,
                                             const std::string& scene_text,
                                             const std::string& out_dir,
                                             SweepWriterOptions writer,
                                             const SweepProgressFn& progress) {
  const SweepPlan plan = PlanSweep(scene.sweep);
  const AnalyticMaterial material = BuildAnalyticMaterial(scene);
  const SweepWriterOptions w = AnalyticWriterOptions(scene);
  writer.seed = w.seed;
  writer.reflection_sigma_px = w.reflection_sigma_px;
  writer.reflection_energy = w.reflection_energy;
  writer.decoy_sigma_px = w.decoy_sigma_px;
  writer.decoy_energy = w.decoy_energy;
  writer.decoy_colour = w.decoy_colour;
  writer.render_truth = nullptr;

  // The reflection / glow ratio at the held-out spots (cheap: a few frames).
  AnalyticSweepSummary summary;
  std::vector<std::array<double, 3>> ratios;
  for (const HeldoutSpot& h : plan.heldout) {
    ratios.push_back(ReflectionGlowRatio(material, scene, h.x_px, h.y_px));
  }
  if (ratios.empty()) {
    ratios.push_back(ReflectionGlowRatio(
        material, scene, 0.5 * scene.sweep.width_px, 0.5 * scene.sweep.height_px));
  }
  for (int ch = 0; ch < 3; ++ch) {
    std::vector<double> v;
    for (const auto& r : ratios) v.push_back(r[ch]);
    std::sort(v.begin(), v.end());
    summary.glow_ratio_min[ch] = v.front();
    summary.glow_ratio_max[ch] = v.back();
    summary.glow_ratio_median[ch] =
        v.size() % 2 == 1 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
  }

  std::map<FrameKind, int> kinds;
  for (const SweepFrame& f : plan.frames) ++kinds[f.kind];
  const MeasuredMedium& base = *FindMeasuredMedium(scene.material.medium);
  std::array<double, 3> diffusion_mm{};
  for (int ch = 0; ch < 3; ++ch) {
    const double sa = base.sigma_a_per_mm[ch], ss = base.sigma_s_prime_per_mm[ch];
    const double st = sa + ss;
    diffusion_mm[ch] = std::sqrt((2.0 * sa + ss) / (3.0 * st * st) / sa);
  }
  std::string truth = "format: lucent-analytic-truth/1\n";
  truth += "# Written by lucent synth for a `kind: analytic` scene (docs/analytic.md).\n";
  truth += "fresnel_normal: " + Number(NormalFresnel(scene.material.eta)) + "\n";
  truth += "reflection_energy: " + Number(w.reflection_energy) + "\n";
  truth += "beam_sigma_px: " + Number(scene.laser.sigma_px) + "\n";
  truth += "base_diffusion_length_mm: " + Triple(diffusion_mm) + "\n";
  truth += "# first-surface reflection in the lit pixel / mean subsurface light of its 8\n";
  truth += "# neighbours, per channel R, G, B, over the held-out spots\n";
  truth += "reflection_glow_ratio:\n";
  truth += "  spots: " + std::to_string(ratios.size()) + "\n";
  truth += "  median: " + Triple(summary.glow_ratio_median) + "\n";
  truth += "  min: " + Triple(summary.glow_ratio_min) + "\n";
  truth += "  max: " + Triple(summary.glow_ratio_max) + "\n";
  truth += "frames:\n";
  for (FrameKind k : {FrameKind::kSpot,
                      FrameKind::kBlank,
                      FrameKind::kDecoy,
                      FrameKind::kDoubleSpot,
                      FrameKind::kOffField}) {
    truth += std::string("  ") + FrameKindName(k) + ": " + std::to_string(kinds[k]) + "\n";
  }
  writer.add_truth = [&](const std::string& truth_dir) {
    const std::filesystem::path dir(truth_dir);
    WriteExrFrame((dir / "fields.exr").string(), AnalyticFieldMaps(material, scene));
    for (const auto& [name, text] :
         {std::pair<std::string, const std::string*>{"scene.yaml", &scene_text},
          {"analytic.yaml", &truth}}) {
      std::ofstream file(dir / name, std::ios::trunc);
      file << *text;
      file.close();
      if (!file) throw DataError((dir / name).string() + ": cannot write");
    }
  };

  const SweepManifest manifest = SweepManifestFor(plan, scene.camera, {"R", "G", "B"});
  const AnalyticSceneOptions* s = &scene;
  const AnalyticMaterial* m = &material;
  const RenderSpotFn render = [s, m](double x_px, double y_px, uint64_t) {
    return RenderAnalyticSpot(*m, *s, x_px, y_px);
  };
  summary.sweep = WriteSweep(out_dir, plan, scene.camera, manifest, render, writer, progress);
  return summary;
}

}  // namespace lucent
