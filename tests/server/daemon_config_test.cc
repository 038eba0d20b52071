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
  EXPECT_NEAR(parsed->instance.map.calibration.alpha, defaults.instance.map.calibration.alpha,
              1e-6);
  EXPECT_EQ(parsed->instance.map.submap.max_observations,
            defaults.instance.map.submap.max_observations);
  EXPECT_EQ(parsed->instance.map.sensor.free_end_margin,
            defaults.instance.map.sensor.free_end_margin);
}

TEST(DaemonConfigTest, ReadsEverySection) {
  auto parsed = ParseDaemonConfig(R"(
server:
  listen: 0.0.0.0:6000
  insecure: false
  data_dir: /var/lib/gpmap
  metrics_listen: ""
  log_level: debug
  ingest_queue_capacity: 16
  snapshot_every_scans: 0
  max_streams: 8
  stream_idle_seconds: 30
  max_threads: 64
  max_message_bytes: 1048576
  keepalive_seconds: 30
  metrics_threads: 2
  metrics_read_timeout_seconds: 2.5
tls:
  cert_file: /etc/gpmap/server.pem
  key_file: /etc/gpmap/server.key
  client_ca_file: /etc/gpmap/clients.pem
auth:
  tokens_file: /etc/gpmap/tokens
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
  EXPECT_EQ(parsed->service.max_streams, 8);
  EXPECT_EQ(parsed->service.stream_idle_seconds, 30.0);
  EXPECT_EQ(parsed->max_threads, 64);
  EXPECT_EQ(parsed->max_message_bytes, 1048576);
  EXPECT_EQ(parsed->keepalive_seconds, 30.0);
  EXPECT_EQ(parsed->metrics_threads, 2);
  EXPECT_EQ(parsed->metrics_read_timeout_seconds, 2.5);
  EXPECT_EQ(parsed->tls.cert_file, "/etc/gpmap/server.pem");
  EXPECT_EQ(parsed->tls.key_file, "/etc/gpmap/server.key");
  EXPECT_EQ(parsed->tls.client_ca_file, "/etc/gpmap/clients.pem");
  EXPECT_EQ(parsed->tokens_file, "/etc/gpmap/tokens");
  EXPECT_FALSE(parsed->insecure);
}

TEST(DaemonConfigTest, ListensBeyondLoopbackOnlyWithTlsAndTokensOrInsecure) {
  for (const char* address : {"127.0.0.1:50051", "127.1.2.3:1", "localhost:50051", "[::1]:50051",
                              "unix:/run/gpmap.sock", "ipv4:127.0.0.1:7"}) {
    EXPECT_TRUE(IsLoopbackAddress(address)) << address;
  }
  for (const char* address :
       {"0.0.0.0:50051", "[::]:50051", "192.168.1.4:50051", "gpmap.example:443", "128.0.0.1:1"}) {
    EXPECT_FALSE(IsLoopbackAddress(address)) << address;
  }
  auto plain = ParseDaemonConfig("server:\n  listen: 0.0.0.0:50051\n");
  ASSERT_FALSE(plain.ok());
  EXPECT_NE(plain.status().message().find("server.listen 0.0.0.0:50051 is not a loopback address"),
            std::string::npos)
      << plain.status();
  auto tls_only = ParseDaemonConfig(
      "server:\n  listen: 0.0.0.0:50051\ntls:\n  cert_file: c.pem\n  key_file: k.pem\n");
  EXPECT_FALSE(tls_only.ok());
  auto tokens_only =
      ParseDaemonConfig("server:\n  listen: 0.0.0.0:50051\nauth:\n  tokens_file: t\n");
  EXPECT_FALSE(tokens_only.ok());
  EXPECT_TRUE(
      ParseDaemonConfig("server:\n  listen: 0.0.0.0:50051\ntls:\n  cert_file: c.pem\n  key_file: "
                        "k.pem\nauth:\n  tokens_file: t\n")
          .ok());
  EXPECT_TRUE(ParseDaemonConfig("server:\n  listen: 0.0.0.0:50051\n  insecure: true\n").ok());
  auto half = ParseDaemonConfig("tls:\n  cert_file: c.pem\n");
  ASSERT_FALSE(half.ok());
  EXPECT_NE(half.status().message().find("tls.cert_file and tls.key_file go together"),
            std::string::npos);
}

TEST(DaemonConfigTest, TheDeploymentConfigParsesWithTlsAndTokensOn) {
  auto deployed = LoadDaemonConfig(std::string(GPMAP_SOURCE_DIR) + "/deploy/gpmapd.yaml");
  ASSERT_TRUE(deployed.ok()) << deployed.status();
  EXPECT_EQ(deployed->listen, "0.0.0.0:50051");
  EXPECT_TRUE(deployed->tls.enabled());
  EXPECT_FALSE(deployed->tokens_file.empty());
  EXPECT_FALSE(deployed->insecure);
  EXPECT_TRUE(IsLoopbackAddress(deployed->metrics_listen));
}

TEST(DaemonConfigTest, RefusesWhatItDoesNotKnow) {
  auto expect_error = [](const std::string& yaml, const std::string& words) {
    auto parsed = ParseDaemonConfig(yaml);
    ASSERT_FALSE(parsed.ok()) << yaml;
    EXPECT_EQ(parsed.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(parsed.status().message().find(words), std::string::npos)
        << parsed.status().message();
  };
  expect_error("servr:\n  listen: x\n", "unknown key servr at line 1");
  expect_error("server:\n  listen: a:1\n  prot: 3\n", "unknown key server.prot at line 3");
  expect_error("server:\n  ingest_queue_capacity: many\n",
               "server.ingest_queue_capacity: expected an integer");
  expect_error("server:\n  ingest_queue_capacity: 0\n", "queue_capacity must be >= 1");
  expect_error("server:\n  log_level: loud\n", "server.log_level");
  expect_error("training:\n  optimizer: newton\n", "training.optimizer");
  expect_error("training:\n  sample_size: 1\n", "sample_size must be >= 2");
  expect_error("map:\n  tile_sise: 2\n", "unknown key map.tile_sise");
  expect_error("server: [1, 2]\n", "server: must be a mapping");
  expect_error("tls:\n  cert: x\n", "unknown key tls.cert at line 2");
  expect_error("auth:\n  tokens: x\n", "unknown key auth.tokens at line 2");
  expect_error("server:\n  max_streams: 0\n", "server.max_streams must be >= 1");
  EXPECT_EQ(LoadDaemonConfig("/nonexistent/gpmapd.yaml").status().code(),
            absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace gpmap::server
