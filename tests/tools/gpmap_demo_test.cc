// gpmap-demo end to end: it writes real PNG pictures and its map agrees with the simulated
// room's ground truth.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

namespace {

double Field(const std::string& json, const std::string& key) {
  const size_t at = json.find("\"" + key + "\":");
  EXPECT_NE(at, std::string::npos) << key << " missing in " << json;
  return std::stod(json.substr(at + key.size() + 3));
}

TEST(GpmapDemoTest, WritesPicturesOfAMapThatMatchesTheTruth) {
  const std::filesystem::path directory =
      std::filesystem::temp_directory_path() / ("gpmap_demo_test_" + std::to_string(::getpid()));
  const std::string command =
      std::string(GPMAP_DEMO_BINARY) + " --grid 80 --out-dir " + directory.string() + " 2>&1";
  FILE* pipe = popen(command.c_str(), "r");
  std::string output;
  char buffer[4096];
  while (size_t n = fread(buffer, 1, sizeof buffer, pipe)) output.append(buffer, n);
  const int status = pclose(pipe);
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << output;
  // The thesis's setting: 50 scans of 6 beams, about 600 measurements, active sampling keeps
  // a fraction of them.
  EXPECT_GT(Field(output, "measurements"), 500);
  EXPECT_LT(Field(output, "kept"), 0.5 * Field(output, "measurements"));
  EXPECT_GT(Field(output, "kept"), 50);
  EXPECT_GT(Field(output, "classified_fraction"), 0.2);
  EXPECT_GT(Field(output, "classified_correct"), 0.85);
  for (const char* name : {"demo_map.png", "demo_variance.png"}) {
    std::ifstream png(directory / name, std::ios::binary);
    char signature[8] = {};
    png.read(signature, 8);
    EXPECT_EQ(std::string(signature + 1, 3), "PNG") << name;
  }
  std::filesystem::remove_all(directory);
}

}  // namespace
