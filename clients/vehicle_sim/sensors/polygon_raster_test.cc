#include "clients/vehicle_sim/sensors/polygon_raster.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace semedge::vehicle_sim {
namespace {

cv::Mat Blank(int width, int height) { return cv::Mat::zeros(height, width, CV_8UC1); }

Ring2 Rectangle(double x0, double y0, double x1, double y1) {
  return {{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}};
}

// True if the pixels set to `value` are exactly cols [c0, c1) x rows [r0, r1).
::testing::AssertionResult IsBlock(const cv::Mat& image, uint8_t value, int c0, int c1, int r0, int r1) {
  for (int row = 0; row < image.rows; ++row) {
    for (int col = 0; col < image.cols; ++col) {
      const bool inside = col >= c0 && col < c1 && row >= r0 && row < r1;
      if ((image.at<uint8_t>(row, col) == value) != inside) {
        return ::testing::AssertionFailure() << "pixel (" << col << ", " << row << ") is "
                                             << int{image.at<uint8_t>(row, col)};
      }
    }
  }
  return ::testing::AssertionSuccess();
}

// Even-odd crossing test of one point against several rings.
bool InsideEvenOdd(const std::vector<Ring2>& rings, const Eigen::Vector2d& p) {
  bool inside = false;
  for (const Ring2& ring : rings) {
    for (size_t i = 0, j = ring.size() - 1; i < ring.size(); j = i++) {
      const Eigen::Vector2d& a = ring[i];
      const Eigen::Vector2d& b = ring[j];
      if ((a.y() > p.y()) != (b.y() > p.y()) &&
          p.x() < a.x() + (p.y() - a.y()) * (b.x() - a.x()) / (b.y() - a.y())) {
        inside = !inside;
      }
    }
  }
  return inside;
}

TEST(FillRingsEvenOdd, RectangleOnPixelCentresIncludesTopLeftEdgesOnly) {
  cv::Mat image = Blank(12, 8);
  // Edges through pixel centres: x = 2.5 and 7.5, y = 1.5 and 4.5. Centres on the left
  // and top edges are inside, those on the right and bottom edges outside.
  FillRingsEvenOdd({Rectangle(2.5, 1.5, 7.5, 4.5)}, 3, &image);
  EXPECT_EQ(cv::countNonZero(image), 5 * 3);
  EXPECT_TRUE(IsBlock(image, 3, 2, 7, 1, 4));
}

TEST(FillRingsEvenOdd, RectangleBetweenPixelCentres) {
  cv::Mat image = Blank(12, 8);
  // Covers centres x in {2.5, ..., 5.5} and y in {1.5, 2.5}; orientation does not matter.
  Ring2 clockwise = Rectangle(2.2, 1.0, 5.9, 3.0);
  std::reverse(clockwise.begin(), clockwise.end());
  FillRingsEvenOdd({clockwise}, 1, &image);
  EXPECT_EQ(cv::countNonZero(image), 4 * 2);
  EXPECT_TRUE(IsBlock(image, 1, 2, 6, 1, 3));
}

TEST(FillRingsEvenOdd, RightTriangleCountsCentresStrictlyBelowHypotenuse) {
  cv::Mat image = Blank(20, 20);
  // Row r holds the centres with c + 0.5 < 10 - (r + 0.5), i.e. 9 - r of them for r < 9;
  // the centres on the hypotenuse (c + r = 9) lie on a right edge and stay out.
  FillRingsEvenOdd({{{0.0, 0.0}, {10.0, 0.0}, {0.0, 10.0}}}, 5, &image);
  EXPECT_EQ(cv::countNonZero(image), 45);
  for (int row = 0; row < 20; ++row) {
    for (int col = 0; col < 20; ++col) {
      ASSERT_EQ(image.at<uint8_t>(row, col) == 5, col + row < 9) << col << ", " << row;
    }
  }
}

TEST(FillRingsEvenOdd, GeneralTriangleMatchesPointInPolygon) {
  cv::Mat image = Blank(40, 30);
  const std::vector<Ring2> rings = {{{3.3, 2.1}, {36.7, 11.4}, {12.2, 27.9}}};
  FillRingsEvenOdd(rings, 9, &image);
  int expected = 0;
  for (int row = 0; row < image.rows; ++row) {
    for (int col = 0; col < image.cols; ++col) {
      const bool inside = InsideEvenOdd(rings, {col + 0.5, row + 0.5});
      expected += inside ? 1 : 0;
      ASSERT_EQ(image.at<uint8_t>(row, col) == 9, inside) << col << ", " << row;
    }
  }
  // Close to the triangle's area, 0.5 |(b - a) x (c - a)| = 389.5.
  EXPECT_NEAR(expected, 389.5, 15.0);
}

TEST(FillRingsEvenOdd, SharedEdgeIsClaimedOnce) {
  // A square split along a diagonal through pixel centres.
  const Ring2 lower = {{1.0, 1.0}, {9.0, 1.0}, {9.0, 9.0}};
  const Ring2 upper = {{1.0, 1.0}, {9.0, 9.0}, {1.0, 9.0}};
  cv::Mat a = Blank(10, 10);
  cv::Mat b = Blank(10, 10);
  FillRingsEvenOdd({lower}, 1, &a);
  FillRingsEvenOdd({upper}, 1, &b);
  EXPECT_EQ(cv::countNonZero(a & b), 0);
  cv::Mat both = a | b;
  EXPECT_TRUE(IsBlock(both, 1, 1, 9, 1, 9));
}

TEST(FillRingsEvenOdd, InnerRingIsAHoleAndOtherPixelsKeepTheirValue) {
  cv::Mat image(10, 10, CV_8UC1, cv::Scalar(7));
  FillRingsEvenOdd({Rectangle(1.0, 1.0, 9.0, 9.0), Rectangle(3.0, 3.0, 6.0, 6.0)}, 2, &image);
  for (int row = 0; row < 10; ++row) {
    for (int col = 0; col < 10; ++col) {
      const bool outer = col >= 1 && col < 9 && row >= 1 && row < 9;
      const bool hole = col >= 3 && col < 6 && row >= 3 && row < 6;
      ASSERT_EQ(image.at<uint8_t>(row, col), outer && !hole ? 2 : 7) << col << ", " << row;
    }
  }
}

TEST(FillRingsEvenOdd, RandomSelfIntersectingRingsMatchPointInPolygon) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> x(-20.0, 70.0);
  std::uniform_real_distribution<double> y(-15.0, 55.0);
  for (int trial = 0; trial < 50; ++trial) {
    std::vector<Ring2> rings(1 + trial % 3);
    for (Ring2& ring : rings) {
      ring.resize(3 + trial % 7);
      for (Eigen::Vector2d& p : ring) p = {x(rng), y(rng)};
    }
    cv::Mat image = Blank(50, 40);
    FillRingsEvenOdd(rings, 1, &image);
    for (int row = 0; row < image.rows; ++row) {
      for (int col = 0; col < image.cols; ++col) {
        ASSERT_EQ(image.at<uint8_t>(row, col) == 1, InsideEvenOdd(rings, {col + 0.5, row + 0.5}))
            << "trial " << trial << " pixel " << col << ", " << row;
      }
    }
  }
}

