#include "synth/analytic_material.h"

#include "model/burley.h"
#include "synth/split_mix.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace lucent {
namespace {

// Grid spacing of the tabulated fields in pixels.
constexpr double kGridPx = 0.25;
// Sinusoids per smooth field.
constexpr int kWaves = 4;

// The independent fields of one seed.
enum Field : uint64_t {
  kSigmaA = 1,
  kSigmaS,
  kWeight,
  kAngle,
  kElongation,
  kVein,
  kTextureR,
  kTextureG,
  kTextureB,
  kFine
};

// A uniform number in [0, 1) of (seed, field, counter).
double Uniform(uint64_t seed, Field field, uint64_t counter) {
  // 0x616e616c: "anal(ytic)".
  return SplitMixUniform(seed, 0x616e616cULL, field, counter);
}

// n(x) of the header: the mean of kWaves sinusoids, |n| <= 1; positions in mm.
class SmoothNoise {
 public:
  SmoothNoise(uint64_t seed, Field field, double wavelength_mm) {
    for (int k = 0; k < kWaves; ++k) {
      const double angle = 2.0 * std::numbers::pi * Uniform(seed, field, 3 * k);
      const double lambda = wavelength_mm * (0.7 + 0.7 * Uniform(seed, field, 3 * k + 1));
      kx_[k] = 2.0 * std::numbers::pi * std::cos(angle) / lambda;
      ky_[k] = 2.0 * std::numbers::pi * std::sin(angle) / lambda;
      phase_[k] = 2.0 * std::numbers::pi * Uniform(seed, field, 3 * k + 2);
    }
  }
  double operator()(double x_mm, double y_mm) const {
    double sum = 0.0;
    for (int k = 0; k < kWaves; ++k) sum += std::sin(kx_[k] * x_mm + ky_[k] * y_mm + phase_[k]);
    return sum / kWaves;
  }

 private:
  double kx_[kWaves], ky_[kWaves], phase_[kWaves];
};

// Value noise in [-1, 1] on a lattice of spacing_mm, smoothstep-interpolated.
class FineNoise {
 public:
  FineNoise(uint64_t seed, double spacing_mm) : seed_(seed), spacing_mm_(spacing_mm) {}
  double operator()(double x_mm, double y_mm) const {
    const double gx = x_mm / spacing_mm_, gy = y_mm / spacing_mm_;
    const double fx = std::floor(gx), fy = std::floor(gy);
    const double tx = Smooth(gx - fx), ty = Smooth(gy - fy);
    const int64_t ix = static_cast<int64_t>(fx), iy = static_cast<int64_t>(fy);
    const double v00 = At(ix, iy), v10 = At(ix + 1, iy), v01 = At(ix, iy + 1),
                 v11 = At(ix + 1, iy + 1);
    return (1 - ty) * ((1 - tx) * v00 + tx * v10) + ty * ((1 - tx) * v01 + tx * v11);
  }

