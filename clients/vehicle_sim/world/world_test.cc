#include <algorithm>
#include <cmath>
#include <map>
#include <random>

#include <gtest/gtest.h>

#include "clients/vehicle_sim/world/built_in_world.h"
#include "clients/vehicle_sim/world/geometry.h"
#include "clients/vehicle_sim/world/world.h"

namespace semedge::vehicle_sim {
namespace {

const World& TestWorld() {
  static const World* const world = [] {
    absl::StatusOr<World> built = BuiltInWorld(BuiltInTown::Options(), /*seed=*/1);
    EXPECT_TRUE(built.ok()) << built.status();
    return new World(*std::move(built));
  }();
  return *world;
}

TEST(BuiltInWorld, IsDeterministicPerSeed) {
  BuiltInTown::Options options;
  options.blocks_x = 3;
  options.blocks_y = 3;
  absl::StatusOr<World> a = BuiltInWorld(options, 5);
  absl::StatusOr<World> b = BuiltInWorld(options, 5);
  absl::StatusOr<World> c = BuiltInWorld(options, 6);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  ASSERT_EQ(a->markings().size(), b->markings().size());
  for (size_t i = 0; i < a->markings().size(); ++i) {
    EXPECT_EQ(a->markings()[i].outline_in_enu, b->markings()[i].outline_in_enu);
  }
  ASSERT_EQ(a->landmarks().size(), b->landmarks().size());
  for (size_t i = 0; i < a->landmarks().size(); ++i) {
    EXPECT_EQ(a->landmarks()[i].point_in_enu, b->landmarks()[i].point_in_enu);
    EXPECT_EQ(a->landmarks()[i].descriptor, b->landmarks()[i].descriptor);
  }
  EXPECT_EQ(a->GroundHeight(37.0, -12.0), b->GroundHeight(37.0, -12.0));
  // Another seed changes terrain, features and landmarks.
  EXPECT_NE(a->GroundHeight(37.0, -12.0), c->GroundHeight(37.0, -12.0));
  EXPECT_NE(a->landmarks().front().descriptor, c->landmarks().front().descriptor);
}

TEST(BuiltInWorld, HasTownFeatures) {
  const World& world = TestWorld();
  const WorldSummary& summary = world.summary();
  EXPECT_GT(summary.num_roads, 50);
  EXPECT_GT(summary.num_crosswalk_bars, 0);
  EXPECT_GT(summary.num_stop_lines, 0);
  EXPECT_GT(summary.num_arrows, 0);
  EXPECT_GT(summary.num_landmarks, 1000);
  bool multilane = false, fast = false, oneway = false;
  for (const Road& road : world.roads()) {
    multilane |= road.lanes_forward >= 2;
    fast |= road.road_class == RoadClass::kTrunk;
    oneway |= road.lanes_backward == 0;  // the roundabout
  }
  EXPECT_TRUE(multilane && fast && oneway);
  // The drivable area has holes (blocks, the roundabout island).
  int holes = 0;
  for (const Boundary& boundary : world.boundaries()) holes += boundary.is_hole ? 1 : 0;
  EXPECT_GT(holes, 20);
}

TEST(BuiltInWorld, MarkingsLieOnGroundWithinRoad) {
  const World& world = TestWorld();
  for (const Marking& marking : world.markings()) {
    ASSERT_GE(marking.outline_in_enu.size(), 4u);
    for (const Eigen::Vector3d& p : marking.outline_in_enu) {
      ASSERT_NEAR(p.z(), world.GroundHeight(p.x(), p.y()), 1e-3);
      ASSERT_TRUE(world.IsOnRoad(p.head<2>(), 1e-3))
          << EdgeTypeName(marking.edge_type) << " at " << p.transpose();
    }
  }
  for (const Boundary& boundary : world.boundaries()) {
    for (const Eigen::Vector3d& p : boundary.points_in_enu) {
      ASSERT_NEAR(p.z(), world.GroundHeight(p.x(), p.y()), 1e-3);
    }
  }
}

TEST(BuiltInWorld, MarkingsDoNotOverlap) {
  const World& world = TestWorld();
  // No marking vertex lies strictly inside another marking.
  for (const Marking& marking : world.markings()) {
    for (const Eigen::Vector3d& p : marking.outline_in_enu) {
      for (MarkingId other : world.MarkingsNear(p.head<2>(), 0.0)) {
        if (other == marking.id) continue;
        Polyline2 ring;
        for (const Eigen::Vector3d& q : world.marking(other).outline_in_enu) ring.push_back(q.head<2>());
        if (DistanceToPolyline(p.head<2>(), ring, true) < 1e-3) continue;
        ASSERT_FALSE(PointInRing(p.head<2>(), ring))
            << EdgeTypeName(marking.edge_type) << " inside " << EdgeTypeName(world.marking(other).edge_type);
      }
    }
  }
}

TEST(BuiltInWorld, DashAndGapLengthsFollowRoadClass) {
  const World& world = TestWorld();
  // Per road: (lateral offset, station interval) of each dash.
  std::map<int, std::vector<std::pair<double, std::pair<double, double>>>> by_road;
  for (const Marking& marking : world.markings()) {
    if (marking.edge_type != EdgeType::kDash) continue;
    const ReferenceLine ref(world.road(marking.road).reference_in_enu);
    double lo = 1e9, hi = -1e9, t_sum = 0;
    for (const Eigen::Vector3d& p : marking.outline_in_enu) {
      const ReferenceLine::Projection proj = ref.Project(p.head<2>());
      lo = std::min(lo, proj.s_m);
      hi = std::max(hi, proj.s_m);
      t_sum += proj.t_m;
    }
    by_road[marking.road.value].push_back({t_sum / marking.outline_in_enu.size(), {lo, hi}});
  }
  // Split each road's dashes into lines by lateral offset (lines are >= 2.5 m apart).
  std::map<std::pair<int, int>, std::vector<std::pair<double, double>>> lines;
  for (auto& [road, dashes] : by_road) {
    std::sort(dashes.begin(), dashes.end());
    int line = 0;
    for (size_t i = 0; i < dashes.size(); ++i) {
      if (i > 0 && dashes[i].first - dashes[i - 1].first > 0.5) ++line;
      lines[{road, line}].push_back(dashes[i].second);
    }
  }
  int checked = 0;
  for (auto& [key, dashes] : lines) {
    const RoadClass road_class = world.road(RoadId(key.first)).road_class;
    const bool fast = road_class == RoadClass::kTrunk || road_class == RoadClass::kMotorway;
    const double dash_m = fast ? 6.0 : 3.0;
    const double gap_m = fast ? 12.0 : 6.0;
    std::sort(dashes.begin(), dashes.end());
    for (size_t i = 0; i + 1 < dashes.size(); ++i) {
      // Curvature stretches stations slightly on offset lines.
      EXPECT_NEAR(dashes[i].second - dashes[i].first, dash_m, 0.05 * dash_m);
      EXPECT_NEAR(dashes[i + 1].first - dashes[i].second, gap_m, 0.05 * gap_m)
          << "road " << key.first << " line " << key.second << " at s=" << dashes[i].second;
      ++checked;
    }
    EXPECT_LE(dashes.back().second - dashes.back().first, dash_m * 1.05);
  }
  EXPECT_GT(checked, 100);
}

TEST(BuiltInWorld, CrossfallWithinOneToThreePercent) {
  const World& world = TestWorld();
  const GroundModel& ground = world.ground();
  int checked = 0;
  for (const Road& road : world.roads()) {
    EXPECT_GE(road.crossfall, 0.01);
    EXPECT_LE(road.crossfall, 0.03);
    const ReferenceLine ref(road.reference_in_enu);
    const double ramp_m = ground.options().junction_ramp_m + 3.0;
    const double h = 0.5 * road.width_m();
    for (double s = road.start_station_m + ramp_m; s < road.end_station_m - ramp_m; s += 7.0) {
      const Eigen::Vector2d c = ref.PointAt(s);
      const Eigen::Vector2d tangent = ref.TangentAt(s);
      const Eigen::Vector2d normal(-tangent.y(), tangent.x());
      for (double side : {-1.0, 1.0}) {
        const Eigen::Vector2d p = c + side * 0.2 * h * normal;
        const Eigen::Vector2d q = c + side * 0.9 * h * normal;
        if (ground.InfluencingRoads(p).size() != 1 || ground.InfluencingRoads(q).size() != 1) continue;
        // Both must project onto the same reference point for a clean cross-section.
        if ((ref.Project(p).point - c).norm() > 1e-6 || (ref.Project(q).point - c).norm() > 1e-6) continue;
        const double slope = std::abs(world.GroundHeight(p) - world.GroundHeight(q)) / (0.7 * h);
        EXPECT_NEAR(slope, road.crossfall, 1e-6);
        EXPECT_GE(slope, 0.01 - 1e-6);
        EXPECT_LE(slope, 0.03 + 1e-6);
        ++checked;
      }
    }
  }
  EXPECT_GT(checked, 500);
}

TEST(BuiltInWorld, SurfaceMeshMatchesGround) {
  const World& world = TestWorld();
  double max_error_m = 0.0;
  for (size_t i = 0; i < world.surface_triangles().size(); i += 7) {
    const SurfaceTriangle& tri = world.surface_triangles()[i];
    for (const Eigen::Vector3d& v : tri.vertices_in_enu) {
      ASSERT_NEAR(v.z(), world.GroundHeight(v.head<2>()), 1e-9);
    }
    if (!tri.paved || !tri.road.valid()) continue;
    const Eigen::Vector3d centroid =
        (tri.vertices_in_enu[0] + tri.vertices_in_enu[1] + tri.vertices_in_enu[2]) / 3.0;
    max_error_m = std::max(max_error_m, std::abs(centroid.z() - world.GroundHeight(centroid.head<2>())));
  }
  EXPECT_LT(max_error_m, 3e-3);
}

TEST(BuiltInWorld, RandomRoutesAreConnectedAndExact) {
  const World& world = TestWorld();
  std::mt19937_64 rng(11);
  int routes = 0;
  for (const Lane& lane : world.lanes()) {
    if (!lane.road.valid() || lane.id.value % 9 != 0) continue;
    absl::StatusOr<Route> route = world.RandomRoute(lane.id, 600.0, rng);
    ASSERT_TRUE(route.ok()) << route.status();
    EXPECT_DOUBLE_EQ(route->length_m, 600.0);
    EXPECT_NEAR(PolylineLength(route->path_in_enu), 600.0, 1e-6);
    for (size_t i = 0; i + 1 < route->lanes.size(); ++i) {
      const Lane& a = world.lane(route->lanes[i]);
      const Lane& b = world.lane(route->lanes[i + 1]);
      EXPECT_TRUE(std::find(a.successors.begin(), a.successors.end(), b.id) != a.successors.end());
      EXPECT_LT((a.centerline_in_enu.back() - b.centerline_in_enu.front()).norm(), 1e-9);
    }
    for (size_t i = 1; i < route->path_in_enu.size(); ++i) {
      ASSERT_LT((route->path_in_enu[i] - route->path_in_enu[i - 1]).norm(), 2.5);
    }
    ++routes;
  }
  EXPECT_GT(routes, 10);
  std::mt19937_64 rng_a(3), rng_b(3);
  const LaneId start = world.lanes().front().id;
  EXPECT_EQ(world.RandomRoute(start, 300, rng_a)->lanes, world.RandomRoute(start, 300, rng_b)->lanes);
}

TEST(BuiltInWorld, NeighbourhoodQueriesMatchBruteForce) {
  const World& world = TestWorld();
  const Eigen::Vector2d center = world.landmarks()[world.landmarks().size() / 2].point_in_enu.head<2>();
  const double radius_m = 25.0;
  int brute = 0;
  for (const Landmark& landmark : world.landmarks()) {
    brute += (landmark.point_in_enu.head<2>() - center).norm() <= radius_m ? 1 : 0;
  }
  EXPECT_EQ(static_cast<int>(world.LandmarksNear(center, radius_m).size()), brute);
  const Marking& marking = world.markings()[world.markings().size() / 3];
  const std::vector<MarkingId> near = world.MarkingsNear(marking.outline_in_enu[0].head<2>(), 0.5);
  EXPECT_TRUE(std::find(near.begin(), near.end(), marking.id) != near.end());
  const std::optional<RoadSurfacePoint> surface =
      world.RoadSurfaceAt(world.lanes().front().centerline_in_enu[2].head<2>());
  ASSERT_TRUE(surface.has_value());
  EXPECT_GT(surface->normal_in_enu.z(), 0.99);
  EXPECT_FALSE(world.SurfaceTrianglesNear(marking.outline_in_enu[0].head<2>(), 1.0).empty());
}

TEST(BuiltInWorld, BoundaryQueriesMatchBruteForce) {
  const World& world = TestWorld();
  std::mt19937_64 rng(7);
  const Polyline3& some_ring = world.boundaries().front().points_in_enu;
  std::uniform_real_distribution<double> offset_m(-60.0, 60.0);
  std::uniform_real_distribution<double> radius_m(0.5, 40.0);
  int num_found = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const Eigen::Vector2d point = some_ring[rng() % some_ring.size()].head<2>() +
                                  Eigen::Vector2d(offset_m(rng), offset_m(rng));
    const double radius = radius_m(rng);
    std::vector<BoundaryId> brute;
    std::vector<World::BoundarySegment> within;
    for (const Boundary& boundary : world.boundaries()) {
      const Polyline3& points = boundary.points_in_enu;
      const size_t n = points.size();
      const size_t segments = n <= 1 ? n : (boundary.closed ? n : n - 1);
      for (size_t i = 0; i < segments; ++i) {
        if (DistanceToSegment(point, points[i].head<2>(), points[(i + 1) % n].head<2>()) <= radius) {
          within.push_back({boundary.id, static_cast<int>(i)});
        }
      }
      Polyline2 horizontal;
      for (const Eigen::Vector3d& p : points) horizontal.push_back(p.head<2>());
      if (DistanceToPolyline(point, horizontal, boundary.closed) <= radius) {
        brute.push_back(boundary.id);
      }
    }
    std::vector<BoundaryId> fast = world.BoundariesNear(point, radius);
    EXPECT_EQ(fast, brute) << "trial " << trial;
    num_found += static_cast<int>(fast.size());
    // Every segment within the radius is among the candidates, which come sorted.
    const std::vector<World::BoundarySegment> candidates = world.BoundarySegmentsNear(point, radius);
    const auto before = [](const World::BoundarySegment& a, const World::BoundarySegment& b) {
      return a.boundary != b.boundary ? a.boundary < b.boundary : a.index < b.index;
    };
    EXPECT_TRUE(std::is_sorted(candidates.begin(), candidates.end(), before));
    for (const World::BoundarySegment& segment : within) {
      EXPECT_TRUE(std::binary_search(candidates.begin(), candidates.end(), segment, before))
          << "trial " << trial << ": segment " << segment.index << " of boundary "
          << segment.boundary.value;
    }
  }
  EXPECT_GT(num_found, 100);  // the trials do come near boundaries
}

TEST(BuiltInWorld, LandmarksBesideTheRoad) {
  const World& world = TestWorld();
  for (const Landmark& landmark : world.landmarks()) {
    const Eigen::Vector2d xy = landmark.point_in_enu.head<2>();
    EXPECT_FALSE(world.IsOnRoad(xy, 1.0));
    const double height_m = landmark.point_in_enu.z() - world.GroundHeight(xy);
    EXPECT_GE(height_m, 0.5 - 1e-9);
    EXPECT_LE(height_m, 8.0 + 1e-9);
  }
}

TEST(BuiltInWorld, RejectsBadOptions) {
  BuiltInTown::Options options;
  options.block_size_m = 20.0;
  EXPECT_EQ(BuiltInWorld(options, 1).status().code(), absl::StatusCode::kInvalidArgument);
  options = BuiltInTown::Options();
  options.builder.max_crossfall = 0.005;
  EXPECT_EQ(BuiltInWorld(options, 1).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace semedge::vehicle_sim
