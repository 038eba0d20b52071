// map_server output: PGM bytes and YAML fields as ROS map_server reads them.
#include "gpmap/io/map_server_format.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include "gpmap/io/grid_files.h"

namespace gpmap {
namespace {

std::string ReadAll(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

TEST(MapServerFormatTest, WritesPgmAndYamlThatRoundTripTheProbabilities) {
  const std::filesystem::path directory =
      std::filesystem::temp_directory_path() / ("map_server_test_" + std::to_string(::getpid()));
  std::filesystem::create_directories(directory);
  Eigen::MatrixXd p(3, 2);                            // 3 columns (x), 2 rows (y)
  p << 0.0, 1.0,                                      //
      0.5, std::numeric_limits<double>::quiet_NaN(),  //
      0.8, 0.2;
  MapServerMetadata metadata;
  metadata.resolution = 0.1;
  metadata.origin_x = -1.5;
  metadata.origin_y = 2.0;
  ASSERT_TRUE(WriteMapServerFiles(p, metadata, (directory / "map.pgm").string(),
                                  (directory / "map.yaml").string())
                  .ok());
  const std::string pgm = ReadAll(directory / "map.pgm");
  const std::string header = "P5\n3 2\n255\n";
  ASSERT_EQ(pgm.substr(0, header.size()), header);
  ASSERT_EQ(pgm.size(), header.size() + 6);
  auto pixel = [&](int x, int row) {
    return static_cast<unsigned char>(pgm[header.size() + row * 3 + x]);
  };
  // Top row is y = 1.
  EXPECT_EQ(pixel(0, 0), 0);    // p = 1: occupied, black
  EXPECT_EQ(pixel(1, 0), 205);  // unknown
  EXPECT_EQ(pixel(2, 0), 204);  // p = 0.2
  EXPECT_EQ(pixel(0, 1), 255);  // p = 0: free, white
  EXPECT_EQ(pixel(1, 1), 128);  // p = 0.5 -> round(127.5)
  EXPECT_EQ(pixel(2, 1), 51);   // p = 0.8
  // map_server's reading of a pixel: p = (255 - value) / 255.
  EXPECT_NEAR((255.0 - pixel(2, 1)) / 255.0, 0.8, 0.5 / 255.0);
  const std::string yaml = ReadAll(directory / "map.yaml");
  EXPECT_NE(yaml.find("image: map.pgm\n"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("resolution: 0.1\n"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("origin: [-1.5, 2, 0.0]\n"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("negate: 0\n"), std::string::npos);
  EXPECT_NE(yaml.find("occupied_thresh: 0.65\n"), std::string::npos);
  EXPECT_NE(yaml.find("free_thresh: 0.196\n"), std::string::npos);
  EXPECT_FALSE(std::filesystem::exists(directory / "map.pgm.tmp"));
  std::filesystem::remove_all(directory);
}

TEST(MapServerFormatTest, RejectsBadInput) {
  MapServerMetadata metadata;
  EXPECT_EQ(
      WriteMapServerFiles(Eigen::MatrixXd(0, 0), metadata, "/tmp/x.pgm", "/tmp/x.yaml").code(),
      absl::StatusCode::kInvalidArgument);
  metadata.resolution = 0;
  EXPECT_EQ(WriteMapServerFiles(Eigen::MatrixXd::Zero(2, 2), metadata, "/tmp/x.pgm", "/tmp/x.yaml")
                .code(),
            absl::StatusCode::kInvalidArgument);
  MapServerMetadata swapped;
  swapped.free_threshold = 0.9;
  EXPECT_EQ(
      WriteMapServerFiles(Eigen::MatrixXd::Zero(2, 2), swapped, "/tmp/x.pgm", "/tmp/x.yaml").code(),
      absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(WriteMapServerFiles(Eigen::MatrixXd::Zero(2, 2), MapServerMetadata{},
                                "/nonexistent/dir/x.pgm", "/nonexistent/dir/x.yaml")
                .code(),
            absl::StatusCode::kInternal);
}

// The tools' grid writer: row-major values (row 0 at min_y) to the same PGM bytes as the
// matrix form above, the YAML beside the PGM, and an error naming the endings for others.
TEST(GridFilesTest, WritesRowMajorGridsAsMapServerFilesByExtension) {
  const std::filesystem::path directory =
      std::filesystem::temp_directory_path() / ("grid_files_test_" + std::to_string(::getpid()));
  std::filesystem::create_directories(directory);
  GridValues grid;
  grid.width = 3;
  grid.height = 2;
  grid.min_x = -1.5;
  grid.min_y = 2.0;
  grid.resolution = 0.1;
  grid.probability.resize(6);
  grid.probability << 0.0, 0.5, 0.8,  // row y = 0
      1.0, std::numeric_limits<double>::quiet_NaN(), 0.2;
  grid.occupied_threshold = 0.65;
  grid.free_threshold = 0.196;
  ASSERT_TRUE(WriteGridFile((directory / "grid.pgm").string(), grid).ok());
  const std::string pgm = ReadAll(directory / "grid.pgm");
  const std::string header = "P5\n3 2\n255\n";
  ASSERT_EQ(pgm.size(), header.size() + 6);
  const std::string pixels = pgm.substr(header.size());
  // Top row first: y = 1 is 1.0, NaN, 0.2; then y = 0 is 0.0, 0.5, 0.8.
  EXPECT_EQ(pixels, std::string({'\x00', '\xcd', '\xcc', '\xff', '\x80', '\x33'}));
  const std::string yaml = ReadAll(directory / "grid.yaml");
  EXPECT_NE(yaml.find("image: grid.pgm\n"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("origin: [-1.5, 2, 0.0]\n"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("occupied_thresh: 0.65\n"), std::string::npos) << yaml;

  ASSERT_TRUE(WriteGridFile((directory / "grid.png").string(), grid).ok());
  EXPECT_EQ(ReadAll(directory / "grid.png").substr(1, 3), "PNG");
  const absl::Status no_variance = WriteVariancePng((directory / "v.png").string(), grid);
  EXPECT_EQ(no_variance.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(no_variance.message().find("variance has 0 values for 3 x 2"), std::string::npos)
      << no_variance;
  const absl::Status unknown = WriteGridFile((directory / "grid.jpg").string(), grid);
  EXPECT_EQ(unknown.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(unknown.message().find(".png or .pgm"), std::string::npos) << unknown;
  std::filesystem::remove_all(directory);
}

}  // namespace
}  // namespace gpmap
