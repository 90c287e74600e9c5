#include "clients/vehicle_sim/sensors/landmark_observer.h"

#include <algorithm>
#include <bitset>
#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "clients/vehicle_sim/sensors/sensors_test_util.h"

namespace semedge::vehicle_sim {
namespace {

using sensors_test::AlongPolyline;
using sensors_test::CameraLookingAlong;
using sensors_test::CameraOnLane;
using sensors_test::HillyTown;
using sensors_test::LaneNear;
using sensors_test::SmallCalibration;

constexpr double kRadToDeg = 180.0 / M_PI;

LandmarkObserver MakeObserver(const LandmarkObserver::Options& options) {
  absl::StatusOr<LandmarkObserver> observer = LandmarkObserver::Create(HillyTown(), SmallCalibration(), options);
  EXPECT_TRUE(observer.ok()) << observer.status();
  return *std::move(observer);
}

LandmarkObserver::Options ExactOptions() {
  LandmarkObserver::Options options;
  options.keypoint_sigma_px = 0.0;
  options.bit_flip_probability = 0.0;
  options.miss_probability = 0.0;
  return options;
}

int HammingDistance(const submap::Descriptor& a, const submap::Descriptor& b) {
  int bits = 0;
  for (size_t i = 0; i < a.size(); ++i) bits += std::bitset<8>(a[i] ^ b[i]).count();
  return bits;
}

std::vector<int> Ids(const LandmarkSightings& seen) {
  std::vector<int> ids;
  for (const LandmarkSighting& s : seen.sightings) ids.push_back(s.landmark.value);
  return ids;
}

// Poses on the main street, looking along it, turned around, pitched up (facades above
// the camera) and from a crossing street.
std::vector<geo::Rigid3d> TestPoses() {
  const World& world = HillyTown();
  const Lane& main_street = LaneNear(world, {0.0, 0.0}, RoadClass::kSecondary, 60.0);
  const Lane& side_street = LaneNear(world, {-150.0, 100.0}, RoadClass::kResidential, 50.0);
  std::vector<geo::Rigid3d> poses;
  for (double station_m : {5.0, 40.0}) poses.push_back(CameraOnLane(world, main_street, station_m));
  const sensors_test::PolylinePoint at = AlongPolyline(main_street.centerline_in_enu, 20.0);
  Eigen::Vector3d camera_in_enu = at.point_in_enu;
  camera_in_enu.z() = world.GroundHeight(camera_in_enu.head<2>()) + 1.4;
  poses.push_back(CameraLookingAlong(camera_in_enu, at.yaw_rad + M_PI));
  poses.push_back(CameraLookingAlong(camera_in_enu, at.yaw_rad + 0.5 * M_PI, -20.0 / kRadToDeg));
  poses.push_back(CameraOnLane(world, side_street, 10.0));
  return poses;
}

// The documented visibility rules applied to every landmark of the world.
std::vector<int> VisibleByTheRules(const LandmarkObserver& observer,
                                   const geo::Rigid3d& enu_from_camera,
                                   const std::vector<CarBox>& cars) {
  const LandmarkObserver::Options& options = observer.options();
  const geo::Rigid3d camera_from_enu = enu_from_camera.Inverse();
  const Eigen::Vector3d& camera_in_enu = enu_from_camera.translation;
  std::vector<int> ids;
  for (const Landmark& landmark : HillyTown().landmarks()) {
    const Eigen::Vector3d point_in_camera = camera_from_enu * landmark.point_in_enu;
    const Eigen::Vector3d offset_in_enu = landmark.point_in_enu - camera_in_enu;
    const double distance_m = offset_in_enu.norm();
    if (point_in_camera.z() <= 0.0) continue;
    if (!observer.camera().IsInImage(observer.camera().Project(point_in_camera))) continue;
    if (distance_m < options.min_range_m || distance_m > options.max_range_m) continue;
    if (std::acos(point_in_camera.z() / distance_m) * kRadToDeg > options.max_off_axis_deg) continue;
    if (std::abs(std::asin(offset_in_enu.z() / distance_m)) * kRadToDeg > options.max_elevation_deg) continue;
    if (std::any_of(cars.begin(), cars.end(), [&](const CarBox& car) {
          return SegmentHitsCar(camera_in_enu, landmark.point_in_enu, car);
        })) {
      continue;
    }
    ids.push_back(landmark.id.value);
  }
  return ids;
}

TEST(LandmarkObserver, ValidatesOptions) {
  EXPECT_TRUE(LandmarkObserver::Options().Validate().ok());
  auto invalid = [](auto change) {
    LandmarkObserver::Options options;
    change(options);
    return !options.Validate().ok();
  };
  EXPECT_TRUE(invalid([](auto& o) { o.min_range_m = -1.0; }));
  EXPECT_TRUE(invalid([](auto& o) { o.max_range_m = 1.0; }));
  EXPECT_TRUE(invalid([](auto& o) { o.max_off_axis_deg = 90.0; }));
  EXPECT_TRUE(invalid([](auto& o) { o.max_elevation_deg = 0.0; }));
  EXPECT_TRUE(invalid([](auto& o) { o.keypoint_sigma_px = -0.1; }));
  EXPECT_TRUE(invalid([](auto& o) { o.bit_flip_probability = 0.6; }));
  EXPECT_TRUE(invalid([](auto& o) { o.miss_probability = std::nan(""); }));
  LandmarkObserver::Options bad;
  bad.max_range_m = std::nan("");
  EXPECT_FALSE(LandmarkObserver::Create(HillyTown(), SmallCalibration(), bad).ok());
  submap::CameraCalibration no_focal = SmallCalibration();
  no_focal.fx_px = 0.0;
  EXPECT_FALSE(LandmarkObserver::Create(HillyTown(), no_focal, LandmarkObserver::Options()).ok());
}

TEST(LandmarkObserver, WithoutNoiseSeesExactlyWhatTheRulesAllow) {
  // Facades are at most 8 m high and 9 m or more from the lane, so a lower elevation
  // limit than the default is needed to exercise it.
  LandmarkObserver::Options low_elevation = ExactOptions();
  low_elevation.max_elevation_deg = 15.0;
  int total = 0;
  int too_steep = 0;
  for (const LandmarkObserver& observer : {MakeObserver(ExactOptions()), MakeObserver(low_elevation)}) {
    for (const geo::Rigid3d& pose : TestPoses()) {
      std::mt19937_64 rng(3);
      const LandmarkSightings seen = observer.Observe(pose, {}, rng);
      SCOPED_TRACE(seen.BriefReport());
      EXPECT_EQ(Ids(seen), VisibleByTheRules(observer, pose, {}));
      // Every candidate is accounted for.
      EXPECT_EQ(seen.num_candidates, static_cast<int>(seen.sightings.size()) + seen.num_out_of_view +
                                         seen.num_out_of_range + seen.num_too_steep + seen.num_occluded +
                                         seen.num_missed);
      const geo::Rigid3d camera_from_enu = pose.Inverse();
      for (const LandmarkSighting& s : seen.sightings) {
        const Landmark& landmark = HillyTown().landmark(s.landmark);
        const Eigen::Vector3d p = camera_from_enu * landmark.point_in_enu;
        // The keypoint is the pinhole projection, written out.
        EXPECT_NEAR(s.keypoint_px.x(), 400.0 * p.x() / p.z() + 320.0, 1e-9);
        EXPECT_NEAR(s.keypoint_px.y(), 400.0 * p.y() / p.z() + 180.0, 1e-9);
        EXPECT_EQ(s.descriptor, landmark.descriptor);
      }
      // Nothing was random: the rng is untouched.
      EXPECT_EQ(rng(), std::mt19937_64(3)());
      total += static_cast<int>(seen.sightings.size());
      too_steep += seen.num_too_steep;
    }
  }
  EXPECT_GT(total, 100);
  // The camera pitched up sees facades beyond the lower elevation limit.
  EXPECT_GT(too_steep, 0);
}

TEST(LandmarkObserver, NothingBehindTheCameraOrBeyondTheRange) {
  LandmarkObserver::Options options = ExactOptions();
  options.min_range_m = 20.0;
  options.max_range_m = 40.0;
  const LandmarkObserver observer = MakeObserver(options);
  const geo::Rigid3d pose = TestPoses()[0];
  const Eigen::Vector3d forward_in_enu = pose.rotation * Eigen::Vector3d::UnitZ();
  std::mt19937_64 rng(3);
  const LandmarkSightings ahead = observer.Observe(pose, {}, rng);
  EXPECT_GT(ahead.sightings.size(), 5u) << ahead.BriefReport();
  EXPECT_GT(ahead.num_out_of_range, 0) << ahead.BriefReport();
  for (const LandmarkSighting& s : ahead.sightings) {
    const Eigen::Vector3d offset = HillyTown().landmark(s.landmark).point_in_enu - pose.translation;
    EXPECT_GE(offset.norm(), 20.0);
    EXPECT_LE(offset.norm(), 40.0);
    EXPECT_GT(offset.dot(forward_in_enu), 0.0);
  }
  // Turned around, the camera sees other landmarks (the view cones are disjoint).
  const geo::Rigid3d turned(pose.rotation * Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY())),
                            pose.translation);
  const LandmarkSightings behind = observer.Observe(turned, {}, rng);
  EXPECT_GT(behind.sightings.size(), 5u) << behind.BriefReport();
  const std::vector<int> ahead_ids = Ids(ahead);
  for (int id : Ids(behind)) {
    EXPECT_FALSE(std::binary_search(ahead_ids.begin(), ahead_ids.end(), id)) << id;
  }
}

