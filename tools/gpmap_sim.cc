// gpmap-sim: simulated laser data with ground truth (the thesis's figs 5.5-5.9 setting).
//
//   gpmap-sim --log FILE [--truth FILE.pgm] [--poses 50] [--beams 6] [--range-max 8]
//             [--noise 0.01] [--seed 7] [--truth-resolution 0.05]
//
// Writes the scans as a CARMEN log (ROBOTLASER1 records) and, if asked, the ground-truth
// occupancy raster as a map_server PGM + YAML pair (occupied black, free white). Prints a JSON
// summary. Exit codes: 0 success, 2 bad arguments, 1 I/O failure.
#include <CLI/CLI.hpp>
#include <cmath>
#include <filesystem>
#include <iostream>

#include "gpmap/io/map_server_format.h"
#include "gpmap/sim/simulator.h"

int main(int argc, char** argv) {
  CLI::App app{
      "gpmap-sim: simulated laser scans of the thesis's room, as a CARMEN log with ground truth"};
  std::string log_path, truth_path;
  int poses = 50;
  gpmap::SimulatedLaser laser;
  std::uint64_t seed = 7;
  double resolution = 0.05;
  app.add_option("--log", log_path, "CARMEN log to write")->required();
  app.add_option("--truth", truth_path, "ground-truth PGM to write (a .yaml is written beside it)");
  app.add_option("--poses", poses, "scans along the loop")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--beams", laser.beams, "beams per scan, spread over 180 degrees")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  app.add_option("--range-max", laser.range_max, "laser range (metres)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--noise", laser.range_noise, "range noise standard deviation (metres)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  app.add_option("--seed", seed, "random seed")->capture_default_str();
  app.add_option("--truth-resolution", resolution, "cell size of the truth raster (metres)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return 2;
  }
  if (absl::Status status = laser.Validate(); !status.ok()) {
    std::cerr << "gpmap-sim: " << status.message() << "\n";
    return 2;
  }
  const gpmap::SimulatedWorld world = gpmap::SimulatedWorld::ThesisRoom();
  const auto scans = gpmap::SimulateScans(world, gpmap::ThesisTrajectory(poses), laser, seed);
  if (absl::Status status = gpmap::WriteCarmenLog(log_path, scans); !status.ok()) {
    std::cerr << "gpmap-sim: " << status.message() << "\n";
    return 1;
  }
  int returns = 0;
  for (const auto& scan : scans) {
    for (double range : scan.ranges) returns += range < laser.range_max ? 1 : 0;
  }
  std::cout << "{\"log\":\"" << log_path << "\",\"scans\":" << scans.size()
            << ",\"beams\":" << scans.size() * laser.beams << ",\"returns\":" << returns;
  if (!truth_path.empty()) {
    const Eigen::Vector4d bounds = world.Bounds();
    const int columns = static_cast<int>(std::ceil((bounds[2] - bounds[0]) / resolution));
    const int rows = static_cast<int>(std::ceil((bounds[3] - bounds[1]) / resolution));
    gpmap::MapServerMetadata metadata;
    metadata.resolution = resolution;
    metadata.origin_x = bounds[0];
    metadata.origin_y = bounds[1];
    const std::string yaml_path =
        std::filesystem::path(truth_path).replace_extension(".yaml").string();
    if (absl::Status status = gpmap::WriteMapServerFiles(
            gpmap::TruthRaster(world, bounds[0], bounds[1], resolution, columns, rows), metadata,
            truth_path, yaml_path);
        !status.ok()) {
      std::cerr << "gpmap-sim: " << status.message() << "\n";
      return 1;
    }
    std::cout << ",\"truth\":\"" << truth_path << "\",\"truth_yaml\":\"" << yaml_path << "\"";
  }
  std::cout << "}\n";
  return 0;
}
