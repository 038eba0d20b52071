# The ROS 1 bridge (Debian 12's ROS packages: roscpp, rosbag_storage, tf2_ros and the message
# packages). Built only when they are found, so the rest of the project never depends on ROS;
# -DGPMAP_WITH_ROS=OFF leaves it out even then.
#
# ROS 1's generated message headers use std::allocator<void>::rebind, which C++20 removed, so
# everything that includes a ROS header is compiled as C++17. Those translation units talk to
# the rest of gpmap only through headers without ROS types (bag_scans.h).
option(GPMAP_WITH_ROS "Build the ROS bridge when ROS 1 is installed" ON)
option(GPMAP_REQUIRE_ROS "Fail the configuration if the ROS bridge cannot be built" OFF)
set(GPMAP_ROS_FOUND OFF PARENT_SCOPE)
if(NOT GPMAP_WITH_ROS)
  return()
endif()

# catkin's CMake configs run Python with catkin_pkg and ament_package, which only Debian's own
# interpreter has (a pyenv python3 earlier on PATH does not).
if(EXISTS /usr/bin/python3)
  set(PYTHON_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python for catkin's CMake configs")
  set(Python3_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python for ament's CMake configs")
endif()
set(gpmap_ros_packages roscpp rosbag_storage tf2 tf2_ros tf2_msgs sensor_msgs nav_msgs map_msgs geometry_msgs std_srvs std_msgs)
foreach(package IN LISTS gpmap_ros_packages)
  find_package(${package} QUIET)
  if(NOT ${package}_FOUND)
    if(GPMAP_REQUIRE_ROS)
      message(FATAL_ERROR "ROS bridge: ROS package ${package} not found (GPMAP_REQUIRE_ROS is on; "
                          "scripts/install-dependencies.sh installs ROS)")
    endif()
    message(STATUS "ROS bridge: not built (ROS package ${package} not found; see client/ros/README.md)")
    return()
  endif()
  list(APPEND gpmap_ros_include_dirs ${${package}_INCLUDE_DIRS})
  list(APPEND gpmap_ros_libraries ${${package}_LIBRARIES})
endforeach()
list(REMOVE_DUPLICATES gpmap_ros_include_dirs)
message(STATUS "ROS bridge: built (ROS 1 found)")
set(GPMAP_ROS_FOUND ON PARENT_SCOPE)

# ROS headers and libraries as one interface target.
add_library(gpmap_ros_sdk INTERFACE)
target_include_directories(gpmap_ros_sdk SYSTEM INTERFACE ${gpmap_ros_include_dirs})
target_link_libraries(gpmap_ros_sdk INTERFACE ${gpmap_ros_libraries})

# Conversions between ROS messages and gpmap's wire types, and rosbag reading and writing.
add_library(gpmap_ros STATIC ros_conversions.cc bag_scans.cc)
add_library(gpmap::ros ALIAS gpmap_ros)
set_target_properties(gpmap_ros PROPERTIES CXX_STANDARD 17)
target_include_directories(gpmap_ros PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(gpmap_ros PUBLIC gpmap::client gpmap_ros_sdk)

add_executable(gpmap_ros_bridge gpmap_ros_bridge.cc)
set_target_properties(gpmap_ros_bridge PROPERTIES CXX_STANDARD 17)
target_link_libraries(gpmap_ros_bridge PRIVATE gpmap::ros)

# CARMEN logs to rosbags: reads the log with gpmap::io (C++20), writes through bag_scans.h.
add_executable(gpmap-carmen-to-bag carmen_to_bag.cc)
target_link_libraries(gpmap-carmen-to-bag PRIVATE gpmap::ros gpmap::core gpmap::conversions CLI11::CLI11)

install(TARGETS gpmap_ros_bridge gpmap-carmen-to-bag RUNTIME DESTINATION bin COMPONENT runtime)
