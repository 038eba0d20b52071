// Internal to the map module: the held-out calibration (HeldOutCalibrationOptions). Before a
// scan is inserted the map predicts points of it — data it has not seen, as the evaluation's
// held-out blocks are — and keeps the latent mean and variance it gave each with the point's
// label; alpha and beta of the probit (eq 4.4) are then fitted to the last `capacity` of these
// records by maximum likelihood — and, in a map with an evidence layer, the weight of its counts
// in the pool (EvidenceOptions::fit_weight). The records depend only on the kernel and the
// observations, not on alpha, beta or the weight, so a refit publishes them without
// refactorising.
//
// Why not leave-one-out on the training sample: LOO predicts each observation from its
// neighbours of the same scans, with free points every free_point_spacing, so it fits a world
// that is mostly free and always seen; new scans look into space no one saw and end on walls
// more often than that. On the shared logs the LOO fit made uncertain cells too free
// (tests/bench/README.md, "Calibration on held-out scans").
//
// Thread-safety: every method may be called from any thread (one internal mutex).
#ifndef GPMAP_MAP_HELD_OUT_CALIBRATION_H_
#define GPMAP_MAP_HELD_OUT_CALIBRATION_H_

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "gpmap/gp/observation.h"
#include "gpmap/gp/optimizer.h"
#include "gpmap/gp/probabilistic_least_squares.h"
#include "gpmap/map/map_options.h"

namespace gpmap::map_internal {

// One prediction of a point the map had not seen, and how much it counts.
struct HeldOutRecord {
  double mean = 0.0;
  double variance = 0.0;
  double weight = 1.0;
  bool occupied = false;
  double evidence = 0.5;  // the evidence layer's p there (0.5 without the layer)
};

// The points of one scan to predict, with their labels (+1 occupied, -1 free) and weights.
struct HeldOutPoints {
  Eigen::Matrix2Xd points;
  Eigen::VectorXd labels;
  Eigen::VectorXd weights;
};

// From a scan's map-frame observations (hits as points, free beams as segments ending
// `free_end_margin` short of the return): every `beam_stride`-th hit (weight 1), and on every
// `beam_stride`-th free segment one point drawn uniformly along it, weighted
// max(1, d / 2 - 1 / 2) for a beam of d = length + free_end_margin metres — on average the
// max(1, floor(d / 2)) free points per beam of the evaluation protocol, but continuous in d, so
// that a scan that differs by rounding gives records that differ by rounding. Deterministic in
// `seed`.
HeldOutPoints SampleHeldOutPoints(const Observations& scan, int beam_stride, double free_end_margin,
                                  std::uint64_t seed);

class HeldOutCalibration {
 public:
  // What a snapshot stores: the records, oldest first.
  struct State {
    std::vector<HeldOutRecord> records;
  };

  // How the map answers, and so how the records are scored: the probit alone, or pooled with
  // the evidence layer's p (PoolProbabilities, evidence_layer.h) at a weight that is held or
  // fitted with alpha and beta.
  enum class Pool { kNone, kHeldWeight, kFittedWeight };
  // The fitted weight stays in [kMinWeight, kMaxWeight]: both opinions keep a voice.
  static constexpr double kMinWeight = 0.05;
  static constexpr double kMaxWeight = 0.95;

  explicit HeldOutCalibration(const HeldOutCalibrationOptions& options, Pool pool = Pool::kNone);

  // Appends the predictions of `points` (`evidence`: the evidence layer's p at each, or empty);
  // the oldest records make room beyond capacity.
  void Add(const Eigen::VectorXd& mean, const Eigen::VectorXd& variance,
           const Eigen::VectorXd& evidence, const HeldOutPoints& points)
      ABSL_LOCKS_EXCLUDED(mutex_);
  // Alpha and beta, and with Pool::kFittedWeight the pool's weight (x: 2 or 3 values),
  // maximising the records' weighted mean log probability (final_cost: the weighted mean
  // negative log probability), from `start` and `start_weight` (the weight the records are
  // scored at with Pool::kHeldWeight), or from alpha = 1, beta = 0 when its alpha is beyond
  // max_alpha (the search stays in alpha in [1e-3, max_alpha]); nullopt while either label has
  // fewer than min_per_label records. The caller checks IsSolutionUsable().
  std::optional<OptimizerSummary> Fit(const ProbitCalibration& start,
                                      double start_weight = 0.0) const ABSL_LOCKS_EXCLUDED(mutex_);
  // The records' weighted mean negative log probability under `calibration` and the pool's
  // `weight` (unused with Pool::kNone); 0 without records.
  double MeanLogLoss(const ProbitCalibration& calibration, double weight = 0.0) const
      ABSL_LOCKS_EXCLUDED(mutex_);
  int size() const ABSL_LOCKS_EXCLUDED(mutex_);

  State Save() const ABSL_LOCKS_EXCLUDED(mutex_);
  // Keeps the newest `capacity` of state.records.
  void Restore(State state) ABSL_LOCKS_EXCLUDED(mutex_);
  void Clear() ABSL_LOCKS_EXCLUDED(mutex_);

 private:
  struct Columns {
    Eigen::VectorXd mean, variance, labels, weights, evidence;
    int occupied = 0;
  };
  Columns Snapshot() const ABSL_LOCKS_EXCLUDED(mutex_);
  // The records' weighted log probability under `calibration` and the pool's `weight`, as the
  // map answers (pooled or not), and its gradient with respect to alpha, beta and the weight.
  double LogProbability(const Columns& columns, const ProbitCalibration& calibration, double weight,
                        Eigen::Vector3d* gradient) const;

  const HeldOutCalibrationOptions options_;
  const Pool pool_;
  mutable absl::Mutex mutex_;
  std::vector<HeldOutRecord> ring_ ABSL_GUARDED_BY(mutex_);
  size_t next_ ABSL_GUARDED_BY(mutex_) = 0;  // where the next record goes once the ring is full
};

}  // namespace gpmap::map_internal

#endif  // GPMAP_MAP_HELD_OUT_CALIBRATION_H_
