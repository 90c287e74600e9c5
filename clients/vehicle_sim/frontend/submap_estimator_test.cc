#include "clients/vehicle_sim/frontend/submap_estimator.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <functional>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/status/status.h"

namespace semedge::vehicle_sim {
namespace {

using ::testing::HasSubstr;

// A synthetic drive along a road lined with landmarks (facades, poles), seen by a
// forward-looking camera, with wheel odometry that has a scale error and a yaw-rate bias and
// consumer GPS with a slowly varying bias (DESIGN.md, Simulation).
struct SceneOptions {
  int num_keyframes = 200;
  // Distance between keyframes, m, driven at speed_mps (m/s).
  double spacing_m = 1.5;
  double speed_mps = 10.0;
  // Curvature of the road, 1/m: kappa(s) = curvature_per_m * sin(2 pi s / curvature_period_m).
  double curvature_per_m = 0.0;
  double curvature_period_m = 300.0;
  // Road height: grade_amplitude_m * sin(2 pi s / grade_period_m).
  double grade_amplitude_m = 1.0;
  double grade_period_m = 500.0;
  // Landmarks every landmark_spacing_m on each side of the road.
  double landmark_spacing_m = 1.5;
  // Keypoints are detected up to this distance, m, with this noise per image axis, px.
  double max_range_m = 40.0;
  double keypoint_noise_px = 0.5;
  // Share of observations moved by outlier_offset_px in a random direction.
  double outlier_fraction = 0.0;
  double outlier_offset_px = 30.0;
  // True distance = odometry_scale * measured; measured yaw change = true + bias * dt
  // (rad/s); white noise per step: distance (m per m driven) and yaw (rad).
  double odometry_scale = 1.01;
  double yaw_rate_bias_radps = 0.003;
  double odometry_distance_noise_per_m = 0.002;
  double odometry_yaw_noise_rad = 0.0005;
  // First-order Gauss-Markov bias per axis (m; vertical: twice) with a correlation time (s;
  // infinity for a constant bias), plus white noise (m).
  double gps_bias_sigma_m = 1.5;
  double gps_bias_correlation_s = 60.0;
  double gps_white_sigma_m = 0.3;
  // The body's static pitch against the road (its load), nose up, rad.
  double body_pitch_rad = 0.0;
  uint32_t seed = 1;
};

struct Scene {
  submap::CameraCalibration calibration;
  std::vector<KeyframeInput> keyframes;
  std::vector<geo::Rigid3d> true_enu_from_vehicle;
  // Per keyframe, the bias of its GPS fix, m.
  std::vector<Eigen::Vector3d> true_gps_bias_in_enu;
  std::map<TrackId, Eigen::Vector3d> true_landmarks_in_enu;
  // (keyframe, track) of the observations moved to be outliers.
  std::set<std::pair<int, int32_t>> outliers;
};

submap::CameraCalibration MakeCalibration() {
  submap::CameraCalibration calibration;
  // Camera x right = vehicle -y, camera y down = vehicle -z, camera z forward = vehicle x.
  Eigen::Matrix3d camera_from_vehicle_rotation;
  camera_from_vehicle_rotation << 0, -1, 0, 0, 0, -1, 1, 0, 0;
  const Eigen::Vector3d camera_in_vehicle(1.5, 0.0, 1.4);
  calibration.camera_from_vehicle =
      geo::Rigid3d(Eigen::Quaterniond(camera_from_vehicle_rotation),
                   -(camera_from_vehicle_rotation * camera_in_vehicle));
  calibration.camera_height_m = 1.4;
  return calibration;
}

geo::Rigid3d YawPitch(double yaw_rad, double pitch_rad, const Eigen::Vector3d& translation) {
  const Eigen::Quaterniond yaw(Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()));
  const Eigen::Quaterniond pitch(Eigen::AngleAxisd(pitch_rad, Eigen::Vector3d::UnitY()));
  return geo::Rigid3d(yaw * pitch, translation);
}

Scene MakeScene(const SceneOptions& options) {
  Scene scene;
  scene.calibration = MakeCalibration();
  // Separate streams per sensor, so that changing one part of the scene leaves the noise of
  // the others as it was.
  std::mt19937 random(options.seed);
  std::mt19937 pixel_random(options.seed + 1000);
  std::mt19937 odometry_random(options.seed + 2000);
  std::mt19937 gps_random(options.seed + 3000);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);

  // The road's centre line by arc length, integrated finely from the curvature; extends
  // beyond the drive so that landmarks line it on both ends.
  const double step_m = 0.05;
  const double begin_s_m = -30.0;
  const double end_s_m =
      options.spacing_m * (options.num_keyframes - 1) + options.max_range_m + 30.0;
  struct RoadPoint {
    Eigen::Vector2d xy;
    double yaw_rad;
  };
  std::vector<RoadPoint> road;
  {
    Eigen::Vector2d xy(0.0, 0.0);
    double yaw_rad = 0.3;
    for (double s = begin_s_m; s <= end_s_m + step_m; s += step_m) {
      road.push_back({xy, yaw_rad});
      const double kappa = options.curvature_per_m *
                           std::sin(2.0 * M_PI * (s + 0.5 * step_m) / options.curvature_period_m);
      // Midpoint rule: heading half-way through the step.
      const double mid_yaw_rad = yaw_rad + 0.5 * kappa * step_m;
      xy += step_m * Eigen::Vector2d(std::cos(mid_yaw_rad), std::sin(mid_yaw_rad));
      yaw_rad += kappa * step_m;
    }
  }
  const auto road_at = [&](double s_m) -> const RoadPoint& {
    const int index = static_cast<int>(std::lround((s_m - begin_s_m) / step_m));
    return road[std::clamp(index, 0, static_cast<int>(road.size()) - 1)];
  };
  const auto height_at = [&](double s_m) {
    return options.grade_amplitude_m * std::sin(2.0 * M_PI * s_m / options.grade_period_m);
  };
  const auto grade_at = [&](double s_m) {
    return options.grade_amplitude_m * 2.0 * M_PI / options.grade_period_m *
           std::cos(2.0 * M_PI * s_m / options.grade_period_m);
  };

  // Landmarks: facades and poles 4-14 m beside the centre line, 0.3-7 m above the road.
  int32_t next_track = 0;
  for (double s = begin_s_m; s < end_s_m; s += options.landmark_spacing_m) {
    for (const double side : {-1.0, 1.0}) {
      const double along_s = s + options.landmark_spacing_m * uniform(random);
      const RoadPoint& point = road_at(along_s);
      const double lateral_m = side * (4.0 + 10.0 * uniform(random));
      const Eigen::Vector2d left(-std::sin(point.yaw_rad), std::cos(point.yaw_rad));
      const Eigen::Vector2d xy = point.xy + lateral_m * left;
      scene.true_landmarks_in_enu[TrackId(next_track++)] =
          Eigen::Vector3d(xy.x(), xy.y(), height_at(along_s) + 0.3 + 6.7 * uniform(random));
    }
  }

