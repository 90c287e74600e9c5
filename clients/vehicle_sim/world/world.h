// The simulated world: the ground truth of every evaluation. It holds the road
// graph (nodes, roads, directed lanes), painted markings, drivable-area
// boundaries, landmarks, the exact ground surface and a triangle mesh of the
// road surfaces, all in one local ENU frame.
//
// Ground shape for renderers: GroundHeight() is the exact surface everywhere.
// Every marking and boundary vertex lies on it (z == GroundHeight(x, y)); the
// outlines are straight between vertices, which are at most
// `marking_vertex_spacing_m` apart. surface_triangles() is a triangle mesh of
// each road's pavement (plus an unpaved shoulder strip) and of each junction
// area whose vertices lie exactly on GroundHeight; it follows every crease of
// the cross-section (crown, lane lines, pavement edges, ends of the junction
// ramps), so between vertices it departs from the exact surface by under 3 mm
// (typically well under 1 mm) on hills of the default size. Ray-cast against
// the mesh, or against GroundHeight by marching; both agree with the markings
// to that tolerance.
//
// Example:
//   absl::StatusOr<World> world = BuiltInWorld(BuiltInWorldOptions(), /*seed=*/1);
//   std::mt19937_64 rng(3);
//   absl::StatusOr<Route> route = world->RandomRoute(world->lanes()[0].id, 500.0, rng);
//   for (MarkingId id : world->MarkingsNear({0, 0}, 30.0)) { ... world->marking(id) ... }
//   std::vector<GroundTruthEdge> edges = world->GroundTruthEdges();

#ifndef SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_WORLD_H_
#define SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_WORLD_H_

#include <optional>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "clients/vehicle_sim/world/enu_frame.h"
#include "clients/vehicle_sim/world/grid_index.h"
#include "clients/vehicle_sim/world/ground_model.h"
#include "clients/vehicle_sim/world/world_types.h"

namespace semedge::vehicle_sim {

// A piece of the drivable area: a road's pavement between its junction areas,
// or a junction area. Their union is the drivable area.
struct SurfacePatch {
  // Road of a pavement patch; invalid for junction areas.
  RoadId road;
  // Junction of a junction-area patch; invalid for pavement.
  NodeId junction;
  // Counterclockwise ring in the horizontal plane.
  Polyline2 ring_in_enu;
};

// Road-surface information at a point.
struct RoadSurfacePoint {
  double height_m = 0.0;
  Eigen::Vector3d normal_in_enu = Eigen::Vector3d::UnitZ();
  // The road whose pavement holds the point; invalid in junction areas.
  RoadId road;
  NodeId junction;
};

// Counts and sizes for logs and tests.
struct WorldSummary {
  int num_nodes = 0;
  int num_junctions = 0;
  int num_roads = 0;
  int num_lanes = 0;
  int num_connectors = 0;
  int num_markings = 0;
  int num_crosswalk_bars = 0;
  int num_stop_lines = 0;
  int num_arrows = 0;
  int num_boundaries = 0;
  int num_landmarks = 0;
  int num_surface_triangles = 0;
  double road_length_m = 0.0;
  double lane_length_m = 0.0;
  double build_seconds = 0.0;

  std::string BriefReport() const;
};

class World {
 public:
  // Everything a builder produces; World adds the spatial indices.
  struct Content {
    EnuFrame frame;
    GroundModel ground;
    std::vector<Node> nodes;
    std::vector<Road> roads;
    std::vector<Lane> lanes;
    std::vector<Marking> markings;
    std::vector<Boundary> boundaries;
    std::vector<Landmark> landmarks;
    std::vector<SurfacePatch> patches;
    std::vector<SurfaceTriangle> surface_triangles;
    WorldSummary summary;
  };

  explicit World(Content content);

