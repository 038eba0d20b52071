#include "push_scans_session.h"

#include <algorithm>
#include <condition_variable>
#include <mutex>
#include <thread>
#include <utility>

#include "conversions.h"

namespace gpmap::server {

struct PushScansSession::Progress {
  std::mutex mutex;
  std::condition_variable changed;
  std::uint64_t outstanding = 0, accepted = 0, duplicates = 0;
  std::string source_id;
  std::uint64_t durable_seq = 0;
  bool has_durable = false;
  absl::Status error;
};

PushScansSession::PushScansSession(Stream* stream, MapInstance* instance, Submit submit,
                                   std::function<void()> after_read,
                                   std::optional<v1::PushScansRequest> first)
    : stream_(stream),
      instance_(instance),
      submit_(std::move(submit)),
      after_read_(std::move(after_read)),
      first_(std::move(first)),
      progress_(std::make_shared<Progress>()) {}

PushScansSession::~PushScansSession() {
  if (acker_ != nullptr && acker_->joinable()) {
    {
      std::lock_guard lock(progress_->mutex);
      stop_acks_ = true;
    }
    progress_->changed.notify_all();
    acker_->join();
  }
}

bool PushScansSession::MakeAck(bool force, v1::PushScansAck* ack) {
  if (!progress_->has_durable) return false;
  const std::uint64_t total = progress_->accepted + progress_->duplicates;
  if (!force && total == acked_) return false;
  ack->set_source_id(progress_->source_id);
  ack->set_durable_seq(progress_->durable_seq);
  ack->set_accepted(progress_->accepted);
  ack->set_duplicates(progress_->duplicates);
  acked_ = total;
  return true;
}

void PushScansSession::WriteAcks() {
  std::unique_lock lock(progress_->mutex);
  for (;;) {
    progress_->changed.wait(
        lock, [&] { return stop_acks_ || progress_->accepted + progress_->duplicates != acked_; });
    if (stop_acks_) return;
    v1::PushScansAck ack;
    if (!MakeAck(false, &ack)) continue;
    lock.unlock();
    const bool written = stream_->Write(ack);
    lock.lock();
    if (!written) return;  // the client went away; Read() will tell the reading side
  }
}

grpc::Status PushScansSession::Finish(const absl::Status& status, std::uint64_t insert_ticket) {
  {
    std::unique_lock lock(progress_->mutex);
    progress_->changed.wait(lock, [&] { return progress_->outstanding == 0; });
  }
  if (insert_ticket > 0) instance_->WaitInserted(insert_ticket);
  {
    std::lock_guard lock(progress_->mutex);
    stop_acks_ = true;
  }
  progress_->changed.notify_all();
  acker_->join();
  v1::PushScansAck ack;
  bool have_ack;
  absl::Status result = status;
  {
    std::lock_guard lock(progress_->mutex);
    have_ack = MakeAck(true, &ack);
    if (result.ok()) result = progress_->error;
  }
  if (have_ack) stream_->Write(ack);
  return ToGrpcStatus(result);
}

IngestPipeline::Done PushScansSession::OnCommit(std::shared_ptr<Progress> progress,
                                                std::string source, std::uint64_t seq) {
  return [progress = std::move(progress), source = std::move(source), seq](
             const absl::Status& status, bool inserted) {
    std::lock_guard lock(progress->mutex);
    --progress->outstanding;
    if (!status.ok()) {
      progress->error = status;
    } else {
      (inserted ? progress->accepted : progress->duplicates) += 1;
      // Scans of a stream commit in order, so the newest committed seq of its source bounds
      // everything the stream sent before it.
      if (!progress->has_durable || progress->source_id != source) {
        progress->source_id = source;
        progress->durable_seq = seq;
      } else {
        progress->durable_seq = std::max(progress->durable_seq, seq);
      }
      progress->has_durable = true;
    }
    progress->changed.notify_all();
  };
}

grpc::Status PushScansSession::Run() {
  acker_ = std::make_unique<std::thread>([this] { WriteAcks(); });
  v1::PushScansRequest request;
  std::uint64_t last_ticket = 0;
  std::string stream_source;  // the one source_id this stream carries
  // "" and "default" name the same map.
  auto map_of = [](const v1::PushScansRequest& r) {
    return r.map_id().empty() ? std::string("default") : r.map_id();
  };
  const std::string stream_map = first_.has_value() ? map_of(*first_) : "default";
  bool have_first = first_.has_value();
  if (have_first) request = *std::move(first_);
  while (have_first || stream_->Read(&request)) {
    have_first = false;
    if (after_read_) after_read_();
    if (map_of(request) != stream_map) {
      return Finish(
          absl::InvalidArgumentError("map_id: this PushScans stream writes the map \"" +
                                     stream_map.substr(0, 64) + "\"; open one stream per map"),
          last_ticket);
    }
    const v1::LaserScan& scan = request.scan();
    if (stream_source.empty()) stream_source = scan.source_id();
    if (scan.source_id() != stream_source) {
      auto shown = [](const std::string& source) { return source.substr(0, 64); };
      return Finish(
          absl::InvalidArgumentError("scan.source_id: this PushScans stream carries the source \"" +
                                     shown(stream_source) + "\" and got a scan of \"" +
                                     shown(scan.source_id()) + "\"; open one stream per source"),
          last_ticket);
    }
    {
      std::lock_guard lock(progress_->mutex);
      if (!progress_->error.ok()) break;
      ++progress_->outstanding;
    }
    absl::Status submitted =
        submit_(scan, OnCommit(progress_, scan.source_id(), scan.seq()), &last_ticket);
    if (!submitted.ok()) {
      {
        std::lock_guard lock(progress_->mutex);
        --progress_->outstanding;
      }
      return Finish(submitted, 0);
    }
  }
  return Finish(absl::OkStatus(), last_ticket);
}

}  // namespace gpmap::server
