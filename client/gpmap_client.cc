#include "gpmap_client.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>
#include <sstream>

#include "grpc/health/v1/health.grpc.pb.h"

namespace gpmap::client {
namespace {

absl::Status ToAbsl(const grpc::Status& status) {
  if (status.ok()) return absl::OkStatus();
  return absl::Status(static_cast<absl::StatusCode>(status.error_code()), status.error_message());
}

bool Retryable(grpc::StatusCode code) {
  return code == grpc::StatusCode::UNAVAILABLE || code == grpc::StatusCode::RESOURCE_EXHAUSTED;
}

std::chrono::system_clock::time_point DeadlineIn(double seconds) {
  return std::chrono::system_clock::now() +
         std::chrono::duration_cast<std::chrono::system_clock::duration>(
             std::chrono::duration<double>(seconds));
}

// Exponential backoff with jitter in [delay/2, delay].
double Jittered(double delay) {
  thread_local std::mt19937_64 random(std::random_device{}());
  return std::uniform_real_distribution<double>(0.5 * delay, delay)(random);
}

void SleepSeconds(double seconds) {
  std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
}

void Authorize(grpc::ClientContext* context, const std::string& token) {
  if (!token.empty()) context->AddMetadata("authorization", "Bearer " + token);
}

absl::StatusOr<std::string> ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError("cannot read " + path);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

}  // namespace

namespace {

// gRPC's own reconnect backoff (1 s, growing to 120 s) would outlast our retries after a
// restart; keep it in step with them.
std::shared_ptr<grpc::Channel> MakeChannel(const std::string& address,
                                           const ClientOptions& options) {
  grpc::ChannelArguments arguments;
  const int initial = static_cast<int>(1000 * options.initial_backoff_seconds);
  arguments.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, std::max(initial, 20));
  arguments.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS,
                   std::max(static_cast<int>(1000 * options.max_backoff_seconds), 100));
  return grpc::CreateCustomChannel(
      address, options.credentials ? options.credentials : grpc::InsecureChannelCredentials(),
      arguments);
}

}  // namespace

absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> ChannelCredentialsFor(
    const TlsFiles& files) {
  if (files.cert_file.empty() != files.key_file.empty()) {
    return absl::InvalidArgumentError(
        "a client certificate needs its key (and the key its certificate)");
  }
  grpc::SslCredentialsOptions options;
  auto read = [](const std::string& path, std::string* out) -> absl::Status {
    absl::StatusOr<std::string> text = ReadFile(path);
    if (!text.ok() || text->empty())
      return absl::InvalidArgumentError("cannot read the PEM file " + path);
    *out = std::move(*text);
    return absl::OkStatus();
  };
  // Without a CA file, gRPC verifies against the system's roots.
  if (!files.ca_file.empty()) {
    if (absl::Status status = read(files.ca_file, &options.pem_root_certs); !status.ok())
      return status;
  }
  if (!files.cert_file.empty()) {
    if (absl::Status status = read(files.cert_file, &options.pem_cert_chain); !status.ok())
      return status;
    if (absl::Status status = read(files.key_file, &options.pem_private_key); !status.ok())
      return status;
  }
  return grpc::SslCredentials(options);
}

absl::StatusOr<std::string> ReadTokenFile(const std::string& path) {
  absl::StatusOr<std::string> text = ReadFile(path);
  if (!text.ok()) return absl::NotFoundError("cannot read the token file " + path);
  std::istringstream lines(*text);
  std::string line;
  while (std::getline(lines, line)) {
    const size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    const size_t last = line.find_last_not_of(" \t\r");
    return line.substr(first, last - first + 1);
  }
  return absl::InvalidArgumentError("the token file " + path + " holds no token");
}

MapClient::MapClient(const std::string& address, ClientOptions options)
    : MapClient(MakeChannel(address, options), options) {}

MapClient::MapClient(std::shared_ptr<grpc::Channel> channel, ClientOptions options)
    : options_(options), channel_(std::move(channel)), stub_(v1::MapService::NewStub(channel_)) {}

MapClient::~MapClient() = default;

