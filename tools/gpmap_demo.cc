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
#include "gpmap/io/image.h"
#include "gpmap/map/sensor_model.h"
#include "gpmap/sim/simulator.h"

int main(int argc, char** argv) {
  CLI::App app{"gpmap-demo: the thesis's simulated mapping experiment, written as PNG pictures"};
  std::string out_dir = "out";
  int poses = 50, beams = 6, grid = 200;
  double threshold = 2.0, noise = 0.01;
  app.add_option("--out-dir", out_dir, "where the pictures go")->capture_default_str();
  app.add_option("--poses", poses, "scans along the path")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--beams", beams, "beams per scan")
      ->capture_default_str()
      ->check(CLI::Range(2, 1000));
  app.add_option("--threshold", threshold, "active sampling KL threshold (0 keeps all)")
      ->capture_default_str();
  app.add_option("--noise", noise, "GP noise variance")->capture_default_str();
  app.add_option("--grid", grid, "query grid cells per side")
      ->capture_default_str()
      ->check(CLI::Range(2, 4000));
  CLI11_PARSE(app, argc, argv);

  const gpmap::SimulatedWorld world = gpmap::SimulatedWorld::ThesisRoom();
  gpmap::SimulatedLaser laser;
  laser.beams = beams;
  const std::vector<gpmap::LaserScan> scans =
      gpmap::SimulateScans(world, gpmap::ThesisTrajectory(poses), laser, 7);
  // Every beam: free space to 0.1 m short of the return (-1), the return itself (+1); beams
  // without a return give free space up to the laser's range.
  gpmap::SensorModel sensor({.usable_range = laser.range_max});
  gpmap::Observations measurements(2);
  for (const gpmap::LaserScan& scan : scans) {
    const auto converted = sensor.Convert(scan);
    if (!converted.ok()) {
      std::cerr << "gpmap-demo: " << converted.status() << "\n";
      return 1;
    }
    measurements.Append(converted->observations);
  }

  const auto start = std::chrono::steady_clock::now();
  gpmap::GaussianProcessOptions options;
  options.noise_variance = noise;
  gpmap::GaussianProcess gp(gpmap::MakeThesisMappingKernel(2), options);
  gpmap::ActiveSamplingSummary sampling;
  if (absl::Status status =
          gpmap::AddWithActiveSampling(&gp, measurements, {.threshold = threshold}, &sampling);
      !status.ok()) {
    std::cerr << "gpmap-demo: " << status << "\n";
    return 1;
  }
  gpmap::ProbitCalibration calibration{566.604, -111.811};  // thesis table 5.1 start
  const gpmap::OptimizerSummary loo = gpmap::LearnByLeaveOneOut(&gp, &calibration, {}, true);
  const auto learned = std::chrono::steady_clock::now();

  gpmap::Observations queries(2);
  const double cell = 10.0 / grid;
  for (int y = 0; y < grid; ++y) {
    for (int x = 0; x < grid; ++x)
      queries.AddPoint(Eigen::Vector2d((x + 0.5) * cell, (y + 0.5) * cell), 0.0);
  }
  const gpmap::Prediction prediction = gp.Predict(queries);
  const Eigen::VectorXd p = gpmap::ProbitProbability(prediction, calibration);
  const auto queried = std::chrono::steady_clock::now();

  Eigen::MatrixXd probability(grid, grid), variance(grid, grid);
  int confident = 0, correct = 0;
  for (int y = 0; y < grid; ++y) {
    for (int x = 0; x < grid; ++x) {
      const int i = y * grid + x;
      probability(x, y) = p[i];
      variance(x, y) = prediction.variance[i];
      const bool classified = p[i] >= 0.9 || p[i] <= 0.1;
      if (classified) {
        ++confident;
        const bool truth = world.IsOccupied(Eigen::Vector2d((x + 0.5) * cell, (y + 0.5) * cell),
                                            0.75 * cell + 0.1);
        correct += (p[i] >= 0.9) == truth ? 1 : 0;
      }
    }
  }
  std::filesystem::create_directories(out_dir);
  const std::string classified_path = out_dir + "/demo_map.png";
  const std::string variance_path = out_dir + "/demo_variance.png";
  for (const auto& [path, image] :
       {std::pair{classified_path, gpmap::ClassifiedImage(probability, 0.9, 0.9)},
        std::pair{variance_path, gpmap::VarianceImage(variance, variance.maxCoeff())}}) {
    if (absl::Status status = gpmap::WritePng(path, image); !status.ok()) {
      std::cerr << "gpmap-demo: " << status << "\n";
      return 1;
    }
  }
  auto seconds = [](auto a, auto b) { return std::chrono::duration<double>(b - a).count(); };
  std::cout << "{\"measurements\":" << measurements.size() << ",\"kept\":" << sampling.kept
            << ",\"alpha\":" << calibration.alpha << ",\"beta\":" << calibration.beta
            << ",\"loo\":\"" << loo.termination << "\""
            << ",\"grid\":" << grid
            << ",\"classified_fraction\":" << 1.0 * confident / (grid * grid)
            << ",\"classified_correct\":" << (confident ? 1.0 * correct / confident : 0.0)
            << ",\"fit_seconds\":" << seconds(start, learned)
            << ",\"query_seconds\":" << seconds(learned, queried) << ",\"map_png\":\""
            << classified_path << "\",\"variance_png\":\"" << variance_path << "\"}\n";
  return 0;
}
