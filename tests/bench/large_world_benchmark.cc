// A map that grows (issue 15, item 4): a simulated building ten times the area of Freiburg 079,
// four robots sweeping its corridors, every scan inserted in-process with the default map (its
// memory budget included). The map grows all the time (each sweep reaches new space), so a cost
// that grew with the map's size would show as a slower last tenth.
//
// The building: 160 x 60 m, three corridors along x (at y = 15, 30, 45) and four along y (at
// x = 20, 60, 100, 140), 2 m wide, their walls cut by 1 m doors every 8 m, halls between them
// with pillars every 5 m. Robot r drives along corridor r (the fourth back along the middle
// one), a scan every 0.25 m: 181 beams over 180 degrees, 15 m range, 1 cm noise. The robots'
// scans are interleaved, as a fleet's arrive.
//
// Prints, per tenth of the scans: beams/s, the map's observations, submaps, resident factor
// bytes and the process's resident memory; then the rate of exact point queries over the first
// tenth's area, right after the first tenth and at the end. tests/bench/README.md quotes it.
// Usage: large_world_benchmark [--spacing 0.25] [--memory-budget BYTES]
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "gpmap/io/carmen_log.h"
#include "gpmap/map/occupancy_map.h"
#include "gpmap/sim/simulator.h"

namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

double ResidentMegabytes() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;
  }
  return 0.0;
}

constexpr double kWidth = 160.0, kHeight = 60.0, kHalfCorridor = 1.0;
const double kCorridorsY[] = {15.0, 30.0, 45.0};
const double kCorridorsX[] = {20.0, 60.0, 100.0, 140.0};

// A wall from `from` to `to` along one axis at `at`, with 1 m doors every 8 m and open where it
// crosses a corridor of the other direction.
void AddCorridorWall(gpmap::SimulatedWorld& world, bool along_x, double at, double from, double to,
                     const double* crossings, int crossing_count) {
  for (double start = from; start < to; start += 8.0) {
    double a = start, b = std::min(start + 7.0, to);  // then a 1 m door
    for (int c = 0; c < crossing_count; ++c) {
      const double low = crossings[c] - kHalfCorridor, high = crossings[c] + kHalfCorridor;
      if (b <= low || a >= high) continue;
      if (a < low) {
        const Eigen::Vector2d p = along_x ? Eigen::Vector2d(a, at) : Eigen::Vector2d(at, a);
        const Eigen::Vector2d q = along_x ? Eigen::Vector2d(low, at) : Eigen::Vector2d(at, low);
        world.AddWall(p, q);
      }
      a = high;
    }
    if (b > a) {
      const Eigen::Vector2d p = along_x ? Eigen::Vector2d(a, at) : Eigen::Vector2d(at, a);
      const Eigen::Vector2d q = along_x ? Eigen::Vector2d(b, at) : Eigen::Vector2d(at, b);
      world.AddWall(p, q);
    }
  }
}

gpmap::SimulatedWorld Building() {
  gpmap::SimulatedWorld world;
  world.AddBox(0.0, 0.0, kWidth, kHeight);
  for (double y : kCorridorsY) {
    for (double side : {-kHalfCorridor, kHalfCorridor})
      AddCorridorWall(world, true, y + side, 0.0, kWidth, kCorridorsX, 4);
  }
  for (double x : kCorridorsX) {
    for (double side : {-kHalfCorridor, kHalfCorridor})
      AddCorridorWall(world, false, x + side, 0.0, kHeight, kCorridorsY, 3);
  }
  // Pillars in the halls, off the corridors.
  for (double x = 2.5; x < kWidth; x += 5.0) {
    for (double y = 2.5; y < kHeight; y += 5.0) {
      bool in_corridor = false;
      for (double c : kCorridorsY) in_corridor |= std::abs(y - c) < kHalfCorridor + 0.5;
      for (double c : kCorridorsX) in_corridor |= std::abs(x - c) < kHalfCorridor + 0.5;
      if (!in_corridor) world.AddDisc({x, y}, 0.2);
    }
  }
  return world;
}

// The poses of robot r along its corridor, `spacing` apart, heading along the motion.
std::vector<gpmap::Pose2> Sweep(int robot, double spacing) {
  const double y = kCorridorsY[robot % 3];
  const bool back = robot == 3;
  std::vector<gpmap::Pose2> poses;
  for (double s = 1.0; s < kWidth - 1.0; s += spacing) {
    poses.push_back({back ? kWidth - s : s, y + (robot == 3 ? 0.4 : 0.0), back ? M_PI : 0.0});
  }
  return poses;
}

// Observations kept in the leaves that meet the query region (x in [1, x_max], 4 m south of
// the first corridor's middle), grown by the committee's reach.
long long LocalObservations(const gpmap::OccupancyMap& map, double x_max) {
  const double reach = 1.5 * map.options().committee_margin;
  long long total = 0;
  for (const gpmap::SubmapInfo& info : map.Submaps()) {
    if (info.max_x < 1.0 - reach || info.min_x > x_max + reach) continue;
    if (info.max_y < kCorridorsY[0] - 4.0 - reach || info.min_y > kCorridorsY[0] + reach) continue;
    total += info.observations;
  }
  return total;
}

}  // namespace

