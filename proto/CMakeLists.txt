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

# Standard gRPC protos from Debian's grpc-proto, compiled for our clients and tests (gpmapd
# serves health and reflection with gRPC's own implementations). protoc runs directly:
# protobuf_generate places outputs relative to the source tree, and these files lie outside it.
set(GPMAP_GRPC_PROTO_DIR /usr/share/grpc-proto CACHE PATH "Where grpc-proto installs grpc/*/*.proto")
function(gpmap_grpc_proto_library target relative_path)
  string(REGEX REPLACE "\\.proto$" "" stem ${CMAKE_CURRENT_BINARY_DIR}/${relative_path})
  add_custom_command(
    OUTPUT ${stem}.pb.cc ${stem}.pb.h ${stem}.grpc.pb.cc ${stem}.grpc.pb.h
    COMMAND protobuf::protoc
    ARGS --cpp_out=${CMAKE_CURRENT_BINARY_DIR} --grpc_out=${CMAKE_CURRENT_BINARY_DIR}
         --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
         -I ${GPMAP_GRPC_PROTO_DIR} ${relative_path}
    DEPENDS ${GPMAP_GRPC_PROTO_DIR}/${relative_path}
    COMMENT "Generating the stubs of ${relative_path}")
  add_library(${target} ${stem}.pb.cc ${stem}.grpc.pb.cc)
  target_link_libraries(${target} PUBLIC protobuf::libprotobuf gRPC::grpc++)
  target_include_directories(${target} PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
  target_compile_options(${target} PRIVATE -w)
endfunction()

# grpc.health.v1, for clients' health checks.
gpmap_grpc_proto_library(gpmap_health_proto grpc/health/v1/health.proto)
add_library(gpmap::health_proto ALIAS gpmap_health_proto)
# grpc.reflection.v1alpha, for the tests that check gpmapd's reflection. Not for linking into a
# binary that also links grpc++_reflection (which carries its own copy).
gpmap_grpc_proto_library(gpmap_reflection_proto grpc/reflection/v1alpha/reflection.proto)
add_library(gpmap::reflection_proto ALIAS gpmap_reflection_proto)
