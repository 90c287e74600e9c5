// Turns a road network into a World: reference lines, junction areas, lanes and
// connectors, markings, drivable-area boundaries (the exact boundary of the
// union of all pavement and junction polygons), landmarks and the surface mesh.
//
// Junctions: each road end at a junction is cut back far enough that its
// pavement clears every other road meeting there; the junction area is the
// polygon through the cut ends, joined corner to corner by curb curves. All
// longitudinal lines stop before the approach features (crosswalk, stop line)
// so that markings never overlap inside junctions.
//
// Example:
//   WorldBuilder::Options options;
//   options.crosswalk_probability = 0.5;
//   absl::StatusOr<World> world = WorldBuilder::Build(spec, frame, options, /*seed=*/42);

#ifndef SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_WORLD_BUILDER_H_
#define SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_WORLD_BUILDER_H_

#include <cstdint>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "clients/vehicle_sim/world/enu_frame.h"
#include "clients/vehicle_sim/world/ground_model.h"
#include "clients/vehicle_sim/world/road_network.h"
#include "clients/vehicle_sim/world/terrain.h"
#include "clients/vehicle_sim/world/world.h"

namespace semedge::vehicle_sim {

class WorldBuilder {
 public:
  struct Options {
    Terrain::Options terrain;
    GroundModel::Options ground;
    NetworkCleanupOptions cleanup;
    // Radius of the arcs that replace polyline corners, m (at least 1.5 road half-widths).
    double corner_radius_m = 12.0;
    // Largest spacing of reference-line vertices, m.
    double reference_spacing_m = 2.0;
    // Largest spacing of marking and boundary vertices, m.
    double marking_vertex_spacing_m = 1.0;
    // Crossfall of each road is drawn uniformly in [min, max] (0.02 = 2 %).
    double min_crossfall = 0.01;
    double max_crossfall = 0.03;
    // Extra clearance between a road's cut end and other roads' pavement, m.
    double junction_margin_m = 1.0;
    // Width of edge, lane and centre lines, m.
    double line_width_m = 0.15;
    // Gap between the pavement edge and the outer side of an edge line, m.
    double edge_line_inset_m = 0.1;
    // Dash and gap lengths of dashed lines on urban roads, m.
    double urban_dash_m = 3.0;
    double urban_gap_m = 6.0;
    // Dash and gap lengths on fast roads (motorway, trunk), m.
    double fast_dash_m = 6.0;
    double fast_gap_m = 12.0;
    // Draw the centre line solid on roads with two or more lanes per direction.
    bool solid_centre_on_multilane = true;
    // Probabilities per junction approach of a zebra crossing and a stop line,
    // and per approach lane of an arrow.
    double crosswalk_probability = 0.35;
    double stop_line_probability = 0.5;
    double arrow_probability = 0.4;
    // Zebra bars: width across the road, gap between bars, length along the road, m.
    double crosswalk_bar_width_m = 0.5;
    double crosswalk_bar_gap_m = 0.5;
    double crosswalk_length_m = 3.0;
    // Depth of a stop line along the road, m.
    double stop_line_depth_m = 0.4;
    // Arrow length along the lane and head width, m.
    double arrow_length_m = 5.0;
    double arrow_head_width_m = 1.0;
    // Mean spacing of landmark stations along each side of each road, m.
    double landmark_spacing_m = 6.0;
    // Landmark distance from the pavement edge, m, and height above ground, m.
    double landmark_min_offset_m = 3.0;
    double landmark_max_offset_m = 15.0;
    double landmark_min_height_m = 0.5;
    double landmark_max_height_m = 8.0;
    // Share of landmark stations that are poles (the rest are facade points).
    double pole_fraction = 0.3;
    // Largest station spacing of the road-surface mesh, m, and longest edge of
    // junction-area triangles, m.
    double mesh_station_spacing_m = 2.0;
    double mesh_max_junction_edge_m = 2.0;

    absl::Status Validate() const;
  };

  static absl::StatusOr<World> Build(RoadNetworkSpec spec,
                                     const EnuFrame& frame,
                                     const Options& options,
                                     uint64_t seed);
};

}  // namespace semedge::vehicle_sim

#endif  // SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_WORLD_BUILDER_H_
