// gpmap-replay: runs the mapping engine in-process over a CARMEN log, exactly as gpmapd will
// (one OccupancyMap, scans inserted in log order), optionally trains the hyperparameters, answers
// point queries and writes grid pictures. Prints a JSON summary on stdout; a progress bar on
// stderr when stderr is a terminal.
//
// Exit codes: 0 success, 1 runtime failure (unreadable log, failed insert), 2 bad usage.
#include <sys/resource.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "gpmap/io/carmen_log.h"
#include "gpmap/io/grid_files.h"
#include "gpmap/map/map_config.h"
#include "gpmap/map/occupancy_map.h"
#include "gpmap/map/self_training.h"
#include "hyperparameter_names.h"
#include "points_file.h"
#include "progress_bar.h"
#include "tools/allocator.h"

namespace {

double Now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

double PeakRssMegabytes() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0;  // Linux reports KiB
}

int Fail(const std::string& message) {
  std::cerr << "gpmap-replay: " << message << "\n";
  return 1;
}

struct Settings {
  std::string log_path, config_path, query_path, out_path, grid_png, variance_png, grid_pgm,
      snapshot_path;
  double resolution = 0.1;
  bool train = false;
  bool no_train = false;
  int train_after = 0, max_scans = 0, train_sample = gpmap::TrainingOptions{}.sample_size;
};

// The exit code if the program stops here (--help, a bad command line).
std::optional<int> ParseSettings(int argc, char** argv, Settings* s) {
  CLI::App app{"gpmap-replay: build a gpmap occupancy map from a CARMEN log, in-process"};
  app.add_option("--log", s->log_path, "CARMEN log (FLASER/ROBOTLASER1, plain or .gz)")->required();
  app.add_option("--config", s->config_path, "YAML config with a map: section (see map_config.h)");
  app.add_option("--query-points", s->query_path, "lines 'x y [label]' to query after the replay");
  app.add_option("--out", s->out_path, "where query results go: lines 'p mean var', same order");
  app.add_option("--grid-png", s->grid_png,
                 "classified map picture (occupied red, free blue, unknown green)");
  app.add_option("--variance-png", s->variance_png, "latent variance picture");
  app.add_option("--grid-pgm", s->grid_pgm, "map_server PGM (+ YAML beside it)");
  app.add_option("--resolution", s->resolution, "grid resolution in metres")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_flag("--no-train", s->no_train,
               "keep the configured hyperparameters (by default the map learns its own: once "
               "the data allow, then each time the scans grow fourfold)");
  app.add_flag("--train", s->train, "also learn hyperparameters after the replay");
  app.add_option("--train-after", s->train_after,
                 "learn hyperparameters once, after this many scans (instead of by default)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--train-sample", s->train_sample, "observations sampled for training")
      ->capture_default_str()
      ->check(CLI::Range(2, 1000000));
  app.add_option("--max-scans", s->max_scans, "replay only the first N scans (0: all)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--save-snapshot", s->snapshot_path, "write the map snapshot here at the end");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    const int code = app.exit(error);
    return code == 0 ? 0 : 2;
  }
  if (!s->query_path.empty() && s->out_path.empty()) {
    std::cerr << "gpmap-replay: --query-points needs --out\n";
    return 2;
  }
  return std::nullopt;
}

// What the JSON summary reports besides the map's own statistics.
struct Timings {
  long scans = 0, beams = 0, queried = 0, grid_cells = 0, trainings = 0;
  double ingest_seconds = 0.0, train_seconds = 0.0, query_seconds = 0.0, grid_seconds = 0.0;
  // Inserting plus the trainings between scans: the wall time a robot streaming the log waits
  // for, which the headline beams/s is measured over (the insertions alone are ingest_seconds).
  double replay_seconds = 0.0;
  std::vector<double> tenth_rates;  // beams/s of the insertions over each tenth of the replay
};

absl::Status Train(const Settings& settings, gpmap::OccupancyMap& map, Timings* timings) {
  gpmap::TrainingOptions training;
  training.sample_size = settings.train_sample;
  const double start = Now();
  absl::StatusOr<gpmap::TrainingSummary> summary = map.Train(training);
  timings->train_seconds += Now() - start;
  ++timings->trainings;
  if (!summary.ok())
    return absl::InternalError("training: " + std::string(summary.status().message()));
  return absl::OkStatus();
}

