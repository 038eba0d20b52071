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
#include <sstream>
#include <string>
#include <vector>

#include "gpmap/io/carmen_log.h"
#include "gpmap/io/grid_files.h"
#include "gpmap/map/map_config.h"
#include "gpmap/map/occupancy_map.h"
#include "hyperparameter_names.h"
#include "points_file.h"
#include "progress_bar.h"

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

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"gpmap-replay: build a gpmap occupancy map from a CARMEN log, in-process"};
  std::string log_path, config_path, query_path, out_path, grid_png, variance_png, grid_pgm,
      snapshot_path;
  double resolution = 0.1;
  bool train = false;
  int train_after = 0, max_scans = 0, train_sample = gpmap::TrainingOptions{}.sample_size;
  app.add_option("--log", log_path, "CARMEN log (FLASER/ROBOTLASER1, plain or .gz)")->required();
  app.add_option("--config", config_path, "YAML config with a map: section (see map_config.h)");
  app.add_option("--query-points", query_path, "lines 'x y [label]' to query after the replay");
  app.add_option("--out", out_path, "where query results go: lines 'p mean var', same order");
  app.add_option("--grid-png", grid_png,
                 "classified map picture (occupied red, free blue, unknown green)");
  app.add_option("--variance-png", variance_png, "latent variance picture");
  app.add_option("--grid-pgm", grid_pgm, "map_server PGM (+ YAML beside it)");
  app.add_option("--resolution", resolution, "grid resolution in metres")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_flag("--train", train, "learn hyperparameters after the replay (then refactorise)");
  app.add_option("--train-after", train_after,
                 "learn hyperparameters once this many scans are in, then continue")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--train-sample", train_sample, "observations sampled for training")
      ->capture_default_str()
      ->check(CLI::Range(2, 1000000));
  app.add_option("--max-scans", max_scans, "replay only the first N scans (0: all)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--save-snapshot", snapshot_path, "write the map snapshot here at the end");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    const int code = app.exit(error);
    return code == 0 ? 0 : 2;
  }
  if (!query_path.empty() && out_path.empty()) {
    std::cerr << "gpmap-replay: --query-points needs --out\n";
    return 2;
  }

  gpmap::OccupancyMapOptions options;
  if (!config_path.empty()) {
    auto loaded = gpmap::LoadMapConfig(config_path);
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

  auto scans = gpmap::ReadCarmenLog(log_path);
  if (!scans.ok()) return Fail(std::string(scans.status().message()));
  // Angles, range limits and readings as a laser driver, ROS and gpmapd's wire carry them:
  // 32-bit floats. The map then equals gpmapd's after `gpmapctl push` of the same log.
  for (gpmap::LaserScan& scan : *scans) gpmap::RoundToWirePrecision(&scan);
  const long total = max_scans > 0 ? std::min<long>(max_scans, scans->size()) : scans->size();

  auto train_map = [&](double* seconds) -> absl::StatusOr<gpmap::TrainingSummary> {
    gpmap::TrainingOptions training;
    training.sample_size = train_sample;
    const double start = Now();
    auto summary = map.Train(training);
    *seconds = Now() - start;
    return summary;
  };

  if (train_after > total) {
    std::cerr << "gpmap-replay: --train-after " << train_after << " is beyond the " << total
              << " scans replayed; not training\n";
  }
  gpmap::tools::ProgressBar bar("replay", total);
  double ingest_seconds = 0.0, train_seconds = 0.0;
  long beams = 0;
  std::vector<double> tenth_rates;
  std::string training_json;
  const long tenth = std::max<long>(1, total / 10);
  long window_beams = 0;
  double window_seconds = 0.0;
  for (long s = 0; s < total; ++s) {
    const double start = Now();
    auto inserted = map.Insert((*scans)[s]);
    const double elapsed = Now() - start;
    if (!inserted.ok())
      return Fail("scan " + std::to_string(s) + ": " + std::string(inserted.status().message()));
    ingest_seconds += elapsed;
    beams += inserted->beams_used;
    window_beams += inserted->beams_used;
    window_seconds += elapsed;
    if ((s + 1) % tenth == 0 && tenth_rates.size() < 10) {
      tenth_rates.push_back(window_seconds > 0 ? window_beams / window_seconds : 0.0);
      window_beams = 0;
      window_seconds = 0.0;
    }
    if (train_after > 0 && s + 1 == train_after) {
      auto summary = train_map(&train_seconds);
      if (!summary.ok()) return Fail("training: " + std::string(summary.status().message()));
    }
    std::ostringstream detail;
    detail << beams / std::max(ingest_seconds, 1e-9) << " beams/s";
    bar.Update(s + 1, detail.str());
  }
  if (train) {
    auto summary = train_map(&train_seconds);
    if (!summary.ok()) return Fail("training: " + std::string(summary.status().message()));
  }

  double query_seconds = 0.0;
  long queried = 0;
  if (!query_path.empty()) {
    absl::StatusOr<std::vector<double>> read = gpmap::tools::ReadPointsFile(query_path);
    if (!read.ok()) return Fail(std::string(read.status().message()));
    const std::vector<double>& xy = *read;
    const Eigen::Map<const Eigen::Matrix2Xd> points(xy.data(), 2, xy.size() / 2);
    const double start = Now();
    auto result = map.Query(points);
    query_seconds = Now() - start;
    if (!result.ok()) return Fail(std::string(result.status().message()));
    queried = points.cols();
    std::ofstream out(out_path);
    if (!out) return Fail("cannot write " + out_path);
    char buffer[96];
    for (long q = 0; q < queried; ++q) {
      std::snprintf(buffer, sizeof(buffer), "%.9g %.9g %.9g\n", result->probability[q],
                    result->mean[q], result->variance[q]);
      out << buffer;
    }
    if (!out) return Fail("cannot write " + out_path);
  }

  double grid_seconds = 0.0;
  long grid_cells = 0;
  if (!grid_png.empty() || !variance_png.empty() || !grid_pgm.empty()) {
    const gpmap::MapBounds bounds = map.Bounds();
    if (bounds.empty) return Fail("the map is empty: no grid to write");
    const gpmap::GridSpec grid = gpmap::GridSpec::Covering(bounds.min_x, bounds.min_y, bounds.max_x,
                                                           bounds.max_y, resolution);
    const double start = Now();
    auto result = map.QueryGrid(grid);
    grid_seconds = Now() - start;
    if (!result.ok()) return Fail(std::string(result.status().message()));
    grid_cells = grid.cells();
    gpmap::GridValues values;
    values.width = grid.width;
    values.height = grid.height;
    values.min_x = grid.min_x;
    values.min_y = grid.min_y;
    values.resolution = grid.resolution;
    values.probability = std::move(result->probability);
    values.variance = std::move(result->variance);
    values.occupied_threshold = options.occupied_threshold;
    values.free_threshold = options.free_threshold;
    for (const std::string& path : {grid_png, grid_pgm}) {
      if (path.empty()) continue;
      if (absl::Status status = gpmap::WriteGridFile(path, values); !status.ok())
        return Fail(std::string(status.message()));
    }
    if (!variance_png.empty()) {
      if (absl::Status status = gpmap::WriteVariancePng(variance_png, values); !status.ok())
        return Fail(std::string(status.message()));
    }
  }
  if (!snapshot_path.empty()) {
    auto status = map.SaveSnapshot(snapshot_path);
    if (!status.ok()) return Fail(std::string(status.message()));
  }

  const gpmap::MapStatistics stats = map.Statistics();
  const gpmap::MapHyperparameters h = map.hyperparameters();
  const std::vector<std::string> names = map.HyperparameterNames();
  std::ostringstream json;
  json.precision(10);
  json << "{\"scans\":" << total << ",\"beams_used\":" << beams
       << ",\"candidates\":" << stats.candidates << ",\"observations_kept\":" << stats.observations
       << ",\"refused_full\":" << stats.refused_full << ",\"submaps\":" << stats.submaps
       << ",\"invalid_readings\":" << stats.invalid_readings
       << ",\"no_return_readings\":" << stats.no_return_readings
       << ",\"ingest_seconds\":" << ingest_seconds
       << ",\"beams_per_second\":" << beams / std::max(ingest_seconds, 1e-9)
       << ",\"first_tenth_beams_per_second\":" << (tenth_rates.empty() ? 0.0 : tenth_rates.front())
       << ",\"last_tenth_beams_per_second\":" << (tenth_rates.empty() ? 0.0 : tenth_rates.back())
       << ",\"train_seconds\":" << train_seconds << ",\"query_points\":" << queried
       << ",\"query_seconds\":" << query_seconds << ",\"grid_cells\":" << grid_cells
       << ",\"grid_seconds\":" << grid_seconds << ",\"peak_rss_mb\":" << PeakRssMegabytes()
       << ",\"hyperparameters\":{";
  // As a person reads them: the lengths and variances, not the logs the optimiser works in.
  for (size_t i = 0; i < names.size(); ++i) {
    json << "\"" << gpmap::tools::ReadableHyperparameterName(names[i]) << "\":" << std::exp(h.gp[i])
         << ",";
  }
  json << "\"alpha\":" << h.calibration.alpha << ",\"beta\":" << h.calibration.beta << "}}";
  std::cout << json.str() << std::endl;
  return 0;
}
