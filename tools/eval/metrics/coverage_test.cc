#include "tools/eval/metrics/coverage.h"

#include <cmath>

#include <gtest/gtest.h>

namespace semedge::eval {
namespace {

TEST(Coverage, DiskCoversCellsWhoseCentreIsWithinTheRadius) {
  const Coverage coverage = *Coverage::FromDisks({{0.0, 0.0}}, 5.0);
  EXPECT_TRUE(coverage.Contains({0.0, 0.0}));
  EXPECT_TRUE(coverage.Contains({4.6, 0.1}));
  EXPECT_TRUE(coverage.Contains({-3.4, -3.4}));
  EXPECT_FALSE(coverage.Contains({5.6, 0.0}));
  EXPECT_FALSE(coverage.Contains({3.8, 3.8}));
  EXPECT_NEAR(coverage.AreaM2(), M_PI * 25.0, 0.03 * M_PI * 25.0);
}

TEST(Coverage, DisksAcrossBlockBordersAndNegativeCoordinates) {
  // Cells are 0.5 m, blocks 32 m: these disks straddle block borders on both sides of zero.
  const Coverage coverage = *Coverage::FromDisks({{-32.0, -32.0}, {64.1, -0.2}}, 3.0);
  EXPECT_TRUE(coverage.Contains({-32.0, -32.0}));
  EXPECT_TRUE(coverage.Contains({-29.3, -32.0}));
  EXPECT_TRUE(coverage.Contains({-34.0, -33.9}));
  EXPECT_TRUE(coverage.Contains({61.6, 1.0}));
  EXPECT_TRUE(coverage.Contains({66.3, -1.8}));
  EXPECT_FALSE(coverage.Contains({0.0, 0.0}));
  EXPECT_FALSE(coverage.Contains({-32.0, -35.6}));
  EXPECT_NEAR(coverage.AreaM2(), 2.0 * M_PI * 9.0, 0.05 * 2.0 * M_PI * 9.0);
}

TEST(Coverage, TinyDiskStillCoversItsCell) {
  const Coverage coverage = *Coverage::FromDisks({{10.1, 10.1}}, 0.01);
  EXPECT_TRUE(coverage.Contains({10.2, 10.3}));
  EXPECT_EQ(coverage.NumCells(), 1);
}

TEST(Coverage, PolygonCoversItsInterior) {
  const Coverage square = *Coverage::FromPolygons({{{0, 0}, {10, 0}, {10, 10}, {0, 10}}});
  EXPECT_TRUE(square.Contains({5, 5}));
  EXPECT_TRUE(square.Contains({0.1, 9.9}));
  EXPECT_FALSE(square.Contains({10.2, 5}));
  EXPECT_FALSE(square.Contains({-0.2, 5}));
  EXPECT_DOUBLE_EQ(square.AreaM2(), 100.0);
}

TEST(Coverage, ConcavePolygonLeavesTheNotchOut) {
  // An L: the square [0, 20]^2 without [10, 20]^2.
  const Coverage l_shape =
      *Coverage::FromPolygons({{{0, 0}, {20, 0}, {20, 10}, {10, 10}, {10, 20}, {0, 20}}});
  EXPECT_TRUE(l_shape.Contains({15, 5}));
  EXPECT_TRUE(l_shape.Contains({5, 15}));
  EXPECT_FALSE(l_shape.Contains({15, 15}));
  EXPECT_DOUBLE_EQ(l_shape.AreaM2(), 300.0);
}

TEST(Coverage, UnionOfShapes) {
  Coverage coverage = *Coverage::Empty(0.25);
  ASSERT_TRUE(coverage.AddPolygon({{0, 0}, {4, 0}, {4, 4}, {0, 4}}).ok());
  ASSERT_TRUE(coverage.AddPolygon({{2, 2}, {6, 2}, {6, 6}, {2, 6}}).ok());
  ASSERT_TRUE(coverage.AddDisks({{100, 100}}, 1.0).ok());
  EXPECT_DOUBLE_EQ(coverage.AreaM2(), 16.0 + 16.0 - 4.0 + 52 * 0.0625);
  EXPECT_TRUE(coverage.Contains({5, 5}));
  EXPECT_TRUE(coverage.Contains({100.5, 100.5}));
  EXPECT_FALSE(coverage.Contains({5, 1}));
}

TEST(Coverage, EverywhereAndEmpty) {
  EXPECT_TRUE(Coverage::Everywhere().Contains({1e6, -1e6}));
  EXPECT_TRUE(std::isinf(Coverage::Everywhere().AreaM2()));
  const Coverage empty = *Coverage::Empty();
  EXPECT_FALSE(empty.Contains({0, 0}));
  EXPECT_EQ(empty.AreaM2(), 0.0);
  EXPECT_FALSE(empty.Contains({std::nan(""), 0}));
}

TEST(Coverage, RejectsBadInput) {
  EXPECT_EQ(Coverage::FromDisks({{0, 0}}, 0.0).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Coverage::FromDisks({{0, std::nan("")}}, 1.0).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Coverage::FromDisks({{0, 0}}, 1.0, 0.0).status().code(),
            absl::StatusCode::kInvalidArgument);
  const absl::Status two_vertices = Coverage::FromPolygons({{{0, 0}, {1, 1}}}).status();
  EXPECT_EQ(two_vertices.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(two_vertices.message(), "rings[0]: 2 vertices, need 3");
  EXPECT_EQ(Coverage::FromPolygons({{{0, 0}, {1e6, 0}, {1e6, 1e6}}}).status().code(),
            absl::StatusCode::kResourceExhausted);
}

}  // namespace
}  // namespace semedge::eval
