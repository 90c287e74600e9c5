#include "clients/vehicle_sim/world/grid_index.h"

#include <algorithm>
#include <cmath>

namespace semedge::vehicle_sim {

int64_t GridIndex::Cell(double v) const {
  return static_cast<int64_t>(std::floor(v / cell_size_m_));
}

void GridIndex::InsertBox(int item, const Eigen::Vector2d& box_min, const Eigen::Vector2d& box_max) {
  for (int64_t cx = Cell(box_min.x()); cx <= Cell(box_max.x()); ++cx) {
    for (int64_t cy = Cell(box_min.y()); cy <= Cell(box_max.y()); ++cy) {
      std::vector<int>& bucket = cells_[Key(cx, cy)];
      if (bucket.empty() || bucket.back() != item) bucket.push_back(item);
    }
  }
}

void GridIndex::InsertSegment(int item, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  InsertBox(item, a.cwiseMin(b), a.cwiseMax(b));
}

std::vector<int> GridIndex::QueryBox(const Eigen::Vector2d& box_min,
                                     const Eigen::Vector2d& box_max) const {
  std::vector<int> items;
  for (int64_t cx = Cell(box_min.x()); cx <= Cell(box_max.x()); ++cx) {
    for (int64_t cy = Cell(box_min.y()); cy <= Cell(box_max.y()); ++cy) {
      const auto it = cells_.find(Key(cx, cy));
      if (it != cells_.end()) items.insert(items.end(), it->second.begin(), it->second.end());
    }
  }
  std::sort(items.begin(), items.end());
  items.erase(std::unique(items.begin(), items.end()), items.end());
  return items;
}

const std::vector<int>& GridIndex::QueryCell(const Eigen::Vector2d& point) const {
  const auto it = cells_.find(Key(Cell(point.x()), Cell(point.y())));
  return it == cells_.end() ? empty_ : it->second;
}

}  // namespace semedge::vehicle_sim
