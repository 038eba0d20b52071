// The held-out-beam comparison of docs/evaluation.md: gpmap and OctoMap fed the same training
// scans of each shared dataset, queried at the same held-out test points, in one run. Prints a
// Markdown table: AUC, NLL, ingest beams/s, query points/s, peak RSS.
//
//   compare_maps [--data DIR] [--seed N] [--dataset NAME]... [--config FILE]
//                [--train-after N] [--retrain-at-end] [--usable-range R] [--no-octomap]
//                [--reliability-dir DIR] [--export-dir DIR]
//                [--no-gpmap]
//                [--no-synthetic | --synthetic-only]
//
// gpmap: the map of --config (defaults otherwise), fed the training scans in order as the
// daemon would be. By default it trains itself as gpmapd and gpmap-replay do
// (SelfTrainingSchedule: once the data allow, then each time the scans double; beams/s include
// the training time); with --train-after N it learns its hyperparameters once after the first N
// scans with OccupancyMap::Train (marginal likelihood for the kernel, LOO-CV for alpha and
// beta, on its reservoir of scans), refactorises and goes on, and beams/s exclude the training
// time, which the notes give. Test points outside every submap get the prior, as any unobserved
// place.
// --retrain-at-end trains once more after the last scan, kernel kept: the calibration and, for a
// map with map.non_stationary, the length-scale fields of every tile the reservoir covers.
//
// OctoMap (liboctomap-dev): the training scans in the z = 0 plane at 0.05 / 0.1 / 0.2 m,
// unknown = 0.5. --usable-range R > 0 inserts no-return readings as free space up to R for both
// (OctoMap's max-range ray truncation, gpmap's SensorModel usable_range); 0 drops them.
//
// Then the simulator's room (protocol 2): 200 scans of 181 beams, and every tenth beam of them,
// scored against the true raster (surfaces occupied) at the centres of the 0.05 m cells some
// beam crossed or ended in. Both maps see no-return readings the same way (--usable-range).
//
// Peak RSS is the process's high-water mark so far, so rows are in run order: OctoMap first.
#include <octomap/octomap.h>
#include <sys/resource.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "evaluation.h"
#include "gpmap/io/carmen_log.h"
#include "gpmap/io/image.h"
#include "gpmap/map/map_config.h"
#include "gpmap/map/occupancy_map.h"
#include "gpmap/map/self_training.h"
#include "gpmap/sim/simulator.h"

namespace {

double PeakRssMegabytes() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0;
}

double Since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

struct Row {
  std::string dataset, method;
  size_t train_scans = 0, test_points = 0;
  double auc = 0, nll = 0, beams_per_second = 0, points_per_second = 0, peak_mb = 0;
  std::string note;
  gpmap::evaluation::Reliability reliability;  // of the held-out predictions
  std::vector<double> probability;             // at the test points, for --export-dir
};

// --export-dir: the split as plain text, so that another mapper (tests/bench/
// bayesian_hilbert_map.py) can be scored on exactly the same beams and points.
//   <dataset>_seed<N>_train.txt  one used training beam per line: x0 y0 x1 y1 (sensor, return)
//   <dataset>_seed<N>_test.txt   a header naming the columns, then one test point per line:
//                                x y label and each method's p
void ExportSplit(const std::string& dir, const std::string& stem,
                 const std::vector<gpmap::LaserScan>& scans, const std::vector<int>& train,
                 const std::vector<gpmap::evaluation::TestPoint>& points,
                 const std::vector<Row>& rows) {
  std::filesystem::create_directories(dir);
  const std::string train_path = dir + "/" + stem + "_train.txt";
  std::FILE* out = std::fopen(train_path.c_str(), "w");
  if (out == nullptr) {
    std::fprintf(stderr, "compare_maps: cannot write %s\n", train_path.c_str());
    return;
  }
  for (int index : train) {
    const gpmap::LaserScan& scan = scans[index];
    for (size_t b = 0; b < scan.ranges.size(); ++b) {
      const double d = scan.ranges[b];
      if (!std::isfinite(d) || d < scan.range_min || d >= scan.range_max) continue;
      const double angle = scan.pose.theta + scan.angle_min + b * scan.angle_increment;
      std::fprintf(out, "%.6f %.6f %.6f %.6f\n", scan.pose.x, scan.pose.y,
                   scan.pose.x + d * std::cos(angle), scan.pose.y + d * std::sin(angle));
    }
  }
  std::fclose(out);
  const std::string test_path = dir + "/" + stem + "_test.txt";
  out = std::fopen(test_path.c_str(), "w");
  if (out == nullptr) {
    std::fprintf(stderr, "compare_maps: cannot write %s\n", test_path.c_str());
    return;
  }
  std::fprintf(out, "x y label");
  for (const Row& row : rows) {
    std::string name = row.method;
    for (char& c : name) {
      if (c == ' ') c = '_';
    }
    std::fprintf(out, " %s", name.c_str());
  }
  std::fprintf(out, "\n");
  for (size_t i = 0; i < points.size(); ++i) {
    std::fprintf(out, "%.6f %.6f %d", points[i].x, points[i].y, points[i].label);
    for (const Row& row : rows) std::fprintf(out, " %.9g", row.probability[i]);
    std::fprintf(out, "\n");
  }
  std::fclose(out);
}

