// Active sampling (thesis section 4.3, algorithm 2): an incoming observation is added to the GP
// and kept only if it moved the GP's belief about itself by at least a KL divergence threshold
// (eq 4.10); otherwise it is removed again (which costs nothing: see GaussianProcess::RemoveLast).
//
// Free functions on a GP the caller owns; not thread-safe for the same GP.
#ifndef GPMAP_GP_ACTIVE_SAMPLING_H_
#define GPMAP_GP_ACTIVE_SAMPLING_H_

#include "absl/status/status.h"
#include "gpmap/gp/gaussian_process.h"

namespace gpmap {

struct ActiveSamplingOptions {
  // Thesis default: 2.
  double threshold = 2.0;
};

// KL(N(mean_new, variance_new) || N(mean_old, variance_old)), eq 4.10.
double KlDivergence(double mean_new, double variance_new, double mean_old, double variance_old);

struct ActiveSamplingSummary {
  int offered = 0;
  int kept = 0;
  double mean_kl = 0.0;  // over all offered observations
};

// Offers observation i of `candidates` to `gp`. Sets *kept and, if not null, *kl. Errors from
// the factorisation are returned and leave the GP unchanged.
absl::Status OfferObservation(GaussianProcess* gp, const Observations& candidates, int i,
                              const ActiveSamplingOptions& options, bool* kept, double* kl);

// Offers every candidate in order.
absl::Status AddWithActiveSampling(GaussianProcess* gp, const Observations& candidates,
                                   const ActiveSamplingOptions& options,
                                   ActiveSamplingSummary* summary);

}  // namespace gpmap

#endif  // GPMAP_GP_ACTIVE_SAMPLING_H_
