#pragma once

// The normalised diffusion profile of Christensen & Burley 2015 ("Approximate reflectance
// profiles for efficient subsurface scattering"): a sum of two exponentials divided by r, which
// is not of the sum-of-exponentials family that Lucent fits (the 1/r makes it singular at the
// spot, integrably so). One colour channel, lengths in mm:
//
//   R(r)  = A (e^(-r/d) + e^(-r/(3d))) / (8 pi d r)                 in 1/mm^2 for unit power (C1)
//   d     = l / s,   s = 1.85 - A + 7 |A - 0.8|^3                   (C2: their searchlight fit,
//                                                                    l a mean free path)
//   P(r)  = 2 pi int_0^r R(t) t dt = A (1 - e^(-r/d) / 4 - 3 e^(-r/(3d)) / 4)                 (C3)
//
// so that the total diffuse reflectance P(inf) is the surface albedo A exactly.
//
// Worked example: A = 0.8, l = 1 mm: s = 1.05, d = 0.952381 mm, R(1 mm) = 0.0352483 / mm^2,
// P(1 mm) = 0.307200.

namespace lucent {

// s of (C2) for a surface albedo A in [0, 1].
double BurleyScale(double albedo);

// d = l / s of (C2) in mm.
double BurleyShapeMm(double albedo, double length_mm);

// R(r) of (C1) in 1/mm^2 for r_mm > 0 (infinite at 0); d_mm > 0.
double BurleyRd(double albedo, double d_mm, double r_mm);

// P(r) of (C3): the part of the power that leaves within r_mm of the spot.
double BurleyEnclosed(double albedo, double d_mm, double r_mm);

}  // namespace lucent
