// Metric motion of the vehicle between two keyframes from the road markings both saw: the
// contours of each keyframe are projected onto the ground plane under the vehicle (the
// camera's calibrated height fixes the scale) and registered onto each other, point to
// segment, starting from the wheel odometry. Wheel odometry calibrated against GPS over a
// drive is still about 0.15 % off in scale on 2 km drives (the GPS bias wanders too slowly to
// average out); the ground's metric scale over a few hundred keyframe pairs (one pair is
// 1-2 % off) brings that to about 0.1 % on the Vaduz drives (Recorder's per-drive odometry
// calibration; scripts/bench.sh sim compares the two).
//
// The ground is taken as the plane z = 0 of the vehicle frame. A marking z below it looks
// nearer by z / h of its distance (h the camera's height) in both keyframes, which shortens
// the motion between them by z / h: 0.07 % per mm at 1.4 m, so that the plane under the car
// is what limits the scale (ground_scale_study.h measures it: a tenth of a percent either
// way on the simulated worlds, where the registration on the true ground is unbiased).
// Vertical curvature adds to it: a sag or crest of radius R moves the motion between
// keyframes by about 3 d^2 / (2 h R) of it at distance d (2 % at 12 m for the built-in
// town's hills, 8 m over 150 m), which Options::max_range_m only limits. Lines along the
// road say nothing about the motion along it; the ends of dashes, stop lines and crosswalk
// bars do, and the estimate's forward_sigma_m says how well they did.
//
// Example:
//   const GroundMotion ground(calibration, GroundMotion::Options());
//   GroundMotionEstimate motion =
//       ground.Estimate(ground.Project(contours_a), ground.Project(contours_b), odometry_b_in_a);
//   if (motion.success) {
//     scale = motion.b_in_a.translation_m.dot(odometry_b_in_a.translation_m) /
//             odometry_b_in_a.translation_m.squaredNorm();
//   }

#pragma once

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "common/submap/submap.h"

namespace semedge::vehicle_sim {

// A planar rigid motion: the pose of keyframe b in the vehicle frame of keyframe a.
struct PlanarMotion {
  Eigen::Vector2d translation_m = Eigen::Vector2d::Zero();
  double yaw_rad = 0.0;

  // The point of b's vehicle frame in a's.
  Eigen::Vector2d operator*(const Eigen::Vector2d& point_in_b) const;
};

struct GroundMotionEstimate {
  bool success = false;
  // Why it is (not) usable.
  std::string reason;
  PlanarMotion b_in_a;
  // Standard deviation of the translation along the odometry's direction of motion, m, from
  // the registration's information and the scatter of its residuals.
  double forward_sigma_m = 0.0;
  // Ground samples of b within range, and those matched to a's contours at the end.
  int num_samples = 0;
  int num_inliers = 0;
  // Root mean square point-to-segment distance of the inliers, m.
  double rms_residual_m = 0.0;
  int iterations = 0;
};

// A contour projected onto the ground plane of its keyframe's vehicle frame.
struct GroundPolyline {
  submap::SemanticClass semantic_class = v1::SEMANTIC_CLASS_UNSPECIFIED;
  bool closed = false;
  std::vector<Eigen::Vector2d> points_in_vehicle_m;
};

class GroundMotion {
 public:
  struct Options {
    // Ground points farther ahead of the vehicle are ignored (depth grows with the square of
    // the distance per pixel, and vertical curvature bends the far ground), m.
    double max_range_m = 18.0;
    // ... and nearer ones too (the bonnet's edge of the image, nothing to match), m.
    double min_range_m = 2.0;
    // The drivable area's edges run along the road and its cut ends are not boundaries:
    // markings only, unless set.
    bool use_drivable_area = false;
    // Spacing of the samples taken along b's ground polylines, m.
    double sample_spacing_m = 0.5;
    // A sample matches a's nearest segment of its class within this distance: at the first
    // iteration (an uncalibrated odometer is up to 1.5 % off, 9 cm over 6 m; the edges of a
    // stop line are 30-50 cm apart) ...
    double initial_match_distance_m = 0.3;
    // ... shrinking to this at the last, m.
    double final_match_distance_m = 0.12;
    // Gauss-Newton iterations on (x, y, yaw); stops early once the update is below 0.1 mm.
    int max_iterations = 12;
    // Fewer matched samples fail the estimate ...
    int min_inliers = 12;
    // ... as does a forward sigma above this, m.
    double max_forward_sigma_m = 0.05;
    // Floor of the pixel noise that forward_sigma_m assumes (it takes the residuals'), px.
    double min_pixel_sigma_px = 0.1;

    absl::Status Validate() const;
  };

  GroundMotion(const submap::CameraCalibration& calibration, const Options& options);

  // The ground polylines of one keyframe's contours within range; contours are split where
  // a point is out of range or above the horizon.
  std::vector<GroundPolyline> Project(const std::vector<submap::Contour>& contours) const;

  // The pieces within range of one outline of ground points in the vehicle frame (nullopt:
  // a point above the horizon), split where an edge leaves the range and closed again where
  // the whole outline is in it: what Project does with each contour once on the ground.
  std::vector<GroundPolyline> InRange(submap::SemanticClass semantic_class, bool closed,
                                      const std::vector<std::optional<Eigen::Vector2d>>& ground) const;

  // Covariance of a ground point's position per px^2 of isotropic image noise, in m^2 per
  // px^2: about
  // (d / f)^2 across the line of sight and (d^2 / (f h))^2 along it at distance d.
  Eigen::Matrix2d GroundCovariance(const Eigen::Vector2d& point_in_vehicle) const;

  // Registers b's ground polylines onto a's, starting from `initial_b_in_a` (the odometry).
  GroundMotionEstimate Estimate(const std::vector<GroundPolyline>& a,
                                const std::vector<GroundPolyline>& b,
                                const PlanarMotion& initial_b_in_a) const;

 private:
  submap::CameraCalibration calibration_;
  Options options_;
};

}  // namespace semedge::vehicle_sim
