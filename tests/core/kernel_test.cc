// Kernels: values against closed forms, gradients against central finite differences.
#include "gpmap/gp/kernel.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <functional>
#include <memory>
#include <numbers>
#include <random>
#include <string>

namespace gpmap {
namespace {

using Profile = StationaryKernel::Profile;
using Form = DotProductKernel::Form;

struct NamedKernel {
  std::string name;
  std::function<std::unique_ptr<Kernel>()> make;
};

LengthScale Full2() {
  Eigen::MatrixXd factor(2, 2);
  factor << 1.3, 0.0, -0.4, 0.7;
  return LengthScale::Full(factor);
}

std::vector<NamedKernel> AllKernels() {
  std::vector<NamedKernel> kernels;
  const Profile profiles[] = {Profile::kMatern1,           Profile::kMatern3,
                              Profile::kMatern5,           Profile::kSquaredExponential,
                              Profile::kRationalQuadratic, Profile::kSparse};
  const char* names[] = {"matern1", "matern3", "matern5", "se", "rq", "sparse"};
  for (int p = 0; p < 6; ++p) {
    const Profile profile = profiles[p];
    // The sparse kernel's support must cover the test points.
    const double ell = profile == Profile::kSparse ? 4.0 : 0.8;
    kernels.push_back({std::string(names[p]) + "_iso", [=] {
                         return std::make_unique<StationaryKernel>(
                             profile, 1.7, LengthScale::Isotropic(2, ell), 1.3);
                       }});
    kernels.push_back({std::string(names[p]) + "_ard", [=] {
                         return std::make_unique<StationaryKernel>(
                             profile, 0.6, LengthScale::Ard(Eigen::Vector2d(ell, 1.5 * ell)), 2.1);
                       }});
    kernels.push_back({std::string(names[p]) + "_full", [=] {
                         Eigen::MatrixXd factor(2, 2);
                         factor << 1.0 / ell, 0.0, -0.3, 0.6 / ell;
                         return std::make_unique<StationaryKernel>(profile, 1.1,
                                                                   LengthScale::Full(factor), 0.7);
                       }});
  }
  const Form forms[] = {Form::kLinear, Form::kPolynomial, Form::kNeuralNetwork};
  const char* form_names[] = {"linear", "poly", "nn"};
  for (int f = 0; f < 3; ++f) {
    const Form form = forms[f];
    kernels.push_back({std::string(form_names[f]) + "_iso", [=] {
                         return std::make_unique<DotProductKernel>(
                             form, 0.9, LengthScale::Isotropic(2, 1.4), 3, 0.8);
                       }});
    kernels.push_back({std::string(form_names[f]) + "_ard", [=] {
                         return std::make_unique<DotProductKernel>(
                             form, 1.2, LengthScale::Ard(Eigen::Vector2d(0.7, 2.0)), 2, 1.5);
                       }});
    kernels.push_back({std::string(form_names[f]) + "_full", [=] {
                         return std::make_unique<DotProductKernel>(form, 1.2, Full2(), 2, 1.5);
                       }});
  }
  kernels.push_back({"sum", [] {
                       return MakeSum(MakeMatern3(2, 1.1, 2.3),
                                      MakeSum(MakeSquaredExponential(2, 0.5, 0.4),
                                              MakeRationalQuadratic(2, 2.0, 0.3, 0.9)));
                     }});
  kernels.push_back({"product", [] {
                       return MakeProduct(MakeMatern5(2, 1.1, 2.3),
                                          std::make_unique<DotProductKernel>(
                                              Form::kLinear, 0.5, LengthScale::Isotropic(2, 2.0)));
                     }});
  return kernels;
}

class KernelGradientTest : public ::testing::TestWithParam<NamedKernel> {};

TEST_P(KernelGradientTest, MatchesCentralFiniteDifferences) {
  std::unique_ptr<Kernel> kernel = GetParam().make();
  std::mt19937 random(7);
  std::uniform_real_distribution<double> coordinate(-1.5, 1.5);
  const int p = kernel->num_parameters();
  ASSERT_EQ(static_cast<int>(kernel->ParameterNames().size()), p);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Vector2d a(coordinate(random), coordinate(random));
    const Eigen::Vector2d b(coordinate(random), coordinate(random));
    std::vector<double> gradient(p);
    const double value = kernel->EvaluateWithGradient(a.data(), b.data(), gradient.data());
    EXPECT_NEAR(value, kernel->Evaluate(a.data(), b.data()), 1e-14 * (1 + std::abs(value)));
    const Eigen::VectorXd theta = kernel->GetParameters();
    for (int q = 0; q < p; ++q) {
      const double h = 1e-6;
      Eigen::VectorXd plus = theta, minus = theta;
      plus[q] += h;
      minus[q] -= h;
      kernel->SetParameters(plus);
      const double up = kernel->Evaluate(a.data(), b.data());
      kernel->SetParameters(minus);
      const double down = kernel->Evaluate(a.data(), b.data());
      kernel->SetParameters(theta);
      const double numeric = (up - down) / (2 * h);
      EXPECT_NEAR(gradient[q], numeric, 1e-6 * (1.0 + std::abs(numeric)))
          << GetParam().name << " parameter " << kernel->ParameterNames()[q];
    }
  }
}

TEST_P(KernelGradientTest, ParametersRoundTrip) {
  std::unique_ptr<Kernel> kernel = GetParam().make();
  const Eigen::VectorXd theta = kernel->GetParameters();
  std::unique_ptr<Kernel> clone = kernel->Clone();
  Eigen::VectorXd moved = theta.array() + 0.1;
  clone->SetParameters(moved);
  EXPECT_TRUE(clone->GetParameters().isApprox(moved, 1e-12));
  EXPECT_TRUE(kernel->GetParameters().isApprox(theta, 1e-12));
}

TEST_P(KernelGradientTest, GramMatrixIsPositiveSemidefinite) {
  std::unique_ptr<Kernel> kernel = GetParam().make();
  std::mt19937 random(3);
  std::uniform_real_distribution<double> coordinate(-2.0, 2.0);
  const int n = 30;
  Eigen::MatrixXd points(2, n);
  for (int i = 0; i < n; ++i) points.col(i) << coordinate(random), coordinate(random);
  Eigen::MatrixXd gram(n, n);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j)
      gram(i, j) = kernel->Evaluate(points.col(i).data(), points.col(j).data());
  }
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> solver(gram);
  EXPECT_GT(solver.eigenvalues().minCoeff(), -1e-9 * solver.eigenvalues().maxCoeff());
}

