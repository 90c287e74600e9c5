#pragma once

// Per-tile reconstruction of 3D semantic edges (../shared/DESIGN.md "Reconstruct"; paper
// section IV.B onwards, our design). Transport-free: no database, no gRPC; the worker loads
// the submaps and the merge's aligned poses of a tile (plus margin) and stores the result.
//
//  1. Ground surface: GroundMesh through the keyframes' ground points (camera centre minus
//     the calibrated height along the vehicle's up axis), widened to the road width along the
//     crossfall.
//  2. Lift: every contour point's viewing ray meets the mesh; far (Options::max_range_m) and
//     grazing rays are dropped, and the contour is cut there.
//  3. Fuse, a visual hull on the ground: per class a sparse grid of Options::cell_m cells
//     (allocated only near lifted contours, so memory follows the marked area, not the tile).
//     Per keyframe, every cell within Options::band_m of that keyframe's lifted contours of
//     the class takes the side of its nearest contour segment as an inside or outside vote;
//     cells beyond a cut end (the image border or an occluder hid what lies there) take none.
//     Marking classes also count every keyframe whose view footprint (the ground below the
//     horizon within range) held the cell without a contour nearby as an outside vote, which
//     removes false blobs. A cell is inside when it has Options::min_inside_votes and its
//     inside ratio reaches Options::inside_ratio. Outlines come from cv::findContours on the
//     mask, simplified with Douglas-Peucker (common/geo/douglas_peucker.h).
//     The cells of marking classes that no keyframe voted on or held in its footprint take
//     the votes of the keyframes that saw them farther away (Options::far_range_m), counted
//     on a grid of their own.
//     The drivable area keeps only the parts of its outline that face cells voted outside:
//     its output is the road edges (class DRIVABLE_AREA, type "boundary"), open polylines.
//  4. Refine: the vertices (kept on the mesh) move so that their projections fit the observed
//     contour points of the keyframes that saw them (Ceres, Huber loss, point-to-segment
//     residuals, a smoothness term and a weak prior; refine_cost_functors.h).
//  5. Clip to the core box. Seam rules: a small closed outline (every vertex within
//     Options::whole_outline_radius_m of its centre, the mean of its vertices: a dash, an
//     arrow, a crosswalk bar, a stop line) belongs whole to the tile whose core holds its
//     centre, and the other tiles that reconstruct it drop it, so that a dash across a seam
//     stays one outline, emitted once. Every other edge is cut exactly where it crosses the box
//     (the crossing found on the segment in WGS84), and only the part inside is kept: a large
//     closed outline that crosses the box becomes open pieces (in the outline's order) that
//     end on the box; the neighbouring tile keeps the complementary pieces, so the two meet at
//     the seam without gap or overlap, and no edge is emitted by both tiles. (Two tiles see an
//     outline through their own merged poses: one whose centre or radius lies within their
//     difference, millimetres to centimetres, of the seam or the limit may come out of both
//     tiles or of neither.)
//
// Deterministic: the same request gives the same result (single-threaded Ceres, sorted
// iteration).
//
//   ReconstructCore core(ReconstructCore::Options{});
//   const merge::TileFrame frame = merge::TileFrame::ForTile(tile);
//   ReconstructRequest request;
//   request.frame_origin = frame.origin();
//   for (const submap::Submap& s : submaps) request.submaps.push_back(&s);
//   for (const auto& [id, pose] : aligned) request.tile_from_vehicle[id] = frame.FromGlobal(pose);
//   request.core = geo::TileBounds(tile);
//   absl::StatusOr<ReconstructResult> result = core.Reconstruct(request);
//   if (!result.ok()) return result.status();      // invalid input
//   LOG(INFO) << result->summary.BriefReport();
//   for (const ReconstructedEdge& edge : result->edges) Store(edge, frame);

#include <cstdint>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/geo/tile_math.h"
#include "services/reconstruct/ground_mesh.h"
#include "services/reconstruct/reconstruct_types.h"