template <typename Call>
absl::Status MapClient::WithRetries(Retry retry, double deadline_seconds, Call call) {
  double backoff = options_.initial_backoff_seconds;
  const int attempts = retry == Retry::kIdempotent ? std::max(1, options_.max_attempts) : 1;
  grpc::Status status;
  for (int attempt = 1; attempt <= attempts; ++attempt) {
    grpc::ClientContext context;
    context.set_deadline(DeadlineIn(deadline_seconds));
    Authorize(&context, options_.token);
    status = call(&context);
    if (status.ok() || !Retryable(status.error_code()) || attempt == attempts) break;
    SleepSeconds(Jittered(backoff));
    backoff = std::min(2.0 * backoff, options_.max_backoff_seconds);
  }
  return ToAbsl(status);
}

template <typename Stub, typename Request, typename Response>
absl::StatusOr<Response> MapClient::Unary(Stub& stub, UnaryMethod<Stub, Request, Response> method,
                                          const Request& request, Retry retry,
                                          double extra_seconds) {
  // The client's map, for a request of the map service that names none.
  const Request* sent = &request;
  Request with_map;
  if constexpr (requires(Request r) { r.set_map_id(r.map_id()); }) {
    if (request.map_id().empty() && !options_.map_id.empty()) {
      with_map = request;
      with_map.set_map_id(options_.map_id);
      sent = &with_map;
    }
  }
  Response response;
  absl::Status status = WithRetries(retry, options_.deadline_seconds + extra_seconds,
                                    [&](grpc::ClientContext* context) {
                                      response.Clear();
                                      return (stub.*method)(context, *sent, &response);
                                    });
  if (!status.ok()) return status;
  return response;
}

absl::StatusOr<bool> MapClient::Health(const std::string& service) {
  auto health = grpc::health::v1::Health::NewStub(channel_);
  grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  absl::StatusOr<grpc::health::v1::HealthCheckResponse> response =
      Unary(*health, &grpc::health::v1::Health::Stub::Check, request);
  if (!response.ok()) return response.status();
  return response->status() == grpc::health::v1::HealthCheckResponse::SERVING;
}

absl::StatusOr<v1::PushScanResponse> MapClient::PushScan(const v1::LaserScan& scan) {
  v1::PushScanRequest request;
  *request.mutable_scan() = scan;
  return Unary(*stub_, &v1::MapService::Stub::PushScan, request);
}

absl::StatusOr<v1::QueryPointsResponse> MapClient::QueryPoints(
    const v1::QueryPointsRequest& request) {
  return Unary(*stub_, &v1::MapService::Stub::QueryPoints, request);
}

absl::StatusOr<v1::QueryPathsResponse> MapClient::QueryPaths(const v1::QueryPathsRequest& request) {
  return Unary(*stub_, &v1::MapService::Stub::QueryPaths, request);
}

absl::StatusOr<v1::QueryFrontiersResponse> MapClient::QueryFrontiers(
    const v1::QueryFrontiersRequest& request) {
  return Unary(*stub_, &v1::MapService::Stub::QueryFrontiers, request);
}

absl::StatusOr<Grid> MapClient::QueryGrid(const v1::QueryGridRequest& request) {
  Grid grid;
  absl::Status status =
      WithRetries(Retry::kIdempotent, options_.deadline_seconds, [&](grpc::ClientContext* context) {
        grid = Grid{};
        grid.spec = request.grid();
        const size_t cells = static_cast<size_t>(request.grid().width()) * request.grid().height();
        grid.probability.reserve(
            std::min<size_t>(cells, size_t{1} << 24));  // the server checks the size
        v1::QueryGridRequest sent = request;
        if (sent.map_id().empty()) sent.set_map_id(options_.map_id);
        auto reader = stub_->QueryGrid(context, sent);
        v1::GridChunk chunk;
        std::uint32_t next_row = 0;
        while (reader->Read(&chunk)) {
          if (chunk.first_row() != next_row) {
            context->TryCancel();
            reader->Finish();
            return grpc::Status(grpc::StatusCode::DATA_LOSS, "grid chunks out of order");
          }
          next_row += chunk.rows();
          grid.probability.insert(grid.probability.end(), chunk.probability().begin(),
                                  chunk.probability().end());
          grid.mean.insert(grid.mean.end(), chunk.mean().begin(), chunk.mean().end());
          grid.variance.insert(grid.variance.end(), chunk.variance().begin(),
                               chunk.variance().end());
          for (int c : chunk.classes()) grid.classes.push_back(static_cast<v1::OccupancyClass>(c));
        }
        grpc::Status finished = reader->Finish();
        if (finished.ok() && grid.probability.size() != cells) {
          return grpc::Status(grpc::StatusCode::DATA_LOSS, "grid stream ended early");
        }
        return finished;
      });
  if (!status.ok()) return status;
  return grid;
}

