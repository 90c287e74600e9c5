#include "clients/vehicle_sim/sensors/label_renderer.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "clients/vehicle_sim/sensors/landmark_observer.h"
#include "clients/vehicle_sim/sensors/sensors_test_util.h"
#include "clients/vehicle_sim/world/geometry.h"
#include "clients/vehicle_sim/world/osm_world.h"
#include "clients/vehicle_sim/world/shared_extract.h"

namespace semedge::vehicle_sim {
namespace {

using sensors_test::AlongPolyline;
using sensors_test::CameraLookingAlong;
using sensors_test::CameraOnLane;
using sensors_test::FlatTown;
using sensors_test::HillyTown;
using sensors_test::LaneNear;
using sensors_test::SmallCalibration;

uint8_t Value(LabelClass label) { return static_cast<uint8_t>(label); }

LabelClass LabelAt(const LabelImage& image, int col, int row) {
  return static_cast<LabelClass>(image.labels.at<uint8_t>(row, col));
}

LabelRenderer MakeRenderer(const World& world, const LabelRenderer::Options& options) {
  absl::StatusOr<LabelRenderer> renderer = LabelRenderer::Create(world, SmallCalibration(), options);
  EXPECT_TRUE(renderer.ok()) << renderer.status();
  return *std::move(renderer);
}

LabelImage RenderExact(const World& world,
                       const geo::Rigid3d& enu_from_camera,
                       const std::vector<CarBox>& cars = {}) {
  std::mt19937_64 rng(1);
  return MakeRenderer(world, LabelRenderer::ExactOptions()).Render(enu_from_camera, cars, rng);
}

int CountLabel(const LabelImage& image, LabelClass label) {
  return cv::countNonZero(image.labels == Value(label));
}

int CountDifferent(const cv::Mat& a, const cv::Mat& b) { return cv::countNonZero(a != b); }

// The label of the world surface at a horizontal point by the renderer's rules: the
// marking painted last among those holding the point, else drivable or background.
LabelClass TruthAt(const World& world, const Eigen::Vector2d& xy_in_enu) {
  constexpr std::array<EdgeClass, 5> kPaintOrder = {EdgeClass::kDrivableArea, EdgeClass::kLaneMarking,
                                                   EdgeClass::kCrosswalk, EdgeClass::kStopLine,
                                                   EdgeClass::kArrow};
  LabelClass label = world.IsOnRoad(xy_in_enu) ? LabelClass::kDrivable : LabelClass::kBackground;
  int best_rank = -1;
  for (MarkingId id : world.MarkingsNear(xy_in_enu, 0.0)) {
    const Marking& marking = world.marking(id);
    Polyline2 ring;
    for (const Eigen::Vector3d& p : marking.outline_in_enu) ring.push_back(p.head<2>());
    if (!PointInRing(xy_in_enu, ring)) continue;
    const int rank = static_cast<int>(
        std::find(kPaintOrder.begin(), kPaintOrder.end(), marking.edge_class) - kPaintOrder.begin());
    if (rank > best_rank) {
      best_rank = rank;
      label = LabelClassOf(marking.edge_class);
    }
  }
  return label;
}

// Where the viewing ray through `point_px` first meets the ground (GroundHeight, found
// by marching and bisection), if it does at a depth of at most `max_depth_m`.
std::optional<Eigen::Vector3d> GroundHit(const World& world,
                                         const PinholeCamera& camera,
                                         const geo::Rigid3d& enu_from_camera,
                                         const Eigen::Vector2d& point_px,
                                         double max_depth_m) {
  const Eigen::Vector3d ray_in_camera = camera.RayInCamera(point_px);
  const Eigen::Vector3d step_in_enu = enu_from_camera.rotation * (ray_in_camera / ray_in_camera.z());
  const Eigen::Vector3d& origin = enu_from_camera.translation;
  auto above_ground = [&](double depth_m) {
    const Eigen::Vector3d p = origin + depth_m * step_in_enu;
    return p.z() - world.GroundHeight(p.head<2>());
  };
  constexpr double kStep_m = 0.5;
  double previous_m = 0.1;
  if (above_ground(previous_m) <= 0.0) return std::nullopt;
  for (double depth_m = previous_m + kStep_m; depth_m <= max_depth_m; depth_m += kStep_m) {
    if (above_ground(depth_m) > 0.0) {
      previous_m = depth_m;
      continue;
    }
    double lo = previous_m;
    double hi = depth_m;
    for (int i = 0; i < 40; ++i) {
      const double mid = 0.5 * (lo + hi);
      (above_ground(mid) > 0.0 ? lo : hi) = mid;
    }
    return origin + hi * step_in_enu;
  }
  return std::nullopt;
}

struct TruthComparison {
  int compared = 0;
  // Pixels whose label differs from the surface seen through their centre but matches
  // the surface seen through a point within a quarter pixel (boundaries).
  int near_edge = 0;
  int wrong = 0;
  std::array<int, 7> compared_by_label{};
};

// Compares every `stride`-th pixel with the surface its centre sees within `max_depth_m`.
// With `report`, the first wrong pixels are test failures.
TruthComparison CompareWithTruth(const World& world,
                                 const LabelRenderer& renderer,
                                 const geo::Rigid3d& enu_from_camera,
                                 const LabelImage& image,
                                 int stride,
                                 double max_depth_m,
                                 bool report = true) {
  TruthComparison result;
  const PinholeCamera& camera = renderer.camera();
  for (int row = stride / 2; row < camera.height_px(); row += stride) {
    for (int col = stride / 2; col < camera.width_px(); col += stride) {
      const Eigen::Vector2d center_px = PinholeCamera::PixelCenter(col, row);
      const std::optional<Eigen::Vector3d> hit =
          GroundHit(world, camera, enu_from_camera, center_px, max_depth_m);
      if (!hit) continue;
      ++result.compared;
      const LabelClass rendered = LabelAt(image, col, row);
      ++result.compared_by_label[static_cast<int>(rendered)];
      if (TruthAt(world, hit->head<2>()) == rendered) continue;
      bool near_edge = false;
      for (const Eigen::Vector2d& d : {Eigen::Vector2d(-0.25, -0.25), Eigen::Vector2d(0.25, -0.25),
                                       Eigen::Vector2d(-0.25, 0.25), Eigen::Vector2d(0.25, 0.25)}) {
        const std::optional<Eigen::Vector3d> nearby =
            GroundHit(world, camera, enu_from_camera, center_px + d, max_depth_m + 1.0);
        near_edge |= nearby && TruthAt(world, nearby->head<2>()) == rendered;
      }
      ++(near_edge ? result.near_edge : result.wrong);
      if (report && !near_edge && result.wrong <= 10) {
        ADD_FAILURE() << "pixel (" << col << ", " << row << ") rendered " << static_cast<int>(rendered)
                      << ", ground at " << hit->transpose() << " is "
                      << static_cast<int>(TruthAt(world, hit->head<2>()));
      }
    }
  }
  return result;
}

// A camera on the main street near the town centre, far (> 150 m) from the outer
// drivable-area boundary, which is then outside the renderer's query radius.
geo::Rigid3d MainStreetCamera(double station_m = 5.0) {
  const Lane& lane = LaneNear(HillyTown(), {0.0, 0.0}, RoadClass::kSecondary, 60.0);
  return CameraOnLane(HillyTown(), lane, station_m);
}

TEST(LabelRenderer, ValidatesOptions) {
  const World& world = FlatTown();
  EXPECT_TRUE(LabelRenderer::Options().Validate().ok());
  EXPECT_TRUE(LabelRenderer::ExactOptions().Validate().ok());
  auto invalid = [](auto change) {
    LabelRenderer::Options options;
    change(options);
    return !options.Validate().ok();
  };
  EXPECT_TRUE(invalid([](auto& o) { o.near_plane_m = 0.0; }));
  EXPECT_TRUE(invalid([](auto& o) { o.max_range_m = 0.05; }));
  EXPECT_TRUE(invalid([](auto& o) { o.densify_spacing_m = 0.0; }));
  EXPECT_TRUE(invalid([](auto& o) { o.jitter_sigma_px = -1.0; }));
  EXPECT_TRUE(invalid([](auto& o) { o.jitter_correlation_px = 0.0; }));
  EXPECT_TRUE(invalid([](auto& o) { o.miss_probability = 1.5; }));
  EXPECT_TRUE(invalid([](auto& o) { o.false_blobs_per_image = std::nan(""); }));
  EXPECT_TRUE(invalid([](auto& o) { o.false_blob_max_radius_px = 1.0; }));
  LabelRenderer::Options bad;
  bad.near_plane_m = -1.0;
  EXPECT_FALSE(LabelRenderer::Create(world, SmallCalibration(), bad).ok());
  submap::CameraCalibration no_image = SmallCalibration();
  no_image.width_px = 0;
  EXPECT_FALSE(LabelRenderer::Create(world, no_image, LabelRenderer::Options()).ok());
}

// Renders the exact image at `pose` and compares every `stride`-th pixel with the
// surface seen through its centre, up to 50 m deep (clear of the image line where the
// range cuts the road off).
void ExpectExactImageMatchesTruth(const World& world, const geo::Rigid3d& pose, int stride) {
  const LabelRenderer renderer = MakeRenderer(world, LabelRenderer::ExactOptions());
  std::mt19937_64 rng(1);
  const LabelImage image = renderer.Render(pose, {}, rng);
  const TruthComparison comparison = CompareWithTruth(world, renderer, pose, image, stride, 50.0);
  const int samples = (640 / stride) * (360 / stride);
  EXPECT_GT(comparison.compared, samples / 4);
  EXPECT_GT(comparison.compared_by_label[static_cast<int>(LabelClass::kDrivable)], samples / 20);
  EXPECT_GT(comparison.compared_by_label[static_cast<int>(LabelClass::kBackground)], samples / 100);
  EXPECT_GT(comparison.compared_by_label[static_cast<int>(LabelClass::kLaneMarking)], 5);
  EXPECT_EQ(comparison.wrong, 0);
  EXPECT_LT(comparison.near_edge, comparison.compared / 50);
}

TEST(LabelRenderer, ExactImageMatchesTheSurfaceSeenThroughEachPixel) {
  // In the middle of the hilly town the outer drivable-area boundary is farther than
  // the renderer's query radius (yet it must count for the even-odd fill).
  for (double station_m : {5.0, 30.0}) {
    SCOPED_TRACE(station_m);
    ExpectExactImageMatchesTruth(HillyTown(), MainStreetCamera(station_m), 4);
  }
  // On the flat town's main street, and on its edge, looking along the outer boundary.
  const World& flat = FlatTown();
  const Lane& main_street = LaneNear(flat, {0.0, -50.0}, RoadClass::kSecondary, 60.0);
  ExpectExactImageMatchesTruth(flat, CameraOnLane(flat, main_street, 10.0), 8);
  const Lane& edge_street = LaneNear(flat, {100.0, -150.0}, RoadClass::kResidential, 50.0);
  ExpectExactImageMatchesTruth(flat, CameraOnLane(flat, edge_street, 10.0), 8);
}

TEST(LabelRenderer, VaduzBetweenItsSlopesLooksAsTheSurfaceDoes) {
  // Vaduz lies in a valley: its drivable-area rings reach up the slopes to either side, so
  // that the pieces of a ring clipped to the view are far apart in height. Joined by
  // straight chords instead of along the ground, they swapped road and background (and the
  // sky) in about one image in a hundred of the standard scenario's seed 2.
  const std::string path = VaduzExtractPath();
  if (!std::filesystem::exists(path)) {
    GTEST_SKIP() << "OSM extract not found at " << path << " (set SEMEDGE_SHARED_DIR)";
  }
  absl::StatusOr<World> world = OsmWorld(path, kVaduzBox, OsmWorldLoader::Options(), /*seed=*/2);
  ASSERT_TRUE(world.ok()) << world.status();
  const LabelRenderer renderer = MakeRenderer(*world, LabelRenderer::ExactOptions());
  const PinholeCamera& camera = renderer.camera();
  int views = 0;
  int views_wrong = 0;
  int64_t compared = 0;
  int64_t wrong = 0;
  for (const Lane& lane : world->lanes()) {
    if (lane.id.value % 3 != 0 || PolylineLength(lane.centerline_in_enu) < 30.0) continue;
    const geo::Rigid3d pose = CameraOnLane(*world, lane, 15.0);
    std::mt19937_64 rng(1);
    const LabelImage image = renderer.Render(pose, {}, rng);
    const TruthComparison comparison = CompareWithTruth(*world, renderer, pose, image, 16, 40.0, /*report=*/false);
    // What no ray meets within the range (the sky above all) is background.
    int sky_wrong = 0;
    for (int row = 0; row < camera.height_px(); row += 16) {
      for (int col = 0; col < camera.width_px(); col += 16) {
        const Eigen::Vector2d center_px = PinholeCamera::PixelCenter(col, row);
        if (GroundHit(*world, camera, pose, center_px, 2.0 * renderer.options().max_range_m)) continue;
        sky_wrong += LabelAt(image, col, row) != LabelClass::kBackground ? 1 : 0;
      }
    }
    ++views;
    compared += comparison.compared;
    wrong += comparison.wrong + sky_wrong;
    // A few pixels may differ where a crest hides the ground behind it.
    if (sky_wrong > 0 || comparison.wrong > comparison.compared / 50) {
      ++views_wrong;
      ADD_FAILURE() << "lane " << lane.id.value << ": " << comparison.wrong << " of " << comparison.compared
                    << " ground samples and " << sky_wrong << " sky samples wrong";
    }
  }
  RecordProperty("views", views);
  RecordProperty("wrong_samples", static_cast<int>(wrong));
  EXPECT_GT(views, 100);
  EXPECT_GT(compared, views * 100);
  EXPECT_EQ(views_wrong, 0);
}

TEST(LabelRenderer, GroundStraightAheadOnTheLaneIsDrivable) {
  const World& world = HillyTown();
  const Lane& lane = LaneNear(world, {0.0, 0.0}, RoadClass::kSecondary, 60.0);
  const geo::Rigid3d pose = CameraOnLane(world, lane, 5.0);
  const LabelImage image = RenderExact(world, pose);
  EXPECT_EQ(image.labels.rows, 360);
  EXPECT_EQ(image.labels.cols, 640);
  EXPECT_GT(image.num_boundary_rings, 0);
  // The lane centre 10 m ahead, projected by the pinhole model by hand.
  const Eigen::Vector3d ahead_in_enu = AlongPolyline(lane.centerline_in_enu, 15.0).point_in_enu;
  ASSERT_EQ(TruthAt(world, ahead_in_enu.head<2>()), LabelClass::kDrivable);
  const Eigen::Vector3d ahead_in_camera = pose.Inverse() * ahead_in_enu;
  EXPECT_NEAR(ahead_in_camera.x(), 0.0, 0.1);
  EXPECT_NEAR(ahead_in_camera.z(), 10.0, 0.1);
  const int col = static_cast<int>(std::floor(400.0 * ahead_in_camera.x() / ahead_in_camera.z() + 320.0));
  const int row = static_cast<int>(std::floor(400.0 * ahead_in_camera.y() / ahead_in_camera.z() + 180.0));
  // Near the middle column, about fy * 1.4 m / 10 m = 56 rows below the horizon (less
  // where the road climbs).
  EXPECT_NEAR(col, 320, 5);
  EXPECT_NEAR(row, 180 + 56, 15);
  EXPECT_EQ(LabelAt(image, col, row), LabelClass::kDrivable);
  // Most of the bottom row (the ground 1.4 m * 400 / 180 = 3 m ahead) is road.
  int drivable = 0;
  for (int c = 0; c < 640; ++c) drivable += LabelAt(image, c, 359) == LabelClass::kDrivable ? 1 : 0;
  EXPECT_GT(drivable, 320);
}

TEST(LabelRenderer, MarkingAppearsWhereThePinholeModelProjectsIt) {
  const World& world = HillyTown();
  const geo::Rigid3d pose = MainStreetCamera();
  const geo::Rigid3d camera_from_enu = pose.Inverse();
  const LabelImage image = RenderExact(world, pose);
  const LabelRenderer renderer = MakeRenderer(world, LabelRenderer::ExactOptions());
  EXPECT_GT(image.num_markings_drawn, 0);
  int checked = 0;
  for (MarkingId id : world.MarkingsNear(pose.translation.head<2>(), 40.0)) {
    const Marking& marking = world.marking(id);
    // The vertex mean of a dash or bar lies inside it; on the ground below it.
    Eigen::Vector3d mean_in_enu = Eigen::Vector3d::Zero();
    for (const Eigen::Vector3d& p : marking.outline_in_enu) mean_in_enu += p;
    mean_in_enu /= static_cast<double>(marking.outline_in_enu.size());
    if (TruthAt(world, mean_in_enu.head<2>()) != LabelClassOf(marking.edge_class)) continue;
    mean_in_enu.z() = world.GroundHeight(mean_in_enu.head<2>());
    const Eigen::Vector3d p = camera_from_enu * mean_in_enu;
    if (p.z() < 4.0 || p.z() > 25.0) continue;
    const double u = 400.0 * p.x() / p.z() + 320.0;
    const double v = 400.0 * p.y() / p.z() + 180.0;
    if (u < 0.0 || u >= 640.0 || v < 0.0 || v >= 360.0) continue;
    // Only where the (convex) dash or bar covers the unit square around the projected
    // point, which holds the centre of the pixel the point falls in.
    bool well_inside = true;
    for (const Eigen::Vector2d& d : {Eigen::Vector2d(-0.5, -0.5), Eigen::Vector2d(0.5, -0.5),
                                     Eigen::Vector2d(-0.5, 0.5), Eigen::Vector2d(0.5, 0.5)}) {
      const std::optional<Eigen::Vector3d> hit =
          GroundHit(world, renderer.camera(), pose, Eigen::Vector2d(u, v) + d, 30.0);
      well_inside &= hit && TruthAt(world, hit->head<2>()) == LabelClassOf(marking.edge_class);
    }
    if (!well_inside) continue;
    EXPECT_EQ(LabelAt(image, static_cast<int>(u), static_cast<int>(v)), LabelClassOf(marking.edge_class))
        << "marking " << id.value << " at (" << u << ", " << v << ")";
    ++checked;
  }
  EXPECT_GE(checked, 3);
}

TEST(LabelRenderer, CarsOccludeExactlyThePixelsWhoseRaysHitTheirBoxes) {
  const World& world = HillyTown();
  const Lane& lane = LaneNear(world, {0.0, 0.0}, RoadClass::kSecondary, 60.0);
  const geo::Rigid3d pose = CameraOnLane(world, lane, 5.0);
  const LabelRenderer renderer = MakeRenderer(world, LabelRenderer::ExactOptions());
  const double yaw_rad = AlongPolyline(lane.centerline_in_enu, 5.0).yaw_rad;
  const Eigen::Vector2d left(-std::sin(yaw_rad), std::cos(yaw_rad));
  auto car_at = [&](double station_m, double left_m, double car_yaw_rad) {
    CarBox car;
    car.center_in_enu = AlongPolyline(lane.centerline_in_enu, station_m).point_in_enu;
    car.center_in_enu.head<2>() += left_m * left;
    car.center_in_enu.z() = world.GroundHeight(car.center_in_enu.head<2>()) + 0.5 * car.size_m.z();
    car.yaw_rad = car_yaw_rad;
    return car;
  };
  // One ahead in the lane, one alongside in the next lane crossing the near plane, one
  // turned across the road farther on, one behind the camera.
  const std::vector<CarBox> cars = {car_at(17.0, 0.0, yaw_rad), car_at(6.0, 3.3, yaw_rad),
                                    car_at(35.0, -2.0, yaw_rad + 1.0), car_at(-5.0, 0.0, yaw_rad)};
  std::mt19937_64 rng(1);
  const LabelImage without = renderer.Render(pose, {}, rng);
  const LabelImage with = renderer.Render(pose, cars, rng);
  EXPECT_EQ(with.num_cars_drawn, 3);
  EXPECT_EQ(CountLabel(without, LabelClass::kVehicle), 0);

  const geo::Rigid3d& enu_from_camera = pose;
  int vehicle_pixels = 0;
  int mismatches = 0;
  for (int row = 0; row < 360; ++row) {
    for (int col = 0; col < 640; ++col) {
      const Eigen::Vector3d ray_in_enu =
          enu_from_camera.rotation * renderer.camera().RayInCamera(PinholeCamera::PixelCenter(col, row));
      const Eigen::Vector3d far_in_enu = pose.translation + 1000.0 * ray_in_enu;
      const bool hits = std::any_of(cars.begin(), cars.end(), [&](const CarBox& car) {
        return SegmentHitsCar(pose.translation, far_in_enu, car);
      });
      const LabelClass label = LabelAt(with, col, row);
      if (hits) ++vehicle_pixels;
      if ((label == LabelClass::kVehicle) != hits) ++mismatches;
      // Everything not hidden by a car is as before.
      if (!hits && label != LabelClass::kVehicle) {
        ASSERT_EQ(label, LabelAt(without, col, row)) << col << ", " << row;
      }
    }
  }
  EXPECT_GT(vehicle_pixels, 5000);
  EXPECT_EQ(mismatches, 0);
  // The car ahead hides the lane below its centre, where the pinhole model projects it.
  Eigen::Vector3d below_car_in_enu = cars[0].center_in_enu;
  below_car_in_enu.z() = world.GroundHeight(below_car_in_enu.head<2>());
  ASSERT_EQ(TruthAt(world, below_car_in_enu.head<2>()), LabelClass::kDrivable);
  const Eigen::Vector2d below_car_px = renderer.camera().Project(pose.Inverse() * below_car_in_enu);
  const int col = static_cast<int>(below_car_px.x());
  const int row = static_cast<int>(below_car_px.y());
  EXPECT_EQ(LabelAt(with, col, row), LabelClass::kVehicle);
  EXPECT_EQ(LabelAt(without, col, row), LabelClass::kDrivable);

  // Nothing of a car wholly behind the camera or beyond the range.
  const LabelImage behind = renderer.Render(pose, {car_at(-5.0, 0.0, yaw_rad)}, rng);
  EXPECT_EQ(behind.num_cars_drawn, 0);
  EXPECT_EQ(CountDifferent(behind.labels, without.labels), 0);
  const LabelImage far = renderer.Render(pose, {car_at(75.0, 0.0, yaw_rad)}, rng);
  EXPECT_EQ(far.num_cars_drawn, 0);
  EXPECT_EQ(CountLabel(far, LabelClass::kVehicle), 0);
}

TEST(LabelRenderer, NothingAboveTheHorizon) {
  const World& world = FlatTown();
  const Lane& lane = LaneNear(world, {0.0, 0.0}, RoadClass::kSecondary, 60.0);
  const PinholeCamera camera = MakeRenderer(world, LabelRenderer::ExactOptions()).camera();
  const sensors_test::PolylinePoint at = AlongPolyline(lane.centerline_in_enu, 5.0);
  for (double pitch_down_deg : {0.0, 4.0, 10.0}) {
    SCOPED_TRACE(pitch_down_deg);
    const double pitch_down_rad = pitch_down_deg * M_PI / 180.0;
    const geo::Rigid3d pose =
        CameraLookingAlong(at.point_in_enu + Eigen::Vector3d(0.0, 0.0, 1.4), at.yaw_rad, pitch_down_rad);
    const LabelImage image = RenderExact(world, pose);
    // The horizontal plane through the camera images to the row v = cy - fy tan(pitch).
    // Every ground point (z <= 0, within the range) lies 1.4 m below it and appears
    // several pixels lower (atan(1.4 / 82 m) * 400 px = 6.8 px even at the image corners).
    const double horizon_v = camera.cy_px() - camera.fy_px() * std::tan(pitch_down_rad);
    int background_rows = 0;
    for (int row = 0; row + 0.5 < horizon_v + 3.0; ++row) {
      ASSERT_EQ(cv::countNonZero(image.labels.row(row)), 0) << "row " << row;
      ++background_rows;
    }
    EXPECT_GT(background_rows, 100);
    // The road, cut off at the range, starts not far below.
    int drivable_near_horizon = 0;
    for (int row = background_rows; row < background_rows + 30; ++row) {
      drivable_near_horizon += cv::countNonZero(image.labels.row(row) == Value(LabelClass::kDrivable));
    }
    EXPECT_GT(drivable_near_horizon, 50);
  }
}

TEST(LabelRenderer, SameSeedSameNoisyImage) {
  const World& world = HillyTown();
  const geo::Rigid3d pose = MainStreetCamera();
  LabelRenderer::Options options;
  options.false_blobs_per_image = 3.0;
  options.miss_probability = 0.1;
  const LabelRenderer noisy = MakeRenderer(world, options);
  const LabelImage exact = RenderExact(world, pose);
  std::mt19937_64 rng_a(42);
  std::mt19937_64 rng_b(42);
  std::mt19937_64 rng_c(43);
  const LabelImage a = noisy.Render(pose, {}, rng_a);
  const LabelImage b = noisy.Render(pose, {}, rng_b);
  const LabelImage c = noisy.Render(pose, {}, rng_c);
  EXPECT_EQ(CountDifferent(a.labels, b.labels), 0);
  EXPECT_EQ(a.BriefReport(), b.BriefReport());
  EXPECT_GT(CountDifferent(a.labels, exact.labels), 100);
  EXPECT_GT(CountDifferent(a.labels, c.labels), 100);
  // The rng advanced identically and was used.
  EXPECT_EQ(rng_a(), rng_b());
  std::mt19937_64 fresh(42);
  fresh();
  EXPECT_NE(rng_a(), fresh());
}

TEST(LabelRenderer, ExactOptionsDoNotUseTheRng) {
  const geo::Rigid3d pose = MainStreetCamera();
  const LabelRenderer renderer = MakeRenderer(HillyTown(), LabelRenderer::ExactOptions());
  std::mt19937_64 rng(9);
  const LabelImage a = renderer.Render(pose, {}, rng);
  EXPECT_EQ(rng(), std::mt19937_64(9)());
  std::mt19937_64 other(10);
  EXPECT_EQ(CountDifferent(a.labels, renderer.Render(pose, {}, other).labels), 0);
}

TEST(LabelRenderer, JitterMovesOnlyBoundaries) {
  const World& world = HillyTown();
  const geo::Rigid3d pose = MainStreetCamera();
  LabelRenderer::Options options = LabelRenderer::ExactOptions();
  options.jitter_sigma_px = 0.5;
  std::mt19937_64 rng(5);
  const LabelImage jittered = MakeRenderer(world, options).Render(pose, {}, rng);
  const LabelImage exact = RenderExact(world, pose);
  EXPECT_EQ(jittered.num_markings_drawn, exact.num_markings_drawn);
  const cv::Mat changed = jittered.labels != exact.labels;
  EXPECT_GT(cv::countNonZero(changed), 50);
  // A changed pixel has a pixel of another label within 3 px (6 sigma) in the exact image;
  // except on the horizon (level camera: the row through cy), where the ground ahead is
  // seen edge on (the hills rise to the camera's height near the range): boundaries there
  // run nearly along the rows, and a fraction of a pixel moves their row crossings sideways
  // by many pixels.
  const int horizon_row = static_cast<int>(std::floor(MakeRenderer(world, options).camera().cy_px()));
  int far_from_edge = 0;
  for (int row = 0; row < changed.rows; ++row) {
    if (std::abs(row - horizon_row) <= 1) continue;
    for (int col = 0; col < changed.cols; ++col) {
      if (!changed.at<uint8_t>(row, col)) continue;
      const uint8_t label = exact.labels.at<uint8_t>(row, col);
      bool edge = false;
      for (int dr = -3; dr <= 3 && !edge; ++dr) {
        for (int dc = -3; dc <= 3 && !edge; ++dc) {
          const int r = row + dr;
          const int c = col + dc;
          edge = r >= 0 && c >= 0 && r < changed.rows && c < changed.cols &&
                 exact.labels.at<uint8_t>(r, c) != label;
        }
      }
      far_from_edge += edge ? 0 : 1;
    }
  }
  EXPECT_EQ(far_from_edge, 0);
}

TEST(LabelRenderer, MissNoiseDropsWholeMarkings) {
  const World& world = HillyTown();
  const geo::Rigid3d pose = MainStreetCamera();
  const LabelImage exact = RenderExact(world, pose);
  LabelRenderer::Options options = LabelRenderer::ExactOptions();
  options.miss_probability = 1.0;
  std::mt19937_64 rng(5);
  const LabelImage missed = MakeRenderer(world, options).Render(pose, {}, rng);
  EXPECT_EQ(missed.num_markings_drawn, 0);
  EXPECT_EQ(missed.num_markings_missed, exact.num_markings_drawn);
  // Markings sit on the drivable area, which shows through where they were.
  EXPECT_GT(CountLabel(exact, LabelClass::kLaneMarking), 100);
  EXPECT_EQ(CountLabel(missed, LabelClass::kLaneMarking), 0);
  EXPECT_EQ(CountLabel(missed, LabelClass::kBackground), CountLabel(exact, LabelClass::kBackground));

  options.miss_probability = 0.5;
  const LabelRenderer half = MakeRenderer(world, options);
  int drawn = 0;
  int dropped = 0;
  for (int i = 0; i < 10; ++i) {
    const LabelImage image = half.Render(pose, {}, rng);
    drawn += image.num_markings_drawn;
    dropped += image.num_markings_missed;
  }
  EXPECT_NEAR(static_cast<double>(dropped) / (drawn + dropped), 0.5, 0.1);
}

TEST(LabelRenderer, FalseBlobsArePaintOnTheRoad) {
  const World& world = HillyTown();
  const geo::Rigid3d pose = MainStreetCamera();
  const LabelImage exact = RenderExact(world, pose);
  LabelRenderer::Options options = LabelRenderer::ExactOptions();
  options.false_blobs_per_image = 20.0;
  std::mt19937_64 rng(5);
  const LabelImage blobs = MakeRenderer(world, options).Render(pose, {}, rng);
  EXPECT_GT(blobs.num_false_blobs, 5);
  EXPECT_EQ(blobs.num_markings_drawn, exact.num_markings_drawn);
  const cv::Mat changed = blobs.labels != exact.labels;
  EXPECT_GT(cv::countNonZero(changed), 5 * 10);
  // At most 20 ellipses of semi-axes <= 6 px.
  EXPECT_LT(cv::countNonZero(changed), blobs.num_false_blobs * 13 * 13);
  for (int row = 0; row < changed.rows; ++row) {
    for (int col = 0; col < changed.cols; ++col) {
      if (!changed.at<uint8_t>(row, col)) continue;
      const LabelClass label = LabelAt(blobs, col, row);
      ASSERT_TRUE(label == LabelClass::kLaneMarking || label == LabelClass::kCrosswalk ||
                  label == LabelClass::kStopLine || label == LabelClass::kArrow)
          << static_cast<int>(label);
    }
  }
}

}  // namespace
}  // namespace semedge::vehicle_sim
