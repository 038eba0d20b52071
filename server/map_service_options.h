// MapServiceOptions: the per-request and per-stream limits of the gpmap.v1.MapService
// (map_service.h), apart from the service so that the daemon's config can hold them without the
// gRPC headers. The `server:` section of the config sets them (daemon_config.h).
//
// Thread-safety: plain values.
#ifndef GPMAP_SERVER_MAP_SERVICE_OPTIONS_H_
#define GPMAP_SERVER_MAP_SERVICE_OPTIONS_H_

#include <cstdint>

namespace gpmap::server {

struct MapServiceOptions {
  // Per QueryPoints call; 100,000 points keep request and answer under gRPC's 4 MiB default.
  int max_query_points = 100'000;
  std::int64_t max_grid_cells = 50'000'000;  // per QueryGrid call
  // Per QueryPaths call: samples along the paths; their segments may cross a hundredth as many
  // cells of the map (each costs line integrals).
  std::int64_t max_path_samples = 1'000'000;
  int grid_chunk_cells = 65'536;  // cells per GridChunk and per MapUpdate (~1.3 MiB)
  // WatchMap: watches open at once, at most (each holds a gRPC thread and 24 bytes per watched
  // cell), and the cells of one watch (1,000 x 1,000: 50 m square at 5 cm).
  int max_watches = 8;
  std::int64_t max_watch_cells = 1'000'000;
  // How long a PushScan or a PushScans stream waits for room in a full ingest queue before it
  // answers RESOURCE_EXHAUSTED.
  double queue_wait_seconds = 5.0;
  // PushScans streams open at once, at most; each holds a gRPC thread and an ack thread.
  int max_streams = 64;
  // A PushScans stream that sends no scan for this long is cancelled (0: never). The client
  // library's ScanStreamWriter reopens a stream when it has scans again.
  double stream_idle_seconds = 120.0;
  // Maps one gpmapd serves, at most, the default one included: CreateMap answers
  // RESOURCE_EXHAUSTED beyond. Each map holds two threads, its store's open files and up to
  // map.memory_budget of factors. Maps already in the data directory always open.
  int max_maps = 16;
  // StartTraining: requests may ask for at most these.
  int max_training_sample = 100'000;
  int max_training_evaluations = 10'000;
};

}  // namespace gpmap::server

#endif  // GPMAP_SERVER_MAP_SERVICE_OPTIONS_H_
