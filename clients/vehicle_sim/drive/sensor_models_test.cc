#include "clients/vehicle_sim/drive/sensor_models.h"

#include <cmath>

#include <gtest/gtest.h>

namespace semedge::vehicle_sim {
namespace {

TEST(GpsModel, BiasHasTheConfiguredSigmaAcrossDrives) {
  GpsModel::Options options;
  double sum_sq = 0.0;
  constexpr int kDrives = 2000;
  for (int seed = 0; seed < kDrives; ++seed) {
    GpsModel gps(options, seed);
    sum_sq += gps.bias_m().head<2>().squaredNorm();
  }
  EXPECT_NEAR(std::sqrt(sum_sq / (2 * kDrives)), options.sigma_bias_m, 0.06);
}

TEST(GpsModel, BiasIsCorrelatedOverAMinuteNotOverAnHour) {
  GpsModel::Options options;
  options.sigma_white_m = 0.0;
  double near = 0.0, far = 0.0;
  constexpr int kDrives = 500;
  for (int seed = 0; seed < kDrives; ++seed) {
    GpsModel gps(options, seed);
    const Eigen::Vector3d b0 = gps.Measure(Eigen::Vector3d::Zero(), 0);
    const Eigen::Vector3d b10 = gps.Measure(Eigen::Vector3d::Zero(), int64_t{10} * 1'000'000'000);
    const Eigen::Vector3d b3600 = gps.Measure(Eigen::Vector3d::Zero(), int64_t{3610} * 1'000'000'000);
    near += b0.x() * b10.x();
    far += b10.x() * b3600.x();
  }
  const double variance = options.sigma_bias_m * options.sigma_bias_m;
  // exp(-10 / 60) = 0.85 and exp(-3600 / 60) = 0.
  EXPECT_NEAR(near / kDrives / variance, std::exp(-10.0 / 60.0), 0.12);
  EXPECT_NEAR(far / kDrives / variance, 0.0, 0.12);
}

TEST(OdometryModel, ScalesDistanceAndBiasesYaw) {
  OdometryModel::Options options;
  options.sigma_distance_per_m = 0.0;
  options.sigma_yaw_per_s = 0.0;
  OdometryModel odometry(options, 3);
  const submap::Odometry step = odometry.Measure(10.0, 0.1, 1.0);
  EXPECT_NEAR(step.distance_m, 10.0 * odometry.scale(), 1e-12);
  EXPECT_NEAR(step.yaw_change_rad, 0.1 + odometry.yaw_rate_bias_radps(), 1e-12);
  EXPECT_NE(odometry.scale(), 1.0);
  EXPECT_LT(std::abs(odometry.scale() - 1.0), 0.05);
}

TEST(SensorModels, RejectBadOptions) {
  GpsModel::Options gps;
  gps.correlation_time_s = 0.0;
  EXPECT_FALSE(gps.Validate().ok());
  OdometryModel::Options odometry;
  odometry.sigma_scale = -1.0;
  EXPECT_FALSE(odometry.Validate().ok());
}

}  // namespace
}  // namespace semedge::vehicle_sim
