#include "clients/vehicle_sim/world/geometry.h"

#include <cmath>

#include <gtest/gtest.h>

namespace semedge::vehicle_sim {
namespace {

TEST(ReferenceLine, FramePointProjectsBack) {
  const ReferenceLine line(DensifyPolyline(
      RoundCorners({{0, 0}, {50, 0}, {50, 50}}, /*radius_m=*/15.0, 0.05), 1.0));
  for (double s = 1.0; s < line.length_m() - 1.0; s += 3.7) {
    for (double t : {-4.0, -1.0, 0.5, 3.0}) {
      const ReferenceLine::Projection proj = line.Project(line.FramePoint(s, t));
      EXPECT_NEAR(proj.t_m, t, 0.02) << "s=" << s;
      EXPECT_NEAR(proj.s_m, s, 0.3) << "t=" << t;
    }
  }
}

TEST(RoundCorners, ArcHasRequestedRadius) {
  const Polyline2 rounded = RoundCorners({{0, 0}, {100, 0}, {100, 100}}, 20.0, 0.02);
  // Arc centre at (80, 20): all arc points lie 20 m from it.
  int on_arc = 0;
  for (const Eigen::Vector2d& p : rounded) {
    if (p.x() > 80.0 + 1e-6 && p.y() < 20.0 - 1e-6) {
      EXPECT_NEAR((p - Eigen::Vector2d(80, 20)).norm(), 20.0, 1e-9);
      ++on_arc;
    }
  }
  EXPECT_GT(on_arc, 10);
}

TEST(TriangulateRing, CoversConcaveArea) {
  const Polyline2 ring = {{0, 0}, {10, 0}, {10, 10}, {5, 4}, {0, 10}};
  double area = 0.0;
  for (const auto& tri : TriangulateRing(ring)) {
    area += SignedArea({ring[tri[0]], ring[tri[1]], ring[tri[2]]});
  }
  EXPECT_NEAR(area, SignedArea(ring), 1e-9);
}

TEST(PointInRing, InsideAndOutside) {
  const Polyline2 square = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  EXPECT_TRUE(PointInRing({0.5, 0.5}, square));
  EXPECT_FALSE(PointInRing({1.5, 0.5}, square));
  EXPECT_NEAR(DistanceToPolyline({1.5, 0.5}, square, true), 0.5, 1e-12);
}

}  // namespace
}  // namespace semedge::vehicle_sim
