// gpmap_ros_bridge: a ROS 1 node between a robot's laser and gpmapd. It subscribes to
// sensor_msgs/LaserScan, looks up each scan's sensor pose in the fixed frame through tf2 and
// streams the scans to gpmapd (libgpmap_client's ScanStreamWriter: reconnects and resends, and
// (source_id, seq = stamp in ns) lets gpmapd drop what it already has); it publishes the map as
// nav_msgs/OccupancyGrid (latched) with its variance as a second grid, and between full grids
// the cells that changed as map_msgs/OccupancyGridUpdate (from gpmapd's WatchMap), and offers
// train, snapshot, reset and status services. Parameters and topics: client/ros/README.md.
//
// Every scan is accounted for: ROS's subscription queues follow queue_size and tf_queue_size;
// a scan ROS dropped before the callback (a gap in its publisher's header.seq) is counted as
// dropped_in_transport, and every scan the callback sees is either sent or counted as dropped
// by cause. The bridge feeds its tf2 buffer from its own /tf and /tf_static subscriptions
// (tf2_ros::TransformListener's queues are fixed at 100 messages, too few for a bag played at
// speed, and a lost transform would have been interpolated over without a word).
//
// Threads: the subscriber callback only copies the scan into a bounded queue (full: the scan
// is dropped and counted), so ROS callbacks never wait for the network; one sender thread does
// the tf lookups (bounded wait) and writes the stream; with update_rate > 0 one watcher thread
// keeps a watch of the map's bounds (reopened when they grow) and publishes from it the full
// grids and the updates, and the publisher thread asks it for a full grid at publish_rate when
// updates were published since the last one; with update_rate 0 the publisher thread queries
// the grid at publish_rate. Services run on the spinner's threads.
#include <map_msgs/OccupancyGridUpdate.h>
#include <nav_msgs/MapMetaData.h>
#include <nav_msgs/OccupancyGrid.h>
#include <ros/ros.h>
#include <sensor_msgs/LaserScan.h>
#include <std_srvs/Trigger.h>
#include <tf2/exceptions.h>
#include <tf2_msgs/TFMessage.h>
#include <tf2_ros/buffer.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <sstream>
#include <string>
#include <thread>

#include "gpmap_client.h"
#include "ros_conversions.h"

namespace gpmap::ros_bridge {
namespace {

struct BridgeParameters {
  std::string gpmapd = "127.0.0.1:50051";
  std::string scan_topic = "scan";
  std::string frame_id = "map";    // the fixed frame: scans' poses and the published grids
  std::string source_id;           // default: the node's name
  double max_range = 0.0;          // > 0: readings at or beyond it count as no return
  double transform_timeout = 0.2;  // seconds to wait for a scan's transform
  double tf_cache_time = 60.0;     // seconds of transforms kept (tf2's default is 10)
  int queue_size = 200;       // scans between the callback and the stream, and ROS's scan queue
  int tf_queue_size = 2000;   // ROS's queue of /tf (and /tf_static) messages
  double resolution = 0.05;   // of the published grids, metres
  double publish_rate = 0.5;  // Hz; 0: publish only when asked (~publish service)
  // Hz of map_updates (the cells changed since the last full grid or update); 0: none, and full
  // grids come from QueryGrid at publish_rate instead of from a watch.
  double update_rate = 5.0;
  int max_watch_cells = 1'000'000;  // gpmapd's server.max_watch_cells; coarser beyond
  int max_grid_cells = 4'000'000;   // a larger map is published at a coarser resolution
  double unknown_variance_fraction = 0.95;
  bool publish_variance = true;
  // TLS (the CA that signed gpmapd's certificate; a client certificate and key for mutual TLS)
  // and the bearer token gpmapd's auth asks for (a file, or $GPMAP_TOKEN).
  std::string tls_ca, tls_cert, tls_key, token_file;
  std::string map_id;  // gpmapd's map (several per daemon); empty: its default map

