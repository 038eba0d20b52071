// Several maps per gpmapd (MapRegistry, CreateMap / ListMaps / DeleteMap, map_id on every
// request) over a real gRPC server on 127.0.0.1: maps are independent (scans, idempotency,
// hyperparameters, watches), requests without a map_id mean the default map, a restart
// recovers every map, a deleted map is gone for good, and bad names and unknown maps answer
// their codes; CreateMap stops at server.max_maps.
#include "map_registry.h"

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <filesystem>

#include "conversions.h"
#include "gpmap/sim/simulator.h"
#include "gpmap_client.h"
#include "map_service.h"
#include "temporary_directory.h"

namespace gpmap::server {
namespace {

std::vector<v1::LaserScan> Scans(int poses, double shift_x) {
  SimulatedLaser laser;
  laser.beams = 60;
  std::vector<LaserScan> scans =
      SimulateScans(SimulatedWorld::ThesisRoom(), ThesisTrajectory(poses), laser, 4);
  std::vector<v1::LaserScan> wire(scans.size());
  for (size_t i = 0; i < scans.size(); ++i) {
    scans[i].source_id = "robot";  // the same (source_id, seq) pairs in every map
    scans[i].seq = i;
    scans[i].pose.x += shift_x;
    ToProto(scans[i], &wire[i]);
  }
  return wire;
}

// gpmapd's service over a registry of the data directory.
class Daemon {
 public:
  explicit Daemon(const std::string& data_directory, MapServiceOptions service_options = {})
      : service_(service_options) {
    MapInstanceOptions options;
    options.data_directory = data_directory;
    options.snapshot_interval_seconds = 0.0;
    options.snapshot_every_scans = 0;
    options.self_training.enabled = false;
    absl::StatusOr<std::unique_ptr<MapRegistry>> opened = MapRegistry::Open(options);
    EXPECT_TRUE(opened.ok()) << opened.status();
    if (!opened.ok()) return;
    registry_ = std::move(*opened);
    service_.Attach(registry_.get());
    grpc::ServerBuilder builder;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port_);
    builder.RegisterService(&service_);
    server_ = builder.BuildAndStart();
  }
  ~Daemon() {
    if (registry_ == nullptr) return;
    registry_->StopAccepting();
    server_->Shutdown();
    registry_->Shutdown();
  }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  MapRegistry& registry() { return *registry_; }

