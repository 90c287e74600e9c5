#include "services/merge/merge_cost_functors.h"

#include <array>
#include <memory>
#include <random>
#include <vector>

#include <ceres/numeric_diff_cost_function.h>
#include <gtest/gtest.h>

#include "common/slam/cost_functor_testing.h"
#include "common/slam/cost_functors.h"
#include "common/slam/pose_parameters.h"

namespace semedge::merge {
namespace {

using slam::testing::ExpectSameJacobians;

TEST(GravityPriorCostFunctor, JacobiansMatchNumericDerivatives) {
  std::mt19937 random(5);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Vector3d up_in_vehicle(0.05 * normal(random), 0.05 * normal(random), 1.0);
    const double sigma_rad = 0.01 + 0.01 * trial;
    Eigen::Quaterniond rotation(
        Eigen::Vector4d(normal(random), normal(random), normal(random), normal(random)));
    rotation.normalize();
    const std::unique_ptr<ceres::CostFunction> analytic(
        GravityPriorCostFunctor::Create(up_in_vehicle, sigma_rad));
    const std::unique_ptr<ceres::CostFunction> numeric(
        new ceres::NumericDiffCostFunction<GravityPriorCostFunctor, ceres::CENTRAL, 2, 4>(
            new GravityPriorCostFunctor(up_in_vehicle, sigma_rad)));
    ExpectSameJacobians(*analytic, *numeric, {rotation.coeffs().data()});
  }
}

// A random pose within `extent_m` of the origin.
geo::Rigid3d RandomPose(std::mt19937* random, double extent_m) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::Quaterniond rotation(
      Eigen::Vector4d(normal(*random), normal(*random), normal(*random), normal(*random)));
  rotation.normalize();
  return geo::Rigid3d(rotation, extent_m * Eigen::Vector3d(normal(*random), normal(*random), normal(*random)));
}

TEST(ScaledRelativePoseCostFunctor, JacobiansMatchNumericDerivatives) {
  std::mt19937 random(7);
  std::uniform_real_distribution<double> scale_of(0.98, 1.02);
  for (int trial = 0; trial < 20; ++trial) {
    slam::PoseParameters a = slam::PoseParameters::FromRigid(RandomPose(&random, 50.0));
    slam::PoseParameters b = slam::PoseParameters::FromRigid(RandomPose(&random, 50.0));
    const geo::Rigid3d measured = RandomPose(&random, 5.0);
    ScaledRelativePoseCostFunctor::Matrix6d sqrt_information =
        ScaledRelativePoseCostFunctor::Matrix6d::Identity() * 2.0;
    sqrt_information(1, 3) = 0.4;
    std::array<double, 3> calibration = {scale_of(random), 0.01, -0.002};
    const std::unique_ptr<ceres::CostFunction> analytic(
        ScaledRelativePoseCostFunctor::Create(measured, sqrt_information));
    const std::unique_ptr<ceres::CostFunction> numeric(
        new ceres::NumericDiffCostFunction<ScaledRelativePoseCostFunctor, ceres::CENTRAL, 6, 4, 3, 4, 3, 3>(
            new ScaledRelativePoseCostFunctor(measured, sqrt_information)));
    ExpectSameJacobians(*analytic, *numeric,
                        {a.rotation(), a.translation(), b.rotation(), b.translation(), calibration.data()});
  }
}

