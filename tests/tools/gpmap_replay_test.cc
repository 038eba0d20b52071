// gpmap-replay end to end on a simulated CARMEN log: its JSON summary, its query output equal
// to the engine run in-process on the same log, its pictures and map_server files, its
// snapshot, and its exit codes.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "gpmap/io/carmen_log.h"
#include "gpmap/map/occupancy_map.h"
#include "gpmap/map/self_training.h"
#include "gpmap/sim/simulator.h"
#include "tools/run_tool.h"

namespace {

using gpmap::testing::ToolRun;

ToolRun Execute(const std::string& arguments) {
  return gpmap::testing::RunTool(GPMAP_REPLAY_BINARY, arguments);
}

double Field(const std::string& json, const std::string& key) {
  const size_t at = json.find("\"" + key + "\":");
  EXPECT_NE(at, std::string::npos) << key << " missing in " << json;
  return at == std::string::npos ? -1 : std::stod(json.substr(at + key.size() + 3));
}

class GpmapReplayTest : public ::testing::Test {
 protected:
  void SetUp() override {
    directory_ = std::filesystem::temp_directory_path() /
                 ("gpmap_replay_test_" + std::to_string(::getpid()));
    std::filesystem::create_directories(directory_);
    gpmap::SimulatedLaser laser;
    laser.beams = 90;
    const auto scans = gpmap::SimulateScans(gpmap::SimulatedWorld::ThesisRoom(),
                                            gpmap::ThesisTrajectory(40), laser, 11);
    log_ = (directory_ / "room.log").string();
    ASSERT_TRUE(gpmap::WriteCarmenLog(log_, scans).ok());
    points_ = (directory_ / "points.txt").string();
    std::ofstream out(points_);
    out << "# x y [label]\n";
    for (int i = 0; i < 50; ++i) out << 0.5 + 0.18 * i << " " << 1.0 + 0.15 * i << " 1\n";
    out << "20 20\n";  // far outside: the prior
  }
  void TearDown() override { std::filesystem::remove_all(directory_); }
  std::string Path(const std::string& name) const { return (directory_ / name).string(); }

