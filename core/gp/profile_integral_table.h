// Internal: tabulated line integrals of a stationary kernel profile, the Matern analogue of the
// squared exponential's erf closed form.
//
// For a profile g(r) of unit length scale, G(h, u) = integral_0^u g(sqrt(h^2 + t^2)) dt is the
// integral of the kernel along a line at distance h from a point, from the foot of the
// perpendicular to u along the line. A point-segment integral is then G(h, b) - G(h, a) in
// whitened coordinates (G is odd in u), and a segment-segment integral a 1D rule over it.
// G is tabulated once per profile on a uniform grid over [0, R]^2, R the profile's negligible
// radius, from 5-point Gauss-Legendre sums per cell, and read back by bicubic (Catmull-Rom)
// interpolation; beyond R it is constant in u and 0 in h.
//
// Tables are built on first use (thread-safe) and immutable afterwards; Get() never fails.
#ifndef GPMAP_GP_PROFILE_INTEGRAL_TABLE_H_
#define GPMAP_GP_PROFILE_INTEGRAL_TABLE_H_

#include <vector>

#include "gpmap/gp/kernel.h"

namespace gpmap::internal {

class ProfileIntegralTable {
 public:
  // Only the profiles whose G is smooth enough for bicubic interpolation: Matern 3 and 5.
  static bool Supports(StationaryKernel::Profile profile);
  static const ProfileIntegralTable& Get(StationaryKernel::Profile profile);

  // G(h, u) for h >= 0 and any u (odd in u).
  double Integral(double h, double u) const;
  // The same with the interpolant's partial derivatives, so that gradients built from them are
  // exact derivatives of the values built from Integral().
  double Integral(double h, double u, double* d_dh, double* d_du) const;
  double radius() const { return radius_; }

 private:
  ProfileIntegralTable(StationaryKernel::Profile profile);
  template <bool kDerivatives>
  double Interpolate(double h, double u, double* d_dh, double* d_du) const;

  double step_;
  double radius_;
  int size_;                    // grid points per axis
  std::vector<double> values_;  // G at (h_i, u_j), index i * size_ + j
};

}  // namespace gpmap::internal

#endif  // GPMAP_GP_PROFILE_INTEGRAL_TABLE_H_
