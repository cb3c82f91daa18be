#pragma once

// Random profiles for the fitters' numerical stress suite (model/exp_fitter_stress_test.cc) and
// its large benchmark version: sums of 1..3 exponentials with intensity scales 1e-8..1e8,
// fall-offs 0.05..50 per mm, 3..5,000 samples, 0-20 % multiplicative noise, 5 % outliers on half
// of the profiles and nearly equal fall-offs on a tenth of them. A profile is a pure function of
// (seed, index), so any one of millions can be regenerated alone.

#include "model/exp_profile.h"

#include <cstdint>
#include <ostream>
#include <vector>

namespace lucent {

// One random test profile with the truth that generated it.
struct StressProfile {
  // The generating profile (1..3 terms).
  ExpProfile truth;
  // Sample distances in mm and measured values.
  std::vector<double> r_mm;
  std::vector<double> value;
  // Standard deviation of the lognormal noise.
  double noise = 0.0;
  // Number of samples replaced by outliers.
  int num_outliers = 0;
  // True when two fall-offs of the truth are within 5 % of each other.
  bool nearly_equal_falloffs = false;
};

std::ostream& operator<<(std::ostream& os, const StressProfile& p);

// The index-th profile of the stream `seed`.
StressProfile MakeStressProfile(uint64_t seed, uint64_t index);

// RMS of ln(fit / truth) over the profile's sample distances.
double LogErrorAgainstTruth(const ExpProfile& fit, const StressProfile& p);

// The well-posed part of the stress distribution (issue 2's 99.5 % bound applies to it): at
// least kWellPosedMinSamples samples, and every generating term carrying
// kWellPosedVisibleShare of the profile at kWellPosedMinVisible of them or more.
inline constexpr int kWellPosedMinSamples = 30;
inline constexpr double kWellPosedVisibleShare = 0.2;
inline constexpr int kWellPosedMinVisible = 10;
bool IsWellPosed(const StressProfile& p);

}  // namespace lucent
