#pragma once

// The empirical subsurface-scattering model of Fuchs et al. (MPI-I-2005-4-006), Eqs. 1, 3, 5.
//
//   Eq. 1  Rd(xi -> xo) = sum_k c_k exp(-d_k |xo - xi|)                       (isotropic)
//   Eq. 3  Rd(xi -> xo) = sum_l w_l(theta) sum_k c_kl exp(-d_kl |xo - xi|)     (L segments)
//   Eq. 5  Rd_ch(xi -> xo) = s_ch sum_l w_l(theta) sum_k c_kl exp(-d_kl r)   (shared fall-off)
//
// Distances r = |xo - xi| are in mm, fall-offs d_k in 1/mm. theta = atan2(dy, dx) in [0, 2 pi)
// in pixel axes (x right, y down). Segment l is centred at theta_l = 2 pi l / L; its hat weight
// w_l falls linearly from 1 at theta_l to 0 at the neighbouring centres, so the weights of any
// direction sum to 1.
//
// Worked example: c = {2, 1}, d = {3, 0.5} at r = 1 mm gives 2 e^-3 + e^-0.5 = 0.7061.

#include <array>
#include <cmath>
#include <ostream>
#include <vector>

namespace lucent {

inline constexpr double kTwoPi = 6.283185307179586476925286766559;
// The most exponential terms a profile may have.
inline constexpr int kMaxTerms = 4;

// Angle of the vector (dx, dy) in [0, 2 pi), in the pixel axes of SPEC.md (y down).
double DirectionAngle(double dx, double dy);

// The two direction segments whose hat functions are non-zero at theta, and their weights.
struct HatWeights {
  std::array<int, 2> segment{0, 0};
  std::array<double, 2> weight{1.0, 0.0};
};

// Hat weights of SPEC.md for L segments; L == 1 gives the single segment with weight 1.
HatWeights ComputeHatWeights(double theta, int num_segments);

// Hat weight of one segment l at theta (0 outside its support).
double HatWeight(double theta, int segment, int num_segments);

// Eq. 1: a sum of exponentials in distance, terms ordered by decreasing fall-off.
struct ExpProfile {
  // Scale factors c_k (> 0).
  std::vector<double> c;
  // Fall-offs d_k in 1/mm (> 0, strictly decreasing).
  std::vector<double> falloff_per_mm;

  int num_terms() const { return static_cast<int>(c.size()); }
  // Rd(r) for a distance in mm.
  double Eval(double r_mm) const;
  // log Rd(r), evaluated without underflow for large d r.
  double LogEval(double r_mm) const;
  // The same from log_c = log c_k (LogCoefficients), for callers that evaluate one profile at
  // many distances.
  double LogEval(double r_mm, const std::vector<double>& log_c) const;
  std::vector<double> LogCoefficients() const;
  // True when every c_k and d_k is finite and positive and the d_k are decreasing.
  bool IsValid() const;
};

std::ostream& operator<<(std::ostream& os, const ExpProfile& profile);

// Templated Eq. 1 for callers that pass Ceres Jets through: sum_k c[k] exp(-d[k] r).
template <typename T>
T EvalSumOfExponentials(const T* c, const T* d, int num_terms, const T& r) {
  using std::exp;
  T sum = T(0.0);
  for (int k = 0; k < num_terms; ++k) sum += c[k] * exp(-d[k] * r);
  return sum;
}

// The model of one lit point xi: Eq. 3 (per-channel, shared_falloff == false) or Eq. 5
// (one set of profiles for all channels, with per-channel scale factors).
struct PointModel {
  // Number of direction segments L (1 = isotropic).
  int num_segments = 1;
  // Number of colour channels.
  int num_channels = 1;
  // Eq. 5: one fall-off for all channels, colour as scale factors.
  bool shared_falloff = false;
  // Per-channel scale factors s_ch of Eq. 5; channel_scale[0] == 1. Unused when per-channel.
  std::vector<double> channel_scale{1.0};
  // Profiles: shared: [segment]; per-channel: [channel * num_segments + segment].
  std::vector<ExpProfile> profiles;

  const ExpProfile& Profile(int channel, int segment) const {
    return profiles[shared_falloff ? segment : channel * num_segments + segment];
  }
  ExpProfile& Profile(int channel, int segment) {
    return profiles[shared_falloff ? segment : channel * num_segments + segment];
  }
  // Rd for one channel at distance r_mm in direction theta (Eq. 3 / Eq. 5).
  double Eval(int channel, double r_mm, double theta) const;
  // Rd of every channel at (r_mm, theta) into rd[0..num_channels): the same values as Eval, each
  // profile evaluated once (a shared fall-off serves every channel).
  void EvalChannels(double r_mm, double theta, double* rd) const;
};

std::ostream& operator<<(std::ostream& os, const PointModel& model);

// Makes an isotropic, per-channel PointModel from one profile per channel.
PointModel MakeIsotropicModel(std::vector<ExpProfile> per_channel);

}  // namespace lucent
