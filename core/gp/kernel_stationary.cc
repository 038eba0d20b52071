// Stationary kernels: Matern 1/3/5, squared exponential, rational quadratic, sparse.
#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <numbers>
#include <sstream>
#include <vector>

#include "gpmap/gp/kernel.h"

namespace gpmap {
namespace {

constexpr double kSqrt3 = 1.7320508075688772;
constexpr double kSqrt5 = 2.2360679774997896;
constexpr double kTwoPi = 2.0 * std::numbers::pi;

// r^2 = |u_a - u_b|^2 between the columns of `a` and `b` in whitened coordinates u = L^T x.
// Differences are formed directly (not by expanding the square), so r^2 is exact to rounding and
// exactly 0 where two points coincide. With `per_dimension`, each coordinate's squared difference
// too (r^2 is their sum).
Eigen::ArrayXXd SquaredDistances(const LengthScale& length_scale,
                                 const Eigen::Ref<const Eigen::MatrixXd>& a,
                                 const Eigen::Ref<const Eigen::MatrixXd>& b,
                                 std::vector<Eigen::ArrayXXd>* per_dimension) {
  const int d = length_scale.dimension();
  Eigen::MatrixXd ua(d, a.cols()), ub(d, b.cols());
  for (Eigen::Index i = 0; i < a.cols(); ++i)
    length_scale.Transform(a.col(i).data(), ua.col(i).data());
  for (Eigen::Index j = 0; j < b.cols(); ++j)
    length_scale.Transform(b.col(j).data(), ub.col(j).data());
  Eigen::ArrayXXd r2 = Eigen::ArrayXXd::Zero(a.cols(), b.cols());
  for (int k = 0; k < d; ++k) {
    const Eigen::ArrayXd column = ua.row(k).transpose().array();
    if (per_dimension == nullptr) {
      for (Eigen::Index j = 0; j < b.cols(); ++j) r2.col(j) += (column - ub(k, j)).square();
      continue;
    }
    Eigen::ArrayXXd s2(a.cols(), b.cols());
    for (Eigen::Index j = 0; j < b.cols(); ++j) s2.col(j) = (column - ub(k, j)).square();
    r2 += s2;
    per_dimension->push_back(std::move(s2));
  }
  return r2;
}

const char* ProfileName(StationaryKernel::Profile profile) {
  switch (profile) {
    case StationaryKernel::Profile::kMatern1:
      return "matern1";
    case StationaryKernel::Profile::kMatern3:
      return "matern3";
    case StationaryKernel::Profile::kMatern5:
      return "matern5";
    case StationaryKernel::Profile::kSquaredExponential:
      return "se";
    case StationaryKernel::Profile::kRationalQuadratic:
      return "rq";
    case StationaryKernel::Profile::kSparse:
      return "sparse";
  }
  return "?";
}

}  // namespace

StationaryKernel::StationaryKernel(Profile profile, double sf2, LengthScale length_scale,
                                   double alpha)
    : Kernel(length_scale.dimension()),
      profile_(profile),
      sf2_(sf2),
      length_scale_(std::move(length_scale)),
      alpha_(alpha) {
  assert(sf2 > 0 && alpha > 0);
}

double StationaryKernel::EvaluateProfile(double r2, double* derivative) const {
  switch (profile_) {
    case Profile::kMatern1: {
      const double r = std::sqrt(r2);
      const double e = std::exp(-r);
      // dg/dr^2 = -exp(-r) / (2 r) is unbounded at r = 0, where every dr^2/dtheta vanishes; the
      // product is zero there, so report 0.
      *derivative = r > 0 ? -0.5 * e / r : 0.0;
      return e;
    }
    case Profile::kMatern3: {
      const double s = kSqrt3 * std::sqrt(r2);
      const double e = std::exp(-s);
      *derivative = -1.5 * e;
      return (1.0 + s) * e;
    }
    case Profile::kMatern5: {
      const double s = kSqrt5 * std::sqrt(r2);
      const double e = std::exp(-s);
      *derivative = -(5.0 / 6.0) * (1.0 + s) * e;
      return (1.0 + s + (5.0 / 3.0) * r2) * e;
    }
    case Profile::kSquaredExponential: {
      const double e = std::exp(-0.5 * r2);
      *derivative = -0.5 * e;
      return e;
    }
    case Profile::kRationalQuadratic: {
      const double base = 1.0 + r2 / (2.0 * alpha_);
      const double g = std::pow(base, -alpha_);
      *derivative = -0.5 * g / base;
      return g;
    }
    case Profile::kSparse: {
      if (r2 >= 1.0) {
        *derivative = 0.0;
        return 0.0;
      }
      const double r = std::sqrt(r2);
      const double c = std::cos(kTwoPi * r);
      const double s = std::sin(kTwoPi * r);
      if (r < 1e-6) {
        *derivative = -2.0 * std::numbers::pi * std::numbers::pi / 3.0;
      } else {
        const double dg_dr = (2.0 / 3.0) * (c - 1.0) - (kTwoPi / 3.0) * (1.0 - r) * s;
        *derivative = dg_dr / (2.0 * r);
      }
      return (2.0 + c) / 3.0 * (1.0 - r) + s / kTwoPi;
    }
  }
  return 0.0;
}

int StationaryKernel::num_parameters() const {
  return 1 + length_scale_.num_parameters() + (profile_ == Profile::kRationalQuadratic ? 1 : 0);
}

Eigen::VectorXd StationaryKernel::GetParameters() const {
  Eigen::VectorXd parameters(num_parameters());
  parameters[0] = std::log(sf2_);
  length_scale_.GetParameters(parameters.data() + 1);
  if (profile_ == Profile::kRationalQuadratic) parameters[num_parameters() - 1] = std::log(alpha_);
  return parameters;
}

void StationaryKernel::SetParameters(const Eigen::VectorXd& parameters) {
  assert(parameters.size() == num_parameters());
  sf2_ = std::exp(parameters[0]);
  length_scale_.SetParameters(parameters.data() + 1);
  if (profile_ == Profile::kRationalQuadratic) alpha_ = std::exp(parameters[num_parameters() - 1]);
}

std::vector<std::string> StationaryKernel::ParameterNames() const {
  std::vector<std::string> names = {"sf2"};
  for (auto& name : length_scale_.ParameterNames()) names.push_back(std::move(name));
  if (profile_ == Profile::kRationalQuadratic) names.push_back("alpha");
  return names;
}

double StationaryKernel::Evaluate(const double* a, const double* b) const {
  double unused;
  return sf2_ * EvaluateProfile(length_scale_.SquaredDistance(a, b), &unused);
}

void StationaryKernel::InputGradient(const double* a, const double* b, double* gradient) const {
  const int d = dimension();
  double difference[16];
  assert(d <= 16);
  bool coincide = true;
  for (int i = 0; i < d; ++i) {
    difference[i] = a[i] - b[i];
    coincide = coincide && difference[i] == 0.0;
  }
  if (coincide) {
    // The gradient of an even function at its centre (Matern 1/2's cusp included: its
    // one-sided slopes cancel).
    std::fill(gradient, gradient + d, 0.0);
    return;
  }
  double derivative;
  EvaluateProfile(length_scale_.SquaredDistance(a, b), &derivative);
  length_scale_.MetricTimes(difference, gradient);
  for (int i = 0; i < d; ++i) gradient[i] *= 2.0 * sf2_ * derivative;
}

double StationaryKernel::EvaluateWithGradient(const double* a, const double* b,
                                              double* gradient) const {
  const int d = dimension();
  double difference[16];
  assert(d <= 16);
  for (int i = 0; i < d; ++i) difference[i] = a[i] - b[i];
  const double r2 = length_scale_.SquaredDistance(a, b);
  double derivative;
  const double g = EvaluateProfile(r2, &derivative);
  const double k = sf2_ * g;
  gradient[0] = k;  // d k / d log sf2
  const int m = length_scale_.num_parameters();
  length_scale_.SquaredDistanceGradient(difference, gradient + 1);
  for (int i = 1; i <= m; ++i) gradient[i] *= sf2_ * derivative;
  if (profile_ == Profile::kRationalQuadratic) {
    // d log g / d alpha = -log(1 + z) + z / (1 + z), z = r^2 / (2 alpha); chain through log alpha.
    const double z = r2 / (2.0 * alpha_);
    gradient[m + 1] = k * alpha_ * (-std::log1p(z) + z / (1.0 + z));
  }
  return k;
}

void Kernel::InputGradient(const double*, const double*, double* gradient) const {
  std::fill(gradient, gradient + dimension(), std::numeric_limits<double>::quiet_NaN());
}

void Kernel::AddWeightedInputGradients(const double* x,
                                       const Eigen::Ref<const Eigen::MatrixXd>& points,
                                       const double* w1, const double* w2, double* sum1,
                                       double* sum2) const {
  const int d = dimension();
  double row[16];
  assert(d <= 16);
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    InputGradient(x, points.col(i).data(), row);
    for (int k = 0; k < d; ++k) {
      sum1[k] += w1[i] * row[k];
      sum2[k] += w2[i] * row[k];
    }
  }
}

