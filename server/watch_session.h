// WatchSession: one WatchMap call of the gpmap.v1.MapService — a watched grid of the map kept
// up to date at a client. It holds the latent mean, variance and p of every watched cell as
// last sent, waits for the map's version to move (OccupancyMap::WaitForChange), asks the map
// where its answers may have changed (ChangesSince), recomputes only those cells (a new
// calibration recomputes p from the held mean and variance, without a GP query), and sends the
// cells whose p or variance changed, in chunks. A client that reads slowly is not queued a
// backlog: while a write waits, changes accumulate and the next update covers them all.
//
// Memory: 25 bytes per watched cell for the session's life (41 with min_change; the service
// bounds the cells and the sessions), and the map's query temporaries for one batch of cells.
//
// Ownership: borrows the map for the duration of Run(). Thread-safety: Run() once, from the
// gRPC handler's thread; `stop` may be called from it at any time.
#ifndef GPMAP_SERVER_WATCH_SESSION_H_
#define GPMAP_SERVER_WATCH_SESSION_H_

#include <grpcpp/grpcpp.h>

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "gpmap/map/occupancy_map.h"
#include "gpmap/v1/map_service.grpc.pb.h"

namespace gpmap::server {

struct WatchSessionOptions {
  std::string map_epoch;              // this daemon run's epoch (MapUpdate.map_epoch)
  double min_interval_seconds = 0.0;  // between the starts of two updates
  int chunk_cells = 65'536;           // cells per MapUpdate message, at most
  // Changes that move no cell of the grid (elsewhere, or below min_change) are not sent at
  // once: an update without cells says the version once they stopped for this long, or with
  // the next change this long after the last update, so that a client's version catches up.
  double idle_update_seconds = 1.0;
};

class WatchSession {
 public:
  // `grid` is the validated form of `request.grid()`. `stopping()` is asked between updates
  // and while waiting: true ends the call with UNAVAILABLE (the daemon drains).
  WatchSession(const OccupancyMap& map, GridSpec grid, const v1::WatchMapRequest& request,
               WatchSessionOptions options, std::function<bool()> stopping);

  // Serves the call until the client cancels, a write fails or `stopping()`.
  grpc::Status Run(grpc::ServerContext* context, grpc::ServerWriter<v1::MapUpdate>* writer);

 private:
  // Recomputes every cell or the marked ones, and the p of the others after a new calibration;
  // collects the cells to send (those whose p or variance moved beyond min_change).
  absl::Status Recompute(bool all, bool calibration, grpc::ServerContext* context);
  // Stores a cell's new p and variance; true if the client must be sent them (always if
  // `force`: a full refresh sends every cell).
  bool Update(std::uint32_t cell, double probability, double variance, bool force);
  // Marks the cells whose centres lie in `changes.regions`; returns how many.
  std::int64_t MarkRegions(const MapChanges& changes);
  // Sends the collected cells as one update of `version`.
  bool Send(grpc::ServerWriter<v1::MapUpdate>* writer, std::uint64_t version, bool full_refresh);

  const OccupancyMap& map_;
  const GridSpec grid_;
  const v1::WatchMapRequest request_;
  const WatchSessionOptions options_;
  const std::function<bool()> stopping_;
  // Per cell: the map's answer as last computed, and (with min_change) as the client holds it.
  std::vector<double> mean_, variance_, probability_;
  std::vector<double> evidence_;  // the map's evidence_probability (0.5 without the layer)
  std::vector<double> sent_variance_, sent_probability_;  // empty without min_change
  std::vector<std::uint8_t> marked_;                      // per cell: to recompute
  std::vector<std::uint32_t> changed_;                    // cells of the next update, ascending
};

}  // namespace gpmap::server

#endif  // GPMAP_SERVER_WATCH_SESSION_H_
