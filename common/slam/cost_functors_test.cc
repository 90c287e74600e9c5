#include "common/slam/cost_functors.h"

#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include <ceres/autodiff_cost_function.h>
#include <ceres/numeric_diff_cost_function.h>
#include <gtest/gtest.h>

#include "common/geo/rigid3.h"
#include "common/slam/cost_functor_testing.h"
#include "common/slam/pose_parameters.h"

namespace semedge::slam {
namespace {

using slam::testing::ExpectSameJacobians;

class RandomPoses {
 public:
  explicit RandomPoses(uint32_t seed) : random_(seed) {}

  geo::Rigid3d Pose(double translation_scale_m) {
    const Eigen::Quaterniond rotation(Eigen::Vector4d(Normal(), Normal(), Normal(), Normal()));
    return geo::Rigid3d(rotation.normalized(), translation_scale_m * Vector3());
  }
  Eigen::Vector3d Vector3() { return Eigen::Vector3d(Normal(), Normal(), Normal()); }
  double Uniform(double low, double high) {
    return std::uniform_real_distribution<double>(low, high)(random_);
  }
  double Normal() { return std::normal_distribution<double>(0.0, 1.0)(random_); }

 private:
  std::mt19937 random_;
};

constexpr int kTrials = 20;

// A vehicle pose within 20 m of the origin, a point 3-40 m in front of the camera and a
// keypoint anywhere in the image.
struct Observation {
  PoseParameters pose;
  Eigen::Vector3d point_in_world;
  Eigen::Vector2d keypoint_px;
};

Observation RandomObservation(const geo::Rigid3d& camera_from_vehicle, RandomPoses& random) {
  Observation observation;
  observation.pose = PoseParameters::FromRigid(random.Pose(20.0));
  const geo::Rigid3d world_from_camera = observation.pose.ToRigid() * camera_from_vehicle.Inverse();
  observation.point_in_world =
      world_from_camera * Eigen::Vector3d(random.Uniform(-5, 5), random.Uniform(-3, 3),
                                          random.Uniform(3.0, 40.0));
  observation.keypoint_px = Eigen::Vector2d(random.Uniform(0, 1280), random.Uniform(0, 720));
  return observation;
}

TEST(ReprojectionCostFunctor, JacobiansMatchNumericDerivatives) {
  RandomPoses random(1);
  const PinholeIntrinsics intrinsics{810.0, 790.0, 641.0, 362.0};
  for (int trial = 0; trial < kTrials; ++trial) {
    geo::Rigid3d camera_from_vehicle(
        Eigen::Quaterniond(Eigen::AngleAxisd(random.Uniform(-0.2, 0.2), Eigen::Vector3d::UnitY())) *
            Eigen::Quaterniond(0.5, 0.5, -0.5, 0.5),
        Eigen::Vector3d(0.1, 1.4, -1.5));
    Observation o = RandomObservation(camera_from_vehicle, random);
    const double sigma_px = 0.7;
    std::unique_ptr<ceres::CostFunction> analytic(
        ReprojectionCostFunctor::Create(intrinsics, camera_from_vehicle, o.keypoint_px, sigma_px));
    ceres::NumericDiffCostFunction<ReprojectionCostFunctor, ceres::CENTRAL, 2, 4, 3, 3> numeric(
        new ReprojectionCostFunctor(intrinsics, camera_from_vehicle, o.keypoint_px, sigma_px));
    ExpectSameJacobians(*analytic, numeric,
                        {o.pose.rotation(), o.pose.translation(), o.point_in_world.data()});
  }
}

TEST(ReprojectionCostFunctor, ClosedFormJacobiansMatchAutomaticDifferentiation) {
  // Create's Jacobians are derived by hand; automatic differentiation of the functor holds
  // them to rounding, with the camera mounted in any direction. Every other trial scales the
  // quaternion off the unit sphere: the ambient Jacobian must be that of the same formula
  // there too, not only where the manifold keeps it.
  RandomPoses random(2);
  const PinholeIntrinsics intrinsics{810.0, 790.0, 641.0, 362.0};
  for (int trial = 0; trial < 5 * kTrials; ++trial) {
    const geo::Rigid3d camera_from_vehicle = random.Pose(1.5);
    Observation o = RandomObservation(camera_from_vehicle, random);
    if (trial % 2 == 1) {
      Eigen::Map<Eigen::Vector4d>(o.pose.rotation()) *= random.Uniform(0.7, 1.3);
    }
    const double sigma_px = random.Uniform(0.3, 2.0);
    std::unique_ptr<ceres::CostFunction> closed_form(
        ReprojectionCostFunctor::Create(intrinsics, camera_from_vehicle, o.keypoint_px, sigma_px));
    ceres::AutoDiffCostFunction<ReprojectionCostFunctor, 2, 4, 3, 3> automatic(
        new ReprojectionCostFunctor(intrinsics, camera_from_vehicle, o.keypoint_px, sigma_px));
    ExpectSameJacobians(*closed_form, automatic,
                        {o.pose.rotation(), o.pose.translation(), o.point_in_world.data()},
                        /*tolerance=*/1e-11);
  }
}

TEST(ReprojectionCostFunctor, ClosedFormFillsOnlyTheJacobiansAskedFor) {
  RandomPoses random(3);
  const PinholeIntrinsics intrinsics{810.0, 790.0, 641.0, 362.0};
  const geo::Rigid3d camera_from_vehicle(Eigen::Quaterniond(0.5, 0.5, -0.5, 0.5),
                                         Eigen::Vector3d(0.0, 1.4, -1.5));
  Observation o = RandomObservation(camera_from_vehicle, random);
  std::unique_ptr<ceres::CostFunction> closed_form(
      ReprojectionCostFunctor::Create(intrinsics, camera_from_vehicle, o.keypoint_px, 0.5));
  double* parameters[] = {o.pose.rotation(), o.pose.translation(), o.point_in_world.data()};
  double residuals[2];
  double rotation[8], translation[6], point[6];
  double* all[] = {rotation, translation, point};
  ASSERT_TRUE(closed_form->Evaluate(parameters, residuals, all));
  double point_only[6];
  double* some[] = {nullptr, nullptr, point_only};
  double residuals_again[2];
  ASSERT_TRUE(closed_form->Evaluate(parameters, residuals_again, some));
  for (int i = 0; i < 6; ++i) EXPECT_EQ(point_only[i], point[i]);
  EXPECT_EQ(residuals_again[0], residuals[0]);
  EXPECT_EQ(residuals_again[1], residuals[1]);
}

TEST(ReprojectionCostFunctor, ClosedFormRejectsPointsBehindAndAtTheCamera) {
  const PinholeIntrinsics intrinsics{800.0, 800.0, 640.0, 360.0};
  // Camera looking along the vehicle's x axis, at the vehicle's origin.
  const geo::Rigid3d camera_from_vehicle(Eigen::Quaterniond(0.5, 0.5, -0.5, 0.5),
                                         Eigen::Vector3d::Zero());
  PoseParameters pose;
  std::unique_ptr<ceres::CostFunction> closed_form(
      ReprojectionCostFunctor::Create(intrinsics, camera_from_vehicle, {640.0, 360.0}, 0.5));
  const ReprojectionCostFunctor functor(intrinsics, camera_from_vehicle, {640.0, 360.0}, 0.5);
  // Behind the camera, and in front of it but nearer than kMinReprojectionDepthM.
  for (const double depth_m : {-10.0, 0.5 * kMinReprojectionDepthM}) {
    Eigen::Vector3d point(depth_m, 0.1, 0.0);
    double* parameters[] = {pose.rotation(), pose.translation(), point.data()};
    double residuals[2];
    double rotation[8], translation[6], jacobian_point[6];
    double* jacobians[] = {rotation, translation, jacobian_point};
    EXPECT_FALSE(closed_form->Evaluate(parameters, residuals, nullptr)) << depth_m;
    EXPECT_FALSE(closed_form->Evaluate(parameters, residuals, jacobians)) << depth_m;
    EXPECT_FALSE(functor(pose.rotation(), pose.translation(), point.data(), residuals)) << depth_m;
  }
  Eigen::Vector3d just_beyond(2.0 * kMinReprojectionDepthM, 0.0, 0.0);
  double* parameters[] = {pose.rotation(), pose.translation(), just_beyond.data()};
  double residuals[2];
  EXPECT_TRUE(closed_form->Evaluate(parameters, residuals, nullptr));
}

TEST(ReprojectionCostFunctor, ZeroAtTheTrueProjectionAndScaledBySigma) {
  const PinholeIntrinsics intrinsics{800.0, 800.0, 640.0, 360.0};
  // Camera looking along the vehicle's x axis.
  const geo::Rigid3d camera_from_vehicle(Eigen::Quaterniond(0.5, 0.5, -0.5, 0.5),
                                         Eigen::Vector3d(0.0, 1.4, 0.0));
  PoseParameters pose;
  Eigen::Vector3d point_in_world(10.0, 0.0, 1.4);  // straight ahead at camera height
  const ReprojectionCostFunctor exact(intrinsics, camera_from_vehicle, {640.0, 360.0}, 0.5);
  double residuals[2];
  ASSERT_TRUE(exact(pose.rotation(), pose.translation(), point_in_world.data(), residuals));
  EXPECT_NEAR(residuals[0], 0.0, 1e-9);
  EXPECT_NEAR(residuals[1], 0.0, 1e-9);
  const ReprojectionCostFunctor shifted(intrinsics, camera_from_vehicle, {641.0, 358.0}, 0.5);
  ASSERT_TRUE(shifted(pose.rotation(), pose.translation(), point_in_world.data(), residuals));
  EXPECT_NEAR(residuals[0], -2.0, 1e-9);
  EXPECT_NEAR(residuals[1], 4.0, 1e-9);
  // A point behind the camera is rejected.
  Eigen::Vector3d behind(-10.0, 0.0, 1.4);
  EXPECT_FALSE(exact(pose.rotation(), pose.translation(), behind.data(), residuals));
}

TEST(RelativePoseCostFunctor, JacobiansMatchNumericDerivatives) {
  RandomPoses random(2);
  for (int trial = 0; trial < kTrials; ++trial) {
    PoseParameters world_from_a = PoseParameters::FromRigid(random.Pose(50.0));
    PoseParameters world_from_b = PoseParameters::FromRigid(random.Pose(50.0));
    const geo::Rigid3d measured_a_from_b = random.Pose(5.0);
    Eigen::Matrix<double, 6, 6> sqrt_information = Eigen::Matrix<double, 6, 6>::Identity() * 3.0;
    sqrt_information(0, 4) = 0.5;
    sqrt_information(5, 1) = -0.25;
    std::unique_ptr<ceres::CostFunction> analytic(
        RelativePoseCostFunctor::Create(measured_a_from_b, sqrt_information));
    ceres::NumericDiffCostFunction<RelativePoseCostFunctor, ceres::CENTRAL, 6, 4, 3, 4, 3> numeric(
        new RelativePoseCostFunctor(measured_a_from_b, sqrt_information));
    ExpectSameJacobians(*analytic, numeric,
                        {world_from_a.rotation(), world_from_a.translation(),
                         world_from_b.rotation(), world_from_b.translation()});
  }
}

TEST(RelativePoseCostFunctor, ZeroAtTheMeasurement) {
  RandomPoses random(3);
  const geo::Rigid3d world_from_a_pose = random.Pose(50.0);
  const geo::Rigid3d a_from_b = random.Pose(5.0);
  PoseParameters world_from_a = PoseParameters::FromRigid(world_from_a_pose);
  PoseParameters world_from_b = PoseParameters::FromRigid(world_from_a_pose * a_from_b);
  const RelativePoseCostFunctor functor(a_from_b, Eigen::Matrix<double, 6, 6>::Identity());
  double residuals[6];
  ASSERT_TRUE(functor(world_from_a.rotation(), world_from_a.translation(),
                      world_from_b.rotation(), world_from_b.translation(), residuals));
  for (double residual : residuals) EXPECT_NEAR(residual, 0.0, 1e-9);
}

TEST(WheelOdometryCostFunctor, JacobiansMatchNumericDerivatives) {
  RandomPoses random(4);
  const WheelOdometrySigmas sigmas{0.02, 0.003, 0.03, 0.05, 0.01};
  for (int trial = 0; trial < kTrials; ++trial) {
    PoseParameters world_from_a = PoseParameters::FromRigid(random.Pose(50.0));
    PoseParameters world_from_b = PoseParameters::FromRigid(random.Pose(50.0));
    // Also at a straight-line measurement, where the arc model takes its series branch.
    const WheelOdometryMeasurement measurement{
        random.Uniform(0.5, 3.0), trial % 4 == 0 ? 0.0 : random.Uniform(-0.3, 0.3), 0.15};
    double calibration[3] = {random.Uniform(0.97, 1.03), random.Uniform(-0.01, 0.01),
                             random.Uniform(-0.01, 0.01)};
    std::unique_ptr<ceres::CostFunction> analytic(
        WheelOdometryCostFunctor::Create(measurement, sigmas));
    ceres::NumericDiffCostFunction<WheelOdometryCostFunctor, ceres::CENTRAL, 6, 4, 3, 4, 3, 3>
        numeric(new WheelOdometryCostFunctor(measurement, sigmas));
    ExpectSameJacobians(*analytic, numeric,
                        {world_from_a.rotation(), world_from_a.translation(),
                         world_from_b.rotation(), world_from_b.translation(), calibration});
  }
}

TEST(WheelOdometryCostFunctor, ZeroOnAnArcAndAccountsForCalibration) {
  // Drive 2 m along a left arc turning 0.2 rad, with the odometer 2 % short and a yaw-rate
  // bias of 0.01 rad/s over 0.5 s.
  const double true_distance_m = 2.0;
  const double true_yaw_rad = 0.2;
  const double radius_m = true_distance_m / true_yaw_rad;
  const geo::Rigid3d world_from_a(
      Eigen::Quaterniond(Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ())), {10.0, -4.0, 1.0});
  const geo::Rigid3d a_from_b(
      Eigen::Quaterniond(Eigen::AngleAxisd(true_yaw_rad, Eigen::Vector3d::UnitZ())),
      {radius_m * std::sin(true_yaw_rad), radius_m * (1.0 - std::cos(true_yaw_rad)), 0.0});
  PoseParameters a = PoseParameters::FromRigid(world_from_a);
  PoseParameters b = PoseParameters::FromRigid(world_from_a * a_from_b);
  const double scale = 1.0 / 0.98;
  const double bias_radps = 0.01;
  const WheelOdometryMeasurement measurement{true_distance_m / scale,
                                             true_yaw_rad + bias_radps * 0.5, 0.5};
  const WheelOdometryCostFunctor functor(measurement, WheelOdometrySigmas());
  double calibration[3] = {scale, bias_radps, 0.0};
  double residuals[6];
  ASSERT_TRUE(
      functor(a.rotation(), a.translation(), b.rotation(), b.translation(), calibration,
              residuals));
  for (double residual : residuals) EXPECT_NEAR(residual, 0.0, 1e-9);
  // An uncalibrated odometer sees the distance 4 cm short: 2 sigmas of 2 cm.
  double identity[3] = {1.0, bias_radps, 0.0};
  ASSERT_TRUE(
      functor(a.rotation(), a.translation(), b.rotation(), b.translation(), identity, residuals));
  EXPECT_NEAR(residuals[0], 0.04 * std::sin(0.1) / 0.1 / 0.02, 1e-6);
  EXPECT_NEAR(residuals[1], 0.0, 1e-9);
}

TEST(WheelOdometryCostFunctor, FollowsHalfThePitchChangeThroughASag) {
  // Drive 2 m over a sag of radius 400 m, heading east: the nose rises by 5 mrad and b is
  // 5 mm above a's x axis, which the arc explains and a level chord would not.
  const double distance_m = 2.0;
  const double pitch_change_rad = 0.005;
  const double radius_m = distance_m / pitch_change_rad;
  const geo::Rigid3d world_from_a(
      Eigen::Quaterniond(Eigen::AngleAxisd(0.02, Eigen::Vector3d::UnitY())), {3.0, 1.0, 2.0});
  const geo::Rigid3d a_from_b(
      Eigen::Quaterniond(Eigen::AngleAxisd(-pitch_change_rad, Eigen::Vector3d::UnitY())),
      {radius_m * std::sin(pitch_change_rad), 0.0,
       radius_m * (1.0 - std::cos(pitch_change_rad))});
  PoseParameters a = PoseParameters::FromRigid(world_from_a);
  PoseParameters b = PoseParameters::FromRigid(world_from_a * a_from_b);
  const WheelOdometrySigmas sigmas{0.02, 0.003, 0.02, 0.001, 0.01};
  const WheelOdometryCostFunctor functor(WheelOdometryMeasurement{distance_m, 0.0, 0.5}, sigmas);
  double calibration[3] = {1.0, 0.0, 0.0};
  double residuals[6];
  ASSERT_TRUE(functor(a.rotation(), a.translation(), b.rotation(), b.translation(), calibration,
                      residuals));
  EXPECT_NEAR(residuals[2], 0.0, 1e-3);
  // The pitch change itself is held by its own sigma: 5 mrad is half of 10 mrad.
  EXPECT_NEAR(std::abs(residuals[4]), 0.5, 1e-3);
  for (int i : {0, 1, 3, 5}) EXPECT_NEAR(residuals[i], 0.0, 1e-3) << i;
  // Raising b by 1 mm off the arc costs one vertical sigma.
  b.translation_m[2] += 0.001;
  ASSERT_TRUE(functor(a.rotation(), a.translation(), b.rotation(), b.translation(), calibration,
                      residuals));
  EXPECT_NEAR(std::abs(residuals[2]), 1.0, 0.05);
}

TEST(WheelOdometryCostFunctor, DrivesBelowTheAxisOfABodyPitchedNoseUp) {
  // A body pitched 4 mrad nose up on a level road: its x axis points 4 mrad above the
  // direction it drives in, so that after 3 m b lies 12 mm below a's x axis. Only the
  // calibration's pitch explains that.
  const double distance_m = 3.0;
  const double body_pitch_rad = 0.004;
  const Eigen::Quaterniond road_from_body(
      Eigen::AngleAxisd(-body_pitch_rad, Eigen::Vector3d::UnitY()));
  const geo::Rigid3d world_from_a(
      Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ())) * road_from_body,
      {1.0, 2.0, 0.5});
  // Level in the world: 3 m along a's x axis and down by the pitch.
  const geo::Rigid3d world_from_b(
      world_from_a.rotation,
      world_from_a * Eigen::Vector3d(distance_m, 0.0, -distance_m * std::tan(body_pitch_rad)));
  ASSERT_NEAR(world_from_b.translation.z(), world_from_a.translation.z(), 1e-12);
  PoseParameters a = PoseParameters::FromRigid(world_from_a);
  PoseParameters b = PoseParameters::FromRigid(world_from_b);
  const WheelOdometrySigmas sigmas{0.02, 0.003, 0.02, 0.002, 0.01};
  const WheelOdometryCostFunctor functor(WheelOdometryMeasurement{distance_m, 0.0, 0.5}, sigmas);
  double pitched[3] = {1.0, 0.0, body_pitch_rad};
  double residuals[6];
  ASSERT_TRUE(
      functor(a.rotation(), a.translation(), b.rotation(), b.translation(), pitched, residuals));
  // The factor takes the pitch as small: off by p^3 / 3 per metre driven, 6e-8 m here.
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(residuals[i], 0.0, 1e-4) << i;
  double level[3] = {1.0, 0.0, 0.0};
  ASSERT_TRUE(
      functor(a.rotation(), a.translation(), b.rotation(), b.translation(), level, residuals));
  EXPECT_NEAR(residuals[2], -distance_m * body_pitch_rad / 0.002, 1e-3);
}

