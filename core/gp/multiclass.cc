#include "gpmap/gp/multiclass.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

namespace gpmap {

absl::Status CheckLabelledInputs(const Eigen::MatrixXd& inputs, const std::vector<int>& labels,
                                 int dimension, int num_classes) {
  if (inputs.rows() != dimension) {
    return absl::InvalidArgumentError("inputs have " + std::to_string(inputs.rows()) +
                                      " rows; the kernel's dimension is " +
                                      std::to_string(dimension));
  }
  if (inputs.cols() != static_cast<Eigen::Index>(labels.size())) {
    return absl::InvalidArgumentError("one label per input column is needed");
  }
  if (labels.empty()) return absl::InvalidArgumentError("no data");
  if (!inputs.allFinite()) return absl::InvalidArgumentError("inputs must be finite");
  for (int label : labels) {
    if (label < 0 || label >= num_classes) {
      return absl::InvalidArgumentError("label " + std::to_string(label) + " outside [0, " +
                                        std::to_string(num_classes) + ")");
    }
  }
  return absl::OkStatus();
}

MulticlassGaussianProcess::MulticlassGaussianProcess(std::unique_ptr<Kernel> prototype,
                                                     int num_classes,
                                                     MulticlassCalibration calibration)
    : prototype_(std::move(prototype)), num_classes_(num_classes), calibration_(calibration) {
  class_parameters_ = prototype_->GetParameters().replicate(1, num_classes_);
  RebuildPairKernels();
}

absl::StatusOr<MulticlassGaussianProcess> MulticlassGaussianProcess::Create(
    const Kernel& prototype, int num_classes, MulticlassCalibration calibration) {
  if (num_classes < 2)
    return absl::InvalidArgumentError("a multi-class GP needs at least 2 classes");
  return MulticlassGaussianProcess(prototype.Clone(), num_classes, calibration);
}

MulticlassGaussianProcess::MulticlassGaussianProcess(const MulticlassGaussianProcess& other)
    : prototype_(other.prototype_->Clone()),
      num_classes_(other.num_classes_),
      calibration_(other.calibration_),
      softmax_scale_(other.softmax_scale_),
      class_parameters_(other.class_parameters_),
      inputs_(other.inputs_),
      labels_(other.labels_),
      covariance_(other.covariance_),
      factor_(other.factor_),
      alpha_(other.alpha_),
      targets_(other.targets_),
      fitted_(other.fitted_) {
  RebuildPairKernels();
}

MulticlassGaussianProcess& MulticlassGaussianProcess::operator=(
    const MulticlassGaussianProcess& other) {
  if (this != &other) *this = MulticlassGaussianProcess(other);
  return *this;
}

void MulticlassGaussianProcess::RebuildPairKernels() {
  pair_kernels_.clear();
  pair_kernels_.resize(static_cast<size_t>(num_classes_) * num_classes_);
  for (int a = 0; a < num_classes_; ++a) {
    for (int b = 0; b < num_classes_; ++b) {
      auto kernel = prototype_->Clone();
      kernel->SetParameters(0.5 *
                            (class_parameters_.col(a) + class_parameters_.col(b)));  // eq 2.73
      pair_kernels_[a * num_classes_ + b] = std::move(kernel);
    }
  }
}

Eigen::VectorXd MulticlassGaussianProcess::hyperparameters() const {
  return Eigen::Map<const Eigen::VectorXd>(class_parameters_.data(), class_parameters_.size());
}

std::vector<std::string> MulticlassGaussianProcess::HyperparameterNames() const {
  std::vector<std::string> names;
  const std::vector<std::string> kernel_names = prototype_->ParameterNames();
  for (int c = 0; c < num_classes_; ++c) {
    for (const std::string& name : kernel_names)
      names.push_back("class" + std::to_string(c) + "." + name);
  }
  return names;
}

absl::Status MulticlassGaussianProcess::SetHyperparameters(const Eigen::VectorXd& hyperparameters) {
  if (hyperparameters.size() != num_hyperparameters()) {
    return absl::InvalidArgumentError("expected " + std::to_string(num_hyperparameters()) +
                                      " hyperparameters, got " +
                                      std::to_string(hyperparameters.size()));
  }
  if (!hyperparameters.allFinite())
    return absl::InvalidArgumentError("hyperparameters must be finite");
  class_parameters_ = Eigen::Map<const Eigen::MatrixXd>(hyperparameters.data(),
                                                        parameters_per_class(), num_classes_);
  RebuildPairKernels();
  return fitted_ ? Refit() : absl::OkStatus();
}

absl::Status MulticlassGaussianProcess::Fit(const Eigen::MatrixXd& inputs,
                                            const std::vector<int>& labels) {
  if (absl::Status status = CheckLabelledInputs(inputs, labels, dimension(), num_classes_);
      !status.ok()) {
    return status;
  }
  // Eq 2.68-2.69: grouped by class, stable inside a class.
  std::vector<int> order(labels.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return labels[a] < labels[b]; });
  inputs_.resize(inputs.rows(), inputs.cols());
  labels_.resize(labels.size());
  for (size_t i = 0; i < order.size(); ++i) {
    inputs_.col(static_cast<Eigen::Index>(i)) = inputs.col(order[i]);
    labels_[i] = labels[order[i]];
  }
  // Eq 2.70-2.71.
  const int n = static_cast<int>(labels_.size());
  targets_.setConstant(n, num_classes_, -1.0);
  for (int i = 0; i < n; ++i) targets_(i, labels_[i]) = 1.0;
  fitted_ = true;
  absl::Status status = Refit();
  if (!status.ok()) fitted_ = false;
  return status;
}

