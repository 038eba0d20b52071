// gpmapd's YAML config: the reference that --help prints parses back to the defaults; every
// section is read; unknown sections and keys, wrong types and invalid values are refused with
// the key (and line) named.
#include "daemon_config.h"

#include <gtest/gtest.h>

namespace gpmap::server {
namespace {

TEST(DaemonConfigTest, TheReferenceParsesBackToTheDefaults) {
  const std::string reference = DaemonConfigReference();
  auto parsed = ParseDaemonConfig(reference);
  ASSERT_TRUE(parsed.ok()) << parsed.status() << "\n" << reference;
  const DaemonConfig defaults;
  EXPECT_EQ(parsed->listen, defaults.listen);
  EXPECT_EQ(parsed->metrics_listen, defaults.metrics_listen);
  EXPECT_EQ(parsed->instance.data_directory, defaults.instance.data_directory);
  EXPECT_EQ(parsed->service.max_query_points, defaults.service.max_query_points);
  EXPECT_EQ(parsed->instance.ingest.queue_capacity, defaults.instance.ingest.queue_capacity);
  EXPECT_EQ(parsed->instance.snapshot_every_scans, defaults.instance.snapshot_every_scans);
  EXPECT_EQ(parsed->instance.training.sample_size, defaults.instance.training.sample_size);
  EXPECT_EQ(parsed->instance.training.max_alpha, defaults.instance.training.max_alpha);
  EXPECT_EQ(parsed->instance.map.kernel, defaults.instance.map.kernel);
  EXPECT_NEAR(parsed->instance.map.calibration.alpha, defaults.instance.map.calibration.alpha, 1e-6);
  EXPECT_EQ(parsed->instance.map.submap.max_observations, defaults.instance.map.submap.max_observations);
  EXPECT_EQ(parsed->instance.map.sensor.free_end_margin, defaults.instance.map.sensor.free_end_margin);
}

TEST(DaemonConfigTest, ReadsEverySection) {
  auto parsed = ParseDaemonConfig(R"(
server:
  listen: 0.0.0.0:6000
  data_dir: /var/lib/gpmap
  metrics_listen: ""
  log_level: debug
  ingest_queue_capacity: 16
  snapshot_every_scans: 0
training:
  optimizer: neldermead
  max_evaluations: 50
  learn_noise: false
map:
  max_observations: 200
  fusion: robust
)");
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  EXPECT_EQ(parsed->listen, "0.0.0.0:6000");
  EXPECT_EQ(parsed->instance.data_directory, "/var/lib/gpmap");
  EXPECT_EQ(parsed->metrics_listen, "");
  EXPECT_EQ(parsed->log_level, "debug");
  EXPECT_EQ(parsed->instance.ingest.queue_capacity, 16);
  EXPECT_EQ(parsed->instance.snapshot_every_scans, 0);
  EXPECT_EQ(parsed->instance.training.optimizer.algorithm, OptimizerAlgorithm::kNelderMead);
  EXPECT_EQ(parsed->instance.training.optimizer.max_evaluations, 50);
  EXPECT_FALSE(parsed->instance.training.learn_noise);
  EXPECT_EQ(parsed->instance.map.submap.max_observations, 200);
  EXPECT_EQ(parsed->instance.map.fusion, FusionKind::kRobust);
}

TEST(DaemonConfigTest, RefusesWhatItDoesNotKnow) {
  auto expect_error = [](const std::string& yaml, const std::string& words) {
    auto parsed = ParseDaemonConfig(yaml);
    ASSERT_FALSE(parsed.ok()) << yaml;
    EXPECT_EQ(parsed.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(parsed.status().message().find(words), std::string::npos) << parsed.status().message();
  };
  expect_error("servr:\n  listen: x\n", "unknown key servr at line 1");
  expect_error("server:\n  listen: a:1\n  prot: 3\n", "unknown key server.prot at line 3");
  expect_error("server:\n  ingest_queue_capacity: many\n", "server.ingest_queue_capacity: expected an integer");
  expect_error("server:\n  ingest_queue_capacity: 0\n", "queue_capacity must be >= 1");
  expect_error("server:\n  log_level: loud\n", "server.log_level");
  expect_error("training:\n  optimizer: newton\n", "training.optimizer");
  expect_error("training:\n  sample_size: 1\n", "sample_size must be >= 2");
  expect_error("map:\n  tile_sise: 2\n", "unknown key map.tile_sise");
  expect_error("server: [1, 2]\n", "server: must be a mapping");
  EXPECT_EQ(LoadDaemonConfig("/nonexistent/gpmapd.yaml").status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace gpmap::server
