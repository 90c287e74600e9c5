#include "services/merge/merge_cost_functors.h"

#include <memory>
#include <random>
#include <vector>

#include <ceres/numeric_diff_cost_function.h>
#include <gtest/gtest.h>

#include "common/slam/cost_functor_testing.h"
#include "common/slam/cost_functors.h"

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
