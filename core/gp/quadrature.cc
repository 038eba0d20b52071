#include "gpmap/gp/quadrature.h"

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <memory>
#include <mutex>
#include <numbers>

namespace gpmap {

ClenshawCurtisRule::ClenshawCurtisRule(int order) {
  assert(order >= 1);
  const int n = order;
  nodes_.resize(n + 1);
  weights_.resize(n + 1);
  for (int k = 0; k <= n; ++k) {
    const double theta = std::numbers::pi * k / n;
    nodes_[k] = std::cos(theta);
    // Eq 3.3: w_k = c_k / n * (1 - sum_{j=1}^{floor(n/2)} b_j / (4 j^2 - 1) cos(2 j theta_k)).
    double sum = 0.0;
    for (int j = 1; j <= n / 2; ++j) {
      const double b = (2 * j == n) ? 1.0 : 2.0;
      sum += b / (4.0 * j * j - 1.0) * std::cos(2.0 * j * theta);
    }
    const double c = (k == 0 || k == n) ? 1.0 : 2.0;
    weights_[k] = c / n * (1.0 - sum);
  }
  unit_nodes_.resize(n + 1);
  unit_weights_.resize(n + 1);
  for (int k = 0; k <= n; ++k) {
    unit_nodes_[k] = 0.5 * (1.0 - nodes_[k]);
    unit_weights_[k] = 0.5 * weights_[k];
  }
}

const ClenshawCurtisRule& ClenshawCurtisRule::Get(int order) {
  order = std::clamp(order, 1, kMaxOrder);
  static std::array<std::unique_ptr<ClenshawCurtisRule>, kMaxOrder + 1> cache;
  static std::array<std::once_flag, kMaxOrder + 1> once;
  std::call_once(once[order],
                 [order] { cache[order] = std::make_unique<ClenshawCurtisRule>(order); });
  return *cache[order];
}

}  // namespace gpmap
