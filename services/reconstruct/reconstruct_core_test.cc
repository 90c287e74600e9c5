#include "services/reconstruct/reconstruct_core.h"

#include <cmath>

#include <gtest/gtest.h>

#include "common/geo/douglas_peucker.h"
#include "services/merge/tile_frame.h"
#include "services/reconstruct/reconstruct_test_util.h"

namespace semedge::reconstruct {
namespace {

const geo::Wgs84 kOrigin{47.14, 9.52, 450.0};

// A dash of 3 m x 0.15 m on a gently sloped road, seen by two drives passing it.
struct DashScene {
  testing::PlaneScene scene;
  std::vector<submap::Submap> submaps;
  ReconstructRequest request;

  DashScene() {
    scene.plane = Eigen::Vector3d(0.2, 0.01, 0.015);
    scene.rectangles.push_back({{10.02, 1.62}, {13.02, 1.62}, {13.02, 1.77}, {10.02, 1.77}});
    for (int drive = 0; drive < 2; ++drive) {
      std::vector<Eigen::Vector2d> positions;
      for (double x = -16.0 + 0.7 * drive; x <= 24.0; x += 1.5) positions.emplace_back(x, -0.4 * drive);
      submaps.push_back(
          testing::MakeSubmap(scene, "drive" + std::to_string(drive), positions, 20.0, &request.tile_from_vehicle));
    }
    request.frame_origin = kOrigin;
    for (const submap::Submap& submap : submaps) request.submaps.push_back(&submap);
  }
};

double DistanceToRing(const Eigen::Vector2d& p, const std::vector<Eigen::Vector2d>& ring) {
  double best = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < ring.size(); ++i) {
    best = std::min(best, geo::PointToSegmentDistance(p, ring[i], ring[(i + 1) % ring.size()]));
  }
  return best;
}

double Length(const ReconstructedEdge& edge) {
  double length = 0.0;
  const size_t n = edge.points_in_tile.size();
  for (size_t i = 0; i + 1 < n; ++i) length += (edge.points_in_tile[i + 1] - edge.points_in_tile[i]).norm();
  if (edge.closed && n > 2) length += (edge.points_in_tile[0] - edge.points_in_tile[n - 1]).norm();
  return length;
}

TEST(ReconstructCore, RectangleCornersWithinTwoCentimetres) {
  DashScene dash;
  absl::StatusOr<ReconstructResult> result = ReconstructCore(ReconstructCore::Options()).Reconstruct(dash.request);
  ASSERT_TRUE(result.ok()) << result.status();
  std::cout << result->summary.BriefReport() << "\n";
  ASSERT_EQ(result->edges.size(), 1u);
  const ReconstructedEdge& edge = result->edges[0];
  EXPECT_EQ(edge.semantic_class, v1::SEMANTIC_CLASS_LANE_MARKING);
  EXPECT_EQ(edge.type, "dash");
  EXPECT_TRUE(edge.closed);
  EXPECT_GE(edge.observation_count, 6);
  EXPECT_EQ(edge.session_count, 2);
  EXPECT_LT(edge.residual_px, 1.0);
  EXPECT_GT(edge.confidence, 0.5);
  const std::vector<Eigen::Vector2d>& truth = dash.scene.rectangles[0];
  for (const Eigen::Vector2d& corner : truth) {
    double nearest = std::numeric_limits<double>::infinity();
    for (const Eigen::Vector3d& p : edge.points_in_tile) nearest = std::min(nearest, (p.head<2>() - corner).norm());
    EXPECT_LT(nearest, 0.02) << "corner " << corner.transpose();
  }
  for (const Eigen::Vector3d& p : edge.points_in_tile) {
    EXPECT_LT(DistanceToRing(p.head<2>(), truth), 0.02) << p.transpose();
    EXPECT_NEAR(p.z(), dash.scene.Height(p.head<2>()), 0.01);
  }
}

TEST(ReconstructCore, WithoutRefinementStillNearTheRectangle) {
  DashScene dash;
  ReconstructCore::Options options;
  options.refine = false;
  absl::StatusOr<ReconstructResult> result = ReconstructCore(options).Reconstruct(dash.request);
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_EQ(result->edges.size(), 1u);
  for (const Eigen::Vector3d& p : result->edges[0].points_in_tile) {
    EXPECT_LT(DistanceToRing(p.head<2>(), dash.scene.rectangles[0]), 0.05) << p.transpose();
  }
}

TEST(ReconstructCore, FalseBlobSeenOnceIsOutvoted) {
  DashScene dash;
  // One keyframe of one drive also reports a blob where the others see bare road.
  submap::Submap& submap = dash.submaps[0];
  submap::Contour blob;
  blob.semantic_class = v1::SEMANTIC_CLASS_LANE_MARKING;
  blob.closed = true;
  blob.points_px = {{600, 600}, {600, 640}, {660, 640}, {660, 600}};
  submap.keyframes[10].contours.push_back(blob);
  submap.keyframes[11].contours.push_back(blob);
  absl::StatusOr<ReconstructResult> result = ReconstructCore(ReconstructCore::Options()).Reconstruct(dash.request);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->edges.size(), 1u);
}

