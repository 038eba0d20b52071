#include "gpmap/gp/length_scale.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cassert>
#include <cmath>
#include <sstream>

namespace gpmap {

LengthScale LengthScale::Isotropic(int dimension, double ell) {
  assert(dimension >= 1 && ell > 0);
  LengthScale scale(Kind::kIsotropic, dimension);
  scale.ell_ = Eigen::VectorXd::Constant(1, ell);
  scale.UpdateDerived();
  return scale;
}

LengthScale LengthScale::Ard(const Eigen::VectorXd& ell) {
  assert(ell.size() >= 1 && (ell.array() > 0).all());
  LengthScale scale(Kind::kArd, static_cast<int>(ell.size()));
  scale.ell_ = ell;
  scale.UpdateDerived();
  return scale;
}

LengthScale LengthScale::Full(const Eigen::MatrixXd& lower_factor) {
  assert(lower_factor.rows() == lower_factor.cols() && lower_factor.rows() >= 1);
  assert((lower_factor.diagonal().array() > 0).all());
  LengthScale scale(Kind::kFull, static_cast<int>(lower_factor.rows()));
  scale.factor_ = lower_factor.triangularView<Eigen::Lower>();
  scale.UpdateDerived();
  return scale;
}

int LengthScale::num_parameters() const {
  switch (kind_) {
    case Kind::kIsotropic:
      return 1;
    case Kind::kArd:
      return dimension_;
    case Kind::kFull:
      return dimension_ * (dimension_ + 1) / 2;
  }
  return 0;
}

void LengthScale::GetParameters(double* parameters) const {
  if (kind_ != Kind::kFull) {
    for (int i = 0; i < ell_.size(); ++i) parameters[i] = std::log(ell_[i]);
    return;
  }
  int k = 0;
  for (int i = 0; i < dimension_; ++i) {
    for (int j = 0; j <= i; ++j) {
      parameters[k++] = (i == j) ? std::log(factor_(i, i)) : factor_(i, j);
    }
  }
}

void LengthScale::SetParameters(const double* parameters) {
  if (kind_ != Kind::kFull) {
    for (int i = 0; i < ell_.size(); ++i) ell_[i] = std::exp(parameters[i]);
  } else {
    int k = 0;
    for (int i = 0; i < dimension_; ++i) {
      for (int j = 0; j <= i; ++j) {
        factor_(i, j) = (i == j) ? std::exp(parameters[k]) : parameters[k];
        ++k;
      }
    }
  }
  UpdateDerived();
}

std::vector<std::string> LengthScale::ParameterNames() const {
  std::vector<std::string> names;
  switch (kind_) {
    case Kind::kIsotropic:
      names.push_back("ell");
      break;
    case Kind::kArd:
      for (int i = 0; i < dimension_; ++i) names.push_back("ell[" + std::to_string(i) + "]");
      break;
    case Kind::kFull:
      for (int i = 0; i < dimension_; ++i) {
        for (int j = 0; j <= i; ++j) {
          names.push_back("L[" + std::to_string(i) + "," + std::to_string(j) + "]");
        }
      }
      break;
  }
  return names;
}

void LengthScale::Transform(const double* d, double* u) const {
  switch (kind_) {
    case Kind::kIsotropic: {
      const double inverse = 1.0 / ell_[0];
      for (int i = 0; i < dimension_; ++i) u[i] = d[i] * inverse;
      return;
    }
    case Kind::kArd:
      for (int i = 0; i < dimension_; ++i) u[i] = d[i] / ell_[i];
      return;
    case Kind::kFull:
      // u_j = sum_{i >= j} L_ij d_i.
      for (int j = 0; j < dimension_; ++j) {
        double sum = 0.0;
        for (int i = j; i < dimension_; ++i) sum += factor_(i, j) * d[i];
        u[j] = sum;
      }
      return;
  }
}

void LengthScale::TransformJacobian(const double* d, double* jacobian) const {
  const int m = num_parameters();
  std::fill(jacobian, jacobian + m * dimension_, 0.0);
  switch (kind_) {
    case Kind::kIsotropic:
      for (int k = 0; k < dimension_; ++k) jacobian[k] = -d[k] / ell_[0];
      return;
    case Kind::kArd:
      for (int k = 0; k < dimension_; ++k) jacobian[k * dimension_ + k] = -d[k] / ell_[k];
      return;
    case Kind::kFull: {
      // u_j = sum_{i >= j} L_ij d_i: parameter (i, j) moves u_j only, by d_i (times L_ii on the
      // log-parameterised diagonal).
      int p = 0;
      for (int i = 0; i < dimension_; ++i) {
        for (int j = 0; j <= i; ++j) {
          jacobian[p * dimension_ + j] = (i == j) ? d[i] * factor_(i, i) : d[i];
          ++p;
        }
      }
      return;
    }
  }
}

double LengthScale::SquaredDistance(const double* a, const double* b) const {
  if (kind_ == Kind::kIsotropic) {
    double sum = 0.0;
    for (int i = 0; i < dimension_; ++i) {
      const double d = a[i] - b[i];
      sum += d * d;
    }
    return sum / (ell_[0] * ell_[0]);
  }
  if (kind_ == Kind::kArd) {
    double sum = 0.0;
    for (int i = 0; i < dimension_; ++i) {
      const double d = (a[i] - b[i]) / ell_[i];
      sum += d * d;
    }
    return sum;
  }
  double d[16];
  double u[16];
  assert(dimension_ <= 16);
  for (int i = 0; i < dimension_; ++i) d[i] = a[i] - b[i];
  Transform(d, u);
  double sum = 0.0;
  for (int i = 0; i < dimension_; ++i) sum += u[i] * u[i];
  return sum;
}

void LengthScale::MetricTimes(const double* d, double* out) const {
  switch (kind_) {
    case Kind::kIsotropic: {
      const double inverse = 1.0 / (ell_[0] * ell_[0]);
      for (int i = 0; i < dimension_; ++i) out[i] = d[i] * inverse;
      return;
    }
    case Kind::kArd:
      for (int i = 0; i < dimension_; ++i) out[i] = d[i] / (ell_[i] * ell_[i]);
      return;
    case Kind::kFull: {
      // M d = L (L^T d) = L u.
      double u[16];
      assert(dimension_ <= 16);
      Transform(d, u);
      for (int i = 0; i < dimension_; ++i) {
        double sum = 0.0;
        for (int j = 0; j <= i; ++j) sum += factor_(i, j) * u[j];
        out[i] = sum;
      }
      return;
    }
  }
}

void LengthScale::SquaredDistanceGradient(const double* d, double* gradient) const {
  switch (kind_) {
    case Kind::kIsotropic: {
      double sum = 0.0;
      for (int i = 0; i < dimension_; ++i) sum += d[i] * d[i];
      gradient[0] = -2.0 * sum / (ell_[0] * ell_[0]);
      return;
    }
    case Kind::kArd:
      for (int i = 0; i < dimension_; ++i) {
        const double scaled = d[i] / ell_[i];
        gradient[i] = -2.0 * scaled * scaled;
      }
      return;
    case Kind::kFull: {
      double u[16];
      assert(dimension_ <= 16);
      Transform(d, u);
      int k = 0;
      for (int i = 0; i < dimension_; ++i) {
        for (int j = 0; j <= i; ++j) {
          // d r^2 / d L_ij = 2 u_j d_i; chain rule through log on the diagonal.
          const double g = 2.0 * u[j] * d[i];
          gradient[k++] = (i == j) ? g * factor_(i, i) : g;
        }
      }
      return;
    }
  }
}

double LengthScale::Bilinear(const double* a, const double* b) const {
  if (kind_ != Kind::kFull) {
    double sum = 0.0;
    for (int i = 0; i < dimension_; ++i) {
      const double ell = ell_.size() == 1 ? ell_[0] : ell_[i];
      sum += a[i] * b[i] / (ell * ell);
    }
    return sum;
  }
  double ua[16];
  double ub[16];
  Transform(a, ua);
  Transform(b, ub);
  double sum = 0.0;
  for (int i = 0; i < dimension_; ++i) sum += ua[i] * ub[i];
  return sum;
}

void LengthScale::BilinearGradient(const double* a, const double* b, double* gradient) const {
  switch (kind_) {
    case Kind::kIsotropic:
      gradient[0] = -2.0 * Bilinear(a, b);
      return;
    case Kind::kArd:
      for (int i = 0; i < dimension_; ++i) gradient[i] = -2.0 * a[i] * b[i] / (ell_[i] * ell_[i]);
      return;
    case Kind::kFull: {
      double ua[16];
      double ub[16];
      Transform(a, ua);
      Transform(b, ub);
      int k = 0;
      for (int i = 0; i < dimension_; ++i) {
        for (int j = 0; j <= i; ++j) {
          const double g = a[i] * ub[j] + b[i] * ua[j];
          gradient[k++] = (i == j) ? g * factor_(i, i) : g;
        }
      }
      return;
    }
  }
}

Eigen::MatrixXd LengthScale::Matrix() const {
  switch (kind_) {
    case Kind::kIsotropic:
      return Eigen::MatrixXd::Identity(dimension_, dimension_) / (ell_[0] * ell_[0]);
    case Kind::kArd:
      return ell_.array().square().inverse().matrix().asDiagonal();
    case Kind::kFull:
      return factor_ * factor_.transpose();
  }
  return {};
}

std::string LengthScale::Describe() const {
  std::ostringstream out;
  out.precision(10);
  if (kind_ == Kind::kIsotropic) {
    out << "ell=" << ell_[0];
  } else if (kind_ == Kind::kArd) {
    out << "ell=[";
    for (int i = 0; i < dimension_; ++i) out << (i ? "," : "") << ell_[i];
    out << "]";
  } else {
    out << "L=[";
    for (int i = 0; i < dimension_; ++i) {
      for (int j = 0; j <= i; ++j) out << ((i || j) ? "," : "") << factor_(i, j);
    }
    out << "]";
  }
  return out.str();
}

void LengthScale::UpdateDerived() {
  if (kind_ == Kind::kIsotropic) {
    shortest_length_ = longest_length_ = ell_[0];
  } else if (kind_ == Kind::kArd) {
    shortest_length_ = ell_.minCoeff();
    longest_length_ = ell_.maxCoeff();
  } else {
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> solver(Matrix(), Eigen::EigenvaluesOnly);
    shortest_length_ = 1.0 / std::sqrt(solver.eigenvalues().maxCoeff());
    longest_length_ = 1.0 / std::sqrt(std::max(solver.eigenvalues().minCoeff(), 1e-300));
  }
}

}  // namespace gpmap