TEST(LandmarkObserver, KeypointsScatterAroundTheExactProjection) {
  const LandmarkObserver::Options options;  // sigma 0.5 px, 10 % bit flips
  const LandmarkObserver noisy = MakeObserver(options);
  const LandmarkObserver exact = MakeObserver(ExactOptions());
  const geo::Rigid3d pose = TestPoses()[0];
  std::mt19937_64 rng(17);
  const LandmarkSightings truth = exact.Observe(pose, {}, rng);
  ASSERT_GT(truth.sightings.size(), 20u);
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  Eigen::Vector2d sum_squares = Eigen::Vector2d::Zero();
  double largest_px = 0.0;
  int n = 0;
  for (int frame = 0; frame < 40; ++frame) {
    const LandmarkSightings seen = noisy.Observe(pose, {}, rng);
    size_t t = 0;
    for (const LandmarkSighting& s : seen.sightings) {
      // Noise may push a keypoint out of the image, but never adds a landmark.
      while (t < truth.sightings.size() && truth.sightings[t].landmark < s.landmark) ++t;
      ASSERT_LT(t, truth.sightings.size());
      ASSERT_EQ(truth.sightings[t].landmark, s.landmark);
      const Eigen::Vector2d residual = s.keypoint_px - truth.sightings[t].keypoint_px;
      sum += residual;
      sum_squares += residual.cwiseProduct(residual);
      largest_px = std::max(largest_px, residual.cwiseAbs().maxCoeff());
      ++n;
    }
  }
  ASSERT_GT(n, 1000);
  const Eigen::Vector2d mean = sum / n;
  const Eigen::Vector2d sigma = (sum_squares / n - mean.cwiseProduct(mean)).cwiseSqrt();
  EXPECT_LT(mean.cwiseAbs().maxCoeff(), 0.05);
  EXPECT_NEAR(sigma.x(), 0.5, 0.03);
  EXPECT_NEAR(sigma.y(), 0.5, 0.03);
  EXPECT_LT(largest_px, 6.0 * 0.5);
}

