// Observations: noisy values of the latent function at points, or of its mean along straight
// line segments (integral observations, thesis section 2.5, eqs 2.63-2.64).
//
// A segment observation's target is the MEAN of the latent function along the segment, i.e. the
// line integral divided by the segment's length. The mean keeps targets on the same scale as
// point targets whatever the length, which is what a free-space beam with label -1 means.
//
// Observations is a growable value type holding n observations of one dimension (1, 2 or 3 in
// practice; any d up to 16). It is not thread-safe for writes; concurrent const use is safe.
#ifndef GPMAP_GP_OBSERVATION_H_
#define GPMAP_GP_OBSERVATION_H_

#include <Eigen/Core>
#include <cstdint>
#include <vector>

namespace gpmap {

class Observations {
 public:
  static constexpr int kMaxDimension = 16;

  explicit Observations(int dimension);

  int dimension() const { return dimension_; }
  int size() const { return static_cast<int>(targets_.size()); }
  bool empty() const { return targets_.empty(); }

  // `point`, `start` and `end` hold dimension() coordinates. `noise_variance` < 0 means "use
  // the model's noise variance".
  void AddPoint(const double* point, double target, double noise_variance = -1.0);
  void AddSegment(const double* start, const double* end, double target,
                  double noise_variance = -1.0);
  void AddPoint(const Eigen::VectorXd& point, double target, double noise_variance = -1.0) {
    AddPoint(point.data(), target, noise_variance);
  }
  void AddSegment(const Eigen::VectorXd& start, const Eigen::VectorXd& end, double target,
                  double noise_variance = -1.0) {
    AddSegment(start.data(), end.data(), target, noise_variance);
  }
  // Appends observation i of `other` (same dimension).
  void AddFrom(const Observations& other, int i);
  // Appends all of `other`.
  void Append(const Observations& other);
  // Removes the last `count` observations.
  void RemoveLast(int count = 1);
  void Clear();

  bool is_segment(int i) const { return is_segment_[i] != 0; }
  const double* start(int i) const { return &starts_[static_cast<size_t>(i) * dimension_]; }
  // For a point, end(i) == start(i).
  const double* end(int i) const { return &ends_[static_cast<size_t>(i) * dimension_]; }
  double target(int i) const { return targets_[i]; }
  double noise_variance(int i) const { return noise_[i]; }
  double Length(int i) const;
  Eigen::VectorXd Targets() const;
  // A copy holding the observations at `indices`, in that order.
  Observations Subset(const std::vector<int>& indices) const;

 private:
  int dimension_;
  std::vector<double> starts_;
  std::vector<double> ends_;
  std::vector<std::uint8_t> is_segment_;
  std::vector<double> targets_;
  std::vector<double> noise_;
};

}  // namespace gpmap

#endif  // GPMAP_GP_OBSERVATION_H_
