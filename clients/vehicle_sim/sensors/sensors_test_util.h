// Shared scenes for the sensor tests: built-in towns (built once per test binary), a
// small camera, and camera poses on lanes.

#ifndef SEMEDGE_CLIENTS_VEHICLE_SIM_SENSORS_SENSORS_TEST_UTIL_H_
#define SEMEDGE_CLIENTS_VEHICLE_SIM_SENSORS_SENSORS_TEST_UTIL_H_

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "clients/vehicle_sim/world/built_in_world.h"
#include "clients/vehicle_sim/world/world.h"
#include "common/geo/rigid3.h"
#include "common/submap/submap.h"

namespace semedge::vehicle_sim::sensors_test {

// The default town (6 x 4 blocks, hills): the camera can be far from the outer
// drivable-area boundary.
inline const World& HillyTown() {
  static const World* const world = [] {
    absl::StatusOr<World> built = BuiltInWorld(BuiltInTown::Options(), /*seed=*/1);
    EXPECT_TRUE(built.ok()) << built.status();
    return new World(*std::move(built));
  }();
  return *world;
}

// A small town on level terrain (roads still have crossfall, so the ground is at or
// below z = 0 along the crowns).
inline const World& FlatTown() {
  static const World* const world = [] {
    BuiltInTown::Options options;
    options.blocks_x = 3;
    options.blocks_y = 3;
    options.builder.terrain.num_hills = 0;
    options.builder.terrain.grade = 0.0;
    absl::StatusOr<World> built = BuiltInWorld(options, /*seed=*/2);
    EXPECT_TRUE(built.ok()) << built.status();
    return new World(*std::move(built));
  }();
  return *world;
}

// 640 x 360 with a 77 deg horizontal field of view; small images keep the tests fast.
inline submap::CameraCalibration SmallCalibration() {
  submap::CameraCalibration calibration;
  calibration.width_px = 640;
  calibration.height_px = 360;
  calibration.fx_px = 400.0;
  calibration.fy_px = 400.0;
  calibration.cx_px = 320.0;
  calibration.cy_px = 180.0;
  return calibration;
}

// A camera at `camera_in_enu` looking along heading `yaw_rad` (counter-clockwise from
// east), pitched down by `pitch_down_rad`, without roll.
inline geo::Rigid3d CameraLookingAlong(const Eigen::Vector3d& camera_in_enu,
                                       double yaw_rad,
                                       double pitch_down_rad = 0.0) {
  const Eigen::Vector3d forward(std::cos(yaw_rad) * std::cos(pitch_down_rad),
                                std::sin(yaw_rad) * std::cos(pitch_down_rad),
                                -std::sin(pitch_down_rad));
  const Eigen::Vector3d right(std::sin(yaw_rad), -std::cos(yaw_rad), 0.0);
  const Eigen::Vector3d down = forward.cross(right);
  Eigen::Matrix3d enu_from_camera;
  enu_from_camera << right, down, forward;
  return geo::Rigid3d(Eigen::Quaterniond(enu_from_camera), camera_in_enu);
}

// A point of a polyline at arc length `s_m` (horizontal) and the heading there.
struct PolylinePoint {
  Eigen::Vector3d point_in_enu = Eigen::Vector3d::Zero();
  double yaw_rad = 0.0;
};

inline PolylinePoint AlongPolyline(const Polyline3& polyline, double s_m) {
  PolylinePoint result;
  for (size_t i = 0; i + 1 < polyline.size(); ++i) {
    const Eigen::Vector3d& a = polyline[i];
    const Eigen::Vector3d& b = polyline[i + 1];
    const double length_m = (b - a).head<2>().norm();
    if (s_m <= length_m || i + 2 == polyline.size()) {
      const double t = length_m > 0.0 ? std::min(1.0, std::max(0.0, s_m / length_m)) : 0.0;
      result.point_in_enu = a + t * (b - a);
      result.yaw_rad = std::atan2(b.y() - a.y(), b.x() - a.x());
      return result;
    }
    s_m -= length_m;
  }
  return result;
}

// The road lane (not a connector) of class `road_class`, at least `min_length_m` long,
// whose middle is nearest to `xy_in_enu`.
inline const Lane& LaneNear(const World& world,
                            const Eigen::Vector2d& xy_in_enu,
                            RoadClass road_class,
                            double min_length_m) {
  const Lane* best = nullptr;
  double best_distance_m = std::numeric_limits<double>::infinity();
  for (const Lane& lane : world.lanes()) {
    if (!lane.road.valid() || lane.road_class != road_class || lane.length_m < min_length_m) continue;
    const Eigen::Vector3d middle = AlongPolyline(lane.centerline_in_enu, 0.5 * lane.length_m).point_in_enu;
    const double distance_m = (middle.head<2>() - xy_in_enu).norm();
    if (distance_m < best_distance_m) {
      best_distance_m = distance_m;
      best = &lane;
    }
  }
  EXPECT_NE(best, nullptr);
  return best != nullptr ? *best : world.lanes().front();
}

// A level camera `height_m` above the lane centre at `station_m`, looking along the lane.
inline geo::Rigid3d CameraOnLane(const World& world,
                                 const Lane& lane,
                                 double station_m,
                                 double height_m = 1.4) {
  const PolylinePoint at = AlongPolyline(lane.centerline_in_enu, station_m);
  Eigen::Vector3d camera_in_enu = at.point_in_enu;
  camera_in_enu.z() = world.GroundHeight(camera_in_enu.head<2>()) + height_m;
  return CameraLookingAlong(camera_in_enu, at.yaw_rad);
}

}  // namespace semedge::vehicle_sim::sensors_test

#endif  // SEMEDGE_CLIENTS_VEHICLE_SIM_SENSORS_SENSORS_TEST_UTIL_H_
