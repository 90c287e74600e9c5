#pragma once

// Cost functors for mapping with a pinhole camera, wheel odometry and GPS: the factors of
// the per-submap optimization and of the multi-session merge (paper III.A and III.B).
// Every functor is templated for ceres::AutoDiffCostFunction and has a static Create()
// (ReprojectionCostFunctor's gives ReprojectionCostFunction, the same residual with its
// Jacobians in closed form).
// Poses enter as the two blocks of common/slam/pose_parameters.h: the
// rotation of world_from_vehicle as an Eigen quaternion (x, y, z, w), then its translation
// in metres. Residuals are whitened (divided by their standard deviations), so robust loss
// scales are in standard deviations.
//
// Example:
//   PoseParameters pose = PoseParameters::FromRigid(world_from_vehicle);
//   pose.AddToProblem(&problem);
//   problem.AddResidualBlock(
//       ReprojectionCostFunctor::Create(intrinsics, camera_from_vehicle, keypoint_px, 0.5),
//       new ceres::HuberLoss(2.0), pose.rotation(), pose.translation(), point_in_world.data());

#include <cmath>

#include <ceres/autodiff_cost_function.h>
#include <ceres/sized_cost_function.h>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "common/geo/rigid3.h"
#include "common/slam/pinhole_camera.h"

namespace semedge::slam {

// Points closer to the image plane than this are treated as invalid (the solver rejects
// the step), m.
inline constexpr double kMinReprojectionDepthM = 1e-3;

// Reprojection error of a landmark into a pinhole camera rigidly mounted on the vehicle.
// Parameters: world_from_vehicle rotation (4), translation (3), point_in_world (3).
// Residual (2): (projection - keypoint) / sigma_px.
class ReprojectionCostFunctor {
 public:
  ReprojectionCostFunctor(const PinholeIntrinsics& intrinsics,
                          const geo::Rigid3d& camera_from_vehicle,
                          const Eigen::Vector2d& keypoint_px,
                          double sigma_px)
      : intrinsics_(intrinsics),
        camera_from_vehicle_rotation_(camera_from_vehicle.rotation.normalized().toRotationMatrix()),
        camera_from_vehicle_translation_(camera_from_vehicle.translation),
        keypoint_px_(keypoint_px),
        inverse_sigma_px_(1.0 / sigma_px) {}

  // A ReprojectionCostFunction: every bundle adjustment evaluates this residual for each of
  // its observations in every iteration, and automatic differentiation of it costs several
  // times what its Jacobians in closed form do.
  static ceres::CostFunction* Create(const PinholeIntrinsics& intrinsics,
                                     const geo::Rigid3d& camera_from_vehicle,
                                     const Eigen::Vector2d& keypoint_px,
                                     double sigma_px);

  template <typename T>
  bool operator()(const T* world_from_vehicle_rotation,
                  const T* world_from_vehicle_translation,
                  const T* point_in_world,
                  T* residuals) const {
    const Eigen::Map<const Eigen::Quaternion<T>> world_from_vehicle_q(world_from_vehicle_rotation);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> world_from_vehicle_t(
        world_from_vehicle_translation);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> point(point_in_world);
    const Eigen::Matrix<T, 3, 1> point_in_vehicle =
        world_from_vehicle_q.conjugate() * (point - world_from_vehicle_t);
    const Eigen::Matrix<T, 3, 1> point_in_camera =
        camera_from_vehicle_rotation_.cast<T>() * point_in_vehicle +
        camera_from_vehicle_translation_.cast<T>();
    if (point_in_camera[2] < T(kMinReprojectionDepthM)) {
      return false;
    }
    T projection_px[2];
    intrinsics_.Project(point_in_camera.data(), projection_px);
    residuals[0] = (projection_px[0] - T(keypoint_px_.x())) * T(inverse_sigma_px_);
    residuals[1] = (projection_px[1] - T(keypoint_px_.y())) * T(inverse_sigma_px_);
    return true;
  }

 private:
  friend class ReprojectionCostFunction;

  PinholeIntrinsics intrinsics_;
  Eigen::Matrix3d camera_from_vehicle_rotation_;
  Eigen::Vector3d camera_from_vehicle_translation_;
  Eigen::Vector2d keypoint_px_;
  double inverse_sigma_px_;
};

// ReprojectionCostFunctor's residual, with the Jacobians of the same expression derived by
// hand (the rotation as Eigen applies a quaternion to a vector, exact for the unit
// quaternions of the manifold). Tests hold it to automatic differentiation of the functor.
class ReprojectionCostFunction final : public ceres::SizedCostFunction<2, 4, 3, 3> {
 public:
  explicit ReprojectionCostFunction(const ReprojectionCostFunctor& functor) : functor_(functor) {}

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override;

