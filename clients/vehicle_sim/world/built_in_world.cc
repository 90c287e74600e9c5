#include "clients/vehicle_sim/world/built_in_world.h"

#include <cmath>
#include <random>

namespace semedge::vehicle_sim {
namespace {

RoadSpec MakeRoad(int64_t from,
                  int64_t to,
                  Polyline2 polyline,
                  RoadClass road_class,
                  int lanes_forward,
                  int lanes_backward) {
  RoadSpec road;
  road.from_node = from;
  road.to_node = to;
  road.polyline_in_enu = std::move(polyline);
  road.road_class = road_class;
  road.lanes_forward = lanes_forward;
  road.lanes_backward = lanes_backward;
  road.lane_width_m = DefaultLaneWidth(road_class);
  road.speed_limit_mps = DefaultSpeedLimit(road_class);
  return road;
}

}  // namespace

absl::Status BuiltInTown::Options::Validate() const {
  if (blocks_x < 3 || blocks_y < 3) return absl::InvalidArgumentError("need blocks_x, blocks_y >= 3");
  if (!(block_size_m >= 60)) return absl::InvalidArgumentError("block_size_m must be >= 60");
  if (!(node_jitter_m >= 0 && node_jitter_m <= 0.05 * block_size_m)) {
    return absl::InvalidArgumentError("node_jitter_m must be in [0, block_size_m / 20]");
  }
  if (!(arterial_amplitude_m >= 0 && arterial_amplitude_m <= 0.5 * block_size_m - 25)) {
    return absl::InvalidArgumentError(
        "arterial_amplitude_m must be in [0, block_size_m / 2 - 25] to keep crossings apart");
  }
  if (!(arterial_wavelength_m > 0)) return absl::InvalidArgumentError("arterial_wavelength_m must be > 0");
  if (!(arterial_overhang_m > 10)) return absl::InvalidArgumentError("arterial_overhang_m must be > 10");
  if (!(roundabout_radius_m >= 10 && roundabout_radius_m <= 0.3 * block_size_m)) {
    return absl::InvalidArgumentError("roundabout_radius_m must be in [10, 0.3 * block_size_m]");
  }
  return builder.Validate();
}

absl::StatusOr<RoadNetworkSpec> BuiltInTown::MakeNetwork(const Options& options, uint64_t seed) {
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> jitter(-options.node_jitter_m, options.node_jitter_m);
  const int nx = options.blocks_x;
  const int ny = options.blocks_y;
  const double b = options.block_size_m;
  const double x0 = -0.5 * nx * b;
  const double y0 = -0.5 * ny * b;
  RoadNetworkSpec spec;
  auto key = [&](int i, int j) { return static_cast<int64_t>(j) * (nx + 1) + i + 1; };
  for (int j = 0; j <= ny; ++j) {
    for (int i = 0; i <= nx; ++i) {
      spec.nodes[key(i, j)] = Eigen::Vector2d(x0 + i * b + jitter(rng), y0 + j * b + jitter(rng));
    }
  }
  // The roundabout replaces the grid node near the north-east.
  const int ri = nx - 1;
  const int rj = ny - 1;
  const Eigen::Vector2d ring_center = spec.nodes[key(ri, rj)];
  const double ring_r = options.roundabout_radius_m;
  const int64_t ring_key0 = 1000000;
  auto attach = [&](int i, int j, const Eigen::Vector2d& toward, int64_t* k, Eigen::Vector2d* p) {
    *k = key(i, j);
    *p = spec.nodes[*k];
    if (!options.roundabout || i != ri || j != rj) return;
    // Arm k of the ring: 0 east, 1 north, 2 west, 3 south.
    const Eigen::Vector2d d = toward - ring_center;
    const int arm = std::abs(d.x()) > std::abs(d.y()) ? (d.x() > 0 ? 0 : 2) : (d.y() > 0 ? 1 : 3);
    *k = ring_key0 + arm;
    *p = ring_center + ring_r * Eigen::Vector2d(std::cos(arm * M_PI / 2), std::sin(arm * M_PI / 2));
  };
  auto add_street = [&](int i0, int j0, int i1, int j1, RoadClass road_class, int lanes) {
    int64_t ka, kb;
    Eigen::Vector2d pa, pb;
    attach(i0, j0, spec.nodes[key(i1, j1)], &ka, &pa);
    attach(i1, j1, spec.nodes[key(i0, j0)], &kb, &pb);
    spec.roads.push_back(MakeRoad(ka, kb, {pa, pb}, road_class, lanes, lanes));
  };
  for (int j = 0; j <= ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      const bool main_street = j == ny / 2;
      add_street(i, j, i + 1, j, main_street ? RoadClass::kSecondary : RoadClass::kResidential,
                 main_street ? 2 : 1);
    }
  }
  for (int i = 0; i <= nx; ++i) {
    for (int j = 0; j < ny; ++j) {
      add_street(i, j, i, j + 1, i == nx / 2 ? RoadClass::kTertiary : RoadClass::kResidential, 1);
    }
  }
  if (options.roundabout) {
    for (int arm = 0; arm < 4; ++arm) {
      spec.nodes[ring_key0 + arm] =
          ring_center + ring_r * Eigen::Vector2d(std::cos(arm * M_PI / 2), std::sin(arm * M_PI / 2));
    }
    for (int arm = 0; arm < 4; ++arm) {
      Polyline2 arc;
      for (int k = 0; k <= 18; ++k) {
        const double a = (arm + k / 18.0) * M_PI / 2;
        arc.push_back(ring_center + ring_r * Eigen::Vector2d(std::cos(a), std::sin(a)));
      }
      RoadSpec ring = MakeRoad(ring_key0 + arm, ring_key0 + (arm + 1) % 4, arc,
                               RoadClass::kTertiary, 1, 0);
      ring.lane_width_m = 5.0;
      spec.roads.push_back(ring);
    }
    spec.nodes.erase(key(ri, rj));
  }
  // Curved arterials through the middle of a block row (and column), so that
  // their crossings stay well away from grid junctions.
  int64_t next_key = 2000000;
  const double amp = options.arterial_amplitude_m;
  const double wave = options.arterial_wavelength_m;
  const double over = options.arterial_overhang_m;
  {
    const double yc = y0 + 1.5 * b;
    Polyline2 line;
    // A sampling step incommensurate with the block size keeps crossings off vertices.
    for (double x = x0 - over; x <= x0 + nx * b + over; x += 4.7) {
      line.emplace_back(x, yc + amp * std::sin(2 * M_PI * x / wave));
    }
    spec.nodes[next_key] = line.front();
    spec.nodes[next_key + 1] = line.back();
    spec.roads.push_back(MakeRoad(next_key, next_key + 1, line, RoadClass::kPrimary, 2, 2));
    next_key += 2;
  }
  if (options.second_arterial) {
    const double xc = x0 + 1.5 * b;
    Polyline2 line;
    for (double y = y0 - over; y <= y0 + ny * b + over; y += 4.7) {
      line.emplace_back(xc + amp * std::sin(2 * M_PI * y / wave + 1.0), y);
    }
    spec.nodes[next_key] = line.front();
    spec.nodes[next_key + 1] = line.back();
    spec.roads.push_back(MakeRoad(next_key, next_key + 1, line, RoadClass::kTrunk, 2, 2));
  }
  SplitAtCrossings(&spec);
  return spec;
}

absl::StatusOr<World> BuiltInTown::Build(const Options& options, uint64_t seed) {
  absl::StatusOr<RoadNetworkSpec> spec = MakeNetwork(options, seed);
  if (!spec.ok()) return spec.status();
  WorldBuilder::Options builder = options.builder;
  const double half_x = 0.5 * options.blocks_x * options.block_size_m + options.arterial_overhang_m;
  const double half_y = 0.5 * options.blocks_y * options.block_size_m + options.arterial_overhang_m;
  builder.terrain.half_extent_m = std::max(half_x, half_y);
  return WorldBuilder::Build(*std::move(spec), EnuFrame(options.origin), builder, seed ^ 0x5eed);
}

absl::StatusOr<World> BuiltInWorld(const BuiltInTown::Options& options, uint64_t seed) {
  return BuiltInTown::Build(options, seed);
}

}  // namespace semedge::vehicle_sim
