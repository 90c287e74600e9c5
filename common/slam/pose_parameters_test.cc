#include "common/slam/pose_parameters.h"

#include <ceres/problem.h>
#include <gtest/gtest.h>

namespace semedge::slam {
namespace {

TEST(PoseParameters, RoundTripsAndUsesEigenStorageOrder) {
  const geo::Rigid3d pose(
      Eigen::Quaterniond(Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 3).normalized())),
                          Eigen::Vector3d(4.0, -5.0, 6.0));
  const PoseParameters parameters = PoseParameters::FromRigid(pose);
  EXPECT_DOUBLE_EQ(parameters.rotation_xyzw[3], pose.rotation.w());
  EXPECT_DOUBLE_EQ(parameters.rotation_xyzw[0], pose.rotation.x());
  const geo::Rigid3d back = parameters.ToRigid();
  EXPECT_LT(back.rotation.angularDistance(pose.rotation), 1e-12);
  EXPECT_LT((back.translation - pose.translation).norm(), 1e-12);
}

TEST(PoseParameters, AddsBlocksWithAQuaternionManifoldOnce) {
  ceres::Problem problem;
  PoseParameters pose;
  pose.AddToProblem(&problem);
  pose.AddToProblem(&problem);
  EXPECT_EQ(problem.NumParameterBlocks(), 2);
  EXPECT_EQ(problem.ParameterBlockTangentSize(pose.rotation()), 3);
  EXPECT_EQ(problem.ParameterBlockTangentSize(pose.translation()), 3);
  pose.SetConstant(&problem);
  EXPECT_TRUE(problem.IsParameterBlockConstant(pose.rotation()));
  EXPECT_TRUE(problem.IsParameterBlockConstant(pose.translation()));
}

}  // namespace
}  // namespace semedge::slam
