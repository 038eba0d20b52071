// Test helper: gpmapd's service in this process — a MapInstance on a data directory, its
// MapService on 127.0.0.1 with a port the system picks (plaintext), and a stub connected to it.
// Stop() (or the destructor) shuts the server, then the instance, down, as gpmapd drains (new
// scans refused first, so that open watches end); the data directory stays for a test that
// reopens it.
#ifndef GPMAP_TESTS_SERVER_IN_PROCESS_SERVER_H_
#define GPMAP_TESTS_SERVER_IN_PROCESS_SERVER_H_

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <memory>
#include <string>

#include "access_control.h"
#include "map_instance.h"
#include "map_service.h"

namespace gpmap::testing {

using server::AccessControl;
using server::MapInstance;
using server::MapInstanceOptions;
using server::MapService;
using server::MapServiceOptions;

// Options of an instance for tests: snapshots and trainings only when asked for.
inline MapInstanceOptions TestInstanceOptions(const std::string& data_directory,
                                              const OccupancyMapOptions& map = {}) {
  MapInstanceOptions options;
  options.map = map;
  options.data_directory = data_directory;
  options.snapshot_interval_seconds = 0.0;
  options.snapshot_every_scans = 0;
  options.self_training.enabled = false;
  return options;
}

class InProcessServer {
 public:
  // Check started() (with ASSERT_TRUE) before using it.
  // `port` 0: one the system picks.
  InProcessServer(const MapInstanceOptions& options, const MapServiceOptions& service_options = {},
                  const AccessControl* access = nullptr, int port = 0) {
    absl::StatusOr<std::unique_ptr<MapInstance>> opened = MapInstance::Open(options);
    if (!opened.ok()) {
      ADD_FAILURE() << opened.status();
      return;
    }
    instance_ = std::move(*opened);
    service_ = std::make_unique<MapService>(service_options, access);
    service_->Attach(instance_.get());
    grpc::ServerBuilder builder;
    builder.AddListeningPort("127.0.0.1:" + std::to_string(port), grpc::InsecureServerCredentials(),
                             &port_);
    builder.RegisterService(service_.get());
    server_ = builder.BuildAndStart();
    if (server_ == nullptr || port_ == 0) return;
    stub_ = v1::MapService::NewStub(grpc::CreateChannel("127.0.0.1:" + std::to_string(port_),
                                                        grpc::InsecureChannelCredentials()));
  }
  ~InProcessServer() { Stop(); }
  InProcessServer(const InProcessServer&) = delete;
  InProcessServer& operator=(const InProcessServer&) = delete;

  bool started() const { return stub_ != nullptr; }
  void Stop() {
    if (instance_) instance_->StopAccepting();
    if (server_) server_->Shutdown();
    if (instance_) instance_->Shutdown();
  }

  MapInstance& instance() { return *instance_; }
  MapService& service() { return *service_; }
  v1::MapService::Stub& stub() { return *stub_; }
  int port() const { return port_; }

 private:
  std::unique_ptr<MapInstance> instance_;
  std::unique_ptr<MapService> service_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<v1::MapService::Stub> stub_;
  int port_ = 0;
};

}  // namespace gpmap::testing

#endif  // GPMAP_TESTS_SERVER_IN_PROCESS_SERVER_H_
