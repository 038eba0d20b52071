# gpmapd and its parts: the durable scan store (SQLite, WAL), the wire conversions, the ingest
# pipeline, the map instance (snapshots, recovery, training), the gRPC service, metrics.
find_package(SQLite3 REQUIRED)

add_library(gpmap_scan_store scan_store.cc)
add_library(gpmap::scan_store ALIAS gpmap_scan_store)
target_include_directories(gpmap_scan_store PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(gpmap_scan_store PUBLIC gpmap::proto absl::status absl::statusor
                      PRIVATE SQLite::SQLite3)

# Wire messages <-> engine types, absl::Status -> grpc::Status.
add_library(gpmap_conversions conversions.cc)
add_library(gpmap::conversions ALIAS gpmap_conversions)
target_include_directories(gpmap_conversions PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(gpmap_conversions PUBLIC gpmap::core gpmap::proto)

# The bounded ingest queue: commit to the store, acknowledge, insert into the map; recovery.
find_package(Threads REQUIRED)
add_library(gpmap_ingest ingest_pipeline.cc)
add_library(gpmap::ingest ALIAS gpmap_ingest)
target_link_libraries(gpmap_ingest PUBLIC gpmap::scan_store gpmap::conversions Threads::Threads)

# The daemon's state: map + store + pipeline + snapshots + background training.
find_package(spdlog REQUIRED)
add_library(gpmap_map_instance map_instance.cc training_job.cc)
add_library(gpmap::map_instance ALIAS gpmap_map_instance)
target_link_libraries(gpmap_map_instance PUBLIC gpmap::ingest PRIVATE spdlog::spdlog)

# The gpmap.v1.MapService implementation over a MapInstance.
add_library(gpmap_map_service map_service.cc)
add_library(gpmap::map_service ALIAS gpmap_map_service)
target_link_libraries(gpmap_map_service PUBLIC gpmap::map_instance gpmap::proto)
