// Clenshaw-Curtis rules: exactness on polynomials and convergence on smooth functions.
#include "gpmap/gp/quadrature.h"

#include <gtest/gtest.h>

#include <cmath>

namespace gpmap {
namespace {

TEST(ClenshawCurtisTest, IntegratesPolynomialsUpToItsOrderExactly) {
  for (int order : {1, 2, 3, 4, 8, 15}) {
    const ClenshawCurtisRule& rule = ClenshawCurtisRule::Get(order);
    ASSERT_EQ(rule.order(), order);
    for (int degree = 0; degree <= order; ++degree) {
      double sum = 0.0;
      for (int k = 0; k <= order; ++k) sum += rule.weights()[k] * std::pow(rule.nodes()[k], degree);
      const double exact = degree % 2 ? 0.0 : 2.0 / (degree + 1);
      EXPECT_NEAR(sum, exact, 1e-13) << "order " << order << " degree " << degree;
    }
  }
}

TEST(ClenshawCurtisTest, UnitRuleAveragesOverZeroOne) {
  const ClenshawCurtisRule& rule = ClenshawCurtisRule::Get(20);
  double sum = 0.0, weights = 0.0;
  for (size_t k = 0; k < rule.unit_nodes().size(); ++k) {
    sum += rule.unit_weights()[k] * std::exp(rule.unit_nodes()[k]);
    weights += rule.unit_weights()[k];
  }
  EXPECT_NEAR(weights, 1.0, 1e-14);
  EXPECT_NEAR(sum, std::exp(1.0) - 1.0, 1e-14);
}

TEST(ClenshawCurtisTest, ConvergesExponentiallyOnAnalyticFunctions) {
  // int_{-1}^{1} 1 / (1 + 4 x^2) dx = atan(2).
  double previous_error = 1.0;
  for (int order : {8, 16, 32, 64}) {
    const ClenshawCurtisRule& rule = ClenshawCurtisRule::Get(order);
    double sum = 0.0;
    for (int k = 0; k <= order; ++k) {
      const double x = rule.nodes()[k];
      sum += rule.weights()[k] / (1 + 4 * x * x);
    }
    const double error = std::abs(sum - std::atan(2.0));
    EXPECT_LT(error, previous_error * 0.2) << order;
    previous_error = error;
  }
  EXPECT_LT(previous_error, 1e-12);
}

}  // namespace
}  // namespace gpmap
