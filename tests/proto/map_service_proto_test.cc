// The gpmap.v1 API as compiled: the service's methods and their streaming kinds, and the scan
// message's wire shape (field numbers are the contract with deployed clients: changing one
// breaks them, so this test fails first).
#include <gtest/gtest.h>

#include <type_traits>

#include "gpmap/v1/map_service.grpc.pb.h"
#include "gpmap/v1/map_service.pb.h"

namespace {

TEST(MapServiceProtoTest, TheServiceHasItsMethodsWithTheirStreamingKinds) {
  const google::protobuf::ServiceDescriptor* service =
      gpmap::v1::LaserScan::descriptor()->file()->FindServiceByName("MapService");
  ASSERT_NE(service, nullptr);
  EXPECT_EQ(service->full_name(), "gpmap.v1.MapService");
  // The gRPC stubs were generated for it.
  EXPECT_STREQ(gpmap::v1::MapService::service_full_name(), "gpmap.v1.MapService");
  static_assert(std::is_class_v<gpmap::v1::MapService::Stub>);
  static_assert(std::is_class_v<gpmap::v1::MapService::CallbackService>);
  struct Expected {
    const char* name;
    bool client_streaming, server_streaming;
  };
  const Expected expected[] = {
      {"PushScans", true, true},
      {"PushScan", false, false},
      {"QueryPoints", false, false},
      {"QueryGrid", false, true},
      {"QueryPaths", false, false},
      {"QueryFrontiers", false, false},
      {"WatchMap", false, true},
      {"GetBounds", false, false},
      {"ListSubmaps", false, false},
      {"StartTraining", false, false},
      {"GetTraining", false, false},
      {"GetHyperparameters", false, false},
      {"SetHyperparameters", false, false},
      {"GetStats", false, false},
      {"Snapshot", false, false},
      {"Reset", false, false},
      {"CreateMap", false, false},
      {"ListMaps", false, false},
      {"DeleteMap", false, false},
  };
  EXPECT_EQ(service->method_count(), static_cast<int>(std::size(expected)));
  for (const Expected& e : expected) {
    const google::protobuf::MethodDescriptor* method = service->FindMethodByName(e.name);
    ASSERT_NE(method, nullptr) << e.name;
    EXPECT_EQ(method->client_streaming(), e.client_streaming) << e.name;
    EXPECT_EQ(method->server_streaming(), e.server_streaming) << e.name;
  }
}

TEST(MapServiceProtoTest, AScanRoundTripsAndKeepsItsFieldNumbers) {
  gpmap::v1::LaserScan scan;
  scan.set_source_id("robot-1");
  scan.set_seq(42);
  scan.set_timestamp(12.5);
  scan.mutable_pose()->set_x(1.0);
  scan.mutable_pose()->set_y(-2.0);
  scan.mutable_pose()->set_theta(0.5);
  scan.set_angle_min(-1.5f);
  scan.set_angle_increment(0.01f);
  scan.set_range_min(0.1f);
  scan.set_range_max(30.0f);
  for (int i = 0; i < 300; ++i) scan.add_ranges(1.0f + 0.01f * i);
  const std::string bytes = scan.SerializeAsString();
  gpmap::v1::LaserScan back;
  ASSERT_TRUE(back.ParseFromString(bytes));
  EXPECT_EQ(back.source_id(), "robot-1");
  EXPECT_EQ(back.seq(), 42u);
  EXPECT_EQ(back.pose().theta(), 0.5);
  ASSERT_EQ(back.ranges_size(), 300);
  EXPECT_EQ(back.ranges(299), 1.0f + 0.01f * 299);
  // Packed floats: 300 readings cost 4 bytes each plus a few bytes of framing.
  EXPECT_LT(bytes.size(), 300u * 4 + 100);
  const google::protobuf::Descriptor* d = gpmap::v1::LaserScan::descriptor();
  const std::pair<const char*, int> numbers[] = {
      {"source_id", 1},       {"seq", 2},       {"timestamp", 3}, {"pose", 4},  {"angle_min", 5},
      {"angle_increment", 6}, {"range_min", 7}, {"range_max", 8}, {"ranges", 9}};
  for (const auto& [name, number] : numbers) {
    ASSERT_NE(d->FindFieldByName(name), nullptr) << name;
    EXPECT_EQ(d->FindFieldByName(name)->number(), number) << name;
  }
}

}  // namespace
