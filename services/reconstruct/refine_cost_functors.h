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
#include <ceres/sized_cost_function.h>

#include <cmath>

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

  // The cost with closed-form Jacobians (no dual numbers at every evaluation).
  static ceres::CostFunction* Create(const geo::Rigid3d& camera_from_tile,
                                     const Intrinsics& intrinsics,
                                     const Eigen::Vector2d& observed_px,
                                     const Eigen::Vector3d& plane_a,
                                     const Eigen::Vector3d& plane_b);
  // The same by automatic differentiation of operator(), for checking the closed form.
  static ceres::CostFunction* CreateAutoDiff(const geo::Rigid3d& camera_from_tile,
                                             const Intrinsics& intrinsics,
                                             const Eigen::Vector2d& observed_px,
                                             const Eigen::Vector3d& plane_a,
                                             const Eigen::Vector3d& plane_b) {
    return new ceres::AutoDiffCostFunction<ContourPointToSegmentCost, 1, 2, 2>(
        new ContourPointToSegmentCost(camera_from_tile, intrinsics, observed_px, plane_a, plane_b));
  }

  // The residual of operator() and, where asked (non-null), its 1x2 Jacobians with respect to
  // the two vertices; false where a vertex lies behind the camera.
  bool Evaluate(const double* xy_a, const double* xy_b, double* residual, double* jacobian_a,
                double* jacobian_b) const {
    double a_px[2];
    double b_px[2];
    Eigen::Matrix2d da;  // d a_px / d xy_a
    Eigen::Matrix2d db;
    if (!ProjectWithJacobian(xy_a, plane_a_, a_px, &da) || !ProjectWithJacobian(xy_b, plane_b_, b_px, &db)) {
      return false;
    }
    const double dx = b_px[0] - a_px[0];
    const double dy = b_px[1] - a_px[1];
    const double length = std::sqrt(dx * dx + dy * dy + 1e-12);
    const double qx = observed_px_.x() - a_px[0];
    const double qy = observed_px_.y() - a_px[1];
    const double cross = dx * qy - dy * qx;
    residual[0] = cross / length;
    const double k = cross / (length * length * length);
    if (jacobian_a != nullptr) {
      const Eigen::RowVector2d dr_da((dy - qy) / length + k * dx, (qx - dx) / length + k * dy);
      Eigen::Map<Eigen::RowVector2d> out(jacobian_a);
      out = dr_da * da;
    }
    if (jacobian_b != nullptr) {
      const Eigen::RowVector2d dr_db(qy / length - k * dx, -qx / length - k * dy);
      Eigen::Map<Eigen::RowVector2d> out(jacobian_b);
      out = dr_db * db;
    }
    return true;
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

  // Project() in doubles, with d px / d xy.
  bool ProjectWithJacobian(const double* xy, const Eigen::Vector3d& plane, double* px, Eigen::Matrix2d* jacobian) const {
    const Eigen::Vector3d point(xy[0], xy[1], plane(0) + plane(1) * xy[0] + plane(2) * xy[1]);
    const Eigen::Vector3d p = rotation_ * point + translation_;
    if (p.z() < 1e-3) return false;
    const double inverse_z = 1.0 / p.z();
    px[0] = intrinsics_.fx_px * p.x() * inverse_z + intrinsics_.cx_px;
    px[1] = intrinsics_.fy_px * p.y() * inverse_z + intrinsics_.cy_px;
    // d p / d xy: the point moves along (1, 0, c1) and (0, 1, c2) on the plane.
    Eigen::Matrix<double, 3, 2> dp;
    dp.col(0) = rotation_.col(0) + plane(1) * rotation_.col(2);
    dp.col(1) = rotation_.col(1) + plane(2) * rotation_.col(2);
    Eigen::Matrix<double, 2, 3> dpx;
    dpx << intrinsics_.fx_px * inverse_z, 0.0, -intrinsics_.fx_px * p.x() * inverse_z * inverse_z,  //
        0.0, intrinsics_.fy_px * inverse_z, -intrinsics_.fy_px * p.y() * inverse_z * inverse_z;
    *jacobian = dpx * dp;
    return true;
  }

  Eigen::Matrix3d rotation_;
  Eigen::Vector3d translation_;
  Intrinsics intrinsics_;
  Eigen::Vector2d observed_px_;
  Eigen::Vector3d plane_a_;
  Eigen::Vector3d plane_b_;
};

// ContourPointToSegmentCost for Ceres, with its closed-form Jacobians.
class ContourPointToSegmentCostFunction final : public ceres::SizedCostFunction<1, 2, 2> {
 public:
  explicit ContourPointToSegmentCostFunction(const ContourPointToSegmentCost& cost) : cost_(cost) {}
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    return cost_.Evaluate(parameters[0], parameters[1], residuals, jacobians != nullptr ? jacobians[0] : nullptr,
                          jacobians != nullptr ? jacobians[1] : nullptr);
  }

 private:
  ContourPointToSegmentCost cost_;
};

inline ceres::CostFunction* ContourPointToSegmentCost::Create(const geo::Rigid3d& camera_from_tile,
                                                              const Intrinsics& intrinsics,
                                                              const Eigen::Vector2d& observed_px,
                                                              const Eigen::Vector3d& plane_a,
                                                              const Eigen::Vector3d& plane_b) {
  return new ContourPointToSegmentCostFunction(
      ContourPointToSegmentCost(camera_from_tile, intrinsics, observed_px, plane_a, plane_b));
}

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
