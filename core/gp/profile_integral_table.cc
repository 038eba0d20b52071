#include "profile_integral_table.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <memory>
#include <mutex>

namespace gpmap::internal {
namespace {

constexpr double kSqrt3 = 1.7320508075688772;
constexpr double kSqrt5 = 2.2360679774997896;
// Grid spacing in length scales: bicubic interpolation error about 1e-8 of the prior variance
// (tested against an adaptive reference in observation_covariance_test.cc).
constexpr double kStep = 0.02;

double Profile(StationaryKernel::Profile profile, double r) {
  if (profile == StationaryKernel::Profile::kMatern3) {
    const double s = kSqrt3 * r;
    return (1.0 + s) * std::exp(-s);
  }
  const double s = kSqrt5 * r;
  return (1.0 + s + s * s / 3.0) * std::exp(-s);
}

// Catmull-Rom weights for the four samples around a point at fraction t of its cell.
std::array<double, 4> CubicWeights(double t) {
  const double t2 = t * t, t3 = t2 * t;
  return {-0.5 * t3 + t2 - 0.5 * t, 1.5 * t3 - 2.5 * t2 + 1.0, -1.5 * t3 + 2.0 * t2 + 0.5 * t,
          0.5 * t3 - 0.5 * t2};
}

std::array<double, 4> CubicWeightDerivatives(double t) {
  const double t2 = t * t;
  return {-1.5 * t2 + 2.0 * t - 0.5, 4.5 * t2 - 5.0 * t, -4.5 * t2 + 4.0 * t + 0.5, 1.5 * t2 - t};
}

}  // namespace

bool ProfileIntegralTable::Supports(StationaryKernel::Profile profile) {
  return profile == StationaryKernel::Profile::kMatern3 ||
         profile == StationaryKernel::Profile::kMatern5;
}

const ProfileIntegralTable& ProfileIntegralTable::Get(StationaryKernel::Profile profile) {
  assert(Supports(profile));
  static std::unique_ptr<ProfileIntegralTable> tables[2];
  static std::once_flag once[2];
  const int slot = profile == StationaryKernel::Profile::kMatern3 ? 0 : 1;
  std::call_once(once[slot], [&] { tables[slot].reset(new ProfileIntegralTable(profile)); });
  return *tables[slot];
}

ProfileIntegralTable::ProfileIntegralTable(StationaryKernel::Profile profile) : step_(kStep) {
  // The radius where g < 1e-17 (as StationaryKernel::NegligibleDistance), plus two cells so
  // that interpolation near it has samples on both sides.
  const double negligible = profile == StationaryKernel::Profile::kMatern3 ? 25.3 : 20.6;
  size_ = static_cast<int>(std::ceil(negligible / step_)) + 3;
  radius_ = (size_ - 3) * step_;
  values_.assign(static_cast<size_t>(size_) * size_, 0.0);
  // 5-point Gauss-Legendre on [0, 1].
  static const double kNodes[5] = {0.04691007703066800, 0.23076534494715845, 0.5,
                                   0.76923465505284155, 0.95308992296933200};
  static const double kWeights[5] = {0.11846344252809454, 0.23931433524968324, 0.28444444444444444,
                                     0.23931433524968324, 0.11846344252809454};
  tbb::parallel_for(0, size_, [&](int i) {
    const double h = i * step_;
    double sum = 0.0;
    values_[static_cast<size_t>(i) * size_] = 0.0;
    for (int j = 1; j < size_; ++j) {
      const double u0 = (j - 1) * step_;
      double cell = 0.0;
      for (int k = 0; k < 5; ++k) {
        const double t = u0 + kNodes[k] * step_;
        cell += kWeights[k] * Profile(profile, std::sqrt(h * h + t * t));
      }
      sum += cell * step_;
      values_[static_cast<size_t>(i) * size_ + j] = sum;
    }
  });
}

double ProfileIntegralTable::Integral(double h, double u) const {
  return Interpolate<false>(h, u, nullptr, nullptr);
}

double ProfileIntegralTable::Integral(double h, double u, double* d_dh, double* d_du) const {
  return Interpolate<true>(h, u, d_dh, d_du);
}

template <bool kDerivatives>
double ProfileIntegralTable::Interpolate(double h, double u, double* d_dh, double* d_du) const {
  if constexpr (kDerivatives) {
    *d_dh = 0.0;
    *d_du = 0.0;
  }
  const double sign = u < 0 ? -1.0 : 1.0;
  const bool saturated = std::abs(u) >= radius_;
  u = std::min(std::abs(u), radius_);
  if (h >= radius_) return 0.0;
  // Cell and fractions; samples at index - 1 .. index + 2, mirrored across 0 (G is even in h
  // and odd in u).
  const double x = h / step_, y = u / step_;
  const int i = std::min(static_cast<int>(x), size_ - 3);
  const int j = std::min(static_cast<int>(y), size_ - 3);
  const auto wi = CubicWeights(x - i);
  const auto wj = CubicWeights(y - j);
  std::array<double, 4> di{}, dj{};
  if constexpr (kDerivatives) {
    di = CubicWeightDerivatives(x - i);
    dj = CubicWeightDerivatives(y - j);
  }
  double result = 0.0, along_h = 0.0, along_u = 0.0;
  for (int a = 0; a < 4; ++a) {
    const int row = std::abs(i - 1 + a);
    double inner = 0.0, inner_du = 0.0;
    for (int b = 0; b < 4; ++b) {
      const int column = j - 1 + b;
      double value = values_[static_cast<size_t>(row) * size_ + std::abs(column)];
      if (column < 0) value = -value;
      inner += wj[b] * value;
      if constexpr (kDerivatives) inner_du += dj[b] * value;
    }
    result += wi[a] * inner;
    if constexpr (kDerivatives) {
      along_h += di[a] * inner;
      along_u += wi[a] * inner_du;
    }
  }
  if constexpr (kDerivatives) {
    *d_dh = sign * along_h / step_;
    *d_du = saturated ? 0.0 : along_u / step_;  // odd in u: the derivative is even
  }
  return sign * result;
}

}  // namespace gpmap::internal
