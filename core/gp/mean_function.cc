#include "gpmap/gp/mean_function.h"

#include <cassert>

namespace gpmap {

Eigen::VectorXd MeanFunction::EvaluateAll(const Observations& observations) const {
  Eigen::VectorXd values(observations.size());
  for (int i = 0; i < observations.size(); ++i) values[i] = Evaluate(observations, i);
  return values;
}

double LinearMean::Evaluate(const Observations& observations, int i) const {
  assert(weights_.size() == observations.dimension());
  double value = bias_;
  for (int k = 0; k < observations.dimension(); ++k) {
    value += weights_[k] * 0.5 * (observations.start(i)[k] + observations.end(i)[k]);
  }
  return value;
}

}  // namespace gpmap
