#include "tools/eval/metrics/segment_index.h"

#include <cmath>
#include <limits>
#include <random>

#include <gtest/gtest.h>

namespace semedge::eval {
namespace {

double BruteForceDistance(const std::vector<SegmentIndex::Segment>& segments,
                          const Eigen::Vector2d& p,
                          int class_id) {
  double best = std::numeric_limits<double>::infinity();
  for (const SegmentIndex::Segment& segment : segments) {
    if (segment.class_id != class_id) continue;
    const Eigen::Vector2d a = segment.a_m.head<2>();
    const Eigen::Vector2d d = segment.b_m.head<2>() - a;
    const double t = std::clamp((p - a).dot(d) / d.squaredNorm(), 0.0, 1.0);
    best = std::min(best, (a + t * d - p).norm());
  }
  return best;
}

TEST(SegmentIndex, AgreesWithBruteForce) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> coordinate(-20.0, 20.0);
  std::uniform_real_distribution<double> step(-1.5, 1.5);
  std::vector<SegmentIndex::Segment> segments;
  for (int i = 0; i < 300; ++i) {
    const Eigen::Vector3d a(coordinate(rng), coordinate(rng), 0.0);
    const Eigen::Vector3d b = a + Eigen::Vector3d(step(rng), step(rng), 0.0);
    segments.push_back({a, b, i % 2});
  }
  const SegmentIndex index(segments, 2, 1.0);
  ASSERT_EQ(index.size(), segments.size());
  int found = 0;
  for (int q = 0; q < 2000; ++q) {
    const Eigen::Vector3d p(coordinate(rng), coordinate(rng), 0.0);
    const int class_id = q % 2;
    const double expected = BruteForceDistance(segments, p.head<2>(), class_id);
    const SegmentIndex::Nearest nearest = index.FindNearest(p, class_id, 1.3);
    ASSERT_EQ(nearest.found, expected <= 1.3) << q;
    if (!nearest.found) continue;
    ++found;
    EXPECT_NEAR(nearest.horizontal_m, expected, 1e-12);
    EXPECT_EQ(segments[static_cast<size_t>(nearest.segment)].class_id, class_id);
    EXPECT_NEAR((nearest.foot_m.head<2>() - p.head<2>()).norm(), expected, 1e-12);
  }
  EXPECT_GT(found, 500);
}

TEST(SegmentIndex, InterpolatesHeightAndGivesTheNormal) {
  const SegmentIndex index({{{0, 0, 0}, {10, 0, 2}, 0}}, 1, 2.0);
  const SegmentIndex::Nearest nearest = index.FindNearest({5, 0.5, 3}, 0, 2.0);
  ASSERT_TRUE(nearest.found);
  EXPECT_DOUBLE_EQ(nearest.horizontal_m, 0.5);
  EXPECT_NEAR(nearest.foot_m.z(), 1.0, 1e-12);
  EXPECT_NEAR(nearest.normal.y(), 1.0, 1e-12);
  EXPECT_FALSE(index.FindNearest({5, 0.5, 3}, 0, 0.4).found);
  EXPECT_TRUE(index.FindNearest({5, 0.5, 3}, 0, 0.5).found);  // inclusive
  EXPECT_FALSE(index.FindNearest({5, 0.5, 3}, 1, 2.0).found);  // unknown class
}

TEST(SegmentIndex, SegmentsOfEdgesSplitsLongSegmentsAndCloses) {
  const std::vector<Edge> edges = {
      {"a", false, {{0, 0, 0}, {5, 0, 0}}, 0},
      {"b", true, {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}}, 0},
  };
  const std::vector<SegmentIndex::Segment> segments = SegmentsOfEdges(edges, {0, 1}, 2.0);
  ASSERT_EQ(segments.size(), 3u + 3u);
  EXPECT_NEAR(segments[0].b_m.x(), 5.0 / 3.0, 1e-12);
  EXPECT_EQ(segments[3].class_id, 1);
  EXPECT_NEAR((segments[5].b_m - Eigen::Vector3d::Zero()).norm(), 0.0, 1e-12);
}

}  // namespace
}  // namespace semedge::eval