TEST(WheelOdometryCostFunctor, IsInvariantToScalingTrajectoryAndOdometerScaleTogether) {
  // With a free odometer scale, the factor must not prefer a smaller world: scaling both
  // poses' translations and the scale by the same factor leaves every residual unchanged.
  RandomPoses random(7);
  const WheelOdometrySigmas sigmas{0.02, 0.003, 0.03, 0.05, 0.01};
  for (int trial = 0; trial < kTrials; ++trial) {
    const geo::Rigid3d world_from_a = random.Pose(50.0);
    const geo::Rigid3d world_from_b = world_from_a * random.Pose(1.0);
    const WheelOdometryMeasurement measurement{random.Uniform(0.5, 3.0),
                                               random.Uniform(-0.3, 0.3), 0.15};
    const WheelOdometryCostFunctor functor(measurement, sigmas);
    double residuals[6];
    double scaled_residuals[6];
    PoseParameters a = PoseParameters::FromRigid(world_from_a);
    PoseParameters b = PoseParameters::FromRigid(world_from_b);
    double calibration[3] = {1.01, 0.002, 0.003};
    ASSERT_TRUE(functor(a.rotation(), a.translation(), b.rotation(), b.translation(), calibration,
                        residuals));
    const double factor = 0.9;
    for (double& coordinate : a.translation_m) coordinate *= factor;
    for (double& coordinate : b.translation_m) coordinate *= factor;
    calibration[0] *= factor;
    ASSERT_TRUE(functor(a.rotation(), a.translation(), b.rotation(), b.translation(), calibration,
                        scaled_residuals));
    for (int i = 0; i < 6; ++i) EXPECT_NEAR(scaled_residuals[i], residuals[i], 1e-9) << i;
  }
}

