#pragma once

#include <array>
#include <cstdint>
#include <string_view>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "tools/eval/metrics/cell_key_hash.h"

namespace semedge::eval {

// The area over which edges are evaluated: "the area seen by at least one keyframe". A raster
// of square cells in the local frame (x east, y north, metres); a point is covered when the
// cell that holds it is. A cell is set when its centre lies inside a disk or polygon, so the
// border is exact to within half a cell diagonal (0.35 m with the default 0.5 m cells). Stored
// sparsely in blocks of 64 x 64 cells: 100 km of road with a 40 m footprint radius takes a
// few MB.
//
//   absl::StatusOr<Coverage> seen = Coverage::FromDisks(keyframe_positions_xy, 40.0);
//   if (seen.ok() && seen->Contains({12.0, -3.5})) ...
class Coverage {
 public:
  static constexpr double kDefaultCellSizeM = 0.5;
  // The largest raster a polygon may produce, cells; beyond it RESOURCE_EXHAUSTED.
  static constexpr int64_t kMaxPolygonCells = int64_t{1} << 30;

  // No mask: every point is covered.
  static Coverage Everywhere();
  // Nothing covered yet; fill with AddDisks / AddPolygon. INVALID_ARGUMENT unless
  // 0.01 <= cell_size_m <= 1000.
  static absl::StatusOr<Coverage> Empty(double cell_size_m = kDefaultCellSizeM);
  // The union of disks, e.g. the ground footprints of keyframe views.
  static absl::StatusOr<Coverage> FromDisks(const std::vector<Eigen::Vector2d>& centres_m,
                                            double radius_m,
                                            double cell_size_m = kDefaultCellSizeM);
  // The union of simple polygons, each a ring of at least 3 vertices (implicitly closed;
  // holes are not supported).
  static absl::StatusOr<Coverage> FromPolygons(
      const std::vector<std::vector<Eigen::Vector2d>>& rings_m,
      double cell_size_m = kDefaultCellSizeM);

  // INVALID_ARGUMENT for non-finite input or 0 < radius_m <= 10 km violated. The cell that
  // holds a centre is always set, so a disk smaller than a cell still counts.
  absl::Status AddDisks(const std::vector<Eigen::Vector2d>& centres_m, double radius_m);
  absl::Status AddPolygon(const std::vector<Eigen::Vector2d>& ring_m);

  bool Contains(const Eigen::Vector2d& point_m) const;

  bool everywhere() const { return everywhere_; }
  double cell_size_m() const { return cell_size_m_; }
  int64_t NumCells() const;
  // Covered area, m^2 (infinity for Everywhere()).
  double AreaM2() const;

 private:
  using Block = std::array<uint64_t, 64>;  // one 64-bit word per row of 64 cells

  Coverage() = default;
  absl::Status AddNamedPolygon(const std::vector<Eigen::Vector2d>& ring_m, std::string_view name);
  // Sets cells ix0..ix1 (inclusive) of row iy.
  void SetSpan(int64_t iy, int64_t ix0, int64_t ix1);

  bool everywhere_ = false;
  double cell_size_m_ = kDefaultCellSizeM;
  std::unordered_map<uint64_t, Block, CellKeyHash> blocks_;
};

}  // namespace semedge::eval
