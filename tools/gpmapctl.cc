// gpmapctl: the operator's command line for gpmapd, over libgpmap_client.
//
//   gpmapctl [--server HOST:PORT] [--timeout S] [--tls-ca FILE [--tls-cert FILE --tls-key FILE]]
//            [--token-file FILE] [--map NAME] COMMAND ...   (the token also from $GPMAP_TOKEN)
//     health                      SERVING or NOT_SERVING
//     push --log FILE | --bag FILE [--topic T] [--tf | --odom T] [--fixed-frame F]
//          [--source-id ID] [--rate HZ] [--max-scans N]
//     train [--wait] [--sample-size N] [--optimizer NAME] [--max-evaluations N]
//     query --points FILE --out FILE [--gradient] [--classes]
//                                 lines "x y" in, "p mean var" out, then with --gradient
//                                 "dmean_dx dmean_dy dp_dx dp_dy", then with --classes "c1 .. cN"
//     path --paths FILE --out FILE [--spacing S]
//                                 lines "x0 y0 x1 y1 ..." in; per path "max_p x_first y_first"
//                                 ("nan nan" if p never reaches the occupied threshold), then
//                                 "mean variance p_free" per segment
//     frontiers [--bbox X0,Y0,X1,Y1] [--resolution R] --out FILE [--png FILE] [--min-cells N]
//                                 one frontier per line: "x y cells gain" (centroid, bits)
//     grid [--bbox X0,Y0,X1,Y1] [--resolution R] --out FILE.png|FILE.pgm [--variance-out FILE.png]
//     watch [--bbox X0,Y0,X1,Y1] [--resolution R] --out FILE.pgm|FILE.png [--updates N]
//           [--interval S]        live updates (WatchMap): the grid is rewritten after each one;
//                                 one line per update: "version cells full|delta"
//     stats | snapshot | reset --yes | hyperparameters [get | set NAME=VALUE ...]
//                                 (kernel lengths and variances as they are, not their logs)
//     maps [list] | maps create NAME | maps delete NAME --yes
//                                 several maps per gpmapd; --map NAME ($GPMAP_MAP) picks the map
//                                 every other command works on
//
// Exit codes: 0 success; 1 the server answered with an error (or is not serving); 2 bad
// command line or input file; 3 the server cannot be reached. Errors go to stderr as
// "gpmapctl: COMMAND: CODE: message"; results go to stdout.
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <variant>
#include <vector>

#include "conversions.h"
#include "gpmap/io/carmen_log.h"
#include "gpmap/io/grid_files.h"
#include "gpmap/io/image.h"
#include "gpmap/map/occupancy_map.h"
#include "gpmap_client.h"
#include "hyperparameter_names.h"
#include "points_file.h"
#include "progress_bar.h"
#ifdef GPMAP_WITH_ROS_BAGS
#include "bag_scans.h"
#endif