// The block form of tr(W dK/dtheta) against the sum of EvaluateWithGradient() (itself checked
// against finite differences above) over every pair; kernels without the block form say so,
// and those are exactly the products and full metrics. Coincident points are included (the
// Matern 1 cusp) and one point sits outside the sparse kernel's support of the others.
TEST_P(KernelGradientTest, WeightedParameterGradientsEqualThePairwiseSum) {
  std::unique_ptr<Kernel> kernel = GetParam().make();
  const std::string& name = GetParam().name;
  const bool expected =
      name.find("_full") == std::string::npos && name.find("product") == std::string::npos &&
      name.find("linear") == std::string::npos && name.find("poly") == std::string::npos &&
      name.find("nn") == std::string::npos;
  ASSERT_EQ(kernel->HasWeightedParameterGradients(), expected) << name;
  if (!expected) return;
  std::mt19937 random(11);
  std::uniform_real_distribution<double> coordinate(-1.5, 1.5), weight(-1.0, 1.0);
  const int na = 9, nb = 7, p = kernel->num_parameters();
  Eigen::MatrixXd a(2, na), b(2, nb), w(na, nb);
  for (int i = 0; i < na; ++i) a.col(i) << coordinate(random), coordinate(random);
  for (int j = 0; j < nb; ++j) b.col(j) << coordinate(random), coordinate(random);
  b.col(0) = a.col(3);      // a coincident pair
  b.col(1) << 20.0, -20.0;  // beyond every support
  for (int i = 0; i < na; ++i) {
    for (int j = 0; j < nb; ++j) w(i, j) = weight(random);
  }
  std::vector<double> expected_sum(p, 0.0), pair(p);
  for (int i = 0; i < na; ++i) {
    for (int j = 0; j < nb; ++j) {
      kernel->EvaluateWithGradient(a.col(i).data(), b.col(j).data(), pair.data());
      for (int q = 0; q < p; ++q) expected_sum[q] += w(i, j) * pair[q];
    }
  }
  std::vector<double> block(p, 0.25);  // it adds to what is there
  kernel->AddWeightedParameterGradients(a, b, w, block.data());
  for (int q = 0; q < p; ++q) {
    EXPECT_NEAR(block[q] - 0.25, expected_sum[q], 1e-12 * (1.0 + std::abs(expected_sum[q])))
        << name << " parameter " << kernel->ParameterNames()[q];
  }
}

