// Kernels on inner products: linear, polynomial, neural network (thesis B.1, B.5, B.6).
#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <sstream>

#include "gpmap/gp/kernel.h"

namespace gpmap {

DotProductKernel::DotProductKernel(Form form, double sf2, LengthScale length_scale, int degree,
                                   double sb2)
    : Kernel(length_scale.dimension()),
      form_(form),
      sf2_(sf2),
      length_scale_(std::move(length_scale)),
      degree_(degree),
      sb2_(sb2) {
  assert(sf2 > 0 && degree >= 1 && sb2 > 0);
}

int DotProductKernel::num_parameters() const {
  return 1 + length_scale_.num_parameters() + (form_ == Form::kNeuralNetwork ? 1 : 0);
}

Eigen::VectorXd DotProductKernel::GetParameters() const {
  Eigen::VectorXd parameters(num_parameters());
  parameters[0] = std::log(sf2_);
  length_scale_.GetParameters(parameters.data() + 1);
  if (form_ == Form::kNeuralNetwork) parameters[num_parameters() - 1] = std::log(sb2_);
  return parameters;
}

void DotProductKernel::SetParameters(const Eigen::VectorXd& parameters) {
  assert(parameters.size() == num_parameters());
  sf2_ = std::exp(parameters[0]);
  length_scale_.SetParameters(parameters.data() + 1);
  if (form_ == Form::kNeuralNetwork) sb2_ = std::exp(parameters[num_parameters() - 1]);
}

std::vector<std::string> DotProductKernel::ParameterNames() const {
  std::vector<std::string> names = {"sf2"};
  for (auto& name : length_scale_.ParameterNames()) names.push_back(std::move(name));
  if (form_ == Form::kNeuralNetwork) names.push_back("sb2");
  return names;
}

double DotProductKernel::Evaluate(const double* a, const double* b) const {
  double gradient[64];
  assert(num_parameters() <= 64);
  return EvaluateWithGradient(a, b, gradient);
}

void DotProductKernel::InputGradient(const double* a, const double* b, double* gradient) const {
  const int d = dimension();
  if (form_ == Form::kNeuralNetwork) {
    Kernel::InputGradient(a, b, gradient);
    return;
  }
  // dq/da = M b for q(a, b) = a^T M b.
  length_scale_.MetricTimes(b, gradient);
  if (form_ == Form::kPolynomial) {
    const double outer = degree_ * std::pow(sf2_ + length_scale_.Bilinear(a, b), degree_ - 1);
    for (int k = 0; k < d; ++k) gradient[k] *= outer;
  }
}

double DotProductKernel::EvaluateWithGradient(const double* a, const double* b,
                                              double* gradient) const {
  const int m = length_scale_.num_parameters();
  const double q = length_scale_.Bilinear(a, b);
  switch (form_) {
    case Form::kLinear: {
      gradient[0] = sf2_;
      length_scale_.BilinearGradient(a, b, gradient + 1);
      return sf2_ + q;
    }
    case Form::kPolynomial: {
      const double base = sf2_ + q;
      const double power = std::pow(base, degree_ - 1);
      const double outer = degree_ * power;  // d k / d base
      gradient[0] = outer * sf2_;
      length_scale_.BilinearGradient(a, b, gradient + 1);
      for (int i = 1; i <= m; ++i) gradient[i] *= outer;
      return power * base;
    }
    case Form::kNeuralNetwork: {
      const double qab = sb2_ + q;
      const double qaa = sb2_ + length_scale_.Bilinear(a, a);
      const double qbb = sb2_ + length_scale_.Bilinear(b, b);
      const double da = 1.0 + 2.0 * qaa;
      const double db = 1.0 + 2.0 * qbb;
      const double denominator = std::sqrt(da * db);
      const double z = 2.0 * qab / denominator;
      const double angle = std::asin(std::clamp(z, -1.0, 1.0));
      const double k = sf2_ * angle;
      gradient[0] = k;
      // dk/dz = sf2 / sqrt(1 - z^2); dz = 2 dqab / D - z (dqaa / da + dqbb / db).
      const double dk_dz = sf2_ / std::sqrt(std::max(1.0 - z * z, 1e-300));
      double gab[32], gaa[32], gbb[32];
      assert(m <= 32);
      length_scale_.BilinearGradient(a, b, gab);
      length_scale_.BilinearGradient(a, a, gaa);
      length_scale_.BilinearGradient(b, b, gbb);
      for (int i = 0; i < m; ++i) {
        const double dz = 2.0 * gab[i] / denominator - z * (gaa[i] / da + gbb[i] / db);
        gradient[1 + i] = dk_dz * dz;
      }
      // Through sb2 (all three Q's move by d sb2), chained through log sb2.
      const double dz_sb2 = 2.0 / denominator - z * (1.0 / da + 1.0 / db);
      gradient[1 + m] = dk_dz * dz_sb2 * sb2_;
      return k;
    }
  }
  return 0.0;
}

double DotProductKernel::CharacteristicLength() const {
  if (form_ == Form::kNeuralNetwork) return length_scale_.ShortestLength();
  return std::numeric_limits<double>::infinity();
}

std::unique_ptr<Kernel> DotProductKernel::Clone() const {
  return std::make_unique<DotProductKernel>(*this);
}

std::string DotProductKernel::Describe() const {
  std::ostringstream out;
  out.precision(10);
  const char* name = form_ == Form::kLinear ? "linear" : form_ == Form::kPolynomial ? "poly" : "nn";
  out << name << "(" << length_scale_.Describe() << ",sf2=" << sf2_;
  if (form_ == Form::kPolynomial) out << ",degree=" << degree_;
  if (form_ == Form::kNeuralNetwork) out << ",sb2=" << sb2_;
  out << ")";
  return out.str();
}

}  // namespace gpmap