namespace semedge::reconstruct {

class ReconstructCore {
 public:
  struct Options {
    GroundMesh::Options mesh;
    // Find the crown of two-way roads as the middle between the road edges seen across each
    // ground sample, and let the mesh fall beyond it (GroundSample::crown_left_m).
    bool crown_from_road_edges = true;
    // The views whose drivable-area contours give the road edges across a ground sample lie
    // this far behind it on the same drive, m.
    double crown_view_min_m = 5.0;
    double crown_view_max_m = 14.0;
    // Only roads whose edges lie this far apart get a crown, m.
    double crown_min_road_width_m = 4.0;
    double crown_max_road_width_m = 16.0;
    // Samples whose road edges were not both seen take the crown of the nearest sample of the
    // same drive within this distance along it, m.
    double crown_carry_m = 25.0;
    // Contour points whose ground point lies farther than this from the camera (horizontally)
    // are dropped, and the view footprint ends there, m. The recorder extracts contours only
    // below the image row of flat ground 20 m ahead of the vehicle (18.5 m ahead of its
    // camera); beyond it a view has seen nothing and must not vote (keep this at most the
    // recorder's contour_range_m less 1.5 m). Where a point lands errs by its range times the
    // pose's pitch and roll errors, so the far part of each view is left to the nearer views
    // of the next keyframes: on the standard scenario 12 m against 18 m gives relative
    // F1@0.1 0.750 against 0.743 and a mean error of 7.7 against 8.3 cm (9 m loses recall:
    // F1 0.736; 14 m: 0.746); with true poses (scripts/bench.sh reconstruct) the mean error
    // falls from 3.7 to 2.9 cm and F1@0.1 from 0.889 to 0.880 (less recall).
    double max_range_m = 12.0;
    // Markings in cells that no view within max_range_m voted on or held in its footprint
    // (the mouths of side roads, the stretch ahead where a drive ends or turns away) come
    // from the views that saw them within this range, m (0: off; keep it at most the
    // recorder's contour_range_m less 1.5 m). Their error grows with the range, so they never
    // outvote a nearer view, and the drivable area's edges, farther to the side, are left
    // out. On the standard scenario (semedge-eval) 15 m against none gives relative F1@0.1
    // 0.803 against 0.800 and F1@0.2 0.897 against 0.893 (recall@0.1 0.774 against 0.768),
    // the mean error 6.6 against 6.5 cm; with true poses (scripts/bench.sh reconstruct)
    // F1@0.1 0.889 against 0.880 (17 m, the drivable area too: 0.800 and 0.891, 7.0 cm).
    double far_range_m = 15.0;
    // Rays meeting the ground at a smaller angle than this are dropped, degrees.
    double min_grazing_deg = 2.0;
    // Image segments of contours are split to at most this length before lifting, px.
    double densify_px = 12.0;
    // Side of a fusion grid cell, m.
    double cell_m = 0.05;
    // Half-width of the band around a keyframe's lifted contours in which it votes, m.
    double band_m = 0.3;
    // A cell is inside with at least this many inside votes ...
    int min_inside_votes = 1;
    // ... and at least this share of inside votes among its votes (occluders that the
    // footprint does not know about cost a marking some votes, hence below one half).
    double inside_ratio = 0.35;
    // A marking cell with at least this many inside votes is inside when they make at least
    // sure_inside_ratio of its band votes, however many views held it in their footprint
    // without a contour nearby: a car hides a marking from views whose footprint (which does
    // not know the cars) still holds it, while a false blob is seen by one view only.
    int sure_inside_votes = 3;
    double sure_inside_ratio = 0.5;
    // Douglas-Peucker tolerance of the extracted outlines, m.
    double simplify_epsilon_m = 0.02;
    // Marking regions smaller than this are dropped, m^2.
    double min_marking_area_m2 = 0.04;
    // Drivable-area boundary pieces shorter than this are dropped, m.
    double min_boundary_length_m = 1.0;
    // Lane-marking outlines whose longer side is at most this are "dash", others "solid", m.
    double max_dash_length_m = 6.0;
    // The fusion is restricted to the core box widened by this, m (with a core).
    double core_margin_m = 8.0;
    // Step 5: closed outlines no larger than this around their centre are kept whole by the
    // tile whose core holds the centre, m (0: every outline is cut at the core's edge). At
    // most geo::kMaxEdgeOverhangM, which the served tiles' caches rely on, and less than
    // core_margin_m, so that the fusion holds the whole outline.
    double whole_outline_radius_m = geo::kMaxEdgeOverhangM;
    // Largest dense mask for the outline extraction of one class, cells
    // (RESOURCE_EXHAUSTED beyond it).
    int64_t max_mask_cells = int64_t{1} << 28;

    // Step 4.
    bool refine = true;
    int refine_iterations = 10;
    // Huber scale of the point-to-segment residuals, px.
    double huber_px = 1.0;
    // Observed contour points farther than this from the projected edge are not associated, px.
    double association_gate_px = 3.0;
    // ... nor those whose contour runs at more than this angle to the projected segment, deg ...
    double max_direction_deg = 25.0;
    // ... nor those closer than this to a vertex of their observed contour, px.
    double corner_skip_px = 1.5;
    // Observed contours are sampled this densely for the residuals, px.
    double sample_spacing_px = 8.0;
    // Weight of the change of the second difference of neighbouring vertices, px per m.
    double smoothness_px_per_m = 5.0;
    // Weight of the prior on each vertex' fused position, px per m.
    double prior_px_per_m = 1.0;

    absl::Status Validate() const;
  };

  explicit ReconstructCore(Options options) : options_(std::move(options)) {}

  // INVALID_ARGUMENT for bad options, a null submap or a request without any posed keyframe;
  // FAILED_PRECONDITION when no ground mesh can be built; RESOURCE_EXHAUSTED when a class'
  // mask would exceed Options::max_mask_cells.
  absl::StatusOr<ReconstructResult> Reconstruct(const ReconstructRequest& request) const;

  const Options& options() const { return options_; }

 private:
  Options options_;
};

}  // namespace semedge::reconstruct
