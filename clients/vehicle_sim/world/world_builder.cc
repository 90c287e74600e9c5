#include "clients/vehicle_sim/world/world_builder.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <random>

// Boost.Geometry's envelope code trips GCC's maybe-uninitialized analysis.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <boost/geometry.hpp>
#include <boost/geometry/geometries/point_xy.hpp>
#include <boost/geometry/geometries/polygon.hpp>
#pragma GCC diagnostic pop

#include "absl/strings/str_format.h"
#include "clients/vehicle_sim/world/geometry.h"

namespace semedge::vehicle_sim {
namespace {

namespace bg = boost::geometry;
using BgPoint = bg::model::d2::point_xy<double>;
using BgPolygon = bg::model::polygon<BgPoint, /*ClockWise=*/false, /*Closed=*/true>;
using BgMultiPolygon = bg::model::multi_polygon<BgPolygon>;
using BgLinestring = bg::model::linestring<BgPoint>;

constexpr double kFeatureClearM = 0.5;
constexpr double kDegToRad = M_PI / 180.0;

// One end of a road at a node.
struct RoadEnd {
  int road = -1;
  bool at_start = true;
  // Direction leaving the node along the road (chord over the first metres).
  Eigen::Vector2d leaving = Eigen::Vector2d::UnitX();
  double angle_rad = 0.0;
};

// Approach features of one road end, in metres from the cut end.
struct EndFeatures {
  bool crosswalk = false;
  bool stop_line = false;
  std::vector<bool> arrows;  // per incoming lane, index from the right
  double line_start_m = kFeatureClearM;
};

BgPolygon ToBg(const Polyline2& ring) {
  BgPolygon polygon;
  for (const Eigen::Vector2d& p : ring) bg::append(polygon.outer(), BgPoint(p.x(), p.y()));
  bg::append(polygon.outer(), BgPoint(ring.front().x(), ring.front().y()));
  bg::correct(polygon);
  return polygon;
}

Polyline2 FromBg(const bg::model::ring<BgPoint, false, true>& ring) {
  Polyline2 out;
  for (const BgPoint& p : ring) out.emplace_back(p.x(), p.y());
  if (out.size() > 1 && (out.front() - out.back()).norm() < 1e-12) out.pop_back();
  return out;
}

Polyline2 MakeCcw(Polyline2 ring) {
  if (SignedArea(ring) < 0) std::reverse(ring.begin(), ring.end());
  return ring;
}

// Closed outline of a line painted at offset t from station s0 to s1.
Polyline2 LineOutline(const ReferenceLine& ref,
                      double s0_m,
                      double s1_m,
                      double t_m,
                      double width_m,
                      double spacing_m) {
  Polyline2 ring = ref.OffsetCurve(s0_m, s1_m, t_m - 0.5 * width_m, spacing_m);
  Polyline2 left = ref.OffsetCurve(s1_m, s0_m, t_m + 0.5 * width_m, spacing_m);
  ring.insert(ring.end(), left.begin(), left.end());
  return MakeCcw(ring);
}

// Maps a polygon given in (station, offset) coordinates, densifying its edges.
Polyline2 MapStPolygon(const ReferenceLine& ref, const Polyline2& ring_st, double spacing_m) {
  Polyline2 out;
  for (size_t i = 0; i < ring_st.size(); ++i) {
    const Eigen::Vector2d& a = ring_st[i];
    const Eigen::Vector2d& b = ring_st[(i + 1) % ring_st.size()];
    const int steps = std::max(1, static_cast<int>(std::ceil((b - a).norm() / spacing_m)));
    for (int k = 0; k < steps; ++k) {
      const Eigen::Vector2d st = a + (b - a) * (static_cast<double>(k) / steps);
      out.push_back(ref.FramePoint(st.x(), st.y()));
    }
  }
  return MakeCcw(out);
}

Polyline3 Lift(const GroundModel& ground, const Polyline2& points) {
  Polyline3 out;
  out.reserve(points.size());
  for (const Eigen::Vector2d& p : points) out.emplace_back(p.x(), p.y(), ground.Height(p));
  return out;
}

double SegmentSegmentDistance(const Eigen::Vector2d& a0,
                              const Eigen::Vector2d& a1,
                              const Eigen::Vector2d& b0,
                              const Eigen::Vector2d& b1) {
  auto cross = [](const Eigen::Vector2d& u, const Eigen::Vector2d& v) {
    return u.x() * v.y() - u.y() * v.x();
  };
  const double d1 = cross(a1 - a0, b0 - a0);
  const double d2 = cross(a1 - a0, b1 - a0);
  const double d3 = cross(b1 - b0, a0 - b0);
  const double d4 = cross(b1 - b0, a1 - b0);
  if (((d1 > 0) != (d2 > 0)) && ((d3 > 0) != (d4 > 0))) return 0.0;
  return std::min({DistanceToSegment(a0, b0, b1), DistanceToSegment(a1, b0, b1),
                   DistanceToSegment(b0, a0, a1), DistanceToSegment(b1, a0, a1)});
}

BgMultiPolygon UnionAll(std::vector<BgMultiPolygon> parts) {
  while (parts.size() > 1) {
    std::vector<BgMultiPolygon> next;
    for (size_t i = 0; i + 1 < parts.size(); i += 2) {
      BgMultiPolygon merged;
      bg::union_(parts[i], parts[i + 1], merged);
      next.push_back(std::move(merged));
    }
    if (parts.size() % 2 == 1) next.push_back(std::move(parts.back()));
    parts = std::move(next);
  }
  return parts.empty() ? BgMultiPolygon() : parts.front();
}

uint64_t MortonKey(const Eigen::Vector2d& p) {
  const auto spread = [](uint64_t v) {
    v &= 0xffffffff;
    v = (v | (v << 16)) & 0x0000ffff0000ffffULL;
    v = (v | (v << 8)) & 0x00ff00ff00ff00ffULL;
    v = (v | (v << 4)) & 0x0f0f0f0f0f0f0f0fULL;
    v = (v | (v << 2)) & 0x3333333333333333ULL;
    v = (v | (v << 1)) & 0x5555555555555555ULL;
    return v;
  };
  const uint64_t x = static_cast<uint64_t>(std::clamp(p.x() / 10.0 + 32768.0, 0.0, 65535.0));
  const uint64_t y = static_cast<uint64_t>(std::clamp(p.y() / 10.0 + 32768.0, 0.0, 65535.0));
  return spread(x) | (spread(y) << 1);
}

Polyline2 CubicBezier(const Eigen::Vector2d& p0,
                      const Eigen::Vector2d& p1,
                      const Eigen::Vector2d& p2,
                      const Eigen::Vector2d& p3,
                      int steps) {
  Polyline2 out;
  for (int i = 0; i <= steps; ++i) {
    const double u = static_cast<double>(i) / steps;
    const double v = 1 - u;
    out.push_back(v * v * v * p0 + 3 * v * v * u * p1 + 3 * v * u * u * p2 + u * u * u * p3);
  }
  return out;
}

bool IsFast(RoadClass road_class) {
  return road_class == RoadClass::kMotorway || road_class == RoadClass::kTrunk;
}

}  // namespace

absl::Status WorldBuilder::Options::Validate() const {
  if (absl::Status s = terrain.Validate(); !s.ok()) return s;
  if (absl::Status s = ground.Validate(); !s.ok()) return s;
  if (absl::Status s = cleanup.Validate(); !s.ok()) return s;
  auto positive = [](double v, const char* name) {
    return v > 0 ? absl::OkStatus()
                 : absl::InvalidArgumentError(absl::StrFormat("%s must be > 0", name));
  };
  for (const auto& [value, name] : std::vector<std::pair<double, const char*>>{
           {corner_radius_m, "corner_radius_m"},
           {reference_spacing_m, "reference_spacing_m"},
           {marking_vertex_spacing_m, "marking_vertex_spacing_m"},
           {line_width_m, "line_width_m"},
           {urban_dash_m, "urban_dash_m"},
           {urban_gap_m, "urban_gap_m"},
           {fast_dash_m, "fast_dash_m"},
           {fast_gap_m, "fast_gap_m"},
           {crosswalk_bar_width_m, "crosswalk_bar_width_m"},
           {crosswalk_bar_gap_m, "crosswalk_bar_gap_m"},
           {crosswalk_length_m, "crosswalk_length_m"},
           {stop_line_depth_m, "stop_line_depth_m"},
           {arrow_length_m, "arrow_length_m"},
           {arrow_head_width_m, "arrow_head_width_m"},
           {landmark_spacing_m, "landmark_spacing_m"},
           {mesh_station_spacing_m, "mesh_station_spacing_m"},
           {mesh_max_junction_edge_m, "mesh_max_junction_edge_m"}}) {
    if (absl::Status s = positive(value, name); !s.ok()) return s;
  }
  if (!(min_crossfall >= 0 && max_crossfall >= min_crossfall && max_crossfall < 0.1)) {
    return absl::InvalidArgumentError("need 0 <= min_crossfall <= max_crossfall < 0.1");
  }
  if (!(junction_margin_m >= 0)) return absl::InvalidArgumentError("junction_margin_m must be >= 0");
  if (!(edge_line_inset_m >= 0)) return absl::InvalidArgumentError("edge_line_inset_m must be >= 0");
  for (double p : {crosswalk_probability, stop_line_probability, arrow_probability, pole_fraction}) {
    if (!(p >= 0 && p <= 1)) return absl::InvalidArgumentError("probabilities must be in [0, 1]");
  }
  if (!(landmark_min_offset_m > 0 && landmark_max_offset_m >= landmark_min_offset_m)) {
    return absl::InvalidArgumentError("need 0 < landmark_min_offset_m <= landmark_max_offset_m");
  }
  if (!(landmark_min_height_m >= 0 && landmark_max_height_m >= landmark_min_height_m)) {
    return absl::InvalidArgumentError("need 0 <= landmark_min_height_m <= landmark_max_height_m");
  }
  return absl::OkStatus();
}

absl::StatusOr<World> WorldBuilder::Build(RoadNetworkSpec spec,
                                          const EnuFrame& frame,
                                          const Options& options,
                                          uint64_t seed) {
  const auto start_time = std::chrono::steady_clock::now();
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  CleanUpNetwork(options.cleanup, &spec);
  if (spec.roads.empty()) return absl::InvalidArgumentError("road network has no roads");

  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  absl::StatusOr<Terrain> terrain = Terrain::Create(options.terrain, rng());
  if (!terrain.ok()) return terrain.status();

  World::Content content{frame, GroundModel(), {}, {}, {}, {}, {}, {}, {}, {}, {}};

  // Nodes and roads.
  std::map<int64_t, int> node_of_key;
  for (const auto& [key, position] : spec.nodes) {
    Node node;
    node.id = NodeId(static_cast<int32_t>(content.nodes.size()));
    node.position_in_enu = position;
    node_of_key[key] = node.id.value;
    content.nodes.push_back(node);
  }
  std::vector<ReferenceLine> refs;
  for (const RoadSpec& road_spec : spec.roads) {
    Road road;
    road.id = RoadId(static_cast<int32_t>(content.roads.size()));
    road.from_node = NodeId(node_of_key.at(road_spec.from_node));
    road.to_node = NodeId(node_of_key.at(road_spec.to_node));
    road.road_class = road_spec.road_class;
    road.lanes_forward = road_spec.lanes_forward;
    road.lanes_backward = road_spec.lanes_backward;
    road.lane_width_m = road_spec.lane_width_m;
    road.speed_limit_mps = road_spec.speed_limit_mps;
    const double radius_m = std::max(options.corner_radius_m, 0.75 * road.width_m());
    road.reference_in_enu = DensifyPolyline(
        RoundCorners(road_spec.polyline_in_enu, radius_m, 5 * kDegToRad), options.reference_spacing_m);
    refs.emplace_back(road.reference_in_enu);
    road.reference_in_enu = refs.back().points();
    road.crossfall =
        options.min_crossfall + unit(rng) * (options.max_crossfall - options.min_crossfall);
    if (road.lanes_forward > 0 && road.lanes_backward > 0) {
      road.crossfall_profile = CrossfallProfile::kCrown;
    } else {
      road.crossfall_profile =
          unit(rng) < 0.5 ? CrossfallProfile::kFallsLeft : CrossfallProfile::kFallsRight;
    }
    content.nodes[road.from_node.value].roads.push_back(road.id);
    content.nodes[road.to_node.value].roads.push_back(road.id);
    road.start_station_m = 0.0;
    road.end_station_m = refs.back().length_m();
    content.roads.push_back(std::move(road));
  }

  // Road ends per node, sorted counterclockwise.
  std::vector<std::vector<RoadEnd>> ends(content.nodes.size());
  for (const Road& road : content.roads) {
    const ReferenceLine& ref = refs[road.id.value];
    const double look_m = std::min(10.0, 0.5 * ref.length_m());
    for (bool at_start : {true, false}) {
      RoadEnd end;
      end.road = road.id.value;
      end.at_start = at_start;
      const NodeId node = at_start ? road.from_node : road.to_node;
      const Eigen::Vector2d far = ref.PointAt(at_start ? look_m : ref.length_m() - look_m);
      end.leaving = (far - content.nodes[node.value].position_in_enu).normalized();
      end.angle_rad = std::atan2(end.leaving.y(), end.leaving.x());
      ends[node.value].push_back(end);
    }
  }
  for (auto& node_ends : ends) {
    std::sort(node_ends.begin(), node_ends.end(), [](const RoadEnd& a, const RoadEnd& b) {
      return a.angle_rad < b.angle_rad;
    });
  }
  for (Node& node : content.nodes) node.is_junction = ends[node.id.value].size() >= 2;

  // Cut-back radii: each end's pavement must clear every other road at the node.
  for (const Node& node : content.nodes) {
    if (!node.is_junction) continue;
    for (const RoadEnd& end : ends[node.id.value]) {
      const Road& road = content.roads[end.road];
      const ReferenceLine& ref = refs[end.road];
      const double h = 0.5 * road.width_m();
      const bool other_end_junction =
          ends[(end.at_start ? road.to_node : road.from_node).value].size() >= 2;
      const double max_cut_m =
          std::max(0.0, (other_end_junction ? 0.5 * ref.length_m() : ref.length_m()) - 0.5);
      double cut_m = 0.0;
      for (double u = 0.0; u <= max_cut_m; u += 0.5) {
        const double s = end.at_start ? u : ref.length_m() - u;
        const Eigen::Vector2d a = ref.FramePoint(s, -h);
        const Eigen::Vector2d b = ref.FramePoint(s, h);
        bool conflict = false;
        for (const RoadEnd& other : ends[node.id.value]) {
          if (other.road == end.road && other.at_start == end.at_start) continue;
          const ReferenceLine& other_ref = refs[other.road];
          const double other_h = 0.5 * content.roads[other.road].width_m();
          const std::vector<double>& st = other_ref.stations_m();
          for (int i = 0; i < other_ref.num_segments() && !conflict; ++i) {
            const double dist_from_end =
                other.at_start ? st[i] : other_ref.length_m() - st[i + 1];
            if (dist_from_end > 80.0) continue;
            // A road's own far end may come back near (loops); only look near this node.
            if (other.road == end.road &&
                std::abs((other.at_start ? st[i] : other_ref.length_m() - st[i + 1])) > 40.0) {
              continue;
            }
            if (SegmentSegmentDistance(a, b, other_ref.points()[i], other_ref.points()[i + 1]) <
                other_h) {
              conflict = true;
            }
          }
          if (conflict) break;
        }
        if (!conflict) {
          cut_m = u;
          break;
        }
        cut_m = u;
      }
      cut_m = std::min(cut_m + options.junction_margin_m, max_cut_m);
      Road& mutable_road = content.roads[end.road];
      if (end.at_start) {
        mutable_road.start_station_m = cut_m;
      } else {
        mutable_road.end_station_m = ref.length_m() - cut_m;
      }
    }
  }

  // Ground model.
  std::vector<GroundModel::RoadProfile> profiles;
  for (const Road& road : content.roads) {
    GroundModel::RoadProfile profile;
    profile.reference = refs[road.id.value];
    profile.half_width_m = 0.5 * road.width_m();
    profile.crossfall = road.crossfall;
    profile.profile = road.crossfall_profile;
    const NodeId end_nodes[2] = {road.from_node, road.to_node};
    const double radii[2] = {road.start_station_m,
                             refs[road.id.value].length_m() - road.end_station_m};
    for (int k = 0; k < 2; ++k) {
      const Node& node = content.nodes[end_nodes[k].value];
      profile.ends[k].present = node.is_junction;
      profile.ends[k].radius_m = radii[k];
    }
    profiles.push_back(std::move(profile));
  }
  content.ground = GroundModel(*terrain, std::move(profiles), options.ground);
  const GroundModel& ground = content.ground;

  // Pavement patches.
  for (const Road& road : content.roads) {
    const ReferenceLine& ref = refs[road.id.value];
    if (road.end_station_m - road.start_station_m < 0.05) continue;
    const double h = 0.5 * road.width_m();
    Polyline2 ring =
        ref.OffsetCurve(road.start_station_m, road.end_station_m, -h, options.reference_spacing_m);
    const Polyline2 left =
        ref.OffsetCurve(road.end_station_m, road.start_station_m, h, options.reference_spacing_m);
    ring.insert(ring.end(), left.begin(), left.end());
    content.patches.push_back({road.id, NodeId(), MakeCcw(RemoveNearDuplicates(ring, 1e-4))});
  }
  // Junction areas: cut ends joined corner to corner by curb curves.
  for (const Node& node : content.nodes) {
    if (!node.is_junction) continue;
    const std::vector<RoadEnd>& node_ends = ends[node.id.value];
    struct Corner {
      Eigen::Vector2d right, left, tangent_leaving;
    };
    std::vector<Corner> corners;
    for (const RoadEnd& end : node_ends) {
      const Road& road = content.roads[end.road];
      const ReferenceLine& ref = refs[end.road];
      const double h = 0.5 * road.width_m();
      const double s = end.at_start ? road.start_station_m : road.end_station_m;
      const double sign = end.at_start ? 1.0 : -1.0;
      corners.push_back({ref.FramePoint(s, -sign * h), ref.FramePoint(s, sign * h),
                         sign * ref.TangentAt(s)});
    }
    Polyline2 ring;
    for (size_t i = 0; i < corners.size(); ++i) {
      const Corner& a = corners[i];
      const Corner& b = corners[(i + 1) % corners.size()];
      ring.push_back(a.right);
      ring.push_back(a.left);
      // Curb curve from a.left to b.right: the edge lines extended into the
      // junction meet at the control point of a quadratic Bezier.
      const Eigen::Vector2d da = -a.tangent_leaving;
      const Eigen::Vector2d db = -b.tangent_leaving;
      const double denom = da.x() * db.y() - da.y() * db.x();
      if (std::abs(denom) > 1e-3) {
        const Eigen::Vector2d w = b.right - a.left;
        const double ta = (w.x() * db.y() - w.y() * db.x()) / denom;
        const double tb = (w.x() * da.y() - w.y() * da.x()) / denom;
        const double chord = w.norm();
        if (ta > 0 && tb > 0 && ta < 3 * chord + 5 && tb < 3 * chord + 5) {
          const Eigen::Vector2d control = a.left + ta * da;
          constexpr int kSteps = 8;
          for (int k = 1; k < kSteps; ++k) {
            const double u = static_cast<double>(k) / kSteps;
            ring.push_back((1 - u) * (1 - u) * a.left + 2 * u * (1 - u) * control + u * u * b.right);
          }
        }
      }
    }
    ring = RemoveNearDuplicates(ring, 1e-4);
    if (ring.size() >= 2 && (ring.front() - ring.back()).norm() < 1e-4) ring.pop_back();
    BgPolygon polygon = ToBg(ring);
    if (!bg::is_valid(polygon) || ring.size() < 3) ring = ConvexHull(ring);
    if (ring.size() < 3) continue;
    content.patches.push_back({RoadId(), node.id, MakeCcw(ring)});
  }

  // Drivable-area boundary: the union of all patches.
  {
    std::vector<std::pair<uint64_t, BgMultiPolygon>> keyed;
    for (const SurfacePatch& patch : content.patches) {
      BgPolygon polygon = ToBg(patch.ring_in_enu);
      BgMultiPolygon multi;
      if (bg::is_valid(polygon)) {
        multi.push_back(polygon);
      } else if (patch.road.valid()) {
        // Pavement folding over itself on a tight bend: buffer the axis instead.
        const Road& road = content.roads[patch.road.value];
        BgLinestring axis;
        for (const Eigen::Vector2d& p : refs[road.id.value].OffsetCurve(
                 road.start_station_m, road.end_station_m, 0.0, options.reference_spacing_m)) {
          bg::append(axis, BgPoint(p.x(), p.y()));
        }
        bg::buffer(axis, multi, bg::strategy::buffer::distance_symmetric<double>(0.5 * road.width_m()),
                   bg::strategy::buffer::side_straight(), bg::strategy::buffer::join_miter(),
                   bg::strategy::buffer::end_flat(), bg::strategy::buffer::point_square());
      }
      if (multi.empty()) continue;
      Eigen::Vector2d centroid = Eigen::Vector2d::Zero();
      for (const Eigen::Vector2d& p : patch.ring_in_enu) centroid += p;
      centroid /= static_cast<double>(patch.ring_in_enu.size());
      keyed.emplace_back(MortonKey(centroid), std::move(multi));
    }
    std::stable_sort(keyed.begin(), keyed.end(),
                     [](const auto& a, const auto& b) { return a.first < b.first; });
    std::vector<BgMultiPolygon> parts;
    for (auto& [key, multi] : keyed) parts.push_back(std::move(multi));
    const BgMultiPolygon area = UnionAll(std::move(parts));
    auto add_ring = [&](const Polyline2& ring, bool is_hole) {
      if (ring.size() < 3) return;
      Polyline2 closed = ring;
      closed.push_back(ring.front());
      Polyline2 dense = DensifyPolyline(closed, options.marking_vertex_spacing_m);
      dense.pop_back();
      Boundary boundary;
      boundary.id = BoundaryId(static_cast<int32_t>(content.boundaries.size()));
      boundary.closed = true;
      boundary.is_hole = is_hole;
      boundary.points_in_enu = Lift(ground, dense);
      content.boundaries.push_back(std::move(boundary));
    };
    for (const BgPolygon& polygon : area) {
      add_ring(FromBg(polygon.outer()), false);
      for (const auto& inner : polygon.inners()) add_ring(FromBg(inner), true);
    }
  }

  // Road lanes: forward lanes right of the divider, backward lanes left of it.
  for (Road& road : content.roads) {
    const ReferenceLine& ref = refs[road.id.value];
    if (road.end_station_m - road.start_station_m < 0.05) continue;
    const double half_m = 0.5 * road.width_m();
    for (bool forward : {true, false}) {
      const int count = forward ? road.lanes_forward : road.lanes_backward;
      for (int k = 0; k < count; ++k) {
        Lane lane;
        lane.id = LaneId(static_cast<int32_t>(content.lanes.size()));
        lane.road = road.id;
        lane.from_node = forward ? road.from_node : road.to_node;
        lane.to_node = forward ? road.to_node : road.from_node;
        lane.index_from_right = k;
        lane.forward = forward;
        lane.road_class = road.road_class;
        lane.width_m = road.lane_width_m;
        lane.speed_limit_mps = road.speed_limit_mps;
        const double t_m = forward ? -half_m + (k + 0.5) * road.lane_width_m
                                   : half_m - (k + 0.5) * road.lane_width_m;
        const Polyline2 line =
            forward ? ref.OffsetCurve(road.start_station_m, road.end_station_m, t_m,
                                      options.marking_vertex_spacing_m)
                    : ref.OffsetCurve(road.end_station_m, road.start_station_m, t_m,
                                      options.marking_vertex_spacing_m);
        lane.centerline_in_enu = Lift(ground, line);
        lane.length_m = PolylineLength(lane.centerline_in_enu);
        road.lanes.push_back(lane.id);
        content.lanes.push_back(std::move(lane));
      }
    }
  }
  const int num_road_lanes = static_cast<int>(content.lanes.size());
  // Lanes of `road` leaving (or entering) through the end `at_start`, by index from the right.
  auto end_lanes = [&](const Road& road, bool at_start, bool leaving) {
    std::vector<LaneId> out;
    const bool want_forward = at_start == leaving;
    for (LaneId id : road.lanes) {
      if (content.lanes[id.value].forward == want_forward) out.push_back(id);
    }
    return out;
  };
  // Connectors through junctions; U-turns only at dead ends.
  for (const Node& node : content.nodes) {
    const std::vector<RoadEnd>& node_ends = ends[node.id.value];
    for (const RoadEnd& in_end : node_ends) {
      const std::vector<LaneId> incoming =
          end_lanes(content.roads[in_end.road], in_end.at_start, /*leaving=*/false);
      for (const RoadEnd& out_end : node_ends) {
        const bool same_end = out_end.road == in_end.road && out_end.at_start == in_end.at_start;
        if (same_end != !node.is_junction) continue;
        const std::vector<LaneId> outgoing =
            end_lanes(content.roads[out_end.road], out_end.at_start, /*leaving=*/true);
        if (outgoing.empty()) continue;
        for (LaneId in_id : incoming) {
          const int k = std::min(content.lanes[in_id.value].index_from_right,
                                 static_cast<int>(outgoing.size()) - 1);
          const LaneId out_id = outgoing[k];
          const Polyline3& a = content.lanes[in_id.value].centerline_in_enu;
          const Polyline3& b = content.lanes[out_id.value].centerline_in_enu;
          if (a.size() < 2 || b.size() < 2) continue;
          const Eigen::Vector2d p0 = a.back().head<2>();
          const Eigen::Vector2d t0 = (a.back() - a[a.size() - 2]).head<2>().normalized();
          const Eigen::Vector2d p3 = b.front().head<2>();
          const Eigen::Vector2d t3 = (b[1] - b[0]).head<2>().normalized();
          const double reach_m = std::max((p3 - p0).norm() / 3.0, same_end ? 0.6 * content.roads[in_end.road].width_m() : 0.5);
          const int steps = std::max(4, static_cast<int>(std::ceil(3 * reach_m)));
          Polyline2 curve = CubicBezier(p0, p0 + reach_m * t0, p3 - reach_m * t3, p3, steps);
          Lane connector;
          connector.id = LaneId(static_cast<int32_t>(content.lanes.size()));
          connector.junction = node.id;
          connector.from_node = node.id;
          connector.to_node = node.id;
          connector.index_from_right = content.lanes[in_id.value].index_from_right;
          connector.road_class = content.lanes[in_id.value].road_class;
          connector.width_m = content.lanes[in_id.value].width_m;
          connector.speed_limit_mps = content.lanes[in_id.value].speed_limit_mps;
          connector.centerline_in_enu = Lift(ground, curve);
          // Share end points exactly with the lanes they join.
          connector.centerline_in_enu.front() = a.back();
          connector.centerline_in_enu.back() = b.front();
          connector.length_m = PolylineLength(connector.centerline_in_enu);
          connector.successors.push_back(out_id);
          content.lanes[in_id.value].successors.push_back(connector.id);
          content.lanes.push_back(std::move(connector));
        }
      }
    }
  }

  // Approach features at junctions where three or more road ends meet.
  std::map<std::pair<int, bool>, EndFeatures> features;
  for (const Node& node : content.nodes) {
    if (ends[node.id.value].size() < 3) continue;
    for (const RoadEnd& end : ends[node.id.value]) {
      const Road& road = content.roads[end.road];
      EndFeatures f;
      const int incoming = end.at_start ? road.lanes_backward : road.lanes_forward;
      f.crosswalk = unit(rng) < options.crosswalk_probability;
      f.stop_line = incoming > 0 && unit(rng) < options.stop_line_probability;
      for (int k = 0; k < incoming; ++k) f.arrows.push_back(unit(rng) < options.arrow_probability);
      double u = kFeatureClearM;
      if (f.crosswalk) u += options.crosswalk_length_m + 1.0;
      if (f.stop_line) u += options.stop_line_depth_m + 0.5;
      f.line_start_m = u;
      features[{end.road, end.at_start}] = f;
    }
  }

  // Markings.
  auto add_marking = [&](EdgeClass edge_class, EdgeType edge_type, RoadId road,
                         const Polyline2& ring) {
    Marking marking;
    marking.id = MarkingId(static_cast<int32_t>(content.markings.size()));
    marking.edge_class = edge_class;
    marking.edge_type = edge_type;
    marking.road = road;
    marking.outline_in_enu = Lift(ground, ring);
    content.markings.push_back(std::move(marking));
  };
  const double spacing_m = options.marking_vertex_spacing_m;
  const double lw = options.line_width_m;
  for (const Road& road : content.roads) {
    const ReferenceLine& ref = refs[road.id.value];
    const double s0 = road.start_station_m;
    const double s1 = road.end_station_m;
    const double half_m = 0.5 * road.width_m();
    EndFeatures fa;
    EndFeatures fb;
    if (auto it = features.find({road.id.value, true}); it != features.end()) fa = it->second;
    if (auto it = features.find({road.id.value, false}); it != features.end()) fb = it->second;
    // Drop features where the road is too short to hold them and some line.
    const double needed_m = fa.line_start_m + fb.line_start_m + options.arrow_length_m + 2.0;
    if (s1 - s0 < needed_m) {
      fa = EndFeatures();
      fb = EndFeatures();
    }
    const double line_s0 = s0 + fa.line_start_m;
    const double line_s1 = s1 - fb.line_start_m;
    if (line_s1 - line_s0 < 1.0) continue;
    const double dash_m = IsFast(road.road_class) ? options.fast_dash_m : options.urban_dash_m;
    const double gap_m = IsFast(road.road_class) ? options.fast_gap_m : options.urban_gap_m;
    auto add_solid = [&](double t_m) {
      add_marking(EdgeClass::kLaneMarking, EdgeType::kSolid, road.id,
                  LineOutline(ref, line_s0, line_s1, t_m, lw, spacing_m));
    };
    auto add_dashed = [&](double t_m) {
      for (double s = line_s0; s < line_s1; s += dash_m + gap_m) {
        const double end_m = std::min(s + dash_m, line_s1);
        if (end_m - s < 0.5) break;
        add_marking(EdgeClass::kLaneMarking, EdgeType::kDash, road.id,
                    LineOutline(ref, s, end_m, t_m, lw, spacing_m));
      }
    };
    const double edge_t = half_m - options.edge_line_inset_m - 0.5 * lw;
    add_solid(-edge_t);
    add_solid(edge_t);
    for (int k = 0; k + 1 < road.lanes_forward; ++k) add_dashed(-half_m + (k + 1) * road.lane_width_m);
    for (int k = 0; k + 1 < road.lanes_backward; ++k) add_dashed(half_m - (k + 1) * road.lane_width_m);
    if (road.lanes_forward > 0 && road.lanes_backward > 0) {
      const bool solid = options.solid_centre_on_multilane &&
                         (road.lanes_forward >= 2 || road.lanes_backward >= 2);
      solid ? add_solid(road.divider_offset_m()) : add_dashed(road.divider_offset_m());
    }
    // Approach features, laid out in metres u from the cut end.
    for (bool at_start : {true, false}) {
      const EndFeatures& f = at_start ? fa : fb;
      auto station = [&](double u) { return at_start ? s0 + u : s1 - u; };
      double u = kFeatureClearM;
      if (f.crosswalk) {
        const double avail_m = road.width_m() - 2 * options.edge_line_inset_m;
        const double pitch_m = options.crosswalk_bar_width_m + options.crosswalk_bar_gap_m;
        const int bars = static_cast<int>(std::floor((avail_m + options.crosswalk_bar_gap_m) / pitch_m));
        const double total_m = bars * pitch_m - options.crosswalk_bar_gap_m;
        for (int k = 0; k < bars; ++k) {
          const double t0 = -0.5 * total_m + k * pitch_m;
          const double t1 = t0 + options.crosswalk_bar_width_m;
          const double sa = station(u);
          const double sb = station(u + options.crosswalk_length_m);
          add_marking(EdgeClass::kCrosswalk, EdgeType::kCrosswalkBar, road.id,
                      MapStPolygon(ref, {{sa, t0}, {sb, t0}, {sb, t1}, {sa, t1}}, spacing_m));
        }
        u += options.crosswalk_length_m + 1.0;
      }
      // Incoming lanes at this end: backward lanes at the start, forward at the end.
      const bool two_way = road.lanes_forward > 0 && road.lanes_backward > 0;
      double band_lo = at_start ? road.divider_offset_m() : -half_m;
      double band_hi = at_start ? half_m : road.divider_offset_m();
      if (f.stop_line) {
        const double lo = band_lo + (at_start && two_way ? 0.5 * lw + 0.05 : options.edge_line_inset_m);
        const double hi = band_hi - (!at_start && two_way ? 0.5 * lw + 0.05 : options.edge_line_inset_m);
        const double sa = station(u);
        const double sb = station(u + options.stop_line_depth_m);
        add_marking(EdgeClass::kStopLine, EdgeType::kStopLine, road.id,
                    MapStPolygon(ref, {{sa, lo}, {sb, lo}, {sb, hi}, {sa, hi}}, spacing_m));
        u += options.stop_line_depth_m + 0.5;
      }
      for (size_t k = 0; k < f.arrows.size(); ++k) {
        if (!f.arrows[k]) continue;
        // Lane k from the right in the direction of travel.
        const double t_lane = at_start ? half_m - (k + 0.5) * road.lane_width_m
                                       : -half_m + (k + 0.5) * road.lane_width_m;
        const double len = options.arrow_length_m;
        const double head = options.arrow_head_width_m;
        const double shaft = 0.3;
        const double head_start = 0.6 * len;
        // Arrow in (a along travel from the tail, v left of travel); tip nearest the junction.
        const Polyline2 arrow_av = {{0, -shaft / 2},       {head_start, -shaft / 2},
                                    {head_start, -head / 2}, {len, 0},
                                    {head_start, head / 2},  {head_start, shaft / 2},
                                    {0, shaft / 2}};
        Polyline2 arrow_st;
        for (const Eigen::Vector2d& av : arrow_av) {
          const double s = station(u + len - av.x());
          const double t = at_start ? t_lane - av.y() : t_lane + av.y();
          arrow_st.emplace_back(s, t);
        }
        add_marking(EdgeClass::kArrow, EdgeType::kArrow, road.id,
                    MapStPolygon(ref, arrow_st, 0.5 * spacing_m));
      }
    }
  }

  // Landmarks beside the roads, never on any pavement or junction area.
  GridIndex patch_index(20.0);
  for (size_t i = 0; i < content.patches.size(); ++i) {
    const Polyline2& ring = content.patches[i].ring_in_enu;
    Eigen::Vector2d lo = ring[0], hi = ring[0];
    for (const Eigen::Vector2d& p : ring) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    patch_index.InsertBox(static_cast<int>(i), lo, hi);
  }
  auto near_road = [&](const Eigen::Vector2d& p, double clearance_m) {
    const Eigen::Vector2d r(clearance_m, clearance_m);
    for (int i : patch_index.QueryBox(p - r, p + r)) {
      const Polyline2& ring = content.patches[i].ring_in_enu;
      if (PointInRing(p, ring) || DistanceToPolyline(p, ring, true) < clearance_m) return true;
    }
    return false;
  };
  auto add_landmark = [&](LandmarkKind kind, const Eigen::Vector2d& xy, double height_m) {
    Landmark landmark;
    landmark.id = LandmarkId(static_cast<int32_t>(content.landmarks.size()));
    landmark.kind = kind;
    landmark.point_in_enu = Eigen::Vector3d(xy.x(), xy.y(), ground.Height(xy) + height_m);
    for (int w = 0; w < 4; ++w) {
      const uint64_t bits = rng();
      for (int b = 0; b < 8; ++b) landmark.descriptor[w * 8 + b] = static_cast<uint8_t>(bits >> (8 * b));
    }
    content.landmarks.push_back(landmark);
  };
  auto height = [&]() {
    return options.landmark_min_height_m +
           unit(rng) * (options.landmark_max_height_m - options.landmark_min_height_m);
  };
  for (const Road& road : content.roads) {
    const ReferenceLine& ref = refs[road.id.value];
    const double half_m = 0.5 * road.width_m();
    for (double side : {-1.0, 1.0}) {
      for (double s = unit(rng) * options.landmark_spacing_m; s < ref.length_m();
           s += options.landmark_spacing_m * (0.5 + unit(rng))) {
        const bool pole = unit(rng) < options.pole_fraction;
        const double offset_m =
            options.landmark_min_offset_m +
            unit(rng) * (options.landmark_max_offset_m - options.landmark_min_offset_m);
        const Eigen::Vector2d xy = ref.FramePoint(s, side * (half_m + offset_m));
        if (near_road(xy, 0.8 * options.landmark_min_offset_m)) continue;
        if (pole) {
          const int points = 2 + static_cast<int>(unit(rng) * 2);
          for (int k = 0; k < points; ++k) add_landmark(LandmarkKind::kPole, xy, height());
        } else {
          const Eigen::Vector2d along = ref.TangentAt(s);
          const int points = 1 + static_cast<int>(unit(rng) * 2);
          for (int k = 0; k < points; ++k) {
            add_landmark(LandmarkKind::kFacade, xy + along * (unit(rng) * 2 - 1), height());
          }
        }
      }
    }
  }

  // Surface mesh: pavement strips with columns at every crease, plus shoulders.
  for (const Road& road : content.roads) {
    const ReferenceLine& ref = refs[road.id.value];
    const double s0 = road.start_station_m;
    const double s1 = road.end_station_m;
    if (s1 - s0 < 0.05) continue;
    const double half_m = 0.5 * road.width_m();
    std::vector<double> columns = {-half_m - options.ground.shoulder_m, -half_m, 0.0, half_m,
                                   half_m + options.ground.shoulder_m, road.divider_offset_m()};
    // Lane boundaries and lane middles: the crossfall fade is bilinear in (s, t).
    for (int k = 1; k < 2 * (road.lanes_forward + road.lanes_backward); ++k) {
      columns.push_back(-half_m + 0.5 * k * road.lane_width_m);
    }
    std::sort(columns.begin(), columns.end());
    columns.erase(std::unique(columns.begin(), columns.end(),
                              [](double a, double b) { return std::abs(a - b) < 1e-6; }),
                  columns.end());
    std::vector<double> stations = {s0};
    for (double s : ref.stations_m()) {
      if (s > s0 + 1e-6 && s < s1 - 1e-6) stations.push_back(s);
    }
    stations.push_back(s1);
    // Finer stations on the crossfall ramps next to junction areas.
    const double ramp_m = options.ground.junction_ramp_m;
    const bool ramp_start = content.nodes[road.from_node.value].is_junction;
    const bool ramp_end = content.nodes[road.to_node.value].is_junction;
    auto spacing_at = [&](double s) {
      const bool on_ramp = (ramp_start && s < s0 + ramp_m + 1) || (ramp_end && s > s1 - ramp_m - 1);
      return on_ramp ? std::min(0.5, options.mesh_station_spacing_m) : options.mesh_station_spacing_m;
    };
    // The ends of the ramps are creases of the surface: make them mesh rows.
    for (double crease : {s0 + ramp_m, s1 - ramp_m}) {
      if (crease > s0 + 1e-6 && crease < s1 - 1e-6) stations.push_back(crease);
    }
    std::sort(stations.begin(), stations.end());
    std::vector<double> dense = {s0};
    for (size_t i = 1; i < stations.size(); ++i) {
      const int steps = std::max(
          1, static_cast<int>(std::ceil((stations[i] - stations[i - 1]) / spacing_at(stations[i - 1]))));
      for (int k = 1; k <= steps; ++k) {
        dense.push_back(stations[i - 1] + (stations[i] - stations[i - 1]) * k / steps);
      }
    }
    std::vector<Eigen::Vector3d> previous;
    for (size_t i = 0; i < dense.size(); ++i) {
      std::vector<Eigen::Vector3d> row;
      for (double t : columns) {
        const Eigen::Vector2d xy = ref.FramePoint(dense[i], t);
        row.emplace_back(xy.x(), xy.y(), ground.Height(xy));
      }
      if (i > 0) {
        for (size_t k = 0; k + 1 < columns.size(); ++k) {
          const bool paved = columns[k] >= -half_m - 1e-9 && columns[k + 1] <= half_m + 1e-9;
          content.surface_triangles.push_back({{previous[k], row[k], row[k + 1]}, road.id, paved});
          content.surface_triangles.push_back({{previous[k], row[k + 1], previous[k + 1]}, road.id, paved});
        }
      }
      previous = std::move(row);
    }
  }
  // Junction areas: ear clipping, then a uniform subdivision per junction.
  for (const SurfacePatch& patch : content.patches) {
    if (patch.road.valid()) continue;
    const Polyline2& ring = patch.ring_in_enu;
    const std::vector<std::array<int, 3>> triangles = TriangulateRing(ring);
    double longest_m = 0.0;
    for (const auto& tri : triangles) {
      for (int e = 0; e < 3; ++e) longest_m = std::max(longest_m, (ring[tri[e]] - ring[tri[(e + 1) % 3]]).norm());
    }
    const int n = std::max(1, static_cast<int>(std::ceil(longest_m / options.mesh_max_junction_edge_m)));
    for (const auto& tri : triangles) {
      const Eigen::Vector2d& a = ring[tri[0]];
      const Eigen::Vector2d ab = (ring[tri[1]] - a) / n;
      const Eigen::Vector2d ac = (ring[tri[2]] - a) / n;
      auto vertex = [&](int i, int j) {
        const Eigen::Vector2d xy = a + i * ab + j * ac;
        return Eigen::Vector3d(xy.x(), xy.y(), ground.Height(xy));
      };
      for (int i = 0; i < n; ++i) {
        for (int j = 0; i + j < n; ++j) {
          content.surface_triangles.push_back({{vertex(i, j), vertex(i + 1, j), vertex(i, j + 1)}, RoadId(), true});
          if (i + j + 1 < n) {
            content.surface_triangles.push_back(
                {{vertex(i + 1, j), vertex(i + 1, j + 1), vertex(i, j + 1)}, RoadId(), true});
          }
        }
      }
    }
  }

  WorldSummary& summary = content.summary;
  summary.num_nodes = static_cast<int>(content.nodes.size());
  for (const Node& node : content.nodes) summary.num_junctions += node.is_junction ? 1 : 0;
  summary.num_roads = static_cast<int>(content.roads.size());
  for (const Road& road : content.roads) summary.road_length_m += refs[road.id.value].length_m();
  summary.num_lanes = num_road_lanes;
  summary.num_connectors = static_cast<int>(content.lanes.size()) - num_road_lanes;
  for (int i = 0; i < num_road_lanes; ++i) summary.lane_length_m += content.lanes[i].length_m;
  summary.num_markings = static_cast<int>(content.markings.size());
  for (const Marking& marking : content.markings) {
    summary.num_crosswalk_bars += marking.edge_type == EdgeType::kCrosswalkBar ? 1 : 0;
    summary.num_stop_lines += marking.edge_type == EdgeType::kStopLine ? 1 : 0;
    summary.num_arrows += marking.edge_type == EdgeType::kArrow ? 1 : 0;
  }
  summary.num_boundaries = static_cast<int>(content.boundaries.size());
  summary.num_landmarks = static_cast<int>(content.landmarks.size());
  summary.num_surface_triangles = static_cast<int>(content.surface_triangles.size());
  summary.build_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_time).count();
  return World(std::move(content));
}

}  // namespace semedge::vehicle_sim