  // Keyframes.
  const double dt_s = options.spacing_m / options.speed_mps;
  const double phi = std::exp(-dt_s / options.gps_bias_correlation_s);
  const Eigen::Vector3d bias_sigma_m(options.gps_bias_sigma_m, options.gps_bias_sigma_m,
                                     2.0 * options.gps_bias_sigma_m);
  Eigen::Vector3d gps_bias_m(normal(gps_random), normal(gps_random), normal(gps_random));
  gps_bias_m = gps_bias_m.cwiseProduct(bias_sigma_m);
  for (int k = 0; k < options.num_keyframes; ++k) {
    const double s = options.spacing_m * k;
    const RoadPoint& point = road_at(s);
    // Nose up is a negative turn about the vehicle's y axis.
    const geo::Rigid3d enu_from_vehicle =
        YawPitch(point.yaw_rad, -std::atan(grade_at(s)) - options.body_pitch_rad,
                 Eigen::Vector3d(point.xy.x(), point.xy.y(), height_at(s)));
    scene.true_enu_from_vehicle.push_back(enu_from_vehicle);

    KeyframeInput keyframe;
    keyframe.stamp_ns = 1'000'000'000 + static_cast<int64_t>(std::llround(k * dt_s * 1e9));
    if (k > 0) {
      const double true_yaw_change_rad = point.yaw_rad - road_at(s - options.spacing_m).yaw_rad;
      keyframe.odometry.distance_m =
          options.spacing_m / options.odometry_scale +
          options.odometry_distance_noise_per_m * options.spacing_m * normal(odometry_random);
      keyframe.odometry.yaw_change_rad = true_yaw_change_rad +
                                         options.yaw_rate_bias_radps * dt_s +
                                         options.odometry_yaw_noise_rad * normal(odometry_random);
    }
    if (k > 0) {
      for (int axis = 0; axis < 3; ++axis) {
        gps_bias_m[axis] = phi * gps_bias_m[axis] +
                           std::sqrt(1.0 - phi * phi) * bias_sigma_m[axis] * normal(gps_random);
      }
    }
    EnuGpsFix fix;
    const Eigen::Vector3d white(normal(gps_random), normal(gps_random), 2.0 * normal(gps_random));
    fix.antenna_in_enu =
        enu_from_vehicle.translation + gps_bias_m + options.gps_white_sigma_m * white;
    fix.sigma_m = bias_sigma_m;
    keyframe.gps = fix;
    scene.true_gps_bias_in_enu.push_back(gps_bias_m);

    const geo::Rigid3d camera_from_enu =
        scene.calibration.camera_from_vehicle * enu_from_vehicle.Inverse();
    for (const auto& [track_id, landmark_in_enu] : scene.true_landmarks_in_enu) {
      const Eigen::Vector3d point_in_camera = camera_from_enu * landmark_in_enu;
      if (point_in_camera.z() < 1.0 || point_in_camera.norm() > options.max_range_m) continue;
      const Eigen::Vector2d projection_px(
          scene.calibration.fx_px * point_in_camera.x() / point_in_camera.z() +
              scene.calibration.cx_px,
          scene.calibration.fy_px * point_in_camera.y() / point_in_camera.z() +
              scene.calibration.cy_px);
      if (projection_px.x() < 5.0 || projection_px.x() > scene.calibration.width_px - 5.0 ||
          projection_px.y() < 5.0 || projection_px.y() > scene.calibration.height_px - 5.0) {
        continue;
      }
      TrackObservation observation;
      observation.track_id = track_id;
      observation.keypoint_px =
          projection_px +
          options.keypoint_noise_px * Eigen::Vector2d(normal(pixel_random), normal(pixel_random));
      if (uniform(pixel_random) < options.outlier_fraction) {
        const double angle_rad = 2.0 * M_PI * uniform(pixel_random);
        observation.keypoint_px +=
            options.outlier_offset_px * Eigen::Vector2d(std::cos(angle_rad), std::sin(angle_rad));
        scene.outliers.insert({k, track_id.value});
      }
      keyframe.observations.push_back(observation);
    }
    scene.keyframes.push_back(std::move(keyframe));
  }

  // Initial guess as a vehicle would have it: dead reckoning of the measured odometry from
  // the first GPS fix, heading along the GPS track over the first 30 m.
  const int ahead = std::min(options.num_keyframes - 1, 20);
  const Eigen::Vector3d track = scene.keyframes[ahead].gps->antenna_in_enu -
                                scene.keyframes[0].gps->antenna_in_enu;
  geo::Rigid3d dead_reckoning =
      YawPitch(std::atan2(track.y(), track.x()), 0.0, scene.keyframes[0].gps->antenna_in_enu);
  for (int k = 0; k < options.num_keyframes; ++k) {
    KeyframeInput& keyframe = scene.keyframes[k];
    if (k > 0) {
      const double yaw_rad = keyframe.odometry.yaw_change_rad;
      const double half_yaw = 0.5 * yaw_rad;
      dead_reckoning =
          dead_reckoning *
          YawPitch(yaw_rad, 0.0,
                   keyframe.odometry.distance_m *
                       Eigen::Vector3d(std::cos(half_yaw), std::sin(half_yaw), 0.0));
    }
    keyframe.enu_from_vehicle = dead_reckoning;
  }
  return scene;
}

// Relative poses of keyframe pairs about 100 m apart (translation of j in the frame of i),
// against the truth.
struct RelativePoseErrors {
  // Largest translation error, m.
  double max_m = 0.0;
  // Scale of the estimated relative translations against the true ones (least squares).
  double scale = 1.0;
  // Largest translation error after dividing the estimate by `scale`: the shape error, m.
  double scale_free_max_m = 0.0;
};

RelativePoseErrors RelativePoseErrorsOver100M(const std::vector<geo::Rigid3d>& estimated,
                                              const std::vector<geo::Rigid3d>& truth,
                                              double spacing_m) {
  const size_t offset = static_cast<size_t>(std::lround(100.0 / spacing_m));
  std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> pairs;  // estimated, true
  for (size_t i = 0; i + offset < truth.size(); ++i) {
    pairs.emplace_back((estimated[i].Inverse() * estimated[i + offset]).translation,
                       (truth[i].Inverse() * truth[i + offset]).translation);
  }
  RelativePoseErrors errors;
  double dot = 0.0;
  double true_squared = 0.0;
  for (const auto& [estimated_m, true_m] : pairs) {
    errors.max_m = std::max(errors.max_m, (estimated_m - true_m).norm());
    dot += estimated_m.dot(true_m);
    true_squared += true_m.squaredNorm();
  }
  errors.scale = dot / true_squared;
  for (const auto& [estimated_m, true_m] : pairs) {
    errors.scale_free_max_m =
        std::max(errors.scale_free_max_m, (estimated_m / errors.scale - true_m).norm());
  }
  return errors;
}

