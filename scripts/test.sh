#!/usr/bin/env bash
# Installs dependencies, builds everything (Release with assertions) and runs the test suite.
# Usage: scripts/test.sh [extra cmake arguments], e.g. -DGPMAP_SANITIZE=ON
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-dependencies.sh
build_dir="${GPMAP_BUILD_DIR:-build}"
cmake -S . -B "$build_dir" -DCMAKE_BUILD_TYPE=Release -DGPMAP_ASSERTIONS=ON "$@"
cmake --build "$build_dir" -j "$(nproc)"
ctest --test-dir "$build_dir" --output-on-failure -j "$(nproc)"
