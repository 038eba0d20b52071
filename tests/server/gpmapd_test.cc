// gpmapd end to end, as a real process on 127.0.0.1 (port 0), driven through gpmapctl and
// libgpmap_client: a real log pushed with gpmapctl answers as gpmap-replay does; bad input of
// every kind gets its code and leaves the map alone; kill -9 mid-stream loses no acknowledged
// scan and the resending stream doubles none; the restarted map answers as before; concurrent
// pushers, queriers and a training run; SIGTERM while streaming; health, metrics, reflection.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <thread>

#include "conversions.h"
#include "daemon_process.h"
#include "gpmap/sim/simulator.h"
#include "gpmap_client.h"
#include "grpc/reflection/v1alpha/reflection.grpc.pb.h"
#include "temporary_directory.h"
#include "tools/run_tool.h"
#include "wait_serving.h"

namespace gpmap {
namespace {

using client::MapClient;
using testing::DaemonProcess;
using testing::RunTool;

const std::string kIntelLog = std::string(GPMAP_SHARED_DATA_DIR) + "/intel.gfs.log.gz";

std::vector<v1::LaserScan> SimulatedScans(const std::string& source, int poses,
                                          std::uint64_t seed) {
  SimulatedLaser laser;
  laser.beams = 180;
  std::vector<LaserScan> scans =
      SimulateScans(SimulatedWorld::ThesisRoom(), ThesisTrajectory(poses), laser, seed);
  std::vector<v1::LaserScan> wire(scans.size());
  for (size_t i = 0; i < scans.size(); ++i) {
    scans[i].source_id = source;
    scans[i].seq = i;
    server::ToProto(scans[i], &wire[i]);
  }
  return wire;
}

v1::QueryGridRequest RoomGrid() {
  v1::QueryGridRequest request;
  request.mutable_grid()->set_min_x(-0.5);
  request.mutable_grid()->set_min_y(-0.5);
  request.mutable_grid()->set_resolution(0.1);
  request.mutable_grid()->set_width(120);
  request.mutable_grid()->set_height(120);
  request.set_with_variance(true);
  return request;
}

std::vector<double> ReadColumns(const std::string& path, int column) {
  std::ifstream in(path);
  std::vector<double> values;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream fields(line);
    double v[3];
    if (fields >> v[0] >> v[1] >> v[2]) values.push_back(v[column]);
  }
  return values;
}

class GpmapdTest : public ::testing::Test {
 protected:
  void WriteConfig(const std::string& text) {
    std::ofstream(directory_.File("gpmapd.yaml")) << text;
  }
  // Starts gpmapd and, unless told not to, waits until it is SERVING (it writes its port file
  // before it has recovered its map, and answers UNAVAILABLE until then).
  std::unique_ptr<DaemonProcess> StartDaemon(int port = 0, bool with_config = false,
                                             bool wait_serving = true) {
    // The map keeps its hyperparameters unless a test trains it (self-training has its own
    // test in map_service_test.cc).
    std::vector<std::string> extra = {"--no-train"};
    if (with_config) extra.insert(extra.end(), {"--config", directory_.File("gpmapd.yaml")});
    auto daemon = std::make_unique<DaemonProcess>(directory_.path(), extra);
    std::string error;
    EXPECT_TRUE(daemon->Start(port, &error)) << error;
    if (wait_serving && daemon->port() > 0) {
      MapClient probe(daemon->address(), {.deadline_seconds = 5, .max_attempts = 1});
      WaitServing(probe);
    }
    return daemon;
  }
  // Waits until gpmapd reports SERVING.
  static void WaitServing(MapClient& client) {
    ASSERT_TRUE(testing::WaitServing(client)) << "gpmapd never became SERVING";
  }

