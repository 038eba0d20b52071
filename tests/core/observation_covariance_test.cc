// Point/segment covariances: quadrature against the SE closed forms and against an independent
// adaptive-Simpson reference, and gradients against finite differences.
#include "gpmap/gp/observation_covariance.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <functional>
#include <random>

namespace gpmap {
namespace {

// Adaptive Simpson on [a, b]: an independent reference integrator.
double AdaptiveSimpson(const std::function<double(double)>& f, double a, double b, double fa,
                       double fm, double fb, double whole, double tolerance, int depth) {
  const double m = 0.5 * (a + b);
  const double lm = 0.5 * (a + m), rm = 0.5 * (m + b);
  const double flm = f(lm), frm = f(rm);
  const double left = (m - a) / 6 * (fa + 4 * flm + fm);
  const double right = (b - m) / 6 * (fm + 4 * frm + fb);
  if (depth <= 0 || std::abs(left + right - whole) <= 15 * tolerance) {
    return left + right + (left + right - whole) / 15;
  }
  return AdaptiveSimpson(f, a, m, fa, flm, fm, left, tolerance / 2, depth - 1) +
         AdaptiveSimpson(f, m, b, fm, frm, fb, right, tolerance / 2, depth - 1);
}

double Integrate(const std::function<double(double)>& f, double tolerance) {
  // Split in 16 pieces first so narrow features are not missed.
  double sum = 0.0;
  for (int piece = 0; piece < 16; ++piece) {
    const double a = piece / 16.0, b = (piece + 1) / 16.0;
    const double fa = f(a), fm = f(0.5 * (a + b)), fb = f(b);
    sum +=
        AdaptiveSimpson(f, a, b, fa, fm, fb, (b - a) / 6 * (fa + 4 * fm + fb), tolerance / 16, 40);
  }
  return sum;
}

Eigen::Vector2d Along(const Eigen::Vector2d& s, const Eigen::Vector2d& e, double t) {
  return s + t * (e - s);
}

double ReferencePointSegment(const Kernel& k, const Eigen::Vector2d& p, const Eigen::Vector2d& s,
                             const Eigen::Vector2d& e) {
  return Integrate(
      [&](double t) {
        const Eigen::Vector2d x = Along(s, e, t);
        return k.Evaluate(p.data(), x.data());
      },
      1e-13);
}

double ReferenceSegmentSegment(const Kernel& k, const Eigen::Vector2d& s1,
                               const Eigen::Vector2d& e1, const Eigen::Vector2d& s2,
                               const Eigen::Vector2d& e2) {
  return Integrate([&](double u) { return ReferencePointSegment(k, Along(s1, e1, u), s2, e2); },
                   1e-11);
}

// Central finite difference of covariance.Matrix(all) in kernel parameter q.
Eigen::MatrixXd NumericMatrixGradient(Kernel& kernel, const ObservationCovariance& covariance,
                                      const Observations& all, int q, double h) {
  const Eigen::VectorXd theta = kernel.GetParameters();
  Eigen::VectorXd plus = theta, minus = theta;
  plus[q] += h;
  minus[q] -= h;
  kernel.SetParameters(plus);
  const Eigen::MatrixXd up = covariance.Matrix(all);
  kernel.SetParameters(minus);
  const Eigen::MatrixXd down = covariance.Matrix(all);
  kernel.SetParameters(theta);
  return (up - down) / (2 * h);
}

struct Geometry {
  Observations points{2};
  Observations segments{2};
};

Geometry MakeGeometry() {
  Geometry g;
  g.points.AddPoint(Eigen::Vector2d(0.3, 0.2), 1.0);
  g.points.AddPoint(Eigen::Vector2d(2.0, -1.0), 1.0);
  g.points.AddPoint(Eigen::Vector2d(1.0, 0.0), 1.0);  // lies on the first segment
  g.segments.AddSegment(Eigen::Vector2d(-1.0, 0.0), Eigen::Vector2d(4.0, 0.0), -1.0);
  g.segments.AddSegment(Eigen::Vector2d(0.5, -2.0), Eigen::Vector2d(1.5, 6.0), -1.0);  // crosses
  g.segments.AddSegment(Eigen::Vector2d(3.0, 3.0), Eigen::Vector2d(3.5, 3.2), -1.0);
  return g;
}

TEST(ObservationCovarianceTest, SquaredExponentialClosedFormsMatchReference) {
  auto kernel = MakeSquaredExponential(2, 0.9, 1.7);
  ObservationCovariance closed(*kernel);
  Geometry g = MakeGeometry();
  for (int i = 0; i < g.points.size(); ++i) {
    for (int j = 0; j < g.segments.size(); ++j) {
      const Eigen::Vector2d p(g.points.start(i)[0], g.points.start(i)[1]);
      const Eigen::Vector2d s(g.segments.start(j)[0], g.segments.start(j)[1]);
      const Eigen::Vector2d e(g.segments.end(j)[0], g.segments.end(j)[1]);
      const double reference = ReferencePointSegment(*kernel, p, s, e);
      EXPECT_NEAR(closed.Evaluate(g.points, i, g.segments, j), reference, 1e-12);
      EXPECT_NEAR(closed.Evaluate(g.segments, j, g.points, i), reference, 1e-12);
    }
  }
  for (int i = 0; i < g.segments.size(); ++i) {
    for (int j = 0; j < g.segments.size(); ++j) {
      const Eigen::Vector2d s1(g.segments.start(i)[0], g.segments.start(i)[1]);
      const Eigen::Vector2d e1(g.segments.end(i)[0], g.segments.end(i)[1]);
      const Eigen::Vector2d s2(g.segments.start(j)[0], g.segments.start(j)[1]);
      const Eigen::Vector2d e2(g.segments.end(j)[0], g.segments.end(j)[1]);
      EXPECT_NEAR(closed.Evaluate(g.segments, i, g.segments, j),
                  ReferenceSegmentSegment(*kernel, s1, e1, s2, e2), 1e-6)
          << i << "," << j;
    }
  }
}

TEST(ObservationCovarianceTest, QuadratureMatchesClosedFormForSquaredExponential) {
  auto kernel = MakeSquaredExponential(2, 0.6, 1.0);
  ObservationCovariance closed(*kernel);
  QuadratureOptions quadrature_only;
  quadrature_only.use_closed_forms = false;
  ObservationCovariance quadrature(*kernel, quadrature_only);
  Geometry g = MakeGeometry();
  Observations all = g.points;
  all.Append(g.segments);
  const Eigen::MatrixXd a = closed.Matrix(all);
  const Eigen::MatrixXd b = quadrature.Matrix(all);
  EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-7);
}

TEST(ObservationCovarianceTest, MaternQuadratureMatchesHighOrderReference) {
  for (auto make : {&MakeMatern1, &MakeMatern3, &MakeMatern5}) {
    auto kernel = make(2, 0.8, 1.3);
    ObservationCovariance covariance(*kernel);
    Geometry g = MakeGeometry();
    for (int i = 0; i < g.points.size(); ++i) {
      for (int j = 0; j < g.segments.size(); ++j) {
        const Eigen::Vector2d p(g.points.start(i)[0], g.points.start(i)[1]);
        const Eigen::Vector2d s(g.segments.start(j)[0], g.segments.start(j)[1]);
        const Eigen::Vector2d e(g.segments.end(j)[0], g.segments.end(j)[1]);
        const double reference = ReferencePointSegment(*kernel, p, s, e);
        EXPECT_NEAR(covariance.Evaluate(g.points, i, g.segments, j), reference,
                    1e-6 * std::abs(reference) + 1e-12)
            << kernel->Describe() << " point " << i << " segment " << j;
      }
    }
    for (int i = 0; i < g.segments.size(); ++i) {
      for (int j = i; j < g.segments.size(); ++j) {
        const Eigen::Vector2d s1(g.segments.start(i)[0], g.segments.start(i)[1]);
        const Eigen::Vector2d e1(g.segments.end(i)[0], g.segments.end(i)[1]);
        const Eigen::Vector2d s2(g.segments.start(j)[0], g.segments.start(j)[1]);
        const Eigen::Vector2d e2(g.segments.end(j)[0], g.segments.end(j)[1]);
        const double reference = ReferenceSegmentSegment(*kernel, s1, e1, s2, e2);
        EXPECT_NEAR(covariance.Evaluate(g.segments, i, g.segments, j), reference,
                    1e-5 * std::abs(reference) + 1e-10)
            << kernel->Describe() << " segments " << i << "," << j;
      }
    }
  }
}

TEST(ObservationCovarianceTest, SegmentMatrixIsSymmetricPositiveDefinite) {
  auto kernel = MakeThesisMappingKernel(2);
  ObservationCovariance covariance(*kernel);
  std::mt19937 random(11);
  std::uniform_real_distribution<double> coordinate(-5, 5);
  Observations observations(2);
  for (int i = 0; i < 60; ++i) {
    const Eigen::Vector2d s(coordinate(random), coordinate(random));
    const Eigen::Vector2d e(coordinate(random), coordinate(random));
    if (i % 2) {
      observations.AddSegment(s, e, -1.0);
    } else {
      observations.AddPoint(s, 1.0);
    }
  }
  const Eigen::MatrixXd k = covariance.Matrix(observations);
  EXPECT_EQ((k - k.transpose()).cwiseAbs().maxCoeff(), 0.0);
  // Cross() agrees (point blocks are vectorised: equal to the last bit or so), and the
  // covariance of two segments is exactly symmetric in its arguments.
  EXPECT_LT((covariance.Cross(observations, observations) - k).cwiseAbs().maxCoeff(), 1e-14);
  for (int i = 1; i < observations.size(); i += 2) {
    for (int j = 1; j < observations.size(); j += 2) {
      EXPECT_EQ(covariance.Evaluate(observations, i, observations, j),
                covariance.Evaluate(observations, j, observations, i));
    }
  }
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> solver(k);
  EXPECT_GT(solver.eigenvalues().minCoeff(), -1e-8);
}

TEST(ObservationCovarianceTest, GradientsMatchFiniteDifferences) {
  auto kernel = MakeSum(MakeMatern3(2, 1.1, 2.3), MakeSquaredExponential(2, 0.7, 0.5));
  Geometry g = MakeGeometry();
  Observations all = g.points;
  all.Append(g.segments);
  ObservationCovariance covariance(*kernel);
  const std::vector<Eigen::MatrixXd> gradients = covariance.MatrixGradients(all);
  ASSERT_EQ(static_cast<int>(gradients.size()), kernel->num_parameters());
  for (int q = 0; q < kernel->num_parameters(); ++q) {
    const Eigen::MatrixXd numeric = NumericMatrixGradient(*kernel, covariance, all, q, 1e-5);
    EXPECT_LT((gradients[q] - numeric).cwiseAbs().maxCoeff(), 1e-6) << "parameter " << q;
  }
}

// Matern 3 and 5 line integrals come from tabulated profile integrals in whitened coordinates:
// they must agree with quadrature for isotropic, ARD and full length scales, and their
// gradients must be the derivatives of the values.
TEST(ObservationCovarianceTest, TabulatedMaternAgreesWithQuadratureAndItsGradients) {
  Eigen::MatrixXd factor(2, 2);
  factor << 1.4, 0.0, -0.5, 0.9;
  std::vector<std::unique_ptr<Kernel>> kernels;
  kernels.push_back(MakeMatern3(2, 0.7, 1.3));
  // Length scales chosen so that no quadrature order sits exactly on an integer boundary (the
  // order is piecewise constant in ell, so finite differences across a change would jump).
  kernels.push_back(std::make_unique<StationaryKernel>(
      StationaryKernel::Profile::kMatern5, 0.8, LengthScale::Ard(Eigen::Vector2d(0.61, 1.7))));
  kernels.push_back(std::make_unique<StationaryKernel>(StationaryKernel::Profile::kMatern3, 2.0,
                                                       LengthScale::Full(factor)));
  Geometry g = MakeGeometry();
  Observations all = g.points;
  all.Append(g.segments);
  all.AddSegment(Eigen::Vector2d(0.2, 0.1), Eigen::Vector2d(0.25, 0.12),
                 -1.0);  // short: quadrature
  QuadratureOptions quadrature_only;
  quadrature_only.use_closed_forms = false;
  quadrature_only.nodes_per_length_scale = 30;
  quadrature_only.max_order = 512;
  for (auto& kernel : kernels) {
    ObservationCovariance tabulated(*kernel);
    ObservationCovariance reference(*kernel, quadrature_only);
    const Eigen::MatrixXd a = tabulated.Matrix(all);
    const Eigen::MatrixXd b = reference.Matrix(all);
    EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 2e-6 * kernel->Evaluate(all.start(0), all.start(0)))
        << kernel->Describe();
    const std::vector<Eigen::MatrixXd> gradients = tabulated.MatrixGradients(all);
    for (int q = 0; q < kernel->num_parameters(); ++q) {
      const Eigen::MatrixXd numeric = NumericMatrixGradient(*kernel, tabulated, all, q, 1e-6);
      EXPECT_LT((gradients[q] - numeric).cwiseAbs().maxCoeff(), 1e-6)
          << kernel->Describe() << " parameter " << q;
    }
  }
}