 private:
  std::unique_ptr<MapRegistry> registry_;
  MapService service_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
};

client::MapClient ClientOf(const Daemon& daemon, const std::string& map) {
  client::ClientOptions options;
  options.map_id = map;
  options.max_attempts = 1;
  return client::MapClient(daemon.address(), options);
}

v1::QueryPointsRequest RoomPoints() {
  v1::QueryPointsRequest request;
  for (int i = 0; i < 30; ++i) {
    v1::Point2D* point = request.add_points();
    point->set_x(0.5 + 0.3 * i);
    point->set_y(1.0 + 0.25 * i);
  }
  return request;
}

TEST(MapRegistryTest, MapsAreIndependentSurviveARestartAndADeleteIsForGood) {
  testing::TemporaryDirectory directory("gpmap_map_registry_test");
  const std::string data = directory.File("data");
  const std::vector<v1::LaserScan> room = Scans(20, 0.0), shifted = Scans(20, 30.0);
  v1::QueryPointsResponse floor2_before_restart;
  v1::Hyperparameters floor2_hyperparameters;
  {
    Daemon daemon(data);
    client::MapClient first = ClientOf(daemon, ""), second = ClientOf(daemon, "floor2");
    EXPECT_EQ(second.QueryPoints(RoomPoints()).status().code(), absl::StatusCode::kNotFound);
    ASSERT_TRUE(first.CreateMap("floor2").ok());
    EXPECT_EQ(first.CreateMap("floor2").code(), absl::StatusCode::kAlreadyExists);
    EXPECT_EQ(first.CreateMap("default").code(), absl::StatusCode::kAlreadyExists);
    for (const std::string& bad :
         std::vector<std::string>{"Floor2", "", "-x", "a/b", std::string(65, 'a'), ".deleted-x"}) {
      const absl::Status created = first.CreateMap(bad);
      EXPECT_EQ(created.code(), absl::StatusCode::kInvalidArgument) << bad;
      EXPECT_NE(created.message().find("map_id"), std::string::npos) << created.message();
    }
    EXPECT_EQ(ClientOf(daemon, "No Such").GetStats().status().code(),
              absl::StatusCode::kInvalidArgument);

    // The same (source_id, seq) pairs into both maps: each map takes them.
    for (const v1::LaserScan& scan : room) ASSERT_TRUE(first.PushScan(scan).ok());
    auto stream = second.OpenScanStream();
    for (const v1::LaserScan& scan : shifted) ASSERT_TRUE(stream->Write(scan).ok());
    ASSERT_TRUE(stream->Finish().ok());
    EXPECT_EQ(stream->duplicates(), 0u);
    absl::StatusOr<v1::Stats> first_stats = first.GetStats(), second_stats = second.GetStats();
    ASSERT_TRUE(first_stats.ok() && second_stats.ok());
    EXPECT_EQ(first_stats->scans(), 20u);
    EXPECT_EQ(second_stats->scans(), 20u);
    EXPECT_EQ(first_stats->scans_duplicate(), 0u);

    // Each map answers from its own scans: the room is mapped in the default map only.
    absl::StatusOr<v1::QueryPointsResponse> first_answer = first.QueryPoints(RoomPoints());
    absl::StatusOr<v1::QueryPointsResponse> second_answer = second.QueryPoints(RoomPoints());
    ASSERT_TRUE(first_answer.ok() && second_answer.ok());
    absl::StatusOr<std::shared_ptr<MapInstance>> floor2 = daemon.registry().Find("floor2");
    ASSERT_TRUE(floor2.ok());
    Eigen::Matrix2Xd points(2, 30);
    for (int i = 0; i < 30; ++i)
      points.col(i) << RoomPoints().points(i).x(), RoomPoints().points(i).y();
    absl::StatusOr<OccupancyQueryResult> expected = (*floor2)->map().Query(points);
    ASSERT_TRUE(expected.ok());
    int differ = 0;
    for (int i = 0; i < 30; ++i) {
      EXPECT_NEAR(second_answer->probability(i), expected->probability[i], 1e-12);
      differ += std::abs(first_answer->probability(i) - second_answer->probability(i)) > 0.05;
    }
    EXPECT_GT(differ, 10);

    // Hyperparameters are per map.
    absl::StatusOr<v1::Hyperparameters> hyperparameters = second.GetHyperparameters();
    ASSERT_TRUE(hyperparameters.ok());
    hyperparameters->set_alpha(hyperparameters->alpha() * 1.5);
    ASSERT_TRUE(second.SetHyperparameters(*hyperparameters).ok());
    floor2_hyperparameters = *second.GetHyperparameters();
    EXPECT_NE(first.GetHyperparameters()->alpha(), floor2_hyperparameters.alpha());

    // A stream writes one map.
    grpc::ClientContext context;
    auto mixed = second.stub().PushScans(&context);
    v1::PushScansRequest request;
    request.set_map_id("floor2");
    *request.mutable_scan() = shifted[0];
    ASSERT_TRUE(mixed->Write(request));
    request.set_map_id("default");
    *request.mutable_scan() = room[0];
    mixed->Write(request);
    mixed->WritesDone();
    v1::PushScansAck ack;
    while (mixed->Read(&ack)) {
    }
    const grpc::Status refused = mixed->Finish();
    EXPECT_EQ(refused.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(refused.error_message().find("map_id"), std::string::npos);

    // Watches: each map has its own epoch.
    v1::GridSpec grid;
    grid.set_min_x(0.0);
    grid.set_min_y(0.0);
    grid.set_resolution(0.5);
    grid.set_width(20);
    grid.set_height(20);
    auto first_watch = first.Watch(grid);
    auto second_watch = second.Watch(grid);
    absl::StatusOr<const client::WatchedGrid*> a = first_watch->Next(), b = second_watch->Next();
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_NE((*a)->map_epoch, (*b)->map_epoch);

    absl::StatusOr<v1::ListMapsResponse> maps = first.ListMaps();
    ASSERT_TRUE(maps.ok());
    ASSERT_EQ(maps->maps_size(), 2);
    EXPECT_EQ(maps->maps(0).map_id(), "default");
    EXPECT_EQ(maps->maps(1).map_id(), "floor2");
    EXPECT_EQ(maps->maps(1).scans(), 20u);
    floor2_before_restart = *second_answer;
  }

  // A restart recovers both maps, with floor2's own hyperparameters.
  {
    Daemon daemon(data);
    client::MapClient first = ClientOf(daemon, ""), second = ClientOf(daemon, "floor2");
    EXPECT_EQ(first.GetStats()->scans(), 20u);
    EXPECT_EQ(second.GetStats()->scans(), 20u);
    EXPECT_EQ(second.GetHyperparameters()->alpha(), floor2_hyperparameters.alpha());
    absl::StatusOr<v1::QueryPointsResponse> again = second.QueryPoints(RoomPoints());
    ASSERT_TRUE(again.ok());
    for (int i = 0; i < 30; ++i) {
      // The new alpha was set after the answer before the restart; compare the latent field.
      EXPECT_NEAR(again->mean(i), floor2_before_restart.mean(i), 1e-9);
      EXPECT_NEAR(again->variance(i), floor2_before_restart.variance(i), 1e-9);
    }

    // Deleting needs confirmation, never takes the default map, and is for good.
    v1::DeleteMapRequest unconfirmed;
    unconfirmed.set_map_id("floor2");
    v1::DeleteMapResponse deleted;
    grpc::ClientContext context;
    EXPECT_EQ(first.stub().DeleteMap(&context, unconfirmed, &deleted).error_code(),
              grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_EQ(first.DeleteMap("default").code(), absl::StatusCode::kInvalidArgument);
    EXPECT_EQ(first.DeleteMap("floor3").code(), absl::StatusCode::kNotFound);
    ASSERT_TRUE(first.DeleteMap("floor2").ok());
    EXPECT_EQ(second.GetStats().status().code(), absl::StatusCode::kNotFound);
    EXPECT_FALSE(std::filesystem::exists(data + "/maps/floor2"));
    EXPECT_EQ(first.ListMaps()->maps_size(), 1);
    EXPECT_EQ(first.GetStats()->scans(), 20u);
  }
  {
    Daemon daemon(data);
    EXPECT_EQ(ClientOf(daemon, "floor2").GetStats().status().code(), absl::StatusCode::kNotFound);
    EXPECT_EQ(ClientOf(daemon, "").GetStats()->scans(), 20u);
  }
}

}  // namespace
}  // namespace gpmap::server

namespace gpmap::server {
namespace {

// CreateMap refuses a map beyond max_maps (the default map counts) with RESOURCE_EXHAUSTED
// naming the key, creates nothing for it, and takes one again once a map is deleted; a data
// directory that holds more maps than a later, lower limit still opens every one of them.
TEST(MapRegistryTest, CreateMapStopsAtMaxMapsAndExistingMapsAlwaysOpen) {
  testing::TemporaryDirectory directory("gpmap_map_registry_test");
  const std::string data = directory.File("data");
  {
    Daemon daemon(data, {.max_maps = 3});
    client::MapClient admin = ClientOf(daemon, "");
    ASSERT_TRUE(admin.CreateMap("floor1").ok());
    ASSERT_TRUE(admin.CreateMap("floor2").ok());
    const absl::Status refused = admin.CreateMap("floor3");
    EXPECT_EQ(refused.code(), absl::StatusCode::kResourceExhausted) << refused;
    EXPECT_NE(refused.message().find("max_maps"), std::string::npos) << refused.message();
    EXPECT_FALSE(std::filesystem::exists(std::filesystem::path(data) / "maps" / "floor3"));
    EXPECT_EQ(ClientOf(daemon, "floor3").GetStats().status().code(), absl::StatusCode::kNotFound);
    absl::StatusOr<v1::ListMapsResponse> listed = admin.ListMaps();
    ASSERT_TRUE(listed.ok()) << listed.status();
    EXPECT_EQ(listed->maps_size(), 3);
    ASSERT_TRUE(admin.DeleteMap("floor1").ok());
    EXPECT_TRUE(admin.CreateMap("floor3").ok());
  }
  Daemon lower(data, {.max_maps = 1});
  absl::StatusOr<v1::ListMapsResponse> listed = ClientOf(lower, "").ListMaps();
  ASSERT_TRUE(listed.ok()) << listed.status();
  EXPECT_EQ(listed->maps_size(), 3);  // default, floor2, floor3
  EXPECT_TRUE(ClientOf(lower, "floor3").GetStats().ok());
  EXPECT_EQ(ClientOf(lower, "").CreateMap("floor4").code(), absl::StatusCode::kResourceExhausted);
}

}  // namespace
}  // namespace gpmap::server
