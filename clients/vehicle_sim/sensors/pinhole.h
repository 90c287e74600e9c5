// An ideal pinhole camera (no distortion) for the simulator's sensors.
//
// Image convention, used by every sensor and by the contour extractor: continuous
// pixel coordinates (u right, v down) with the origin at the top-left corner of the
// top-left pixel. Pixel (col, row) covers [col, col + 1) x [row, row + 1), so its
// centre is (col + 0.5, row + 0.5), and the image spans [0, width] x [0, height].
// With cx = width / 2 the principal point is the exact image centre. The camera
// frame has x right, y down, z forward (proto/semedge/v1/submap.proto).
//
// Example:
//   absl::StatusOr<PinholeCamera> camera = PinholeCamera::Create(calibration);
//   Eigen::Vector2d point_px = camera->Project(point_in_camera);  // needs z > 0
//   if (camera->IsInImage(point_px)) { ... }
//   Eigen::Vector3d ray_in_camera = camera->RayInCamera(point_px);  // unit length

#ifndef SEMEDGE_CLIENTS_VEHICLE_SIM_SENSORS_PINHOLE_H_
#define SEMEDGE_CLIENTS_VEHICLE_SIM_SENSORS_PINHOLE_H_

#include <optional>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "common/submap/submap.h"

namespace semedge::vehicle_sim {

class PinholeCamera {
 public:
  // Checks the image size (> 0) and focal lengths (> 0, finite).
  static absl::StatusOr<PinholeCamera> Create(const submap::CameraCalibration& calibration);

  int width_px() const { return width_px_; }
  int height_px() const { return height_px_; }
  double fx_px() const { return fx_px_; }
  double fy_px() const { return fy_px_; }
  double cx_px() const { return cx_px_; }
  double cy_px() const { return cy_px_; }

  // Pixel coordinates of a point in front of the camera; the caller ensures z > 0.
  Eigen::Vector2d Project(const Eigen::Vector3d& point_in_camera) const {
    const double inverse_depth = 1.0 / point_in_camera.z();
    return {fx_px_ * point_in_camera.x() * inverse_depth + cx_px_,
            fy_px_ * point_in_camera.y() * inverse_depth + cy_px_};
  }

  // Pixel coordinates, or nullopt for points with depth below `min_depth_m`.
  std::optional<Eigen::Vector2d> ProjectInFront(const Eigen::Vector3d& point_in_camera,
                                                double min_depth_m = 1e-6) const;

  // Unit-length viewing ray through a point of the image plane, in the camera frame.
  Eigen::Vector3d RayInCamera(const Eigen::Vector2d& point_px) const;

  // True inside the half-open image rectangle [0, width) x [0, height).
  bool IsInImage(const Eigen::Vector2d& point_px) const {
    return point_px.x() >= 0.0 && point_px.y() >= 0.0 && point_px.x() < width_px_ &&
           point_px.y() < height_px_;
  }

  // Centre of pixel (col, row).
  static Eigen::Vector2d PixelCenter(int col, int row) { return {col + 0.5, row + 0.5}; }

  // Largest ratio of a visible point's distance to its depth (reached at the image
  // corners): every point in the view with depth <= d lies within d times this.
  double MaxDistancePerDepth() const;

 private:
  PinholeCamera(int width_px, int height_px, double fx_px, double fy_px, double cx_px, double cy_px)
      : width_px_(width_px),
        height_px_(height_px),
        fx_px_(fx_px),
        fy_px_(fy_px),
        cx_px_(cx_px),
        cy_px_(cy_px) {}

  int width_px_;
  int height_px_;
  double fx_px_;
  double fy_px_;
  double cx_px_;
  double cy_px_;
};

}  // namespace semedge::vehicle_sim

#endif  // SEMEDGE_CLIENTS_VEHICLE_SIM_SENSORS_PINHOLE_H_
