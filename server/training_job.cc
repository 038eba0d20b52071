#include "training_job.h"

#include <chrono>

namespace gpmap::server {
namespace {

constexpr size_t kRememberedRuns = 16;

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace

TrainingJob::TrainingJob(OccupancyMap* map, Callback on_success)
    : map_(map), on_success_(std::move(on_success)) {}

TrainingJob::~TrainingJob() { Cancel(); }

absl::StatusOr<TrainingRun> TrainingJob::Start(TrainingOptions options) {
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  std::lock_guard lock(mutex_);
  if (!runs_.empty() && runs_.back().state == TrainingState::kRunning) {
    return absl::FailedPreconditionError("training " + std::to_string(runs_.back().id) +
                                         " is still running");
  }
  if (thread_.joinable()) thread_.join();  // the previous run has finished
  TrainingRun run;
  run.id = next_id_++;
  run.stage = "starting";
  run.before = map_->hyperparameters();
  run.parameter_names = map_->HyperparameterNames();
  runs_.push_back(run);
  if (runs_.size() > kRememberedRuns) runs_.pop_front();
  cancel_ = false;
  thread_ = std::thread(
      [this, options = std::move(options), id = run.id]() mutable { Run(std::move(options), id); });
  return run;
}

TrainingRun* TrainingJob::FindLocked(std::uint64_t id) {
  for (TrainingRun& run : runs_) {
    if (run.id == id) return &run;
  }
  return nullptr;
}

void TrainingJob::Run(TrainingOptions options, std::uint64_t id) {
  const auto started = std::chrono::steady_clock::now();
  options.progress = [this, id, started](std::string_view stage, double fraction) {
    std::lock_guard lock(mutex_);
    if (TrainingRun* run = FindLocked(id)) {
      run->stage = std::string(stage);
      run->progress = fraction;
      run->seconds = SecondsSince(started);
    }
  };
  options.cancelled = [this] { return cancel_.load(); };
  absl::StatusOr<TrainingSummary> summary = map_->Train(options);
  TrainingRun finished;
  {
    std::lock_guard lock(mutex_);
    TrainingRun* run = FindLocked(id);
    if (run == nullptr) return;  // cannot happen: the running run is never forgotten
    run->seconds = SecondsSince(started);
    if (summary.ok()) {
      run->after = summary->after;
      run->length_scale_tiles = summary->length_scale_tiles;
      for (int index : summary->kernel.at_bounds) {
        if (index < static_cast<int>(summary->parameter_names.size())) {
          run->at_bounds.push_back(summary->parameter_names[index]);
        }
      }
      const char* calibration_names[] = {"alpha", "beta"};
      for (int index : summary->calibration.at_bounds) {
        if (index < 2) run->at_bounds.push_back(calibration_names[index]);
      }
    } else {
      run->state = TrainingState::kFailed;
      run->error = std::string(summary.status().message());
      finished_.notify_all();
      return;
    }
    finished = *run;
  }
  if (on_success_) on_success_(finished);
  std::lock_guard lock(mutex_);
  if (TrainingRun* run = FindLocked(id)) run->state = TrainingState::kSucceeded;
  ++succeeded_;
  finished_.notify_all();
}

absl::StatusOr<TrainingRun> TrainingJob::Get(std::uint64_t id, double wait_seconds) const {
  std::unique_lock lock(mutex_);
  if (runs_.empty()) return absl::NotFoundError("no training has been started");
  if (id == 0) id = runs_.back().id;
  auto find = [&]() -> const TrainingRun* {
    for (const TrainingRun& run : runs_) {
      if (run.id == id) return &run;
    }
    return nullptr;
  };
  if (find() == nullptr) {
    return absl::NotFoundError("no training with id " + std::to_string(id) + " (the latest is " +
                               std::to_string(runs_.back().id) + ")");
  }
  if (wait_seconds > 0.0) {
    finished_.wait_for(lock, std::chrono::duration<double>(wait_seconds), [&] {
      const TrainingRun* run = find();
      return run == nullptr || run->state != TrainingState::kRunning;
    });
  }
  const TrainingRun* run = find();
  if (run == nullptr)
    return absl::NotFoundError("training " + std::to_string(id) + " was forgotten");
  return *run;
}

void TrainingJob::Cancel() {
  cancel_ = true;
  std::thread thread;
  {
    std::lock_guard lock(mutex_);
    thread = std::move(thread_);
  }
  if (thread.joinable()) thread.join();
}

bool TrainingJob::running() const {
  std::lock_guard lock(mutex_);
  return !runs_.empty() && runs_.back().state == TrainingState::kRunning;
}

std::uint64_t TrainingJob::started() const {
  std::lock_guard lock(mutex_);
  return next_id_ - 1;
}

std::uint64_t TrainingJob::succeeded() const {
  std::lock_guard lock(mutex_);
  return succeeded_;
}

}  // namespace gpmap::server
