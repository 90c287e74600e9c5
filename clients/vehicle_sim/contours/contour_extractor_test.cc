#include "clients/vehicle_sim/contours/contour_extractor.h"

#include <algorithm>
#include <cmath>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "common/geo/douglas_peucker.h"
#include "clients/vehicle_sim/sensors/label_renderer.h"

namespace semedge::vehicle_sim {
namespace {

using Point = Eigen::Vector2d;

constexpr uint8_t kDrivable = static_cast<uint8_t>(LabelClass::kDrivable);
constexpr uint8_t kMarking = static_cast<uint8_t>(LabelClass::kLaneMarking);
constexpr uint8_t kVehicle = static_cast<uint8_t>(LabelClass::kVehicle);
constexpr uint8_t kCrosswalk = static_cast<uint8_t>(LabelClass::kCrosswalk);

cv::Mat Blank(int width = 320, int height = 200) { return cv::Mat::zeros(height, width, CV_8UC1); }

// Pixels [x0, x1) x [y0, y1) set to `label`.
void Fill(cv::Mat* image, int x0, int y0, int x1, int y1, uint8_t label) {
  (*image)(cv::Rect(x0, y0, x1 - x0, y1 - y0)).setTo(label);
}

ContourSet Extract(const cv::Mat& labels, ContourExtractor::Options options = ContourExtractor::Options()) {
  absl::StatusOr<ContourExtractor> extractor = ContourExtractor::Create(options);
  EXPECT_TRUE(extractor.ok()) << extractor.status();
  absl::StatusOr<ContourSet> set = extractor->Extract(labels);
  EXPECT_TRUE(set.ok()) << set.status();
  return *set;
}

std::vector<submap::Contour> OfClass(const ContourSet& set, submap::SemanticClass semantic_class) {
  std::vector<submap::Contour> result;
  for (const submap::Contour& c : set.contours) {
    if (c.semantic_class == semantic_class) result.push_back(c);
  }
  return result;
}

double SignedArea(const std::vector<Point>& ring) {
  double twice = 0.0;
  for (size_t i = 0; i < ring.size(); ++i) {
    const Point& a = ring[i];
    const Point& b = ring[(i + 1) % ring.size()];
    twice += a.x() * b.y() - b.x() * a.y();
  }
  return twice / 2;
}

bool Contains(const std::vector<Point>& points, const Point& p) {
  return std::any_of(points.begin(), points.end(), [&](const Point& q) { return (q - p).norm() < 1e-9; });
}

TEST(ContourExtractor, RectangleGivesItsExactCornersCounterclockwise) {
  cv::Mat labels = Blank();
  Fill(&labels, 0, 0, 320, 200, kDrivable);
  Fill(&labels, 100, 60, 140, 70, kMarking);
  const ContourSet set = Extract(labels);
  const std::vector<submap::Contour> markings = OfClass(set, v1::SEMANTIC_CLASS_LANE_MARKING);
  ASSERT_EQ(markings.size(), 1u) << set.BriefReport();
  const submap::Contour& rect = markings[0];
  EXPECT_TRUE(rect.closed);
  EXPECT_FALSE(rect.start_cut);
  EXPECT_FALSE(rect.end_cut);
  ASSERT_EQ(rect.points_px.size(), 4u);
  for (const Point& corner : {Point(100, 60), Point(140, 60), Point(140, 70), Point(100, 70)}) {
    EXPECT_TRUE(Contains(rect.points_px, corner)) << corner.transpose();
  }
  // Counterclockwise as displayed: negative shoelace area, equal to the pixel count.
  EXPECT_DOUBLE_EQ(SignedArea(rect.points_px), -400.0);
}

TEST(ContourExtractor, SegmentsBelowMinimumAreaAreDropped) {
  cv::Mat labels = Blank();
  Fill(&labels, 10, 10, 15, 15, kMarking);    // 25 px
  Fill(&labels, 50, 50, 56, 56, kMarking);    // 36 px
  Fill(&labels, 100, 100, 101, 140, kMarking);  // a thin 40 px line, box area 40
  ContourExtractor::Options options;
  options.min_area_px = 30;
  const ContourSet set = Extract(labels, options);
  // Each blob is a lane-marking segment and, markings being paint on the road, a
  // drivable-area segment too.
  EXPECT_EQ(set.num_segments, 6);
  EXPECT_EQ(set.num_small_segments, 2);
  const std::vector<submap::Contour> markings = OfClass(set, v1::SEMANTIC_CLASS_LANE_MARKING);
  ASSERT_EQ(markings.size(), 2u);
  for (const submap::Contour& c : markings) EXPECT_TRUE(c.closed);
}

TEST(ContourExtractor, AreaIsThatInsideTheOuterContour) {
  // A 10 x 10 frame one pixel wide: 36 pixels, 100 inside its outer contour.
  cv::Mat labels = Blank();
  Fill(&labels, 20, 20, 30, 30, kMarking);
  Fill(&labels, 21, 21, 29, 29, 0);
  ContourExtractor::Options options;
  options.min_area_px = 90;
  const ContourSet set = Extract(labels, options);
  const std::vector<submap::Contour> markings = OfClass(set, v1::SEMANTIC_CLASS_LANE_MARKING);
  ASSERT_EQ(markings.size(), 1u);
  EXPECT_DOUBLE_EQ(SignedArea(markings[0].points_px), -100.0);
}

TEST(ContourExtractor, DiagonalNeighboursAreOneSegment) {
  cv::Mat labels = Blank();
  Fill(&labels, 40, 40, 50, 50, kMarking);
  Fill(&labels, 50, 50, 60, 60, kMarking);  // touches the first at corner (50, 50)
  const ContourSet set = Extract(labels);
  const std::vector<submap::Contour> markings = OfClass(set, v1::SEMANTIC_CLASS_LANE_MARKING);
  ASSERT_EQ(markings.size(), 1u);
  EXPECT_DOUBLE_EQ(SignedArea(markings[0].points_px), -200.0);
  EXPECT_TRUE(Contains(markings[0].points_px, Point(40, 40)));
  EXPECT_TRUE(Contains(markings[0].points_px, Point(60, 60)));
}

TEST(ContourExtractor, BorderPointsAreDroppedAndTheContourOpensThere) {
  cv::Mat labels = Blank();
  Fill(&labels, 0, 80, 60, 100, kMarking);  // touches the left border
  const ContourSet set = Extract(labels);
  const std::vector<submap::Contour> markings = OfClass(set, v1::SEMANTIC_CLASS_LANE_MARKING);
  ASSERT_EQ(markings.size(), 1u) << set.BriefReport();
  const submap::Contour& open = markings[0];
  EXPECT_FALSE(open.closed);
  EXPECT_TRUE(open.start_cut);
  EXPECT_TRUE(open.end_cut);
  // Per class (lane marking, and drivable area which includes it): the 20 edge
  // midpoints on the border and the two corners at their ends.
  EXPECT_EQ(set.num_points_dropped, 2 * 22);
  for (const Point& p : open.points_px) EXPECT_GT(p.x(), 0.0) << p.transpose();
  // The three real sides remain, with their corners: from the bottom-left along the
  // outline (counterclockwise) to the top-left.
  ASSERT_EQ(open.points_px.size(), 4u);
  EXPECT_EQ(open.points_px.front(), Point(0.5, 100));
  EXPECT_EQ(open.points_px[1], Point(60, 100));
  EXPECT_EQ(open.points_px[2], Point(60, 80));
  EXPECT_EQ(open.points_px.back(), Point(0.5, 80));
}

TEST(ContourExtractor, RowsAboveFirstRowAreNotUsed) {
  cv::Mat labels = Blank();
  Fill(&labels, 100, 40, 140, 90, kMarking);  // straddles row 60
  Fill(&labels, 200, 10, 220, 50, kMarking);  // wholly above it
  ContourExtractor::Options options;
  options.first_row_px = 60;
  const ContourSet set = Extract(labels, options);
  const std::vector<submap::Contour> markings = OfClass(set, v1::SEMANTIC_CLASS_LANE_MARKING);
  ASSERT_EQ(markings.size(), 1u) << set.BriefReport();
  EXPECT_FALSE(markings[0].closed);
  // Cut along row 60 as along the border; the rest keeps image coordinates.
  ASSERT_EQ(markings[0].points_px.size(), 4u);
  EXPECT_EQ(markings[0].points_px.front(), Point(100, 60.5));
  EXPECT_EQ(markings[0].points_px[1], Point(100, 90));
  EXPECT_EQ(markings[0].points_px[2], Point(140, 90));
  EXPECT_EQ(markings[0].points_px.back(), Point(140, 60.5));
}

// Contours extracted from the whole image, then kept below row 60, are those extracted
// from row 60 on: a rectangle across the row opens along it, one above it goes.
TEST(KeepBelowRow, CutsAsTheExtractorCutsAtItsFirstRow) {
  cv::Mat labels = Blank();
  Fill(&labels, 100, 40, 140, 90, kMarking);  // straddles row 60
  Fill(&labels, 200, 10, 220, 50, kMarking);  // wholly above it
  Fill(&labels, 20, 120, 60, 150, kMarking);  // wholly below it
  ContourExtractor::Options from_row;
  from_row.first_row_px = 60;
  const std::vector<submap::Contour> expected =
      OfClass(Extract(labels, from_row), v1::SEMANTIC_CLASS_LANE_MARKING);
  ContourSet whole = Extract(labels);
  whole.contours = KeepBelowRow(whole.contours, 60, from_row.min_open_length_px);
  const std::vector<submap::Contour> kept = OfClass(whole, v1::SEMANTIC_CLASS_LANE_MARKING);
  ASSERT_EQ(kept.size(), 2u);
  ASSERT_EQ(expected.size(), 2u);
  for (size_t i = 0; i < kept.size(); ++i) {
    EXPECT_EQ(kept[i].closed, expected[i].closed) << i;
    EXPECT_EQ(kept[i].start_cut, expected[i].start_cut) << i;
    EXPECT_EQ(kept[i].end_cut, expected[i].end_cut) << i;
    // The same outline; a ring may begin at another corner.
    ASSERT_EQ(kept[i].points_px.size(), expected[i].points_px.size()) << i;
    for (const Point& p : kept[i].points_px) EXPECT_TRUE(Contains(expected[i].points_px, p)) << p.transpose();
  }
  const auto open = std::find_if(kept.begin(), kept.end(), [](const submap::Contour& c) { return !c.closed; });
  ASSERT_NE(open, kept.end());
  EXPECT_EQ(open->points_px.front(), Point(100, 60.5));
  EXPECT_EQ(open->points_px.back(), Point(140, 60.5));
  EXPECT_EQ(std::count_if(kept.begin(), kept.end(), [](const submap::Contour& c) { return c.closed; }), 1);
}

// An open polyline that rises above the row and comes down again: two pieces, the new ends
// cut on the row, the old ends as they were; a piece shorter than the minimum goes.
TEST(KeepBelowRow, SplitsAnOpenPolylineWhereItCrossesTheRow) {
  submap::Contour line;
  line.semantic_class = v1::SEMANTIC_CLASS_DRIVABLE_AREA;
  line.start_cut = false;
  line.end_cut = false;
  line.points_px = {{10, 100}, {30, 40.5}, {50, 100}, {70, 100}, {71, 60}, {72, 100}};
  const std::vector<submap::Contour> kept = KeepBelowRow({line}, 60, 2.0);
  ASSERT_EQ(kept.size(), 3u);
  // 100 -> 40.5 crosses 60.5 at two thirds of the way down from 40.5.
  EXPECT_FALSE(kept[0].start_cut);
  EXPECT_TRUE(kept[0].end_cut);
  ASSERT_EQ(kept[0].points_px.size(), 2u);
  EXPECT_EQ(kept[0].points_px[0], Point(10, 100));
  EXPECT_NEAR(kept[0].points_px[1].x(), 10 + 20 * (100 - 60.5) / (100 - 40.5), 1e-12);
  EXPECT_EQ(kept[0].points_px[1].y(), 60.5);
  EXPECT_TRUE(kept[1].start_cut);
  EXPECT_TRUE(kept[1].end_cut);
  EXPECT_EQ(kept[1].points_px.front().y(), 60.5);
  EXPECT_EQ(kept[1].points_px.back().y(), 60.5);
  // Entry, (50, 100), (70, 100), exit: the spike to (71, 60) ends it, just above the row.
  ASSERT_EQ(kept[1].points_px.size(), 4u);
  EXPECT_EQ(kept[1].points_px[1], Point(50, 100));
  EXPECT_EQ(kept[1].points_px[2], Point(70, 100));
  EXPECT_TRUE(kept[2].start_cut);
  EXPECT_FALSE(kept[2].end_cut);
  EXPECT_EQ(kept[2].points_px.back(), Point(72, 100));
  for (const submap::Contour& c : kept) {
    EXPECT_FALSE(c.closed);
    EXPECT_EQ(c.semantic_class, v1::SEMANTIC_CLASS_DRIVABLE_AREA);
    for (const Point& p : c.points_px) EXPECT_GE(p.y(), 60.5) << p.transpose();
  }

  // A stub below the row shorter than the minimum length is dropped.
  submap::Contour stub;
  stub.points_px = {{10, 40}, {10, 61}, {11, 40}};  // about 1 px below the line
  EXPECT_TRUE(KeepBelowRow({stub}, 60, 2.0).empty());
  EXPECT_EQ(KeepBelowRow({stub}, 60, 0.5).size(), 1u);
}

TEST(ContourExtractor, OccluderSplitsTheContourAndNoKeptPointTouchesIt) {
  cv::Mat labels = Blank();
  Fill(&labels, 0, 0, 320, 200, kDrivable);
  Fill(&labels, 40, 90, 280, 100, kMarking);   // a long solid line
  Fill(&labels, 120, 60, 170, 130, kVehicle);  // a car standing over its middle
  const ContourSet set = Extract(labels);
  const std::vector<submap::Contour> markings = OfClass(set, v1::SEMANTIC_CLASS_LANE_MARKING);
  // Two segments, left and right of the car, each open where it meets the car.
  ASSERT_EQ(markings.size(), 2u) << set.BriefReport();
  for (const submap::Contour& c : markings) {
    EXPECT_FALSE(c.closed);
    EXPECT_TRUE(c.start_cut && c.end_cut);
    for (const Point& p : c.points_px) {
      EXPECT_TRUE(p.x() <= 118.5 || p.x() >= 171.5) << p.transpose();
    }
  }
  // The drivable area is cut around the car and along the image border.
  const std::vector<submap::Contour> drivable = OfClass(set, v1::SEMANTIC_CLASS_DRIVABLE_AREA);
  for (const submap::Contour& c : drivable) EXPECT_FALSE(c.closed);
}

TEST(ContourExtractor, DrivableAreaIncludesMarkings) {
  // A road (columns 100..219) with edge lines painted along its outer edges, inside the image.
  cv::Mat labels = Blank();
  Fill(&labels, 100, 20, 220, 180, kDrivable);
  Fill(&labels, 100, 20, 104, 180, kMarking);
  Fill(&labels, 216, 20, 220, 180, kMarking);
  Fill(&labels, 140, 100, 180, 110, kCrosswalk);
  const ContourSet set = Extract(labels);
  const std::vector<submap::Contour> drivable = OfClass(set, v1::SEMANTIC_CLASS_DRIVABLE_AREA);
  ASSERT_EQ(drivable.size(), 1u);
  EXPECT_TRUE(drivable[0].closed);
  EXPECT_DOUBLE_EQ(SignedArea(drivable[0].points_px), -120.0 * 160.0);
  EXPECT_EQ(OfClass(set, v1::SEMANTIC_CLASS_LANE_MARKING).size(), 2u);
  EXPECT_EQ(OfClass(set, v1::SEMANTIC_CLASS_CROSSWALK).size(), 1u);
}

TEST(ContourExtractor, SlantedEdgeIsUnbiasedAndWithinEpsilon) {
  // A half plane below the line y = 40 + 0.3 x, rasterized by pixel centres.
  cv::Mat labels = Blank(400, 300);
  auto line_y = [](double x) { return 40.0 + 0.3 * x; };
  for (int row = 0; row < labels.rows; ++row) {
    for (int col = 0; col < labels.cols; ++col) {
      if (row + 0.5 > line_y(col + 0.5)) labels.at<uint8_t>(row, col) = kDrivable;
    }
  }
  ContourExtractor::Options options;
  options.simplify_epsilon_px = 0.7;
  const ContourSet set = Extract(labels, options);
  const std::vector<submap::Contour> drivable = OfClass(set, v1::SEMANTIC_CLASS_DRIVABLE_AREA);
  ASSERT_EQ(drivable.size(), 1u) << set.BriefReport();
  const submap::Contour& edge = drivable[0];
  EXPECT_FALSE(edge.closed);
  // Perpendicular signed offsets of the kept points from the true line.
  const double norm = std::hypot(0.3, 1.0);
  double sum = 0.0;
  for (const Point& p : edge.points_px) {
    const double offset = (p.y() - line_y(p.x())) / norm;
    EXPECT_LT(std::abs(offset), 0.5) << p.transpose();
    sum += offset;
  }
  ASSERT_GE(edge.points_px.size(), 2u);
  EXPECT_LT(std::abs(sum / edge.points_px.size()), 0.25);
  // A long straight edge needs few points.
  EXPECT_LE(edge.points_px.size(), 12u);
}

TEST(ContourExtractor, ClassesComeInTheDocumentedOrder) {
  cv::Mat labels = Blank();
  Fill(&labels, 10, 10, 300, 190, kDrivable);
  Fill(&labels, 20, 20, 40, 40, kCrosswalk);
  Fill(&labels, 60, 20, 80, 40, kMarking);
  const ContourSet set = Extract(labels);
  ASSERT_EQ(set.contours.size(), 3u);
  EXPECT_EQ(set.contours[0].semantic_class, v1::SEMANTIC_CLASS_LANE_MARKING);
  EXPECT_EQ(set.contours[1].semantic_class, v1::SEMANTIC_CLASS_DRIVABLE_AREA);
  EXPECT_EQ(set.contours[2].semantic_class, v1::SEMANTIC_CLASS_CROSSWALK);
}

TEST(ContourExtractor, BadInputAndOptionsAreRejected) {
  ContourExtractor::Options options;
  options.min_area_px = -1;
  EXPECT_EQ(ContourExtractor::Create(options).status().code(), absl::StatusCode::kInvalidArgument);
  options = ContourExtractor::Options();
  options.simplify_epsilon_px = NAN;
  EXPECT_EQ(ContourExtractor::Create(options).status().code(), absl::StatusCode::kInvalidArgument);
  absl::StatusOr<ContourExtractor> extractor = ContourExtractor::Create(ContourExtractor::Options());
  ASSERT_TRUE(extractor.ok());
  const absl::StatusOr<ContourSet> wrong_type = extractor->Extract(cv::Mat::zeros(10, 10, CV_32F));
  EXPECT_EQ(wrong_type.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(wrong_type.status().message().find("labels"), absl::string_view::npos);
}

}  // namespace
}  // namespace semedge::vehicle_sim