 private:
  ReprojectionCostFunctor functor_;
};

// Error of the relative pose of two poses against a measured a_from_b (a loop closure, a
// PnP result, a visual-odometry edge). Parameters: world_from_a rotation (4), translation
// (3), world_from_b rotation (4), translation (3). Residual (6): sqrt_information *
// [translation error in frame a (m); rotation error (rad, 2 * vec of
// measured_b_from_a * estimated_a_from_b)].
class RelativePoseCostFunctor {
 public:
  using Matrix6d = Eigen::Matrix<double, 6, 6>;

  RelativePoseCostFunctor(const geo::Rigid3d& measured_a_from_b, const Matrix6d& sqrt_information)
      : measured_b_from_a_rotation_(measured_a_from_b.rotation.normalized().conjugate()),
        measured_b_in_a_(measured_a_from_b.translation),
        sqrt_information_(sqrt_information) {}

  static ceres::CostFunction* Create(const geo::Rigid3d& measured_a_from_b,
                                     const Matrix6d& sqrt_information) {
    return new ceres::AutoDiffCostFunction<RelativePoseCostFunctor, 6, 4, 3, 4, 3>(
        new RelativePoseCostFunctor(measured_a_from_b, sqrt_information));
  }

  template <typename T>
  bool operator()(const T* world_from_a_rotation,
                  const T* world_from_a_translation,
                  const T* world_from_b_rotation,
                  const T* world_from_b_translation,
                  T* residuals) const {
    return Evaluate(world_from_a_rotation, world_from_a_translation, world_from_b_rotation,
                    world_from_b_translation, T(1.0), residuals);
  }

  // The residual of a measurement taken in units of 1 / scale metres: the estimated
  // translation is divided by `scale` before it is compared (as WheelOdometryCostFunctor
  // takes its translation residuals in odometer units), so that scaling the trajectory and
  // the scale together leaves the residual unchanged.
  template <typename T>
  bool Evaluate(const T* world_from_a_rotation,
                const T* world_from_a_translation,
                const T* world_from_b_rotation,
                const T* world_from_b_translation,
                const T& scale,
                T* residuals) const {
    const Eigen::Map<const Eigen::Quaternion<T>> world_from_a_q(world_from_a_rotation);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> world_from_a_t(world_from_a_translation);
    const Eigen::Map<const Eigen::Quaternion<T>> world_from_b_q(world_from_b_rotation);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> world_from_b_t(world_from_b_translation);
    const Eigen::Quaternion<T> a_from_world_q = world_from_a_q.conjugate();
    const Eigen::Quaternion<T> a_from_b_q = a_from_world_q * world_from_b_q;
    const Eigen::Matrix<T, 3, 1> b_in_a =
        a_from_world_q * (world_from_b_t - world_from_a_t) / scale;
    const Eigen::Quaternion<T> error_q = measured_b_from_a_rotation_.cast<T>() * a_from_b_q;
    Eigen::Matrix<T, 6, 1> error;
    error.template head<3>() = b_in_a - measured_b_in_a_.cast<T>();
    error.template tail<3>() = T(2.0) * error_q.vec();
    Eigen::Map<Eigen::Matrix<T, 6, 1>> whitened(residuals);
    whitened = sqrt_information_.cast<T>() * error;
    return true;
  }

