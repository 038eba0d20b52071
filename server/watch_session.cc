#include "watch_session.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <thread>
#include <utility>

#include "conversions.h"

namespace gpmap::server {

namespace {

using Clock = std::chrono::steady_clock;

// How long one wait lasts before the session looks at the call and the daemon again.
constexpr double kPollSeconds = 0.1;

// The cell range [first, last] whose centres may lie in [low, high] along one axis, a cell wider
// on each side than the exact one (rounding), clamped to [0, cells).
std::pair<int, int> CellRange(double low, double high, double origin, double resolution,
                              int cells) {
  const double first = std::floor((low - origin) / resolution - 0.5);
  const double last = std::ceil((high - origin) / resolution - 0.5);
  return {static_cast<int>(std::clamp(first, 0.0, static_cast<double>(cells))),
          static_cast<int>(std::clamp(last, -1.0, static_cast<double>(cells - 1)))};
}

}  // namespace

WatchSession::WatchSession(const OccupancyMap& map, GridSpec grid,
                           const v1::WatchMapRequest& request, WatchSessionOptions options,
                           std::function<bool()> stopping)
    : map_(map),
      grid_(grid),
      request_(request),
      options_(std::move(options)),
      stopping_(std::move(stopping)) {}

std::int64_t WatchSession::MarkRegions(const MapChanges& changes) {
  std::int64_t marked = 0;
  for (const MapRegion& region : changes.regions) {
    const auto [i0, i1] =
        CellRange(region.min_x, region.max_x, grid_.min_x, grid_.resolution, grid_.width);
    const auto [j0, j1] =
        CellRange(region.min_y, region.max_y, grid_.min_y, grid_.resolution, grid_.height);
    for (int j = j0; j <= j1; ++j) {
      for (int i = i0; i <= i1; ++i) {
        const auto cell =
            static_cast<std::uint32_t>(i + static_cast<std::int64_t>(j) * grid_.width);
        if (marked_[cell] != 0) continue;
        marked_[cell] = 1;
        changed_.push_back(cell);  // the cells to recompute, for now
        ++marked;
      }
    }
  }
  return marked;
}

bool WatchSession::Update(std::uint32_t cell, double probability, double variance, bool force) {
  probability_[cell] = probability;
  variance_[cell] = variance;
  if (sent_probability_.empty()) return true;  // every change is sent
  // NaN (never sent) compares as a change.
  const double threshold = request_.min_change();
  if (!force && std::abs(probability - sent_probability_[cell]) <= threshold &&
      std::abs(variance - sent_variance_[cell]) <= threshold * std::abs(sent_variance_[cell])) {
    return false;
  }
  sent_probability_[cell] = probability;
  sent_variance_[cell] = variance;
  return true;
}

absl::Status WatchSession::Recompute(bool all, bool calibration, grpc::ServerContext* context) {
  const std::int64_t cells = grid_.cells();
  std::vector<std::uint32_t> queried;
  if (all) {
    queried.resize(static_cast<size_t>(cells));
    for (std::int64_t c = 0; c < cells; ++c) queried[c] = static_cast<std::uint32_t>(c);
  } else {
    queried.swap(changed_);
    std::sort(queried.begin(), queried.end());
  }
  changed_.clear();
  // The full BCM fuses a query's points jointly, so its batches are its limit.
  const int batch = map_.options().fusion == FusionKind::kFull
                        ? std::max(1, map_.options().max_full_fusion_points)
                        : 16'384;
  Eigen::Matrix2Xd points;
  for (size_t first = 0; first < queried.size(); first += batch) {
    if (context->IsCancelled()) return absl::CancelledError("the client cancelled the watch");
    const int count = static_cast<int>(std::min<size_t>(batch, queried.size() - first));
    points.resize(2, count);
    for (int k = 0; k < count; ++k) {
      const std::uint32_t cell = queried[first + k];
      points(0, k) = grid_.min_x + (cell % grid_.width + 0.5) * grid_.resolution;
      points(1, k) = grid_.min_y + (cell / grid_.width + 0.5) * grid_.resolution;
    }
    absl::StatusOr<OccupancyQueryResult> answer = map_.Query(points);
    if (!answer.ok()) return answer.status();
    for (int k = 0; k < count; ++k) {
      const std::uint32_t cell = queried[first + k];
      mean_[cell] = answer->mean[k];
      if (answer->evidence_probability.size() > 0)
        evidence_[cell] = answer->evidence_probability[k];
      const bool changed = all || answer->probability[k] != probability_[cell] ||
                           answer->variance[k] != variance_[cell];
      marked_[cell] =
          changed && Update(cell, answer->probability[k], answer->variance[k], all) ? 2 : 0;
    }
  }
  if (calibration && !all) {
    // Every other cell's p under the new alpha, beta; its mean, variance and evidence are
    // unchanged.
    const Eigen::VectorXd now =
        map_.Probability(Eigen::Map<const Eigen::VectorXd>(mean_.data(), cells),
                         Eigen::Map<const Eigen::VectorXd>(variance_.data(), cells),
                         Eigen::Map<const Eigen::VectorXd>(evidence_.data(), cells));
    for (std::int64_t c = 0; c < cells; ++c) {
      if (marked_[c] != 0) continue;
      const double p = now[c];
      if (p != probability_[c] && Update(static_cast<std::uint32_t>(c), p, variance_[c], false)) {
        marked_[c] = 2;
      }
    }
    for (std::int64_t c = 0; c < cells; ++c) {
      if (marked_[c] == 2) changed_.push_back(static_cast<std::uint32_t>(c));
      marked_[c] = 0;
    }
    return absl::OkStatus();
  }
  for (std::uint32_t cell : queried) {
    if (marked_[cell] == 2) changed_.push_back(cell);
    marked_[cell] = 0;
  }
  return absl::OkStatus();
}

bool WatchSession::Send(grpc::ServerWriter<v1::MapUpdate>* writer, std::uint64_t version,
                        bool full_refresh) {
  const size_t total = changed_.size();
  const size_t chunk = static_cast<size_t>(std::max(1, options_.chunk_cells));
  size_t first = 0;
  do {
    const size_t count = std::min(chunk, total - first);
    v1::MapUpdate update;
    update.set_map_epoch(options_.map_epoch);
    update.set_version(version);
    update.set_full_refresh(full_refresh);
    *update.mutable_grid() = request_.grid();
    update.set_update_cells(static_cast<std::uint32_t>(total));
    update.mutable_cell_indices()->Reserve(static_cast<int>(count));
    update.mutable_probability()->Reserve(static_cast<int>(count));
    update.mutable_variance()->Reserve(static_cast<int>(count));
    for (size_t k = first; k < first + count; ++k) {
      const std::uint32_t cell = changed_[k];
      update.add_cell_indices(cell);
      update.add_probability(probability_[cell]);
      update.add_variance(variance_[cell]);
    }
    first += count;
    update.set_last_chunk(first == total);
    if (!writer->Write(update)) return false;
  } while (first < total);
  changed_.clear();
  return true;
}

grpc::Status WatchSession::Run(grpc::ServerContext* context,
                               grpc::ServerWriter<v1::MapUpdate>* writer) {
  const size_t cells = static_cast<size_t>(grid_.cells());
  mean_.assign(cells, 0.0);
  evidence_.assign(cells, 0.5);
  variance_.assign(cells, std::nan(""));
  probability_.assign(cells, std::nan(""));
  marked_.assign(cells, 0);
  if (request_.min_change() > 0.0) {
    sent_variance_.assign(cells, std::nan(""));
    sent_probability_.assign(cells, std::nan(""));
  }
  const grpc::Status cancelled(grpc::StatusCode::CANCELLED, "the client cancelled the watch");
  const grpc::Status draining(grpc::StatusCode::UNAVAILABLE,
                              "gpmapd is shutting down; reconnect with the last version");
  const grpc::Status gone(grpc::StatusCode::CANCELLED, "the client went away");

  // The first update: every cell, or on a resume within this epoch only what changed since.
  std::uint64_t version = map_.version();
  bool full = true;
  std::vector<std::uint32_t> resumed;
  if (request_.since_version() > 0 && request_.map_epoch() == options_.map_epoch) {
    const MapChanges since = map_.ChangesSince(request_.since_version());
    version = since.version;
    if (!since.everything && !since.calibration) {
      const std::int64_t marked = MarkRegions(since);
      full = 2 * marked > static_cast<std::int64_t>(cells);  // a refresh is as cheap
      resumed.swap(changed_);
      for (std::uint32_t cell : resumed) marked_[cell] = 0;
    }
  }
  if (absl::Status status = Recompute(/*all=*/true, false, context); !status.ok())
    return context->IsCancelled() ? cancelled : ToGrpcStatus(status);
  if (!full) {
    std::sort(resumed.begin(), resumed.end());
    changed_.swap(resumed);
  }
  if (!Send(writer, version, full)) return gone;
  auto last_sent = Clock::now();
  auto last_start = last_sent;
  std::uint64_t sent_version = version;  // the client's version

  const auto interval = std::chrono::duration<double>(request_.min_interval_seconds());
  const auto idle_update = std::chrono::duration<double>(options_.idle_update_seconds);
  for (;;) {
    // Wait for the interval, then for a change, looking at the call and the daemon meanwhile.
    while (Clock::now() < last_start + interval) {
      if (context->IsCancelled()) return cancelled;
      if (stopping_()) return draining;
      std::this_thread::sleep_for(std::min<std::chrono::duration<double>>(
          last_start + interval - Clock::now(), std::chrono::duration<double>(kPollSeconds)));
    }
    while (map_.WaitForChange(version, kPollSeconds) <= version) {
      if (context->IsCancelled()) return cancelled;
      if (stopping_()) return draining;
      // Changes that moved no cell of the grid (elsewhere, or below min_change) were not sent:
      // once the map is quiet, an update without cells tells the client its version.
      if (sent_version < version && Clock::now() - last_sent >= idle_update) {
        if (!Send(writer, version, false)) return gone;
        sent_version = version;
        last_sent = Clock::now();
      }
    }
    if (context->IsCancelled()) return cancelled;
    if (stopping_()) return draining;
    last_start = Clock::now();
    const MapChanges changes = map_.ChangesSince(version);
    if (changes.everything) {
      if (absl::Status status = Recompute(/*all=*/true, false, context); !status.ok())
        return context->IsCancelled() ? cancelled : ToGrpcStatus(status);
    } else {
      MarkRegions(changes);
      if (absl::Status status = Recompute(/*all=*/false, changes.calibration, context);
          !status.ok()) {
        return context->IsCancelled() ? cancelled : ToGrpcStatus(status);
      }
    }
    if (!changes.everything && changed_.empty() && Clock::now() - last_sent < idle_update) {
      version = changes.version;  // nothing of the grid changed: the next update says so
      continue;
    }
    if (!Send(writer, changes.version, changes.everything)) return gone;
    version = changes.version;
    sent_version = version;
    last_sent = Clock::now();
  }
}

}  // namespace gpmap::server