TEST(ObservationCovarianceTest, PairsBeyondTheNegligibleDistanceAreExactlyZero) {
  auto kernel = MakeSquaredExponential(2, 0.5, 1.0);
  ObservationCovariance covariance(*kernel);
  const double cutoff = kernel->NegligibleDistance();
  Observations o(2);
  o.AddSegment(Eigen::Vector2d(0.0, 0.0), Eigen::Vector2d(3.0, 0.0), -1.0);
  // Parallel segment just beyond the cutoff, and one crossing far along: distances measured
  // between the closest points, not the endpoints.
  o.AddSegment(Eigen::Vector2d(-5.0, cutoff * 1.01), Eigen::Vector2d(8.0, cutoff * 1.01), -1.0);
  o.AddSegment(Eigen::Vector2d(1.5, 20.0), Eigen::Vector2d(1.5, cutoff * 0.99), -1.0);
  o.AddPoint(Eigen::Vector2d(1.0, cutoff * 1.01), 1.0);
  EXPECT_EQ(covariance.Evaluate(o, 0, o, 1), 0.0);
  EXPECT_EQ(covariance.Evaluate(o, 0, o, 3), 0.0);
  EXPECT_GT(covariance.Evaluate(o, 0, o, 2), 0.0);  // its end is inside the cutoff
  std::vector<double> gradient(kernel->num_parameters(), 1.0);
  covariance.EvaluateGradient(o, 0, o, 1, gradient.data());
  EXPECT_EQ(gradient[0], 0.0);
  EXPECT_EQ(gradient[1], 0.0);
}

