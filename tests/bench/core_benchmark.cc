// Benchmarks of the GP core: covariance assembly for points and segments, incremental Cholesky
// against refactorising, batch prediction, and one log marginal likelihood with its gradient.
#include <benchmark/benchmark.h>

#include <Eigen/Cholesky>
#include <cmath>
#include <random>

#include "gpmap/gp/gaussian_process.h"
#include "gpmap/gp/multiclass.h"
#include "gpmap/gp/non_stationary_kernel.h"
#include "gpmap/gp/observation_covariance.h"

namespace gpmap {
namespace {

// A robot-like scene: points scattered in a 30 x 30 m area.
Observations RandomPoints(int n, int seed) {
  std::mt19937 random(seed);
  std::uniform_real_distribution<double> coordinate(0, 30);
  Observations points(2);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d p(coordinate(random), coordinate(random));
    points.AddPoint(p, std::sin(p[0]) * std::cos(p[1]));
  }
  return points;
}

// Segments of 1-8 m (free-space beams) starting in the same area.
Observations RandomSegments(int n, int seed) {
  std::mt19937 random(seed);
  std::uniform_real_distribution<double> coordinate(0, 30);
  std::uniform_real_distribution<double> length(1, 8);
  std::uniform_real_distribution<double> angle(0, 2 * M_PI);
  Observations segments(2);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d s(coordinate(random), coordinate(random));
    const double l = length(random), a = angle(random);
    segments.AddSegment(s, s + l * Eigen::Vector2d(std::cos(a), std::sin(a)), -1.0);
  }
  return segments;
}

