#!/usr/bin/env bash
# Installs dependencies, builds everything (Release with assertions) and runs the test suite.
# Usage: scripts/test.sh [extra cmake arguments], e.g. -DGPMAP_SANITIZE=ON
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
