#include "clients/vehicle_sim/world/world.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_format.h"
#include "clients/vehicle_sim/world/geometry.h"

namespace semedge::vehicle_sim {
namespace {

Polyline2 Horizontal(const Polyline3& points) {
  Polyline2 out;
  out.reserve(points.size());
  for (const Eigen::Vector3d& p : points) out.push_back(p.head<2>());
  return out;
}

// Calls visit(i, a, b) for every segment i of the polyline, a and b its ends (horizontal);
// the last segment of a closed one runs back to the first point, and a single point counts
// as a segment from it to itself.
template <typename Points, typename Visit>
void ForEachSegment(const Points& points, bool closed, Visit&& visit) {
  const size_t n = points.size();
  const size_t segments = n <= 1 ? n : (closed ? n : n - 1);
  for (size_t i = 0; i < segments; ++i) {
    visit(i, points[i].template head<2>(), points[(i + 1) % n].template head<2>());
  }
}

template <typename Points>
void InsertPolyline(int item, const Points& points, bool closed, GridIndex* index) {
  ForEachSegment(points, closed, [&](size_t, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    index->InsertSegment(item, a, b);
  });
}

Eigen::Vector2d Offset(double r) { return Eigen::Vector2d(r, r); }

}  // namespace

const char* RoadClassName(RoadClass road_class) {
  switch (road_class) {
    case RoadClass::kMotorway:
      return "motorway";
    case RoadClass::kTrunk:
      return "trunk";
    case RoadClass::kPrimary:
      return "primary";
    case RoadClass::kSecondary:
      return "secondary";
    case RoadClass::kTertiary:
      return "tertiary";
    case RoadClass::kUnclassified:
      return "unclassified";
    case RoadClass::kResidential:
      return "residential";
    case RoadClass::kService:
      return "service";
  }
  return "unknown";
}

const char* EdgeClassName(EdgeClass edge_class) {
  switch (edge_class) {
    case EdgeClass::kLaneMarking:
      return "lane_marking";
    case EdgeClass::kDrivableArea:
      return "drivable_area";
    case EdgeClass::kCrosswalk:
      return "crosswalk";
    case EdgeClass::kStopLine:
      return "stop_line";
    case EdgeClass::kArrow:
      return "arrow";
  }
  return "unknown";
}

const char* EdgeTypeName(EdgeType edge_type) {
  switch (edge_type) {
    case EdgeType::kSolid:
      return "solid";
    case EdgeType::kDash:
      return "dash";
    case EdgeType::kStopLine:
      return "stop_line";
    case EdgeType::kCrosswalkBar:
      return "crosswalk_bar";
    case EdgeType::kArrow:
      return "arrow";
    case EdgeType::kBoundary:
      return "boundary";
  }
  return "unknown";
}

std::string WorldSummary::BriefReport() const {
  return absl::StrFormat(
      "nodes=%d junctions=%d roads=%d road_length_m=%.0f lanes=%d connectors=%d "
      "lane_length_m=%.0f markings=%d crosswalk_bars=%d stop_lines=%d arrows=%d "
      "boundaries=%d landmarks=%d surface_triangles=%d build_s=%.2f",
      num_nodes, num_junctions, num_roads, road_length_m, num_lanes, num_connectors,
      lane_length_m, num_markings, num_crosswalk_bars, num_stop_lines, num_arrows,
      num_boundaries, num_landmarks, num_surface_triangles, build_seconds);
}

World::World(Content content) : content_(std::move(content)) {
  for (const Marking& marking : content_.markings) {
    InsertPolyline(marking.id.value, marking.outline_in_enu, true, &marking_index_);
  }
  for (const Boundary& boundary : content_.boundaries) {
    ForEachSegment(boundary.points_in_enu, boundary.closed,
                   [&](size_t i, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
                     boundary_segment_index_.InsertSegment(static_cast<int>(boundary_segments_.size()), a, b);
                     boundary_segments_.push_back({boundary.id, static_cast<int>(i)});
                   });
  }
  for (const Landmark& landmark : content_.landmarks) {
    const Eigen::Vector2d xy = landmark.point_in_enu.head<2>();
    landmark_index_.InsertBox(landmark.id.value, xy, xy);
  }
  for (size_t i = 0; i < content_.surface_triangles.size(); ++i) {
    const auto& v = content_.surface_triangles[i].vertices_in_enu;
    const Eigen::Vector2d lo = v[0].head<2>().cwiseMin(v[1].head<2>()).cwiseMin(v[2].head<2>());
    const Eigen::Vector2d hi = v[0].head<2>().cwiseMax(v[1].head<2>()).cwiseMax(v[2].head<2>());
    triangle_index_.InsertBox(static_cast<int>(i), lo, hi);
  }
  for (size_t i = 0; i < content_.patches.size(); ++i) {
    InsertPolyline(static_cast<int>(i), content_.patches[i].ring_in_enu, true, &patch_index_);
    const Polyline2& ring = content_.patches[i].ring_in_enu;
    Eigen::Vector2d lo = ring[0], hi = ring[0];
    for (const Eigen::Vector2d& p : ring) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    patch_index_.InsertBox(static_cast<int>(i), lo, hi);
  }
  for (const Lane& lane : content_.lanes) {
    if (lane.road.valid()) InsertPolyline(lane.id.value, lane.centerline_in_enu, false, &lane_index_);
  }
}

double World::GroundHeight(const Eigen::Vector2d& xy_in_enu) const {
  return content_.ground.Height(xy_in_enu);
}

Eigen::Vector3d World::GroundNormal(const Eigen::Vector2d& xy_in_enu) const {
  return content_.ground.Normal(xy_in_enu);
}

std::optional<RoadSurfacePoint> World::RoadSurfaceAt(const Eigen::Vector2d& xy_in_enu) const {
  for (int i : patch_index_.QueryBox(xy_in_enu, xy_in_enu)) {
    const SurfacePatch& patch = content_.patches[i];
    if (!PointInRing(xy_in_enu, patch.ring_in_enu)) continue;
    RoadSurfacePoint point;
    point.height_m = GroundHeight(xy_in_enu);
    point.normal_in_enu = GroundNormal(xy_in_enu);
    point.road = patch.road;
    point.junction = patch.junction;
    return point;
  }
  return std::nullopt;
}

bool World::IsOnRoad(const Eigen::Vector2d& xy_in_enu, double tolerance_m) const {
  for (int i : patch_index_.QueryBox(xy_in_enu - Offset(tolerance_m),
                                     xy_in_enu + Offset(tolerance_m))) {
    const Polyline2& ring = content_.patches[i].ring_in_enu;
    if (PointInRing(xy_in_enu, ring)) return true;
    if (tolerance_m > 0 && DistanceToPolyline(xy_in_enu, ring, true) <= tolerance_m) return true;
  }
  return false;
}

std::vector<MarkingId> World::MarkingsNear(const Eigen::Vector2d& xy_in_enu,
                                           double radius_m) const {
  std::vector<MarkingId> out;
  for (int i : marking_index_.QueryBox(xy_in_enu - Offset(radius_m), xy_in_enu + Offset(radius_m))) {
    const Polyline2 ring = Horizontal(content_.markings[i].outline_in_enu);
    if (DistanceToPolyline(xy_in_enu, ring, true) <= radius_m || PointInRing(xy_in_enu, ring)) {
      out.emplace_back(i);
    }
  }
  return out;
}

std::vector<World::BoundarySegment> World::BoundarySegmentsNear(const Eigen::Vector2d& xy_in_enu,
                                                                double radius_m) const {
  std::vector<BoundarySegment> out;
  for (int i : boundary_segment_index_.QueryBox(xy_in_enu - Offset(radius_m),
                                                xy_in_enu + Offset(radius_m))) {
    out.push_back(boundary_segments_[i]);
  }
  return out;
}

std::vector<BoundaryId> World::BoundariesNear(const Eigen::Vector2d& xy_in_enu,
                                              double radius_m) const {
  // A segment within the radius has its nearest point in the query box, so in a cell that the
  // grid holds the segment in: the candidates hold every segment that counts.
  std::vector<BoundaryId> out;
  for (const BoundarySegment& segment : BoundarySegmentsNear(xy_in_enu, radius_m)) {
    if (!out.empty() && out.back() == segment.boundary) continue;
    const Polyline3& points = boundary(segment.boundary).points_in_enu;
    const size_t next = (static_cast<size_t>(segment.index) + 1) % points.size();
    if (DistanceToSegment(xy_in_enu, points[segment.index].head<2>(), points[next].head<2>()) <=
        radius_m) {
      out.push_back(segment.boundary);
    }
  }
  return out;
}

std::vector<LandmarkId> World::LandmarksNear(const Eigen::Vector2d& xy_in_enu,
                                             double radius_m) const {
  std::vector<LandmarkId> out;
  for (int i :
       landmark_index_.QueryBox(xy_in_enu - Offset(radius_m), xy_in_enu + Offset(radius_m))) {
    if ((content_.landmarks[i].point_in_enu.head<2>() - xy_in_enu).norm() <= radius_m) {
      out.emplace_back(i);
    }
  }
  return out;
}

std::vector<int> World::SurfaceTrianglesNear(const Eigen::Vector2d& xy_in_enu,
                                             double radius_m) const {
  return triangle_index_.QueryBox(xy_in_enu - Offset(radius_m), xy_in_enu + Offset(radius_m));
}

std::vector<LaneId> World::LanesNear(const Eigen::Vector2d& xy_in_enu, double radius_m) const {
  std::vector<LaneId> out;
  for (int i : lane_index_.QueryBox(xy_in_enu - Offset(radius_m), xy_in_enu + Offset(radius_m))) {
    if (DistanceToPolyline(xy_in_enu, Horizontal(content_.lanes[i].centerline_in_enu), false) <=
        radius_m) {
      out.emplace_back(i);
    }
  }
  return out;
}

absl::StatusOr<Route> World::RandomRoute(LaneId start,
                                         double length_m,
                                         std::mt19937_64& rng) const {
  if (!start.valid() || start.value >= static_cast<int>(content_.lanes.size())) {
    return absl::InvalidArgumentError("start lane id out of range");
  }
  if (!(length_m > 0)) return absl::InvalidArgumentError("length_m must be > 0");
  constexpr int kAttempts = 32;
  for (int attempt = 0; attempt < kAttempts; ++attempt) {
    Route route;
    LaneId lane = start;
    double total_m = 0.0;
    while (true) {
      route.lanes.push_back(lane);
      total_m += content_.lanes[lane.value].length_m;
      if (total_m >= length_m) break;
      const std::vector<LaneId>& next = content_.lanes[lane.value].successors;
      if (next.empty()) break;
      lane = next[std::uniform_int_distribution<size_t>(0, next.size() - 1)(rng)];
    }
    if (total_m < length_m) continue;
    // Join the centre lines and cut at exactly length_m.
    double remaining_m = length_m;
    for (LaneId id : route.lanes) {
      const Polyline3& line = content_.lanes[id.value].centerline_in_enu;
      if (route.path_in_enu.empty()) route.path_in_enu.push_back(line.front());
      for (size_t i = 1; i < line.size() && remaining_m > 0; ++i) {
        const double step_m = (line[i] - line[i - 1]).norm();
        if (step_m >= remaining_m) {
          route.path_in_enu.push_back(line[i - 1] + (line[i] - line[i - 1]) * (remaining_m / step_m));
          remaining_m = 0;
        } else {
          route.path_in_enu.push_back(line[i]);
          remaining_m -= step_m;
        }
      }
    }
    route.length_m = length_m;
    return route;
  }
  return absl::NotFoundError(
      absl::StrFormat("no route of %.1f m from lane %d: dead ends", length_m, start.value));
}

std::vector<GroundTruthEdge> World::GroundTruthEdges() const {
  std::vector<GroundTruthEdge> edges;
  edges.reserve(content_.markings.size() + content_.boundaries.size());
  for (const Marking& marking : content_.markings) {
    edges.push_back({marking.edge_class, marking.edge_type, true, marking.id.value,
                     marking.outline_in_enu});
  }
  for (const Boundary& boundary : content_.boundaries) {
    edges.push_back({EdgeClass::kDrivableArea, EdgeType::kBoundary, boundary.closed,
                     boundary.id.value, boundary.points_in_enu});
  }
  return edges;
}

}  // namespace semedge::vehicle_sim
