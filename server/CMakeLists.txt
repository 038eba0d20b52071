# gpmapd's parts. So far: the durable scan store (SQLite, WAL).
find_package(SQLite3 REQUIRED)

add_library(gpmap_scan_store scan_store.cc)
add_library(gpmap::scan_store ALIAS gpmap_scan_store)
target_include_directories(gpmap_scan_store PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(gpmap_scan_store PUBLIC gpmap::proto absl::status absl::statusor
                      PRIVATE SQLite::SQLite3)