// Inserts the log's first timings->scans scans as `reader` reads them, one at a time (memory
// does not grow with the log), training as the self-training schedule says (or once after
// train_after of them).
absl::Status Replay(const Settings& settings, gpmap::CarmenLogReader& reader,
                    gpmap::OccupancyMap& map, Timings* timings) {
  const long total = timings->scans;
  gpmap::SelfTrainingOptions self_training;
  self_training.enabled = !settings.no_train && settings.train_after == 0;
  gpmap::SelfTrainingSchedule schedule(self_training);
  gpmap::TrainingOptions training;
  training.sample_size = settings.train_sample;
  gpmap::tools::ProgressBar bar("replay", total);
  const long tenth = std::max<long>(1, total / 10);
  long window_beams = 0;
  double window_seconds = 0.0;
  gpmap::LaserScan scan;
  for (long s = 0; s < total; ++s) {
    absl::StatusOr<bool> read = reader.Next(&scan);
    if (!read.ok()) return read.status();
    if (!*read)
      return absl::DataLossError(settings.log_path + ": ended after " + std::to_string(s) +
                                 " scans (it had " + std::to_string(total) + " when counted)");
    // Angles, range limits and readings as a laser driver, ROS and gpmapd's wire carry them:
    // 32-bit floats. The map then equals gpmapd's after `gpmapctl push` of the same log.
    gpmap::RoundToWirePrecision(&scan);
    const double start = Now();
    absl::StatusOr<gpmap::InsertSummary> inserted = map.Insert(scan);
    const double elapsed = Now() - start;
    if (!inserted.ok()) {
      return absl::InternalError("scan " + std::to_string(s) + ": " +
                                 std::string(inserted.status().message()));
    }
    timings->ingest_seconds += elapsed;
    timings->beams += inserted->beams_used;
    window_beams += inserted->beams_used;
    window_seconds += elapsed;
    if ((s + 1) % tenth == 0 && timings->tenth_rates.size() < 10) {
      timings->tenth_rates.push_back(window_seconds > 0 ? window_beams / window_seconds : 0.0);
      window_beams = 0;
      window_seconds = 0.0;
    }
    if ((settings.train_after > 0 && s + 1 == settings.train_after) ||
        schedule.Due(map, training, s + 1)) {
      schedule.Started(s + 1);
      const double train_start = Now();
      if (absl::Status status = Train(settings, map, timings); !status.ok()) return status;
      timings->replay_seconds += Now() - train_start;
    }
    timings->replay_seconds += elapsed;
    std::ostringstream detail;
    detail << timings->beams / std::max(timings->replay_seconds, 1e-9) << " beams/s";
    bar.Update(s + 1, detail.str());
  }
  if (settings.train) return Train(settings, map, timings);
  return absl::OkStatus();
}

absl::Status AnswerQueries(const Settings& settings, const gpmap::OccupancyMap& map,
                           Timings* timings) {
  absl::StatusOr<std::vector<double>> read = gpmap::tools::ReadPointsFile(settings.query_path);
  if (!read.ok()) return read.status();
  const std::vector<double>& xy = *read;
  const Eigen::Map<const Eigen::Matrix2Xd> points(xy.data(), 2, xy.size() / 2);
  const double start = Now();
  auto result = map.Query(points);
  timings->query_seconds = Now() - start;
  if (!result.ok()) return result.status();
  timings->queried = points.cols();
  std::ofstream out(settings.out_path);
  if (!out) return absl::InternalError("cannot write " + settings.out_path);
  char buffer[96];
  for (long q = 0; q < timings->queried; ++q) {
    std::snprintf(buffer, sizeof(buffer), "%.9g %.9g %.9g\n", result->probability[q],
                  result->mean[q], result->variance[q]);
    out << buffer;
  }
  if (!out) return absl::InternalError("cannot write " + settings.out_path);
  return absl::OkStatus();
}

// The map over its bounds at settings.resolution, to every grid file asked for.
absl::Status WriteGrids(const Settings& settings, const gpmap::OccupancyMap& map,
                        Timings* timings) {
  const gpmap::MapBounds bounds = map.Bounds();
  if (bounds.empty) return absl::FailedPreconditionError("the map is empty: no grid to write");
  const gpmap::GridSpec grid = gpmap::GridSpec::Covering(bounds.min_x, bounds.min_y, bounds.max_x,
                                                         bounds.max_y, settings.resolution);
  const double start = Now();
  auto result = map.QueryGrid(grid);
  timings->grid_seconds = Now() - start;
  if (!result.ok()) return result.status();
  timings->grid_cells = grid.cells();
  gpmap::GridValues values = grid.Values();
  values.probability = std::move(result->probability);
  values.variance = std::move(result->variance);
  values.occupied_threshold = map.options().occupied_threshold;
  values.free_threshold = map.options().free_threshold;
  for (const std::string& path : {settings.grid_png, settings.grid_pgm}) {
    if (path.empty()) continue;
    if (absl::Status status = gpmap::WriteGridFile(path, values); !status.ok()) return status;
  }
  if (settings.variance_png.empty()) return absl::OkStatus();
  return gpmap::WriteVariancePng(settings.variance_png, values);
}

