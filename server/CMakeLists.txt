# gpmapd's parts. So far: the durable scan store (SQLite, WAL) and the wire conversions.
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