namespace {

using gpmap::client::MapClient;

constexpr int kServerError = 1;
constexpr int kUsage = 2;
constexpr int kUnreachable = 3;

int Fail(const std::string& command, const absl::Status& status) {
  std::cerr << "gpmapctl: " << command << ": " << absl::StatusCodeToString(status.code()) << ": "
            << status.message() << "\n";
  const bool unreachable = status.code() == absl::StatusCode::kUnavailable ||
                           status.code() == absl::StatusCode::kDeadlineExceeded;
  return unreachable ? kUnreachable : kServerError;
}

int Usage(const std::string& command, const std::string& message) {
  std::cerr << "gpmapctl: " << command << ": " << message << "\n";
  return kUsage;
}

// The GP's hyperparameters travel in log space (they are positive: lengths in metres,
// variances); an operator reads and writes them as they are: exp() of the wire's values.
void PrintHyperparameters(const gpmap::v1::Hyperparameters& h) {
  std::map<std::string, double> sorted;
  for (const auto& [name, value] : h.gp())
    sorted[gpmap::tools::ReadableHyperparameterName(name)] = value;
  for (const auto& [name, value] : sorted) std::printf("%s %.17g\n", name.c_str(), std::exp(value));
  std::printf("alpha %.17g\nbeta %.17g\n", h.alpha(), h.beta());
  if (h.has_evidence_weight()) std::printf("evidence_weight %.17g\n", h.evidence_weight());
}

// Where push takes its scans from.
struct PushSource {
  std::string log;  // a CARMEN log, or
  std::string bag;  // a rosbag (needs the ROS build)
  std::string topic = "/scan";
  std::string odometry_topic;  // empty: poses from /tf
  std::string fixed_frame = "map";
  std::string source_id = "robot";
};

// The scans `push` sends, handed to `send` one at a time as they are read (`send` answers
// whether to go on), so that the memory of a push does not grow with the log or the bag: a
// CARMEN log is read record by record, a bag scan by scan after its transforms.
using SendScan = std::function<absl::StatusOr<bool>(gpmap::v1::LaserScan&&)>;

#ifndef GPMAP_WITH_ROS_BAGS
absl::Status NoBagSupport() {
  return absl::UnimplementedError(
      "this gpmapctl was built without ROS, so it cannot read bags (see client/ros/README.md)");
}
#endif

// At most how many scans ForEachPushScan hands on: a progress bar's total.
absl::StatusOr<long> CountPushScans(const PushSource& source) {
  if (!source.bag.empty()) {
#ifdef GPMAP_WITH_ROS_BAGS
    return gpmap::ros_bridge::CountBagScanMessages(source.bag, source.topic);
#else
    return NoBagSupport();
#endif
  }
  return gpmap::CountCarmenScans(source.log);
}

absl::Status ForEachPushScan(const PushSource& source, const SendScan& send) {
  if (!source.bag.empty()) {
#ifdef GPMAP_WITH_ROS_BAGS
    gpmap::ros_bridge::BagReadOptions read;
    read.scan_topic = source.topic;
    read.odometry_topic = source.odometry_topic;
    read.fixed_frame = source.fixed_frame;
    read.source_id = source.source_id;
    gpmap::ros_bridge::BagScanCounts counts;
    const absl::Status status = gpmap::ros_bridge::ForEachBagScan(source.bag, read, send, &counts);
    std::fprintf(stderr,
                 "gpmapctl: push: %s: %lld LaserScan messages, %lld without a transform and %lld "
                 "out of order (dropped)\n",
                 source.bag.c_str(), static_cast<long long>(counts.laser_messages),
                 static_cast<long long>(counts.dropped_no_transform),
                 static_cast<long long>(counts.dropped_out_of_order));
    return status;
#else
    return NoBagSupport();
#endif
  }
  gpmap::CarmenReadOptions read;
  read.source_id = source.source_id;
  absl::StatusOr<gpmap::CarmenLogReader> reader = gpmap::CarmenLogReader::Open(source.log, read);
  if (!reader.ok()) return reader.status();
  gpmap::LaserScan scan;
  while (true) {
    absl::StatusOr<bool> more = reader->Next(&scan);
    if (!more.ok()) return more.status();
    if (!*more) return absl::OkStatus();
    gpmap::v1::LaserScan wire;
    gpmap::server::ToProto(scan, &wire);
    absl::StatusOr<bool> go_on = send(std::move(wire));
    if (!go_on.ok()) return go_on.status();
    if (!*go_on) return absl::OkStatus();
  }
}

// Gives up (exit code 3) once `timeout` seconds pass without an acknowledgement: a robot keeps
// retrying through the library, an operator at a terminal wants an answer.
int Push(MapClient& client, const PushSource& source, double rate, long max_scans, double timeout) {
  absl::StatusOr<long> counted = CountPushScans(source);
  if (!counted.ok()) return Usage("push", std::string(counted.status().message()));
  const long total = max_scans > 0 ? std::min(max_scans, *counted) : *counted;
  gpmap::client::ScanStreamOptions stream_options;
  stream_options.give_up_seconds = timeout;
  auto stream = client.OpenScanStream(stream_options);
  gpmap::tools::ProgressBar bar("push", total);
  const auto start = std::chrono::steady_clock::now();
  long sent = 0;
  absl::Status stream_error;
  const absl::Status read =
      total == 0
          ? absl::OkStatus()
          : ForEachPushScan(source, [&](gpmap::v1::LaserScan&& scan) -> absl::StatusOr<bool> {
              if (rate > 0.0) {
                std::this_thread::sleep_until(
                    start + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                std::chrono::duration<double>(sent / rate)));
              }
              stream_error = stream->Write(std::move(scan));
              if (!stream_error.ok()) return false;
              ++sent;
              bar.Update(sent, std::to_string(stream->acknowledged()) + " acknowledged");
              return sent < total;
            });
  if (!stream_error.ok()) return Fail("push", stream_error);
  if (!read.ok()) {
    // A record that does not parse is found only when it is reached: the scans before it are
    // delivered, then the file's fault is reported as bad input.
    const absl::Status finished = stream->Finish();
    if (!finished.ok()) return Fail("push", finished);
    return Usage("push", std::string(read.message()) + " (the " + std::to_string(sent) +
                             " scans before it were pushed, " +
                             std::to_string(stream->acknowledged()) + " acknowledged)");
  }
  const absl::Status finished = stream->Finish();
  if (!finished.ok()) return Fail("push", finished);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf(
      "pushed %ld scans in %.1f s (%.0f scans/s): %llu acknowledged, %llu already stored, durable "
      "seq %llu, %d reconnects\n",
      sent, seconds, sent / std::max(seconds, 1e-9),
      static_cast<unsigned long long>(stream->acknowledged()),
      static_cast<unsigned long long>(stream->duplicates()),
      static_cast<unsigned long long>(stream->durable_seq().value_or(0)), stream->reconnects());
  return 0;
}

int Train(MapClient& client, bool wait, int sample_size, const std::string& optimizer,
          int max_evaluations, double timeout) {
  gpmap::v1::StartTrainingRequest request;
  request.set_sample_size(static_cast<std::uint32_t>(sample_size));
  request.set_optimizer(optimizer);
  request.set_max_evaluations(static_cast<std::uint32_t>(max_evaluations));
  absl::StatusOr<gpmap::v1::TrainingStatus> started = client.StartTraining(request);
  if (!started.ok()) return Fail("train", started.status());
  std::printf("training %llu started\n", static_cast<unsigned long long>(started->training_id()));
  if (!wait) return 0;
  gpmap::tools::ProgressBar bar("train", 100);
  absl::StatusOr<gpmap::v1::TrainingStatus> status = client.WaitForTraining(
      started->training_id(), timeout, [&](const gpmap::v1::TrainingStatus& s) {
        bar.Update(s.state() == gpmap::v1::TRAINING_STATE_RUNNING
                       ? static_cast<long>(99 * s.progress())
                       : 100,
                   s.stage());
      });
  if (!status.ok()) return Fail("train", status.status());
  if (status->state() != gpmap::v1::TRAINING_STATE_SUCCEEDED) {
    return Fail("train", absl::FailedPreconditionError("training failed: " + status->error()));
  }
  std::printf("training %llu succeeded in %.1f s\n",
              static_cast<unsigned long long>(status->training_id()), status->seconds());
  PrintHyperparameters(status->after());
  if (status->length_scale_tiles() > 0) {
    std::printf("local length scales learned in %u tiles\n", status->length_scale_tiles());
  }
  for (const std::string& name : status->at_bounds()) {
    std::fprintf(stderr, "gpmapctl: train: note: %s ended on a bound of the optimiser\n",
                 name.c_str());
  }
  return 0;
}