// Prints the row; with a folder, writes its reliability diagram there as
// <dataset>_<method>.png (spaces as underscores).
void Print(const Row& row, const std::string& reliability_dir) {
  std::printf("| %s | %s | %zu | %zu | %.3f | %.3f | %.3f | %.3g | %.3g | %.0f | %s |\n",
              row.dataset.c_str(), row.method.c_str(), row.train_scans, row.test_points, row.auc,
              row.nll, row.reliability.expected_calibration_error, row.beams_per_second,
              row.points_per_second, row.peak_mb, row.note.c_str());
  std::fflush(stdout);
  if (reliability_dir.empty()) return;
  std::string name = row.dataset + "_" + row.method;
  for (char& c : name) {
    if (c == ' ' || c == ',') c = '_';
  }
  std::filesystem::create_directories(reliability_dir);
  const std::string path = reliability_dir + "/" + name + ".png";
  if (absl::Status status = gpmap::WritePng(path, ReliabilityImage(row.reliability));
      !status.ok()) {
    std::fprintf(stderr, "compare_maps: %s\n", std::string(status.message()).c_str());
  }
}

Row RunOctoMap(const std::vector<gpmap::LaserScan>& scans, const std::vector<int>& train,
               const std::vector<gpmap::evaluation::TestPoint>& points,
               const std::vector<int>& labels, double resolution, double usable_range) {
  octomap::OcTree tree(resolution);
  const auto start = std::chrono::steady_clock::now();
  long beams = 0;
  for (int index : train) {
    const gpmap::LaserScan& scan = scans[index];
    octomap::Pointcloud cloud;
    bool has_no_return = false;
    for (size_t b = 0; b < scan.ranges.size(); ++b) {
      double d = scan.ranges[b];
      if (!std::isfinite(d) || d < scan.range_min) continue;
      if (d >= scan.range_max) {
        if (usable_range <= 0) continue;
        has_no_return = true;
        d = scan.range_max;  // truncated to usable_range by the max range below
      }
      const double angle = scan.pose.theta + scan.angle_min + b * scan.angle_increment;
      cloud.push_back(static_cast<float>(scan.pose.x + d * std::cos(angle)),
                      static_cast<float>(scan.pose.y + d * std::sin(angle)), 0.0f);
      ++beams;
    }
    tree.insertPointCloud(cloud, octomap::point3d(scan.pose.x, scan.pose.y, 0.0f),
                          has_no_return ? usable_range : -1.0);
  }
  const double ingest = Since(start);
  const auto query_start = std::chrono::steady_clock::now();
  std::vector<double> p;
  p.reserve(points.size());
  for (const auto& point : points) {
    const octomap::OcTreeNode* node = tree.search(point.x, point.y, 0.0);
    p.push_back(node ? node->getOccupancy() : 0.5);
  }
  const double query = Since(query_start);
  Row row;
  row.method = "OctoMap " + std::to_string(resolution).substr(0, 4) + " m";
  row.auc = gpmap::evaluation::RocAuc(p, labels);
  row.nll = gpmap::evaluation::MeanNegativeLogLikelihood(p, labels);
  row.reliability = gpmap::evaluation::ReliabilityDiagram(p, labels);
  row.probability = std::move(p);
  row.beams_per_second = beams / ingest;
  row.points_per_second = points.size() / query;
  row.peak_mb = PeakRssMegabytes();
  return row;
}