TEST(FillRingsEvenOdd, HandlesRingsBeyondTheImage) {
  cv::Mat image = Blank(16, 9);
  FillRingsEvenOdd({Rectangle(-1e12, -1e12, 1e12, 1e12)}, 4, &image);
  EXPECT_EQ(cv::countNonZero(image), 16 * 9);

  image = Blank(16, 9);
  FillRingsEvenOdd({Rectangle(20.0, 0.0, 30.0, 9.0), Rectangle(0.0, -5.0, 16.0, -1.0)}, 4, &image);
  EXPECT_EQ(cv::countNonZero(image), 0);

  // A thin sliver reaching far out on both sides still covers its rows exactly.
  image = Blank(16, 9);
  FillRingsEvenOdd({{{-1e9, 2.0}, {1e9, 2.0}, {1e9, 4.0}, {-1e9, 4.0}}}, 4, &image);
  EXPECT_TRUE(IsBlock(image, 4, 0, 16, 2, 4));

  // Degenerate rings draw nothing.
  image = Blank(16, 9);
  FillRingsEvenOdd({{}, {{1.0, 1.0}, {5.0, 5.0}}, Rectangle(1.0, 1.0, 5.0, 1.0)}, 4, &image);
  EXPECT_EQ(cv::countNonZero(image), 0);
}

