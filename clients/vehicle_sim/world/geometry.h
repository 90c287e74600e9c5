// Planar geometry helpers for the world builder: polylines, a station-offset
// frame along a reference line, point-in-polygon and polygon triangulation.
//
// Example:
//   ReferenceLine line(RoundCorners(points, 10.0, 1.0));
//   Eigen::Vector2d p = line.FramePoint(/*station_m=*/12.0, /*offset_m=*/-1.5);
//   ReferenceLine::Projection proj = line.Project(p);  // proj.t_m == -1.5

#ifndef SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_GEOMETRY_H_
#define SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_GEOMETRY_H_

#include <array>
#include <vector>

#include <Eigen/Core>

#include "clients/vehicle_sim/world/world_types.h"

namespace semedge::vehicle_sim {

double PolylineLength(const Polyline2& polyline);
double PolylineLength(const Polyline3& polyline);

// Inserts evenly spaced points into segments longer than `max_spacing_m`;
// keeps every input vertex.
Polyline2 DensifyPolyline(const Polyline2& polyline, double max_spacing_m);

// Drops consecutive points closer than `min_spacing_m` (keeps both ends).
Polyline2 RemoveNearDuplicates(const Polyline2& polyline, double min_spacing_m);

// Replaces each interior corner by a circular arc of radius `radius_m` (smaller
// where the adjacent segments are too short), sampled every `max_step_rad`.
// Endpoints stay where they are.
Polyline2 RoundCorners(const Polyline2& polyline, double radius_m, double max_step_rad);

// Signed area of a ring (positive = counterclockwise).
double SignedArea(const Polyline2& ring);

// Even-odd point-in-polygon test of a ring (first point not repeated).
bool PointInRing(const Eigen::Vector2d& point, const Polyline2& ring);

// Distance from `point` to segment [a, b]; `u` (optional) gets the segment
// parameter in [0, 1] of the nearest point.
double DistanceToSegment(const Eigen::Vector2d& point,
                         const Eigen::Vector2d& a,
                         const Eigen::Vector2d& b,
                         double* u = nullptr);

// Distance from `point` to the boundary of a ring or an open polyline.
double DistanceToPolyline(const Eigen::Vector2d& point, const Polyline2& polyline, bool closed);

// Ear-clipping triangulation of a simple ring (either orientation); returns
// vertex index triples, counterclockwise.
std::vector<std::array<int, 3>> TriangulateRing(const Polyline2& ring);

// Convex hull (counterclockwise, no repeated point).
Polyline2 ConvexHull(Polyline2 points);

// A station-offset frame along a polyline. A point (s, t) maps to the point at
// station s on the line, moved by t along the mitred left normal: for a fixed t
// this traces the exact mitred offset curve, so offsets of one line never cross
// for |t| below the smallest bend radius.
class ReferenceLine {
 public:
  struct Projection {
    // Station of the nearest point on the line, metres from its start.
    double s_m = 0.0;
    // Signed distance, positive left of the line.
    double t_m = 0.0;
    double distance_m = 0.0;
    Eigen::Vector2d point = Eigen::Vector2d::Zero();
  };

  ReferenceLine() = default;
  // `points` must have at least two distinct points.
  explicit ReferenceLine(Polyline2 points);

  const Polyline2& points() const { return points_; }
  const std::vector<double>& stations_m() const { return stations_m_; }
  double length_m() const { return stations_m_.empty() ? 0.0 : stations_m_.back(); }

  Eigen::Vector2d PointAt(double s_m) const { return FramePoint(s_m, 0.0); }
  // Unit direction of the segment holding station s.
  Eigen::Vector2d TangentAt(double s_m) const;
  Eigen::Vector2d FramePoint(double s_m, double t_m) const;
  // The curve at offset t from station s0 to s1 (s0 > s1 runs backwards),
  // through every reference vertex in between and densified to `max_spacing_m`.
  Polyline2 OffsetCurve(double s0_m, double s1_m, double t_m, double max_spacing_m) const;
  // Nearest point over all segments.
  Projection Project(const Eigen::Vector2d& point) const;
  // Nearest point on segment `segment` (points_[segment] to points_[segment + 1]).
  Projection ProjectOnSegment(int segment, const Eigen::Vector2d& point) const;
  int num_segments() const { return static_cast<int>(points_.size()) - 1; }

 private:
  int SegmentAt(double s_m) const;

  Polyline2 points_;
  std::vector<double> stations_m_;
  // Per vertex: left normal scaled so that offsets meet with a mitre.
  Polyline2 miters_;
};

}  // namespace semedge::vehicle_sim

#endif  // SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_GEOMETRY_H_
