#pragma once

// The radial bins of the fitters' sample budget (model/exp_fitter.h SampleBudget, and the
// dipole fitter's radial_bins): equal widths in sqrt(r) over [r_lo, r_hi], so they are finest
// next to the spot, where the fast terms live and the samples are fewest. Internal to model/.

#include <algorithm>
#include <cmath>

namespace lucent::internal {

struct RadialBins {
  double u_lo = 0.0;
  double inv_width = 0.0;  // 0: inactive (one bin per distinct distance, no binning)
  int count = 0;

  RadialBins() = default;
  RadialBins(double r_lo, double r_hi, int bins) : count(bins) {
    u_lo = std::sqrt(std::max(r_lo, 0.0));
    const double span = std::sqrt(std::max(r_hi, 0.0)) - u_lo;
    inv_width = span > 0.0 ? bins / span : 0.0;
  }
  bool active() const { return inv_width > 0.0; }
  // The bin of distance r (0 when inactive).
  int Of(double r) const {
    return std::clamp(static_cast<int>((std::sqrt(r) - u_lo) * inv_width), 0, count - 1);
  }
};

}  // namespace lucent::internal
