#pragma once

// Cost functors of the multi-session merge beyond those of common/slam/cost_functors.h
// (same conventions: world_from_vehicle rotation as an Eigen quaternion (x, y, z, w),
// whitened residuals, a static Create() for ceres::AutoDiffCostFunction).

#include <ceres/autodiff_cost_function.h>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "common/geo/rigid3.h"
#include "common/slam/cost_functors.h"

namespace semedge::merge {

// Keeps the vehicle's tilt near a measured one: the measured direction of the world's up
// axis in the vehicle frame (from the submap's own estimate, which saw the road's grade and
// crossfall) should map to world up. Neither GPS on a straight road nor relative poses fix
// the roll of a whole trajectory about its direction of travel; this weak prior does,
// without pulling sloped roads level as slam::TiltPriorCostFunctor (up_in_vehicle = z)
// would. Parameters: world_from_vehicle rotation (4). Residual (2): the world x and y
// components of R * up_in_vehicle / sigma_rad (about the tilt error for small errors).
class GravityPriorCostFunctor {
 public:
  GravityPriorCostFunctor(const Eigen::Vector3d& up_in_vehicle, double sigma_rad)
      : up_in_vehicle_(up_in_vehicle.normalized()), inverse_sigma_rad_(1.0 / sigma_rad) {}

  static ceres::CostFunction* Create(const Eigen::Vector3d& up_in_vehicle, double sigma_rad) {
    return new ceres::AutoDiffCostFunction<GravityPriorCostFunctor, 2, 4>(
        new GravityPriorCostFunctor(up_in_vehicle, sigma_rad));
  }

  template <typename T>
  bool operator()(const T* world_from_vehicle_rotation, T* residuals) const {
    const Eigen::Map<const Eigen::Quaternion<T>> q(world_from_vehicle_rotation);
    const Eigen::Matrix<T, 3, 1> up_in_world = q * up_in_vehicle_.cast<T>();
    residuals[0] = up_in_world.x() * T(inverse_sigma_rad_);
    residuals[1] = up_in_world.y() * T(inverse_sigma_rad_);
    return true;
  }

 private:
  Eigen::Vector3d up_in_vehicle_;
  double inverse_sigma_rad_;
};

// A submap's own relative pose between two of its keyframes, taken in its session's odometer
// units: the frontend scaled the whole drive by one odometer scale, so the merge gives each
// session one scale for its submaps' steps and for its wheel odometry alike. The scale is the
// first entry of the session's slam::WheelOdometryCostFunctor calibration block (true =
// scale * measured); the residual is slam::RelativePoseCostFunctor's with the estimated
// translation divided by it. Parameters: world_from_a rotation (4), translation (3),
// world_from_b rotation (4), translation (3), odometry calibration (3; only the scale is
// read). Residual (6): as slam::RelativePoseCostFunctor's.
class ScaledRelativePoseCostFunctor {
 public:
  using Matrix6d = slam::RelativePoseCostFunctor::Matrix6d;

  ScaledRelativePoseCostFunctor(const geo::Rigid3d& measured_a_from_b,
                                const Matrix6d& sqrt_information)
      : relative_pose_(measured_a_from_b, sqrt_information) {}

  static ceres::CostFunction* Create(const geo::Rigid3d& measured_a_from_b,
                                     const Matrix6d& sqrt_information) {
    return new ceres::AutoDiffCostFunction<ScaledRelativePoseCostFunctor, 6, 4, 3, 4, 3, 3>(
        new ScaledRelativePoseCostFunctor(measured_a_from_b, sqrt_information));
  }

  template <typename T>
  bool operator()(const T* world_from_a_rotation,
                  const T* world_from_a_translation,
                  const T* world_from_b_rotation,
                  const T* world_from_b_translation,
                  const T* odometry_calibration,
                  T* residuals) const {
    return relative_pose_.Evaluate(world_from_a_rotation, world_from_a_translation,
                                   world_from_b_rotation, world_from_b_translation,
                                   odometry_calibration[0], residuals);
  }

 private:
  slam::RelativePoseCostFunctor relative_pose_;
};

}  // namespace semedge::merge