// Scale of the GPS track against the true track: the scale of the best horizontal
// similarity from the true positions to the fixes. A bias that drifts along the drive
// stretches or shrinks the track, and nothing else in the submap measures its scale (the
// odometer's own scale is unknown), so an estimator can only follow it.
double GpsTrackScale(const Scene& scene) {
  Eigen::Vector2d true_mean = Eigen::Vector2d::Zero();
  Eigen::Vector2d gps_mean = Eigen::Vector2d::Zero();
  const double n = static_cast<double>(scene.keyframes.size());
  for (size_t k = 0; k < scene.keyframes.size(); ++k) {
    true_mean += scene.true_enu_from_vehicle[k].translation.head<2>() / n;
    gps_mean += scene.keyframes[k].gps->antenna_in_enu.head<2>() / n;
  }
  // With a = truth and b = GPS as complex numbers, the best rotation-and-scale is
  // sum(conj(a) b) / sum(|a|^2).
  double real = 0.0;
  double imaginary = 0.0;
  double true_squared = 0.0;
  for (size_t k = 0; k < scene.keyframes.size(); ++k) {
    const Eigen::Vector2d a = scene.true_enu_from_vehicle[k].translation.head<2>() - true_mean;
    const Eigen::Vector2d b = scene.keyframes[k].gps->antenna_in_enu.head<2>() - gps_mean;
    real += a.x() * b.x() + a.y() * b.y();
    imaginary += a.x() * b.y() - a.y() * b.x();
    true_squared += a.squaredNorm();
  }
  return std::hypot(real, imaginary) / true_squared;
}

// Errors of the landmarks beside the driven section (within 15 m of a true keyframe
// position) in the frame of that nearest keyframe: what a map user of the submap sees
// locally. Optionally after dividing by the submap's scale (see RelativePoseErrors).
struct LandmarkErrors {
  int count = 0;
  double median_m = 0.0;
  double p90_m = 0.0;
};

LandmarkErrors LandmarkErrorsNearTheDrive(const Scene& scene,
                                          const SubmapEstimate& estimate,
                                          double scale) {
  std::vector<double> errors_m;
  for (const EstimatedLandmark& landmark : estimate.landmarks) {
    const Eigen::Vector3d& truth = scene.true_landmarks_in_enu.at(landmark.track_id);
    size_t nearest = 0;
    double nearest_distance_m = std::numeric_limits<double>::infinity();
    for (size_t k = 0; k < scene.true_enu_from_vehicle.size(); ++k) {
      const double distance_m = (scene.true_enu_from_vehicle[k].translation - truth).norm();
      if (distance_m < nearest_distance_m) {
        nearest_distance_m = distance_m;
        nearest = k;
      }
    }
    if (nearest_distance_m > 15.0) continue;
    const Eigen::Vector3d estimated_in_vehicle =
        estimate.enu_from_vehicle[nearest].Inverse() * landmark.point_in_enu / scale;
    const Eigen::Vector3d true_in_vehicle = scene.true_enu_from_vehicle[nearest].Inverse() * truth;
    errors_m.push_back((estimated_in_vehicle - true_in_vehicle).norm());
  }
  LandmarkErrors errors;
  errors.count = static_cast<int>(errors_m.size());
  if (errors_m.empty()) return errors;
  std::sort(errors_m.begin(), errors_m.end());
  errors.median_m = errors_m[errors_m.size() / 2];
  errors.p90_m = errors_m[errors_m.size() * 9 / 10];
  return errors;
}

std::vector<geo::Rigid3d> InitialGuess(const Scene& scene) {
  std::vector<geo::Rigid3d> poses;
  for (const KeyframeInput& keyframe : scene.keyframes) poses.push_back(keyframe.enu_from_vehicle);
  return poses;
}

SubmapEstimator::Options TestOptions() {
  SubmapEstimator::Options options;
  options.keypoint_sigma_px = 0.5;
  return options;
}

// The checks below hold over seeds 1-8 (the ranges seen are noted), not only for the seed
// each TEST runs: DISABLED_ThresholdsHoldOverSeeds1To8 runs them all.

// Runs the estimator on a scene and checks local accuracy.
void ExpectLocallyAccurate(const SceneOptions& scene_options) {
  const Scene scene = MakeScene(scene_options);
  absl::StatusOr<SubmapEstimate> estimate =
      SubmapEstimator::Estimate(scene.calibration, scene.keyframes, TestOptions());
  ASSERT_TRUE(estimate.ok()) << estimate.status();
  const SubmapEstimatorSummary& summary = estimate->summary;
  ASSERT_TRUE(summary.success) << summary.BriefReport();
  ASSERT_EQ(estimate->enu_from_vehicle.size(), scene.keyframes.size());

  const RelativePoseErrors optimized = RelativePoseErrorsOver100M(
      estimate->enu_from_vehicle, scene.true_enu_from_vehicle, scene_options.spacing_m);
  const RelativePoseErrors dead_reckoning = RelativePoseErrorsOver100M(
      InitialGuess(scene), scene.true_enu_from_vehicle, scene_options.spacing_m);
  const double gps_scale = GpsTrackScale(scene);
  const LandmarkErrors landmarks = LandmarkErrorsNearTheDrive(scene, *estimate, 1.0);
  const LandmarkErrors landmarks_scale_free =
      LandmarkErrorsNearTheDrive(scene, *estimate, optimized.scale);
  std::printf(
      "relative pose error over 100 m: %.3f m (scale-free %.3f m, scale %+.3f %%, GPS track "
      "scale %+.3f %%); dead reckoning %.3f m (scale-free %.3f m); landmarks n=%d median %.3f "
      "p90 %.3f m (scale-free median %.3f p90 %.3f m)\n%s\n",
      optimized.max_m, optimized.scale_free_max_m, 100.0 * (optimized.scale - 1.0),
      100.0 * (gps_scale - 1.0), dead_reckoning.max_m, dead_reckoning.scale_free_max_m,
      landmarks.count, landmarks.median_m, landmarks.p90_m, landmarks_scale_free.median_m,
      landmarks_scale_free.p90_m, summary.BriefReport().c_str());

  // Shape: 0.5 px keypoint noise on about 36 landmarks per keyframe leaves 0.08-0.13 m over
  // 100 m (it falls as 1 / sqrt(landmarks) and with the pixel noise); dead reckoning bends
  // by about 2 m.
  EXPECT_LT(optimized.scale_free_max_m, 0.25);
  EXPECT_LT(optimized.scale_free_max_m, 0.2 * dead_reckoning.scale_free_max_m);
  // Scale: nothing in a submap measures it but the GPS track, which a bias drifting over the
  // 30 s of the drive stretches by 0.1-1.4 %. The bias model knows that this drift leaves
  // the track's scale uncertain by about 0.45 % (the least-squares bound over 300 m with the
  // simulator's bias), so it follows the track only that far (seen: within 0.45 % of it;
  // independent fixes pinned it to the track, within 0.011 %). Either way the relative pose
  // error over 100 m is 0.12-1.34 m: 0.06-0.68 times that of dead reckoning (1 % scale
  // error and the yaw-rate bias: about 2 m). Only a calibrated odometer does better (see
  // CalibratedOdometerKeepsTheScale).
  EXPECT_NEAR(optimized.scale, gps_scale, 6e-3);
  EXPECT_LT(optimized.max_m, 0.75 * dead_reckoning.max_m);
  // Odometry calibration: over 30 s the white yaw noise of the odometry leaves the
  // yaw-rate bias uncertain by about 0.0003 rad/s (seen: within 0.0006 rad/s of 0.003);
  // the odometer scale is known only through the GPS track scale.
  EXPECT_NEAR(summary.yaw_rate_bias_radps, scene_options.yaw_rate_bias_radps, 1e-3);
  EXPECT_NEAR(summary.odometry_scale, scene_options.odometry_scale * optimized.scale, 2e-3);
  // Landmarks beside the road in their keyframe's frame, scale removed (seen: median
  // 0.021-0.035 m, p90 0.047-0.065 m; with the scale error, median 0.02-0.13 m).
  EXPECT_GT(landmarks_scale_free.count, 300);
  EXPECT_LT(landmarks_scale_free.median_m, 0.05);
  EXPECT_LT(landmarks_scale_free.p90_m, 0.10);
  // Fit: the noise is 0.5 px per axis, so the RMS of the 2D error is about 0.64 px after
  // fitting.
  EXPECT_LT(summary.final_rms_reprojection_error_px, 0.75);
}

