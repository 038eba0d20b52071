# Google Benchmark programs and the comparison against peers. Numbers in README.md beside this
# file are measured with
#   cmake -S . -B build-bench -DGPMAP_ASSERTIONS=OFF && cmake --build build-bench -j2
add_executable(core_benchmark core_benchmark.cc)
target_link_libraries(core_benchmark PRIVATE gpmap::core benchmark::benchmark TBB::tbb)

# The held-out-beam protocol (docs/evaluation.md), shared by the comparison programs and tested
# in tests/bench/evaluation_test.cc.
# (tests/CMakeLists.txt defines it first when the tests are built: occupancy_map_test uses it.)
if(NOT TARGET gpmap_evaluation)
  add_library(gpmap_evaluation evaluation.cc)
  target_include_directories(gpmap_evaluation PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(gpmap_evaluation PUBLIC gpmap::core)
endif()

find_package(octomap CONFIG QUIET)
if(octomap_FOUND)
  add_executable(compare_maps compare_maps.cc)
  target_include_directories(compare_maps PRIVATE ${OCTOMAP_INCLUDE_DIRS})
  # On the allocator gpmapd and gpmap-replay run on, so that its rates and peak RSS are theirs.
  target_link_libraries(compare_maps PRIVATE gpmap::allocator gpmap_evaluation gpmap::map
                        CLI11::CLI11 ${OCTOMAP_LIBRARIES})
else()
  message(STATUS "liboctomap-dev not found: compare_maps is not built")
endif()

if(GPMAP_BUILD_TESTS)
  add_executable(evaluation_test evaluation_test.cc)
  target_link_libraries(evaluation_test PRIVATE gpmap_evaluation GTest::gtest_main)
  gtest_discover_tests(evaluation_test DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60)
endif()

# The service path: network vs in-process ingestion, query latency under ingestion.
add_executable(server_benchmark server_benchmark.cc)
target_link_libraries(server_benchmark PRIVATE gpmap::allocator gpmap::map_service gpmap::client)
target_compile_definitions(server_benchmark PRIVATE GPMAP_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")

# A fleet on one gpmapd: several robots streaming at once while planners query (issue 15).
add_executable(fleet_benchmark fleet_benchmark.cc)
target_link_libraries(fleet_benchmark PRIVATE gpmap::allocator gpmap::map_service gpmap::client)
target_compile_definitions(fleet_benchmark PRIVATE GPMAP_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")

# Live updates under a full-rate push: WatchMap's latency (issue 16).
add_executable(watch_benchmark watch_benchmark.cc)
target_link_libraries(watch_benchmark PRIVATE gpmap::allocator gpmap::map_service gpmap::client)
target_compile_definitions(watch_benchmark PRIVATE GPMAP_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")

# The worst scans the default limits admit: insertion time and memory (docs/security.md).
add_executable(admissible_scan_benchmark admissible_scan_benchmark.cc)
target_link_libraries(admissible_scan_benchmark PRIVATE gpmap::core benchmark::benchmark)

# How well a lattice of mean and variance would answer p: the design input of a query cache.
add_executable(lattice_interpolation_benchmark lattice_interpolation_benchmark.cc)
target_link_libraries(lattice_interpolation_benchmark PRIVATE gpmap::core)

add_executable(planner_query_benchmark planner_query_benchmark.cc)
target_link_libraries(planner_query_benchmark PRIVATE gpmap::core)

# A map that grows: a simulated building ten times Freiburg 079's area, four robots (issue 15).
add_executable(large_world_benchmark large_world_benchmark.cc)
target_link_libraries(large_world_benchmark PRIVATE gpmap::core)
target_compile_definitions(large_world_benchmark PRIVATE GPMAP_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