TEST(GpsPositionCostFunctor, JacobiansMatchNumericDerivatives) {
  RandomPoses random(5);
  for (int trial = 0; trial < kTrials; ++trial) {
    PoseParameters pose = PoseParameters::FromRigid(random.Pose(100.0));
    const Eigen::Vector3d measured = 100.0 * random.Vector3();
    const Eigen::Vector3d sigma_m(1.5, 2.0, 3.5);
    const Eigen::Vector3d antenna_in_vehicle = random.Vector3();
    std::unique_ptr<ceres::CostFunction> analytic(
        GpsPositionCostFunctor::Create(measured, sigma_m, antenna_in_vehicle));
    ceres::NumericDiffCostFunction<GpsPositionCostFunctor, ceres::CENTRAL, 3, 4, 3> numeric(
        new GpsPositionCostFunctor(measured, sigma_m, antenna_in_vehicle));
    ExpectSameJacobians(*analytic, numeric, {pose.rotation(), pose.translation()});
  }
}

TEST(GpsPositionCostFunctor, UsesTheLeverArm) {
  const geo::Rigid3d world_from_vehicle(
      Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ())), {5.0, 6.0, 0.0});
  PoseParameters pose = PoseParameters::FromRigid(world_from_vehicle);
  // An antenna 1 m ahead of the origin of a vehicle heading north is 1 m north of it.
  const GpsPositionCostFunctor functor({5.0, 7.0, 1.0}, {0.5, 0.5, 2.0}, {1.0, 0.0, 1.0});
  double residuals[3];
  ASSERT_TRUE(functor(pose.rotation(), pose.translation(), residuals));
  EXPECT_NEAR(residuals[0], 0.0, 1e-12);
  EXPECT_NEAR(residuals[1], 0.0, 1e-12);
  EXPECT_NEAR(residuals[2], 0.0, 1e-12);
  const GpsPositionCostFunctor off({6.0, 7.0, 0.0}, {0.5, 0.5, 2.0}, {1.0, 0.0, 1.0});
  ASSERT_TRUE(off(pose.rotation(), pose.translation(), residuals));
  EXPECT_NEAR(residuals[0], -2.0, 1e-12);
  EXPECT_NEAR(residuals[2], 0.5, 1e-12);
}

