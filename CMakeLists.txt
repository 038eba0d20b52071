# gpmap: continuous occupancy mapping with Gaussian processes.
cmake_minimum_required(VERSION 3.20)
project(gpmap VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# gpmap's libraries are static. Set as a cache entry first so that catkin's
# option(BUILD_SHARED_LIBS ON), run by the ROS bridge's find_package calls, cannot turn it on.
set(BUILD_SHARED_LIBS OFF CACHE BOOL "Build shared libraries (gpmap's are static)" FORCE)

option(GPMAP_BUILD_TESTS "Build the GoogleTest suites" ON)
option(GPMAP_BUILD_BENCHMARKS "Build the Google Benchmark programs in tests/bench" ON)
option(GPMAP_ASSERTIONS "Keep assert()/eigen_assert checks in optimised builds" ON)
option(GPMAP_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(GPMAP_NATIVE "Optimise for this machine's CPU (-march=native); turn off for portable binaries" ON)
option(GPMAP_FUZZ "Build the fuzz targets with libFuzzer (clang; fuzz/README.md)" OFF)

# Release with assertions: the test build keeps every check (docs/conventions.md: programmer errors are
# checks). Benchmarks quoted in tests/bench/README.md are measured with -DGPMAP_ASSERTIONS=OFF.
if(GPMAP_ASSERTIONS)
  foreach(flags CMAKE_CXX_FLAGS_RELEASE CMAKE_CXX_FLAGS_RELWITHDEBINFO)
    string(REPLACE "-DNDEBUG" "" ${flags} "${${flags}}")
  endforeach()
endif()

if(GPMAP_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# libFuzzer: coverage for every library, address and undefined-behaviour checks everywhere.
if(GPMAP_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "GPMAP_FUZZ needs clang: -DCMAKE_CXX_COMPILER=clang++")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined -g)
  add_link_options(-fsanitize=address,undefined)
endif()

if(GPMAP_NATIVE)
  add_compile_options(-march=native)
endif()

add_compile_options(-Wall -Wextra -Wno-unused-parameter)
# GCC 12 reports false "(maybe) uninitialized" warnings inside its own AVX-512 intrinsics when
# Eigen inlines them (GCC bug 105593) and false -Wrestrict ones in std::string (bug 105329);
# they drown real warnings, so they are off for GCC.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  add_compile_options(-Wno-maybe-uninitialized -Wno-uninitialized -Wno-restrict)
endif()

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(TBB REQUIRED)
find_package(NLopt CONFIG REQUIRED)
find_package(absl CONFIG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(PNG REQUIRED)
find_package(ZLIB REQUIRED)

# The allocator of the long-running programs (gpmapd, gpmap-replay): jemalloc with one arena
# (tools/jemalloc_options.cc says why) when Debian's libjemalloc-dev is installed, glibc's
# malloc otherwise, and under the sanitizers (whose own allocator must see every block). Each
# program that links gpmap::allocator compiles the options in, and tools/allocator.h tells
# which it runs on.
find_package(PkgConfig REQUIRED)
set(GPMAP_USE_JEMALLOC OFF)
if(NOT GPMAP_SANITIZE)
  pkg_check_modules(JEMALLOC IMPORTED_TARGET jemalloc)
  if(JEMALLOC_FOUND)
    set(GPMAP_USE_JEMALLOC ON)
  endif()
endif()
add_library(gpmap_allocator INTERFACE)
add_library(gpmap::allocator ALIAS gpmap_allocator)
target_include_directories(gpmap_allocator INTERFACE ${PROJECT_SOURCE_DIR})  # tools/allocator.h
if(GPMAP_USE_JEMALLOC)
  target_sources(gpmap_allocator INTERFACE ${PROJECT_SOURCE_DIR}/tools/jemalloc_options.cc)
  target_link_libraries(gpmap_allocator INTERFACE PkgConfig::JEMALLOC)
else()
  message(STATUS "gpmapd and gpmap-replay use the C library's malloc (no libjemalloc-dev, or sanitizers)")
endif()

add_subdirectory(core)
add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(client)
add_subdirectory(tools)

if(GPMAP_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()

if(GPMAP_BUILD_TESTS OR GPMAP_FUZZ)
  enable_testing()
  add_subdirectory(fuzz)
endif()

if(GPMAP_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(tests/bench)
endif()

install(FILES README.md deploy/gpmapd.yaml deploy/gpmapd.service DESTINATION share/doc/gpmap COMPONENT runtime)