 private:
  static double Smooth(double t) { return t * t * (3.0 - 2.0 * t); }
  double At(int64_t ix, int64_t iy) const {
    const uint64_t counter = (static_cast<uint64_t>(ix) * 0x9e3779b1ULL) ^
                             (static_cast<uint64_t>(iy) + 0x7f4a7c15ULL) * 0x85ebca77ULL;
    return 2.0 * Uniform(seed_, kFine, counter) - 1.0;
  }
  uint64_t seed_;
  double spacing_mm_;
};

const MeasuredMedium& MediumNamed(const std::string& name) {
  const MeasuredMedium* m = FindMeasuredMedium(name);
  return *m;  // Check() made sure it exists
}

std::string MediumNames() {
  std::string names;
  for (const MeasuredMedium& m : MeasuredMedia()) {
    names += (names.empty() ? "" : ", ") + std::string(m.name);
  }
  return names;
}

// Why the medium `what` named `name` cannot be an analytic scene's, or "" when it can: it must be
// a measured one, and absorb in every channel, since the profiles' constants need a finite
// diffusion length 1 / sigma_tr (spectralon has none).
std::string MediumProblem(const std::string& what, const std::string& name) {
  const MeasuredMedium* m = FindMeasuredMedium(name);
  if (m == nullptr) return what + " '" + name + "' is not one of " + MediumNames();
  for (double a : m->sigma_a_per_mm)
    if (!(a > 0.0))
      return what + " '" + name +
             "' does not absorb (sigma_a = 0): it has no diffusion length, which the "
             "closed-form profiles need";
  return "";
}

// The r-independent constants of one channel's mixture (ChannelConstants): the better dipole's
// sigma_tr, z_r, z_v, 1/D and alpha'/(4 pi), Burley's albedo and 1/d.
constexpr int kChannelConstants = 7;

// The constants of a channel of sigma_a = sa, sigma_s' = ss into k[0..6].
template <typename T>
void ChannelConstants(double sa, double ss, double eta, T* k) {
  const double c1 = FresnelMoment1(eta), c2 = FresnelMoment2(eta);
  const double st = sa + ss;
  const double a_b = (1.0 + 3.0 * c2) / (1.0 - 2.0 * c1);      // (B3)
  const double diffusion = (2.0 * sa + ss) / (3.0 * st * st);  // (B1)
  const double sigma_tr = std::sqrt(sa / diffusion);           // (B2)
  const double z_r = 1.0 / st;
  const double z_v = z_r + 4.0 * a_b * diffusion;                    // (B4)
  const double albedo = BetterDipoleTotalReflectance(ss / st, eta);  // (B8)
  k[0] = static_cast<T>(sigma_tr);
  k[1] = static_cast<T>(z_r);
  k[2] = static_cast<T>(z_v);
  k[3] = static_cast<T>(1.0 / diffusion);
  k[4] = static_cast<T>(ss / st / (4.0 * std::numbers::pi));
  k[5] = static_cast<T>(albedo);
  k[6] = static_cast<T>(1.0 / BurleyShapeMm(albedo, 1.0 / sigma_tr));  // l = 1 / sigma_tr
}

// R_c(r) of the header from a channel's constants; c_phi and c_e weigh fluence and flux (B7).
template <typename T>
double ChannelProfile(const T* k, double c_phi, double c_e, double w, double r) {
  const double sigma_tr = k[0], z_r = k[1], z_v = k[2], inv_d = k[6];
  const double d_r = std::sqrt(r * r + z_r * z_r), d_v = std::sqrt(r * r + z_v * z_v);
  const double e_r = std::exp(-sigma_tr * d_r), e_v = std::exp(-sigma_tr * d_v);
  const double fluence = k[3] * (e_r / d_r - e_v / d_v);  // (B5)
  const double flux = z_r * (1.0 + sigma_tr * d_r) * e_r / (d_r * d_r * d_r) +
                      z_v * (1.0 + sigma_tr * d_v) * e_v / (d_v * d_v * d_v);  // (B6)
  const double dipole = k[4] * (c_phi * fluence + c_e * flux);                 // (B7)
  const double burley = k[5] * inv_d * (std::exp(-r * inv_d) + std::exp(-r * inv_d / 3.0)) /
                        (8.0 * std::numbers::pi * r);  // (C1)
  return w * dipole + (1.0 - w) * burley;
}

}  // namespace

