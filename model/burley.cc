#include "model/burley.h"

#include <cmath>
#include <numbers>

namespace lucent {

double BurleyScale(double albedo) {
  const double e = std::abs(albedo - 0.8);
  return 1.85 - albedo + 7.0 * e * e * e;
}

double BurleyShapeMm(double albedo, double length_mm) { return length_mm / BurleyScale(albedo); }

double BurleyRd(double albedo, double d_mm, double r_mm) {
  return albedo * (std::exp(-r_mm / d_mm) + std::exp(-r_mm / (3.0 * d_mm))) /
         (8.0 * std::numbers::pi * d_mm * r_mm);
}

double BurleyEnclosed(double albedo, double d_mm, double r_mm) {
  return albedo * (1.0 - 0.25 * std::exp(-r_mm / d_mm) - 0.75 * std::exp(-r_mm / (3.0 * d_mm)));
}

}  // namespace lucent
