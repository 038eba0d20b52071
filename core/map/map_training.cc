// OccupancyMap::Train(): hyperparameters learned from a sample of the map's data, in stages —
//   sample      local GPs, one per level-0 tile of the training reservoir (whole tiles at
//               random, at most max_per_submap observations each)
//   kernel      the summed marginal likelihood of those GPs (kernel and noise)
//   fields      non-stationary maps: each tile's length-scale field by eq 2.67
//   calibration alpha, beta fitted to the held-out records (held_out_calibration.h), or by
//               LOO-CV (eq 2.39) over the same GPs while there are too few
//   classes     the class layer's kernels by eq 2.80
// then one publication of the new model (the map refactorises every submap). Inserts and
// queries continue meanwhile; only the publication takes the writer lock.
#include <tbb/parallel_for.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>
#include <optional>
#include <random>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "candidates.h"
#include "gpmap/gp/learning.h"
#include "gpmap/map/occupancy_map.h"
#include "occupancy_map_internal.h"

namespace gpmap {
namespace {

using map_internal::LengthScaleOffsets;
using map_internal::MapState;
using map_internal::TileKey;

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

// Both labels, the rarer at least 5 %: where the occupancy does not change, a constant explains
// the data and the marginal likelihood has nothing to learn from.
bool HoldsBothLabels(int size, int positives) {
  return std::min(positives, size - positives) >= 0.05 * size;
}

bool HoldsBothLabels(const Observations& observations) {
  int positives = 0;
  for (int i = 0; i < observations.size(); ++i) positives += observations.target(i) > 0.0 ? 1 : 0;
  return HoldsBothLabels(observations.size(), positives);
}

// `count` of the observations drawn without replacement, kept in their order.
Observations RandomSubset(const Observations& observations, int count, std::mt19937_64& random) {
  std::vector<int> indices(observations.size());
  std::iota(indices.begin(), indices.end(), 0);
  std::shuffle(indices.begin(), indices.end(), random);
  indices.resize(std::min(count, observations.size()));
  std::sort(indices.begin(), indices.end());
  return observations.Subset(indices);
}

absl::Status Cancelled() { return absl::CancelledError("training was cancelled"); }

bool IsCancelled(const TrainingOptions& options) {
  return options.cancelled && options.cancelled();
}

void Report(const TrainingOptions& options, std::string_view stage, double fraction) {
  if (options.progress) options.progress(stage, fraction);
}

// Wraps an objective for Train(): reports progress per evaluation and, once cancelled, answers
// a flat cost so that any optimiser stops at its next convergence test.
class TrainingObjective : public Objective {
 public:
  TrainingObjective(Objective* inner, const TrainingOptions* options, std::string_view stage)
      : inner_(inner), options_(options), stage_(stage) {}
  int dimension() const override { return inner_->dimension(); }
  double Evaluate(const Eigen::VectorXd& x, Eigen::VectorXd* gradient) override {
    if (cancelled_ || IsCancelled(*options_)) {
      cancelled_ = true;
      if (gradient) gradient->setZero(dimension());
      return 0.0;
    }
    const double cost = inner_->Evaluate(x, gradient);
    ++evaluations_;
    Report(*options_, stage_,
           std::min(1.0, static_cast<double>(evaluations_) / options_->optimizer.max_evaluations));
    return cost;
  }
  bool cancelled() const { return cancelled_; }

 private:
  Objective* inner_;
  const TrainingOptions* options_;
  std::string_view stage_;
  int evaluations_ = 0;
  bool cancelled_ = false;
};

// Sum of the negative log marginal likelihoods of several GPs sharing hyperparameters.
class SummedMarginalLikelihood : public Objective {
 public:
  explicit SummedMarginalLikelihood(std::vector<GaussianProcess>* gps) : gps_(gps) {}
  int dimension() const override { return gps_->front().num_hyperparameters(); }
  double Evaluate(const Eigen::VectorXd& x, Eigen::VectorXd* gradient) override {
    std::vector<double> costs(gps_->size());
    std::vector<Eigen::VectorXd> gradients(gps_->size());
    tbb::parallel_for(0, static_cast<int>(gps_->size()), [&](int g) {
      MarginalLikelihoodObjective objective(&(*gps_)[g]);
      costs[g] = objective.Evaluate(x, gradient ? &gradients[g] : nullptr);
    });
    double cost = 0.0;
    if (gradient) gradient->setZero(dimension());
    for (size_t g = 0; g < costs.size(); ++g) {
      cost += costs[g];
      if (gradient) *gradient += gradients[g];
    }
    return cost;
  }