 private:
  Eigen::Quaterniond measured_b_from_a_rotation_;
  Eigen::Vector3d measured_b_in_a_;
  Matrix6d sqrt_information_;
};

// Wheel odometry between consecutive keyframes a and b, integrated since a.
struct WheelOdometryMeasurement {
  // Distance travelled by the vehicle origin (along its x axis), m.
  double distance_m = 0.0;
  // Change of heading about the vehicle's z axis, counter-clockwise, rad.
  double yaw_change_rad = 0.0;
  // Time between the keyframes, s (scales the yaw-rate bias).
  double duration_s = 0.0;
};

// Standard deviations of the planar odometry model; all must be positive. The translation
// sigmas are in odometer units (metres / odometer scale, so about metres).
struct WheelOdometrySigmas {
  // Of the travelled distance, m.
  double distance_m = 0.02;
  // Of the heading change, rad.
  double yaw_rad = 0.002;
  // Of sideways slip of the vehicle origin, m.
  double lateral_m = 0.02;
  // Of motion along the vehicle's z axis off the arc over the grade change (the body
  // pitching on its suspension), m.
  double vertical_m = 0.05;
  // Of the change of roll and of pitch, rad.
  double roll_pitch_rad = 0.01;
};

// Wheel odometry: the vehicle origin moves on an arc of the measured length and heading
// change, in the x-y plane of frame a as far as its heading goes and, over grade changes, up
// or down along half the change of pitch (the vehicle drives along its x axis on the road);
// sideways slip, vertical motion off that arc and roll/pitch change are softly held at
// zero. A body pitched against the road (by its load: nose up by p) drives along a
// direction p below its own x axis. Parameters: world_from_a rotation (4), translation (3),
// world_from_b rotation (4), translation (3), odometry calibration (3):
// [distance scale (true = scale * measured), yaw-rate bias (rad/s, measured = true +
// bias * duration), body pitch (rad, nose up above the direction of travel)]; hold the
// calibration block constant at {1, 0, 0} to trust the odometer and a level body.
// Residual (6): [along-arc, lateral, vertical, roll, pitch, yaw] / sigmas.
//
// The translation residuals are taken in odometer units (the motion divided by the scale),
// so that scaling the trajectory and the scale together leaves them unchanged. In metres,
// every slip residual would shrink with the trajectory, and a free scale would drift
// towards zero by as much as the other factors let it (percents with weak GPS).
class WheelOdometryCostFunctor {
 public:
  WheelOdometryCostFunctor(const WheelOdometryMeasurement& measurement,
                           const WheelOdometrySigmas& sigmas)
      : measurement_(measurement), sigmas_(sigmas) {}

  static ceres::CostFunction* Create(const WheelOdometryMeasurement& measurement,
                                     const WheelOdometrySigmas& sigmas) {
    return new ceres::AutoDiffCostFunction<WheelOdometryCostFunctor, 6, 4, 3, 4, 3, 3>(
        new WheelOdometryCostFunctor(measurement, sigmas));
  }

  template <typename T>
  bool operator()(const T* world_from_a_rotation,
                  const T* world_from_a_translation,
                  const T* world_from_b_rotation,
                  const T* world_from_b_translation,
                  const T* odometry_calibration,
                  T* residuals) const {
    using std::abs;
    using std::cos;
    using std::sin;
    const Eigen::Map<const Eigen::Quaternion<T>> world_from_a_q(world_from_a_rotation);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> world_from_a_t(world_from_a_translation);
    const Eigen::Map<const Eigen::Quaternion<T>> world_from_b_q(world_from_b_rotation);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> world_from_b_t(world_from_b_translation);
    const Eigen::Quaternion<T> a_from_world_q = world_from_a_q.conjugate();
    // In odometer units: metres / scale.
    const Eigen::Matrix<T, 3, 1> b_in_a =
        a_from_world_q * (world_from_b_t - world_from_a_t) / odometry_calibration[0];
    const Eigen::Quaternion<T> a_from_b_q = a_from_world_q * world_from_b_q;

    const T distance = T(measurement_.distance_m);
    const T yaw_rad =
        T(measurement_.yaw_change_rad) - odometry_calibration[1] * T(measurement_.duration_s);
    const T half_yaw = T(0.5) * yaw_rad;
    // A chord of an arc of length d and turn angle y is d * sin(y / 2) / (y / 2) long and
    // points along half the turn.
    const T sinc_half_yaw = abs(half_yaw) < T(1e-4) ? T(1.0) - half_yaw * half_yaw / T(6.0)
                                                    : sin(half_yaw) / half_yaw;
    const T chord = distance * sinc_half_yaw;
    const T cos_half = cos(half_yaw);
    const T sin_half = sin(half_yaw);
    const T along = cos_half * b_in_a[0] + sin_half * b_in_a[1];
    const T lateral = -sin_half * b_in_a[0] + cos_half * b_in_a[1];

    const Eigen::Quaternion<T> measured_b_from_a_q(cos_half, T(0.0), T(0.0), -sin_half);
    const Eigen::Quaternion<T> error_q = measured_b_from_a_q * a_from_b_q;

    residuals[0] = (along - chord) / T(sigmas_.distance_m);
    residuals[1] = lateral / T(sigmas_.lateral_m);
    // Vertically the chord points along half the pitch change too: up by half the angle
    // that b's forward axis rises above a's, less the body's pitch against the road.
    const T b_forward_rise = (a_from_b_q * Eigen::Matrix<T, 3, 1>::UnitX())[2];
    residuals[2] = (b_in_a[2] - along * (T(0.5) * b_forward_rise - odometry_calibration[2])) /
                   T(sigmas_.vertical_m);
    residuals[3] = T(2.0) * error_q.x() / T(sigmas_.roll_pitch_rad);
    residuals[4] = T(2.0) * error_q.y() / T(sigmas_.roll_pitch_rad);
    residuals[5] = T(2.0) * error_q.z() / T(sigmas_.yaw_rad);
    return true;
  }