TEST(LandmarkObserver, FlipsAboutTenPercentOfDescriptorBits) {
  const LandmarkObserver observer = MakeObserver(LandmarkObserver::Options());
  std::mt19937_64 rng(23);
  std::vector<int> flips_per_bit(256, 0);
  std::vector<int> flips_per_sighting;
  for (const geo::Rigid3d& pose : TestPoses()) {
    for (int frame = 0; frame < 10; ++frame) {
      for (const LandmarkSighting& s : observer.Observe(pose, {}, rng).sightings) {
        const submap::Descriptor& original = HillyTown().landmark(s.landmark).descriptor;
        flips_per_sighting.push_back(HammingDistance(original, s.descriptor));
        for (int bit = 0; bit < 256; ++bit) {
          flips_per_bit[bit] += ((original[bit / 8] ^ s.descriptor[bit / 8]) >> (bit % 8)) & 1;
        }
      }
    }
  }
  const int n = static_cast<int>(flips_per_sighting.size());
  ASSERT_GT(n, 1000);
  double mean = 0.0;
  for (int flips : flips_per_sighting) mean += flips;
  mean /= n;
  double variance = 0.0;
  for (int flips : flips_per_sighting) variance += (flips - mean) * (flips - mean);
  variance /= n - 1;
  // Binomial(256, 0.1): mean 25.6, variance 23.0.
  EXPECT_NEAR(mean / 256.0, 0.10, 0.005);
  EXPECT_NEAR(variance, 23.0, 4.0);
  // Every bit position flips at about the same rate (first and last included).
  for (int bit = 0; bit < 256; ++bit) {
    EXPECT_NEAR(static_cast<double>(flips_per_bit[bit]) / n, 0.10, 0.035) << "bit " << bit;
  }
}

