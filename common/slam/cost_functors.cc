#include "common/slam/cost_functors.h"

namespace semedge::slam {
namespace {

// [v]x: the matrix of the cross product v x (.).
Eigen::Matrix3d CrossProductMatrix(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return m;
}

}  // namespace

ceres::CostFunction* ReprojectionCostFunctor::Create(const PinholeIntrinsics& intrinsics,
                                                     const geo::Rigid3d& camera_from_vehicle,
                                                     const Eigen::Vector2d& keypoint_px,
                                                     double sigma_px) {
  return new ReprojectionCostFunction(
      ReprojectionCostFunctor(intrinsics, camera_from_vehicle, keypoint_px, sigma_px));
}

bool ReprojectionCostFunction::Evaluate(double const* const* parameters,
                                        double* residuals,
                                        double** jacobians) const {
  // world_from_vehicle = (u, w), Eigen's (x, y, z, w); its conjugate applied to p = point -
  // translation as Eigen does: f = p - 2 w (u x p) + 2 u x (u x p).
  const Eigen::Map<const Eigen::Vector3d> u(parameters[0]);
  const double w = parameters[0][3];
  const Eigen::Map<const Eigen::Vector3d> translation(parameters[1]);
  const Eigen::Map<const Eigen::Vector3d> point(parameters[2]);
  const Eigen::Vector3d p = point - translation;
  const Eigen::Vector3d u_cross_p = u.cross(p);
  const Eigen::Vector3d point_in_vehicle = p - 2.0 * w * u_cross_p + 2.0 * u.cross(u_cross_p);
  const Eigen::Vector3d point_in_camera = functor_.camera_from_vehicle_rotation_ * point_in_vehicle +
                                          functor_.camera_from_vehicle_translation_;
  if (point_in_camera.z() < kMinReprojectionDepthM) return false;
  const PinholeIntrinsics& intrinsics = functor_.intrinsics_;
  const double inverse_z = 1.0 / point_in_camera.z();
  const double s = functor_.inverse_sigma_px_;
  residuals[0] = (intrinsics.fx_px * point_in_camera.x() * inverse_z + intrinsics.cx_px -
                  functor_.keypoint_px_.x()) *
                 s;
  residuals[1] = (intrinsics.fy_px * point_in_camera.y() * inverse_z + intrinsics.cy_px -
                  functor_.keypoint_px_.y()) *
                 s;
  if (jacobians == nullptr) return true;

  // Residual by the point in the camera frame, then in the vehicle frame.
  Eigen::Matrix<double, 2, 3> by_camera;
  by_camera << s * intrinsics.fx_px * inverse_z, 0.0,
      -s * intrinsics.fx_px * point_in_camera.x() * inverse_z * inverse_z, 0.0,
      s * intrinsics.fy_px * inverse_z,
      -s * intrinsics.fy_px * point_in_camera.y() * inverse_z * inverse_z;
  const Eigen::Matrix<double, 2, 3> by_vehicle = by_camera * functor_.camera_from_vehicle_rotation_;
  using RowMajor23Map = Eigen::Map<Eigen::Matrix<double, 2, 3, Eigen::RowMajor>>;
  using RowMajor24Map = Eigen::Map<Eigen::Matrix<double, 2, 4, Eigen::RowMajor>>;
  if (jacobians[1] != nullptr || jacobians[2] != nullptr) {
    // df/dp = I - 2 w [u]x + 2 [u]x [u]x, and [u]x [u]x = u u^T - |u|^2 I.
    const Eigen::Matrix3d by_p_in_vehicle =
        Eigen::Matrix3d::Identity() - 2.0 * w * CrossProductMatrix(u) +
        2.0 * (u * u.transpose() - u.squaredNorm() * Eigen::Matrix3d::Identity());
    const Eigen::Matrix<double, 2, 3> by_p = by_vehicle * by_p_in_vehicle;
    if (jacobians[1] != nullptr) RowMajor23Map{jacobians[1]} = -by_p;
    if (jacobians[2] != nullptr) RowMajor23Map{jacobians[2]} = by_p;
  }
  if (jacobians[0] != nullptr) {
    // df/du = 2 w [p]x + 2 ((u.p) I + u p^T - 2 p u^T); df/dw = -2 (u x p).
    Eigen::Matrix<double, 3, 4> by_q_in_vehicle;
    by_q_in_vehicle.leftCols<3>() =
        2.0 * w * CrossProductMatrix(p) +
        2.0 * (u.dot(p) * Eigen::Matrix3d::Identity() + u * p.transpose() - 2.0 * p * u.transpose());
    by_q_in_vehicle.col(3) = -2.0 * u_cross_p;
    RowMajor24Map{jacobians[0]} = by_vehicle * by_q_in_vehicle;
  }
  return true;
}

}  // namespace semedge::slam
