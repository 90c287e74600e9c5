#include "tools/eval/metrics/gps_bound.h"

#include <cmath>

#include <gtest/gtest.h>

namespace semedge::eval {
namespace {

TEST(GpsBound, MatchesTheFormulaByHand) {
  // sqrt(2/pi) = 0.7978845608; sigma 1.5 m; samples seen by 1, 4, 2 sessions and one unseen.
  const double expected = 0.7978845608 * 1.5 * (1.0 + 0.5 + 1.0 / std::sqrt(2.0)) / 3.0;
  const absl::StatusOr<double> bound = GpsBound({1, 4, 0, 2}, 1.5);
  ASSERT_TRUE(bound.ok()) << bound.status();
  EXPECT_NEAR(*bound, expected, 1e-9);
  EXPECT_NEAR(*GpsBound({1}, 1.0), 0.7978845608, 1e-9);
  EXPECT_NEAR(*GpsBound({100, 100}, 1.0), 0.07978845608, 1e-10);
}

TEST(GpsBound, RejectsBadInput) {
  EXPECT_EQ(GpsBound({1}, -1.0).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(GpsBound({-1}, 1.0).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(GpsBound({0, 0}, 1.0).status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(GpsBound({}, 1.0).status().code(), absl::StatusCode::kFailedPrecondition);
}

TEST(GpsBound, SessionCountsFollowTheSamples) {
  const std::vector<Edge> ground_truth = {
      {"lane_marking", false, {{0, 0, 0}, {1, 0, 0}}, 4},
      {"curb", false, {{0, 5, 0}, {3, 5, 0}}, 1},
  };
  const absl::StatusOr<std::vector<int>> counts =
      GroundTruthSessionCounts(ground_truth, Coverage::Everywhere(), EdgeSampler::Options());
  ASSERT_TRUE(counts.ok()) << counts.status();
  ASSERT_EQ(counts->size(), 20u + 60u);
  EXPECT_EQ(counts->front(), 4);
  EXPECT_EQ(counts->back(), 1);
  // A quarter of the samples at sigma / 2, three quarters at sigma.
  EXPECT_NEAR(*GpsBound(*counts, 2.0), 0.7978845608 * 2.0 * (0.25 * 0.5 + 0.75), 1e-9);
}

}  // namespace
}  // namespace semedge::eval
