#pragma once

#include <Eigen/Core>

namespace semedge::slam {

// Intrinsics of an undistorted pinhole camera (camera frame: x right, y down, z forward).
// Pixel coordinates follow proto/semedge/v1/submap.proto: the origin is the top-left corner
// of the top-left pixel, so that pixel's centre is (0.5, 0.5); u = fx * x / z + cx.
struct PinholeIntrinsics {
  // Focal lengths, px.
  double fx_px = 800.0;
  double fy_px = 800.0;
  // Principal point, px.
  double cx_px = 640.0;
  double cy_px = 360.0;

  // Pixel of a point in the camera frame; the caller checks that z > 0.
  template <typename T>
  void Project(const T* point_in_camera, T* keypoint_px) const {
    keypoint_px[0] = T(fx_px) * point_in_camera[0] / point_in_camera[2] + T(cx_px);
    keypoint_px[1] = T(fy_px) * point_in_camera[1] / point_in_camera[2] + T(cy_px);
  }

  Eigen::Vector2d Project(const Eigen::Vector3d& point_in_camera) const {
    Eigen::Vector2d keypoint_px;
    Project(point_in_camera.data(), keypoint_px.data());
    return keypoint_px;
  }

  // Point on the plane z = 1 of the camera frame that projects to the keypoint.
  Eigen::Vector2d Normalize(const Eigen::Vector2d& keypoint_px) const {
    return Eigen::Vector2d((keypoint_px.x() - cx_px) / fx_px, (keypoint_px.y() - cy_px) / fy_px);
  }
};

}  // namespace semedge::slam
