#pragma once

// Diffusion dipoles for a homogeneous half-space lit by a narrow beam at normal incidence: the
// baseline that Fuchs et al. (MPI-I-2005-4-006) compare their empirical model against.
//
// Notation (one colour channel, lengths in mm, coefficients in 1/mm):
//   sigma_s' = sigma_s (1 - g)          reduced scattering coefficient
//   sigma_t' = sigma_a + sigma_s'       reduced extinction coefficient
//   alpha'   = sigma_s' / sigma_t'      reduced albedo
//   z_r      = 1 / sigma_t'             depth of the real point source
//   d_r      = sqrt(r^2 + z_r^2),  d_v = sqrt(r^2 + z_v^2)
//
// Jensen et al. 2001 ("A Practical Model for Subsurface Light Transport"), as published:
//   sigma_tr = sqrt(3 sigma_a sigma_t')
//   F_dr     = -1.440 / eta^2 + 0.710 / eta + 0.668 + 0.0636 eta
//   A        = (1 + F_dr) / (1 - F_dr)
//   z_v      = z_r (1 + 4 A / 3)
//   Rd(r)    = alpha' / (4 pi) [ z_r (sigma_tr d_r + 1) e^(-sigma_tr d_r) / d_r^3
//                              + z_v (sigma_tr d_v + 1) e^(-sigma_tr d_v) / d_v^3 ]          (J1)
//   R_d      = 2 pi int_0^inf Rd(r) r dr
//            = (alpha' / 2) (1 + e^(-(4/3) A sqrt(3 (1 - alpha')))) e^(-sqrt(3 (1 - alpha')))  (J2)
//
// The better dipole of d'Eon 2012 ("A better dipole"), for ONE isotropic point source of power
// alpha' at z_r = 1/sigma_t' (the multiple-scattering integrand of pbrt-v4's BeamDiffusionMS,
// src/pbrt/bssrdf.cpp, taken at that single depth, without pbrt's second rho' factor and without
// the kappa = 1 - e^(-2 sigma_t' (d_r + z_r)) correction of photon beam diffusion):
//   D        = (2 sigma_a + sigma_s') / (3 sigma_t'^2)     Grosjean's diffusion coefficient (B1)
//   sigma_tr = sqrt(sigma_a / D)                                                            (B2)
//   C_1, C_2 = int_0^1 F(mu) mu^i dmu, i = 1, 2: Fresnel moments of light leaving the medium
//              (relative index 1/eta), the polynomial fits of d'Eon & Irving 2011 that pbrt-v4
//              uses (FresnelMoment1/2 in src/pbrt/util/scattering.cpp), valid for 1 <= eta <= 2.5
//   A_b      = (1 + 3 C_2) / (1 - 2 C_1)                   partial-current boundary condition (B3)
//   z_b      = 2 A_b D,   z_v = z_r + 2 z_b                extrapolated boundary, image source (B4)
//   phi(r)   = alpha' / (4 pi D) [ e^(-sigma_tr d_r) / d_r - e^(-sigma_tr d_v) / d_v ]
//                                                                        fluence phi (B5)
//   E(r)     = alpha' / (4 pi) [ z_r (1 + sigma_tr d_r) e^(-sigma_tr d_r) / d_r^3
//                              + z_v (1 + sigma_tr d_v) e^(-sigma_tr d_v) / d_v^3 ]
//                                                                 flux E = -n . E(x) (B6)
//   Rd(r)    = C_phi phi(r) + C_E E(r),  C_phi = (1 - 2 C_1) / 4,  C_E = (1 - 3 C_2) / 2     (B7)
//   R_d      = (alpha' / 2) [ C_phi / (D sigma_tr) (e^(-sigma_tr z_r) - e^(-sigma_tr z_v))
//                           + C_E (e^(-sigma_tr z_r) + e^(-sigma_tr z_v)) ]                    (B8)
// (B7) is the radiance of the diffusion approximation, L = phi / (4 pi) + 3 / (4 pi) E . w,
// transmitted through the Fresnel boundary and integrated over the outgoing hemisphere; (B3) is the
// same boundary's partial-current balance. Far from the source phi = 2 A_b E, and then
// 2 A_b C_phi + C_E = 1 exactly, so (B7) tends to the flux E alone, as in (J1). (B8) follows from
// 2 pi int_0^inf z (1 + s d) e^(-s d) / d^3 r dr = e^(-s z) and 2 pi int_0^inf e^(-s d) / d r dr
// = 2 pi e^(-s z) / s. Both Rd have units 1/mm^2 for unit incident power; R_d is dimensionless.
//
// Worked example: marble, green channel (sigma_s' = 2.62, sigma_a = 0.0041, eta = 1.3):
//   Jensen: Rd(0) = 0.572221, Rd(1 mm) = 0.0409916, Rd(5 mm) = 8.78247e-4, R_d = 0.833804;
//   better: Rd(0) = 0.373306, Rd(1 mm) = 0.0485189, Rd(5 mm) = 8.67295e-4, R_d = 0.840638.

