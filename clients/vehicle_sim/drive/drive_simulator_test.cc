#include "clients/vehicle_sim/drive/drive_simulator.h"

#include <gtest/gtest.h>

#include "clients/vehicle_sim/world/built_in_world.h"

namespace semedge::vehicle_sim {
namespace {

const World& Town() {
  static const World* world = new World(*BuiltInWorld(BuiltInTown::Options(), 7));
  return *world;
}

Drive Simulate(uint64_t seed, double length_m = 1500.0, double body_pitch_sigma_rad = 0.0) {
  DriveSimulator::Options options;
  options.length_m = length_m;
  options.body_pitch_sigma_rad = body_pitch_sigma_rad;
  std::mt19937_64 rng(seed);
  absl::StatusOr<Drive> drive = DriveSimulator(options).Simulate(Town(), rng);
  EXPECT_TRUE(drive.ok()) << drive.status();
  return drive.ok() ? *drive : Drive();
}

TEST(DriveSimulator, IsDeterministicPerSeedAndDiffersAcrossSeeds) {
  const Drive a = Simulate(3);
  const Drive b = Simulate(3);
  const Drive c = Simulate(4);
  ASSERT_EQ(a.frames.size(), b.frames.size());
  for (size_t i = 0; i < a.frames.size(); ++i) {
    EXPECT_EQ(a.frames[i].enu_from_vehicle.translation, b.frames[i].enu_from_vehicle.translation);
  }
  EXPECT_NE(a.frames.back().enu_from_vehicle.translation, c.frames.back().enu_from_vehicle.translation);
}

TEST(DriveSimulator, DrivesTheRouteOnTheGroundAtSaneSpeeds) {
  const Drive drive = Simulate(5);
  ASSERT_GT(drive.frames.size(), 100u);
  EXPECT_NEAR(drive.length_m, 1500.0, 2.0);  // horizontal length of a 3D route
  double driven_m = 0.0;
  for (size_t i = 0; i < drive.frames.size(); ++i) {
    const FrameTruth& frame = drive.frames[i];
    const Eigen::Vector3d& p = frame.enu_from_vehicle.translation;
    // Standing on the ground, on (or within a lane change of) the road.
    EXPECT_NEAR(p.z(), Town().GroundHeight(p.head<2>()), 1e-9);
    EXPECT_TRUE(Town().IsOnRoad(p.head<2>(), 1.0)) << "frame " << i << " at " << p.transpose();
    EXPECT_GT(frame.speed_mps, 1.0);
    EXPECT_LT(frame.speed_mps, 30.0);
    // Upright: the vehicle's z axis stays within a few degrees of up.
    EXPECT_GT((frame.enu_from_vehicle.rotation * Eigen::Vector3d::UnitZ()).z(), std::cos(0.1));
    if (i > 0) {
      EXPECT_EQ(frame.stamp_ns - drive.frames[i - 1].stamp_ns, 100'000'000);
      driven_m += (p - drive.frames[i - 1].enu_from_vehicle.translation).norm();
      // Heading points along the motion.
      const Eigen::Vector3d step = p - drive.frames[i - 1].enu_from_vehicle.translation;
      EXPECT_GT(step.normalized().dot(frame.enu_from_vehicle.rotation * Eigen::Vector3d::UnitX()), 0.95);
    }
  }
  EXPECT_NEAR(driven_m, 1500.0, 40.0);
}

TEST(DriveSimulator, PitchesTheBodyAgainstTheRoadAndChangesNothingElse) {
  const Drive level = Simulate(5, 600.0);
  EXPECT_EQ(level.body_pitch_rad, 0.0);
  // Seeds 5 and 6 draw pitches of both signs (checked below), each within 4 sigma.
  std::vector<double> pitches;
  for (const uint64_t seed : {5, 6}) {
    const Drive plain = Simulate(seed, 600.0);
    const Drive pitched = Simulate(seed, 600.0, 0.003);
    SCOPED_TRACE(seed);
    EXPECT_NE(pitched.body_pitch_rad, 0.0);
    EXPECT_LT(std::abs(pitched.body_pitch_rad), 4 * 0.003);
    pitches.push_back(pitched.body_pitch_rad);
    ASSERT_EQ(plain.frames.size(), pitched.frames.size());
    // The same rng draws as without the option: the same route, positions and other cars.
    EXPECT_EQ(plain.route.lanes.size(), pitched.route.lanes.size());
    for (size_t i = 0; i < plain.frames.size(); ++i) {
      const geo::Rigid3d& a = plain.frames[i].enu_from_vehicle;
      const geo::Rigid3d& b = pitched.frames[i].enu_from_vehicle;
      ASSERT_EQ(a.translation, b.translation) << "frame " << i;
      ASSERT_EQ(plain.frames[i].other_cars.size(), pitched.frames[i].other_cars.size());
      // The body turned about its own y axis by the drive's pitch: the nose up where it is positive.
      const Eigen::AngleAxisd turn(a.rotation.conjugate() * b.rotation);
      EXPECT_NEAR(turn.angle(), std::abs(pitched.body_pitch_rad), 1e-9) << "frame " << i;
      EXPECT_NEAR(std::abs(turn.axis().y()), 1.0, 1e-6) << "frame " << i;
      const double nose_rise = (b.rotation * Eigen::Vector3d::UnitX()).z() - (a.rotation * Eigen::Vector3d::UnitX()).z();
      EXPECT_GT(nose_rise * pitched.body_pitch_rad, 0.0) << "frame " << i;
    }
  }
  EXPECT_LT(pitches[0] * pitches[1], 0.0) << pitches[0] << " " << pitches[1];
}

TEST(DriveSimulator, RespectsTheLateralAccelerationLimit) {
  const Drive drive = Simulate(6);
  for (size_t i = 1; i + 1 < drive.frames.size(); ++i) {
    const FrameTruth& frame = drive.frames[i];
    // v * yaw rate is the lateral acceleration; allow for the discrete derivative.
    EXPECT_LT(std::abs(frame.speed_mps * frame.yaw_rate_radps), 3.0) << "frame " << i;
  }
}

TEST(DriveSimulator, HasOtherCarsThatCanOcclude) {
  size_t frames_with_cars = 0;
  const Drive drive = Simulate(8, 2000.0);
  for (const FrameTruth& frame : drive.frames) {
    if (!frame.other_cars.empty()) ++frames_with_cars;
    for (const CarBox& car : frame.other_cars) {
      EXPECT_LT((car.center_in_enu - frame.enu_from_vehicle.translation).norm(), 80.0);
    }
  }
  EXPECT_GT(frames_with_cars, drive.frames.size() / 5);
}

TEST(DriveSimulator, RejectsBadOptions) {
  DriveSimulator::Options options;
  options.frame_rate_hz = 0.0;
  std::mt19937_64 rng(1);
  EXPECT_EQ(DriveSimulator(options).Simulate(Town(), rng).status().code(), absl::StatusCode::kInvalidArgument);
  for (const double sigma : {-0.001, 0.06, std::nan("")}) {
    DriveSimulator::Options pitched;
    pitched.body_pitch_sigma_rad = sigma;
    const absl::Status status = DriveSimulator(pitched).Simulate(Town(), rng).status();
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << sigma;
    EXPECT_NE(status.message().find("body_pitch_sigma_rad"), std::string::npos) << status;
  }
}

}  // namespace
}  // namespace semedge::vehicle_sim