 private:
  std::vector<GaussianProcess>* gps_;
};

// The local GPs of the summed objectives, each with the level-0 tile its data came from.
struct LocalSample {
  std::vector<GaussianProcess> gps;
  std::vector<TileKey> tiles;
};

// Without a reservoir: the kept observations of each leaf (with its level-0 tile).
std::vector<std::pair<TileKey, Observations>> LeafGroups(const MapState& state) {
  std::vector<std::pair<TileKey, Observations>> groups;
  for (const std::shared_ptr<map_internal::Tile>& tile : state.index.Leaves()) {
    absl::ReaderMutexLock lock(&tile->mutex);
    groups.emplace_back(tile->key.LevelZero(), tile->submap.gp().observations());
  }
  return groups;
}

// The training groups' sizes and occupied counts: the reservoir's tiles (counted, not built)
// or, without a reservoir, the leaves of `*leaves` (filled then).
std::vector<std::pair<TileKey, MapState::TileCount>> GroupCounts(
    const MapState& state, std::vector<std::pair<TileKey, Observations>>* leaves) {
  std::vector<std::pair<TileKey, MapState::TileCount>> counts;
  for (const auto& [key, count] : state.ReservoirTileCounts()) counts.emplace_back(key, count);
  if (!counts.empty()) return counts;
  *leaves = LeafGroups(state);
  for (const auto& [key, group] : *leaves) {
    int positives = 0;
    for (int i = 0; i < group.size(); ++i) positives += group.target(i) > 0.0 ? 1 : 0;
    counts.push_back({key, {group.size(), positives}});
  }
  return counts;
}

// The local groups of the sample: the reservoir's candidates by level-0 tile (or, without a
// reservoir, each leaf's observations), in a random order, those with both labels, each cut to
// max_per_submap, until sample_size. The reservoir's groups are counted first and only the
// chosen ones built (their candidates are most of a training's memory otherwise); the draws
// are the same as if all had been built.
absl::StatusOr<LocalSample> SampleLocalGps(const MapState& state, const TrainingOptions& options,
                                           TrainingSummary* summary) {
  std::mt19937_64 random(options.seed);
  std::vector<std::pair<TileKey, Observations>> leaves;
  const std::vector<std::pair<TileKey, MapState::TileCount>> counts = GroupCounts(state, &leaves);
  // One permutation of the groups (as shuffling the groups themselves would draw it).
  std::vector<int> order(counts.size());
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end(), random);
  std::vector<std::pair<int, int>> chosen;  // group, observations taken
  int sampled = 0;
  for (int g : order) {
    if (sampled >= options.sample_size) break;
    const MapState::TileCount& count = counts[g].second;
    if (count.size < 2 || !HoldsBothLabels(count.size, count.positives)) continue;
    const int take = std::min({count.size, options.max_per_submap, options.sample_size - sampled});
    if (take < 2) break;
    chosen.push_back({g, take});
    sampled += take;
  }
  std::map<TileKey, Observations> built;
  if (leaves.empty()) {
    std::set<TileKey> wanted;
    for (const auto& [g, take] : chosen) wanted.insert(counts[g].first);
    built = state.ReservoirByTile(&wanted);
  }
  const std::shared_ptr<const map_internal::MapModel> model = state.index.model();
  LocalSample sample;
  for (const auto& [g, take] : chosen) {
    const Observations& all = leaves.empty() ? built.at(counts[g].first) : leaves[g].second;
    const Observations observations = RandomSubset(all, take, random);
    sample.gps.emplace_back(*model->prototype);
    sample.tiles.push_back(counts[g].first);
    summary->sampled_observations += take;
    ++summary->sampled_submaps;
    if (absl::Status status = sample.gps.back().Fit(observations); !status.ok()) return status;
  }
  if (sample.gps.empty()) {
    return absl::FailedPreconditionError(
        "nothing to train on: no tile of the training sample holds both free and occupied "
        "observations (insert scans first)");
  }
  return sample;
}

// The kernel and noise by the summed marginal likelihood; the sample's GPs take the result.
absl::Status LearnKernel(const TrainingOptions& options, LocalSample* sample,
                         MapHyperparameters* learned, TrainingSummary* summary) {
  SummedMarginalLikelihood likelihood(&sample->gps);
  TrainingObjective objective(&likelihood, &options, "kernel");
  OptimizerOptions optimizer = options.optimizer;
  const Eigen::VectorXd start = learned->gp;
  optimizer.lower_bounds = start.array() - options.log_range;
  optimizer.upper_bounds = start.array() + options.log_range;
  const int noise = static_cast<int>(start.size()) - 1;
  optimizer.lower_bounds[noise] =
      options.learn_noise ? std::log(options.min_noise_variance) : start[noise];
  optimizer.upper_bounds[noise] = options.learn_noise ? std::log(1.0) : start[noise];
  const Eigen::VectorXd clamped =
      start.cwiseMax(optimizer.lower_bounds).cwiseMin(optimizer.upper_bounds);
  summary->kernel = Minimize(objective, clamped, optimizer);
  if (objective.cancelled()) return Cancelled();
  if (!summary->kernel.IsSolutionUsable()) {
    return absl::InternalError("kernel learning failed: " + summary->kernel.termination);
  }
  learned->gp = summary->kernel.x;
  for (GaussianProcess& gp : sample->gps) {
    if (absl::Status status = gp.SetHyperparameters(learned->gp); !status.ok()) return status;
  }
  Report(options, "kernel", 1.0);
  return absl::OkStatus();
}

// Per level-0 tile, the candidates of the training reservoir (a uniform sample of scans,
// before active sampling) or, without a reservoir, the kept observations of its leaves. The
// kept ones are what active sampling found informative, concentrated where occupancy changes:
// fields learned from them were worse on held-out beams (tests/bench/README.md).
std::map<TileKey, Observations> FieldData(const MapState& state) {
  std::map<TileKey, Observations> by_tile = state.ReservoirByTile();
  if (by_tile.empty()) {
    for (const std::shared_ptr<map_internal::Tile>& tile : state.index.Leaves()) {
      absl::ReaderMutexLock lock(&tile->mutex);
      by_tile.try_emplace(tile->key.LevelZero(), 2)
          .first->second.Append(tile->submap.gp().observations());
    }
  }
  return by_tile;
}

// One tile's eq 2.67 problem.
struct FieldJob {
  std::pair<int, int> tile;
  Observations sample{2};
  Eigen::VectorXd start;
  OptimizerSummary result;
};

std::vector<FieldJob> FieldJobs(const MapState& state, const TrainingOptions& options,
                                const LengthScaleOffsets& fields) {
  const NonStationaryMapOptions& field_options = state.options.non_stationary;
  const int m = field_options.support_per_side * field_options.support_per_side;
  std::vector<FieldJob> jobs;
  std::mt19937_64 random(options.seed + 17);
  for (auto& [tile, all] : FieldData(state)) {
    const std::pair<int, int> key{tile.x, tile.y};
    if (all.size() < field_options.min_observations || !HoldsBothLabels(all)) continue;
    FieldJob job;
    job.tile = key;
    job.sample = RandomSubset(all, field_options.max_observations, random);
    auto previous = fields.find(key);
    job.start = previous != fields.end() && previous->second.size() == m ? previous->second
                                                                         : Eigen::VectorXd::Zero(m);
    jobs.push_back(std::move(job));
  }
  return jobs;
}

// Eq 2.67 per level-0 tile (TrainingOptions::learn_length_scales), from each tile's current
// field, with the base kernel as just learned.
absl::StatusOr<LengthScaleOffsets> LearnLengthScales(const MapState& state,
                                                     const MapHyperparameters& learned,
                                                     const TrainingOptions& options,
                                                     TrainingSummary* summary) {
  const NonStationaryMapOptions& field_options = state.options.non_stationary;
  const std::shared_ptr<const map_internal::MapModel> model = state.index.model();
  GaussianProcess base_gp(*model->prototype);
  if (absl::Status status = base_gp.SetHyperparameters(learned.gp); !status.ok()) return status;
  const auto& base = static_cast<const StationaryKernel&>(base_gp.kernel());
  const double base_log_length = std::log(base.length_scale().ShortestLength());
  LengthScaleOffsets fields = map_internal::FieldOffsets(*model);
  std::vector<FieldJob> jobs = FieldJobs(state, options, fields);
  const int m = field_options.support_per_side * field_options.support_per_side;
  OptimizerOptions optimizer = options.optimizer;
  optimizer.max_evaluations = field_options.max_evaluations;
  optimizer.restarts = 0;
  optimizer.lower_bounds = Eigen::VectorXd::Constant(m, -field_options.max_log_offset);
  optimizer.upper_bounds = Eigen::VectorXd::Constant(m, field_options.max_log_offset);
  const double side = state.options.tile_size;
  // Tiles in parallel, in rounds so that progress and cancellation come from this thread.
  constexpr int kRound = 32;
  for (size_t begin = 0; begin < jobs.size(); begin += kRound) {
    if (IsCancelled(options)) return Cancelled();
    const int end = static_cast<int>(std::min(jobs.size(), begin + kRound));
    tbb::parallel_for(static_cast<int>(begin), end, [&](int j) {
      FieldJob& job = jobs[j];
      TileLengthScaleObjective objective(
          base,
          TileLengthScaleProcess(field_options, job.tile.first * side, job.tile.second * side, side,
                                 base_log_length, {}),
          job.sample, base_gp.noise_variance());
      job.result = Minimize(objective, job.start, optimizer);
    });
    Report(options, "length_scales", static_cast<double>(end) / jobs.size());
  }
  for (const FieldJob& job : jobs) {
    // A tile whose optimisation failed keeps its previous field (or none).
    if (!job.result.IsSolutionUsable() || !job.result.x.allFinite() ||
        !(job.result.final_cost <= job.result.initial_cost)) {
      continue;
    }
    fields[job.tile] = job.result.x;
    ++summary->length_scale_tiles;
    summary->length_scale_improvement += job.result.initial_cost - job.result.final_cost;
  }
  return fields;
}

// The calibration is learned for the kernels the submaps will use: each sampled local GP takes
// its tile's field.
absl::Status ApplyFieldsToSample(const MapState& state, const LengthScaleOffsets& fields,
                                 LocalSample* sample) {
  const double side = state.options.tile_size;
  for (size_t g = 0; g < sample->gps.size(); ++g) {
    const TileKey& tile = sample->tiles[g];
    auto field = fields.find({tile.x, tile.y});
    if (field == fields.end()) continue;
    GaussianProcess& gp = sample->gps[g];
    absl::StatusOr<std::unique_ptr<NonStationaryKernel>> kernel = MakeTileKernel(
        static_cast<const StationaryKernel&>(gp.kernel()), state.options.non_stationary,
        tile.x * side, tile.y * side, side, field->second);
    if (!kernel.ok()) return kernel.status();
    GaussianProcess local(std::move(*kernel), gp.options());
    if (absl::Status status = local.Fit(gp.observations()); !status.ok()) return status;
    gp = std::move(local);
  }
  return absl::OkStatus();
}

// Fitted to the map's held-out records when it keeps them and has enough (predictions made
// with the kernel before this training: held_out_calibration.h), else LOO-CV (eq 2.39) summed
// over the sampled local GPs with the learned kernel.
absl::Status LearnCalibration(const MapState& state, const TrainingOptions& options,
                              const LocalSample& sample, MapHyperparameters* learned,
                              TrainingSummary* summary) {
  if (state.options.held_out_calibration.enabled) {
    const double start_weight =
        learned->evidence_weight.value_or(state.index.model()->evidence_weight);
    std::optional<OptimizerSummary> fitted = state.held_out.Fit(learned->calibration, start_weight);
    if (fitted.has_value()) {
      summary->calibration = *std::move(fitted);
      summary->calibration_source = "held_out";
      if (summary->calibration.IsSolutionUsable()) {
        learned->calibration = {summary->calibration.x[0], summary->calibration.x[1]};
        if (std::optional<double> weight = map_internal::FittedEvidenceWeight(summary->calibration))
          learned->evidence_weight = weight;
      }
      Report(options, "calibration", 1.0);
      return absl::OkStatus();
    }
  }
  summary->calibration_source = "leave_one_out";
  FunctionObjective leave_one_out(2, [&](const Eigen::VectorXd& x, Eigen::VectorXd* gradient) {
    const ProbitCalibration calibration{x[0], x[1]};
    double total = 0.0;
    if (gradient) gradient->setZero(2);
    for (const GaussianProcess& gp : sample.gps) {
      Eigen::VectorXd g;
      total += LeaveOneOutLogProbability(gp, calibration, gradient ? &g : nullptr, true);
      if (gradient) *gradient += g;
    }
    if (gradient) *gradient = -*gradient;
    return -total;
  });
  OptimizerOptions optimizer = options.optimizer;
  optimizer.lower_bounds = Eigen::Vector2d(1e-3, -1e4);
  optimizer.upper_bounds = Eigen::Vector2d(options.max_alpha, 1e4);
  // From the neutral alpha = 1, beta = 0 (not from the current values) and alpha at most
  // max_alpha: the LOO objective has a basin at very large alpha (the thesis's 566.6 lies in
  // it) that scores alike on the training data but not on new scans (tests/bench/README.md).
  TrainingObjective objective(&leave_one_out, &options, "calibration");
  summary->calibration = Minimize(objective, Eigen::Vector2d(1.0, 0.0), optimizer);
  if (objective.cancelled()) return Cancelled();
  if (summary->calibration.IsSolutionUsable()) {
    learned->calibration = {summary->calibration.x[0], summary->calibration.x[1]};
  }
  Report(options, "calibration", 1.0);
  return absl::OkStatus();
}

// Eq 2.80 on a sample of the labelled hits; the layer's cached GPs are refitted lazily.
absl::Status LearnClasses(ClassLayer& layer, const TrainingOptions& options,
                          TrainingSummary* summary) {
  absl::StatusOr<MulticlassGaussianProcess> sample =
      layer.SampleForLearning(options.class_sample, options.seed);
  if (!sample.ok()) {
    // Too few labelled hits to learn from is not an error of the training run.
    return sample.status().code() == absl::StatusCode::kFailedPrecondition ? absl::OkStatus()
                                                                           : sample.status();
  }
  summary->sampled_labelled_hits = sample->num_observations();
  MulticlassLikelihoodObjective likelihood(&*sample);
  TrainingObjective objective(&likelihood, &options, "classes");
  OptimizerOptions optimizer = options.optimizer;
  const Eigen::VectorXd start = sample->hyperparameters();
  optimizer.lower_bounds = start.array() - options.log_range;
  optimizer.upper_bounds = start.array() + options.log_range;
  absl::StatusOr<OptimizerSummary> learned = LearnHyperparameters(&*sample, optimizer, &objective);
  if (!learned.ok()) return learned.status();
  summary->classes = *std::move(learned);
  if (objective.cancelled()) return Cancelled();
  if (summary->classes.IsSolutionUsable()) {
    if (absl::Status status = layer.SetHyperparameters(summary->classes.x); !status.ok())
      return status;
  }
  Report(options, "classes", 1.0);
  return absl::OkStatus();
}

}  // namespace

