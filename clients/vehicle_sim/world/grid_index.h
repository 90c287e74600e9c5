// A uniform 2D bucket grid mapping cells to item indices, for neighbourhood
// queries in the world (markings, landmarks, surface triangles, road segments).
//
// Example:
//   GridIndex index(/*cell_size_m=*/20.0);
//   index.InsertBox(7, box_min, box_max);
//   std::vector<int> ids = index.QueryBox(p - r, p + r);  // includes 7 if near

#ifndef SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_GRID_INDEX_H_
#define SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_GRID_INDEX_H_

#include <cstdint>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

namespace semedge::vehicle_sim {

class GridIndex {
 public:
  explicit GridIndex(double cell_size_m = 20.0) : cell_size_m_(cell_size_m) {}

  double cell_size_m() const { return cell_size_m_; }
  // Adds `item` to every cell overlapped by the box.
  void InsertBox(int item, const Eigen::Vector2d& box_min, const Eigen::Vector2d& box_max);
  void InsertSegment(int item, const Eigen::Vector2d& a, const Eigen::Vector2d& b);
  // Items in the cells overlapped by the box, sorted, without duplicates.
  std::vector<int> QueryBox(const Eigen::Vector2d& box_min, const Eigen::Vector2d& box_max) const;
  // Items registered in the single cell holding `point`.
  const std::vector<int>& QueryCell(const Eigen::Vector2d& point) const;

 private:
  int64_t Key(int64_t cx, int64_t cy) const { return (cx << 32) ^ (cy & 0xffffffff); }
  int64_t Cell(double v) const;

  double cell_size_m_;
  std::unordered_map<int64_t, std::vector<int>> cells_;
  std::vector<int> empty_;
};

}  // namespace semedge::vehicle_sim

#endif  // SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_GRID_INDEX_H_
