#pragma once

#include <cstddef>
#include <cstdint>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "tools/eval/metrics/cell_key_hash.h"
#include "tools/eval/metrics/edge.h"

namespace semedge::eval {

// Nearest-segment queries in the horizontal plane, per class, over a uniform grid. Each
// segment is registered in every cell its bounding box touches; long segments should be split
// first (SegmentsOfEdges does) so that a segment touches a handful of cells. A query scans the
// cells within its search radius, so a radius of about one cell costs 4 to 9 cell look-ups:
// 100 km of edges answer a million queries in well under a second.
//
//   SegmentIndex index(SegmentsOfEdges(edges, class_of_edge, 2.0), num_classes, 2.0);
//   SegmentIndex::Nearest nearest = index.FindNearest(point_m, class_id, 2.0);
//   if (nearest.found) ... nearest.horizontal_m ...
class SegmentIndex {
 public:
  struct Segment {
    Eigen::Vector3d a_m = Eigen::Vector3d::Zero();
    Eigen::Vector3d b_m = Eigen::Vector3d::Zero();
    int class_id = 0;
  };

  struct Nearest {
    bool found = false;
    // Horizontal distance from the query to the nearest point, metres.
    double horizontal_m = 0.0;
    // The nearest point on the segment (z interpolated along it).
    Eigen::Vector3d foot_m = Eigen::Vector3d::Zero();
    // Unit horizontal normal of the segment (left of a -> b).
    Eigen::Vector2d normal = Eigen::Vector2d::Zero();
    int64_t segment = -1;
  };

  // Segments of zero horizontal length are dropped (they cannot be a nearest edge that a
  // longer neighbour would not also be). class_id must lie in [0, num_classes).
  SegmentIndex(std::vector<Segment> segments, int num_classes, double cell_size_m);

  // The nearest segment of `class_id` within `max_distance_m` horizontally (inclusive), or
  // found = false.
  Nearest FindNearest(const Eigen::Vector3d& point_m, int class_id, double max_distance_m) const;

  size_t size() const { return segments_.size(); }
  const std::vector<Segment>& segments() const { return segments_; }
  double cell_size_m() const { return cell_size_m_; }

 private:
  struct Range {
    uint32_t begin = 0;
    uint32_t end = 0;
  };

  std::vector<Segment> segments_;
  double cell_size_m_;
  // Per class: cell key -> range of entries_.
  std::vector<std::unordered_map<uint64_t, Range, CellKeyHash>> cells_;
  std::vector<uint32_t> entries_;
};

// The segments of the edges (closed ones with their closing segment), each split into equal
// pieces no longer than max_length_m. class_of_edge[i] is the class id of edges[i].
std::vector<SegmentIndex::Segment> SegmentsOfEdges(const std::vector<Edge>& edges,
                                                   const std::vector<int>& class_of_edge,
                                                   double max_length_m);

}  // namespace semedge::eval