INSTANTIATE_TEST_SUITE_P(AllKernels, KernelGradientTest, ::testing::ValuesIn(AllKernels()),
                         [](const auto& info) { return info.param.name; });

TEST(KernelTest, ValuesMatchClosedForms) {
  const double r = 0.7, ell = 1.3, sf2 = 2.0;
  const Eigen::Vector2d a(0.0, 0.0), b(r, 0.0);
  const double s = r / ell;
  EXPECT_NEAR(MakeMatern1(2, ell, sf2)->Evaluate(a.data(), b.data()), sf2 * std::exp(-s), 1e-15);
  EXPECT_NEAR(MakeMatern3(2, ell, sf2)->Evaluate(a.data(), b.data()),
              sf2 * (1 + std::sqrt(3.0) * s) * std::exp(-std::sqrt(3.0) * s), 1e-15);
  EXPECT_NEAR(MakeMatern5(2, ell, sf2)->Evaluate(a.data(), b.data()),
              sf2 * (1 + std::sqrt(5.0) * s + 5.0 * s * s / 3.0) * std::exp(-std::sqrt(5.0) * s),
              1e-15);
  EXPECT_NEAR(MakeSquaredExponential(2, ell, sf2)->Evaluate(a.data(), b.data()),
              sf2 * std::exp(-0.5 * s * s), 1e-15);
  EXPECT_NEAR(MakeRationalQuadratic(2, ell, sf2, 0.8)->Evaluate(a.data(), b.data()),
              sf2 * std::pow(1 + s * s / (2 * 0.8), -0.8), 1e-15);
  const double t = 2 * std::numbers::pi * s;
  EXPECT_NEAR(MakeSparse(2, ell, sf2)->Evaluate(a.data(), b.data()),
              sf2 * ((2 + std::cos(t)) / 3 * (1 - s) + std::sin(t) / (2 * std::numbers::pi)),
              1e-15);
}

TEST(KernelTest, SparseKernelIsExactlyZeroBeyondItsLengthScale) {
  auto kernel = MakeSparse(2, 1.0, 3.0);
  const Eigen::Vector2d a(0.0, 0.0), b(1.0, 0.0), c(0.6, 0.9);
  EXPECT_EQ(kernel->Evaluate(a.data(), b.data()), 0.0);
  EXPECT_EQ(kernel->Evaluate(a.data(), c.data()), 0.0);
  EXPECT_DOUBLE_EQ(kernel->Evaluate(a.data(), a.data()), 3.0);
  // Continuous at the edge of the support.
  const Eigen::Vector2d near(0.999, 0.0);
  EXPECT_LT(kernel->Evaluate(a.data(), near.data()), 1e-6);
}

