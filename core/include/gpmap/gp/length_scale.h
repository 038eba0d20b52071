// LengthScale: the metric of a covariance function, r^2 = (a - b)^T M (a - b).
//
// Three forms (thesis appendix B writes M as Sigma):
//   isotropic  M = I / ell^2                       parameters: log ell
//   ARD        M = diag(1 / ell_i^2)               parameters: log ell_i, i = 0..d-1
//   full       M = L L^T, L lower triangular       parameters: log L_ii on the diagonal and
//                                                  L_ij (i > j) below it, row by row
// Parameters live in log space where they must be positive. A LengthScale is a small value
// type: copy it freely; const methods are safe to call from many threads.
#ifndef GPMAP_GP_LENGTH_SCALE_H_
#define GPMAP_GP_LENGTH_SCALE_H_

#include <Eigen/Core>
#include <string>
#include <vector>

namespace gpmap {

class LengthScale {
 public:
  enum class Kind { kIsotropic, kArd, kFull };

  // Checks: dimension >= 1, every ell > 0, the factor's diagonal > 0.
  static LengthScale Isotropic(int dimension, double ell);
  static LengthScale Ard(const Eigen::VectorXd& ell);
  // `lower_factor` is L in M = L L^T; only its lower triangle is read.
  static LengthScale Full(const Eigen::MatrixXd& lower_factor);

  Kind kind() const { return kind_; }
  int dimension() const { return dimension_; }
  int num_parameters() const;
  // Writes/reads num_parameters() values.
  void GetParameters(double* parameters) const;
  void SetParameters(const double* parameters);
  // Names such as "ell", "ell[1]", "L[1,0]".
  std::vector<std::string> ParameterNames() const;

  // u = L^T d with r^2 = |u|^2 (for ARD/isotropic, u_i = d_i / ell_i).
  void Transform(const double* d, double* u) const;
  // jacobian[p * dimension() + k] = d u_k / d parameter p for u = Transform(d).
  void TransformJacobian(const double* d, double* jacobian) const;
  double SquaredDistance(const double* a, const double* b) const;
  // out = M d: half the gradient of r^2 = d^T M d with respect to d.
  void MetricTimes(const double* d, double* out) const;
  // Gradient of r^2 with respect to the parameters, given d = a - b.
  void SquaredDistanceGradient(const double* d, double* gradient) const;
  // a^T M b and its gradient with respect to the parameters.
  double Bilinear(const double* a, const double* b) const;
  void BilinearGradient(const double* a, const double* b, double* gradient) const;
  // The shortest length over which the metric distance grows by one: 1 / sqrt(lambda_max(M)).
  double ShortestLength() const { return shortest_length_; }
  // The longest such length, 1 / sqrt(lambda_min(M)): r >= |a - b| / LongestLength().
  double LongestLength() const { return longest_length_; }
  // The M matrix, for tests and for closed forms.
  Eigen::MatrixXd Matrix() const;
  // Human-readable value, e.g. "ell=0.5" or "ell=[0.5,2]".
  std::string Describe() const;

 private:
  LengthScale(Kind kind, int dimension) : kind_(kind), dimension_(dimension) {}
  void UpdateDerived();

  Kind kind_;
  int dimension_;
  // Isotropic: one entry; ARD: d entries (ell values). Full: unused.
  Eigen::VectorXd ell_;
  Eigen::MatrixXd factor_;  // Full: L (lower triangular).
  double shortest_length_ = 1.0;
  double longest_length_ = 1.0;
};

}  // namespace gpmap

#endif  // GPMAP_GP_LENGTH_SCALE_H_
