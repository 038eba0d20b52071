// gpmap-demo: the thesis's simulated experiment (section 5.3.1, figs 5.5-5.9) in one command.
//
// The simulator's 10 x 10 m room with boxes and discs; a robot takes 50 scans of 6 beams along a
// loop. The sensor model turns each beam into a free-space segment (label -1, the mean of the
// latent function along it) and, where it hits, an occupied point (label +1): 600 measurements
// at most. They are added with
// active sampling (threshold 2), alpha and beta are fitted by LOO-CV, and the map is queried on
// a 200 x 200 grid. Writes the classified map (occupied red, free blue, unknown green) and the
// variance map as PNG files and prints a JSON summary, including accuracy against the truth.
//
// This is the project's main job until the daemon exists.
#include <CLI/CLI.hpp>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <vector>

#include "gpmap/gp/active_sampling.h"
#include "gpmap/gp/gaussian_process.h"
#include "gpmap/gp/learning.h"
#include "gpmap/gp/probabilistic_least_squares.h"
#include "gpmap/io/grid_files.h"
#include "gpmap/map/sensor_model.h"
#include "gpmap/sim/simulator.h"

namespace {

struct Settings {
  std::string out_dir = "out";
  int poses = 50, beams = 6, grid = 200;
  double threshold = 2.0, noise = 0.01;
};

// The thesis room's scans along its trajectory, as observations: every beam gives free space to
// 0.1 m short of the return (-1) and the return itself (+1); beams without a return give free
// space up to the laser's range.
absl::StatusOr<gpmap::Observations> SimulateMeasurements(const Settings& settings,
                                                         const gpmap::SimulatedWorld& world) {
  gpmap::SimulatedLaser laser;
  laser.beams = settings.beams;
  const std::vector<gpmap::LaserScan> scans =
      gpmap::SimulateScans(world, gpmap::ThesisTrajectory(settings.poses), laser, 7);
  gpmap::SensorModel sensor({.usable_range = laser.range_max});
  gpmap::Observations measurements(2);
  for (const gpmap::LaserScan& scan : scans) {
    absl::StatusOr<gpmap::ScanObservations> converted = sensor.Convert(scan);
    if (!converted.ok()) return converted.status();
    measurements.Append(converted->observations);
  }
  return measurements;
}

// The classified grid's share of confident cells and how many of those match the world.
struct Accuracy {
  int confident = 0, correct = 0;
};

Accuracy Score(const gpmap::SimulatedWorld& world, const gpmap::GridValues& grid) {
  Accuracy accuracy;
  for (int y = 0; y < grid.height; ++y) {
    for (int x = 0; x < grid.width; ++x) {
      const double p = grid.probability[y * grid.width + x];
      if (!(p >= grid.occupied_threshold || p <= grid.free_threshold)) continue;
      ++accuracy.confident;
      const Eigen::Vector2d centre((x + 0.5) * grid.resolution, (y + 0.5) * grid.resolution);
      const bool truth = world.IsOccupied(centre, 0.75 * grid.resolution + 0.1);
      accuracy.correct += (p >= grid.occupied_threshold) == truth ? 1 : 0;
    }
  }
  return accuracy;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"gpmap-demo: the thesis's simulated mapping experiment, written as PNG pictures"};
  Settings settings;
  app.add_option("--out-dir", settings.out_dir, "where the pictures go")->capture_default_str();
  app.add_option("--poses", settings.poses, "scans along the path")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--beams", settings.beams, "beams per scan")
      ->capture_default_str()
      ->check(CLI::Range(2, 1000));
  app.add_option("--threshold", settings.threshold, "active sampling KL threshold (0 keeps all)")
      ->capture_default_str();
  app.add_option("--noise", settings.noise, "GP noise variance")->capture_default_str();
  app.add_option("--grid", settings.grid, "query grid cells per side")
      ->capture_default_str()
      ->check(CLI::Range(2, 4000));
  CLI11_PARSE(app, argc, argv);
  auto fail = [](const absl::Status& status) {
    std::cerr << "gpmap-demo: " << status << "\n";
    return 1;
  };
  const gpmap::SimulatedWorld world = gpmap::SimulatedWorld::ThesisRoom();
  absl::StatusOr<gpmap::Observations> measurements = SimulateMeasurements(settings, world);
  if (!measurements.ok()) return fail(measurements.status());

  const auto start = std::chrono::steady_clock::now();
  gpmap::GaussianProcessOptions options;
  options.noise_variance = settings.noise;
  gpmap::GaussianProcess gp(gpmap::MakeThesisMappingKernel(2), options);
  gpmap::ActiveSamplingSummary sampling;
  if (absl::Status status = gpmap::AddWithActiveSampling(
          &gp, *measurements, {.threshold = settings.threshold}, &sampling);
      !status.ok()) {
    return fail(status);
  }
  gpmap::ProbitCalibration calibration{566.604, -111.811};  // thesis table 5.1 start
  const gpmap::OptimizerSummary loo = gpmap::LearnByLeaveOneOut(&gp, &calibration, {}, true);
  const auto learned = std::chrono::steady_clock::now();

  // The 10 m room on a grid x grid raster; classes at the thesis's 0.9 / 0.1 for simulated data.
  gpmap::GridValues grid;
  grid.width = grid.height = settings.grid;
  grid.resolution = 10.0 / settings.grid;
  grid.occupied_threshold = 0.9;
  grid.free_threshold = 0.1;
  gpmap::Observations queries(2);
  for (int y = 0; y < grid.height; ++y) {
    for (int x = 0; x < grid.width; ++x) {
      queries.AddPoint(Eigen::Vector2d((x + 0.5) * grid.resolution, (y + 0.5) * grid.resolution),
                       0.0);
    }
  }
  const gpmap::Prediction prediction = gp.Predict(queries);
  grid.probability = gpmap::ProbitProbability(prediction, calibration);
  grid.variance = prediction.variance;
  const auto queried = std::chrono::steady_clock::now();
  const Accuracy accuracy = Score(world, grid);

  std::filesystem::create_directories(settings.out_dir);
  const std::string classified_path = settings.out_dir + "/demo_map.png";
  const std::string variance_path = settings.out_dir + "/demo_variance.png";
  if (absl::Status status = gpmap::WriteGridFile(classified_path, grid); !status.ok())
    return fail(status);
  if (absl::Status status = gpmap::WriteVariancePng(variance_path, grid); !status.ok())
    return fail(status);
  auto seconds = [](auto a, auto b) { return std::chrono::duration<double>(b - a).count(); };
  const int cells = grid.width * grid.height;
  std::cout << "{\"measurements\":" << measurements->size() << ",\"kept\":" << sampling.kept
            << ",\"alpha\":" << calibration.alpha << ",\"beta\":" << calibration.beta
            << ",\"loo\":\"" << loo.termination << "\""
            << ",\"grid\":" << settings.grid
            << ",\"classified_fraction\":" << 1.0 * accuracy.confident / cells
            << ",\"classified_correct\":"
            << (accuracy.confident ? 1.0 * accuracy.correct / accuracy.confident : 0.0)
            << ",\"fit_seconds\":" << seconds(start, learned)
            << ",\"query_seconds\":" << seconds(learned, queried) << ",\"map_png\":\""
            << classified_path << "\",\"variance_png\":\"" << variance_path << "\"}\n";
  return 0;
}
