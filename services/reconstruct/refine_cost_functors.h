#pragma once

// Cost functors of the boundary refinement (../shared/DESIGN.md "Reconstruct", step 4). A
// boundary vertex is a horizontal position (x, y) in the tile frame; it stays on the ground
// mesh through the plane z = c0 + c1 * x + c2 * y of the triangle it started on (held fixed
// during one solve; the vertices move by centimetres).
//
//   ceres::CostFunction* cost = ContourPointToSegmentCost::Create(
//       camera_from_tile, intrinsics, observed_px, plane_a, plane_b);
//   problem.AddResidualBlock(cost, new ceres::HuberLoss(1.0), vertex_a_xy, vertex_b_xy);
//   problem.AddResidualBlock(SecondDifferenceCost::Create(reference_m, weight_px_per_m), nullptr,
//                            xy_previous, xy, xy_next);

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <ceres/autodiff_cost_function.h>

#include "common/geo/rigid3.h"

namespace semedge::reconstruct {

// fx, fy, cx, cy of a pinhole camera (no distortion), px.
struct Intrinsics {
  double fx_px = 800.0;
  double fy_px = 800.0;
  double cx_px = 640.0;
  double cy_px = 360.0;
};

// Signed distance, in pixels, of an observed contour point from the line through the
// projections of two neighbouring boundary vertices (point-to-segment; the association
// already chose the segment whose span holds the point's foot).
class ContourPointToSegmentCost {
 public:
  ContourPointToSegmentCost(const geo::Rigid3d& camera_from_tile,
                            const Intrinsics& intrinsics,
                            const Eigen::Vector2d& observed_px,
                            const Eigen::Vector3d& plane_a,
                            const Eigen::Vector3d& plane_b)
      : rotation_(camera_from_tile.rotation.toRotationMatrix()),
        translation_(camera_from_tile.translation),
        intrinsics_(intrinsics),
        observed_px_(observed_px),
        plane_a_(plane_a),
        plane_b_(plane_b) {}

  static ceres::CostFunction* Create(const geo::Rigid3d& camera_from_tile,
                                     const Intrinsics& intrinsics,
                                     const Eigen::Vector2d& observed_px,
                                     const Eigen::Vector3d& plane_a,
                                     const Eigen::Vector3d& plane_b) {
    return new ceres::AutoDiffCostFunction<ContourPointToSegmentCost, 1, 2, 2>(
        new ContourPointToSegmentCost(camera_from_tile, intrinsics, observed_px, plane_a, plane_b));
  }

  template <typename T>
  bool operator()(const T* const xy_a, const T* const xy_b, T* residual) const {
    T a_px[2];
    T b_px[2];
    if (!Project(xy_a, plane_a_, a_px) || !Project(xy_b, plane_b_, b_px)) return false;
    const T dx = b_px[0] - a_px[0];
    const T dy = b_px[1] - a_px[1];
    const T length = ceres::sqrt(dx * dx + dy * dy + T(1e-12));
    const T qx = T(observed_px_.x()) - a_px[0];
    const T qy = T(observed_px_.y()) - a_px[1];
    residual[0] = (dx * qy - dy * qx) / length;
    return true;
  }

 private:
  template <typename T>
  bool Project(const T* xy, const Eigen::Vector3d& plane, T* px) const {
    const T z = T(plane(0)) + T(plane(1)) * xy[0] + T(plane(2)) * xy[1];
    T p[3];
    for (int r = 0; r < 3; ++r) {
      p[r] = T(rotation_(r, 0)) * xy[0] + T(rotation_(r, 1)) * xy[1] + T(rotation_(r, 2)) * z +
             T(translation_(r));
    }
    if (p[2] < T(1e-3)) return false;
    px[0] = T(intrinsics_.fx_px) * p[0] / p[2] + T(intrinsics_.cx_px);
    px[1] = T(intrinsics_.fy_px) * p[1] / p[2] + T(intrinsics_.cy_px);
    return true;
  }

  Eigen::Matrix3d rotation_;
  Eigen::Vector3d translation_;
  Intrinsics intrinsics_;
  Eigen::Vector2d observed_px_;
  Eigen::Vector3d plane_a_;
  Eigen::Vector3d plane_b_;
};

// Smoothness: weight * ((x_previous - 2 x + x_next) - reference) in the horizontal plane,
// scaled to pixels (weight in px per metre). The reference is the second difference of the
// fused outline, so the term damps zig-zags that the fit would add without pulling the corners
// of a marking inwards (a plain second difference would round a rectangle).
class SecondDifferenceCost {
 public:
  SecondDifferenceCost(const Eigen::Vector2d& reference_m, double weight_px_per_m)
      : reference_(reference_m), weight_(weight_px_per_m) {}

  static ceres::CostFunction* Create(const Eigen::Vector2d& reference_m, double weight_px_per_m) {
    return new ceres::AutoDiffCostFunction<SecondDifferenceCost, 2, 2, 2, 2>(
        new SecondDifferenceCost(reference_m, weight_px_per_m));
  }

  template <typename T>
  bool operator()(const T* const previous, const T* const current, const T* const next, T* residual) const {
    for (int k = 0; k < 2; ++k) {
      residual[k] = T(weight_) * (previous[k] - T(2.0) * current[k] + next[k] - T(reference_(k)));
    }
    return true;
  }

 private:
  Eigen::Vector2d reference_;
  double weight_;
};

// Keeps a vertex near where the fusion put it: weight * (xy - xy0), px per metre.
class PositionPriorCost {
 public:
  PositionPriorCost(const Eigen::Vector2d& xy0, double weight_px_per_m) : xy0_(xy0), weight_(weight_px_per_m) {}

  static ceres::CostFunction* Create(const Eigen::Vector2d& xy0, double weight_px_per_m) {
    return new ceres::AutoDiffCostFunction<PositionPriorCost, 2, 2>(new PositionPriorCost(xy0, weight_px_per_m));
  }

  template <typename T>
  bool operator()(const T* const xy, T* residual) const {
    for (int k = 0; k < 2; ++k) residual[k] = T(weight_) * (xy[k] - T(xy0_(k)));
    return true;
  }

 private:
  Eigen::Vector2d xy0_;
  double weight_;
};

}  // namespace semedge::reconstruct
