# Google Benchmark programs. Numbers in README.md beside this file are measured with
#   cmake -S . -B build-bench -DGPMAP_ASSERTIONS=OFF && cmake --build build-bench -j2
add_executable(core_benchmark core_benchmark.cc)
target_link_libraries(core_benchmark PRIVATE gpmap::core benchmark::benchmark TBB::tbb)