void PrintSummary(const gpmap::OccupancyMap& map, const Timings& t) {
  const gpmap::MapStatistics stats = map.Statistics();
  const gpmap::MapHyperparameters h = map.hyperparameters();
  const std::vector<std::string> names = map.HyperparameterNames();
  std::ostringstream json;
  json.precision(10);
  json << "{\"scans\":" << t.scans << ",\"beams_used\":" << t.beams
       << ",\"candidates\":" << stats.candidates << ",\"observations_kept\":" << stats.observations
       << ",\"refused_full\":" << stats.refused_full << ",\"submaps\":" << stats.submaps
       << ",\"invalid_readings\":" << stats.invalid_readings
       << ",\"no_return_readings\":" << stats.no_return_readings
       << ",\"held_out_records\":" << stats.held_out_records
       << ",\"held_out_log_loss\":" << stats.held_out_log_loss
       << ",\"resident_factors\":" << stats.resident_factors
       << ",\"resident_factor_bytes\":" << stats.resident_factor_bytes
       << ",\"factor_evictions\":" << stats.factor_evictions
       << ",\"factor_rebuilds\":" << stats.factor_rebuilds
       << ",\"evidence_bytes\":" << stats.evidence_bytes
       << ",\"evidence_refused_points\":" << stats.evidence_refused_points
       << ",\"ingest_seconds\":" << t.ingest_seconds << ",\"replay_seconds\":" << t.replay_seconds
       << ",\"beams_per_second\":" << t.beams / std::max(t.replay_seconds, 1e-9)
       << ",\"insert_beams_per_second\":" << t.beams / std::max(t.ingest_seconds, 1e-9)
       << ",\"first_tenth_beams_per_second\":"
       << (t.tenth_rates.empty() ? 0.0 : t.tenth_rates.front())
       << ",\"last_tenth_beams_per_second\":"
       << (t.tenth_rates.empty() ? 0.0 : t.tenth_rates.back()) << ",\"trainings\":" << t.trainings
       << ",\"train_seconds\":" << t.train_seconds << ",\"query_points\":" << t.queried
       << ",\"query_seconds\":" << t.query_seconds << ",\"grid_cells\":" << t.grid_cells
       << ",\"grid_seconds\":" << t.grid_seconds << ",\"peak_rss_mb\":" << PeakRssMegabytes()
       << ",\"allocator\":\"" << gpmap::tools::AllocatorDescription() << "\""
       << ",\"hyperparameters\":{";
  // As a person reads them: the lengths and variances, not the logs the optimiser works in.
  for (size_t i = 0; i < names.size(); ++i) {
    json << "\"" << gpmap::tools::ReadableHyperparameterName(names[i]) << "\":" << std::exp(h.gp[i])
         << ",";
  }
  json << "\"alpha\":" << h.calibration.alpha << ",\"beta\":" << h.calibration.beta;
  if (h.evidence_weight.has_value()) json << ",\"evidence_weight\":" << *h.evidence_weight;
  json << "}}";
  std::cout << json.str() << std::endl;
}

}  // namespace

int main(int argc, char** argv) {
  Settings settings;
  if (std::optional<int> exit_code = ParseSettings(argc, argv, &settings)) return *exit_code;
  gpmap::OccupancyMapOptions options;
  if (!settings.config_path.empty()) {
    auto loaded = gpmap::LoadMapConfig(settings.config_path);
    if (!loaded.ok()) {
      std::cerr << "gpmap-replay: " << loaded.status().message() << "\n";
      return 2;
    }
    options = *loaded;
  }
  auto created = gpmap::OccupancyMap::Create(options);
  if (!created.ok()) {
    std::cerr << "gpmap-replay: " << created.status().message() << "\n";
    return 2;
  }
  gpmap::OccupancyMap& map = **created;
  absl::StatusOr<std::int64_t> count = gpmap::CountCarmenScans(settings.log_path);
  if (!count.ok()) return Fail(std::string(count.status().message()));
  absl::StatusOr<gpmap::CarmenLogReader> reader = gpmap::CarmenLogReader::Open(settings.log_path);
  if (!reader.ok()) return Fail(std::string(reader.status().message()));
  Timings timings;
  timings.scans = settings.max_scans > 0 ? std::min<long>(settings.max_scans, *count)
                                         : static_cast<long>(*count);
  if (settings.train_after > timings.scans) {
    std::cerr << "gpmap-replay: --train-after " << settings.train_after << " is beyond the "
              << timings.scans << " scans replayed; not training\n";
  }
  if (absl::Status status = Replay(settings, *reader, map, &timings); !status.ok())
    return Fail(std::string(status.message()));
  if (!settings.query_path.empty()) {
    if (absl::Status status = AnswerQueries(settings, map, &timings); !status.ok())
      return Fail(std::string(status.message()));
  }
  if (!settings.grid_png.empty() || !settings.variance_png.empty() || !settings.grid_pgm.empty()) {
    if (absl::Status status = WriteGrids(settings, map, &timings); !status.ok())
      return Fail(std::string(status.message()));
  }
  if (!settings.snapshot_path.empty()) {
    if (absl::Status status = map.SaveSnapshot(settings.snapshot_path); !status.ok())
      return Fail(std::string(status.message()));
  }
  PrintSummary(map, timings);
  return 0;
}