TEST(SubmapEstimator, StraightRoadIsLocallyAccurate) {
  SceneOptions scene_options;
  scene_options.seed = 1;
  ExpectLocallyAccurate(scene_options);
}

TEST(SubmapEstimator, CurvedRoadIsLocallyAccurate) {
  SceneOptions scene_options;
  // An S-bend: curvature up to 1/150 1/m, turning by 0.64 rad and back.
  scene_options.curvature_per_m = 1.0 / 150.0;
  scene_options.seed = 3;
  ExpectLocallyAccurate(scene_options);
}

// A GPS bias that stays put over the submap does not stretch the track, so the relative
// poses are right at scale too (seen, straight and curved: 0.08-0.15 m over 100 m, scale
// within 0.09 %, landmarks median 0.021-0.023 m, p90 0.047-0.059 m). The bias
// model lets the bias drift and so holds the scale a little less tightly than independent
// fixes did when the bias really is constant (they gave 0.08-0.13 m, within 0.04 %).
void ExpectConstantGpsBiasLeavesOnlyTheVisualError(SceneOptions scene_options) {
  scene_options.gps_bias_correlation_s = std::numeric_limits<double>::infinity();
  const Scene scene = MakeScene(scene_options);
  absl::StatusOr<SubmapEstimate> estimate =
      SubmapEstimator::Estimate(scene.calibration, scene.keyframes, TestOptions());
  ASSERT_TRUE(estimate.ok()) << estimate.status();
  const RelativePoseErrors optimized = RelativePoseErrorsOver100M(
      estimate->enu_from_vehicle, scene.true_enu_from_vehicle, scene_options.spacing_m);
  const LandmarkErrors landmarks = LandmarkErrorsNearTheDrive(scene, *estimate, 1.0);
  std::printf(
      "constant bias: relative pose error over 100 m: %.3f m, scale %+.3f %%; landmarks "
      "median %.3f p90 %.3f m\n",
      optimized.max_m, 100.0 * (optimized.scale - 1.0), landmarks.median_m, landmarks.p90_m);
  EXPECT_LT(optimized.max_m, 0.20);
  EXPECT_NEAR(optimized.scale, 1.0, 1.5e-3);
  EXPECT_LT(landmarks.median_m, 0.05);
  EXPECT_LT(landmarks.p90_m, 0.10);
}

TEST(SubmapEstimator, ConstantGpsBiasLeavesOnlyTheVisualError) {
  SceneOptions scene_options;
  scene_options.curvature_per_m = 1.0 / 150.0;
  scene_options.seed = 5;
  ExpectConstantGpsBiasLeavesOnlyTheVisualError(scene_options);
}

// Root mean square, over the keyframes, of the horizontal error of the estimated GPS bias
// after removing the part that a rigid move of the submap explains: a shift and a turn of
// the whole submap trade against a constant and a turning bias error, and only the GPS
// prior holds them.
double GpsBiasErrorBeyondTheSubmapPoseM(const Scene& scene, const SubmapEstimate& estimate) {
  const size_t n = scene.keyframes.size();
  std::vector<Eigen::Vector2d> positions_m;
  std::vector<Eigen::Vector2d> errors_m;
  Eigen::Vector2d mean_position_m = Eigen::Vector2d::Zero();
  Eigen::Vector2d mean_error_m = Eigen::Vector2d::Zero();
  for (size_t k = 0; k < n; ++k) {
    positions_m.push_back(scene.true_enu_from_vehicle[k].translation.head<2>());
    errors_m.push_back((estimate.gps_bias_in_enu[k] - scene.true_gps_bias_in_enu[k]).head<2>());
    mean_position_m += positions_m.back() / static_cast<double>(n);
    mean_error_m += errors_m.back() / static_cast<double>(n);
  }
  // Least-squares turn about the centroid (the shift is the mean).
  const auto perpendicular = [](const Eigen::Vector2d& v) {
    return Eigen::Vector2d(-v.y(), v.x());
  };
  double numerator = 0.0;
  double denominator = 0.0;
  for (size_t k = 0; k < n; ++k) {
    const Eigen::Vector2d arm_m = positions_m[k] - mean_position_m;
    numerator += perpendicular(arm_m).dot(errors_m[k] - mean_error_m);
    denominator += arm_m.squaredNorm();
  }
  const double turn_rad = numerator / denominator;
  double sum_squared = 0.0;
  for (size_t k = 0; k < n; ++k) {
    const Eigen::Vector2d arm_m = positions_m[k] - mean_position_m;
    sum_squared += (errors_m[k] - mean_error_m - turn_rad * perpendicular(arm_m)).squaredNorm();
  }
  return std::sqrt(sum_squared / static_cast<double>(n));
}

