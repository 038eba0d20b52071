// ObservationCovariance: covariances between point and segment observations under a kernel.
//
//   point-point     k(a, b)
//   point-segment   mean over the segment of k(a, s(t))              (eq 2.64, divided by length)
//   segment-segment mean over both segments of k(s1(u), s2(v))       (eq 2.63, divided by lengths)
//
// Integrals use Clenshaw-Curtis quadrature (eqs 3.1-3.6) whose order follows
// length / length scale (fig 3.2): order = ceil(nodes_per_length_scale * length / ell), clamped to
// [min_order, max_order]. Each integral over a segment is split at the point of the segment
// nearest the other argument, where the kernel's kink (Matern) or peak sits, so the rule sees a
// smooth integrand on each piece. A sum kernel is handled term by term (each term gets the order
// its own length scale asks for). For squared-exponential terms (any LengthScale) the
// point-segment mean has a closed form in erf and the segment-segment mean is a 1D quadrature
// of that closed form (semi-analytic); values use these closed forms when
// use_closed_forms is set, gradients always use quadrature of the kernel gradient. Matern 3 and
// 5 terms get the same treatment from a tabulated line integral of their profile (bicubic
// interpolation, ~1e-8 of the prior variance; segments shorter than half a length scale use
// quadrature, where dividing by the length would magnify the table's error).
// The order is piecewise constant in the length scale, so covariances are smooth in the
// hyperparameters between order changes (and jump by the quadrature error across one).
// Point-point entries of assembled matrices are computed in vectorised blocks
// (Kernel::AddBlock); pairs whose distance exceeds the kernel's NegligibleDistance() are 0.
//
// The object borrows the kernel: the kernel must outlive it and must not change while it is used
// (its parameters may change between calls). Copyable; a copy borrows the same kernel.
// All methods are const and thread-safe; matrix assembly runs in parallel with TBB.
#ifndef GPMAP_GP_OBSERVATION_COVARIANCE_H_
#define GPMAP_GP_OBSERVATION_COVARIANCE_H_

#include <Eigen/Core>
#include <vector>

#include "gpmap/gp/kernel.h"
#include "gpmap/gp/observation.h"

namespace gpmap {

struct QuadratureOptions {
  // Quadrature nodes per kernel length scale along a segment.
  double nodes_per_length_scale = 6.0;
  int min_order = 4;
  int max_order = 256;
  // Closed forms for squared-exponential terms.
  bool use_closed_forms = true;
};

class ObservationCovariance {
 public:
  explicit ObservationCovariance(const Kernel& kernel, QuadratureOptions options = {});

  const Kernel& kernel() const { return *kernel_; }
  const QuadratureOptions& options() const { return options_; }

  // Covariance between observation i of `a` and observation j of `b`.
  double Evaluate(const Observations& a, int i, const Observations& b, int j) const;
  // Gradient of that covariance with respect to the kernel's parameters (num_parameters values).
  void EvaluateGradient(const Observations& a, int i, const Observations& b, int j,
                        double* gradient) const;

  // K(a, a), exactly symmetric.
  Eigen::MatrixXd Matrix(const Observations& a) const;
  // K(a, b): a.size() x b.size().
  Eigen::MatrixXd Cross(const Observations& a, const Observations& b) const;
  // Writes K(a, b) into `out` (resized as needed) without a temporary; row block of `a`
  // [a_begin, a_end) against all of b.
  void CrossInto(const Observations& a, int a_begin, int a_end, const Observations& b,
                 Eigen::Ref<Eigen::MatrixXd> out) const;
  // dK(a, a)/dtheta_p for every kernel parameter p.
  std::vector<Eigen::MatrixXd> MatrixGradients(const Observations& a) const;
  // With only point observations in `a` and a kernel with HasWeightedParameterGradients(): adds
  // sum_ij w(i, j) dK(a, a)_ij/dtheta_p to gradient[p] for a symmetric w (a.size() square) in
  // vectorised blocks over one triangle, and returns true; the sum does not depend on how the
  // blocks were scheduled. Otherwise returns false and adds nothing.
  bool AddWeightedMatrixGradients(const Observations& a, const Eigen::MatrixXd& w,
                                  double* gradient) const;
  // The prior variances k(o_i, o_i).
  Eigen::VectorXd PriorVariances(const Observations& a) const;

 private:
  struct Term {
    const Kernel* kernel;
    int parameter_offset;
    bool closed_form;  // squared exponential
    bool tabulated;    // Matern 3 or 5: line integrals from ProfileIntegralTable
  };
  // `distance` between the two observations, computed once per pair for all terms.
  double EvaluateTerm(const Term& term, const Observations& a, int i, const Observations& b, int j,
                      double distance) const;
  int OrderFor(double length, double characteristic_length) const;
  // out(rows[r] - row_offset, columns[c]) = k(point rows[r] of a, point columns[c] of b), by
  // vectorised kernel blocks (Kernel::AddBlock).
  void PointBlockInto(const Observations& a, const std::vector<int>& rows, int row_offset,
                      const Observations& b, const std::vector<int>& columns,
                      Eigen::Ref<Eigen::MatrixXd> out) const;

  const Kernel* kernel_;  // not owned
  QuadratureOptions options_;
  std::vector<Term> terms_;
};

}  // namespace gpmap

#endif  // GPMAP_GP_OBSERVATION_COVARIANCE_H_
