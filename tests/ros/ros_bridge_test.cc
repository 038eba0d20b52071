// The ROS bridge against real ROS: a roscore on a private port (started once per process by
// RosEnvironment), real gpmapd processes on 127.0.0.1:0, gpmap_ros_bridge as a process, bags
// written by gpmap-carmen-to-bag and played with `rosbag play`, and this test as a ROS node
// that publishes scans and transforms and listens to the published grids.
//
//   - a converted CARMEN log read back from the bag equals the log (ranges, poses, stamps), by
//     tf and by odometry; scans without a transform or out of order are dropped and counted;
//   - the grids' values (closed forms of the conversion);
//   - the Intel log through rosbag play and the bridge, gpmapd killed and restarted a third of
//     the way: every scan stored once, gpmapd's map answers as gpmap-replay on the same scans,
//     and the published OccupancyGrid agrees with gpmapctl's grid of its region; the last full
//     grid with the map_msgs/OccupancyGridUpdate messages after it equals the next full grid;
//   - an update's window and values (closed forms);
//   - missing transforms, out-of-order stamps and a gpmapd kill -9 and restart in the middle:
//     counted drops, and exactly the valid scans in gpmapd, none twice.
//
// C++17 (ROS 1's headers). Skipped by CMake, with a message, where ROS is not installed.
#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <map_msgs/OccupancyGridUpdate.h>
#include <nav_msgs/OccupancyGrid.h>
#include <netinet/in.h>
#include <ros/ros.h>
#include <rosbag/bag.h>
#include <sensor_msgs/LaserScan.h>
#include <signal.h>
#include <std_srvs/Trigger.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <tf2_msgs/TFMessage.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "bag_scans.h"
#include "daemon_process.h"
#include "gpmap/io/carmen_log.h"
#include "gpmap_client.h"
#include "ros_conversions.h"
#include "tools/run_tool.h"