TEST(BiasedGpsPositionCostFunctor, JacobiansMatchNumericDerivatives) {
  RandomPoses random(8);
  for (int trial = 0; trial < kTrials; ++trial) {
    PoseParameters pose = PoseParameters::FromRigid(random.Pose(100.0));
    const Eigen::Vector3d measured = 100.0 * random.Vector3();
    const Eigen::Vector3d white_sigma_m(0.3, 0.4, 0.6);
    const Eigen::Vector3d antenna_in_vehicle = random.Vector3();
    Eigen::Vector3d bias_m = 2.0 * random.Vector3();
    std::unique_ptr<ceres::CostFunction> analytic(
        BiasedGpsPositionCostFunctor::Create(measured, white_sigma_m, antenna_in_vehicle));
    ceres::NumericDiffCostFunction<BiasedGpsPositionCostFunctor, ceres::CENTRAL, 3, 4, 3, 3>
        numeric(new BiasedGpsPositionCostFunctor(measured, white_sigma_m, antenna_in_vehicle));
    ExpectSameJacobians(*analytic, numeric, {pose.rotation(), pose.translation(), bias_m.data()});
  }
}

TEST(BiasedGpsPositionCostFunctor, AddsTheBiasToTheAntenna) {
  const geo::Rigid3d world_from_vehicle(
      Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ())), {5.0, 6.0, 0.0});
  PoseParameters pose = PoseParameters::FromRigid(world_from_vehicle);
  // The antenna is at (5, 7, 1); a fix 2 m east and 1 m down of it is explained by that bias.
  const BiasedGpsPositionCostFunctor functor({7.0, 7.0, 0.0}, {0.5, 0.5, 1.0}, {1.0, 0.0, 1.0});
  Eigen::Vector3d bias_m(2.0, 0.0, -1.0);
  double residuals[3];
  ASSERT_TRUE(functor(pose.rotation(), pose.translation(), bias_m.data(), residuals));
  for (double residual : residuals) EXPECT_NEAR(residual, 0.0, 1e-12);
  // Without the bias, the residual is the offset in white sigmas.
  bias_m.setZero();
  ASSERT_TRUE(functor(pose.rotation(), pose.translation(), bias_m.data(), residuals));
  EXPECT_NEAR(residuals[0], -4.0, 1e-12);
  EXPECT_NEAR(residuals[1], 0.0, 1e-12);
  EXPECT_NEAR(residuals[2], 1.0, 1e-12);
}

