#pragma once

// What every fitter in model/ reports about one fit: whether it converged, why not, and how hard
// it worked. Fitters never throw on bad data and never return NaN parameters: a bad input or a
// numerical breakdown is a FitReport with converged == false and a FitFailure saying why.

#include <ostream>
#include <string_view>

namespace lucent {

// Why a fit did not produce a usable model.
enum class FitFailure {
  kNone = 0,              // The fit converged.
  kTooFewSamples,         // Fewer valid samples than the smallest model has parameters.
  kNoValidSamples,        // Every sample was non-positive or non-finite.
  kSingleDistance,        // All samples lie at one distance: a fall-off is not identifiable.
  kNoSamplesInDirection,  // A direction segment holds no samples.
  kNotConverged,          // The solver hit its iteration limit.
  kNumerical,             // The solver produced non-finite values.
  kInvalidOptions,        // The options failed Check().
  kMalformedSamples,      // The sample arrays disagree in size.
  kNoDecay,               // The best single term does not decay over the samples (Rd -> 0 fails).
};

std::string_view ToString(FitFailure failure);
std::ostream& operator<<(std::ostream& os, FitFailure failure);

// The outcome of one fit (one lit point, one direction segment, one channel set).
struct FitReport {
  // True when the parameters are usable.
  bool converged = false;
  // Why the fit failed; kNone when converged.
  FitFailure failure = FitFailure::kNone;
  // Solver iterations summed over every solve this fit needed (order reduction, refits).
  int iterations = 0;
  // Final cost: half the sum of squared residuals of the objective (Eq. 4 for the log objective).
  double final_cost = 0.0;
  // Number of exponential terms the fit asked for and the number it ended with.
  int num_terms_requested = 0;
  int num_terms = 0;
  // Samples that entered the final solve, that were invalid (non-positive or non-finite), and
  // that were rejected as outliers.
  int num_samples = 0;
  int num_invalid = 0;
  int num_outliers = 0;
};

std::ostream& operator<<(std::ostream& os, const FitReport& report);

}  // namespace lucent
