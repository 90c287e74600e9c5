#include "services/reconstruct/reconstruct_sim_util.h"

#include "common/submap/semantic_class.h"

namespace semedge::reconstruct::testing {
namespace {

bool InsideRing(const Eigen::Vector2d& p, const std::vector<Eigen::Vector3d>& ring) {
  bool inside = false;
  for (size_t i = 0, j = ring.size() - 1; i < ring.size(); j = i++) {
    const Eigen::Vector3d& a = ring[i];
    const Eigen::Vector3d& b = ring[j];
    if ((a.y() > p.y()) != (b.y() > p.y()) && p.x() < (b.x() - a.x()) * (p.y() - a.y()) / (b.y() - a.y()) + a.x()) {
      inside = !inside;
    }
  }
  return inside;
}

}  // namespace

std::string ClassName(submap::SemanticClass semantic_class) {
  return std::string(submap::SemanticClassName(semantic_class));
}

GroundTruthInTile GroundTruth(const vehicle_sim::World& world, const merge::TileFrame& frame) {
  GroundTruthInTile truth;
  for (const vehicle_sim::GroundTruthEdge& edge : world.GroundTruthEdges()) {
    eval::Edge out;
    out.edge_class = vehicle_sim::EdgeClassName(edge.edge_class);
    out.closed = edge.closed;
    for (const Eigen::Vector3d& p : edge.points_in_enu) {
      const vehicle_sim::GeodeticPoint g = world.frame().ToGeodetic(p);
      out.points.push_back(frame.ToTile({g.latitude_deg, g.longitude_deg, g.altitude_m}));
    }
    if (edge.edge_type == vehicle_sim::EdgeType::kDash) truth.dashes.push_back(out.points);
    truth.edges.push_back(std::move(out));
  }
  return truth;
}

absl::StatusOr<eval::Coverage> SeenCoverage(const std::map<merge::KeyframeId, geo::Rigid3d>& tile_from_vehicle) {
  absl::StatusOr<eval::Coverage> coverage = eval::Coverage::Empty();
  if (!coverage.ok()) return coverage.status();
  for (const auto& [id, pose] : tile_from_vehicle) {
    const Eigen::Vector2d centre = pose.translation.head<2>();
    const Eigen::Vector2d forward = (pose.rotation * Eigen::Vector3d::UnitX()).head<2>().normalized();
    const Eigen::Vector2d left(-forward.y(), forward.x());
    // The camera sits 1.5 m ahead of the vehicle origin.
    const std::vector<Eigen::Vector2d> ring = {
        centre + 5.5 * forward - 2.8 * left, centre + 19.5 * forward - 8.0 * left,
        centre + 19.5 * forward + 8.0 * left, centre + 5.5 * forward + 2.8 * left};
    if (absl::Status s = coverage->AddPolygon(ring); !s.ok()) return s;
  }
  return coverage;
}

std::vector<eval::Edge> ToEval(const std::vector<ReconstructedEdge>& edges) {
  std::vector<eval::Edge> out;
  for (const ReconstructedEdge& edge : edges) {
    eval::Edge e;
    e.edge_class = ClassName(edge.semantic_class);
    e.closed = edge.closed;
    e.points = edge.points_in_tile;
    out.push_back(std::move(e));
  }
  return out;
}

DashRecall DashesFound(const GroundTruthInTile& truth,
                       const eval::Coverage& seen,
                       const std::vector<ReconstructedEdge>& edges) {
  std::vector<Eigen::Vector2d> centres;
  for (const std::vector<Eigen::Vector3d>& dash : truth.dashes) {
    Eigen::Vector2d centre = Eigen::Vector2d::Zero();
    bool all_seen = true;
    for (const Eigen::Vector3d& p : dash) {
      centre += p.head<2>();
      all_seen = all_seen && seen.Contains(p.head<2>());
    }
    if (all_seen && !dash.empty()) centres.push_back(centre / static_cast<double>(dash.size()));
  }
  DashRecall recall;
  recall.seen = static_cast<int>(centres.size());
  for (size_t d = 0; d < centres.size(); ++d) {
    const ReconstructedEdge* holder = nullptr;
    for (const ReconstructedEdge& edge : edges) {
      if (edge.semantic_class != v1::SEMANTIC_CLASS_LANE_MARKING || !edge.closed) continue;
      if (InsideRing(centres[d], edge.points_in_tile)) {
        holder = &edge;
        break;
      }
    }
    if (holder == nullptr) {
      ++recall.missed;
      continue;
    }
    bool alone = true;
    for (size_t o = 0; o < centres.size() && alone; ++o) {
      if (o != d && InsideRing(centres[o], holder->points_in_tile)) alone = false;
    }
    if (alone) {
      ++recall.separate;
    } else {
      ++recall.merged;
    }
  }
  return recall;
}

}  // namespace semedge::reconstruct::testing
