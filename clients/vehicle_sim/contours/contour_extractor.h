// Semantic contour extraction of one keyframe (paper section IV.A): from a label image
// to the contours a submap carries.
//
// For each transmitted class, the connected segments of that class (8-connected) with
// an area of at least Options::min_area_px give their outer contours
// (cv::findContours, RETR_EXTERNAL, CHAIN_APPROX_NONE). Points on the image border or
// next to an occluding class (kVehicle, 8-neighbourhood) are dropped and the contour is
// split there into open polylines whose cut ends are flagged; a contour that lost no
// point stays closed. Each piece is simplified with Douglas-Peucker.
//
// Geometry: OpenCV returns the indices of the segment's boundary pixels. They are
// converted to the segment's true outline in the image convention of
// clients/vehicle_sim/sensors/pinhole.h, the pixel-edge ("crack") boundary: a segment
// covering columns [x0, x1) spans x0..x1 in continuous coordinates. The polyline before
// simplification holds the midpoint of every pixel edge on the outline, plus the pixel
// corner wherever two straight runs of at least two pixel edges meet (the corners of
// rectangles); staircase corners of slanted edges are left out because their +-0.5 px
// zig-zag is quantization, not shape. So every point lies on the true outline, slanted
// edges come out unbiased, and real corners stay sharp. Outer contours run
// counterclockwise as displayed (negative shoelace area in x-right, y-down pixels).
// Holes are not transmitted, as in the paper: a segment's area is that inside its
// outer contour.
//
// The drivable area is the union of the drivable and all marking classes: markings
// are paint on the road surface, so they are part of the drivable area, and an edge line
// painted at the pavement edge must not pull the drivable-area boundary inwards to the
// line's inner edge. Cars are not part of it: where a car stands on the road the
// boundary is unknown, and the occluder rule cuts the contour there. The drivable-area
// boundary is thus the outline of the road surface against everything that is not road
// (kerbs, verges, buildings), as the paper's reconstruction expects.
//
// Example:
//   absl::StatusOr<ContourExtractor> extractor = ContourExtractor::Create(ContourExtractor::Options());
//   absl::StatusOr<ContourSet> set = extractor->Extract(label_image.labels);
//   keyframe.contours = std::move(set->contours);

#ifndef SEMEDGE_CLIENTS_VEHICLE_SIM_CONTOURS_CONTOUR_EXTRACTOR_H_
#define SEMEDGE_CLIENTS_VEHICLE_SIM_CONTOURS_CONTOUR_EXTRACTOR_H_

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/submap/submap.h"

namespace semedge::vehicle_sim {

// The contours of one label image, and counts for logs and tests.
struct ContourSet {
  // Ordered by class (lane marking, drivable area, crosswalk, stop line, arrow), then by
  // OpenCV's contour order.
  std::vector<submap::Contour> contours;
  // Segments (outer contours) found, and those below min_area_px.
  int num_segments = 0;
  int num_small_segments = 0;
  int num_closed = 0;
  int num_open = 0;
  // Outline points dropped at the image border or next to an occluder.
  int num_points_dropped = 0;
  // Open pieces dropped for being shorter than min_open_length_px.
  int num_short_pieces = 0;

  std::string BriefReport() const;
};

class ContourExtractor {
 public:
  struct Options {
    // a_min: smallest segment area kept, in pixels (area inside the outer contour).
    double min_area_px = 30.0;
    // Douglas-Peucker tolerance, px.
    double simplify_epsilon_px = 0.7;
    // Open pieces shorter than this (along the simplified polyline) are dropped, px.
    double min_open_length_px = 2.0;
    // Rows above this one are not used, as if the image began there (the recorder sets it
    // to the image row of the flat ground at its contour range: far ground is seen too
    // obliquely to be worth its bytes). Points on that row count as border points.
    int first_row_px = 0;

    absl::Status Validate() const;
  };

  static absl::StatusOr<ContourExtractor> Create(const Options& options);

  // `labels` is CV_8UC1 with LabelClass values (clients/vehicle_sim/sensors/label_renderer.h).
  absl::StatusOr<ContourSet> Extract(const cv::Mat& labels) const;

  const Options& options() const { return options_; }

 private:
  explicit ContourExtractor(const Options& options) : options_(options) {}

  Options options_;
};

// The parts of `contours` that lie at or below the image row `first_row_px`, cut as
// ContourExtractor cuts at Options::first_row_px: the pieces of a contour that crosses the
// line v = first_row_px + 0.5 (where the extractor's cut ends on that row lie) end on it,
// flagged cut, and open pieces shorter than `min_open_length_px` are dropped. The recorder
// extracts contours to the range its frontend registers the ground over and uploads them only
// to the range the reconstruction lifts.
std::vector<submap::Contour> KeepBelowRow(const std::vector<submap::Contour>& contours, int first_row_px,
                                          double min_open_length_px);

}  // namespace semedge::vehicle_sim

#endif  // SEMEDGE_CLIENTS_VEHICLE_SIM_CONTOURS_CONTOUR_EXTRACTOR_H_