#include <array>
#include <cmath>
#include <ostream>
#include <span>
#include <string>
#include <string_view>

namespace lucent {

namespace dipole_internal {
// 1 / (4 pi).
inline constexpr double kInvFourPi = 0.079577471545947667884441881686257;
}  // namespace dipole_internal

// One colour channel of a homogeneous scattering medium.
struct Medium {
  // Scattering coefficient sigma_s in 1/mm.
  double sigma_s_per_mm = 0.0;
  // Absorption coefficient sigma_a in 1/mm.
  double sigma_a_per_mm = 0.0;
  // Henyey-Greenstein mean cosine g; the dipoles only see sigma_s' = sigma_s (1 - g).
  double g = 0.0;
  // Relative index of refraction eta = n_medium / n_outside.
  double eta = 1.3;

  // Reduced scattering coefficient sigma_s' = sigma_s (1 - g) in 1/mm.
  double sigma_s_prime_per_mm() const { return sigma_s_per_mm * (1.0 - g); }
  // True when the dipoles are defined: finite sigma_s, sigma_a >= 0 with sigma_t' > 0,
  // -1 < g < 1 and 1 <= eta <= 2.5 (the range of the Fresnel fits); otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const Medium& medium);

// A medium measured by Jensen et al. 2001 (Table 2): reduced sigma_s' (so g = 0), eta = 1.3,
// channels R, G, B.
struct MeasuredMedium {
  // The table's name, lower case: "apple", "chicken1", "chicken2", "cream", "ketchup",
  // "marble", "potato", "skim milk", "skin1", "skin2", "spectralon" (no absorption: no
  // diffusion length), "whole milk".
  std::string_view name;
  // Reduced scattering coefficients sigma_s' in 1/mm for R, G, B.
  std::array<double, 3> sigma_s_prime_per_mm;
  // Absorption coefficients sigma_a in 1/mm for R, G, B.
  std::array<double, 3> sigma_a_per_mm;

  // The Medium of one channel (0 = R, 1 = G, 2 = B).
  Medium Channel(int channel, double eta = 1.3) const;
};

// The twelve media of the table, in its (alphabetical) order.
std::span<const MeasuredMedium> MeasuredMedia();

// The measured medium with this name, or nullptr.
const MeasuredMedium* FindMeasuredMedium(std::string_view name);

// F_dr of Jensen 2001 (their fit of the diffuse Fresnel reflectance).
double JensenFdr(double eta);

// A = (1 + F_dr) / (1 - F_dr) of Jensen 2001.
double JensenBoundaryA(double eta);

// The effective transport coefficient sigma_tr = sqrt(3 sigma_a sigma_t') of diffusion theory,
// sigma_t' = sigma_a + sigma_s (1 - g), in 1/mm: diffuse light decays as e^(-sigma_tr r), over
// the diffusion length 1 / sigma_tr.
inline double SigmaTr(double sigma_s, double sigma_a, double g = 0.0) {
  return std::sqrt(3.0 * sigma_a * (sigma_a + sigma_s * (1.0 - g)));
}

// C_1 = int_0^1 F(mu) mu dmu for light leaving a medium of relative index eta (pbrt-v4 fit).
double FresnelMoment1(double eta);

// C_2 = int_0^1 F(mu) mu^2 dmu for light leaving a medium of relative index eta (pbrt-v4 fit).
double FresnelMoment2(double eta);

// A_b = (1 + 3 C_2) / (1 - 2 C_1) of the better dipole, (B3).
double BetterDipoleBoundaryA(double eta);

// The Jensen dipole (J1) of one medium, with everything that does not depend on r computed
// once; T may be a Ceres Jet. Needs sigma_s' + sigma_a > 0.
template <typename T>
class JensenDipole {
 public:
  JensenDipole(const T& sigma_s_prime, const T& sigma_a, double eta) {
    using std::log;
    using std::sqrt;
    const double a = JensenBoundaryA(eta);
    const T sigma_t_prime = sigma_a + sigma_s_prime;
    sigma_tr_ = sqrt(3.0 * sigma_a * sigma_t_prime);
    z_r_ = 1.0 / sigma_t_prime;
    z_v_ = z_r_ * (1.0 + 4.0 * a / 3.0);
    log_prefactor_ = log(sigma_s_prime / sigma_t_prime * dipole_internal::kInvFourPi);
  }