void StationaryKernel::AddWeightedInputGradients(const double* x,
                                                 const Eigen::Ref<const Eigen::MatrixXd>& points,
                                                 const double* w1, const double* w2, double* sum1,
                                                 double* sum2) const {
  // dk(x, b)/dx = 2 sf2 g'(r^2) M (x - b), and M is linear: M applied once to the weighted sums
  // of the differences.
  const int d = dimension();
  double difference[16], weighted1[16] = {0.0}, weighted2[16] = {0.0};
  assert(d <= 16);
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    const double* b = points.col(i).data();
    bool coincide = true;
    for (int k = 0; k < d; ++k) {
      difference[k] = x[k] - b[k];
      coincide = coincide && difference[k] == 0.0;
    }
    if (coincide) continue;  // an even function's gradient at its centre (as InputGradient)
    double derivative;
    EvaluateProfile(length_scale_.SquaredDistance(x, b), &derivative);
    const double scale = 2.0 * sf2_ * derivative;
    const double c1 = scale * w1[i], c2 = scale * w2[i];
    for (int k = 0; k < d; ++k) {
      weighted1[k] += c1 * difference[k];
      weighted2[k] += c2 * difference[k];
    }
  }
  double metric[16];
  length_scale_.MetricTimes(weighted1, metric);
  for (int k = 0; k < d; ++k) sum1[k] += metric[k];
  length_scale_.MetricTimes(weighted2, metric);
  for (int k = 0; k < d; ++k) sum2[k] += metric[k];
}