// Builds a map from `scans[indices]`; returns beams used and ingest seconds. With a schedule,
// trains whenever it says so (the default of gpmapd and gpmap-replay), the training time
// counted in *seconds too and in *train_seconds, the scan counts in *trained_at.
absl::Status Ingest(gpmap::OccupancyMap& map, const std::vector<gpmap::LaserScan>& scans,
                    const std::vector<int>& indices, long* beams, double* seconds,
                    gpmap::SelfTrainingSchedule* schedule = nullptr,
                    double* train_seconds = nullptr, std::vector<long>* trained_at = nullptr) {
  const auto start = std::chrono::steady_clock::now();
  *beams = 0;
  long inserted_scans = 0;
  for (int index : indices) {
    auto inserted = map.Insert(scans[index]);
    if (!inserted.ok()) return inserted.status();
    *beams += inserted->beams_used;
    ++inserted_scans;
    if (schedule != nullptr && schedule->Due(map, {}, inserted_scans)) {
      schedule->Started(inserted_scans);
      const auto train_start = std::chrono::steady_clock::now();
      auto summary = map.Train({});
      if (!summary.ok()) return summary.status();
      *train_seconds += Since(train_start);
      trained_at->push_back(inserted_scans);
    }
  }
  *seconds = Since(start);
  return absl::OkStatus();
}

std::string DescribeHyperparameters(const gpmap::OccupancyMap& map) {
  const gpmap::MapHyperparameters h = map.hyperparameters();
  const std::vector<std::string> names = map.HyperparameterNames();
  std::string text;
  for (int i = 0; i < h.gp.size(); ++i) {
    char buffer[64];
    std::snprintf(buffer, sizeof(buffer), " %s=%.3g", names[i].c_str(), std::exp(h.gp[i]));
    text += buffer;
  }
  char buffer[96];
  std::snprintf(buffer, sizeof(buffer), " alpha=%.3g beta=%.3g", h.calibration.alpha,
                h.calibration.beta);
  text += buffer;
  if (h.evidence_weight.has_value()) {
    std::snprintf(buffer, sizeof(buffer), " evidence_weight=%.3g", *h.evidence_weight);
    text += buffer;
  }
  return text;
}

// Queries the held-out points: AUC, NLL, query speed; the map's size in the notes.
absl::StatusOr<Row> Score(const gpmap::OccupancyMap& map,
                          const std::vector<gpmap::evaluation::TestPoint>& points,
                          const std::vector<int>& labels, Row row) {
  Eigen::Matrix2Xd xy(2, points.size());
  for (size_t i = 0; i < points.size(); ++i) xy.col(i) << points[i].x, points[i].y;
  const auto query_start = std::chrono::steady_clock::now();
  auto result = map.Query(xy);
  if (!result.ok()) return result.status();
  row.points_per_second = points.size() / Since(query_start);
  std::vector<double> p(result->probability.data(), result->probability.data() + points.size());
  row.auc = gpmap::evaluation::RocAuc(p, labels);
  row.nll = gpmap::evaluation::MeanNegativeLogLikelihood(p, labels);
  row.reliability = gpmap::evaluation::ReliabilityDiagram(p, labels);
  row.probability = std::move(p);
  const gpmap::MapStatistics stats = map.Statistics();
  char more[300];
  std::snprintf(
      more, sizeof(more),
      "; kept %lld of %lld candidates in %d submaps (%lld refused full); factors evicted %lld, "
      "rebuilt %lld",
      static_cast<long long>(stats.observations), static_cast<long long>(stats.candidates),
      stats.submaps, static_cast<long long>(stats.refused_full),
      static_cast<long long>(stats.factor_evictions),
      static_cast<long long>(stats.factor_rebuilds));
  row.note += more;
  row.peak_mb = PeakRssMegabytes();
  return row;
}