TEST(FlipDescriptorBits, HonoursTheProbability) {
  submap::Descriptor descriptor;
  for (int i = 0; i < submap::kDescriptorBytes; ++i) descriptor[i] = static_cast<uint8_t>(37 * i + 5);
  std::mt19937_64 rng(5);
  EXPECT_EQ(FlipDescriptorBits(descriptor, 0.0, rng), descriptor);
  int flipped = 0;
  for (int i = 0; i < 200; ++i) flipped += HammingDistance(FlipDescriptorBits(descriptor, 0.5, rng), descriptor);
  EXPECT_NEAR(flipped / (200.0 * 256.0), 0.5, 0.01);
  // Deterministic per rng state.
  std::mt19937_64 a(8);
  std::mt19937_64 b(8);
  EXPECT_EQ(FlipDescriptorBits(descriptor, 0.1, a), FlipDescriptorBits(descriptor, 0.1, b));
  // Certain flips invert every bit.
  submap::Descriptor inverted;
  for (int i = 0; i < submap::kDescriptorBytes; ++i) inverted[i] = static_cast<uint8_t>(~descriptor[i]);
  EXPECT_EQ(FlipDescriptorBits(descriptor, 1.0, rng), inverted);
}

TEST(LandmarkObserver, SameSeedSameSightings) {
  const LandmarkObserver observer = MakeObserver(LandmarkObserver::Options());
  const geo::Rigid3d pose = TestPoses()[1];
  std::mt19937_64 rng_a(99);
  std::mt19937_64 rng_b(99);
  const LandmarkSightings a = observer.Observe(pose, {}, rng_a);
  const LandmarkSightings b = observer.Observe(pose, {}, rng_b);
  ASSERT_EQ(a.sightings.size(), b.sightings.size());
  EXPECT_TRUE(std::is_sorted(a.sightings.begin(), a.sightings.end(),
                             [](const auto& x, const auto& y) { return x.landmark < y.landmark; }));
  for (size_t i = 0; i < a.sightings.size(); ++i) {
    EXPECT_EQ(a.sightings[i].landmark, b.sightings[i].landmark);
    EXPECT_EQ(a.sightings[i].keypoint_px, b.sightings[i].keypoint_px);
    EXPECT_EQ(a.sightings[i].descriptor, b.sightings[i].descriptor);
  }
  EXPECT_EQ(a.BriefReport(), b.BriefReport());
}

TEST(LandmarkObserver, MissesAtTheConfiguredRate) {
  const geo::Rigid3d pose = TestPoses()[0];
  std::mt19937_64 rng(4);
  const LandmarkSightings all = MakeObserver(ExactOptions()).Observe(pose, {}, rng);
  LandmarkObserver::Options options = ExactOptions();
  options.miss_probability = 1.0;
  const LandmarkSightings none = MakeObserver(options).Observe(pose, {}, rng);
  EXPECT_TRUE(none.sightings.empty());
  EXPECT_EQ(none.num_missed, static_cast<int>(all.sightings.size()));
  options.miss_probability = 0.3;
  const LandmarkObserver some = MakeObserver(options);
  int seen = 0;
  int missed = 0;
  for (int frame = 0; frame < 20; ++frame) {
    const LandmarkSightings s = some.Observe(pose, {}, rng);
    seen += static_cast<int>(s.sightings.size());
    missed += s.num_missed;
  }
  EXPECT_NEAR(static_cast<double>(missed) / (seen + missed), 0.3, 0.05);
}