bool AnalyticMaterialOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  auto finite = [](double v) { return std::isfinite(v); };
  if (const std::string problem = MediumProblem("medium", medium); !problem.empty())
    return fail(problem);
  if (!(eta >= 1.0 && eta <= 2.5)) return fail("eta must be in [1, 2.5]");
  if (!(finite(dipole_weight) && finite(dipole_weight_variation) && dipole_weight_variation >= 0 &&
        dipole_weight - dipole_weight_variation >= 0.0 &&
        dipole_weight + dipole_weight_variation <= 1.0)) {
    return fail("dipole_weight +- dipole_weight_variation must stay in [0, 1]");
  }
  if (!(sigma_a_variation >= 0.0 && sigma_a_variation <= 3.0)) {
    return fail("sigma_a_variation must be in [0, 3]");
  }
  if (!(sigma_s_variation >= 0.0 && sigma_s_variation <= 3.0)) {
    return fail("sigma_s_variation must be in [0, 3]");
  }
  if (!(finite(wavelength_mm) && wavelength_mm > 0.0)) return fail("wavelength_mm must be > 0");
  const AnalyticAnisotropy& a = anisotropy;
  if (!(finite(a.elongation) && a.elongation <= 100.0 && a.elongation_variation >= 0.0 &&
        a.elongation_variation <= 3.0 &&
        a.elongation * std::exp(-a.elongation_variation) >= 1.0 - 1e-12)) {
    return fail("anisotropy: elongation * exp(-elongation_variation) must be >= 1 (at most 100)");
  }
  if (!(finite(a.angle_deg) && finite(a.angle_variation_deg) && a.angle_variation_deg >= 0.0)) {
    return fail("anisotropy: angle_deg must be finite and angle_variation_deg >= 0");
  }
  const AnalyticVeins& v = veins;
  if (!v.medium.empty())
    if (const std::string problem = MediumProblem("veins: medium", v.medium); !problem.empty())
      return fail(problem);
  if (!(finite(v.angle_deg) && finite(v.period_mm) && v.period_mm > 0.0 && finite(v.width_mm) &&
        v.width_mm > 0.0 && finite(v.turbulence) && v.turbulence >= 0.0 && v.strength >= 0.0 &&
        v.strength <= 1.0)) {
    return fail("veins: period_mm and width_mm must be > 0, turbulence >= 0, strength in [0, 1]");
  }
  const AnalyticTexture& t = texture;
  if (!(t.smooth >= 0.0 && t.smooth <= 3.0 && t.fine >= 0.0 && t.fine <= 3.0 && finite(t.fine_mm) &&
        t.fine_mm > 0.0)) {
    return fail("texture: smooth and fine must be in [0, 3], fine_mm > 0");
  }
  return true;
}

std::ostream& operator<<(std::ostream& os, const AnalyticMaterialOptions& o) {
  os << "AnalyticMaterialOptions{" << o.medium << ", eta " << o.eta << ", w " << o.dipole_weight
     << " +- " << o.dipole_weight_variation << ", sigma_a var " << o.sigma_a_variation
     << ", sigma_s var " << o.sigma_s_variation << ", lambda " << o.wavelength_mm
     << " mm, elongation " << o.anisotropy.elongation << " (var "
     << o.anisotropy.elongation_variation << ") at " << o.anisotropy.angle_deg << " +- "
     << o.anisotropy.angle_variation_deg << " deg";
  if (!o.veins.medium.empty()) {
    os << ", veins of " << o.veins.medium << " at " << o.veins.angle_deg << " deg every "
       << o.veins.period_mm << " mm, width " << o.veins.width_mm << " mm, turbulence "
       << o.veins.turbulence << ", strength " << o.veins.strength;
  }
  return os << ", texture " << o.texture.smooth << " + " << o.texture.fine << " at "
            << o.texture.fine_mm << " mm}";
}

std::ostream& operator<<(std::ostream& os, const AnalyticLocal& l) {
  return os << "AnalyticLocal{sigma_a " << l.sigma_a_per_mm[0] << "," << l.sigma_a_per_mm[1] << ","
            << l.sigma_a_per_mm[2] << ", sigma_s' " << l.sigma_s_prime_per_mm[0] << ","
            << l.sigma_s_prime_per_mm[1] << "," << l.sigma_s_prime_per_mm[2] << ", w "
            << l.dipole_weight << ", phi " << l.angle_rad << " rad, a " << l.elongation << "}";
}

double NormalFresnel(double eta) {
  const double f = (eta - 1.0) / (eta + 1.0);
  return f * f;
}

