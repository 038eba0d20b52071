# libgpmap_proto: the generated messages and gRPC stubs of proto/gpmap/v1 (package gpmap.v1).
# Debian 12: protobuf's CMake module (not its CONFIG package), then gRPC's CONFIG package.
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)

add_library(gpmap_proto gpmap/v1/map_service.proto)
add_library(gpmap::proto ALIAS gpmap_proto)
target_link_libraries(gpmap_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_include_directories(gpmap_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET gpmap_proto LANGUAGE cpp IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR})
protobuf_generate(TARGET gpmap_proto LANGUAGE grpc
                  GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
                  PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
                  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR})
# Generated code is not ours to warn about.
target_compile_options(gpmap_proto PRIVATE -w)

# The standard grpc.health.v1 messages and stubs (Debian: grpc-proto), for clients' health
# checks; gpmapd itself serves health with gRPC's built-in service. protoc runs directly:
# protobuf_generate places outputs relative to the source tree, and this file lies outside it.
set(GPMAP_GRPC_PROTO_DIR /usr/share/grpc-proto CACHE PATH "Where grpc-proto installs grpc/health/v1/health.proto")
set(health_out ${CMAKE_CURRENT_BINARY_DIR}/grpc/health/v1)
add_custom_command(
  OUTPUT ${health_out}/health.pb.cc ${health_out}/health.pb.h
         ${health_out}/health.grpc.pb.cc ${health_out}/health.grpc.pb.h
  COMMAND protobuf::protoc
  ARGS --cpp_out=${CMAKE_CURRENT_BINARY_DIR} --grpc_out=${CMAKE_CURRENT_BINARY_DIR}
       --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
       -I ${GPMAP_GRPC_PROTO_DIR} grpc/health/v1/health.proto
  DEPENDS ${GPMAP_GRPC_PROTO_DIR}/grpc/health/v1/health.proto
  COMMENT "Generating the grpc.health.v1 stubs")
add_library(gpmap_health_proto ${health_out}/health.pb.cc ${health_out}/health.grpc.pb.cc)
add_library(gpmap::health_proto ALIAS gpmap_health_proto)
target_link_libraries(gpmap_health_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_include_directories(gpmap_health_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
target_compile_options(gpmap_health_proto PRIVATE -w)
