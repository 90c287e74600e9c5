#pragma once

#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"

namespace semedge::eval {

// One map edge (a lane-marking line, a curb, the border of the drivable area) as a polyline
// in a local metric ENU frame: x east, y north, z up, metres. The evaluation's own plain type,
// so that it needs neither the simulator nor the map service.
struct Edge {
  // Semantic class, e.g. "lane_marking"; edges only ever match edges of the same class.
  std::string edge_class;
  // A closed polyline has the segment from the last point back to the first.
  bool closed = false;
  std::vector<Eigen::Vector3d> points;
  // Ground truth only: how many sessions saw this edge (the n of GpsBound).
  int sessions = 0;
};

// The name of the aggregate over all classes in results; no edge may carry it.
inline constexpr std::string_view kAllClasses = "all";

// Coordinates beyond this are rejected: the frame is local, and cell indices must fit.
inline constexpr double kMaxAbsCoordinateM = 1e7;

// OK when every edge has a non-empty class other than "all" and finite points within
// kMaxAbsCoordinateM; otherwise INVALID_ARGUMENT naming the field, e.g.
// "reconstructed[3].points[7]: not finite".
absl::Status ValidateEdges(const std::vector<Edge>& edges, std::string_view name);

// Arc length of the polyline in 3D, including the closing segment of a closed one.
double PolylineLengthM(const Edge& edge);

// The mean of the points' horizontal positions (an outline's centre); `edge` must have points.
Eigen::Vector2d HorizontalVertexMean(const Edge& edge);

}  // namespace semedge::eval