TEST(LandmarkObserver, CarsHideLandmarksBehindThem) {
  const LandmarkObserver observer = MakeObserver(ExactOptions());
  const geo::Rigid3d pose = TestPoses()[0];
  std::mt19937_64 rng(6);
  const LandmarkSightings clear = observer.Observe(pose, {}, rng);
  // A car on the line of sight to a landmark 15 m or more away, 6 m from the camera.
  const LandmarkSighting* target = nullptr;
  for (const LandmarkSighting& s : clear.sightings) {
    if ((HillyTown().landmark(s.landmark).point_in_enu - pose.translation).norm() > 15.0) {
      target = &s;
      break;
    }
  }
  ASSERT_NE(target, nullptr);
  const Eigen::Vector3d to_target = HillyTown().landmark(target->landmark).point_in_enu - pose.translation;
  CarBox car;
  car.center_in_enu = pose.translation + 6.0 * to_target.normalized();
  car.yaw_rad = 0.3;
  const std::vector<CarBox> cars = {car};
  const LandmarkSightings blocked = observer.Observe(pose, cars, rng);
  const std::vector<int> blocked_ids = Ids(blocked);
  EXPECT_FALSE(std::binary_search(blocked_ids.begin(), blocked_ids.end(), target->landmark.value));
  EXPECT_GT(blocked.num_occluded, 0);
  EXPECT_EQ(blocked.num_occluded + static_cast<int>(blocked.sightings.size()),
            static_cast<int>(clear.sightings.size()));
  EXPECT_EQ(blocked_ids, VisibleByTheRules(observer, pose, cars));
}

TEST(SegmentHitsCar, SlabTestInTheCarFrame) {
  CarBox car;  // 4.5 x 1.8 x 1.5 m
  car.center_in_enu = Eigen::Vector3d(10.0, 20.0, 0.75);
  const Eigen::Vector3d c = car.center_in_enu;
  auto hits = [&](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
    return SegmentHitsCar(c + a, c + b, car);
  };
  EXPECT_TRUE(hits({-10.0, 0.0, 0.0}, {10.0, 0.0, 0.0}));
  EXPECT_TRUE(hits({0.0, -10.0, 0.5}, {0.0, 10.0, 0.5}));
  EXPECT_TRUE(hits({-10.0, -10.0, 5.0}, {10.0, 10.0, -5.0}));
  // Passing beside, above, or stopping short.
  EXPECT_FALSE(hits({-10.0, 1.0, 0.0}, {10.0, 1.0, 0.0}));
  EXPECT_FALSE(hits({-10.0, 0.0, 0.8}, {10.0, 0.0, 0.8}));
  EXPECT_FALSE(hits({-10.0, 0.0, 0.0}, {-2.5, 0.0, 0.0}));
  EXPECT_FALSE(hits({-10.0, -10.0, 0.0}, {-10.0, 10.0, 0.0}));
  // Touching at an endpoint does not count; starting or ending inside does.
  EXPECT_FALSE(hits({-10.0, 0.0, 0.0}, {-2.25, 0.0, 0.0}));
  EXPECT_TRUE(hits({-10.0, 0.0, 0.0}, {-2.0, 0.0, 0.0}));
  EXPECT_TRUE(hits({0.0, 0.0, 0.0}, {0.0, 0.0, 10.0}));
  // The box turns with the car: 1.5 m to the side is clear of a car heading east but
  // inside one heading north.
  EXPECT_FALSE(hits({-10.0, 1.5, 0.0}, {10.0, 1.5, 0.0}));
  car.yaw_rad = 0.5 * M_PI;
  EXPECT_TRUE(hits({-10.0, 1.5, 0.0}, {10.0, 1.5, 0.0}));
  EXPECT_FALSE(hits({1.5, -10.0, 0.0}, {1.5, 10.0, 0.0}));
}

}  // namespace
}  // namespace semedge::vehicle_sim