TEST(GaussMarkovBiasCostFunctor, JacobiansMatchNumericDerivatives) {
  RandomPoses random(9);
  for (int trial = 0; trial < kTrials; ++trial) {
    const double duration_s = random.Uniform(0.05, 30.0);
    const double correlation_time_s = random.Uniform(10.0, 100.0);
    const Eigen::Vector3d sigma_m(1.5, random.Uniform(0.5, 2.0), 3.0);
    Eigen::Vector3d bias_a = 2.0 * random.Vector3();
    Eigen::Vector3d bias_b = 2.0 * random.Vector3();
    std::unique_ptr<ceres::CostFunction> analytic(
        GaussMarkovBiasCostFunctor::Create(duration_s, correlation_time_s, sigma_m));
    ceres::NumericDiffCostFunction<GaussMarkovBiasCostFunctor, ceres::CENTRAL, 3, 3, 3> numeric(
        new GaussMarkovBiasCostFunctor(duration_s, correlation_time_s, sigma_m));
    ExpectSameJacobians(*analytic, numeric, {bias_a.data(), bias_b.data()});
  }
}

TEST(GaussMarkovBiasCostFunctor, WhitensTheDrivingNoise) {
  // Over one correlation time the bias keeps exp(-1) of its value; the driving noise has a
  // standard deviation of sigma * sqrt(1 - exp(-2)).
  const Eigen::Vector3d sigma_m(1.5, 1.5, 3.0);
  const GaussMarkovBiasCostFunctor functor(60.0, 60.0, sigma_m);
  Eigen::Vector3d bias_a(1.0, -2.0, 4.0);
  Eigen::Vector3d bias_b = std::exp(-1.0) * bias_a;
  double residuals[3];
  ASSERT_TRUE(functor(bias_a.data(), bias_b.data(), residuals));
  for (double residual : residuals) EXPECT_NEAR(residual, 0.0, 1e-12);
  const double driving_sigma = std::sqrt(1.0 - std::exp(-2.0));
  EXPECT_NEAR(GaussMarkovBiasCostFunctor::DrivingNoiseFactor(60.0, 60.0), driving_sigma, 1e-15);
  bias_b += Eigen::Vector3d(1.5, 0.0, 1.5) * driving_sigma;
  ASSERT_TRUE(functor(bias_a.data(), bias_b.data(), residuals));
  EXPECT_NEAR(residuals[0], 1.0, 1e-12);
  EXPECT_NEAR(residuals[1], 0.0, 1e-12);
  EXPECT_NEAR(residuals[2], 0.5, 1e-12);
  // A short step is nearly a random walk: 1 - phi^2 = 2 dt / tau to first order, computed
  // without cancellation.
  EXPECT_NEAR(GaussMarkovBiasCostFunctor::DrivingNoiseFactor(1e-9, 60.0),
              std::sqrt(2e-9 / 60.0), 1e-9 * std::sqrt(2e-9 / 60.0));
}

