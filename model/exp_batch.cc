#include "model/exp_batch.h"

#include <stdexcept>

namespace lucent {

SegmentRows::SegmentRows(const double* r_mm, const double* theta, int num_samples, int num_segments)
    : num_samples_(num_samples),
      rows_(std::max(num_segments, 1)),
      r_(rows_.size()),
      weight_(rows_.size()) {
  std::vector<std::vector<double>> weights(rows_.size());
  for (int i = 0; i < num_samples; ++i) {
    const HatWeights hat = ComputeHatWeights(theta[i], num_segments);
    for (int j = 0; j < 2; ++j) {
      if (!(hat.weight[j] > 0.0)) continue;
      rows_[hat.segment[j]].push_back(i);
      weights[hat.segment[j]].push_back(hat.weight[j]);
    }
  }
  for (size_t l = 0; l < rows_.size(); ++l) {
    const int m = static_cast<int>(rows_[l].size());
    r_[l].resize(m);
    for (int j = 0; j < m; ++j) r_[l][j] = r_mm[rows_[l][j]];
    weight_[l] = Eigen::Map<const Eigen::ArrayXd>(weights[l].data(), m);
  }
}

void EvalProfileSet(std::span<const ExpProfile> segments,
                    const SegmentRows& rows,
                    Eigen::ArrayXd* out) {
  if (static_cast<int>(segments.size()) != rows.num_segments())
    throw std::invalid_argument("EvalProfileSet: the profiles are not of the rows' segments");
  out->setZero(rows.num_samples());
  Eigen::ArrayXd sum;
  for (int l = 0; l < rows.num_segments(); ++l) {
    const std::vector<int>& idx = rows.rows_[l];
    if (idx.empty()) continue;
    const Eigen::ArrayXd& r = rows.r_[l];
    const ExpProfile& profile = segments[l];
    sum.setZero(r.size());
    double scale = 0.0;  // sum of c_k: the floor of underflowed terms
    for (int k = 0; k < profile.num_terms(); ++k) {
      sum += profile.c[k] * (-profile.falloff_per_mm[k] * r).exp();
      scale += profile.c[k];
    }
    FlushUnderflow(scale, &sum);
    const Eigen::ArrayXd& w = rows.weight_[l];
    for (size_t j = 0; j < idx.size(); ++j) (*out)[idx[j]] += w[j] * sum[j];
  }
}

void EvalPointModel(const PointModel& model, const SegmentRows& rows, double* rd) {
  const int n = rows.num_samples(), channels = model.num_channels;
  const int sets = model.shared_falloff ? 1 : channels;
  Eigen::ArrayXd set_rd;
  for (int set = 0; set < sets; ++set) {
    EvalProfileSet(std::span<const ExpProfile>(model.profiles)
                       .subspan(static_cast<size_t>(set) * model.num_segments, model.num_segments),
                   rows,
                   &set_rd);
    if (model.shared_falloff) {
      for (int i = 0; i < n; ++i)
        for (int ch = 0; ch < channels; ++ch)
          rd[i * channels + ch] = model.channel_scale[ch] * set_rd[i];
    } else {
      for (int i = 0; i < n; ++i) rd[i * channels + set] = set_rd[i];
    }
  }
}

}  // namespace lucent