  // Rd(r) in 1/mm^2 for r in mm.
  T Rd(const T& r) const {
    using std::exp;
    return exp(LogRd(r));
  }

  // log Rd(r), finite wherever Rd > 0 even when Rd itself underflows. R = T, or (T = double)
  // an Eigen array of distances, evaluated element-wise and vectorised.
  template <typename R = T>
  R LogRd(const R& r) const {
    using std::exp;
    using std::log;
    using std::sqrt;
    const R d_r = sqrt(r * r + z_r_ * z_r_);
    const R d_v = sqrt(r * r + z_v_ * z_v_);
    // d_v - d_r written without cancellation; e^(-sigma_tr d_r) is factored out of both terms.
    const R gap = (z_v_ * z_v_ - z_r_ * z_r_) / (d_v + d_r);
    const R real = z_r_ * (sigma_tr_ * d_r + 1.0) / (d_r * d_r * d_r);
    const R virt = z_v_ * (sigma_tr_ * d_v + 1.0) / (d_v * d_v * d_v) * exp(-sigma_tr_ * gap);
    return log_prefactor_ + log(real + virt) - sigma_tr_ * d_r;
  }

 private:
  // Effective transport coefficient sigma_tr in 1/mm.
  T sigma_tr_;
  // Depths of the real and the virtual source in mm.
  T z_r_, z_v_;
  // log(alpha' / (4 pi)).
  T log_prefactor_;
};

// The better dipole (B7) of one medium, with everything that does not depend on r computed
// once; T may be a Ceres Jet. Needs sigma_s' + sigma_a > 0.
template <typename T>
class BetterDipole {
 public:
  BetterDipole(const T& sigma_s_prime, const T& sigma_a, double eta) {
    using std::log;
    using std::sqrt;
    const double c1 = FresnelMoment1(eta);
    const double c2 = FresnelMoment2(eta);
    const double a_b = (1.0 + 3.0 * c2) / (1.0 - 2.0 * c1);
    c_phi_ = 0.25 * (1.0 - 2.0 * c1);
    c_e_ = 0.5 * (1.0 - 3.0 * c2);
    const T sigma_t_prime = sigma_a + sigma_s_prime;
    diffusion_ = (2.0 * sigma_a + sigma_s_prime) / (3.0 * sigma_t_prime * sigma_t_prime);
    sigma_tr_ = sqrt(sigma_a / diffusion_);
    z_r_ = 1.0 / sigma_t_prime;
    z_v_ = z_r_ + 4.0 * a_b * diffusion_;
    log_prefactor_ = log(sigma_s_prime / sigma_t_prime * dipole_internal::kInvFourPi);
  }

  // Rd(r) in 1/mm^2 for r in mm.
  T Rd(const T& r) const {
    using std::exp;
    return exp(LogRd(r));
  }

