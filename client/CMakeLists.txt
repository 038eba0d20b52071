# libgpmap_client: the C++ client of gpmapd (gpmapctl, in tools/, is built on it).
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
add_library(gpmap_client gpmap_client.cc)
add_library(gpmap::client ALIAS gpmap_client)
target_include_directories(gpmap_client PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(gpmap_client PUBLIC gpmap::proto absl::status absl::statusor
                      PRIVATE gpmap::health_proto)

add_subdirectory(ros)
set(GPMAP_ROS_FOUND ${GPMAP_ROS_FOUND} PARENT_SCOPE)