int Query(MapClient& client, const std::string& points_path, const std::string& out_path,
          int max_points, bool with_gradients, bool with_classes) {
  absl::StatusOr<std::vector<double>> read = gpmap::tools::ReadPointsFile(points_path);
  if (!read.ok()) return Usage("query", std::string(read.status().message()));
  std::vector<std::pair<double, double>> points;
  for (size_t i = 0; i + 1 < read->size(); i += 2) points.emplace_back((*read)[i], (*read)[i + 1]);
  std::ofstream out(out_path);
  if (!out) return Usage("query", "cannot write " + out_path);
  char buffer[160];
  // The server takes a third of its max_query_points per request with gradients.
  if (with_gradients) max_points = std::min(max_points, 20000);
  for (size_t first = 0; first < points.size(); first += max_points) {
    gpmap::v1::QueryPointsRequest request;
    request.set_with_class_probabilities(with_classes);
    request.set_with_gradients(with_gradients);
    const size_t last = std::min(points.size(), first + max_points);
    for (size_t i = first; i < last; ++i) {
      gpmap::v1::Point2D* point = request.add_points();
      point->set_x(points[i].first);
      point->set_y(points[i].second);
    }
    absl::StatusOr<gpmap::v1::QueryPointsResponse> answer = client.QueryPoints(request);
    if (!answer.ok()) return Fail("query", answer.status());
    if (with_gradients && (answer->mean_gradient_size() != 2 * answer->probability_size() ||
                           answer->probability_gradient_size() != 2 * answer->probability_size())) {
      return Fail("query", absl::UnimplementedError(
                               "the server answered without gradients (a gpmapd older than "
                               "QueryPointsRequest.with_gradients?)"));
    }
    const int classes = static_cast<int>(answer->num_classes());
    for (int i = 0; i < answer->probability_size(); ++i) {
      std::snprintf(buffer, sizeof buffer, "%.9g %.9g %.9g", answer->probability(i),
                    answer->mean(i), answer->variance(i));
      out << buffer;
      if (with_gradients) {
        std::snprintf(buffer, sizeof buffer, " %.9g %.9g %.9g %.9g", answer->mean_gradient(2 * i),
                      answer->mean_gradient(2 * i + 1), answer->probability_gradient(2 * i),
                      answer->probability_gradient(2 * i + 1));
        out << buffer;
      }
      for (int c = 0; with_classes && c < classes; ++c) {
        std::snprintf(buffer, sizeof buffer, " %.6g", answer->class_probabilities(i * classes + c));
        out << buffer;
      }
      out << "\n";
    }
  }
  if (!out) return Usage("query", "cannot write " + out_path);
  std::fprintf(stderr, "queried %zu points\n", points.size());
  return 0;
}

int Paths(MapClient& client, const std::string& paths_path, const std::string& out_path,
          double spacing) {
  absl::StatusOr<std::vector<std::vector<double>>> read = gpmap::tools::ReadPathsFile(paths_path);
  if (!read.ok()) return Usage("path", std::string(read.status().message()));
  std::ofstream out(out_path);
  if (!out) return Usage("path", "cannot write " + out_path);
  char buffer[96];
  // Requests of at most 50,000 vertices (about 1 MiB).
  for (size_t first = 0; first < read->size();) {
    gpmap::v1::QueryPathsRequest request;
    request.set_spacing(spacing);
    size_t last = first, vertices = 0;
    while (last < read->size() && (last == first || vertices + (*read)[last].size() / 2 <= 50000)) {
      vertices += (*read)[last].size() / 2;
      gpmap::v1::Path* path = request.add_paths();
      for (size_t i = 0; i + 1 < (*read)[last].size(); i += 2) {
        gpmap::v1::Point2D* vertex = path->add_vertices();
        vertex->set_x((*read)[last][i]);
        vertex->set_y((*read)[last][i + 1]);
      }
      ++last;
    }
    absl::StatusOr<gpmap::v1::QueryPathsResponse> answer = client.QueryPaths(request);
    if (!answer.ok()) return Fail("path", answer.status());
    if (answer->paths_size() != request.paths_size())
      return Fail("path", absl::InternalError("the server answered for another number of paths"));
    for (const gpmap::v1::PathAnswer& path : answer->paths()) {
      if (path.reaches_occupied()) {
        std::snprintf(buffer, sizeof buffer, "%.9g %.9g %.9g", path.max_probability(),
                      path.first_occupied().x(), path.first_occupied().y());
      } else {
        std::snprintf(buffer, sizeof buffer, "%.9g nan nan", path.max_probability());
      }
      out << buffer;
      for (int k = 0; k < path.segment_mean_size(); ++k) {
        std::snprintf(
            buffer, sizeof buffer, " %.9g %.9g %.9g", path.segment_mean(k),
            k < path.segment_variance_size() ? path.segment_variance(k) : NAN,
            k < path.segment_free_probability_size() ? path.segment_free_probability(k) : NAN);
        out << buffer;
      }
      out << "\n";
    }
    first = last;
  }
  if (!out) return Usage("path", "cannot write " + out_path);
  std::fprintf(stderr, "checked %zu paths\n", read->size());
  return 0;
}

