#pragma once

#include <array>

#include <ceres/problem.h>

#include "common/geo/rigid3.h"

namespace semedge::slam {

// Parameter blocks of one pose world_from_vehicle (or any b_from_a) for Ceres: a unit
// quaternion in Eigen's storage order (x, y, z, w) on ceres::EigenQuaternionManifold and a
// translation in metres. The cost functors in common/slam/cost_functors.h take these two
// blocks, in this order, for every pose.
//
// Example:
//   std::vector<PoseParameters> poses;
//   for (const geo::Rigid3d& world_from_vehicle : guesses) {
//     poses.push_back(PoseParameters::FromRigid(world_from_vehicle));
//   }
//   for (PoseParameters& pose : poses) pose.AddToProblem(&problem);
//   ... add residual blocks with pose.rotation_xyzw.data(), pose.translation_m.data() ...
//   const geo::Rigid3d refined = poses[0].ToRigid();
struct PoseParameters {
  std::array<double, 4> rotation_xyzw = {0.0, 0.0, 0.0, 1.0};
  std::array<double, 3> translation_m = {0.0, 0.0, 0.0};

  static PoseParameters FromRigid(const geo::Rigid3d& b_from_a);
  geo::Rigid3d ToRigid() const;

  // Adds both blocks to the problem, the rotation with an EigenQuaternionManifold (owned by
  // the problem). Safe to call again for a pose that is already in the problem.
  void AddToProblem(ceres::Problem* problem);
  // Holds both blocks constant (they must be in the problem).
  void SetConstant(ceres::Problem* problem);

  double* rotation() { return rotation_xyzw.data(); }
  double* translation() { return translation_m.data(); }
};

}  // namespace semedge::slam
