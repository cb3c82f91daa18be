#include "model/dipole.h"

#include <cmath>
#include <numbers>
#include <sstream>

namespace lucent {
namespace {

// Jensen et al. 2001, Table 2 (the media pbrt ships by name): reduced scattering sigma_s' and
// absorption sigma_a in 1/mm for R, G, B, measured at eta = 1.3. The table gives sigma_s'
// = sigma_s (1 - g), not sigma_s and g: a Medium of it scatters isotropically with sigma_s =
// sigma_s' (the similarity relation), which diffusion, and Rd at a few mean free paths, cannot
// tell from the measured phase function.
constexpr std::array<MeasuredMedium, 12> kMeasuredMedia{{
    {"apple", {2.29, 2.39, 1.97}, {0.0030, 0.0034, 0.046}},
    {"chicken1", {0.15, 0.21, 0.38}, {0.015, 0.077, 0.19}},
    {"chicken2", {0.19, 0.25, 0.32}, {0.018, 0.088, 0.20}},
    {"cream", {7.38, 5.47, 3.15}, {0.0002, 0.0028, 0.0163}},
    {"ketchup", {0.18, 0.07, 0.03}, {0.061, 0.97, 1.45}},
    {"marble", {2.19, 2.62, 3.00}, {0.0021, 0.0041, 0.0071}},
    {"potato", {0.68, 0.70, 0.55}, {0.0024, 0.0090, 0.12}},
    {"skim milk", {0.70, 1.22, 1.90}, {0.0014, 0.0025, 0.0142}},
    {"skin1", {0.74, 0.88, 1.01}, {0.032, 0.17, 0.48}},
    {"skin2", {1.09, 1.59, 1.79}, {0.013, 0.070, 0.145}},
    {"spectralon", {11.6, 20.4, 14.9}, {0.0, 0.0, 0.0}},
    {"whole milk", {2.55, 3.21, 3.77}, {0.0011, 0.0024, 0.014}},
}};

bool Fail(std::string* why, const std::string& message) {
  if (why) *why = message;
  return false;
}

}  // namespace

bool Medium::Check(std::string* why) const {
  std::ostringstream os;
  if (!std::isfinite(sigma_s_per_mm) || sigma_s_per_mm < 0.0) {
    os << "sigma_s_per_mm must be finite and >= 0, got " << sigma_s_per_mm;
    return Fail(why, os.str());
  }
  if (!std::isfinite(sigma_a_per_mm) || sigma_a_per_mm < 0.0) {
    os << "sigma_a_per_mm must be finite and >= 0, got " << sigma_a_per_mm;
    return Fail(why, os.str());
  }
  if (!(g > -1.0 && g < 1.0)) {
    os << "g must lie in (-1, 1), got " << g;
    return Fail(why, os.str());
  }
  if (!(sigma_a_per_mm + sigma_s_prime_per_mm() > 0.0)) {
    return Fail(why,
                "sigma_a + sigma_s (1 - g) must be > 0: the source depth 1/sigma_t' is "
                "undefined");
  }
  // The F_dr fit and the Fresnel-moment polynomials are fitted for eta >= 1 and drift from the
  // exact moments beyond about 2.5.
  if (!(eta >= 1.0 && eta <= 2.5)) {
    os << "eta must lie in [1, 2.5], got " << eta;
    return Fail(why, os.str());
  }
  return true;
}

std::ostream& operator<<(std::ostream& os, const Medium& medium) {
  return os << "Medium{sigma_s=" << medium.sigma_s_per_mm
            << "/mm, sigma_a=" << medium.sigma_a_per_mm << "/mm, g=" << medium.g
            << ", eta=" << medium.eta << "}";
}

Medium MeasuredMedium::Channel(int channel, double eta) const {
  return Medium{sigma_s_prime_per_mm[channel], sigma_a_per_mm[channel], 0.0, eta};
}

std::span<const MeasuredMedium> MeasuredMedia() { return kMeasuredMedia; }

const MeasuredMedium* FindMeasuredMedium(std::string_view name) {
  for (const MeasuredMedium& m : kMeasuredMedia)
    if (m.name == name) return &m;
  return nullptr;
}

double JensenFdr(double eta) { return -1.440 / (eta * eta) + 0.710 / eta + 0.668 + 0.0636 * eta; }

double JensenBoundaryA(double eta) {
  const double f_dr = JensenFdr(eta);
  return (1.0 + f_dr) / (1.0 - f_dr);
}

// Polynomial fits in eta of d'Eon & Irving 2011, the coefficients pbrt-v4 uses; the eta < 1
// branch covers light entering a denser outside medium.
double FresnelMoment1(double eta) {
  const double e2 = eta * eta, e3 = e2 * eta, e4 = e3 * eta, e5 = e4 * eta;
  if (eta < 1.0)
    return 0.45966 - 1.73965 * eta + 3.37668 * e2 - 3.904945 * e3 + 2.49277 * e4 - 0.68441 * e5;
  return -4.61686 + 11.1136 * eta - 10.4646 * e2 + 5.11455 * e3 - 1.27198 * e4 + 0.12746 * e5;
}

double FresnelMoment2(double eta) {
  const double e2 = eta * eta, e3 = e2 * eta, e4 = e3 * eta, e5 = e4 * eta;
  if (eta < 1.0)
    return 0.27614 - 0.87350 * eta + 1.12077 * e2 - 0.65095 * e3 + 0.07883 * e4 + 0.04860 * e5;
  const double inv = 1.0 / eta, inv2 = inv * inv, inv3 = inv2 * inv;
  return -547.033 + 45.3087 * inv3 - 218.725 * inv2 + 458.843 * inv + 404.557 * eta - 189.519 * e2 +
         54.9327 * e3 - 9.00603 * e4 + 0.63942 * e5;
}

double BetterDipoleBoundaryA(double eta) {
  return (1.0 + 3.0 * FresnelMoment2(eta)) / (1.0 - 2.0 * FresnelMoment1(eta));
}

double JensenDipoleRd(const Medium& medium, double r_mm) {
  return JensenDipoleRd(medium.sigma_s_prime_per_mm(), medium.sigma_a_per_mm, medium.eta, r_mm);
}

double BetterDipoleRd(const Medium& medium, double r_mm) {
  return BetterDipoleRd(medium.sigma_s_prime_per_mm(), medium.sigma_a_per_mm, medium.eta, r_mm);
}

double JensenDipoleTotalReflectance(double alpha_prime, double a) {
  const double s = std::sqrt(3.0 * (1.0 - alpha_prime));
  return 0.5 * alpha_prime * (1.0 + std::exp(-4.0 / 3.0 * a * s)) * std::exp(-s);
}

double BetterDipoleTotalReflectance(double alpha_prime, double eta) {
  const double c1 = FresnelMoment1(eta);
  const double c2 = FresnelMoment2(eta);
  const double a_b = (1.0 + 3.0 * c2) / (1.0 - 2.0 * c1);
  const double c_phi = 0.25 * (1.0 - 2.0 * c1);
  const double c_e = 0.5 * (1.0 - 3.0 * c2);
  // Lengths in units of 1/sigma_t': z_r = 1, D = (2 - alpha') / 3.
  const double diffusion = (2.0 - alpha_prime) / 3.0;
  const double sigma_tr = std::sqrt((1.0 - alpha_prime) / diffusion);
  const double z_v = 1.0 + 4.0 * a_b * diffusion;
  const double e_r = std::exp(-sigma_tr);
  const double e_v = std::exp(-sigma_tr * z_v);
  // (e_r - e_v) / sigma_tr = e_r (z_v - 1) (1 - e^-x) / x with x = sigma_tr (z_v - 1), which
  // stays finite as sigma_a -> 0 (x -> 0).
  const double x = sigma_tr * (z_v - 1.0);
  const double ratio = x > 0.0 ? -std::expm1(-x) / x : 1.0;
  const double fluence = e_r * (z_v - 1.0) * ratio / diffusion;
  return 0.5 * alpha_prime * (c_phi * fluence + c_e * (e_r + e_v));
}

double PhotonBeamDiffusionRd(const Medium& medium, double r_mm, int num_depths) {
  const double sigma_s_prime = medium.sigma_s_prime_per_mm();
  const double sigma_a = medium.sigma_a_per_mm;
  const double sigma_t_prime = sigma_a + sigma_s_prime;
  const double alpha_prime = sigma_s_prime / sigma_t_prime;
  const double diffusion = (2.0 * sigma_a + sigma_s_prime) / (3.0 * sigma_t_prime * sigma_t_prime);
  const double sigma_tr = std::sqrt(sigma_a / diffusion);
  const double c1 = FresnelMoment1(medium.eta), c2 = FresnelMoment2(medium.eta);
  const double z_e = -2.0 * diffusion * (1.0 + 3.0 * c2) / (1.0 - 2.0 * c1);
  const double c_phi = 0.25 * (1.0 - 2.0 * c1), c_e = 0.5 * (1.0 - 3.0 * c2);
  const double inv_four_pi = 0.25 / std::numbers::pi;
  double sum = 0.0;
  for (int i = 0; i < num_depths; ++i) {
    // The depth of the (i + 1/2)-th quantile of sigma_t' e^(-sigma_t' t).
    const double z_r = -std::log1p(-(i + 0.5) / num_depths) / sigma_t_prime;
    const double z_v = 2.0 * z_e - z_r;
    const double d_r = std::hypot(r_mm, z_r), d_v = std::hypot(r_mm, z_v);
    const double e_r = std::exp(-sigma_tr * d_r), e_v = std::exp(-sigma_tr * d_v);
    const double fluence = inv_four_pi / diffusion * (e_r / d_r - e_v / d_v);
    const double flux = inv_four_pi * (z_r * (1.0 + sigma_tr * d_r) * e_r / (d_r * d_r * d_r) -
                                       z_v * (1.0 + sigma_tr * d_v) * e_v / (d_v * d_v * d_v));
    const double kappa = -std::expm1(-2.0 * sigma_t_prime * (d_r + z_r));
    sum += kappa * alpha_prime * alpha_prime * (c_phi * fluence + c_e * flux);
  }
  return sum / num_depths;
}

}  // namespace lucent
