# The engine, in four libraries whose folders are their modules (docs/architecture.md). Public
# headers: include/gpmap/<module>/; sources and module-internal headers: <module>/. No gRPC or
# protobuf anywhere in core/.
find_package(yaml-cpp REQUIRED)

# gp: kernels, observations and their covariances, the GP, classifiers, learning, optimisers,
# the committee, active sampling. Knows nothing of maps, scans or files.
add_library(gpmap_gp
  gp/quadrature.cc
  gp/length_scale.cc
  gp/kernel_stationary.cc
  gp/kernel_dot_product.cc
  gp/kernel_composite.cc
  gp/kernel_spec.cc
  gp/non_stationary_kernel.cc
  gp/observation.cc
  gp/observation_covariance.cc
  gp/profile_integral_table.cc
  gp/mean_function.cc
  gp/gaussian_process.cc
  gp/normal.cc
  gp/probabilistic_least_squares.cc
  gp/laplace_classifier.cc
  gp/multiclass.cc
  gp/one_versus_rest.cc
  gp/optimizer.cc
  gp/learning.cc
  gp/active_sampling.cc
  gp/committee.cc
)
add_library(gpmap::gp ALIAS gpmap_gp)
target_include_directories(gpmap_gp PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(gpmap_gp
  PUBLIC Eigen3::Eigen absl::status absl::statusor
  PRIVATE TBB::tbb NLopt::nlopt)

# io: what crosses the disk — the LaserScan record, CARMEN logs, PNG, map_server files,
# observation CSV, durable files, the YAML section reader.
add_library(gpmap_io
  io/laser_scan.cc
  io/carmen_log.cc
  io/image.cc
  io/map_server_format.cc
  io/grid_files.cc
  io/observation_csv.cc
  io/durable_file.cc
  io/yaml_section.cc
)
add_library(gpmap::io ALIAS gpmap_io)
target_link_libraries(gpmap_io PUBLIC gpmap::gp yaml-cpp PRIVATE PNG::PNG ZLIB::ZLIB)

# map: the occupancy map — sensor model, submaps, the tile quadtree, insertion, queries,
# training, classes, length-scale fields, snapshots and the `map:` config section.
add_library(gpmap_map
  map/sensor_model.cc
  map/submap.cc
  map/map_options.cc
  map/map_option_table.cc
  map/tile_index.cc
  map/change_journal.cc
  map/evidence_layer.cc
  map/candidates.cc
  map/training_reservoir.cc
  map/held_out_calibration.cc
  map/occupancy_map.cc
  map/map_queries.cc
  map/map_paths.cc
  map/frontiers.cc
  map/map_training.cc
  map/map_snapshot.cc
  map/self_training.cc
  map/local_length_scales.cc
  map/class_layer.cc
  map/map_config.cc
)
add_library(gpmap::map ALIAS gpmap_map)
target_link_libraries(gpmap_map PUBLIC gpmap::gp gpmap::io absl::synchronization absl::cleanup
  PRIVATE TBB::tbb ZLIB::ZLIB)
# The map's locking rules are Abseil thread annotations; clang checks them (the fuzz build in
# the test command compiles with clang).
target_compile_options(gpmap_map PRIVATE
  $<$<CXX_COMPILER_ID:Clang>:-Wthread-safety -Werror=thread-safety-analysis>)

# sim: simulated worlds and lasers for tests, benchmarks and the demo.
add_library(gpmap_sim sim/simulator.cc)
add_library(gpmap::sim ALIAS gpmap_sim)
target_link_libraries(gpmap_sim PUBLIC gpmap::io)

# Everything above, for programs that use the whole engine.
add_library(gpmap_core INTERFACE)
add_library(gpmap::core ALIAS gpmap_core)
target_link_libraries(gpmap_core INTERFACE gpmap::gp gpmap::io gpmap::map gpmap::sim)