TEST(KernelTest, NegligibleDistanceIsWhereTheKernelFallsBelowRounding) {
  const Profile profiles[] = {Profile::kMatern1,           Profile::kMatern3,
                              Profile::kMatern5,           Profile::kSquaredExponential,
                              Profile::kRationalQuadratic, Profile::kSparse};
  for (Profile profile : profiles) {
    // ARD: the cutoff must respect the longest length scale.
    StationaryKernel kernel(profile, 2.5, LengthScale::Ard(Eigen::Vector2d(0.4, 1.3)), 3.0);
    const double distance = kernel.NegligibleDistance();
    ASSERT_TRUE(std::isfinite(distance));
    const Eigen::Vector2d a(0.0, 0.0), along_long(0.0, distance), along_short(distance, 0.0);
    EXPECT_LE(kernel.Evaluate(a.data(), along_long.data()), 1e-17 * 2.5) << kernel.Describe();
    EXPECT_LE(kernel.Evaluate(a.data(), along_short.data()), 1e-17 * 2.5) << kernel.Describe();
    // Not wildly conservative: at a third of it the kernel is still above rounding.
    const Eigen::Vector2d third(0.0, distance / 3);
    if (profile != Profile::kSparse) {
      EXPECT_GT(kernel.Evaluate(a.data(), third.data()), 1e-17 * 2.5) << kernel.Describe();
    }
  }
  EXPECT_FALSE(std::isfinite(
      MakeSum(MakeMatern3(2, 1, 1), std::make_unique<DotProductKernel>(
                                        Form::kLinear, 1.0, LengthScale::Isotropic(2, 1.0)))
          ->NegligibleDistance()));
  EXPECT_NEAR(
      MakeProduct(MakeMatern3(2, 1, 1), MakeSquaredExponential(2, 1, 1))->NegligibleDistance(),
      MakeSquaredExponential(2, 1, 1)->NegligibleDistance(), 1e-12);
}

TEST(KernelTest, DotProductKernelsMatchTheirDefinitions) {
  const Eigen::Vector2d a(0.3, -1.2), b(1.1, 0.4);
  const Eigen::Vector2d ell(0.7, 2.0);
  const double q = a[0] * b[0] / (ell[0] * ell[0]) + a[1] * b[1] / (ell[1] * ell[1]);
  DotProductKernel linear(Form::kLinear, 0.5, LengthScale::Ard(ell));
  EXPECT_NEAR(linear.Evaluate(a.data(), b.data()), 0.5 + q, 1e-14);
  DotProductKernel poly(Form::kPolynomial, 0.5, LengthScale::Ard(ell), 3);
  EXPECT_NEAR(poly.Evaluate(a.data(), b.data()), std::pow(0.5 + q, 3), 1e-13);
  DotProductKernel nn(Form::kNeuralNetwork, 1.5, LengthScale::Ard(ell), 2, 0.8);
  auto quad = [&](const Eigen::Vector2d& x, const Eigen::Vector2d& y) {
    return 0.8 + x[0] * y[0] / (ell[0] * ell[0]) + x[1] * y[1] / (ell[1] * ell[1]);
  };
  const double expected =
      1.5 * std::asin(2 * quad(a, b) / std::sqrt((1 + 2 * quad(a, a)) * (1 + 2 * quad(b, b))));
  EXPECT_NEAR(nn.Evaluate(a.data(), b.data()), expected, 1e-14);
}

TEST(KernelTest, FullLengthScaleEqualsArdWhenDiagonal) {
  Eigen::MatrixXd factor = Eigen::MatrixXd::Zero(2, 2);
  factor(0, 0) = 1.0 / 0.5;
  factor(1, 1) = 1.0 / 2.0;
  StationaryKernel full(Profile::kMatern3, 1.0, LengthScale::Full(factor));
  StationaryKernel ard(Profile::kMatern3, 1.0, LengthScale::Ard(Eigen::Vector2d(0.5, 2.0)));
  const Eigen::Vector2d a(0.1, 0.2), b(-0.4, 1.9);
  EXPECT_NEAR(full.Evaluate(a.data(), b.data()), ard.Evaluate(a.data(), b.data()), 1e-14);
  EXPECT_NEAR(full.CharacteristicLength(), 0.5, 1e-12);
}

TEST(KernelTest, DescribeNamesTheParameters) {
  auto kernel = MakeThesisMappingKernel(2);
  EXPECT_EQ(kernel->Describe(), "matern3(ell=1.1524,sf2=2.3134)+matern3(ell=1.7172,sf2=1.4413)");
  EXPECT_EQ(kernel->num_parameters(), 4);
}

}  // namespace
}  // namespace gpmap
