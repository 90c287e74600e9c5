#include "clients/vehicle_sim/world/terrain.h"

#include <cmath>
#include <random>

namespace semedge::vehicle_sim {

absl::Status Terrain::Options::Validate() const {
  if (!(half_extent_m > 0)) return absl::InvalidArgumentError("half_extent_m must be > 0");
  if (num_hills < 0) return absl::InvalidArgumentError("num_hills must be >= 0");
  if (!(max_hill_amplitude_m >= 0)) {
    return absl::InvalidArgumentError("max_hill_amplitude_m must be >= 0");
  }
  if (!(min_hill_sigma_m > 0) || !(max_hill_sigma_m >= min_hill_sigma_m)) {
    return absl::InvalidArgumentError("need 0 < min_hill_sigma_m <= max_hill_sigma_m");
  }
  if (!(std::abs(grade) < 0.2)) return absl::InvalidArgumentError("|grade| must be < 0.2");
  return absl::OkStatus();
}

absl::StatusOr<Terrain> Terrain::Create(const Options& options, uint64_t seed) {
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  Terrain terrain;
  const double grade_dir_rad = 2.0 * M_PI * unit(rng);
  terrain.grade_ = options.grade * Eigen::Vector2d(std::cos(grade_dir_rad), std::sin(grade_dir_rad));
  for (int i = 0; i < options.num_hills; ++i) {
    Hill hill;
    hill.center_in_enu = Eigen::Vector2d((2 * unit(rng) - 1) * options.half_extent_m,
                                         (2 * unit(rng) - 1) * options.half_extent_m);
    hill.amplitude_m = (2 * unit(rng) - 1) * options.max_hill_amplitude_m;
    hill.sigma_m = options.min_hill_sigma_m +
                   unit(rng) * (options.max_hill_sigma_m - options.min_hill_sigma_m);
    terrain.hills_.push_back(hill);
  }
  return terrain;
}

double Terrain::Height(const Eigen::Vector2d& xy_in_enu) const {
  double z_m = grade_.dot(xy_in_enu);
  for (const Hill& hill : hills_) {
    const double r2 = (xy_in_enu - hill.center_in_enu).squaredNorm();
    z_m += hill.amplitude_m * std::exp(-0.5 * r2 / (hill.sigma_m * hill.sigma_m));
  }
  return z_m;
}

Eigen::Vector2d Terrain::Gradient(const Eigen::Vector2d& xy_in_enu) const {
  Eigen::Vector2d gradient = grade_;
  for (const Hill& hill : hills_) {
    const Eigen::Vector2d d = xy_in_enu - hill.center_in_enu;
    const double s2 = hill.sigma_m * hill.sigma_m;
    gradient -= hill.amplitude_m * std::exp(-0.5 * d.squaredNorm() / s2) / s2 * d;
  }
  return gradient;
}

}  // namespace semedge::vehicle_sim
