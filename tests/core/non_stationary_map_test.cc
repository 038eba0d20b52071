// The non-stationary map option (OccupancyMapOptions::non_stationary): what it refuses, that
// Train() learns per-tile fields by eq 2.67 (bounded, improving the objective, short at a wall
// and long on open floor), that a tile's
// submap then answers exactly as a GaussianProcess with that tile's NonStationaryKernel built
// independently (the brute-force reference), that hyperparameter changes keep the fields and
// snapshots carry them.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "gpmap/gp/gaussian_process.h"
#include "gpmap/map/local_length_scales.h"
#include "gpmap/map/occupancy_map.h"
#include "gpmap/sim/simulator.h"

namespace gpmap {
namespace {

OccupancyMapOptions NonStationaryOptions() {
  OccupancyMapOptions options;
  options.kernel = "matern3(ell=0.5,sf2=2)";
  options.non_stationary.enabled = true;
  return options;
}

std::unique_ptr<OccupancyMap> MakeMap(const OccupancyMapOptions& options) {
  auto map = OccupancyMap::Create(options);
  EXPECT_TRUE(map.ok()) << map.status();
  return std::move(*map);
}

TEST(NonStationaryMapTest, RefusesWhatItCannotModel) {
  OccupancyMapOptions options = NonStationaryOptions();
  options.free_space = FreeSpaceModel::kSegments;
  EXPECT_EQ(OccupancyMap::Create(options).status().code(), absl::StatusCode::kInvalidArgument);
  options = NonStationaryOptions();
  options.fusion = FusionKind::kFull;
  EXPECT_EQ(OccupancyMap::Create(options).status().code(), absl::StatusCode::kInvalidArgument);
  options = NonStationaryOptions();
  options.kernel = std::string(kThesisMappingKernelSpec);  // a sum of two kernels
  auto summed = OccupancyMap::Create(options);
  ASSERT_FALSE(summed.ok());
  EXPECT_NE(summed.status().message().find("single isotropic stationary"), std::string::npos)
      << summed.status();
  options.kernel = "matern3(ell=[0.5,1],sf2=2)";
  EXPECT_EQ(OccupancyMap::Create(options).status().code(), absl::StatusCode::kInvalidArgument);
  options = NonStationaryOptions();
  options.non_stationary.max_log_offset = -1.0;
  EXPECT_EQ(OccupancyMap::Create(options).status().code(), absl::StatusCode::kInvalidArgument);
  // A stationary map has no local length scales to show.
  auto stationary = MakeMap(OccupancyMapOptions());
  EXPECT_EQ(stationary->LocalLengthScales(Eigen::Matrix2Xd::Zero(2, 1)).status().code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_TRUE(stationary->LengthScaleFields().empty());
}

// One tile, [0, 2]^2: a wall along x = 1.2 (hits) and free points everywhere else, all kept.
Observations OneTile(std::uint32_t seed) {
  std::mt19937 random(seed);
  std::uniform_real_distribution<double> uniform(0.02, 1.98);
  Observations observations(2);
  for (int i = 0; i < 160; ++i) {
    const double p[2] = {uniform(random), uniform(random)};
    if (std::abs(p[0] - 1.2) < 0.1) continue;
    observations.AddPoint(p, -1.0);
  }
  for (int i = 0; i < 30; ++i) {
    const double p[2] = {1.2, uniform(random)};
    observations.AddPoint(p, 1.0);
  }
  return observations;
}

TEST(NonStationaryMapTest, LearnedTileAnswersAsItsNonStationaryGaussianProcess) {
  OccupancyMapOptions options = NonStationaryOptions();
  options.submap.kl_threshold = 0.0;       // keep every observation
  options.submap.max_observations = 1000;  // in one submap
  options.committee_margin = 0.0;          // a query asks its own submap only
  options.non_stationary.min_observations = 20;
  options.non_stationary.max_observations = 1000;
  auto map = MakeMap(options);
  const Observations observations = OneTile(5);
  ASSERT_TRUE(map->InsertObservations(observations).ok());
  ASSERT_EQ(map->Statistics().observations, observations.size());

  TrainingOptions training;
  training.learn_kernel = training.learn_calibration = training.learn_classes = false;
  std::vector<std::string> stages;
  training.progress = [&](std::string_view stage, double) { stages.emplace_back(stage); };
  auto summary = map->Train(training);
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_EQ(summary->length_scale_tiles, 1);
  EXPECT_GT(summary->length_scale_improvement, 0.0);
  EXPECT_NE(std::find(stages.begin(), stages.end(), "length_scales"), stages.end());
  const std::vector<TileLengthScales> fields = map->LengthScaleFields();
  ASSERT_EQ(fields.size(), 1u);
  EXPECT_EQ(fields[0].tile_x, 0);
  EXPECT_EQ(fields[0].tile_y, 0);
  ASSERT_EQ(fields[0].log_offsets.size(), 9);
  EXPECT_LE(fields[0].log_offsets.cwiseAbs().maxCoeff(),
            options.non_stationary.max_log_offset + 1e-12);
  EXPECT_GT(fields[0].log_offsets.cwiseAbs().maxCoeff(), 0.05) << "the field stayed stationary";

  // The reference: the tile's kernel built from the public pieces, a GP over the same data.
  const MapHyperparameters h = map->hyperparameters();
  StationaryKernel stationary(StationaryKernel::Profile::kMatern3, 1.0,
                              LengthScale::Isotropic(2, 1.0));
  stationary.SetParameters(h.gp.head(2));
  auto kernel =
      MakeTileKernel(stationary, options.non_stationary, 0.0, 0.0, 2.0, fields[0].log_offsets);
  ASSERT_TRUE(kernel.ok());
  GaussianProcessOptions gp_options;
  gp_options.noise_variance = std::exp(h.gp[2]);
  GaussianProcess reference(std::move(*kernel), gp_options);
  ASSERT_TRUE(reference.Fit(observations).ok());

  Eigen::Matrix2Xd points(2, 40);
  Observations queries(2);
  std::mt19937 random(9);
  std::uniform_real_distribution<double> inside(0.05, 1.95);
  for (int q = 0; q < points.cols(); ++q) {
    points.col(q) << inside(random), inside(random);
    queries.AddPoint(points.col(q).data(), 0.0);
  }
  const Prediction expected = reference.Predict(queries);
  auto result = map->Query(points);
  ASSERT_TRUE(result.ok());
  for (int q = 0; q < points.cols(); ++q) {
    EXPECT_NEAR(result->mean[q], expected.mean[q], 1e-9) << q;
    EXPECT_NEAR(result->variance[q], expected.variance[q], 1e-9) << q;
  }
  auto lengths = map->LocalLengthScales(points);
  ASSERT_TRUE(lengths.ok());
  for (int q = 0; q < points.cols(); ++q) {
    EXPECT_NEAR((*lengths)[q],
                static_cast<const NonStationaryKernel&>(reference.kernel())
                    .LocalLength(points.col(q).data()),
                1e-12);
  }
  {
    Eigen::Matrix2Xd wall(2, 5), open(2, 5);
    for (int k = 0; k < 5; ++k) {
      wall.col(k) << 1.2, 0.3 + 0.35 * k;
      open.col(k) << 0.3, 0.3 + 0.35 * k;
    }
    auto at_wall = map->LocalLengthScales(wall);
    auto in_open = map->LocalLengthScales(open);
    ASSERT_TRUE(at_wall.ok() && in_open.ok());
    // What the option is for: short length scales at the wall, long ones on the open floor
    // (measured 0.34 and 1.05 around the shared 0.5).
    EXPECT_LT(at_wall->mean(), 0.8 * 0.5);
    EXPECT_GT(in_open->mean(), 1.5 * 0.5);
  }
  // Outside the tile with a field: the map's stationary length scale.
  auto far = map->LocalLengthScales(Eigen::Matrix2Xd::Constant(2, 1, 7.0));
  ASSERT_TRUE(far.ok());
  EXPECT_NEAR((*far)[0], 0.5, 1e-12);

  // New shared hyperparameters keep the fields (offsets from the shared length scale).
  MapHyperparameters changed = h;
  changed.gp[1] += 0.3;  // log ell
  ASSERT_TRUE(map->SetHyperparameters(changed).ok());
  ASSERT_EQ(map->LengthScaleFields().size(), 1u);
  EXPECT_EQ(map->LengthScaleFields()[0].log_offsets, fields[0].log_offsets);
  auto moved = map->LocalLengthScales(points.leftCols(1));
  ASSERT_TRUE(moved.ok());
  EXPECT_NEAR((*moved)[0], (*lengths)[0] * std::exp(0.3), 1e-9);
}

TEST(NonStationaryMapTest, TrainingOnTheRoomLearnsFieldsThatSnapshotsKeep) {
  const SimulatedWorld world = SimulatedWorld::ThesisRoom();
  SimulatedLaser laser;
  laser.beams = 90;
  auto map = MakeMap(NonStationaryOptions());
  for (const LaserScan& scan : SimulateScans(world, ThesisTrajectory(40), laser, 3)) {
    ASSERT_TRUE(map->Insert(scan).ok());
  }
  auto summary = map->Train(TrainingOptions());
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_GE(summary->length_scale_tiles, 10);
  EXPECT_EQ(static_cast<int>(map->LengthScaleFields().size()), summary->length_scale_tiles);
  EXPECT_GT(summary->length_scale_improvement, 0.0);
  for (const TileLengthScales& field : map->LengthScaleFields()) {
    EXPECT_LE(field.log_offsets.cwiseAbs().maxCoeff(), 0.7 + 1e-12);
  }

  const std::string bytes = map->SerializeSnapshot();
  auto loaded = OccupancyMap::DeserializeSnapshot(bytes);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ((*loaded)->SerializeSnapshot(), bytes);
  EXPECT_TRUE((*loaded)->options().non_stationary.enabled);
  ASSERT_EQ((*loaded)->LengthScaleFields().size(), map->LengthScaleFields().size());
  const GridSpec grid = GridSpec::Covering(-1, -1, 9, 9, 0.25);
  auto before = map->QueryGrid(grid);
  auto after = (*loaded)->QueryGrid(grid);
  ASSERT_TRUE(before.ok() && after.ok());
  EXPECT_LT((before->mean - after->mean).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((before->variance - after->variance).cwiseAbs().maxCoeff(), 1e-9);

  // The fields are used: the same observations under the stationary kernel answer otherwise.
  OccupancyMapOptions stationary_options = NonStationaryOptions();
  stationary_options.non_stationary.enabled = false;
  auto stationary = MakeMap(stationary_options);
  for (const LaserScan& scan : SimulateScans(world, ThesisTrajectory(40), laser, 3)) {
    ASSERT_TRUE(stationary->Insert(scan).ok());
  }
  ASSERT_TRUE(stationary->SetHyperparameters(map->hyperparameters()).ok());
  ASSERT_TRUE(map->SetHyperparameters(map->hyperparameters()).ok());
  auto plain = stationary->QueryGrid(grid);
  auto refit = map->QueryGrid(grid);
  ASSERT_TRUE(plain.ok() && refit.ok());
  EXPECT_GT((plain->mean - refit->mean).cwiseAbs().maxCoeff(), 1e-3);
}

}  // namespace
}  // namespace gpmap
