# Command-line tools: over the engine (gpmap::core) in-process, and gpmapctl over libgpmap_client.
add_executable(gpmap-gp gpmap_gp.cc)
target_link_libraries(gpmap-gp PRIVATE gpmap::core CLI11::CLI11)

add_executable(gpmap-demo gpmap_demo.cc)
target_link_libraries(gpmap-demo PRIVATE gpmap::core CLI11::CLI11)

add_executable(gpmap-sim gpmap_sim.cc)
target_link_libraries(gpmap-sim PRIVATE gpmap::core CLI11::CLI11)

add_executable(gpmap-replay gpmap_replay.cc)
target_link_libraries(gpmap-replay PRIVATE gpmap::allocator gpmap::core gpmap::map CLI11::CLI11)

add_executable(gpmapctl gpmapctl.cc)
target_link_libraries(gpmapctl PRIVATE gpmap::client gpmap::conversions CLI11::CLI11)

install(TARGETS gpmapctl gpmap-replay gpmap-sim gpmap-gp RUNTIME DESTINATION bin COMPONENT runtime)

# gpmapctl push --bag: with the ROS bridge's bag reading when ROS was found (client/ros).
if(TARGET gpmap::ros)
  target_link_libraries(gpmapctl PRIVATE gpmap::ros)
  target_compile_definitions(gpmapctl PRIVATE GPMAP_WITH_ROS_BAGS)
endif()
