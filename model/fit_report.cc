#include "model/fit_report.h"

namespace lucent {

std::string_view ToString(FitFailure failure) {
  switch (failure) {
    case FitFailure::kNone:
      return "none";
    case FitFailure::kTooFewSamples:
      return "too few samples";
    case FitFailure::kNoValidSamples:
      return "no valid samples";
    case FitFailure::kSingleDistance:
      return "all samples at one distance";
    case FitFailure::kNoSamplesInDirection:
      return "no samples in direction segment";
    case FitFailure::kNotConverged:
      return "not converged";
    case FitFailure::kNumerical:
      return "numerical failure";
    case FitFailure::kInvalidOptions:
      return "invalid options";
    case FitFailure::kMalformedSamples:
      return "malformed samples";
    case FitFailure::kNoDecay:
      return "profile does not decay";
  }
  return "unknown";
}

std::ostream& operator<<(std::ostream& os, FitFailure failure) { return os << ToString(failure); }

std::ostream& operator<<(std::ostream& os, const FitReport& report) {
  os << "FitReport{" << (report.converged ? "converged" : "failed");
  if (!report.converged) os << " (" << report.failure << ")";
  return os << ", n=" << report.num_terms << "/" << report.num_terms_requested
            << ", iterations=" << report.iterations << ", cost=" << report.final_cost
            << ", samples=" << report.num_samples << ", invalid=" << report.num_invalid
            << ", outliers=" << report.num_outliers << "}";
}

}  // namespace lucent