// The recorder calibrates the odometer over a whole drive and then trusts it per submap:
// the scale comes from the odometer and the relative poses are right at scale despite the
// drifting GPS bias (seen, straight and curved: 0.08-0.12 m over 100 m, scale within
// 0.04 %; independent fixes: 0.09-0.15 m, within 0.07 %: their pull on the scale
// is small against a calibrated odometer, and the camera holds the shape). With the
// odometer's scale known, the bias's drift is observed too, up to the submap's own shift
// and turn (seen: RMS error 0.15-0.19 m, about what smoothing 0.3 m white noise over the
// bias's random walk allows; it drifts by about 1.3 m per axis over the submap).
void ExpectCalibratedOdometerKeepsTheScale(SceneOptions scene_options) {
  scene_options.odometry_scale = 1.0;
  scene_options.yaw_rate_bias_radps = 0.0;
  const Scene scene = MakeScene(scene_options);
  SubmapEstimator::Options options = TestOptions();
  options.estimate_odometry_calibration = false;
  absl::StatusOr<SubmapEstimate> estimate =
      SubmapEstimator::Estimate(scene.calibration, scene.keyframes, options);
  ASSERT_TRUE(estimate.ok()) << estimate.status();
  ASSERT_EQ(estimate->gps_bias_in_enu.size(), scene.keyframes.size());
  const RelativePoseErrors optimized = RelativePoseErrorsOver100M(
      estimate->enu_from_vehicle, scene.true_enu_from_vehicle, scene_options.spacing_m);
  const double bias_error_m = GpsBiasErrorBeyondTheSubmapPoseM(scene, *estimate);
  std::printf(
      "calibrated odometer: relative pose error over 100 m: %.3f m, scale %+.3f %% (GPS track "
      "%+.3f %%); GPS bias error beyond the submap's pose: RMS %.3f m\n",
      optimized.max_m, 100.0 * (optimized.scale - 1.0), 100.0 * (GpsTrackScale(scene) - 1.0),
      bias_error_m);
  EXPECT_LT(optimized.max_m, 0.15);
  EXPECT_NEAR(optimized.scale, 1.0, 6e-4);
  EXPECT_LT(bias_error_m, 0.25);
  EXPECT_EQ(estimate->summary.odometry_scale, 1.0);
  EXPECT_EQ(estimate->summary.yaw_rate_bias_radps, 0.0);
}

TEST(SubmapEstimator, CalibratedOdometerKeepsTheScale) {
  SceneOptions scene_options;
  scene_options.seed = 6;
  ExpectCalibratedOdometerKeepsTheScale(scene_options);
}

void ExpectRemovesOutliers(SceneOptions scene_options) {
  scene_options.outlier_fraction = 0.05;
  scene_options.outlier_offset_px = 30.0;
  const Scene scene = MakeScene(scene_options);
  absl::StatusOr<SubmapEstimate> estimate =
      SubmapEstimator::Estimate(scene.calibration, scene.keyframes, TestOptions());
  ASSERT_TRUE(estimate.ok()) << estimate.status();
  const SubmapEstimatorSummary& summary = estimate->summary;
  ASSERT_TRUE(summary.success) << summary.BriefReport();

  std::set<std::pair<int, int32_t>> kept;
  int num_kept = 0;
  for (size_t k = 0; k < estimate->inlier_observations.size(); ++k) {
    for (const TrackObservation& observation : estimate->inlier_observations[k]) {
      kept.insert({static_cast<int>(k), observation.track_id.value});
      ++num_kept;
    }
  }
  EXPECT_EQ(num_kept, summary.num_observations_kept);
  int num_outliers_kept = 0;
  for (const auto& outlier : scene.outliers) num_outliers_kept += kept.count(outlier);
  const int num_outliers = static_cast<int>(scene.outliers.size());
  const int num_clean = summary.num_observations_input - num_outliers;
  const int num_clean_kept = num_kept - num_outliers_kept;
  const RelativePoseErrors optimized = RelativePoseErrorsOver100M(
      estimate->enu_from_vehicle, scene.true_enu_from_vehicle, scene_options.spacing_m);
  std::printf(
      "outliers kept %d of %d, clean observations kept %d of %d; relative pose error over "
      "100 m: scale-free %.3f m, scale %+.3f %% (GPS track %+.3f %%)\n%s\n",
      num_outliers_kept, num_outliers, num_clean_kept, num_clean, optimized.scale_free_max_m,
      100.0 * (optimized.scale - 1.0), 100.0 * (GpsTrackScale(scene) - 1.0),
      summary.BriefReport().c_str());
  ASSERT_GT(num_outliers, 250);
  // Seen: at most 2 outliers in 1400 kept (a 30 px shift along the epipolar line of a short
  // track is indistinguishable from depth), 99.6 % of the clean observations kept (the rest
  // lie on tracks too short or too far to triangulate).
  EXPECT_LE(num_outliers_kept, num_outliers / 200);
  EXPECT_GE(num_clean_kept, 0.99 * num_clean);

  // The outliers do not spoil the accuracy (seen: scale-free up to 0.17 m; the scale as in
  // ExpectLocallyAccurate).
  EXPECT_LT(optimized.scale_free_max_m, 0.25);
  EXPECT_NEAR(optimized.scale, GpsTrackScale(scene), 6e-3);
  EXPECT_LT(summary.final_rms_reprojection_error_px, 0.75);
}

TEST(SubmapEstimator, RemovesOutliers) {
  SceneOptions scene_options;
  scene_options.curvature_per_m = 1.0 / 150.0;
  scene_options.seed = 4;
  ExpectRemovesOutliers(scene_options);
}

TEST(SubmapEstimator, HoldsTheFirstPoseWithoutGps) {
  SceneOptions scene_options;
  scene_options.num_keyframes = 60;
  Scene scene = MakeScene(scene_options);
  for (KeyframeInput& keyframe : scene.keyframes) keyframe.gps.reset();
  absl::StatusOr<SubmapEstimate> estimate =
      SubmapEstimator::Estimate(scene.calibration, scene.keyframes, TestOptions());
  ASSERT_TRUE(estimate.ok()) << estimate.status();
  ASSERT_TRUE(estimate->summary.success) << estimate->summary.BriefReport();
  EXPECT_EQ(estimate->summary.num_gps_fixes, 0);
  EXPECT_TRUE(estimate->gps_bias_in_enu.empty());
  // Without GPS the submap sits where the initial guess put its first keyframe.
  const geo::Rigid3d& first = estimate->enu_from_vehicle.front();
  const geo::Rigid3d& guess = scene.keyframes.front().enu_from_vehicle;
  EXPECT_LT(first.rotation.angularDistance(guess.rotation), 1e-12);
  EXPECT_LT((first.translation - guess.translation).norm(), 1e-12);
  EXPECT_GT(estimate->summary.num_landmarks, 100);
}

