// Simulated keypoint detection: which of the world's landmarks a camera sees in one
// frame, with detector noise (keypoint position, descriptor bits, misses).
//
// A landmark is visible when it lies in front of the camera, projects inside the image,
// its distance is within [min_range_m, max_range_m], its viewing ray is at most
// max_off_axis_deg from the optical axis and at most max_elevation_deg above or below
// the horizontal (features on a facade seen steeply from below do not match), and no
// car box crosses the line of sight (an exact segment-box test).
//
// Example:
//   absl::StatusOr<LandmarkObserver> observer =
//       LandmarkObserver::Create(world, calibration, LandmarkObserver::Options());
//   std::mt19937_64 rng(seed);
//   LandmarkSightings seen = observer->Observe(enu_from_camera, frame_truth.other_cars, rng);
//   for (const LandmarkSighting& s : seen.sightings) { ... s.keypoint_px ... }

#ifndef SEMEDGE_CLIENTS_VEHICLE_SIM_SENSORS_LANDMARK_OBSERVER_H_
#define SEMEDGE_CLIENTS_VEHICLE_SIM_SENSORS_LANDMARK_OBSERVER_H_

#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "clients/vehicle_sim/drive/drive_types.h"
#include "clients/vehicle_sim/sensors/pinhole.h"
#include "clients/vehicle_sim/world/world.h"
#include "common/geo/rigid3.h"
#include "common/submap/submap.h"

namespace semedge::vehicle_sim {

// One detected keypoint of a world landmark.
struct LandmarkSighting {
  LandmarkId landmark;
  // Image convention of pinhole.h (pixel centres at +0.5).
  Eigen::Vector2d keypoint_px = Eigen::Vector2d::Zero();
  submap::Descriptor descriptor{};
};

// The sightings of one frame, sorted by landmark id, and why candidates were rejected.
struct LandmarkSightings {
  std::vector<LandmarkSighting> sightings;
  // Landmarks near enough to be considered.
  int num_candidates = 0;
  // Behind the camera, outside the image (before or after the keypoint noise), or beyond
  // the off-axis limit.
  int num_out_of_view = 0;
  int num_out_of_range = 0;
  int num_too_steep = 0;
  int num_occluded = 0;
  // Visible but dropped as detector misses.
  int num_missed = 0;

  std::string BriefReport() const;
};

class LandmarkObserver {
 public:
  struct Options {
    // Nearest and farthest distance (camera centre to landmark) at which keypoints are detected, m.
    double min_range_m = 2.0;
    double max_range_m = 60.0;
    // Largest angle between the viewing ray and the optical axis, deg.
    double max_off_axis_deg = 70.0;
    // Largest angle of the viewing ray above or below the ENU horizontal, deg.
    double max_elevation_deg = 50.0;
    // Standard deviation of the keypoint position per image axis, px.
    double keypoint_sigma_px = 0.5;
    // Probability that each descriptor bit is flipped, independently per sighting.
    double bit_flip_probability = 0.10;
    // Probability that a visible landmark is not detected.
    double miss_probability = 0.0;

    absl::Status Validate() const;
  };

  // `world` must outlive the observer.
  static absl::StatusOr<LandmarkObserver> Create(const World& world,
                                                 const submap::CameraCalibration& calibration,
                                                 const Options& options);

  // Landmarks seen from `enu_from_camera` (camera frame x right, y down, z forward) past
  // the `other_cars`. Noise draws come from `rng` in landmark-id order.
  LandmarkSightings Observe(const geo::Rigid3d& enu_from_camera,
                            const std::vector<CarBox>& other_cars,
                            std::mt19937_64& rng) const;

  const PinholeCamera& camera() const { return camera_; }
  const Options& options() const { return options_; }

 private:
  LandmarkObserver(const World& world, const PinholeCamera& camera, const Options& options)
      : world_(&world), camera_(camera), options_(options) {}

  const World* world_;
  PinholeCamera camera_;
  Options options_;
};

// True if the segment from `from_in_enu` to `to_in_enu` passes through the car's box
// (touching at an endpoint does not count).
bool SegmentHitsCar(const Eigen::Vector3d& from_in_enu, const Eigen::Vector3d& to_in_enu, const CarBox& car);

// Flips each of the 256 bits independently with probability `flip_probability`.
submap::Descriptor FlipDescriptorBits(const submap::Descriptor& descriptor,
                                      double flip_probability,
                                      std::mt19937_64& rng);

}  // namespace semedge::vehicle_sim

#endif  // SEMEDGE_CLIENTS_VEHICLE_SIM_SENSORS_LANDMARK_OBSERVER_H_
