// MapService over a real gRPC server on 127.0.0.1 (port picked by the system): a robot's scan
// stream acknowledged with its durable seq, the same probabilities as the engine in-process,
// grids streamed in chunks that cover the grid once, bad input refused by code without changing
// the map, re-sends not doubled.
#include "map_service.h"

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <thread>

#include "conversions.h"
#include "gpmap/sim/simulator.h"
#include "in_process_server.h"
#include "temporary_directory.h"

namespace gpmap::server {
namespace {

std::vector<LaserScan> Scans(int poses) {
  SimulatedLaser laser;
  laser.beams = 60;
  std::vector<LaserScan> scans =
      SimulateScans(SimulatedWorld::ThesisRoom(), ThesisTrajectory(poses), laser, 9);
  for (size_t i = 0; i < scans.size(); ++i) {
    scans[i].source_id = "robot";
    scans[i].seq = i;
  }
  return scans;
}

class MapServiceTest : public ::testing::Test {
 protected:
  void SetUp() override { Start(OccupancyMapOptions()); }
  void Start(const OccupancyMapOptions& map_options) {
    if (server_) server_->Stop();
    server_ = std::make_unique<testing::InProcessServer>(
        testing::TestInstanceOptions(directory_.File("data"), map_options),
        MapServiceOptions{.grid_chunk_cells = 1000});
    ASSERT_TRUE(server_->started());
    instance_ = &server_->instance();
    map_ = &instance_->map();
    stub_ = &server_->stub();
  }
  // Stops this instance and opens a new one on the same data directory.
  absl::StatusOr<std::unique_ptr<MapInstance>> Reopen(
      const std::function<void(std::int64_t, std::int64_t)>& progress = nullptr) {
    server_->Stop();
    MapInstanceOptions options;
    options.data_directory = directory_.File("data");
    return MapInstance::Open(options, progress);
  }

