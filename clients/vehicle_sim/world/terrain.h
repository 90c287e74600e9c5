// A smooth synthetic height field: a constant grade plus a few Gaussian hills.
// It is the ground away from roads; road surfaces follow it along their
// reference lines (see GroundModel).
//
// Example:
//   Terrain::Options options;
//   options.num_hills = 4;
//   absl::StatusOr<Terrain> terrain = Terrain::Create(options, /*seed=*/7);
//   double z_m = terrain->Height({120.0, -40.0});

#ifndef SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_TERRAIN_H_
#define SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_TERRAIN_H_

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace semedge::vehicle_sim {

class Terrain {
 public:
  struct Options {
    // Hill centres are drawn uniformly within this half-extent around the origin, m.
    double half_extent_m = 800.0;
    // Number of Gaussian hills (or hollows).
    int num_hills = 4;
    // Hill amplitudes are drawn in [-max, max], m.
    double max_hill_amplitude_m = 8.0;
    // Hill standard deviations are drawn in [min, max], m.
    double min_hill_sigma_m = 150.0;
    double max_hill_sigma_m = 300.0;
    // Magnitude of the constant background grade (0.01 = 1 %), direction random.
    double grade = 0.01;

    absl::Status Validate() const;
  };

  struct Hill {
    Eigen::Vector2d center_in_enu = Eigen::Vector2d::Zero();
    double amplitude_m = 0.0;
    double sigma_m = 100.0;
  };

  static absl::StatusOr<Terrain> Create(const Options& options, uint64_t seed);
  // A flat terrain at z = 0.
  Terrain() = default;

  double Height(const Eigen::Vector2d& xy_in_enu) const;
  Eigen::Vector2d Gradient(const Eigen::Vector2d& xy_in_enu) const;
  const std::vector<Hill>& hills() const { return hills_; }

 private:
  Eigen::Vector2d grade_ = Eigen::Vector2d::Zero();
  std::vector<Hill> hills_;
};

}  // namespace semedge::vehicle_sim

#endif  // SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_TERRAIN_H_
