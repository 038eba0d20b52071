// Reid's multi-class GP (thesis 2.7.1): the covariance of eq 2.73-2.76 against a closed form,
// the gradient of eq 2.80 against finite differences, a three-class world whose classes need
// their own length scales, and the rings-and-circles experiment of section 5.1.2.
#include "gpmap/gp/multiclass.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <array>
#include <cmath>
#include <limits>
#include <random>

#include "gpmap/gp/kernel.h"
#include "gpmap/gp/laplace_classifier.h"
#include "gpmap/gp/one_versus_rest.h"
#include "gpmap/gp/optimizer.h"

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
  for (size_t i = 0; i < test.labels.size(); ++i)
    right += prediction->label[i] == test.labels[i] ? 1 : 0;
  return static_cast<double>(right) / test.labels.size();
}

MulticlassGaussianProcess ThreeClassGp(const std::vector<double>& ells) {
  auto gp = MulticlassGaussianProcess::Create(*MakeSquaredExponential(2, 1.0, 1.0), 3);
  EXPECT_TRUE(gp.ok());
  Eigen::VectorXd x(6);
  for (int c = 0; c < 3; ++c)
    x.segment(2 * c, 2) << std::log(1.0 + c), std::log(ells[c]);  // sf2, ell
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
  const Labelled data = Sample(30, 4.0, 3, [](double x, double) {
    return x < 1.3 ? 0 : x < 2.6 ? 1 : 2;
  });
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
  const Labelled data =
      Sample(40, 4.0, 1, [](double x, double y) { return static_cast<int>(x + y) % 3; });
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
  const Labelled data =
      Sample(30, 3.0, 2, [](double x, double y) { return x < 1.0 ? 0 : (y < 1.5 ? 1 : 2); });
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
    EXPECT_NEAR(gradient[k], (f_up - f_down) / (2 * h), 1e-5 * std::max(1.0, std::abs(gradient[k])))
        << k;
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
  std::printf("accuracy %.3f -> %.3f, eq 2.80 %.1f -> %.1f, ell = %.2f %.2f %.2f\n",
              accuracy_before, accuracy_after, objective_before, objective_after,
              std::exp(summary.x[1]), std::exp(summary.x[3]), std::exp(summary.x[5]));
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
  const Labelled circle_middle = Sample(
      200, 20.0, 7, truth, [](double x, double y) { return std::hypot(x - 15, y - 5) >= 1.2; });
  const Labelled ring_middle = Sample(
      200, 20.0, 8, truth, [](double x, double y) { return std::hypot(x - 15, y - 15) >= 1.2; });
  auto evaluate = [&](MulticlassGaussianProcess& gp, const char* what) {
    const double sampled = Accuracy(gp, sampled_area);
    const double circle = Accuracy(gp, circle_middle);  // truth: circle
    const double ring = Accuracy(gp, ring_middle);      // truth: ground
    std::printf("%s: sampled area %.3f, unsampled circle middle %.3f, unsampled ring middle %.3f\n",
                what, sampled, circle, ring);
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

// The leave-one-out latent values against a brute-force refit on the other n - 1 points, with
// the matrix of eq 2.75 (its diagonal included) restricted to them.
TEST(MulticlassTest, LeaveOneOutLatentEqualsTheRefitWithoutThePoint) {
  MulticlassGaussianProcess gp = ThreeClassGp({0.7, 1.3, 0.4});
  const Labelled data =
      Sample(25, 3.0, 9, [](double x, double y) { return x < 1.0 ? 0 : (y < 1.5 ? 1 : 2); });
  ASSERT_TRUE(gp.Fit(data.points, data.labels).ok());
  absl::StatusOr<Eigen::MatrixXd> latent = gp.LeaveOneOutLatent();
  ASSERT_TRUE(latent.ok());
  const Eigen::MatrixXd& k = gp.covariance();
  const int n = static_cast<int>(k.rows());
  for (int left_out = 0; left_out < n; ++left_out) {
    std::vector<int> kept;
    for (int i = 0; i < n; ++i) {
      if (i != left_out) kept.push_back(i);
    }
    Eigen::MatrixXd k_kept(n - 1, n - 1);
    Eigen::VectorXd k_cross(n - 1);
    for (int a = 0; a < n - 1; ++a) {
      k_cross[a] = k(left_out, kept[a]);
      for (int b = 0; b < n - 1; ++b) k_kept(a, b) = k(kept[a], kept[b]);
    }
    for (int c = 0; c < 3; ++c) {
      Eigen::VectorXd targets(n - 1);
      for (int a = 0; a < n - 1; ++a) targets[a] = gp.sorted_labels()[kept[a]] == c ? 1.0 : -1.0;
      const double expected = k_cross.dot(k_kept.llt().solve(targets));
      EXPECT_NEAR((*latent)(left_out, c), expected, 1e-9) << left_out << " " << c;
    }
  }
}

// The temperature minimises the smoothed leave-one-out cost (checked on both sides), leaves
// every label of eq 2.78 as it was, and makes the probabilities the softmax of s x the latents;
// kNone is eq 2.78 itself.
TEST(MulticlassTest, SoftmaxTemperatureMinimisesTheLeaveOneOutCostAndKeepsTheLabels) {
  const Labelled data =
      Sample(120, 4.0, 10, [](double x, double y) { return static_cast<int>(x + 0.5 * y) % 3; });
  const Labelled test = Sample(300, 4.0, 11, [](double, double) { return 0; });
  auto plain = MulticlassGaussianProcess::Create(*MakeSquaredExponential(2, 1.0, 0.6), 3,
                                                 MulticlassCalibration::kNone);
  auto calibrated = MulticlassGaussianProcess::Create(*MakeSquaredExponential(2, 1.0, 0.6), 3);
  ASSERT_TRUE(plain.ok() && calibrated.ok());
  ASSERT_TRUE(plain->Fit(data.points, data.labels).ok());
  ASSERT_TRUE(calibrated->Fit(data.points, data.labels).ok());
  EXPECT_EQ(plain->softmax_scale(), 1.0);
  const double s = calibrated->softmax_scale();
  EXPECT_GT(s, 1.5);  // the latents of +-1 targets through eq 2.76's K are small

  const Eigen::MatrixXd latent = *calibrated->LeaveOneOutLatent();
  const int n = static_cast<int>(latent.rows());
  auto cost = [&](double scale) {
    double total = 0.0;
    for (int i = 0; i < n; ++i) {
      const Eigen::ArrayXd z = scale * latent.row(i).transpose().array();
      const Eigen::ArrayXd log_p = z - (z.maxCoeff() + std::log((z - z.maxCoeff()).exp().sum()));
      for (int c = 0; c < 3; ++c) {
        const double target =
            ((calibrated->sorted_labels()[i] == c ? n : 0) + 1.0 / 3.0) / (n + 1.0);
        total -= target * log_p[c];
      }
    }
    return total;
  };
  EXPECT_LT(cost(s), cost(s * 1.01));
  EXPECT_LT(cost(s), cost(s / 1.01));

  auto p_plain = plain->Predict(test.points);
  auto p_calibrated = calibrated->Predict(test.points);
  ASSERT_TRUE(p_plain.ok() && p_calibrated.ok());
  EXPECT_EQ(p_plain->label, p_calibrated->label);
  EXPECT_LT((p_plain->latent - p_calibrated->latent).cwiseAbs().maxCoeff(), 1e-12);
  for (int q = 0; q < 300; ++q) {
    const Eigen::ArrayXd f = p_plain->latent.col(q).array();
    const Eigen::ArrayXd eq278 = f.exp() / f.exp().sum();
    const Eigen::ArrayXd tempered = (s * f).exp() / (s * f).exp().sum();
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(p_plain->probability(c, q), eq278[c], 1e-12);
      EXPECT_NEAR(p_calibrated->probability(c, q), tempered[c], 1e-12);
    }
  }
}

// The floor is log(median nearest-neighbour distance) on the length scales only: on a
// square lattice of spacing 0.2 every point's nearest neighbour is 0.2 away.
TEST(MulticlassTest, LengthScaleFloorIsTheMedianSpacingOnLengthScalesOnly) {
  Eigen::MatrixXd points(2, 36);
  std::vector<int> labels;
  for (int i = 0; i < 36; ++i) {
    points.col(i) << 0.2 * (i % 6), 0.2 * (i / 6);
    labels.push_back(i % 3);
  }
  MulticlassGaussianProcess gp = ThreeClassGp({1.0, 1.0, 1.0});
  EXPECT_EQ(gp.LengthScaleFloor().status().code(), absl::StatusCode::kFailedPrecondition);
  ASSERT_TRUE(gp.Fit(points, labels).ok());
  absl::StatusOr<Eigen::VectorXd> floor = gp.LengthScaleFloor();
  ASSERT_TRUE(floor.ok());
  ASSERT_EQ(floor->size(), 6);
  for (int c = 0; c < 3; ++c) {
    EXPECT_EQ((*floor)[2 * c], -std::numeric_limits<double>::infinity());  // sf2
    EXPECT_NEAR((*floor)[2 * c + 1], std::log(0.2), 1e-12);                // ell
  }
}

// One class whose points are far apart from each other and interleaved with the rest: eq 2.80
// alone would shrink its length scale towards the bound; learning keeps it at or above the
// floor, from any start, and the result is at least as good under eq 2.80 as the start.
TEST(MulticlassTest, LearningKeepsLengthScalesAtOrAboveTheFloor) {
  const Labelled data = Sample(150, 5.0, 12, [](double x, double y) {
    return std::fmod(std::hypot(x, y), 1.0) < 0.3 ? 1 : (x < 2.5 ? 0 : 2);
  });
  MulticlassGaussianProcess gp = ThreeClassGp({0.01, 1.0, 1.0});
  ASSERT_TRUE(gp.Fit(data.points, data.labels).ok());
  const Eigen::VectorXd floor = *gp.LengthScaleFloor();
  OptimizerOptions options;
  options.max_evaluations = 100;
  options.lower_bounds = gp.hyperparameters().array() - 7.0;
  options.upper_bounds = gp.hyperparameters().array() + 7.0;
  absl::StatusOr<OptimizerSummary> summary = LearnHyperparameters(&gp, options);
  ASSERT_TRUE(summary.ok());
  const Eigen::VectorXd learned = gp.hyperparameters();
  EXPECT_EQ(learned, summary->x);
  for (int k = 0; k < 6; ++k) EXPECT_GE(learned[k], floor[k] - 1e-12) << k;
  EXPECT_GT(std::exp(learned[1]), 0.01);  // the start was below the floor
  EXPECT_LE(summary->final_cost, summary->initial_cost);
}

// One-vs-rest: each class's probability is its binary Laplace classifier's, normalised; the
// label is the most probable class.
TEST(MulticlassTest, OneVersusRestNormalisesTheBinaryLaplaceProbabilities) {
  const Labelled data =
      Sample(60, 3.0, 13, [](double x, double y) { return x < 1.0 ? 0 : (y < 1.5 ? 1 : 2); });
  const Labelled test = Sample(50, 3.0, 14, [](double, double) { return 0; });
  auto kernel = MakeSquaredExponential(2, 1.0, 0.8);
  auto classifier = OneVersusRestClassifier::Create(*kernel, 3);
  ASSERT_TRUE(classifier.ok());
  EXPECT_EQ(classifier->Predict(test.points).status().code(),
            absl::StatusCode::kFailedPrecondition);
  ASSERT_TRUE(classifier->Fit(data.points, data.labels).ok());
  auto prediction = classifier->Predict(test.points);
  ASSERT_TRUE(prediction.ok());
  Observations queries(2);
  for (int q = 0; q < 50; ++q) queries.AddPoint(test.points.col(q).data(), 0.0);
  Eigen::MatrixXd binary(3, 50);
  LaplaceOptions logistic;
  logistic.likelihood = Likelihood::kLogistic;
  for (int c = 0; c < 3; ++c) {
    Observations one_class(2);
    for (int i = 0; i < 60; ++i)
      one_class.AddPoint(data.points.col(i).data(), data.labels[i] == c ? 1.0 : -1.0);
    LaplaceClassifier laplace(kernel->Clone(), logistic);
    ASSERT_TRUE(laplace.Fit(one_class).ok());
    binary.row(c) = laplace.Probability(queries).transpose();
  }
  for (int q = 0; q < 50; ++q) {
    const Eigen::VectorXd expected = binary.col(q) / binary.col(q).sum();
    EXPECT_LT((prediction->probability.col(q) - expected).cwiseAbs().maxCoeff(), 1e-12) << q;
    Eigen::Index best = 0;
    expected.maxCoeff(&best);
    EXPECT_EQ(prediction->label[q], best);
  }
  // A gradient-based search is refused: the Laplace evidence has no gradient here.
  EXPECT_EQ(classifier->LearnHyperparameters(OptimizerOptions{}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace gpmap
