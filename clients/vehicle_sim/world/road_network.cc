#include "clients/vehicle_sim/world/road_network.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <tuple>

#include "clients/vehicle_sim/world/geometry.h"
#include "clients/vehicle_sim/world/grid_index.h"

namespace semedge::vehicle_sim {
namespace {

double Cross(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return a.x() * b.y() - a.y() * b.x();
}

bool SameAttributes(const RoadSpec& a, const RoadSpec& b) {
  return a.road_class == b.road_class && a.lane_width_m == b.lane_width_m &&
         a.speed_limit_mps == b.speed_limit_mps;
}

void Reverse(RoadSpec* road) {
  std::swap(road->from_node, road->to_node);
  std::reverse(road->polyline_in_enu.begin(), road->polyline_in_enu.end());
  std::swap(road->lanes_forward, road->lanes_backward);
}

int64_t Find(std::map<int64_t, int64_t>* parent, int64_t key) {
  int64_t root = key;
  while ((*parent)[root] != root) root = (*parent)[root];
  while ((*parent)[key] != root) {
    const int64_t next = (*parent)[key];
    (*parent)[key] = root;
    key = next;
  }
  return root;
}

}  // namespace

double DefaultLaneWidth(RoadClass road_class) {
  switch (road_class) {
    case RoadClass::kMotorway:
      return 3.75;
    case RoadClass::kTrunk:
      return 3.5;
    case RoadClass::kPrimary:
    case RoadClass::kSecondary:
      return 3.25;
    case RoadClass::kTertiary:
      return 3.0;
    case RoadClass::kUnclassified:
    case RoadClass::kResidential:
      return 2.75;
    case RoadClass::kService:
      return 2.5;
  }
  return 3.0;
}

int DefaultLanesPerDirection(RoadClass road_class) {
  return road_class == RoadClass::kMotorway || road_class == RoadClass::kTrunk ? 2 : 1;
}

double DefaultSpeedLimit(RoadClass road_class) {
  switch (road_class) {
    case RoadClass::kMotorway:
      return 120 / 3.6;
    case RoadClass::kTrunk:
      return 100 / 3.6;
    case RoadClass::kPrimary:
      return 80 / 3.6;
    case RoadClass::kSecondary:
    case RoadClass::kTertiary:
      return 50 / 3.6;
    case RoadClass::kUnclassified:
    case RoadClass::kResidential:
      return 30 / 3.6;
    case RoadClass::kService:
      return 20 / 3.6;
  }
  return 50 / 3.6;
}

int SplitAtCrossings(RoadNetworkSpec* spec) {
  struct Split {
    int segment;
    double u;
    int64_t node;
  };
  GridIndex index(25.0);
  std::vector<std::pair<int, int>> items;
  for (size_t r = 0; r < spec->roads.size(); ++r) {
    const Polyline2& poly = spec->roads[r].polyline_in_enu;
    for (int i = 0; i + 1 < static_cast<int>(poly.size()); ++i) {
      index.InsertSegment(static_cast<int>(items.size()), poly[i], poly[i + 1]);
      items.emplace_back(static_cast<int>(r), i);
    }
  }
  std::vector<std::vector<Split>> splits(spec->roads.size());
  int64_t next_key = spec->nodes.empty() ? 1 : spec->nodes.rbegin()->first + 1;
  int added = 0;
  for (size_t a = 0; a < items.size(); ++a) {
    const auto [ra, sa] = items[a];
    const Eigen::Vector2d& p0 = spec->roads[ra].polyline_in_enu[sa];
    const Eigen::Vector2d& p1 = spec->roads[ra].polyline_in_enu[sa + 1];
    for (int b : index.QueryBox(p0.cwiseMin(p1), p0.cwiseMax(p1))) {
      if (b <= static_cast<int>(a)) continue;
      const auto [rb, sb] = items[b];
      if (rb == ra) continue;
      const Eigen::Vector2d& q0 = spec->roads[rb].polyline_in_enu[sb];
      const Eigen::Vector2d& q1 = spec->roads[rb].polyline_in_enu[sb + 1];
      const Eigen::Vector2d d1 = p1 - p0;
      const Eigen::Vector2d d2 = q1 - q0;
      const double denom = Cross(d1, d2);
      if (std::abs(denom) < 1e-12) continue;
      const double u = Cross(q0 - p0, d2) / denom;
      const double v = Cross(q0 - p0, d1) / denom;
      constexpr double kEps = 1e-9;
      if (u <= kEps || u >= 1 - kEps || v <= kEps || v >= 1 - kEps) continue;
      const int64_t key = next_key++;
      spec->nodes[key] = p0 + u * d1;
      splits[ra].push_back({sa, u, key});
      splits[rb].push_back({sb, v, key});
      ++added;
    }
  }
  std::vector<RoadSpec> roads;
  for (size_t r = 0; r < spec->roads.size(); ++r) {
    const RoadSpec& road = spec->roads[r];
    std::vector<Split>& cuts = splits[r];
    if (cuts.empty()) {
      roads.push_back(road);
      continue;
    }
    std::sort(cuts.begin(), cuts.end(), [](const Split& x, const Split& y) {
      return std::tie(x.segment, x.u) < std::tie(y.segment, y.u);
    });
    RoadSpec piece = road;
    piece.polyline_in_enu = {road.polyline_in_enu.front()};
    size_t cut = 0;
    for (int i = 0; i + 1 < static_cast<int>(road.polyline_in_enu.size()); ++i) {
      for (; cut < cuts.size() && cuts[cut].segment == i; ++cut) {
        const Eigen::Vector2d& point = spec->nodes[cuts[cut].node];
        piece.polyline_in_enu.push_back(point);
        piece.to_node = cuts[cut].node;
        roads.push_back(piece);
        piece.from_node = cuts[cut].node;
        piece.polyline_in_enu = {point};
      }
      piece.polyline_in_enu.push_back(road.polyline_in_enu[i + 1]);
    }
    piece.to_node = road.to_node;
    roads.push_back(piece);
  }
  spec->roads = std::move(roads);
  return added;
}

absl::Status NetworkCleanupOptions::Validate() const {
  if (!(min_road_length_m >= 0)) {
    return absl::InvalidArgumentError("cleanup.min_road_length_m must be >= 0");
  }
  return absl::OkStatus();
}

NetworkCleanupSummary CleanUpNetwork(const NetworkCleanupOptions& options, RoadNetworkSpec* spec) {
  NetworkCleanupSummary summary;
  // 1. Collapse short roads: union their end nodes, place the merged node at the mean.
  std::map<int64_t, int64_t> parent;
  for (const auto& [key, position] : spec->nodes) parent[key] = key;
  std::vector<bool> keep(spec->roads.size(), true);
  for (size_t r = 0; r < spec->roads.size(); ++r) {
    const RoadSpec& road = spec->roads[r];
    if (road.from_node != road.to_node &&
        PolylineLength(road.polyline_in_enu) < options.min_road_length_m) {
      const int64_t a = Find(&parent, road.from_node);
      const int64_t b = Find(&parent, road.to_node);
      if (a != b) parent[std::max(a, b)] = std::min(a, b);
      keep[r] = false;
      ++summary.roads_collapsed;
    }
  }
  std::map<int64_t, std::pair<Eigen::Vector2d, int>> sums;
  for (const auto& [key, position] : spec->nodes) {
    auto& [sum, count] = sums.try_emplace(Find(&parent, key), Eigen::Vector2d::Zero(), 0).first->second;
    sum += position;
    ++count;
  }
  std::map<int64_t, Eigen::Vector2d> nodes;
  for (const auto& [key, sum_count] : sums) nodes[key] = sum_count.first / sum_count.second;
  std::vector<RoadSpec> roads;
  for (size_t r = 0; r < spec->roads.size(); ++r) {
    if (!keep[r]) continue;
    RoadSpec road = spec->roads[r];
    road.from_node = Find(&parent, road.from_node);
    road.to_node = Find(&parent, road.to_node);
    road.polyline_in_enu.front() = nodes[road.from_node];
    road.polyline_in_enu.back() = nodes[road.to_node];
    road.polyline_in_enu = RemoveNearDuplicates(road.polyline_in_enu, 0.05);
    if (road.polyline_in_enu.size() < 2 ||
        PolylineLength(road.polyline_in_enu) < std::max(options.min_road_length_m, 0.1)) {
      ++summary.roads_dropped;
      continue;
    }
    roads.push_back(std::move(road));
  }
  // 2. Merge chains through nodes where exactly two compatible road ends meet.
  bool changed = options.merge_chains;
  while (changed) {
    changed = false;
    std::map<int64_t, std::vector<int>> incident;
    for (size_t r = 0; r < roads.size(); ++r) {
      incident[roads[r].from_node].push_back(static_cast<int>(r));
      incident[roads[r].to_node].push_back(static_cast<int>(r));
    }
    std::vector<bool> touched(roads.size(), false);
    std::vector<bool> alive(roads.size(), true);
    for (const auto& [node, ends] : incident) {
      if (ends.size() != 2 || ends[0] == ends[1]) continue;
      const int ia = ends[0];
      const int ib = ends[1];
      if (touched[ia] || touched[ib]) continue;
      RoadSpec a = roads[ia];
      RoadSpec b = roads[ib];
      if (!SameAttributes(a, b)) continue;
      if (a.to_node != node) Reverse(&a);
      if (b.from_node != node) Reverse(&b);
      if (a.lanes_forward != b.lanes_forward || a.lanes_backward != b.lanes_backward) continue;
      if (a.from_node == b.to_node) continue;  // would close a ring without a node
      a.polyline_in_enu.insert(a.polyline_in_enu.end(),
                               b.polyline_in_enu.begin() + 1,
                               b.polyline_in_enu.end());
      a.to_node = b.to_node;
      roads[ia] = std::move(a);
      alive[ib] = false;
      touched[ia] = touched[ib] = true;
      ++summary.chains_merged;
      changed = true;
    }
    std::vector<RoadSpec> next;
    for (size_t r = 0; r < roads.size(); ++r) {
      if (alive[r]) next.push_back(std::move(roads[r]));
    }
    roads = std::move(next);
  }
  std::map<int64_t, Eigen::Vector2d> used_nodes;
  for (const RoadSpec& road : roads) {
    used_nodes[road.from_node] = nodes[road.from_node];
    used_nodes[road.to_node] = nodes[road.to_node];
  }
  spec->nodes = std::move(used_nodes);
  spec->roads = std::move(roads);
  return summary;
}

}  // namespace semedge::vehicle_sim
