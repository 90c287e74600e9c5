#include "clients/vehicle_sim/sensors/landmark_observer.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include <Eigen/Geometry>

#include "absl/strings/str_cat.h"

namespace semedge::vehicle_sim {
namespace {

constexpr double kDegToRad = M_PI / 180.0;
constexpr int kDescriptorBits = 8 * submap::kDescriptorBytes;

}  // namespace

std::string LandmarkSightings::BriefReport() const {
  return absl::StrCat("sightings=", sightings.size(), " candidates=", num_candidates,
                      " out_of_view=", num_out_of_view, " out_of_range=", num_out_of_range,
                      " too_steep=", num_too_steep, " occluded=", num_occluded, " missed=", num_missed);
}

absl::Status LandmarkObserver::Options::Validate() const {
  if (!(min_range_m >= 0.0) || !(max_range_m > min_range_m) || !std::isfinite(max_range_m)) {
    return absl::InvalidArgumentError(
        "LandmarkObserver::Options: need 0 <= min_range_m < max_range_m < inf");
  }
  if (!(max_off_axis_deg > 0.0 && max_off_axis_deg < 90.0)) {
    return absl::InvalidArgumentError("LandmarkObserver::Options.max_off_axis_deg must be in (0, 90)");
  }
  if (!(max_elevation_deg > 0.0 && max_elevation_deg <= 90.0)) {
    return absl::InvalidArgumentError("LandmarkObserver::Options.max_elevation_deg must be in (0, 90]");
  }
  if (!(keypoint_sigma_px >= 0.0) || !std::isfinite(keypoint_sigma_px)) {
    return absl::InvalidArgumentError("LandmarkObserver::Options.keypoint_sigma_px must be finite and >= 0");
  }
  if (!(bit_flip_probability >= 0.0 && bit_flip_probability <= 0.5)) {
    return absl::InvalidArgumentError("LandmarkObserver::Options.bit_flip_probability must be in [0, 0.5]");
  }
  if (!(miss_probability >= 0.0 && miss_probability <= 1.0)) {
    return absl::InvalidArgumentError("LandmarkObserver::Options.miss_probability must be in [0, 1]");
  }
  return absl::OkStatus();
}

absl::StatusOr<LandmarkObserver> LandmarkObserver::Create(const World& world,
                                                          const submap::CameraCalibration& calibration,
                                                          const Options& options) {
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  absl::StatusOr<PinholeCamera> camera = PinholeCamera::Create(calibration);
  if (!camera.ok()) return camera.status();
  return LandmarkObserver(world, *camera, options);
}

bool SegmentHitsCar(const Eigen::Vector3d& from_in_enu, const Eigen::Vector3d& to_in_enu, const CarBox& car) {
  // Slab test in the box frame, on the open parameter interval (0, 1).
  const Eigen::Matrix3d car_from_enu =
      Eigen::AngleAxisd(-car.yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const Eigen::Vector3d from = car_from_enu * (from_in_enu - car.center_in_enu);
  const Eigen::Vector3d direction = car_from_enu * (to_in_enu - from_in_enu);
  const Eigen::Vector3d half_size_m = 0.5 * car.size_m;
  double t_enter = 0.0;
  double t_exit = 1.0;
  for (int axis = 0; axis < 3; ++axis) {
    if (std::abs(direction[axis]) < 1e-12) {
      if (std::abs(from[axis]) >= half_size_m[axis]) return false;
      continue;
    }
    double t0 = (-half_size_m[axis] - from[axis]) / direction[axis];
    double t1 = (half_size_m[axis] - from[axis]) / direction[axis];
    if (t0 > t1) std::swap(t0, t1);
    t_enter = std::max(t_enter, t0);
    t_exit = std::min(t_exit, t1);
    if (t_enter >= t_exit) return false;
  }
  return true;
}

submap::Descriptor FlipDescriptorBits(const submap::Descriptor& descriptor,
                                      double flip_probability,
                                      std::mt19937_64& rng) {
  submap::Descriptor flipped = descriptor;
  if (!(flip_probability > 0.0)) return flipped;
  // std::geometric_distribution needs p < 1 (p = 1 would give a gap of -1).
  if (flip_probability >= 1.0) {
    for (uint8_t& byte : flipped) byte = static_cast<uint8_t>(~byte);
    return flipped;
  }
  // Gaps between flipped bits are geometric: the same distribution as one Bernoulli draw
  // per bit, with about 26 draws instead of 256 at p = 0.1.
  std::geometric_distribution<int> gap(flip_probability);
  for (int bit = gap(rng); bit < kDescriptorBits; bit += 1 + gap(rng)) {
    flipped[bit / 8] ^= static_cast<uint8_t>(1u << (bit % 8));
  }
  return flipped;
}

LandmarkSightings LandmarkObserver::Observe(const geo::Rigid3d& enu_from_camera,
                                            const std::vector<CarBox>& other_cars,
                                            std::mt19937_64& rng) const {
  LandmarkSightings result;
  const geo::Rigid3d camera_from_enu = enu_from_camera.Inverse();
  const Eigen::Vector3d& camera_in_enu = enu_from_camera.translation;
  const double cos_max_off_axis = std::cos(options_.max_off_axis_deg * kDegToRad);
  const double sin_max_elevation = std::sin(options_.max_elevation_deg * kDegToRad);
  std::normal_distribution<double> pixel_noise(0.0, 1.0);
  std::bernoulli_distribution missed(options_.miss_probability);

  std::vector<LandmarkId> ids = world_->LandmarksNear(camera_in_enu.head<2>(), options_.max_range_m);
  std::sort(ids.begin(), ids.end());
  result.num_candidates = static_cast<int>(ids.size());
  for (LandmarkId id : ids) {
    const Landmark& landmark = world_->landmark(id);
    const Eigen::Vector3d point_in_camera = camera_from_enu * landmark.point_in_enu;
    const Eigen::Vector3d offset_in_enu = landmark.point_in_enu - camera_in_enu;
    const double distance_m = offset_in_enu.norm();
    if (distance_m < options_.min_range_m || distance_m > options_.max_range_m) {
      ++result.num_out_of_range;
      continue;
    }
    if (point_in_camera.z() < cos_max_off_axis * distance_m) {
      ++result.num_out_of_view;
      continue;
    }
    const Eigen::Vector2d exact_px = camera_.Project(point_in_camera);
    if (!camera_.IsInImage(exact_px)) {
      ++result.num_out_of_view;
      continue;
    }
    if (std::abs(offset_in_enu.z()) > sin_max_elevation * distance_m) {
      ++result.num_too_steep;
      continue;
    }
    const bool occluded = std::any_of(other_cars.begin(), other_cars.end(), [&](const CarBox& car) {
      return SegmentHitsCar(camera_in_enu, landmark.point_in_enu, car);
    });
    if (occluded) {
      ++result.num_occluded;
      continue;
    }
    if (options_.miss_probability > 0.0 && missed(rng)) {
      ++result.num_missed;
      continue;
    }
    LandmarkSighting sighting;
    sighting.landmark = id;
    sighting.keypoint_px = exact_px;
    if (options_.keypoint_sigma_px > 0.0) {
      const double du = pixel_noise(rng);
      const double dv = pixel_noise(rng);
      sighting.keypoint_px += options_.keypoint_sigma_px * Eigen::Vector2d(du, dv);
    }
    sighting.descriptor = FlipDescriptorBits(landmark.descriptor, options_.bit_flip_probability, rng);
    if (!camera_.IsInImage(sighting.keypoint_px)) {
      ++result.num_out_of_view;
      continue;
    }
    result.sightings.push_back(sighting);
  }
  return result;
}

}  // namespace semedge::vehicle_sim
