#include "gpmap/gp/observation.h"

#include <cassert>
#include <cmath>

namespace gpmap {

Observations::Observations(int dimension) : dimension_(dimension) {
  assert(dimension >= 1 && dimension <= kMaxDimension);
}

void Observations::AddPoint(const double* point, double target, double noise_variance) {
  starts_.insert(starts_.end(), point, point + dimension_);
  ends_.insert(ends_.end(), point, point + dimension_);
  is_segment_.push_back(0);
  targets_.push_back(target);
  noise_.push_back(noise_variance);
}

void Observations::AddSegment(const double* start, const double* end, double target,
                              double noise_variance) {
  starts_.insert(starts_.end(), start, start + dimension_);
  ends_.insert(ends_.end(), end, end + dimension_);
  is_segment_.push_back(1);
  targets_.push_back(target);
  noise_.push_back(noise_variance);
}

void Observations::AddFrom(const Observations& other, int i) {
  assert(other.dimension_ == dimension_);
  if (other.is_segment(i)) {
    AddSegment(other.start(i), other.end(i), other.target(i), other.noise_variance(i));
  } else {
    AddPoint(other.start(i), other.target(i), other.noise_variance(i));
  }
}

void Observations::Append(const Observations& other) {
  assert(other.dimension_ == dimension_);
  starts_.insert(starts_.end(), other.starts_.begin(), other.starts_.end());
  ends_.insert(ends_.end(), other.ends_.begin(), other.ends_.end());
  is_segment_.insert(is_segment_.end(), other.is_segment_.begin(), other.is_segment_.end());
  targets_.insert(targets_.end(), other.targets_.begin(), other.targets_.end());
  noise_.insert(noise_.end(), other.noise_.begin(), other.noise_.end());
}

void Observations::RemoveLast(int count) {
  assert(count >= 0 && count <= size());
  const int keep = size() - count;
  starts_.resize(static_cast<size_t>(keep) * dimension_);
  ends_.resize(static_cast<size_t>(keep) * dimension_);
  is_segment_.resize(keep);
  targets_.resize(keep);
  noise_.resize(keep);
}

void Observations::Clear() { RemoveLast(size()); }

double Observations::Length(int i) const {
  if (!is_segment(i)) return 0.0;
  double sum = 0.0;
  for (int k = 0; k < dimension_; ++k) {
    const double d = end(i)[k] - start(i)[k];
    sum += d * d;
  }
  return std::sqrt(sum);
}

Eigen::VectorXd Observations::Targets() const {
  return Eigen::Map<const Eigen::VectorXd>(targets_.data(), size());
}

Observations Observations::Subset(const std::vector<int>& indices) const {
  Observations subset(dimension_);
  for (int i : indices) subset.AddFrom(*this, i);
  return subset;
}

}  // namespace gpmap
