// GeoJSON (RFC 7946) export of ground-truth edges: WGS84 longitude, latitude
// and ellipsoidal height; properties `class`, `type` and `id`. Closed marking
// outlines become Polygons (counterclockwise exterior ring, first position
// repeated); drivable-area boundaries become LineStrings (closed ones repeat
// their first position).
//
// Example:
//   std::string json = GroundTruthToGeoJson(world.GroundTruthEdges(), world.frame());
//   absl::Status status = WriteGeoJson(world, "/tmp/truth.geojson");

#ifndef SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_GEOJSON_H_
#define SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_GEOJSON_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "clients/vehicle_sim/world/enu_frame.h"
#include "clients/vehicle_sim/world/world.h"
#include "clients/vehicle_sim/world/world_types.h"

namespace semedge::vehicle_sim {

// A FeatureCollection of the edges. Coordinates carry 1e-9 degree (0.1 mm) and
// 0.1 mm height resolution.
std::string GroundTruthToGeoJson(const std::vector<GroundTruthEdge>& edges, const EnuFrame& frame);

// Writes the world's ground truth to `path`.
absl::Status WriteGeoJson(const World& world, const std::string& path);

}  // namespace semedge::vehicle_sim

#endif  // SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_GEOJSON_H_
