#include "common/slam/triangulation.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "absl/strings/str_cat.h"

namespace semedge::slam {
namespace {

constexpr double kDegToRad = M_PI / 180.0;

// Linear triangulation from the inlier observations, in a frame translated to `origin`
// (this keeps the homogeneous system well conditioned far from the world origin).
bool TriangulateLinear(const std::vector<TriangulationObservation>& observations,
                       const std::vector<bool>& is_inlier,
                       const Eigen::Vector3d& origin,
                       Eigen::Vector3d* point_in_world) {
  Eigen::Matrix4d normal_matrix = Eigen::Matrix4d::Zero();
  for (size_t i = 0; i < observations.size(); ++i) {
    if (!is_inlier[i]) continue;
    const TriangulationObservation& observation = observations[i];
    const Eigen::Matrix3d rotation = observation.camera_from_world.rotation.toRotationMatrix();
    Eigen::Matrix<double, 3, 4> projection;
    projection.leftCols<3>() = rotation;
    projection.col(3) = observation.camera_from_world.translation + rotation * origin;
    const Eigen::Vector2d ray = observation.intrinsics.Normalize(observation.keypoint_px);
    Eigen::Matrix<double, 2, 4> rows;
    rows.row(0) = ray.x() * projection.row(2) - projection.row(0);
    rows.row(1) = ray.y() * projection.row(2) - projection.row(1);
    normal_matrix += rows.transpose() * rows;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> solver(normal_matrix);
  if (solver.info() != Eigen::Success) return false;
  const Eigen::Vector4d homogeneous = solver.eigenvectors().col(0);
  if (std::abs(homogeneous[3]) < 1e-12 * homogeneous.head<3>().norm()) return false;
  *point_in_world = homogeneous.head<3>() / homogeneous[3] + origin;
  return point_in_world->allFinite();
}

// Squared reprojection error, px^2; infinity behind the camera.
double SquaredErrorPx(const TriangulationObservation& observation,
                      const Eigen::Vector3d& point_in_world,
                      double min_depth_m) {
  const Eigen::Vector3d point_in_camera = observation.camera_from_world * point_in_world;
  if (point_in_camera.z() < min_depth_m) return std::numeric_limits<double>::infinity();
  return (observation.intrinsics.Project(point_in_camera) - observation.keypoint_px).squaredNorm();
}

double TotalCost(const std::vector<TriangulationObservation>& observations,
                 const std::vector<bool>& is_inlier,
                 const Eigen::Vector3d& point_in_world) {
  double cost = 0.0;
  for (size_t i = 0; i < observations.size(); ++i) {
    if (is_inlier[i]) cost += SquaredErrorPx(observations[i], point_in_world, 1e-6);
  }
  return cost;
}

// Gauss-Newton on the pixel reprojection error of the inliers with step halving; returns
// the number of iterations.
int RefinePoint(const std::vector<TriangulationObservation>& observations,
                const std::vector<bool>& is_inlier,
                const Triangulator::Options& options,
                Eigen::Vector3d* point_in_world) {
  double cost = TotalCost(observations, is_inlier, *point_in_world);
  if (!std::isfinite(cost)) return 0;
  int iteration = 0;
  while (iteration < options.max_iterations) {
    ++iteration;
    Eigen::Matrix3d hessian = Eigen::Matrix3d::Zero();
    Eigen::Vector3d gradient = Eigen::Vector3d::Zero();
    double sum_depth_m = 0.0;
    int count = 0;
    for (size_t i = 0; i < observations.size(); ++i) {
      if (!is_inlier[i]) continue;
      const TriangulationObservation& observation = observations[i];
      const Eigen::Matrix3d rotation = observation.camera_from_world.rotation.toRotationMatrix();
      const Eigen::Vector3d p =
          rotation * *point_in_world + observation.camera_from_world.translation;
      const double inverse_z = 1.0 / p.z();
      const PinholeIntrinsics& k = observation.intrinsics;
      const Eigen::Vector2d residual(
          k.fx_px * p.x() * inverse_z + k.cx_px - observation.keypoint_px.x(),
          k.fy_px * p.y() * inverse_z + k.cy_px - observation.keypoint_px.y());
      Eigen::Matrix<double, 2, 3> jacobian_in_camera;
      jacobian_in_camera << k.fx_px * inverse_z, 0.0, -k.fx_px * p.x() * inverse_z * inverse_z,
          0.0, k.fy_px * inverse_z, -k.fy_px * p.y() * inverse_z * inverse_z;
      const Eigen::Matrix<double, 2, 3> jacobian = jacobian_in_camera * rotation;
      hessian += jacobian.transpose() * jacobian;
      gradient += jacobian.transpose() * residual;
      sum_depth_m += p.z();
      ++count;
    }
    const Eigen::LDLT<Eigen::Matrix3d> ldlt(hessian);
    if (ldlt.info() != Eigen::Success) break;
    Eigen::Vector3d step = -ldlt.solve(gradient);
    if (!step.allFinite()) break;
    bool improved = false;
    for (int halving = 0; halving < 8 && !improved; ++halving) {
      const Eigen::Vector3d candidate = *point_in_world + step;
      const double candidate_cost = TotalCost(observations, is_inlier, candidate);
      if (candidate_cost < cost) {
        *point_in_world = candidate;
        cost = candidate_cost;
        improved = true;
      } else {
        step *= 0.5;
      }
    }
    if (!improved ||
        step.norm() < options.relative_step_tolerance * std::max(sum_depth_m / count, 1.0)) {
      break;
    }
  }
  return iteration;
}

double MaxRayAngleRad(const std::vector<TriangulationObservation>& observations,
                      const std::vector<bool>& is_inlier,
                      const Eigen::Vector3d& point_in_world) {
  std::vector<Eigen::Vector3d> rays_in_world;
  for (size_t i = 0; i < observations.size(); ++i) {
    if (!is_inlier[i]) continue;
    const geo::Rigid3d world_from_camera = observations[i].camera_from_world.Inverse();
    rays_in_world.push_back((point_in_world - world_from_camera.translation).normalized());
  }
  double min_cosine = 1.0;
  for (size_t i = 0; i < rays_in_world.size(); ++i) {
    for (size_t j = i + 1; j < rays_in_world.size(); ++j) {
      min_cosine = std::min(min_cosine, rays_in_world[i].dot(rays_in_world[j]));
    }
  }
  return std::acos(std::clamp(min_cosine, -1.0, 1.0));
}

}  // namespace

const char* TriangulationStatusName(TriangulationStatus status) {
  switch (status) {
    case TriangulationStatus::kSuccess:
      return "success";
    case TriangulationStatus::kTooFewObservations:
      return "too_few_observations";
    case TriangulationStatus::kDegenerate:
      return "degenerate";
    case TriangulationStatus::kSmallAngle:
      return "small_angle";
    case TriangulationStatus::kBehindCamera:
      return "behind_camera";
    case TriangulationStatus::kLargeError:
      return "large_error";
  }
  return "unknown";
}

std::string TriangulationResult::BriefReport() const {
  return absl::StrCat("status=", TriangulationStatusName(status), " inliers=", num_inliers, "/",
                      is_inlier.size(), " max_angle_deg=", max_angle_rad / kDegToRad,
                      " rms_error_px=", rms_error_px, " iterations=", num_iterations);
}

absl::Status Triangulator::Options::Validate() const {
  if (min_num_observations < 2) {
    return absl::InvalidArgumentError("min_num_observations: must be at least 2");
  }
  if (!(min_angle_deg >= 0.0 && min_angle_deg < 180.0)) {
    return absl::InvalidArgumentError("min_angle_deg: must be in [0, 180)");
  }
  if (!(min_depth_m > 0.0)) return absl::InvalidArgumentError("min_depth_m: must be positive");
  if (!(max_error_px > 0.0)) return absl::InvalidArgumentError("max_error_px: must be positive");
  if (max_iterations < 0) return absl::InvalidArgumentError("max_iterations: must be >= 0");
  if (!(relative_step_tolerance > 0.0)) {
    return absl::InvalidArgumentError("relative_step_tolerance: must be positive");
  }
  return absl::OkStatus();
}

TriangulationResult Triangulator::Triangulate(
    const std::vector<TriangulationObservation>& observations, const Options& options) {
  TriangulationResult result;
  result.is_inlier.assign(observations.size(), true);
  result.num_inliers = static_cast<int>(observations.size());
  if (result.num_inliers < options.min_num_observations) {
    result.status = TriangulationStatus::kTooFewObservations;
    return result;
  }
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  for (const TriangulationObservation& observation : observations) {
    origin += observation.camera_from_world.Inverse().translation;
  }
  origin /= static_cast<double>(observations.size());

  const double max_squared_error_px = options.max_error_px * options.max_error_px;
  Eigen::Vector3d point_in_world;
  while (true) {
    if (!TriangulateLinear(observations, result.is_inlier, origin, &point_in_world)) {
      result.status = TriangulationStatus::kDegenerate;
      return result;
    }
    result.num_iterations += RefinePoint(observations, result.is_inlier, options, &point_in_world);
    double worst_squared_error_px = -1.0;
    size_t worst = 0;
    for (size_t i = 0; i < observations.size(); ++i) {
      if (!result.is_inlier[i]) continue;
      const double squared_error_px =
          SquaredErrorPx(observations[i], point_in_world, options.min_depth_m);
      if (squared_error_px > worst_squared_error_px) {
        worst_squared_error_px = squared_error_px;
        worst = i;
      }
    }
    if (worst_squared_error_px <= max_squared_error_px) break;
    if (result.num_inliers <= options.min_num_observations) {
      result.point_in_world = point_in_world;
      result.status = std::isfinite(worst_squared_error_px) ? TriangulationStatus::kLargeError
                                                            : TriangulationStatus::kBehindCamera;
      return result;
    }
    result.is_inlier[worst] = false;
    --result.num_inliers;
  }

  result.point_in_world = point_in_world;
  result.rms_error_px =
      std::sqrt(TotalCost(observations, result.is_inlier, point_in_world) / result.num_inliers);
  result.max_angle_rad = MaxRayAngleRad(observations, result.is_inlier, point_in_world);
  result.status = result.max_angle_rad < options.min_angle_deg * kDegToRad
                      ? TriangulationStatus::kSmallAngle
                      : TriangulationStatus::kSuccess;
  return result;
}

}  // namespace semedge::slam
