#include "clients/vehicle_sim/frontend/ground_motion.h"

#include <cmath>
#include <optional>
#include <random>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>

namespace semedge::vehicle_sim {
namespace {

using ::testing::HasSubstr;

// A forward camera 1.4 m above the ground, pitched down by 3 degrees, as the recorder's.
submap::CameraCalibration TestCalibration() {
  submap::CameraCalibration calibration;
  calibration.width_px = 1280;
  calibration.height_px = 720;
  calibration.fx_px = 640.0 / std::tan(35.0 * M_PI / 180.0);
  calibration.fy_px = calibration.fx_px;
  calibration.cx_px = 640.0;
  calibration.cy_px = 360.0;
  calibration.camera_height_m = 1.4;
  Eigen::Matrix3d camera_from_vehicle_axes;
  camera_from_vehicle_axes << 0, -1, 0, 0, 0, -1, 1, 0, 0;
  const Eigen::Matrix3d rotation =
      Eigen::AngleAxisd(3.0 * M_PI / 180.0, Eigen::Vector3d::UnitX()).toRotationMatrix() * camera_from_vehicle_axes;
  const Eigen::Vector3d camera_in_vehicle(1.5, 0.0, 1.4);
  calibration.camera_from_vehicle = geo::Rigid3d(Eigen::Quaterniond(rotation), -(rotation * camera_in_vehicle));
  return calibration;
}

// A ground rectangle in the scene's frame (a's vehicle frame): centre, size, heading.
struct Rectangle {
  Eigen::Vector2d centre;
  double length_m;
  double width_m;
  double heading_rad = 0.0;

