#include "services/reconstruct/reconstruct_sim_util.h"

#include "common/submap/semantic_class.h"

namespace semedge::reconstruct::testing {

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
    if (edge.edge_type == vehicle_sim::EdgeType::kDash) truth.dashes.push_back(out);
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

}  // namespace semedge::reconstruct::testing