absl::Status MulticlassGaussianProcess::Refit() {
  const int n = num_observations();
  // The data are sorted by class: K_cf is C x C blocks, each one kernel's vectorised block.
  std::vector<int> first(num_classes_ + 1, 0);
  for (int label : labels_) ++first[label + 1];
  for (int c = 0; c < num_classes_; ++c) first[c + 1] += first[c];
  Eigen::MatrixXd k_cf = Eigen::MatrixXd::Zero(n, n);
  tbb::parallel_for(0, num_classes_ * num_classes_, [&](int pair) {
    const int a = pair / num_classes_, b = pair % num_classes_;
    const int rows = first[a + 1] - first[a], columns = first[b + 1] - first[b];
    if (rows == 0 || columns == 0) return;
    PairKernel(a, b).AddBlock(inputs_.middleCols(first[a], rows),
                              inputs_.middleCols(first[b], columns),
                              k_cf.block(first[a], first[b], rows, columns));
  });
  // Eq 2.75-2.76: the off-diagonal column sums (in absolute value) join the diagonal.
  covariance_ = k_cf;
  for (int j = 0; j < n; ++j) {
    covariance_(j, j) += k_cf.col(j).cwiseAbs().sum() - std::abs(k_cf(j, j));
  }
  factor_.emplace(covariance_);
  if (factor_->info() != Eigen::Success) {
    factor_.reset();
    return absl::FailedPreconditionError("the multi-class covariance is not positive definite");
  }
  alpha_ = factor_->solve(targets_);
  softmax_scale_ = calibration_ == MulticlassCalibration::kLeaveOneOut ? FitSoftmaxScale() : 1.0;
  return absl::OkStatus();
}

absl::StatusOr<Eigen::MatrixXd> MulticlassGaussianProcess::LeaveOneOutLatent() const {
  if (!fitted_) return absl::FailedPreconditionError("Fit() first");
  // [K^-1]_ii = sum_k (L^-1)_ki^2 with K = L L^T.
  const int n = num_observations();
  const Eigen::MatrixXd inverse_factor = factor_->matrixL().solve(Eigen::MatrixXd::Identity(n, n));
  const Eigen::VectorXd inverse_diagonal = inverse_factor.colwise().squaredNorm().transpose();
  return targets_ - (alpha_.array().colwise() / inverse_diagonal.array()).matrix();
}

