// Submap: one local GP of the occupancy map (thesis section 4.3): the observations that fell in
// one spatial tile, the incremental Cholesky factor over them, and active sampling that keeps an
// offered observation only if it changes the GP's belief about itself by at least a KL
// threshold (algorithm 2, eq 4.10), up to a bounded size.
//
// Active sampling runs in batches: all candidates of a scan are predicted at once (one BLAS-3
// triangular solve, V = L^-1 K(X, C)), the KL of each is computed in closed form from its
// prediction (adding an observation with target y and noise s to a latent N(mu, v) gives
// N(mu + v (y - mu) / (v + s), v s / (v + s))), and after each acceptance the remaining
// candidates' predictions are updated with the new factor row (one rank-1 step, O(n) each). The
// result is exactly what offering the candidates one by one would keep (tested against
// AddWithActiveSampling), at the cost of one batched solve instead of one per candidate.
//
// Ownership: owns its GaussianProcess. Thread-safety: none; OccupancyMap guards each submap with
// a reader/writer lock (const methods concurrently, mutations exclusively).
#ifndef GPMAP_MAP_SUBMAP_H_
#define GPMAP_MAP_SUBMAP_H_

#include <cstdint>
#include <memory>

#include "absl/status/status.h"
#include "gpmap/gp/gaussian_process.h"

namespace gpmap {

struct SubmapOptions {
  // KL threshold of active sampling; 0 keeps every observation. The thesis used 2 with a
  // small noise variance; with the noise learned from data (0.01-0.06 on the shared datasets)
  // a fresh observation's KL is below 2 almost everywhere, so the default is 0.5
  // (tests/bench/README.md has the measurements).
  double kl_threshold = 0.5;
  // Observations a submap keeps at most; then it is full (OccupancyMap splits it).
  int max_observations = 300;

  absl::Status Validate() const;
};

struct OfferSummary {
  int offered = 0;
  int kept = 0;
  int refused_full = 0;  // refused because the submap had max_observations
};

class Submap {
 public:
  // `prototype` supplies the kernel, noise and options; it is copied (its observations too).
  Submap(const GaussianProcess& prototype, SubmapOptions options);

  // Offers the candidates in order (see the file comment). Errors from the factorisation
  // (kFailedPrecondition) stop the batch; what was accepted before the error stays. If not
  // null, *first_refused receives the index of the first candidate refused because the submap
  // was full (candidates.size() if none was).
  absl::Status Offer(const Observations& candidates, OfferSummary* summary,
                     int* first_refused = nullptr);

  // Replaces all observations (snapshot loading); factorises from scratch.
  absl::Status Load(const Observations& observations);

  // The factor can be released and rebuilt (GaussianProcess::ReleaseFactor): Offer() and
  // Predict() need it resident.
  bool resident() const { return gp_.factor_resident(); }
  void ReleaseFactor() { gp_.ReleaseFactor(); }
  absl::Status RestoreFactor() { return gp_.RestoreFactor(); }
  std::int64_t factor_bytes() const { return gp_.factor_bytes(); }

  Prediction Predict(const Observations& queries) const { return gp_.Predict(queries); }

  int size() const { return gp_.size(); }
  const GaussianProcess& gp() const { return gp_; }
  const SubmapOptions& options() const { return options_; }

 private:
  GaussianProcess gp_;
  SubmapOptions options_;
};

}  // namespace gpmap

#endif  // GPMAP_MAP_SUBMAP_H_