 private:
  WheelOdometryMeasurement measurement_;
  WheelOdometrySigmas sigmas_;
};

// GPS position prior: the antenna (at antenna_in_vehicle; zero for the vehicle origin) is
// at the measured position in the world frame. Parameters: world_from_vehicle rotation
// (4), translation (3). Residual (3): (predicted - measured) / sigma per world axis.
class GpsPositionCostFunctor {
 public:
  GpsPositionCostFunctor(const Eigen::Vector3d& antenna_in_world,
                         const Eigen::Vector3d& sigma_m,
                         const Eigen::Vector3d& antenna_in_vehicle)
      : antenna_in_world_(antenna_in_world),
        inverse_sigma_(sigma_m.cwiseInverse()),
        antenna_in_vehicle_(antenna_in_vehicle) {}

  static ceres::CostFunction* Create(const Eigen::Vector3d& antenna_in_world,
                                     const Eigen::Vector3d& sigma_m,
                                     const Eigen::Vector3d& antenna_in_vehicle) {
    return new ceres::AutoDiffCostFunction<GpsPositionCostFunctor, 3, 4, 3>(
        new GpsPositionCostFunctor(antenna_in_world, sigma_m, antenna_in_vehicle));
  }

  template <typename T>
  bool operator()(const T* world_from_vehicle_rotation,
                  const T* world_from_vehicle_translation,
                  T* residuals) const {
    const Eigen::Map<const Eigen::Quaternion<T>> world_from_vehicle_q(world_from_vehicle_rotation);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> world_from_vehicle_t(
        world_from_vehicle_translation);
    const Eigen::Matrix<T, 3, 1> predicted_in_world =
        world_from_vehicle_q * antenna_in_vehicle_.cast<T>() + world_from_vehicle_t;
    Eigen::Map<Eigen::Matrix<T, 3, 1>> whitened(residuals);
    whitened =
        (predicted_in_world - antenna_in_world_.cast<T>()).cwiseProduct(inverse_sigma_.cast<T>());
    return true;
  }

 private:
  Eigen::Vector3d antenna_in_world_;
  Eigen::Vector3d inverse_sigma_;
  Eigen::Vector3d antenna_in_vehicle_;
};

// GPS fix whose error is a slowly varying receiver bias, estimated as its own state (see
// GaussMarkovBiasCostFunctor), plus white noise: the antenna moved by the bias is at the
// measured position. Parameters: world_from_vehicle rotation (4), translation (3),
// bias_in_world (3; measured = true + bias + noise). Residual (3): (antenna + bias -
// measured) / white sigma per world axis.
class BiasedGpsPositionCostFunctor {
 public:
  BiasedGpsPositionCostFunctor(const Eigen::Vector3d& antenna_in_world,
                               const Eigen::Vector3d& white_sigma_m,
                               const Eigen::Vector3d& antenna_in_vehicle)
      : antenna_in_world_(antenna_in_world),
        inverse_sigma_(white_sigma_m.cwiseInverse()),
        antenna_in_vehicle_(antenna_in_vehicle) {}

  static ceres::CostFunction* Create(const Eigen::Vector3d& antenna_in_world,
                                     const Eigen::Vector3d& white_sigma_m,
                                     const Eigen::Vector3d& antenna_in_vehicle) {
    return new ceres::AutoDiffCostFunction<BiasedGpsPositionCostFunctor, 3, 4, 3, 3>(
        new BiasedGpsPositionCostFunctor(antenna_in_world, white_sigma_m, antenna_in_vehicle));
  }