  const EnuFrame& frame() const { return content_.frame; }
  const GroundModel& ground() const { return content_.ground; }
  const std::vector<Node>& nodes() const { return content_.nodes; }
  const std::vector<Road>& roads() const { return content_.roads; }
  const std::vector<Lane>& lanes() const { return content_.lanes; }
  const std::vector<Marking>& markings() const { return content_.markings; }
  const std::vector<Boundary>& boundaries() const { return content_.boundaries; }
  const std::vector<Landmark>& landmarks() const { return content_.landmarks; }
  const std::vector<SurfacePatch>& patches() const { return content_.patches; }
  const std::vector<SurfaceTriangle>& surface_triangles() const {
    return content_.surface_triangles;
  }
  const Node& node(NodeId id) const { return content_.nodes[id.value]; }
  const Road& road(RoadId id) const { return content_.roads[id.value]; }
  const Lane& lane(LaneId id) const { return content_.lanes[id.value]; }
  const Marking& marking(MarkingId id) const { return content_.markings[id.value]; }
  const Boundary& boundary(BoundaryId id) const { return content_.boundaries[id.value]; }
  const Landmark& landmark(LandmarkId id) const { return content_.landmarks[id.value]; }
  const WorldSummary& summary() const { return content_.summary; }

  // Exact ground height (terrain, roads with crossfall, junction blends), m.
  double GroundHeight(double x_m, double y_m) const { return GroundHeight({x_m, y_m}); }
  double GroundHeight(const Eigen::Vector2d& xy_in_enu) const;
  Eigen::Vector3d GroundNormal(const Eigen::Vector2d& xy_in_enu) const;
  // The road surface at a point of the drivable area; nullopt off the road.
  std::optional<RoadSurfacePoint> RoadSurfaceAt(const Eigen::Vector2d& xy_in_enu) const;
  // True if the point is within `tolerance_m` of the drivable area.
  bool IsOnRoad(const Eigen::Vector2d& xy_in_enu, double tolerance_m = 0.0) const;

  // Items with some part within `radius_m` (horizontal) of the point.
  std::vector<MarkingId> MarkingsNear(const Eigen::Vector2d& xy_in_enu, double radius_m) const;
  std::vector<BoundaryId> BoundariesNear(const Eigen::Vector2d& xy_in_enu, double radius_m) const;
  // Segment `index` of a boundary runs from its point `index` to the next (for a closed one,
  // the last back to the first).
  struct BoundarySegment {
    BoundaryId boundary;
    int index = 0;
  };
  // Every boundary segment that may come within `radius_m` (horizontal) of the point: a
  // superset of those that do, from the grid, sorted by boundary and then segment. Lets a
  // caller look at a few segments of a long ring instead of all of them.
  std::vector<BoundarySegment> BoundarySegmentsNear(const Eigen::Vector2d& xy_in_enu,
                                                    double radius_m) const;
  std::vector<LandmarkId> LandmarksNear(const Eigen::Vector2d& xy_in_enu, double radius_m) const;
  // Indices into surface_triangles() whose bounding box comes within `radius_m`.
  std::vector<int> SurfaceTrianglesNear(const Eigen::Vector2d& xy_in_enu, double radius_m) const;
  // Road lanes (not connectors) whose centre line passes within `radius_m`.
  std::vector<LaneId> LanesNear(const Eigen::Vector2d& xy_in_enu, double radius_m) const;

  // A random drive of exactly `length_m` from the start of lane `start`,
  // choosing uniformly among successors at each lane end. Deterministic for a
  // given rng state. NotFound if every attempt runs into a dead end.
  absl::StatusOr<Route> RandomRoute(LaneId start, double length_m, std::mt19937_64& rng) const;

  // Every marking outline (closed) and drivable-area boundary as 3D polylines.
  std::vector<GroundTruthEdge> GroundTruthEdges() const;

 private:
  Content content_;
  GridIndex marking_index_{20.0};
  // The boundaries' segments, numbered boundary by boundary, and the grid of their numbers.
  std::vector<BoundarySegment> boundary_segments_;
  GridIndex boundary_segment_index_{20.0};
  GridIndex landmark_index_{20.0};
  GridIndex triangle_index_{10.0};
  GridIndex patch_index_{20.0};
  GridIndex lane_index_{20.0};
};

}  // namespace semedge::vehicle_sim

#endif  // SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_WORLD_H_
