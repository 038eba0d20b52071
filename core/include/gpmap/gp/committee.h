// Bayesian committee machines: fusing the predictions of M GPs trained on disjoint data
// (thesis section 4.4, eq 4.11, algorithm 3).
//
//   full BCM    cov = (-(M-1) K**^-1 + sum_i cov_i^-1)^-1,
//               mean = cov (sum_i cov_i^-1 mean_i - (M-1) K**^-1 m**)        (joint over queries)
//   slim BCM    the same per query point with variances only (section 4.4.2)
//   robust BCM  Deisenroth & Ng 2015: expert i weighted by
//               beta_i = 1/2 (log prior_var - log var_i), and the prior term by (1 - sum beta_i)
//
// The prior terms use the true prior (co)variance K** of the queries, whatever the kernel's
// signal variance, and the prior mean m** (zero by default), so experts that know nothing fuse
// back to the prior exactly. Pure functions; thread-safe.
#ifndef GPMAP_GP_COMMITTEE_H_
#define GPMAP_GP_COMMITTEE_H_

#include <Eigen/Core>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "gpmap/gp/enum_names.h"
#include "gpmap/gp/gaussian_process.h"

namespace gpmap {

// Which committee fuses the experts. FusePoint() and FuseDiagonal() take any of them: for one
// point with variances only, the full BCM is the slim one (beta_i = 1), so kFull fuses there as
// kSlim does; FuseFull() is the joint form.
enum class FusionKind { kSlim, kRobust, kFull };
inline constexpr EnumName<FusionKind> kFusionKindNames[] = {
    {FusionKind::kSlim, "slim"}, {FusionKind::kRobust, "robust"}, {FusionKind::kFull, "full"}};
const char* FusionKindName(FusionKind kind);
// "slim", "robust", "full"; errors list the choices.
absl::StatusOr<FusionKind> ParseFusionKind(std::string_view name);

// One query point: fuses `count` experts' means and variances (arrays of `count`) against the
// prior (prior_variance > 0, prior_mean). With count = 0 the result is the prior.
struct FusedEstimate {
  double mean = 0.0;
  double variance = 0.0;
};
// `weights` (count of them, in [0, 1], or null for all 1) scale each expert's beta: an expert of
// weight 0 is left out and one of weight 1 counts fully, so that experts can enter a committee
// continuously.
FusedEstimate FusePoint(const double* means, const double* variances, int count,
                        double prior_variance, FusionKind kind, double prior_mean = 0.0,
                        const double* weights = nullptr);

// FusePoint() with its gradient with respect to the query point's `dimension` coordinates,
// given each expert's: mean_gradients, variance_gradients and weight_gradients hold `dimension`
// values per expert, expert after expert (weight_gradients null: the weights do not move). The
// prior variance is taken as constant (a stationary prior). Writes the fused mean's and
// variance's gradients to fused_mean_gradient and fused_variance_gradient (`dimension` each).
FusedEstimate FusePointWithGradient(const double* means, const double* variances,
                                    const double* mean_gradients, const double* variance_gradients,
                                    int count, int dimension, double prior_variance,
                                    FusionKind kind, const double* weights,
                                    const double* weight_gradients, double* fused_mean_gradient,
                                    double* fused_variance_gradient);

// Per-point fusion. Every expert's mean/variance has one entry per query; `prior_variance`
// likewise (and `prior_mean`, if not empty).
Prediction FuseDiagonal(const std::vector<Prediction>& experts,
                        const Eigen::VectorXd& prior_variance, FusionKind kind,
                        const Eigen::VectorXd& prior_mean = {});

// Full BCM; every expert must carry its full covariance. Covariances that are numerically
// singular (many close queries) are factorised with a diagonal jitter of at most 1e-6 times
// their mean diagonal. Errors: kInvalidArgument on mismatched sizes, kFailedPrecondition if a
// covariance cannot be factorised even so.
absl::StatusOr<Prediction> FuseFull(const std::vector<Prediction>& experts,
                                    const Eigen::MatrixXd& prior_covariance,
                                    const Eigen::VectorXd& prior_mean = {});

}  // namespace gpmap

#endif  // GPMAP_GP_COMMITTEE_H_
