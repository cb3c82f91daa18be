#pragma once

// The material of an analytic validation scene (docs/analytic.md): closed-form subsurface
// profiles that are NOT sums of exponentials, over smoothly varying parameter fields, so that a
// sweep of it tests Lucent's fit on a truth outside the fitted model's family, fast (no Monte
// Carlo).
//
// For a lit point xi and an exit point xo (mm on the sample), one colour channel c:
//
//   m        = (xi + xo) / 2                     the pair's parameters are the fields at the
//                                                midpoint: they depend on BOTH points, unlike the
//                                                fitted model's per-xi parameters
//   D        = xo - xi
//   r_eff    = sqrt((D.u)^2 / a + (D.v)^2 a)      elongation metric: u = (cos phi, sin phi),
//                                                v = u rotated by 90 deg, a >= 1; the map is
//                                                area-preserving, so the energy is unchanged and
//                                                the profile is stretched by sqrt(a) along u
//   R_c      = w B_c(r_eff) + (1 - w) C_c(r_eff)
//   B_c      = better dipole of d'Eon 2012 (model/dipole.h, (B7)) of sigma_a,c(m), sigma_s',c(m)
//   C_c      = Christensen-Burley 2015 (model/burley.h) with albedo A_c = the better dipole's
//              total reflectance (B8) and length l_c = 1 / sigma_tr,c (the diffusion length), so
//              both parts carry the same energy and reach but different shapes
//   exitance = (1 - F) P rho_c(xo) (G * R_c)(xo)   G: the Gaussian beam, F = ((eta-1)/(eta+1))^2
//
// The fields over the sample (each from the seed, low-frequency "smooth noise"
// n(x) = (1/K) sum_k sin(2 pi k_k . x / lambda_k + phase_k), K = 4, |n| <= 1, wavelengths
// 0.7..1.4 x wavelength_mm in random directions):
//
//   sigma_a,c(x)  = sigma_a,c^base exp(sigma_a_variation n_a(x))   then mixed with the vein medium
//   sigma_s',c(x) = sigma_s',c^base exp(sigma_s_variation n_s(x))  in log space by the vein mask
//   w(x)          = dipole_weight + dipole_weight_variation n_w(x)
//   phi(x)        = angle_deg + angle_variation_deg n_phi(x)     (deg)
//   a(x)          = elongation exp(elongation_variation n_e(x))
//   vein(x)       = strength exp(-t^2 / (2 width_mm^2)), t = period_mm |f - round(f)|,
//                   f = (x . n_perp) / period_mm + turbulence n_v(x)   (soft-edged vein curves)
//   rho_c(x)      = exp(texture.smooth n_t,c(x) + texture.fine f_fine(x))   f_fine: value noise on
//                   a lattice of texture.fine_mm, smoothstep-interpolated, in [-1, 1]
//
// The fields and the profile constants they give (sigma_tr, z_r, z_v, D, alpha', A, d per
// channel) are tabulated once on a grid of 1/4 px (covering the field and a margin for spots
// outside it) and interpolated bilinearly; the tabulated fields are the truth.

#include "model/dipole.h"

#include <array>
#include <cstdint>
#include <ostream>
#include <string>
#include <vector>

