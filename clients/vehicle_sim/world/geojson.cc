#include "clients/vehicle_sim/world/geojson.h"

#include <fstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "clients/vehicle_sim/world/geometry.h"

namespace semedge::vehicle_sim {
namespace {

void AppendPosition(const EnuFrame& frame, const Eigen::Vector3d& point_in_enu, std::string* out) {
  const GeodeticPoint p = frame.ToGeodetic(point_in_enu);
  absl::StrAppendFormat(out, "[%.9f,%.9f,%.4f]", p.longitude_deg, p.latitude_deg, p.altitude_m);
}

}  // namespace

std::string GroundTruthToGeoJson(const std::vector<GroundTruthEdge>& edges, const EnuFrame& frame) {
  std::string out = "{\"type\":\"FeatureCollection\",\"features\":[";
  bool first_feature = true;
  for (const GroundTruthEdge& edge : edges) {
    if (edge.points_in_enu.empty()) continue;
    Polyline3 points = edge.points_in_enu;
    const bool polygon = edge.closed && edge.edge_class != EdgeClass::kDrivableArea &&
                         points.size() >= 3;
    if (polygon) {
      Polyline2 ring;
      for (const Eigen::Vector3d& p : points) ring.push_back(p.head<2>());
      if (SignedArea(ring) < 0) std::reverse(points.begin(), points.end());
    }
    if (edge.closed) points.push_back(points.front());
    if (!first_feature) out += ",";
    first_feature = false;
    out += "{\"type\":\"Feature\",\"geometry\":{\"type\":";
    out += polygon ? "\"Polygon\",\"coordinates\":[[" : "\"LineString\",\"coordinates\":[";
    for (size_t i = 0; i < points.size(); ++i) {
      if (i > 0) out += ",";
      AppendPosition(frame, points[i], &out);
    }
    out += polygon ? "]]}" : "]}";
    absl::StrAppendFormat(&out, ",\"properties\":{\"class\":\"%s\",\"type\":\"%s\",\"id\":%d}}",
                          EdgeClassName(edge.edge_class), EdgeTypeName(edge.edge_type),
                          edge.source_id);
  }
  out += "]}\n";
  return out;
}

absl::Status WriteGeoJson(const World& world, const std::string& path) {
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  if (!file) return absl::NotFoundError(absl::StrCat("cannot open ", path, " for writing"));
  file << GroundTruthToGeoJson(world.GroundTruthEdges(), world.frame());
  file.close();
  if (!file) return absl::DataLossError(absl::StrCat("failed writing ", path));
  return absl::OkStatus();
}

}  // namespace semedge::vehicle_sim