absl::StatusOr<v1::GetBoundsResponse> MapClient::GetBounds() {
  return Unary(*stub_, &v1::MapService::Stub::GetBounds, v1::GetBoundsRequest{});
}

absl::StatusOr<v1::ListSubmapsResponse> MapClient::ListSubmaps() {
  return Unary(*stub_, &v1::MapService::Stub::ListSubmaps, v1::ListSubmapsRequest{});
}

absl::StatusOr<v1::TrainingStatus> MapClient::StartTraining(
    const v1::StartTrainingRequest& request) {
  absl::StatusOr<v1::StartTrainingResponse> response =
      Unary(*stub_, &v1::MapService::Stub::StartTraining, request, Retry::kOnce);
  if (!response.ok()) return response.status();
  return response->status();
}

absl::StatusOr<v1::TrainingStatus> MapClient::GetTraining(std::uint64_t training_id,
                                                          double wait_seconds) {
  v1::GetTrainingRequest request;
  request.set_training_id(training_id);
  request.set_wait_seconds(wait_seconds);
  return Unary(*stub_, &v1::MapService::Stub::GetTraining, request, Retry::kIdempotent,
               wait_seconds);
}

absl::StatusOr<v1::TrainingStatus> MapClient::WaitForTraining(
    std::uint64_t training_id, double timeout_seconds,
    const std::function<void(const v1::TrainingStatus&)>& progress) {
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_seconds);
  for (;;) {
    const double left =
        std::chrono::duration<double>(deadline - std::chrono::steady_clock::now()).count();
    absl::StatusOr<v1::TrainingStatus> status =
        GetTraining(training_id, std::clamp(left, 0.0, 1.0));
    if (!status.ok()) return status;
    if (progress) progress(*status);
    if (status->state() != v1::TRAINING_STATE_RUNNING) return status;
    if (left <= 0.0) {
      return absl::DeadlineExceededError("training " + std::to_string(training_id) +
                                         " still running after " + std::to_string(timeout_seconds) +
                                         " s");
    }
  }
}

absl::StatusOr<v1::Hyperparameters> MapClient::GetHyperparameters() {
  return Unary(*stub_, &v1::MapService::Stub::GetHyperparameters, v1::GetHyperparametersRequest{});
}

absl::StatusOr<v1::Hyperparameters> MapClient::SetHyperparameters(
    const v1::Hyperparameters& hyperparameters) {
  v1::SetHyperparametersRequest request;
  *request.mutable_hyperparameters() = hyperparameters;
  return Unary(*stub_, &v1::MapService::Stub::SetHyperparameters, request);
}

absl::StatusOr<v1::Stats> MapClient::GetStats() {
  return Unary(*stub_, &v1::MapService::Stub::GetStats, v1::GetStatsRequest{});
}

absl::StatusOr<v1::SnapshotResponse> MapClient::Snapshot() {
  return Unary(*stub_, &v1::MapService::Stub::Snapshot, v1::SnapshotRequest{});
}

absl::Status MapClient::CreateMap(const std::string& map_id) {
  v1::CreateMapRequest request;
  request.set_map_id(map_id);
  return Unary(*stub_, &v1::MapService::Stub::CreateMap, request, Retry::kOnce).status();
}

absl::StatusOr<v1::ListMapsResponse> MapClient::ListMaps() {
  return Unary(*stub_, &v1::MapService::Stub::ListMaps, v1::ListMapsRequest{});
}

absl::Status MapClient::DeleteMap(const std::string& map_id) {
  v1::DeleteMapRequest request;
  request.set_map_id(map_id);
  request.set_confirm(true);
  return Unary(*stub_, &v1::MapService::Stub::DeleteMap, request, Retry::kOnce).status();
}

absl::Status MapClient::Reset() {
  v1::ResetRequest request;
  request.set_confirm(true);
  return Unary(*stub_, &v1::MapService::Stub::Reset, request, Retry::kOnce).status();
}