// The grid over --bbox X0,Y0,X1,Y1, or over the map's bounds without one; an exit code when
// the box is malformed or the bounds cannot be had.
std::variant<gpmap::GridSpec, int> RegionGrid(MapClient& client, const char* command,
                                              const std::string& bbox, double resolution) {
  double x0, y0, x1, y1;
  if (!bbox.empty()) {
    char c1, c2, c3;
    std::istringstream fields(bbox);
    if (!(fields >> x0 >> c1 >> y0 >> c2 >> x1 >> c3 >> y1) || c1 != ',' || c2 != ',' ||
        c3 != ',' || !(x1 > x0) || !(y1 > y0)) {
      return Usage(command, "--bbox must be X0,Y0,X1,Y1 with X1 > X0 and Y1 > Y0, got " + bbox);
    }
  } else {
    absl::StatusOr<gpmap::v1::GetBoundsResponse> bounds = client.GetBounds();
    if (!bounds.ok()) return Fail(command, bounds.status());
    if (bounds->empty())
      return Fail(command, absl::FailedPreconditionError("the map is empty; give --bbox"));
    x0 = bounds->min_x();
    y0 = bounds->min_y();
    x1 = bounds->max_x();
    y1 = bounds->max_y();
  }
  return gpmap::GridSpec::Covering(x0, y0, x1, y1, resolution);
}

void SetGrid(const gpmap::GridSpec& spec, gpmap::v1::GridSpec* out) {
  out->set_min_x(spec.min_x);
  out->set_min_y(spec.min_y);
  out->set_resolution(spec.resolution);
  out->set_width(static_cast<std::uint32_t>(spec.width));
  out->set_height(static_cast<std::uint32_t>(spec.height));
}

int Frontiers(MapClient& client, const std::string& bbox, double resolution, int min_cells,
              const std::string& out_path, const std::string& png_path) {
  const std::variant<gpmap::GridSpec, int> region =
      RegionGrid(client, "frontiers", bbox, resolution);
  if (const int* code = std::get_if<int>(&region)) return *code;
  const gpmap::GridSpec& spec = std::get<gpmap::GridSpec>(region);
  std::ofstream out(out_path);
  if (!out) return Usage("frontiers", "cannot write " + out_path);
  gpmap::v1::QueryFrontiersRequest request;
  SetGrid(spec, request.mutable_grid());
  request.set_min_cells(static_cast<std::uint32_t>(min_cells));
  request.set_with_cells(!png_path.empty());
  absl::StatusOr<gpmap::v1::QueryFrontiersResponse> answer = client.QueryFrontiers(request);
  if (!answer.ok()) return Fail("frontiers", answer.status());
  char buffer[128];
  for (const gpmap::v1::FrontierAnswer& frontier : answer->frontiers()) {
    std::snprintf(buffer, sizeof buffer, "%.6f %.6f %u %.9g\n", frontier.centroid().x(),
                  frontier.centroid().y(), frontier.cells(), frontier.information_gain());
    out << buffer;
  }
  if (!out) return Usage("frontiers", "cannot write " + out_path);
  if (answer->frontiers_truncated())
    std::fprintf(stderr, "gpmapctl: frontiers: note: the server listed only the first frontiers\n");
  if (!png_path.empty()) {
    // The classified map with the frontiers' cells in yellow.
    gpmap::v1::QueryGridRequest grid_request;
    SetGrid(spec, grid_request.mutable_grid());
    absl::StatusOr<gpmap::client::Grid> grid = client.QueryGrid(grid_request);
    if (!grid.ok()) return Fail("frontiers", grid.status());
    const Eigen::MatrixXd probability =
        Eigen::Map<const Eigen::MatrixXf>(grid->probability.data(), spec.width, spec.height)
            .cast<double>();
    gpmap::RgbImage image = gpmap::ClassifiedImage(probability, 0.7, 0.7);
    for (const gpmap::v1::FrontierAnswer& frontier : answer->frontiers()) {
      for (std::uint64_t cell : frontier.cell_indices()) {
        if (cell >= static_cast<std::uint64_t>(spec.cells())) continue;
        const int x = static_cast<int>(cell % spec.width), y = static_cast<int>(cell / spec.width);
        image.Set(x, spec.height - 1 - y, 250, 220, 0);
      }
    }
    if (absl::Status written = gpmap::WritePng(png_path, image); !written.ok())
      return Usage("frontiers", std::string(written.message()));
    if (answer->cells_truncated())
      std::fprintf(stderr, "gpmapctl: frontiers: note: the picture shows only some frontiers\n");
  }
  std::fprintf(stderr, "found %d frontiers\n", answer->frontiers_size());
  return 0;
}

int Grid(MapClient& client, const std::string& bbox, double resolution, const std::string& out_path,
         const std::string& variance_path, double occupied_threshold, double free_threshold) {
  const std::variant<gpmap::GridSpec, int> region = RegionGrid(client, "grid", bbox, resolution);
  if (const int* code = std::get_if<int>(&region)) return *code;
  const gpmap::GridSpec& spec = std::get<gpmap::GridSpec>(region);
  if (absl::StatusOr<gpmap::GridFileFormat> format = gpmap::GridFileFormatOf(out_path);
      !format.ok()) {
    return Usage("grid", "--out: " + std::string(format.status().message()));
  }
  gpmap::v1::QueryGridRequest request;
  SetGrid(spec, request.mutable_grid());
  request.set_with_variance(!variance_path.empty());
  absl::StatusOr<gpmap::client::Grid> grid = client.QueryGrid(request);
  if (!grid.ok()) return Fail("grid", grid.status());
  gpmap::GridValues values = spec.Values();
  values.probability =
      Eigen::Map<const Eigen::VectorXf>(grid->probability.data(),
                                        static_cast<Eigen::Index>(grid->probability.size()))
          .cast<double>();
  values.variance = Eigen::Map<const Eigen::VectorXf>(
                        grid->variance.data(), static_cast<Eigen::Index>(grid->variance.size()))
                        .cast<double>();
  values.occupied_threshold = occupied_threshold;
  values.free_threshold = free_threshold;
  if (absl::Status written = gpmap::WriteGridFile(out_path, values); !written.ok())
    return Usage("grid", std::string(written.message()));
  if (!variance_path.empty()) {
    if (absl::Status written = gpmap::WriteVariancePng(variance_path, values); !written.ok())
      return Usage("grid", std::string(written.message()));
  }
  std::printf("wrote %s (%d x %d cells at %g m, origin %.3f %.3f)\n", out_path.c_str(), spec.width,
              spec.height, spec.resolution, spec.min_x, spec.min_y);
  return 0;
}

