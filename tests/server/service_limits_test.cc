// MapService's limits and access control over a real gRPC server on 127.0.0.1: one source per
// stream, at most max_streams streams, idle streams cancelled, unsigned seqs acknowledged, the
// grid-size check without overflow, per-request caps, and bearer tokens with their roles
// (UNAUTHENTICATED without a known token, PERMISSION_DENIED without the role, re-read files).
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <fstream>
#include <limits>
#include <thread>

#include "access_control.h"
#include "conversions.h"
#include "in_process_server.h"
#include "map_service.h"
#include "temporary_directory.h"

namespace gpmap::server {
namespace {

constexpr char kReadToken[] = "read-token-0123456789abcdef";
constexpr char kWriteToken[] = "write-token-0123456789abcdef";
constexpr char kAdminToken[] = "admin-token-0123456789abcdef";

v1::LaserScan Scan(const std::string& source, std::uint64_t seq) {
  v1::LaserScan scan;
  scan.set_source_id(source);
  scan.set_seq(seq);
  scan.set_angle_min(-1.0f);
  scan.set_angle_increment(0.05f);
  scan.set_range_max(30.0f);
  for (int i = 0; i < 40; ++i) scan.add_ranges(2.0f + 0.01f * i);
  return scan;
}

class ServiceLimitsTest : public ::testing::Test {
 protected:
  void Start(MapServiceOptions service_options, const AccessControl* access = nullptr) {
    server_ = std::make_unique<testing::InProcessServer>(
        testing::TestInstanceOptions(directory_.File("data")), service_options, access);
    ASSERT_TRUE(server_->started());
    instance_ = &server_->instance();
    service_ = &server_->service();
    stub_ = &server_->stub();
  }
  std::string WriteTokens(const std::string& text) {
    const std::string path = directory_.File("tokens");
    std::ofstream(path) << text;
    return path;
  }
  static void Authorize(grpc::ClientContext* context, const char* token) {
    if (token != nullptr) context->AddMetadata("authorization", std::string("Bearer ") + token);
  }

