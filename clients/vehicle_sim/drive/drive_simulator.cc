#include "clients/vehicle_sim/drive/drive_simulator.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "absl/strings/str_cat.h"

namespace semedge::vehicle_sim {
namespace {

// Stations along a polyline, for interpolation by arc length.
class PathSampler {
 public:
  explicit PathSampler(const Polyline3& path) : path_(path) {
    stations_m_.push_back(0.0);
    for (size_t i = 1; i < path_.size(); ++i) {
      stations_m_.push_back(stations_m_.back() + (path_[i] - path_[i - 1]).head<2>().norm());
    }
  }
  double length_m() const { return stations_m_.back(); }

  // Point and unit horizontal tangent at station s.
  void At(double s_m, Eigen::Vector2d* point, Eigen::Vector2d* tangent) const {
    s_m = std::clamp(s_m, 0.0, length_m());
    const size_t i = std::min<size_t>(
        std::upper_bound(stations_m_.begin(), stations_m_.end(), s_m) - stations_m_.begin(), stations_m_.size() - 1);
    const size_t a = i - 1;
    const double segment_m = stations_m_[i] - stations_m_[a];
    const double f = segment_m > 0 ? (s_m - stations_m_[a]) / segment_m : 0.0;
    *point = path_[a].head<2>() + f * (path_[i] - path_[a]).head<2>();
    const Eigen::Vector2d d = (path_[i] - path_[a]).head<2>();
    *tangent = d.norm() > 1e-9 ? d.normalized() : Eigen::Vector2d::UnitX();
  }