// Pose graph of odometry and GPS alone: the scale follows the GPS track within the bias
// drift's uncertainty (seen: within 0.43 % of it).
void ExpectPoseGraphAloneWithoutObservations(const SceneOptions& scene_options) {
  Scene scene = MakeScene(scene_options);
  for (KeyframeInput& keyframe : scene.keyframes) keyframe.observations.clear();
  absl::StatusOr<SubmapEstimate> estimate =
      SubmapEstimator::Estimate(scene.calibration, scene.keyframes, TestOptions());
  ASSERT_TRUE(estimate.ok()) << estimate.status();
  EXPECT_TRUE(estimate->summary.success) << estimate->summary.BriefReport();
  EXPECT_EQ(estimate->summary.num_landmarks, 0);
  EXPECT_TRUE(estimate->landmarks.empty());
  // The bundle stages, which would solve the same problem again, are skipped.
  EXPECT_GT(estimate->summary.pose_graph_iterations, 0);
  EXPECT_EQ(estimate->summary.bundle_iterations, 0);
  EXPECT_EQ(estimate->summary.refinement_iterations, 0);
  EXPECT_EQ(estimate->summary.final_cost, estimate->summary.pose_graph_final_cost);
  EXPECT_NE(estimate->summary.reason.find("bundle=SKIPPED"), std::string::npos)
      << estimate->summary.reason;
  const RelativePoseErrors optimized = RelativePoseErrorsOver100M(
      estimate->enu_from_vehicle, scene.true_enu_from_vehicle, scene_options.spacing_m);
  std::printf("pose graph alone: scale %+.3f %% (GPS track %+.3f %%)\n",
              100.0 * (optimized.scale - 1.0), 100.0 * (GpsTrackScale(scene) - 1.0));
  EXPECT_NEAR(optimized.scale, GpsTrackScale(scene), 6e-3);
}

struct BodyPitchResult {
  double estimated_rad = 0.0;
  double error_100m_m = 0.0;
};

BodyPitchResult EstimateWithBodyPitch(const SceneOptions& scene_options, bool estimate_pitch) {
  const Scene scene = MakeScene(scene_options);
  SubmapEstimator::Options options = TestOptions();
  options.estimate_body_pitch = estimate_pitch;
  absl::StatusOr<SubmapEstimate> estimate =
      SubmapEstimator::Estimate(scene.calibration, scene.keyframes, options);
  EXPECT_TRUE(estimate.ok()) << estimate.status();
  if (!estimate.ok()) return {};
  EXPECT_TRUE(estimate->summary.success) << estimate->summary.BriefReport();
  BodyPitchResult result;
  result.estimated_rad = estimate->summary.body_pitch_rad;
  result.error_100m_m = RelativePoseErrorsOver100M(estimate->enu_from_vehicle,
                                                   scene.true_enu_from_vehicle,
                                                   scene_options.spacing_m)
                            .scale_free_max_m;
  return result;
}

// A body pitched nose up by its load drives along a direction below its own axis; the
// camera sees the landmarks move that way, the odometry drives along the road.
void ExpectFindsTheBodyPitch(SceneOptions scene_options) {
  scene_options.body_pitch_rad = 0.003;
  const BodyPitchResult pitched = EstimateWithBodyPitch(scene_options, true);
  const BodyPitchResult held_level = EstimateWithBodyPitch(scene_options, false);
  scene_options.body_pitch_rad = 0.0;
  const BodyPitchResult level = EstimateWithBodyPitch(scene_options, true);
  std::printf(
      "body pitched 3 mrad: estimated %.3f mrad, error over 100 m %.3f m (held level: %.3f "
      "m); level body: estimated %.3f mrad, %.3f m\n",
      1e3 * pitched.estimated_rad, pitched.error_100m_m, held_level.error_100m_m,
      1e3 * level.estimated_rad, level.error_100m_m);
  // Over 300 m (seen over seeds 1-8, straight and curved: within 0.23 mrad; held level,
  // 0.22-0.25 m over 100 m against 0.06-0.10 m).
  EXPECT_NEAR(pitched.estimated_rad, 0.003, 4e-4);
  EXPECT_NEAR(level.estimated_rad, 0.0, 4e-4);
  EXPECT_LT(pitched.error_100m_m, held_level.error_100m_m);
}

TEST(SubmapEstimator, FindsTheBodyPitch) {
  SceneOptions scene_options;
  scene_options.curvature_per_m = 1.0 / 150.0;
  scene_options.seed = 2;
  ExpectFindsTheBodyPitch(scene_options);
}

TEST(SubmapEstimator, RunsThePoseGraphAloneWithoutObservations) {
  SceneOptions scene_options;
  ExpectPoseGraphAloneWithoutObservations(scene_options);
}

struct DriveCalibrationErrors {
  // Estimated against true odometer scale, relative.
  double scale = 0.0;
  double yaw_rate_bias_radps = 0.0;
  double seconds = 0.0;
};

// A 2 km drive (1334 keyframes, 200 s) on a winding road, GPS and odometry only, odometry
// calibration estimated: what the recorder runs to calibrate the odometer per drive.
DriveCalibrationErrors CalibrateOverADrive(uint32_t seed, bool gps_bias_model) {
  SceneOptions scene_options;
  scene_options.seed = seed;
  scene_options.num_keyframes = 1334;
  // Heading swings by up to 1.1 rad either way every 400 m.
  scene_options.curvature_per_m = 1.0 / 60.0;
  scene_options.curvature_period_m = 400.0;
  // No observations are used; sparse landmarks only make the scene quick to build.
  scene_options.landmark_spacing_m = 100.0;
  Scene scene = MakeScene(scene_options);
  for (KeyframeInput& keyframe : scene.keyframes) keyframe.observations.clear();
  SubmapEstimator::Options options = TestOptions();
  options.estimate_odometry_calibration = true;
  options.gps_bias_model = gps_bias_model;
  const absl::StatusOr<SubmapEstimate> estimate =
      SubmapEstimator::Estimate(scene.calibration, scene.keyframes, options);
  EXPECT_TRUE(estimate.ok()) << estimate.status();
  if (!estimate.ok()) return {};
  EXPECT_TRUE(estimate->summary.success) << estimate->summary.BriefReport();
  DriveCalibrationErrors errors;
  errors.scale = estimate->summary.odometry_scale / scene_options.odometry_scale - 1.0;
  errors.yaw_rate_bias_radps =
      estimate->summary.yaw_rate_bias_radps - scene_options.yaw_rate_bias_radps;
  errors.seconds = estimate->summary.total_seconds;
  return errors;
}

