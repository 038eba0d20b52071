#include "held_out_calibration.h"

#include <tbb/parallel_for.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <array>
#include <cmath>
#include <utility>
#include <vector>

#include "evidence_layer.h"
#include "gpmap/gp/normal.h"
#include "split_mix.h"

namespace gpmap::map_internal {
namespace {

// In [0, 1), from splitmix64: the sampled points are the same on every platform and after a
// restart.
double Uniform(std::uint64_t* state) {
  return static_cast<double>(SplitMix64(state) >> 11) * 0x1.0p-53;
}

// Newton steps from the optimiser's answer until the step is at rounding level. L-BFGS stops at
// a tolerance on the cost, which leaves x uncertain in its fourth digit: records that differ by
// rounding (a map restored from a snapshot refactorises its submaps from scratch, a map under a
// memory budget rebuilds released factors) would give visibly different alpha and beta, and
// from there p. At the optimum itself they differ by rounding too; that needs an objective
// smooth in x (PoolProbabilities squeezes, never clips). The Hessian is the central difference
// of the analytic gradient; a coordinate at a bound stays.
void PolishByNewton(Objective& objective, const OptimizerOptions& bounds,
                    OptimizerSummary* summary) {
  const Eigen::Index n = summary->x.size();
  Eigen::VectorXd x = summary->x, gradient(n);
  double cost = objective.Evaluate(x, &gradient);
  for (int iteration = 0; iteration < 20; ++iteration) {
    Eigen::MatrixXd hessian(n, n);
    for (Eigen::Index j = 0; j < n; ++j) {
      const double h = 1e-5 * std::max(1.0, std::abs(x[j]));
      Eigen::VectorXd plus = x, minus = x, g_plus(n), g_minus(n);
      plus[j] += h;
      minus[j] -= h;
      objective.Evaluate(plus, &g_plus);
      objective.Evaluate(minus, &g_minus);
      hessian.col(j) = (g_plus - g_minus) / (2.0 * h);
    }
    hessian = 0.5 * (hessian + hessian.transpose()).eval();
    // The Newton step in the coordinates not held at a bound by their gradient.
    std::vector<Eigen::Index> free;
    for (Eigen::Index j = 0; j < n; ++j) {
      const bool at_lower = x[j] <= bounds.lower_bounds[j] && gradient[j] > 0.0;
      const bool at_upper = x[j] >= bounds.upper_bounds[j] && gradient[j] < 0.0;
      if (!at_lower && !at_upper) free.push_back(j);
    }
    if (free.empty()) return;
    const auto m = static_cast<Eigen::Index>(free.size());
    Eigen::MatrixXd free_hessian(m, m);
    Eigen::VectorXd free_gradient(m);
    for (Eigen::Index a = 0; a < m; ++a) {
      free_gradient[a] = gradient[free[a]];
      for (Eigen::Index b = 0; b < m; ++b) free_hessian(a, b) = hessian(free[a], free[b]);
    }
    const Eigen::LLT<Eigen::MatrixXd> factor(free_hessian);
    if (factor.info() != Eigen::Success) return;
    const Eigen::VectorXd free_step = -factor.solve(free_gradient);
    Eigen::VectorXd next = x;
    for (Eigen::Index a = 0; a < m; ++a) next[free[a]] += free_step[a];
    next = next.cwiseMax(bounds.lower_bounds).cwiseMin(bounds.upper_bounds);
    Eigen::VectorXd next_gradient(n);
    const double next_cost = objective.Evaluate(next, &next_gradient);
    // Near the optimum the cost changes by less than its rounding (a sum over thousands of
    // records): there a step that leaves the cost equal to rounding is taken if it shrinks the
    // gradient in the free coordinates, which Newton does quadratically.
    auto free_norm = [&](const Eigen::VectorXd& g) {
      double sum = 0.0;
      for (const Eigen::Index j : free) sum += g[j] * g[j];
      return sum;
    };
    const bool lower = next_cost < cost;
    const bool level = next_cost <= cost + 1e-12 * std::abs(cost) &&
                       free_norm(next_gradient) < free_norm(gradient);
    if (!std::isfinite(next_cost) || !(lower || level)) return;
    const bool done = (next - x).cwiseAbs().maxCoeff() <= 1e-13 * (1.0 + x.cwiseAbs().maxCoeff());
    x = next;
    cost = next_cost;
    gradient = next_gradient;
    summary->x = x;
    summary->final_cost = cost;
    if (done) return;
  }
}

}  // namespace

HeldOutPoints SampleHeldOutPoints(const Observations& scan, int beam_stride, double free_end_margin,
                                  std::uint64_t seed) {
  std::vector<double> xy, labels, weights;
  std::uint64_t state = seed;
  int hits = 0, frees = 0;
  for (int i = 0; i < scan.size(); ++i) {
    const double* s = scan.start(i);
    if (!scan.is_segment(i)) {
      if (scan.target(i) > 0.0 && hits++ % beam_stride == 0) {
        xy.insert(xy.end(), {s[0], s[1]});
        labels.push_back(1.0);
        weights.push_back(1.0);
      }
      continue;
    }
    if (scan.target(i) > 0.0 || frees++ % beam_stride != 0) continue;
    const double* e = scan.end(i);
    const double beam = std::hypot(e[0] - s[0], e[1] - s[1]) + free_end_margin;
    const double t = Uniform(&state);
    xy.insert(xy.end(), {s[0] + t * (e[0] - s[0]), s[1] + t * (e[1] - s[1])});
    labels.push_back(-1.0);
    weights.push_back(std::max(1.0, 0.5 * beam - 0.5));
  }
  const auto n = static_cast<Eigen::Index>(labels.size());
  HeldOutPoints out;
  out.points = Eigen::Map<const Eigen::Matrix2Xd>(xy.data(), 2, n);
  out.labels = Eigen::Map<const Eigen::VectorXd>(labels.data(), n);
  out.weights = Eigen::Map<const Eigen::VectorXd>(weights.data(), n);
  return out;
}

HeldOutCalibration::HeldOutCalibration(const HeldOutCalibrationOptions& options, Pool pool)
    : options_(options), pool_(pool) {}

void HeldOutCalibration::Add(const Eigen::VectorXd& mean, const Eigen::VectorXd& variance,
                             const Eigen::VectorXd& evidence, const HeldOutPoints& points) {
  absl::MutexLock lock(&mutex_);
  const size_t capacity = static_cast<size_t>(options_.capacity);
  for (Eigen::Index i = 0; i < points.labels.size(); ++i) {
    const HeldOutRecord record{mean[i], variance[i], points.weights[i], points.labels[i] > 0.0,
                               evidence.size() > 0 ? evidence[i] : 0.5};
    if (ring_.size() < capacity) {
      ring_.push_back(record);
    } else {
      ring_[next_] = record;
      next_ = (next_ + 1) % capacity;
    }
  }
}

HeldOutCalibration::Columns HeldOutCalibration::Snapshot() const {
  // Oldest first, as Save() writes them: a map restored from a snapshot sums in the same order
  // and fits the same alpha and beta to the last bit.
  const std::vector<HeldOutRecord> records = Save().records;
  const Eigen::Index n = static_cast<Eigen::Index>(records.size());
  Columns columns;
  columns.mean.resize(n);
  columns.variance.resize(n);
  columns.labels.resize(n);
  columns.weights.resize(n);
  columns.evidence.resize(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const HeldOutRecord& record = records[static_cast<size_t>(i)];
    columns.mean[i] = record.mean;
    columns.variance[i] = record.variance;
    columns.labels[i] = record.occupied ? 1.0 : -1.0;
    columns.weights[i] = record.weight;
    columns.evidence[i] = record.evidence;
    columns.occupied += record.occupied ? 1 : 0;
  }
  return columns;
}

std::optional<OptimizerSummary> HeldOutCalibration::Fit(const ProbitCalibration& start,
                                                        double start_weight) const {
  const Columns columns = Snapshot();
  const int n = static_cast<int>(columns.labels.size());
  if (std::min(columns.occupied, n - columns.occupied) < options_.min_per_label) {
    return std::nullopt;
  }
  const bool fit_weight = pool_ == Pool::kFittedWeight;
  const int dimension = fit_weight ? 3 : 2;
  // The mean, not the sum, so that the optimiser's tolerances mean the same for any capacity.
  const double total = columns.weights.sum();
  FunctionObjective objective(dimension, [&](const Eigen::VectorXd& x, Eigen::VectorXd* gradient) {
    Eigen::Vector3d g;
    const double value = LogProbability(columns, {x[0], x[1]}, fit_weight ? x[2] : start_weight,
                                        gradient != nullptr ? &g : nullptr);
    if (gradient != nullptr) {
      gradient->resize(dimension);
      for (int j = 0; j < dimension; ++j) (*gradient)[j] = -g[j] / total;
    }
    return -value / total;
  });
  OptimizerOptions optimizer;
  optimizer.lower_bounds = Eigen::Vector2d(1e-3, -1e4);
  optimizer.upper_bounds = Eigen::Vector2d(options_.max_alpha, 1e4);
  Eigen::VectorXd from = start.alpha <= options_.max_alpha
                             ? Eigen::Vector2d(start.alpha, start.beta)
                             : Eigen::Vector2d(1.0, 0.0);
  if (fit_weight) {
    optimizer.lower_bounds = Eigen::Vector3d(1e-3, -1e4, kMinWeight);
    optimizer.upper_bounds = Eigen::Vector3d(options_.max_alpha, 1e4, kMaxWeight);
    from = Eigen::Vector3d(from[0], from[1], start_weight);
  }
  const Eigen::VectorXd initial =
      from.cwiseMax(optimizer.lower_bounds).cwiseMin(optimizer.upper_bounds);
  OptimizerSummary summary = Minimize(objective, initial, optimizer);
  if (summary.IsSolutionUsable()) PolishByNewton(objective, optimizer, &summary);
  // Started at the optimum (the last refit's), rounding may leave the polished point a few ulps
  // above it: then the start is the answer.
  if (summary.IsSolutionUsable() && summary.final_cost > summary.initial_cost) {
    summary.x = initial;
    summary.final_cost = summary.initial_cost;
  }
  return summary;
}

double HeldOutCalibration::LogProbability(const Columns& columns,
                                          const ProbitCalibration& calibration, double weight,
                                          Eigen::Vector3d* gradient) const {
  if (pool_ == Pool::kNone) {
    Eigen::Vector2d probit_gradient;
    const double value =
        ProbitLogProbability(columns.mean, columns.variance, columns.labels, columns.weights,
                             calibration, gradient != nullptr ? &probit_gradient : nullptr);
    if (gradient != nullptr) *gradient << probit_gradient, 0.0;
    return value;
  }
  // log p of the pool sigmoid(z), z = (1 - w) logit g + w logit e, g = Phi(r): d log p / d r =
  // +-sigmoid(-+z) dz/dg phi(r); d log p / d w by PoolProbabilities.
  // In chunks of kChunk records in parallel, each chunk's sums in its own column, added in
  // chunk order: the same value however the chunks were scheduled.
  const double a = calibration.alpha, b = calibration.beta;
  const Eigen::Index n = columns.mean.size();
  constexpr Eigen::Index kChunk = 2048;
  const Eigen::Index chunks = (n + kChunk - 1) / kChunk;
  Eigen::Matrix4Xd sums = Eigen::Matrix4Xd::Zero(4, chunks);
  tbb::parallel_for(Eigen::Index{0}, chunks, [&](Eigen::Index chunk) {
    double value = 0.0, dalpha = 0.0, dbeta = 0.0, dweight = 0.0;
    const Eigen::Index end = std::min(n, (chunk + 1) * kChunk);
    for (Eigen::Index i = chunk * kChunk; i < end; ++i) {
      const double denominator = std::sqrt(1.0 + a * a * columns.variance[i]);
      const double r = (a * columns.mean[i] + b) / denominator;
      std::array<double, 3> derivative;
      const double p = PoolProbabilities(NormalCdf(r), columns.evidence[i], weight,
                                         gradient != nullptr ? &derivative : nullptr);
      const bool occupied = columns.labels[i] >= 0.0;
      const double w = columns.weights[i];
      // p and 1 - p stay within [1e-4, 1 - 1e-4] by the pool's squeezing of both opinions.
      value += w * std::log(occupied ? p : 1.0 - p);
      if (gradient == nullptr) continue;
      const double dlog_dp = w * (occupied ? 1.0 / p : -1.0 / (1.0 - p));
      const double ratio = dlog_dp * derivative[0] * NormalPdf(r);  // d log p_i / d r_i
      const double d2 = denominator * denominator;
      dalpha += ratio * (columns.mean[i] / denominator -
                         (a * columns.mean[i] + b) * a * columns.variance[i] / (d2 * denominator));
      dbeta += ratio / denominator;
      dweight += dlog_dp * derivative[2];
    }
    sums.col(chunk) << value, dalpha, dbeta, dweight;
  });
  Eigen::Vector4d total = Eigen::Vector4d::Zero();
  for (Eigen::Index chunk = 0; chunk < chunks; ++chunk) total += sums.col(chunk);
  if (gradient != nullptr) *gradient << total[1], total[2], total[3];
  return total[0];
}

double HeldOutCalibration::MeanLogLoss(const ProbitCalibration& calibration, double weight) const {
  const Columns columns = Snapshot();
  if (columns.labels.size() == 0) return 0.0;
  return -LogProbability(columns, calibration, weight, nullptr) / columns.weights.sum();
}

int HeldOutCalibration::size() const {
  absl::MutexLock lock(&mutex_);
  return static_cast<int>(ring_.size());
}

HeldOutCalibration::State HeldOutCalibration::Save() const {
  absl::MutexLock lock(&mutex_);
  State state;
  state.records.reserve(ring_.size());
  for (size_t i = 0; i < ring_.size(); ++i)
    state.records.push_back(ring_[(next_ + i) % ring_.size()]);
  return state;
}

void HeldOutCalibration::Restore(State state) {
  absl::MutexLock lock(&mutex_);
  const size_t capacity = static_cast<size_t>(options_.capacity);
  std::vector<HeldOutRecord>& records = state.records;
  if (records.size() > capacity) records.erase(records.begin(), records.end() - capacity);
  ring_ = std::move(records);
  next_ = 0;
}

void HeldOutCalibration::Clear() {
  absl::MutexLock lock(&mutex_);
  ring_.clear();
  next_ = 0;
}

}  // namespace gpmap::map_internal