std::unique_ptr<ScanStreamWriter> MapClient::OpenScanStream(ScanStreamOptions options) {
  return std::unique_ptr<ScanStreamWriter>(
      new ScanStreamWriter(stub_.get(), options, options_.token, options_.map_id));
}

// ---------------------------------------------------------------------------------------------
// WatchedGrid and MapWatch

absl::StatusOr<bool> WatchedGrid::Apply(const v1::MapUpdate& chunk) {
  const v1::GridSpec& spec_of = chunk.grid();
  if (spec_of.width() != spec.width() || spec_of.height() != spec.height() ||
      spec_of.resolution() != spec.resolution() || spec_of.min_x() != spec.min_x() ||
      spec_of.min_y() != spec.min_y()) {
    return absl::DataLossError("a map update for another grid");
  }
  if (chunk.cell_indices_size() != chunk.probability_size() ||
      chunk.cell_indices_size() != chunk.variance_size()) {
    return absl::DataLossError("a map update whose cells and values differ in number");
  }
  if (in_update_ && (chunk.version() != pending_version_ || chunk.map_epoch() != map_epoch)) {
    return absl::DataLossError("a map update changed version or epoch between its chunks");
  }
  const std::uint64_t cells = static_cast<std::uint64_t>(spec.width()) * spec.height();
  for (int k = 0; k < chunk.cell_indices_size(); ++k) {
    if (chunk.cell_indices(k) >= cells)
      return absl::DataLossError("a map update's cell is out of range");
  }
  if (!in_update_) {
    in_update_ = true;
    pending_version_ = chunk.version();
    pending_cells_ = 0;
    map_epoch = chunk.map_epoch();
  }
  for (int k = 0; k < chunk.cell_indices_size(); ++k) {
    probability[chunk.cell_indices(k)] = chunk.probability(k);
    variance[chunk.cell_indices(k)] = chunk.variance(k);
  }
  pending_cells_ += static_cast<std::uint32_t>(chunk.cell_indices_size());
  if (!chunk.last_chunk()) return false;
  in_update_ = false;
  version = pending_version_;
  updated_cells = pending_cells_;
  full_refresh = chunk.full_refresh();
  return true;
}

std::unique_ptr<MapWatch> MapClient::Watch(const v1::GridSpec& grid, WatchOptions options) {
  return std::unique_ptr<MapWatch>(
      new MapWatch(stub_.get(), grid, options, options_.token, options_.map_id));
}

MapWatch::MapWatch(v1::MapService::Stub* stub, const v1::GridSpec& grid, WatchOptions options,
                   std::string token, std::string map_id)
    : stub_(stub), options_(options), token_(std::move(token)), map_id_(std::move(map_id)) {
  grid_.spec = grid;
  // The server refuses grids beyond its limit before anything is sent; until then hold none.
  const std::uint64_t cells = static_cast<std::uint64_t>(grid.width()) * grid.height();
  if (cells <= (std::uint64_t{1} << 32)) {
    grid_.probability.assign(cells, std::nan(""));
    grid_.variance.assign(cells, std::nan(""));
  }
}

MapWatch::~MapWatch() {
  Cancel();
  if (reader_ != nullptr) reader_->Finish();
}

void MapWatch::Cancel() {
  std::lock_guard lock(mutex_);
  cancelled_ = true;
  if (context_ != nullptr) context_->TryCancel();
  cancelled_changed_.notify_all();
}