// The grid kept from WatchMap's updates, rewritten (temporary file, rename) after each one.
int Watch(MapClient& client, const std::string& bbox, double resolution,
          const std::string& out_path, long updates, double interval, double timeout,
          double occupied_threshold, double free_threshold) {
  if (absl::StatusOr<gpmap::GridFileFormat> format = gpmap::GridFileFormatOf(out_path);
      !format.ok()) {
    return Usage("watch", "--out: " + std::string(format.status().message()));
  }
  const std::variant<gpmap::GridSpec, int> region = RegionGrid(client, "watch", bbox, resolution);
  if (const int* code = std::get_if<int>(&region)) return *code;
  const gpmap::GridSpec& spec = std::get<gpmap::GridSpec>(region);
  gpmap::v1::GridSpec wire;
  SetGrid(spec, &wire);
  gpmap::client::WatchOptions options;
  options.min_interval_seconds = interval;
  options.give_up_seconds = timeout;
  std::unique_ptr<gpmap::client::MapWatch> watch = client.Watch(wire, options);
  gpmap::GridValues values = spec.Values();
  values.occupied_threshold = occupied_threshold;
  values.free_threshold = free_threshold;
  for (long received = 0; updates == 0 || received < updates; ++received) {
    absl::StatusOr<const gpmap::client::WatchedGrid*> grid = watch->Next();
    if (!grid.ok()) return Fail("watch", grid.status());
    values.probability = Eigen::Map<const Eigen::VectorXd>(
        (*grid)->probability.data(), static_cast<Eigen::Index>((*grid)->probability.size()));
    if (absl::Status written = gpmap::WriteGridFile(out_path, values); !written.ok())
      return Usage("watch", std::string(written.message()));
    std::printf("%llu %u %s\n", static_cast<unsigned long long>((*grid)->version),
                (*grid)->updated_cells, (*grid)->full_refresh ? "full" : "delta");
    std::fflush(stdout);
  }
  return 0;
}

int Stats(MapClient& client) {
  absl::StatusOr<gpmap::v1::Stats> stats = client.GetStats();
  if (!stats.ok()) return Fail("stats", stats.status());
  const gpmap::v1::Stats& s = *stats;
  std::printf(
      "scans %llu\nscans_duplicate %llu\nbeams_used %llu\ninvalid_readings "
      "%llu\nno_return_readings %llu\n"
      "candidates %llu\nobservations %llu\nrefused_full %llu\nsubmaps %u\ningest_queue_depth %u\n"
      "ingest_queue_capacity %u\ningest_beams_per_second %.1f\nresident_memory_bytes "
      "%llu\ntrainings %llu\n"
      "trainings_succeeded %llu\nsnapshots %llu\nlast_snapshot_unix_seconds %.3f\nrecovered_scans "
      "%llu\n"
      "quarantined_scans %llu\nmap_insert_failures %llu\nactive_streams %u\n"
      "held_out_records %llu\nheld_out_log_loss %.4f\nresident_factors %llu\n"
      "resident_factor_bytes %llu\nfactor_evictions %llu\nfactor_rebuilds %llu\n"
      "evidence_bytes %llu\nevidence_refused_points %llu\n",
      (unsigned long long)s.scans(), (unsigned long long)s.scans_duplicate(),
      (unsigned long long)s.beams_used(), (unsigned long long)s.invalid_readings(),
      (unsigned long long)s.no_return_readings(), (unsigned long long)s.candidates(),
      (unsigned long long)s.observations(), (unsigned long long)s.refused_full(), s.submaps(),
      s.ingest_queue_depth(), s.ingest_queue_capacity(), s.ingest_beams_per_second(),
      (unsigned long long)s.resident_memory_bytes(), (unsigned long long)s.trainings(),
      (unsigned long long)s.trainings_succeeded(), (unsigned long long)s.snapshots(),
      s.last_snapshot_unix_seconds(), (unsigned long long)s.recovered_scans(),
      (unsigned long long)s.quarantined_scans(), (unsigned long long)s.map_insert_failures(),
      s.active_streams(), (unsigned long long)s.held_out_records(), s.held_out_log_loss(),
      (unsigned long long)s.resident_factors(), (unsigned long long)s.resident_factor_bytes(),
      (unsigned long long)s.factor_evictions(), (unsigned long long)s.factor_rebuilds(),
      (unsigned long long)s.evidence_bytes(), (unsigned long long)s.evidence_refused_points());
  for (const gpmap::v1::QuarantinedScan& entry : s.recent_quarantined()) {
    std::printf("quarantined %s %llu %s\n", entry.source_id().c_str(),
                (unsigned long long)entry.seq(), entry.reason().c_str());
  }
  return 0;
}

