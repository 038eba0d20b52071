// gpmapd with TLS and bearer tokens, as a real process with certificates made by
// scripts/make-test-ca.sh (the README's recipe): a plaintext client, a client without a token
// and a client with the wrong role are refused; libgpmap_client and gpmapctl work with the
// right ones; tokens are re-read on SIGHUP and never logged; with tls.client_ca_file a client
// needs a certificate the CA signed.
#include <gtest/gtest.h>
#include <signal.h>

#include <filesystem>
#include <fstream>
#include <thread>

#include "daemon_process.h"
#include "gpmap_client.h"
#include "temporary_directory.h"
#include "tools/run_tool.h"
#include "wait_serving.h"

namespace gpmap {
namespace {

using client::MapClient;
using testing::DaemonProcess;
using testing::RunTool;

constexpr char kRead[] = "read-token-5f2c9a7e41b0d3c8";
constexpr char kWrite[] = "write-token-8d1e6b3a92f0c475";
constexpr char kAdmin[] = "admin-token-0a9b8c7d6e5f4321";

v1::LaserScan Scan(std::uint64_t seq) {
  v1::LaserScan scan;
  scan.set_source_id("robot");
  scan.set_seq(seq);
  scan.set_angle_min(-1.5f);
  scan.set_angle_increment(0.05f);
  scan.set_range_max(30.0f);
  for (int i = 0; i < 60; ++i) scan.add_ranges(2.0f + 0.02f * i);
  return scan;
}

class TlsAuthTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto made =
        RunTool("bash", std::string(GPMAP_SOURCE_DIR) + "/scripts/make-test-ca.sh " + File("pki"));
    ASSERT_EQ(made.exit_code, 0) << made.output;
    WriteTokens(kRead);
    std::ofstream(File("read.token")) << "# the operator's token\n" << kRead << "\n";
    std::ofstream(File("admin.token")) << kAdmin << "\n";
  }
  std::string File(const std::string& name) { return directory_.File(name); }
  void WriteTokens(const std::string& read_token) {
    std::ofstream(File("tokens")) << "read " << read_token << "\nwrite " << kWrite << "\nadmin "
                                  << kAdmin << "\n";
  }
  std::unique_ptr<DaemonProcess> Start(bool mutual) {
    std::ofstream(File("gpmapd.yaml"))
        << "tls:\n  cert_file: " << File("pki/server.pem")
        << "\n  key_file: " << File("pki/server.key") << "\n"
        << (mutual ? "  client_ca_file: " + File("pki/ca.pem") + "\n" : "")
        << "auth:\n  tokens_file: " << File("tokens") << "\n";
    auto daemon = std::make_unique<DaemonProcess>(
        directory_.path(), std::vector<std::string>{"--config", File("gpmapd.yaml")});
    std::string error;
    EXPECT_TRUE(daemon->Start(0, &error)) << error;
    return daemon;
  }
  client::ClientOptions Options(const std::string& token, bool with_certificate = false) {
    client::TlsFiles files{File("pki/ca.pem"), "", ""};
    if (with_certificate)
      files = {File("pki/ca.pem"), File("pki/client.pem"), File("pki/client.key")};
    absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> credentials =
        client::ChannelCredentialsFor(files);
    EXPECT_TRUE(credentials.ok()) << credentials.status();
    client::ClientOptions options{.deadline_seconds = 5, .max_attempts = 1};
    options.credentials = *credentials;
    options.token = token;
    return options;
  }
  static void WaitServing(MapClient& client) {
    ASSERT_TRUE(testing::WaitServing(client)) << "gpmapd never became SERVING";
  }

  testing::TemporaryDirectory directory_{"gpmap_tls_auth_test"};
};

