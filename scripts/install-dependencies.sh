#!/usr/bin/env bash
# Installs gpmap's build and test dependencies from Debian 12's archive.
set -euo pipefail
packages=(
  build-essential cmake pkg-config
  libeigen3-dev libtbb-dev libnlopt-cxx-dev libabsl-dev libcli11-dev libpng-dev zlib1g-dev libyaml-cpp-dev
  libgrpc++-dev libprotobuf-dev protobuf-compiler protobuf-compiler-grpc grpc-proto libsqlite3-dev
  libspdlog-dev prometheus-cpp-dev libsystemd-dev libjemalloc-dev
  libgtest-dev libgmock-dev libbenchmark-dev liboctomap-dev
  openssl clang libclang-rt-14-dev clang-format python3-sklearn python3-grpcio
)
# libjemalloc-dev is the allocator of gpmapd and gpmap-replay (tools/jemalloc_options.cc);
# openssl makes the test certificates (scripts/make-test-ca.sh); clang-format checks the
# formatting (scripts/check-format.sh); clang with its runtime builds
# the libFuzzer targets (fuzz/); python3-sklearn is the peer of the multi-class GP test
# (tests/peers/); python3-grpcio is the client generated from the proto in
# tests/server/generated_client_test.py.
# The ROS 1 bridge (client/ros) and its tests; GPMAP_WITHOUT_ROS=1 leaves them out (the
# build then skips the bridge, as it does wherever ROS is missing).
if [ "${GPMAP_WITHOUT_ROS:-0}" != "1" ]; then
  packages+=(
    ros-core catkin libroscpp-dev librosbag-dev python3-rosbag libsensor-msgs-dev libnav-msgs-dev
    libgeometry-msgs-dev libstd-srvs-dev libtf2-ros-dev libtf2-msgs-dev libmap-msgs-dev
  )
fi
sudo=""
if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
missing=()
for package in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "install ok installed" || missing+=("$package")
done
if [ "${#missing[@]}" -gt 0 ]; then
  echo "installing: ${missing[*]}"
  $sudo apt-get update
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y --no-install-recommends "${missing[@]}"
fi
