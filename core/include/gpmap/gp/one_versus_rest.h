// OneVersusRestClassifier: multi-class GP classification as C binary Laplace classifiers
// (laplace_classifier.h, logistic likelihood), class c against the rest, each with its own
// kernel parameters learned by the Laplace evidence; the C probabilities are normalised to sum
// to one. This is the construction of scikit-learn's GaussianProcessClassifier, offered beside
// Reid's method (multiclass.h) for the problems where eq 2.80 prefers a degenerate length scale
// (docs/multiclass.md has the measurements).
//
// Cost: C Laplace fits of n points (O(C n^3) per evaluation of the evidence) against Reid's one
// factorisation; use it offline, not per tile of a map.
//
// Ownership: owns its kernels and classifiers. Thread-safety: const methods may run
// concurrently; Fit() and LearnHyperparameters() must not race with anything.
#ifndef GPMAP_GP_ONE_VERSUS_REST_H_
#define GPMAP_GP_ONE_VERSUS_REST_H_

#include <Eigen/Core>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gpmap/gp/kernel.h"
#include "gpmap/gp/laplace_classifier.h"
#include "gpmap/gp/multiclass.h"
#include "gpmap/gp/optimizer.h"

namespace gpmap {

class OneVersusRestClassifier {
 public:
  // Every class starts with `prototype`'s parameters. Errors: kInvalidArgument for fewer than
  // two classes.
  static absl::StatusOr<OneVersusRestClassifier> Create(const Kernel& prototype, int num_classes,
                                                        LaplaceOptions options = Logistic());

  int num_classes() const { return num_classes_; }
  // Class c's kernel parameters (the optimiser's space) and their names, "class<c>.<name>".
  Eigen::VectorXd hyperparameters() const;
  std::vector<std::string> HyperparameterNames() const;

  // `inputs` holds one point per column; labels in [0, num_classes). Errors: kInvalidArgument
  // for mismatched sizes, labels out of range or non-finite inputs; a binary fit's error.
  absl::Status Fit(const Eigen::MatrixXd& inputs, const std::vector<int>& labels);

  // Maximises each class's Laplace evidence over its kernel parameters from the current ones
  // (the evidence has no analytic gradient here: `options.algorithm` must be derivative-free)
  // and refits. Returns one summary per class. Errors: kFailedPrecondition before Fit();
  // kInvalidArgument for a gradient-based algorithm.
  absl::StatusOr<std::vector<OptimizerSummary>> LearnHyperparameters(
      const OptimizerOptions& options);

  // Sum over classes of the Laplace approximation of log p(y_c | X).
  double ApproximateLogMarginalLikelihood() const;

  // latent: each binary classifier's latent mean; probability: p(class c) / sum over classes.
  // Errors: kFailedPrecondition before Fit(); kInvalidArgument for a wrong dimension.
  absl::StatusOr<MulticlassPrediction> Predict(const Eigen::MatrixXd& points) const;

 private:
  static LaplaceOptions Logistic() {
    LaplaceOptions options;
    options.likelihood = Likelihood::kLogistic;
    return options;
  }
  OneVersusRestClassifier(std::unique_ptr<Kernel> prototype, int num_classes,
                          LaplaceOptions options);
  absl::Status FitClass(int c);

  std::unique_ptr<Kernel> prototype_;
  int num_classes_;
  LaplaceOptions options_;
  std::vector<std::unique_ptr<Kernel>> kernels_;            // one per class
  std::vector<Observations> data_;                          // one per class, targets +-1
  std::vector<std::unique_ptr<LaplaceClassifier>> fitted_;  // one per class once fitted
};

}  // namespace gpmap

#endif  // GPMAP_GP_ONE_VERSUS_REST_H_
