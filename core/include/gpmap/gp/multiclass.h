// MulticlassGaussianProcess: Reid's efficient multi-class GP classification (thesis section
// 2.7.1). One covariance matrix of the size of the data, whatever the number of classes C:
//
//   sorted data     labels and inputs grouped by class, y = [1..1, 2..2, ..., C..C] (eq 2.68-2.69)
//   targets         f^c_i = +1 if y_i = c, else -1, one vector per class          (eq 2.70-2.71)
//   covariance      K_cf(i, j) = k(x_i, x_j, (theta_{y_i} + theta_{y_j}) / 2)      (eq 2.73)
//                   one kernel structure for all classes, each class with its own parameter
//                   vector; across classes the parameter vectors (in the kernel's log space)
//                   are averaged
//                   K = K_cf + diag(eps), eps_j = sum_{i != j} |K_cf(i, j)| makes K diagonally
//                   dominant, hence positive definite                             (eq 2.74-2.76)
//   prediction      f^c_* = K(x_*, X) K^-1 f^c, where the test point takes class c's parameters
//                   for f^c (eq 2.77); class probabilities by softmax              (eq 2.78)
//   learning        log p(f^1..C | X) = -N/2 sum_c log(f^cT K^-1 f^c / N) - C/2 log|K|
//                   - NC/2 (log 2 pi + 1), with analytic gradients                 (eq 2.79-2.80)
//
// Two additions to the thesis, both measured against scikit-learn's GaussianProcessClassifier
// (docs/multiclass.md):
//
//   calibration     the latent values regress targets of +-1 through a K whose diagonal eq 2.76
//                   inflates, so |f^c_*| stays well below 1 and eq 2.78's softmax can never be
//                   confident (3 classes: top probability <= 0.79, typically 0.55). By default
//                   (MulticlassCalibration::kLeaveOneOut) the softmax takes a temperature s,
//                   p = softmax(s f_*), with s maximising the leave-one-out log-likelihood of
//                   the training labels (closed-form LOO latents f^c_i - [K^-1 f^c]_i /
//                   [K^-1]_ii, one pseudo-observation spread over the classes so that s stays
//                   finite on separable data). s > 0 leaves every label of eq 2.78 unchanged.
//   length floor    below the spacing of the data a class's kernel decorrelates every pair, the
//                   correction of eq 2.76 vanishes, log|K| falls and eq 2.80 rises again: a
//                   spurious optimum where that class is never predicted. LearnHyperparameters()
//                   keeps length scales at least the median nearest-neighbour distance, the
//                   finest structure the data can resolve.
//
// Ownership: owns its kernels and data. Thread-safety: const methods may run concurrently;
// Fit() and SetHyperparameters() must not race with anything.
#ifndef GPMAP_GP_MULTICLASS_H_
#define GPMAP_GP_MULTICLASS_H_

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gpmap/gp/kernel.h"
#include "gpmap/gp/optimizer.h"

namespace gpmap {

struct MulticlassPrediction {
  Eigen::MatrixXd latent;       // C x m: f^c_* (eq 2.77)
  Eigen::MatrixXd probability;  // C x m: softmax of softmax_scale() x the latent values (eq 2.78)
  std::vector<int> label;       // m: the most probable class
};

enum class MulticlassCalibration {
  kNone,         // eq 2.78 as the thesis writes it: softmax of the latent values (scale 1)
  kLeaveOneOut,  // softmax of s x the latent values, s by the leave-one-out log-likelihood
};

// The checks both multi-class classifiers make of their training data: `inputs` of `dimension`
// rows, one label per column in [0, num_classes), finite, not empty. kInvalidArgument naming
// what is wrong.
absl::Status CheckLabelledInputs(const Eigen::MatrixXd& inputs, const std::vector<int>& labels,
                                 int dimension, int num_classes);

class MulticlassGaussianProcess {
 public:
  // Every class starts with `prototype`'s parameters. Errors: kInvalidArgument for fewer than
  // two classes.
  static absl::StatusOr<MulticlassGaussianProcess> Create(
      const Kernel& prototype, int num_classes,
      MulticlassCalibration calibration = MulticlassCalibration::kLeaveOneOut);
  MulticlassGaussianProcess(const MulticlassGaussianProcess& other);
  MulticlassGaussianProcess& operator=(const MulticlassGaussianProcess& other);
  MulticlassGaussianProcess(MulticlassGaussianProcess&&) = default;
  MulticlassGaussianProcess& operator=(MulticlassGaussianProcess&&) = default;

  int num_classes() const { return num_classes_; }
  int dimension() const { return prototype_->dimension(); }
  int num_observations() const { return static_cast<int>(labels_.size()); }
  // Class c's parameters occupy [c * p, (c + 1) * p) with p = the kernel's num_parameters().
  int num_hyperparameters() const { return num_classes_ * parameters_per_class(); }
  int parameters_per_class() const { return prototype_->num_parameters(); }
  Eigen::VectorXd hyperparameters() const;
  // Names such as "class1.ell". Errors of SetHyperparameters: kInvalidArgument for a wrong size
  // or non-finite values; the refit's errors when data are present.
  std::vector<std::string> HyperparameterNames() const;
  absl::Status SetHyperparameters(const Eigen::VectorXd& hyperparameters);