double MulticlassGaussianProcess::FitSoftmaxScale() const {
  const Eigen::MatrixXd latent = *LeaveOneOutLatent();
  const int n = num_observations();
  const int classes = num_classes_;
  // Smoothed targets t_ic = (n [y_i = c] + 1 / C) / (n + 1): one pseudo-observation spread over
  // the classes. The cost -sum_i sum_c t_ic log softmax(s z_i)_c is convex in s with derivative
  // sum_i (E_softmax[z_i] - sum_c t_ic z_ic): a bisection on its sign finds the minimum.
  const double own = n / (n + 1.0), spread = 1.0 / ((n + 1.0) * classes);
  Eigen::VectorXd target_mean(n);
  for (int i = 0; i < n; ++i)
    target_mean[i] = own * latent(i, labels_[i]) + spread * latent.row(i).sum();
  auto slope = [&](double s) {
    double total = 0.0;
    for (int i = 0; i < n; ++i) {
      const Eigen::ArrayXd z = latent.row(i).transpose().array();
      const Eigen::ArrayXd weight = (s * (z - z.maxCoeff())).exp();
      total += (weight * z).sum() / weight.sum() - target_mean[i];
    }
    return total;
  };
  if (slope(0.0) >= 0.0) return 0.0;  // the LOO latents carry no information: uniform
  double low = 0.0, high = 1.0;
  while (slope(high) < 0.0 && high < 1e6) {
    low = high;
    high *= 2.0;
  }
  for (int iteration = 0; iteration < 60 && high - low > 1e-9 * high; ++iteration) {
    const double middle = 0.5 * (low + high);
    (slope(middle) < 0.0 ? low : high) = middle;
  }
  return 0.5 * (low + high);
}

absl::StatusOr<Eigen::VectorXd> MulticlassGaussianProcess::LengthScaleFloor() const {
  if (!fitted_) return absl::FailedPreconditionError("Fit() first");
  const int n = num_observations();
  std::vector<double> nearest(static_cast<size_t>(n), std::numeric_limits<double>::infinity());
  tbb::parallel_for(0, n, [&](int i) {
    for (int j = 0; j < n; ++j) {
      if (j != i)
        nearest[i] = std::min(nearest[i], (inputs_.col(i) - inputs_.col(j)).squaredNorm());
    }
  });
  Eigen::VectorXd floor =
      Eigen::VectorXd::Constant(num_hyperparameters(), -std::numeric_limits<double>::infinity());
  if (n < 2) return floor;
  std::nth_element(nearest.begin(), nearest.begin() + n / 2, nearest.end());
  const double spacing = std::sqrt(nearest[n / 2]);
  if (!(spacing > 0.0) || !std::isfinite(spacing)) return floor;
  const std::vector<std::string> names = prototype_->ParameterNames();
  const int p = parameters_per_class();
  for (int k = 0; k < p; ++k) {
    const std::string& name = names[k];
    const std::string leaf =
        name.substr(name.rfind('.') == std::string::npos ? 0 : name.rfind('.') + 1);
    if (leaf != "ell" && leaf.rfind("ell[", 0) != 0) continue;
    for (int c = 0; c < num_classes_; ++c) floor[c * p + k] = std::log(spacing);
  }
  return floor;
}

absl::StatusOr<MulticlassPrediction> MulticlassGaussianProcess::Predict(
    const Eigen::MatrixXd& points) const {
  if (!fitted_) return absl::FailedPreconditionError("Fit() first");
  if (points.rows() != dimension())
    return absl::InvalidArgumentError("points of the wrong dimension");
  const int n = num_observations();
  const int m = static_cast<int>(points.cols());
  MulticlassPrediction out;
  out.latent.resize(num_classes_, m);
  tbb::parallel_for(0, m, [&](int q) {
    Eigen::VectorXd cross(n);
    for (int c = 0; c < num_classes_; ++c) {
      // The test point takes class c's parameters for the latent function of class c.
      for (int i = 0; i < n; ++i) {
        cross[i] = PairKernel(c, labels_[i]).Evaluate(points.col(q).data(), inputs_.col(i).data());
      }
      out.latent(c, q) = cross.dot(alpha_.col(c));  // eq 2.77
    }
  });
  // Eq 2.78, shifted by the column maximum for stability.
  out.probability = out.latent;
  out.label.resize(m);
  for (int q = 0; q < m; ++q) {
    Eigen::Index best = 0;
    const double top = out.latent.col(q).maxCoeff(&best);
    out.probability.col(q) = (softmax_scale_ * (out.latent.col(q).array() - top)).exp();
    out.probability.col(q) /= out.probability.col(q).sum();
    out.label[q] = static_cast<int>(best);
  }
  return out;
}

