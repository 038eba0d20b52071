#!/usr/bin/env bash
# The main job, until the daemon exists: installs dependencies, builds everything, and replays
# a laser log through the mapping engine in-process with gpmap-replay (as gpmapd will): every
# beam of the Intel Research Lab log from ../shared/data when it is there, otherwise a log of
# the simulator's room written by gpmap-sim. The map learns its hyperparameters after 200 scans
# and goes on; the pictures go to out/: the classified map (occupied red, free blue, unknown
# green), the latent variance, and a map_server PGM + YAML. Also runs the thesis's small
# simulated experiment (gpmap-demo) into the same folder.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-dependencies.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j "$(nproc)"
mkdir -p out
log=../shared/data/intel.gfs.log.gz
if [[ ! -f "$log" ]]; then
  log=out/simulated_room.log
  ./build/bin/gpmap-sim --log "$log" --truth out/simulated_truth.pgm --poses 200 --beams 181
fi
./build/bin/gpmap-replay --log "$log" --train-after 200 --resolution 0.05 \
    --grid-png out/map.png --variance-png out/variance.png --grid-pgm out/map.pgm \
    --save-snapshot out/map.gpmap
./build/bin/gpmap-demo --out-dir out > out/demo_summary.json
echo "map of $log written to $(pwd)/out/map.png (variance: out/variance.png, map_server: out/map.pgm + out/map.yaml, snapshot: out/map.gpmap)"
