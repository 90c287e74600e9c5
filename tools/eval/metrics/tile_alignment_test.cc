#include "tools/eval/metrics/tile_alignment.h"

#include <cmath>

#include <gtest/gtest.h>

#include "tools/eval/metrics/edge_sampler.h"

namespace semedge::eval {
namespace {

constexpr double kDegToRad = M_PI / 180.0;

// Five lines along x and five along y, 20 m apart, over [10, 90]^2.
std::vector<Edge> Grid() {
  std::vector<Edge> edges;
  for (int i = 0; i < 5; ++i) {
    const double c = 10.0 + 20.0 * i;
    edges.push_back({"lane_marking", false, {{10, c, 0}, {90, c, 0}}, 1});
    edges.push_back({"lane_marking", false, {{c, 10, 0}, {c, 90, 0}}, 1});
  }
  return edges;
}

std::vector<Eigen::Vector3d> SamplePoints(const std::vector<Edge>& edges,
                                          const Rigid2d& transform) {
  std::vector<Eigen::Vector3d> points;
  const EdgeSampler sampler = *EdgeSampler::Create({0.25});
  for (const EdgeSample& sample : sampler.SampleEdges(edges, Coverage::Everywhere())) {
    points.push_back(transform * sample.point_m);
  }
  return points;
}

TEST(Rigid2d, ComposesAndInverts) {
  const Rigid2d b_from_a{0.3, {1.0, -2.0}};
  const Eigen::Vector2d p(4.0, 5.0);
  EXPECT_LT(((b_from_a.Inverse() * b_from_a) * p - p).norm(), 1e-12);
  EXPECT_LT((b_from_a * (b_from_a * p) - (b_from_a * b_from_a) * p).norm(), 1e-12);
  const Eigen::Vector3d q = b_from_a * Eigen::Vector3d(4.0, 5.0, 7.0);
  EXPECT_DOUBLE_EQ(q.z(), 7.0);
}

TEST(Procrustes2d, RecoversAKnownTransform) {
  const Rigid2d b_from_a{-0.7, {12.0, 3.5}};
  std::vector<Eigen::Vector2d> a = {{0, 0}, {10, 0}, {3, 7}, {-4, 2}};
  std::vector<Eigen::Vector2d> b;
  for (const Eigen::Vector2d& p : a) b.push_back(b_from_a * p);
  const absl::StatusOr<Rigid2d> estimated = Procrustes2d(a, b);
  ASSERT_TRUE(estimated.ok());
  EXPECT_NEAR(estimated->yaw_rad, -0.7, 1e-12);
  EXPECT_LT((estimated->translation_m - b_from_a.translation_m).norm(), 1e-12);
  EXPECT_FALSE(Procrustes2d({}, {}).ok());
  EXPECT_FALSE(Procrustes2d(a, {b[0]}).ok());
}

TEST(TileAligner, PointToLineRemovesRotationAndShift) {
  const std::vector<Edge> gt = Grid();
  const SegmentIndex index(SegmentsOfEdges(gt, std::vector<int>(gt.size(), 0), 2.0), 1, 2.0);
  // Rotate by 0.5 deg about the centre of the grid, then shift by (1.2, -0.7) m.
  const Rigid2d about_centre{0.5 * kDegToRad, Eigen::Vector2d::Zero()};
  Rigid2d misaligned_from_gt = about_centre;
  misaligned_from_gt.translation_m = Eigen::Vector2d(50, 50) - about_centre.Rotation() *
                                         Eigen::Vector2d(50, 50) + Eigen::Vector2d(1.2, -0.7);
  const std::vector<Eigen::Vector3d> points = SamplePoints(gt, misaligned_from_gt);
  const TileAligner aligner(&index, TileAligner::Options());
  const TileAligner::Summary summary =
      aligner.Align(points, std::vector<int>(points.size(), 0));
  ASSERT_TRUE(summary.aligned) << summary.message;
  EXPECT_TRUE(summary.converged) << summary.message;
  EXPECT_LE(summary.iterations, 10);
  EXPECT_GT(summary.rms_before_m, 0.5);
  EXPECT_LT(summary.rms_after_m, 1e-6);
  const Rigid2d residual = summary.reference_from_input * misaligned_from_gt;
  EXPECT_NEAR(residual.yaw_rad, 0.0, 1e-9);
  EXPECT_LT(residual.translation_m.norm(), 1e-6);
}

TEST(TileAligner, PointToPointConvergesToo) {
  const std::vector<Edge> gt = Grid();
  const SegmentIndex index(SegmentsOfEdges(gt, std::vector<int>(gt.size(), 0), 2.0), 1, 2.0);
  const Rigid2d misaligned_from_gt{0.2 * kDegToRad, {0.6, -0.4}};
  const std::vector<Eigen::Vector3d> points = SamplePoints(gt, misaligned_from_gt);
  TileAligner::Options options;
  options.point_to_line = false;
  options.max_iterations = 200;
  const TileAligner::Summary summary =
      TileAligner(&index, options).Align(points, std::vector<int>(points.size(), 0));
  ASSERT_TRUE(summary.aligned) << summary.message;
  EXPECT_LT(summary.rms_after_m, 1e-3) << summary.message;
}

TEST(TileAligner, StraightEdgeMovesOnlyAcrossItself) {
  const std::vector<Edge> gt = {{"curb", false, {{0, 0, 0}, {100, 0, 0}}, 1}};
  const SegmentIndex index(SegmentsOfEdges(gt, {0}, 2.0), 1, 2.0);
  // Shifted across by 0.5 m and along by 3 m (the slide is unobservable).
  const std::vector<Eigen::Vector3d> points =
      SamplePoints({{"curb", false, {{10, 0.5, 0}, {90, 0.5, 0}}, 1}}, Rigid2d{});
  const TileAligner::Summary summary =
      TileAligner(&index, TileAligner::Options()).Align(points, std::vector<int>(points.size(), 0));
  ASSERT_TRUE(summary.aligned);
  EXPECT_NEAR(summary.reference_from_input.translation_m.y(), -0.5, 1e-9);
  EXPECT_NEAR(summary.reference_from_input.translation_m.x(), 0.0, 1e-6);
  EXPECT_NEAR(summary.reference_from_input.yaw_rad, 0.0, 1e-9);
}

TEST(TileAligner, TooFewCorrespondencesLeaveTheTileUnaligned) {
  const std::vector<Edge> gt = Grid();
  const SegmentIndex index(SegmentsOfEdges(gt, std::vector<int>(gt.size(), 0), 2.0), 1, 2.0);
  const std::vector<Eigen::Vector3d> far_away = {{500, 500, 0}, {501, 500, 0}, {502, 500, 0}};
  const TileAligner::Summary summary =
      TileAligner(&index, TileAligner::Options()).Align(far_away, {0, 0, 0});
  EXPECT_FALSE(summary.aligned);
  EXPECT_EQ(summary.num_correspondences_before, 0);
  EXPECT_EQ(summary.reference_from_input.translation_m, Eigen::Vector2d::Zero());
  EXPECT_FALSE(summary.message.empty());
}

TEST(TileAligner, ValidatesOptions) {
  TileAligner::Options options;
  EXPECT_TRUE(options.Validate().ok());
  options.gate_m = 0.0;
  EXPECT_FALSE(options.Validate().ok());
  options = TileAligner::Options();
  options.min_correspondences = 2;
  EXPECT_FALSE(options.Validate().ok());
}

TEST(TileAlignedPointErrors, RemovesEachTilesOwnMotionAndKeepsTheShape) {
  // Two 100 m tiles, each estimate moved by its own rigid motion; one point of the second
  // tile also bent 0.3 m sideways, one point alone in a third tile.
  std::vector<Eigen::Vector2d> reference;
  std::vector<Eigen::Vector2d> estimate;
  const Rigid2d first{0.2, {3.0, -1.0}};
  const Rigid2d second{-0.1, {-2.0, 4.0}};
  for (int i = 0; i < 10; ++i) {
    reference.push_back({5.0 + 9.0 * i, 20.0 + (i % 3)});
    estimate.push_back(first * reference.back());
  }
  for (int i = 0; i < 10; ++i) {
    reference.push_back({105.0 + 9.0 * i, 50.0 - (i % 2)});
    estimate.push_back(second * Eigen::Vector2d(reference.back() + Eigen::Vector2d(0.0, i == 4 ? 0.3 : 0.0)));
  }
  reference.push_back({250.0, 10.0});
  estimate.push_back({251.0, 10.0});
  const absl::StatusOr<TileAlignedErrors> errors = TileAlignedPointErrors(reference, estimate, SquareTiles(100.0), 3);
  ASSERT_TRUE(errors.ok()) << errors.status();
  EXPECT_EQ(errors->num_tiles, 2);
  EXPECT_EQ(errors->num_points_left_out, 1);
  ASSERT_EQ(errors->errors_m.size(), 20u);
  for (int i = 0; i < 10; ++i) EXPECT_LT(errors->errors_m[i], 1e-9);
  // The bent point keeps most of its 0.3 m; the tile's fit spreads the rest over its points.
  EXPECT_GT(errors->errors_m[14], 0.2);
  EXPECT_LT(errors->errors_m[14], 0.3);
  EXPECT_LT(errors->errors_m[10], 0.05);
  // Per tile: the first is exact, the second holds the bent point.
  ASSERT_EQ(errors->tiles.size(), 2u);
  EXPECT_EQ(errors->tiles[0].tile, SquareTileId(0, 0));
  EXPECT_EQ(errors->tiles[0].num_points, 10);
  EXPECT_LT(errors->tiles[0].max_m, 1e-9);
  EXPECT_EQ(errors->tiles[1].tile, SquareTileId(1, 0));
  EXPECT_DOUBLE_EQ(errors->tiles[1].max_m, errors->errors_m[14]);
  double mean_m = 0.0;
  for (int i = 10; i < 20; ++i) mean_m += errors->errors_m[i] / 10.0;
  EXPECT_NEAR(errors->tiles[1].mean_m, mean_m, 1e-12);
  EXPECT_FALSE(TileAlignedPointErrors(reference, {}, SquareTiles(100.0), 3).ok());
  EXPECT_FALSE(TileAlignedPointErrors(reference, estimate, SquareTiles(100.0), 1).ok());
}

TEST(SquareTiles, PacksGridIndicesIncludingNegativeOnes) {
  const TileOfFn tile_of = SquareTiles(400.0);
  int32_t ix = 0;
  int32_t iy = 0;
  SquareTileIndices(tile_of({-0.5, 1200.0}), &ix, &iy);
  EXPECT_EQ(ix, -1);
  EXPECT_EQ(iy, 3);
  SquareTileIndices(tile_of({799.0, -400.0}), &ix, &iy);
  EXPECT_EQ(ix, 1);
  EXPECT_EQ(iy, -1);
  EXPECT_EQ(tile_of({1.0, 1.0}), tile_of({399.0, 399.0}));
  EXPECT_NE(tile_of({1.0, 1.0}), tile_of({401.0, 1.0}));
}

}  // namespace
}  // namespace semedge::eval
