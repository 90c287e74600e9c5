#include "clients/vehicle_sim/world/ground_model.h"

#include <algorithm>
#include <cmath>

namespace semedge::vehicle_sim {

absl::Status GroundModel::Options::Validate() const {
  if (!(shoulder_m > 0)) return absl::InvalidArgumentError("ground.shoulder_m must be > 0");
  if (!(junction_ramp_m > 0)) {
    return absl::InvalidArgumentError("ground.junction_ramp_m must be > 0");
  }
  return absl::OkStatus();
}

GroundModel::GroundModel(Terrain terrain, std::vector<RoadProfile> roads, const Options& options)
    : terrain_(std::move(terrain)), roads_(std::move(roads)), options_(options) {
  for (const RoadProfile& road : roads_) {
    max_reach_m_ = std::max(max_reach_m_, road.half_width_m + options_.shoulder_m);
  }
  segment_index_ = GridIndex(std::max(32.0, 2.0 * max_reach_m_));
  for (size_t r = 0; r < roads_.size(); ++r) {
    const Polyline2& points = roads_[r].reference.points();
    const double reach_m = roads_[r].half_width_m + options_.shoulder_m;
    for (int i = 0; i + 1 < static_cast<int>(points.size()); ++i) {
      const Eigen::Vector2d box_min = points[i].cwiseMin(points[i + 1]).array() - reach_m;
      const Eigen::Vector2d box_max = points[i].cwiseMax(points[i + 1]).array() + reach_m;
      segment_index_.InsertBox(static_cast<int>(segment_items_.size()), box_min, box_max);
      segment_items_.emplace_back(static_cast<int>(r), i);
    }
  }
}

double GroundModel::CrossfallOffset(const RoadProfile& road, double t_m) const {
  const double h = road.half_width_m;
  const double t = std::clamp(t_m, -h, h);
  switch (road.profile) {
    case CrossfallProfile::kCrown:
      return -road.crossfall * std::abs(t);
    case CrossfallProfile::kFallsRight:
      return -road.crossfall * (h - t);
    case CrossfallProfile::kFallsLeft:
      return -road.crossfall * (h + t);
  }
  return 0.0;
}

void GroundModel::Influences(const Eigen::Vector2d& xy_in_enu, std::vector<Influence>* out) const {
  out->clear();
  const std::vector<int>& items = segment_index_.QueryCell(xy_in_enu);
  // Nearest segment per road among the candidates.
  struct Best {
    int road;
    ReferenceLine::Projection projection;
  };
  std::vector<Best> best;
  for (int item : items) {
    const auto [road, segment] = segment_items_[item];
    const RoadProfile& profile = roads_[road];
    ReferenceLine::Projection proj = profile.reference.ProjectOnSegment(segment, xy_in_enu);
    if (proj.distance_m >= profile.half_width_m + options_.shoulder_m) continue;
    auto it = std::find_if(best.begin(), best.end(), [road = road](const Best& b) {
      return b.road == road;
    });
    if (it == best.end()) {
      best.push_back({road, proj});
    } else if (proj.distance_m < it->projection.distance_m) {
      it->projection = proj;
    }
  }
  for (const Best& b : best) {
    const RoadProfile& profile = roads_[b.road];
    const double d = b.projection.distance_m;
    double weight =
        d <= profile.half_width_m ? 1.0 : 1.0 - (d - profile.half_width_m) / options_.shoulder_m;
    // Fade by station, so that the correction stays bilinear in (s, t) and a
    // mesh aligned with the road reproduces it closely.
    const double from_end_m[2] = {b.projection.s_m, profile.reference.length_m() - b.projection.s_m};
    for (int k = 0; k < 2; ++k) {
      const RoadProfile::JunctionEnd& end = profile.ends[k];
      if (!end.present) continue;
      weight *= std::clamp((from_end_m[k] - end.radius_m) / options_.junction_ramp_m, 0.0, 1.0);
    }
    if (weight <= 0) continue;
    const double correction_m = terrain_.Height(b.projection.point) - terrain_.Height(xy_in_enu) +
                                CrossfallOffset(profile, b.projection.t_m);
    out->push_back({b.road, weight, correction_m});
  }
}

double GroundModel::Height(const Eigen::Vector2d& xy_in_enu) const {
  std::vector<Influence> influences;
  Influences(xy_in_enu, &influences);
  double weight_sum = 0.0;
  double correction_sum = 0.0;
  for (const Influence& influence : influences) {
    weight_sum += influence.weight;
    correction_sum += influence.weight * influence.correction_m;
  }
  return terrain_.Height(xy_in_enu) + correction_sum / std::max(1.0, weight_sum);
}

Eigen::Vector3d GroundModel::Normal(const Eigen::Vector2d& xy_in_enu) const {
  constexpr double kStepM = 0.025;
  const double dzdx = (Height(xy_in_enu + Eigen::Vector2d(kStepM, 0)) -
                       Height(xy_in_enu - Eigen::Vector2d(kStepM, 0))) /
                      (2 * kStepM);
  const double dzdy = (Height(xy_in_enu + Eigen::Vector2d(0, kStepM)) -
                       Height(xy_in_enu - Eigen::Vector2d(0, kStepM))) /
                      (2 * kStepM);
  return Eigen::Vector3d(-dzdx, -dzdy, 1.0).normalized();
}

double GroundModel::RoadProfileHeight(int road, const Eigen::Vector2d& xy_in_enu) const {
  const RoadProfile& profile = roads_[road];
  const ReferenceLine::Projection proj = profile.reference.Project(xy_in_enu);
  return terrain_.Height(proj.point) + CrossfallOffset(profile, proj.t_m);
}

std::vector<int> GroundModel::InfluencingRoads(const Eigen::Vector2d& xy_in_enu) const {
  std::vector<Influence> influences;
  Influences(xy_in_enu, &influences);
  std::vector<int> roads;
  for (const Influence& influence : influences) roads.push_back(influence.road);
  return roads;
}

}  // namespace semedge::vehicle_sim
