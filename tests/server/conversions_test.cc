// Wire <-> engine conversions: scans round-trip (ranges as floats), bad scans and grids are
// INVALID_ARGUMENT with a readable message, status codes map one to one, hyperparameters by name.
#include "conversions.h"

#include <gtest/gtest.h>

#include <cmath>

namespace gpmap::server {
namespace {

LaserScan EngineScan() {
  LaserScan scan;
  scan.source_id = "robot-7";
  scan.seq = 12;
  scan.timestamp = 3.25;
  scan.pose = {1.5, -2.0, 0.25};
  scan.angle_min = -1.5;
  scan.angle_increment = 0.5;
  scan.range_min = 0.1;
  scan.range_max = 20.0;
  scan.ranges = {1.0, 2.5, 30.0, std::nan("")};
  return scan;
}

TEST(ConversionsTest, ScansRoundTrip) {
  v1::LaserScan wire;
  ToProto(EngineScan(), &wire);
  auto back = FromProto(wire);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->source_id, "robot-7");
  EXPECT_EQ(back->seq, 12u);
  EXPECT_EQ(back->pose.y, -2.0);
  EXPECT_EQ(back->angle_increment, 0.5);
  ASSERT_EQ(back->ranges.size(), 4u);
  EXPECT_EQ(back->ranges[1], 2.5);
  EXPECT_TRUE(std::isnan(back->ranges[3]));  // kept: the sensor model skips and counts it
}

TEST(ConversionsTest, BadScansAreInvalidArguments) {
  v1::LaserScan wire;
  ToProto(EngineScan(), &wire);
  v1::LaserScan nan_pose = wire;
  nan_pose.mutable_pose()->set_x(std::nan(""));
  auto status = FromProto(nan_pose).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("robot-7/12"), std::string::npos) << status;
  v1::LaserScan empty = wire;
  empty.clear_ranges();
  EXPECT_EQ(FromProto(empty).status().code(), absl::StatusCode::kInvalidArgument);
  v1::LaserScan anonymous = wire;
  anonymous.clear_source_id();
  EXPECT_EQ(FromProto(anonymous).status().code(), absl::StatusCode::kInvalidArgument);
  v1::LaserScan limits = wire;
  limits.set_range_max(0.05f);  // below range_min
  EXPECT_EQ(FromProto(limits).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(ConversionsTest, StatusCodesMapOneToOne) {
  EXPECT_TRUE(ToGrpcStatus(absl::OkStatus()).ok());
  const std::pair<absl::Status, grpc::StatusCode> cases[] = {
      {absl::InvalidArgumentError("bad"), grpc::StatusCode::INVALID_ARGUMENT},
      {absl::FailedPreconditionError("state"), grpc::StatusCode::FAILED_PRECONDITION},
      {absl::ResourceExhaustedError("queue"), grpc::StatusCode::RESOURCE_EXHAUSTED},
      {absl::UnavailableError("draining"), grpc::StatusCode::UNAVAILABLE},
      {absl::NotFoundError("snapshot"), grpc::StatusCode::NOT_FOUND},
      {absl::DataLossError("checksum"), grpc::StatusCode::DATA_LOSS},
      {absl::InternalError("disk"), grpc::StatusCode::INTERNAL},
  };
  for (const auto& [status, code] : cases) {
    const grpc::Status converted = ToGrpcStatus(status);
    EXPECT_EQ(converted.error_code(), code) << status;
    EXPECT_EQ(converted.error_message(), status.message());
  }
}

TEST(ConversionsTest, GridsAreCheckedAgainstTheLimit) {
  v1::GridSpec wire;
  wire.set_min_x(-1.0);
  wire.set_min_y(2.0);
  wire.set_resolution(0.05);
  wire.set_width(100);
  wire.set_height(50);
  auto grid = FromProto(wire, 10'000);
  ASSERT_TRUE(grid.ok());
  EXPECT_EQ(grid->cells(), 5000);
  EXPECT_EQ(grid->min_y, 2.0);
  const absl::Status too_big = FromProto(wire, 4999).status();
  EXPECT_EQ(too_big.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(too_big.message().find("5000"), std::string::npos);
  wire.set_resolution(0.0);
  EXPECT_FALSE(FromProto(wire, 10'000).ok());
}

TEST(ConversionsTest, QueryResultsAndHyperparameters) {
  OccupancyQueryResult result;
  result.probability = Eigen::Vector2d(0.9, 0.2);
  result.mean = Eigen::Vector2d(0.8, -0.7);
  result.variance = Eigen::Vector2d(0.01, 0.02);
  result.classes = {OccupancyClass::kOccupied, OccupancyClass::kFree};
  v1::QueryPointsResponse response;
  ToProto(result, &response);
  ASSERT_EQ(response.probability_size(), 2);
  EXPECT_EQ(response.mean(1), -0.7);
  EXPECT_EQ(response.classes(0), v1::OCCUPANCY_CLASS_OCCUPIED);
  EXPECT_EQ(response.classes(1), v1::OCCUPANCY_CLASS_FREE);

  const std::vector<std::string> names = {"0.sf2", "0.ell", "log_noise_variance"};
  MapHyperparameters h;
  h.gp = Eigen::Vector3d(0.1, -1.2, -4.0);
  h.calibration = {3.0, -0.4};
  v1::Hyperparameters wire;
  ToProto(h, names, &wire);
  auto back = FromProto(wire, names);
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(back->gp, h.gp);
  EXPECT_EQ(back->calibration.beta, -0.4);
  wire.mutable_gp()->erase("0.ell");
  EXPECT_NE(FromProto(wire, names).status().message().find("0.ell is missing"), std::string::npos);
  ToProto(h, names, &wire);
  (*wire.mutable_gp())["1.ell"] = 0.0;
  EXPECT_NE(FromProto(wire, names).status().message().find("unknown hyperparameter 1.ell"),
            std::string::npos);
}

}  // namespace
}  // namespace gpmap::server
