// PushScansSession: one PushScans stream of the gpmap.v1.MapService — the scans a robot streams
// in, and the acknowledgements that flow back as they commit.
//
// The handler's thread reads scans and submits them; the ingest pipeline's worker reports each
// commit; an ack thread of the session writes an ack whenever commits advanced (acks coalesce
// while a write is in flight), so acks flow even while the client waits for them before it
// sends more. A stream carries one source_id. When the client half-closes (or goes away), the
// session waits until every scan it submitted is committed and in the map (so that the
// caller's next query sees them), then writes the last ack.
//
// Ownership: borrows the stream and the instance for the duration of Run(). Thread-safety:
// Run() once, from the gRPC handler's thread; the commit callbacks may run on any thread and
// may outlive the session (they share its progress through a shared pointer).
#ifndef GPMAP_SERVER_PUSH_SCANS_SESSION_H_
#define GPMAP_SERVER_PUSH_SCANS_SESSION_H_

#include <grpcpp/grpcpp.h>

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "absl/status/status.h"
#include "gpmap/v1/map_service.grpc.pb.h"
#include "ingest_pipeline.h"
#include "map_instance.h"

namespace gpmap::server {

class PushScansSession {
 public:
  using Stream = grpc::ServerReaderWriter<v1::PushScansAck, v1::PushScansRequest>;
  // Submits one scan as MapInstance::Submit does (the service adds its backpressure).
  using Submit = std::function<absl::Status(const v1::LaserScan& scan, IngestPipeline::Done done,
                                            std::uint64_t* ticket)>;

  // `after_read` runs after every scan read (the service's idle-stream watchdog). `first`, if
  // given, is the stream's first message, which the service read to find the map: the stream
  // then carries that message's map_id only.
  PushScansSession(Stream* stream, MapInstance* instance, Submit submit,
                   std::function<void()> after_read,
                   std::optional<v1::PushScansRequest> first = std::nullopt);
  ~PushScansSession();
  PushScansSession(const PushScansSession&) = delete;
  PushScansSession& operator=(const PushScansSession&) = delete;

  // Serves the stream to its end; the status is the call's.
  grpc::Status Run();

 private:
  struct Progress;

  // The ack thread's loop.
  void WriteAcks();
  // Builds the ack under the progress lock; false if there is nothing new (unless forced).
  bool MakeAck(bool force, v1::PushScansAck* ack);
  // Waits for the outstanding commits (and the insertion of `insert_ticket` if > 0), stops the
  // ack thread, writes the last ack and answers the call.
  grpc::Status Finish(const absl::Status& status, std::uint64_t insert_ticket);
  // The commit callback of one scan.
  static IngestPipeline::Done OnCommit(std::shared_ptr<Progress> progress, std::string source,
                                       std::uint64_t seq);

  Stream* const stream_;
  MapInstance* const instance_;
  const Submit submit_;
  const std::function<void()> after_read_;
  std::optional<v1::PushScansRequest> first_;
  std::shared_ptr<Progress> progress_;
  std::uint64_t acked_ = 0;  // accepted + duplicates in the last ack written; under the lock
  bool stop_acks_ = false;   // under the progress lock
  std::unique_ptr<std::thread> acker_;
};

}  // namespace gpmap::server

#endif  // GPMAP_SERVER_PUSH_SCANS_SESSION_H_
