#!/usr/bin/env bash
# Installs dependencies, builds everything (Release with assertions) and runs the test suite,
# then builds the libFuzzer targets with clang and fuzzes each for a bounded time (fuzz/).
# Usage: scripts/test.sh [extra cmake arguments], e.g. -DGPMAP_SANITIZE=ON
#   GPMAP_WITHOUT_ROS=1   no ROS bridge and no ROS packages
#   GPMAP_WITHOUT_FUZZ=1  skip the fuzzing run (the fuzz targets' regression inputs still run)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-dependencies.sh
build_dir="${GPMAP_BUILD_DIR:-build}"
# The dependencies include ROS unless GPMAP_WITHOUT_ROS=1, so its bridge and tests must build.
require_ros=ON
if [ "${GPMAP_WITHOUT_ROS:-0}" = "1" ]; then require_ros=OFF; fi
cmake -S . -B "$build_dir" -DCMAKE_BUILD_TYPE=Release -DGPMAP_ASSERTIONS=ON -DGPMAP_REQUIRE_ROS="$require_ros" "$@"
cmake --build "$build_dir" -j "$(nproc)"
ctest --test-dir "$build_dir" --output-on-failure -j "$(nproc)"
if [ "${GPMAP_WITHOUT_FUZZ:-0}" != "1" ]; then
  fuzz_dir="${build_dir}-fuzz"
  cmake -S . -B "$fuzz_dir" -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_COMPILER=clang++ -DGPMAP_FUZZ=ON \
        -DGPMAP_BUILD_TESTS=OFF -DGPMAP_BUILD_BENCHMARKS=OFF -DGPMAP_WITH_ROS=OFF
  cmake --build "$fuzz_dir" -j "$(nproc)" --target gpmap_fuzzers
  ctest --test-dir "$fuzz_dir" --output-on-failure -j "$(nproc)"
fi
