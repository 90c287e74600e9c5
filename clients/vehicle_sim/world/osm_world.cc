#include "clients/vehicle_sim/world/osm_world.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <exception>
#include <map>
#include <optional>
#include <vector>

#include <osmium/handler.hpp>
#include <osmium/handler/node_locations_for_ways.hpp>
#include <osmium/index/map/flex_mem.hpp>
#include <osmium/io/any_input.hpp>
#include <osmium/osm/way.hpp>
#include <osmium/visitor.hpp>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"
#include "absl/strings/string_view.h"

namespace semedge::vehicle_sim {
namespace {

struct OsmWay {
  RoadClass road_class = RoadClass::kResidential;
  bool is_link = false;
  int oneway = 0;  // 1 along the way, -1 against it, 0 both directions
  int lanes_forward = 1;
  int lanes_backward = 1;
  double speed_limit_mps = 13.9;
  std::vector<int64_t> node_ids;
  std::vector<std::pair<double, double>> lon_lat;  // per node; NaN where unknown
};

std::optional<int> ParseInt(const char* value) {
  int out = 0;
  if (value == nullptr || !absl::SimpleAtoi(absl::string_view(value), &out)) return std::nullopt;
  return out;
}

class HighwayCollector : public osmium::handler::Handler {
 public:
  HighwayCollector(const OsmWorldLoader::Options& options, std::vector<OsmWay>* ways, int* read)
      : options_(options), ways_(ways), read_(read) {}

  void way(const osmium::Way& way) {
    const char* highway = way.tags()["highway"];
    if (highway == nullptr) return;
    ++*read_;
    const char* area = way.tags()["area"];
    if (area != nullptr && absl::string_view(area) == "yes") return;
    absl::string_view kind(highway);
    OsmWay out;
    if (absl::EndsWith(kind, "_link")) {
      if (!options_.include_links) return;
      out.is_link = true;
      kind.remove_suffix(5);
    }
    static constexpr std::pair<const char*, RoadClass> kClasses[] = {
        {"motorway", RoadClass::kMotorway},         {"trunk", RoadClass::kTrunk},
        {"primary", RoadClass::kPrimary},           {"secondary", RoadClass::kSecondary},
        {"tertiary", RoadClass::kTertiary},         {"unclassified", RoadClass::kUnclassified},
        {"residential", RoadClass::kResidential},   {"living_street", RoadClass::kResidential},
        {"service", RoadClass::kService}};
    bool known = false;
    for (const auto& [name, road_class] : kClasses) {
      if (kind == name) {
        out.road_class = road_class;
        known = true;
      }
    }
    if (!known) return;
    if (out.road_class == RoadClass::kService && !options_.include_service) return;

    const char* oneway = way.tags()["oneway"];
    const char* junction = way.tags()["junction"];
    if (oneway != nullptr) {
      const absl::string_view v(oneway);
      out.oneway = (v == "yes" || v == "1" || v == "true") ? 1 : (v == "-1" || v == "reverse") ? -1 : 0;
    } else if (out.road_class == RoadClass::kMotorway ||
               (junction != nullptr && absl::string_view(junction) == "roundabout")) {
      out.oneway = 1;
    }
    const int per_direction = out.is_link ? 1 : DefaultLanesPerDirection(out.road_class);
    const std::optional<int> lanes = ParseInt(way.tags()["lanes"]);
    const std::optional<int> lanes_fw = ParseInt(way.tags()["lanes:forward"]);
    const std::optional<int> lanes_bw = ParseInt(way.tags()["lanes:backward"]);
    if (out.oneway != 0) {
      out.lanes_forward = lanes.value_or(per_direction);
      out.lanes_backward = 0;
    } else if (lanes_fw && lanes_bw) {
      out.lanes_forward = *lanes_fw;
      out.lanes_backward = *lanes_bw;
    } else if (lanes) {
      out.lanes_forward = std::max(1, (*lanes + 1) / 2);
      out.lanes_backward = std::max(1, *lanes - out.lanes_forward);
    } else {
      out.lanes_forward = out.lanes_backward = per_direction;
    }
    out.lanes_forward = std::clamp(out.lanes_forward, 1, 4);
    out.lanes_backward = std::clamp(out.lanes_backward, 0, 4);
    out.speed_limit_mps = DefaultSpeedLimit(out.road_class);
    if (std::optional<int> maxspeed = ParseInt(way.tags()["maxspeed"]); maxspeed && *maxspeed > 0) {
      out.speed_limit_mps = *maxspeed / 3.6;
    }
    for (const osmium::NodeRef& ref : way.nodes()) {
      out.node_ids.push_back(ref.ref());
      if (ref.location().valid()) {
        out.lon_lat.emplace_back(ref.location().lon(), ref.location().lat());
      } else {
        out.lon_lat.emplace_back(std::nan(""), std::nan(""));
      }
    }
    if (out.oneway == -1) {
      std::reverse(out.node_ids.begin(), out.node_ids.end());
      std::reverse(out.lon_lat.begin(), out.lon_lat.end());
      out.oneway = 1;
    }
    ways_->push_back(std::move(out));
  }