  void Read(ros::NodeHandle& node) {
    node.param("gpmapd", gpmapd, gpmapd);
    node.param("tls_ca", tls_ca, tls_ca);
    node.param("tls_cert", tls_cert, tls_cert);
    node.param("tls_key", tls_key, tls_key);
    node.param("token_file", token_file, token_file);
    node.param("map_id", map_id, map_id);
    node.param("scan_topic", scan_topic, scan_topic);
    node.param("frame_id", frame_id, frame_id);
    node.param("source_id", source_id, ros::this_node::getName());
    node.param("max_range", max_range, max_range);
    node.param("transform_timeout", transform_timeout, transform_timeout);
    node.param("tf_cache_time", tf_cache_time, tf_cache_time);
    node.param("queue_size", queue_size, queue_size);
    node.param("tf_queue_size", tf_queue_size, tf_queue_size);
    node.param("resolution", resolution, resolution);
    node.param("publish_rate", publish_rate, publish_rate);
    node.param("update_rate", update_rate, update_rate);
    node.param("max_watch_cells", max_watch_cells, max_watch_cells);
    node.param("max_grid_cells", max_grid_cells, max_grid_cells);
    node.param("unknown_variance_fraction", unknown_variance_fraction, unknown_variance_fraction);
    node.param("publish_variance", publish_variance, publish_variance);
    queue_size = std::max(1, queue_size);
    tf_queue_size = std::max(1, tf_queue_size);
    resolution = resolution > 0.0 ? resolution : 0.05;
  }
};

// Shorter than the defaults: a bridge whose gpmapd is away should notice within seconds and
// shut down promptly (the scan stream has its own, unbounded, reconnect loop).
// Errors: a TLS or token file that cannot be read.
absl::StatusOr<client::ClientOptions> BridgeClientOptions(const BridgeParameters& parameters) {
  client::ClientOptions options;
  options.deadline_seconds = 10.0;
  options.max_attempts = 3;
  options.map_id = parameters.map_id;
  if (!parameters.tls_ca.empty()) {
    absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> credentials =
        client::ChannelCredentialsFor({parameters.tls_ca, parameters.tls_cert, parameters.tls_key});
    if (!credentials.ok()) return credentials.status();
    options.credentials = *credentials;
  }
  if (!parameters.token_file.empty()) {
    absl::StatusOr<std::string> token = client::ReadTokenFile(parameters.token_file);
    if (!token.ok()) return token.status();
    options.token = *token;
  } else if (const char* token = std::getenv("GPMAP_TOKEN"); token != nullptr) {
    options.token = token;
  }
  return options;
}

class Bridge {
 public:
  Bridge(ros::NodeHandle& node, ros::NodeHandle& private_node, BridgeParameters parameters,
         const client::ClientOptions& client_options)
      : parameters_(std::move(parameters)),
        client_(parameters_.gpmapd, client_options),
        tf_buffer_(ros::Duration(std::max(1.0, parameters_.tf_cache_time))) {
    // The spinner's threads fill the buffer while the sender waits in lookupTransform.
    tf_buffer_.setUsingDedicatedThread(true);
    tf_subscriber_ = node.subscribe<tf2_msgs::TFMessage>(
        "/tf", parameters_.tf_queue_size,
        [this](const tf2_msgs::TFMessage::ConstPtr& message) { OnTransforms(*message, false); });
    tf_static_subscriber_ = node.subscribe<tf2_msgs::TFMessage>(
        "/tf_static", parameters_.tf_queue_size,
        [this](const tf2_msgs::TFMessage::ConstPtr& message) { OnTransforms(*message, true); });
    writer_ = OpenStream();
    // Outgoing queues of more than one message: a full grid and the updates after it are one
    // history, and a subscriber whose connection is slow for a moment (a loaded machine) must
    // not lose a full grid published just before the next one (a watch reopened for new
    // bounds, gpmapd back after a restart), nor the updates that apply to it. Latched: a new
    // subscriber still gets the last full grid only.
    map_publisher_ = node.advertise<nav_msgs::OccupancyGrid>("map", 4, /*latch=*/true);
    metadata_publisher_ = node.advertise<nav_msgs::MapMetaData>("map_metadata", 1, /*latch=*/true);
    if (parameters_.update_rate > 0.0) {
      updates_publisher_ = node.advertise<map_msgs::OccupancyGridUpdate>("map_updates", 50);
      if (parameters_.publish_variance) {
        variance_updates_publisher_ =
            node.advertise<map_msgs::OccupancyGridUpdate>("map_variance_updates", 50);
      }
    }
    if (parameters_.publish_variance) {
      variance_publisher_ =
          node.advertise<nav_msgs::OccupancyGrid>("map_variance", 4, /*latch=*/true);
    }
    subscriber_ =
        node.subscribe(parameters_.scan_topic, parameters_.queue_size, &Bridge::OnScan, this);
    services_.push_back(private_node.advertiseService("train", &Bridge::Train, this));
    services_.push_back(private_node.advertiseService("snapshot", &Bridge::Snapshot, this));
    services_.push_back(private_node.advertiseService("reset", &Bridge::Reset, this));
    services_.push_back(private_node.advertiseService("publish", &Bridge::PublishNow, this));
    services_.push_back(private_node.advertiseService("status", &Bridge::Status, this));
    sender_ = std::thread([this] { SendLoop(); });
    publisher_ = std::thread([this] { PublishLoop(); });
    if (parameters_.update_rate > 0.0) watcher_ = std::thread([this] { WatchLoop(); });
  }

