#include "gpmap/gp/observation_covariance.h"

#include <tbb/blocked_range2d.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <numbers>
#include <vector>

#include "gpmap/gp/quadrature.h"
#include "profile_integral_table.h"

namespace gpmap {
namespace {

constexpr int kMaxDimension = Observations::kMaxDimension;
constexpr double kDegenerateLength = 1e-12;

double Dot(const double* a, const double* b, int d) {
  double sum = 0.0;
  for (int k = 0; k < d; ++k) sum += a[k] * b[k];
  return sum;
}

// Parameter of the point of segment [s, e] nearest to p, in [0, 1].
double NearestParameter(const double* p, const double* s, const double* e, int d) {
  double v[kMaxDimension], w[kMaxDimension];
  for (int k = 0; k < d; ++k) {
    v[k] = e[k] - s[k];
    w[k] = p[k] - s[k];
  }
  const double vv = Dot(v, v, d);
  if (vv <= 0.0) return 0.0;
  return std::clamp(Dot(w, v, d) / vv, 0.0, 1.0);
}

double SquaredDistance(const double* a, const double* b, int d) {
  double sum = 0.0;
  for (int k = 0; k < d; ++k) sum += (a[k] - b[k]) * (a[k] - b[k]);
  return sum;
}

double PointSegmentDistance(const double* p, const double* s, const double* e, int d) {
  const double t = NearestParameter(p, s, e, d);
  double x[kMaxDimension];
  for (int k = 0; k < d; ++k) x[k] = s[k] + t * (e[k] - s[k]);
  return std::sqrt(SquaredDistance(p, x, d));
}

// The closest pair of points between segments [s1, e1] and [s2, e2], as parameters on each and
// their distance. Exact: the interior solution when it lies inside both segments, otherwise
// the best of the four endpoint-to-segment candidates.
struct ClosestPair {
  double t1, t2, distance;
};

ClosestPair Closest(const double* s1, const double* e1, const double* s2, const double* e2, int d) {
  double u[kMaxDimension], v[kMaxDimension], w[kMaxDimension];
  for (int k = 0; k < d; ++k) {
    u[k] = e1[k] - s1[k];
    v[k] = e2[k] - s2[k];
    w[k] = s1[k] - s2[k];
  }
  auto distance = [&](double t1, double t2) {
    double sum = 0.0;
    for (int k = 0; k < d; ++k) {
      const double difference = w[k] + t1 * u[k] - t2 * v[k];
      sum += difference * difference;
    }
    return std::sqrt(sum);
  };
  const double a = Dot(u, u, d), b = Dot(u, v, d), c = Dot(v, v, d);
  const double dd = Dot(u, w, d), e = Dot(v, w, d);
  const double denominator = a * c - b * b;
  if (denominator > 1e-14 * a * c && a > 0 && c > 0) {
    const double t1 = (b * e - c * dd) / denominator;
    const double t2 = (a * e - b * dd) / denominator;
    if (t1 >= 0 && t1 <= 1 && t2 >= 0 && t2 <= 1) return {t1, t2, distance(t1, t2)};
  }
  ClosestPair best{0.0, 0.0, std::numeric_limits<double>::infinity()};
  auto consider = [&](double t1, double t2) {
    const double candidate = distance(t1, t2);
    if (candidate < best.distance) best = {t1, t2, candidate};
  };
  consider(0.0, NearestParameter(s1, s2, e2, d));
  consider(1.0, NearestParameter(e1, s2, e2, d));
  consider(NearestParameter(s2, s1, e1, d), 0.0);
  consider(NearestParameter(e2, s1, e1, d), 1.0);
  return best;
}

// Calls visit(x, weight) for the nodes of a rule for the mean over segment [s, e], split at
// parameter `split`. `order_for(length)` gives the order of a piece.
template <class OrderFor, class Visit>
void ForSegmentNodes(const double* s, const double* e, int d, double split, OrderFor&& order_for,
                     Visit&& visit) {
  double v[kMaxDimension];
  for (int k = 0; k < d; ++k) v[k] = e[k] - s[k];
  const double length = std::sqrt(Dot(v, v, d));
  const double bounds[3] = {0.0, split, 1.0};
  double x[kMaxDimension];
  for (int piece = 0; piece < 2; ++piece) {
    const double t0 = bounds[piece], t1 = bounds[piece + 1];
    const double fraction = t1 - t0;
    if (fraction <= 1e-12) continue;
    const ClenshawCurtisRule& rule = ClenshawCurtisRule::Get(order_for(fraction * length));
    const auto& nodes = rule.unit_nodes();
    const auto& weights = rule.unit_weights();
    for (size_t n = 0; n < nodes.size(); ++n) {
      const double t = t0 + fraction * nodes[n];
      for (int k = 0; k < d; ++k) x[k] = s[k] + t * v[k];
      visit(static_cast<const double*>(x), fraction * weights[n]);
    }
  }
}

bool IsDegenerate(const Observations& o, int i) {
  return !o.is_segment(i) || o.Length(i) <= kDegenerateLength;
}

// For two segments, whether observation j of b should be the outer integral: the longer
// segment is outer, ties broken by coordinates. This makes Evaluate(a,i,b,j) == Evaluate(b,j,a,i)
// exactly, so assembled matrices are symmetric whichever way they are built.
bool SecondIsOuter(const Observations& a, int i, const Observations& b, int j) {
  const double la = a.Length(i), lb = b.Length(j);
  if (la != lb) return lb > la;
  const int d = a.dimension();
  for (int k = 0; k < d; ++k) {
    if (a.start(i)[k] != b.start(j)[k]) return b.start(j)[k] < a.start(i)[k];
    if (a.end(i)[k] != b.end(j)[k]) return b.end(j)[k] < a.end(i)[k];
  }
  return false;
}

// The distance used for the negligible-distance cutoff: 0 for two points (never cut: their
// covariance is one kernel evaluation anyway), else the exact distance between the observations.
double PairDistance(const Observations& a, int i, const Observations& b, int j) {
  if (!a.is_segment(i) && !b.is_segment(j)) return 0.0;
  const int d = a.dimension();
  if (IsDegenerate(a, i) && IsDegenerate(b, j))
    return std::sqrt(SquaredDistance(a.start(i), b.start(j), d));
  if (IsDegenerate(a, i)) return PointSegmentDistance(a.start(i), b.start(j), b.end(j), d);
  if (IsDegenerate(b, j)) return PointSegmentDistance(b.start(j), a.start(i), a.end(i), d);
  return Closest(a.start(i), a.end(i), b.start(j), b.end(j), d).distance;
}

// Calls visit(x, y, weight) over a quadrature rule for the mean of f(x, y) with x on observation
// i of a and y on observation j of b.
template <class OrderFor, class Visit>
void ForPairNodes(const Observations& a, int i, const Observations& b, int j, OrderFor&& order_for,
                  Visit&& visit) {
  const int d = a.dimension();
  const bool point_a = IsDegenerate(a, i);
  const bool point_b = IsDegenerate(b, j);
  if (point_a && point_b) {
    visit(a.start(i), b.start(j), 1.0);
    return;
  }
  if (point_a) {
    const double* p = a.start(i);
    ForSegmentNodes(b.start(j), b.end(j), d, NearestParameter(p, b.start(j), b.end(j), d),
                    order_for, [&](const double* y, double w) { visit(p, y, w); });
    return;
  }
  if (point_b) {
    const double* p = b.start(j);
    ForSegmentNodes(a.start(i), a.end(i), d, NearestParameter(p, a.start(i), a.end(i), d),
                    order_for, [&](const double* x, double w) { visit(x, p, w); });
    return;
  }
  const bool swap = SecondIsOuter(a, i, b, j);
  const double* s1 = swap ? b.start(j) : a.start(i);
  const double* e1 = swap ? b.end(j) : a.end(i);
  const double* s2 = swap ? a.start(i) : b.start(j);
  const double* e2 = swap ? a.end(i) : b.end(j);
  const double split = Closest(s1, e1, s2, e2, d).t1;
  ForSegmentNodes(s1, e1, d, split, order_for, [&](const double* x, double wx) {
    ForSegmentNodes(s2, e2, d, NearestParameter(x, s2, e2, d), order_for,
                    [&](const double* y, double wy) {
                      if (swap) {
                        visit(y, x, wx * wy);
                      } else {
                        visit(x, y, wx * wy);
                      }
                    });
  });
}

// erf(x2) - erf(x1) for x1 <= x2 without cancellation in the tails.
double ErfDifference(double x1, double x2) {
  if (x1 > 0.0) return std::erfc(x1) - std::erfc(x2);
  if (x2 < 0.0) return std::erfc(-x2) - std::erfc(-x1);
  return std::erf(x2) - std::erf(x1);
}

// A point and a segment [s, e] in whitened coordinates (u = T x): the offsets tw = T(p - s) and
// tv = T(e - s), the segment's length, the position of the foot of the perpendicular from p
// along it, and the squared distance of p from its line.
struct WhitenedPair {
  double tw[kMaxDimension], tv[kMaxDimension];
  double length, along, h2;
};

WhitenedPair Whiten(const LengthScale& scale, const double* p, const double* s, const double* e) {
  const int d = scale.dimension();
  double w[kMaxDimension], v[kMaxDimension];
  for (int k = 0; k < d; ++k) {
    w[k] = p[k] - s[k];
    v[k] = e[k] - s[k];
  }
  WhitenedPair pair;
  scale.Transform(w, pair.tw);
  scale.Transform(v, pair.tv);
  pair.length = std::sqrt(Dot(pair.tv, pair.tv, d));
  const double ww = Dot(pair.tw, pair.tw, d);
  pair.along = pair.length > kDegenerateLength ? Dot(pair.tw, pair.tv, d) / pair.length : 0.0;
  pair.h2 = pair.length > kDegenerateLength ? std::max(ww - pair.along * pair.along, 0.0) : ww;
  return pair;
}

// Mean over segment [s, e] of exp(-|T(p - x)|^2 / 2) (unit-variance SE in whitened space).
double SquaredExponentialPointSegment(const LengthScale& scale, const double* p, const double* s,
                                      const double* e) {
  const WhitenedPair pair = Whiten(scale, p, s, e);
  if (pair.length <= kDegenerateLength) return std::exp(-0.5 * pair.h2);
  constexpr double kInverseSqrt2 = 0.70710678118654752;
  const double integral =
      std::sqrt(std::numbers::pi / 2.0) *
      ErfDifference(-pair.along * kInverseSqrt2, (pair.length - pair.along) * kInverseSqrt2);
  return std::exp(-0.5 * pair.h2) * integral / pair.length;
}

// Mean over segment [s, e] of g(|T(p - x)|) for a tabulated profile g, `length` = |T(e - s)|.
// If `gradient` is not null it receives the derivatives with respect to the LengthScale's
// parameters, taken from the same interpolant (so they are the exact derivatives of the value).
double TabulatedPointSegment(const LengthScale& scale, const internal::ProfileIntegralTable& table,
                             const double* p, const double* s, const double* e, double length,
                             double* gradient) {
  const int d = scale.dimension();
  const WhitenedPair pair = Whiten(scale, p, s, e);
  const double* tw = pair.tw;
  const double* tv = pair.tv;
  const double along = pair.along;
  const double h = std::sqrt(pair.h2);
  if (gradient == nullptr) {
    return (table.Integral(h, length - along) - table.Integral(h, -along)) / length;
  }
  double g1_h, g1_u, g2_h, g2_u;
  const double g1 = table.Integral(h, length - along, &g1_h, &g1_u);
  const double g2 = table.Integral(h, -along, &g2_h, &g2_u);
  const double mean = (g1 - g2) / length;
  double w[kMaxDimension], v[kMaxDimension];
  for (int k = 0; k < d; ++k) {
    w[k] = p[k] - s[k];
    v[k] = e[k] - s[k];
  }
  const int m = scale.num_parameters();
  std::vector<double> jw(static_cast<size_t>(m) * d), jv(static_cast<size_t>(m) * d);
  scale.TransformJacobian(w, jw.data());
  scale.TransformJacobian(v, jv.data());
  for (int q = 0; q < m; ++q) {
    const double* dw = &jw[static_cast<size_t>(q) * d];
    const double* dv = &jv[static_cast<size_t>(q) * d];
    const double d_length = Dot(tv, dv, d) / length;
    const double d_along = (Dot(dw, tv, d) + Dot(tw, dv, d)) / length - along * d_length / length;
    // G is even in h, so its h-derivative vanishes at h = 0 whatever dh is.
    const double d_h = h > 1e-12 ? (Dot(tw, dw, d) - along * d_along) / h : 0.0;
    const double d_g1 = g1_h * d_h + g1_u * (d_length - d_along);
    const double d_g2 = g2_h * d_h - g2_u * d_along;
    gradient[q] = (d_g1 - d_g2) / length - mean * d_length / length;
  }
  return mean;
}

// Length of segment i of o in whitened coordinates.
double WhitenedLength(const LengthScale& scale, const Observations& o, int i) {
  const int d = o.dimension();
  double v[kMaxDimension], tv[kMaxDimension];
  for (int k = 0; k < d; ++k) v[k] = o.end(i)[k] - o.start(i)[k];
  scale.Transform(v, tv);
  return std::sqrt(Dot(tv, tv, d));
}

// Below this whitened length a tabulated mean (a difference of table values divided by the
// length) loses accuracy; such segments use quadrature.
constexpr double kShortestTabulatedSegment = 0.5;

// Covariance (and, if `gradient` is not null, its gradient with respect to the kernel's
// parameters [log sf2, length scale...]) of a pair involving a segment under a Matern 3/5 term,
// from the profile's integral table. Returns false when the pair is not for the table (two
// points, or a segment shorter than kShortestTabulatedSegment): the caller uses quadrature.
template <class OrderFor>
bool TabulatedTerm(const StationaryKernel& kernel, const Observations& a, int i,
                   const Observations& b, int j, OrderFor&& order_for, double* value,
                   double* gradient) {
  const bool point_a = IsDegenerate(a, i);
  const bool point_b = IsDegenerate(b, j);
  if (point_a && point_b) return false;
  const LengthScale& scale = kernel.length_scale();
  const auto& table = internal::ProfileIntegralTable::Get(kernel.profile());
  const int m = scale.num_parameters();
  std::vector<double> metric(gradient ? m : 0), node(gradient ? m : 0);
  double mean = 0.0;
  if (point_a || point_b) {
    const Observations& points = point_a ? a : b;
    const Observations& segments = point_a ? b : a;
    const int p = point_a ? i : j;
    const int q = point_a ? j : i;
    const double length = WhitenedLength(scale, segments, q);
    if (length < kShortestTabulatedSegment) return false;
    mean = TabulatedPointSegment(scale, table, points.start(p), segments.start(q), segments.end(q),
                                 length, gradient ? metric.data() : nullptr);
  } else {
    // Outer quadrature along the longer segment of the tabulated inner integral.
    const bool swap = SecondIsOuter(a, i, b, j);
    const double inner_length = swap ? WhitenedLength(scale, a, i) : WhitenedLength(scale, b, j);
    if (inner_length < kShortestTabulatedSegment) return false;
    const int d = a.dimension();
    const double* s1 = swap ? b.start(j) : a.start(i);
    const double* e1 = swap ? b.end(j) : a.end(i);
    const double* s2 = swap ? a.start(i) : b.start(j);
    const double* e2 = swap ? a.end(i) : b.end(j);
    const double split = Closest(s1, e1, s2, e2, d).t1;
    ForSegmentNodes(s1, e1, d, split, order_for, [&](const double* x, double w) {
      mean += w * TabulatedPointSegment(scale, table, x, s2, e2, inner_length,
                                        gradient ? node.data() : nullptr);
      for (int k = 0; k < static_cast<int>(node.size()); ++k) metric[k] += w * node[k];
    });
  }
  *value = kernel.sf2() * mean;
  if (gradient) {
    gradient[0] = *value;  // d / d log sf2
    for (int k = 0; k < m; ++k) gradient[1 + k] = kernel.sf2() * metric[k];
  }
  return true;
}

}  // namespace

ObservationCovariance::ObservationCovariance(const Kernel& kernel, QuadratureOptions options)
    : kernel_(&kernel), options_(options) {
  // Flatten nested sums into terms.
  struct Pending {
    const Kernel* kernel;
    int offset;
  };
  std::vector<Pending> stack = {{&kernel, 0}};
  while (!stack.empty()) {
    Pending pending = stack.back();
    stack.pop_back();
    const auto* composite = dynamic_cast<const CompositeKernel*>(pending.kernel);
    if (composite && composite->operation() == CompositeKernel::Operation::kSum) {
      for (int t = composite->num_terms() - 1; t >= 0; --t) {
        stack.push_back({&composite->term(t), pending.offset + composite->parameter_offset(t)});
      }
      continue;
    }
    const auto* stationary = dynamic_cast<const StationaryKernel*>(pending.kernel);
    const bool closed = options_.use_closed_forms && stationary &&
                        stationary->profile() == StationaryKernel::Profile::kSquaredExponential;
    const bool tabulated = options_.use_closed_forms && stationary &&
                           internal::ProfileIntegralTable::Supports(stationary->profile());
    terms_.push_back({pending.kernel, pending.offset, closed, tabulated});
  }
}

int ObservationCovariance::OrderFor(double length, double characteristic_length) const {
  if (!std::isfinite(characteristic_length)) {
    // Polynomial kernels of low degree: a fixed moderate order integrates them exactly.
    return std::max(options_.min_order, 8);
  }
  const double order = std::ceil(options_.nodes_per_length_scale * length / characteristic_length);
  return static_cast<int>(std::clamp(order, static_cast<double>(options_.min_order),
                                     static_cast<double>(options_.max_order)));
}

double ObservationCovariance::EvaluateTerm(const Term& term, const Observations& a, int i,
                                           const Observations& b, int j, double distance) const {
  const double ell = term.kernel->CharacteristicLength();
  auto order_for = [&](double length) { return OrderFor(length, ell); };
  if (distance > term.kernel->NegligibleDistance()) return 0.0;
  if (term.closed_form) {
    const auto& se = static_cast<const StationaryKernel&>(*term.kernel);
    const bool point_a = IsDegenerate(a, i);
    const bool point_b = IsDegenerate(b, j);
    if (point_a && point_b) return se.Evaluate(a.start(i), b.start(j));
    if (point_a || point_b) {
      const Observations& point_set = point_a ? a : b;
      const Observations& segment_set = point_a ? b : a;
      const int p = point_a ? i : j;
      const int s = point_a ? j : i;
      return se.sf2() * SquaredExponentialPointSegment(se.length_scale(), point_set.start(p),
                                                       segment_set.start(s), segment_set.end(s));
    }
    // Semi-analytic: quadrature along segment a of the closed form against segment b.
    const int d = a.dimension();
    const bool swap = SecondIsOuter(a, i, b, j);
    const double* s1 = swap ? b.start(j) : a.start(i);
    const double* e1 = swap ? b.end(j) : a.end(i);
    const double* s2 = swap ? a.start(i) : b.start(j);
    const double* e2 = swap ? a.end(i) : b.end(j);
    // The outer integrand is analytic (the inner closed form smooths the kink away), so one
    // piece without a split suffices.
    double sum = 0.0;
    ForSegmentNodes(s1, e1, d, 0.0, order_for, [&](const double* x, double w) {
      sum += w * SquaredExponentialPointSegment(se.length_scale(), x, s2, e2);
    });
    return se.sf2() * sum;
  }
  if (term.tabulated) {
    double value;
    if (TabulatedTerm(static_cast<const StationaryKernel&>(*term.kernel), a, i, b, j, order_for,
                      &value, nullptr)) {
      return value;
    }
  }
  double sum = 0.0;
  ForPairNodes(a, i, b, j, order_for, [&](const double* x, const double* y, double w) {
    sum += w * term.kernel->Evaluate(x, y);
  });
  return sum;
}

double ObservationCovariance::Evaluate(const Observations& a, int i, const Observations& b,
                                       int j) const {
  assert(a.dimension() == kernel_->dimension() && b.dimension() == kernel_->dimension());
  const double distance = PairDistance(a, i, b, j);
  double sum = 0.0;
  for (const Term& term : terms_) sum += EvaluateTerm(term, a, i, b, j, distance);
  return sum;
}

void ObservationCovariance::EvaluateGradient(const Observations& a, int i, const Observations& b,
                                             int j, double* gradient) const {
  const int total = kernel_->num_parameters();
  std::fill(gradient, gradient + total, 0.0);
  double scratch[128];
  assert(total <= 128);
  const double distance = PairDistance(a, i, b, j);
  for (const Term& term : terms_) {
    const int count = term.kernel->num_parameters();
    double* out = gradient + term.parameter_offset;
    const double ell = term.kernel->CharacteristicLength();
    if (distance > term.kernel->NegligibleDistance()) continue;  // as negligible as the value
    auto order_for = [&](double length) { return OrderFor(length, ell); };
    if (term.tabulated) {
      double value;
      if (TabulatedTerm(static_cast<const StationaryKernel&>(*term.kernel), a, i, b, j, order_for,
                        &value, out)) {
        continue;
      }
    }
    ForPairNodes(a, i, b, j, order_for, [&](const double* x, const double* y, double w) {
      term.kernel->EvaluateWithGradient(x, y, scratch);
      for (int p = 0; p < count; ++p) out[p] += w * scratch[p];
    });
  }
}

namespace {

// Indices of the point observations (degenerate segments count as points) in [begin, end).
std::vector<int> PointIndices(const Observations& o, int begin, int end) {
  std::vector<int> points;
  for (int i = begin; i < end; ++i) {
    if (IsDegenerate(o, i)) points.push_back(i);
  }
  return points;
}

Eigen::MatrixXd Coordinates(const Observations& o, const std::vector<int>& indices) {
  Eigen::MatrixXd coordinates(o.dimension(), indices.size());
  for (size_t c = 0; c < indices.size(); ++c) {
    for (int k = 0; k < o.dimension(); ++k) coordinates(k, c) = o.start(indices[c])[k];
  }
  return coordinates;
}

constexpr int kBlockColumns = 128;
constexpr int kBlockRows = 512;

// Whether indices are offset, offset + 1, ... (all the observations from `offset` on, in order).
bool IsRun(const std::vector<int>& indices, int offset) {
  for (size_t i = 0; i < indices.size(); ++i) {
    if (indices[i] != offset + static_cast<int>(i)) return false;
  }
  return true;
}

}  // namespace

void ObservationCovariance::PointBlockInto(const Observations& a, const std::vector<int>& rows,
                                           int row_offset, const Observations& b,
                                           const std::vector<int>& columns,
                                           Eigen::Ref<Eigen::MatrixXd> out) const {
  if (rows.empty() || columns.empty()) return;
  const Eigen::MatrixXd xa = Coordinates(a, rows);
  const Eigen::MatrixXd xb = Coordinates(b, columns);
  const int row_count = static_cast<int>(rows.size());
  const int column_count = static_cast<int>(columns.size());
  // Where the points are all the observations, in order (the usual case: free space as points),
  // the kernel adds straight into `out`; otherwise into a tile that is then scattered.
  const bool direct = IsRun(rows, row_offset) && IsRun(columns, 0);
  // Tiles of kBlockRows x kBlockColumns, in parallel.
  tbb::parallel_for(
      tbb::blocked_range2d<int>(0, row_count, kBlockRows, 0, column_count, kBlockColumns),
      [&](const tbb::blocked_range2d<int>& range) {
        const int r0 = range.rows().begin(), nr = range.rows().size();
        const int c0 = range.cols().begin(), nc = range.cols().size();
        if (direct) {
          auto tile = out.block(r0, c0, nr, nc);
          tile.setZero();
          kernel_->AddBlock(xa.middleCols(r0, nr), xb.middleCols(c0, nc), tile);
          return;
        }
        Eigen::MatrixXd block = Eigen::MatrixXd::Zero(nr, nc);
        kernel_->AddBlock(xa.middleCols(r0, nr), xb.middleCols(c0, nc), block);
        for (int c = 0; c < nc; ++c) {
          const int j = columns[c0 + c];
          for (int r = 0; r < nr; ++r) out(rows[r0 + r] - row_offset, j) = block(r, c);
        }
      });
}

Eigen::MatrixXd ObservationCovariance::Matrix(const Observations& a) const {
  const int n = a.size();
  Eigen::MatrixXd k(n, n);
  // Point-point entries: vectorised blocks, then mirrored so that the matrix is exactly
  // symmetric (SIMD and scalar tails of exp() may differ in the last bit).
  const std::vector<int> points = PointIndices(a, 0, n);
  PointBlockInto(a, points, 0, a, points, k);
  tbb::parallel_for(0, static_cast<int>(points.size()), [&](int r) {
    for (size_t c = r + 1; c < points.size(); ++c)
      k(points[c], points[r]) = k(points[r], points[c]);
  });
  // Everything that involves a segment: pair by pair.
  tbb::parallel_for(0, n, [&](int i) {
    const bool point_i = IsDegenerate(a, i);
    for (int j = i; j < n; ++j) {
      if (point_i && IsDegenerate(a, j)) continue;
      k(i, j) = k(j, i) = Evaluate(a, i, a, j);
    }
  });
  return k;
}

Eigen::MatrixXd ObservationCovariance::Cross(const Observations& a, const Observations& b) const {
  Eigen::MatrixXd k(a.size(), b.size());
  CrossInto(a, 0, a.size(), b, k);
  return k;
}

void ObservationCovariance::CrossInto(const Observations& a, int a_begin, int a_end,
                                      const Observations& b,
                                      Eigen::Ref<Eigen::MatrixXd> out) const {
  assert(out.rows() == a_end - a_begin && out.cols() == b.size());
  const std::vector<int> a_points = PointIndices(a, a_begin, a_end);
  const std::vector<int> b_points = PointIndices(b, 0, b.size());
  PointBlockInto(a, a_points, a_begin, b, b_points, out);
  if (static_cast<int>(a_points.size()) == a_end - a_begin &&
      static_cast<int>(b_points.size()) == b.size()) {
    return;
  }
  // Pairs with a segment, parallel over both axes so that one new observation against many old
  // ones (active sampling) and many queries against a model both spread over the cores.
  tbb::parallel_for(tbb::blocked_range2d<int>(a_begin, a_end, 0, b.size()),
                    [&](const tbb::blocked_range2d<int>& range) {
                      for (int j = range.cols().begin(); j < range.cols().end(); ++j) {
                        const bool point_j = IsDegenerate(b, j);
                        for (int i = range.rows().begin(); i < range.rows().end(); ++i) {
                          if (point_j && IsDegenerate(a, i)) continue;
                          out(i - a_begin, j) = Evaluate(a, i, b, j);
                        }
                      }
                    });
}

std::vector<Eigen::MatrixXd> ObservationCovariance::MatrixGradients(const Observations& a) const {
  const int n = a.size();
  const int p = kernel_->num_parameters();
  std::vector<Eigen::MatrixXd> gradients(p, Eigen::MatrixXd(n, n));
  tbb::parallel_for(0, n, [&](int i) {
    double g[128];
    for (int j = i; j < n; ++j) {
      EvaluateGradient(a, i, a, j, g);
      for (int q = 0; q < p; ++q) {
        gradients[q](i, j) = g[q];
        gradients[q](j, i) = g[q];
      }
    }
  });
  return gradients;
}

bool ObservationCovariance::AddWeightedMatrixGradients(const Observations& a,
                                                       const Eigen::MatrixXd& w,
                                                       double* gradient) const {
  const int n = a.size();
  assert(w.rows() == n && w.cols() == n);
  if (!kernel_->HasWeightedParameterGradients()) return false;
  const std::vector<int> points = PointIndices(a, 0, n);
  if (static_cast<int>(points.size()) != n) return false;
  const int p = kernel_->num_parameters();
  const Eigen::MatrixXd x = Coordinates(a, points);
  // Column block c: its square on the diagonal once, the rows above it twice (w is
  // symmetric). Each block has its own sums, added in block order.
  const int blocks = (n + kBlockColumns - 1) / kBlockColumns;
  Eigen::MatrixXd sums = Eigen::MatrixXd::Zero(p, blocks);
  tbb::parallel_for(0, blocks, [&](int c) {
    const int c0 = c * kBlockColumns, nc = std::min(kBlockColumns, n - c0);
    Eigen::VectorXd above = Eigen::VectorXd::Zero(p);
    kernel_->AddWeightedParameterGradients(x.middleCols(0, c0), x.middleCols(c0, nc),
                                           w.block(0, c0, c0, nc), above.data());
    kernel_->AddWeightedParameterGradients(x.middleCols(c0, nc), x.middleCols(c0, nc),
                                           w.block(c0, c0, nc, nc), sums.col(c).data());
    sums.col(c) += 2.0 * above;
  });
  for (int c = 0; c < blocks; ++c) {
    for (int q = 0; q < p; ++q) gradient[q] += sums(q, c);
  }
  return true;
}

Eigen::VectorXd ObservationCovariance::PriorVariances(const Observations& a) const {
  Eigen::VectorXd variances(a.size());
  for (int i = 0; i < a.size(); ++i) variances[i] = Evaluate(a, i, a, i);
  return variances;
}

}  // namespace gpmap