namespace {

// r_eff of the elongation metric, floored at min_r_mm.
double EffectiveRadius(double angle_rad, double a, double dx_mm, double dy_mm, double min_r_mm) {
  const double c = std::cos(angle_rad), s = std::sin(angle_rad);
  const double along = dx_mm * c + dy_mm * s, across = -dx_mm * s + dy_mm * c;
  return std::max(min_r_mm, std::sqrt(along * along / a + across * across * a));
}

}  // namespace

void AnalyticProfile(const AnalyticLocal& p,
                     double eta,
                     double dx_mm,
                     double dy_mm,
                     double min_r_mm,
                     double out[3]) {
  const double r = EffectiveRadius(p.angle_rad, p.elongation, dx_mm, dy_mm, min_r_mm);
  const double c_phi = 0.25 * (1.0 - 2.0 * FresnelMoment1(eta));
  const double c_e = 0.5 * (1.0 - 3.0 * FresnelMoment2(eta));
  for (int ch = 0; ch < 3; ++ch) {
    double k[kChannelConstants];
    ChannelConstants(p.sigma_a_per_mm[ch], p.sigma_s_prime_per_mm[ch], eta, k);
    out[ch] = ChannelProfile(k, c_phi, c_e, p.dipole_weight, r);
  }
}

AnalyticMaterial::AnalyticMaterial(const AnalyticMaterialOptions& options,
                                   int width_px,
                                   int height_px,
                                   double pixel_pitch_mm,
                                   double margin_px,
                                   uint64_t seed)
    : options_(options), pitch_mm_(pixel_pitch_mm), margin_px_(margin_px) {
  c_phi_ = 0.25 * (1.0 - 2.0 * FresnelMoment1(options.eta));
  c_e_ = 0.5 * (1.0 - 3.0 * FresnelMoment2(options.eta));
  nx_ = static_cast<int>(std::ceil((width_px + 2.0 * margin_px) / kGridPx)) + 1;
  ny_ = static_cast<int>(std::ceil((height_px + 2.0 * margin_px) / kGridPx)) + 1;
  nodes_.resize(static_cast<size_t>(nx_) * ny_ * kValues);
  const double lambda = options.wavelength_mm;
  const SmoothNoise n_a(seed, kSigmaA, lambda), n_s(seed, kSigmaS, lambda),
      n_w(seed, kWeight, lambda), n_phi(seed, kAngle, lambda), n_e(seed, kElongation, lambda),
      n_v(seed, kVein, options.veins.period_mm * 2.0);
  const SmoothNoise n_t[3] = {
      {seed, kTextureR, lambda}, {seed, kTextureG, lambda}, {seed, kTextureB, lambda}};
  const FineNoise fine(seed, options.texture.fine_mm);
  const MeasuredMedium& base = MediumNamed(options.medium);
  const MeasuredMedium* vein =
      options.veins.medium.empty() ? nullptr : &MediumNamed(options.veins.medium);
  const double vein_angle = options.veins.angle_deg * std::numbers::pi / 180.0;
  const double deg = std::numbers::pi / 180.0;
  for (int j = 0; j < ny_; ++j) {
    for (int i = 0; i < nx_; ++i) {
      const double x_mm = (i * kGridPx - margin_px) * pitch_mm_;
      const double y_mm = (j * kGridPx - margin_px) * pitch_mm_;
      float* v = &nodes_[(static_cast<size_t>(j) * nx_ + i) * kValues];
      double mix = 0.0;
      if (vein != nullptr) {
        const double f =
            (-x_mm * std::sin(vein_angle) + y_mm * std::cos(vein_angle)) / options.veins.period_mm +
            options.veins.turbulence * n_v(x_mm, y_mm);
        const double t = options.veins.period_mm * std::abs(f - std::round(f));
        mix = options.veins.strength *
              std::exp(-0.5 * t * t / (options.veins.width_mm * options.veins.width_mm));
      }
      const double ea = std::exp(options.sigma_a_variation * n_a(x_mm, y_mm));
      const double es = std::exp(options.sigma_s_variation * n_s(x_mm, y_mm));
      for (int ch = 0; ch < 3; ++ch) {
        double sa = base.sigma_a_per_mm[ch], ss = base.sigma_s_prime_per_mm[ch];
        if (vein != nullptr) {
          sa = std::exp((1.0 - mix) * std::log(sa) + mix * std::log(vein->sigma_a_per_mm[ch]));
          ss =
              std::exp((1.0 - mix) * std::log(ss) + mix * std::log(vein->sigma_s_prime_per_mm[ch]));
        }
        v[ch] = static_cast<float>(sa * ea);
        v[3 + ch] = static_cast<float>(ss * es);
        ChannelConstants(sa * ea, ss * es, options.eta, v + 12 + kChannelConstants * ch);
        v[9 + ch] = static_cast<float>(std::exp(options.texture.smooth * n_t[ch](x_mm, y_mm) +
                                                options.texture.fine * fine(x_mm, y_mm)));
      }
      v[6] = static_cast<float>(options.dipole_weight +
                                options.dipole_weight_variation * n_w(x_mm, y_mm));
      v[7] = static_cast<float>((options.anisotropy.angle_deg +
                                 options.anisotropy.angle_variation_deg * n_phi(x_mm, y_mm)) *
                                deg);
      v[8] = static_cast<float>(
          std::max(1.0,
                   options.anisotropy.elongation *
                       std::exp(options.anisotropy.elongation_variation * n_e(x_mm, y_mm))));
    }
  }
}