  testing::TemporaryDirectory directory_{"gpmap_map_service_test"};
  std::unique_ptr<testing::InProcessServer> server_;
  MapInstance* instance_ = nullptr;
  const OccupancyMap* map_ = nullptr;
  v1::MapService::Stub* stub_ = nullptr;
};

TEST_F(MapServiceTest, StreamsScansAndAnswersAsTheEngineInProcess) {
  const std::vector<LaserScan> scans = Scans(30);
  grpc::ClientContext context;
  auto stream = stub_->PushScans(&context);
  for (const LaserScan& scan : scans) {
    v1::PushScansRequest request;
    ToProto(scan, request.mutable_scan());
    ASSERT_TRUE(stream->Write(request));
  }
  ASSERT_TRUE(stream->WritesDone());
  v1::PushScansAck ack, last;
  int acks = 0;
  while (stream->Read(&ack)) {
    last = ack;
    ++acks;
  }
  const grpc::Status status = stream->Finish();
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_GE(acks, 1);
  EXPECT_EQ(last.source_id(), "robot");
  EXPECT_EQ(last.durable_seq(), 29u);
  EXPECT_EQ(last.accepted(), 30u);
  EXPECT_EQ(instance_->StoredScans(), 30);
  instance_->WaitIdle();  // acknowledged means durable; the map follows right after

  // The same scans into a map in-process.
  auto reference = std::move(*OccupancyMap::Create({}));
  for (const LaserScan& scan : scans) {
    v1::LaserScan wire;
    ToProto(scan, &wire);  // through float ranges, as the wire carries them
    ASSERT_TRUE(reference->Insert(*FromProto(wire)).ok());
  }
  v1::QueryPointsRequest query;
  Eigen::Matrix2Xd points(2, 40);
  for (int i = 0; i < 40; ++i) {
    points.col(i) << 0.5 + 0.23 * i, 0.7 + 0.2 * i;
    v1::Point2D* p = query.add_points();
    p->set_x(points(0, i));
    p->set_y(points(1, i));
  }
  v1::QueryPointsResponse answer;
  grpc::ClientContext query_context;
  ASSERT_TRUE(stub_->QueryPoints(&query_context, query, &answer).ok());
  auto expected = reference->Query(points);
  ASSERT_TRUE(expected.ok());
  ASSERT_EQ(answer.probability_size(), 40);
  for (int i = 0; i < 40; ++i) {
    EXPECT_NEAR(answer.probability(i), expected->probability[i], 1e-12) << i;
    EXPECT_NEAR(answer.variance(i), expected->variance[i], 1e-12) << i;
  }

  // A grid in chunks of at most 1000 cells, covering it once, equal to the engine's grid.
  v1::QueryGridRequest grid_request;
  v1::GridSpec* grid = grid_request.mutable_grid();
  grid->set_min_x(0.0);
  grid->set_min_y(0.0);
  grid->set_resolution(0.1);
  grid->set_width(100);
  grid->set_height(100);
  grid_request.set_with_variance(true);
  grpc::ClientContext grid_context;
  auto reader = stub_->QueryGrid(&grid_context, grid_request);
  v1::GridChunk chunk;
  std::vector<float> probability;
  std::uint32_t next_row = 0;
  int chunks = 0;
  while (reader->Read(&chunk)) {
    EXPECT_EQ(chunk.first_row(), next_row);
    EXPECT_LE(chunk.probability_size(), 1000);
    EXPECT_EQ(chunk.probability_size(), static_cast<int>(chunk.rows() * 100));
    EXPECT_EQ(chunk.variance_size(), chunk.probability_size());
    EXPECT_EQ(chunk.mean_size(), 0);
    next_row += chunk.rows();
    probability.insert(probability.end(), chunk.probability().begin(), chunk.probability().end());
    ++chunks;
  }
  ASSERT_TRUE(reader->Finish().ok());
  EXPECT_EQ(next_row, 100u);
  EXPECT_EQ(chunks, 10);
  auto cells = reference->QueryGrid(GridSpec{0.0, 0.0, 0.1, 100, 100});
  ASSERT_TRUE(cells.ok());
  for (int i = 0; i < 10000; i += 37) {
    EXPECT_NEAR(probability[i], cells->probability[i], 1e-6) << i;
  }
}

TEST_F(MapServiceTest, BadInputIsRefusedByCodeAndLeavesTheMapUnchanged) {
  const std::vector<LaserScan> scans = Scans(3);
  v1::PushScanRequest good;
  ToProto(scans[0], good.mutable_scan());
  v1::PushScanResponse response;
  {
    grpc::ClientContext context;
    ASSERT_TRUE(stub_->PushScan(&context, good, &response).ok());
    EXPECT_TRUE(response.inserted());
    EXPECT_EQ(response.durable_seq(), 0u);
  }
  instance_->WaitIdle();
  const MapStatistics before = map_->Statistics();
  auto expect_code = [&](const v1::PushScanRequest& request, grpc::StatusCode code) {
    grpc::ClientContext context;
    v1::PushScanResponse ignored;
    const grpc::Status status = stub_->PushScan(&context, request, &ignored);
    EXPECT_EQ(status.error_code(), code) << status.error_message();
    EXPECT_FALSE(status.error_message().empty());
  };
  v1::PushScanRequest nan_pose = good;
  nan_pose.mutable_scan()->mutable_pose()->set_x(std::nan(""));
  nan_pose.mutable_scan()->set_seq(1);
  expect_code(nan_pose, grpc::StatusCode::INVALID_ARGUMENT);
  v1::PushScanRequest empty = good;
  empty.mutable_scan()->clear_ranges();
  empty.mutable_scan()->set_seq(2);
  expect_code(empty, grpc::StatusCode::INVALID_ARGUMENT);
  v1::PushScanRequest negative_range = good;
  negative_range.mutable_scan()->set_range_min(-1.0f);
  expect_code(negative_range, grpc::StatusCode::INVALID_ARGUMENT);
  // A re-send: acknowledged, not inserted again.
  {
    grpc::ClientContext context;
    ASSERT_TRUE(stub_->PushScan(&context, good, &response).ok());
    EXPECT_FALSE(response.inserted());
  }
  // A grid past the limit and a NaN query point.
  v1::QueryGridRequest huge;
  huge.mutable_grid()->set_resolution(0.01);
  huge.mutable_grid()->set_width(100000);
  huge.mutable_grid()->set_height(100000);
  grpc::ClientContext grid_context;
  auto reader = stub_->QueryGrid(&grid_context, huge);
  v1::GridChunk chunk;
  EXPECT_FALSE(reader->Read(&chunk));
  EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  v1::QueryPointsRequest nan_point;
  nan_point.add_points()->set_x(std::nan(""));
  v1::QueryPointsResponse answer;
  grpc::ClientContext query_context;
  EXPECT_EQ(stub_->QueryPoints(&query_context, nan_point, &answer).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
  // Beam classes on a map without classes; class probabilities from it.
  v1::PushScanRequest labelled = good;
  labelled.mutable_scan()->set_seq(7);
  for (int i = 0; i < labelled.scan().ranges_size(); ++i)
    labelled.mutable_scan()->add_beam_classes(1);
  expect_code(labelled, grpc::StatusCode::INVALID_ARGUMENT);
  v1::QueryPointsRequest with_classes;
  with_classes.add_points()->set_x(1.0);
  with_classes.set_with_class_probabilities(true);
  grpc::ClientContext classes_context;
  EXPECT_EQ(stub_->QueryPoints(&classes_context, with_classes, &answer).error_code(),
            grpc::StatusCode::FAILED_PRECONDITION);
  // Unknown hyperparameter names.
  v1::SetHyperparametersRequest set;
  (*set.mutable_hyperparameters()->mutable_gp())["nonsense"] = 1.0;
  v1::Hyperparameters after;
  grpc::ClientContext set_context;
  EXPECT_EQ(stub_->SetHyperparameters(&set_context, set, &after).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);

  instance_->WaitIdle();
  const MapStatistics now = map_->Statistics();
  EXPECT_EQ(now.scans, before.scans);
  EXPECT_EQ(now.observations, before.observations);
  EXPECT_EQ(instance_->StoredScans(), 1);
  // Still serving.
  v1::Stats stats;
  grpc::ClientContext stats_context;
  ASSERT_TRUE(stub_->GetStats(&stats_context, {}, &stats).ok());
  EXPECT_EQ(stats.scans(), 1u);
  EXPECT_EQ(stats.scans_duplicate(), 1u);
}

TEST_F(MapServiceTest, HyperparametersBoundsAndSubmaps) {
  v1::Hyperparameters h;
  {
    grpc::ClientContext context;
    ASSERT_TRUE(stub_->GetHyperparameters(&context, {}, &h).ok());
  }
  EXPECT_EQ(h.gp_size(), 5);  // two Matern 3 (sf2, ell each) and the noise
  EXPECT_NEAR(h.alpha(), 566.604, 1e-9);
  v1::SetHyperparametersRequest set;
  *set.mutable_hyperparameters() = h;
  set.mutable_hyperparameters()->set_alpha(3.0);
  v1::Hyperparameters after;
  {
    grpc::ClientContext context;
    ASSERT_TRUE(stub_->SetHyperparameters(&context, set, &after).ok());
  }
  EXPECT_EQ(after.alpha(), 3.0);
  EXPECT_EQ(map_->hyperparameters().calibration.alpha, 3.0);
  // The evidence layer's weight: reported, set, kept when a client leaves it out (one generated
  // from an older proto), refused by name outside [0, 1].
  ASSERT_TRUE(h.has_evidence_weight());
  EXPECT_EQ(h.evidence_weight(), map_->options().evidence.weight);
  set.mutable_hyperparameters()->set_evidence_weight(0.25);
  {
    grpc::ClientContext context;
    ASSERT_TRUE(stub_->SetHyperparameters(&context, set, &after).ok());
  }
  EXPECT_EQ(after.evidence_weight(), 0.25);
  EXPECT_EQ(map_->hyperparameters().evidence_weight, 0.25);
  set.mutable_hyperparameters()->clear_evidence_weight();
  set.mutable_hyperparameters()->set_alpha(3.5);
  {
    grpc::ClientContext context;
    ASSERT_TRUE(stub_->SetHyperparameters(&context, set, &after).ok());
  }
  EXPECT_EQ(after.alpha(), 3.5);
  EXPECT_EQ(after.evidence_weight(), 0.25);
  for (double bad : {-0.1, 1.5, std::nan("")}) {
    set.mutable_hyperparameters()->set_evidence_weight(bad);
    grpc::ClientContext context;
    const grpc::Status status = stub_->SetHyperparameters(&context, set, &after);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << bad;
    EXPECT_NE(status.error_message().find("evidence_weight"), std::string::npos)
        << status.error_message();
  }
  EXPECT_EQ(map_->hyperparameters().evidence_weight, 0.25);
  set.mutable_hyperparameters()->clear_evidence_weight();
  v1::GetBoundsResponse bounds;
  {
    grpc::ClientContext context;
    ASSERT_TRUE(stub_->GetBounds(&context, {}, &bounds).ok());
  }
  EXPECT_TRUE(bounds.empty());
  v1::PushScanRequest request;
  ToProto(Scans(1)[0], request.mutable_scan());
  v1::PushScanResponse response;
  {
    grpc::ClientContext context;
    ASSERT_TRUE(stub_->PushScan(&context, request, &response).ok());
  }
  instance_->WaitIdle();
  v1::ListSubmapsResponse submaps;
  {
    grpc::ClientContext context;
    ASSERT_TRUE(stub_->GetBounds(&context, {}, &bounds).ok());
  }
  {
    grpc::ClientContext context;
    ASSERT_TRUE(stub_->ListSubmaps(&context, {}, &submaps).ok());
  }
  EXPECT_FALSE(bounds.empty());
  EXPECT_LT(bounds.min_x(), bounds.max_x());
  EXPECT_EQ(submaps.submaps_size(), map_->Statistics().submaps);
  EXPECT_GT(submaps.submaps_size(), 0);
}

// Helpers for the tests below: unary calls with a fresh context.
template <typename Request, typename Response, typename Method>
grpc::Status Call(v1::MapService::Stub* stub, Method method, const Request& request,
                  Response* response) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
  return (stub->*method)(&context, request, response);
}

void PushAll(v1::MapService::Stub* stub, const std::vector<LaserScan>& scans) {
  for (const LaserScan& scan : scans) {
    v1::PushScanRequest request;
    ToProto(scan, request.mutable_scan());
    v1::PushScanResponse response;
    ASSERT_TRUE(Call(stub, &v1::MapService::Stub::PushScan, request, &response).ok());
  }
}

Eigen::Matrix2Xd ProbePoints() {
  Eigen::Matrix2Xd points(2, 60);
  for (int i = 0; i < 60; ++i) points.col(i) << 0.3 + 0.15 * i, 0.4 + 0.12 * i;
  return points;
}

TEST_F(MapServiceTest, TrainingRunsInTheBackgroundAndItsResultSurvivesARestart) {
  v1::TrainingStatus status;
  EXPECT_EQ(Call(stub_, &v1::MapService::Stub::GetTraining, v1::GetTrainingRequest{}, &status)
                .error_code(),
            grpc::StatusCode::NOT_FOUND);
  v1::StartTrainingRequest bad;
  bad.set_optimizer("gradient-ascent");
  v1::StartTrainingResponse started;
  EXPECT_EQ(Call(stub_, &v1::MapService::Stub::StartTraining, bad, &started).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
  // On an empty map the run starts and fails with a reason.
  ASSERT_TRUE(
      Call(stub_, &v1::MapService::Stub::StartTraining, v1::StartTrainingRequest{}, &started).ok());
  v1::GetTrainingRequest wait;
  wait.set_wait_seconds(60);
  ASSERT_TRUE(Call(stub_, &v1::MapService::Stub::GetTraining, wait, &status).ok());
  EXPECT_EQ(status.state(), v1::TRAINING_STATE_FAILED);
  EXPECT_NE(status.error().find("nothing to train on"), std::string::npos) << status.error();

  PushAll(stub_, Scans(40));
  instance_->WaitIdle();
  v1::StartTrainingRequest request;
  request.set_max_evaluations(40);
  ASSERT_TRUE(Call(stub_, &v1::MapService::Stub::StartTraining, request, &started).ok());
  EXPECT_EQ(started.status().training_id(), 2u);
  EXPECT_EQ(started.status().state(), v1::TRAINING_STATE_RUNNING);
  wait.set_training_id(2);
  ASSERT_TRUE(Call(stub_, &v1::MapService::Stub::GetTraining, wait, &status).ok());
  ASSERT_EQ(status.state(), v1::TRAINING_STATE_SUCCEEDED) << status.error();
  EXPECT_EQ(status.stage(), "refactor");
  EXPECT_NE(status.after().alpha(), status.before().alpha());
  EXPECT_EQ(map_->hyperparameters().calibration.alpha, status.after().alpha());
  v1::Stats stats;
  ASSERT_TRUE(Call(stub_, &v1::MapService::Stub::GetStats, v1::GetStatsRequest{}, &stats).ok());
  EXPECT_EQ(stats.trainings(), 2u);
  EXPECT_EQ(stats.trainings_succeeded(), 1u);
  EXPECT_GE(stats.snapshots(), 1u);  // every hyperparameter change is snapshotted
  auto answer = map_->Query(ProbePoints());
  ASSERT_TRUE(answer.ok());

  // A new instance on the same directory has the trained map.
  auto reopened = Reopen();
  ASSERT_TRUE(reopened.ok()) << reopened.status();
  EXPECT_EQ((*reopened)->map().hyperparameters().gp, map_->hyperparameters().gp);
  EXPECT_EQ((*reopened)->map().hyperparameters().calibration.alpha, status.after().alpha());
  auto again = (*reopened)->map().Query(ProbePoints());
  ASSERT_TRUE(again.ok());
  for (int i = 0; i < 60; ++i)
    EXPECT_NEAR(again->probability[i], answer->probability[i], 1e-9) << i;
}

// A snapshot, more scans, then a crash that loses the final snapshot: the reopened instance
// loads the older snapshot, replays the scans after its row and answers as before.
TEST_F(MapServiceTest, RecoveryIsTheNewestSnapshotPlusTheScansAfterIt) {
  const std::vector<LaserScan> scans = Scans(40);
  PushAll(stub_, std::vector<LaserScan>(scans.begin(), scans.begin() + 25));
  v1::SnapshotResponse snapshot;
  ASSERT_TRUE(Call(stub_, &v1::MapService::Stub::Snapshot, v1::SnapshotRequest{}, &snapshot).ok());
  EXPECT_TRUE(std::filesystem::exists(snapshot.path()));
  EXPECT_EQ(std::filesystem::file_size(snapshot.path()), snapshot.bytes());
  EXPECT_EQ(std::filesystem::path(snapshot.path()).filename(), SnapshotFileName(25));
  PushAll(stub_, std::vector<LaserScan>(scans.begin() + 25, scans.end()));
  instance_->WaitIdle();
  auto before = map_->Query(ProbePoints());
  ASSERT_TRUE(before.ok());
  const MapStatistics statistics = map_->Statistics();
  server_->Stop();  // writes map-...40.gpmap
  const std::string final_snapshot = directory_.File("data/snapshots/" + SnapshotFileName(40));
  ASSERT_TRUE(std::filesystem::exists(final_snapshot));
  std::filesystem::remove(final_snapshot);  // as if killed before it

  MapInstanceOptions options;
  options.data_directory = directory_.File("data");
  // The snapshot's map options come back, but the memory budget is this process's: a budget
  // far below the map's factors, and the recovered map still answers as before.
  options.map.memory_budget = std::int64_t{1} << 20;
  std::int64_t last_progress = 0;
  auto reopened = MapInstance::Open(options, [&](std::int64_t done, std::int64_t total) {
    last_progress = done;
    EXPECT_EQ(total, 15);
  });
  ASSERT_TRUE(reopened.ok()) << reopened.status();
  EXPECT_EQ(last_progress, 15);
  EXPECT_EQ((*reopened)->Statistics().recovered_scans, 15);
  EXPECT_EQ((*reopened)->map().Statistics().scans, statistics.scans);
  EXPECT_EQ((*reopened)->map().Statistics().observations, statistics.observations);
  EXPECT_EQ((*reopened)->map().options().memory_budget, options.map.memory_budget);
  auto after = (*reopened)->map().Query(ProbePoints());
  ASSERT_TRUE(after.ok());
  for (int i = 0; i < 60; ++i) {
    EXPECT_NEAR(after->probability[i], before->probability[i], 1e-9) << i;
    EXPECT_NEAR(after->variance[i], before->variance[i], 1e-9) << i;
  }
  EXPECT_GT((*reopened)->map().Statistics().factor_rebuilds, 0);  // loaded released
  EXPECT_LE((*reopened)->map().Statistics().resident_factor_bytes, options.map.memory_budget);
}

// By default the daemon trains itself: scans arrive, the housekeeping thread starts a
// background training once the data allow, the model changes without anyone asking, and a
// restart goes on with the same schedule instead of training again at once.
TEST_F(MapServiceTest, TheMapTrainsItselfAndARestartKeepsTheSchedule) {
  server_->Stop();
  MapInstanceOptions options = testing::TestInstanceOptions(directory_.File("self"));
  options.self_training.enabled = true;
  testing::InProcessServer self(options);
  ASSERT_TRUE(self.started());
  const MapHyperparameters before = self.instance().map().hyperparameters();
  PushAll(&self.stub(), Scans(40));
  self.instance().WaitIdle();
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while (self.instance().Statistics().trainings_succeeded == 0 &&
         std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  const InstanceStatistics trained = self.instance().Statistics();
  ASSERT_GE(trained.trainings_succeeded, 1u);
  EXPECT_NE(self.instance().map().hyperparameters().gp, before.gp);
  const std::uint64_t started = trained.trainings_started;
  self.Stop();

  testing::InProcessServer restarted(options);
  ASSERT_TRUE(restarted.started());
  EXPECT_EQ(restarted.instance().map().hyperparameters().gp,
            self.instance().map().hyperparameters().gp);
  // Three housekeeping rounds: no new training, the scans have not grown since the last one.
  std::this_thread::sleep_for(std::chrono::milliseconds(3200));
  EXPECT_EQ(restarted.instance().Statistics().trainings_started, 0u);
  EXPECT_GE(started, 1u);
}

TEST_F(MapServiceTest, ResetNeedsConfirmationAndSurvivesARestart) {
  PushAll(stub_, Scans(10));
  instance_->WaitIdle();
  ASSERT_TRUE(instance_->Snapshot().ok());
  v1::ResetResponse reset;
  EXPECT_EQ(Call(stub_, &v1::MapService::Stub::Reset, v1::ResetRequest{}, &reset).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(map_->Statistics().scans, 10);
  v1::ResetRequest confirmed;
  confirmed.set_confirm(true);
  ASSERT_TRUE(Call(stub_, &v1::MapService::Stub::Reset, confirmed, &reset).ok());
  EXPECT_EQ(map_->Statistics().scans, 0);
  EXPECT_EQ(map_->Statistics().observations, 0);
  EXPECT_EQ(instance_->StoredScans(), 0);
  // The same scans again are new scans now.
  PushAll(stub_, Scans(3));
  instance_->WaitIdle();
  EXPECT_EQ(map_->Statistics().scans, 3);
  auto reopened = Reopen();
  ASSERT_TRUE(reopened.ok()) << reopened.status();
  EXPECT_EQ((*reopened)->map().Statistics().scans, 3);
}

// A non-stationary map: StartTraining learns the tiles' length-scale fields (the status counts
// them), and a restart recovers them from the snapshot taken after the training.
class NonStationaryMapServiceTest : public MapServiceTest {
 protected:
  void SetUp() override {
    OccupancyMapOptions options;
    options.kernel = "matern3(ell=0.5,sf2=2)";
    options.non_stationary.enabled = true;
    Start(options);
  }
};

TEST_F(NonStationaryMapServiceTest, TrainingLearnsFieldsThatARestartRecovers) {
  PushAll(stub_, Scans(40));
  instance_->WaitIdle();
  v1::StartTrainingRequest request;
  request.set_learn_kernel(false);
  request.set_learn_calibration(false);
  v1::StartTrainingResponse started;
  ASSERT_TRUE(Call(stub_, &v1::MapService::Stub::StartTraining, request, &started).ok());
  v1::GetTrainingRequest wait;
  wait.set_wait_seconds(60);
  v1::TrainingStatus status;
  ASSERT_TRUE(Call(stub_, &v1::MapService::Stub::GetTraining, wait, &status).ok());
  ASSERT_EQ(status.state(), v1::TRAINING_STATE_SUCCEEDED) << status.error();
  EXPECT_GE(status.length_scale_tiles(), 5u);
  EXPECT_EQ(map_->LengthScaleFields().size(), status.length_scale_tiles());
  EXPECT_EQ(status.after().alpha(), status.before().alpha());  // the calibration was not learned
  auto answer = map_->Query(ProbePoints());
  ASSERT_TRUE(answer.ok());
  const std::vector<TileLengthScales> fields = map_->LengthScaleFields();

  // learn_length_scales = false alone leaves nothing to learn.
  request.set_learn_length_scales(false);
  request.set_learn_classes(false);
  EXPECT_EQ(Call(stub_, &v1::MapService::Stub::StartTraining, request, &started).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);

  auto reopened = Reopen();
  ASSERT_TRUE(reopened.ok()) << reopened.status();
  const std::vector<TileLengthScales> recovered = (*reopened)->map().LengthScaleFields();
  ASSERT_EQ(recovered.size(), fields.size());
  for (size_t f = 0; f < fields.size(); ++f)
    EXPECT_EQ(recovered[f].log_offsets, fields[f].log_offsets);
  auto again = (*reopened)->map().Query(ProbePoints());
  ASSERT_TRUE(again.ok());
  for (int i = 0; i < 60; ++i)
    EXPECT_NEAR(again->probability[i], answer->probability[i], 1e-9) << i;
}

TEST(MapServiceStartingTest, AnswersUnavailableUntilAttached) {
  MapService service;
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  builder.RegisterService(&service);
  auto server = builder.BuildAndStart();
  ASSERT_NE(server, nullptr);
  auto stub = v1::MapService::NewStub(
      grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
  v1::Stats stats;
  const grpc::Status status =
      Call(stub.get(), &v1::MapService::Stub::GetStats, v1::GetStatsRequest{}, &stats);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_NE(status.error_message().find("starting"), std::string::npos);
  server->Shutdown();
}

}  // namespace
}  // namespace gpmap::server
