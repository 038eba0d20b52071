// Prior mean functions m(x) of a Gaussian process. For a segment observation the mean function
// is averaged along the segment, matching the observation's meaning (see observation.h).
//
// Mean functions are immutable after construction; const methods are thread-safe.
#ifndef GPMAP_GP_MEAN_FUNCTION_H_
#define GPMAP_GP_MEAN_FUNCTION_H_

#include <Eigen/Core>
#include <memory>

#include "gpmap/gp/observation.h"

namespace gpmap {

class MeanFunction {
 public:
  virtual ~MeanFunction() = default;
  // Prior mean of observation i.
  virtual double Evaluate(const Observations& observations, int i) const = 0;
  virtual std::unique_ptr<MeanFunction> Clone() const = 0;
  Eigen::VectorXd EvaluateAll(const Observations& observations) const;
  // Adds dm/dx at a point to gradient[0..dimension) (nothing for a constant).
  virtual void AddInputGradient(const double* point, double* gradient) const {}
};

// m(x) = value.
class ConstantMean : public MeanFunction {
 public:
  explicit ConstantMean(double value = 0.0) : value_(value) {}
  double value() const { return value_; }
  double Evaluate(const Observations&, int) const override { return value_; }
  std::unique_ptr<MeanFunction> Clone() const override {
    return std::make_unique<ConstantMean>(value_);
  }

 private:
  double value_;
};

// m(x) = w^T x + b. Along a segment its mean is its value at the midpoint.
class LinearMean : public MeanFunction {
 public:
  LinearMean(Eigen::VectorXd weights, double bias) : weights_(std::move(weights)), bias_(bias) {}
  double Evaluate(const Observations& observations, int i) const override;
  std::unique_ptr<MeanFunction> Clone() const override {
    return std::make_unique<LinearMean>(weights_, bias_);
  }
  void AddInputGradient(const double*, double* gradient) const override {
    for (Eigen::Index k = 0; k < weights_.size(); ++k) gradient[k] += weights_[k];
  }

 private:
  Eigen::VectorXd weights_;
  double bias_;
};

}  // namespace gpmap

#endif  // GPMAP_GP_MEAN_FUNCTION_H_