  testing::TemporaryDirectory directory_{"gpmap_service_limits_test"};
  std::unique_ptr<testing::InProcessServer> server_;
  MapInstance* instance_ = nullptr;
  MapService* service_ = nullptr;
  v1::MapService::Stub* stub_ = nullptr;
};

TEST_F(ServiceLimitsTest, AStreamCarriesOneSourceAndAcknowledgesUnsignedSeqs) {
  Start({});
  {
    // seq 2^64 - 1 after seq 7: the ack says 2^64 - 1.
    grpc::ClientContext context;
    auto stream = stub_->PushScans(&context);
    for (std::uint64_t seq : {std::uint64_t{7}, std::numeric_limits<std::uint64_t>::max()}) {
      v1::PushScansRequest request;
      *request.mutable_scan() = Scan("robot", seq);
      ASSERT_TRUE(stream->Write(request));
    }
    stream->WritesDone();
    v1::PushScansAck ack, last;
    while (stream->Read(&ack)) last = ack;
    ASSERT_TRUE(stream->Finish().ok());
    EXPECT_EQ(last.durable_seq(), std::numeric_limits<std::uint64_t>::max());
    EXPECT_EQ(last.accepted(), 2u);
  }
  {
    // A second source on the same stream is refused, naming the field; the first source's scans
    // before it are acknowledged.
    grpc::ClientContext context;
    auto stream = stub_->PushScans(&context);
    v1::PushScansRequest request;
    *request.mutable_scan() = Scan("a", 1);
    ASSERT_TRUE(stream->Write(request));
    *request.mutable_scan() = Scan("b", 1);
    stream->Write(request);
    stream->WritesDone();
    v1::PushScansAck ack, last;
    while (stream->Read(&ack)) last = ack;
    const grpc::Status status = stream->Finish();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(status.error_message().find("scan.source_id"), std::string::npos)
        << status.error_message();
    EXPECT_EQ(last.source_id(), "a");
    EXPECT_EQ(last.durable_seq(), 1u);
  }
  instance_->WaitIdle();
  EXPECT_EQ(instance_->StoredScans(), 3);
  // A source_id is a name: bounded and printable.
  for (const std::string& source : {std::string(129, 'r'), std::string("robot\n1")}) {
    grpc::ClientContext context;
    v1::PushScanRequest request;
    *request.mutable_scan() = Scan(source, 1);
    v1::PushScanResponse response;
    const grpc::Status status = stub_->PushScan(&context, request, &response);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(status.error_message().find("scan.source_id"), std::string::npos)
        << status.error_message();
  }
  EXPECT_EQ(instance_->StoredScans(), 3);
}

TEST_F(ServiceLimitsTest, StreamsBeyondTheLimitAreRefusedAndIdleOnesCancelled) {
  Start({.max_streams = 2, .stream_idle_seconds = 1.0});
  grpc::ClientContext first_context, second_context;
  auto first = stub_->PushScans(&first_context);
  auto second = stub_->PushScans(&second_context);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (service_->active_streams() < 2 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ASSERT_EQ(service_->active_streams(), 2);
  {
    grpc::ClientContext context;
    auto third = stub_->PushScans(&context);
    const grpc::Status status = third->Finish();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
    EXPECT_NE(status.error_message().find("server.max_streams"), std::string::npos)
        << status.error_message();
  }
  // The first keeps sending and lives; the silent second is cancelled after about a second.
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < 12; ++i) {
    v1::PushScansRequest request;
    *request.mutable_scan() = Scan("busy", i);
    ASSERT_TRUE(first->Write(request));
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
  }
  const grpc::Status idle = second->Finish();
  EXPECT_EQ(idle.error_code(), grpc::StatusCode::CANCELLED) << idle.error_message();
  EXPECT_GE(std::chrono::steady_clock::now() - start, std::chrono::seconds(1));
  first->WritesDone();
  v1::PushScansAck ack, last;
  while (first->Read(&ack)) last = ack;
  ASSERT_TRUE(first->Finish().ok());
  EXPECT_EQ(last.durable_seq(), 11u);
  for (int i = 0; i < 200 && service_->active_streams() > 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(service_->active_streams(), 0);
}

TEST_F(ServiceLimitsTest, GridSizesAndTrainingRequestsAreCheckedWithoutOverflow) {
  Start({.max_training_sample = 5000, .max_training_evaluations = 100});
  v1::QueryGridRequest request;
  request.mutable_grid()->set_resolution(0.1);
  request.mutable_grid()->set_width(std::numeric_limits<std::uint32_t>::max());
  request.mutable_grid()->set_height(std::numeric_limits<std::uint32_t>::max());
  grpc::ClientContext context;
  auto reader = stub_->QueryGrid(&context, request);
  v1::GridChunk chunk;
  EXPECT_FALSE(reader->Read(&chunk));
  grpc::Status status = reader->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(status.error_message().find("18446744065119617025 cells"), std::string::npos)
      << status.error_message();
  // One side alone above an int, the other 1.
  request.mutable_grid()->set_height(1);
  grpc::ClientContext narrow_context;
  auto narrow = stub_->QueryGrid(&narrow_context, request);
  EXPECT_FALSE(narrow->Read(&chunk));
  EXPECT_EQ(narrow->Finish().error_code(), grpc::StatusCode::INVALID_ARGUMENT);

  for (auto [sample, evaluations, field] :
       {std::tuple{5001u, 0u, "sample_size"}, std::tuple{0u, 101u, "max_evaluations"}}) {
    v1::StartTrainingRequest training;
    training.set_sample_size(sample);
    training.set_max_evaluations(evaluations);
    v1::StartTrainingResponse response;
    grpc::ClientContext training_context;
    status = stub_->StartTraining(&training_context, training, &response);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(status.error_message().find(field), std::string::npos) << status.error_message();
  }
}

TEST_F(ServiceLimitsTest, TokensGiveRolesAndNothingElseGetsIn) {
  const std::string path = WriteTokens(std::string("# roles\nread ") + kReadToken + "\nwrite " +
                                       kWriteToken + "\n\nadmin " + kAdminToken + "\n");
  auto access = AccessControl::FromFile(path);
  ASSERT_TRUE(access.ok()) << access.status();
  EXPECT_EQ((*access)->size(), 3);
  Start({}, access->get());

  auto push = [&](const char* token, std::uint64_t seq) {
    grpc::ClientContext context;
    Authorize(&context, token);
    v1::PushScanRequest request;
    *request.mutable_scan() = Scan("robot", seq);
    v1::PushScanResponse response;
    return stub_->PushScan(&context, request, &response);
  };
  auto query = [&](const char* token) {
    grpc::ClientContext context;
    Authorize(&context, token);
    v1::QueryPointsRequest request;
    request.add_points()->set_x(1.0);
    v1::QueryPointsResponse response;
    return stub_->QueryPoints(&context, request, &response);
  };
  auto reset = [&](const char* token) {
    grpc::ClientContext context;
    Authorize(&context, token);
    v1::ResetRequest request;
    request.set_confirm(true);
    v1::ResetResponse response;
    return stub_->Reset(&context, request, &response);
  };
  auto stream = [&](const char* token) {
    grpc::ClientContext context;
    Authorize(&context, token);
    auto writer = stub_->PushScans(&context);
    v1::PushScansRequest request;
    *request.mutable_scan() = Scan("streamer", 1);
    writer->Write(request);
    writer->WritesDone();
    v1::PushScansAck ack;
    while (writer->Read(&ack)) {
    }
    return writer->Finish();
  };

  // No token, a malformed header, an unknown token: UNAUTHENTICATED, the map untouched.
  for (const grpc::Status& status :
       {push(nullptr, 1), query(nullptr), reset(nullptr), stream(nullptr)}) {
    EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAUTHENTICATED) << status.error_message();
  }
  {
    grpc::ClientContext context;
    context.AddMetadata("authorization", std::string("Basic ") + kAdminToken);
    v1::GetStatsRequest request;
    v1::Stats response;
    const grpc::Status status = stub_->GetStats(&context, request, &response);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAUTHENTICATED);
    EXPECT_EQ(status.error_message().find(kAdminToken), std::string::npos);  // never echoed
  }
  const grpc::Status unknown = query("not-a-token-but-long-enough");
  EXPECT_EQ(unknown.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(unknown.error_message().find("not-a-token"), std::string::npos);
  EXPECT_EQ(instance_->StoredScans(), 0);

  // read: queries only.
  EXPECT_TRUE(query(kReadToken).ok());
  grpc::Status denied = push(kReadToken, 1);
  EXPECT_EQ(denied.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_NE(denied.error_message().find("PushScan needs the write role; this token has read"),
            std::string::npos)
      << denied.error_message();
  EXPECT_EQ(stream(kReadToken).error_code(), grpc::StatusCode::PERMISSION_DENIED);
  // write: scans and queries, not admin.
  EXPECT_TRUE(push(kWriteToken, 1).ok());
  EXPECT_TRUE(stream(kWriteToken).ok());
  EXPECT_TRUE(query(kWriteToken).ok());
  denied = reset(kWriteToken);
  EXPECT_EQ(denied.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(instance_->StoredScans(), 2);
  {
    grpc::ClientContext context;
    Authorize(&context, kWriteToken);
    v1::SetHyperparametersRequest request;
    v1::Hyperparameters response;
    EXPECT_EQ(stub_->SetHyperparameters(&context, request, &response).error_code(),
              grpc::StatusCode::PERMISSION_DENIED);
  }
  // admin: everything.
  EXPECT_TRUE(reset(kAdminToken).ok());
  EXPECT_EQ(instance_->StoredScans(), 0);

  // A new file takes effect on Reload(); a broken one leaves the tokens in force.
  WriteTokens(std::string("admin ") + "fresh-admin-token-0123456789\n");
  ASSERT_TRUE((*access)->Reload().ok());
  EXPECT_EQ(query(kAdminToken).error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_TRUE(query("fresh-admin-token-0123456789").ok());
  WriteTokens("owner fresh-admin-token-0123456789\n");
  const absl::Status broken = (*access)->Reload();
  EXPECT_EQ(broken.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(broken.message().find("line 1: the role must be one of read, write, admin"),
            std::string::npos)
      << broken;
  EXPECT_TRUE(query("fresh-admin-token-0123456789").ok());
}

TEST(AccessControlTest, TokensFilesAreParsedStrictlyWithoutEchoingTokens) {
  auto parsed = ParseTokens(
      "# comment\n\n  read   abcdefghijklmnopqrstu  \r\nadmin\tABCDEFGHIJKLMNOPQRSTU\n");
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  ASSERT_EQ(parsed->size(), 2u);
  EXPECT_EQ((*parsed)[0].role, Role::kRead);
  EXPECT_EQ((*parsed)[0].token, "abcdefghijklmnopqrstu");
  EXPECT_EQ((*parsed)[1].role, Role::kAdmin);
  for (const auto& [text, words] : std::vector<std::pair<std::string, std::string>>{
           {"read\n", "line 1: expected ROLE TOKEN"},
           {"read short\n", "line 1: the token must be at least 16 characters"},
           {"\nwriter abcdefghijklmnopqrstu\n", "line 2: the role must be"},
           {"read abcdefghij\x01klmnopqrstu\n", "printable ASCII"}}) {
    auto refused = ParseTokens(text);
    ASSERT_FALSE(refused.ok()) << text;
    EXPECT_NE(refused.status().message().find(words), std::string::npos) << refused.status();
    EXPECT_EQ(refused.status().message().find("abcdefghij"), std::string::npos);
  }
  AccessControl open;
  EXPECT_FALSE(open.enabled());
  EXPECT_EQ(*open.Authenticate(""), Role::kAdmin);
  EXPECT_EQ(AccessControl::FromFile("/nonexistent/tokens").status().code(),
            absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace gpmap::server
