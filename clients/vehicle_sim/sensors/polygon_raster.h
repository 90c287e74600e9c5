// Polygon clipping and exact scan conversion for the label renderer.
//
// FillRingsEvenOdd sets exactly the pixels whose centres (col + 0.5, row + 0.5) lie
// inside the rings by the even-odd rule (image convention of pinhole.h); a centre on a
// left or top edge counts as inside, one on a right or bottom edge as outside, so
// polygons that share an edge never both claim a pixel. cv::fillPoly is not used for
// exact geometry because it also draws every edge as a line, which grows each region
// by about half a pixel on all sides.
//
// Example:
//   std::vector<Eigen::Vector3d> ring_in_camera = ...;
//   ring_in_camera = ClipRingToHalfSpace(ring_in_camera, Eigen::Vector3d::UnitZ(), 0.1);
//   std::vector<Eigen::Vector2d> ring_px;
//   for (const Eigen::Vector3d& p : ring_in_camera) ring_px.push_back(camera.Project(p));
//   FillRingsEvenOdd({ring_px}, /*value=*/2, &labels);

#ifndef SEMEDGE_CLIENTS_VEHICLE_SIM_SENSORS_POLYGON_RASTER_H_
#define SEMEDGE_CLIENTS_VEHICLE_SIM_SENSORS_POLYGON_RASTER_H_

#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

namespace semedge::vehicle_sim {

using Ring2 = std::vector<Eigen::Vector2d>;
using Ring3 = std::vector<Eigen::Vector3d>;

// Sutherland-Hodgman: the part of a closed ring (first vertex not repeated) with
// normal . p >= offset. Where the ring leaves and re-enters the half-space several
// times the pieces stay joined by edges on the plane; they enclose no area, so the
// even-odd fill of the result is the exact intersection.
Ring3 ClipRingToHalfSpace(const Ring3& ring, const Eigen::Vector3d& normal, double offset);

// Sets pixels of a CV_8UC1 image inside the union of the rings (even-odd rule, so a
// ring inside another is a hole) to `value`. Rings may extend beyond the image.
void FillRingsEvenOdd(const std::vector<Ring2>& rings, uint8_t value, cv::Mat* image);

}  // namespace semedge::vehicle_sim

#endif  // SEMEDGE_CLIENTS_VEHICLE_SIM_SENSORS_POLYGON_RASTER_H_