 private:
  const Polyline3& path_;
  std::vector<double> stations_m_;
};

// Smooth step from 0 to 1 over [0, 1].
double SmoothStep(double x) {
  x = std::clamp(x, 0.0, 1.0);
  return x * x * (3.0 - 2.0 * x);
}

// A pose standing on the ground at `xy` facing `tangent`, tilted with the surface.
geo::Rigid3d PoseOnGround(const World& world, const Eigen::Vector2d& xy, const Eigen::Vector2d& tangent) {
  const Eigen::Vector3d up = world.GroundNormal(xy).normalized();
  Eigen::Vector3d forward(tangent.x(), tangent.y(), 0.0);
  forward = (forward - forward.dot(up) * up).normalized();
  const Eigen::Vector3d left = up.cross(forward);
  Eigen::Matrix3d rotation;
  rotation.col(0) = forward;
  rotation.col(1) = left;
  rotation.col(2) = up;
  return geo::Rigid3d(Eigen::Quaterniond(rotation).normalized(),
                      Eigen::Vector3d(xy.x(), xy.y(), world.GroundHeight(xy)));
}

CarBox CarOnGround(const World& world, const Eigen::Vector2d& xy, const Eigen::Vector2d& tangent) {
  CarBox car;
  car.yaw_rad = std::atan2(tangent.y(), tangent.x());
  car.center_in_enu = Eigen::Vector3d(xy.x(), xy.y(), world.GroundHeight(xy) + 0.5 * car.size_m.z());
  return car;
}

// True where the route turns back onto the road it came from (dead-end U-turns, whose
// tight connectors leave the paved surface).
bool HasUTurn(const World& world, const Route& route) {
  const Lane* previous = nullptr;
  for (LaneId id : route.lanes) {
    const Lane& lane = world.lane(id);
    if (!lane.road.valid()) continue;
    if (previous != nullptr && previous->road == lane.road && previous->forward != lane.forward) return true;
    previous = &lane;
  }
  return false;
}

struct LaneSpan {
  double start_m;
  double end_m;
  const Lane* lane;
};

}  // namespace

absl::Status DriveSimulator::Options::Validate() const {
  if (!(length_m > 10.0)) return absl::InvalidArgumentError("length_m: must exceed 10");
  if (!(frame_rate_hz > 0.0 && frame_rate_hz <= 100.0)) {
    return absl::InvalidArgumentError("frame_rate_hz: must be in (0, 100]");
  }
  if (!(min_speed_factor > 0.0 && min_speed_factor <= max_speed_factor)) {
    return absl::InvalidArgumentError("min_speed_factor: must be in (0, max_speed_factor]");
  }
  if (!(min_speed_mps > 0.0)) return absl::InvalidArgumentError("min_speed_mps: must be positive");
  if (!(max_lateral_accel_mps2 > 0.0 && max_accel_mps2 > 0.0 && max_decel_mps2 > 0.0)) {
    return absl::InvalidArgumentError("accelerations must be positive");
  }
  if (!(lane_change_length_m > 5.0)) return absl::InvalidArgumentError("lane_change_length_m: must exceed 5");
  if (!(body_pitch_sigma_rad >= 0.0 && body_pitch_sigma_rad <= 0.05)) {
    return absl::InvalidArgumentError("body_pitch_sigma_rad: must be in [0, 0.05]");
  }
  return absl::OkStatus();
}

absl::StatusOr<Drive> DriveSimulator::Simulate(const World& world, std::mt19937_64& rng) const {
  if (absl::Status valid = options_.Validate(); !valid.ok()) return valid;
  std::uniform_real_distribution<double> unit(0.0, 1.0);

  // A route from a random road lane; some lanes lead into dead ends, so try several.
  std::vector<LaneId> starts;
  for (const Lane& lane : world.lanes()) {
    if (lane.road.valid() && lane.length_m > 20.0) starts.push_back(lane.id);
  }
  if (starts.empty()) return absl::NotFoundError("world: no road lane to start a drive on");
  Drive drive;
  absl::Status last_error = absl::NotFoundError("no route");
  for (int attempt = 0; attempt < 64; ++attempt) {
    const LaneId start = starts[std::uniform_int_distribution<size_t>(0, starts.size() - 1)(rng)];
    absl::StatusOr<Route> route = world.RandomRoute(start, options_.length_m, rng);
    if (route.ok() && HasUTurn(world, *route)) {
      last_error = absl::NotFoundError("every route turned back at a dead end");
      continue;
    }
    if (route.ok()) {
      drive.route = std::move(*route);
      break;
    }
    last_error = route.status();
  }
  if (drive.route.lanes.empty()) {
    return absl::NotFoundError(absl::StrCat("no route of ", options_.length_m, " m: ", last_error.message()));
  }
  const PathSampler path(drive.route.path_in_enu);
  drive.length_m = path.length_m();

  // Where each lane of the route lies along it.
  std::vector<LaneSpan> spans;
  double station_m = 0.0;
  for (LaneId id : drive.route.lanes) {
    const Lane& lane = world.lane(id);
    spans.push_back({station_m, std::min(station_m + lane.length_m, drive.length_m), &lane});
    station_m += lane.length_m;
  }

  // Lateral offset profile: lane changes (out and back within one road lane) plus wander.
  constexpr double kStepM = 0.5;
  const int samples = static_cast<int>(std::ceil(drive.length_m / kStepM)) + 1;
  std::vector<double> offset_m(samples, 0.0);
  const double change_m = options_.lane_change_length_m;
  for (const LaneSpan& span : spans) {
    const Lane& lane = *span.lane;
    if (!lane.road.valid()) continue;
    const Road& road = world.road(lane.road);
    const int same_direction = lane.forward ? road.lanes_forward : road.lanes_backward;
    const bool has_left = lane.index_from_right + 1 < same_direction;
    const bool has_right = lane.index_from_right > 0;
    const double usable_m = span.end_m - span.start_m - 2 * change_m - 40.0;
    if ((!has_left && !has_right) || usable_m < 40.0 || unit(rng) >= options_.lane_change_probability) continue;
    const double side = has_left && (!has_right || unit(rng) < 0.5) ? 1.0 : -1.0;
    const double begin_m = span.start_m + 20.0 + unit(rng) * 0.3 * usable_m;
    // Back again before the lane ends.
    const double room_m = span.end_m - 20.0 - change_m - (begin_m + change_m);
    const double back_m = begin_m + change_m + std::max(0.0, unit(rng) * room_m);
    for (int i = 0; i < samples; ++i) {
      const double s = i * kStepM;
      const double out = SmoothStep((s - begin_m) / change_m);
      const double in = SmoothStep((s - back_m) / change_m);
      offset_m[i] += side * lane.width_m * (out - in);
    }
  }
  // Wander: a driver's slow weave inside the lane, smooth as steering is: a few sinusoids of
  // wavelengths between 40 and 160 m with random phases, together of standard deviation
  // lateral_wander_m (their curvature stays below 0.004 1/m at the default).
  constexpr int kWanderWaves = 3;
  double wavelength_m[kWanderWaves];
  double phase_rad[kWanderWaves];
  for (int k = 0; k < kWanderWaves; ++k) {
    wavelength_m[k] = 40.0 * std::pow(4.0, unit(rng));
    phase_rad[k] = 2.0 * M_PI * unit(rng);
  }
  const double amplitude_m = options_.lateral_wander_m * std::sqrt(2.0 / kWanderWaves);
  for (int i = 0; i < samples; ++i) {
    for (int k = 0; k < kWanderWaves; ++k) {
      offset_m[i] += amplitude_m * std::sin(2.0 * M_PI * i * kStepM / wavelength_m[k] + phase_rad[k]);
    }
  }
  auto offset_at = [&](double s_m) {
    const double x = std::clamp(s_m / kStepM, 0.0, static_cast<double>(samples - 1));
    const int i = std::min(static_cast<int>(x), samples - 2);
    return offset_m[i] + (x - i) * (offset_m[i + 1] - offset_m[i]);
  };
  // The driven curve is the route shifted by the lateral offset; the heading is its
  // direction over a car's wheelbase, so that kinks of the route are driven smoothly.
  auto driven_at = [&](double at_m) {
    Eigen::Vector2d center, tangent;
    path.At(at_m, &center, &tangent);
    return Eigen::Vector2d(center + offset_at(at_m) * Eigen::Vector2d(-tangent.y(), tangent.x()));
  };
  constexpr double kWheelbaseM = 3.0;
  auto heading_at = [&](double at_m) {
    const Eigen::Vector2d d = driven_at(at_m + 0.5 * kWheelbaseM) - driven_at(at_m - 0.5 * kWheelbaseM);
    return Eigen::Vector2d(d.norm() > 1e-6 ? d.normalized() : Eigen::Vector2d::UnitX());
  };
  auto lane_at = [&](double s_m) -> const Lane& {
    for (const LaneSpan& span : spans) {
      if (s_m < span.end_m) return *span.lane;
    }
    return *spans.back().lane;
  };

  // Speed profile: limit and curvature, then acceleration limits both ways.
  const double speed_factor =
      options_.min_speed_factor + unit(rng) * (options_.max_speed_factor - options_.min_speed_factor);
  std::vector<double> curvature_per_m(samples);
  for (int i = 0; i < samples; ++i) {
    const double s = i * kStepM;
    const Eigen::Vector2d a = heading_at(s - 0.5 * kStepM);
    const Eigen::Vector2d b = heading_at(s + 0.5 * kStepM);
    curvature_per_m[i] = std::abs(std::atan2(a.x() * b.y() - a.y() * b.x(), a.dot(b))) / kStepM;
  }
  std::vector<double> speed_mps(samples);
  for (int i = 0; i < samples; ++i) {
    const double s = i * kStepM;
    // The sharpest bend within a few metres sets the speed here.
    double curvature = 0.0;
    for (int j = std::max(0, i - 6); j <= std::min(samples - 1, i + 6); ++j) {
      curvature = std::max(curvature, curvature_per_m[j]);
    }
    const double curve_limit = std::sqrt(options_.max_lateral_accel_mps2 / std::max(curvature, 1e-6));
    // Crawl through the tightest bends rather than exceed the lateral acceleration.
    speed_mps[i] = std::min(std::max(options_.min_speed_mps, speed_factor * lane_at(s).speed_limit_mps),
                            std::max(curve_limit, 1.5));
  }
  speed_mps[0] = options_.min_speed_mps;
  for (int i = 1; i < samples; ++i) {
    speed_mps[i] = std::min(speed_mps[i], std::sqrt(speed_mps[i - 1] * speed_mps[i - 1] + 2 * options_.max_accel_mps2 * kStepM));
  }
  for (int i = samples - 2; i >= 0; --i) {
    speed_mps[i] = std::min(speed_mps[i], std::sqrt(speed_mps[i + 1] * speed_mps[i + 1] + 2 * options_.max_decel_mps2 * kStepM));
  }
  auto speed_at = [&](double s_m) {
    const double x = std::clamp(s_m / kStepM, 0.0, static_cast<double>(samples - 1));
    const int i = std::min(static_cast<int>(x), samples - 2);
    return speed_mps[i] + (x - i) * (speed_mps[i + 1] - speed_mps[i]);
  };

  // Other cars, as stations along the route with their own motion.
  struct Oncoming {
    double station_m;  // where it is at t = 0
    double speed_mps;
  };
  std::vector<Oncoming> oncoming;
  std::vector<double> parked_m;
  for (double s = 0.0; s < drive.length_m; s += 10.0) {
    const Lane& lane = lane_at(s);
    if (!lane.road.valid()) continue;
    const Road& road = world.road(lane.road);
    const bool two_way = road.lanes_forward > 0 && road.lanes_backward > 0;
    if (two_way && unit(rng) < options_.oncoming_cars_per_km * 0.01) {
      // Placed so that it meets the ego vehicle around station s.
      oncoming.push_back({s, 0.9 * road.speed_limit_mps});
    }
    if ((road.road_class == RoadClass::kResidential || road.road_class == RoadClass::kService) &&
        lane.index_from_right == 0 && unit(rng) < options_.parked_cars_per_km * 0.01) {
      parked_m.push_back(s + 10.0 * unit(rng));
    }
  }
  // Lead car: present over random stretches, at a slowly varying gap.
  std::vector<std::pair<double, double>> lead_stretches;
  for (double s = 0.0; s < drive.length_m;) {
    const double stretch_m = 100.0 + 300.0 * unit(rng);
    if (unit(rng) < options_.lead_car_share) lead_stretches.emplace_back(s, s + stretch_m);
    s += stretch_m;
  }

  if (options_.body_pitch_sigma_rad > 0.0) {
    // A copy of the generator, reseeded, so that `rng` goes on as without the option.
    std::mt19937_64 body_rng = rng;
    body_rng.seed(body_rng() ^ 0x9e3779b97f4a7c15ULL);
    drive.body_pitch_rad = options_.body_pitch_sigma_rad * std::normal_distribution<double>(0.0, 1.0)(body_rng);
  }
  // Nose up is a negative turn about the vehicle's y axis (left).
  const Eigen::Quaterniond body_from_road(Eigen::AngleAxisd(-drive.body_pitch_rad, Eigen::Vector3d::UnitY()));

  // Time stepping.
  const double dt_s = 1.0 / options_.frame_rate_hz;
  double s_m = 0.0;
  double previous_yaw = 0.0;
  double gap_phase = 2 * M_PI * unit(rng);
  for (int64_t frame = 0; s_m < drive.length_m; ++frame) {
    FrameTruth truth;
    truth.stamp_ns = options_.start_stamp_ns + static_cast<int64_t>(std::llround(frame * dt_s * 1e9));
    const Eigen::Vector2d xy = driven_at(s_m);
    const Eigen::Vector2d heading = heading_at(s_m);
    truth.enu_from_vehicle = PoseOnGround(world, xy, heading);
    if (drive.body_pitch_rad != 0.0) {
      truth.enu_from_vehicle.rotation = (truth.enu_from_vehicle.rotation * body_from_road).normalized();
    }
    truth.speed_mps = speed_at(s_m);
    const double yaw = std::atan2(heading.y(), heading.x());
    truth.yaw_rate_radps = frame == 0 ? 0.0 : std::remainder(yaw - previous_yaw, 2 * M_PI) / dt_s;
    previous_yaw = yaw;

    const double t_s = frame * dt_s;
    const double range_m = options_.other_car_range_m;
    for (const auto& [from_m, to_m] : lead_stretches) {
      if (s_m < from_m || s_m > to_m) continue;
      const double gap_m = 25.0 + 12.0 * std::sin(gap_phase + 0.05 * t_s);
      const double lead_m = s_m + gap_m;
      if (lead_m >= drive.length_m) continue;
      Eigen::Vector2d p, t;
      path.At(lead_m, &p, &t);
      truth.other_cars.push_back(CarOnGround(world, p + offset_at(lead_m) * Eigen::Vector2d(-t.y(), t.x()), t));
    }
    for (const Oncoming& car : oncoming) {
      // It drives the route backwards: at time t it is at station_m - speed * (t - t_meet).
      const double t_meet = car.station_m / std::max(truth.speed_mps, 1.0);
      const double at_m = car.station_m - car.speed_mps * (t_s - t_meet);
      if (at_m < 0 || at_m > drive.length_m || std::abs(at_m - s_m) > range_m) continue;
      Eigen::Vector2d p, t;
      path.At(at_m, &p, &t);
      const Lane& lane = lane_at(at_m);
      const Eigen::Vector2d l(-t.y(), t.x());
      truth.other_cars.push_back(CarOnGround(world, p + (lane.width_m * (lane.index_from_right + 1)) * l, -t));
    }
    for (double at_m : parked_m) {
      if (std::abs(at_m - s_m) > range_m || at_m > drive.length_m) continue;
      Eigen::Vector2d p, t;
      path.At(at_m, &p, &t);
      const Lane& lane = lane_at(at_m);
      // At the kerb, half a car's width inside the road edge.
      const Eigen::Vector2d l(-t.y(), t.x());
      truth.other_cars.push_back(CarOnGround(world, p - (0.5 * lane.width_m - 0.2) * l, t));
    }
    drive.frames.push_back(std::move(truth));
    s_m += speed_at(s_m) * dt_s;
  }
  return drive;
}

}  // namespace semedge::vehicle_sim
