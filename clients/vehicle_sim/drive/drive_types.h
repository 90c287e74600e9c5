#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "common/geo/rigid3.h"

namespace semedge::vehicle_sim {

// Frames (as in proto/semedge/v1/submap.proto): ENU is the world's local frame (x east,
// y north, z up); the vehicle frame has x forward, y left, z up, origin on the ground below
// the rear axle; the camera frame has x right, y down, z forward.

// Another car, which hides what lies behind it: an oriented box standing on the ground.
struct CarBox {
  // Centre of the box (half its height above the ground).
  Eigen::Vector3d center_in_enu = Eigen::Vector3d::Zero();
  // Heading of the car's forward axis, counter-clockwise from east.
  double yaw_rad = 0.0;
  // Length, width, height.
  Eigen::Vector3d size_m = Eigen::Vector3d(4.5, 1.8, 1.5);
};

// The true state of the ego vehicle at one camera frame.
struct FrameTruth {
  int64_t stamp_ns = 0;
  geo::Rigid3d enu_from_vehicle;
  double speed_mps = 0.0;
  double yaw_rate_radps = 0.0;
  // Other cars near the ego vehicle at this time.
  std::vector<CarBox> other_cars;
};

}  // namespace semedge::vehicle_sim