namespace lucent {

// How the profile is elongated.
struct AnalyticAnisotropy {
  // Mean elongation a >= 1 (1 = isotropic): the profile is sqrt(a) longer along u than r.
  double elongation = 1.0;
  // Log-amplitude of a's field; elongation * exp(-variation) must stay >= 1.
  double elongation_variation = 0.0;
  // Mean direction of u in degrees (0 = +x, 90 = +y, the image's down).
  double angle_deg = 0.0;
  // Amplitude of the direction's field in degrees.
  double angle_variation_deg = 0.0;
};

// Veins of a second medium along smooth curves (none when medium is empty).
struct AnalyticVeins {
  // Name of the vein medium (MeasuredMedia of model/dipole.h); empty = no veins.
  std::string medium;
  // Direction of the veins in degrees.
  double angle_deg = 30.0;
  // Distance between neighbouring veins in mm (> 0).
  double period_mm = 1.0;
  // Soft half-width (Gaussian sigma) of a vein in mm (> 0).
  double width_mm = 0.1;
  // How far the veins wander, in periods (>= 0).
  double turbulence = 0.3;
  // Largest share of the vein medium at a vein's centre, in [0, 1].
  double strength = 1.0;
};

// The multiplicative modulation texture rho(xo).
struct AnalyticTexture {
  // Log-amplitude of the smooth part (per channel), >= 0.
  double smooth = 0.0;
  // Log-amplitude of the fine structure (shared by the channels), >= 0.
  double fine = 0.0;
  // Lattice spacing of the fine structure in mm (> 0).
  double fine_mm = 0.1;
};

// Everything the analytic material is made of.
struct AnalyticMaterialOptions {
  // Base medium: a name of MeasuredMedia (model/dipole.h); sigma_s' and sigma_a per R, G, B.
  std::string medium = "marble";
  // Relative index of refraction (first-surface Fresnel and the dipole's boundary), in [1, 2.5].
  double eta = 1.3;
  // Mean share w of the better dipole in the mixture; the rest is Christensen-Burley.
  double dipole_weight = 0.5;
  // Amplitude of w's field; w stays in [0, 1].
  double dipole_weight_variation = 0.0;
  // Log-amplitudes of the sigma_a and sigma_s' fields (>= 0).
  double sigma_a_variation = 0.0;
  double sigma_s_variation = 0.0;
  // Typical wavelength of the smooth fields in mm (> 0).
  double wavelength_mm = 2.0;
  // Elongation, veins and texture.
  AnalyticAnisotropy anisotropy;
  AnalyticVeins veins;
  AnalyticTexture texture;

  // True when every field is in range; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const AnalyticMaterialOptions& options);

// The parameters of a pair, read from the fields at its midpoint.
struct AnalyticLocal {
  // sigma_a and sigma_s' per channel R, G, B in 1/mm.
  std::array<double, 3> sigma_a_per_mm{};
  std::array<double, 3> sigma_s_prime_per_mm{};
  // Share of the better dipole.
  double dipole_weight = 1.0;
  // Direction of u in radians and elongation a.
  double angle_rad = 0.0;
  double elongation = 1.0;
};

std::ostream& operator<<(std::ostream& os, const AnalyticLocal& local);

// Fresnel reflectance at normal incidence, ((eta - 1) / (eta + 1))^2.
double NormalFresnel(double eta);

// R_c of the header for parameters `local` at offset (dx_mm, dy_mm) = xo - xi, in 1/mm^2 for unit
// power; r_eff is floored at min_r_mm (> 0 keeps Burley's 1/r finite). Fills out[0..2].
void AnalyticProfile(const AnalyticLocal& local,
                     double eta,
                     double dx_mm,
                     double dy_mm,
                     double min_r_mm,
                     double out[3]);

// The tabulated fields of one material over a field of width_px x height_px pixels of
// pixel_pitch_mm, with margin_px more on each side (positions beyond are clamped to it).
class AnalyticMaterial {
 public:
  // Tabulates the fields; options must pass Check().
  AnalyticMaterial(const AnalyticMaterialOptions& options,
                   int width_px,
                   int height_px,
                   double pixel_pitch_mm,
                   double margin_px,
                   uint64_t seed);

  // The parameters at (x_px, y_px).
  AnalyticLocal LocalAt(double x_px, double y_px) const;
  // rho_c at (x_px, y_px), c = 0, 1, 2.
  std::array<double, 3> TextureAt(double x_px, double y_px) const;

  // R_c of a lit point and an exit point in pixels, parameters at their midpoint.
  void PairProfile(
      double xi_px, double yi_px, double xo_px, double yo_px, double min_r_mm, double out[3]) const;

  const AnalyticMaterialOptions& options() const { return options_; }
  double pixel_pitch_mm() const { return pitch_mm_; }

 private:
  // One grid node: sigma_a[3], sigma_s'[3], w, phi, a, rho[3], then per channel the profile's
  // 7 constants (sigma_tr, z_r, z_v, 1/D, alpha'/(4 pi), Burley's A and 1/d).
  static constexpr int kValues = 12 + 3 * 7;
  // Bilinear interpolation of node values [first, first + count) at (x_px, y_px) into v[0..].
  void Interpolate(double x_px, double y_px, int first, int count, float* v) const;

  AnalyticMaterialOptions options_;
  double pitch_mm_ = 0.0;
  double margin_px_ = 0.0;
  // Weights of fluence and flux of the better dipole (B7) for eta.
  double c_phi_ = 0.0, c_e_ = 0.0;
  int nx_ = 0, ny_ = 0;
  std::vector<float> nodes_;
};

}  // namespace lucent