absl::StatusOr<double> MulticlassGaussianProcess::LogMarginalLikelihood(
    Eigen::VectorXd* gradient) const {
  if (!fitted_) return absl::FailedPreconditionError("Fit() first");
  const int n = num_observations();
  const int classes = num_classes_;
  const Eigen::VectorXd quadratic =
      (targets_.array() * alpha_.array()).colwise().sum().transpose();  // f^cT K^-1 f^c
  const double log_determinant = 2.0 * factor_->matrixLLT().diagonal().array().log().sum();
  double value =
      -0.5 * classes * log_determinant - 0.5 * n * classes * (std::log(2.0 * M_PI) + 1.0);
  for (int c = 0; c < classes; ++c) value -= 0.5 * n * std::log(quadratic[c] / n);
  if (gradient == nullptr) return value;

  // dL = sum_ij W_ij dK_ij with W = N/2 sum_c alpha_c alpha_c^T / (f^cT alpha_c) - C/2 K^-1.
  Eigen::MatrixXd weights = -0.5 * classes * factor_->solve(Eigen::MatrixXd::Identity(n, n));
  for (int c = 0; c < classes; ++c) {
    weights.noalias() += (0.5 * n / quadratic[c]) * alpha_.col(c) * alpha_.col(c).transpose();
  }
  const int p = parameters_per_class();
  // K_ij (i != j) moves W_ij and, through eps_j = sum_i |K_cf(i, j)|, the diagonal W_jj.
  std::vector<Eigen::MatrixXd> partial(static_cast<size_t>(n), Eigen::MatrixXd::Zero(p, classes));
  tbb::parallel_for(0, n, [&](int j) {
    Eigen::VectorXd g(p);
    Eigen::MatrixXd& out = partial[j];
    const int b = labels_[j];
    for (int i = 0; i < n; ++i) {
      const int a = labels_[i];
      const double k = PairKernel(a, b).EvaluateWithGradient(inputs_.col(i).data(),
                                                             inputs_.col(j).data(), g.data());
      const double w =
          i == j ? weights(j, j) : weights(i, j) + (k >= 0.0 ? 1.0 : -1.0) * weights(j, j);
      // theta_pair = (theta_a + theta_b) / 2.
      out.col(a) += 0.5 * w * g;
      out.col(b) += 0.5 * w * g;
    }
  });
  Eigen::MatrixXd total = Eigen::MatrixXd::Zero(p, classes);
  for (const Eigen::MatrixXd& piece : partial) total += piece;  // in order: deterministic
  *gradient = Eigen::Map<const Eigen::VectorXd>(total.data(), total.size());
  return value;
}

double MulticlassLikelihoodObjective::Evaluate(const Eigen::VectorXd& x,
                                               Eigen::VectorXd* gradient) {
  if (!gp_->SetHyperparameters(x).ok()) return std::numeric_limits<double>::quiet_NaN();
  absl::StatusOr<double> value = gp_->LogMarginalLikelihood(gradient);
  if (!value.ok()) return std::numeric_limits<double>::quiet_NaN();
  if (gradient) *gradient = -*gradient;
  return -*value;
}

absl::StatusOr<OptimizerSummary> LearnHyperparameters(MulticlassGaussianProcess* gp,
                                                      OptimizerOptions options,
                                                      Objective* objective) {
  absl::StatusOr<Eigen::VectorXd> floor = gp->LengthScaleFloor();
  if (!floor.ok()) return floor.status();
  const Eigen::VectorXd start = gp->hyperparameters();
  if (options.lower_bounds.size() == 0) {
    options.lower_bounds = *floor;
  } else if (options.lower_bounds.size() == floor->size()) {
    options.lower_bounds = options.lower_bounds.cwiseMax(*floor);
  }
  if (options.upper_bounds.size() == options.lower_bounds.size()) {
    options.upper_bounds = options.upper_bounds.cwiseMax(options.lower_bounds);
  }
  MulticlassLikelihoodObjective likelihood(gp);
  OptimizerSummary summary = Minimize(objective != nullptr ? *objective : likelihood,
                                      start.cwiseMax(options.lower_bounds), options);
  const Eigen::VectorXd result = summary.IsSolutionUsable() ? summary.x : start;
  if (absl::Status status = gp->SetHyperparameters(result); !status.ok()) {
    summary.termination_type = OptimizerTermination::kFailed;
    summary.termination =
        "the learned hyperparameters cannot be fitted: " + std::string(status.message());
    if (!gp->SetHyperparameters(start).ok()) return status;
  }
  return summary;
}

}  // namespace gpmap