TEST_F(TlsAuthTest, PlaintextTokenlessAndWrongRoleClientsAreRefusedTheRightOnesServed) {
  auto daemon = Start(/*mutual=*/false);
  MapClient reader(daemon->address(), Options(kRead));
  WaitServing(reader);

  // Plaintext to a TLS port: no connection.
  MapClient plaintext(daemon->address(), {.deadline_seconds = 3, .max_attempts = 1});
  EXPECT_EQ(plaintext.Health().status().code(), absl::StatusCode::kUnavailable);
  // TLS without a token: UNAUTHENTICATED, health included.
  MapClient anonymous(daemon->address(), Options(""));
  EXPECT_EQ(anonymous.Health().status().code(), absl::StatusCode::kUnauthenticated);
  EXPECT_EQ(anonymous.GetStats().status().code(), absl::StatusCode::kUnauthenticated);
  EXPECT_EQ(anonymous.PushScan(Scan(1)).status().code(), absl::StatusCode::kUnauthenticated);
  MapClient stranger(daemon->address(), Options("a-token-nobody-issued-0000"));
  EXPECT_EQ(stranger.GetStats().status().code(), absl::StatusCode::kUnauthenticated);
  // The read role: queries, not scans or administration.
  v1::QueryPointsRequest query;
  query.add_points()->set_x(2.0);
  EXPECT_TRUE(reader.QueryPoints(query).ok());
  EXPECT_EQ(reader.PushScan(Scan(1)).status().code(), absl::StatusCode::kPermissionDenied);
  EXPECT_EQ(reader.Reset().code(), absl::StatusCode::kPermissionDenied);
  EXPECT_EQ(reader.Snapshot().status().code(), absl::StatusCode::kPermissionDenied);
  // Maps: listing is reading, creating and deleting are administration.
  EXPECT_TRUE(reader.ListMaps().ok());
  EXPECT_EQ(reader.CreateMap("floor2").code(), absl::StatusCode::kPermissionDenied);
  EXPECT_EQ(reader.DeleteMap("floor2").code(), absl::StatusCode::kPermissionDenied);
  // The write role: a robot's stream.
  MapClient robot(daemon->address(), Options(kWrite));
  auto stream = robot.OpenScanStream();
  for (std::uint64_t seq = 1; seq <= 20; ++seq) ASSERT_TRUE(stream->Write(Scan(seq)).ok());
  ASSERT_TRUE(stream->Finish().ok());
  EXPECT_EQ(stream->durable_seq(), std::optional<std::uint64_t>(20));
  EXPECT_EQ(robot.Snapshot().status().code(), absl::StatusCode::kPermissionDenied);
  EXPECT_EQ(robot.CreateMap("floor2").code(), absl::StatusCode::kPermissionDenied);
  absl::StatusOr<v1::Stats> stats = reader.GetStats();
  ASSERT_TRUE(stats.ok());
  EXPECT_EQ(stats->scans(), 20u);

  // gpmapctl: --tls-ca with --token-file or $GPMAP_TOKEN.
  const std::string tls =
      "--server " + daemon->address() + " --timeout 5 --tls-ca " + File("pki/ca.pem") + " ";
  auto ok = RunTool(GPMAPCTL_BINARY, tls + "--token-file " + File("read.token") + " stats");
  EXPECT_EQ(ok.exit_code, 0) << ok.output;
  EXPECT_NE(ok.output.find("scans 20\n"), std::string::npos) << ok.output;
  auto denied =
      RunTool(GPMAPCTL_BINARY, tls + "--token-file " + File("read.token") + " reset --yes");
  EXPECT_EQ(denied.exit_code, 1) << denied.output;
  EXPECT_NE(
      denied.output.find("PERMISSION_DENIED: Reset needs the admin role; this token has read"),
      std::string::npos)
      << denied.output;
  auto missing = RunTool(GPMAPCTL_BINARY, tls + "stats");
  EXPECT_EQ(missing.exit_code, 1) << missing.output;
  EXPECT_NE(missing.output.find("UNAUTHENTICATED"), std::string::npos) << missing.output;
  auto admin =
      RunTool("GPMAP_TOKEN=" + std::string(kAdmin) + " " + GPMAPCTL_BINARY, tls + "snapshot");
  EXPECT_EQ(admin.exit_code, 0) << admin.output;
  auto plain =
      RunTool(GPMAPCTL_BINARY, "--server " + daemon->address() + " --timeout 2 --token-file " +
                                   File("admin.token") + " health");
  EXPECT_EQ(plain.exit_code, 3) << plain.output;

  // SIGHUP re-reads the tokens file: the old read token is out, the new one in.
  WriteTokens("read-token-after-sighup-7777");
  daemon->Signal(SIGHUP);
  bool switched = false;
  for (int i = 0; i < 100 && !switched; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    switched = reader.GetStats().status().code() == absl::StatusCode::kUnauthenticated;
  }
  EXPECT_TRUE(switched);
  MapClient renewed(daemon->address(), Options("read-token-after-sighup-7777"));
  EXPECT_TRUE(renewed.GetStats().ok());

  daemon->Signal(SIGTERM);
  EXPECT_EQ(daemon->Wait(30), 0);
  const std::string log = daemon->Log();
  for (const char* token :
       {kRead, kWrite, kAdmin, "read-token-after-sighup-7777", "a-token-nobody-issued"}) {
    EXPECT_EQ(log.find(token), std::string::npos) << "the log shows a token";
  }
  EXPECT_NE(log.find("SIGHUP: 3 tokens in force"), std::string::npos) << log;
}

TEST_F(TlsAuthTest, MutualTlsNeedsAClientCertificateTheCaSigned) {
  auto daemon = Start(/*mutual=*/true);
  MapClient certified(daemon->address(), Options(kAdmin, /*with_certificate=*/true));
  WaitServing(certified);
  MapClient uncertified(daemon->address(), Options(kAdmin));
  EXPECT_EQ(uncertified.Health().status().code(), absl::StatusCode::kUnavailable);
  EXPECT_TRUE(certified.PushScan(Scan(1)).ok());
  EXPECT_TRUE(certified.Snapshot().ok());
  const std::string tls = "--server " + daemon->address() + " --timeout 5 --tls-ca " +
                          File("pki/ca.pem") + " --token-file " + File("admin.token") + " ";
  auto with = RunTool(GPMAPCTL_BINARY, tls + "--tls-cert " + File("pki/client.pem") +
                                           " --tls-key " + File("pki/client.key") + " stats");
  EXPECT_EQ(with.exit_code, 0) << with.output;
  auto without = RunTool(GPMAPCTL_BINARY, tls + "health");
  EXPECT_EQ(without.exit_code, 3) << without.output;
  auto half = RunTool(GPMAPCTL_BINARY, tls + "--tls-cert " + File("pki/client.pem") + " health");
  EXPECT_EQ(half.exit_code, 2) << half.output;  // a certificate needs its key
}

}  // namespace
}  // namespace gpmap