  ~Bridge() {
    {
      std::lock_guard lock(mutex_);
      stopping_ = true;
      if (watch_ != nullptr) watch_->Cancel();
    }
    changed_.notify_all();
    sender_.join();
    publisher_.join();
    if (watcher_.joinable()) watcher_.join();
    // A few seconds for what was written to be acknowledged; then the writer abandons the rest
    // (gpmapd would have them again from the robot's next run only if they are replayed).
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    while (writer_->acknowledged() < writer_->written() &&
           std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    if (writer_->acknowledged() < writer_->written()) {
      ROS_WARN("gpmap_ros_bridge: %llu scans not acknowledged at exit",
               static_cast<unsigned long long>(writer_->written() - writer_->acknowledged()));
    }
  }

 private:
  static constexpr int kStreamWindow = 256;

  std::unique_ptr<client::ScanStreamWriter> OpenStream() {
    client::ScanStreamOptions options;
    options.max_unacknowledged = kStreamWindow;
    options.give_up_seconds = 1e12;  // a robot keeps trying while gpmapd is away
    return client_.OpenScanStream(options);
  }

  void OnTransforms(const tf2_msgs::TFMessage& message, bool is_static) {
    for (const geometry_msgs::TransformStamped& transform : message.transforms) {
      try {
        tf_buffer_.setTransform(transform, "gpmap_ros_bridge", is_static);
        ++transforms_received_;
      } catch (const tf2::TransformException& error) {
        ROS_WARN_THROTTLE(5.0, "gpmap_ros_bridge: transform refused by tf2: %s", error.what());
      }
    }
  }

  void OnScan(const ros::MessageEvent<sensor_msgs::LaserScan const>& event) {
    const sensor_msgs::LaserScan::ConstPtr scan = event.getConstMessage();
    ++received_;
    {
      std::lock_guard lock(mutex_);
      // ROS numbers each publisher's messages (header.seq): a gap is scans its queues dropped.
      auto [last, first] = last_seq_.try_emplace(event.getPublisherName(), scan->header.seq);
      if (!first) {
        if (scan->header.seq > last->second + 1) {
          dropped_in_transport_ += scan->header.seq - last->second - 1;
          ROS_WARN_THROTTLE(5.0,
                            "gpmap_ros_bridge: ROS dropped %u scans before the bridge saw them "
                            "(raise ~queue_size)",
                            scan->header.seq - last->second - 1);
        }
        last->second = scan->header.seq;
      }
      if (static_cast<int>(queue_.size()) >= parameters_.queue_size) {
        ++dropped_queue_full_;
        ROS_WARN_THROTTLE(5.0, "gpmap_ros_bridge: scan queue full (%d); dropping scans",
                          parameters_.queue_size);
        return;
      }
      queue_.push_back(scan);
    }
    changed_.notify_all();
  }

  void SendLoop() {
    while (true) {
      sensor_msgs::LaserScan::ConstPtr scan;
      {
        std::unique_lock lock(mutex_);
        changed_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
        if (queue_.empty()) return;  // stopping
        scan = queue_.front();
        queue_.pop_front();
      }
      if (have_last_stamp_ && scan->header.stamp <= last_stamp_) {
        ++dropped_out_of_order_;
        ROS_WARN_THROTTLE(
            5.0, "gpmap_ros_bridge: scan stamped %.6f is not after the previous one; dropped",
            scan->header.stamp.toSec());
        continue;
      }
      geometry_msgs::TransformStamped pose;
      try {
        pose = tf_buffer_.lookupTransform(parameters_.frame_id, scan->header.frame_id,
                                          scan->header.stamp,
                                          ros::Duration(parameters_.transform_timeout));
      } catch (const tf2::TransformException& error) {
        ++dropped_no_transform_;
        ROS_WARN_THROTTLE(5.0, "gpmap_ros_bridge: no transform %s <- %s at %.6f: %s; dropped",
                          parameters_.frame_id.c_str(), scan->header.frame_id.c_str(),
                          scan->header.stamp.toSec(), error.what());
        continue;
      }
      last_stamp_ = scan->header.stamp;
      have_last_stamp_ = true;
      v1::LaserScan wire = ScanToProto(*scan, PoseFromTransform(pose.transform),
                                       parameters_.source_id, parameters_.max_range);
      // While the stream's window is full (gpmapd away or slow) wait here, not inside Write(),
      // so that shutdown is never stuck; meanwhile the queue fills and the callback drops.
      while (writer_->written() - writer_->acknowledged() >=
             static_cast<std::uint64_t>(kStreamWindow)) {
        {
          std::lock_guard lock(mutex_);
          if (stopping_) return;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
      if (absl::Status status = writer_->Write(std::move(wire)); !status.ok()) {
        ++refused_;
        ROS_ERROR_THROTTLE(5.0, "gpmap_ros_bridge: gpmapd refused a scan: %s",
                           std::string(status.message()).c_str());
        // A refused scan ends the stream (the server's answer is permanent): open a new one.
        std::lock_guard lock(writer_mutex_);
        writer_ = OpenStream();
        continue;
      }
      ++sent_;
    }
  }

  void PublishLoop() {
    if (parameters_.update_rate > 0.0) {
      FullGridTimer();
      return;
    }
    auto next = std::chrono::steady_clock::now();
    while (true) {
      {
        std::unique_lock lock(mutex_);
        if (parameters_.publish_rate > 0.0) {
          next += std::chrono::duration_cast<std::chrono::steady_clock::duration>(
              std::chrono::duration<double>(1.0 / parameters_.publish_rate));
          changed_.wait_until(lock, next, [&] { return stopping_ || publish_requested_; });
        } else {
          changed_.wait(lock, [&] { return stopping_ || publish_requested_; });
        }
        if (stopping_) return;
        publish_requested_ = false;
      }
      std::string error;
      if (!Publish(&error))
        ROS_WARN_THROTTLE(10.0, "gpmap_ros_bridge: no map published: %s", error.c_str());
      {
        std::lock_guard lock(mutex_);
        ++publish_rounds_;
      }
      changed_.notify_all();
    }
  }

  // With updates, the watcher publishes; every 1 / publish_rate this asks it for a full grid if
  // updates went out since the last one (the latched grid is what a late subscriber gets).
  void FullGridTimer() {
    std::unique_lock lock(mutex_);
    while (!stopping_) {
      if (parameters_.publish_rate > 0.0) {
        changed_.wait_for(lock, std::chrono::duration<double>(1.0 / parameters_.publish_rate),
                          [&] { return stopping_; });
      } else {
        changed_.wait(lock, [&] { return stopping_; });
      }
      if (stopping_) return;
      if (updates_since_full_ && watch_ != nullptr) {
        full_requested_ = true;
        watch_->Cancel();  // the watcher reopens; a first update is published as full grids
      }
    }
  }

  // The grid over the map's bounds at the configured resolution, coarser until it has at most
  // `max_cells` cells; nullopt with the reason if there is none (no answer, an empty map).
  std::optional<v1::GridSpec> BoundsGrid(double max_cells, std::string* error) {
    absl::StatusOr<v1::GetBoundsResponse> bounds = client_.GetBounds();
    if (!bounds.ok()) {
      *error = std::string(bounds.status().message());
      return std::nullopt;
    }
    if (bounds->empty()) {
      *error = "the map is empty";
      return std::nullopt;
    }
    double resolution = parameters_.resolution;
    const double width_m = bounds->max_x() - bounds->min_x(),
                 height_m = bounds->max_y() - bounds->min_y();
    while ((std::ceil(width_m / resolution) + 1) * (std::ceil(height_m / resolution) + 1) >
           max_cells) {
      resolution *= 2.0;
    }
    v1::GridSpec spec;
    // Cells aligned to multiples of the resolution, so that consecutive grids line up.
    spec.set_min_x(std::floor(bounds->min_x() / resolution) * resolution);
    spec.set_min_y(std::floor(bounds->min_y() / resolution) * resolution);
    spec.set_resolution(resolution);
    spec.set_width(
        static_cast<std::uint32_t>(std::ceil((bounds->max_x() - spec.min_x()) / resolution)) + 1);
    spec.set_height(
        static_cast<std::uint32_t>(std::ceil((bounds->max_y() - spec.min_y()) / resolution)) + 1);
    return spec;
  }

  // The prior variance: the map's answer far from every observation.
  std::optional<double> PriorVariance(std::string* error) {
    v1::QueryPointsRequest far;
    v1::Point2D* point = far.add_points();
    point->set_x(1e7);
    point->set_y(1e7);
    absl::StatusOr<v1::QueryPointsResponse> prior = client_.QueryPoints(far);
    if (!prior.ok() || prior->variance_size() != 1) {
      *error =
          prior.ok() ? "no prior variance in the answer" : std::string(prior.status().message());
      return std::nullopt;
    }
    return prior->variance(0);
  }

  void PublishFull(const nav_msgs::OccupancyGrid& map, const nav_msgs::OccupancyGrid* variance) {
    metadata_publisher_.publish(map.info);
    map_publisher_.publish(map);
    if (variance != nullptr) variance_publisher_.publish(*variance);
    ++published_;
  }

  // One grid over the map's bounds; false with the reason if there was nothing to publish.
  bool Publish(std::string* error) {
    std::optional<v1::GridSpec> spec = BoundsGrid(parameters_.max_grid_cells, error);
    if (!spec.has_value()) return false;
    v1::QueryGridRequest request;
    *request.mutable_grid() = *spec;
    request.set_with_variance(true);
    absl::StatusOr<client::Grid> grid = client_.QueryGrid(request);
    if (!grid.ok()) {
      *error = std::string(grid.status().message());
      return false;
    }
    const std::optional<double> prior = PriorVariance(error);
    if (!prior.has_value()) return false;
    const ros::Time now = ros::Time::now();
    const nav_msgs::OccupancyGrid map =
        ToOccupancyGrid(*grid, GridLayer::kProbability, *prior,
                        parameters_.unknown_variance_fraction, parameters_.frame_id, now);
    if (parameters_.publish_variance) {
      const nav_msgs::OccupancyGrid variance =
          ToOccupancyGrid(*grid, GridLayer::kVariance, *prior,
                          parameters_.unknown_variance_fraction, parameters_.frame_id, now);
      PublishFull(map, &variance);
    } else {
      PublishFull(map, nullptr);
    }
    return true;
  }

  // Whether `inner` lies within `outer` on the same lattice.
  static bool Covers(const v1::GridSpec& outer, const v1::GridSpec& inner) {
    const double r = outer.resolution();
    return inner.resolution() == r && inner.min_x() >= outer.min_x() - 1e-9 &&
           inner.min_y() >= outer.min_y() - 1e-9 &&
           inner.min_x() + inner.width() * r <= outer.min_x() + outer.width() * r + 1e-9 &&
           inner.min_y() + inner.height() * r <= outer.min_y() + outer.height() * r + 1e-9;
  }

  // The watcher thread (update_rate > 0): a watch of the map's bounds; its first update (and
  // every full refresh) is published as full grids, the others as map_updates. Reopened when
  // the bounds outgrow it or the publisher thread asks for a full grid.
  void WatchLoop() {
    const double max_cells = std::min(parameters_.max_grid_cells, parameters_.max_watch_cells);
    while (true) {
      {
        std::lock_guard lock(mutex_);
        if (stopping_) return;
      }
      std::string error;
      std::optional<v1::GridSpec> spec = BoundsGrid(max_cells, &error);
      std::optional<double> prior = spec.has_value() ? PriorVariance(&error) : std::nullopt;
      if (!spec.has_value() || !prior.has_value()) {
        ROS_WARN_THROTTLE(10.0, "gpmap_ros_bridge: no map published: %s", error.c_str());
        std::unique_lock lock(mutex_);
        if (publish_requested_) {  // nothing to publish: the round ends without a grid
          publish_requested_ = false;
          ++publish_rounds_;
          changed_.notify_all();
        }
        changed_.wait_for(lock, std::chrono::seconds(1), [&] { return stopping_; });
        continue;
      }
      client::WatchOptions options;
      options.min_interval_seconds = 1.0 / parameters_.update_rate;
      options.give_up_seconds = 1e12;  // the watch resumes while gpmapd is away
      std::unique_ptr<client::MapWatch> watch = client_.Watch(*spec, options);
      {
        std::lock_guard lock(mutex_);
        if (stopping_) return;
        watch_ = watch.get();
        full_requested_ = false;
      }
      WatchUpdates(*watch, *spec, *prior);
      std::lock_guard lock(mutex_);
      watch_ = nullptr;
    }
  }

  // Publishes the updates of one watch until it ends (cancelled, or outgrown by the bounds).
  void WatchUpdates(client::MapWatch& watch, const v1::GridSpec& spec, double prior) {
    nav_msgs::OccupancyGrid held_map, held_variance;  // as the subscribers have them
    bool have_full = false;
    auto bounds_checked = std::chrono::steady_clock::now();
    for (;;) {
      absl::StatusOr<const client::WatchedGrid*> grid = watch.Next();
      if (!grid.ok()) {
        if (grid.status().code() != absl::StatusCode::kCancelled) {
          ROS_WARN_THROTTLE(10.0, "gpmap_ros_bridge: map watch: %s",
                            std::string(grid.status().message()).c_str());
        }
        return;
      }
      std::string error;
      if ((*grid)->full_refresh && have_full) {
        // New hyperparameters: the prior variance may have changed too.
        if (std::optional<double> again = PriorVariance(&error)) prior = *again;
      }
      const ros::Time now = ros::Time::now();
      const double fraction = parameters_.unknown_variance_fraction;
      nav_msgs::OccupancyGrid map = ToOccupancyGrid(**grid, GridLayer::kProbability, prior,
                                                    fraction, parameters_.frame_id, now);
      std::optional<nav_msgs::OccupancyGrid> variance;
      if (parameters_.publish_variance) {
        variance = ToOccupancyGrid(**grid, GridLayer::kVariance, prior, fraction,
                                   parameters_.frame_id, now);
      }
      if (!have_full || (*grid)->full_refresh) {
        PublishFull(map, variance ? &*variance : nullptr);
        held_map = std::move(map);
        if (variance) held_variance = std::move(*variance);
        have_full = true;
        std::lock_guard lock(mutex_);
        updates_since_full_ = false;
        if (publish_requested_) {
          publish_requested_ = false;
          ++publish_rounds_;
          changed_.notify_all();
        }
      } else {
        if (std::optional<map_msgs::OccupancyGridUpdate> update = GridUpdate(held_map, map)) {
          updates_publisher_.publish(*update);
          ApplyGridUpdate(*update, &held_map);
          ++published_updates_;
          std::lock_guard lock(mutex_);
          updates_since_full_ = true;
        }
        if (variance) {
          if (std::optional<map_msgs::OccupancyGridUpdate> update =
                  GridUpdate(held_variance, *variance)) {
            variance_updates_publisher_.publish(*update);
            ApplyGridUpdate(*update, &held_variance);
          }
        }
      }
      // A map that grew beyond the watched grid: a new watch over its new bounds.
      if (std::chrono::steady_clock::now() - bounds_checked > std::chrono::seconds(2)) {
        bounds_checked = std::chrono::steady_clock::now();
        const double max_cells = std::min(parameters_.max_grid_cells, parameters_.max_watch_cells);
        std::optional<v1::GridSpec> now_spec = BoundsGrid(max_cells, &error);
        if (now_spec.has_value() && !Covers(spec, *now_spec)) return;
      }
      std::lock_guard lock(mutex_);
      if (stopping_ || full_requested_) return;
    }
  }

  bool Train(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& response) {
    absl::StatusOr<v1::TrainingStatus> started = client_.StartTraining(v1::StartTrainingRequest());
    response.success = started.ok();
    response.message = started.ok()
                           ? "training " + std::to_string(started->training_id()) + " started"
                           : std::string(started.status().message());
    return true;
  }

  bool Snapshot(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& response) {
    absl::StatusOr<v1::SnapshotResponse> snapshot = client_.Snapshot();
    response.success = snapshot.ok();
    response.message = snapshot.ok() ? snapshot->path() : std::string(snapshot.status().message());
    return true;
  }

  bool Reset(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& response) {
    const absl::Status status = client_.Reset();
    response.success = status.ok();
    response.message = status.ok() ? "the map is empty" : std::string(status.message());
    return true;
  }

  // Publishes the grids now and answers when that round is done.
  bool PublishNow(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& response) {
    std::unique_lock lock(mutex_);
    const std::uint64_t round = publish_rounds_;
    publish_requested_ = true;
    // A watch in progress is reopened: its first update is published as full grids.
    if (watch_ != nullptr) {
      full_requested_ = true;
      watch_->Cancel();
    }
    changed_.notify_all();
    changed_.wait_for(lock, std::chrono::seconds(60),
                      [&] { return stopping_ || publish_rounds_ > round; });
    response.success = publish_rounds_ > round;
    response.message = "published " + std::to_string(published_.load()) + " grids";
    return true;
  }

  // Counters as "name=value" pairs, one per line.
  bool Status(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& response) {
    std::ostringstream out;
    std::size_t queued;
    {
      std::lock_guard lock(mutex_);
      queued = queue_.size();
      out << "dropped_queue_full=" << dropped_queue_full_
          << "\ndropped_in_transport=" << dropped_in_transport_ << "\n";
    }
    absl::StatusOr<bool> serving = client_.Health();
    std::uint64_t acknowledged, duplicates;
    int reconnects;
    {
      std::lock_guard lock(writer_mutex_);
      acknowledged = writer_->acknowledged();
      duplicates = writer_->duplicates();
      reconnects = writer_->reconnects();
    }
    out << "received=" << received_.load() << "\nqueued=" << queued << "\nsent=" << sent_.load()
        << "\nacknowledged=" << acknowledged << "\nduplicates=" << duplicates
        << "\nreconnects=" << reconnects
        << "\ndropped_no_transform=" << dropped_no_transform_.load()
        << "\ndropped_out_of_order=" << dropped_out_of_order_.load()
        << "\nrefused=" << refused_.load() << "\npublished=" << published_.load()
        << "\npublished_updates=" << published_updates_.load()
        << "\ntransforms_received=" << transforms_received_.load()
        << "\ngpmapd_serving=" << (serving.ok() && *serving ? 1 : 0) << "\n";
    response.success = true;
    response.message = out.str();
    return true;
  }

  const BridgeParameters parameters_;
  client::MapClient client_;
  // Written by the sender thread; replaced (by the sender only) under writer_mutex_, which
  // Status() holds to read its counters.
  std::mutex writer_mutex_;
  std::unique_ptr<client::ScanStreamWriter> writer_;
  tf2_ros::Buffer tf_buffer_;
  ros::Subscriber tf_subscriber_, tf_static_subscriber_;
  ros::Publisher map_publisher_, metadata_publisher_, variance_publisher_;
  ros::Publisher updates_publisher_, variance_updates_publisher_;
  ros::Subscriber subscriber_;
  std::vector<ros::ServiceServer> services_;

  std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<sensor_msgs::LaserScan::ConstPtr> queue_;  // guarded by mutex_
  std::int64_t dropped_queue_full_ = 0;                 // guarded by mutex_
  std::int64_t dropped_in_transport_ = 0;               // guarded by mutex_
  std::map<std::string, std::uint32_t> last_seq_;       // per publisher; guarded by mutex_
  bool stopping_ = false;                               // guarded by mutex_
  bool publish_requested_ = false;                      // guarded by mutex_
  std::uint64_t publish_rounds_ = 0;                    // guarded by mutex_
  client::MapWatch* watch_ = nullptr;  // the watcher's open watch; guarded by mutex_
  bool full_requested_ = false;        // the watch was cancelled for a full grid; mutex_
  bool updates_since_full_ = false;    // guarded by mutex_
  ros::Time last_stamp_;               // sender thread only
  bool have_last_stamp_ = false;
  std::atomic<std::int64_t> received_{0}, sent_{0}, dropped_no_transform_{0},
      dropped_out_of_order_{0}, refused_{0}, published_{0}, published_updates_{0},
      transforms_received_{0};
  std::thread sender_, publisher_, watcher_;
};

}  // namespace
}  // namespace gpmap::ros_bridge

int main(int argc, char** argv) {
  ros::init(argc, argv, "gpmap_ros_bridge");
  ros::NodeHandle node;
  ros::NodeHandle private_node("~");
  gpmap::ros_bridge::BridgeParameters parameters;
  parameters.Read(private_node);
  ROS_INFO("gpmap_ros_bridge: %s -> gpmapd at %s as source %s, grids in %s at %.3f m every %.2f s",
           parameters.scan_topic.c_str(), parameters.gpmapd.c_str(), parameters.source_id.c_str(),
           parameters.frame_id.c_str(), parameters.resolution,
           parameters.publish_rate > 0 ? 1.0 / parameters.publish_rate : 0.0);
  absl::StatusOr<gpmap::client::ClientOptions> client_options =
      gpmap::ros_bridge::BridgeClientOptions(parameters);
  if (!client_options.ok()) {
    ROS_FATAL("gpmap_ros_bridge: %s", std::string(client_options.status().message()).c_str());
    return 1;
  }
  ros::AsyncSpinner spinner(2);
  spinner.start();
  {
    gpmap::ros_bridge::Bridge bridge(node, private_node, parameters, *client_options);
    ros::waitForShutdown();
  }
  return 0;
}
