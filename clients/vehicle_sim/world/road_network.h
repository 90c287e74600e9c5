// The builders' common input: a road network as node positions and road
// polylines with attributes, before lanes, markings and surfaces exist.
//
// Example:
//   RoadNetworkSpec spec;
//   spec.nodes[1] = {0, 0};
//   spec.nodes[2] = {100, 0};
//   spec.roads.push_back({.from_node = 1, .to_node = 2, .polyline_in_enu = {{0, 0}, {100, 0}}});
//   SplitAtCrossings(&spec);
//   NetworkCleanupSummary summary = CleanUpNetwork(NetworkCleanupOptions(), &spec);

#ifndef SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_ROAD_NETWORK_H_
#define SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_ROAD_NETWORK_H_

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "clients/vehicle_sim/world/world_types.h"

namespace semedge::vehicle_sim {

struct RoadSpec {
  // Keys into RoadNetworkSpec::nodes; the polyline runs from `from_node` to `to_node`.
  int64_t from_node = 0;
  int64_t to_node = 0;
  // Horizontal shape in ENU; first and last points are the node positions.
  Polyline2 polyline_in_enu;
  RoadClass road_class = RoadClass::kResidential;
  // Lanes travelling along / against the polyline direction.
  int lanes_forward = 1;
  int lanes_backward = 1;
  double lane_width_m = 3.0;
  double speed_limit_mps = 13.9;
};

struct RoadNetworkSpec {
  std::map<int64_t, Eigen::Vector2d> nodes;
  std::vector<RoadSpec> roads;
};

// Default lane width, lane count per direction and speed limit of a class.
double DefaultLaneWidth(RoadClass road_class);
int DefaultLanesPerDirection(RoadClass road_class);
double DefaultSpeedLimit(RoadClass road_class);

// Inserts a shared node wherever two road polylines cross without one, so that
// every crossing becomes a junction. Returns the number of nodes added.
int SplitAtCrossings(RoadNetworkSpec* spec);

struct NetworkCleanupOptions {
  // Roads shorter than this are collapsed into one node, m.
  double min_road_length_m = 3.0;
  // Merge roads that meet end to end with equal attributes at a node of degree 2.
  bool merge_chains = true;

  absl::Status Validate() const;
};

struct NetworkCleanupSummary {
  int roads_collapsed = 0;
  int chains_merged = 0;
  int roads_dropped = 0;
};

// Collapses very short roads, merges chains and drops degenerate roads.
NetworkCleanupSummary CleanUpNetwork(const NetworkCleanupOptions& options, RoadNetworkSpec* spec);

}  // namespace semedge::vehicle_sim

#endif  // SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_ROAD_NETWORK_H_