// Over a drive of 3.3 correlation times the GPS bias averages out only partly: the least-
// squares bound on the scale of a 2 km straight drive with the simulator's bias is 0.10 %
// (0.12 % for independent fixes, which would claim 0.002 %), so the bias model can gain
// little on the scale. Seen over seeds 1-8: scale within 0.17 % (independent fixes:
// 0.18 %), yaw-rate bias within 0.00021 rad/s (0.00022 rad/s); over seeds 1-32, RMS 0.12 %
// (0.12 %) and 0.00009 rad/s (0.00011 rad/s). About 0.15 s per drive (independent fixes
// 0.1 s).
void ExpectCalibratesTheOdometerOverADrive(uint32_t seed) {
  const DriveCalibrationErrors bias_model = CalibrateOverADrive(seed, true);
  const DriveCalibrationErrors independent = CalibrateOverADrive(seed, false);
  std::printf(
      "drive of 2 km: odometer scale error %+.3f %% (independent fixes %+.3f %%), yaw-rate "
      "bias error %+.5f rad/s (%+.5f rad/s), %.3f s (%.3f s)\n",
      100.0 * bias_model.scale, 100.0 * independent.scale, bias_model.yaw_rate_bias_radps,
      independent.yaw_rate_bias_radps, bias_model.seconds, independent.seconds);
  EXPECT_NEAR(bias_model.scale, 0.0, 4e-3);
  EXPECT_NEAR(bias_model.yaw_rate_bias_radps, 0.0, 4e-4);
}

TEST(SubmapEstimator, CalibratesTheOdometerOverADrive) {
  ExpectCalibratesTheOdometerOverADrive(1);
}

// The fallback model: fixes independent with their reported sigmas. The scale then follows
// the GPS track however its bias drifted (seen: within 0.012 %).
void ExpectIndependentGpsFixesPinTheScaleToTheGpsTrack(const SceneOptions& scene_options) {
  const Scene scene = MakeScene(scene_options);
  SubmapEstimator::Options options = TestOptions();
  options.gps_bias_model = false;
  absl::StatusOr<SubmapEstimate> estimate =
      SubmapEstimator::Estimate(scene.calibration, scene.keyframes, options);
  ASSERT_TRUE(estimate.ok()) << estimate.status();
  ASSERT_TRUE(estimate->summary.success) << estimate->summary.BriefReport();
  EXPECT_TRUE(estimate->gps_bias_in_enu.empty());
  const RelativePoseErrors optimized = RelativePoseErrorsOver100M(
      estimate->enu_from_vehicle, scene.true_enu_from_vehicle, scene_options.spacing_m);
  std::printf("independent fixes: relative pose error over 100 m: %.3f m, scale %+.4f %% (GPS "
              "track %+.4f %%)\n",
              optimized.max_m, 100.0 * (optimized.scale - 1.0),
              100.0 * (GpsTrackScale(scene) - 1.0));
  EXPECT_NEAR(optimized.scale, GpsTrackScale(scene), 2e-4);
}

TEST(SubmapEstimator, IndependentGpsFixesPinTheScaleToTheGpsTrack) {
  SceneOptions scene_options;
  scene_options.seed = 2;
  ExpectIndependentGpsFixesPinTheScaleToTheGpsTrack(scene_options);
}

TEST(SubmapEstimator, BiasModelIgnoresTheReportedGpsSigma) {
  SceneOptions scene_options;
  scene_options.num_keyframes = 60;
  const Scene scene = MakeScene(scene_options);
  std::vector<KeyframeInput> keyframes = scene.keyframes;
  for (KeyframeInput& keyframe : keyframes) keyframe.gps->sigma_m *= 10.0;
  const absl::StatusOr<SubmapEstimate> reported =
      SubmapEstimator::Estimate(scene.calibration, scene.keyframes, TestOptions());
  const absl::StatusOr<SubmapEstimate> scaled =
      SubmapEstimator::Estimate(scene.calibration, keyframes, TestOptions());
  ASSERT_TRUE(reported.ok() && scaled.ok());
  EXPECT_EQ(reported->summary.final_cost, scaled->summary.final_cost);
  EXPECT_EQ(reported->enu_from_vehicle.back().translation,
            scaled->enu_from_vehicle.back().translation);
  EXPECT_EQ(reported->gps_bias_in_enu.back(), scaled->gps_bias_in_enu.back());
}

TEST(SubmapEstimator, DISABLED_ThresholdsHoldOverSeeds1To8) {
  for (uint32_t seed = 1; seed <= 8; ++seed) {
    for (const double curvature_per_m : {0.0, 1.0 / 150.0}) {
      SCOPED_TRACE(testing::Message() << "seed " << seed << " curvature " << curvature_per_m);
      SceneOptions scene_options;
      scene_options.seed = seed;
      scene_options.curvature_per_m = curvature_per_m;
      ExpectLocallyAccurate(scene_options);
      ExpectConstantGpsBiasLeavesOnlyTheVisualError(scene_options);
      ExpectCalibratedOdometerKeepsTheScale(scene_options);
      ExpectRemovesOutliers(scene_options);
      ExpectPoseGraphAloneWithoutObservations(scene_options);
      ExpectIndependentGpsFixesPinTheScaleToTheGpsTrack(scene_options);
      ExpectFindsTheBodyPitch(scene_options);
    }
    SCOPED_TRACE(testing::Message() << "seed " << seed);
    ExpectCalibratesTheOdometerOverADrive(seed);
  }
}