absl::StatusOr<const WatchedGrid*> MapWatch::Next() {
  const auto give_up = std::chrono::duration<double>(options_.give_up_seconds);
  auto last_progress = std::chrono::steady_clock::now();
  double backoff = options_.initial_backoff_seconds;
  for (;;) {
    if (reader_ == nullptr) {
      std::lock_guard lock(mutex_);
      if (cancelled_) return absl::CancelledError("the watch was cancelled");
      if (grid_.probability.empty())
        return absl::InvalidArgumentError("grid: more cells than a watch can number");
      context_ = std::make_unique<grpc::ClientContext>();
      Authorize(context_.get(), token_);
      v1::WatchMapRequest request;
      *request.mutable_grid() = grid_.spec;
      request.set_map_id(map_id_);
      request.set_min_interval_seconds(options_.min_interval_seconds);
      request.set_min_change(options_.min_change);
      if (grid_.version > 0) {
        request.set_map_epoch(grid_.map_epoch);
        request.set_since_version(grid_.version);
      }
      reader_ = stub_->WatchMap(context_.get(), request);
    }
    v1::MapUpdate chunk;
    while (reader_->Read(&chunk)) {
      last_progress = std::chrono::steady_clock::now();
      absl::StatusOr<bool> applied = grid_.Apply(chunk);
      if (!applied.ok()) {
        context_->TryCancel();
        reader_->Finish();
        reader_.reset();
        return applied.status();
      }
      if (*applied) return &grid_;
    }
    const grpc::Status status = reader_->Finish();
    reader_.reset();
    {
      std::unique_lock lock(mutex_);
      context_.reset();
      if (cancelled_) return absl::CancelledError("the watch was cancelled");
      // A cancelled call the client did not cancel is the server's drain or a dropped
      // connection: resume like after UNAVAILABLE.
      const bool transient = Retryable(status.error_code()) ||
                             status.error_code() == grpc::StatusCode::CANCELLED || status.ok();
      if (!transient) return ToAbsl(status);
      if (std::chrono::steady_clock::now() - last_progress > give_up) {
        return absl::UnavailableError("no map update for " +
                                      std::to_string(options_.give_up_seconds) +
                                      " s: " + status.error_message());
      }
      cancelled_changed_.wait_for(lock, std::chrono::duration<double>(Jittered(backoff)),
                                  [this] { return cancelled_; });
      if (cancelled_) return absl::CancelledError("the watch was cancelled");
    }
    backoff = std::min(2.0 * backoff, options_.max_backoff_seconds);
    ++reconnects_;
  }
}

// ---------------------------------------------------------------------------------------------
// ScanStreamWriter

ScanStreamWriter::ScanStreamWriter(v1::MapService::Stub* stub, ScanStreamOptions options,
                                   std::string token, std::string map_id)
    : stub_(stub), options_(options), token_(std::move(token)), map_id_(std::move(map_id)) {
  thread_ = std::thread([this] { Run(); });
}

ScanStreamWriter::~ScanStreamWriter() {
  {
    std::lock_guard lock(mutex_);
    abandon_ = true;
    finishing_ = true;
    if (context_ != nullptr) context_->TryCancel();
  }
  changed_.notify_all();
  if (thread_.joinable()) thread_.join();
}

absl::Status ScanStreamWriter::Write(v1::LaserScan scan) {
  std::unique_lock lock(mutex_);
  if (!error_.ok()) return error_;
  if (finishing_) return absl::FailedPreconditionError("the stream is finishing");
  if (written_ == 0) {
    source_id_ = scan.source_id();
  } else if (scan.source_id() != source_id_) {
    return absl::InvalidArgumentError("a scan stream carries one source_id (\"" + source_id_ +
                                      "\"), got \"" + scan.source_id() + "\"");
  }
  if (last_seq_.has_value() && scan.seq() <= *last_seq_) {
    return absl::InvalidArgumentError(
        "seq must increase within a stream: " + std::to_string(scan.seq()) + " after " +
        std::to_string(*last_seq_));
  }
  changed_.wait(lock, [&] {
    return !error_.ok() || static_cast<int>(pending_.size()) < options_.max_unacknowledged;
  });
  if (!error_.ok()) return error_;
  last_seq_ = scan.seq();
  pending_.push_back(std::move(scan));
  ++written_;
  changed_.notify_all();
  return absl::OkStatus();
}

absl::Status ScanStreamWriter::Finish() {
  std::unique_lock lock(mutex_);
  finishing_ = true;
  changed_.notify_all();
  changed_.wait(lock, [&] { return done_; });
  return error_;
}

std::uint64_t ScanStreamWriter::written() const {
  std::lock_guard lock(mutex_);
  return written_;
}
std::uint64_t ScanStreamWriter::acknowledged() const {
  std::lock_guard lock(mutex_);
  return acknowledged_;
}
std::optional<std::uint64_t> ScanStreamWriter::durable_seq() const {
  std::lock_guard lock(mutex_);
  return durable_seq_;
}
std::uint64_t ScanStreamWriter::duplicates() const {
  std::lock_guard lock(mutex_);
  return duplicates_;
}
int ScanStreamWriter::reconnects() const {
  std::lock_guard lock(mutex_);
  return reconnects_;
}

