// The peer's side of the held-out-beam comparison (DESIGN.md section 5): OctoMap fed the
// training scans of each shared dataset in the z = 0 plane, queried at the held-out test points
// (unknown = 0.5), at 0.05 / 0.1 / 0.2 m. Prints one table row per dataset and resolution:
// AUC, NLL, ingest beams/s, query points/s, peak RSS.
//
//   compare_octomap [--data DIR] [--seed N] [--usable-range R]
//
// --usable-range R > 0 inserts no-return readings as free space up to R metres (OctoMap's
// max-range ray truncation), as gpmap's SensorModel does with the same setting; 0 drops them.
#include <sys/resource.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>

#include <CLI/CLI.hpp>
#include <octomap/octomap.h>

#include "evaluation.h"
#include "gpmap/carmen_log.h"

namespace {

double PeakRssMegabytes() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"OctoMap on the held-out-beam protocol of the shared datasets"};
  std::string data = "../shared/data";
  std::uint64_t seed = 1;
  double usable_range = 0.0;
  app.add_option("--data", data, "folder with the CARMEN logs")->capture_default_str();
  app.add_option("--seed", seed, "split seed")->capture_default_str();
  app.add_option("--usable-range", usable_range, "free space for no-return readings (0: drop)")
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  std::printf("| dataset | resolution | train scans | test points | AUC | NLL | ingest beams/s | query points/s | peak RSS MB |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|\n");
  for (const char* name : {"intel.gfs.log.gz", "fr079-complete.gfs.log.gz", "csail.corrected.log.gz"}) {
    const std::string path = data + "/" + name;
    const auto scans = gpmap::ReadCarmenLog(path);
    if (!scans.ok()) {
      std::fprintf(stderr, "compare_octomap: %s\n", std::string(scans.status().message()).c_str());
      return 1;
    }
    const auto split = gpmap::evaluation::MakeHeldOutSplit(static_cast<int>(scans->size()), seed);
    const auto points = gpmap::evaluation::MakeTestPoints(*scans, split.test, seed + 1);
    std::vector<int> labels;
    for (const auto& point : points) labels.push_back(point.label);
    for (double resolution : {0.05, 0.1, 0.2}) {
      octomap::OcTree tree(resolution);
      const auto start = std::chrono::steady_clock::now();
      long beams = 0;
      for (int index : split.train) {
        const gpmap::LaserScan& scan = (*scans)[index];
        octomap::Pointcloud cloud;
        bool has_no_return = false;
        for (size_t b = 0; b < scan.ranges.size(); ++b) {
          double d = scan.ranges[b];
          if (!std::isfinite(d) || d < scan.range_min) continue;
          if (d >= scan.range_max) {
            if (usable_range <= 0) continue;
            has_no_return = true;
            d = scan.range_max;  // truncated to usable_range by the max range below
          }
          const double angle = scan.pose.theta + scan.angle_min + b * scan.angle_increment;
          cloud.push_back(static_cast<float>(scan.pose.x + d * std::cos(angle)),
                          static_cast<float>(scan.pose.y + d * std::sin(angle)), 0.0f);
          ++beams;
        }
        tree.insertPointCloud(cloud, octomap::point3d(scan.pose.x, scan.pose.y, 0.0f),
                              has_no_return ? usable_range : -1.0);
      }
      const double ingest = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      const auto query_start = std::chrono::steady_clock::now();
      std::vector<double> p;
      p.reserve(points.size());
      for (const auto& point : points) {
        const octomap::OcTreeNode* node = tree.search(point.x, point.y, 0.0);
        p.push_back(node ? node->getOccupancy() : 0.5);
      }
      const double query = std::chrono::duration<double>(std::chrono::steady_clock::now() - query_start).count();
      std::printf("| %s | %.2f | %zu | %zu | %.3f | %.3f | %.3g | %.3g | %.0f |\n", name, resolution,
                  split.train.size(), points.size(), gpmap::evaluation::RocAuc(p, labels),
                  gpmap::evaluation::MeanNegativeLogLikelihood(p, labels), beams / ingest,
                  points.size() / query, PeakRssMegabytes());
      std::fflush(stdout);
    }
  }
  return 0;
}
