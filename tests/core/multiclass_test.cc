// Reid's multi-class GP (thesis 2.7.1): the covariance of eq 2.73-2.76 against a closed form,
// the gradient of eq 2.80 against finite differences, a three-class world whose classes need
// their own length scales, and the rings-and-circles experiment of section 5.1.2.
#include "gpmap/multiclass.h"

#include <array>
#include <cmath>
#include <random>

#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>

#include "gpmap/kernel.h"
#include "gpmap/optimizer.h"

namespace gpmap {
namespace {

struct Labelled {
  Eigen::MatrixXd points;
  std::vector<int> labels;
};

template <typename Truth>
Labelled Sample(int count, double size, std::uint64_t seed, Truth truth,
                const std::function<bool(double, double)>& skip = nullptr) {
  std::mt19937_64 random(seed);
  std::uniform_real_distribution<double> uniform(0.0, size);
  Labelled out;
  std::vector<double> xy;
  while (static_cast<int>(out.labels.size()) < count) {
    const double x = uniform(random), y = uniform(random);
    if (skip && skip(x, y)) continue;
    xy.push_back(x);
    xy.push_back(y);
    out.labels.push_back(truth(x, y));
  }
  out.points = Eigen::Map<Eigen::MatrixXd>(xy.data(), 2, count);
  return out;
}

double Accuracy(const MulticlassGaussianProcess& gp, const Labelled& test) {
  auto prediction = gp.Predict(test.points);
  EXPECT_TRUE(prediction.ok());
  int right = 0;
  for (size_t i = 0; i < test.labels.size(); ++i) right += prediction->label[i] == test.labels[i] ? 1 : 0;
  return static_cast<double>(right) / test.labels.size();
}

MulticlassGaussianProcess ThreeClassGp(const std::vector<double>& ells) {
  auto gp = MulticlassGaussianProcess::Create(*MakeSquaredExponential(2, 1.0, 1.0), 3);
  EXPECT_TRUE(gp.ok());
  Eigen::VectorXd x(6);
  for (int c = 0; c < 3; ++c) x.segment(2 * c, 2) << std::log(1.0 + c), std::log(ells[c]);  // sf2, ell
  EXPECT_TRUE(gp->SetHyperparameters(x).ok());
  return std::move(*gp);
}

// L-BFGS on eq 2.80, every parameter within [0.05, 20].
OptimizerSummary LearnByEq280(MulticlassGaussianProcess* gp) {
  MulticlassLikelihoodObjective objective(gp);
  OptimizerOptions options;
  options.max_evaluations = 150;
  options.lower_bounds = Eigen::VectorXd::Constant(gp->num_hyperparameters(), std::log(0.05));
  options.upper_bounds = Eigen::VectorXd::Constant(gp->num_hyperparameters(), std::log(20.0));
  return Minimize(objective, gp->hyperparameters(), options);
}

// Regression (UBSan, in gpmapd on a map with classes): Create() returns by value, and the
// defaulted move of an unfitted GP read an Eigen::LLT that had never computed (its status
// uninitialised). Copies and moves of unfitted and fitted GPs must be clean under the sanitizer
// build and behave as the original.
TEST(MulticlassTest, RegressionUnfittedAndFittedGpsCopyAndMoveWithoutReadingAnUnsetFactor) {
  auto created = MulticlassGaussianProcess::Create(*MakeSquaredExponential(2, 1.0, 1.0), 3);
  ASSERT_TRUE(created.ok());
  MulticlassGaussianProcess moved = std::move(*created);
  MulticlassGaussianProcess copied = moved;
  MulticlassGaussianProcess assigned = ThreeClassGp({0.5, 0.5, 0.5});
  assigned = copied;
  assigned = std::move(copied);
  const Eigen::MatrixXd point = Eigen::MatrixXd::Zero(2, 1);
  EXPECT_EQ(moved.Predict(point).status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(assigned.Predict(point).status().code(), absl::StatusCode::kFailedPrecondition);
  const Labelled data = Sample(30, 4.0, 3, [](double x, double) { return x < 1.3 ? 0 : x < 2.6 ? 1 : 2; });
  ASSERT_TRUE(moved.Fit(data.points, data.labels).ok());
  MulticlassGaussianProcess fitted_copy = moved;
  MulticlassGaussianProcess fitted_moved = std::move(fitted_copy);
  auto a = moved.Predict(data.points);
  auto b = fitted_moved.Predict(data.points);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->label, b->label);
  EXPECT_LT((a->probability - b->probability).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(MulticlassTest, CovarianceIsEq273PlusTheDiagonalDominanceCorrection) {
  MulticlassGaussianProcess gp = ThreeClassGp({0.5, 1.0, 2.0});
  EXPECT_EQ(gp.HyperparameterNames()[3], "class1.ell");
  const Labelled data = Sample(40, 4.0, 1, [](double x, double y) { return static_cast<int>(x + y) % 3; });
  ASSERT_TRUE(gp.Fit(data.points, data.labels).ok());
  const std::vector<int>& labels = gp.sorted_labels();
  EXPECT_TRUE(std::is_sorted(labels.begin(), labels.end()));  // eq 2.68
  const Eigen::MatrixXd& x = gp.sorted_inputs();
  const Eigen::MatrixXd& k = gp.covariance();
  const double ell[] = {0.5, 1.0, 2.0}, sf2[] = {1.0, 2.0, 3.0};
  auto closed_form = [&](int i, int j) {
    // Averages in log space: ell = sqrt(ell_a ell_b), sf2 = sqrt(sf2_a sf2_b).
    const int a = labels[i], b = labels[j];
    const double l = std::sqrt(ell[a] * ell[b]), s = std::sqrt(sf2[a] * sf2[b]);
    return s * std::exp(-0.5 * (x.col(i) - x.col(j)).squaredNorm() / (l * l));
  };
  for (int j = 0; j < k.cols(); ++j) {
    double off_diagonal = 0.0;
    for (int i = 0; i < k.rows(); ++i) {
      if (i == j) continue;
      EXPECT_NEAR(k(i, j), closed_form(i, j), 1e-12);
      off_diagonal += std::abs(closed_form(i, j));
    }
    EXPECT_NEAR(k(j, j), sf2[labels[j]] + off_diagonal, 1e-9);  // eq 2.76
  }
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(k);
  EXPECT_GT(eigen.eigenvalues().minCoeff(), 0.0);
}

TEST(MulticlassTest, GradientMatchesFiniteDifferences) {
  MulticlassGaussianProcess gp = ThreeClassGp({0.7, 1.3, 0.4});
  const Labelled data = Sample(30, 3.0, 2, [](double x, double y) { return x < 1.0 ? 0 : (y < 1.5 ? 1 : 2); });
  ASSERT_TRUE(gp.Fit(data.points, data.labels).ok());
  Eigen::VectorXd gradient;
  auto value = gp.LogMarginalLikelihood(&gradient);
  ASSERT_TRUE(value.ok());
  ASSERT_EQ(gradient.size(), 6);
  const Eigen::VectorXd x0 = gp.hyperparameters();
  for (int k = 0; k < 6; ++k) {
    const double h = 1e-5;
    Eigen::VectorXd up = x0, down = x0;
    up[k] += h;
    down[k] -= h;
    ASSERT_TRUE(gp.SetHyperparameters(up).ok());
    const double f_up = *gp.LogMarginalLikelihood();
    ASSERT_TRUE(gp.SetHyperparameters(down).ok());
    const double f_down = *gp.LogMarginalLikelihood();
    EXPECT_NEAR(gradient[k], (f_up - f_down) / (2 * h), 1e-5 * std::max(1.0, std::abs(gradient[k]))) << k;
  }
}

// Ground, one large smooth disc, and a field of small dots: the dots need a short length
// scale, the disc a long one. Learning per-class parameters by eq 2.80 improves the objective
// and classifies held-out points better than the shared starting parameters.
TEST(MulticlassTest, ThreeClassesLearnTheirOwnLengthScales) {
  auto truth = [](double x, double y) {
    if (std::hypot(x - 3.0, y - 5.0) < 2.2) return 1;
    const double fx = std::fmod(x, 1.5), fy = std::fmod(y, 1.5);
    if (x > 6.0 && std::hypot(fx - 0.75, fy - 0.75) < 0.35) return 2;
    return 0;
  };
  const Labelled train = Sample(500, 10.0, 3, truth);
  const Labelled test = Sample(2000, 10.0, 4, truth);
  MulticlassGaussianProcess gp = ThreeClassGp({1.0, 1.0, 1.0});
  ASSERT_TRUE(gp.Fit(train.points, train.labels).ok());
  const double accuracy_before = Accuracy(gp, test);
  const double objective_before = *gp.LogMarginalLikelihood();
  const OptimizerSummary summary = LearnByEq280(&gp);
  ASSERT_TRUE(gp.SetHyperparameters(summary.x).ok());
  const double accuracy_after = Accuracy(gp, test);
  const double objective_after = *gp.LogMarginalLikelihood();
  std::printf("accuracy %.3f -> %.3f, eq 2.80 %.1f -> %.1f, ell = %.2f %.2f %.2f\n", accuracy_before,
              accuracy_after, objective_before, objective_after, std::exp(summary.x[1]), std::exp(summary.x[3]),
              std::exp(summary.x[5]));
  EXPECT_GT(objective_after, objective_before);
  EXPECT_GT(accuracy_after, accuracy_before);
  EXPECT_GT(accuracy_after, 0.85);
}

// Section 5.1.2 (fig 5.3-5.4): ground with two discs ("circles") and two rings; one disc and
// one ring are not sampled in their middle. Wanted: the disc's unsampled middle classified as
// disc, the ring's unsampled middle as ground. Maximising eq 2.80 over the six parameters
// (L-BFGS from 1, 1) gets the ring right — a short, strong ring kernel (ell at the 0.05 bound,
// sf2 11.5) — but leaves the disc's length scale too short (0.43) to span the hole: the disc's
// middle comes out 49 % disc. Like the thesis (its figure came from "alternately optimizing and
// manually tuning"), a hand-set disc length scale of 1 then gets both: measured 100 % and
// 99.5 %. A search over (ground ell, disc ell, ring ell, ring sf2) showed why the ring needs
// the short kernel: no ground point lies inside the hole, so only a ring latent that decays
// within the ring's width lets the ground prior win there.
TEST(MulticlassTest, RingsAndCirclesOfSection512) {
  constexpr int kGround = 0, kCircle = 1, kRing = 2;
  auto truth = [](double x, double y) {
    const double circles[2][2] = {{5, 5}, {15, 5}};
    const double rings[2][2] = {{5, 15}, {15, 15}};
    for (const auto& c : circles) {
      if (std::hypot(x - c[0], y - c[1]) < 2.5) return kCircle;
    }
    for (const auto& r : rings) {
      const double d = std::hypot(x - r[0], y - r[1]);
      if (d > 1.5 && d < 2.5) return kRing;
    }
    return kGround;
  };
  auto hole = [](double x, double y) {  // the unsampled middles
    return std::hypot(x - 15, y - 5) < 1.5 || std::hypot(x - 15, y - 15) < 1.5;
  };
  const Labelled train = Sample(900, 20.0, 5, truth, hole);
  const Labelled sampled_area = Sample(2000, 20.0, 6, truth, hole);
  const Labelled circle_middle = Sample(200, 20.0, 7, truth, [](double x, double y) { return std::hypot(x - 15, y - 5) >= 1.2; });
  const Labelled ring_middle = Sample(200, 20.0, 8, truth, [](double x, double y) { return std::hypot(x - 15, y - 15) >= 1.2; });
  auto evaluate = [&](MulticlassGaussianProcess& gp, const char* what) {
    const double sampled = Accuracy(gp, sampled_area);
    const double circle = Accuracy(gp, circle_middle);  // truth: circle
    const double ring = Accuracy(gp, ring_middle);      // truth: ground
    std::printf("%s: sampled area %.3f, unsampled circle middle %.3f, unsampled ring middle %.3f\n", what, sampled,
                circle, ring);
    return std::array<double, 3>{sampled, circle, ring};
  };

  MulticlassGaussianProcess learned = ThreeClassGp({1.0, 1.0, 1.0});
  ASSERT_TRUE(learned.Fit(train.points, train.labels).ok());
  const double objective_before = *learned.LogMarginalLikelihood();
  const OptimizerSummary summary = LearnByEq280(&learned);
  ASSERT_TRUE(learned.SetHyperparameters(summary.x).ok());
  EXPECT_GT(*learned.LogMarginalLikelihood(), objective_before);
  const auto by_likelihood = evaluate(learned, "eq 2.80");
  EXPECT_GT(by_likelihood[0], 0.85);
  EXPECT_GT(by_likelihood[2], 0.9);

  // By hand: ground and disc sf2 = 1, ell = 1; ring sf2 = 10, ell = 0.1.
  MulticlassGaussianProcess tuned = ThreeClassGp({1.0, 1.0, 0.1});
  Eigen::VectorXd x = tuned.hyperparameters();
  x[2] = 0.0;
  x[4] = std::log(10.0);
  ASSERT_TRUE(tuned.SetHyperparameters(x).ok());
  ASSERT_TRUE(tuned.Fit(train.points, train.labels).ok());
  const auto by_hand = evaluate(tuned, "by hand");
  EXPECT_GT(by_hand[0], 0.9);
  EXPECT_GT(by_hand[1], 0.95);
  EXPECT_GT(by_hand[2], 0.95);
}

}  // namespace
}  // namespace gpmap
