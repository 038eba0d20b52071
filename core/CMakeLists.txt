# libgpmap_core: GP maths (and, later, the mapping engine). No gRPC inside.
add_library(gpmap_core
  src/quadrature.cc
  src/length_scale.cc
  src/kernel_stationary.cc
  src/kernel_dot_product.cc
  src/kernel_composite.cc
  src/observation.cc
  src/observation_covariance.cc
  src/profile_integral_table.cc
  src/mean_function.cc
  src/gaussian_process.cc
  src/normal.cc
  src/probabilistic_least_squares.cc
  src/laplace_classifier.cc
  src/optimizer.cc
  src/learning.cc
  src/active_sampling.cc
  src/committee.cc
  src/kernel_spec.cc
  src/observation_csv.cc
  src/image.cc
  src/map_server_format.cc
  src/laser_scan.cc
  src/carmen_log.cc
  src/sensor_model.cc
  src/simulator.cc
  src/submap.cc
  src/occupancy_map.cc
  src/map_snapshot.cc
  src/durable_file.cc
  src/multiclass.cc
  src/one_versus_rest.cc
  src/local_length_scales.cc
  src/non_stationary_kernel.cc
  src/class_layer.cc
)
add_library(gpmap::core ALIAS gpmap_core)
target_include_directories(gpmap_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(gpmap_core
  PUBLIC Eigen3::Eigen absl::status absl::statusor
  PRIVATE TBB::tbb NLopt::nlopt PNG::PNG ZLIB::ZLIB)

# The YAML `map:` section of config files (gpmap-replay, gpmapd).
find_package(yaml-cpp REQUIRED)
add_library(gpmap_config src/map_config.cc)
add_library(gpmap::config ALIAS gpmap_config)
target_link_libraries(gpmap_config PUBLIC gpmap::core yaml-cpp)
