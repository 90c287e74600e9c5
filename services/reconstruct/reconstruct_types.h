#pragma once

// Value types of the reconstruct core (services/reconstruct/reconstruct_core.h).

#include <map>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "common/geo/local_frame.h"
#include "common/geo/rigid3.h"
#include "common/geo/tile_math.h"
#include "common/submap/submap.h"
#include "services/merge/merge_types.h"

namespace semedge::reconstruct {

struct ReconstructRequest {
  // Origin of the tile frame, normally merge::TileFrame::TileCenter(tile); the poses below and
  // the result are in its ENU frame.
  geo::Wgs84 frame_origin;
  // Decoded submaps overlapping the tile and its margin (not owned; must outlive the call).
  std::vector<const submap::Submap*> submaps;
  // Aligned poses (the merge's output) in the tile frame; keyframes without one are ignored.
  std::map<merge::KeyframeId, geo::Rigid3d> tile_from_vehicle;
  // Clip the output to this WGS84 box (the tile core); unset: no clipping.
  std::optional<geo::LonLatBox> core;
};

// One reconstructed edge: a marking outline or a piece of the drivable-area boundary.
struct ReconstructedEdge {
  submap::SemanticClass semantic_class = v1::SEMANTIC_CLASS_UNSPECIFIED;
  // "dash", "solid", "stop_line", "crosswalk_bar", "arrow" or "boundary" (the names of
  // clients/vehicle_sim/world/world_types.h EdgeTypeName).
  std::string type;
  // A closed outline has the segment from the last point back to the first (not repeated).
  // Large outlines clipped by the core box become open pieces that end on the box (small
  // ones stay whole: ReconstructCore::Options::whole_outline_radius_m).
  bool closed = false;
  std::vector<Eigen::Vector3d> points_in_tile;
  // Keyframes (and their sessions) whose contours were fitted to the edge.
  int observation_count = 0;
  int session_count = 0;
  // RMS point-to-segment distance of those contour points after refinement, px.
  double residual_px = 0.0;
  // In [0, 1]: from the inside-vote ratio, the observation count and the residual.
  double confidence = 0.0;
  // Mean height of the points, tile frame, m.
  double mean_height_m = 0.0;
};

struct ReconstructSummary {
  int num_submaps = 0;
  int num_keyframes = 0;        // with a pose
  int num_keyframes_skipped = 0;  // without a pose
  int num_mesh_vertices = 0;
  int num_mesh_triangles = 0;
  int64_t num_contour_points = 0;
  int64_t num_points_lifted = 0;
  int64_t num_points_rejected = 0;  // far, grazing or off the mesh
  int64_t num_grid_blocks = 0;
  int64_t grid_bytes = 0;
  int num_regions = 0;  // connected inside regions before filtering
  int num_edges = 0;
  int num_edges_clipped = 0;
  // Small closed outlines across the core's edge, kept whole or left to the tile that holds
  // their centre (not counted in num_edges_clipped).
  int num_outlines_across_seam = 0;
  int num_refined_vertices = 0;
  int64_t num_refine_residuals = 0;
  double mean_residual_before_px = 0.0;
  double mean_residual_after_px = 0.0;
  // Wall-clock seconds per stage.
  double mesh_seconds = 0.0;
  double fuse_seconds = 0.0;
  double extract_seconds = 0.0;
  double refine_seconds = 0.0;
  // Of refine_seconds, in Ceres (building and solving the problems).
  double refine_solve_seconds = 0.0;
  double clip_seconds = 0.0;
  double total_seconds = 0.0;

  std::string BriefReport() const;
};

struct ReconstructResult {
  std::vector<ReconstructedEdge> edges;
  ReconstructSummary summary;
};

}  // namespace semedge::reconstruct
