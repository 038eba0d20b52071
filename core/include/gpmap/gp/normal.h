// The standard normal distribution: pdf, cdf and numerically safe logs and ratios, used by the
// probit classifiers. Pure functions; thread-safe.
#ifndef GPMAP_GP_NORMAL_H_
#define GPMAP_GP_NORMAL_H_

namespace gpmap {

double NormalPdf(double x);
double NormalCdf(double x);
// log Phi(x), accurate for x far in the lower tail.
double LogNormalCdf(double x);
// phi(x) / Phi(x), accurate for x far in the lower tail (where it tends to -x).
double NormalPdfOverCdf(double x);

}  // namespace gpmap

#endif  // GPMAP_GP_NORMAL_H_
