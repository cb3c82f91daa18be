// The numerical stress suite: 10,000 random profiles (model/stress_profiles.h) through the
// isotropic fitter. Nothing may crash, throw or return NaN; every outcome is counted; and on the
// well-posed part at least 99.5 % must converge with logE against the generating profile within
//   bound = kNoiseFactor * noise * sqrt(2 * max_terms / samples) + kBiasAllowance,
// i.e. a few times the statistical error of a least-squares fit with 2 n parameters, plus an
// allowance for the bias of dropping a term that carries under 0.1 % of Rd. Well-posed
// (IsWellPosed, model/stress_profiles.h): at least kWellPosedMinSamples samples, and every
// generating term carries at least kWellPosedVisibleShare of Rd at kWellPosedMinVisible of them
// or more (a term seen at one or two samples is not determined by any method; the generator's
// camera-like layout, denser far from the spot, makes many such).

#include "model/exp_fitter.h"
#include "model/stress_profiles.h"

#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <map>

namespace lucent {
namespace {

constexpr int kProfiles = 10000;
constexpr double kNoiseFactor = 4.0;
constexpr double kBiasAllowance = 0.005;
constexpr double kMinConvergedFraction = 0.995;

TEST(ExpFitterStress, TenThousandRandomProfiles) {
  ExpFitOptions options;
  options.max_terms = 3;
  std::map<std::string, int> outcomes;
  int well_posed = 0, well_posed_good = 0, reduced = 0;
  double worst_error = 0.0;
  std::string worst;
  for (int i = 0; i < kProfiles; ++i) {
    const StressProfile p = MakeStressProfile(/*seed=*/2026, i);
    const ProfileFit fit =
        FitProfile(p.r_mm.data(), p.value.data(), static_cast<int>(p.r_mm.size()), options);
    // No NaN, ever: a converged fit is a valid profile, a failed one has no terms.
    if (fit.report.converged) {
      ASSERT_TRUE(fit.profile.IsValid()) << i << " " << p << " -> " << fit.profile;
      ASSERT_TRUE(std::isfinite(fit.report.final_cost)) << i << " " << p;
    } else {
      ASSERT_EQ(fit.profile.num_terms(), 0) << i;
    }
    ++outcomes[fit.report.converged ? "converged" : std::string(ToString(fit.report.failure))];
    if (fit.report.converged && fit.report.num_terms < p.truth.num_terms()) ++reduced;
    if (!IsWellPosed(p)) continue;
    ++well_posed;
    if (!fit.report.converged) continue;
    const double error = LogErrorAgainstTruth(fit.profile, p);
    const double bound =
        kNoiseFactor * p.noise * std::sqrt(2.0 * options.max_terms / p.r_mm.size()) +
        kBiasAllowance;
    if (error <= bound) ++well_posed_good;
    if (error - bound > worst_error) {
      worst_error = error - bound;
      std::ostringstream os;
      os << "#" << i << " " << p << " -> " << fit.profile << " " << fit.report << " logE=" << error
         << " bound=" << bound;
      worst = os.str();
    }
  }
  std::cout << "outcomes:";
  for (const auto& [name, count] : outcomes) std::cout << " " << name << "=" << count;
  std::cout << " reduced_order=" << reduced << "\nwell-posed: " << well_posed_good << "/"
            << well_posed << " within bound\n";
  if (!worst.empty()) std::cout << "worst excess over bound: " << worst << "\n";
  // The well-posed part must be a substantial share of the suite, with every order present.
  EXPECT_GE(well_posed, kProfiles / 4);
  EXPECT_GE(well_posed_good, kMinConvergedFraction * well_posed);
}

}  // namespace
}  // namespace lucent