absl::StatusOr<Row> RunGpmap(const std::vector<gpmap::LaserScan>& scans,
                             const std::vector<int>& train,
                             const std::vector<gpmap::evaluation::TestPoint>& points,
                             const std::vector<int>& labels,
                             const gpmap::OccupancyMapOptions& options, int train_after,
                             bool retrain_at_end, const gpmap::SelfTrainingOptions& self_training) {
  Row row;
  row.method = "gpmap";
  auto created = gpmap::OccupancyMap::Create(options);
  if (!created.ok()) return created.status();
  gpmap::OccupancyMap& map = **created;
  if (train_after < 0) {
    // The default flow of gpmapd and gpmap-replay: the map trains itself as the data allow.
    gpmap::SelfTrainingSchedule schedule(self_training);
    long beams = 0;
    double seconds = 0, train_seconds = 0;
    std::vector<long> trained_at;
    if (auto status =
            Ingest(map, scans, train, &beams, &seconds, &schedule, &train_seconds, &trained_at);
        !status.ok()) {
      return status;
    }
    row.beams_per_second = beams / seconds;
    std::string at;
    for (long scan : trained_at) at += (at.empty() ? "" : ",") + std::to_string(scan);
    row.note = "self-trained " + std::to_string(trained_at.size()) + " times (after scans " + at +
               ") in " + std::to_string(train_seconds).substr(0, 4) +
               " s, beams/s including training:" + DescribeHyperparameters(map);
    return Score(map, points, labels, row);
  }
  // After the first train_after scans the map learns its hyperparameters (from its reservoir of
  // scans), refactorises, and the stream goes on.
  const size_t first = train_after > 0 ? std::min<size_t>(train_after, train.size()) : 0;
  long beams_first = 0, beams_rest = 0;
  double seconds_first = 0, seconds_rest = 0, train_seconds = 0;
  std::string trained = "untrained (configured hyperparameters)";
  if (auto status =
          Ingest(map, scans, {train.begin(), train.begin() + first}, &beams_first, &seconds_first);
      !status.ok()) {
    return status;
  }
  if (first > 0) {
    const auto start = std::chrono::steady_clock::now();
    auto summary = map.Train({});
    if (!summary.ok()) return summary.status();
    train_seconds = Since(start);
    trained = "trained after " + std::to_string(first) + " scans in " +
              std::to_string(train_seconds).substr(0, 4) + " s:" + DescribeHyperparameters(map);
  }
  if (auto status =
          Ingest(map, scans, {train.begin() + first, train.end()}, &beams_rest, &seconds_rest);
      !status.ok()) {
    return status;
  }
  row.beams_per_second = (beams_first + beams_rest) / (seconds_first + seconds_rest);
  std::string fields;
  if (retrain_at_end) {
    // Once more after the last scan with the kernel kept: the calibration and, on a
    // non-stationary map, the length-scale fields of every tile the reservoir now covers (the
    // first training only saw the tiles of the first train_after scans).
    gpmap::TrainingOptions again;
    again.learn_kernel = again.learn_classes = false;
    const auto start = std::chrono::steady_clock::now();
    auto summary = map.Train(again);
    if (!summary.ok()) return summary.status();
    char buffer[200];
    std::snprintf(buffer, sizeof(buffer),
                  "; retrained at the end in %.1f s: alpha=%.3g beta=%.3g, %d length-scale fields",
                  Since(start), summary->after.calibration.alpha, summary->after.calibration.beta,
                  summary->length_scale_tiles);
    fields = buffer;
  }
  row.note = trained + fields;
  return Score(map, points, labels, row);
}

// Every `stride`-th beam of each scan, as a scan of its own geometry.
std::vector<gpmap::LaserScan> Thinned(const std::vector<gpmap::LaserScan>& scans, int stride) {
  std::vector<gpmap::LaserScan> out;
  for (const gpmap::LaserScan& scan : scans) {
    gpmap::LaserScan thin = scan;
    thin.ranges.clear();
    for (size_t b = 0; b < scan.ranges.size(); b += stride) thin.ranges.push_back(scan.ranges[b]);
    thin.angle_increment = scan.angle_increment * stride;
    out.push_back(std::move(thin));
  }
  return out;
}

