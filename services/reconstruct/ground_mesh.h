#pragma once

// The ground surface of a tile (../shared/DESIGN.md "Reconstruct", step 1): a triangle mesh
// through the ground points under the keyframes, widened sideways to the road width along the
// road's crossfall, Delaunay-triangulated in the horizontal plane. It answers z(x, y), the
// normal, and where a viewing ray meets the ground.
//
// Crossfall: at each ground point, a least-squares line z = a + b * t across the road (t the
// lateral offset, positive to the vehicle's left) through the ground points of all traces
// within a station slab and a lateral window, with the vehicle's roll as a prior on b; where
// only one trace passes, the roll alone sets the slope. Each point is then extended sideways
// along its slope, but only as far as it stays the nearest trace (so a crowned road gets the
// slope of each side up to the crown, where the two sides meet). Where the sample knows the
// crown (GroundSample::crown_left_m) and its slope rises towards it, the extension beyond the
// crown falls with the mirrored slope.
//
//   std::vector<GroundSample> samples = ...;  // GroundSampleFromPose() per keyframe
//   absl::StatusOr<GroundMesh> mesh = GroundMesh::Build(samples, GroundMesh::Options());
//   std::optional<double> z = mesh->Height({x, y});
//   std::optional<GroundMesh::Hit> hit = mesh->IntersectRay(camera_centre, ray);

#include <array>
#include <cstdint>
#include <optional>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/geo/rigid3.h"

namespace semedge::reconstruct {

// One ground point under a keyframe.
struct GroundSample {
  // On the road surface below the camera, tile frame, m.
  Eigen::Vector3d point_in_tile = Eigen::Vector3d::Zero();
  // The vehicle's forward and up axes in the tile frame (unit).
  Eigen::Vector3d forward_in_tile = Eigen::Vector3d::UnitX();
  Eigen::Vector3d up_in_tile = Eigen::Vector3d::UnitZ();
  // Samples of one drive (submap) share a trace id; the crossfall fit wants several traces.
  int trace = 0;
  // Lateral offset of the road's crown from the sample, positive to the vehicle's left, m;
  // unset where unknown. A two-way road is highest on its centre line and falls towards both
  // edges; a single trace on one side only sees the slope of its own half, so beyond the
  // crown its extension falls again (mirrored slope) instead of rising on.
  std::optional<double> crown_left_m;
};

// The camera centre minus the calibrated camera height along the vehicle's up axis.
GroundSample GroundSampleFromPose(const geo::Rigid3d& tile_from_vehicle,
                                  const geo::Rigid3d& camera_from_vehicle,
                                  double camera_height_m,
                                  int trace);

class GroundMesh {
 public:
  struct Options {
    // Ground points are extended sideways up to this far from their trace, m.
    double extend_m = 8.0;
    // Spacing of the extension points, m.
    double extend_step_m = 0.5;
    // Half-length along the road of the slab used for a crossfall fit, m.
    double station_half_length_m = 3.0;
    // Half-width across the road of the points used for a crossfall fit, m.
    double lateral_window_m = 2.5;
    // Weight of the roll-derived slope in the crossfall fit, as a squared lateral spread, m^2
    // (the fit trusts other traces once they spread over more than about its root).
    double roll_prior_m2 = 1.0;
    // Triangles with an edge longer than this (horizontal) are dropped, m.
    double max_edge_m = 15.0;
    // Cell of the triangle lookup grid, m.
    double index_cell_m = 1.0;

    absl::Status Validate() const;
  };

  struct Hit {
    Eigen::Vector3d point_in_tile = Eigen::Vector3d::Zero();
    Eigen::Vector3d normal_in_tile = Eigen::Vector3d::UnitZ();
    // Distance along the (unit) ray, m.
    double distance_m = 0.0;
  };

  // INVALID_ARGUMENT for bad options or fewer than 2 samples; FAILED_PRECONDITION when no
  // triangle is left.
  static absl::StatusOr<GroundMesh> Build(const std::vector<GroundSample>& samples,
                                          const Options& options);

  // Height of the mesh at a horizontal position; nullopt off the mesh.
  std::optional<double> Height(const Eigen::Vector2d& xy_in_tile) const;
  // Upward unit normal of the triangle under the position; nullopt off the mesh.
  std::optional<Eigen::Vector3d> Normal(const Eigen::Vector2d& xy_in_tile) const;
  // The plane z = c0 + c1 * x + c2 * y of the triangle under the position.
  std::optional<Eigen::Vector3d> PlaneAt(const Eigen::Vector2d& xy_in_tile) const;
  // First intersection of the ray origin + s * direction (s > 0) with the mesh, found by
  // walking from the plane under the origin to the triangle that holds the intersection;
  // nullopt if the ray leaves the mesh or does not descend.
  std::optional<Hit> IntersectRay(const Eigen::Vector3d& origin_in_tile,
                                  const Eigen::Vector3d& direction_in_tile) const;

  int num_vertices() const { return static_cast<int>(vertices_.size()); }
  int num_triangles() const { return static_cast<int>(triangles_.size()); }
  const std::vector<Eigen::Vector3d>& vertices() const { return vertices_; }

 private:
  struct Triangle {
    std::array<int, 3> v;
    // z = plane[0] + plane[1] * x + plane[2] * y.
    Eigen::Vector3d plane;
  };

  GroundMesh() = default;
  // The triangle whose horizontal projection holds the point, or -1.
  int Locate(const Eigen::Vector2d& xy) const;
  // Whether triangle t's horizontal projection holds the point (its edges included).
  bool Contains(int t, const Eigen::Vector2d& xy) const;
  int64_t CellKey(int64_t ix, int64_t iy) const { return (ix << 32) ^ (iy & 0xffffffff); }

  Options options_;
  std::vector<Eigen::Vector3d> vertices_;
  std::vector<Triangle> triangles_;
  std::unordered_map<int64_t, std::vector<int>> cells_;
};

}  // namespace semedge::reconstruct
