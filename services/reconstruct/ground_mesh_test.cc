#include "services/reconstruct/ground_mesh.h"

#include <cmath>

#include <gtest/gtest.h>

#include "clients/vehicle_sim/app/recorder.h"

namespace semedge::reconstruct {
namespace {

// A vehicle on the surface with upward normal `up` at `point`, heading along `heading`.
geo::Rigid3d PoseOn(const Eigen::Vector3d& point, const Eigen::Vector3d& up, const Eigen::Vector3d& heading) {
  const Eigen::Vector3d forward = (heading - heading.dot(up) * up).normalized();
  Eigen::Matrix3d rotation;
  rotation.col(0) = forward;
  rotation.col(1) = up.cross(forward);
  rotation.col(2) = up;
  return geo::Rigid3d(Eigen::Quaterniond(rotation).normalized(), point);
}

GroundSample SampleOn(const Eigen::Vector3d& point, const Eigen::Vector3d& up, const Eigen::Vector3d& heading,
                      int trace) {
  const submap::CameraCalibration calibration = vehicle_sim::Recorder::DefaultCalibration();
  // The vehicle origin such that the ground point under the camera is `point`.
  geo::Rigid3d pose = PoseOn(point, up, heading);
  const Eigen::Vector3d camera_in_vehicle = calibration.camera_from_vehicle.Inverse().translation;
  pose.translation = point - pose.rotation * Eigen::Vector3d(camera_in_vehicle.x(), camera_in_vehicle.y(), 0.0);
  return GroundSampleFromPose(pose, calibration.camera_from_vehicle, calibration.camera_height_m, trace);
}

TEST(GroundMesh, GroundSampleLiesUnderTheCamera) {
  const Eigen::Vector3d point(3.0, -2.0, 1.0);
  const GroundSample sample = SampleOn(point, Eigen::Vector3d(0.02, -0.01, 1.0).normalized(), Eigen::Vector3d::UnitX(), 0);
  EXPECT_NEAR((sample.point_in_tile - point).norm(), 0.0, 1e-9);
}

TEST(GroundMesh, FollowsSlopedRoad) {
  // z = 0.5 + 0.05 x + 0.02 y: a 5 % climb with a 2 % crossfall, two lanes driven both ways.
  const Eigen::Vector3d plane(0.5, 0.05, 0.02);
  auto height = [&](double x, double y) { return plane(0) + plane(1) * x + plane(2) * y; };
  const Eigen::Vector3d up = Eigen::Vector3d(-plane(1), -plane(2), 1.0).normalized();
  std::vector<GroundSample> samples;
  for (double x = 0.0; x <= 100.0; x += 6.0) {
    samples.push_back(SampleOn({x, -1.75, height(x, -1.75)}, up, Eigen::Vector3d::UnitX(), 0));
    samples.push_back(SampleOn({x + 3.0, 1.75, height(x + 3.0, 1.75)}, up, -Eigen::Vector3d::UnitX(), 1));
  }
  absl::StatusOr<GroundMesh> mesh = GroundMesh::Build(samples, GroundMesh::Options());
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  double worst = 0.0;
  for (double x = 5.0; x <= 95.0; x += 0.37) {
    for (double y = -6.0; y <= 6.0; y += 0.29) {
      const std::optional<double> z = mesh->Height({x, y});
      ASSERT_TRUE(z.has_value()) << x << " " << y;
      worst = std::max(worst, std::abs(*z - height(x, y)));
    }
  }
  EXPECT_LT(worst, 0.01);
}

TEST(GroundMesh, InterpolatesCrossfall) {
  // A cambered (crowned) road: 2.5 % down to both sides of the centre line, on a 1 % climb;
  // one trace per lane, so each side's slope comes from its vehicle's roll.
  auto height = [](double x, double y) { return 0.01 * x - 0.025 * std::abs(y); };
  auto up_at = [](double y) { return Eigen::Vector3d(-0.01, y > 0 ? 0.025 : -0.025, 1.0).normalized(); };
  std::vector<GroundSample> samples;
  for (double x = 0.0; x <= 100.0; x += 6.0) {
    samples.push_back(SampleOn({x, -1.75, height(x, -1.75)}, up_at(-1.75), Eigen::Vector3d::UnitX(), 0));
    samples.push_back(SampleOn({x + 2.0, 1.75, height(x + 2.0, 1.75)}, up_at(1.75), -Eigen::Vector3d::UnitX(), 1));
  }
  absl::StatusOr<GroundMesh> mesh = GroundMesh::Build(samples, GroundMesh::Options());
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  double worst = 0.0;
  for (double x = 5.0; x <= 95.0; x += 0.37) {
    for (double y = -7.0; y <= 7.0; y += 0.23) {
      const std::optional<double> z = mesh->Height({x, y});
      ASSERT_TRUE(z.has_value()) << x << " " << y;
      worst = std::max(worst, std::abs(*z - height(x, y)));
    }
  }
  EXPECT_LT(worst, 0.01);
  // The normal follows each side's slope.
  const std::optional<Eigen::Vector3d> left = mesh->Normal({50.0, 4.0});
  ASSERT_TRUE(left.has_value());
  EXPECT_NEAR(left->y() / left->z(), 0.025, 2e-3);
}

TEST(GroundMesh, MirrorsTheSlopeBeyondAKnownCrown) {
  // One trace in the right lane of a crowned two-way road (2.5 % down to both sides): its roll
  // only knows its own half. With the crown 1.75 m to its left the other half falls again.
  auto height = [](double x, double y) { return 0.01 * x - 0.025 * std::abs(y); };
  const Eigen::Vector3d up = Eigen::Vector3d(-0.01, -0.025, 1.0).normalized();
  std::vector<GroundSample> samples;
  for (double x = 0.0; x <= 100.0; x += 6.0) {
    samples.push_back(SampleOn({x, -1.75, height(x, -1.75)}, up, Eigen::Vector3d::UnitX(), 0));
  }
  double worst_without = 0.0;
  double worst_with = 0.0;
  for (bool crown : {false, true}) {
    for (GroundSample& sample : samples) sample.crown_left_m = crown ? std::optional<double>(1.75) : std::nullopt;
    absl::StatusOr<GroundMesh> mesh = GroundMesh::Build(samples, GroundMesh::Options());
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    double& worst = crown ? worst_with : worst_without;
    for (double x = 5.0; x <= 95.0; x += 0.37) {
      for (double y = -5.0; y <= 5.0; y += 0.23) {
        const std::optional<double> z = mesh->Height({x, y});
        ASSERT_TRUE(z.has_value()) << x << " " << y;
        worst = std::max(worst, std::abs(*z - height(x, y)));
      }
    }
  }
  // Without the crown the far lane rises on: 2.5 % over 3.25 m beyond it, twice.
  EXPECT_GT(worst_without, 0.1);
  EXPECT_LT(worst_with, 0.01);
}

TEST(GroundMesh, CrossfallFitAcrossSeveralTraces) {
  // Rolls are wrong by 1 % but six traces spread across the road give the true 3 % slope.
  auto height = [](double, double y) { return 0.03 * y; };
  const Eigen::Vector3d wrong_up = Eigen::Vector3d(0.0, -0.02, 1.0).normalized();
  std::vector<GroundSample> samples;
  int trace = 0;
  for (double y : {-2.0, -1.2, -0.4, 0.4, 1.2, 2.0}) {
    for (double x = 0.0; x <= 60.0; x += 6.0) {
      samples.push_back(SampleOn({x + trace, y, height(x + trace, y)}, wrong_up, Eigen::Vector3d::UnitX(), trace));
    }
    ++trace;
  }
  GroundMesh::Options options;
  options.lateral_window_m = 4.5;
  absl::StatusOr<GroundMesh> mesh = GroundMesh::Build(samples, options);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  double worst = 0.0;
  for (double x = 8.0; x <= 52.0; x += 0.5) {
    for (double y = -6.0; y <= 6.0; y += 0.25) {
      const std::optional<double> z = mesh->Height({x, y});
      ASSERT_TRUE(z.has_value());
      worst = std::max(worst, std::abs(*z - height(x, y)));
    }
  }
  EXPECT_LT(worst, 0.02);
}

TEST(GroundMesh, LiftsRaysOntoKnownPlane) {
  const Eigen::Vector3d plane(-1.0, 0.03, -0.02);
  auto height = [&](double x, double y) { return plane(0) + plane(1) * x + plane(2) * y; };
  const Eigen::Vector3d up = Eigen::Vector3d(-plane(1), -plane(2), 1.0).normalized();
  std::vector<GroundSample> samples;
  for (double x = -10.0; x <= 60.0; x += 6.0) {
    samples.push_back(SampleOn({x, 0.0, height(x, 0.0)}, up, Eigen::Vector3d::UnitX(), 0));
  }
  absl::StatusOr<GroundMesh> mesh = GroundMesh::Build(samples, GroundMesh::Options());
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  const Eigen::Vector3d camera(2.0, 0.0, height(2.0, 0.0) + 1.4);
  for (const Eigen::Vector2d& target : {Eigen::Vector2d(8.0, 1.5), Eigen::Vector2d(20.0, -5.0),
                                        Eigen::Vector2d(4.0, 0.2), Eigen::Vector2d(15.0, 6.5)}) {
    const Eigen::Vector3d point(target.x(), target.y(), height(target.x(), target.y()));
    const std::optional<GroundMesh::Hit> hit = mesh->IntersectRay(camera, point - camera);
    ASSERT_TRUE(hit.has_value()) << target.transpose();
    EXPECT_LT((hit->point_in_tile - point).norm(), 1e-6) << target.transpose();
    EXPECT_NEAR(hit->distance_m, (point - camera).norm(), 1e-6);
    EXPECT_GT(hit->normal_in_tile.dot(up), 1.0 - 1e-9);
  }
  // Rays that rise or leave the mesh miss.
  EXPECT_FALSE(mesh->IntersectRay(camera, Eigen::Vector3d(1.0, 0.0, 0.1)).has_value());
  EXPECT_FALSE(mesh->IntersectRay(camera, Eigen::Vector3d(0.0, 1.0, -0.01)).has_value());
}

TEST(GroundMesh, RejectsBadInput) {
  EXPECT_EQ(GroundMesh::Build({}, GroundMesh::Options()).status().code(), absl::StatusCode::kInvalidArgument);
  GroundMesh::Options options;
  options.max_edge_m = 0.0;
  std::vector<GroundSample> samples(3);
  samples[1].point_in_tile.x() = 5.0;
  samples[2].point_in_tile.x() = 10.0;
  EXPECT_EQ(GroundMesh::Build(samples, options).status().code(), absl::StatusCode::kInvalidArgument);
  samples[1].point_in_tile.x() = std::nan("");
  EXPECT_EQ(GroundMesh::Build(samples, GroundMesh::Options()).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace semedge::reconstruct
