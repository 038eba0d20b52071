// Local length scales of a non-stationary occupancy map (thesis section 2.6 carried into the
// map): each level-0 tile may hold its own length-scale field, a latent length-scale GP over a
// grid of support points inside the tile, and its submaps then use the Paciorek-Schervish
// kernel (NonStationaryKernel) over the map's stationary kernel instead of that kernel itself.
//
// A field is stored as log-length OFFSETS from the map's shared length scale ell0: the latent
// values at the support points are lambda = log ell0 + offsets, and the process has prior mean
// log ell0, so a field of zero offsets is the stationary kernel exactly and the shared
// hyperparameters keep their meaning (changing ell0 moves every field with it).
//
// TileLengthScaleObjective learns a tile's offsets by eq 2.67 with the map's sf2 and noise held
// fixed. The weights w(x) with log ell(x) = log ell0 + w(x)^T offsets do not depend on the
// offsets, so they are computed once per tile; the gradient then costs O(n^2) on top of the
// O(n^3) factorisation (dlog p / d log ell_i = sum_j A_ij dK_ij / d log ell_i with
// A = alpha alpha^T - K^-1, then W^T of it), not the O(n^2 m) of the general kernel gradient.
//
// Ownership: values and copies. Thread-safety: the objective is not thread-safe (it caches
// the last factorisation); distinct objectives may run concurrently.
#ifndef GPMAP_MAP_LOCAL_LENGTH_SCALES_H_
#define GPMAP_MAP_LOCAL_LENGTH_SCALES_H_

#include <Eigen/Core>
#include <memory>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gpmap/gp/kernel.h"
#include "gpmap/gp/non_stationary_kernel.h"
#include "gpmap/gp/observation.h"
#include "gpmap/gp/optimizer.h"

namespace gpmap {

// map.non_stationary: off by default (tests/bench/README.md has the measurements).
struct NonStationaryMapOptions {
  bool enabled = false;
  int support_per_side = 3;          // support points on a support_per_side^2 grid per tile
  double prior_variance = 0.5;       // of the log-length offsets (the length process's sf2)
  double correlation_length = 0.75;  // metres: the length process's squared-exponential ell
  double process_noise = 0.01;       // s_l^2 of the length process
  double max_log_offset = 0.7;       // learned offsets stay within +-this (ell0 / 2 .. 2 ell0)
  int min_observations = 30;         // a tile learns a field only with this many kept
  int max_observations = 200;        // observations sampled per tile for learning
  int max_evaluations = 60;          // objective evaluations per tile

  absl::Status Validate() const;
};

// The length process of the tile with lower-left corner (min_x, min_y) and side `side`: support
// points at the centres of a support_per_side^2 grid of cells, squared-exponential kernel,
// prior mean base_log_length, latent values base_log_length + offsets (support_per_side^2 of
// them; an empty vector means zeros).
LengthScaleProcess TileLengthScaleProcess(const NonStationaryMapOptions& options, double min_x,
                                          double min_y, double side, double base_log_length,
                                          const Eigen::VectorXd& offsets);

// The NonStationaryKernel of a tile over `base` (isotropic; its ell is ell0). Errors:
// NonStationaryKernel::Create()'s, kInvalidArgument for a base that is not isotropic.
absl::StatusOr<std::unique_ptr<NonStationaryKernel>> MakeTileKernel(
    const StationaryKernel& base, const NonStationaryMapOptions& options, double min_x,
    double min_y, double side, const Eigen::VectorXd& offsets);

// Cost(offsets) = -(log p(y | X, ell) + log N(lambda; mu, K_l + s_l^2 I)) over a tile's point
// observations, with the base kernel's sf2 and the given noise variances fixed.
class TileLengthScaleObjective : public Objective {
 public:
  // `observations` must be points (segments are refused by the map for non-stationary use);
  // negative noise variances take `default_noise`. `process` as from TileLengthScaleProcess.
  TileLengthScaleObjective(const StationaryKernel& base, const LengthScaleProcess& process,
                           const Observations& observations, double default_noise);

  int dimension() const override { return static_cast<int>(prior_factor_.rows()); }
  // NaN if the covariance cannot be factorised.
  double Evaluate(const Eigen::VectorXd& offsets, Eigen::VectorXd* gradient) override;

 private:
  std::unique_ptr<StationaryKernel> base_;
  double base_log_length_;
  Eigen::Matrix2Xd points_;
  Eigen::VectorXd targets_;
  Eigen::VectorXd noise_;
  Eigen::MatrixXd weights_;       // n x m: w(x_i)^T
  Eigen::MatrixXd prior_factor_;  // lower Cholesky factor of K_l + s_l^2 I
  double prior_log_determinant_ = 0.0;
};

}  // namespace gpmap

#endif  // GPMAP_MAP_LOCAL_LENGTH_SCALES_H_
