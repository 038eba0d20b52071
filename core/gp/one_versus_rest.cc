#include "gpmap/gp/one_versus_rest.h"

#include <cmath>
#include <limits>
#include <utility>

namespace gpmap {
namespace {

Observations PointsAsObservations(const Eigen::MatrixXd& points) {
  Observations out(static_cast<int>(points.rows()));
  for (Eigen::Index i = 0; i < points.cols(); ++i) out.AddPoint(points.col(i).data(), 0.0);
  return out;
}

}  // namespace

OneVersusRestClassifier::OneVersusRestClassifier(std::unique_ptr<Kernel> prototype, int num_classes,
                                                 LaplaceOptions options)
    : prototype_(std::move(prototype)), num_classes_(num_classes), options_(options) {
  for (int c = 0; c < num_classes_; ++c) kernels_.push_back(prototype_->Clone());
  fitted_.resize(static_cast<size_t>(num_classes_));
}

absl::StatusOr<OneVersusRestClassifier> OneVersusRestClassifier::Create(const Kernel& prototype,
                                                                        int num_classes,
                                                                        LaplaceOptions options) {
  if (num_classes < 2)
    return absl::InvalidArgumentError("a multi-class classifier needs at least 2 classes");
  return OneVersusRestClassifier(prototype.Clone(), num_classes, options);
}

Eigen::VectorXd OneVersusRestClassifier::hyperparameters() const {
  const int p = prototype_->num_parameters();
  Eigen::VectorXd out(static_cast<Eigen::Index>(p) * num_classes_);
  for (int c = 0; c < num_classes_; ++c) out.segment(c * p, p) = kernels_[c]->GetParameters();
  return out;
}

std::vector<std::string> OneVersusRestClassifier::HyperparameterNames() const {
  std::vector<std::string> names;
  for (int c = 0; c < num_classes_; ++c) {
    for (const std::string& name : prototype_->ParameterNames()) {
      names.push_back("class" + std::to_string(c) + "." + name);
    }
  }
  return names;
}

absl::Status OneVersusRestClassifier::Fit(const Eigen::MatrixXd& inputs,
                                          const std::vector<int>& labels) {
  if (absl::Status status =
          CheckLabelledInputs(inputs, labels, prototype_->dimension(), num_classes_);
      !status.ok()) {
    return status;
  }
  data_.clear();
  for (int c = 0; c < num_classes_; ++c) {
    Observations binary(static_cast<int>(inputs.rows()));
    for (size_t i = 0; i < labels.size(); ++i) {
      binary.AddPoint(inputs.col(static_cast<Eigen::Index>(i)).data(), labels[i] == c ? 1.0 : -1.0);
    }
    data_.push_back(std::move(binary));
  }
  for (int c = 0; c < num_classes_; ++c) {
    if (absl::Status status = FitClass(c); !status.ok()) {
      data_.clear();
      return status;
    }
  }
  return absl::OkStatus();
}

absl::Status OneVersusRestClassifier::FitClass(int c) {
  auto classifier = std::make_unique<LaplaceClassifier>(kernels_[c]->Clone(), options_);
  if (absl::Status status = classifier->Fit(data_[c]); !status.ok()) return status;
  fitted_[c] = std::move(classifier);
  return absl::OkStatus();
}

absl::StatusOr<std::vector<OptimizerSummary>> OneVersusRestClassifier::LearnHyperparameters(
    const OptimizerOptions& options) {
  if (data_.empty()) return absl::FailedPreconditionError("Fit() first");
  if (absl::Status status = CheckDerivativeFree(options.algorithm, "the Laplace evidence");
      !status.ok()) {
    return status;
  }
  std::vector<OptimizerSummary> summaries;
  const int p = prototype_->num_parameters();
  for (int c = 0; c < num_classes_; ++c) {
    OptimizerOptions per_class = options;
    if (options.lower_bounds.size())
      per_class.lower_bounds = options.lower_bounds.segment(c * p, p);
    if (options.upper_bounds.size())
      per_class.upper_bounds = options.upper_bounds.segment(c * p, p);
    LaplaceEvidenceObjective evidence(*kernels_[c], options_, &data_[c]);
    OptimizerSummary summary = Minimize(evidence, kernels_[c]->GetParameters(), per_class);
    if (summary.IsSolutionUsable()) {
      const Eigen::VectorXd previous = kernels_[c]->GetParameters();
      kernels_[c]->SetParameters(summary.x);
      if (!FitClass(c).ok()) {
        kernels_[c]->SetParameters(previous);
        summary.termination_type = OptimizerTermination::kFailed;
        if (absl::Status status = FitClass(c); !status.ok()) return status;
      }
    }
    summaries.push_back(std::move(summary));
  }
  return summaries;
}

double OneVersusRestClassifier::ApproximateLogMarginalLikelihood() const {
  double total = 0.0;
  for (const auto& classifier : fitted_) {
    total += classifier ? classifier->ApproximateLogMarginalLikelihood() : std::nan("");
  }
  return total;
}

absl::StatusOr<MulticlassPrediction> OneVersusRestClassifier::Predict(
    const Eigen::MatrixXd& points) const {
  if (data_.empty()) return absl::FailedPreconditionError("Fit() first");
  if (points.rows() != prototype_->dimension())
    return absl::InvalidArgumentError("points of the wrong dimension");
  const Observations queries = PointsAsObservations(points);
  const Eigen::Index m = points.cols();
  MulticlassPrediction out;
  out.latent.resize(num_classes_, m);
  out.probability.resize(num_classes_, m);
  for (int c = 0; c < num_classes_; ++c) {
    out.latent.row(c) = fitted_[c]->PredictLatent(queries).mean.transpose();
    out.probability.row(c) = fitted_[c]->Probability(queries).transpose();
  }
  out.label.resize(static_cast<size_t>(m));
  for (Eigen::Index q = 0; q < m; ++q) {
    const double total = out.probability.col(q).sum();
    if (total > 0.0) {
      out.probability.col(q) /= total;
    } else {
      out.probability.col(q).setConstant(1.0 / num_classes_);
    }
    Eigen::Index best = 0;
    out.probability.col(q).maxCoeff(&best);
    out.label[static_cast<size_t>(q)] = static_cast<int>(best);
  }
  return out;
}

}  // namespace gpmap
