#pragma once

// Eq. 1 / 3 / 5 (model/exp_profile.h) at many samples of one lit point at once: each segment's
// sum of exponentials over the samples it serves, with Eigen's vectorised exp, instead of one
// sample at a time with libm's scalar exp (the fit's texture, error and anisotropic cost
// evaluate every variant at every sample). Equal to ExpProfile::Eval / PointModel::Eval to
// rounding (Eigen's exp and libm's differ in the last bits; FlushUnderflow below).

#include "model/exp_profile.h"

#include <Eigen/Core>

#include <span>
#include <vector>

namespace lucent {

// Eigen's vectorised exp does not underflow to 0: below e^-708 it stays at the smallest normal
// double (~2e-308), where libm's goes subnormal and then 0. A prediction of 0 is a sample the
// error metric skips, so values below kUnderflowFloor (times the scale of what was summed) are
// set to 0: FlushUnderflow.
inline constexpr double kUnderflowFloor = 1e-306;
inline void FlushUnderflow(double scale, Eigen::ArrayXd* values) {
  const double floor = kUnderflowFloor * scale;
  for (double& v : *values)
    if (v < floor) v = 0.0;
}

// The samples each of L direction segments serves (hat weight > 0, ComputeHatWeights), with their
// distances and hat weights: the layout the batch evaluation gathers. One per sample set and L.
class SegmentRows {
 public:
  SegmentRows(const double* r_mm, const double* theta, int num_samples, int num_segments);

  int num_samples() const { return num_samples_; }
  int num_segments() const { return static_cast<int>(rows_.size()); }

 private:
  friend void EvalProfileSet(std::span<const ExpProfile>, const SegmentRows&, Eigen::ArrayXd*);
  int num_samples_ = 0;
  std::vector<std::vector<int>> rows_;  // [segment]: sample indices
  std::vector<Eigen::ArrayXd> r_;       // [segment]: their distances
  std::vector<Eigen::ArrayXd> weight_;  // [segment]: their hat weights
};

// out[i] = sum over the segments l serving sample i of w_l(theta_i) Rd_l(r_i), for the profile
// set `segments` (one per segment of `rows`): Eq. 3 before channel scales.
void EvalProfileSet(std::span<const ExpProfile> segments,
                    const SegmentRows& rows,
                    Eigen::ArrayXd* out);

// PointModel::Eval of every channel at every sample into rd (sample-major: rd[i * C + ch]);
// rows must be of the model's num_segments.
void EvalPointModel(const PointModel& model, const SegmentRows& rows, double* rd);

}  // namespace lucent