void Kernel::AddBlock(const Eigen::Ref<const Eigen::MatrixXd>& a,
                      const Eigen::Ref<const Eigen::MatrixXd>& b,
                      Eigen::Ref<Eigen::MatrixXd> out) const {
  for (Eigen::Index j = 0; j < b.cols(); ++j) {
    for (Eigen::Index i = 0; i < a.cols(); ++i)
      out(i, j) += Evaluate(a.col(i).data(), b.col(j).data());
  }
}

void StationaryKernel::AddProfile(const Eigen::ArrayXXd& r2,
                                  Eigen::Ref<Eigen::MatrixXd> out) const {
  switch (profile_) {
    case Profile::kMatern1:
      out.array() += sf2_ * (-r2.sqrt()).exp();
      return;
    case Profile::kMatern3: {
      const Eigen::ArrayXXd s = (3.0 * r2).sqrt();
      out.array() += sf2_ * (1.0 + s) * (-s).exp();
      return;
    }
    case Profile::kMatern5: {
      const Eigen::ArrayXXd s = (5.0 * r2).sqrt();
      out.array() += sf2_ * (1.0 + s + (5.0 / 3.0) * r2) * (-s).exp();
      return;
    }
    case Profile::kSquaredExponential:
      out.array() += sf2_ * (-0.5 * r2).exp();
      return;
    case Profile::kRationalQuadratic:
      out.array() += sf2_ * (1.0 + r2 / (2.0 * alpha_)).pow(-alpha_);
      return;
    case Profile::kSparse: {
      const Eigen::ArrayXXd r = r2.min(1.0).sqrt();
      const Eigen::ArrayXXd angle = kTwoPi * r;
      out.array() += sf2_ * ((2.0 + angle.cos()) / 3.0 * (1.0 - r) + angle.sin() / kTwoPi);
      return;
    }
  }
}

