#include "health_service.h"

#include <chrono>

#include "gpmap/v1/map_service.grpc.pb.h"

namespace gpmap::server {
namespace {

using grpc::health::v1::HealthCheckResponse;

bool Known(const std::string& service) {
  return service.empty() || service == v1::MapService::service_full_name();
}

}  // namespace

void HealthService::SetServing(bool serving) {
  {
    std::lock_guard lock(mutex_);
    if (serving_ == serving) return;
    serving_ = serving && !shut_down_;
    ++version_;
  }
  changed_.notify_all();
}

void HealthService::ShutDown() {
  {
    std::lock_guard lock(mutex_);
    shut_down_ = true;
    serving_ = false;
    ++version_;
  }
  changed_.notify_all();
}

grpc::Status HealthService::Check(grpc::ServerContext* context,
                                  const grpc::health::v1::HealthCheckRequest* request,
                                  HealthCheckResponse* response) {
  if (grpc::Status allowed = access_->Check(*context, Role::kRead, "Health.Check"); !allowed.ok())
    return allowed;
  if (!Known(request->service())) {
    return grpc::Status(grpc::StatusCode::NOT_FOUND,
                        "unknown service \"" + request->service() + "\"");
  }
  std::lock_guard lock(mutex_);
  response->set_status(serving_ ? HealthCheckResponse::SERVING : HealthCheckResponse::NOT_SERVING);
  return grpc::Status::OK;
}

grpc::Status HealthService::Watch(grpc::ServerContext* context,
                                  const grpc::health::v1::HealthCheckRequest* request,
                                  grpc::ServerWriter<HealthCheckResponse>* writer) {
  if (grpc::Status allowed = access_->Check(*context, Role::kRead, "Health.Watch"); !allowed.ok())
    return allowed;
  const bool known = Known(request->service());
  std::uint64_t sent = 0;
  bool first = true;
  std::unique_lock lock(mutex_);
  for (;;) {
    if (first || version_ != sent) {
      HealthCheckResponse response;
      response.set_status(!known     ? HealthCheckResponse::SERVICE_UNKNOWN
                          : serving_ ? HealthCheckResponse::SERVING
                                     : HealthCheckResponse::NOT_SERVING);
      sent = version_;
      first = false;
      const bool done = shut_down_;
      lock.unlock();
      if (!writer->Write(response))
        return grpc::Status(grpc::StatusCode::CANCELLED, "client went away");
      if (done) return grpc::Status::OK;
      lock.lock();
    }
    // Wake on a change, and every second to notice a cancelled call.
    changed_.wait_for(lock, std::chrono::seconds(1), [&] { return version_ != sent; });
    if (context->IsCancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "cancelled");
  }
}

}  // namespace gpmap::server
