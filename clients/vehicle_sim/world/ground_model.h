// The exact ground surface of the world: z(x, y) everywhere.
//
// Away from roads the ground is the terrain. A road's surface follows the
// terrain along its reference line and is straight across it with the road's
// crossfall (relative to the horizontal), so its cross-section does not tilt
// with the hillside. Beside the pavement a shoulder blends linearly back to the
// terrain; inside and next to junction areas the crossfall fades out over a
// ramp (by station along the road) so that all roads meeting there share one
// surface. Where several roads
// influence a point their corrections are averaged by weight, which keeps the
// surface continuous.
//
// Example:
//   GroundModel ground(terrain, {profile_a, profile_b}, GroundModel::Options());
//   double z_m = ground.Height({10.0, 3.5});
//   Eigen::Vector3d up = ground.Normal({10.0, 3.5});

#ifndef SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_GROUND_MODEL_H_
#define SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_GROUND_MODEL_H_

#include <array>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "clients/vehicle_sim/world/geometry.h"
#include "clients/vehicle_sim/world/grid_index.h"
#include "clients/vehicle_sim/world/terrain.h"
#include "clients/vehicle_sim/world/world_types.h"

namespace semedge::vehicle_sim {

class GroundModel {
 public:
  struct Options {
    // Width beside the pavement over which the road surface blends into the terrain, m.
    double shoulder_m = 2.0;
    // Length beyond a junction area over which the crossfall fades in, m.
    double junction_ramp_m = 8.0;

    absl::Status Validate() const;
  };

  // What the ground model needs to know about one road.
  struct RoadProfile {
    ReferenceLine reference;
    double half_width_m = 1.5;
    double crossfall = 0.02;
    CrossfallProfile profile = CrossfallProfile::kCrown;
    // Junction areas at the road's start and end (none at dead ends).
    struct JunctionEnd {
      bool present = false;
      // Distance along the reference line from that end to the junction area's edge, m.
      double radius_m = 0.0;
    };
    std::array<JunctionEnd, 2> ends;
  };

  GroundModel() = default;
  GroundModel(Terrain terrain, std::vector<RoadProfile> roads, const Options& options);

  // Ground height at a horizontal position, m.
  double Height(const Eigen::Vector2d& xy_in_enu) const;
  double TerrainHeight(const Eigen::Vector2d& xy_in_enu) const { return terrain_.Height(xy_in_enu); }
  // Unit upward normal (central differences over 5 cm).
  Eigen::Vector3d Normal(const Eigen::Vector2d& xy_in_enu) const;
  // Height of road `road` alone at a point, ignoring junction fades and other
  // roads: terrain at the nearest reference point plus the crossfall offset.
  double RoadProfileHeight(int road, const Eigen::Vector2d& xy_in_enu) const;
  // Roads whose surface correction reaches `xy_in_enu` (weight > 0).
  std::vector<int> InfluencingRoads(const Eigen::Vector2d& xy_in_enu) const;
  const Terrain& terrain() const { return terrain_; }
  const Options& options() const { return options_; }
  const std::vector<RoadProfile>& roads() const { return roads_; }

 private:
  struct Influence {
    int road = -1;
    double weight = 0.0;
    double correction_m = 0.0;
  };
  void Influences(const Eigen::Vector2d& xy_in_enu, std::vector<Influence>* out) const;
  double CrossfallOffset(const RoadProfile& road, double t_m) const;

  Terrain terrain_;
  std::vector<RoadProfile> roads_;
  Options options_;
  // Item i of the index is segment_items_[i] = (road index, segment index).
  std::vector<std::pair<int, int>> segment_items_;
  GridIndex segment_index_{32.0};
  double max_reach_m_ = 0.0;
};

}  // namespace semedge::vehicle_sim

#endif  // SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_GROUND_MODEL_H_