  std::filesystem::path directory_;
  std::string log_, points_;
};

TEST_F(GpmapReplayTest, AnswersAsTheEngineDoesInProcess) {
  const ToolRun run = Execute(
      "--log " + log_ + " --train --query-points " + points_ + " --out " + Path("out.txt") +
      " --grid-png " + Path("map.png") + " --variance-png " + Path("variance.png") +
      " --grid-pgm " + Path("map.pgm") + " --resolution 0.1 --save-snapshot " + Path("map.gpmap"));
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_EQ(Field(run.output, "scans"), 40);
  EXPECT_EQ(Field(run.output, "query_points"), 51);
  EXPECT_GT(Field(run.output, "beams_used"), 3000);
  EXPECT_GT(Field(run.output, "observations_kept"), 100);
  EXPECT_GT(Field(run.output, "submaps"), 4);
  // The headline rate is over the replay's wall time, the trainings between scans included
  // (the log trains itself at least once, asserted below); the insertions' own rate beside it.
  const double beams = Field(run.output, "beams_used");
  const double ingest = Field(run.output, "ingest_seconds");
  const double replay = Field(run.output, "replay_seconds");
  EXPECT_GT(replay, ingest);
  EXPECT_LT(replay, ingest + Field(run.output, "train_seconds"));  // not the final --train
  EXPECT_NEAR(Field(run.output, "beams_per_second"), beams / replay, 1e-3 * beams / replay);
  EXPECT_NEAR(Field(run.output, "insert_beams_per_second"), beams / ingest, 1e-3 * beams / ingest);
  EXPECT_GT(Field(run.output, "peak_rss_mb"), 1);
  EXPECT_GT(Field(run.output, "grid_cells"), 1000);
#ifdef GPMAP_WITH_JEMALLOC
  // Built with jemalloc: the program runs on it, with the one arena tools/jemalloc_options.cc
  // asks for (the compiled-in options were read).
  EXPECT_NE(run.output.find("\"allocator\":\"jemalloc 5"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find(", 1 arena\""), std::string::npos) << run.output;
#else
  EXPECT_NE(run.output.find("\"allocator\":\"glibc malloc\""), std::string::npos) << run.output;
#endif

  // The same log through the library, training when the default self-training schedule says
  // so, and once more at the end (--train).
  auto scans = gpmap::ReadCarmenLog(log_);
  ASSERT_TRUE(scans.ok());
  auto map = gpmap::OccupancyMap::Create({});
  ASSERT_TRUE(map.ok());
  gpmap::SelfTrainingSchedule schedule({});
  int trainings = 0;
  // gpmap-replay rounds ranges and angles to float, as gpmapd's wire does.
  for (size_t s = 0; s < scans->size(); ++s) {
    gpmap::LaserScan scan = (*scans)[s];
    gpmap::RoundToWirePrecision(&scan);
    ASSERT_TRUE((*map)->Insert(scan).ok());
    if (schedule.Due(**map, {}, static_cast<std::int64_t>(s + 1))) {
      schedule.Started(static_cast<std::int64_t>(s + 1));
      ASSERT_TRUE((*map)->Train({}).ok());
      ++trainings;
    }
  }
  ASSERT_GE(trainings, 1);  // the log is long enough to train itself
  ASSERT_TRUE((*map)->Train({}).ok());
  EXPECT_EQ(Field(run.output, "trainings"), trainings + 1);
  Eigen::Matrix2Xd xy(2, 51);
  for (int i = 0; i < 50; ++i) xy.col(i) << 0.5 + 0.18 * i, 1.0 + 0.15 * i;
  xy.col(50) << 20, 20;
  auto expected = (*map)->Query(xy);
  ASSERT_TRUE(expected.ok());
  std::ifstream in(Path("out.txt"));
  for (int i = 0; i < 51; ++i) {
    double p, mean, variance;
    ASSERT_TRUE(in >> p >> mean >> variance) << "line " << i;
    EXPECT_NEAR(p, expected->probability[i], 1e-8) << i;
    EXPECT_NEAR(mean, expected->mean[i], 1e-8) << i;
    EXPECT_NEAR(variance, expected->variance[i], 1e-8) << i;
  }
  double extra;
  EXPECT_FALSE(in >> extra);

  for (const char* name : {"map.png", "variance.png"}) {
    std::ifstream png(Path(name), std::ios::binary);
    char signature[8] = {};
    png.read(signature, 8);
    EXPECT_EQ(std::string(signature + 1, 3), "PNG") << name;
  }
  std::ifstream pgm(Path("map.pgm"));
  std::string magic;
  pgm >> magic;
  EXPECT_EQ(magic, "P5");
  std::ifstream yaml(Path("map.yaml"));
  std::stringstream text;
  text << yaml.rdbuf();
  EXPECT_NE(text.str().find("resolution: 0.1"), std::string::npos) << text.str();
  EXPECT_NE(text.str().find("image: map.pgm"), std::string::npos) << text.str();

  auto loaded = gpmap::OccupancyMap::LoadSnapshot(Path("map.gpmap"));
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  auto again = (*loaded)->Query(xy);
  ASSERT_TRUE(again.ok());
  EXPECT_LT((again->probability - expected->probability).cwiseAbs().maxCoeff(), 1e-8);
}

TEST_F(GpmapReplayTest, ReadsItsConfig) {
  std::ofstream(Path("config.yaml")) << "map:\n  tile_size: 4.0\n  max_split_depth: 1\n"
                                        "  committee_margin: 0.5\n  kl_threshold: 0\n";
  const ToolRun run = Execute("--log " + log_ + " --no-train --config " + Path("config.yaml"));
  ASSERT_EQ(run.exit_code, 0) << run.output;
  // No active sampling: every candidate is kept unless a deepest submap was full.
  EXPECT_EQ(Field(run.output, "observations_kept") + Field(run.output, "refused_full"),
            Field(run.output, "candidates"));
  // Untrained, the thesis's kernel as a person reads it (lengths in metres, variances), not
  // the logs the optimiser uses (issue 13).
  EXPECT_NEAR(Field(run.output, "0.ell"), 1.1524, 1e-6);
  EXPECT_NEAR(Field(run.output, "1.sf2"), 1.4413, 1e-6);
  EXPECT_NEAR(Field(run.output, "noise_variance"), 0.01, 1e-9);
  EXPECT_EQ(run.output.find("log_noise"), std::string::npos) << run.output;
}

TEST_F(GpmapReplayTest, ExitCodesAScriptCanRelyOn) {
  EXPECT_EQ(Execute("").exit_code, 2);  // --log is required
  EXPECT_EQ(Execute("--help").exit_code, 0);
  std::ofstream(Path("bad.yaml")) << "map:\n  tile_sise: 2\n";
  const ToolRun bad_config = Execute("--log " + log_ + " --config " + Path("bad.yaml"));
  EXPECT_EQ(bad_config.exit_code, 2);
  EXPECT_NE(bad_config.output.find("tile_sise"), std::string::npos) << bad_config.output;
  const ToolRun missing = Execute("--log " + Path("missing.log"));
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.output.find("missing.log"), std::string::npos) << missing.output;
  EXPECT_EQ(Execute("--log " + log_ + " --query-points " + points_).exit_code, 2);  // no --out

  // A log read as it is replayed: a bad record after the good ones fails the run at its line.
  std::ifstream good(log_);
  std::ofstream bad(Path("bad.log"));
  int lines = 0;
  for (std::string line; std::getline(good, line); ++lines) bad << line << "\n";
  bad << "FLASER 2 1.0 x 0 0 0 0 0 0 1.0 h 1.0\n";
  bad.close();
  const ToolRun damaged = Execute("--log " + Path("bad.log"));
  EXPECT_EQ(damaged.exit_code, 1);
  EXPECT_NE(damaged.output.find("bad.log:" + std::to_string(lines + 1) + ": a range reading 'x'"),
            std::string::npos)
      << damaged.output;
}

}  // namespace