int OccupancyMap::TrainableObservations(const TrainingOptions& options) const {
  std::vector<std::pair<TileKey, Observations>> leaves;
  int total = 0;
  for (const auto& [tile, count] : GroupCounts(*state_, &leaves)) {
    if (count.size < 2 || !HoldsBothLabels(count.size, count.positives)) continue;
    total += std::min(count.size, options.max_per_submap);
    if (total >= options.sample_size) return options.sample_size;
  }
  return total;
}

namespace map_internal {

namespace {

// visit(level-0 tile, candidates, i) for every candidate of the reservoir's scans, in order.
template <typename Visit>
void ForEachReservoirCandidate(const MapState& state, const Visit& visit) {
  for (const Observations& scan : state.reservoir.Scans()) {
    const Observations candidates = MakeCandidates(state.options, scan);
    for (int i = 0; i < candidates.size(); ++i) {
      const double x = 0.5 * (candidates.start(i)[0] + candidates.end(i)[0]);
      const double y = 0.5 * (candidates.start(i)[1] + candidates.end(i)[1]);
      visit(state.index.KeyAt(0, x, y), candidates, i);
    }
  }
}

}  // namespace

std::map<TileKey, Observations> MapState::ReservoirByTile(const std::set<TileKey>* only) const {
  std::map<TileKey, Observations> by_tile;
  ForEachReservoirCandidate(*this, [&](const TileKey& key, const Observations& candidates, int i) {
    if (only != nullptr && only->count(key) == 0) return;
    by_tile.try_emplace(key, 2).first->second.AddFrom(candidates, i);
  });
  return by_tile;
}

std::map<TileKey, MapState::TileCount> MapState::ReservoirTileCounts() const {
  std::map<TileKey, TileCount> counts;
  ForEachReservoirCandidate(*this, [&](const TileKey& key, const Observations& candidates, int i) {
    TileCount& count = counts[key];
    ++count.size;
    count.positives += candidates.target(i) > 0.0 ? 1 : 0;
  });
  return counts;
}

}  // namespace map_internal

