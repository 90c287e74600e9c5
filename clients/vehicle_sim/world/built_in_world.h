// A generated town that needs no input file: a street grid with a multi-lane
// main street, two curved multi-lane arterials (one of them a fast road)
// crossing the blocks, a roundabout, and hills. Same options and seed give the
// same world.
//
// Example:
//   BuiltInTown::Options options;
//   options.blocks_x = 6;
//   absl::StatusOr<World> world = BuiltInWorld(options, /*seed=*/7);

#ifndef SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_BUILT_IN_WORLD_H_
#define SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_BUILT_IN_WORLD_H_

#include <cstdint>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "clients/vehicle_sim/world/enu_frame.h"
#include "clients/vehicle_sim/world/road_network.h"
#include "clients/vehicle_sim/world/world.h"
#include "clients/vehicle_sim/world/world_builder.h"

namespace semedge::vehicle_sim {

class BuiltInTown {
 public:
  struct Options {
    // WGS84 origin of the ENU frame (the town centre).
    GeodeticPoint origin{47.14, 9.52, 450.0};
    // Number of blocks east-west and north-south (at least 3 each).
    int blocks_x = 6;
    int blocks_y = 4;
    // Block size (street spacing), m; at least 60.
    double block_size_m = 100.0;
    // Largest random shift of grid nodes, m.
    double node_jitter_m = 3.0;
    // Amplitude and wavelength of the curved arterials, m.
    double arterial_amplitude_m = 20.0;
    double arterial_wavelength_m = 400.0;
    // How far the arterials run past the grid, m.
    double arterial_overhang_m = 120.0;
    bool second_arterial = true;
    bool roundabout = true;
    // Radius of the roundabout's lane centre, m.
    double roundabout_radius_m = 16.0;
    // Everything downstream (terrain, markings, landmarks, mesh).
    WorldBuilder::Options builder;

    absl::Status Validate() const;
  };

  // The town's road network in its ENU frame.
  static absl::StatusOr<RoadNetworkSpec> MakeNetwork(const Options& options, uint64_t seed);
  static absl::StatusOr<World> Build(const Options& options, uint64_t seed);
};

// Shorthand for BuiltInTown::Build.
absl::StatusOr<World> BuiltInWorld(const BuiltInTown::Options& options, uint64_t seed);

}  // namespace semedge::vehicle_sim

#endif  // SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_BUILT_IN_WORLD_H_