  template <typename T>
  bool operator()(const T* world_from_vehicle_rotation,
                  const T* world_from_vehicle_translation,
                  const T* bias_in_world,
                  T* residuals) const {
    const Eigen::Map<const Eigen::Quaternion<T>> world_from_vehicle_q(world_from_vehicle_rotation);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> world_from_vehicle_t(
        world_from_vehicle_translation);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> bias(bias_in_world);
    const Eigen::Matrix<T, 3, 1> predicted_in_world =
        world_from_vehicle_q * antenna_in_vehicle_.cast<T>() + world_from_vehicle_t + bias;
    Eigen::Map<Eigen::Matrix<T, 3, 1>> whitened(residuals);
    whitened =
        (predicted_in_world - antenna_in_world_.cast<T>()).cwiseProduct(inverse_sigma_.cast<T>());
    return true;
  }

 private:
  Eigen::Vector3d antenna_in_world_;
  Eigen::Vector3d inverse_sigma_;
  Eigen::Vector3d antenna_in_vehicle_;
};

// First-order Gauss-Markov process of a 3D bias (e.g. of GPS) between epochs a and b,
// duration_s apart, per axis: b_b = phi * b_a + w with phi = exp(-duration / correlation
// time) and w ~ N(0, sigma^2 (1 - phi^2)), which keeps the stationary standard deviation
// sigma (the discrete first-order Gauss-Markov process of Brown and Hwang, Introduction to
// Random Signals and Applied Kalman Filtering). Chained over consecutive epochs, with a
// prior N(0, sigma^2) on the first, it is the exact joint distribution of the bias at all
// epochs. Parameters: bias_a (3), bias_b (3). Residual (3): (b_b - phi * b_a) / (sigma
// sqrt(1 - phi^2)) per axis.
class GaussMarkovBiasCostFunctor {
 public:
  // duration_s and correlation_time_s must be positive and stationary_sigma positive.
  GaussMarkovBiasCostFunctor(double duration_s,
                             double correlation_time_s,
                             const Eigen::Vector3d& stationary_sigma)
      : phi_(std::exp(-duration_s / correlation_time_s)),
        inverse_sigma_(stationary_sigma.cwiseInverse() /
                       DrivingNoiseFactor(duration_s, correlation_time_s)) {}

  // sqrt(1 - phi^2): the standard deviation of w relative to sigma (computed without
  // cancellation for short steps).
  static double DrivingNoiseFactor(double duration_s, double correlation_time_s) {
    return std::sqrt(-std::expm1(-2.0 * duration_s / correlation_time_s));
  }

  static ceres::CostFunction* Create(double duration_s,
                                     double correlation_time_s,
                                     const Eigen::Vector3d& stationary_sigma) {
    return new ceres::AutoDiffCostFunction<GaussMarkovBiasCostFunctor, 3, 3, 3>(
        new GaussMarkovBiasCostFunctor(duration_s, correlation_time_s, stationary_sigma));
  }

  template <typename T>
  bool operator()(const T* bias_a, const T* bias_b, T* residuals) const {
    for (int axis = 0; axis < 3; ++axis) {
      residuals[axis] = (bias_b[axis] - T(phi_) * bias_a[axis]) * T(inverse_sigma_[axis]);
    }
    return true;
  }

 private:
  double phi_;
  Eigen::Vector3d inverse_sigma_;
};

// Weak prior that the vehicle stands about level (world z up). Neither GPS on a straight
// road nor a monocular camera observes the roll of a whole submap; this keeps it
// determined. Parameters: world_from_vehicle rotation (4). Residual (2): the world x and y
// components of the vehicle's up axis / sigma_rad (about the tilt angle for small tilts).
class TiltPriorCostFunctor {
 public:
  explicit TiltPriorCostFunctor(double sigma_rad) : inverse_sigma_rad_(1.0 / sigma_rad) {}

  static ceres::CostFunction* Create(double sigma_rad) {
    return new ceres::AutoDiffCostFunction<TiltPriorCostFunctor, 2, 4>(
        new TiltPriorCostFunctor(sigma_rad));
  }

  template <typename T>
  bool operator()(const T* world_from_vehicle_rotation, T* residuals) const {
    const Eigen::Map<const Eigen::Quaternion<T>> q(world_from_vehicle_rotation);
    // Third column of the rotation matrix of a unit quaternion.
    residuals[0] = T(2.0) * (q.x() * q.z() + q.w() * q.y()) * T(inverse_sigma_rad_);
    residuals[1] = T(2.0) * (q.y() * q.z() - q.w() * q.x()) * T(inverse_sigma_rad_);
    return true;
  }

 private:
  double inverse_sigma_rad_;
};

}  // namespace semedge::slam
