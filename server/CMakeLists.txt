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
find_package(spdlog REQUIRED)
target_link_libraries(gpmap_ingest PUBLIC gpmap::scan_store gpmap::conversions Threads::Threads
                      PRIVATE spdlog::spdlog)

# The daemon's state: map + store + pipeline + snapshots + background training, and the lock
# that keeps one process per data directory.
add_library(gpmap_map_instance map_instance.cc map_registry.cc training_job.cc data_directory_lock.cc)
add_library(gpmap::map_instance ALIAS gpmap_map_instance)
target_link_libraries(gpmap_map_instance PUBLIC gpmap::ingest PRIVATE spdlog::spdlog)

# The gpmap.v1.MapService implementation over a MapInstance, and who may call what.
add_library(gpmap_map_service map_service.cc push_scans_session.cc watch_session.cc
            service_conversions.cc access_control.cc)
add_library(gpmap::map_service ALIAS gpmap_map_service)
target_link_libraries(gpmap_map_service PUBLIC gpmap::map_instance gpmap::proto)

# Prometheus metrics and the gRPC call interceptor.
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(prometheus-cpp CONFIG REQUIRED)
add_library(gpmap_metrics metrics.cc)
add_library(gpmap::metrics ALIAS gpmap_metrics)
target_link_libraries(gpmap_metrics PUBLIC gpmap::map_instance gRPC::grpc++
                      PRIVATE prometheus-cpp::core prometheus-cpp::pull)

# The daemon's YAML config (server:, training:, map:).
add_library(gpmap_daemon_config daemon_config.cc)
add_library(gpmap::daemon_config ALIAS gpmap_daemon_config)
target_link_libraries(gpmap_daemon_config PUBLIC gpmap::map_instance gpmap::map PRIVATE spdlog::spdlog)

# gpmapd itself. sd_notify when libsystemd is there (Debian: libsystemd-dev).
find_package(PkgConfig REQUIRED)
pkg_check_modules(SYSTEMD IMPORTED_TARGET libsystemd)
add_executable(gpmapd gpmapd.cc health_service.cc)
target_link_libraries(gpmapd PRIVATE gpmap::allocator gpmap::daemon_config gpmap::map_service gpmap::metrics gpmap::health_proto spdlog::spdlog
                      CLI11::CLI11 gRPC::grpc++_reflection)
if(SYSTEMD_FOUND)
  target_compile_definitions(gpmapd PRIVATE GPMAP_HAVE_SYSTEMD)
  target_link_libraries(gpmapd PRIVATE PkgConfig::SYSTEMD)
endif()

install(TARGETS gpmapd RUNTIME DESTINATION bin COMPONENT runtime)