int main(int argc, char** argv) {
  double spacing = 0.25;
  long long budget = -1;
  for (int i = 1; i + 1 < argc; ++i) {
    const std::string flag = argv[i];
    if (flag == "--spacing") spacing = std::stod(argv[i + 1]);
    if (flag == "--memory-budget") budget = std::stoll(argv[i + 1]);
  }
  const gpmap::SimulatedWorld world = Building();
  gpmap::SimulatedLaser laser;
  laser.beams = 181;
  laser.range_max = 15.0;
  std::vector<std::vector<gpmap::LaserScan>> robots;
  for (int r = 0; r < 4; ++r) {
    robots.push_back(gpmap::SimulateScans(world, Sweep(r, spacing), laser, 11 + r));
    for (size_t i = 0; i < robots.back().size(); ++i) {
      robots.back()[i].source_id = "robot-" + std::to_string(r);
      robots.back()[i].seq = i;
    }
  }
  std::vector<gpmap::LaserScan> scans;  // interleaved
  for (size_t i = 0; i < robots[0].size(); ++i) {
    for (const auto& robot : robots) {
      if (i < robot.size()) scans.push_back(robot[i]);
    }
  }

  // Freiburg 079's area, for the ratio: the box of its beams' end points.
  double fr079_area = 0.0;
  {
    auto log =
        gpmap::ReadCarmenLog(std::string(GPMAP_SHARED_DATA_DIR) + "/fr079-complete.gfs.log.gz");
    if (log.ok()) {
      double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
      for (const gpmap::LaserScan& scan : *log) {
        for (size_t b = 0; b < scan.ranges.size(); ++b) {
          const double r = scan.ranges[b];
          if (!(r > scan.range_min) || r >= scan.range_max) continue;
          const double angle = scan.pose.theta + scan.angle_min + b * scan.angle_increment;
          const double x = scan.pose.x + r * std::cos(angle), y = scan.pose.y + r * std::sin(angle);
          x0 = std::min(x0, x), y0 = std::min(y0, y), x1 = std::max(x1, x), y1 = std::max(y1, y);
        }
      }
      fr079_area = (x1 - x0) * (y1 - y0);
    }
  }

  gpmap::OccupancyMapOptions options;
  if (budget >= 0) options.memory_budget = budget;
  auto map = std::move(*gpmap::OccupancyMap::Create(options));
  std::printf(
      "building %.0f x %.0f m (%.0f m^2%s), %zu scans of 4 robots, %d beams, %.0f m range, "
      "memory budget %lld bytes\n",
      kWidth, kHeight, kWidth * kHeight,
      fr079_area > 0.0
          ? (", " + std::to_string(static_cast<int>(kWidth * kHeight / fr079_area + 0.5)) +
             "x Freiburg 079's " + std::to_string(static_cast<int>(fr079_area)) + " m^2")
                .c_str()
          : "",
      scans.size(), laser.beams, laser.range_max, static_cast<long long>(options.memory_budget));
  std::printf(
      "| tenth | beams/s | observations | submaps | resident factors MB | RSS MB |\n"
      "|---|---|---|---|---|---|\n");

  // The same query points, over the area the first robot's first tenth covered, in the 4 m south
  // of its corridor's middle (which no other robot sees: the corridor's walls hide it from the
  // others), asked after the first tenth and at the end (best of three each).
  const size_t tenth = scans.size() / 10;
  const double first_tenth_x = robots[0][tenth / 4].pose.x;
  Eigen::Matrix2Xd points(2, 20'000);
  {
    std::mt19937_64 random(3);
    std::uniform_real_distribution<double> x(1.0, first_tenth_x),
        y(kCorridorsY[0] - 4.0, kCorridorsY[0]);
    for (Eigen::Index i = 0; i < points.cols(); ++i) points.col(i) << x(random), y(random);
  }
  // Best of three passes; *rebuilds counts the factors the passes rebuilt.
  auto query_rate = [&](long long* rebuilds) {
    double best = 0.0;
    const long long before = map->Statistics().factor_rebuilds;
    for (int repeat = 0; repeat < 3; ++repeat) {
      const auto start = Clock::now();
      if (!map->Query(points).ok()) std::fprintf(stderr, "query failed\n");
      best = std::max(best, points.cols() / Seconds(start));
    }
    *rebuilds = map->Statistics().factor_rebuilds - before;
    return best;
  };
  long long first_rebuilds = 0, last_rebuilds = 0, first_local = 0;
  double first_query_rate = 0.0;
  std::vector<double> rates;
  for (int part = 0; part < 10; ++part) {
    const size_t begin = part * tenth, end = part == 9 ? scans.size() : begin + tenth;
    long beams = 0;
    const auto start = Clock::now();
    for (size_t s = begin; s < end; ++s) {
      beams += static_cast<long>(scans[s].ranges.size());
      if (!map->Insert(scans[s]).ok()) std::fprintf(stderr, "insert failed\n");
    }
    const double rate = beams / Seconds(start);
    rates.push_back(rate);
    const gpmap::MapStatistics stats = map->Statistics();
    std::printf("| %d | %.3g | %lld | %d | %.1f | %.0f |\n", part + 1, rate,
                static_cast<long long>(stats.observations), stats.submaps,
                stats.resident_factor_bytes / 1048576.0, ResidentMegabytes());
    std::fflush(stdout);
    if (part == 0) {
      first_query_rate = query_rate(&first_rebuilds);
      first_local = LocalObservations(*map, first_tenth_x);
    }
  }
  const double last_query_rate = query_rate(&last_rebuilds);
  struct rusage usage;
  getrusage(RUSAGE_SELF, &usage);
  std::printf("\nlast tenth / first tenth ingest: %.2f; peak RSS %.0f MB\n",
              rates.back() / rates[0], usage.ru_maxrss / 1024.0);
  std::printf(
      "exact point queries south of the first corridor's first %.0f m: %.3g points/s after it "
      "(%lld factors rebuilt, %lld observations in the submaps there), %.3g at the end (%lld "
      "rebuilt, %lld observations; %.2f)\n",
      first_tenth_x, first_query_rate, first_rebuilds, first_local, last_query_rate, last_rebuilds,
      LocalObservations(*map, first_tenth_x), last_query_rate / first_query_rate);
  return 0;
}
