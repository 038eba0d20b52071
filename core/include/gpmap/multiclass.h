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
// Ownership: owns its kernels and data. Thread-safety: const methods may run concurrently;
// Fit() and SetHyperparameters() must not race with anything.
#ifndef GPMAP_MULTICLASS_H_
#define GPMAP_MULTICLASS_H_

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gpmap/kernel.h"
#include "gpmap/optimizer.h"

namespace gpmap {

struct MulticlassPrediction {
  Eigen::MatrixXd latent;       // C x m: f^c_* (eq 2.77)
  Eigen::MatrixXd probability;  // C x m: softmax of the latent values (eq 2.78)
  std::vector<int> label;       // m: the most probable class
};

class MulticlassGaussianProcess {
 public:
  // Every class starts with `prototype`'s parameters. Errors: kInvalidArgument for fewer than
  // two classes.
  static absl::StatusOr<MulticlassGaussianProcess> Create(const Kernel& prototype, int num_classes);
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

  // The sorted data and the matrices of eq 2.75-2.76 (for tests and diagnostics).
  const Eigen::MatrixXd& sorted_inputs() const { return inputs_; }
  const std::vector<int>& sorted_labels() const { return labels_; }
  const Eigen::MatrixXd& covariance() const { return covariance_; }

 private:
  MulticlassGaussianProcess(std::unique_ptr<Kernel> prototype, int num_classes);
  // The kernel with the parameters averaged over classes a and b.
  const Kernel& PairKernel(int a, int b) const { return *pair_kernels_[a * num_classes_ + b]; }
  void RebuildPairKernels();
  absl::Status Refit();

  std::unique_ptr<Kernel> prototype_;
  int num_classes_;
  Eigen::MatrixXd class_parameters_;  // p x C
  std::vector<std::unique_ptr<Kernel>> pair_kernels_;  // C x C, symmetric
  Eigen::MatrixXd inputs_;            // d x n, sorted by class
  std::vector<int> labels_;           // sorted
  Eigen::MatrixXd covariance_;        // K of eq 2.75
  // Present once fitted. An Eigen::LLT that never computed holds an uninitialised status, which
  // its (defaulted) copy and move would read: so there is none until there is a factor.
  std::optional<Eigen::LLT<Eigen::MatrixXd>> factor_;
  Eigen::MatrixXd alpha_;             // n x C: K^-1 f^c
  Eigen::MatrixXd targets_;           // n x C: f^c of eq 2.71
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

}  // namespace gpmap

#endif  // GPMAP_MULTICLASS_H_