// The dash of DashScene seen by two drives only from 13.5 m and farther (they come back on
// the road beyond it, looking away): beyond Options::max_range_m, so only the far views
// (Options::far_range_m) can give it.
TEST(ReconstructCore, FarViewsFillWhatNoNearViewSaw) {
  DashScene dash;
  dash.submaps.clear();
  dash.request.submaps.clear();
  dash.request.tile_from_vehicle.clear();
  for (int drive = 0; drive < 2; ++drive) {
    std::vector<Eigen::Vector2d> positions;
    for (double x = -16.0 + 0.7 * drive; x <= -5.0; x += 1.5) positions.emplace_back(x, -0.4 * drive);
    for (double x = 14.0 + 0.7 * drive; x <= 24.0; x += 1.5) positions.emplace_back(x, -0.4 * drive);
    dash.submaps.push_back(testing::MakeSubmap(dash.scene, "drive" + std::to_string(drive), positions, 20.0,
                                               &dash.request.tile_from_vehicle));
  }
  for (const submap::Submap& submap : dash.submaps) dash.request.submaps.push_back(&submap);
  ReconstructCore::Options options;
  options.mesh.max_edge_m = 25.0;  // the ground mesh spans the gap between the two stretches
  options.far_range_m = 19.0;
  absl::StatusOr<ReconstructResult> result = ReconstructCore(options).Reconstruct(dash.request);
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_EQ(result->edges.size(), 1u);
  EXPECT_TRUE(result->edges[0].closed);
  for (const Eigen::Vector3d& p : result->edges[0].points_in_tile) {
    EXPECT_LT(DistanceToRing(p.head<2>(), dash.scene.rectangles[0]), 0.05) << p.transpose();
  }

  options.far_range_m = 0.0;
  result = ReconstructCore(options).Reconstruct(dash.request);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_TRUE(result->edges.empty());
}

// The dash scene reconstructed without a core, and clipped to the cores west and east of a
// meridian through (seam_x_m, 0) of the tile frame.
struct AcrossSeam {
  absl::StatusOr<ReconstructResult> whole;
  absl::StatusOr<ReconstructResult> west;
  absl::StatusOr<ReconstructResult> east;
};

AcrossSeam ReconstructAcross(double seam_x_m, const ReconstructCore::Options& options) {
  DashScene dash;
  const merge::TileFrame frame(kOrigin);
  const geo::Wgs84 seam = frame.ToWgs84({seam_x_m, 0.0, 0.0});
  const ReconstructCore core{options};
  AcrossSeam runs{core.Reconstruct(dash.request), absl::UnknownError("not run"), absl::UnknownError("not run")};
  dash.request.core = geo::LonLatBox{seam.longitude_deg - 0.01, kOrigin.latitude_deg - 0.01, seam.longitude_deg,
                                     kOrigin.latitude_deg + 0.01};
  runs.west = core.Reconstruct(dash.request);
  dash.request.core = geo::LonLatBox{seam.longitude_deg, kOrigin.latitude_deg - 0.01, seam.longitude_deg + 0.01,
                                     kOrigin.latitude_deg + 0.01};
  runs.east = core.Reconstruct(dash.request);
  return runs;
}

