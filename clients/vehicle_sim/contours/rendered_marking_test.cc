// Renderer and contour extraction together: a dash of the built-in town seen from a known
// pose comes back as the polygon its corners project to.

#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "clients/vehicle_sim/contours/contour_extractor.h"
#include "common/geo/douglas_peucker.h"
#include "clients/vehicle_sim/sensors/label_renderer.h"
#include "clients/vehicle_sim/world/built_in_world.h"

namespace semedge::vehicle_sim {
namespace {

using Point = Eigen::Vector2d;

submap::CameraCalibration Calibration() {
  submap::CameraCalibration calibration;
  calibration.width_px = 1280;
  calibration.height_px = 720;
  calibration.fx_px = calibration.fy_px = 900.0;
  calibration.cx_px = 640.0;
  calibration.cy_px = 360.0;
  return calibration;
}

// A camera `distance_m` behind the dash's centre along its length, 1.4 m over the ground,
// looking at the centre.
geo::Rigid3d CameraLookingAt(const World& world, const Marking& dash, double distance_m) {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : dash.outline_in_enu) centre += p;
  centre /= static_cast<double>(dash.outline_in_enu.size());
  // The dash's length direction: its longest outline edge.
  Eigen::Vector3d along = Eigen::Vector3d::UnitX();
  double longest = 0.0;
  for (size_t i = 0; i < dash.outline_in_enu.size(); ++i) {
    const Eigen::Vector3d edge = dash.outline_in_enu[(i + 1) % dash.outline_in_enu.size()] - dash.outline_in_enu[i];
    if (edge.head<2>().norm() > longest) {
      longest = edge.head<2>().norm();
      along = Eigen::Vector3d(edge.x(), edge.y(), 0.0).normalized();
    }
  }
  Eigen::Vector3d eye = centre - distance_m * along;
  eye.z() = world.GroundHeight(eye.head<2>()) + 1.4;
  const Eigen::Vector3d forward = (centre - eye).normalized();
  const Eigen::Vector3d right = forward.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d down = forward.cross(right);
  Eigen::Matrix3d enu_from_camera;
  enu_from_camera.col(0) = right;
  enu_from_camera.col(1) = down;
  enu_from_camera.col(2) = forward;
  return geo::Rigid3d(Eigen::Quaterniond(enu_from_camera), eye);
}

TEST(RenderedMarking, DashComesBackAsItsProjectedPolygon) {
  absl::StatusOr<World> world = BuiltInWorld(BuiltInTown::Options(), 3);
  ASSERT_TRUE(world.ok()) << world.status();
  absl::StatusOr<LabelRenderer> renderer =
      LabelRenderer::Create(*world, Calibration(), LabelRenderer::ExactOptions());
  ASSERT_TRUE(renderer.ok()) << renderer.status();
  ContourExtractor::Options options;
  options.simplify_epsilon_px = 0.3;
  absl::StatusOr<ContourExtractor> extractor = ContourExtractor::Create(options);
  ASSERT_TRUE(extractor.ok());

  int checked = 0;
  std::mt19937_64 rng(1);
  for (const Marking& dash : world->markings()) {
    if (dash.edge_type != EdgeType::kDash || dash.outline_in_enu.size() < 4) continue;
    if (checked == 5) break;
    const geo::Rigid3d enu_from_camera = CameraLookingAt(*world, dash, 7.0);
    const geo::Rigid3d camera_from_enu = enu_from_camera.Inverse();
    std::vector<Point> corners;
    for (const Eigen::Vector3d& p : dash.outline_in_enu) {
      corners.push_back(renderer->camera().Project(camera_from_enu * p));
    }
    const LabelImage image = renderer->Render(enu_from_camera, {}, rng);
    absl::StatusOr<ContourSet> set = extractor->Extract(image.labels);
    ASSERT_TRUE(set.ok());
    // The lane-marking contour around the dash's projected centre.
    Point centre = Point::Zero();
    for (const Point& c : corners) centre += c;
    centre /= static_cast<double>(corners.size());
    const size_t n = corners.size();
    const submap::Contour* found = nullptr;
    double best = INFINITY;
    for (const submap::Contour& c : set->contours) {
      if (c.semantic_class != v1::SEMANTIC_CLASS_LANE_MARKING || !c.closed) continue;
      Point mean = Point::Zero();
      for (const Point& p : c.points_px) mean += p;
      mean /= static_cast<double>(c.points_px.size());
      if ((mean - centre).norm() < best) {
        best = (mean - centre).norm();
        found = &c;
      }
    }
    ASSERT_NE(found, nullptr) << set->BriefReport();
    ASSERT_LT(best, 10.0);
    SCOPED_TRACE(::testing::Message() << "dash " << dash.id.value);
    // Every contour vertex lies on the projected outline, within 0.5 px.
    for (const Point& p : found->points_px) {
      double distance = INFINITY;
      for (size_t i = 0; i < n; ++i) {
        distance = std::min(distance, geo::PointToSegmentDistance(p, corners[i], corners[(i + 1) % n]));
      }
      EXPECT_LT(distance, 0.5) << p.transpose();
    }
    // Every projected corner (a turn of more than 45 degrees) has a contour vertex near it
    // (a slanted corner loses up to a pixel to the staircase).
    for (size_t i = 0; i < n; ++i) {
      const Point& corner = corners[i];
      const Point in = (corner - corners[(i + n - 1) % n]).normalized();
      const Point out = (corners[(i + 1) % n] - corner).normalized();
      if (in.dot(out) > std::cos(M_PI / 4)) continue;
      double distance = INFINITY;
      for (const Point& p : found->points_px) distance = std::min(distance, (p - corner).norm());
      EXPECT_LT(distance, 1.0) << corner.transpose();
    }
    ++checked;
  }
  EXPECT_EQ(checked, 5);
}

}  // namespace
}  // namespace semedge::vehicle_sim