int Hyperparameters(MapClient& client, const std::vector<std::string>& arguments) {
  const std::string action = arguments.empty() ? "get" : arguments[0];
  absl::StatusOr<gpmap::v1::Hyperparameters> current = client.GetHyperparameters();
  if (action == "get") {
    if (arguments.size() > 1) return Usage("hyperparameters", "get takes no arguments");
    if (!current.ok()) return Fail("hyperparameters", current.status());
    PrintHyperparameters(*current);
    return 0;
  }
  if (action != "set") return Usage("hyperparameters", "expected get or set, got " + action);
  if (arguments.size() < 2) return Usage("hyperparameters", "set needs NAME=VALUE arguments");
  if (!current.ok()) return Fail("hyperparameters", current.status());
  gpmap::v1::Hyperparameters wanted = *current;
  for (size_t i = 1; i < arguments.size(); ++i) {
    const size_t equals = arguments[i].find('=');
    char* end = nullptr;
    const std::string name = arguments[i].substr(0, equals);
    const std::string text = equals == std::string::npos ? "" : arguments[i].substr(equals + 1);
    const double value = std::strtod(text.c_str(), &end);
    if (equals == std::string::npos || text.empty() || *end != '\0') {
      return Usage("hyperparameters", "expected NAME=VALUE, got " + arguments[i]);
    }
    if (name == "alpha") {
      wanted.set_alpha(value);
    } else if (name == "beta") {
      wanted.set_beta(value);
    } else if (name == "evidence_weight" && wanted.has_evidence_weight()) {
      wanted.set_evidence_weight(value);  // gpmapd checks it is in [0, 1]
    } else if (wanted.gp().count(name) || wanted.gp().count("log_" + name)) {
      if (!(value > 0.0) || !std::isfinite(value)) {
        return Usage("hyperparameters",
                     name + " must be positive and finite (lengths in metres, variances)");
      }
      (*wanted.mutable_gp())[wanted.gp().count(name) ? name : "log_" + name] = std::log(value);
    } else {
      std::string known =
          wanted.has_evidence_weight() ? "alpha, beta, evidence_weight" : "alpha, beta";
      for (const auto& [key, unused] : wanted.gp())
        known += ", " + gpmap::tools::ReadableHyperparameterName(key);
      return Usage("hyperparameters",
                   "unknown hyperparameter " + name + " (the map has " + known + ")");
    }
  }
  absl::StatusOr<gpmap::v1::Hyperparameters> set = client.SetHyperparameters(wanted);
  if (!set.ok()) return Fail("hyperparameters", set.status());
  PrintHyperparameters(*set);
  return 0;
}

// How to reach gpmapd: address, per-call timeout, TLS files and the token.
struct Connection {
  std::string server =
      std::getenv("GPMAP_SERVER") ? std::getenv("GPMAP_SERVER") : "127.0.0.1:50051";
  double timeout = 30.0;
  gpmap::client::TlsFiles tls;
  std::string token_file;
  std::string map_id = std::getenv("GPMAP_MAP") ? std::getenv("GPMAP_MAP") : "";
};

void AddConnectionOptions(CLI::App& app, Connection* c) {
  app.add_option("--server", c->server,
                 "gpmapd's host:port (default $GPMAP_SERVER or 127.0.0.1:50051)");
  app.add_option("--timeout", c->timeout,
                 "seconds per call attempt; push: without an acknowledgement")
      ->check(CLI::PositiveNumber);
  auto* tls_ca = app.add_option("--tls-ca", c->tls.ca_file,
                                "TLS: the CA certificate (PEM) that signed gpmapd's")
                     ->check(CLI::ExistingFile);
  auto* tls_cert =
      app.add_option("--tls-cert", c->tls.cert_file, "mutual TLS: this client's certificate (PEM)")
          ->check(CLI::ExistingFile)
          ->needs(tls_ca);
  auto* tls_key =
      app.add_option("--tls-key", c->tls.key_file, "mutual TLS: this client's private key (PEM)")
          ->check(CLI::ExistingFile)
          ->needs(tls_ca);
  tls_cert->needs(tls_key);
  tls_key->needs(tls_cert);
  app.add_option("--token-file", c->token_file,
                 "bearer token for gpmapd's auth (default: $GPMAP_TOKEN)")
      ->check(CLI::ExistingFile);
  app.add_option("--map", c->map_id,
                 "the map every command works on (default $GPMAP_MAP, else gpmapd's default map)");
}

// The client's options from the connection settings; a usage error as an exit code.
std::optional<int> ClientOptionsFrom(const Connection& c, gpmap::client::ClientOptions* options) {
  options->deadline_seconds = c.timeout;
  options->map_id = c.map_id;
  if (!c.tls.ca_file.empty()) {
    absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> credentials =
        gpmap::client::ChannelCredentialsFor(c.tls);
    if (!credentials.ok()) return Usage("tls", std::string(credentials.status().message()));
    options->credentials = *credentials;
  }
  if (!c.token_file.empty()) {
    absl::StatusOr<std::string> token = gpmap::client::ReadTokenFile(c.token_file);
    if (!token.ok()) return Usage("token", std::string(token.status().message()));
    options->token = *token;
  } else if (const char* token = std::getenv("GPMAP_TOKEN"); token != nullptr) {
    options->token = token;
  }
  return std::nullopt;
}

// Every subcommand's settings, filled by the command line.
struct Commands {
  CLI::App *health, *push, *train, *query, *path, *frontiers, *grid, *watch, *stats, *snapshot,
      *reset, *hyper, *maps;
  std::vector<std::string> maps_arguments;
  long updates = 0;
  double interval = 0.0;
  PushSource source;
  double rate = 0.0;
  long max_scans = 0;
  bool from_tf = false;
  bool wait = false;
  int sample_size = 0, max_evaluations = 0;
  std::string optimizer;
  double train_timeout = 3600.0;
  std::string points_path, out_path, paths_path;
  double spacing = 0.05;
  int max_points = 50000;
  bool with_classes = false, with_gradients = false;
  std::string bbox, grid_out, variance_out, frontiers_png;
  int min_cells = 1;
  double resolution = 0.1, occupied_threshold = 0.7, free_threshold = 0.3;
  bool yes = false;
  std::vector<std::string> hyper_arguments;
};

