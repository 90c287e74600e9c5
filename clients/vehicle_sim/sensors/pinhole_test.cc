#include "clients/vehicle_sim/sensors/pinhole.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include <gtest/gtest.h>

namespace semedge::vehicle_sim {
namespace {

submap::CameraCalibration TestCalibration() {
  submap::CameraCalibration calibration;
  calibration.width_px = 640;
  calibration.height_px = 480;
  calibration.fx_px = 500.0;
  calibration.fy_px = 520.0;
  calibration.cx_px = 310.0;
  calibration.cy_px = 250.0;
  return calibration;
}

TEST(PinholeCamera, RejectsBadCalibration) {
  const double kNaN = std::numeric_limits<double>::quiet_NaN();
  const double kInf = std::numeric_limits<double>::infinity();
  EXPECT_TRUE(PinholeCamera::Create(TestCalibration()).ok());
  auto with = [](auto change) {
    submap::CameraCalibration calibration = TestCalibration();
    change(calibration);
    return PinholeCamera::Create(calibration).status();
  };
  EXPECT_FALSE(with([](auto& c) { c.width_px = 0; }).ok());
  EXPECT_FALSE(with([](auto& c) { c.height_px = -1; }).ok());
  EXPECT_FALSE(with([](auto& c) { c.fx_px = 0.0; }).ok());
  EXPECT_FALSE(with([](auto& c) { c.fy_px = -500.0; }).ok());
  EXPECT_FALSE(with([&](auto& c) { c.fx_px = kNaN; }).ok());
  EXPECT_FALSE(with([&](auto& c) { c.fy_px = kInf; }).ok());
  EXPECT_FALSE(with([&](auto& c) { c.cx_px = kNaN; }).ok());
  EXPECT_FALSE(with([&](auto& c) { c.cy_px = kInf; }).ok());
}

TEST(PinholeCamera, ProjectsKnownPoints) {
  const absl::StatusOr<PinholeCamera> camera = PinholeCamera::Create(TestCalibration());
  ASSERT_TRUE(camera.ok());
  EXPECT_EQ(camera->width_px(), 640);
  EXPECT_EQ(camera->height_px(), 480);
  // The optical axis hits the principal point at every depth.
  for (double z : {0.5, 3.0, 100.0}) {
    EXPECT_TRUE(camera->Project({0.0, 0.0, z}).isApprox(Eigen::Vector2d(310.0, 250.0)));
  }
  // u = fx x / z + cx, v = fy y / z + cy: x right, y down.
  const Eigen::Vector2d px = camera->Project({1.0, -0.5, 10.0});
  EXPECT_DOUBLE_EQ(px.x(), 310.0 + 50.0);
  EXPECT_DOUBLE_EQ(px.y(), 250.0 - 26.0);
  // Scaling a point along its ray does not move its projection.
  EXPECT_TRUE(camera->Project({2.0, -1.0, 20.0}).isApprox(px));
}

TEST(PinholeCamera, ProjectAndRayRoundTrip) {
  const absl::StatusOr<PinholeCamera> camera = PinholeCamera::Create(TestCalibration());
  ASSERT_TRUE(camera.ok());
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-100.0, 740.0);
  std::uniform_real_distribution<double> v(-100.0, 580.0);
  std::uniform_real_distribution<double> depth(0.2, 80.0);
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Vector2d point_px(u(rng), v(rng));
    const Eigen::Vector3d ray = camera->RayInCamera(point_px);
    ASSERT_NEAR(ray.norm(), 1.0, 1e-12);
    ASSERT_GT(ray.z(), 0.0);
    const double d = depth(rng);
    // Pixel -> ray -> point at depth d -> pixel.
    const Eigen::Vector3d point_in_camera = ray * (d / ray.z());
    ASSERT_NEAR(point_in_camera.z(), d, 1e-9);
    ASSERT_LT((camera->Project(point_in_camera) - point_px).norm(), 1e-9);
    // Point -> pixel -> ray is the point's direction.
    ASSERT_LT((camera->RayInCamera(camera->Project(point_in_camera)) - point_in_camera.normalized()).norm(),
              1e-12);
  }
}

TEST(PinholeCamera, ProjectInFrontRejectsPointsBehindOrTooNear) {
  const absl::StatusOr<PinholeCamera> camera = PinholeCamera::Create(TestCalibration());
  ASSERT_TRUE(camera.ok());
  EXPECT_FALSE(camera->ProjectInFront({0.0, 0.0, -1.0}).has_value());
  EXPECT_FALSE(camera->ProjectInFront({0.0, 0.0, 0.0}).has_value());
  EXPECT_FALSE(camera->ProjectInFront({1.0, 1.0, 0.05}, /*min_depth_m=*/0.1).has_value());
  EXPECT_FALSE(
      camera->ProjectInFront({0.0, 0.0, std::numeric_limits<double>::quiet_NaN()}).has_value());
  const std::optional<Eigen::Vector2d> px = camera->ProjectInFront({1.0, 1.0, 0.1}, 0.1);
  ASSERT_TRUE(px.has_value());
  EXPECT_TRUE(px->isApprox(camera->Project({1.0, 1.0, 0.1})));
}

TEST(PinholeCamera, ImageIsHalfOpenRectangle) {
  const absl::StatusOr<PinholeCamera> camera = PinholeCamera::Create(TestCalibration());
  ASSERT_TRUE(camera.ok());
  EXPECT_TRUE(camera->IsInImage({0.0, 0.0}));
  EXPECT_TRUE(camera->IsInImage({639.999, 479.999}));
  EXPECT_FALSE(camera->IsInImage({640.0, 10.0}));
  EXPECT_FALSE(camera->IsInImage({10.0, 480.0}));
  EXPECT_FALSE(camera->IsInImage({-1e-9, 10.0}));
  EXPECT_FALSE(camera->IsInImage({10.0, -1e-9}));
  EXPECT_FALSE(camera->IsInImage({std::numeric_limits<double>::quiet_NaN(), 10.0}));
  EXPECT_EQ(PinholeCamera::PixelCenter(0, 0), Eigen::Vector2d(0.5, 0.5));
  EXPECT_EQ(PinholeCamera::PixelCenter(639, 479), Eigen::Vector2d(639.5, 479.5));
  EXPECT_TRUE(camera->IsInImage(PinholeCamera::PixelCenter(639, 479)));
}

TEST(PinholeCamera, MaxDistancePerDepthIsReachedAtTheFarthestCorner) {
  const absl::StatusOr<PinholeCamera> camera = PinholeCamera::Create(TestCalibration());
  ASSERT_TRUE(camera.ok());
  const double ratio = camera->MaxDistancePerDepth();
  // cx = 310 and cy = 250 put the farthest corner at (640, 0).
  const Eigen::Vector3d corner_ray = camera->RayInCamera({640.0, 0.0});
  EXPECT_NEAR(ratio, 1.0 / corner_ray.z(), 1e-12);
  double largest = 0.0;
  for (int row = 0; row <= 480; row += 8) {
    for (int col = 0; col <= 640; col += 8) {
      const Eigen::Vector3d ray = camera->RayInCamera({static_cast<double>(col), static_cast<double>(row)});
      largest = std::max(largest, 1.0 / ray.z());
    }
  }
  EXPECT_LE(largest, ratio + 1e-12);
  EXPECT_GT(largest, ratio - 1e-3);
}

}  // namespace
}  // namespace semedge::vehicle_sim
