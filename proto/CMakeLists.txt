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
