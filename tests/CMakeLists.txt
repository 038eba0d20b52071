include(GoogleTest)
find_package(SQLite3 REQUIRED)

# One executable per part of core/ (tests/core mirrors the sources of core/gp, io, map, sim).
function(gpmap_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE gpmap::core GTest::gtest_main TBB::tbb)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  # Every test takes well under a minute on the CI machine; one that hangs (a watch waiting for
  # an update, a stream for an ack) fails after 5 minutes rather than ctest's default 25.
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
endfunction()

gpmap_test(kernel_test core/kernel_test.cc core/quadrature_test.cc)
gpmap_test(observation_covariance_test core/observation_covariance_test.cc)
gpmap_test(gaussian_process_test core/gaussian_process_test.cc)
gpmap_test(classification_test core/classification_test.cc)
gpmap_test(learning_test core/learning_test.cc)
gpmap_test(committee_test core/committee_test.cc)
gpmap_test(active_sampling_test core/active_sampling_test.cc)
gpmap_test(kernel_spec_test core/kernel_spec_test.cc)
gpmap_test(gpmap_gp_test tools/gpmap_gp_test.cc)
# Peers in Python: Debian's own interpreter, which has python3-sklearn (a pyenv python3 earlier
# on PATH does not).
if(EXISTS /usr/bin/python3)
  add_test(NAME MulticlassPeerTest.ReidsGpAndOneVersusRestAgainstScikitLearn
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/peers/multiclass_against_scikit_learn.py
                   $<TARGET_FILE:gpmap-gp>)
  set_tests_properties(MulticlassPeerTest.ReidsGpAndOneVersusRestAgainstScikitLearn PROPERTIES TIMEOUT 600)
  # The Bayesian Hilbert map port that tests/bench/README.md scores on compare_maps' splits.
  add_test(NAME BayesianHilbertMapPeerTest.PortMatchesTheDenseModelAndScikitLearnScores
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/bench/bayesian_hilbert_map_test.py)
  set_tests_properties(BayesianHilbertMapPeerTest.PortMatchesTheDenseModelAndScikitLearnScores PROPERTIES TIMEOUT 300)
  # The BGKOctoMap port that tests/bench/README.md scores on the same splits.
  add_test(NAME BgkOctoMapPeerTest.PortMatchesLa3dmsTrainingDataAndABruteForceSum
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/bench/bgk_octomap_test.py)
  set_tests_properties(BgkOctoMapPeerTest.PortMatchesLa3dmsTrainingDataAndABruteForceSum PROPERTIES TIMEOUT 300)