TEST(ObservationCovarianceTest, QuadratureOrderFollowsLengthOverLengthScale) {
  // With fewer nodes per length scale the error grows; with the default it is small even for a
  // segment 40 length scales long.
  auto kernel = MakeMatern3(2, 0.25, 1.0);
  Observations observations(2);
  observations.AddPoint(Eigen::Vector2d(3.0, 0.1), 1.0);
  observations.AddSegment(Eigen::Vector2d(0.0, 0.0), Eigen::Vector2d(10.0, 0.0), -1.0);
  const double reference = ReferencePointSegment(
      *kernel, Eigen::Vector2d(3.0, 0.1), Eigen::Vector2d(0.0, 0.0), Eigen::Vector2d(10.0, 0.0));
  // Quadrature only (Matern 3 point-segment pairs otherwise come from the profile table).
  QuadratureOptions coarse;
  coarse.nodes_per_length_scale = 0.5;
  coarse.min_order = 2;
  coarse.use_closed_forms = false;
  QuadratureOptions standard;
  standard.use_closed_forms = false;
  ObservationCovariance coarse_covariance(*kernel, coarse);
  ObservationCovariance default_covariance(*kernel, standard);
  const double coarse_error =
      std::abs(coarse_covariance.Evaluate(observations, 0, observations, 1) - reference);
  const double default_error =
      std::abs(default_covariance.Evaluate(observations, 0, observations, 1) - reference);
  EXPECT_LT(default_error, 1e-6 * reference);
  EXPECT_GT(coarse_error, 10 * default_error);
}

}  // namespace
}  // namespace gpmap