TEST(ScaledRelativePoseCostFunctor, IsTheRelativePoseInOdometerUnits) {
  std::mt19937 random(8);
  const geo::Rigid3d world_from_a = RandomPose(&random, 20.0);
  const geo::Rigid3d measured = RandomPose(&random, 5.0);
  const ScaledRelativePoseCostFunctor::Matrix6d identity = ScaledRelativePoseCostFunctor::Matrix6d::Identity();
  const ScaledRelativePoseCostFunctor scaled(measured, identity);
  const slam::RelativePoseCostFunctor plain(measured, identity);
  const geo::Rigid3d world_from_b = RandomPose(&random, 20.0);
  slam::PoseParameters a = slam::PoseParameters::FromRigid(world_from_a);
  slam::PoseParameters b = slam::PoseParameters::FromRigid(world_from_b);
  // At scale 1 it is the plain relative pose.
  std::array<double, 3> unit = {1.0, 0.3, 0.1};
  double ours[6];
  double theirs[6];
  ASSERT_TRUE(scaled(a.rotation(), a.translation(), b.rotation(), b.translation(), unit.data(), ours));
  ASSERT_TRUE(plain(a.rotation(), a.translation(), b.rotation(), b.translation(), theirs));
  for (int r = 0; r < 6; ++r) EXPECT_DOUBLE_EQ(ours[r], theirs[r]) << r;
  // b placed exactly 1.004 times the measured step away: zero at scale 1.004 alone.
  constexpr double kScale = 1.004;
  geo::Rigid3d a_from_b = measured;
  a_from_b.translation *= kScale;
  slam::PoseParameters stretched_b = slam::PoseParameters::FromRigid(world_from_a * a_from_b);
  std::array<double, 3> calibration = {kScale, 0.0, 0.0};
  ASSERT_TRUE(scaled(a.rotation(), a.translation(), stretched_b.rotation(), stretched_b.translation(),
                     calibration.data(), ours));
  for (int r = 0; r < 6; ++r) EXPECT_NEAR(ours[r], 0.0, 1e-9) << r;
  ASSERT_TRUE(scaled(a.rotation(), a.translation(), stretched_b.rotation(), stretched_b.translation(),
                     unit.data(), ours));
  EXPECT_NEAR(Eigen::Vector3d(ours[0], ours[1], ours[2]).norm(), (kScale - 1.0) * measured.translation.norm(),
              1e-9);
}

TEST(GravityPriorCostFunctor, IsZeroAtTheMeasuredTiltAndGrowsWithTheError) {
  const Eigen::Quaterniond measured(Eigen::AngleAxisd(0.03, Eigen::Vector3d::UnitX()) *
                                    Eigen::AngleAxisd(1.2, Eigen::Vector3d::UnitZ()));
  const Eigen::Vector3d up_in_vehicle = measured.conjugate() * Eigen::Vector3d::UnitZ();
  const GravityPriorCostFunctor functor(up_in_vehicle, 0.01);
  double residuals[2];
  // Any heading with the same tilt fits.
  const Eigen::Quaterniond turned = Eigen::AngleAxisd(2.0, Eigen::Vector3d::UnitZ()) * measured;
  ASSERT_TRUE(functor(turned.coeffs().data(), residuals));
  EXPECT_NEAR(residuals[0], 0.0, 1e-12);
  EXPECT_NEAR(residuals[1], 0.0, 1e-12);
  // 0.01 rad more tilt: about one sigma.
  const Eigen::Quaterniond tilted = Eigen::AngleAxisd(0.01, Eigen::Vector3d::UnitY()) * measured;
  ASSERT_TRUE(functor(tilted.coeffs().data(), residuals));
  EXPECT_NEAR(std::hypot(residuals[0], residuals[1]), 1.0, 1e-3);
}

TEST(GravityPriorCostFunctor, ReducesToTheTiltPriorForALevelMeasurement) {
  const Eigen::Quaterniond rotation(
      Eigen::AngleAxisd(0.2, Eigen::Vector3d(0.3, -0.5, 1.0).normalized()));
  double ours[2];
  double tilt[2];
  ASSERT_TRUE(
      GravityPriorCostFunctor(Eigen::Vector3d::UnitZ(), 0.02)(rotation.coeffs().data(), ours));
  ASSERT_TRUE(slam::TiltPriorCostFunctor(0.02)(rotation.coeffs().data(), tilt));
  EXPECT_NEAR(ours[0], tilt[0], 1e-12);
  EXPECT_NEAR(ours[1], tilt[1], 1e-12);
}

}  // namespace
}  // namespace semedge::merge
