#include "gpmap/gp/gaussian_process.h"

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <cassert>
#include <cmath>
#include <numbers>

namespace gpmap {
namespace {

// Cholesky factorisation of the symmetric matrix in `matrix` (lower triangle read), in place,
// with escalating diagonal jitter. Eigen's in-place LLT overwrites only the lower triangle, so
// a failed attempt is undone from the untouched upper triangle. On success the strict upper
// triangle is zeroed and `matrix` holds L.
bool FactorInPlace(Eigen::MatrixXd& matrix, double base_jitter, int max_attempts,
                   FactorizationReport* report) {
  const Eigen::VectorXd diagonal = matrix.diagonal();
  double jitter = 0.0;
  for (int attempt = 1; attempt <= max_attempts + 1; ++attempt) {
    if (attempt > 1) {
      jitter = base_jitter * std::pow(10.0, attempt - 2);
      matrix.triangularView<Eigen::StrictlyLower>() = matrix.transpose();
      matrix.diagonal() = diagonal.array() + jitter;
    }
    Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>> llt(matrix);
    if (llt.info() == Eigen::Success && matrix.diagonal().allFinite() &&
        (matrix.diagonal().array() > 0).all()) {
      matrix.triangularView<Eigen::StrictlyUpper>().setZero();
      report->attempts = attempt;
      report->jitter = jitter;
      report->jittered_observations = jitter > 0 ? static_cast<int>(matrix.rows()) : 0;
      return true;
    }
  }
  // Leave the input as it was.
  matrix.triangularView<Eigen::StrictlyLower>() = matrix.transpose();
  matrix.diagonal() = diagonal;
  return false;
}

// B <- L^-1 B for lower-triangular L, the right-hand sides split into column blocks solved in
// parallel (Eigen's triangular solve is single-threaded).
template <class Lower>
void ParallelLowerSolveInPlace(const Lower& lower, Eigen::MatrixXd& b) {
  // One block per worker: the solve streams L from memory once per block, so more blocks than
  // cores only add memory traffic. Blocks narrower than 16 columns lose BLAS-3 efficiency.
  const int workers = std::max(1, tbb::this_task_arena::max_concurrency());
  const int kColumns = std::max<int>(16, static_cast<int>((b.cols() + workers - 1) / workers));
  const int blocks = static_cast<int>((b.cols() + kColumns - 1) / kColumns);
  if (blocks <= 1) {
    lower.solveInPlace(b);
    return;
  }
  tbb::parallel_for(0, blocks, [&](int block) {
    const int begin = block * kColumns;
    const int count = std::min<int>(kColumns, static_cast<int>(b.cols()) - begin);
    auto columns = b.middleCols(begin, count);
    lower.solveInPlace(columns);
  });
}

// The lower triangle of `l` (a lower-triangular factor) replaced by that of its inverse, by
// recursion on halves: [A 0; B C]^-1 = [A^-1 0; -C^-1 B A^-1  C^-1]. About n^3 / 3 flops, a
// third of a triangular solve against the identity, which does not know its right-hand side is
// triangular. The strict upper triangle is neither read nor written.
void InvertLowerInPlace(Eigen::Ref<Eigen::MatrixXd> l) {
  const Eigen::Index n = l.rows();
  if (n <= 48) {
    Eigen::MatrixXd inverse = Eigen::MatrixXd::Identity(n, n);
    l.triangularView<Eigen::Lower>().solveInPlace(inverse);
    l.triangularView<Eigen::Lower>() = inverse;
    return;
  }
  const Eigen::Index n1 = n / 2, n2 = n - n1;
  auto b = l.bottomLeftCorner(n2, n1);
  l.bottomRightCorner(n2, n2).triangularView<Eigen::Lower>().solveInPlace(b);  // C^-1 B
  InvertLowerInPlace(l.topLeftCorner(n1, n1));
  const Eigen::MatrixXd solved = b;
  b.noalias() = -(solved * l.topLeftCorner(n1, n1).triangularView<Eigen::Lower>());
  InvertLowerInPlace(l.bottomRightCorner(n2, n2));
}

// The lower triangle of M^T M for a lower-triangular M (its lower triangle read) written over
// M's, by recursion on halves: with M = [X 0; Y Z], M^T M = [X^T X + Y^T Y, .; Z^T Y, Z^T Z].
// About n^3 / 3 flops (LAPACK's LAUUM), against n^3 for a symmetric rank-n update.
void LowerGramInPlace(Eigen::Ref<Eigen::MatrixXd> m) {
  const Eigen::Index n = m.rows();
  if (n <= 48) {
    const Eigen::MatrixXd lower = m.triangularView<Eigen::Lower>();
    Eigen::MatrixXd gram = Eigen::MatrixXd::Zero(n, n);
    gram.selfadjointView<Eigen::Lower>().rankUpdate(lower.transpose());
    m.triangularView<Eigen::Lower>() = gram;
    return;
  }
  const Eigen::Index n1 = n / 2, n2 = n - n1;
  auto y = m.bottomLeftCorner(n2, n1);
  LowerGramInPlace(m.topLeftCorner(n1, n1));                                          // X^T X
  m.topLeftCorner(n1, n1).selfadjointView<Eigen::Lower>().rankUpdate(y.transpose());  // + Y^T Y
  const Eigen::MatrixXd y_copy = y;
  y.noalias() = m.bottomRightCorner(n2, n2).triangularView<Eigen::Lower>().transpose() * y_copy;
  LowerGramInPlace(m.bottomRightCorner(n2, n2));  // Z^T Z
}

// Up to this many query columns, Predict() solves them one vector at a time.
constexpr int kVectorSolveColumns = 4;

// Solves triangular * X = v in place for a block of query columns: a few columns, as a
// committee asks of most of its experts, by one vector solve each (the BLAS-3 solve would first
// copy all of the factor into its packed layout, which costs more than the solve itself for one
// right-hand side); more by the BLAS-3 triangular solve.
template <class Triangular>
void SolveQueryColumns(const Triangular& triangular, Eigen::MatrixXd& v) {
  if (v.cols() > kVectorSolveColumns) {
    triangular.solveInPlace(v);
    return;
  }
  Eigen::VectorXd column(v.rows());
  for (Eigen::Index j = 0; j < v.cols(); ++j) {
    column = v.col(j);
    triangular.solveInPlace(column);
    v.col(j) = column;
  }
}

}  // namespace

absl::Status GaussianProcessOptions::Validate() const {
  if (!(noise_variance >= 0.0) || !std::isfinite(noise_variance)) {
    return absl::InvalidArgumentError("noise_variance must be finite and >= 0");
  }
  if (!(initial_relative_jitter > 0.0)) {
    return absl::InvalidArgumentError("initial_relative_jitter must be > 0");
  }
  if (max_jitter_attempts < 0)
    return absl::InvalidArgumentError("max_jitter_attempts must be >= 0");
  if (prediction_block_size < 1) {
    return absl::InvalidArgumentError("prediction_block_size must be >= 1");
  }
  return absl::OkStatus();
}

GaussianProcess::GaussianProcess(std::unique_ptr<Kernel> kernel, GaussianProcessOptions options,
                                 std::unique_ptr<MeanFunction> mean)
    : kernel_(std::move(kernel)),
      options_(options),
      mean_(mean ? std::move(mean) : std::make_unique<ConstantMean>(0.0)),
      covariance_(*kernel_, options_.quadrature),
      observations_(kernel_->dimension()) {
  assert(options_.Validate().ok());
}

GaussianProcess::GaussianProcess(const GaussianProcess& other)
    : kernel_(other.kernel_->Clone()),
      options_(other.options_),
      mean_(other.mean_->Clone()),
      covariance_(*kernel_, options_.quadrature),
      observations_(other.observations_),
      factor_storage_(other.factor_storage_),
      z_(other.z_),
      noise_(other.noise_),
      resident_(other.resident_),
      report_(other.report_) {}

GaussianProcess& GaussianProcess::operator=(const GaussianProcess& other) {
  if (this == &other) return *this;
  kernel_ = other.kernel_->Clone();
  options_ = other.options_;
  mean_ = other.mean_->Clone();
  covariance_ = ObservationCovariance(*kernel_, options_.quadrature);  // borrows the new kernel
  observations_ = other.observations_;
  factor_storage_ = other.factor_storage_;
  z_ = other.z_;
  noise_ = other.noise_;
  resident_ = other.resident_;
  report_ = other.report_;
  return *this;
}

double GaussianProcess::NoiseOf(const Observations& observations, int i) const {
  const double own = observations.noise_variance(i);
  return own >= 0.0 ? own : options_.noise_variance;
}

void GaussianProcess::ReserveFactor(int n, int current) {
  if (factor_storage_.rows() >= n) return;
  const int capacity = std::max<int>(n, static_cast<int>(factor_storage_.rows() * 3 / 2) + 16);
  // Uninitialised on purpose: only the leading size() x size() block is ever read, and every
  // write path fills it completely (zeroing a large buffer costs more than the append itself).
  Eigen::MatrixXd grown(capacity, capacity);
  grown.topLeftCorner(current, current) = factor_storage_.topLeftCorner(current, current);
  factor_storage_.swap(grown);
}

void GaussianProcess::Reserve(int capacity) { ReserveFactor(capacity, size()); }

Eigen::Ref<const Eigen::MatrixXd> GaussianProcess::factor() const {
  return factor_storage_.topLeftCorner(size(), size());
}

bool GaussianProcess::FactorFromScratch(const Observations& observations, Eigen::VectorXd noise) {
  const int n = observations.size();
  Eigen::MatrixXd k = covariance_.Matrix(observations);
  const double base =
      options_.initial_relative_jitter * std::max(n > 0 ? k.diagonal().mean() : 1.0, 1e-300);
  k.diagonal() += noise;
  FactorizationReport report;
  if (n > 0 && !FactorInPlace(k, base, options_.max_jitter_attempts, &report)) return false;
  factor_storage_.swap(k);  // k now holds L; its capacity is exactly n
  resident_ = true;
  noise_ = noise.array() + report.jitter;
  const Eigen::VectorXd residual = observations.Targets() - mean_->EvaluateAll(observations);
  z_ = n > 0 ? Eigen::VectorXd(factor_storage_.triangularView<Eigen::Lower>().solve(residual))
             : Eigen::VectorXd();
  report_ = report;
  return true;
}

absl::Status GaussianProcess::Fit(const Observations& observations) {
  if (observations.dimension() != kernel_->dimension()) {
    return absl::InvalidArgumentError("observation dimension does not match the kernel");
  }
  Eigen::VectorXd noise(observations.size());
  for (int i = 0; i < observations.size(); ++i) noise[i] = NoiseOf(observations, i);
  if (!FactorFromScratch(observations, std::move(noise))) {
    return absl::FailedPreconditionError(
        "covariance matrix is not positive definite even with the largest jitter; "
        "check for duplicate observations with zero noise or invalid hyperparameters");
  }
  observations_ = observations;
  return absl::OkStatus();
}

absl::Status GaussianProcess::Append(const Observations& added) {
  if (added.dimension() != kernel_->dimension()) {
    return absl::InvalidArgumentError("observation dimension does not match the kernel");
  }
  if (added.empty()) return absl::OkStatus();
  if (size() == 0) return Fit(added);
  assert(resident_);
  const int n = size();
  const int k = added.size();
  const auto l11 = factor_storage_.topLeftCorner(n, n).triangularView<Eigen::Lower>();
  // Eq 4.8: S12 = L11^-1 K12.
  Eigen::MatrixXd s12 = covariance_.Cross(observations_, added);
  ParallelLowerSolveInPlace(l11, s12);
  // Eq 4.9: L22 = chol(K22 - S12^T S12).
  Eigen::MatrixXd k22 = covariance_.Matrix(added);
  const double base = options_.initial_relative_jitter * std::max(k22.diagonal().mean(), 1e-300);
  Eigen::VectorXd noise(k);
  for (int i = 0; i < k; ++i) noise[i] = NoiseOf(added, i);
  k22.diagonal() += noise;
  k22.selfadjointView<Eigen::Lower>().rankUpdate(s12.transpose(), -1.0);
  k22.triangularView<Eigen::StrictlyUpper>() = k22.transpose();
  FactorizationReport report;
  if (!FactorInPlace(k22, base, options_.max_jitter_attempts, &report)) {
    return absl::FailedPreconditionError(
        "appended observations make the covariance matrix singular even with the largest "
        "jitter (duplicate noise-free observations?)");
  }
  ReserveFactor(n + k, n);
  factor_storage_.block(n, 0, k, n) = s12.transpose();
  factor_storage_.block(n, n, k, k) = k22;
  factor_storage_.block(0, n, n, k).setZero();
  // z for the new block: L22^-1 (y2 - m2 - S12^T z1).
  Eigen::VectorXd residual = added.Targets() - mean_->EvaluateAll(added);
  residual.noalias() -= s12.transpose() * z_;
  k22.triangularView<Eigen::Lower>().solveInPlace(residual);
  Eigen::VectorXd z(n + k);
  z << z_, residual;
  z_.swap(z);
  Eigen::VectorXd all_noise(n + k);
  all_noise << noise_, (noise.array() + report.jitter).matrix();
  noise_.swap(all_noise);
  observations_.Append(added);
  report_ = report;
  return absl::OkStatus();
}

absl::Status GaussianProcess::AppendWhitened(const Observations& one,
                                             const Eigen::Ref<const Eigen::VectorXd>& whitened) {
  if (one.dimension() != kernel_->dimension() || one.size() != 1) {
    return absl::InvalidArgumentError(
        "AppendWhitened takes one observation of the kernel's dimension");
  }
  const int n = size();
  if (whitened.size() != n) return absl::InvalidArgumentError("whitened column has the wrong size");
  if (n == 0) return Fit(one);
  assert(resident_);
  const double prior = covariance_.Evaluate(one, 0, one, 0);
  const double noise = NoiseOf(one, 0);
  const double schur = prior + noise - whitened.squaredNorm();
  const double base = options_.initial_relative_jitter * std::max(prior, 1e-300);
  FactorizationReport report;
  double jitter = 0.0;
  for (int attempt = 1;; ++attempt) {
    if (attempt > 1) jitter = base * std::pow(10.0, attempt - 2);
    if (std::isfinite(schur) && schur + jitter > 0.0) {
      report.attempts = attempt;
      report.jitter = jitter;
      report.jittered_observations = jitter > 0.0 ? 1 : 0;
      break;
    }
    if (attempt > options_.max_jitter_attempts) {
      return absl::FailedPreconditionError(
          "appended observation makes the covariance matrix singular even with the largest "
          "jitter (a duplicate noise-free observation?)");
    }
  }
  const double l22 = std::sqrt(schur + jitter);
  ReserveFactor(n + 1, n);
  factor_storage_.block(n, 0, 1, n) = whitened.transpose();
  factor_storage_(n, n) = l22;
  factor_storage_.block(0, n, n, 1).setZero();
  const double residual = one.target(0) - mean_->EvaluateAll(one)[0] - whitened.dot(z_);
  z_.conservativeResize(n + 1);
  z_[n] = residual / l22;
  noise_.conservativeResize(n + 1);
  noise_[n] = noise + jitter;
  observations_.Append(one);
  report_ = report;
  return absl::OkStatus();
}

void GaussianProcess::RemoveLast(int count) {
  assert(count >= 0 && count <= size());
  assert(resident_);
  const int keep = size() - count;
  observations_.RemoveLast(count);
  z_.conservativeResize(keep);
  noise_.conservativeResize(keep);
  // The factor's leading block is the factor of the leading observations: nothing to redo.
  factor_storage_.block(keep, 0, count, keep + count).setZero();
}

absl::Status GaussianProcess::Refactor() {
  Observations copy = observations_;
  return Fit(copy);
}

void GaussianProcess::ReleaseFactor() {
  if (size() == 0) return;
  Eigen::MatrixXd().swap(factor_storage_);
  resident_ = false;
}

absl::Status GaussianProcess::RestoreFactor() {
  if (resident_) return absl::OkStatus();
  if (!FactorFromScratch(observations_, noise_)) {
    return absl::FailedPreconditionError(
        "the released factor cannot be rebuilt: the covariance matrix is not positive definite "
        "even with the largest jitter");
  }
  return absl::OkStatus();
}

Eigen::VectorXd GaussianProcess::GetHyperparameters() const {
  Eigen::VectorXd theta(num_hyperparameters());
  theta.head(kernel_->num_parameters()) = kernel_->GetParameters();
  theta[kernel_->num_parameters()] = std::log(options_.noise_variance);
  return theta;
}

absl::Status GaussianProcess::SetHyperparameters(const Eigen::VectorXd& theta) {
  if (theta.size() != num_hyperparameters()) {
    return absl::InvalidArgumentError("wrong number of hyperparameters");
  }
  if (!theta.allFinite()) return absl::InvalidArgumentError("hyperparameters must be finite");
  const Eigen::VectorXd previous = GetHyperparameters();
  kernel_->SetParameters(theta.head(kernel_->num_parameters()));
  options_.noise_variance = std::exp(theta[kernel_->num_parameters()]);
  absl::Status status = Refactor();
  if (!status.ok()) {
    kernel_->SetParameters(previous.head(kernel_->num_parameters()));
    options_.noise_variance = std::exp(previous[kernel_->num_parameters()]);
    Refactor().IgnoreError();
  }
  return status;
}

Prediction GaussianProcess::Predict(const Observations& queries, bool full_covariance) const {
  return PredictUsing(covariance_, queries, full_covariance);
}

Prediction GaussianProcess::Predict(const Observations& queries,
                                    const QuadratureOptions& quadrature) const {
  return PredictUsing(ObservationCovariance(*kernel_, quadrature), queries, false);
}

Prediction GaussianProcess::PredictUsing(const ObservationCovariance& covariance,
                                         const Observations& queries, bool full_covariance) const {
  assert(queries.dimension() == kernel_->dimension());
  assert(resident_);
  const int m = queries.size();
  const int n = size();
  Prediction prediction;
  prediction.mean = mean_->EvaluateAll(queries);
  prediction.variance = covariance.PriorVariances(queries);
  if (full_covariance) prediction.covariance = covariance.Matrix(queries);
  if (n == 0 || m == 0) return prediction;
  const auto lower = factor_storage_.topLeftCorner(n, n).triangularView<Eigen::Lower>();
  if (full_covariance) {
    Eigen::MatrixXd v = covariance.Cross(observations_, queries);
    lower.solveInPlace(v);
    prediction.mean.noalias() += v.transpose() * z_;
    prediction.covariance.noalias() -= v.transpose() * v;
    prediction.variance = prediction.covariance.diagonal().cwiseMax(0.0);
    return prediction;
  }
  const int block = options_.prediction_block_size;
  const int blocks = (m + block - 1) / block;
  tbb::parallel_for(0, blocks, [&](int b) {
    const int begin = b * block;
    const int count = std::min(block, m - begin);
    std::vector<int> indices(count);
    for (int i = 0; i < count; ++i) indices[i] = begin + i;
    const Observations chunk = queries.Subset(indices);
    Eigen::MatrixXd v = covariance.Cross(observations_, chunk);
    SolveQueryColumns(lower, v);
    prediction.mean.segment(begin, count).noalias() += v.transpose() * z_;
    prediction.variance.segment(begin, count) -= v.colwise().squaredNorm().transpose();
  });
  // Rounding can leave tiny negative variances where the data pin the function down.
  prediction.variance = prediction.variance.cwiseMax(0.0);
  return prediction;
}

absl::StatusOr<Prediction> GaussianProcess::PredictWithGradients(
    const Observations& queries, Eigen::MatrixXd* mean_gradient,
    Eigen::MatrixXd* variance_gradient) const {
  assert(queries.dimension() == kernel_->dimension());
  assert(resident_);
  if (!kernel_->HasInputGradient()) {
    return absl::FailedPreconditionError("the kernel " + kernel_->Describe() +
                                         " has no gradient with respect to its inputs");
  }
  for (int j = 0; j < queries.size(); ++j) {
    if (queries.is_segment(j))
      return absl::FailedPreconditionError("gradients are taken at points, not segments");
  }
  for (int i = 0; i < size(); ++i) {
    if (observations_.is_segment(i)) {
      return absl::FailedPreconditionError(
          "gradients need point observations (free space as points, not segments)");
    }
  }
  const int d = kernel_->dimension(), m = queries.size(), n = size();
  Prediction prediction;
  prediction.mean = mean_->EvaluateAll(queries);
  prediction.variance = covariance_.PriorVariances(queries);
  mean_gradient->setZero(d, m);
  variance_gradient->setZero(d, m);
  // The prior's part: dm/dx, and d k(x, x)/dx = 2 dk(a, b)/da at a = b = x (0 when stationary).
  for (int j = 0; j < m; ++j) {
    mean_->AddInputGradient(queries.start(j), mean_gradient->col(j).data());
    kernel_->InputGradient(queries.start(j), queries.start(j), variance_gradient->col(j).data());
    variance_gradient->col(j) *= 2.0;
  }
  if (n == 0 || m == 0) return prediction;
  // With k = K(X, x), G = dk/dx (n x d), alpha = K^-1 (y - m) and v = L^-1 k:
  //   mean = m + v^T z, var = k(x, x) - |v|^2, dmean/dx = G^T alpha, dvar/dx = -2 G^T L^-T v.
  const auto lower = factor_storage_.topLeftCorner(n, n).triangularView<Eigen::Lower>();
  const Eigen::VectorXd alpha = lower.transpose().solve(z_);
  // In blocks of queries, as Predict(): V = L^-1 K(X, Q) and then L^-T V by triangular solves
  // (vector solves for a few columns, BLAS-3 beyond), G per query.
  const int block = options_.prediction_block_size;
  const int blocks = (m + block - 1) / block;
  tbb::parallel_for(0, blocks, [&](int b) {
    const int begin = b * block;
    const int count = std::min(block, m - begin);
    std::vector<int> indices(count);
    for (int i = 0; i < count; ++i) indices[i] = begin + i;
    Eigen::MatrixXd v = covariance_.Cross(observations_, queries.Subset(indices));
    SolveQueryColumns(lower, v);
    prediction.mean.segment(begin, count).noalias() += v.transpose() * z_;
    prediction.variance.segment(begin, count) -= v.colwise().squaredNorm().transpose();
    SolveQueryColumns(lower.transpose(), v);  // now K^-1 K(X, Q)
    double mean_sum[16], variance_sum[16];
    assert(d <= 16);
    // The observations' points as columns (point observations: their starts).
    const Eigen::Map<const Eigen::MatrixXd> points(observations_.start(0), d, n);
    for (int j = 0; j < count; ++j) {
      const double* x = queries.start(begin + j);
      std::fill(mean_sum, mean_sum + d, 0.0);
      std::fill(variance_sum, variance_sum + d, 0.0);
      kernel_->AddWeightedInputGradients(x, points, alpha.data(), v.col(j).data(), mean_sum,
                                         variance_sum);
      for (int k = 0; k < d; ++k) {
        (*mean_gradient)(k, begin + j) += mean_sum[k];
        (*variance_gradient)(k, begin + j) -= 2.0 * variance_sum[k];
      }
    }
  });
  prediction.variance = prediction.variance.cwiseMax(0.0);
  return prediction;
}

Prediction GaussianProcess::PredictWhitened(const Observations& queries,
                                            Eigen::MatrixXd* whitened) const {
  assert(queries.dimension() == kernel_->dimension());
  const int n = size();
  Prediction prediction;
  prediction.mean = mean_->EvaluateAll(queries);
  prediction.variance = covariance_.PriorVariances(queries);
  *whitened = covariance_.Cross(observations_, queries);
  if (n == 0 || queries.empty()) return prediction;
  ParallelLowerSolveInPlace(factor_storage_.topLeftCorner(n, n).triangularView<Eigen::Lower>(),
                            *whitened);
  prediction.mean.noalias() += whitened->transpose() * z_;
  prediction.variance -= whitened->colwise().squaredNorm().transpose();
  prediction.variance = prediction.variance.cwiseMax(0.0);
  return prediction;
}

double GaussianProcess::LogMarginalLikelihood() const {
  const int n = size();
  if (n == 0) return 0.0;
  const double log_det_half = factor().diagonal().array().log().sum();
  return -0.5 * z_.squaredNorm() - log_det_half - 0.5 * n * std::log(2.0 * std::numbers::pi);
}

Eigen::VectorXd GaussianProcess::Alpha() const {
  const int n = size();
  if (n == 0) return {};
  return factor_storage_.topLeftCorner(n, n).triangularView<Eigen::Lower>().transpose().solve(z_);
}

Eigen::MatrixXd GaussianProcess::Inverse() const {
  const int n = size();
  if (n == 0) return Eigen::MatrixXd(0, 0);
  // K^-1 = L^-T L^-1 as LAPACK's POTRI forms it: L^-1 in place, then its Gram matrix in place
  // (2 n^3 / 3 flops against 2 n^3 for a solve against the identity and a product), mirrored.
  Eigen::MatrixXd inverse = factor_storage_.topLeftCorner(n, n);
  InvertLowerInPlace(inverse);
  LowerGramInPlace(inverse);
  inverse.triangularView<Eigen::StrictlyUpper>() = inverse.transpose();
  return inverse;
}

std::vector<Eigen::MatrixXd> GaussianProcess::CovarianceGradients() const {
  std::vector<Eigen::MatrixXd> gradients = covariance_.MatrixGradients(observations_);
  const int n = size();
  Eigen::MatrixXd noise = Eigen::MatrixXd::Zero(n, n);
  for (int i = 0; i < n; ++i) {
    if (observations_.noise_variance(i) < 0.0) noise(i, i) = options_.noise_variance;
  }
  gradients.push_back(std::move(noise));
  return gradients;
}

double GaussianProcess::LogMarginalLikelihood(Eigen::VectorXd* gradient) const {
  const double value = LogMarginalLikelihood();
  if (gradient == nullptr) return value;
  const int n = size();
  const int p = kernel_->num_parameters();
  gradient->setZero(p + 1);
  if (n == 0) return value;
  // d log p / d theta = 1/2 tr((alpha alpha^T - K^-1) dK/dtheta), without storing an n x n
  // gradient matrix: in vectorised blocks where the observations are points and the kernel
  // allows it, else accumulated pair by pair. Either way the partial sums are added in a fixed
  // order, so the result does not depend on how the work was scheduled.
  const Eigen::VectorXd alpha = Alpha();
  Eigen::MatrixXd w = Inverse();
  w = alpha * alpha.transpose() - w;
  if (covariance_.AddWeightedMatrixGradients(observations_, w, gradient->data())) {
    gradient->head(p) *= 0.5;
  } else {
    Eigen::MatrixXd rows = Eigen::MatrixXd::Zero(p, n);
    tbb::parallel_for(0, n, [&](int i) {
      double g[128];
      double* sum = rows.col(i).data();
      for (int j = i; j < n; ++j) {
        covariance_.EvaluateGradient(observations_, i, observations_, j, g);
        const double weight = (i == j ? 0.5 : 1.0) * w(i, j);
        for (int q = 0; q < p; ++q) sum[q] += weight * g[q];
      }
    });
    for (int i = 0; i < n; ++i) gradient->head(p) += rows.col(i);
  }
  double noise_term = 0.0;
  for (int i = 0; i < n; ++i) {
    if (observations_.noise_variance(i) < 0.0) noise_term += w(i, i);
  }
  (*gradient)[p] = 0.5 * options_.noise_variance * noise_term;
  return value;
}

}  // namespace gpmap