void BM_AssemblePoints(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const Observations points = RandomPoints(n, 1);
  auto kernel = MakeThesisMappingKernel(2);
  ObservationCovariance covariance(*kernel);
  for (auto _ : state) benchmark::DoNotOptimize(covariance.Matrix(points));
  state.counters["entries/s"] =
      benchmark::Counter(0.5 * n * (n + 1), benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_AssemblePoints)->Arg(500)->Arg(2000)->Arg(5000)->Unit(benchmark::kMillisecond);

void BM_AssemblePointSegment(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const Observations points = RandomPoints(n, 2);
  const Observations segments = RandomSegments(n, 3);
  auto kernel = MakeMatern3(2, 1.0, 1.0);
  ObservationCovariance covariance(*kernel);
  for (auto _ : state) benchmark::DoNotOptimize(covariance.Cross(points, segments));
  state.counters["entries/s"] =
      benchmark::Counter(1.0 * n * n, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_AssemblePointSegment)->Arg(500)->Arg(2000)->Arg(5000)->Unit(benchmark::kMillisecond);

// Line-line at ell = 1: the SE closed form and Matern 3 (tabulated inner integral), both with an
// outer Clenshaw-Curtis rule.
void BM_AssembleSegmentSegment(benchmark::State& state, bool squared_exponential) {
  const int n = static_cast<int>(state.range(0));
  const Observations segments = RandomSegments(n, 4);
  auto kernel =
      squared_exponential ? MakeSquaredExponential(2, 1.0, 1.0) : MakeMatern3(2, 1.0, 1.0);
  ObservationCovariance covariance(*kernel);
  for (auto _ : state) benchmark::DoNotOptimize(covariance.Matrix(segments));
  state.counters["entries/s"] =
      benchmark::Counter(0.5 * n * (n + 1), benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK_CAPTURE(BM_AssembleSegmentSegment, se_closed_form, true)
    ->Arg(500)
    ->Arg(2000)
    ->Arg(5000)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_AssembleSegmentSegment, matern3, false)
    ->Arg(500)
    ->Arg(2000)
    ->Arg(5000)
    ->Unit(benchmark::kMillisecond);

// Appending k (default 100) observations to a model of n, against refactorising all n + 100 from
// scratch.
void BM_CholeskyAppend100(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const int k = state.range(1) > 0 ? static_cast<int>(state.range(1)) : 100;
  const Observations base = RandomPoints(n, 5);
  const Observations added = RandomPoints(k, 6);
  GaussianProcess gp(MakeThesisMappingKernel(2));
  if (!gp.Fit(base).ok()) state.SkipWithError("fit failed");
  // Room for the appended block, as a streaming user has after the factor's first growth; the
  // growth itself (an O(n^2) copy every time the size grows by half) is amortised over appends.
  gp.Reserve(n + k);
  for (auto _ : state) {
    if (!gp.Append(added).ok()) state.SkipWithError("append failed");
    benchmark::DoNotOptimize(gp.factor().data());
    // Back to n observations (O(k n) for zeroing the dropped rows; timed, so conservative).
    gp.RemoveLast(k);
  }
}
BENCHMARK(BM_CholeskyAppend100)
    ->Args({500, 100})
    ->Args({2000, 100})
    ->Args({5000, 100})
    ->Args({2000, 1})
    ->Unit(benchmark::kMillisecond);

void BM_RefactorAll(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  Observations all = RandomPoints(n, 5);
  all.Append(RandomPoints(100, 6));
  GaussianProcess gp(MakeThesisMappingKernel(2));
  for (auto _ : state) {
    if (!gp.Fit(all).ok()) state.SkipWithError("fit failed");
    benchmark::DoNotOptimize(gp.factor().data());
  }
}
BENCHMARK(BM_RefactorAll)->Arg(500)->Arg(2000)->Arg(5000)->Unit(benchmark::kMillisecond);

// The same with mapping-like data: half free-space segments (1-8 m), half hit points.
Observations Mixed(int n, int seed) {
  Observations mixed = RandomPoints(n / 2, seed);
  mixed.Append(RandomSegments(n - n / 2, seed + 1));
  return mixed;
}

void BM_CholeskyAppend100Mixed(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  GaussianProcess gp(MakeThesisMappingKernel(2));
  if (!gp.Fit(Mixed(n, 11)).ok()) state.SkipWithError("fit failed");
  gp.Reserve(n + 100);
  const Observations added = Mixed(100, 13);
  for (auto _ : state) {
    if (!gp.Append(added).ok()) state.SkipWithError("append failed");
    gp.RemoveLast(100);
  }
}
BENCHMARK(BM_CholeskyAppend100Mixed)->Arg(2000)->Unit(benchmark::kMillisecond);

void BM_RefactorAllMixed(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  Observations all = Mixed(n, 11);
  all.Append(Mixed(100, 13));
  GaussianProcess gp(MakeThesisMappingKernel(2));
  for (auto _ : state) {
    if (!gp.Fit(all).ok()) state.SkipWithError("fit failed");
  }
}
BENCHMARK(BM_RefactorAllMixed)->Arg(2000)->Unit(benchmark::kMillisecond);

// The linear algebra alone: Cholesky of an (n + 100)^2 matrix against the append's
// triangular solve, rank-100 update and 100^2 Cholesky.
void BM_FactorOnly(benchmark::State& state, bool append) {
  const int n = static_cast<int>(state.range(0));
  Observations all = RandomPoints(n + 100, 7);
  auto kernel = MakeThesisMappingKernel(2);
  ObservationCovariance covariance(*kernel);
  Eigen::MatrixXd k = covariance.Matrix(all);
  k.diagonal().array() += 0.01;
  const Eigen::MatrixXd l11 = k.topLeftCorner(n, n).llt().matrixL();
  for (auto _ : state) {
    if (append) {
      Eigen::MatrixXd s12 = k.topRightCorner(n, 100);
      l11.triangularView<Eigen::Lower>().solveInPlace(s12);
      Eigen::MatrixXd schur = k.bottomRightCorner(100, 100);
      schur.noalias() -= s12.transpose() * s12;
      Eigen::LLT<Eigen::MatrixXd> llt(schur);
      benchmark::DoNotOptimize(llt.matrixLLT().data());
    } else {
      Eigen::LLT<Eigen::MatrixXd> llt(k);
      benchmark::DoNotOptimize(llt.matrixLLT().data());
    }
  }
}
BENCHMARK_CAPTURE(BM_FactorOnly, append_100, true)
    ->Arg(2000)
    ->Arg(5000)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_FactorOnly, full_refactor, false)
    ->Arg(2000)
    ->Arg(5000)
    ->Unit(benchmark::kMillisecond);

// Mean and variance at 10,000 query points; the triangular solve is n^2 m flops.
void BM_PredictBatch10000(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const int m = 10000;
  GaussianProcess gp(MakeThesisMappingKernel(2));
  if (!gp.Fit(RandomPoints(n, 8)).ok()) state.SkipWithError("fit failed");
  const Observations queries = RandomPoints(m, 9);
  for (auto _ : state) benchmark::DoNotOptimize(gp.Predict(queries).variance.data());
  state.counters["points/s"] = benchmark::Counter(m, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["trsm_flops/s"] =
      benchmark::Counter(1.0 * n * n * m, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_PredictBatch10000)->Arg(500)->Arg(2000)->Arg(5000)->Unit(benchmark::kMillisecond);

// The triangular solve of the prediction alone, to separate BLAS-3 speed from kernel cost.
void BM_TriangularSolve(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const int m = 10000;
  Eigen::MatrixXd a = Eigen::MatrixXd::Random(n, n);
  Eigen::MatrixXd spd = a * a.transpose();
  spd.diagonal().array() += n;
  const Eigen::MatrixXd l = spd.llt().matrixL();
  const Eigen::MatrixXd rhs = Eigen::MatrixXd::Random(n, m);
  for (auto _ : state) {
    Eigen::MatrixXd v = rhs;
    l.triangularView<Eigen::Lower>().solveInPlace(v);
    benchmark::DoNotOptimize(v.data());
  }
  state.counters["flops/s"] =
      benchmark::Counter(1.0 * n * n * m, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_TriangularSolve)->Arg(2000)->Unit(benchmark::kMillisecond);

void BM_LogMarginalLikelihoodAndGradient(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  GaussianProcess gp(MakeThesisMappingKernel(2));
  if (!gp.Fit(RandomPoints(n, 10)).ok()) state.SkipWithError("fit failed");
  Eigen::VectorXd gradient;
  for (auto _ : state) benchmark::DoNotOptimize(gp.LogMarginalLikelihood(&gradient));
}
BENCHMARK(BM_LogMarginalLikelihoodAndGradient)
    ->Arg(500)
    ->Arg(2000)
    ->Arg(5000)
    ->Unit(benchmark::kMillisecond);

// Section 2.6-2.7 models against the stationary binary GP at the same n (points only, one
// Matern 3): fit (assemble + factorise), then the marginal likelihood with its gradient.
std::unique_ptr<Kernel> MakeNonStationary(int support_points) {
  Eigen::MatrixXd support(2, support_points);
  std::mt19937 random(3);
  std::uniform_real_distribution<double> coordinate(0, 30);
  for (int k = 0; k < support_points; ++k) support.col(k) << coordinate(random), coordinate(random);
  LengthScaleProcess process;
  process.support = support;
  process.log_lengths = Eigen::VectorXd::Zero(support_points);
  process.kernel = MakeSquaredExponential(2, 5.0, 1.0);
  auto base = MakeMatern3(2, 1.0, 1.0);
  return std::move(*NonStationaryKernel::Create(static_cast<const StationaryKernel&>(*base),
                                                std::move(process)));
}

void BM_FitStationaryMatern3(benchmark::State& state) {
  const Observations points = RandomPoints(static_cast<int>(state.range(0)), 11);
  for (auto _ : state) {
    GaussianProcess gp(MakeMatern3(2, 1.0, 1.0));
    if (!gp.Fit(points).ok()) state.SkipWithError("fit failed");
  }
}
BENCHMARK(BM_FitStationaryMatern3)->Arg(500)->Arg(1000)->Unit(benchmark::kMillisecond);

void BM_FitNonStationaryMatern3(benchmark::State& state) {
  const Observations points = RandomPoints(static_cast<int>(state.range(0)), 11);
  for (auto _ : state) {
    GaussianProcess gp(MakeNonStationary(static_cast<int>(state.range(1))));
    if (!gp.Fit(points).ok()) state.SkipWithError("fit failed");
  }
}
BENCHMARK(BM_FitNonStationaryMatern3)
    ->Args({500, 25})
    ->Args({1000, 25})
    ->Unit(benchmark::kMillisecond);

void BM_GradientStationaryMatern3(benchmark::State& state) {
  GaussianProcess gp(MakeMatern3(2, 1.0, 1.0));
  if (!gp.Fit(RandomPoints(static_cast<int>(state.range(0)), 11)).ok())
    state.SkipWithError("fit failed");
  Eigen::VectorXd gradient;
  for (auto _ : state) benchmark::DoNotOptimize(gp.LogMarginalLikelihood(&gradient));
}
BENCHMARK(BM_GradientStationaryMatern3)->Arg(500)->Arg(1000)->Unit(benchmark::kMillisecond);

void BM_GradientNonStationaryMatern3(benchmark::State& state) {
  GaussianProcess gp(MakeNonStationary(static_cast<int>(state.range(1))));
  if (!gp.Fit(RandomPoints(static_cast<int>(state.range(0)), 11)).ok())
    state.SkipWithError("fit failed");
  Eigen::VectorXd gradient;
  for (auto _ : state) benchmark::DoNotOptimize(gp.LogMarginalLikelihood(&gradient));
}
BENCHMARK(BM_GradientNonStationaryMatern3)
    ->Args({500, 25})
    ->Args({1000, 25})
    ->Unit(benchmark::kMillisecond);

// Three classes at n points against the binary GP at the same n.
void ThreeClassPoints(int n, Eigen::MatrixXd* inputs, std::vector<int>* labels) {
  const Observations points = RandomPoints(n, 12);
  inputs->resize(2, n);
  labels->resize(n);
  for (int i = 0; i < n; ++i) {
    inputs->col(i) << points.start(i)[0], points.start(i)[1];
    (*labels)[i] = i % 3;
  }
}

void BM_FitMulticlass3(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  Eigen::MatrixXd inputs;
  std::vector<int> labels;
  ThreeClassPoints(n, &inputs, &labels);
  for (auto _ : state) {
    auto gp = MulticlassGaussianProcess::Create(*MakeMatern3(2, 1.0, 1.0), 3);
    if (!gp->Fit(inputs, labels).ok()) state.SkipWithError("fit failed");
  }
}
BENCHMARK(BM_FitMulticlass3)->Arg(500)->Arg(1000)->Unit(benchmark::kMillisecond);

void BM_GradientMulticlass3(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  Eigen::MatrixXd inputs;
  std::vector<int> labels;
  ThreeClassPoints(n, &inputs, &labels);
  auto gp = MulticlassGaussianProcess::Create(*MakeMatern3(2, 1.0, 1.0), 3);
  if (!gp->Fit(inputs, labels).ok()) state.SkipWithError("fit failed");
  Eigen::VectorXd gradient;
  for (auto _ : state) benchmark::DoNotOptimize(gp->LogMarginalLikelihood(&gradient));
}
BENCHMARK(BM_GradientMulticlass3)->Arg(500)->Arg(1000)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace gpmap

BENCHMARK_MAIN();
