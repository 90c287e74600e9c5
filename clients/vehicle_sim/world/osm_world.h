// Builds a World from an OpenStreetMap extract (.osm.pbf, .osm) clipped to a
// WGS84 bounding box. Driveable highways (motorway to residential, their links,
// living streets, optionally service roads) become roads; ways are split at
// shared nodes to form the graph; `lanes`, `lanes:forward`, `lanes:backward`,
// `oneway`, `junction=roundabout` and `maxspeed` are honoured with defaults by
// class. Ways leaving the box are cut at their last node inside it.
//
// Example:
//   OsmWorldLoader::Options options;
//   GeoBox box{.min_longitude_deg = 9.51, .min_latitude_deg = 47.13,
//              .max_longitude_deg = 9.53, .max_latitude_deg = 47.15};
//   absl::StatusOr<World> world = OsmWorld("vaduz.osm.pbf", box, options, /*seed=*/1);

#ifndef SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_OSM_WORLD_H_
#define SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_OSM_WORLD_H_

#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "clients/vehicle_sim/world/enu_frame.h"
#include "clients/vehicle_sim/world/road_network.h"
#include "clients/vehicle_sim/world/world.h"
#include "clients/vehicle_sim/world/world_builder.h"

namespace semedge::vehicle_sim {

// A WGS84 longitude/latitude box.
struct GeoBox {
  double min_longitude_deg = 0.0;
  double min_latitude_deg = 0.0;
  double max_longitude_deg = 0.0;
  double max_latitude_deg = 0.0;

  bool Contains(double longitude_deg, double latitude_deg) const {
    return longitude_deg >= min_longitude_deg && longitude_deg <= max_longitude_deg &&
           latitude_deg >= min_latitude_deg && latitude_deg <= max_latitude_deg;
  }
  absl::Status Validate() const;
};

// What was read from the extract, for logs and tests.
struct OsmImportSummary {
  int ways_read = 0;
  int ways_used = 0;
  int pieces = 0;
  int roads = 0;
};

class OsmWorldLoader {
 public:
  struct Options {
    // Ellipsoidal height of the ENU origin (placed at the box centre), m.
    double origin_altitude_m = 450.0;
    // Include highway=service roads.
    bool include_service = false;
    // Include *_link ramps.
    bool include_links = true;
    // Everything downstream (terrain, markings, landmarks, mesh).
    WorldBuilder::Options builder;

    absl::Status Validate() const;
  };

  // Reads the extract into a road network in `frame`.
  static absl::StatusOr<RoadNetworkSpec> ReadNetwork(const std::string& path,
                                                     const GeoBox& box,
                                                     const EnuFrame& frame,
                                                     const Options& options,
                                                     OsmImportSummary* summary = nullptr);
  static absl::StatusOr<World> Load(const std::string& path,
                                    const GeoBox& box,
                                    const Options& options,
                                    uint64_t seed,
                                    OsmImportSummary* summary = nullptr);
};

// Shorthand for OsmWorldLoader::Load.
absl::StatusOr<World> OsmWorld(const std::string& path,
                               const GeoBox& box,
                               const OsmWorldLoader::Options& options,
                               uint64_t seed);

}  // namespace semedge::vehicle_sim

#endif  // SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_OSM_WORLD_H_
