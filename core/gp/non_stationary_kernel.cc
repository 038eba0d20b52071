#include "gpmap/gp/non_stationary_kernel.h"

#include <cassert>
#include <cmath>
#include <limits>
#include <sstream>

namespace gpmap {

absl::StatusOr<std::unique_ptr<NonStationaryKernel>> NonStationaryKernel::Create(
    const StationaryKernel& base, LengthScaleProcess process) {
  const int d = base.dimension();
  if (process.kernel == nullptr)
    return absl::InvalidArgumentError("the length-scale process needs a kernel");
  if (process.kernel->dimension() != d || process.support.rows() != d) {
    return absl::InvalidArgumentError(
        "the length-scale process must be over the base kernel's inputs (dimension " +
        std::to_string(d) + ")");
  }
  if (process.support.cols() < 1 || process.log_lengths.size() != process.support.cols()) {
    return absl::InvalidArgumentError("one initial log length per support point is needed");
  }
  if (!process.support.allFinite() || !process.log_lengths.allFinite() ||
      !(process.noise_variance > 0.0) || !std::isfinite(process.mean_log_length)) {
    return absl::InvalidArgumentError(
        "support, log lengths, mean and a positive noise must be finite");
  }
  auto kernel = std::unique_ptr<NonStationaryKernel>(new NonStationaryKernel(
      std::unique_ptr<StationaryKernel>(static_cast<StationaryKernel*>(base.Clone().release())),
      std::move(process)));
  if (kernel->length_factor_.info() != Eigen::Success) {
    return absl::InvalidArgumentError("the length-scale process covariance cannot be factorised");
  }
  return kernel;
}

NonStationaryKernel::NonStationaryKernel(std::unique_ptr<StationaryKernel> base,
                                         LengthScaleProcess process)
    : Kernel(base->dimension()),
      base_(std::move(base)),
      sf2_(base_->sf2()),
      support_(std::move(process.support)),
      lambda_(std::move(process.log_lengths)),
      length_kernel_(std::move(process.kernel)),
      length_noise_(process.noise_variance),
      mean_log_length_(process.mean_log_length) {
  const int m = static_cast<int>(support_.cols());
  Eigen::MatrixXd k(m, m);
  for (int i = 0; i < m; ++i) {
    for (int j = 0; j < m; ++j)
      k(i, j) = length_kernel_->Evaluate(support_.col(i).data(), support_.col(j).data());
  }
  k.diagonal().array() += length_noise_;
  length_factor_.compute(k);
  length_alpha_ = length_factor_.solve((lambda_.array() - mean_log_length_).matrix());
}

NonStationaryKernel::NonStationaryKernel(const NonStationaryKernel& other)
    : Kernel(other.dimension()),
      base_(static_cast<StationaryKernel*>(other.base_->Clone().release())),
      sf2_(other.sf2_),
      support_(other.support_),
      lambda_(other.lambda_),
      length_kernel_(other.length_kernel_->Clone()),
      length_noise_(other.length_noise_),
      mean_log_length_(other.mean_log_length_),
      length_factor_(other.length_factor_),
      length_alpha_(other.length_alpha_) {}

std::unique_ptr<Kernel> NonStationaryKernel::Clone() const {
  return std::unique_ptr<Kernel>(new NonStationaryKernel(*this));
}

double NonStationaryKernel::LogLength(const double* x, Eigen::VectorXd* weights) const {
  const int m = num_support_points();
  Eigen::VectorXd cross(m);
  for (int k = 0; k < m; ++k) cross[k] = length_kernel_->Evaluate(x, support_.col(k).data());
  if (weights != nullptr) *weights = length_factor_.solve(cross);
  return mean_log_length_ + cross.dot(length_alpha_);
}

double NonStationaryKernel::LocalLength(const double* x) const {
  return std::exp(LogLength(x, nullptr));
}

double NonStationaryKernel::LogLengthScalePrior(Eigen::VectorXd* gradient) const {
  const int m = num_support_points();
  const Eigen::VectorXd centred = lambda_.array() - mean_log_length_;
  const double log_determinant = 2.0 * length_factor_.matrixLLT().diagonal().array().log().sum();
  if (gradient != nullptr) *gradient = -length_alpha_;
  return -0.5 * centred.dot(length_alpha_) - 0.5 * log_determinant - 0.5 * m * std::log(2.0 * M_PI);
}

Eigen::VectorXd NonStationaryKernel::GetParameters() const {
  Eigen::VectorXd parameters(num_parameters());
  parameters[0] = std::log(sf2_);
  parameters.tail(num_support_points()) = lambda_;
  return parameters;
}

void NonStationaryKernel::SetParameters(const Eigen::VectorXd& parameters) {
  assert(parameters.size() == num_parameters());
  sf2_ = std::exp(parameters[0]);
  lambda_ = parameters.tail(num_support_points());
  length_alpha_ = length_factor_.solve((lambda_.array() - mean_log_length_).matrix());
}

std::vector<std::string> NonStationaryKernel::ParameterNames() const {
  std::vector<std::string> names = {"sf2"};
  for (int k = 0; k < num_support_points(); ++k)
    names.push_back("log_ell[" + std::to_string(k) + "]");
  return names;
}

double NonStationaryKernel::Evaluate(const double* a, const double* b) const {
  const double la = std::exp(2.0 * LogLength(a, nullptr)),
               lb = std::exp(2.0 * LogLength(b, nullptr));
  const double s = la + lb;
  double r2 = 0.0;
  for (int i = 0; i < dimension(); ++i) r2 += (a[i] - b[i]) * (a[i] - b[i]);
  double unused;
  const double prefactor = std::pow(2.0 * std::sqrt(la * lb) / s, 0.5 * dimension());
  return sf2_ * prefactor * base_->EvaluateProfile(2.0 * r2 / s, &unused);
}

double NonStationaryKernel::EvaluateWithGradient(const double* a, const double* b,
                                                 double* gradient) const {
  Eigen::VectorXd wa, wb;
  const double ua = LogLength(a, &wa), ub = LogLength(b, &wb);
  const double la = std::exp(2.0 * ua), lb = std::exp(2.0 * ub);  // ell^2
  const double s = la + lb;
  double r2 = 0.0;
  for (int i = 0; i < dimension(); ++i) r2 += (a[i] - b[i]) * (a[i] - b[i]);
  const double half_d = 0.5 * dimension();
  const double prefactor = std::pow(2.0 * std::sqrt(la * lb) / s, half_d);
  const double q = 2.0 * r2 / s;
  double dg_dq = 0.0;
  const double g = base_->EvaluateProfile(q, &dg_dq);
  const double k = sf2_ * prefactor * g;
  // d/du_a of log prefactor = d/2 (1 - 2 ell_a^2 / s); dQ/du_a = -Q 2 ell_a^2 / s.
  const double dk_dua =
      sf2_ * prefactor * (g * half_d * (1.0 - 2.0 * la / s) - dg_dq * q * 2.0 * la / s);
  const double dk_dub =
      sf2_ * prefactor * (g * half_d * (1.0 - 2.0 * lb / s) - dg_dq * q * 2.0 * lb / s);
  gradient[0] = k;  // d k / d log sf2
  const int m = num_support_points();
  for (int j = 0; j < m; ++j) gradient[1 + j] = dk_dua * wa[j] + dk_dub * wb[j];
  return k;
}

void NonStationaryKernel::AddBlock(const Eigen::Ref<const Eigen::MatrixXd>& a,
                                   const Eigen::Ref<const Eigen::MatrixXd>& b,
                                   Eigen::Ref<Eigen::MatrixXd> out) const {
  const Eigen::Index rows = a.cols(), cols = b.cols();
  if (rows == 0 || cols == 0) return;
  Eigen::ArrayXd la(rows), lb(cols);  // ell^2 per column
  for (Eigen::Index i = 0; i < rows; ++i)
    la[i] = std::exp(2.0 * LogLength(a.col(i).data(), nullptr));
  for (Eigen::Index j = 0; j < cols; ++j)
    lb[j] = std::exp(2.0 * LogLength(b.col(j).data(), nullptr));
  // Whole-block arrays, so that the profile is evaluated vectorised as the stationary kernel's:
  // s = ell_a^2 + ell_b^2, Q = 2 r^2 / s, prefactor (2 ell_a ell_b / s)^(d/2).
  Eigen::ArrayXXd sum(rows, cols), squared(rows, cols);
  for (Eigen::Index j = 0; j < cols; ++j) {
    sum.col(j) = la + lb[j];
    squared.col(j) = (a.colwise() - b.col(j)).colwise().squaredNorm().transpose().array();
  }
  Eigen::ArrayXXd prefactor = 2.0 * (la.matrix() * lb.matrix().transpose()).array().sqrt() / sum;
  if (dimension() != 2) prefactor = prefactor.pow(0.5 * dimension());
  Eigen::MatrixXd profile = Eigen::MatrixXd::Zero(rows, cols);
  base_->AddProfile(2.0 * squared / sum, profile);  // base sf2 * g(Q)
  out.array() += (sf2_ / base_->sf2()) * prefactor * profile.array();
}

double NonStationaryKernel::CharacteristicLength() const { return std::exp(lambda_.minCoeff()); }

double NonStationaryKernel::NegligibleDistance() const {
  // ell(x) interpolates the latent values and may exceed them: no safe finite bound.
  return std::numeric_limits<double>::infinity();
}

std::string NonStationaryKernel::Describe() const {
  std::ostringstream out;
  out << "nonstationary(" << base_->Describe() << ", sf2=" << sf2_
      << ", support=" << num_support_points() << " points, length process "
      << length_kernel_->Describe() << ")";
  return out.str();
}

NonStationaryObjective::NonStationaryObjective(GaussianProcess* gp) : gp_(gp) {
  assert(dynamic_cast<const NonStationaryKernel*>(&gp_->kernel()) != nullptr);
}

double NonStationaryObjective::Evaluate(const Eigen::VectorXd& x, Eigen::VectorXd* gradient) {
  if (!gp_->SetHyperparameters(x).ok()) return std::numeric_limits<double>::quiet_NaN();
  const auto& kernel = static_cast<const NonStationaryKernel&>(gp_->kernel());
  if (gradient == nullptr)
    return -(gp_->LogMarginalLikelihood() + kernel.LogLengthScalePrior(nullptr));
  Eigen::VectorXd prior_gradient;
  const double value =
      gp_->LogMarginalLikelihood(gradient) + kernel.LogLengthScalePrior(&prior_gradient);
  gradient->segment(1, prior_gradient.size()) += prior_gradient;  // lambda follows log sf2
  *gradient = -*gradient;
  return -value;
}

}  // namespace gpmap
