#pragma once

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "clients/vehicle_sim/world/world.h"
#include "nlohmann/json.hpp"

namespace semedge::vehicle_sim {

// Which world a recording was made in: enough to build the same world again (worlds are
// deterministic per seed), so that the evaluation compares against the very ground truth the
// vehicles drove through.
struct WorldSpec {
  // "builtin" or "osm".
  std::string kind = "builtin";
  // The .osm.pbf file of an "osm" world.
  std::string osm_path;
  // WGS84 box of an "osm" world (required for it: the world frame is centred on it).
  double min_longitude_deg = 0.0;
  double min_latitude_deg = 0.0;
  double max_longitude_deg = 0.0;
  double max_latitude_deg = 0.0;
  uint64_t seed = 1;

  // Parses "lon0,lat0,lon1,lat1".
  absl::Status ParseBbox(const std::string& text);
  bool has_bbox() const { return min_longitude_deg != max_longitude_deg; }
  nlohmann::json ToJson() const;
  static absl::StatusOr<WorldSpec> FromJson(const nlohmann::json& json);
};

absl::StatusOr<World> BuildWorld(const WorldSpec& spec);

}  // namespace semedge::vehicle_sim
