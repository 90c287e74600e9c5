// The OpenStreetMap extract shared beside the repository, for tests and benchmarks.
//
// Example:
//   const std::string path = VaduzExtractPath();
//   if (!std::filesystem::exists(path)) GTEST_SKIP() << "no extract at " << path;
//   absl::StatusOr<World> world = OsmWorld(path, kVaduzBox, OsmWorldLoader::Options(), 1);

#ifndef SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_SHARED_EXTRACT_H_
#define SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_SHARED_EXTRACT_H_

#include <string>

#include "clients/vehicle_sim/world/osm_world.h"

namespace semedge::vehicle_sim {

// Central Vaduz: the area of the standard scenario.
inline constexpr GeoBox kVaduzBox{9.51, 47.13, 9.53, 47.15};

// The Liechtenstein extract, under SEMEDGE_SHARED_DIR when that is set, else under the
// shared directory the build was configured with. The file may be absent.
std::string VaduzExtractPath();

}  // namespace semedge::vehicle_sim

#endif  // SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_SHARED_EXTRACT_H_
