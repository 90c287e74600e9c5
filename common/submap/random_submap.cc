#include "common/submap/random_submap.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "absl/strings/str_cat.h"
#include "common/geo/local_frame.h"

namespace semedge::submap {

Submap RandomSubmap(const RandomSubmapOptions& options) {
  std::mt19937_64 rng(options.seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::normal_distribution<double> normal(0.0, 1.0);

  Submap submap;
  submap.vehicle_id = options.vehicle_id;
  submap.session_id = options.session_id;
  submap.sequence = options.sequence;
  submap.submap_id = absl::StrCat(options.session_id, ":", options.sequence);
  submap.calibration.camera_from_vehicle.rotation =
      Eigen::Quaterniond(Eigen::Matrix3d((Eigen::Matrix3d() << 0, -1, 0, 0, 0, -1, 1, 0, 0).finished()));
  submap.calibration.camera_from_vehicle.translation = Eigen::Vector3d(0.0, 1.4, -1.5);
  submap.anchor.latitude_deg = options.latitude_deg;
  submap.anchor.longitude_deg = options.longitude_deg;
  submap.anchor.altitude_m = options.altitude_m;
  const double heading0_rad = 2.0 * M_PI * unit(rng);
  submap.anchor.enu_from_anchor =
      Eigen::Quaterniond(Eigen::AngleAxisd(heading0_rad, Eigen::Vector3d::UnitZ()));
  submap.anchor.stamp_ns = int64_t{1'800'000'000} * 1'000'000'000 + static_cast<int64_t>(options.seed % 1000) * 1'000'000'000;

  const int keyframe_count =
      std::max(1, static_cast<int>(std::round(options.length_m / options.keyframe_spacing_m)));
  const double curvature_per_m = 0.01 * normal(rng);
  const double speed_mps = 8.0 + 6.0 * unit(rng);
  const geo::LocalFrame frame({options.latitude_deg, options.longitude_deg, options.altitude_m});

  // Landmarks beside the drive, a few per keyframe.
  Eigen::Vector2d position(0.0, 0.0);
  double yaw_rad = 0.0;
  double previous_yaw_rad = 0.0;
  std::vector<Eigen::Vector3d> positions;
  for (int i = 0; i < keyframe_count; ++i) {
    positions.emplace_back(position.x(), position.y(), 0.02 * position.x());
    Keyframe kf;
    kf.stamp_ns = submap.anchor.stamp_ns +
                  static_cast<int64_t>(i * options.keyframe_spacing_m / speed_mps * 1e9);
    kf.anchor_from_vehicle.translation = positions.back();
    kf.anchor_from_vehicle.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()));
    kf.odometry.distance_m = i == 0 ? 0.0 : options.keyframe_spacing_m * (1.0 + 0.002 * normal(rng));
    kf.odometry.yaw_change_rad = i == 0 ? 0.0 : yaw_rad - previous_yaw_rad;
    const Eigen::Vector3d point_in_enu = submap.anchor.enu_from_anchor * positions.back();
    geo::Wgs84 gps = frame.ToWgs84(point_in_enu + Eigen::Vector3d(1.5 * normal(rng), 1.5 * normal(rng), 3.0 * normal(rng)));
    kf.gps = GpsFix{gps.latitude_deg, gps.longitude_deg, gps.altitude_m, Eigen::Vector3d(1.5, 1.5, 3.0)};
    for (int c = 0; c < options.contours_per_keyframe; ++c) {
      Contour contour;
      contour.semantic_class = c % 3 == 0 ? v1::SEMANTIC_CLASS_DRIVABLE_AREA : v1::SEMANTIC_CLASS_LANE_MARKING;
      contour.closed = unit(rng) < 0.5;
      if (!contour.closed) {
        contour.start_cut = unit(rng) < 0.5;
        contour.end_cut = unit(rng) < 0.5;
      }
      Eigen::Vector2d center(100.0 + 1080.0 * unit(rng), 380.0 + 300.0 * unit(rng));
      const double radius = 15.0 + 30.0 * unit(rng);
      for (int k = 0; k < options.points_per_contour; ++k) {
        const double angle = 2.0 * M_PI * k / options.points_per_contour;
        const Eigen::Vector2d point =
            center + radius * Eigen::Vector2d(std::cos(angle), 0.4 * std::sin(angle)) +
            0.3 * Eigen::Vector2d(normal(rng), normal(rng));
        contour.points_px.push_back(
            point.cwiseMax(Eigen::Vector2d(0, 0)).cwiseMin(Eigen::Vector2d(1279.75, 719.75)));
      }
      kf.contours.push_back(std::move(contour));
    }
    submap.keyframes.push_back(std::move(kf));
    previous_yaw_rad = yaw_rad;
    yaw_rad += curvature_per_m * options.keyframe_spacing_m;
    position += options.keyframe_spacing_m * Eigen::Vector2d(std::cos(yaw_rad), std::sin(yaw_rad));
  }

  const int landmarks_per_keyframe = std::max(1, options.observations_per_keyframe / 10);
  for (int i = 0; i < keyframe_count; ++i) {
    for (int j = 0; j < landmarks_per_keyframe; ++j) {
      Landmark landmark;
      const double side = unit(rng) < 0.5 ? -1.0 : 1.0;
      landmark.position_in_anchor =
          positions[i] + Eigen::Vector3d(5.0 * normal(rng), side * (6.0 + 8.0 * unit(rng)), 0.5 + 6.0 * unit(rng));
      for (uint8_t& byte : landmark.descriptor) byte = static_cast<uint8_t>(rng());
      submap.landmarks.push_back(landmark);
    }
  }
  // Each keyframe observes the landmarks created around the next stretch of road.
  const int window = 10 * landmarks_per_keyframe;
  for (int i = 0; i < keyframe_count; ++i) {
    Keyframe& kf = submap.keyframes[i];
    const int first = i * landmarks_per_keyframe;
    const int last = std::min<int>(static_cast<int>(submap.landmarks.size()), first + window);
    for (int index = first; index < last; ++index) {
      if (unit(rng) < 0.4) continue;
      kf.observations.push_back(Observation{
          static_cast<uint32_t>(index),
          Eigen::Vector2d(1279.0 * unit(rng), 719.0 * unit(rng))});
    }
  }
  return submap;
}

}  // namespace semedge::submap
