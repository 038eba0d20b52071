// Clenshaw-Curtis quadrature on [-1, 1] (thesis eqs 3.1-3.4, Waldvogel 2006).
//
// A rule of order n has the n + 1 nodes cos(k pi / n) and weights that integrate exactly every
// polynomial of degree <= n. Rules are immutable once built; ClenshawCurtisRule::Get() returns a
// process-wide cached rule and is safe to call from any thread.
#ifndef GPMAP_GP_QUADRATURE_H_
#define GPMAP_GP_QUADRATURE_H_

#include <vector>

namespace gpmap {

class ClenshawCurtisRule {
 public:
  // Largest order served by Get(); higher requests are clamped to it.
  static constexpr int kMaxOrder = 512;

  // Builds the rule of order `order` (>= 1).
  explicit ClenshawCurtisRule(int order);

  // The cached rule of order clamp(order, 1, kMaxOrder). The reference stays valid for the
  // lifetime of the process. Thread-safe.
  static const ClenshawCurtisRule& Get(int order);

  int order() const { return static_cast<int>(nodes_.size()) - 1; }
  // Nodes on [-1, 1], in decreasing order (x_0 = 1).
  const std::vector<double>& nodes() const { return nodes_; }
  // Weights summing to 2.
  const std::vector<double>& weights() const { return weights_; }
  // Nodes mapped to [0, 1] and weights scaled to sum to 1: a rule for the mean of a function
  // over the unit interval.
  const std::vector<double>& unit_nodes() const { return unit_nodes_; }
  const std::vector<double>& unit_weights() const { return unit_weights_; }

 private:
  std::vector<double> nodes_;
  std::vector<double> weights_;
  std::vector<double> unit_nodes_;
  std::vector<double> unit_weights_;
};

}  // namespace gpmap

#endif  // GPMAP_GP_QUADRATURE_H_
