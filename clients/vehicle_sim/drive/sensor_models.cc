#include "clients/vehicle_sim/drive/sensor_models.h"

#include <cmath>

namespace semedge::vehicle_sim {

absl::Status GpsModel::Options::Validate() const {
  if (!(sigma_bias_m >= 0.0) || !(sigma_white_m >= 0.0) || !(vertical_factor > 0.0)) {
    return absl::InvalidArgumentError("gps: sigmas must be non-negative");
  }
  if (!(correlation_time_s > 0.0)) return absl::InvalidArgumentError("gps: correlation_time_s must be positive");
  return absl::OkStatus();
}

GpsModel::GpsModel(const Options& options, uint64_t seed) : options_(options), rng_(seed) {
  std::normal_distribution<double> normal(0.0, 1.0);
  // The bias starts in its stationary distribution.
  bias_m_ = Eigen::Vector3d(normal(rng_), normal(rng_), options_.vertical_factor * normal(rng_)) * options_.sigma_bias_m;
}

Eigen::Vector3d GpsModel::Measure(const Eigen::Vector3d& true_position_in_enu, int64_t stamp_ns) {
  std::normal_distribution<double> normal(0.0, 1.0);
  if (last_stamp_ns_ >= 0 && stamp_ns > last_stamp_ns_) {
    const double dt_s = (stamp_ns - last_stamp_ns_) * 1e-9;
    const double keep = std::exp(-dt_s / options_.correlation_time_s);
    const double drive = std::sqrt(1.0 - keep * keep) * options_.sigma_bias_m;
    bias_m_ = keep * bias_m_ +
              drive * Eigen::Vector3d(normal(rng_), normal(rng_), options_.vertical_factor * normal(rng_));
  }
  last_stamp_ns_ = stamp_ns;
  const Eigen::Vector3d white =
      options_.sigma_white_m * Eigen::Vector3d(normal(rng_), normal(rng_), options_.vertical_factor * normal(rng_));
  return true_position_in_enu + bias_m_ + white;
}

Eigen::Vector3d GpsModel::ReportedSigma() const {
  const double horizontal = std::hypot(options_.sigma_bias_m, options_.sigma_white_m);
  return Eigen::Vector3d(horizontal, horizontal, options_.vertical_factor * horizontal);
}

absl::Status OdometryModel::Options::Validate() const {
  if (!(sigma_scale >= 0.0) || !(sigma_yaw_rate_bias_radps >= 0.0) || !(sigma_distance_per_m >= 0.0) ||
      !(sigma_yaw_per_s >= 0.0)) {
    return absl::InvalidArgumentError("odometry: sigmas must be non-negative");
  }
  return absl::OkStatus();
}

OdometryModel::OdometryModel(const Options& options, uint64_t seed) : options_(options), rng_(seed) {
  std::normal_distribution<double> normal(0.0, 1.0);
  scale_ = 1.0 + options_.sigma_scale * normal(rng_);
  yaw_rate_bias_radps_ = options_.sigma_yaw_rate_bias_radps * normal(rng_);
}

submap::Odometry OdometryModel::Measure(double distance_m, double yaw_change_rad, double dt_s) {
  std::normal_distribution<double> normal(0.0, 1.0);
  submap::Odometry odometry;
  odometry.distance_m =
      std::max(0.0, scale_ * distance_m + options_.sigma_distance_per_m * std::sqrt(std::max(distance_m, 0.0)) * normal(rng_));
  odometry.yaw_change_rad =
      yaw_change_rad + yaw_rate_bias_radps_ * dt_s + options_.sigma_yaw_per_s * std::sqrt(std::max(dt_s, 0.0)) * normal(rng_);
  return odometry;
}

}  // namespace semedge::vehicle_sim