absl::StatusOr<TrainingSummary> OccupancyMap::Train(const TrainingOptions& options) {
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  MapState& state = *state_;
  const auto started = std::chrono::steady_clock::now();
  TrainingSummary summary;
  summary.before = hyperparameters();
  summary.parameter_names = HyperparameterNames();
  absl::StatusOr<LocalSample> sample = SampleLocalGps(state, options, &summary);
  if (!sample.ok()) return sample.status();
  Report(options, "sampled", 1.0);
  if (IsCancelled(options)) return Cancelled();
  MapHyperparameters learned = summary.before;
  if (options.learn_kernel) {
    if (absl::Status status = LearnKernel(options, &*sample, &learned, &summary); !status.ok())
      return status;
  }
  std::optional<LengthScaleOffsets> fields;
  if (options.learn_length_scales && state.options.non_stationary.enabled) {
    absl::StatusOr<LengthScaleOffsets> learned_fields =
        LearnLengthScales(state, learned, options, &summary);
    if (!learned_fields.ok()) return learned_fields.status();
    fields = std::move(*learned_fields);
    Report(options, "length_scales", 1.0);
    if (IsCancelled(options)) return Cancelled();
    if (absl::Status status = ApplyFieldsToSample(state, *fields, &*sample); !status.ok())
      return status;
  }
  if (options.learn_calibration) {
    if (absl::Status status = LearnCalibration(state, options, *sample, &learned, &summary);
        !status.ok())
      return status;
  }
  if (options.learn_classes && state.class_layer != nullptr) {
    if (absl::Status status = LearnClasses(*state.class_layer, options, &summary); !status.ok())
      return status;
  }
  summary.learning_seconds = Seconds(started);
  if (IsCancelled(options)) return Cancelled();
  const auto refactor_started = std::chrono::steady_clock::now();
  {
    absl::MutexLock writer(&state.writer_mutex);
    if (absl::Status status = state.ApplyHyperparameters(learned, fields ? &*fields : nullptr);
        !status.ok()) {
      return status;
    }
  }
  summary.refactor_seconds = Seconds(refactor_started);
  summary.after = hyperparameters();
  Report(options, "refactor", 1.0);
  return summary;
}

}  // namespace gpmap