  // `inputs` holds one point per column; labels in [0, num_classes). Sorts by class and
  // factorises K. Errors: kInvalidArgument for mismatched sizes, labels out of range, non-finite
  // inputs or no data; kFailedPrecondition if K cannot be factorised.
  absl::Status Fit(const Eigen::MatrixXd& inputs, const std::vector<int>& labels);

  // Errors: kFailedPrecondition before Fit(); kInvalidArgument for a wrong dimension.
  absl::StatusOr<MulticlassPrediction> Predict(const Eigen::MatrixXd& points) const;

  // Eq 2.80 at the current hyperparameters; fills d/dtheta (num_hyperparameters()) if asked.
  // Errors: kFailedPrecondition before Fit().
  absl::StatusOr<double> LogMarginalLikelihood(Eigen::VectorXd* gradient = nullptr) const;

  MulticlassCalibration calibration() const { return calibration_; }
  // The softmax temperature s of the fitted data (1 with kNone or before Fit()).
  double softmax_scale() const { return softmax_scale_; }
  // n x C leave-one-out latent values: f^c at training point i from the other n - 1 points,
  // with the diagonal of eq 2.76 held fixed. Errors: kFailedPrecondition before Fit().
  absl::StatusOr<Eigen::MatrixXd> LeaveOneOutLatent() const;

  // Lower bounds in the optimiser's space, one per hyperparameter: log(median nearest-neighbour
  // distance of the fitted inputs) for each class's isotropic or per-axis length scale
  // ("ell", "ell[i]"), -infinity for every other parameter. Errors: kFailedPrecondition before
  // Fit().
  absl::StatusOr<Eigen::VectorXd> LengthScaleFloor() const;

  // The sorted data and the matrices of eq 2.75-2.76 (for tests and diagnostics).
  const Eigen::MatrixXd& sorted_inputs() const { return inputs_; }
  const std::vector<int>& sorted_labels() const { return labels_; }
  const Eigen::MatrixXd& covariance() const { return covariance_; }

 private:
  MulticlassGaussianProcess(std::unique_ptr<Kernel> prototype, int num_classes,
                            MulticlassCalibration calibration);
  // The kernel with the parameters averaged over classes a and b.
  const Kernel& PairKernel(int a, int b) const { return *pair_kernels_[a * num_classes_ + b]; }
  void RebuildPairKernels();
  absl::Status Refit();
  // The temperature that maximises the leave-one-out log-likelihood (see the file comment).
  double FitSoftmaxScale() const;

  std::unique_ptr<Kernel> prototype_;
  int num_classes_;
  MulticlassCalibration calibration_;
  double softmax_scale_ = 1.0;
  Eigen::MatrixXd class_parameters_;                   // p x C
  std::vector<std::unique_ptr<Kernel>> pair_kernels_;  // C x C, symmetric
  Eigen::MatrixXd inputs_;                             // d x n, sorted by class
  std::vector<int> labels_;                            // sorted
  Eigen::MatrixXd covariance_;                         // K of eq 2.75
  // Present once fitted. An Eigen::LLT that never computed holds an uninitialised status, which
  // its (defaulted) copy and move would read: so there is none until there is a factor.
  std::optional<Eigen::LLT<Eigen::MatrixXd>> factor_;
  Eigen::MatrixXd alpha_;    // n x C: K^-1 f^c
  Eigen::MatrixXd targets_;  // n x C: f^c of eq 2.71
  bool fitted_ = false;
};

// Cost = -(eq 2.80), x = every class's kernel parameters. Moves the GP's hyperparameters as
// it is evaluated; a point where K cannot be factorised is a failure cost (optimizer.h).
class MulticlassLikelihoodObjective : public Objective {
 public:
  explicit MulticlassLikelihoodObjective(MulticlassGaussianProcess* gp) : gp_(gp) {}
  int dimension() const override { return gp_->num_hyperparameters(); }
  double Evaluate(const Eigen::VectorXd& x, Eigen::VectorXd* gradient) override;

 private:
  MulticlassGaussianProcess* gp_;
};

// Learns a fitted GP's hyperparameters by eq 2.80 from its current ones: `options` as given,
// with every lower bound raised to LengthScaleFloor() (and an upper bound below it raised to
// match); leaves the GP at the result. `objective` wraps eq 2.80 when the caller needs to
// observe or cancel evaluations (it must evaluate `gp`); null uses MulticlassLikelihoodObjective.
// Errors: kFailedPrecondition before Fit(); the summary says when the search itself failed.
absl::StatusOr<OptimizerSummary> LearnHyperparameters(MulticlassGaussianProcess* gp,
                                                      OptimizerOptions options,
                                                      Objective* objective = nullptr);

}  // namespace gpmap

#endif  // GPMAP_GP_MULTICLASS_H_