void StationaryKernel::AddBlock(const Eigen::Ref<const Eigen::MatrixXd>& a,
                                const Eigen::Ref<const Eigen::MatrixXd>& b,
                                Eigen::Ref<Eigen::MatrixXd> out) const {
  AddProfile(SquaredDistances(length_scale_, a, b, nullptr), out);
}

void Kernel::AddWeightedParameterGradients(const Eigen::Ref<const Eigen::MatrixXd>&,
                                           const Eigen::Ref<const Eigen::MatrixXd>&,
                                           const Eigen::Ref<const Eigen::MatrixXd>&,
                                           double*) const {}

void StationaryKernel::AddWeightedParameterGradients(const Eigen::Ref<const Eigen::MatrixXd>& a,
                                                     const Eigen::Ref<const Eigen::MatrixXd>& b,
                                                     const Eigen::Ref<const Eigen::MatrixXd>& w,
                                                     double* gradient) const {
  if (!HasWeightedParameterGradients()) return;
  assert(w.rows() == a.cols() && w.cols() == b.cols());
  const int d = dimension();
  const bool ard = length_scale_.kind() == LengthScale::Kind::kArd;
  // With ARD (u_k = x_k / ell_k), d r^2 / d log ell_k = -2 (u_a,k - u_b,k)^2, one squared
  // difference per dimension; with one ell, -2 r^2.
  std::vector<Eigen::ArrayXXd> squared;
  const Eigen::ArrayXXd r2 = SquaredDistances(length_scale_, a, b, ard ? &squared : nullptr);
  // g(r^2) and dg/dr^2, vectorised where the profile allows, else EvaluateProfile per entry.
  Eigen::ArrayXXd g(a.cols(), b.cols()), dg(a.cols(), b.cols());
  switch (profile_) {
    case Profile::kMatern3: {
      const Eigen::ArrayXXd s = (3.0 * r2).sqrt();
      const Eigen::ArrayXXd e = (-s).exp();
      g = (1.0 + s) * e;
      dg = -1.5 * e;
      break;
    }
    case Profile::kMatern5: {
      const Eigen::ArrayXXd s = (5.0 * r2).sqrt();
      const Eigen::ArrayXXd e = (-s).exp();
      g = (1.0 + s + (5.0 / 3.0) * r2) * e;
      dg = -(5.0 / 6.0) * (1.0 + s) * e;
      break;
    }
    case Profile::kSquaredExponential:
      g = (-0.5 * r2).exp();
      dg = -0.5 * g;
      break;
    default:
      for (Eigen::Index j = 0; j < b.cols(); ++j) {
        for (Eigen::Index i = 0; i < a.cols(); ++i) g(i, j) = EvaluateProfile(r2(i, j), &dg(i, j));
      }
      break;
  }
  const Eigen::ArrayXXd weighted = w.array() * g;
  gradient[0] += sf2_ * weighted.sum();  // d k / d log sf2 = k
  const Eigen::ArrayXXd slope = w.array() * dg;
  if (ard) {
    for (int k = 0; k < d; ++k) gradient[1 + k] += -2.0 * sf2_ * (slope * squared[k]).sum();
  } else {
    gradient[1] += -2.0 * sf2_ * (slope * r2).sum();
  }
  if (profile_ == Profile::kRationalQuadratic) {
    // As EvaluateWithGradient: d k / d log alpha = k alpha (-log(1 + z) + z / (1 + z)).
    const Eigen::ArrayXXd z = r2 / (2.0 * alpha_);
    gradient[length_scale_.num_parameters() + 1] +=
        sf2_ * alpha_ * (weighted * (z / (1.0 + z) - z.log1p())).sum();
  }
}

