#include "tools/eval/metrics/edge_sampler.h"

#include <gtest/gtest.h>

namespace semedge::eval {
namespace {

Edge Line(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return Edge{"lane_marking", false, {a, b}, 0};
}

EdgeSampler DefaultSampler() { return *EdgeSampler::Create(EdgeSampler::Options()); }

TEST(EdgeSampler, SamplesMidpointsOfEqualPieces) {
  const std::vector<EdgeSample> samples =
      DefaultSampler().SampleEdges({Line({0, 0, 1}, {1, 0, 1})}, Coverage::Everywhere());
  ASSERT_EQ(samples.size(), 20u);
  EXPECT_NEAR(samples.front().point_m.x(), 0.025, 1e-12);
  EXPECT_NEAR(samples.back().point_m.x(), 0.975, 1e-12);
  double length_m = 0.0;
  for (const EdgeSample& sample : samples) {
    length_m += sample.length_m;
    EXPECT_EQ(sample.edge_index, 0);
    EXPECT_DOUBLE_EQ(sample.point_m.z(), 1.0);
  }
  EXPECT_NEAR(length_m, 1.0, 1e-12);
}

TEST(EdgeSampler, SpacingIsAnUpperBound) {
  // 1.01 m needs 21 pieces of 0.0481 m.
  const std::vector<EdgeSample> samples =
      DefaultSampler().SampleEdges({Line({0, 0, 0}, {1.01, 0, 0})}, Coverage::Everywhere());
  ASSERT_EQ(samples.size(), 21u);
  EXPECT_NEAR(samples[1].point_m.x() - samples[0].point_m.x(), 1.01 / 21, 1e-12);
}

TEST(EdgeSampler, ClosedPolylineIncludesClosingSegment) {
  const Edge square{"curb", true, {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}}, 0};
  EXPECT_DOUBLE_EQ(PolylineLengthM(square), 4.0);
  const std::vector<EdgeSample> samples =
      DefaultSampler().SampleEdges({square}, Coverage::Everywhere());
  ASSERT_EQ(samples.size(), 80u);
  int on_closing_segment = 0;
  for (const EdgeSample& sample : samples) {
    if (std::abs(sample.point_m.x()) < 1e-12) ++on_closing_segment;
  }
  EXPECT_EQ(on_closing_segment, 20);
  Edge open = square;
  open.closed = false;
  EXPECT_EQ(DefaultSampler().SampleEdges({open}, Coverage::Everywhere()).size(), 60u);
}

TEST(EdgeSampler, WalksAcrossVerticesAndRepeatedPoints) {
  const Edge bent{"curb", false, {{0, 0, 0}, {1, 0, 0}, {1, 0, 0}, {1, 2, 0}}, 0};
  const std::vector<EdgeSample> samples =
      DefaultSampler().SampleEdges({bent}, Coverage::Everywhere());
  ASSERT_EQ(samples.size(), 60u);
  EXPECT_NEAR(samples[20].point_m.x(), 1.0, 1e-12);
  EXPECT_NEAR(samples[20].point_m.y(), 0.025, 1e-12);
  EXPECT_NEAR(samples.back().point_m.y(), 1.975, 1e-12);
}

TEST(EdgeSampler, DegenerateEdgesGiveNoSamples) {
  const Edge single{"curb", false, {{1, 2, 3}}, 0};
  const Edge repeated{"curb", true, {{1, 2, 3}, {1, 2, 3}}, 0};
  EXPECT_TRUE(DefaultSampler().SampleEdges({single, repeated}, Coverage::Everywhere()).empty());
}

TEST(EdgeSampler, KeepsOnlySamplesInsideCoverage) {
  const Coverage left = *Coverage::FromPolygons({{{-1, -1}, {5, -1}, {5, 1}, {-1, 1}}});
  const std::vector<EdgeSample> samples =
      DefaultSampler().SampleEdges({Line({0, 0, 0}, {10, 0, 0})}, left);
  ASSERT_EQ(samples.size(), 100u);
  for (const EdgeSample& sample : samples) EXPECT_LT(sample.point_m.x(), 5.0);
}

TEST(EdgeSampler, RejectsBadSpacing) {
  EdgeSampler::Options options;
  options.spacing_m = 0.0;
  EXPECT_EQ(EdgeSampler::Create(options).status().code(), absl::StatusCode::kInvalidArgument);
  options.spacing_m = std::nan("");
  EXPECT_FALSE(options.Validate().ok());
}

}  // namespace
}  // namespace semedge::eval
