// Value types of the simulated world: typed ids, road classes, markings, boundaries,
// landmarks, lanes and routes. All coordinates are in the world's local ENU frame
// (x east, y north, z up, metres) unless a name says otherwise.

#ifndef SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_WORLD_TYPES_H_
#define SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_WORLD_TYPES_H_

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace semedge::vehicle_sim {

using Polyline2 = std::vector<Eigen::Vector2d>;
using Polyline3 = std::vector<Eigen::Vector3d>;

// A typed index into one of the world's tables; -1 is invalid.
template <typename Tag>
struct TypedId {
  int32_t value = -1;

  constexpr TypedId() = default;
  constexpr explicit TypedId(int32_t v) : value(v) {}
  constexpr bool valid() const { return value >= 0; }
  friend constexpr bool operator==(TypedId a, TypedId b) { return a.value == b.value; }
  friend constexpr bool operator!=(TypedId a, TypedId b) { return a.value != b.value; }
  friend constexpr bool operator<(TypedId a, TypedId b) { return a.value < b.value; }
};

using NodeId = TypedId<struct NodeTag>;
using RoadId = TypedId<struct RoadTag>;
using LaneId = TypedId<struct LaneTag>;
using MarkingId = TypedId<struct MarkingTag>;
using BoundaryId = TypedId<struct BoundaryTag>;
using LandmarkId = TypedId<struct LandmarkTag>;

// OpenStreetMap-like functional road classes, from fast to slow.
enum class RoadClass {
  kMotorway,
  kTrunk,
  kPrimary,
  kSecondary,
  kTertiary,
  kUnclassified,
  kResidential,
  kService,
};

// Lower-case OSM name of a class ("motorway", ...).
const char* RoadClassName(RoadClass road_class);

// Semantic class of a ground-truth edge; matches semedge.v1.SemanticClass.
enum class EdgeClass {
  kLaneMarking,
  kDrivableArea,
  kCrosswalk,
  kStopLine,
  kArrow,
};

// Finer kind of a ground-truth edge.
enum class EdgeType {
  kSolid,
  kDash,
  kStopLine,
  kCrosswalkBar,
  kArrow,
  kBoundary,
};

// "lane_marking", "drivable_area", "crosswalk", "stop_line", "arrow".
const char* EdgeClassName(EdgeClass edge_class);
// "solid", "dash", "stop_line", "crosswalk_bar", "arrow", "boundary".
const char* EdgeTypeName(EdgeType edge_type);

// A painted area: its outline is a closed ring (first vertex not repeated),
// counterclockwise seen from above, each vertex on the ground surface.
struct Marking {
  MarkingId id;
  EdgeClass edge_class = EdgeClass::kLaneMarking;
  EdgeType edge_type = EdgeType::kSolid;
  // Road the marking is painted on.
  RoadId road;
  Polyline3 outline_in_enu;
};

// A part of the drivable-area boundary: the outline of the union of all road
// surfaces. Closed rings do not repeat their first vertex.
struct Boundary {
  BoundaryId id;
  bool closed = true;
  // True for a hole of the drivable area (a block or a traffic island).
  bool is_hole = false;
  Polyline3 points_in_enu;
};

enum class LandmarkKind { kFacade, kPole };

// A sparse visual feature point beside the road.
struct Landmark {
  LandmarkId id;
  LandmarkKind kind = LandmarkKind::kFacade;
  Eigen::Vector3d point_in_enu = Eigen::Vector3d::Zero();
  // ORB-style 256-bit binary descriptor.
  std::array<uint8_t, 32> descriptor{};
};

// A junction or dead end of the road graph.
struct Node {
  NodeId id;
  Eigen::Vector2d position_in_enu = Eigen::Vector2d::Zero();
  // Roads that start or end here.
  std::vector<RoadId> roads;
  // True where three or more road ends meet or attributes change; such nodes
  // get a junction area and connector lanes.
  bool is_junction = false;
};

// Cross-section shape of a road: where it is highest.
enum class CrossfallProfile {
  // Highest on the reference line, falling towards both edges.
  kCrown,
  // Falling from the left edge to the right edge (in reference direction).
  kFallsRight,
  // Falling from the right edge to the left edge.
  kFallsLeft,
};

// A road between two nodes. Its reference line runs from `from_node` to `to_node`
// along the middle of the paved width; lateral offsets t are positive to the left.
// Forward lanes (travelling from->to) lie right of the direction divider.
struct Road {
  RoadId id;
  NodeId from_node;
  NodeId to_node;
  RoadClass road_class = RoadClass::kResidential;
  int lanes_forward = 1;
  int lanes_backward = 1;
  double lane_width_m = 3.0;
  double speed_limit_mps = 13.9;
  // Reference line in the horizontal plane.
  Polyline2 reference_in_enu;
  // Surface slope across the road (e.g. 0.02 = 2 %) and its profile.
  double crossfall = 0.02;
  CrossfallProfile crossfall_profile = CrossfallProfile::kCrown;
  // Stations (distance along the reference line) where the road leaves the
  // junction areas at its two ends; 0 and the length at dead ends.
  double start_station_m = 0.0;
  double end_station_m = 0.0;
  std::vector<LaneId> lanes;

  double width_m() const { return (lanes_forward + lanes_backward) * lane_width_m; }
  // Lateral offset of the divider between the two directions.
  double divider_offset_m() const {
    return -0.5 * width_m() + lanes_forward * lane_width_m;
  }
};

// A directed lane usable for routing: either along a road (between the junction
// areas) or a connector through a junction area.
struct Lane {
  LaneId id;
  // The road it runs along; invalid for connectors.
  RoadId road;
  // The junction a connector crosses; invalid for road lanes.
  NodeId junction;
  NodeId from_node;
  NodeId to_node;
  // Index from the right in the direction of travel (0 = outermost); road lanes only.
  int index_from_right = 0;
  bool forward = true;
  RoadClass road_class = RoadClass::kResidential;
  double width_m = 3.0;
  double speed_limit_mps = 13.9;
  double length_m = 0.0;
  // Centre line in the direction of travel, on the ground.
  Polyline3 centerline_in_enu;
  std::vector<LaneId> successors;
};

// A drivable path: consecutive lanes whose centre lines join end to start.
struct Route {
  std::vector<LaneId> lanes;
  // The joined centre lines, cut to exactly `length_m`.
  Polyline3 path_in_enu;
  double length_m = 0.0;
};

// One ground-truth edge for evaluation and export.
struct GroundTruthEdge {
  EdgeClass edge_class = EdgeClass::kLaneMarking;
  EdgeType edge_type = EdgeType::kSolid;
  // Closed polylines do not repeat their first point.
  bool closed = true;
  // Id of the source marking or boundary within its table.
  int32_t source_id = -1;
  Polyline3 points_in_enu;
};

// A triangle of the road-surface mesh, counterclockwise seen from above.
struct SurfaceTriangle {
  std::array<Eigen::Vector3d, 3> vertices_in_enu;
  // Road whose surface it belongs to; invalid for junction areas.
  RoadId road;
  // False on the unpaved shoulder strip beside the road.
  bool paved = true;
};

}  // namespace semedge::vehicle_sim

#endif  // SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_WORLD_TYPES_H_