double Kernel::NegligibleDistance() const { return std::numeric_limits<double>::infinity(); }

double StationaryKernel::NegligibleDistance() const {
  // Scaled distance r at which g(r^2) < 1e-17 (g is decreasing for all profiles but the rational
  // quadratic's heavy tail, handled in closed form).
  double r = 0.0;
  switch (profile_) {
    case Profile::kMatern1:
      r = 39.2;  // exp(-r)
      break;
    case Profile::kMatern3:
      r = 25.3;  // (1 + sqrt3 r) exp(-sqrt3 r)
      break;
    case Profile::kMatern5:
      r = 20.6;  // (1 + sqrt5 r + 5 r^2 / 3) exp(-sqrt5 r)
      break;
    case Profile::kSquaredExponential:
      r = 8.87;  // exp(-r^2 / 2)
      break;
    case Profile::kRationalQuadratic:
      // (1 + r^2 / (2 alpha))^-alpha < 1e-17  <=>  r^2 > 2 alpha (1e17^(1/alpha) - 1).
      r = std::sqrt(2.0 * alpha_ * std::expm1(17.0 * std::log(10.0) / alpha_));
      break;
    case Profile::kSparse:
      r = 1.0;  // exactly zero beyond
      break;
  }
  return r * length_scale_.LongestLength();
}

std::unique_ptr<Kernel> StationaryKernel::Clone() const {
  return std::make_unique<StationaryKernel>(*this);
}

std::string StationaryKernel::Describe() const {
  std::ostringstream out;
  out.precision(10);
  out << ProfileName(profile_) << "(" << length_scale_.Describe() << ",sf2=" << sf2_;
  if (profile_ == Profile::kRationalQuadratic) out << ",alpha=" << alpha_;
  out << ")";
  return out.str();
}

std::unique_ptr<Kernel> MakeMatern1(int dimension, double ell, double sf2) {
  return std::make_unique<StationaryKernel>(StationaryKernel::Profile::kMatern1, sf2,
                                            LengthScale::Isotropic(dimension, ell));
}
std::unique_ptr<Kernel> MakeMatern3(int dimension, double ell, double sf2) {
  return std::make_unique<StationaryKernel>(StationaryKernel::Profile::kMatern3, sf2,
                                            LengthScale::Isotropic(dimension, ell));
}
std::unique_ptr<Kernel> MakeMatern5(int dimension, double ell, double sf2) {
  return std::make_unique<StationaryKernel>(StationaryKernel::Profile::kMatern5, sf2,
                                            LengthScale::Isotropic(dimension, ell));
}
std::unique_ptr<Kernel> MakeSquaredExponential(int dimension, double ell, double sf2) {
  return std::make_unique<StationaryKernel>(StationaryKernel::Profile::kSquaredExponential, sf2,
                                            LengthScale::Isotropic(dimension, ell));
}
std::unique_ptr<Kernel> MakeRationalQuadratic(int dimension, double ell, double sf2, double alpha) {
  return std::make_unique<StationaryKernel>(StationaryKernel::Profile::kRationalQuadratic, sf2,
                                            LengthScale::Isotropic(dimension, ell), alpha);
}
std::unique_ptr<Kernel> MakeSparse(int dimension, double ell, double sf2) {
  return std::make_unique<StationaryKernel>(StationaryKernel::Profile::kSparse, sf2,
                                            LengthScale::Isotropic(dimension, ell));
}
std::unique_ptr<Kernel> MakeThesisMappingKernel(int dimension) {
  return MakeSum(MakeMatern3(dimension, 1.1524, 2.3134), MakeMatern3(dimension, 1.7172, 1.4413));
}

}  // namespace gpmap