void AddPush(CLI::App& app, Commands* c) {
  c->push = app.add_subcommand(
      "push", "stream a CARMEN log's or a rosbag's scans (resends after reconnects)");
  CLI::App* push = c->push;
  PushSource& source = c->source;
  auto* log_option = push->add_option("--log", source.log, "CARMEN log (.log or .log.gz)")
                         ->check(CLI::ExistingFile);
  auto* bag_option =
      push->add_option("--bag", source.bag, "rosbag with sensor_msgs/LaserScan messages")
          ->check(CLI::ExistingFile);
  log_option->excludes(bag_option);
  push->add_option("--topic", source.topic, "--bag: the LaserScan topic (default /scan)")
      ->needs(bag_option);
  auto* tf_flag = push->add_flag("--tf", c->from_tf,
                                 "--bag: poses from the bag's /tf and /tf_static (the default)")
                      ->needs(bag_option);
  push->add_option("--odom", source.odometry_topic,
                   "--bag: poses from this nav_msgs/Odometry topic instead")
      ->needs(bag_option)
      ->excludes(tf_flag);
  push->add_option("--fixed-frame", source.fixed_frame,
                   "--bag: the map frame of the poses (default map)")
      ->needs(bag_option);
  push->add_option("--source-id", source.source_id, "the robot's source_id (default robot)");
  push->add_option("--rate", c->rate, "scans per second; 0 = as fast as the server takes them")
      ->check(CLI::NonNegativeNumber);
  push->add_option("--max-scans", c->max_scans, "push only the first N scans")
      ->check(CLI::NonNegativeNumber);
}

void AddQueries(CLI::App& app, Commands* c) {
  c->query = app.add_subcommand("query", "occupancy at points: lines 'x y' in, 'p mean var' out");
  c->query->add_option("--points", c->points_path, "input file")->required();
  c->query->add_option("--out", c->out_path, "output file")->required();
  c->query->add_option("--batch", c->max_points, "points per request")->check(CLI::PositiveNumber);
  c->query->add_flag("--gradient", c->with_gradients,
                     "also dmean/dx dmean/dy dp/dx dp/dy after 'p mean var' (analytic)");
  c->query->add_flag(
      "--classes", c->with_classes,
      "also P(class c | occupied) for c = 1..N after 'p mean var' (maps with map.classes)");
  c->path =
      app.add_subcommand("path",
                         "path checks: lines 'x0 y0 x1 y1 ...' in; 'max_p x_first y_first' and "
                         "'mean variance p_free' per segment out");
  c->path->add_option("--paths", c->paths_path, "input file")->required();
  c->path->add_option("--out", c->out_path, "output file")->required();
  c->path->add_option("--spacing", c->spacing, "metres between samples along each segment")
      ->check(CLI::PositiveNumber);
  c->frontiers = app.add_subcommand(
      "frontiers", "frontiers for exploration: one per line, 'x y cells gain' (bits)");
  c->frontiers->add_option("--bbox", c->bbox, "X0,Y0,X1,Y1 in metres (default: the map's bounds)");
  c->frontiers->add_option("--resolution", c->resolution, "metres per cell")
      ->check(CLI::PositiveNumber);
  c->frontiers->add_option("--out", c->out_path, "output file")->required();
  c->frontiers->add_option("--png", c->frontiers_png, "also the map with the frontiers in yellow");
  c->frontiers->add_option("--min-cells", c->min_cells, "leave out smaller frontiers")
      ->check(CLI::PositiveNumber);
  c->grid = app.add_subcommand(
      "grid", "write the map over a box as PNG (classes) or PGM + map_server YAML");
  CLI::App* grid = c->grid;
  grid->add_option("--bbox", c->bbox, "X0,Y0,X1,Y1 in metres (default: the map's bounds)");
  grid->add_option("--resolution", c->resolution, "metres per cell")->check(CLI::PositiveNumber);
  grid->add_option("--out", c->grid_out, "FILE.png or FILE.pgm (FILE.yaml is written beside a PGM)")
      ->required();
  grid->add_option("--variance-out", c->variance_out, "also a PNG of the latent variance");
  grid->add_option("--occupied-threshold", c->occupied_threshold,
                   "p at or above: occupied (picture, YAML)");
  grid->add_option("--free-threshold", c->free_threshold, "p at or below: free (picture, YAML)");
  c->watch = app.add_subcommand(
      "watch", "live updates of a box: FILE.pgm + YAML (or FILE.png) rewritten after each one");
  CLI::App* watch = c->watch;
  watch->add_option("--bbox", c->bbox, "X0,Y0,X1,Y1 in metres (default: the map's bounds now)");
  watch->add_option("--resolution", c->resolution, "metres per cell")->check(CLI::PositiveNumber);
  watch->add_option("--out", c->grid_out, "FILE.pgm (FILE.yaml beside it) or FILE.png")->required();
  watch->add_option("--updates", c->updates, "exit after N updates (default: run until stopped)")
      ->check(CLI::NonNegativeNumber);
  watch->add_option("--interval", c->interval, "seconds between updates, at least (default 0)")
      ->check(CLI::Range(0.0, 3600.0));
  watch->add_option("--occupied-threshold", c->occupied_threshold,
                    "p at or above: occupied (picture, YAML)");
  watch->add_option("--free-threshold", c->free_threshold, "p at or below: free (picture, YAML)");
}

void AddTrain(CLI::App& app, Commands* c) {
  c->train = app.add_subcommand("train", "start hyperparameter training");
  c->train->add_flag("--wait", c->wait, "wait for it and print the learned hyperparameters");
  c->train->add_option("--sample-size", c->sample_size,
                       "observations sampled (default: the server's)");
  c->train->add_option(
      "--optimizer", c->optimizer,
      "one of " + gpmap::EnumChoices<gpmap::OptimizerAlgorithm>(gpmap::kOptimizerAlgorithmNames));
  c->train->add_option("--max-evaluations", c->max_evaluations,
                       "objective evaluations per optimisation");
  c->train->add_option("--wait-timeout", c->train_timeout,
                       "give up waiting after this many seconds");
}

