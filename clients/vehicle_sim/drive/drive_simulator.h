#pragma once

#include <cstdint>
#include <random>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "clients/vehicle_sim/drive/drive_types.h"
#include "clients/vehicle_sim/world/world.h"

namespace semedge::vehicle_sim {

// One simulated drive of the ego vehicle: a random route through the road graph, driven at a
// speed that respects the speed limit and the curvature, with occasional lane changes on
// multi-lane roads and a little lateral wander, among other cars that hide parts of the
// scene (a car ahead in the lane, oncoming traffic, cars parked at the kerb).
//
//   DriveSimulator simulator(DriveSimulator::Options());
//   std::mt19937_64 rng(seed);
//   absl::StatusOr<Drive> drive = simulator.Simulate(world, rng);
//   for (const FrameTruth& frame : drive->frames) ...
struct Drive {
  Route route;
  std::vector<FrameTruth> frames;
  // Distance driven, metres (the route's length).
  double length_m = 0.0;
  // The body's pitch against the road over this drive, nose up, rad
  // (Options::body_pitch_sigma_rad).
  double body_pitch_rad = 0.0;
};

class DriveSimulator {
 public:
  struct Options {
    // Length of the route, metres.
    double length_m = 2000.0;
    // Camera frame rate, Hz.
    double frame_rate_hz = 10.0;
    // Capture time of the first frame, nanoseconds since the Unix epoch.
    int64_t start_stamp_ns = int64_t{1'800'000'000} * 1'000'000'000;
    // Drivers go at this fraction of the speed limit, drawn per drive from [min, max].
    double min_speed_factor = 0.8;
    double max_speed_factor = 1.0;
    // Lowest cruising speed, m/s (also the speed at the start).
    double min_speed_mps = 4.0;
    // Largest lateral acceleration in curves, m/s^2.
    double max_lateral_accel_mps2 = 2.0;
    // Largest longitudinal acceleration and deceleration, m/s^2.
    double max_accel_mps2 = 1.5;
    double max_decel_mps2 = 2.5;
    // Probability of a lane change per lane stretch where one is possible.
    double lane_change_probability = 0.5;
    // Distance over which a lane change happens, metres.
    double lane_change_length_m = 40.0;
    // Standard deviation of the slow lateral wander inside the lane, metres.
    double lateral_wander_m = 0.15;
    // Share of the drive with a car ahead in the lane.
    double lead_car_share = 0.4;
    // Oncoming cars per kilometre on two-way roads.
    double oncoming_cars_per_km = 12.0;
    // Parked cars per kilometre at the kerb of residential and service roads.
    double parked_cars_per_km = 15.0;
    // Other cars farther than this are not reported, metres.
    double other_car_range_m = 70.0;
    // Standard deviation of the body's static pitch against the road, drawn once per drive,
    // rad (nose up positive). A car's load and tyre pressures pitch its body, and the camera
    // with it, by a few mrad against the attitude its extrinsic was calibrated at; the
    // frontend's ground registration takes the road for the plane under the body, so it
    // estimates this per drive (Recorder::Options::estimate_body_pitch). 0 (the default):
    // the body stands as calibrated and nothing is drawn, so that the drive is the same as
    // before the option. Drawn from a generator of its own, so that every other draw of the
    // drive (and of the sensors after it) stays the same.
    double body_pitch_sigma_rad = 0.0;

    absl::Status Validate() const;
  };

  explicit DriveSimulator(const Options& options) : options_(options) {}

  // A drive from a random road lane of `world`. NOT_FOUND when no route of the requested
  // length starts anywhere (a tiny or badly connected world).
  absl::StatusOr<Drive> Simulate(const World& world, std::mt19937_64& rng) const;

 private:
  Options options_;
};

}  // namespace semedge::vehicle_sim
