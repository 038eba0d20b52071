// The YAML map: section: every key reaches OccupancyMapOptions, typos and wrong types are
// errors that name the key and line.
#include "gpmap/map/map_config.h"

#include <gtest/gtest.h>

#include "gpmap/map/occupancy_map.h"

namespace gpmap {
namespace {

TEST(MapConfigTest, ReadsEveryKey) {
  auto options = ParseMapConfig(R"yaml(
server: {listen: "127.0.0.1:0"}   # other sections are not this parser's business
map:
  kernel: "matern3(ell=0.4,sf2=1.2)"
  noise_variance: 0.03
  alpha: 3.5
  beta: -0.4
  tile_size: 4.0
  max_split_depth: 2
  committee_margin: 0.5
  free_space: segments
  free_point_spacing: 0.25
  max_segment_length: 0.8
  kl_threshold: 1.5
  max_observations: 250
  fusion: robust
  occupied_threshold: 0.9
  free_threshold: 0.1
  training_reservoir_scans: 50
  sensor:
    free_end_margin: 0.2
    usable_range: 12
    beam_stride: 2
    min_travel: 0.5
)yaml");
  ASSERT_TRUE(options.ok()) << options.status();
  EXPECT_EQ(options->kernel, "matern3(ell=0.4,sf2=1.2)");
  EXPECT_EQ(options->noise_variance, 0.03);
  EXPECT_EQ(options->calibration.alpha, 3.5);
  EXPECT_EQ(options->calibration.beta, -0.4);
  EXPECT_EQ(options->tile_size, 4.0);
  EXPECT_EQ(options->max_split_depth, 2);
  EXPECT_EQ(options->committee_margin, 0.5);
  EXPECT_EQ(options->free_space, FreeSpaceModel::kSegments);
  EXPECT_EQ(options->free_point_spacing, 0.25);
  EXPECT_EQ(options->max_segment_length, 0.8);
  EXPECT_EQ(options->submap.kl_threshold, 1.5);
  EXPECT_EQ(options->submap.max_observations, 250);
  EXPECT_EQ(options->fusion, FusionKind::kRobust);
  EXPECT_EQ(options->occupied_threshold, 0.9);
  EXPECT_EQ(options->free_threshold, 0.1);
  EXPECT_EQ(options->training_reservoir_scans, 50);
  EXPECT_EQ(options->sensor.free_end_margin, 0.2);
  EXPECT_EQ(options->sensor.usable_range, 12.0);
  EXPECT_EQ(options->sensor.beam_stride, 2);
  EXPECT_EQ(options->sensor.min_travel, 0.5);
}

TEST(MapConfigTest, ReadsTheNonStationarySection) {
  auto options = ParseMapConfig(R"yaml(
map:
  kernel: "matern5(ell=0.6,sf2=2)"
  non_stationary:
    enabled: true
    support_per_side: 4
    prior_variance: 0.3
    correlation_length: 0.9
    process_noise: 0.02
    max_log_offset: 1.5
    min_observations: 40
    max_observations: 150
    max_evaluations: 30
)yaml");
  ASSERT_TRUE(options.ok()) << options.status();
  const NonStationaryMapOptions& n = options->non_stationary;
  EXPECT_TRUE(n.enabled);
  EXPECT_EQ(n.support_per_side, 4);
  EXPECT_EQ(n.prior_variance, 0.3);
  EXPECT_EQ(n.correlation_length, 0.9);
  EXPECT_EQ(n.process_noise, 0.02);
  EXPECT_EQ(n.max_log_offset, 1.5);
  EXPECT_EQ(n.min_observations, 40);
  EXPECT_EQ(n.max_observations, 150);
  EXPECT_EQ(n.max_evaluations, 30);
  EXPECT_FALSE(OccupancyMapOptions{}.non_stationary.enabled);
  auto typo = ParseMapConfig("map:\n  non_stationary:\n    enable: true\n");
  ASSERT_FALSE(typo.ok());
  EXPECT_NE(typo.status().message().find("map.non_stationary.enable"), std::string::npos)
      << typo.status();
  auto segments =
      ParseMapConfig("map:\n  free_space: segments\n  non_stationary: {enabled: true}\n");
  ASSERT_FALSE(segments.ok());
  EXPECT_NE(segments.status().message().find("free_space: points"), std::string::npos)
      << segments.status();
}

TEST(MapConfigTest, AbsentKeysKeepTheDefaults) {
  auto options = ParseMapConfig("map: {tile_size: 3.0}\n");
  ASSERT_TRUE(options.ok());
  EXPECT_EQ(options->tile_size, 3.0);
  EXPECT_EQ(options->kernel, OccupancyMapOptions{}.kernel);
  EXPECT_TRUE(ParseMapConfig("").ok());
}

TEST(MapConfigTest, ErrorsNameTheKeyAndLine) {
  auto typo = ParseMapConfig("map:\n  tile_sise: 2\n");
  ASSERT_FALSE(typo.ok());
  EXPECT_NE(typo.status().message().find("map.tile_sise"), std::string::npos) << typo.status();
  EXPECT_NE(typo.status().message().find("line 2"), std::string::npos) << typo.status();
  auto nested = ParseMapConfig("map:\n  sensor:\n    range: 3\n");
  EXPECT_NE(nested.status().message().find("map.sensor.range"), std::string::npos);
  auto type = ParseMapConfig("map:\n  max_observations: lots\n");
  ASSERT_FALSE(type.ok());
  EXPECT_NE(type.status().message().find("max_observations: expected an integer"),
            std::string::npos)
      << type.status();
  auto value = ParseMapConfig("map: {fusion: median}\n");
  EXPECT_NE(value.status().message().find("median"), std::string::npos);
  auto invalid = ParseMapConfig("map: {tile_size: -1}\n");
  EXPECT_EQ(invalid.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(invalid.status().message().find("tile_size"), std::string::npos);
  EXPECT_FALSE(ParseMapConfig("map: [1, 2").ok());
  // Bounds checked without overflow (2 * min_per_label was an int overflow: a fuzzer's find).
  for (const char* count : {"2147483647", "1377247878", "16385"}) {
    auto huge = ParseMapConfig(std::string("map:\n  held_out_calibration:\n    min_per_label: ") +
                               count + "\n");
    ASSERT_FALSE(huge.ok()) << count;
    EXPECT_NE(huge.status().message().find("min_per_label"), std::string::npos) << huge.status();
  }
  EXPECT_TRUE(ParseMapConfig("map:\n  held_out_calibration:\n    min_per_label: 16384\n").ok());
  EXPECT_EQ(LoadMapConfig("/nonexistent/gpmap.yaml").status().code(), absl::StatusCode::kNotFound);
}

// One table drives the reader, the reference and the snapshot: the reference written from
// values other than the defaults reads back to exactly them, compared through the snapshot,
// which stores every option; the default reference reads back to the defaults.
TEST(MapConfigTest, TheReferenceReadsBackToTheValuesItWasWrittenFrom) {
  OccupancyMapOptions custom;
  custom.kernel = "matern3(ell=0.7,sf2=1.5)";
  custom.noise_variance = 0.0375;
  custom.calibration = {4.25, -0.125};
  custom.tile_size = 3.0;
  custom.max_split_depth = 2;
  custom.committee_margin = 0.25;
  custom.free_space = FreeSpaceModel::kSegments;
  custom.free_point_spacing = 0.375;
  custom.max_segment_length = 0.75;
  custom.submap = {0.25, 123};
  custom.fusion = FusionKind::kRobust;
  custom.max_full_fusion_points = 99;
  custom.occupied_threshold = 0.8;
  custom.free_threshold = 0.15;
  custom.quadrature = {5.5, 3, 77, false};
  custom.training_reservoir_scans = 17;
  custom.classes.num_classes = 3;
  custom.classes.min_spacing = 0.2;
  custom.classes.max_points_per_tile = 150;
  custom.sensor.free_end_margin = 0.05;
  custom.sensor.usable_range = 4.5;
  custom.sensor.max_range = 30.0;
  custom.sensor.beam_stride = 2;
  custom.sensor.min_travel = 0.1;
  custom.max_extent = 5000.0;
  custom.max_beams_per_scan = 1081;
  custom.max_candidates_per_scan = 4321;
  ASSERT_TRUE(custom.Validate().ok()) << custom.Validate();
  for (const OccupancyMapOptions& values : {custom, OccupancyMapOptions()}) {
    const std::string reference = "map:\n" + MapConfigReference("  ", values);
    absl::StatusOr<OccupancyMapOptions> parsed = ParseMapConfig(reference);
    ASSERT_TRUE(parsed.ok()) << parsed.status() << "\n" << reference;
    auto expected = OccupancyMap::Create(values);
    auto read = OccupancyMap::Create(*parsed);
    ASSERT_TRUE(expected.ok() && read.ok());
    EXPECT_EQ((*read)->SerializeSnapshot(), (*expected)->SerializeSnapshot()) << reference;
  }
  // An enum's error lists the choices.
  absl::StatusOr<OccupancyMapOptions> wrong = ParseMapConfig("map: {fusion: bcm}");
  EXPECT_EQ(wrong.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(wrong.status().message().find("map.fusion: unknown value 'bcm' (choices: slim, "
                                          "robust, full)"),
            std::string::npos)
      << wrong.status();
  absl::StatusOr<OccupancyMapOptions> order = ParseMapConfig("map: {quadrature: {max_order: 2}}");
  EXPECT_NE(order.status().message().find("min_order <= max_order"), std::string::npos)
      << order.status();
}

}  // namespace
}  // namespace gpmap
