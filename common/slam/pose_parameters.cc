#include "common/slam/pose_parameters.h"

#include <ceres/manifold.h>

namespace semedge::slam {

PoseParameters PoseParameters::FromRigid(const geo::Rigid3d& b_from_a) {
  PoseParameters pose;
  const Eigen::Quaterniond rotation = b_from_a.rotation.normalized();
  Eigen::Map<Eigen::Vector4d>(pose.rotation_xyzw.data()) = rotation.coeffs();
  Eigen::Map<Eigen::Vector3d>(pose.translation_m.data()) = b_from_a.translation;
  return pose;
}

geo::Rigid3d PoseParameters::ToRigid() const {
  const Eigen::Quaterniond rotation(Eigen::Map<const Eigen::Vector4d>(rotation_xyzw.data()));
  return geo::Rigid3d(rotation.normalized(),
                      Eigen::Map<const Eigen::Vector3d>(translation_m.data()));
}

void PoseParameters::AddToProblem(ceres::Problem* problem) {
  if (!problem->HasParameterBlock(rotation())) {
    problem->AddParameterBlock(rotation(), 4, new ceres::EigenQuaternionManifold());
  }
  if (!problem->HasParameterBlock(translation())) {
    problem->AddParameterBlock(translation(), 3);
  }
}

void PoseParameters::SetConstant(ceres::Problem* problem) {
  problem->SetParameterBlockConstant(rotation());
  problem->SetParameterBlockConstant(translation());
}

}  // namespace semedge::slam
