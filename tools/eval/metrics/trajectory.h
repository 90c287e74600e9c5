#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace semedge::eval {

// One pose of a trajectory: the body (keyframe) in the world frame at a time.
struct StampedPose {
  int64_t stamp_ns = 0;
  Eigen::Vector3d position_in_world = Eigen::Vector3d::Zero();
  Eigen::Quaterniond world_from_body = Eigen::Quaterniond::Identity();
};

using Trajectory = std::vector<StampedPose>;

// TUM RGB-D format: one pose a line, "timestamp tx ty tz qx qy qz qw", timestamp in seconds.
// Formatting writes the timestamp with 9 decimals from the integer nanoseconds (exact) and the
// other values with 9 decimals. Parsing skips empty lines and '#' comments, reads a plain
// decimal timestamp exactly (rounded to the nanosecond), other forms ("1e9") via double, and
// normalizes the quaternion; INVALID_ARGUMENT names the line.
std::string FormatTum(const Trajectory& trajectory);
absl::StatusOr<Trajectory> ParseTum(std::string_view text);
absl::Status WriteTum(const std::string& path, const Trajectory& trajectory);
absl::StatusOr<Trajectory> ReadTum(const std::string& path);

struct StampMatch {
  size_t reference = 0;
  size_t estimate = 0;
};

// Pairs poses by nearest timestamp as evo's sync.associate_trajectories (nearest_time) does:
// for every pose of the trajectory with fewer poses (the estimate on a tie), the pose of the
// other with the nearest stamp, ties to the earlier, kept when |difference| <= max_diff_ns. A
// pose of the longer trajectory may be matched more than once.
std::vector<StampMatch> MatchByStamp(const Trajectory& reference,
                                     const Trajectory& estimate,
                                     int64_t max_diff_ns);

// Statistics of per-pose errors as evo reports them (std is the population one).
struct ErrorStats {
  int64_t count = 0;
  double rmse_m = 0.0;
  double mean_m = 0.0;
  double median_m = 0.0;
  double std_m = 0.0;
  double min_m = 0.0;
  double max_m = 0.0;
};

// The statistics of `errors_m` (all zero when empty).
ErrorStats ComputeErrorStats(const std::vector<double>& errors_m);

// Absolute trajectory error of the positions, as `evo_ape tum reference.txt estimate.txt`
// (pose relation "translation part": |p_estimate - p_reference| per matched pose) without and
// with `--align` (SE(3) Umeyama of the estimate onto the reference, no scale).
//
//   absl::StatusOr<AteResult> ate = ComputeAte(ground_truth, keyframes, AteOptions());
//   if (ate.ok()) std::cout << ate->BriefReport() << "\n";
struct AteOptions {
  // Largest time difference of a matched pair, seconds (evo's --t_max_diff default).
  double max_time_diff_s = 0.01;

  absl::Status Validate() const;
};

struct AteResult {
  int64_t num_reference_poses = 0;
  int64_t num_estimate_poses = 0;
  int64_t num_matched = 0;
  ErrorStats unaligned;
  std::vector<double> unaligned_errors_m;
  // False when the matched positions are degenerate for Umeyama (all on one line or in one
  // point: evo refuses those too); aligned stays empty then.
  bool has_alignment = false;
  ErrorStats aligned;
  std::vector<double> aligned_errors_m;
  // The alignment: p_aligned = reference_from_estimate * p_estimate.
  Eigen::Isometry3d reference_from_estimate = Eigen::Isometry3d::Identity();
  std::string message;

  std::string BriefReport() const;
};

// INVALID_ARGUMENT for bad options or non-finite positions; NOT_FOUND when no pair matches.
absl::StatusOr<AteResult> ComputeAte(const Trajectory& reference,
                                     const Trajectory& estimate,
                                     const AteOptions& options);

// Orientation error of each pose against the reference pose of the same index: the rotation
// vector of reference^-1 * estimate, in the body frame, so that its components are the error
// about the body's x (roll for a vehicle), y (pitch) and z (yaw) axes.
//
//   absl::StatusOr<RotationErrorStats> errors = ComputeRotationErrors(truth, merged);
//   if (errors.ok()) std::cout << errors->mean_abs_rad.y() << " rad of pitch\n";
struct RotationErrorStats {
  int64_t count = 0;
  // Mean absolute value of each component, rad.
  Eigen::Vector3d mean_abs_rad = Eigen::Vector3d::Zero();
  // Root mean square of the whole angle, rad.
  double rms_angle_rad = 0.0;
  // Per pose, the rotation vector of its error, rad.
  std::vector<Eigen::Vector3d> errors_rad;
};

// INVALID_ARGUMENT when the two differ in size.
absl::StatusOr<RotationErrorStats> ComputeRotationErrors(const std::vector<Eigen::Quaterniond>& reference,
                                                         const std::vector<Eigen::Quaterniond>& estimate);

// Least-squares rigid transform (no scale) y = R x + t, Umeyama 1991 eqs. 34-43 (as evo's
// geometry.umeyama_alignment with with_scale = False). FAILED_PRECONDITION when the
// covariance has rank < 2; INVALID_ARGUMENT for empty or differently sized inputs.
absl::StatusOr<Eigen::Isometry3d> UmeyamaRigid(const std::vector<Eigen::Vector3d>& x,
                                               const std::vector<Eigen::Vector3d>& y);

}  // namespace semedge::eval
