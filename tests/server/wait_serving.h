// WaitServing: polls grpc.health.v1 through a MapClient until gpmapd reports SERVING (it
// writes its port file before its map is recovered, and answers NOT_SERVING or UNAVAILABLE
// until then). For the end-to-end tests of tests/server and tests/ros.
#ifndef GPMAP_TESTS_SERVER_WAIT_SERVING_H_
#define GPMAP_TESTS_SERVER_WAIT_SERVING_H_

#include <chrono>
#include <thread>

#include "gpmap_client.h"

namespace gpmap::testing {

// True once SERVING; false after `seconds`.
inline bool WaitServing(client::MapClient& client, double seconds = 30.0) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < deadline) {
    absl::StatusOr<bool> serving = client.Health();
    if (serving.ok() && *serving) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return false;
}

}  // namespace gpmap::testing

#endif  // GPMAP_TESTS_SERVER_WAIT_SERVING_H_
