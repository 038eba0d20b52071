#include "gpmap/map/submap.h"

#include <algorithm>
#include <cmath>

#include "gpmap/gp/active_sampling.h"

namespace gpmap {

absl::Status SubmapOptions::Validate() const {
  if (!(kl_threshold >= 0.0) || !std::isfinite(kl_threshold)) {
    return absl::InvalidArgumentError("kl_threshold must be finite and >= 0");
  }
  if (max_observations < 1) return absl::InvalidArgumentError("max_observations must be >= 1");
  return absl::OkStatus();
}

Submap::Submap(const GaussianProcess& prototype, SubmapOptions options)
    : gp_(prototype), options_(options) {}

absl::Status Submap::Offer(const Observations& candidates, OfferSummary* summary,
                           int* first_refused) {
  const int count = candidates.size();
  if (first_refused) *first_refused = count;
  if (count == 0) return absl::OkStatus();
  summary->offered += count;
  const int room = options_.max_observations - gp_.size();
  if (room <= 0) {
    summary->refused_full += count;
    if (first_refused) *first_refused = 0;
    return absl::OkStatus();
  }
  // V has room for one new row per candidate that may be accepted.
  const int n0 = gp_.size();
  Eigen::MatrixXd whitened;
  Prediction prediction = gp_.PredictWhitened(candidates, &whitened);
  whitened.conservativeResize(n0 + std::min(room, count), Eigen::NoChange);
  Observations one(candidates.dimension());
  constexpr double kFloor = 1e-300;
  for (int j = 0; j < count; ++j) {
    if (gp_.size() >= options_.max_observations) {
      summary->refused_full += count - j;
      if (first_refused) *first_refused = j;
      break;
    }
    const double noise =
        candidates.noise_variance(j) >= 0.0 ? candidates.noise_variance(j) : gp_.noise_variance();
    const double mean = prediction.mean[j];
    const double variance = std::max(prediction.variance[j], kFloor);
    const double gain = variance / (variance + noise);
    const double posterior_mean = mean + gain * (candidates.target(j) - mean);
    const double posterior_variance = std::max(variance * noise / (variance + noise), kFloor);
    if (options_.kl_threshold > 0.0 &&
        KlDivergence(posterior_mean, posterior_variance, mean, variance) < options_.kl_threshold) {
      continue;
    }
    one.Clear();
    one.AddFrom(candidates, j);
    if (gp_.size() == gp_.capacity()) {
      // Grow by half, but never past the bound: the factor is most of a submap's memory.
      gp_.Reserve(std::min(options_.max_observations, gp_.size() + gp_.size() / 2 + 16));
    }
    if (absl::Status status = gp_.AppendWhitened(one, whitened.col(j).head(gp_.size()));
        !status.ok()) {
      return status;
    }
    ++summary->kept;
    if (j + 1 == count) break;
    // Rank-1 update of the remaining candidates with the new factor row [l^T, l22].
    const int row = gp_.size() - 1;
    const auto factor = gp_.factor();
    const double l22 = factor(row, row);
    const double z = gp_.whitened_residuals()[row];
    const int rest = count - j - 1;
    Eigen::MatrixXd k_row(1, count);
    gp_.covariance().CrossInto(one, 0, 1, candidates, k_row);
    Eigen::RowVectorXd w = k_row.row(0).tail(rest);
    if (row > 0) {
      w.noalias() -= factor.row(row).head(row) * whitened.block(0, j + 1, row, rest);
    }
    w /= l22;
    whitened.block(row, j + 1, 1, rest) = w;
    prediction.mean.tail(rest) += z * w.transpose();
    prediction.variance.tail(rest) -= w.cwiseAbs2().transpose();
  }
  return absl::OkStatus();
}

absl::Status Submap::Load(const Observations& observations) { return gp_.Fit(observations); }

}  // namespace gpmap