endif()
target_compile_definitions(gpmap_gp_test PRIVATE GPMAP_GP_BINARY="$<TARGET_FILE:gpmap-gp>")
add_dependencies(gpmap_gp_test gpmap-gp)
gpmap_test(gpmap_demo_test tools/gpmap_demo_test.cc)
target_compile_definitions(gpmap_demo_test PRIVATE GPMAP_DEMO_BINARY="$<TARGET_FILE:gpmap-demo>")
add_dependencies(gpmap_demo_test gpmap-demo)
gpmap_test(carmen_log_test core/carmen_log_test.cc)
# The shared datasets sit beside the repository (../shared/data); the test skips without them.
target_compile_definitions(carmen_log_test PRIVATE GPMAP_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
gpmap_test(sensor_model_test core/sensor_model_test.cc)
gpmap_test(map_server_format_test core/map_server_format_test.cc)
gpmap_test(simulator_test core/simulator_test.cc)
gpmap_test(submap_test core/submap_test.cc)
# The held-out-beam protocol (tests/bench/evaluation.h), for the map's tests and the benchmarks.
add_library(gpmap_evaluation bench/evaluation.cc)
target_include_directories(gpmap_evaluation PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/bench)
target_link_libraries(gpmap_evaluation PUBLIC gpmap::core)
gpmap_test(occupancy_map_test core/occupancy_map_test.cc)
gpmap_test(memory_budget_test core/memory_budget_test.cc)
gpmap_test(query_gradient_test core/query_gradient_test.cc)
gpmap_test(path_query_test core/path_query_test.cc)
gpmap_test(frontier_test core/frontier_test.cc)
gpmap_test(scan_limits_test core/scan_limits_test.cc)
gpmap_test(self_training_test core/self_training_test.cc)
target_link_libraries(occupancy_map_test PRIVATE gpmap_evaluation)
target_include_directories(occupancy_map_test PRIVATE ${PROJECT_SOURCE_DIR}/core/map)
gpmap_test(map_snapshot_test core/map_snapshot_test.cc)
# The held-out calibration is internal to the map module: its header is not installed.
gpmap_test(held_out_calibration_test core/held_out_calibration_test.cc)
target_include_directories(held_out_calibration_test PRIVATE ${PROJECT_SOURCE_DIR}/core/map)
gpmap_test(change_journal_test core/change_journal_test.cc)
target_include_directories(change_journal_test PRIVATE ${PROJECT_SOURCE_DIR}/core/map)
gpmap_test(evidence_layer_test core/evidence_layer_test.cc)
target_include_directories(evidence_layer_test PRIVATE ${PROJECT_SOURCE_DIR}/core/map)
gpmap_test(map_config_test core/map_config_test.cc)
target_link_libraries(map_config_test PRIVATE gpmap::map)
gpmap_test(gpmap_replay_test tools/gpmap_replay_test.cc)
target_compile_definitions(gpmap_replay_test PRIVATE GPMAP_REPLAY_BINARY="$<TARGET_FILE:gpmap-replay>")
if(GPMAP_USE_JEMALLOC)
  target_compile_definitions(gpmap_replay_test PRIVATE GPMAP_WITH_JEMALLOC)
endif()
add_dependencies(gpmap_replay_test gpmap-replay)
gpmap_test(map_service_proto_test proto/map_service_proto_test.cc)
target_link_libraries(map_service_proto_test PRIVATE gpmap::proto)
gpmap_test(scan_store_test server/scan_store_test.cc)
target_link_libraries(scan_store_test PRIVATE gpmap::scan_store)
gpmap_test(conversions_test server/conversions_test.cc)
target_link_libraries(conversions_test PRIVATE gpmap::conversions)
gpmap_test(ingest_pipeline_test server/ingest_pipeline_test.cc)
target_link_libraries(ingest_pipeline_test PRIVATE gpmap::ingest SQLite::SQLite3)
gpmap_test(map_service_test server/map_service_test.cc)
target_link_libraries(map_service_test PRIVATE gpmap::map_service)
gpmap_test(map_registry_test server/map_registry_test.cc)
target_link_libraries(map_registry_test PRIVATE gpmap::map_service gpmap::client)
gpmap_test(watch_map_test server/watch_map_test.cc)
target_link_libraries(watch_map_test PRIVATE gpmap::map_service gpmap::client)
gpmap_test(service_limits_test server/service_limits_test.cc)
target_link_libraries(service_limits_test PRIVATE gpmap::map_service)

# gpmapd as a process, with gpmapctl, gpmap-replay and libgpmap_client.
gpmap_test(gpmapd_test server/gpmapd_test.cc)
target_link_libraries(gpmapd_test PRIVATE gpmap::client gpmap::conversions gpmap::reflection_proto)
target_include_directories(gpmapd_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/server)
target_compile_definitions(gpmapd_test PRIVATE GPMAPD_BINARY="$<TARGET_FILE:gpmapd>"
                           GPMAPCTL_BINARY="$<TARGET_FILE:gpmapctl>"
                           GPMAP_REPLAY_BINARY="$<TARGET_FILE:gpmap-replay>"
                           GPMAP_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
add_dependencies(gpmapd_test gpmapd gpmapctl gpmap-replay)
gpmap_test(hostile_clients_test server/hostile_clients_test.cc)
target_link_libraries(hostile_clients_test PRIVATE gpmap::client gpmap::conversions gpmap::scan_store)
target_include_directories(hostile_clients_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/server)
target_compile_definitions(hostile_clients_test PRIVATE GPMAPD_BINARY="$<TARGET_FILE:gpmapd>"
                           GPMAPCTL_BINARY="$<TARGET_FILE:gpmapctl>")
add_dependencies(hostile_clients_test gpmapd gpmapctl)
# A client gpmap did not write: Python's grpcio, generated from the proto at test time, sending
# random and malformed requests to a real gpmapd from several threads, then kill -9.
if(EXISTS /usr/bin/python3)
  add_test(NAME GeneratedClientTest.RandomRequestsOfEveryRpcGetClearAnswersAndNothingIsLost
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/server/generated_client_test.py
                   $<TARGET_FILE:gpmapd> ${PROJECT_SOURCE_DIR}/proto --calls 300 --threads 3)
  set_tests_properties(GeneratedClientTest.RandomRequestsOfEveryRpcGetClearAnswersAndNothingIsLost
                       PROPERTIES TIMEOUT 300)
endif()
gpmap_test(tls_auth_test server/tls_auth_test.cc)
target_link_libraries(tls_auth_test PRIVATE gpmap::client)
target_include_directories(tls_auth_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/server)
target_compile_definitions(tls_auth_test PRIVATE GPMAPD_BINARY="$<TARGET_FILE:gpmapd>"
                           GPMAPCTL_BINARY="$<TARGET_FILE:gpmapctl>" GPMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(tls_auth_test gpmapd gpmapctl)
gpmap_test(soak_test server/soak_test.cc)
target_link_libraries(soak_test PRIVATE gpmap::client gpmap::ingest)
target_include_directories(soak_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/server)
target_compile_definitions(soak_test PRIVATE GPMAPD_BINARY="$<TARGET_FILE:gpmapd>")
add_dependencies(soak_test gpmapd)
gpmap_test(daemon_config_test server/daemon_config_test.cc)
target_link_libraries(daemon_config_test PRIVATE gpmap::daemon_config)
target_compile_definitions(daemon_config_test PRIVATE GPMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gpmap_test(multiclass_test core/multiclass_test.cc)
gpmap_test(non_stationary_kernel_test core/non_stationary_kernel_test.cc)
gpmap_test(local_length_scales_test core/local_length_scales_test.cc)
gpmap_test(non_stationary_map_test core/non_stationary_map_test.cc)
gpmap_test(class_layer_test core/class_layer_test.cc)

# The ROS bridge (client/ros) against roscore, rosbag play and real gpmapd processes. Built as
# C++17 like the bridge; where ROS is not installed, one test says so and is skipped.
if(GPMAP_ROS_FOUND)
  add_executable(ros_bridge_test ros/ros_bridge_test.cc)
  set_target_properties(ros_bridge_test PROPERTIES CXX_STANDARD 17)
  target_link_libraries(ros_bridge_test PRIVATE gpmap::ros gpmap::core GTest::gtest)
  target_include_directories(ros_bridge_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/server)
  target_compile_definitions(ros_bridge_test PRIVATE GPMAPD_BINARY="$<TARGET_FILE:gpmapd>"
                             GPMAPCTL_BINARY="$<TARGET_FILE:gpmapctl>"
                             GPMAP_REPLAY_BINARY="$<TARGET_FILE:gpmap-replay>"
                             GPMAP_ROS_BRIDGE_BINARY="$<TARGET_FILE:gpmap_ros_bridge>"
                             GPMAP_CARMEN_TO_BAG_BINARY="$<TARGET_FILE:gpmap-carmen-to-bag>"
                             GPMAP_SIM_BINARY="$<TARGET_FILE:gpmap-sim>"
                             GPMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                             GPMAP_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
  add_dependencies(ros_bridge_test gpmapd gpmapctl gpmap-replay gpmap-sim gpmap_ros_bridge gpmap-carmen-to-bag)
  gtest_discover_tests(ros_bridge_test DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
else()
  add_test(NAME RosBridgeTest.SkippedWithoutRos
           COMMAND sh -c "echo 'skipped: ROS 1 is not installed (ros-core, libroscpp-dev, librosbag-dev, ...); scripts/install-dependencies.sh installs it'; exit 77")
  set_tests_properties(RosBridgeTest.SkippedWithoutRos PROPERTIES SKIP_RETURN_CODE 77)
endif()

# Every C++ source as clang-format makes it (docs/conventions.md); clang-format comes with the
# dependencies (scripts/install-dependencies.sh).
find_program(GPMAP_CLANG_FORMAT NAMES clang-format clang-format-14)
if(GPMAP_CLANG_FORMAT)
  add_test(NAME FormattingTest.EveryCppSourceIsClangFormatted
           COMMAND ${CMAKE_COMMAND} -E env CLANG_FORMAT=${GPMAP_CLANG_FORMAT}
                   bash ${PROJECT_SOURCE_DIR}/scripts/check-format.sh)
else()
  message(WARNING "clang-format not found: the formatting test is left out")
endif()
