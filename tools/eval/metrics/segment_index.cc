#include "tools/eval/metrics/segment_index.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

namespace semedge::eval {
namespace {

int64_t CellOf(double coordinate_m, double cell_size_m) {
  return static_cast<int64_t>(std::floor(coordinate_m / cell_size_m));
}

}  // namespace

SegmentIndex::SegmentIndex(std::vector<Segment> segments, int num_classes, double cell_size_m)
    : cell_size_m_(cell_size_m), cells_(static_cast<size_t>(std::max(num_classes, 0))) {
  segments_.reserve(segments.size());
  for (Segment& segment : segments) {
    if (segment.class_id < 0 || segment.class_id >= num_classes) continue;
    if ((segment.b_m.head<2>() - segment.a_m.head<2>()).squaredNorm() <= 0.0) continue;
    segments_.push_back(std::move(segment));
  }

  // (class, cell, segment) triples sorted by class and cell, then one range per cell.
  struct Entry {
    int class_id;
    uint64_t key;
    uint32_t segment;
  };
  std::vector<Entry> entries;
  entries.reserve(segments_.size() * 2);
  for (size_t i = 0; i < segments_.size(); ++i) {
    const Segment& segment = segments_[i];
    const Eigen::Vector2d lo = segment.a_m.head<2>().cwiseMin(segment.b_m.head<2>());
    const Eigen::Vector2d hi = segment.a_m.head<2>().cwiseMax(segment.b_m.head<2>());
    for (int64_t ix = CellOf(lo.x(), cell_size_m_); ix <= CellOf(hi.x(), cell_size_m_); ++ix) {
      for (int64_t iy = CellOf(lo.y(), cell_size_m_); iy <= CellOf(hi.y(), cell_size_m_);
           ++iy) {
        entries.push_back({segment.class_id, CellKey(ix, iy), static_cast<uint32_t>(i)});
      }
    }
  }
  std::sort(entries.begin(), entries.end(), [](const Entry& x, const Entry& y) {
    return x.class_id != y.class_id ? x.class_id < y.class_id : x.key < y.key;
  });
  entries_.reserve(entries.size());
  for (size_t i = 0; i < entries.size();) {
    size_t j = i;
    Range range;
    range.begin = static_cast<uint32_t>(entries_.size());
    while (j < entries.size() && entries[j].class_id == entries[i].class_id &&
           entries[j].key == entries[i].key) {
      entries_.push_back(entries[j].segment);
      ++j;
    }
    range.end = static_cast<uint32_t>(entries_.size());
    cells_[static_cast<size_t>(entries[i].class_id)].emplace(entries[i].key, range);
    i = j;
  }
}

SegmentIndex::Nearest SegmentIndex::FindNearest(const Eigen::Vector3d& point_m,
                                                int class_id,
                                                double max_distance_m) const {
  Nearest nearest;
  if (class_id < 0 || static_cast<size_t>(class_id) >= cells_.size()) return nearest;
  if (!point_m.allFinite() || !(max_distance_m >= 0.0)) return nearest;
  const auto& cells = cells_[static_cast<size_t>(class_id)];
  if (cells.empty()) return nearest;

  // Plain scalars in the inner loop: it runs for every sample, and unoptimized (Debug) Eigen
  // expressions would make it tens of times slower.
  const double px = point_m.x();
  const double py = point_m.y();
  double best_squared = max_distance_m * max_distance_m;
  double best_t = 0.0;
  const int64_t ix0 = CellOf(px - max_distance_m, cell_size_m_);
  const int64_t ix1 = CellOf(px + max_distance_m, cell_size_m_);
  const int64_t iy0 = CellOf(py - max_distance_m, cell_size_m_);
  const int64_t iy1 = CellOf(py + max_distance_m, cell_size_m_);
  for (int64_t ix = ix0; ix <= ix1; ++ix) {
    for (int64_t iy = iy0; iy <= iy1; ++iy) {
      const auto it = cells.find(CellKey(ix, iy));
      if (it == cells.end()) continue;
      for (uint32_t e = it->second.begin; e < it->second.end; ++e) {
        const uint32_t s = entries_[e];
        const Segment& segment = segments_[s];
        const double ax = segment.a_m.x();
        const double ay = segment.a_m.y();
        const double dx = segment.b_m.x() - ax;
        const double dy = segment.b_m.y() - ay;
        const double t =
            std::clamp(((px - ax) * dx + (py - ay) * dy) / (dx * dx + dy * dy), 0.0, 1.0);
        const double ex = ax + t * dx - px;
        const double ey = ay + t * dy - py;
        const double squared = ex * ex + ey * ey;
        if (squared <= best_squared && (!nearest.found || squared < best_squared ||
                                        static_cast<int64_t>(s) < nearest.segment)) {
          best_squared = squared;
          best_t = t;
          nearest.found = true;
          nearest.segment = s;
        }
      }
    }
  }
  if (nearest.found) {
    const Segment& segment = segments_[static_cast<size_t>(nearest.segment)];
    const Eigen::Vector2d d = segment.b_m.head<2>() - segment.a_m.head<2>();
    nearest.horizontal_m = std::sqrt(best_squared);
    nearest.foot_m = segment.a_m + best_t * (segment.b_m - segment.a_m);
    nearest.normal = Eigen::Vector2d(-d.y(), d.x()).normalized();
  }
  return nearest;
}

std::vector<SegmentIndex::Segment> SegmentsOfEdges(const std::vector<Edge>& edges,
                                                   const std::vector<int>& class_of_edge,
                                                   double max_length_m) {
  std::vector<SegmentIndex::Segment> segments;
  for (size_t i = 0; i < edges.size() && i < class_of_edge.size(); ++i) {
    const Edge& edge = edges[i];
    const size_t n = edge.points.size();
    if (n < 2) continue;
    const size_t num_segments = edge.closed ? n : n - 1;
    for (size_t j = 0; j < num_segments; ++j) {
      const Eigen::Vector3d& a = edge.points[j];
      const Eigen::Vector3d& b = edge.points[(j + 1) % n];
      const double length_m = (b - a).norm();
      const int pieces =
          std::max(1, static_cast<int>(std::ceil(length_m / std::max(max_length_m, 1e-3))));
      for (int k = 0; k < pieces; ++k) {
        const double t0 = static_cast<double>(k) / pieces;
        const double t1 = static_cast<double>(k + 1) / pieces;
        segments.push_back({a + t0 * (b - a), a + t1 * (b - a), class_of_edge[i]});
      }
    }
  }
  return segments;
}

}  // namespace semedge::eval
