// The class layer (what occupies a point, from labelled beams): thinning of labelled hits,
// class probabilities from the multi-class GP against a closed-form expectation of which class
// is near, NaN far from any labelled hit, serialisation, bad input; and through the map:
// labelled scans of the simulated room, held-out hits classified, CheckScan, snapshots, Reset.
#include "gpmap/map/class_layer.h"

#include <gtest/gtest.h>

#include <cmath>

#include "gpmap/map/occupancy_map.h"
#include "gpmap/sim/simulator.h"

namespace gpmap {
namespace {

std::unique_ptr<ClassLayer> MakeLayer(int classes = 2) {
  ClassLayerOptions options;
  options.num_classes = classes;
  auto layer = ClassLayer::Create(options, 2.0);
  EXPECT_TRUE(layer.ok()) << layer.status();
  return std::move(*layer);
}

TEST(ClassLayerTest, ThinsHitsAndAnswersTheNearestClass) {
  auto layer = MakeLayer();
  Eigen::Matrix2Xd points(2, 5);
  points << 1.0, 1.05, 1.05, 2.6, 2.7,  //
      1.0, 1.0, 1.0, 1.0, 1.0;
  ASSERT_TRUE(layer->Add(points, {0, 0, 1, 1, 1}).ok());
  EXPECT_EQ(layer->num_points(), 4);  // 1.05 of class 0 is within 0.1 m of 1.0
  // A row of class-0 hits along x = 0.2..1.8 and class-1 hits along x = 2.2..3.8 (two tiles).
  layer->Reset();
  Eigen::Matrix2Xd row(2, 16);
  std::vector<int> labels;
  for (int i = 0; i < 16; ++i) {
    row.col(i) << 0.2 + 0.25 * i, 1.0;
    labels.push_back(i < 8 ? 0 : 1);
  }
  ASSERT_TRUE(layer->Add(row, labels).ok());
  Eigen::Matrix2Xd queries(2, 4);
  queries << 0.5, 1.5, 2.5, 3.5,  //
      1.0, 1.1, 1.0, 0.9;
  auto p = layer->Query(queries);
  ASSERT_TRUE(p.ok()) << p.status();
  for (int q = 0; q < 4; ++q) EXPECT_NEAR(p->col(q).sum(), 1.0, 1e-12);
  EXPECT_GT((*p)(0, 0), 0.7);
  EXPECT_GT((*p)(0, 1), 0.6);
  EXPECT_GT((*p)(1, 2), 0.6);
  EXPECT_GT((*p)(1, 3), 0.7);
  // Two tiles away from any labelled hit: no evidence.
  Eigen::Matrix2Xd far(2, 1);
  far << 9.0, 9.0;
  auto nothing = layer->Query(far);
  ASSERT_TRUE(nothing.ok());
  EXPECT_TRUE(std::isnan((*nothing)(0, 0)));
  // Serialised and read back: the same answers.
  std::string bytes;
  layer->Serialize(&bytes);
  auto copy = MakeLayer();
  std::string_view view(bytes);
  ASSERT_TRUE(copy->Deserialize(&view).ok());
  EXPECT_TRUE(view.empty());
  EXPECT_EQ(copy->num_points(), 16);
  EXPECT_TRUE(copy->Query(queries)->isApprox(*p));
  std::string_view truncated(bytes.data(), bytes.size() - 3);
  EXPECT_EQ(copy->Deserialize(&truncated).code(), absl::StatusCode::kDataLoss);
  // Bad input adds nothing.
  Eigen::Matrix2Xd one(2, 1);
  one << 0.0, 0.0;
  EXPECT_EQ(layer->Add(one, {2}).code(), absl::StatusCode::kInvalidArgument);
  one << NAN, 0.0;
  EXPECT_EQ(layer->Add(one, {0}).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(layer->num_points(), 16);
  EXPECT_FALSE(ClassLayerOptions{.num_classes = 1}.Validate().ok());
}

// The simulated room; beams that hit the left half (x < 5) are class 1, the right half class 2.
std::vector<LaserScan> LabelledScans(int poses, std::uint64_t seed) {
  SimulatedLaser laser;
  laser.beams = 90;
  std::vector<LaserScan> scans =
      SimulateScans(SimulatedWorld::ThesisRoom(), ThesisTrajectory(poses), laser, seed);
  for (LaserScan& scan : scans) {
    scan.beam_classes.assign(scan.ranges.size(), 0);
    for (size_t i = 0; i < scan.ranges.size(); ++i) {
      const double angle = scan.pose.theta + scan.angle_min + i * scan.angle_increment;
      const double x = scan.pose.x + scan.ranges[i] * std::cos(angle);
      if (std::isfinite(scan.ranges[i]) && scan.ranges[i] < scan.range_max)
        scan.beam_classes[i] = x < 5.0 ? 1 : 2;
    }
  }
  return scans;
}

TEST(ClassLayerTest, TheMapClassifiesHeldOutHitsOfLabelledScans) {
  OccupancyMapOptions options;
  options.classes.num_classes = 2;
  auto map = std::move(*OccupancyMap::Create(options));
  for (const LaserScan& scan : LabelledScans(40, 1)) ASSERT_TRUE(map->Insert(scan).ok());
  EXPECT_GT(map->Statistics().labelled_hits, 200);
  // Held-out hits from other poses, away from the x = 5 border.
  std::vector<double> xy;
  std::vector<int> truth;
  for (const LaserScan& scan : LabelledScans(15, 2)) {
    for (size_t i = 0; i < scan.ranges.size(); i += 3) {
      if (scan.beam_classes[i] == 0) continue;
      const double angle = scan.pose.theta + scan.angle_min + i * scan.angle_increment;
      const double x = scan.pose.x + scan.ranges[i] * std::cos(angle),
                   y = scan.pose.y + scan.ranges[i] * std::sin(angle);
      if (std::abs(x - 5.0) < 0.5) continue;
      xy.push_back(x);
      xy.push_back(y);
      truth.push_back(scan.beam_classes[i] - 1);
    }
  }
  const Eigen::Map<const Eigen::Matrix2Xd> points(xy.data(), 2,
                                                  static_cast<Eigen::Index>(truth.size()));
  auto p = map->ClassProbabilities(points);
  ASSERT_TRUE(p.ok()) << p.status();
  int right = 0, known = 0;
  for (size_t i = 0; i < truth.size(); ++i) {
    if (std::isnan((*p)(0, i))) continue;
    ++known;
    Eigen::Index best;
    p->col(i).maxCoeff(&best);
    right += best == truth[i] ? 1 : 0;
  }
  EXPECT_GT(known, 0.9 * truth.size());
  EXPECT_GT(right, 0.95 * known);
  // Learning the class kernel by eq 2.80 (only that): a better objective, still right.
  TrainingOptions training;
  training.learn_kernel = false;
  training.learn_calibration = false;
  auto trained = map->Train(training);
  ASSERT_TRUE(trained.ok()) << trained.status();
  EXPECT_GT(trained->sampled_labelled_hits, 100);
  EXPECT_LT(trained->classes.final_cost, trained->classes.initial_cost);
  p = map->ClassProbabilities(points);
  ASSERT_TRUE(p.ok());
  right = 0;
  for (size_t i = 0; i < truth.size(); ++i) {
    if (std::isnan((*p)(0, i))) continue;
    Eigen::Index best;
    p->col(i).maxCoeff(&best);
    right += best == truth[i] ? 1 : 0;
  }
  EXPECT_GT(right, 0.95 * known);
  // The same map from its snapshot answers the same; Reset forgets the classes.
  auto restored = OccupancyMap::DeserializeSnapshot(map->SerializeSnapshot());
  ASSERT_TRUE(restored.ok()) << restored.status();
  EXPECT_EQ((*restored)->num_classes(), 2);
  EXPECT_TRUE((*restored)->ClassProbabilities(points)->isApprox(*p));
  map->Reset();
  EXPECT_EQ(map->Statistics().labelled_hits, 0);
}

TEST(ClassLayerTest, ScansWithClassesTheMapCannotTakeAreRefused) {
  LaserScan scan = LabelledScans(1, 3).front();
  auto plain = std::move(*OccupancyMap::Create({}));
  EXPECT_EQ(plain->CheckScan(scan).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(plain->Insert(scan).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(plain->Statistics().scans, 0);
  EXPECT_EQ(plain->ClassProbabilities(Eigen::Matrix2Xd::Zero(2, 1)).status().code(),
            absl::StatusCode::kFailedPrecondition);
  OccupancyMapOptions options;
  options.classes.num_classes = 2;
  auto classes = std::move(*OccupancyMap::Create(options));
  scan.beam_classes[0] = 3;
  EXPECT_EQ(classes->Insert(scan).status().code(), absl::StatusCode::kInvalidArgument);
  scan.beam_classes.pop_back();
  EXPECT_EQ(classes->CheckScan(scan).code(), absl::StatusCode::kInvalidArgument);  // one per beam
  scan.beam_classes.clear();
  EXPECT_TRUE(classes->Insert(scan).ok());  // no labels at all is fine
}

}  // namespace
}  // namespace gpmap
