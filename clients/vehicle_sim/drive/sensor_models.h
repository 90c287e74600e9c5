#pragma once

#include <cstdint>
#include <random>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "clients/vehicle_sim/drive/drive_types.h"
#include "common/submap/submap.h"

namespace semedge::vehicle_sim {

// Consumer GPS (DESIGN.md): per axis a slowly varying bias (first-order Gauss-Markov with a
// correlation time near a minute) plus white noise. The bias dominates: averaging many fixes
// of one drive does not remove it, averaging independent drives does.
//
//   GpsModel gps(GpsModel::Options(), rng_seed);
//   Eigen::Vector3d fix_in_enu = gps.Measure(true_position_in_enu, stamp_ns);
class GpsModel {
 public:
  struct Options {
    // Per-axis standard deviation of the horizontal bias, metres.
    double sigma_bias_m = 1.5;
    // Vertical bias relative to the horizontal one.
    double vertical_factor = 2.0;
    // Correlation time of the bias, seconds.
    double correlation_time_s = 60.0;
    // Per-axis white noise on top, metres (horizontal; vertical scaled alike).
    double sigma_white_m = 0.3;

    absl::Status Validate() const;
  };

  GpsModel(const Options& options, uint64_t seed);

  // A fix of the true antenna position at time `stamp_ns` (calls in increasing time).
  Eigen::Vector3d Measure(const Eigen::Vector3d& true_position_in_enu, int64_t stamp_ns);
  // The standard deviations a receiver would report (east, north, up).
  Eigen::Vector3d ReportedSigma() const;
  const Eigen::Vector3d& bias_m() const { return bias_m_; }

 private:
  Options options_;
  std::mt19937_64 rng_;
  Eigen::Vector3d bias_m_;
  int64_t last_stamp_ns_ = -1;
};

// Wheel odometry with a scale error of the wheel radius and a yaw-rate bias, both fixed per
// drive, plus white noise per step.
//
//   OdometryModel odometry(OdometryModel::Options(), seed);
//   submap::Odometry step = odometry.Measure(distance_m, yaw_change_rad, dt_s);
class OdometryModel {
 public:
  struct Options {
    // Standard deviation of the per-drive distance scale error (0.005 = 0.5 %).
    double sigma_scale = 0.005;
    // Standard deviation of the per-drive yaw-rate bias, rad/s.
    double sigma_yaw_rate_bias_radps = 0.002;
    // White noise per metre travelled, metres.
    double sigma_distance_per_m = 0.002;
    // White noise of the yaw change per second, radians.
    double sigma_yaw_per_s = 0.001;

    absl::Status Validate() const;
  };

  OdometryModel(const Options& options, uint64_t seed);

  // A measurement of a step of `distance_m` and `yaw_change_rad` that took `dt_s`.
  submap::Odometry Measure(double distance_m, double yaw_change_rad, double dt_s);
  double scale() const { return scale_; }
  double yaw_rate_bias_radps() const { return yaw_rate_bias_radps_; }

 private:
  Options options_;
  std::mt19937_64 rng_;
  double scale_;
  double yaw_rate_bias_radps_;
};

}  // namespace semedge::vehicle_sim