grpc::Status ScanStreamWriter::RunStream() {
  grpc::ClientContext context;
  Authorize(&context, token_);
  {
    std::lock_guard lock(mutex_);
    if (abandon_) return grpc::Status(grpc::StatusCode::CANCELLED, "abandoned");
    context_ = &context;
    sent_ = 0;  // resend everything not acknowledged
    stream_duplicates_ = 0;
  }
  auto stream = stub_->PushScans(&context);
  bool stream_ended = false;
  // Acks: drop the acknowledged scans from the front of pending_.
  std::thread reader([&] {
    v1::PushScansAck ack;
    while (stream->Read(&ack)) {
      std::lock_guard lock(mutex_);
      while (!pending_.empty() && pending_.front().seq() <= ack.durable_seq()) {
        pending_.pop_front();
        if (sent_ > 0) --sent_;
        ++acknowledged_;
      }
      durable_seq_ = ack.durable_seq();
      duplicates_ += ack.duplicates() - stream_duplicates_;
      stream_duplicates_ = ack.duplicates();
      changed_.notify_all();
    }
    std::lock_guard lock(mutex_);
    stream_ended = true;
    changed_.notify_all();
  });
  bool writes_done = false;
  for (;;) {
    v1::PushScansRequest request;
    request.set_map_id(map_id_);
    {
      std::unique_lock lock(mutex_);
      changed_.wait(lock, [&] {
        return stream_ended || abandon_ || sent_ < pending_.size() || (finishing_ && !writes_done);
      });
      if (stream_ended || abandon_) break;
      if (sent_ < pending_.size()) {
        *request.mutable_scan() = pending_[sent_++];
      } else {
        writes_done = true;  // finishing and everything sent
      }
    }
    if (writes_done) {
      stream->WritesDone();
      break;
    }
    if (!stream->Write(request)) break;  // the stream broke; Finish() tells why
  }
  reader.join();
  grpc::Status status = stream->Finish();
  std::lock_guard lock(mutex_);
  context_ = nullptr;
  return status;
}

void ScanStreamWriter::Run() {
  double backoff = options_.initial_backoff_seconds;
  auto last_progress = std::chrono::steady_clock::now();
  std::uint64_t acknowledged_before = 0;
  for (;;) {
    {
      // Open a stream only when there is something to send or to finish.
      std::unique_lock lock(mutex_);
      changed_.wait(lock, [&] { return abandon_ || finishing_ || !pending_.empty(); });
      if (abandon_ || (finishing_ && pending_.empty())) break;
      acknowledged_before = acknowledged_;
    }
    const grpc::Status status = RunStream();
    std::unique_lock lock(mutex_);
    if (abandon_) break;
    // Progress: acks arrived, or nothing waits for one (the server may end an idle stream).
    if (acknowledged_ > acknowledged_before || pending_.empty()) {
      last_progress = std::chrono::steady_clock::now();
      backoff = options_.initial_backoff_seconds;
    }
    if (status.ok() && (finishing_ && pending_.empty())) break;
    if (!status.ok() && !Retryable(status.error_code()) &&
        status.error_code() != grpc::StatusCode::CANCELLED &&
        status.error_code() != grpc::StatusCode::DEADLINE_EXCEEDED) {
      error_ = ToAbsl(status);
      break;
    }
    if (std::chrono::steady_clock::now() - last_progress >
        std::chrono::duration<double>(options_.give_up_seconds)) {
      char seconds[32];
      std::snprintf(seconds, sizeof seconds, "%g", options_.give_up_seconds);
      error_ = absl::UnavailableError(std::string("no acknowledgement for ") + seconds +
                                      " s; last error: " + status.error_message());
      break;
    }
    if (!status.ok()) {
      ++reconnects_;
      const double pause = Jittered(backoff);
      backoff = std::min(2.0 * backoff, options_.max_backoff_seconds);
      changed_.wait_for(lock, std::chrono::duration<double>(pause), [&] { return abandon_; });
      if (abandon_) break;
    }
  }
  std::lock_guard lock(mutex_);
  done_ = true;
  changed_.notify_all();
}

}  // namespace gpmap::client