  // log Rd(r), finite wherever Rd > 0 even when Rd itself underflows. R = T, or (T = double)
  // an Eigen array of distances, evaluated element-wise and vectorised.
  template <typename R = T>
  R LogRd(const R& r) const {
    using std::exp;
    using std::expm1;
    using std::log;
    using std::sqrt;
    const R d_r = sqrt(r * r + z_r_ * z_r_);
    const R d_v = sqrt(r * r + z_v_ * z_v_);
    const R gap = (z_v_ * z_v_ - z_r_ * z_r_) / (d_v + d_r);
    const R decay = exp(-sigma_tr_ * gap);
    const R flux = z_r_ * (1.0 + sigma_tr_ * d_r) / (d_r * d_r * d_r) +
                   z_v_ * (1.0 + sigma_tr_ * d_v) / (d_v * d_v * d_v) * decay;
    // 1/d_r - decay/d_v = (gap - d_r expm1(-sigma_tr gap)) / (d_r d_v): two positive terms, no
    // cancellation far from the source.
    const R fluence = (gap - d_r * expm1(-sigma_tr_ * gap)) / (d_r * d_v * diffusion_);
    return log_prefactor_ + log(c_phi_ * fluence + c_e_ * flux) - sigma_tr_ * d_r;
  }

 private:
  // Weights of fluence and flux in (B7).
  double c_phi_, c_e_;
  // Grosjean's diffusion coefficient D in mm.
  T diffusion_;
  // Effective transport coefficient sigma_tr in 1/mm.
  T sigma_tr_;
  // Depths of the real and the virtual source in mm.
  T z_r_, z_v_;
  // log(alpha' / (4 pi)).
  T log_prefactor_;
};

// Jensen dipole Rd(r) of (J1) in 1/mm^2; T may be a Ceres Jet. Needs sigma_s' + sigma_a > 0.
template <typename T>
T JensenDipoleRd(const T& sigma_s_prime, const T& sigma_a, double eta, const T& r) {
  return JensenDipole<T>(sigma_s_prime, sigma_a, eta).Rd(r);
}

// log of (J1), finite wherever Rd > 0 even when Rd itself underflows.
template <typename T>
T JensenDipoleLogRd(const T& sigma_s_prime, const T& sigma_a, double eta, const T& r) {
  return JensenDipole<T>(sigma_s_prime, sigma_a, eta).LogRd(r);
}

// Better-dipole Rd(r) of (B7) in 1/mm^2; T may be a Ceres Jet. Needs sigma_s' + sigma_a > 0.
template <typename T>
T BetterDipoleRd(const T& sigma_s_prime, const T& sigma_a, double eta, const T& r) {
  return BetterDipole<T>(sigma_s_prime, sigma_a, eta).Rd(r);
}

// log of (B7), finite wherever Rd > 0 even when Rd itself underflows.
template <typename T>
T BetterDipoleLogRd(const T& sigma_s_prime, const T& sigma_a, double eta, const T& r) {
  return BetterDipole<T>(sigma_s_prime, sigma_a, eta).LogRd(r);
}

// (J1) for a medium at distance r_mm, using the medium's eta.
double JensenDipoleRd(const Medium& medium, double r_mm);

// (B7) for a medium at distance r_mm, using the medium's eta.
double BetterDipoleRd(const Medium& medium, double r_mm);

// Photon beam diffusion (Habel et al. 2013), its multiple-scattering part, in 1/mm^2 at r_mm:
// the better dipole's fluence and flux of a point source at depth t (virtual source mirrored
// about the extrapolated boundary z_e = -2 D A_b), integrated over the beam's first-scattering
// depths t ~ sigma_t' e^(-sigma_t' t) (num_depths midpoint quantiles), each weighted by
// alpha'^2 and by kappa = 1 - e^(-2 sigma_t' (d_r + t)), the share of the source's light that
// has not left towards the surface unscattered. Closer to a random walk than the dipole near
// the spot and at low albedo (tests/synth: skin1 against the walk). Needs sigma_a > 0.
double PhotonBeamDiffusionRd(const Medium& medium, double r_mm, int num_depths = 100);

// (J2): total diffuse reflectance of the Jensen dipole from alpha' and A.
double JensenDipoleTotalReflectance(double alpha_prime, double a);

// (B8): total diffuse reflectance of the better dipole; with D and sigma_tr measured in units
// of sigma_t' it depends on alpha' and eta only.
double BetterDipoleTotalReflectance(double alpha_prime, double eta);

}  // namespace lucent
