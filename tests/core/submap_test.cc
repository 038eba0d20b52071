// Submap: batched active sampling keeps exactly what offering one by one keeps (thesis
// algorithm 2 through AddWithActiveSampling), and the size bound holds.
#include "gpmap/map/submap.h"

#include <gtest/gtest.h>

#include <random>

#include "gpmap/gp/active_sampling.h"
#include "gpmap/gp/kernel.h"

namespace gpmap {
namespace {

GaussianProcess Prototype() {
  GaussianProcessOptions options;
  options.noise_variance = 0.005;  // a fresh point then has KL ~ 2.6 > 2
  return GaussianProcess(MakeMatern3(2, 0.6, 1.0), options);
}

// Free segments and hit points around a few random "sensor" positions in a 3 x 3 m square.
Observations Candidates(int count, std::uint64_t seed, bool with_segments) {
  std::mt19937_64 random(seed);
  std::uniform_real_distribution<double> position(0.0, 3.0);
  Observations o(2);
  for (int i = 0; i < count; ++i) {
    const double a[2] = {position(random), position(random)};
    const double b[2] = {position(random), position(random)};
    if (with_segments && i % 3 == 0) {
      o.AddSegment(a, b, -1.0);
    } else {
      o.AddPoint(a, i % 2 ? 1.0 : -1.0);
    }
  }
  return o;
}

void ExpectSameAsSequential(bool with_segments, double threshold) {
  GaussianProcess sequential = Prototype();
  Submap submap(Prototype(), {.kl_threshold = threshold, .max_observations = 10000});
  // Three batches, as three scans would arrive.
  for (std::uint64_t batch = 0; batch < 3; ++batch) {
    const Observations candidates = Candidates(120, 11 + batch, with_segments);
    ActiveSamplingSummary expected;
    ASSERT_TRUE(
        AddWithActiveSampling(&sequential, candidates, {.threshold = threshold}, &expected).ok());
    OfferSummary got;
    ASSERT_TRUE(submap.Offer(candidates, &got).ok());
    EXPECT_EQ(got.offered, expected.offered);
    EXPECT_EQ(got.kept, expected.kept) << "batch " << batch;
    EXPECT_EQ(got.refused_full, 0);
  }
  ASSERT_EQ(submap.size(), sequential.size());
  EXPECT_GT(submap.size(), 20);
  EXPECT_LT(submap.size(), 360);
  const Observations& a = submap.gp().observations();
  const Observations& b = sequential.observations();
  for (int i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a.start(i)[0], b.start(i)[0]) << i;
    EXPECT_EQ(a.end(i)[1], b.end(i)[1]) << i;
  }
  const Observations probes = Candidates(50, 99, false);
  const Prediction p = submap.Predict(probes);
  const Prediction q = sequential.Predict(probes);
  EXPECT_LT((p.mean - q.mean).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((p.variance - q.variance).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(SubmapTest, BatchedActiveSamplingKeepsWhatSequentialOffersKeepOnPoints) {
  ExpectSameAsSequential(false, 2.0);
}

TEST(SubmapTest, BatchedActiveSamplingKeepsWhatSequentialOffersKeepWithSegments) {
  ExpectSameAsSequential(true, 2.0);
}

TEST(SubmapTest, BatchedActiveSamplingMatchesAtALowThreshold) { ExpectSameAsSequential(true, 0.5); }

TEST(SubmapTest, ThresholdZeroKeepsEverything) {
  Submap submap(Prototype(), {.kl_threshold = 0.0, .max_observations = 1000});
  OfferSummary summary;
  ASSERT_TRUE(submap.Offer(Candidates(80, 5, true), &summary).ok());
  EXPECT_EQ(summary.kept, 80);
  EXPECT_EQ(submap.size(), 80);
}

TEST(SubmapTest, NeverGrowsPastItsBoundAndCountsWhatItRefused) {
  Submap submap(Prototype(), {.kl_threshold = 0.0, .max_observations = 50});
  OfferSummary summary;
  ASSERT_TRUE(submap.Offer(Candidates(80, 5, false), &summary).ok());
  EXPECT_EQ(submap.size(), 50);
  EXPECT_EQ(summary.kept, 50);
  EXPECT_EQ(summary.refused_full, 30);
  OfferSummary more;
  ASSERT_TRUE(submap.Offer(Candidates(10, 6, false), &more).ok());
  EXPECT_EQ(more.refused_full, 10);
  EXPECT_EQ(submap.size(), 50);
}

TEST(SubmapTest, RejectsWhatItAlreadyKnows) {
  // Points labelled consistently (a wall at x = 1.5), offered twice: the second time almost
  // nothing is new, the first time most of it was.
  Submap submap(Prototype(), {.kl_threshold = 2.0, .max_observations = 1000});
  const Observations random = Candidates(200, 3, false);
  Observations candidates(2);
  for (int i = 0; i < random.size(); ++i) {
    candidates.AddPoint(random.start(i), random.start(i)[0] > 1.5 ? 1.0 : -1.0);
  }
  OfferSummary first, second;
  ASSERT_TRUE(submap.Offer(candidates, &first).ok());
  ASSERT_TRUE(submap.Offer(candidates, &second).ok());
  EXPECT_GT(first.kept, 20);
  EXPECT_LT(second.kept, first.kept / 5);
}

TEST(SubmapTest, OptionsValidate) {
  EXPECT_FALSE(SubmapOptions{.kl_threshold = -1.0}.Validate().ok());
  EXPECT_FALSE(SubmapOptions{.max_observations = 0}.Validate().ok());
  EXPECT_TRUE(SubmapOptions{}.Validate().ok());
}

}  // namespace
}  // namespace gpmap
