#include "common/slam/triangulation.h"

#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace semedge::slam {
namespace {

// Cameras looking along world +x (camera z) from a line of positions along x, offset from a
// point ahead at the side, like a forward-driving car passing a roadside landmark.
std::vector<TriangulationObservation> ForwardCameras(const Eigen::Vector3d& point_in_world,
                                                     int num_cameras,
                                                     double spacing_m,
                                                     double noise_px,
                                                     std::mt19937* random) {
  const PinholeIntrinsics intrinsics{800.0, 800.0, 640.0, 360.0};
  // camera x right = world -y, camera y down = world -z, camera z forward = world x.
  const Eigen::Quaterniond camera_from_world_rotation(0.5, 0.5, -0.5, 0.5);
  std::normal_distribution<double> noise(0.0, noise_px);
  std::vector<TriangulationObservation> observations;
  for (int i = 0; i < num_cameras; ++i) {
    const Eigen::Vector3d center_in_world(10000.0 + spacing_m * i, 5000.0, 1.4);
    TriangulationObservation observation;
    observation.intrinsics = intrinsics;
    observation.camera_from_world = geo::Rigid3d(camera_from_world_rotation,
                                                 -(camera_from_world_rotation * center_in_world));
    observation.keypoint_px =
        intrinsics.Project(observation.camera_from_world * point_in_world) +
        Eigen::Vector2d(noise(*random), noise(*random));
    observations.push_back(observation);
  }
  return observations;
}

TEST(Triangulator, RecoversAnExactPoint) {
  std::mt19937 random(1);
  const Eigen::Vector3d point_in_world(10030.0, 4990.0, 3.0);
  const auto observations = ForwardCameras(point_in_world, 8, 1.5, 0.0, &random);
  const TriangulationResult result = Triangulator::Triangulate(observations, {});
  ASSERT_TRUE(result.ok()) << result.BriefReport();
  EXPECT_LT((result.point_in_world - point_in_world).norm(), 1e-6);
  EXPECT_EQ(result.num_inliers, 8);
  EXPECT_LT(result.rms_error_px, 1e-6);
}

TEST(Triangulator, IsAccurateWithNoiseAndRemovesAGrossOutlier) {
  std::mt19937 random(2);
  double sum_squared_error_m2 = 0.0;
  const int kPoints = 200;
  int num_outliers_found = 0;
  for (int trial = 0; trial < kPoints; ++trial) {
    const Eigen::Vector3d point_in_world(
        10040.0 + std::uniform_real_distribution<double>(0.0, 10.0)(random),
        5000.0 + (trial % 2 ? 1.0 : -1.0) *
                     std::uniform_real_distribution<double>(5.0, 20.0)(random),
        std::uniform_real_distribution<double>(0.5, 8.0)(random));
    auto observations = ForwardCameras(point_in_world, 15, 1.5, 0.5, &random);
    observations[7].keypoint_px += Eigen::Vector2d(40.0, -25.0);
    const TriangulationResult result = Triangulator::Triangulate(observations, {});
    ASSERT_TRUE(result.ok()) << result.BriefReport();
    EXPECT_LT(result.rms_error_px, 1.0);
    num_outliers_found += result.is_inlier[7] ? 0 : 1;
    EXPECT_GE(result.num_inliers, 13);
    sum_squared_error_m2 += (result.point_in_world - point_in_world).squaredNorm();
  }
  EXPECT_EQ(num_outliers_found, kPoints);
  // 0.5 px at 800 px focal length over a 21 m baseline at 10-40 m range: centimetres.
  EXPECT_LT(std::sqrt(sum_squared_error_m2 / kPoints), 0.15);
}

TEST(Triangulator, RejectsSmallAnglesAndPointsBehindTheCameras) {
  std::mt19937 random(3);
  // Far ahead on the line of travel: rays are almost parallel.
  const auto far = ForwardCameras({12000.0, 5000.5, 1.5}, 5, 1.0, 0.0, &random);
  EXPECT_EQ(Triangulator::Triangulate(far, {}).status, TriangulationStatus::kSmallAngle);

  // Keypoints consistent with a point behind the cameras.
  auto behind = ForwardCameras({10030.0, 4990.0, 3.0}, 4, 1.5, 0.0, &random);
  for (TriangulationObservation& observation : behind) {
    const Eigen::Vector3d point_in_camera =
        observation.camera_from_world * Eigen::Vector3d(9970.0, 4990.0, 3.0);
    observation.keypoint_px = observation.intrinsics.Project(point_in_camera);
  }
  Triangulator::Options options;
  options.min_num_observations = 4;
  EXPECT_EQ(Triangulator::Triangulate(behind, options).status, TriangulationStatus::kBehindCamera);

  EXPECT_EQ(Triangulator::Triangulate({far[0]}, {}).status,
            TriangulationStatus::kTooFewObservations);
}

TEST(Triangulator, OptionsValidate) {
  EXPECT_TRUE(Triangulator::Options().Validate().ok());
  Triangulator::Options options;
  options.min_num_observations = 1;
  EXPECT_FALSE(options.Validate().ok());
  options = {};
  options.max_error_px = 0.0;
  EXPECT_FALSE(options.Validate().ok());
}

}  // namespace
}  // namespace semedge::slam