// The ground-truth protocol of docs/evaluation.md: the simulator's room, scored against its true
// raster at the centres of the 0.05 m cells that some beam crossed or ended in.
std::vector<gpmap::evaluation::TestPoint> ObservedTruth(const gpmap::SimulatedWorld& world,
                                                        const std::vector<gpmap::LaserScan>& scans,
                                                        double resolution) {
  const double min = -0.5, max = 10.5;
  const int cells = static_cast<int>(std::round((max - min) / resolution));
  const Eigen::MatrixXd truth = gpmap::TruthRaster(world, min, min, resolution, cells, cells);
  Eigen::Matrix<bool, Eigen::Dynamic, Eigen::Dynamic> seen =
      Eigen::Matrix<bool, Eigen::Dynamic, Eigen::Dynamic>::Constant(cells, cells, false);
  auto mark = [&](double x, double y) {
    const int i = static_cast<int>(std::floor((x - min) / resolution));
    const int j = static_cast<int>(std::floor((y - min) / resolution));
    if (i >= 0 && j >= 0 && i < cells && j < cells) seen(i, j) = true;
  };
  for (const gpmap::LaserScan& scan : scans) {
    for (size_t b = 0; b < scan.ranges.size(); ++b) {
      const double range = std::min(scan.ranges[b], scan.range_max);
      if (!std::isfinite(range)) continue;
      const double angle = scan.pose.theta + scan.angle_min + b * scan.angle_increment;
      for (double t = 0.0; t <= range; t += 0.5 * resolution) {
        mark(scan.pose.x + t * std::cos(angle), scan.pose.y + t * std::sin(angle));
      }
    }
  }
  std::vector<gpmap::evaluation::TestPoint> points;
  for (int j = 0; j < cells; ++j) {
    for (int i = 0; i < cells; ++i) {
      if (!seen(i, j)) continue;
      points.push_back(
          {min + (i + 0.5) * resolution, min + (j + 0.5) * resolution, truth(i, j) > 0.5 ? 1 : 0});
    }
  }
  return points;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"gpmap and OctoMap on the held-out-beam protocol of the shared datasets"};
  std::string data = "../shared/data", config;
  std::uint64_t seed = 1;
  double usable_range = 0.0;
  int train_after = -1;
  gpmap::SelfTrainingOptions self_training;
  std::string reliability_dir, export_dir;
  bool retrain_at_end = false;
  bool no_octomap = false, no_gpmap = false, no_synthetic = false, synthetic_only = false;
  std::vector<std::string> datasets = {"intel.gfs.log.gz", "fr079-complete.gfs.log.gz",
                                       "csail.corrected.log.gz"};
  app.add_option("--data", data, "folder with the CARMEN logs")->capture_default_str();
  app.add_option("--dataset", datasets, "file names inside --data")->capture_default_str();
  app.add_option("--seed", seed, "split seed")->capture_default_str();
  app.add_option("--config", config, "gpmap YAML config (map: section)");
  app.add_option("--train-after", train_after,
                 "train the map's hyperparameters once, after this many scans (0: never; by "
                 "default the map trains itself as gpmapd and gpmap-replay do)");
  app.add_option("--first-observations", self_training.first_observations,
                 "self-training: train first once the data hold this many usable observations")
      ->capture_default_str();
  app.add_option("--growth", self_training.growth,
                 "self-training: train again each time the scans grow by this factor")
      ->capture_default_str();
  app.add_option("--reliability-dir", reliability_dir,
                 "write each row's reliability diagram (10 bins, with the ECE column) here as PNG");
  app.add_option("--export-dir", export_dir,
                 "write each dataset's training beams and test points (with every method's p) "
                 "here as text, for tests/bench/bayesian_hilbert_map.py");
  app.add_flag("--retrain-at-end", retrain_at_end,
               "after the last scan, learn the calibration (and non-stationary fields) again");
  app.add_option("--usable-range", usable_range, "free space for no-return readings (0: drop)")
      ->capture_default_str();
  app.add_flag("--no-octomap", no_octomap, "skip OctoMap");
  app.add_flag("--no-gpmap", no_gpmap, "skip gpmap");
  app.add_flag("--no-synthetic", no_synthetic, "skip the simulated room against ground truth");
  app.add_flag("--synthetic-only", synthetic_only, "only the simulated room");
  CLI11_PARSE(app, argc, argv);

  gpmap::OccupancyMapOptions options;
  if (!config.empty()) {
    auto loaded = gpmap::LoadMapConfig(config);
    if (!loaded.ok()) {
      std::fprintf(stderr, "compare_maps: %s\n", std::string(loaded.status().message()).c_str());
      return 2;
    }
    options = *loaded;
  }
  options.sensor.usable_range = usable_range;

  std::printf(
      "| dataset | method | train scans | test points | AUC | NLL | ECE | ingest beams/s | query "
      "points/s | peak RSS MB | notes |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|\n");
  if (synthetic_only) datasets.clear();
  for (const std::string& name : datasets) {
    const std::string path = data + "/" + name;
    const auto scans = gpmap::ReadCarmenLog(path);
    if (!scans.ok()) {
      std::fprintf(stderr, "compare_maps: %s\n", std::string(scans.status().message()).c_str());
      return 1;
    }
    const auto split = gpmap::evaluation::MakeHeldOutSplit(static_cast<int>(scans->size()), seed);
    const auto points = gpmap::evaluation::MakeTestPoints(*scans, split.test, seed + 1);
    std::vector<int> labels;
    for (const auto& point : points) labels.push_back(point.label);
    std::vector<Row> rows;
    auto finish = [&](Row row) {
      row.dataset = name.substr(0, name.find('.'));
      row.train_scans = split.train.size();
      row.test_points = points.size();
      Print(row, reliability_dir);
      rows.push_back(std::move(row));
    };
    if (!no_octomap) {
      for (double resolution : {0.05, 0.1, 0.2}) {
        finish(RunOctoMap(*scans, split.train, points, labels, resolution, usable_range));
      }
    }
    if (!no_gpmap) {
      auto row = RunGpmap(*scans, split.train, points, labels, options, train_after, retrain_at_end,
                          self_training);
      if (!row.ok()) {
        std::fprintf(stderr, "compare_maps: gpmap on %s: %s\n", name.c_str(),
                     std::string(row.status().message()).c_str());
        return 1;
      }
      finish(*row);
    }
    if (!export_dir.empty()) {
      ExportSplit(export_dir, name.substr(0, name.find('.')) + "_seed" + std::to_string(seed),
                  *scans, split.train, points, rows);
    }
  }
  if (no_synthetic) return 0;
  // The simulator's room: 200 scans of 181 beams along the thesis's loop, all beams and every
  // tenth, against the true raster over the observed cells.
  const gpmap::SimulatedWorld world = gpmap::SimulatedWorld::ThesisRoom();
  gpmap::SimulatedLaser laser;
  laser.beams = 181;
  const auto room = gpmap::SimulateScans(world, gpmap::ThesisTrajectory(200), laser, seed);
  std::vector<int> all(room.size());
  for (size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int>(i);
  for (int stride : {1, 10}) {
    const std::vector<gpmap::LaserScan> scans = stride == 1 ? room : Thinned(room, stride);
    const auto points = ObservedTruth(world, scans, 0.05);
    std::vector<int> labels;
    for (const auto& point : points) labels.push_back(point.label);
    auto finish = [&](Row row) {
      row.dataset = stride == 1 ? "room, every beam" : "room, every 10th beam";
      row.train_scans = scans.size();
      row.test_points = points.size();
      Print(row, reliability_dir);
    };
    if (!no_octomap) {
      for (double resolution : {0.05, 0.1, 0.2}) {
        finish(RunOctoMap(scans, all, points, labels, resolution, usable_range));
      }
    }
    if (!no_gpmap) {
      auto row = RunGpmap(scans, all, points, labels, options,
                          train_after < 0 ? train_after : std::min(train_after, 50), retrain_at_end,
                          self_training);
      if (!row.ok()) {
        std::fprintf(stderr, "compare_maps: gpmap on the room: %s\n",
                     std::string(row.status().message()).c_str());
        return 1;
      }
      finish(*row);
    }
  }
  return 0;
}