// A dash across the seam (from x = 10.02 to 13.02 m, the seam at 11 m) comes out whole, once:
// from the tile east of the seam, which holds its centre.
TEST(ReconstructCore, SeamKeepsSmallOutlineWholeInTheTileOfItsCentre) {
  const auto [whole, a, b] = ReconstructAcross(11.0, ReconstructCore::Options());
  ASSERT_TRUE(whole.ok() && a.ok() && b.ok());
  ASSERT_EQ(whole->edges.size(), 1u);
  EXPECT_TRUE(a->edges.empty());
  EXPECT_EQ(a->summary.num_outlines_across_seam, 1);
  ASSERT_EQ(b->edges.size(), 1u);
  EXPECT_EQ(b->summary.num_outlines_across_seam, 1);
  EXPECT_EQ(b->summary.num_edges_clipped, 0);
  const ReconstructedEdge& kept = b->edges[0];
  EXPECT_TRUE(kept.closed);
  EXPECT_EQ(kept.type, "dash");
  ASSERT_EQ(kept.points_in_tile.size(), whole->edges[0].points_in_tile.size());
  for (size_t i = 0; i < kept.points_in_tile.size(); ++i) {
    EXPECT_NEAR((kept.points_in_tile[i] - whole->edges[0].points_in_tile[i]).norm(), 0.0, 1e-9);
  }
  // It reaches past the seam by no more than its radius.
  double west_most = std::numeric_limits<double>::infinity();
  for (const Eigen::Vector3d& p : kept.points_in_tile) west_most = std::min(west_most, p.x());
  EXPECT_LT(west_most, 11.0 - 0.5);
  EXPECT_GT(west_most, 11.0 - ReconstructCore::Options().whole_outline_radius_m);

  // A radius above the overhang that the served tiles' caches allow is refused by name.
  ReconstructCore::Options options;
  options.whole_outline_radius_m = geo::kMaxEdgeOverhangM + 1.0;
  const absl::Status refused = ReconstructCore(options).Reconstruct(DashScene().request).status();
  EXPECT_EQ(refused.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(refused.message().find("whole_outline_radius_m"), std::string::npos) << refused;
}

// Outlines too large to keep whole (here: every outline, whole_outline_radius_m = 0) are cut
// where they cross the seam, and the two tiles' pieces meet there.
TEST(ReconstructCore, SeamSplitsOutlineWithoutGapOrDouble) {
  ReconstructCore::Options options;
  options.whole_outline_radius_m = 0.0;
  const auto [whole, a, b] = ReconstructAcross(11.5, options);
  ASSERT_TRUE(whole.ok() && a.ok() && b.ok());
  ASSERT_EQ(whole->edges.size(), 1u);
  ASSERT_FALSE(a->edges.empty());
  ASSERT_FALSE(b->edges.empty());
  double length = 0.0;
  std::vector<Eigen::Vector3d> ends_a;
  std::vector<Eigen::Vector3d> ends_b;
  for (const ReconstructedEdge& edge : a->edges) {
    EXPECT_FALSE(edge.closed);
    for (const Eigen::Vector3d& p : edge.points_in_tile) EXPECT_LE(p.x(), 11.5 + 1e-4);
    ends_a.push_back(edge.points_in_tile.front());
    ends_a.push_back(edge.points_in_tile.back());
    length += Length(edge);
  }
  for (const ReconstructedEdge& edge : b->edges) {
    EXPECT_FALSE(edge.closed);
    for (const Eigen::Vector3d& p : edge.points_in_tile) EXPECT_GE(p.x(), 11.5 - 1e-4);
    ends_b.push_back(edge.points_in_tile.front());
    ends_b.push_back(edge.points_in_tile.back());
    length += Length(edge);
  }
  // Nothing doubled, nothing lost: the pieces split the outline where it crosses the seam.
  EXPECT_NEAR(length, Length(whole->edges[0]), 1e-3);
  EXPECT_EQ(ends_a.size(), 2u);
  // Every end of one side meets an end of the other on the seam.
  for (const Eigen::Vector3d& end : ends_a) {
    EXPECT_NEAR(end.x(), 11.5, 1e-3);
    double nearest = std::numeric_limits<double>::infinity();
    for (const Eigen::Vector3d& other : ends_b) nearest = std::min(nearest, (other - end).norm());
    EXPECT_LT(nearest, 0.05);
  }
}

TEST(ReconstructCore, RejectsInvalidRequests) {
  DashScene dash;
  const ReconstructCore core{ReconstructCore::Options()};
  ReconstructRequest no_poses = dash.request;
  no_poses.tile_from_vehicle.clear();
  EXPECT_EQ(core.Reconstruct(no_poses).status().code(), absl::StatusCode::kInvalidArgument);
  ReconstructRequest null_submap = dash.request;
  null_submap.submaps.push_back(nullptr);
  EXPECT_EQ(core.Reconstruct(null_submap).status().code(), absl::StatusCode::kInvalidArgument);
  ReconstructRequest empty_core = dash.request;
  empty_core.core = geo::LonLatBox{9.0, 47.0, 9.0, 47.1};
  EXPECT_EQ(core.Reconstruct(empty_core).status().code(), absl::StatusCode::kInvalidArgument);
  ReconstructCore::Options options;
  options.cell_m = 0.0;
  EXPECT_EQ(ReconstructCore(options).Reconstruct(dash.request).status().code(), absl::StatusCode::kInvalidArgument);
  options = ReconstructCore::Options();
  options.far_range_m = options.max_range_m - 1.0;
  const absl::Status far = ReconstructCore(options).Reconstruct(dash.request).status();
  EXPECT_EQ(far.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(far.message().find("far_range_m"), std::string::npos) << far;
  options = ReconstructCore::Options();
  options.max_mask_cells = 100;
  EXPECT_EQ(ReconstructCore(options).Reconstruct(dash.request).status().code(),
            absl::StatusCode::kResourceExhausted);
  // Keyframes without a pose are skipped, not fatal.
  ReconstructRequest partial = dash.request;
  partial.tile_from_vehicle.erase(partial.tile_from_vehicle.begin());
  absl::StatusOr<ReconstructResult> result = core.Reconstruct(partial);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->summary.num_keyframes_skipped, 1);
}

}  // namespace
}  // namespace semedge::reconstruct
