#include "gpmap/gp/normal.h"

#include <cmath>
#include <numbers>

namespace gpmap {
namespace {
constexpr double kInverseSqrt2 = 0.70710678118654752;
constexpr double kInverseSqrt2Pi = 0.39894228040143268;
constexpr double kTail = -30.0;

// Asymptotic series of the Mills ratio for x << 0: Phi(x) = phi(x) / -x * (1 + Series(x)).
double Series(double x) {
  const double u = 1.0 / (x * x);
  return u * (-1.0 + u * (3.0 + u * (-15.0 + u * 105.0)));
}

}  // namespace

double NormalPdf(double x) { return kInverseSqrt2Pi * std::exp(-0.5 * x * x); }

double NormalCdf(double x) { return 0.5 * std::erfc(-x * kInverseSqrt2); }

double LogNormalCdf(double x) {
  if (x > kTail) return std::log(NormalCdf(x));
  return -0.5 * x * x - std::log(-x) - 0.5 * std::log(2.0 * std::numbers::pi) +
         std::log1p(Series(x));
}

double NormalPdfOverCdf(double x) {
  if (x > kTail) return NormalPdf(x) / NormalCdf(x);
  return -x / (1.0 + Series(x));
}

}  // namespace gpmap
