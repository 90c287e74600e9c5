#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "common/geo/rigid3.h"
#include "common/slam/pinhole_camera.h"

namespace semedge::slam {

// One keypoint of a landmark in one image whose pose is known.
struct TriangulationObservation {
  PinholeIntrinsics intrinsics;
  geo::Rigid3d camera_from_world;
  Eigen::Vector2d keypoint_px = Eigen::Vector2d::Zero();
};

enum class TriangulationStatus {
  kSuccess,
  kTooFewObservations,
  // The rays are (nearly) parallel or the linear system has no finite solution.
  kDegenerate,
  // The largest angle between two inlier rays is below Options::min_angle_deg.
  kSmallAngle,
  // The point lies behind or too close to an inlier camera.
  kBehindCamera,
  // Too few observations agree with any point within Options::max_error_px.
  kLargeError,
};

const char* TriangulationStatusName(TriangulationStatus status);

struct TriangulationResult {
  TriangulationStatus status = TriangulationStatus::kTooFewObservations;
  Eigen::Vector3d point_in_world = Eigen::Vector3d::Zero();
  // Per input observation: whether it agrees with the point (dropped ones were the worst
  // outliers, removed one at a time).
  std::vector<bool> is_inlier;
  int num_inliers = 0;
  // Largest angle between two inlier rays, rad.
  double max_angle_rad = 0.0;
  // Root mean square reprojection error over the inliers, px.
  double rms_error_px = 0.0;
  // Gauss-Newton iterations, summed over the outlier rounds.
  int num_iterations = 0;

  bool ok() const { return status == TriangulationStatus::kSuccess; }
  std::string BriefReport() const;
};

// Multi-view triangulation of one landmark from keypoints in images of known pose: a
// linear (DLT) estimate in a frame centred on the cameras, refined by Gauss-Newton on the
// reprojection error; while some observation disagrees by more than max_error_px, the
// worst is dropped and the point re-estimated. The result must pass a depth check in every
// inlier camera and a triangulation-angle check.
//
// Example:
//   std::vector<TriangulationObservation> observations = ...;
//   const TriangulationResult result = Triangulator::Triangulate(observations, options);
//   if (result.ok()) landmarks.push_back(result.point_in_world);
class Triangulator {
 public:
  struct Options {
    // Fewest inlier observations of a point.
    int min_num_observations = 2;
    // Smallest acceptable largest angle between two inlier rays, deg.
    double min_angle_deg = 2.0;
    // Smallest depth of the point in an inlier camera, m.
    double min_depth_m = 0.5;
    // Largest reprojection error of an inlier, px.
    double max_error_px = 4.0;
    // Gauss-Newton iterations per outlier round.
    int max_iterations = 10;
    // Stop iterating when a step is shorter than this fraction of the point's mean depth.
    double relative_step_tolerance = 1e-8;

    absl::Status Validate() const;
  };

  // `options` must pass Validate().
  static TriangulationResult Triangulate(const std::vector<TriangulationObservation>& observations,
                                         const Options& options);
};

}  // namespace semedge::slam
