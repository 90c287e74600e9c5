#pragma once

// Synthetic scenes for the reconstruct tests: a planar ground z = c0 + c1 x + c2 y, vehicles
// driving straight along x on it, and rectangular markings projected exactly into their
// images as the contour extractor would hand them over (closed, negative shoelace area).

#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "common/geo/rigid3.h"
#include "common/submap/submap.h"
#include "services/merge/merge_types.h"

namespace semedge::reconstruct::testing {

struct PlaneScene {
  // z = plane(0) + plane(1) * x + plane(2) * y.
  Eigen::Vector3d plane = Eigen::Vector3d::Zero();
  // Marking rectangles as corners (x, y) in order.
  std::vector<std::vector<Eigen::Vector2d>> rectangles;

  double Height(const Eigen::Vector2d& xy) const { return plane(0) + plane(1) * xy.x() + plane(2) * xy.y(); }
  Eigen::Vector3d Up() const { return Eigen::Vector3d(-plane(1), -plane(2), 1.0).normalized(); }
};

// A vehicle standing on the plane at `xy` heading along +x (or -x with `backwards`).
geo::Rigid3d PoseOnPlane(const PlaneScene& scene, const Eigen::Vector2d& xy, bool backwards = false);

// A submap whose keyframes stand at `positions` (heading +x) with the recorder's default
// calibration, each with the closed contours of the rectangles it sees entirely within
// `range_m`; their poses go to `poses`.
submap::Submap MakeSubmap(const PlaneScene& scene,
                          const std::string& submap_id,
                          const std::vector<Eigen::Vector2d>& positions,
                          double range_m,
                          std::map<merge::KeyframeId, geo::Rigid3d>* poses);

}  // namespace semedge::reconstruct::testing
