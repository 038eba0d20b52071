#!/usr/bin/env bash
# The main job, until the daemon exists: installs dependencies, builds everything, and runs the
# library's demo, which maps the thesis's simulated room and writes out/demo_map.png and
# out/demo_variance.png.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-dependencies.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j "$(nproc)"
mkdir -p out
./build/bin/gpmap-demo --out-dir out
echo "pictures written to $(pwd)/out/demo_map.png and $(pwd)/out/demo_variance.png"