  std::vector<Eigen::Vector2d> Corners() const {
    const Eigen::Vector2d along(std::cos(heading_rad), std::sin(heading_rad));
    const Eigen::Vector2d across(-along.y(), along.x());
    const Eigen::Vector2d l = 0.5 * length_m * along;
    const Eigen::Vector2d w = 0.5 * width_m * across;
    return {centre - l - w, centre + l - w, centre + l + w, centre - l + w};
  }
};

// A lane line of 3 m dashes every 12 m, a solid edge line and a stop line.
std::vector<Rectangle> Markings() {
  std::vector<Rectangle> markings;
  for (double x = 1.0; x < 60.0; x += 12.0) markings.push_back({{x, 1.75}, 3.0, 0.15});
  markings.push_back({{37.0, -1.75}, 50.0, 0.15});
  markings.push_back({{14.0, 0.0}, 0.4, 3.2});
  return markings;
}

// The outlines of the markings as the vehicle at `scene_from_vehicle` sees them: the corners
// projected into the image, with pixel noise; outlines not wholly in the image are cut off at
// its edges as the frontend does, which the test keeps simple by leaving them out.
std::vector<submap::Contour> Observe(const submap::CameraCalibration& calibration,
                                     const PlanarMotion& scene_from_vehicle,
                                     const std::vector<Rectangle>& markings,
                                     double noise_px,
                                     std::mt19937* rng) {
  std::normal_distribution<double> noise(0.0, noise_px);
  const double c = std::cos(scene_from_vehicle.yaw_rad);
  const double s = std::sin(scene_from_vehicle.yaw_rad);
  std::vector<submap::Contour> contours;
  for (const Rectangle& marking : markings) {
    submap::Contour contour;
    contour.semantic_class = v1::SEMANTIC_CLASS_LANE_MARKING;
    contour.closed = true;
    bool visible = true;
    for (const Eigen::Vector2d& corner_in_scene : marking.Corners()) {
      const Eigen::Vector2d d = corner_in_scene - scene_from_vehicle.translation_m;
      const Eigen::Vector3d corner_in_vehicle(c * d.x() + s * d.y(), -s * d.x() + c * d.y(), 0.0);
      const Eigen::Vector3d p = calibration.camera_from_vehicle * corner_in_vehicle;
      if (p.z() < 0.5) {
        visible = false;
        break;
      }
      const Eigen::Vector2d pixel(calibration.fx_px * p.x() / p.z() + calibration.cx_px + noise(*rng),
                                  calibration.fy_px * p.y() / p.z() + calibration.cy_px + noise(*rng));
      if (pixel.x() < 0 || pixel.y() < 0 || pixel.x() > calibration.width_px || pixel.y() > calibration.height_px) {
        visible = false;
        break;
      }
      contour.points_px.push_back(pixel);
    }
    if (visible) contours.push_back(std::move(contour));
  }
  return contours;
}

TEST(GroundMotion, ProjectsPixelsOntoTheGroundPlane) {
  const submap::CameraCalibration calibration = TestCalibration();
  std::mt19937 rng(1);
  const GroundMotion ground(calibration, GroundMotion::Options());
  // One dash 8-11 m ahead, seen from the origin without noise.
  const std::vector<GroundPolyline> polylines =
      ground.Project(Observe(calibration, PlanarMotion(), {{{9.5, 1.75}, 3.0, 0.15}}, 0.0, &rng));
  ASSERT_EQ(polylines.size(), 1u);
  EXPECT_TRUE(polylines[0].closed);
  const std::vector<Eigen::Vector2d> corners = Rectangle{{9.5, 1.75}, 3.0, 0.15}.Corners();
  ASSERT_EQ(polylines[0].points_in_vehicle_m.size(), corners.size());
  for (size_t i = 0; i < corners.size(); ++i) {
    EXPECT_NEAR((polylines[0].points_in_vehicle_m[i] - corners[i]).norm(), 0.0, 1e-9) << i;
  }
}

TEST(GroundMotion, ClipsOutlinesToTheRange) {
  const submap::CameraCalibration calibration = TestCalibration();
  std::mt19937 rng(1);
  GroundMotion::Options options;
  options.max_range_m = 18.0;
  const GroundMotion ground(calibration, options);
  // A dash from 16 to 20 m: its near part stays, open, cut at 18 m.
  const std::vector<GroundPolyline> polylines =
      ground.Project(Observe(calibration, PlanarMotion(), {{{18.0, 1.75}, 4.0, 0.15}}, 0.0, &rng));
  ASSERT_EQ(polylines.size(), 1u);
  EXPECT_FALSE(polylines[0].closed);
  double max_x = 0.0;
  double min_x = 100.0;
  for (const Eigen::Vector2d& point : polylines[0].points_in_vehicle_m) {
    max_x = std::max(max_x, point.x());
    min_x = std::min(min_x, point.x());
  }
  EXPECT_NEAR(max_x, 18.0, 1e-9);
  EXPECT_NEAR(min_x, 16.0, 1e-9);
  // Start, two corners at 16 m, end: the far edge is gone.
  EXPECT_EQ(polylines[0].points_in_vehicle_m.size(), 4u);
}

TEST(GroundMotion, RecoversTheMotionFromAnOdometryGuessOffByTwoPercent) {
  const submap::CameraCalibration calibration = TestCalibration();
  const GroundMotion ground(calibration, GroundMotion::Options());
  std::mt19937 rng(7);
  const PlanarMotion truth{{6.0, 0.05}, 0.01};
  for (int trial = 0; trial < 40; ++trial) {
    const std::vector<GroundPolyline> a = ground.Project(Observe(calibration, PlanarMotion(), Markings(), 0.3, &rng));
    const std::vector<GroundPolyline> b = ground.Project(Observe(calibration, truth, Markings(), 0.3, &rng));
    const PlanarMotion guess{truth.translation_m * 1.02, truth.yaw_rad + 0.01};
    const GroundMotionEstimate estimate = ground.Estimate(a, b, guess);
    ASSERT_TRUE(estimate.success) << trial << ": " << estimate.reason;
    // One pair with 0.3 px of noise gives the forward motion within about 1.5 cm; the guess
    // was 12 cm off. Sideways, the markings 8-18 m ahead fix where b's frame puts a point
    // among them, less its offset and yaw apart.
    EXPECT_NEAR(estimate.b_in_a.translation_m.x(), truth.translation_m.x(), 0.03) << trial;
    const Eigen::Vector2d ahead(7.0, 0.0);  // 13 m ahead of a
    EXPECT_NEAR((estimate.b_in_a * ahead - truth * ahead).y(), 0.0, 0.03) << trial;
    EXPECT_NEAR(estimate.b_in_a.yaw_rad, truth.yaw_rad, 4e-3) << trial;  // the guess: 1e-2 off
    EXPECT_GT(estimate.forward_sigma_m, 0.0);
    EXPECT_LT(estimate.forward_sigma_m, 0.02);
  }
}

TEST(GroundMotion, MeanOfManyPairsGivesTheScaleToAFewHundredthsOfAPercent) {
  const submap::CameraCalibration calibration = TestCalibration();
  const GroundMotion ground(calibration, GroundMotion::Options());
  std::mt19937 rng(11);
  const PlanarMotion truth{{6.0, 0.0}, 0.0};
  double weighted = 0.0;
  double weights = 0.0;
  int registered = 0;
  for (int pair = 0; pair < 200; ++pair) {
    // The markings move under the vehicle from pair to pair.
    std::vector<Rectangle> markings = Markings();
    const double shift = std::uniform_real_distribution<double>(0.0, 12.0)(rng);
    for (Rectangle& marking : markings) marking.centre.x() -= shift;
    const std::vector<GroundPolyline> a = ground.Project(Observe(calibration, PlanarMotion(), markings, 0.5, &rng));
    const std::vector<GroundPolyline> b = ground.Project(Observe(calibration, truth, markings, 0.5, &rng));
    const PlanarMotion odometry{truth.translation_m * 1.004, 0.0};  // 0.4 % long
    const GroundMotionEstimate estimate = ground.Estimate(a, b, odometry);
    if (!estimate.success) continue;
    ++registered;
    const double scale = estimate.b_in_a.translation_m.dot(odometry.translation_m) /
                         odometry.translation_m.squaredNorm();
    const double sigma = estimate.forward_sigma_m / odometry.translation_m.norm();
    weighted += scale / (sigma * sigma);
    weights += 1.0 / (sigma * sigma);
  }
  // Many scenes have no dash end nor stop line in both views; about 40 % do.
  EXPECT_GT(registered, 60);
  ASSERT_GT(weights, 0.0);
  EXPECT_NEAR(weighted / weights, 1.0 / 1.004, 3e-4);
}

TEST(GroundMotion, LinesAlongTheRoadLeaveTheForwardMotionUnobserved) {
  const GroundMotion ground(TestCalibration(), GroundMotion::Options());
  // Two solid lines that run out of range at both ends, nothing across the road: as a
  // keyframe sees them, in its own frame.
  auto lines = []() {
    std::vector<GroundPolyline> polylines;
    for (const double y : {-1.75, -1.6, 1.6, 1.75}) {
      polylines.push_back({v1::SEMANTIC_CLASS_LANE_MARKING, false, {{2.0, y}, {10.0, y}, {18.0, y}}});
    }
    return polylines;
  };
  const GroundMotionEstimate estimate = ground.Estimate(lines(), lines(), PlanarMotion{{6.0, 0.0}, 0.0});
  EXPECT_FALSE(estimate.success);
  EXPECT_THAT(estimate.reason, HasSubstr("unobserved"));
  EXPECT_GT(estimate.num_inliers, 50);
}

TEST(GroundMotion, OptionsAreValidated) {
  GroundMotion::Options options;
  EXPECT_TRUE(options.Validate().ok());
  options.max_range_m = options.min_range_m;
  EXPECT_FALSE(options.Validate().ok());
  options = GroundMotion::Options();
  options.final_match_distance_m = 2 * options.initial_match_distance_m;
  EXPECT_FALSE(options.Validate().ok());
}

}  // namespace
}  // namespace semedge::vehicle_sim