TEST(TiltPriorCostFunctor, JacobiansMatchNumericDerivativesAndMeasureTilt) {
  RandomPoses random(6);
  for (int trial = 0; trial < kTrials; ++trial) {
    PoseParameters pose = PoseParameters::FromRigid(random.Pose(1.0));
    std::unique_ptr<ceres::CostFunction> analytic(TiltPriorCostFunctor::Create(0.05));
    ceres::NumericDiffCostFunction<TiltPriorCostFunctor, ceres::CENTRAL, 2, 4> numeric(
        new TiltPriorCostFunctor(0.05));
    ExpectSameJacobians(*analytic, numeric, {pose.rotation()});
  }
  // A heading change alone costs nothing; 0.01 rad of roll costs 0.2 sigmas.
  PoseParameters level = PoseParameters::FromRigid(geo::Rigid3d(
      Eigen::Quaterniond(Eigen::AngleAxisd(2.0, Eigen::Vector3d::UnitZ())), {1.0, 2.0, 3.0}));
  const TiltPriorCostFunctor functor(0.05);
  double residuals[2];
  ASSERT_TRUE(functor(level.rotation(), residuals));
  EXPECT_NEAR(Eigen::Vector2d(residuals[0], residuals[1]).norm(), 0.0, 1e-12);
  PoseParameters rolled = PoseParameters::FromRigid(geo::Rigid3d(
      Eigen::Quaterniond(Eigen::AngleAxisd(0.01, Eigen::Vector3d::UnitX())), {0.0, 0.0, 0.0}));
  ASSERT_TRUE(functor(rolled.rotation(), residuals));
  EXPECT_NEAR(Eigen::Vector2d(residuals[0], residuals[1]).norm(), 0.2, 1e-4);
}

}  // namespace
}  // namespace semedge::slam
