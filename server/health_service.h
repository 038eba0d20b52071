// HealthService: grpc.health.v1.Health for gpmapd, served by gpmapd itself rather than gRPC's
// built-in service so that it answers only callers with the read role when tokens are
// configured (access_control.h), like every other call. Services known: "" (the whole server)
// and gpmap.v1.MapService; another name is NOT_FOUND, as the health protocol says. Watch sends
// the status at once and again on every change, until the call is cancelled or the server
// shuts down.
//
// Ownership: borrows the AccessControl, which must outlive it. Thread-safety: SetServing() and
// ShutDown() may be called from any thread while gRPC calls Check and Watch from its pool.
#ifndef GPMAP_SERVER_HEALTH_SERVICE_H_
#define GPMAP_SERVER_HEALTH_SERVICE_H_

#include <condition_variable>
#include <cstdint>
#include <mutex>

#include "access_control.h"
#include "grpc/health/v1/health.grpc.pb.h"

namespace gpmap::server {

class HealthService final : public grpc::health::v1::Health::Service {
 public:
  explicit HealthService(const AccessControl* access) : access_(access) {}

  // Starts NOT_SERVING; gpmapd sets SERVING once its map is recovered.
  void SetServing(bool serving);
  // Ends every Watch; later calls answer NOT_SERVING.
  void ShutDown();

  grpc::Status Check(grpc::ServerContext* context,
                     const grpc::health::v1::HealthCheckRequest* request,
                     grpc::health::v1::HealthCheckResponse* response) override;
  grpc::Status Watch(grpc::ServerContext* context,
                     const grpc::health::v1::HealthCheckRequest* request,
                     grpc::ServerWriter<grpc::health::v1::HealthCheckResponse>* writer) override;

 private:
  const AccessControl* access_;
  std::mutex mutex_;
  std::condition_variable changed_;
  bool serving_ = false;
  bool shut_down_ = false;
  std::uint64_t version_ = 0;  // bumped on every change
};

}  // namespace gpmap::server

#endif  // GPMAP_SERVER_HEALTH_SERVICE_H_
