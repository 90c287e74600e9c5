#include "clients/vehicle_sim/sensors/pinhole.h"

#include <algorithm>
#include <cmath>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace semedge::vehicle_sim {

absl::StatusOr<PinholeCamera> PinholeCamera::Create(const submap::CameraCalibration& calibration) {
  if (calibration.width_px <= 0 || calibration.height_px <= 0) {
    return absl::InvalidArgumentError(absl::StrCat("calibration: image size ", calibration.width_px,
                                                   "x", calibration.height_px, " must be positive"));
  }
  // Written so that NaN fails too.
  if (!(calibration.fx_px > 0.0 && calibration.fy_px > 0.0) || !std::isfinite(calibration.fx_px) ||
      !std::isfinite(calibration.fy_px)) {
    return absl::InvalidArgumentError("calibration: fx_px and fy_px must be positive and finite");
  }
  if (!std::isfinite(calibration.cx_px) || !std::isfinite(calibration.cy_px)) {
    return absl::InvalidArgumentError("calibration: cx_px and cy_px must be finite");
  }
  return PinholeCamera(calibration.width_px,
                       calibration.height_px,
                       calibration.fx_px,
                       calibration.fy_px,
                       calibration.cx_px,
                       calibration.cy_px);
}

std::optional<Eigen::Vector2d> PinholeCamera::ProjectInFront(const Eigen::Vector3d& point_in_camera,
                                                             double min_depth_m) const {
  if (!(point_in_camera.z() >= min_depth_m)) return std::nullopt;
  return Project(point_in_camera);
}

Eigen::Vector3d PinholeCamera::RayInCamera(const Eigen::Vector2d& point_px) const {
  return Eigen::Vector3d((point_px.x() - cx_px_) / fx_px_, (point_px.y() - cy_px_) / fy_px_, 1.0)
      .normalized();
}

double PinholeCamera::MaxDistancePerDepth() const {
  const double x_m = std::max(std::abs(cx_px_), std::abs(width_px_ - cx_px_)) / fx_px_;
  const double y_m = std::max(std::abs(cy_px_), std::abs(height_px_ - cy_px_)) / fy_px_;
  return std::sqrt(1.0 + x_m * x_m + y_m * y_m);
}

}  // namespace semedge::vehicle_sim