void AnalyticMaterial::Interpolate(
    double x_px, double y_px, int first, int count, float* out) const {
  const double gx = std::clamp((x_px + margin_px_) / kGridPx, 0.0, nx_ - 1.0);
  const double gy = std::clamp((y_px + margin_px_) / kGridPx, 0.0, ny_ - 1.0);
  const int i = std::min(static_cast<int>(gx), nx_ - 2),
            j = std::min(static_cast<int>(gy), ny_ - 2);
  const float tx = static_cast<float>(gx - i), ty = static_cast<float>(gy - j);
  const float* a = &nodes_[(static_cast<size_t>(j) * nx_ + i) * kValues + first];
  const float* b = a + kValues;
  const float* c = a + static_cast<size_t>(nx_) * kValues;
  const float* d = c + kValues;
  for (int k = 0; k < count; ++k) {
    out[k] = (1 - ty) * ((1 - tx) * a[k] + tx * b[k]) + ty * ((1 - tx) * c[k] + tx * d[k]);
  }
}

AnalyticLocal AnalyticMaterial::LocalAt(double x_px, double y_px) const {
  float v[kValues];
  Interpolate(x_px, y_px, 0, 9, v);
  AnalyticLocal l;
  for (int ch = 0; ch < 3; ++ch) {
    l.sigma_a_per_mm[ch] = v[ch];
    l.sigma_s_prime_per_mm[ch] = v[3 + ch];
  }
  l.dipole_weight = v[6];
  l.angle_rad = v[7];
  l.elongation = v[8];
  return l;
}

std::array<double, 3> AnalyticMaterial::TextureAt(double x_px, double y_px) const {
  float v[3];
  Interpolate(x_px, y_px, 9, 3, v);
  return {v[0], v[1], v[2]};
}

void AnalyticMaterial::PairProfile(
    double xi_px, double yi_px, double xo_px, double yo_px, double min_r_mm, double out[3]) const {
  // Node values 6.. of the midpoint: w, phi, a, (rho), then the channels' constants.
  float v[kValues - 6];
  Interpolate(0.5 * (xi_px + xo_px), 0.5 * (yi_px + yo_px), 6, kValues - 6, v);
  const double r = EffectiveRadius(
      v[1], v[2], (xo_px - xi_px) * pitch_mm_, (yo_px - yi_px) * pitch_mm_, min_r_mm);
  for (int ch = 0; ch < 3; ++ch) {
    out[ch] = ChannelProfile(v + 6 + kChannelConstants * ch, c_phi_, c_e_, v[0], r);
  }
}

}  // namespace lucent
