#include "gpmap/gp/active_sampling.h"

#include <cmath>

namespace gpmap {

double KlDivergence(double mean_new, double variance_new, double mean_old, double variance_old) {
  const double difference = mean_new - mean_old;
  return 0.5 * (std::log(variance_old / variance_new) +
                (difference * difference + variance_new) / variance_old - 1.0);
}

absl::Status OfferObservation(GaussianProcess* gp, const Observations& candidates, int i,
                              const ActiveSamplingOptions& options, bool* kept, double* kl) {
  Observations one(candidates.dimension());
  one.AddFrom(candidates, i);
  const Prediction before = gp->Predict(one);
  if (absl::Status status = gp->Append(one); !status.ok()) return status;
  const Prediction after = gp->Predict(one);
  // Floor the variances: a noise-free duplicate can drive them to zero.
  constexpr double kFloor = 1e-300;
  const double divergence = KlDivergence(after.mean[0], std::max(after.variance[0], kFloor),
                                         before.mean[0], std::max(before.variance[0], kFloor));
  *kept = divergence >= options.threshold;
  if (!*kept) gp->RemoveLast(1);
  if (kl) *kl = divergence;
  return absl::OkStatus();
}

absl::Status AddWithActiveSampling(GaussianProcess* gp, const Observations& candidates,
                                   const ActiveSamplingOptions& options,
                                   ActiveSamplingSummary* summary) {
  double kl_sum = 0.0;
  for (int i = 0; i < candidates.size(); ++i) {
    bool kept = false;
    double kl = 0.0;
    if (absl::Status status = OfferObservation(gp, candidates, i, options, &kept, &kl);
        !status.ok()) {
      return status;
    }
    ++summary->offered;
    summary->kept += kept ? 1 : 0;
    kl_sum += kl;
  }
  if (summary->offered) summary->mean_kl = kl_sum / summary->offered;
  return absl::OkStatus();
}

}  // namespace gpmap