TEST(ClipRingToHalfSpace, KeepsTheIntersection) {
  // A square in the x-z plane from z = -1 to z = 3, clipped to z >= 1.
  const Ring3 square = {{0.0, 0.0, -1.0}, {2.0, 0.0, -1.0}, {2.0, 0.0, 3.0}, {0.0, 0.0, 3.0}};
  const Ring3 clipped = ClipRingToHalfSpace(square, Eigen::Vector3d::UnitZ(), 1.0);
  ASSERT_EQ(clipped.size(), 4u);
  double area = 0.0;
  for (size_t i = 0; i < clipped.size(); ++i) {
    ASSERT_GE(clipped[i].z(), 1.0 - 1e-12);
    const Eigen::Vector3d& a = clipped[i];
    const Eigen::Vector3d& b = clipped[(i + 1) % clipped.size()];
    area += 0.5 * (a.x() * b.z() - b.x() * a.z());
  }
  EXPECT_NEAR(std::abs(area), 2.0 * 2.0, 1e-12);
  // Entirely inside: unchanged; entirely outside: empty.
  EXPECT_EQ(ClipRingToHalfSpace(square, Eigen::Vector3d::UnitZ(), -5.0), square);
  EXPECT_TRUE(ClipRingToHalfSpace(square, Eigen::Vector3d::UnitZ(), 5.0).empty());
  // The far side: -z >= -2 keeps z <= 2.
  for (const Eigen::Vector3d& p : ClipRingToHalfSpace(square, -Eigen::Vector3d::UnitZ(), -2.0)) {
    EXPECT_LE(p.z(), 2.0 + 1e-12);
  }
  EXPECT_TRUE(ClipRingToHalfSpace({}, Eigen::Vector3d::UnitZ(), 0.0).empty());
}

TEST(ClipRingToHalfSpace, ConcaveRingClipsToExactRasterArea) {
  // A U shape whose two arms cross the plane y = 5: the two pieces of y >= 5 stay joined
  // by edges along the plane, and the even-odd fill of the result is the exact intersection.
  const Ring3 u_shape = {{1.0, 1.0, 0.0}, {9.0, 1.0, 0.0}, {9.0, 7.0, 0.0}, {7.0, 7.0, 0.0},
                         {7.0, 3.0, 0.0}, {3.0, 3.0, 0.0}, {3.0, 7.0, 0.0}, {1.0, 7.0, 0.0}};
  const Ring3 clipped = ClipRingToHalfSpace(u_shape, Eigen::Vector3d::UnitY(), 5.0);
  Ring2 ring_px;
  for (const Eigen::Vector3d& p : clipped) ring_px.push_back(p.head<2>());
  cv::Mat image = Blank(10, 10);
  FillRingsEvenOdd({ring_px}, 1, &image);
  for (int row = 0; row < 10; ++row) {
    for (int col = 0; col < 10; ++col) {
      const bool in_u = col >= 1 && col < 9 && row >= 1 && row < 7 && !(col >= 3 && col < 7 && row >= 3);
      ASSERT_EQ(image.at<uint8_t>(row, col) == 1, in_u && row >= 5) << col << ", " << row;
    }
  }
}

}  // namespace
}  // namespace semedge::vehicle_sim
