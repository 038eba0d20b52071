// gpmap-demo: the thesis's simulated experiment (section 5.3.1, figs 5.5-5.9) in one command.
//
// A 10 x 10 m room with boxes and discs; a robot takes 50 scans of 6 beams along a path. Each
// beam becomes a free-space segment (label -1, the mean of the latent function along it) and,
// where it hits, an occupied point (label +1): 600 measurements at most. They are added with
// active sampling (threshold 2), alpha and beta are fitted by LOO-CV, and the map is queried on
// a 200 x 200 grid. Writes the classified map (occupied red, free blue, unknown green) and the
// variance map as PNG files and prints a JSON summary, including accuracy against the truth.
//
// This is the library's demo until the daemon and the simulator (gpmap-sim) exist.
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <limits>
#include <numbers>
#include <optional>
#include <random>
#include <vector>

#include <CLI/CLI.hpp>

#include "gpmap/active_sampling.h"
#include "gpmap/gaussian_process.h"
#include "gpmap/image.h"
#include "gpmap/learning.h"
#include "gpmap/probabilistic_least_squares.h"

namespace {

struct Wall {
  Eigen::Vector2d a, b;
};
struct Disc {
  Eigen::Vector2d centre;
  double radius;
};

struct World {
  std::vector<Wall> walls;
  std::vector<Disc> discs;

  void AddBox(double x0, double y0, double x1, double y1) {
    walls.push_back({{x0, y0}, {x1, y0}});
    walls.push_back({{x1, y0}, {x1, y1}});
    walls.push_back({{x1, y1}, {x0, y1}});
    walls.push_back({{x0, y1}, {x0, y0}});
  }

  // Distance along the ray from `origin` in `direction` (unit) to the first surface.
  double Cast(const Eigen::Vector2d& origin, const Eigen::Vector2d& direction) const {
    double best = std::numeric_limits<double>::infinity();
    for (const Wall& wall : walls) {
      const Eigen::Vector2d e = wall.b - wall.a;
      const double denominator = direction.x() * e.y() - direction.y() * e.x();
      if (std::abs(denominator) < 1e-12) continue;
      const Eigen::Vector2d w = wall.a - origin;
      const double t = (w.x() * e.y() - w.y() * e.x()) / denominator;
      const double s = (w.x() * direction.y() - w.y() * direction.x()) / denominator;
      if (t > 1e-9 && s >= 0 && s <= 1) best = std::min(best, t);
    }
    for (const Disc& disc : discs) {
      const Eigen::Vector2d w = origin - disc.centre;
      const double b = w.dot(direction);
      const double c = w.squaredNorm() - disc.radius * disc.radius;
      const double discriminant = b * b - c;
      if (discriminant < 0) continue;
      const double t = -b - std::sqrt(discriminant);
      if (t > 1e-9) best = std::min(best, t);
    }
    return best;
  }

  bool Occupied(const Eigen::Vector2d& p, double thickness) const {
    for (const Wall& wall : walls) {
      const Eigen::Vector2d e = wall.b - wall.a;
      const double t = std::clamp((p - wall.a).dot(e) / e.squaredNorm(), 0.0, 1.0);
      if ((wall.a + t * e - p).norm() <= thickness) return true;
    }
    for (const Disc& disc : discs) {
      if (std::abs((p - disc.centre).norm() - disc.radius) <= thickness) return true;
    }
    return false;
  }
};

World MakeRoom() {
  World world;
  world.AddBox(0, 0, 10, 10);
  world.AddBox(6.0, 2.0, 7.5, 3.2);
  world.AddBox(6.0, 5.5, 7.5, 6.7);
  world.AddBox(2.0, 7.0, 3.5, 8.0);
  world.discs.push_back({{3.0, 3.0}, 0.6});
  world.discs.push_back({{8.4, 4.3}, 0.35});
  return world;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"gpmap-demo: the thesis's simulated mapping experiment, written as PNG pictures"};
  std::string out_dir = "out";
  int poses = 50, beams = 6, grid = 200;
  double threshold = 2.0, noise = 0.01;
  app.add_option("--out-dir", out_dir, "where the pictures go")->capture_default_str();
  app.add_option("--poses", poses, "scans along the path")->capture_default_str()->check(CLI::PositiveNumber);
  app.add_option("--beams", beams, "beams per scan")->capture_default_str()->check(CLI::Range(2, 1000));
  app.add_option("--threshold", threshold, "active sampling KL threshold (0 keeps all)")->capture_default_str();
  app.add_option("--noise", noise, "GP noise variance")->capture_default_str();
  app.add_option("--grid", grid, "query grid cells per side")->capture_default_str()->check(CLI::Range(2, 4000));
  CLI11_PARSE(app, argc, argv);

  const World world = MakeRoom();
  std::mt19937 random(7);
  std::normal_distribution<double> range_noise(0.0, 0.01);
  const double max_range = 8.0;
  gpmap::Observations measurements(2);
  // The path: a loop through the free part of the room.
  for (int k = 0; k < poses; ++k) {
    const double s = 2.0 * std::numbers::pi * k / poses;
    const Eigen::Vector2d position(5.0 - 3.2 * std::cos(s), 5.0 + 2.9 * std::sin(s) * std::cos(0.5 * s));
    const double heading = std::atan2(2.9 * (std::cos(s) * std::cos(0.5 * s) - 0.5 * std::sin(s) * std::sin(0.5 * s)),
                                      3.2 * std::sin(s));
    for (int b = 0; b < beams; ++b) {
      const double angle = heading - std::numbers::pi / 2 + std::numbers::pi * b / (beams - 1);
      const Eigen::Vector2d direction(std::cos(angle), std::sin(angle));
      const double hit = world.Cast(position, direction);
      if (hit <= max_range) {
        const double range = hit + range_noise(random);
        measurements.AddSegment(position, position + (range - 0.1) * direction, -1.0);
        measurements.AddPoint(Eigen::Vector2d(position + range * direction), 1.0);
      } else {
        measurements.AddSegment(position, position + max_range * direction, -1.0);
      }
    }
  }

  const auto start = std::chrono::steady_clock::now();
  gpmap::GaussianProcessOptions options;
  options.noise_variance = noise;
  gpmap::GaussianProcess gp(gpmap::MakeThesisMappingKernel(2), options);
  gpmap::ActiveSamplingSummary sampling;
  if (absl::Status status = gpmap::AddWithActiveSampling(&gp, measurements, {.threshold = threshold}, &sampling);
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
    for (int x = 0; x < grid; ++x) queries.AddPoint(Eigen::Vector2d((x + 0.5) * cell, (y + 0.5) * cell), 0.0);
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
        const bool truth = world.Occupied(Eigen::Vector2d((x + 0.5) * cell, (y + 0.5) * cell), 0.75 * cell + 0.1);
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
            << ",\"grid\":" << grid << ",\"classified_fraction\":" << 1.0 * confident / (grid * grid)
            << ",\"classified_correct\":" << (confident ? 1.0 * correct / confident : 0.0)
            << ",\"fit_seconds\":" << seconds(start, learned) << ",\"query_seconds\":" << seconds(learned, queried)
            << ",\"map_png\":\"" << classified_path << "\",\"variance_png\":\"" << variance_path << "\"}\n";
  return 0;
}
