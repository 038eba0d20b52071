#!/usr/bin/env bash
# The main job: installs dependencies, builds everything, starts gpmapd on its embedded default
# store (SQLite in out/gpmap-data), streams a laser log into it with gpmapctl, and writes map
# pictures to out/:
#   - the log: every beam of the Intel Research Lab log from ../shared/data when it is there,
#     otherwise a log of the simulator's room written by gpmap-sim;
#   - the whole log is pushed; the map trains itself on the way (self-training, the default),
#     then learns once more from everything (train --wait, retried while a self-training runs);
#   - out/map.png (occupied red, free blue, unknown green), out/variance.png, out/map.pgm +
#     out/map.yaml for ROS map_server; gpmapd then stops with SIGTERM and writes its snapshot.
# Also runs the thesis's small simulated experiment (gpmap-demo) into the same folder.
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

rm -rf out/gpmap-data out/gpmapd.port
./build/bin/gpmapd --data-dir out/gpmap-data --listen 127.0.0.1:0 --metrics-listen none \
    --port-file out/gpmapd.port 2> out/gpmapd.log &
gpmapd_pid=$!
trap 'kill "$gpmapd_pid" 2>/dev/null || true' EXIT
for _ in $(seq 1 100); do [[ -s out/gpmapd.port ]] && break; sleep 0.1; done
server="127.0.0.1:$(cat out/gpmapd.port)"
ctl() { ./build/bin/gpmapctl --server "$server" "$@"; }
until ctl health > /dev/null 2>&1; do sleep 0.2; done

ctl push --log "$log"
for attempt in $(seq 1 120); do
  if ctl train --wait > out/train.txt 2>&1; then break; fi
  grep -q "still running" out/train.txt || { cat out/train.txt >&2; exit 1; }
  sleep 1
done
ctl grid --resolution 0.05 --out out/map.png --variance-out out/variance.png
ctl grid --resolution 0.05 --out out/map.pgm
ctl stats > out/stats.txt

kill -TERM "$gpmapd_pid"
wait "$gpmapd_pid"
trap - EXIT
./build/bin/gpmap-demo --out-dir out > out/demo_summary.json
echo "map of $log written to $(pwd)/out/map.png (variance: out/variance.png, map_server: out/map.pgm + out/map.yaml;"
echo "gpmapd's store and snapshot: out/gpmap-data, its log: out/gpmapd.log, counters: out/stats.txt)"
