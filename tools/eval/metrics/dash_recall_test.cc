#include "tools/eval/metrics/dash_recall.h"

#include <cmath>

#include <gtest/gtest.h>

namespace semedge::eval {
namespace {

// A closed rectangle along x: [x0, x1] x [y - 0.06, y + 0.06], a 12 cm wide dash.
Edge Rectangle(double x0, double x1, double y, const std::string& edge_class = "lane_marking") {
  Edge edge;
  edge.edge_class = edge_class;
  edge.closed = true;
  edge.points = {{x0, y - 0.06, 0.0}, {x1, y - 0.06, 0.0}, {x1, y + 0.06, 0.0}, {x0, y + 0.06, 0.0}};
  return edge;
}

// Dashes 3 m long every 9 m along y = 0, from x = 0.
std::vector<Edge> DashedLine(int count) {
  std::vector<Edge> dashes;
  for (int i = 0; i < count; ++i) dashes.push_back(Rectangle(9.0 * i, 9.0 * i + 3.0, 0.0));
  return dashes;
}

TEST(DashesFoundTest, CountsSeparateMergedAndMissedDashes) {
  const std::vector<Edge> truth = DashedLine(5);
  std::vector<Edge> map;
  map.push_back(Rectangle(0.05, 3.02, 0.0));     // dash 0, alone
  map.push_back(Rectangle(8.9, 3.1 + 18.0, 0.0));  // dashes 1 and 2 fused into one outline
  map.push_back(Rectangle(36.0, 39.0, 0.0));     // dash 4; dash 3 is missing
  absl::StatusOr<DashRecall> recall = DashesFound(truth, map, Coverage::Everywhere(), {});
  ASSERT_TRUE(recall.ok()) << recall.status();
  EXPECT_EQ(recall->seen, 5);
  EXPECT_EQ(recall->separate, 2);
  EXPECT_EQ(recall->merged, 2);
  EXPECT_EQ(recall->missed, 1);
  EXPECT_DOUBLE_EQ(recall->recall(), 0.4);
}

TEST(DashesFoundTest, ForgivesAnOffsetWithinTheTolerance) {
  const std::vector<Edge> truth = DashedLine(1);
  // 15 cm beside the truth: the centre lies 9 cm outside the 12 cm wide outline.
  const std::vector<Edge> map = {Rectangle(0.0, 3.0, 0.15)};
  DashRecallOptions strict;
  strict.tolerance_m = 0.05;
  absl::StatusOr<DashRecall> with_strict = DashesFound(truth, map, Coverage::Everywhere(), strict);
  ASSERT_TRUE(with_strict.ok()) << with_strict.status();
  EXPECT_EQ(with_strict->missed, 1);
  absl::StatusOr<DashRecall> with_default = DashesFound(truth, map, Coverage::Everywhere(), {});
  ASSERT_TRUE(with_default.ok()) << with_default.status();
  EXPECT_EQ(with_default->separate, 1);
}

TEST(DashesFoundTest, AnOutlineThatAlsoHoldsAnUnseenDashMergesIt) {
  const std::vector<Edge> truth = DashedLine(2);
  const std::vector<Edge> map = {Rectangle(0.0, 12.0, 0.0)};
  // Only the first dash is inside the coverage.
  absl::StatusOr<Coverage> seen = Coverage::FromDisks({Eigen::Vector2d(1.5, 0.0)}, 3.0);
  ASSERT_TRUE(seen.ok()) << seen.status();
  absl::StatusOr<DashRecall> recall = DashesFound(truth, map, *seen, {});
  ASSERT_TRUE(recall.ok()) << recall.status();
  EXPECT_EQ(recall->seen, 1);
  EXPECT_EQ(recall->merged, 1);
}

TEST(DashesFoundTest, AnOutlineOfItsOwnCountsThoughAFusedOneHoldsItToo) {
  const std::vector<Edge> truth = DashedLine(2);
  // Dash 0 has an outline of its own and lies in one fused with dash 1 (overlapping outlines
  // of two tiles' margins, say); dash 1 has only the fused one.
  const std::vector<Edge> map = {Rectangle(0.0, 3.0, 0.0), Rectangle(0.0, 12.0, 0.0)};
  absl::StatusOr<DashRecall> recall = DashesFound(truth, map, Coverage::Everywhere(), {});
  ASSERT_TRUE(recall.ok()) << recall.status();
  EXPECT_EQ(recall->separate, 1);
  EXPECT_EQ(recall->merged, 1);
}

TEST(DashesFoundTest, ADashPartlyOutsideTheCoverageIsNotSeen) {
  const std::vector<Edge> truth = DashedLine(1);
  // Covers the dash's first metre and a half only.
  absl::StatusOr<Coverage> seen = Coverage::FromDisks({Eigen::Vector2d(0.0, 0.0)}, 1.5);
  ASSERT_TRUE(seen.ok()) << seen.status();
  ASSERT_TRUE(seen->Contains({0.0, 0.0}));
  ASSERT_FALSE(seen->Contains({3.0, 0.06}));
  absl::StatusOr<DashRecall> recall = DashesFound(truth, {Rectangle(0.0, 3.0, 0.0)}, *seen, {});
  ASSERT_TRUE(recall.ok()) << recall.status();
  EXPECT_EQ(recall->seen, 0);
}

TEST(DashesFoundTest, OnlyClosedOutlinesOfTheMarkingClassHoldDashes) {
  const std::vector<Edge> truth = DashedLine(1);
  Edge open = Rectangle(0.0, 3.0, 0.0);
  open.closed = false;
  const std::vector<Edge> map = {open, Rectangle(0.0, 3.0, 0.0, "drivable_area")};
  absl::StatusOr<DashRecall> recall = DashesFound(truth, map, Coverage::Everywhere(), {});
  ASSERT_TRUE(recall.ok()) << recall.status();
  EXPECT_EQ(recall->missed, 1);
}

TEST(DashesFoundTest, NoDashSeenGivesNoRecall) {
  absl::StatusOr<DashRecall> recall = DashesFound({}, {Rectangle(0.0, 3.0, 0.0)}, Coverage::Everywhere(), {});
  ASSERT_TRUE(recall.ok()) << recall.status();
  EXPECT_EQ(recall->seen, 0);
  EXPECT_TRUE(std::isnan(recall->recall()));
}

TEST(DashesFoundTest, RejectsBadInputNamingTheField) {
  std::vector<Edge> truth = DashedLine(3);
  truth[1].closed = false;
  absl::StatusOr<DashRecall> recall = DashesFound(truth, {}, Coverage::Everywhere(), {});
  EXPECT_EQ(recall.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(recall.status().message(), "dashes[1]: not closed");

  truth = DashedLine(1);
  truth[0].points.resize(2);
  recall = DashesFound(truth, {}, Coverage::Everywhere(), {});
  EXPECT_EQ(recall.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(recall.status().message(), "dashes[0].points: 2 points, need 3");

  truth = DashedLine(2);
  truth[1].points[0].y() = INFINITY;
  recall = DashesFound(truth, {}, Coverage::Everywhere(), {});
  EXPECT_EQ(recall.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(recall.status().message(), "dashes[1].points[0]: not finite");

  std::vector<Edge> map = {Rectangle(0.0, 3.0, 0.0)};
  map[0].points[2].x() = NAN;
  recall = DashesFound(DashedLine(1), map, Coverage::Everywhere(), {});
  EXPECT_EQ(recall.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(recall.status().message(), "reconstructed[0].points[2]: not finite");

  DashRecallOptions options;
  options.tolerance_m = -1.0;
  recall = DashesFound(DashedLine(1), {}, Coverage::Everywhere(), options);
  EXPECT_EQ(recall.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(recall.status().message(), "tolerance_m: -1, need [0, 10]");
  options.tolerance_m = NAN;
  recall = DashesFound(DashedLine(1), {}, Coverage::Everywhere(), options);
  EXPECT_EQ(recall.status().message(), "tolerance_m: nan, need [0, 10]");
  options = DashRecallOptions();
  options.marking_class.clear();
  recall = DashesFound(DashedLine(1), {}, Coverage::Everywhere(), options);
  EXPECT_EQ(recall.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(recall.status().message(), "marking_class: empty");
}

}  // namespace
}  // namespace semedge::eval