void AddAdministration(CLI::App& app, Commands* c) {
  c->stats = app.add_subcommand("stats", "counters, queue depth, memory");
  c->snapshot = app.add_subcommand("snapshot", "write a snapshot of the map now");
  c->reset = app.add_subcommand("reset", "drop every observation and stored scan");
  c->reset->add_flag("--yes", c->yes, "confirm");
  c->hyper = app.add_subcommand(
      "hyperparameters", "get, or set NAME=VALUE ... (lengths in metres and variances, not logs)");
  c->hyper->add_option("arguments", c->hyper_arguments, "get | set NAME=VALUE ...");
  c->maps =
      app.add_subcommand("maps", "list the maps (default), or create NAME, delete NAME --yes");
  c->maps->add_option("arguments", c->maps_arguments, "[list] | create NAME | delete NAME");
  c->maps->add_flag("--yes", c->yes, "confirm a delete");
}

int Health(const Connection& connection, gpmap::client::ClientOptions options) {
  // One attempt: a health check answers now, not after retries.
  options.max_attempts = 1;
  MapClient once(connection.server, options);
  absl::StatusOr<bool> serving = once.Health();
  if (!serving.ok()) return Fail("health", serving.status());
  std::printf("%s\n", *serving ? "SERVING" : "NOT_SERVING");
  return *serving ? 0 : kServerError;
}

int Snapshot(MapClient& client) {
  absl::StatusOr<gpmap::v1::SnapshotResponse> written = client.Snapshot();
  if (!written.ok()) return Fail("snapshot", written.status());
  std::printf("%s %llu bytes %.3f s\n", written->path().c_str(),
              static_cast<unsigned long long>(written->bytes()), written->seconds());
  return 0;
}

// maps [list]: one line per map, "map_id scans observations submaps"; create NAME; delete NAME.
int Maps(MapClient& client, const std::vector<std::string>& arguments, bool yes) {
  const std::string verb = arguments.empty() ? "list" : arguments[0];
  if (verb == "list" && arguments.size() <= 1) {
    absl::StatusOr<gpmap::v1::ListMapsResponse> maps = client.ListMaps();
    if (!maps.ok()) return Fail("maps", maps.status());
    for (const gpmap::v1::MapInfo& map : maps->maps()) {
      std::printf("%s %llu %llu %u\n", map.map_id().c_str(),
                  static_cast<unsigned long long>(map.scans()),
                  static_cast<unsigned long long>(map.observations()), map.submaps());
    }
    return 0;
  }
  if ((verb != "create" && verb != "delete") || arguments.size() != 2)
    return Usage("maps", "give nothing or list, create NAME, or delete NAME --yes");
  if (verb == "create") {
    if (absl::Status status = client.CreateMap(arguments[1]); !status.ok())
      return Fail("maps", status);
    std::printf("created %s\n", arguments[1].c_str());
    return 0;
  }
  if (!yes)
    return Usage("maps", "this drops every scan and snapshot of " + arguments[1] + "; add --yes");
  if (absl::Status status = client.DeleteMap(arguments[1]); !status.ok())
    return Fail("maps", status);
  std::printf("deleted %s\n", arguments[1].c_str());
  return 0;
}

int Reset(MapClient& client, bool yes) {
  if (!yes) return Usage("reset", "this drops every observation and stored scan; add --yes");
  absl::Status status = client.Reset();
  if (!status.ok()) return Fail("reset", status);
  std::printf("reset\n");
  return 0;
}

int Dispatch(const Commands& c, const Connection& connection,
             const gpmap::client::ClientOptions& options) {
  if (c.health->parsed()) return Health(connection, options);
  MapClient client(connection.server, options);
  if (c.push->parsed()) {
    if (c.source.log.empty() && c.source.bag.empty())
      return Usage("push", "give --log FILE or --bag FILE");
    return Push(client, c.source, c.rate, c.max_scans, connection.timeout);
  }
  if (c.train->parsed())
    return Train(client, c.wait, c.sample_size, c.optimizer, c.max_evaluations, c.train_timeout);
  if (c.query->parsed())
    return Query(client, c.points_path, c.out_path, c.max_points, c.with_gradients, c.with_classes);
  if (c.path->parsed()) return Paths(client, c.paths_path, c.out_path, c.spacing);
  if (c.frontiers->parsed()) {
    return Frontiers(client, c.bbox, c.resolution, c.min_cells, c.out_path, c.frontiers_png);
  }
  if (c.grid->parsed()) {
    return Grid(client, c.bbox, c.resolution, c.grid_out, c.variance_out, c.occupied_threshold,
                c.free_threshold);
  }
  if (c.watch->parsed()) {
    return Watch(client, c.bbox, c.resolution, c.grid_out, c.updates, c.interval,
                 connection.timeout, c.occupied_threshold, c.free_threshold);
  }
  if (c.stats->parsed()) return Stats(client);
  if (c.snapshot->parsed()) return Snapshot(client);
  if (c.reset->parsed()) return Reset(client, c.yes);
  if (c.hyper->parsed()) return Hyperparameters(client, c.hyper_arguments);
  if (c.maps->parsed()) return Maps(client, c.maps_arguments, c.yes);
  return kUsage;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"gpmapctl: talk to a gpmapd map server"};
  app.require_subcommand(1);
  Connection connection;
  AddConnectionOptions(app, &connection);
  app.footer(
      "Exit codes: 0 success, 1 server error or not serving, 2 usage or input file, 3 server "
      "unreachable.");
  Commands commands;
  commands.health =
      app.add_subcommand("health", "print SERVING or NOT_SERVING (exit 1 if not serving)");
  AddPush(app, &commands);
  AddTrain(app, &commands);
  AddQueries(app, &commands);
  AddAdministration(app, &commands);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    return app.exit(error) == 0 ? 0 : kUsage;
  }
  gpmap::client::ClientOptions options;
  if (std::optional<int> exit_code = ClientOptionsFrom(connection, &options)) return *exit_code;
  return Dispatch(commands, connection, options);
}