TEST(SubmapEstimator, RejectsInvalidInputNamingTheField) {
  SceneOptions scene_options;
  scene_options.num_keyframes = 20;
  const Scene scene = MakeScene(scene_options);
  ASSERT_TRUE(SubmapEstimator::Estimate(scene.calibration, scene.keyframes, TestOptions()).ok());

  struct Case {
    const char* field;
    std::function<void(submap::CameraCalibration*, std::vector<KeyframeInput>*,
                       SubmapEstimator::Options*)>
        spoil;
  };
  constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<Case> cases = {
      {"calibration.fx_px", [](auto* c, auto*, auto*) { c->fx_px = 0.0; }},
      {"calibration.cy_px", [](auto* c, auto*, auto*) { c->cy_px = kNan; }},
      {"calibration.camera_from_vehicle",
       [](auto* c, auto*, auto*) { c->camera_from_vehicle.rotation.coeffs() *= 2.0; }},
      {"keyframes:", [](auto*, auto* k, auto*) { k->resize(1); }},
      {"keyframes[3].stamp_ns", [](auto*, auto* k, auto*) { (*k)[3].stamp_ns = (*k)[2].stamp_ns; }},
      {"keyframes[5].odometry.distance_m",
       [](auto*, auto* k, auto*) { (*k)[5].odometry.distance_m = kNan; }},
      {"keyframes[6].odometry.yaw_change_rad",
       [](auto*, auto* k, auto*) {
         (*k)[6].odometry.yaw_change_rad = std::numeric_limits<double>::infinity();
       }},
      {"keyframes[4].enu_from_vehicle",
       [](auto*, auto* k, auto*) { (*k)[4].enu_from_vehicle.rotation.coeffs() *= 0.5; }},
      {"keyframes[2].gps.sigma_m", [](auto*, auto* k, auto*) { (*k)[2].gps->sigma_m.x() = 0.0; }},
      {"keyframes[7].gps.antenna_in_enu",
       [](auto*, auto* k, auto*) { (*k)[7].gps->antenna_in_enu.z() = kNan; }},
      {"keyframes[1].observations[0].track_id",
       [](auto*, auto* k, auto*) { (*k)[1].observations[0].track_id = TrackId(); }},
      {"keyframes[1].observations[2].keypoint_px",
       [](auto*, auto* k, auto*) { (*k)[1].observations[2].keypoint_px.y() = kNan; }},
      {"keyframes[8].observations: track",
       [](auto*, auto* k, auto*) {
         (*k)[8].observations.push_back((*k)[8].observations.front());
       }},
      {"options.keypoint_sigma_px", [](auto*, auto*, auto* o) { o->keypoint_sigma_px = -1.0; }},
      {"options.odometry_lateral_sigma_m",
       [](auto*, auto*, auto* o) { o->odometry_lateral_sigma_m = 0.0; }},
      {"options.odometry_yaw_sigma_per_m_rad",
       [](auto*, auto*, auto* o) { o->odometry_yaw_sigma_per_m_rad = kNan; }},
      {"options.min_track_length", [](auto*, auto*, auto* o) { o->min_track_length = 1; }},
      {"options.triangulation.min_angle_deg",
       [](auto*, auto*, auto* o) { o->triangulation.min_angle_deg = 200.0; }},
      {"options.num_threads", [](auto*, auto*, auto* o) { o->num_threads = 0; }},
      {"options.gps_bias_sigma_m", [](auto*, auto*, auto* o) { o->gps_bias_sigma_m = 0.0; }},
      {"options.gps_bias_correlation_s",
       [](auto*, auto*, auto* o) {
         o->gps_bias_correlation_s = std::numeric_limits<double>::infinity();
       }},
      {"options.gps_white_sigma_m", [](auto*, auto*, auto* o) { o->gps_white_sigma_m = kNan; }},
      {"options.body_pitch_rad", [](auto*, auto*, auto* o) { o->body_pitch_rad = kNan; }},
      {"options.body_pitch_prior_sigma_rad",
       [](auto*, auto*, auto* o) {
         o->estimate_body_pitch = true;
         o->body_pitch_prior_sigma_rad = 0.0;
       }},
      {"options.initial_trust_region_radius",
       [](auto*, auto*, auto* o) { o->initial_trust_region_radius = -1.0; }},
  };
  for (const Case& test_case : cases) {
    submap::CameraCalibration calibration = scene.calibration;
    std::vector<KeyframeInput> keyframes = scene.keyframes;
    SubmapEstimator::Options options = TestOptions();
    test_case.spoil(&calibration, &keyframes, &options);
    const absl::StatusOr<SubmapEstimate> estimate =
        SubmapEstimator::Estimate(calibration, keyframes, options);
    ASSERT_FALSE(estimate.ok()) << test_case.field;
    EXPECT_EQ(estimate.status().code(), absl::StatusCode::kInvalidArgument) << test_case.field;
    EXPECT_THAT(std::string(estimate.status().message()), HasSubstr(test_case.field));
  }
}

// Bitwise equality of two doubles (also for NaN and signed zeros).
bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof(double)) == 0; }

bool SameBits(const geo::Rigid3d& a, const geo::Rigid3d& b) {
  for (int i = 0; i < 4; ++i) {
    if (!SameBits(a.rotation.coeffs()[i], b.rotation.coeffs()[i])) return false;
  }
  for (int i = 0; i < 3; ++i) {
    if (!SameBits(a.translation[i], b.translation[i])) return false;
  }
  return true;
}

TEST(SubmapEstimator, SameInputGivesBitwiseTheSameOutput) {
  SceneOptions scene_options;
  scene_options.num_keyframes = 100;
  scene_options.curvature_per_m = 1.0 / 150.0;
  scene_options.outlier_fraction = 0.05;
  const Scene scene = MakeScene(scene_options);
  const absl::StatusOr<SubmapEstimate> first =
      SubmapEstimator::Estimate(scene.calibration, scene.keyframes, TestOptions());
  const absl::StatusOr<SubmapEstimate> second =
      SubmapEstimator::Estimate(scene.calibration, scene.keyframes, TestOptions());
  ASSERT_TRUE(first.ok() && second.ok());
  ASSERT_EQ(first->enu_from_vehicle.size(), second->enu_from_vehicle.size());
  for (size_t k = 0; k < first->enu_from_vehicle.size(); ++k) {
    EXPECT_TRUE(SameBits(first->enu_from_vehicle[k], second->enu_from_vehicle[k])) << k;
  }
  ASSERT_EQ(first->gps_bias_in_enu.size(), second->gps_bias_in_enu.size());
  for (size_t k = 0; k < first->gps_bias_in_enu.size(); ++k) {
    for (int axis = 0; axis < 3; ++axis) {
      EXPECT_TRUE(SameBits(first->gps_bias_in_enu[k][axis], second->gps_bias_in_enu[k][axis]))
          << k;
    }
  }
  ASSERT_EQ(first->landmarks.size(), second->landmarks.size());
  for (size_t i = 0; i < first->landmarks.size(); ++i) {
    const EstimatedLandmark& a = first->landmarks[i];
    const EstimatedLandmark& b = second->landmarks[i];
    EXPECT_EQ(a.track_id, b.track_id);
    EXPECT_EQ(a.num_observations, b.num_observations);
    for (int axis = 0; axis < 3; ++axis) {
      EXPECT_TRUE(SameBits(a.point_in_enu[axis], b.point_in_enu[axis])) << i;
    }
  }
  ASSERT_EQ(first->inlier_observations.size(), second->inlier_observations.size());
  for (size_t k = 0; k < first->inlier_observations.size(); ++k) {
    ASSERT_EQ(first->inlier_observations[k].size(), second->inlier_observations[k].size());
    for (size_t i = 0; i < first->inlier_observations[k].size(); ++i) {
      EXPECT_EQ(first->inlier_observations[k][i].track_id,
                second->inlier_observations[k][i].track_id);
    }
  }
  const SubmapEstimatorSummary& a = first->summary;
  const SubmapEstimatorSummary& b = second->summary;
  EXPECT_TRUE(SameBits(a.final_cost, b.final_cost));
  EXPECT_TRUE(SameBits(a.bundle_final_cost, b.bundle_final_cost));
  EXPECT_TRUE(SameBits(a.odometry_scale, b.odometry_scale));
  EXPECT_TRUE(SameBits(a.yaw_rate_bias_radps, b.yaw_rate_bias_radps));
  EXPECT_EQ(a.bundle_iterations, b.bundle_iterations);
  EXPECT_EQ(a.num_observations_kept, b.num_observations_kept);
  EXPECT_EQ(a.reason, b.reason);
}

}  // namespace
}  // namespace semedge::vehicle_sim
