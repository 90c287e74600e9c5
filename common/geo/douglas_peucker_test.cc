#include "common/geo/douglas_peucker.h"

#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace semedge::geo {
namespace {

using Point = Eigen::Vector2d;

// Largest distance of any input point from the simplified polyline (or ring).
double LargestDeviation(const std::vector<Point>& input, const std::vector<Point>& simple, bool ring) {
  double worst = 0.0;
  const size_t segments = ring ? simple.size() : simple.size() - 1;
  for (const Point& p : input) {
    double best = INFINITY;
    for (size_t i = 0; i < segments; ++i) {
      best = std::min(best, PointToSegmentDistance(p, simple[i], simple[(i + 1) % simple.size()]));
    }
    worst = std::max(worst, best);
  }
  return worst;
}

TEST(PointToSegmentDistance, InsideBeyondEndsAndDegenerate) {
  EXPECT_DOUBLE_EQ(PointToSegmentDistance({1, 2}, {0, 0}, {4, 0}), 2.0);
  EXPECT_DOUBLE_EQ(PointToSegmentDistance({7, 4}, {0, 0}, {4, 0}), 5.0);
  EXPECT_DOUBLE_EQ(PointToSegmentDistance({-3, -4}, {0, 0}, {4, 0}), 5.0);
  EXPECT_DOUBLE_EQ(PointToSegmentDistance({3, 4}, {0, 0}, {0, 0}), 5.0);
}

TEST(SimplifyPolyline, CollinearPointsReduceToTheEnds) {
  std::vector<Point> line;
  for (int i = 0; i <= 20; ++i) line.emplace_back(i * 0.5, 2.0 + i * 0.25);
  const std::vector<Point> simple = SimplifyPolyline(line, 0.01);
  ASSERT_EQ(simple.size(), 2u);
  EXPECT_EQ(simple.front(), line.front());
  EXPECT_EQ(simple.back(), line.back());
}

TEST(SimplifyPolyline, KeepsTheCornerOfAnL) {
  std::vector<Point> l;
  for (int i = 0; i <= 10; ++i) l.emplace_back(i, 0);
  for (int i = 1; i <= 10; ++i) l.emplace_back(10, i);
  const std::vector<Point> simple = SimplifyPolyline(l, 0.5);
  ASSERT_EQ(simple.size(), 3u);
  EXPECT_EQ(simple[1], Point(10, 0));
}

TEST(SimplifyPolyline, EveryDroppedPointWithinEpsilonAndFewerPoints) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> noise(0.0, 0.3);
  std::vector<Point> curve;
  for (int i = 0; i < 400; ++i) {
    const double t = i * 0.02;
    curve.emplace_back(100 * std::cos(t) + noise(rng), 60 * std::sin(t) + noise(rng));
  }
  for (double epsilon : {0.5, 1.0, 3.0}) {
    const std::vector<Point> simple = SimplifyPolyline(curve, epsilon);
    EXPECT_LE(LargestDeviation(curve, simple, false), epsilon + 1e-12) << epsilon;
    EXPECT_LT(simple.size(), curve.size() / 2) << epsilon;
  }
}

TEST(SimplifyPolyline, ShortInputUnchanged) {
  const std::vector<Point> two = {{0, 0}, {1, 1}};
  EXPECT_EQ(SimplifyPolyline(two, 5.0), two);
  EXPECT_TRUE(SimplifyPolyline({}, 1.0).empty());
}

TEST(SimplifyRing, DenseSquareGivesItsFourCorners) {
  std::vector<Point> ring;
  for (int i = 0; i < 10; ++i) ring.emplace_back(10 - i, 0);   // top, leftwards
  for (int i = 0; i < 10; ++i) ring.emplace_back(0, i);        // left, downwards
  for (int i = 0; i < 10; ++i) ring.emplace_back(i, 10);       // bottom, rightwards
  for (int i = 0; i < 10; ++i) ring.emplace_back(10, 10 - i);  // right, upwards
  const std::vector<Point> simple = SimplifyRing(ring, 0.1);
  ASSERT_EQ(simple.size(), 4u);
  for (const Point& corner : {Point(0, 0), Point(10, 0), Point(0, 10), Point(10, 10)}) {
    EXPECT_NE(std::find(simple.begin(), simple.end(), corner), simple.end()) << corner.transpose();
  }
  // The orientation is kept: the same signed area as the input.
  double area = 0.0;
  for (size_t i = 0; i < simple.size(); ++i) {
    const Point& a = simple[i];
    const Point& b = simple[(i + 1) % simple.size()];
    area += a.x() * b.y() - b.x() * a.y();
  }
  EXPECT_DOUBLE_EQ(area / 2, -100.0);
}

TEST(SimplifyRing, CircleWithinEpsilon) {
  std::vector<Point> ring;
  for (int i = 0; i < 360; ++i) ring.emplace_back(50 * std::cos(-i * M_PI / 180), 50 * std::sin(-i * M_PI / 180));
  const std::vector<Point> simple = SimplifyRing(ring, 0.5);
  EXPECT_LE(LargestDeviation(ring, simple, true), 0.5 + 1e-12);
  EXPECT_GE(simple.size(), 8u);
  EXPECT_LE(simple.size(), 40u);
}

TEST(SimplifyRing, SliverKeepsThreePoints) {
  // The crack outline of a one pixel high, 30 pixel long line.
  std::vector<Point> ring;
  for (int i = 0; i < 30; ++i) ring.emplace_back(29.5 - i, 0);
  ring.emplace_back(0, 0.5);
  for (int i = 0; i < 30; ++i) ring.emplace_back(0.5 + i, 1);
  ring.emplace_back(30, 0.5);
  const std::vector<Point> simple = SimplifyRing(ring, 0.7);
  ASSERT_EQ(simple.size(), 3u);
  EXPECT_LE(LargestDeviation(ring, simple, true), 0.7);
}

}  // namespace
}  // namespace semedge::geo
