#include "services/reconstruct/refine_cost_functors.h"

#include <memory>

#include <ceres/numeric_diff_cost_function.h>
#include <gtest/gtest.h>

#include "common/slam/cost_functor_testing.h"

namespace semedge::reconstruct {
namespace {

geo::Rigid3d CameraFromTile() {
  // A camera 1.4 m above (2, 1, 0.3) looking along +x and 5 degrees down.
  Eigen::Matrix3d axes;
  axes << 0, -1, 0, 0, 0, -1, 1, 0, 0;
  const Eigen::Matrix3d rotation =
      Eigen::AngleAxisd(5.0 * M_PI / 180.0, Eigen::Vector3d::UnitX()).toRotationMatrix() * axes;
  const Eigen::Vector3d centre(2.0, 1.0, 1.7);
  return geo::Rigid3d(Eigen::Quaterniond(rotation), -(rotation * centre));
}

TEST(RefineCostFunctors, PointToSegmentMatchesNumericDerivatives) {
  const Intrinsics intrinsics{914.0, 914.0, 640.0, 360.0};
  const Eigen::Vector3d plane_a(0.3, 0.01, -0.02);
  const Eigen::Vector3d plane_b(0.31, 0.012, -0.018);
  const Eigen::Vector2d observed(700.3, 520.7);
  const std::unique_ptr<ceres::CostFunction> analytic(
      ContourPointToSegmentCost::Create(CameraFromTile(), intrinsics, observed, plane_a, plane_b));
  ceres::NumericDiffCostFunction<ContourPointToSegmentCost, ceres::CENTRAL, 1, 2, 2> numeric(
      new ContourPointToSegmentCost(CameraFromTile(), intrinsics, observed, plane_a, plane_b));
  double a[2] = {9.0, 0.4};
  double b[2] = {11.5, 0.9};
  slam::testing::ExpectSameJacobians(*analytic, numeric, {a, b});
  double a2[2] = {14.0, -3.0};
  double b2[2] = {14.2, -1.0};
  slam::testing::ExpectSameJacobians(*analytic, numeric, {a2, b2});
  // The closed form and automatic differentiation of the same residual agree too.
  const std::unique_ptr<ceres::CostFunction> autodiff(
      ContourPointToSegmentCost::CreateAutoDiff(CameraFromTile(), intrinsics, observed, plane_a, plane_b));
  slam::testing::ExpectSameJacobians(*analytic, *autodiff, {a, b});
  slam::testing::ExpectSameJacobians(*analytic, *autodiff, {a2, b2});
  // A vertex behind the camera: no residual.
  double behind[2] = {-5.0, 0.0};
  double residual = 0.0;
  const double* parameters[] = {behind, b};
  EXPECT_FALSE(analytic->Evaluate(parameters, &residual, nullptr));
}

TEST(RefineCostFunctors, PointToSegmentIsSignedDistanceInPixels) {
  const Intrinsics intrinsics{914.0, 914.0, 640.0, 360.0};
  const geo::Rigid3d camera_from_tile = CameraFromTile();
  const Eigen::Vector3d flat(0.3, 0.0, 0.0);
  double a[2] = {10.0, 0.0};
  double b[2] = {12.0, 0.0};
  auto project = [&](double x, double y) {
    const Eigen::Vector3d p = camera_from_tile * Eigen::Vector3d(x, y, 0.3);
    return Eigen::Vector2d(914.0 * p.x() / p.z() + 640.0, 914.0 * p.y() / p.z() + 360.0);
  };
  const Eigen::Vector2d pa = project(a[0], a[1]);
  const Eigen::Vector2d pb = project(b[0], b[1]);
  const Eigen::Vector2d direction = (pb - pa).normalized();
  const Eigen::Vector2d normal(-direction.y(), direction.x());
  const Eigen::Vector2d observed = 0.5 * (pa + pb) + 2.5 * normal;
  const ContourPointToSegmentCost cost(camera_from_tile, intrinsics, observed, flat, flat);
  double residual = 0.0;
  ASSERT_TRUE(cost(a, b, &residual));
  EXPECT_NEAR(residual, 2.5, 1e-9);
  // A point on the segment fits exactly.
  const ContourPointToSegmentCost on(camera_from_tile, intrinsics, 0.3 * pa + 0.7 * pb, flat, flat);
  ASSERT_TRUE(on(a, b, &residual));
  EXPECT_NEAR(residual, 0.0, 1e-9);
  // Behind the camera: no residual.
  double behind[2] = {-5.0, 0.0};
  EXPECT_FALSE(cost(behind, b, &residual));
}

TEST(RefineCostFunctors, SmoothnessAndPriorMatchNumericDerivatives) {
  const std::unique_ptr<ceres::CostFunction> smooth(SecondDifferenceCost::Create({0.1, -0.2}, 3.0));
  ceres::NumericDiffCostFunction<SecondDifferenceCost, ceres::CENTRAL, 2, 2, 2, 2> smooth_numeric(
      new SecondDifferenceCost({0.1, -0.2}, 3.0));
  double p[2] = {1.0, 2.0};
  double c[2] = {1.5, 2.2};
  double n[2] = {2.1, 2.3};
  slam::testing::ExpectSameJacobians(*smooth, smooth_numeric, {p, c, n});
  const std::unique_ptr<ceres::CostFunction> prior(PositionPriorCost::Create({1.0, 2.0}, 5.0));
  ceres::NumericDiffCostFunction<PositionPriorCost, ceres::CENTRAL, 2, 2> prior_numeric(
      new PositionPriorCost({1.0, 2.0}, 5.0));
  slam::testing::ExpectSameJacobians(*prior, prior_numeric, {c});
  // Collinear, evenly spaced vertices cost nothing against a zero reference.
  double residual[2];
  double q[2] = {2.0, 2.4};
  double r[2] = {3.0, 2.8};
  const SecondDifferenceCost straight(Eigen::Vector2d::Zero(), 3.0);
  ASSERT_TRUE(straight(p, q, r, residual));
  EXPECT_NEAR(residual[0], 0.0, 1e-12);
  EXPECT_NEAR(residual[1], 0.0, 1e-12);
}

}  // namespace
}  // namespace semedge::reconstruct
