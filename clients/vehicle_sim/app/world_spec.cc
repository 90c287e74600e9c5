#include "clients/vehicle_sim/app/world_spec.h"

#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "clients/vehicle_sim/world/built_in_world.h"
#include "clients/vehicle_sim/world/osm_world.h"

namespace semedge::vehicle_sim {

absl::Status WorldSpec::ParseBbox(const std::string& text) {
  std::vector<std::string> parts = absl::StrSplit(text, ',');
  double values[4];
  if (parts.size() != 4) return absl::InvalidArgumentError("bbox: need lon0,lat0,lon1,lat1");
  for (int i = 0; i < 4; ++i) {
    if (!absl::SimpleAtod(parts[i], &values[i])) {
      return absl::InvalidArgumentError(absl::StrCat("bbox: '", parts[i], "' is not a number"));
    }
  }
  if (!(values[0] < values[2] && values[1] < values[3])) {
    return absl::InvalidArgumentError("bbox: need lon0 < lon1 and lat0 < lat1");
  }
  if (values[0] < -180 || values[2] > 180 || values[1] < -85 || values[3] > 85) {
    return absl::InvalidArgumentError("bbox: outside the world");
  }
  min_longitude_deg = values[0];
  min_latitude_deg = values[1];
  max_longitude_deg = values[2];
  max_latitude_deg = values[3];
  return absl::OkStatus();
}

nlohmann::json WorldSpec::ToJson() const {
  nlohmann::json json = {{"kind", kind}, {"seed", seed}};
  if (kind == "osm") {
    json["osm_path"] = osm_path;
    json["bbox"] = {min_longitude_deg, min_latitude_deg, max_longitude_deg, max_latitude_deg};
  }
  return json;
}

absl::StatusOr<WorldSpec> WorldSpec::FromJson(const nlohmann::json& json) {
  WorldSpec spec;
  if (!json.is_object() || !json.contains("kind") || !json["kind"].is_string()) {
    return absl::InvalidArgumentError("world: needs a string 'kind'");
  }
  spec.kind = json["kind"].get<std::string>();
  spec.seed = json.value("seed", uint64_t{1});
  if (spec.kind == "osm") {
    spec.osm_path = json.value("osm_path", std::string());
    if (json.contains("bbox") && json["bbox"].is_array() && json["bbox"].size() == 4) {
      spec.min_longitude_deg = json["bbox"][0].get<double>();
      spec.min_latitude_deg = json["bbox"][1].get<double>();
      spec.max_longitude_deg = json["bbox"][2].get<double>();
      spec.max_latitude_deg = json["bbox"][3].get<double>();
    }
  } else if (spec.kind != "builtin") {
    return absl::InvalidArgumentError(absl::StrCat("world.kind: '", spec.kind, "', need builtin or osm"));
  }
  return spec;
}

absl::StatusOr<World> BuildWorld(const WorldSpec& spec) {
  if (spec.kind == "builtin") return BuiltInWorld(BuiltInTown::Options(), spec.seed);
  if (spec.kind != "osm") return absl::InvalidArgumentError(absl::StrCat("world: unknown kind '", spec.kind, "'"));
  if (!spec.has_bbox()) {
    // The world's metric frame is centred on the box, and simulating a whole country's roads
    // is rarely meant.
    return absl::InvalidArgumentError("bbox: an OSM world needs --bbox lon0,lat0,lon1,lat1");
  }
  const GeoBox box{spec.min_longitude_deg, spec.min_latitude_deg, spec.max_longitude_deg, spec.max_latitude_deg};
  return OsmWorld(spec.osm_path, box, OsmWorldLoader::Options(), spec.seed);
}

}  // namespace semedge::vehicle_sim
