// Douglas-Peucker simplification of polylines (image contours, paper IV.A; map edges): keeps the
// fewest of the input points such that no dropped point lies farther than epsilon from
// the simplified polyline. Points are floating point; the kept points are input points.
//
// Example:
//   std::vector<Eigen::Vector2d> simple = SimplifyPolyline(points_px, /*epsilon_px=*/0.7);
//   std::vector<Eigen::Vector2d> simple_ring = SimplifyRing(ring_px, 0.7);

#ifndef SEMEDGE_COMMON_GEO_DOUGLAS_PEUCKER_H_
#define SEMEDGE_COMMON_GEO_DOUGLAS_PEUCKER_H_

#include <vector>

#include <Eigen/Core>

namespace semedge::geo {

// Distance from `point` to the segment [a, b] (to `a` when the segment is a point).
double PointToSegmentDistance(const Eigen::Vector2d& point, const Eigen::Vector2d& a, const Eigen::Vector2d& b);

// An open polyline; both end points are kept.
std::vector<Eigen::Vector2d> SimplifyPolyline(const std::vector<Eigen::Vector2d>& points, double epsilon);

// A closed ring (first point not repeated). The split points are the point farthest from
// the centroid and the point farthest from that one, both extreme points of the shape;
// either is dropped afterwards when it lies within epsilon of its neighbours' chord.
// Rings of three points or fewer come back unchanged; longer ones keep at least three
// points (a sliver keeps the point farthest from its chord).
std::vector<Eigen::Vector2d> SimplifyRing(const std::vector<Eigen::Vector2d>& ring, double epsilon);

}  // namespace semedge::geo

#endif  // SEMEDGE_COMMON_GEO_DOUGLAS_PEUCKER_H_