 private:
  const OsmWorldLoader::Options& options_;
  std::vector<OsmWay>* ways_;
  int* read_;
};

}  // namespace

absl::Status GeoBox::Validate() const {
  if (!(min_longitude_deg < max_longitude_deg && min_latitude_deg < max_latitude_deg)) {
    return absl::InvalidArgumentError("box: need min < max for longitude and latitude");
  }
  if (min_latitude_deg < -90 || max_latitude_deg > 90 || min_longitude_deg < -180 ||
      max_longitude_deg > 180) {
    return absl::InvalidArgumentError("box: coordinates out of range");
  }
  return absl::OkStatus();
}

absl::Status OsmWorldLoader::Options::Validate() const { return builder.Validate(); }

absl::StatusOr<RoadNetworkSpec> OsmWorldLoader::ReadNetwork(const std::string& path,
                                                            const GeoBox& box,
                                                            const EnuFrame& frame,
                                                            const Options& options,
                                                            OsmImportSummary* summary) {
  if (absl::Status status = box.Validate(); !status.ok()) return status;
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  std::vector<OsmWay> ways;
  int ways_read = 0;
  try {
    using Index = osmium::index::map::FlexMem<osmium::unsigned_object_id_type, osmium::Location>;
    Index index;
    osmium::handler::NodeLocationsForWays<Index> locations(index);
    locations.ignore_errors();
    HighwayCollector collector(options, &ways, &ways_read);
    osmium::io::Reader reader(path, osmium::osm_entity_bits::node | osmium::osm_entity_bits::way);
    osmium::apply(reader, locations, collector);
    reader.close();
  } catch (const std::exception& e) {
    return absl::NotFoundError(absl::StrFormat("cannot read OSM file %s: %s", path, e.what()));
  }

  // Pieces: runs of consecutive nodes inside the box.
  struct Piece {
    int way;
    std::vector<int> positions;  // indices into the way's nodes
  };
  std::vector<Piece> pieces;
  std::map<int64_t, int> uses;
  for (size_t w = 0; w < ways.size(); ++w) {
    Piece piece{static_cast<int>(w), {}};
    auto flush = [&]() {
      if (piece.positions.size() >= 2) pieces.push_back(piece);
      piece.positions.clear();
    };
    for (size_t k = 0; k < ways[w].node_ids.size(); ++k) {
      const auto [lon, lat] = ways[w].lon_lat[k];
      if (std::isnan(lon) || !box.Contains(lon, lat)) {
        flush();
        continue;
      }
      piece.positions.push_back(static_cast<int>(k));
    }
    flush();
  }
  for (const Piece& piece : pieces) {
    for (int k : piece.positions) ++uses[ways[piece.way].node_ids[k]];
  }
  RoadNetworkSpec spec;
  int used_ways = 0;
  int last_way = -1;
  for (const Piece& piece : pieces) {
    const OsmWay& way = ways[piece.way];
    if (piece.way != last_way) ++used_ways;
    last_way = piece.way;
    RoadSpec road;
    road.road_class = way.road_class;
    road.lanes_forward = way.lanes_forward;
    road.lanes_backward = way.lanes_backward;
    road.lane_width_m = DefaultLaneWidth(way.road_class);
    road.speed_limit_mps = way.speed_limit_mps;
    for (size_t i = 0; i < piece.positions.size(); ++i) {
      const int k = piece.positions[i];
      const int64_t id = way.node_ids[k];
      const Eigen::Vector3d p = frame.ToEnu(way.lon_lat[k].second, way.lon_lat[k].first,
                                            frame.origin().altitude_m);
      const Eigen::Vector2d xy = p.head<2>();
      const bool is_node = i == 0 || i + 1 == piece.positions.size() || uses[id] >= 2;
      if (i == 0) {
        road.from_node = id;
        spec.nodes[id] = xy;
        road.polyline_in_enu = {xy};
        continue;
      }
      road.polyline_in_enu.push_back(xy);
      if (is_node) {
        road.to_node = id;
        spec.nodes[id] = xy;
        spec.roads.push_back(road);
        road.from_node = id;
        road.polyline_in_enu = {xy};
      }
    }
  }
  if (summary != nullptr) {
    summary->ways_read = ways_read;
    summary->ways_used = used_ways;
    summary->pieces = static_cast<int>(pieces.size());
    summary->roads = static_cast<int>(spec.roads.size());
  }
  if (spec.roads.empty()) {
    return absl::NotFoundError(absl::StrFormat("no driveable roads in %s within the box", path));
  }
  return spec;
}

absl::StatusOr<World> OsmWorldLoader::Load(const std::string& path,
                                           const GeoBox& box,
                                           const Options& options,
                                           uint64_t seed,
                                           OsmImportSummary* summary) {
  const GeodeticPoint origin{0.5 * (box.min_latitude_deg + box.max_latitude_deg),
                             0.5 * (box.min_longitude_deg + box.max_longitude_deg),
                             options.origin_altitude_m};
  const EnuFrame frame(origin);
  absl::StatusOr<RoadNetworkSpec> spec = ReadNetwork(path, box, frame, options, summary);
  if (!spec.ok()) return spec.status();
  WorldBuilder::Options builder = options.builder;
  const Eigen::Vector3d corner = frame.ToEnu(box.max_latitude_deg, box.max_longitude_deg, origin.altitude_m);
  builder.terrain.half_extent_m = std::max({std::abs(corner.x()), std::abs(corner.y()), 100.0});
  return WorldBuilder::Build(*std::move(spec), frame, builder, seed);
}

absl::StatusOr<World> OsmWorld(const std::string& path,
                               const GeoBox& box,
                               const OsmWorldLoader::Options& options,
                               uint64_t seed) {
  return OsmWorldLoader::Load(path, box, options, seed);
}

}  // namespace semedge::vehicle_sim