  testing::TemporaryDirectory directory_{"gpmapd_test"};
};

TEST_F(GpmapdTest, PushedLogAnswersAsGpmapReplay) {
  if (!std::filesystem::exists(kIntelLog)) GTEST_SKIP() << kIntelLog << " not found";
  auto daemon = StartDaemon();
  const std::string server = "--server " + daemon->address() + " ";
  auto push = RunTool(GPMAPCTL_BINARY, server + "push --log " + kIntelLog + " --max-scans 300");
  ASSERT_EQ(push.exit_code, 0) << push.output;
  EXPECT_NE(push.output.find("pushed 300 scans"), std::string::npos) << push.output;
  EXPECT_NE(push.output.find("300 acknowledged"), std::string::npos) << push.output;
  // Points along the robot's path and off it.
  const std::string points = directory_.File("points.txt");
  {
    std::ofstream out(points);
    for (int i = 0; i < 400; ++i) out << -12.0 + 0.061 * i << " " << -5.0 + 0.037 * i << "\n";
  }
  auto query = RunTool(GPMAPCTL_BINARY, server + "query --points " + points + " --out " +
                                            directory_.File("daemon.txt"));
  ASSERT_EQ(query.exit_code, 0) << query.output;
  auto replay = RunTool(GPMAP_REPLAY_BINARY,
                        "--log " + kIntelLog + " --no-train --max-scans 300 --query-points " +
                            points + " --out " + directory_.File("replay.txt"));
  ASSERT_EQ(replay.exit_code, 0) << replay.output;
  const std::vector<double> daemon_p = ReadColumns(directory_.File("daemon.txt"), 0);
  const std::vector<double> replay_p = ReadColumns(directory_.File("replay.txt"), 0);
  ASSERT_EQ(daemon_p.size(), 400u);
  ASSERT_EQ(replay_p.size(), 400u);
  // Both round angles, range limits and readings to float, as the wire does, and insert in
  // the same order: the same map, to the 9 digits printed. (They differed by up to 3e-5 while
  // gpmap-replay's rounding was compiled away; RoundToWirePrecision in laser_scan.h.)
  const std::vector<double> daemon_mean = ReadColumns(directory_.File("daemon.txt"), 1);
  const std::vector<double> replay_mean = ReadColumns(directory_.File("replay.txt"), 1);
  for (size_t i = 0; i < daemon_p.size(); ++i) {
    EXPECT_NEAR(daemon_p[i], replay_p[i], 1e-9) << i;
    EXPECT_NEAR(daemon_mean[i], replay_mean[i], 1e-9 * std::max(1.0, std::abs(replay_mean[i])))
        << i;
  }

  auto png = RunTool(GPMAPCTL_BINARY,
                     server + "grid --resolution 0.1 --out " + directory_.File("map.png"));
  ASSERT_EQ(png.exit_code, 0) << png.output;
  EXPECT_GT(std::filesystem::file_size(directory_.File("map.png")), 1000u);
  auto pgm = RunTool(GPMAPCTL_BINARY, server + "grid --bbox -5,-5,5,5 --resolution 0.1 --out " +
                                          directory_.File("map.pgm"));
  ASSERT_EQ(pgm.exit_code, 0) << pgm.output;
  EXPECT_NE(pgm.output.find("100 x 100 cells"), std::string::npos) << pgm.output;
  std::ifstream yaml(directory_.File("map.yaml"));
  std::stringstream yaml_text;
  yaml_text << yaml.rdbuf();
  EXPECT_NE(yaml_text.str().find("image: map.pgm"), std::string::npos) << yaml_text.str();
  auto stats = RunTool(GPMAPCTL_BINARY, server + "stats");
  ASSERT_EQ(stats.exit_code, 0);
  EXPECT_NE(stats.output.find("scans 300\n"), std::string::npos) << stats.output;
  const size_t at = stats.output.find("\nobservations ");
  ASSERT_NE(at, std::string::npos);
  const double kept_by_daemon = std::stod(stats.output.substr(at + 14));
  const size_t json_at = replay.output.find("\"observations_kept\":");
  ASSERT_NE(json_at, std::string::npos);
  const double kept_by_replay = std::stod(replay.output.substr(json_at + 20));
  EXPECT_EQ(kept_by_daemon, kept_by_replay);
  // The held-out calibration ran alike in both: as many records, the same log loss.
  auto field = [](const std::string& text, const std::string& key) {
    const size_t found = text.find(key);
    return found == std::string::npos ? -1.0 : std::stod(text.substr(found + key.size()));
  };
  const double records = field(stats.output, "\nheld_out_records ");
  EXPECT_GT(records, 1000.0) << stats.output;
  EXPECT_EQ(records, field(replay.output, "\"held_out_records\":"));
  const double log_loss = field(stats.output, "\nheld_out_log_loss ");
  EXPECT_GT(log_loss, 0.0);
  EXPECT_LT(log_loss, 0.5);  // far better than a coin (0.693)
  EXPECT_NEAR(log_loss, field(replay.output, "\"held_out_log_loss\":"), 1e-4);
}

TEST_F(GpmapdTest, BadInputGetsItsCodeAndLeavesTheMapUnchanged) {
  auto daemon = StartDaemon();
  MapClient client(daemon->address(), {.deadline_seconds = 10, .max_attempts = 1});
  const std::vector<v1::LaserScan> scans = SimulatedScans("robot", 5, 1);
  ASSERT_TRUE(client.PushScan(scans[0]).ok());
  const absl::StatusOr<v1::Stats> before = client.GetStats();
  ASSERT_TRUE(before.ok());
  auto expect_invalid = [&](v1::LaserScan scan, const std::string& words) {
    absl::StatusOr<v1::PushScanResponse> pushed = client.PushScan(scan);
    EXPECT_EQ(pushed.status().code(), absl::StatusCode::kInvalidArgument) << words;
    EXPECT_NE(pushed.status().message().find(words), std::string::npos)
        << pushed.status().message();
  };
  v1::LaserScan scan = scans[1];
  scan.mutable_pose()->set_theta(std::nan(""));
  expect_invalid(scan, "pose must be finite");
  scan = scans[1];
  scan.clear_ranges();
  expect_invalid(scan, "no ranges");
  scan = scans[1];
  scan.set_ranges(7, -0.5f);
  expect_invalid(scan, "range 7 is negative");
  scan = scans[1];
  scan.set_angle_increment(0.0f);
  expect_invalid(scan, "angle_increment");
  scan = scans[1];
  scan.set_range_max(0.0f);
  expect_invalid(scan, "range_max");
  scan = scans[1];
  scan.clear_source_id();
  expect_invalid(scan, "source_id");
  scan = scans[1];
  for (int i = 0; i < 100'001; ++i) scan.add_ranges(1.0f);
  expect_invalid(scan, "at most 100000");
  // A stream with a bad scan in the middle: the scans before it are kept, the call fails.
  {
    auto stream = client.OpenScanStream({.give_up_seconds = 5});
    ASSERT_TRUE(stream->Write(scans[1]).ok());
    v1::LaserScan bad = scans[2];
    bad.mutable_pose()->set_x(INFINITY);
    ASSERT_TRUE(stream->Write(bad).ok());
    const absl::Status finished = stream->Finish();
    EXPECT_EQ(finished.code(), absl::StatusCode::kInvalidArgument) << finished;
    EXPECT_EQ(stream->acknowledged(), 1u);
  }
  // Queries: a grid past the cell limit, NaN points, too many points.
  v1::QueryGridRequest huge = RoomGrid();
  huge.mutable_grid()->set_resolution(0.001);
  huge.mutable_grid()->set_width(100'000);
  huge.mutable_grid()->set_height(100'000);
  EXPECT_EQ(client.QueryGrid(huge).status().code(), absl::StatusCode::kInvalidArgument);
  v1::QueryGridRequest zero = RoomGrid();
  zero.mutable_grid()->set_resolution(0.0);
  EXPECT_EQ(client.QueryGrid(zero).status().code(), absl::StatusCode::kInvalidArgument);
  v1::QueryPointsRequest nan_point;
  nan_point.add_points()->set_x(std::nan(""));
  EXPECT_EQ(client.QueryPoints(nan_point).status().code(), absl::StatusCode::kInvalidArgument);
  v1::QueryPointsRequest many;
  for (int i = 0; i < 100'001; ++i) many.add_points();
  EXPECT_EQ(client.QueryPoints(many).status().code(), absl::StatusCode::kInvalidArgument);
  // Hyperparameters, training and reset.
  v1::Hyperparameters unknown;
  (*unknown.mutable_gp())["nonsense"] = 1.0;
  EXPECT_EQ(client.SetHyperparameters(unknown).status().code(), absl::StatusCode::kInvalidArgument);
  absl::StatusOr<v1::Hyperparameters> current = client.GetHyperparameters();
  ASSERT_TRUE(current.ok());
  v1::Hyperparameters negative_alpha = *current;
  negative_alpha.set_alpha(-1.0);
  EXPECT_EQ(client.SetHyperparameters(negative_alpha).status().code(),
            absl::StatusCode::kInvalidArgument);
  v1::StartTrainingRequest bad_optimizer;
  bad_optimizer.set_optimizer("newton");
  EXPECT_EQ(client.StartTraining(bad_optimizer).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(client.GetTraining(42).status().code(), absl::StatusCode::kNotFound);
  v1::ResetRequest unconfirmed;
  v1::ResetResponse reset;
  grpc::ClientContext context;
  EXPECT_EQ(client.stub().Reset(&context, unconfirmed, &reset).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
  auto usage = RunTool(GPMAPCTL_BINARY, "--server " + daemon->address() + " reset");
  EXPECT_EQ(usage.exit_code, 2) << usage.output;
  auto missing = RunTool(GPMAPCTL_BINARY,
                         "--server " + daemon->address() + " query --points /nonexistent --out x");
  EXPECT_EQ(missing.exit_code, 2) << missing.output;

  // The map is as it was (plus the one good scan of the stream), and the daemon still serves.
  const absl::StatusOr<v1::Stats> after = client.GetStats();
  ASSERT_TRUE(after.ok());
  EXPECT_EQ(after->scans(), before->scans() + 1);
  EXPECT_EQ(client.GetHyperparameters()->alpha(), current->alpha());
  ASSERT_TRUE(client.PushScan(scans[3]).ok());
  EXPECT_EQ(client.GetStats()->scans(), before->scans() + 2);
}

// kill -9 while a robot streams; gpmapd restarts on the same port; the stream reconnects and
// resends what was not acknowledged. Every acknowledged scan survived (otherwise the map would
// miss it: the stream does not send it again) and none is doubled.
TEST_F(GpmapdTest, KillNineMidStreamLosesNoAcknowledgedScanAndDoublesNone) {
  WriteConfig("server:\n  snapshot_interval_seconds: 0\n  snapshot_every_scans: 0\n");
  auto daemon = StartDaemon(0, true);
  const int port = daemon->port();
  MapClient client(daemon->address());
  const std::vector<v1::LaserScan> scans = SimulatedScans("robot", 700, 2);
  auto stream = client.OpenScanStream({.max_unacknowledged = 64, .give_up_seconds = 60});
  std::atomic<bool> killed{false};
  std::uint64_t acknowledged_at_kill = 0;
  std::unique_ptr<DaemonProcess> restarted;
  bool probed_while_replaying = false;
  std::thread killer([&] {
    while (stream->acknowledged() < 300) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    daemon->KillNow();
    acknowledged_at_kill = stream->acknowledged();
    killed = true;
    // Restart on the same port: NOT_SERVING and UNAVAILABLE while the store replays.
    restarted = StartDaemon(port, true, /*wait_serving=*/false);
    MapClient probe(restarted->address(), {.max_attempts = 1});
    absl::StatusOr<bool> serving = probe.Health();
    if (serving.ok() && !*serving) {
      probed_while_replaying = true;
      EXPECT_EQ(probe.GetStats().status().code(), absl::StatusCode::kUnavailable);
    }
  });
  absl::Status written;
  for (const v1::LaserScan& scan : scans) {
    if (written = stream->Write(scan); !written.ok()) break;
  }
  killer.join();
  ASSERT_TRUE(written.ok()) << written;
  ASSERT_TRUE(killed);
  EXPECT_GE(acknowledged_at_kill, 300u);
  EXPECT_LT(acknowledged_at_kill, scans.size());
  ASSERT_NE(restarted, nullptr);
  if (!probed_while_replaying)
    std::printf("note: the replay ended before the first health check\n");
  MapClient probe(restarted->address());
  WaitServing(probe);
  ASSERT_TRUE(stream->Finish().ok());
  EXPECT_GE(stream->reconnects(), 1);
  EXPECT_EQ(stream->acknowledged(), scans.size());
  const absl::StatusOr<v1::Stats> stats = probe.GetStats();
  ASSERT_TRUE(stats.ok());
  EXPECT_EQ(stats->scans(), scans.size());
  EXPECT_GE(stats->recovered_scans(), acknowledged_at_kill);
  // Everything resent once more: all recognised.
  auto again = probe.OpenScanStream();
  for (const v1::LaserScan& scan : scans) ASSERT_TRUE(again->Write(scan).ok());
  ASSERT_TRUE(again->Finish().ok());
  EXPECT_EQ(again->duplicates(), scans.size());
  EXPECT_EQ(probe.GetStats()->scans(), scans.size());
  EXPECT_NE(restarted->Log().find("replaying"), std::string::npos);
}

TEST_F(GpmapdTest, RestartedAfterKillNineAnswersAsBefore) {
  WriteConfig("server:\n  snapshot_every_scans: 100\n");
  auto daemon = StartDaemon(0, true);
  MapClient client(daemon->address());
  const std::vector<v1::LaserScan> scans = SimulatedScans("robot", 250, 3);
  auto stream = client.OpenScanStream();
  for (const v1::LaserScan& scan : scans) ASSERT_TRUE(stream->Write(scan).ok());
  ASSERT_TRUE(stream->Finish().ok());
  // Let the periodic snapshot (every 100 scans, checked each second) happen, so that recovery
  // is a snapshot plus a replay.
  for (int i = 0; i < 100 && client.GetStats()->snapshots() == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  const absl::StatusOr<client::Grid> before = client.QueryGrid(RoomGrid());
  ASSERT_TRUE(before.ok());
  const std::uint64_t snapshots = client.GetStats()->snapshots();
  daemon->KillNow();
  auto restarted = StartDaemon(0, true);
  MapClient again(restarted->address());
  WaitServing(again);
  const absl::StatusOr<client::Grid> after = again.QueryGrid(RoomGrid());
  ASSERT_TRUE(after.ok());
  ASSERT_EQ(after->probability.size(), before->probability.size());
  double largest = 0.0;
  for (size_t i = 0; i < before->probability.size(); ++i) {
    largest = std::max(
        largest, static_cast<double>(std::abs(after->probability[i] - before->probability[i])));
    largest =
        std::max(largest, static_cast<double>(std::abs(after->variance[i] - before->variance[i])));
  }
  EXPECT_LT(largest, 1e-6);
  EXPECT_EQ(again.GetStats()->scans(), scans.size());
  if (snapshots > 0) {
    EXPECT_NE(restarted->Log().find("loaded snapshot"), std::string::npos);
  }
}

TEST_F(GpmapdTest, ConcurrentPushersQueriersAndTraining) {
  auto daemon = StartDaemon();
  MapClient client(daemon->address());
  std::atomic<int> failures{0};
  std::atomic<bool> pushing{true};
  std::vector<std::thread> pushers;
  for (int robot = 0; robot < 3; ++robot) {
    pushers.emplace_back([&, robot] {
      const std::vector<v1::LaserScan> scans =
          SimulatedScans("robot" + std::to_string(robot), 150, 10 + robot);
      auto stream = client.OpenScanStream({.max_unacknowledged = 32});
      for (const v1::LaserScan& scan : scans) {
        if (!stream->Write(scan).ok()) ++failures;
      }
      if (!stream->Finish().ok()) ++failures;
    });
  }
  std::atomic<int> queries{0};
  auto query_loop = [&] {
    v1::QueryPointsRequest request;
    for (int i = 0; i < 500; ++i) {
      v1::Point2D* point = request.add_points();
      point->set_x(0.02 * i);
      point->set_y(0.015 * i);
    }
    while (pushing) {
      if (!client.QueryPoints(request).ok()) ++failures;
      if (!client.QueryGrid(RoomGrid()).ok()) ++failures;
      queries += 2;
    }
  };
  std::thread querier1(query_loop), querier2(query_loop);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  v1::StartTrainingRequest training;
  training.set_max_evaluations(30);
  absl::StatusOr<v1::TrainingStatus> started = client.StartTraining(training);
  for (std::thread& pusher : pushers) pusher.join();
  ASSERT_TRUE(started.ok()) << started.status();
  absl::StatusOr<v1::TrainingStatus> trained = client.WaitForTraining(started->training_id(), 300);
  pushing = false;
  querier1.join();
  querier2.join();
  EXPECT_EQ(failures, 0);
  EXPECT_GT(queries, 4);
  ASSERT_TRUE(trained.ok());
  EXPECT_EQ(trained->state(), v1::TRAINING_STATE_SUCCEEDED) << trained->error();
  EXPECT_EQ(client.GetStats()->scans(), 450u);
  // Memory settles once ingestion ends: more queries do not grow it.
  auto rss = [&] { return client.GetStats()->resident_memory_bytes(); };
  for (int i = 0; i < 20; ++i) ASSERT_TRUE(client.QueryGrid(RoomGrid()).ok());
  const std::uint64_t settled = rss();
  for (int i = 0; i < 100; ++i) ASSERT_TRUE(client.QueryGrid(RoomGrid()).ok());
  EXPECT_LT(rss(), settled + settled / 10 + (16u << 20));
}

// SIGTERM while a robot streams: gpmapd drains and exits 0; everything acknowledged is in the
// final snapshot; the stream resends the rest to the next gpmapd.
TEST_F(GpmapdTest, SigtermWhileStreamingExitsCleanlyAndKeepsEverythingAcknowledged) {
  auto daemon = StartDaemon();
  const int port = daemon->port();
  MapClient client(daemon->address());
  const std::vector<v1::LaserScan> scans = SimulatedScans("robot", 500, 4);
  auto stream = client.OpenScanStream({.max_unacknowledged = 64, .give_up_seconds = 60});
  int exit_code = -2;
  std::uint64_t acknowledged_at_exit = 0;
  std::string first_log;
  std::unique_ptr<DaemonProcess> restarted;
  std::thread stopper([&] {
    while (stream->acknowledged() < 200) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    daemon->Signal(SIGTERM);
    exit_code = daemon->Wait(60);
    acknowledged_at_exit = stream->acknowledged();
    first_log = daemon->Log();
    restarted = StartDaemon(port);
  });
  absl::Status written;
  for (const v1::LaserScan& scan : scans) {
    if (written = stream->Write(scan); !written.ok()) break;
  }
  stopper.join();
  ASSERT_TRUE(written.ok()) << written;
  EXPECT_EQ(exit_code, 0) << first_log;
  EXPECT_NE(first_log.find("stopped cleanly"), std::string::npos) << first_log;
  EXPECT_LT(acknowledged_at_exit, scans.size());
  ASSERT_NE(restarted, nullptr);
  // The final snapshot holds every acknowledged scan: nothing needed replaying.
  MapClient again(restarted->address());
  WaitServing(again);
  const absl::StatusOr<v1::Stats> recovered = again.GetStats();
  ASSERT_TRUE(recovered.ok());
  EXPECT_GE(recovered->scans(), acknowledged_at_exit);
  EXPECT_EQ(recovered->recovered_scans(), 0u);
  ASSERT_TRUE(stream->Finish().ok());
  EXPECT_EQ(again.GetStats()->scans(), scans.size());
}

TEST_F(GpmapdTest, HealthMetricsReflectionAndExitCodes) {
  auto daemon = StartDaemon();
  const std::string server = "--server " + daemon->address() + " ";
  auto health = RunTool(GPMAPCTL_BINARY, server + "health");
  EXPECT_EQ(health.exit_code, 0) << health.output;
  EXPECT_EQ(health.output, "SERVING\n");
  MapClient client(daemon->address());
  ASSERT_TRUE(client.Health("gpmap.v1.MapService").ok());
  EXPECT_TRUE(*client.Health("gpmap.v1.MapService"));
  ASSERT_TRUE(client.GetStats().ok());
  v1::QueryPointsRequest nan_point;
  nan_point.add_points()->set_x(std::nan(""));
  EXPECT_FALSE(client.QueryPoints(nan_point).ok());
  const std::string metrics = testing::HttpGet(daemon->metrics_port(), "/metrics");
  EXPECT_NE(metrics.find("gpmap_grpc_server_handled_total{grpc_code=\"OK\",grpc_method=\"gpmap.v1."
                         "MapService/GetStats\"} 1"),
            std::string::npos)
      << metrics;
  EXPECT_NE(
      metrics.find(
          "grpc_code=\"INVALID_ARGUMENT\",grpc_method=\"gpmap.v1.MapService/QueryPoints\"} 1"),
      std::string::npos);
  EXPECT_NE(metrics.find("gpmap_grpc_server_handling_seconds_count{grpc_method=\"gpmap.v1."
                         "MapService/GetStats\"} 1"),
            std::string::npos);
  EXPECT_NE(metrics.find("gpmap_ready 1"), std::string::npos);
  EXPECT_NE(metrics.find("gpmap_maps 1"), std::string::npos);
  EXPECT_NE(metrics.find("gpmap_ingest_queue_capacity{map=\"default\"} 1024"), std::string::npos);
  EXPECT_NE(metrics.find("gpmap_held_out_records{map=\"default\"} 0"),
            std::string::npos);  // no scan yet
  EXPECT_NE(metrics.find("gpmap_held_out_log_loss{map=\"default\"} 0"), std::string::npos);
  EXPECT_NE(metrics.find("gpmap_resident_factors{map=\"default\"} 0"), std::string::npos);
  EXPECT_NE(metrics.find("gpmap_factor_evictions_total{map=\"default\"} 0"), std::string::npos);
  EXPECT_NE(metrics.find("gpmap_factor_rebuilds_total{map=\"default\"} 0"), std::string::npos);
  EXPECT_NE(metrics.find("gpmap_evidence_bytes{map=\"default\"} 0"), std::string::npos);
  // Reflection lists the services.
  auto channel = grpc::CreateChannel(daemon->address(), grpc::InsecureChannelCredentials());
  auto reflection = grpc::reflection::v1alpha::ServerReflection::NewStub(channel);
  grpc::ClientContext context;
  auto exchange = reflection->ServerReflectionInfo(&context);
  grpc::reflection::v1alpha::ServerReflectionRequest request;
  request.set_list_services("");
  ASSERT_TRUE(exchange->Write(request));
  exchange->WritesDone();
  grpc::reflection::v1alpha::ServerReflectionResponse response;
  ASSERT_TRUE(exchange->Read(&response));
  std::vector<std::string> services;
  for (const auto& service : response.list_services_response().service())
    services.push_back(service.name());
  EXPECT_NE(std::find(services.begin(), services.end(), "gpmap.v1.MapService"), services.end());
  EXPECT_NE(std::find(services.begin(), services.end(), "grpc.health.v1.Health"), services.end());
  while (exchange->Read(&response)) {
  }
  EXPECT_TRUE(exchange->Finish().ok());
  // Snapshot and hyperparameters through gpmapctl.
  auto snapshot = RunTool(GPMAPCTL_BINARY, server + "snapshot");
  EXPECT_EQ(snapshot.exit_code, 0) << snapshot.output;
  EXPECT_NE(snapshot.output.find("snapshots/map-"), std::string::npos) << snapshot.output;
  auto set = RunTool(GPMAPCTL_BINARY, server + "hyperparameters set alpha=4.5 beta=-0.25");
  EXPECT_EQ(set.exit_code, 0) << set.output;
  auto get = RunTool(GPMAPCTL_BINARY, server + "hyperparameters get");
  EXPECT_NE(get.output.find("alpha 4.5\nbeta -0.25\n"), std::string::npos) << get.output;
  auto wrong = RunTool(GPMAPCTL_BINARY, server + "hyperparameters set gamma=1");
  EXPECT_EQ(wrong.exit_code, 2) << wrong.output;
  // Lengths and variances as a person reads them (the thesis kernel's 1.1524 m), not their logs;
  // set takes them the same way (issue 13).
  auto value = [](const std::string& output, const std::string& name) {
    const size_t at = ("\n" + output).find("\n" + name + " ");
    return at == std::string::npos ? std::nan("") : std::stod(output.substr(at + name.size() + 1));
  };
  EXPECT_NEAR(value(get.output, "0.ell"), 1.1524, 1e-12) << get.output;
  EXPECT_NEAR(value(get.output, "noise_variance"), 0.01, 1e-14) << get.output;
  EXPECT_EQ(get.output.find("log_"), std::string::npos) << get.output;
  auto lengths =
      RunTool(GPMAPCTL_BINARY, server + "hyperparameters set 0.ell=0.8 noise_variance=0.02");
  EXPECT_EQ(lengths.exit_code, 0) << lengths.output;
  EXPECT_NEAR(value(lengths.output, "0.ell"), 0.8, 1e-12) << lengths.output;
  EXPECT_NEAR(value(lengths.output, "noise_variance"), 0.02, 1e-14) << lengths.output;
  MapClient wire(daemon->address());
  absl::StatusOr<v1::Hyperparameters> stored = wire.GetHyperparameters();
  ASSERT_TRUE(stored.ok());
  EXPECT_NEAR(stored->gp().at("0.ell"), std::log(0.8), 1e-15);  // the wire keeps the log
  auto negative = RunTool(GPMAPCTL_BINARY, server + "hyperparameters set 0.ell=-0.5");
  EXPECT_EQ(negative.exit_code, 2) << negative.output;
  // An empty map cannot train: the run fails and gpmapctl says so with exit code 1.
  auto train = RunTool(GPMAPCTL_BINARY, server + "train --wait");
  EXPECT_EQ(train.exit_code, 1) << train.output;
  EXPECT_NE(train.output.find("nothing to train on"), std::string::npos) << train.output;
  // SIGTERM: health is reported NOT_SERVING by then unreachable; exit code 3 for no server.
  daemon->Signal(SIGTERM);
  EXPECT_EQ(daemon->Wait(30), 0);
  auto gone = RunTool(GPMAPCTL_BINARY, server + "--timeout 1 health");
  EXPECT_EQ(gone.exit_code, 3) << gone.output;
}

// gpmapctl push gives up after --timeout without an acknowledgement, with exit code 3 (a robot
// retries through the library for as long as its ScanStreamOptions say).
TEST_F(GpmapdTest, PushToAServerThatIsGoneGivesUpAfterTheTimeout) {
  if (!std::filesystem::exists(kIntelLog)) GTEST_SKIP() << kIntelLog << " not found";
  auto daemon = StartDaemon();
  const std::string address = daemon->address();
  daemon->KillNow();
  const auto start = std::chrono::steady_clock::now();
  auto push = RunTool(GPMAPCTL_BINARY, "--server " + address + " --timeout 2 push --log " +
                                           kIntelLog + " --max-scans 5");
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(push.exit_code, 3) << push.output;
  EXPECT_NE(push.output.find("no acknowledgement for 2 s"), std::string::npos) << push.output;
  EXPECT_LT(seconds, 20.0);  // gpmapctl reads the log first; before the fix it waited 60 s
}

// gpmapctl push reads a log as it sends it: a bad record twelve scans in is found when it is
// reached; the twelve before it are delivered, and the exit code is bad input's, with the line.
TEST_F(GpmapdTest, PushOfALogWithABadRecordDeliversTheScansBeforeIt) {
  auto daemon = StartDaemon();
  SimulatedLaser laser;
  laser.beams = 90;
  const std::string log = directory_.File("room.log");
  ASSERT_TRUE(WriteCarmenLog(
                  log, SimulateScans(SimulatedWorld::ThesisRoom(), ThesisTrajectory(12), laser, 5))
                  .ok());
  std::ifstream good(log);
  std::string text((std::istreambuf_iterator<char>(good)), std::istreambuf_iterator<char>());
  const int lines = static_cast<int>(std::count(text.begin(), text.end(), '\n'));
  std::ofstream(log, std::ios::app) << "FLASER 2 1.0 2.0 0 0 0 0 0\n";
  const std::string server = "--server " + daemon->address() + " ";
  auto push = RunTool(GPMAPCTL_BINARY, server + "push --log " + log);
  EXPECT_EQ(push.exit_code, 2) << push.output;
  EXPECT_NE(push.output.find("room.log:" + std::to_string(lines + 1) + ": record ends before"),
            std::string::npos)
      << push.output;
  EXPECT_NE(push.output.find("the 12 scans before it were pushed, 12 acknowledged"),
            std::string::npos)
      << push.output;
  auto stats = RunTool(GPMAPCTL_BINARY, server + "stats");
  ASSERT_EQ(stats.exit_code, 0) << stats.output;
  EXPECT_NE(stats.output.find("scans 12\n"), std::string::npos) << stats.output;
}

// A map with classes (map.classes in the config): labelled beams streamed in, class
// probabilities out, with the number of classes; unknown classes refused.
TEST_F(GpmapdTest, LabelledScansGiveClassProbabilities) {
  WriteConfig("map:\n  classes:\n    num_classes: 2\n");
  auto daemon = StartDaemon(0, true);
  MapClient client(daemon->address());
  std::vector<v1::LaserScan> scans = SimulatedScans("robot", 30, 6);
  for (v1::LaserScan& scan : scans) {
    for (int i = 0; i < scan.ranges_size(); ++i) {
      const double angle = scan.pose().theta() + scan.angle_min() + i * scan.angle_increment();
      const bool hit = std::isfinite(scan.ranges(i)) && scan.ranges(i) < scan.range_max();
      const double x = scan.pose().x() + scan.ranges(i) * std::cos(angle);
      scan.add_beam_classes(hit ? (x < 5.0 ? 1 : 2) : 0);
    }
  }
  auto stream = client.OpenScanStream();
  for (const v1::LaserScan& scan : scans) ASSERT_TRUE(stream->Write(scan).ok());
  ASSERT_TRUE(stream->Finish().ok());
  EXPECT_GT(client.GetStats()->labelled_hits(), 100u);
  v1::QueryPointsRequest request;
  request.set_with_class_probabilities(true);
  for (double x : {0.3, 9.7}) {  // beside the left wall and the right wall
    v1::Point2D* point = request.add_points();
    point->set_x(x);
    point->set_y(5.0);
  }
  absl::StatusOr<v1::QueryPointsResponse> answer = client.QueryPoints(request);
  ASSERT_TRUE(answer.ok()) << answer.status();
  ASSERT_EQ(answer->num_classes(), 2u);
  ASSERT_EQ(answer->class_probabilities_size(), 4);
  // Softmax over latent values in about [-1, 1] (targets +-1, eq 2.71): 2 classes reach at most
  // e / (e + 1/e) = 0.88. Measured: 0.70 for both.
  EXPECT_GT(answer->class_probabilities(0), 0.6);  // point 0, class 1
  EXPECT_GT(answer->class_probabilities(3), 0.6);  // point 1, class 2
  EXPECT_NEAR(answer->class_probabilities(0) + answer->class_probabilities(1), 1.0, 1e-6);
  // gpmapctl query --classes appends them to each line.
  {
    std::ofstream points(directory_.File("class_points.txt"));
    points << "0.3 5.0\n9.7 5.0\n";
  }
  auto query =
      RunTool(GPMAPCTL_BINARY, "--server " + daemon->address() + " query --classes --points " +
                                   directory_.File("class_points.txt") + " --out " +
                                   directory_.File("classes.txt"));
  ASSERT_EQ(query.exit_code, 0) << query.output;
  std::ifstream lines(directory_.File("classes.txt"));
  double p, mean, variance, class1, class2;
  ASSERT_TRUE(lines >> p >> mean >> variance >> class1 >> class2);
  EXPECT_NEAR(class1, answer->class_probabilities(0), 1e-5);
  EXPECT_NEAR(class2, answer->class_probabilities(1), 1e-5);
  v1::LaserScan unknown = scans[0];
  unknown.set_seq(1000);
  unknown.set_beam_classes(0, 3);
  EXPECT_EQ(client.PushScan(unknown).status().code(), absl::StatusCode::kInvalidArgument);
}

// QueryPoints with_gradients over the wire: the gradients of mean and p match central finite
// differences of plain QueryPoints, gpmapctl query --gradient prints them, and a request beyond
// a third of max_query_points is refused by name.
TEST_F(GpmapdTest, GradientsMatchFiniteDifferencesOfQueryPoints) {
  WriteConfig("server:\n  max_query_points: 300\n");
  auto daemon = StartDaemon(0, true);
  MapClient client(daemon->address());
  auto stream = client.OpenScanStream();
  for (const v1::LaserScan& scan : SimulatedScans("robot", 30, 6))
    ASSERT_TRUE(stream->Write(scan).ok());
  ASSERT_TRUE(stream->Finish().ok());
  const std::vector<std::pair<double, double>> probes = {{0.4, 5.0}, {2.1, 3.3}, {5.0, 5.0},
                                                         {7.9, 1.2}, {9.5, 8.7}, {4.13, 6.02},
                                                         {0.2, 2.0}, {9.8, 3.0}, {5.0, 0.2}};
  auto request_at = [&](double dx, double dy, bool gradients) {
    v1::QueryPointsRequest request;
    request.set_with_gradients(gradients);
    for (const auto& [x, y] : probes) {
      v1::Point2D* point = request.add_points();
      point->set_x(x + dx);
      point->set_y(y + dy);
    }
    return request;
  };
  absl::StatusOr<v1::QueryPointsResponse> answer = client.QueryPoints(request_at(0, 0, true));
  ASSERT_TRUE(answer.ok()) << answer.status();
  const int n = static_cast<int>(probes.size());
  ASSERT_EQ(answer->mean_gradient_size(), 2 * n);
  ASSERT_EQ(answer->variance_gradient_size(), 2 * n);
  ASSERT_EQ(answer->probability_gradient_size(), 2 * n);
  constexpr double kStep = 1e-5;
  int moving = 0;
  for (int axis = 0; axis < 2; ++axis) {
    auto up = client.QueryPoints(request_at(axis == 0 ? kStep : 0, axis == 1 ? kStep : 0, false));
    auto down =
        client.QueryPoints(request_at(axis == 0 ? -kStep : 0, axis == 1 ? -kStep : 0, false));
    ASSERT_TRUE(up.ok() && down.ok());
    EXPECT_EQ(up->mean_gradient_size(), 0);  // only when asked
    for (int i = 0; i < n; ++i) {
      const double d_mean = (up->mean(i) - down->mean(i)) / (2 * kStep);
      const double d_p = (up->probability(i) - down->probability(i)) / (2 * kStep);
      const double mean_gradient = answer->mean_gradient(2 * i + axis);
      const double p_gradient = answer->probability_gradient(2 * i + axis);
      EXPECT_LE(std::abs(mean_gradient - d_mean),
                1e-5 * std::max({std::abs(mean_gradient), std::abs(d_mean), 1e-2}))
          << "point " << i << " axis " << axis;
      EXPECT_LE(std::abs(p_gradient - d_p),
                1e-5 * std::max({std::abs(p_gradient), std::abs(d_p), 1e-2}))
          << "point " << i << " axis " << axis;
      if (std::abs(d_mean) > 0.1) ++moving;
    }
  }
  EXPECT_GE(moving, 3);
  // gpmapctl query --gradient: "p mean var dmean_dx dmean_dy dp_dx dp_dy".
  {
    std::ofstream points(directory_.File("gradient_points.txt"));
    for (const auto& [x, y] : probes) points << x << " " << y << "\n";
  }
  auto query =
      RunTool(GPMAPCTL_BINARY, "--server " + daemon->address() + " query --gradient --points " +
                                   directory_.File("gradient_points.txt") + " --out " +
                                   directory_.File("gradients.txt"));
  ASSERT_EQ(query.exit_code, 0) << query.output;
  std::ifstream lines(directory_.File("gradients.txt"));
  for (int i = 0; i < n; ++i) {
    double p, mean, variance, dmean_dx, dmean_dy, dp_dx, dp_dy;
    ASSERT_TRUE(lines >> p >> mean >> variance >> dmean_dx >> dmean_dy >> dp_dx >> dp_dy);
    EXPECT_NEAR(dmean_dx, answer->mean_gradient(2 * i), 1e-7 + 1e-8 * std::abs(dmean_dx));
    EXPECT_NEAR(dmean_dy, answer->mean_gradient(2 * i + 1), 1e-7 + 1e-8 * std::abs(dmean_dy));
    EXPECT_NEAR(dp_dx, answer->probability_gradient(2 * i), 1e-7 + 1e-8 * std::abs(dp_dx));
    EXPECT_NEAR(dp_dy, answer->probability_gradient(2 * i + 1), 1e-7 + 1e-8 * std::abs(dp_dy));
  }
  // A third of max_query_points (300) with gradients.
  v1::QueryPointsRequest too_many;
  too_many.set_with_gradients(true);
  for (int i = 0; i < 101; ++i) too_many.add_points()->set_x(0.01 * i);
  absl::StatusOr<v1::QueryPointsResponse> refused = client.QueryPoints(too_many);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(refused.status().message().find("points"), std::string::npos);
  too_many.mutable_points()->RemoveLast();
  EXPECT_TRUE(client.QueryPoints(too_many).ok());
}

// QueryPaths over the wire: the largest p and the first occupied sample agree with
// QueryPoints at the same samples, gpmapctl path prints what the call answers ("nan nan" for a
// clear path), and bad requests are refused by name.
TEST_F(GpmapdTest, PathChecksAgreeWithQueryPointsAndGpmapctlPrintsThem) {
  WriteConfig("server:\n  max_path_samples: 20000\n");
  auto daemon = StartDaemon(0, true);
  MapClient client(daemon->address());
  auto stream = client.OpenScanStream();
  for (const v1::LaserScan& scan : SimulatedScans("robot", 30, 6))
    ASSERT_TRUE(stream->Write(scan).ok());
  ASSERT_TRUE(stream->Finish().ok());
  // A clear path in the room and one through its right wall (x = 10), 0.1 m samples.
  const std::vector<std::vector<std::pair<double, double>>> paths = {
      {{1.0, 5.0}, {5.0, 5.0}, {5.0, 6.5}}, {{5.0, 5.0}, {12.0, 5.0}}};
  v1::QueryPathsRequest request;
  request.set_spacing(0.1);
  for (const auto& vertices : paths) {
    v1::Path* path = request.add_paths();
    for (const auto& [x, y] : vertices) {
      v1::Point2D* vertex = path->add_vertices();
      vertex->set_x(x);
      vertex->set_y(y);
    }
  }
  absl::StatusOr<v1::QueryPathsResponse> answer = client.QueryPaths(request);
  ASSERT_TRUE(answer.ok()) << answer.status();
  ASSERT_EQ(answer->paths_size(), 2);
  for (size_t p = 0; p < paths.size(); ++p) {
    // The same samples through QueryPoints: every vertex and ceil(length / 0.1) steps between.
    v1::QueryPointsRequest points;
    for (size_t k = 0; k + 1 < paths[p].size(); ++k) {
      const auto [ax, ay] = paths[p][k];
      const auto [bx, by] = paths[p][k + 1];
      const int steps = static_cast<int>(std::ceil(std::hypot(bx - ax, by - ay) / 0.1));
      for (int i = k == 0 ? 0 : 1; i <= steps; ++i) {
        v1::Point2D* point = points.add_points();
        point->set_x(i == steps ? bx : ax + (bx - ax) * i / steps);
        point->set_y(i == steps ? by : ay + (by - ay) * i / steps);
      }
    }
    absl::StatusOr<v1::QueryPointsResponse> sampled = client.QueryPoints(points);
    ASSERT_TRUE(sampled.ok());
    double max_p = 0.0;
    int first = -1;
    for (int i = 0; i < sampled->probability_size(); ++i) {
      max_p = std::max(max_p, sampled->probability(i));
      if (first < 0 && sampled->probability(i) >= 0.7) first = i;
    }
    const v1::PathAnswer& path = answer->paths(static_cast<int>(p));
    EXPECT_NEAR(path.max_probability(), max_p, 1e-12);
    EXPECT_EQ(path.reaches_occupied(), first >= 0);
    if (first >= 0) {
      EXPECT_NEAR(path.first_occupied().x(), points.points(first).x(), 1e-12);
      EXPECT_NEAR(path.first_occupied().y(), points.points(first).y(), 1e-12);
    }
    ASSERT_EQ(path.segment_mean_size(), static_cast<int>(paths[p].size()) - 1);
    ASSERT_EQ(path.segment_variance_size(), path.segment_mean_size());
    ASSERT_EQ(path.segment_free_probability_size(), path.segment_mean_size());
  }
  EXPECT_FALSE(answer->paths(0).reaches_occupied());
  EXPECT_GT(answer->paths(0).segment_free_probability(0), 0.9);
  EXPECT_TRUE(answer->paths(1).reaches_occupied());
  EXPECT_NEAR(answer->paths(1).first_occupied().x(), 10.0, 0.3);
  EXPECT_LT(answer->paths(1).segment_free_probability(0),
            answer->paths(0).segment_free_probability(0));
  // gpmapctl path: the same, one line per path.
  {
    std::ofstream file(directory_.File("paths.txt"));
    file << "# x0 y0 x1 y1 ...\n1 5 5 5 5 6.5\n5 5 12 5\n";
  }
  auto run =
      RunTool(GPMAPCTL_BINARY, "--server " + daemon->address() + " path --spacing 0.1 --paths " +
                                   directory_.File("paths.txt") + " --out " +
                                   directory_.File("path_answers.txt"));
  ASSERT_EQ(run.exit_code, 0) << run.output;
  std::ifstream lines(directory_.File("path_answers.txt"));
  std::string line;
  for (int p = 0; p < 2; ++p) {
    ASSERT_TRUE(std::getline(lines, line));
    std::istringstream fields(line);
    std::string max_p, x, y;
    ASSERT_TRUE(fields >> max_p >> x >> y);
    EXPECT_NEAR(std::stod(max_p), answer->paths(p).max_probability(), 1e-8);
    if (p == 0) {
      EXPECT_EQ(x, "nan");
      EXPECT_EQ(y, "nan");
    } else {
      EXPECT_NEAR(std::stod(x), answer->paths(p).first_occupied().x(), 1e-8);
    }
    for (int k = 0; k < answer->paths(p).segment_mean_size(); ++k) {
      double mean, variance, free;
      ASSERT_TRUE(fields >> mean >> variance >> free);
      EXPECT_NEAR(mean, answer->paths(p).segment_mean(k), 1e-8 * (1 + std::abs(mean)));
      EXPECT_NEAR(variance, answer->paths(p).segment_variance(k), 1e-8 * (1 + variance));
      EXPECT_NEAR(free, answer->paths(p).segment_free_probability(k), 1e-8);
    }
    std::string rest;
    EXPECT_FALSE(fields >> rest) << "more than the segments: " << line;
  }
  // Refused by name: a negative spacing, a vertex that is not finite, too many samples.
  v1::QueryPathsRequest bad = request;
  bad.set_spacing(-1);
  auto refused = client.QueryPaths(bad);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(refused.status().message().find("spacing"), std::string::npos);
  bad = request;
  bad.mutable_paths(0)->mutable_vertices(1)->set_x(NAN);
  EXPECT_EQ(client.QueryPaths(bad).status().code(), absl::StatusCode::kInvalidArgument);
  bad = request;
  bad.set_spacing(0.0005);  // 15 m at 0.5 mm: 30,000 samples, more than 20,000
  refused = client.QueryPaths(bad);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(refused.status().message().find("at most 20000"), std::string::npos);
}

// QueryFrontiers over the wire and gpmapctl frontiers: the frontiers' cells are exactly the
// free cells of QueryGrid's answer with an unknown 4-neighbour, and gpmapctl prints one line
// per frontier and a picture.
TEST_F(GpmapdTest, FrontiersMatchABruteForceScanOfQueryGrid) {
  auto daemon = StartDaemon();
  MapClient client(daemon->address());
  auto stream = client.OpenScanStream();
  for (const v1::LaserScan& scan : SimulatedScans("robot", 6, 6))
    ASSERT_TRUE(stream->Write(scan).ok());
  ASSERT_TRUE(stream->Finish().ok());
  v1::QueryFrontiersRequest request;
  v1::GridSpec* grid = request.mutable_grid();
  grid->set_min_x(-1.0);
  grid->set_min_y(-1.0);
  grid->set_resolution(0.1);
  grid->set_width(120);
  grid->set_height(120);
  request.set_with_cells(true);
  absl::StatusOr<v1::QueryFrontiersResponse> answer = client.QueryFrontiers(request);
  ASSERT_TRUE(answer.ok()) << answer.status();
  v1::QueryGridRequest grid_request;
  *grid_request.mutable_grid() = *grid;
  absl::StatusOr<client::Grid> values = client.QueryGrid(grid_request);
  ASSERT_TRUE(values.ok());
  auto p = [&](int i, int j) { return values->probability[j * 120 + i]; };
  auto unknown = [&](int i, int j) {
    return i >= 0 && j >= 0 && i < 120 && j < 120 && p(i, j) > 0.3 && p(i, j) < 0.7;
  };
  std::set<std::uint64_t> expected, found;
  for (int j = 0; j < 120; ++j) {
    for (int i = 0; i < 120; ++i) {
      // The grid travels as float: skip cells within rounding of a threshold.
      if (std::abs(p(i, j) - 0.3) < 1e-5) continue;
      if (p(i, j) <= 0.3 &&
          (unknown(i - 1, j) || unknown(i + 1, j) || unknown(i, j - 1) || unknown(i, j + 1)))
        expected.insert(static_cast<std::uint64_t>(j) * 120 + i);
    }
  }
  ASSERT_GT(expected.size(), 10u);
  for (const v1::FrontierAnswer& frontier : answer->frontiers()) {
    EXPECT_EQ(frontier.cell_indices_size(), static_cast<int>(frontier.cells()));
    for (std::uint64_t cell : frontier.cell_indices()) found.insert(cell);
  }
  EXPECT_FALSE(answer->cells_truncated());
  for (std::uint64_t cell : expected) EXPECT_TRUE(found.count(cell)) << "cell " << cell;
  EXPECT_LE(found.size(), expected.size() + 5);  // cells on a threshold's rounding may differ
  for (int f = 1; f < answer->frontiers_size(); ++f) {
    EXPECT_GE(answer->frontiers(f - 1).information_gain(), answer->frontiers(f).information_gain());
  }
  auto run = RunTool(GPMAPCTL_BINARY, "--server " + daemon->address() +
                                          " frontiers --bbox -1,-1,11,11 --resolution 0.1 --out " +
                                          directory_.File("frontiers.txt") + " --png " +
                                          directory_.File("frontiers.png"));
  ASSERT_EQ(run.exit_code, 0) << run.output;
  std::ifstream lines(directory_.File("frontiers.txt"));
  for (const v1::FrontierAnswer& frontier : answer->frontiers()) {
    double x, y, gain;
    unsigned cells;
    ASSERT_TRUE(lines >> x >> y >> cells >> gain);
    EXPECT_NEAR(x, frontier.centroid().x(), 1e-5);
    EXPECT_NEAR(y, frontier.centroid().y(), 1e-5);
    EXPECT_EQ(cells, frontier.cells());
    EXPECT_NEAR(gain, frontier.information_gain(), 1e-6 * (1 + gain));
  }
  EXPECT_GT(std::filesystem::file_size(directory_.File("frontiers.png")), 100u);
  // A grid beyond max_grid_cells is refused as QueryGrid's is.
  grid->set_width(100000);
  grid->set_height(100000);
  EXPECT_EQ(client.QueryFrontiers(request).status().code(), absl::StatusCode::kInvalidArgument);
}

// A PGM's gray levels (P5, 8 bits), row by row as written; empty if it does not parse.
std::vector<unsigned char> ReadPgm(const std::string& path, int* width, int* height) {
  std::ifstream in(path, std::ios::binary);
  std::string magic;
  int maximum = 0;
  if (!(in >> magic >> *width >> *height >> maximum) || magic != "P5" || maximum != 255) return {};
  in.get();  // the one whitespace after the header
  std::vector<unsigned char> pixels(static_cast<size_t>(*width) * *height);
  in.read(reinterpret_cast<char*>(pixels.data()), static_cast<std::streamsize>(pixels.size()));
  return in ? pixels : std::vector<unsigned char>{};
}

// gpmapctl watch: one line per update ("version cells full|delta"), the picture rewritten after
// each; a watch of the pushed map draws what gpmapctl grid draws.
TEST_F(GpmapdTest, GpmapctlWatchFollowsAPushAndDrawsWhatGridDraws) {
  auto daemon = StartDaemon();
  const std::string server = "--server " + daemon->address() + " ";
  const std::string watched = directory_.File("watched.pgm");
  const std::string box = "--bbox -0.5,-0.5,11.5,11.5 --resolution 0.1 ";
  testing::ToolRun live;
  std::thread watcher([&] {
    live = RunTool(GPMAPCTL_BINARY, server + "watch " + box + "--out " + watched + " --updates 2");
  });
  // The first update (the empty map) is written before anything is pushed.
  for (int wait = 0; wait < 600 && !std::filesystem::exists(watched); ++wait)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  ASSERT_TRUE(std::filesystem::exists(watched));
  MapClient client(daemon->address());
  std::uint64_t version = 0;
  for (const v1::LaserScan& scan : SimulatedScans("robot", 40, 3)) {
    absl::StatusOr<v1::PushScanResponse> pushed = client.PushScan(scan);
    ASSERT_TRUE(pushed.ok()) << pushed.status();
    EXPECT_GT(pushed->map_version(), version);
    version = pushed->map_version();
  }
  watcher.join();
  ASSERT_EQ(live.exit_code, 0) << live.output;
  std::istringstream lines(live.output);
  std::uint64_t first_version = 0, second_version = 0;
  std::uint32_t first_cells = 0, second_cells = 0;
  std::string first_kind, second_kind;
  ASSERT_TRUE(lines >> first_version >> first_cells >> first_kind) << live.output;
  ASSERT_TRUE(lines >> second_version >> second_cells >> second_kind) << live.output;
  EXPECT_EQ(first_cells, 120u * 120u);
  EXPECT_EQ(first_kind, "full");
  EXPECT_GT(second_version, first_version);
  EXPECT_LE(second_version, version);
  EXPECT_GT(second_cells, 0u);
  EXPECT_TRUE(std::filesystem::exists(directory_.File("watched.yaml")));

  // Now, with the map still: a watch's picture and the grid's agree (to the one gray level the
  // wire's float in QueryGrid can move a cell across).
  auto now = RunTool(GPMAPCTL_BINARY, server + "watch " + box + "--out " +
                                          directory_.File("now.pgm") + " --updates 1");
  ASSERT_EQ(now.exit_code, 0) << now.output;
  EXPECT_EQ(std::stoull(now.output), version) << now.output;
  auto grid =
      RunTool(GPMAPCTL_BINARY, server + "grid " + box + "--out " + directory_.File("grid.pgm"));
  ASSERT_EQ(grid.exit_code, 0) << grid.output;
  int width = 0, height = 0, grid_width = 0, grid_height = 0;
  const std::vector<unsigned char> drawn = ReadPgm(directory_.File("now.pgm"), &width, &height);
  const std::vector<unsigned char> expected =
      ReadPgm(directory_.File("grid.pgm"), &grid_width, &grid_height);
  ASSERT_EQ(width, 120);
  ASSERT_EQ(height, 120);
  ASSERT_EQ(drawn.size(), expected.size());
  int different = 0, levels = 0;
  for (size_t i = 0; i < drawn.size(); ++i) {
    different += drawn[i] != expected[i];
    levels = std::max(levels, std::abs(drawn[i] - expected[i]));
  }
  EXPECT_LE(levels, 1);
  EXPECT_LT(different, 20);
  std::set<unsigned char> distinct(drawn.begin(), drawn.end());
  EXPECT_GT(distinct.size(), 10u);  // a picture of the room, not a flat prior
}

// gpmapctl maps and --map: a second map of the daemon process, its own scans, listed, deleted;
// and it is back after a kill -9 and restart of the process.
TEST_F(GpmapdTest, GpmapctlManagesSeveralMapsOfOneDaemon) {
  auto daemon = StartDaemon();
  const std::string server = "--server " + daemon->address() + " ";
  auto created = RunTool(GPMAPCTL_BINARY, server + "maps create floor2");
  ASSERT_EQ(created.exit_code, 0) << created.output;
  EXPECT_EQ(RunTool(GPMAPCTL_BINARY, server + "maps create floor2").exit_code, 1);
  {
    client::ClientOptions options;
    options.map_id = "floor2";
    MapClient floor2(daemon->address(), options);
    for (const v1::LaserScan& scan : SimulatedScans("robot", 12, 5))
      ASSERT_TRUE(floor2.PushScan(scan).ok());
  }
  auto stats = RunTool(GPMAPCTL_BINARY, server + "--map floor2 stats");
  ASSERT_EQ(stats.exit_code, 0) << stats.output;
  EXPECT_NE(stats.output.find("scans 12\n"), std::string::npos) << stats.output;
  // The scans reached the evidence layer too.
  EXPECT_NE(stats.output.find("evidence_bytes "), std::string::npos) << stats.output;
  EXPECT_EQ(stats.output.find("evidence_bytes 0\n"), std::string::npos) << stats.output;
  auto default_stats = RunTool(GPMAPCTL_BINARY, server + "stats");
  EXPECT_NE(default_stats.output.find("scans 0\n"), std::string::npos) << default_stats.output;
  // Metrics: a series per map.
  const std::string metrics = testing::HttpGet(daemon->metrics_port(), "/metrics");
  EXPECT_NE(metrics.find("gpmap_maps 2"), std::string::npos) << metrics;
  EXPECT_NE(metrics.find("gpmap_scans_ingested_total{map=\"floor2\"} 12"), std::string::npos)
      << metrics;
  EXPECT_NE(metrics.find("gpmap_scans_ingested_total{map=\"default\"} 0"), std::string::npos)
      << metrics;
  auto missing = RunTool(GPMAPCTL_BINARY, server + "--map floor9 stats");
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.output.find("NOT_FOUND"), std::string::npos) << missing.output;

  // kill -9: the second map's acknowledged scans are recovered like the default map's.
  const int port = daemon->port();
  daemon->KillNow();
  daemon = StartDaemon(port);
  auto listed = RunTool(GPMAPCTL_BINARY, server + "maps");
  ASSERT_EQ(listed.exit_code, 0) << listed.output;
  std::istringstream lines(listed.output);
  std::string name;
  unsigned long long scans = 0, observations = 0, submaps = 0;
  ASSERT_TRUE(lines >> name >> scans >> observations >> submaps) << listed.output;
  EXPECT_EQ(name, "default");
  EXPECT_EQ(scans, 0u);
  ASSERT_TRUE(lines >> name >> scans >> observations >> submaps) << listed.output;
  EXPECT_EQ(name, "floor2");
  EXPECT_EQ(scans, 12u);
  EXPECT_GT(observations, 0u);

  EXPECT_EQ(RunTool(GPMAPCTL_BINARY, server + "maps delete floor2").exit_code, 2);  // no --yes
  auto deleted = RunTool(GPMAPCTL_BINARY, server + "maps delete floor2 --yes");
  ASSERT_EQ(deleted.exit_code, 0) << deleted.output;
  EXPECT_EQ(RunTool(GPMAPCTL_BINARY, server + "--map floor2 stats").exit_code, 1);
  const std::string after = testing::HttpGet(daemon->metrics_port(), "/metrics");
  EXPECT_NE(after.find("gpmap_maps 1"), std::string::npos) << after;
  EXPECT_EQ(after.find("map=\"floor2\""), std::string::npos) << after;
}

// Idempotent calls are retried with backoff until gpmapd is back; StartTraining is not.
TEST_F(GpmapdTest, ClientRetriesIdempotentCallsUntilTheServerIsBack) {
  auto daemon = StartDaemon();
  const int port = daemon->port();
  daemon->KillNow();
  MapClient client("127.0.0.1:" + std::to_string(port),
                   {.deadline_seconds = 2, .max_attempts = 10, .initial_backoff_seconds = 0.1});
  const auto started = std::chrono::steady_clock::now();
  EXPECT_EQ(client.StartTraining({}).status().code(), absl::StatusCode::kUnavailable);
  EXPECT_LT(std::chrono::steady_clock::now() - started, std::chrono::milliseconds(1500));
  std::unique_ptr<DaemonProcess> restarted;
  std::thread restart([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    restarted = StartDaemon(port);
  });
  const absl::StatusOr<v1::PushScanResponse> pushed =
      client.PushScan(SimulatedScans("robot", 1, 5)[0]);
  restart.join();
  ASSERT_TRUE(pushed.ok()) << pushed.status();
  EXPECT_TRUE(pushed->inserted());
  EXPECT_EQ(client.GetStats()->scans(), 1u);
}

// Under systemd (Type=notify) gpmapd says READY=1 once its map is recovered and STOPPING=1 on
// SIGTERM, on the datagram socket named by NOTIFY_SOCKET.
TEST_F(GpmapdTest, NotifiesSystemdWhenReadyAndWhenStopping) {
  const std::string socket_path = directory_.File("notify.sock");
  const int notify = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  ASSERT_GE(notify, 0);
  sockaddr_un address{};
  address.sun_family = AF_UNIX;
  ASSERT_LT(socket_path.size(), sizeof address.sun_path);
  std::strcpy(address.sun_path, socket_path.c_str());
  ASSERT_EQ(::bind(notify, reinterpret_cast<sockaddr*>(&address), sizeof address), 0);
  timeval timeout{10, 0};
  ::setsockopt(notify, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
  ::setenv("NOTIFY_SOCKET", socket_path.c_str(), 1);
  auto daemon = StartDaemon();
  ::unsetenv("NOTIFY_SOCKET");
  // Collects datagrams until one contains `wanted` (or the 10 s timeout).
  auto receive_until = [&](const std::string& wanted) {
    std::string all;
    char buffer[512];
    for (;;) {
      const ssize_t n = ::recv(notify, buffer, sizeof buffer, 0);
      if (n <= 0) return all;
      all.append(buffer, static_cast<size_t>(n)).append("\n");
      if (all.find(wanted) != std::string::npos) return all;
    }
  };
  const std::string ready = receive_until("READY=1");
  EXPECT_NE(ready.find("STATUS=recovering the map"), std::string::npos) << ready;
  EXPECT_NE(ready.find("READY=1"), std::string::npos) << ready;
  daemon->Signal(SIGTERM);
  const std::string stopping = receive_until("STOPPING=1");
  EXPECT_NE(stopping.find("STOPPING=1"), std::string::npos) << stopping;
  EXPECT_EQ(daemon->Wait(30), 0);
  ::close(notify);
}

}  // namespace
}  // namespace gpmap