namespace gpmap::ros_bridge {
namespace {

using Clock = std::chrono::steady_clock;
const std::string kIntelLog = std::string(GPMAP_SHARED_DATA_DIR) + "/intel.gfs.log.gz";

// A child process with its output in a log file; SIGINT then SIGKILL when it goes.
class ChildProcess {
 public:
  ChildProcess(std::vector<std::string> arguments, std::string log_path)
      : arguments_(std::move(arguments)), log_path_(std::move(log_path)) {
    pid_ = ::fork();
    if (pid_ == 0) {
      const int log = ::open(log_path_.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
      ::dup2(log, STDOUT_FILENO);
      ::dup2(log, STDERR_FILENO);
      const int nothing = ::open("/dev/null", O_RDONLY);  // rosbag play reads keys from a terminal
      ::dup2(nothing, STDIN_FILENO);
      ::setpgid(0, 0);  // its own group: roscore's children go with it
      std::vector<char*> argv;
      for (std::string& argument : arguments_) argv.push_back(argument.data());
      argv.push_back(nullptr);
      ::execvp(argv[0], argv.data());
      ::_exit(127);
    }
  }
  ~ChildProcess() { Stop(); }
  // SIGINT to the group, up to 10 s, then SIGKILL; the exit status.
  int Stop() {
    if (pid_ <= 0) return exit_status_;
    ::kill(-pid_, SIGINT);
    const auto deadline = Clock::now() + std::chrono::seconds(10);
    int status = 0;
    while (::waitpid(pid_, &status, WNOHANG) == 0) {
      if (Clock::now() > deadline) {
        ::kill(-pid_, SIGKILL);
        ::waitpid(pid_, &status, 0);
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    pid_ = 0;
    exit_status_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    return exit_status_;
  }
  // Waits for the process to exit by itself (up to `seconds`); its exit code or -1.
  int Wait(double seconds) {
    const auto deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                             std::chrono::duration<double>(seconds));
    int status = 0;
    while (pid_ > 0 && ::waitpid(pid_, &status, WNOHANG) == 0) {
      if (Clock::now() > deadline) return -1;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    if (pid_ > 0) exit_status_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    pid_ = 0;
    return exit_status_;
  }
  std::string Log() const {
    std::ifstream in(log_path_);
    std::stringstream text;
    text << in.rdbuf();
    return text.str();
  }

 private:
  std::vector<std::string> arguments_;
  std::string log_path_;
  pid_t pid_ = 0;
  int exit_status_ = -1;
};

int FreePort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  address.sin_port = 0;
  ::bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address));
  socklen_t length = sizeof(address);
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length);
  ::close(fd);
  return ntohs(address.sin_port);
}

bool WaitFor(const std::function<bool()>& condition, double seconds) {
  const auto deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                           std::chrono::duration<double>(seconds));
  while (!condition()) {
    if (Clock::now() > deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return true;
}

// One roscore for the whole process, on a free port, with its files in a private folder.
class RosEnvironment : public ::testing::Environment {
 public:
  static RosEnvironment* instance;
  void SetUp() override {
    folder_ =
        std::filesystem::temp_directory_path() / ("gpmap_ros_test_" + std::to_string(::getpid()));
    std::filesystem::create_directories(folder_);
    const int port = FreePort();
    ::setenv("ROS_MASTER_URI", ("http://127.0.0.1:" + std::to_string(port)).c_str(), 1);
    ::setenv("ROS_HOSTNAME", "127.0.0.1", 1);
    ::setenv("ROS_HOME", folder_.c_str(), 1);
    ::setenv("ROS_LOG_DIR", (folder_ / "log").c_str(), 1);
    roscore_ = std::make_unique<ChildProcess>(
        std::vector<std::string>{"roscore", "-p", std::to_string(port)},
        (folder_ / "roscore.log").string());
    int argc = 1;
    char name[] = "gpmap_ros_bridge_test";
    char* argv[] = {name, nullptr};
    ros::init(argc, argv, "gpmap_ros_bridge_test", ros::init_options::NoSigintHandler);
    ASSERT_TRUE(WaitFor([] { return ros::master::check(); }, 30.0)) << roscore_->Log();
    spinner_ = std::make_unique<ros::AsyncSpinner>(2);
    spinner_->start();
  }
  void TearDown() override {
    spinner_.reset();
    ros::shutdown();
    roscore_.reset();
    std::error_code ignored;
    std::filesystem::remove_all(folder_, ignored);
  }
  const std::filesystem::path& folder() const { return folder_; }

 private:
  std::filesystem::path folder_;
  std::unique_ptr<ChildProcess> roscore_;
  std::unique_ptr<ros::AsyncSpinner> spinner_;
};
RosEnvironment* RosEnvironment::instance = nullptr;

class RosBridgeTest : public ::testing::Test {
 protected:
  void SetUp() override {
    directory_ = RosEnvironment::instance->folder() /
                 ::testing::UnitTest::GetInstance()->current_test_info()->name();
    std::filesystem::create_directories(directory_);
  }
  std::string File(const std::string& name) const { return (directory_ / name).string(); }

  std::unique_ptr<testing::DaemonProcess> StartDaemon(int port = 0,
                                                      std::vector<std::string> extra = {}) {
    // The map is compared with gpmap-replay's: no self-training on either side.
    extra.push_back("--no-train");
    auto daemon = std::make_unique<testing::DaemonProcess>(directory_ / "gpmapd", std::move(extra));
    std::filesystem::create_directories(directory_ / "gpmapd");
    std::string error;
    EXPECT_TRUE(daemon->Start(port, &error)) << error;
    return daemon;
  }

  // The bridge as a process; `parameters` are private parameters (name -> value).
  std::unique_ptr<ChildProcess> StartBridge(const std::string& node_name,
                                            const std::map<std::string, std::string>& parameters) {
    std::vector<std::string> arguments = {GPMAP_ROS_BRIDGE_BINARY, "__name:=" + node_name};
    for (const auto& [name, value] : parameters) arguments.push_back("_" + name + ":=" + value);
    auto bridge = std::make_unique<ChildProcess>(arguments, File(node_name + ".log"));
    EXPECT_TRUE(ros::service::waitForService("/" + node_name + "/status", ros::Duration(30.0)))
        << bridge->Log();
    return bridge;
  }

  // The bridge's counters from its ~status service.
  std::map<std::string, long long> BridgeStatus(const std::string& node_name) {
    std_srvs::Trigger call;
    std::map<std::string, long long> counters;
    if (!ros::service::call("/" + node_name + "/status", call)) return counters;
    std::istringstream lines(call.response.message);
    std::string line;
    while (std::getline(lines, line)) {
      const size_t equals = line.find('=');
      if (equals != std::string::npos)
        counters[line.substr(0, equals)] = std::stoll(line.substr(equals + 1));
    }
    return counters;
  }

  std::filesystem::path directory_;
};

TEST_F(RosBridgeTest, ConvertedLogReadsBackAsTheLogByTransformsAndByOdometry) {
  const std::string bag = File("intel.bag");
  auto converted = testing::RunTool(GPMAP_CARMEN_TO_BAG_BINARY,
                                    "--log " + kIntelLog + " --out " + bag + " --max-scans 200");
  ASSERT_EQ(converted.exit_code, 0) << converted.output;
  absl::StatusOr<std::vector<LaserScan>> log = ReadCarmenLog(kIntelLog);
  ASSERT_TRUE(log.ok());
  BagReadOptions by_tf;
  by_tf.source_id = "robot";
  absl::StatusOr<BagScans> from_tf = ReadBagScans(bag, by_tf);
  ASSERT_TRUE(from_tf.ok()) << from_tf.status();
  BagReadOptions by_odometry = by_tf;
  by_odometry.odometry_topic = "/odom";
  absl::StatusOr<BagScans> from_odometry = ReadBagScans(bag, by_odometry);
  ASSERT_TRUE(from_odometry.ok()) << from_odometry.status();
  for (const BagScans* read : {&*from_tf, &*from_odometry}) {
    ASSERT_EQ(read->scans.size(), 200u);
    EXPECT_EQ(read->laser_messages, 200);
    EXPECT_EQ(read->dropped_no_transform, 0);
    EXPECT_EQ(read->dropped_out_of_order, 0);
    for (size_t s = 0; s < 200; ++s) {
      const LaserScan& original = (*log)[s];
      const v1::LaserScan& scan = read->scans[s];
      EXPECT_EQ(scan.source_id(), "robot");
      ASSERT_EQ(scan.ranges_size(), static_cast<int>(original.ranges.size()));
      for (int b = 0; b < scan.ranges_size(); ++b)
        EXPECT_EQ(scan.ranges(b), static_cast<float>(original.ranges[b]));
      EXPECT_EQ(scan.angle_min(), static_cast<float>(original.angle_min));
      EXPECT_EQ(scan.angle_increment(), static_cast<float>(original.angle_increment));
      EXPECT_EQ(scan.range_max(), static_cast<float>(original.range_max));
      EXPECT_NEAR(scan.pose().x(), original.pose.x, 1e-9);
      EXPECT_NEAR(scan.pose().y(), original.pose.y, 1e-9);
      EXPECT_NEAR(std::remainder(scan.pose().theta() - original.pose.theta, 2 * M_PI), 0.0, 1e-9);
      // seq is the stamp in nanoseconds: increasing, and the log's timestamp to 1 us (one
      // repeated timestamp of the log was moved by 1 us).
      EXPECT_NEAR(scan.timestamp(), original.timestamp, 1.5e-6);
      EXPECT_EQ(scan.seq(), ros::Time(scan.timestamp()).toNSec());
      if (s > 0) {
        EXPECT_GT(scan.seq(), read->scans[s - 1].seq());
      }
    }
  }
  EXPECT_EQ(ReadBagScans(File("missing.bag")).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(ReadBagScans(bag,
                         [] {
                           BagReadOptions o;
                           o.scan_topic = "/laser";
                           return o;
                         }())
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
}

// gpmapctl push --bag, by tf and then by odometry: the second push finds every scan stored
// (seq is the stamp), and the map holds the bag's 200 scans once.
TEST_F(RosBridgeTest, GpmapctlPushesABagAndAReplayOfItStoresNothingTwice) {
  const std::string bag = File("intel.bag");
  auto converted = testing::RunTool(GPMAP_CARMEN_TO_BAG_BINARY,
                                    "--log " + kIntelLog + " --out " + bag + " --max-scans 200");
  ASSERT_EQ(converted.exit_code, 0) << converted.output;
  auto daemon = StartDaemon();
  const std::string server = "--server " + daemon->address() + " ";
  auto first =
      testing::RunTool(GPMAPCTL_BINARY, server + "push --bag " + bag + " --topic /scan --tf");
  ASSERT_EQ(first.exit_code, 0) << first.output;
  EXPECT_NE(first.output.find("200 LaserScan messages, 0 without a transform and 0 out of order"),
            std::string::npos)
      << first.output;
  EXPECT_NE(first.output.find("200 acknowledged, 0 already stored"), std::string::npos)
      << first.output;
  auto again = testing::RunTool(GPMAPCTL_BINARY, server + "push --bag " + bag + " --odom /odom");
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_NE(again.output.find("200 acknowledged, 200 already stored"), std::string::npos)
      << again.output;
  client::MapClient client(daemon->address());
  auto stats = client.GetStats();
  ASSERT_TRUE(stats.ok());
  EXPECT_EQ(stats->scans(), 200u);
  auto wrong_topic =
      testing::RunTool(GPMAPCTL_BINARY, server + "push --bag " + bag + " --topic /laser");
  EXPECT_EQ(wrong_topic.exit_code, 2) << wrong_topic.output;
  EXPECT_NE(wrong_topic.output.find("no sensor_msgs/LaserScan message on /laser"),
            std::string::npos)
      << wrong_topic.output;
}

TEST_F(RosBridgeTest, BagScansWithoutTransformsOrOutOfOrderAreDroppedAndCounted) {
  const std::string path = File("gaps.bag");
  {
    rosbag::Bag bag(path, rosbag::bagmode::Write);
    auto scan_at = [](double t, const std::string& frame) {
      sensor_msgs::LaserScan scan;
      scan.header.stamp = ros::Time(t);
      scan.header.frame_id = frame;
      scan.angle_min = -1.0f;
      scan.angle_increment = 0.1f;
      scan.range_max = 10.0f;
      scan.ranges.assign(21, 2.0f);
      return scan;
    };
    for (int k = 1; k <= 10; ++k) {
      tf2_msgs::TFMessage tf;
      geometry_msgs::TransformStamped transform;
      transform.header.stamp = ros::Time(k);
      transform.header.frame_id = "map";
      transform.child_frame_id = "laser";
      v1::Pose2D pose;
      pose.set_x(0.5 * k);
      transform.transform = TransformFromPose(pose);
      tf.transforms.push_back(transform);
      bag.write("/tf", ros::Time(k), tf);
    }
    // Recorded in this order; the one stamped 1.5 arrived after the one stamped 2.5.
    const std::vector<std::pair<double, double>> received_and_stamp = {
        {1.0, 1.0}, {2.0, 2.0}, {2.5, 2.5}, {2.6, 1.5}, {3.0, 3.0}, {4.0, 4.0}};
    for (const auto& [received, stamp] : received_and_stamp)
      bag.write("/scan", ros::Time(received), scan_at(stamp, "laser"));
    bag.write("/scan", ros::Time(5.0), scan_at(5.0, "camera"));   // no transform to that frame
    bag.write("/scan", ros::Time(11.0), scan_at(11.0, "laser"));  // after the last transform
    bag.write("/scan", ros::Time(12.0), scan_at(12.0, "laser"));
  }
  absl::StatusOr<BagScans> read = ReadBagScans(path);
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_EQ(read->laser_messages, 9);
  EXPECT_EQ(read->dropped_out_of_order, 1);
  EXPECT_EQ(read->dropped_no_transform, 3);
  ASSERT_EQ(read->scans.size(), 5u);
  // Between two transforms tf2 interpolates (x = 0.5 t), which is measured, not guessed.
  EXPECT_NEAR(read->scans[2].pose().x(), 1.25, 1e-12);
  EXPECT_NEAR(read->scans[4].pose().x(), 2.0, 1e-12);

  // Streamed: the same scans one at a time; a visit that says stop ends the reading there, and
  // a visit's error is returned.
  std::vector<double> stamps;
  BagScanCounts counts;
  ASSERT_TRUE(ForEachBagScan(
                  path, {},
                  [&](v1::LaserScan&& scan) -> absl::StatusOr<bool> {
                    stamps.push_back(scan.timestamp());
                    return stamps.size() < 3;
                  },
                  &counts)
                  .ok());
  EXPECT_EQ(stamps, (std::vector<double>{1.0, 2.0, 2.5}));
  EXPECT_EQ(counts.laser_messages, 3);
  const absl::Status refused =
      ForEachBagScan(path, {}, [](v1::LaserScan&&) -> absl::StatusOr<bool> {
        return absl::ResourceExhaustedError("the visitor's own error");
      });
  EXPECT_EQ(refused.code(), absl::StatusCode::kResourceExhausted) << refused;
  EXPECT_EQ(CountBagScanMessages(path, "/scan").value_or(-1), 9);
  EXPECT_EQ(CountBagScanMessages(path, "/laser").status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST_F(RosBridgeTest, OccupancyGridValuesFollowTheProbabilityAndTheUnknownRule) {
  client::Grid grid;
  grid.spec.set_min_x(-1.0);
  grid.spec.set_min_y(2.0);
  grid.spec.set_resolution(0.5);
  grid.spec.set_width(3);
  grid.spec.set_height(2);
  grid.probability = {0.0f, 0.254f, 0.5f, 0.996f, 1.0f, 0.5f};
  grid.variance = {0.1f, 1.0f, 1.95f, 0.0f, 0.5f, 2.0f};
  const double prior = 2.0, fraction = 0.95;
  const nav_msgs::OccupancyGrid map =
      ToOccupancyGrid(grid, GridLayer::kProbability, prior, fraction, "map", ros::Time(7));
  EXPECT_EQ(map.header.frame_id, "map");
  EXPECT_EQ(map.info.width, 3u);
  EXPECT_EQ(map.info.height, 2u);
  EXPECT_FLOAT_EQ(map.info.resolution, 0.5f);
  EXPECT_EQ(map.info.origin.position.x, -1.0);
  EXPECT_EQ(map.info.origin.position.y, 2.0);
  EXPECT_EQ(map.info.origin.orientation.w, 1.0);
  // 1.95 and 2.0 are at least 0.95 of the prior 2: nothing observed there.
  EXPECT_EQ(std::vector<int>(map.data.begin(), map.data.end()),
            (std::vector<int>{0, 25, -1, 100, 100, -1}));
  const nav_msgs::OccupancyGrid variance =
      ToOccupancyGrid(grid, GridLayer::kVariance, prior, fraction, "map", ros::Time(7));
  EXPECT_EQ(std::vector<int>(variance.data.begin(), variance.data.end()),
            (std::vector<int>{5, 50, -1, 0, 25, -1}));
}

// The window of the cells that differ, with the new values, written back onto the old grid.
TEST_F(RosBridgeTest, AnUpdateIsTheWindowOfTheChangedCellsAndAppliesBack) {
  nav_msgs::OccupancyGrid held;
  held.info.width = 4;
  held.info.height = 3;
  held.data = {0, 0, 0, 0,  //
               0, 0, 0, 0,  //
               0, 0, 0, 0};
  nav_msgs::OccupancyGrid now = held;
  EXPECT_FALSE(GridUpdate(held, now).has_value());
  now.data[1 * 4 + 1] = 50;  // (1, 1)
  now.data[2 * 4 + 2] = -1;  // (2, 2)
  const std::optional<map_msgs::OccupancyGridUpdate> update = GridUpdate(held, now);
  ASSERT_TRUE(update.has_value());
  EXPECT_EQ(update->x, 1);
  EXPECT_EQ(update->y, 1);
  EXPECT_EQ(update->width, 2u);
  EXPECT_EQ(update->height, 2u);
  EXPECT_EQ(std::vector<int>(update->data.begin(), update->data.end()),
            (std::vector<int>{50, 0, 0, -1}));
  ASSERT_TRUE(ApplyGridUpdate(*update, &held));
  EXPECT_EQ(held.data, now.data);
  // A window beyond the grid, or a grid of another size, is refused.
  map_msgs::OccupancyGridUpdate outside = *update;
  outside.x = 3;
  EXPECT_FALSE(ApplyGridUpdate(outside, &held));
  nav_msgs::OccupancyGrid other = now;
  other.info.width = 3;
  EXPECT_FALSE(GridUpdate(held, other).has_value());
}

// What a costmap subscribed to /map and /map_updates assembles: the full grids and the updates,
// kept in the order the bridge made them (their header stamps), since ROS orders the messages of
// one topic but not those of two (the test's two spinner threads may run an update's callback
// before that of the full grid published just before it).
class AssembledGrid {
 public:
  AssembledGrid() {
    full_subscriber_ = handle_.subscribe<nav_msgs::OccupancyGrid>(
        "/map", 100, [this](const nav_msgs::OccupancyGrid::ConstPtr& grid) {
          std::lock_guard lock(mutex_);
          fulls_.push_back(grid);
        });
    update_subscriber_ = handle_.subscribe<map_msgs::OccupancyGridUpdate>(
        "/map_updates", 1000, [this](const map_msgs::OccupancyGridUpdate::ConstPtr& update) {
          std::lock_guard lock(mutex_);
          updates_.push_back(update);
        });
  }
  // The latest full grid received, if any.
  nav_msgs::OccupancyGrid::ConstPtr latest_full() {
    std::lock_guard lock(mutex_);
    nav_msgs::OccupancyGrid::ConstPtr latest;
    for (const auto& full : fulls_)
      if (latest == nullptr || full->header.stamp > latest->header.stamp) latest = full;
    return latest;
  }
  // How many updates applied to the full grid made just before them.
  int applied_updates() {
    std::lock_guard lock(mutex_);
    int applied = 0;
    for (const auto& update : updates_) {
      std::optional<nav_msgs::OccupancyGrid> base = Before(update->header.stamp);
      applied += base.has_value() && ApplyGridUpdate(*update, &*base);
    }
    return applied;
  }
  // The grid a subscriber held just before the full grid stamped `stamp`: the full grid made
  // before it with every update made between the two applied, in order; nullopt if there is no
  // earlier full grid, or an update does not fit it.
  std::optional<nav_msgs::OccupancyGrid> Before(const ros::Time& stamp) {
    nav_msgs::OccupancyGrid::ConstPtr base;
    for (const auto& full : fulls_) {
      if (full->header.stamp < stamp &&
          (base == nullptr || full->header.stamp > base->header.stamp))
        base = full;
    }
    if (base == nullptr) return std::nullopt;
    std::vector<map_msgs::OccupancyGridUpdate::ConstPtr> between;
    for (const auto& update : updates_) {
      if (update->header.stamp > base->header.stamp && update->header.stamp < stamp)
        between.push_back(update);
    }
    std::sort(between.begin(), between.end(),
              [](const auto& a, const auto& b) { return a->header.stamp < b->header.stamp; });
    nav_msgs::OccupancyGrid assembled = *base;
    for (const auto& update : between)
      if (!ApplyGridUpdate(*update, &assembled)) return std::nullopt;
    return assembled;
  }
  std::optional<nav_msgs::OccupancyGrid> BeforeFull(const ros::Time& stamp) {
    std::lock_guard lock(mutex_);
    return Before(stamp);
  }
  // What was received, for a failure's message: the full grids' stamps and sizes, and how many
  // updates came after each.
  std::string Describe() {
    std::lock_guard lock(mutex_);
    std::ostringstream out;
    out << fulls_.size() << " full grids, " << updates_.size() << " updates;";
    for (const auto& full : fulls_) {
      int after = 0;
      for (const auto& update : updates_) after += update->header.stamp > full->header.stamp;
      out << " [" << full->header.stamp << " " << full->info.width << "x" << full->info.height
          << ", " << after << " updates after]";
    }
    return out.str();
  }

 private:
  ros::NodeHandle handle_;
  ros::Subscriber full_subscriber_, update_subscriber_;
  std::mutex mutex_;
  std::vector<nav_msgs::OccupancyGrid::ConstPtr> fulls_;          // guarded by mutex_
  std::vector<map_msgs::OccupancyGridUpdate::ConstPtr> updates_;  // guarded by mutex_
};

// The latest message of a latched grid topic.
class GridListener {
 public:
  explicit GridListener(const std::string& topic) {
    subscriber_ = handle_.subscribe<nav_msgs::OccupancyGrid>(
        topic, 1, [this](const nav_msgs::OccupancyGrid::ConstPtr& grid) {
          std::lock_guard lock(mutex_);
          latest_ = grid;
        });
  }
  nav_msgs::OccupancyGrid::ConstPtr latest() {
    std::lock_guard lock(mutex_);
    return latest_;
  }

 private:
  ros::NodeHandle handle_;
  ros::Subscriber subscriber_;
  std::mutex mutex_;
  nav_msgs::OccupancyGrid::ConstPtr latest_;
};

std::vector<double> ReadFirstColumn(const std::string& path) {
  std::ifstream in(path);
  std::vector<double> values;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream fields(line);
    double value;
    if (fields >> value) values.push_back(value);
  }
  return values;
}

// An 8-bit binary PGM (P5) as values, top row first.
std::vector<int> ReadPgm(const std::string& path, int* width, int* height) {
  std::ifstream in(path, std::ios::binary);
  std::string magic;
  int max_value;
  in >> magic >> *width >> *height >> max_value;
  in.get();
  std::vector<int> values(static_cast<size_t>(*width) * *height);
  for (int& value : values) value = in.get();
  return values;
}

TEST_F(RosBridgeTest, IntelThroughRosbagPlayAndTheBridgeIsTheReplayMapAndGpmapctlsGrid) {
  const std::string bag = File("intel.bag");
  auto converted = testing::RunTool(GPMAP_CARMEN_TO_BAG_BINARY,
                                    "--log " + kIntelLog + " --out " + bag + " --max-scans 300");
  ASSERT_EQ(converted.exit_code, 0) << converted.output;
  auto daemon = StartDaemon();
  auto bridge = StartBridge("bridge_intel", {{"gpmapd", daemon->address()},
                                             {"publish_rate", "0"},
                                             {"resolution", "0.1"},
                                             {"transform_timeout", "1.0"},
                                             {"queue_size", "1000"}});
  GridListener map_listener("/map"), variance_listener("/map_variance");
  AssembledGrid assembled;
  // -d: time for the bridge to connect to every advertised topic before the first message.
  ChildProcess play({"rosbag", "play", "-q", "-d", "2", "-r", "50", bag}, File("play.log"));
  // gpmapd is killed a third of the way through the bag and restarted on the same port: the
  // bridge's stream reconnects and resends, gpmapd recovers, and every scan is stored once.
  {
    client::MapClient first(daemon->address());
    ASSERT_TRUE(WaitFor(
        [&] {
          auto stats = first.GetStats();
          return stats.ok() && stats->scans() >= 100;
        },
        60.0))
        << bridge->Log();
  }
  const int port = daemon->port();
  daemon->KillNow();
  std::this_thread::sleep_for(std::chrono::milliseconds(700));
  daemon = StartDaemon(port);
  ASSERT_EQ(play.Wait(120.0), 0) << play.Log();
  client::MapClient client(daemon->address());
  ASSERT_TRUE(WaitFor(
      [&] {
        auto stats = client.GetStats();
        return stats.ok() && stats->scans() == 300;
      },
      60.0))
      << bridge->Log();
  std::map<std::string, long long> status = BridgeStatus("bridge_intel");
  EXPECT_EQ(status["received"], 300);
  EXPECT_EQ(status["sent"], 300);
  EXPECT_EQ(status["dropped_no_transform"], 0);
  EXPECT_EQ(status["dropped_out_of_order"], 0);
  EXPECT_EQ(status["dropped_queue_full"], 0);
  EXPECT_EQ(status["acknowledged"], 300);
  EXPECT_GE(status["reconnects"], 1);
  EXPECT_EQ(status["gpmapd_serving"], 1);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  auto settled = client.GetStats();
  ASSERT_TRUE(settled.ok());
  EXPECT_EQ(settled->scans(), 300u) << "a scan was stored twice";

  // gpmapd's map (recovered after the kill, then fed the rest) is the replay's map of the same
  // 300 scans.
  const std::string points = File("points.txt");
  {
    std::ofstream out(points);
    for (int i = 0; i < 400; ++i) out << -12.0 + 0.061 * i << " " << -5.0 + 0.037 * i << "\n";
  }
  const std::string server = "--server " + daemon->address() + " ";
  auto query = testing::RunTool(
      GPMAPCTL_BINARY, server + "query --points " + points + " --out " + File("daemon.txt"));
  ASSERT_EQ(query.exit_code, 0) << query.output;
  auto replay = testing::RunTool(
      GPMAP_REPLAY_BINARY, "--log " + kIntelLog + " --no-train --max-scans 300 --query-points " +
                               points + " --out " + File("replay.txt"));
  ASSERT_EQ(replay.exit_code, 0) << replay.output;
  const std::vector<double> daemon_p = ReadFirstColumn(File("daemon.txt")),
                            replay_p = ReadFirstColumn(File("replay.txt"));
  ASSERT_EQ(daemon_p.size(), 400u);
  ASSERT_EQ(replay_p.size(), 400u);
  // As gpmapctl push against gpmap-replay (gpmapd_test), but for rounding: gpmapd restored its
  // snapshot after the kill and refactorised the submaps from scratch, so its predictions of
  // the later scans, which the held-out calibration fits alpha and beta to, differ in the last
  // digits; p then differs by up to 1e-8 (without the calibration's records in the snapshot,
  // or with a tolerance-limited fit, it differed by 1e-4).
  double worst = 0.0;
  for (size_t i = 0; i < daemon_p.size(); ++i)
    worst = std::max(worst, std::abs(daemon_p[i] - replay_p[i]));
  std::printf("bridge vs replay: max |dp| %.3g\n", worst);
  for (size_t i = 0; i < daemon_p.size(); ++i) EXPECT_NEAR(daemon_p[i], replay_p[i], 1e-7) << i;

  // Between full grids the bridge published the changed cells (update_rate, 5 Hz by default).
  EXPECT_GT(status["published_updates"], 0);
  EXPECT_GT(assembled.applied_updates(), 0);

  // The published grid, after asking for one now that every scan is in.
  const ros::Time asked = ros::Time::now();
  std_srvs::Trigger publish;
  ASSERT_TRUE(ros::service::call("/bridge_intel/publish", publish));
  ASSERT_TRUE(publish.response.success) << publish.response.message;
  // Full grids went out before (the watch's first update); wait for the one just asked for.
  ASSERT_TRUE(WaitFor(
      [&] {
        return map_listener.latest() && variance_listener.latest() &&
               map_listener.latest()->header.stamp >= asked &&
               variance_listener.latest()->header.stamp >= asked;
      },
      30.0));
  const nav_msgs::OccupancyGrid::ConstPtr map = map_listener.latest();
  // What a costmap assembled from the grid before and the updates after it is this grid.
  ASSERT_TRUE(WaitFor(
      [&] {
        return assembled.latest_full() != nullptr &&
               assembled.latest_full()->header.stamp == map->header.stamp;
      },
      30.0));
  // The bounds may have grown since the watch opened (the new grid is larger, on the same
  // lattice): the cells the older grid has must agree.
  const std::optional<nav_msgs::OccupancyGrid> before = assembled.BeforeFull(map->header.stamp);
  ASSERT_TRUE(before.has_value());
  ASSERT_FLOAT_EQ(before->info.resolution, map->info.resolution);
  const double cell = map->info.resolution;
  const long dx =
      std::lround((before->info.origin.position.x - map->info.origin.position.x) / cell);
  const long dy =
      std::lround((before->info.origin.position.y - map->info.origin.position.y) / cell);
  ASSERT_GE(dx, 0);
  ASSERT_GE(dy, 0);
  ASSERT_LE(dx + before->info.width, map->info.width);
  ASSERT_LE(dy + before->info.height, map->info.height);
  int disagree = 0;
  for (std::uint32_t y = 0; y < before->info.height; ++y) {
    for (std::uint32_t x = 0; x < before->info.width; ++x) {
      disagree += before->data[y * before->info.width + x] !=
                  map->data[(y + dy) * map->info.width + x + dx];
    }
  }
  EXPECT_EQ(disagree, 0) << "the full grid and the updates before it disagree; "
                         << assembled.Describe() << "\n"
                         << bridge->Log();
  EXPECT_EQ(map->header.frame_id, "map");
  EXPECT_FLOAT_EQ(map->info.resolution, 0.1f);
  const int width = map->info.width, height = map->info.height;
  ASSERT_GT(width, 100);
  ASSERT_GT(height, 100);
  ASSERT_EQ(variance_listener.latest()->data.size(), map->data.size());
  // gpmapctl's grid of the same region: PGM values round(255 (1 - p)), top row first.
  std::ostringstream bbox;
  bbox.precision(17);
  bbox << map->info.origin.position.x << "," << map->info.origin.position.y << ","
       << map->info.origin.position.x + width * 0.1 << ","
       << map->info.origin.position.y + height * 0.1;
  auto grid = testing::RunTool(GPMAPCTL_BINARY, server + "grid --bbox " + bbox.str() +
                                                    " --resolution 0.1 --out " + File("map.pgm"));
  ASSERT_EQ(grid.exit_code, 0) << grid.output;
  int pgm_width = 0, pgm_height = 0;
  const std::vector<int> pgm = ReadPgm(File("map.pgm"), &pgm_width, &pgm_height);
  ASSERT_EQ(pgm_width, width);
  ASSERT_EQ(pgm_height, height);
  int known = 0, unknown = 0, occupied = 0;
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const int value = map->data[static_cast<size_t>(y) * width + x];
      if (value == -1) {
        ++unknown;
        continue;
      }
      ++known;
      occupied += value >= 70 ? 1 : 0;
      const double p = 1.0 - pgm[static_cast<size_t>(height - 1 - y) * width + x] / 255.0;
      ASSERT_NEAR(value, 100.0 * p, 1.0) << "cell " << x << ", " << y;
    }
  }
  // Intel's corridors: most of the bounding box was never seen, walls are occupied.
  EXPECT_GT(known, 5000);
  EXPECT_GT(unknown, 5000);
  EXPECT_GT(occupied, 500);
  EXPECT_EQ(bridge->Stop(), 0) << bridge->Log();
}

TEST_F(RosBridgeTest,
       MissingTransformsOutOfOrderStampsAndAGpmapdRestartAreCountedAndNothingDoubles) {
  auto daemon = StartDaemon();
  const std::string address = daemon->address();
  const int port = daemon->port();
  auto bridge = StartBridge("bridge_faults", {{"gpmapd", address},
                                              {"publish_rate", "0"},
                                              {"transform_timeout", "0.3"},
                                              {"queue_size", "1000"}});
  ros::NodeHandle handle;
  ros::Publisher scans = handle.advertise<sensor_msgs::LaserScan>("/scan", 1000);
  ros::Publisher transforms = handle.advertise<tf2_msgs::TFMessage>("/tf", 1000);
  // Both connections up before the first message, or the first transforms could be lost.
  ASSERT_TRUE(WaitFor(
      [&] { return scans.getNumSubscribers() > 0 && transforms.getNumSubscribers() > 0; }, 30.0));
  const ros::Time start = ros::Time::now();
  auto stamp_of = [&](int k) { return start + ros::Duration(0.1 * k); };
  auto publish = [&](int k, const std::string& frame, bool with_transform) {
    if (with_transform) {
      geometry_msgs::TransformStamped transform;
      transform.header.stamp = stamp_of(k);
      transform.header.frame_id = "map";
      transform.child_frame_id = "laser";
      v1::Pose2D pose;
      pose.set_x(0.05 * k);
      pose.set_theta(0.01 * k);
      transform.transform = TransformFromPose(pose);
      tf2_msgs::TFMessage message;
      message.transforms.push_back(transform);
      transforms.publish(message);
    }
    sensor_msgs::LaserScan scan;
    scan.header.stamp = stamp_of(k);
    scan.header.frame_id = frame;
    scan.angle_min = -1.5f;
    scan.angle_increment = 0.05f;
    scan.range_min = 0.1f;
    scan.range_max = 20.0f;
    for (int b = 0; b < 61; ++b) scan.ranges.push_back(2.0f + 0.01f * b);
    scans.publish(scan);
    std::this_thread::sleep_for(std::chrono::milliseconds(15));
  };
  client::MapClient client(address);
  auto stored = [&] {
    auto stats = client.GetStats();
    return stats.ok() ? static_cast<long long>(stats->scans()) : -1LL;
  };
  for (int k = 0; k < 20; ++k) publish(k, "laser", true);
  for (int k : {5, 10, 19}) publish(k, "laser", true);         // not after the previous scan
  for (int k = 20; k < 24; ++k) publish(k, "nowhere", false);  // no transform ever
  ASSERT_TRUE(WaitFor([&] { return stored() == 20; }, 30.0)) << bridge->Log();

  // gpmapd dies; the robot goes on; gpmapd comes back on the same port.
  daemon->KillNow();
  for (int k = 24; k < 44; ++k) publish(k, "laser", true);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  auto restarted = StartDaemon(port);
  for (int k = 44; k < 54; ++k) publish(k, "laser", true);
  client::MapClient again(address);
  ASSERT_TRUE(WaitFor(
      [&] {
        auto stats = again.GetStats();
        return stats.ok() && stats->scans() == 50;
      },
      60.0))
      << bridge->Log();
  std::this_thread::sleep_for(std::chrono::seconds(1));
  auto stats = again.GetStats();
  ASSERT_TRUE(stats.ok());
  EXPECT_EQ(stats->scans(), 50u) << "a scan was stored twice";
  std::map<std::string, long long> status = BridgeStatus("bridge_faults");
  EXPECT_EQ(status["received"], 57);
  EXPECT_EQ(status["dropped_out_of_order"], 3);
  EXPECT_EQ(status["dropped_no_transform"], 4);
  EXPECT_EQ(status["dropped_queue_full"], 0);
  EXPECT_EQ(status["sent"], 50);
  EXPECT_EQ(status["acknowledged"], 50);
  EXPECT_GE(status["reconnects"], 1);
  EXPECT_EQ(status["gpmapd_serving"], 1);
  EXPECT_EQ(bridge->Stop(), 0) << bridge->Log();
}

// Issue 13: a log without usable timestamps (the simulator's are all 0) becomes a bag at a
// nominal 10 Hz, and `rosbag play` at its own timing and at 5x ends with every scan of the bag
// stored or counted as dropped by cause, the counts adding up to the bag's, with the default
// queue sizes.
TEST_F(RosBridgeTest, EveryScanOfABagPlayedAtItsTimingOrFasterIsStoredOrCounted) {
  const std::string simulated_log = File("simulated.log"), log = File("zero_stamps.log");
  auto simulated =
      testing::RunTool(GPMAP_SIM_BINARY, "--log " + simulated_log + " --poses 40 --beams 90");
  ASSERT_EQ(simulated.exit_code, 0) << simulated.output;
  {
    // Every record's timestamps (before and after the host name) set to 0, as in logs whose
    // logger wrote none.
    std::ifstream in(simulated_log);
    std::ofstream out(log);
    std::string line;
    while (std::getline(in, line)) {
      std::istringstream fields(line);
      std::vector<std::string> tokens;
      for (std::string token; fields >> token;) tokens.push_back(token);
      for (size_t i = 1; i + 1 < tokens.size(); ++i) {
        if (tokens[i] == "gpmap-sim") tokens[i - 1] = tokens[i + 1] = "0";
      }
      for (size_t i = 0; i < tokens.size(); ++i) out << (i ? " " : "") << tokens[i];
      out << "\n";
    }
  }
  const std::string bag = File("zero_stamps.bag");
  auto converted = testing::RunTool(GPMAP_CARMEN_TO_BAG_BINARY, "--log " + log + " --out " + bag);
  ASSERT_EQ(converted.exit_code, 0) << converted.output;
  EXPECT_NE(converted.output.find("stamped at 10 Hz"), std::string::npos) << converted.output;
  auto read = ReadBagScans(bag);
  ASSERT_TRUE(read.ok()) << read.status();
  ASSERT_EQ(read->scans.size(), 40u);
  EXPECT_NEAR(read->scans[39].timestamp() - read->scans[0].timestamp(), 3.9, 1e-6);

  auto daemon = StartDaemon();
  client::MapClient client(daemon->address());
  long long stored_before = 0;
  for (const char* speed : {"1", "5"}) {
    const std::string node = std::string("bridge_timing_") + speed;
    auto bridge = StartBridge(
        node, {{"gpmapd", daemon->address()}, {"publish_rate", "0"}, {"source_id", node}});
    const auto started = std::chrono::steady_clock::now();
    ChildProcess play({"rosbag", "play", "-q", "-d", "2", "-r", speed, bag},
                      File(node + "_play.log"));
    ASSERT_EQ(play.Wait(120.0), 0) << play.Log();
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    EXPECT_GT(seconds, 2.0 + 3.9 / std::stod(speed) * 0.9) << "the bag did not play at its timing";
    std::map<std::string, long long> status;
    auto accounted = [&] {
      status = BridgeStatus(node);
      const long long dropped = status["dropped_no_transform"] + status["dropped_out_of_order"] +
                                status["dropped_queue_full"] + status["refused"];
      return status["received"] + status["dropped_in_transport"] == 40 &&
             status["acknowledged"] + dropped == status["received"];
    };
    ASSERT_TRUE(WaitFor(accounted, 30.0)) << bridge->Log();
    auto stats = client.GetStats();
    ASSERT_TRUE(stats.ok());
    const long long stored = static_cast<long long>(stats->scans()) - stored_before;
    EXPECT_EQ(stored, status["acknowledged"]) << speed << "x";
    // At these rates nothing should be lost at all.
    EXPECT_EQ(status["dropped_in_transport"], 0) << speed << "x";
    EXPECT_EQ(status["dropped_queue_full"], 0) << speed << "x";
    EXPECT_EQ(status["dropped_no_transform"], 0) << speed << "x";
    EXPECT_EQ(stored, 40) << speed << "x";
    EXPECT_GE(status["transforms_received"], 40) << speed << "x";
    stored_before += stored;
    EXPECT_EQ(bridge->Stop(), 0) << bridge->Log();
  }
}

TEST_F(RosBridgeTest, TheBridgeStreamsOverTlsWithAWriteToken) {
  ASSERT_EQ(std::system(("bash " + std::string(GPMAP_SOURCE_DIR) + "/scripts/make-test-ca.sh " +
                         File("pki") + " > /dev/null")
                            .c_str()),
            0);
  const std::string write_token = "bridge-write-token-4e7f1a2b3c";
  const std::string admin_token = "bridge-admin-token-9d8c7b6a5f";
  std::ofstream(File("tokens")) << "write " << write_token << "\nadmin " << admin_token << "\n";
  std::ofstream(File("bridge.token")) << write_token << "\n";
  std::ofstream(File("gpmapd.yaml")) << "tls:\n  cert_file: " << File("pki/server.pem")
                                     << "\n  key_file: " << File("pki/server.key")
                                     << "\nauth:\n  tokens_file: " << File("tokens") << "\n";
  auto daemon = StartDaemon(0, {"--config", File("gpmapd.yaml")});
  auto bridge = StartBridge("bridge_tls", {{"gpmapd", daemon->address()},
                                           {"publish_rate", "0"},
                                           {"tls_ca", File("pki/ca.pem")},
                                           {"token_file", File("bridge.token")}});
  ros::NodeHandle handle;
  ros::Publisher scans = handle.advertise<sensor_msgs::LaserScan>("/scan", 100);
  ros::Publisher transforms = handle.advertise<tf2_msgs::TFMessage>("/tf", 100);
  ASSERT_TRUE(WaitFor(
      [&] { return scans.getNumSubscribers() > 0 && transforms.getNumSubscribers() > 0; }, 30.0));
  const ros::Time start = ros::Time::now();
  for (int k = 0; k < 10; ++k) {
    geometry_msgs::TransformStamped transform;
    transform.header.stamp = start + ros::Duration(0.1 * k);
    transform.header.frame_id = "map";
    transform.child_frame_id = "laser";
    v1::Pose2D pose;
    pose.set_x(0.05 * k);
    transform.transform = TransformFromPose(pose);
    tf2_msgs::TFMessage message;
    message.transforms.push_back(transform);
    transforms.publish(message);
    sensor_msgs::LaserScan scan;
    scan.header.stamp = transform.header.stamp;
    scan.header.frame_id = "laser";
    scan.angle_min = -1.5f;
    scan.angle_increment = 0.05f;
    scan.range_min = 0.1f;
    scan.range_max = 20.0f;
    for (int b = 0; b < 61; ++b) scan.ranges.push_back(2.0f + 0.01f * b);
    scans.publish(scan);
    std::this_thread::sleep_for(std::chrono::milliseconds(15));
  }
  client::TlsFiles files;
  files.ca_file = File("pki/ca.pem");
  client::ClientOptions options;
  options.credentials = *client::ChannelCredentialsFor(files);
  options.token = admin_token;
  client::MapClient admin(daemon->address(), options);
  ASSERT_TRUE(WaitFor(
      [&] {
        auto stats = admin.GetStats();
        return stats.ok() && stats->scans() == 10;
      },
      30.0))
      << bridge->Log();
  std::map<std::string, long long> status = BridgeStatus("bridge_tls");
  EXPECT_EQ(status["acknowledged"], 10);
  EXPECT_EQ(status["gpmapd_serving"], 1);
  // A plaintext client without a token gets nothing from this gpmapd.
  client::MapClient plaintext(daemon->address(), {.deadline_seconds = 2, .max_attempts = 1});
  EXPECT_FALSE(plaintext.GetStats().ok());
  EXPECT_EQ(bridge->Stop(), 0) << bridge->Log();
}

}  // namespace
}  // namespace gpmap::ros_bridge

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  gpmap::ros_bridge::RosEnvironment::instance = new gpmap::ros_bridge::RosEnvironment;
  ::testing::AddGlobalTestEnvironment(gpmap::ros_bridge::RosEnvironment::instance);
  return RUN_ALL_TESTS();
}
