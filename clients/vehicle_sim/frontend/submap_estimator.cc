#include "clients/vehicle_sim/frontend/submap_estimator.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <utility>

#include <ceres/loss_function.h>
#include <ceres/manifold.h>
#include <ceres/normal_prior.h>
#include <ceres/ordered_groups.h>
#include <ceres/problem.h>
#include <ceres/solver.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/slam/cost_functors.h"
#include "common/slam/pinhole_camera.h"
#include "common/slam/pose_parameters.h"

namespace semedge::vehicle_sim {
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

slam::PinholeIntrinsics IntrinsicsOf(const submap::CameraCalibration& calibration) {
  return {calibration.fx_px, calibration.fy_px, calibration.cx_px, calibration.cy_px};
}

// One observation that enters bundle adjustment.
struct BundleObservation {
  int keyframe = 0;
  // Index into the keyframe's input observations.
  int input_index = 0;
  int landmark = 0;
};

// The variables of one keyframe.
struct KeyframeVariables {
  slam::PoseParameters pose;
  // GPS bias (fix = antenna + bias + white noise), m; a variable only with the bias model,
  // started at its prior mean.
  Eigen::Vector3d gps_bias_in_enu = Eigen::Vector3d::Zero();
};

// The variables of the submap problem. Blocks are referenced by address from Ceres, so the
// vectors are sized once and never grow while a problem uses them. A keyframe's blocks share
// one vector because Ceres orders the blocks of an elimination group by address (and the
// sparse factorization, so the rounding, follows that order): blocks in separately
// allocated vectors would make the result depend on where the allocator put them.
struct State {
  std::vector<KeyframeVariables> keyframes;
  // Whether the keyframes' GPS biases are variables.
  bool model_gps_bias = false;
  // Odometer scale, yaw-rate bias (rad/s), body pitch (rad), as
  // slam::WheelOdometryCostFunctor takes them.
  std::array<double, 3> odometry_calibration = {1.0, 0.0, 0.0};
  std::vector<Eigen::Vector3d> landmarks_in_enu;
};

double DurationS(const KeyframeInput& a, const KeyframeInput& b) {
  return 1e-9 * static_cast<double>(b.stamp_ns - a.stamp_ns);
}

bool AllFinite(const geo::Rigid3d& pose) {
  return pose.rotation.coeffs().allFinite() && pose.translation.allFinite();
}

absl::Status ValidateInput(const submap::CameraCalibration& calibration,
                           const std::vector<KeyframeInput>& keyframes) {
  const std::pair<const char*, double> intrinsics[] = {{"fx_px", calibration.fx_px},
                                                       {"fy_px", calibration.fy_px},
                                                       {"cx_px", calibration.cx_px},
                                                       {"cy_px", calibration.cy_px}};
  for (const auto& [name, value] : intrinsics) {
    if (!std::isfinite(value)) {
      return absl::InvalidArgumentError(absl::StrCat("calibration.", name, ": must be finite"));
    }
  }
  if (!(calibration.fx_px > 0.0)) {
    return absl::InvalidArgumentError("calibration.fx_px: must be positive");
  }
  if (!(calibration.fy_px > 0.0)) {
    return absl::InvalidArgumentError("calibration.fy_px: must be positive");
  }
  if (!AllFinite(calibration.camera_from_vehicle) ||
      std::abs(calibration.camera_from_vehicle.rotation.norm() - 1.0) > 1e-6) {
    return absl::InvalidArgumentError(
        "calibration.camera_from_vehicle: rotation must be a finite unit quaternion");
  }
  if (keyframes.size() < 2) {
    return absl::InvalidArgumentError("keyframes: a submap needs at least two keyframes");
  }
  for (size_t k = 0; k < keyframes.size(); ++k) {
    const KeyframeInput& keyframe = keyframes[k];
    const std::string path = absl::StrCat("keyframes[", k, "]");
    if (k > 0 && keyframe.stamp_ns <= keyframes[k - 1].stamp_ns) {
      return absl::InvalidArgumentError(absl::StrCat(path, ".stamp_ns: must increase"));
    }
    if (k > 0 && !std::isfinite(keyframe.odometry.distance_m)) {
      return absl::InvalidArgumentError(absl::StrCat(path, ".odometry.distance_m: not finite"));
    }
    if (k > 0 && !std::isfinite(keyframe.odometry.yaw_change_rad)) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ".odometry.yaw_change_rad: not finite"));
    }
    if (!AllFinite(keyframe.enu_from_vehicle) ||
        std::abs(keyframe.enu_from_vehicle.rotation.norm() - 1.0) > 1e-6) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ".enu_from_vehicle: rotation must be a finite unit quaternion"));
    }
    if (keyframe.gps.has_value()) {
      if (!keyframe.gps->antenna_in_enu.allFinite()) {
        return absl::InvalidArgumentError(absl::StrCat(path, ".gps.antenna_in_enu: not finite"));
      }
      if (!(keyframe.gps->sigma_m.minCoeff() > 0.0 && keyframe.gps->sigma_m.allFinite())) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ".gps.sigma_m: must be positive and finite"));
      }
    }
    std::vector<int32_t> track_ids;
    track_ids.reserve(keyframe.observations.size());
    for (size_t i = 0; i < keyframe.observations.size(); ++i) {
      const TrackObservation& observation = keyframe.observations[i];
      if (!observation.track_id.valid()) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ".observations[", i, "].track_id: invalid"));
      }
      if (!observation.keypoint_px.allFinite()) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ".observations[", i, "].keypoint_px: not finite"));
      }
      track_ids.push_back(observation.track_id.value);
    }
    std::sort(track_ids.begin(), track_ids.end());
    const auto duplicate = std::adjacent_find(track_ids.begin(), track_ids.end());
    if (duplicate != track_ids.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ".observations: track ", *duplicate, " observed twice"));
    }
  }
  return absl::OkStatus();
}

// Odometry, GPS (and its bias process) and level priors, the calibration prior and the
// gauge; shared by every stage.
void AddMotionFactors(const std::vector<KeyframeInput>& keyframes,
                      const SubmapEstimator::Options& options,
                      State* state,
                      ceres::Problem* problem) {
  for (KeyframeVariables& variables : state->keyframes) variables.pose.AddToProblem(problem);
  double* calibration = state->odometry_calibration.data();
  problem->AddParameterBlock(calibration, 3);
  const bool odometer = options.estimate_odometry_calibration;
  const bool pitch = options.estimate_body_pitch;
  if (odometer || pitch) {
    // A held entry stays at its prior mean: its unit weight adds nothing.
    ceres::Matrix sqrt_information = ceres::Matrix::Identity(3, 3);
    if (odometer) {
      sqrt_information(0, 0) = 1.0 / options.odometry_scale_prior_sigma;
      sqrt_information(1, 1) = 1.0 / options.yaw_rate_bias_prior_sigma_radps;
    }
    if (pitch) sqrt_information(2, 2) = 1.0 / options.body_pitch_prior_sigma_rad;
    ceres::Vector prior_mean(3);
    prior_mean << 1.0, 0.0, options.body_pitch_rad;
    problem->AddResidualBlock(new ceres::NormalPrior(sqrt_information, prior_mean), nullptr,
                              calibration);
    if (!odometer) problem->SetManifold(calibration, new ceres::SubsetManifold(3, {0, 1}));
    if (!pitch) problem->SetManifold(calibration, new ceres::SubsetManifold(3, {2}));
  } else {
    problem->SetParameterBlockConstant(calibration);
  }

  for (size_t k = 1; k < keyframes.size(); ++k) {
    const submap::Odometry& odometry = keyframes[k].odometry;
    const double distance_m = std::abs(odometry.distance_m);
    slam::WheelOdometryMeasurement measurement;
    measurement.distance_m = odometry.distance_m;
    measurement.yaw_change_rad = odometry.yaw_change_rad;
    measurement.duration_s = DurationS(keyframes[k - 1], keyframes[k]);
    slam::WheelOdometrySigmas sigmas;
    sigmas.distance_m =
        options.odometry_distance_sigma_m + options.odometry_distance_sigma_per_m * distance_m;
    sigmas.yaw_rad =
        options.odometry_yaw_sigma_rad + options.odometry_yaw_sigma_per_m_rad * distance_m;
    sigmas.lateral_m = options.odometry_lateral_sigma_m;
    sigmas.vertical_m = options.odometry_vertical_sigma_m;
    sigmas.roll_pitch_rad = options.odometry_roll_pitch_sigma_rad;
    slam::PoseParameters& a = state->keyframes[k - 1].pose;
    slam::PoseParameters& b = state->keyframes[k].pose;
    problem->AddResidualBlock(slam::WheelOdometryCostFunctor::Create(measurement, sigmas),
                              nullptr, a.rotation(), a.translation(), b.rotation(),
                              b.translation(), calibration);
  }

  // GPS bias: stationary prior on the first keyframe's, the Gauss-Markov process between
  // consecutive keyframes (a keyframe without a fix only lengthens the chain, exactly as if
  // its state were marginalized out).
  const bool model_gps_bias = state->model_gps_bias;
  const Eigen::Vector3d axis_factors(1.0, 1.0, options.gps_bias_vertical_factor);
  if (model_gps_bias) {
    const Eigen::Vector3d bias_sigma_m = options.gps_bias_sigma_m * axis_factors;
    for (KeyframeVariables& variables : state->keyframes) {
      problem->AddParameterBlock(variables.gps_bias_in_enu.data(), 3);
    }
    ceres::Matrix sqrt_information = ceres::Matrix::Zero(3, 3);
    sqrt_information.diagonal() = bias_sigma_m.cwiseInverse();
    problem->AddResidualBlock(new ceres::NormalPrior(sqrt_information, ceres::Vector::Zero(3)),
                              nullptr, state->keyframes.front().gps_bias_in_enu.data());
    for (size_t k = 1; k < keyframes.size(); ++k) {
      problem->AddResidualBlock(
          slam::GaussMarkovBiasCostFunctor::Create(DurationS(keyframes[k - 1], keyframes[k]),
                                                   options.gps_bias_correlation_s, bias_sigma_m),
          nullptr, state->keyframes[k - 1].gps_bias_in_enu.data(),
          state->keyframes[k].gps_bias_in_enu.data());
    }
  }
  const Eigen::Vector3d white_sigma_m = options.gps_white_sigma_m * axis_factors;

  // One loss object serves all GPS residuals; the problem deletes it once.
  ceres::LossFunction* gps_loss = new ceres::HuberLoss(options.gps_loss_scale_sigmas);
  int num_gps_fixes = 0;
  Eigen::Vector3d gps_min = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d gps_max = -gps_min;
  for (size_t k = 0; k < keyframes.size(); ++k) {
    if (!keyframes[k].gps.has_value()) continue;
    const EnuGpsFix& fix = *keyframes[k].gps;
    slam::PoseParameters& pose = state->keyframes[k].pose;
    if (model_gps_bias) {
      problem->AddResidualBlock(
          slam::BiasedGpsPositionCostFunctor::Create(fix.antenna_in_enu, white_sigma_m,
                                                     options.gps_antenna_in_vehicle),
          gps_loss, pose.rotation(), pose.translation(),
          state->keyframes[k].gps_bias_in_enu.data());
    } else {
      problem->AddResidualBlock(
          slam::GpsPositionCostFunctor::Create(fix.antenna_in_enu, fix.sigma_m,
                                               options.gps_antenna_in_vehicle),
          gps_loss, pose.rotation(), pose.translation());
    }
    gps_min = gps_min.cwiseMin(fix.antenna_in_enu);
    gps_max = gps_max.cwiseMax(fix.antenna_in_enu);
    ++num_gps_fixes;
  }
  if (num_gps_fixes == 0) delete gps_loss;

  if (options.tilt_prior_sigma_rad > 0.0) {
    for (KeyframeVariables& variables : state->keyframes) {
      problem->AddResidualBlock(slam::TiltPriorCostFunctor::Create(options.tilt_prior_sigma_rad),
                                nullptr, variables.pose.rotation());
    }
  }

  // Gauge: GPS fixes the position and heading of the submap only if it has enough fixes
  // spread far enough apart.
  slam::PoseParameters& first = state->keyframes.front().pose;
  if (num_gps_fixes == 0) {
    first.SetConstant(problem);
  } else if (num_gps_fixes < options.min_gps_fixes ||
             (gps_max - gps_min).head<2>().norm() < options.min_gps_extent_m) {
    problem->SetParameterBlockConstant(first.rotation());
  }
}

// Every stage solves the whole normal equations by Eigen's simplicial Cholesky. A submap is
// small (a few hundred keyframes and landmarks along one chain): in the bundle adjustment
// this beats eliminating the landmarks first (SPARSE_SCHUR, whose reduced system Ceres
// assembles anew each iteration) and SuiteSparse's supernodal factorization, by about 1.8x on
// the frontend's time (scripts/bench.sh sim) with the same iterations.
ceres::Solver::Options SolverOptions(const SubmapEstimator::Options& options, int max_iterations) {
  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  solver_options.sparse_linear_algebra_library_type = ceres::EIGEN_SPARSE;
  solver_options.max_num_iterations = max_iterations;
  solver_options.function_tolerance = options.function_tolerance;
  solver_options.initial_trust_region_radius = options.initial_trust_region_radius;
  solver_options.num_threads = options.num_threads;
  solver_options.logging_type = ceres::SILENT;
  solver_options.minimizer_progress_to_stdout = false;
  return solver_options;
}

// Runs one stage; returns whether its solution is usable and notes its termination.
bool SolveStage(const char* name,
                const ceres::Solver::Options& solver_options,
                ceres::Problem* problem,
                double* initial_cost,
                double* final_cost,
                int* iterations,
                std::string* reason) {
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, problem, &summary);
  *initial_cost = summary.initial_cost;
  *final_cost = summary.final_cost;
  *iterations = summary.num_successful_steps + summary.num_unsuccessful_steps;
  absl::StrAppend(reason, reason->empty() ? "" : " ", name, "=",
                  ceres::TerminationTypeToString(summary.termination_type));
  if (!summary.IsSolutionUsable()) {
    absl::StrAppend(reason, " (", summary.message, ")");
    return false;
  }
  return true;
}

std::vector<geo::Rigid3d> CameraFromEnu(const State& state,
                                        const geo::Rigid3d& camera_from_vehicle) {
  std::vector<geo::Rigid3d> camera_from_enu;
  camera_from_enu.reserve(state.keyframes.size());
  for (const KeyframeVariables& variables : state.keyframes) {
    camera_from_enu.push_back(camera_from_vehicle * variables.pose.ToRigid().Inverse());
  }
  return camera_from_enu;
}

}  // namespace

slam::Triangulator::Options SubmapEstimator::Options::DefaultTriangulationOptions() {
  slam::Triangulator::Options triangulation;
  triangulation.min_num_observations = 3;
  triangulation.min_angle_deg = 2.0;
  triangulation.min_depth_m = 1.0;
  triangulation.max_error_px = 4.0;
  return triangulation;
}

absl::Status SubmapEstimator::Options::Validate() const {
  const auto positive = [](const char* name, double value) {
    return value > 0.0 && std::isfinite(value)
               ? absl::OkStatus()
               : absl::InvalidArgumentError(absl::StrCat(name, ": must be positive and finite"));
  };
  const auto non_negative = [](const char* name, double value) {
    return value >= 0.0 && std::isfinite(value)
               ? absl::OkStatus()
               : absl::InvalidArgumentError(absl::StrCat(name, ": must be >= 0 and finite"));
  };
  const auto at_least = [](const char* name, int value, int least) {
    return value >= least ? absl::OkStatus()
                          : absl::InvalidArgumentError(absl::StrCat(name, ": must be >= ", least));
  };
  const absl::Status checks[] = {
      positive("keypoint_sigma_px", keypoint_sigma_px),
      positive("reprojection_loss_scale_px", reprojection_loss_scale_px),
      positive("max_reprojection_error_px", max_reprojection_error_px),
      at_least("min_track_length", min_track_length, 2),
      positive("odometry_distance_sigma_m", odometry_distance_sigma_m),
      non_negative("odometry_distance_sigma_per_m", odometry_distance_sigma_per_m),
      positive("odometry_yaw_sigma_rad", odometry_yaw_sigma_rad),
      non_negative("odometry_yaw_sigma_per_m_rad", odometry_yaw_sigma_per_m_rad),
      positive("odometry_lateral_sigma_m", odometry_lateral_sigma_m),
      positive("odometry_vertical_sigma_m", odometry_vertical_sigma_m),
      positive("odometry_roll_pitch_sigma_rad", odometry_roll_pitch_sigma_rad),
      estimate_odometry_calibration
          ? positive("odometry_scale_prior_sigma", odometry_scale_prior_sigma)
          : absl::OkStatus(),
      estimate_odometry_calibration
          ? positive("yaw_rate_bias_prior_sigma_radps", yaw_rate_bias_prior_sigma_radps)
          : absl::OkStatus(),
      std::abs(body_pitch_rad) <= 0.05
          ? absl::OkStatus()
          : absl::InvalidArgumentError("body_pitch_rad: must be within +-0.05 rad"),
      estimate_body_pitch ? positive("body_pitch_prior_sigma_rad", body_pitch_prior_sigma_rad)
                          : absl::OkStatus(),
      gps_antenna_in_vehicle.allFinite()
          ? absl::OkStatus()
          : absl::InvalidArgumentError("gps_antenna_in_vehicle: must be finite"),
      gps_bias_model ? positive("gps_bias_sigma_m", gps_bias_sigma_m) : absl::OkStatus(),
      gps_bias_model ? positive("gps_bias_vertical_factor", gps_bias_vertical_factor)
                     : absl::OkStatus(),
      gps_bias_model ? positive("gps_bias_correlation_s", gps_bias_correlation_s)
                     : absl::OkStatus(),
      gps_bias_model ? positive("gps_white_sigma_m", gps_white_sigma_m) : absl::OkStatus(),
      positive("gps_loss_scale_sigmas", gps_loss_scale_sigmas),
      at_least("min_gps_fixes", min_gps_fixes, 1),
      non_negative("min_gps_extent_m", min_gps_extent_m),
      non_negative("tilt_prior_sigma_rad", tilt_prior_sigma_rad),
      at_least("pose_graph_max_iterations", pose_graph_max_iterations, 0),
      at_least("bundle_max_iterations", bundle_max_iterations, 0),
      at_least("refinement_max_iterations", refinement_max_iterations, 0),
      positive("function_tolerance", function_tolerance),
      positive("initial_trust_region_radius", initial_trust_region_radius),
      at_least("num_threads", num_threads, 1),
  };
  for (const absl::Status& status : checks) {
    if (!status.ok()) return status;
  }
  if (absl::Status status = triangulation.Validate(); !status.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("triangulation.", status.message()));
  }
  return absl::OkStatus();
}

std::string SubmapEstimatorSummary::BriefReport() const {
  return absl::StrFormat(
      "success=%d keyframes=%d gps=%d tracks=%d short=%d triangulated=%d "
      "(small_angle=%d behind=%d large_error=%d degenerate=%d) landmarks=%d removed=%d "
      "observations=%d kept=%d removed=%d rejected_in_triangulation=%d restored=%d "
      "cost pose_graph=%.4g->%.4g (%d it) bundle=%.4g->%.4g (%d it) refinement=%.4g->%.4g "
      "(%d it) rms_px=%.3f odometry_scale=%.5f yaw_rate_bias_radps=%.5f body_pitch_rad=%.5f "
      "seconds pose_graph=%.3f triangulation=%.3f bundle=%.3f outliers=%.3f refinement=%.3f "
      "total=%.3f reason=\"%s\"",
      success, num_keyframes, num_gps_fixes, num_tracks, num_tracks_too_short,
      num_landmarks_triangulated, num_tracks_small_angle, num_tracks_behind_camera,
      num_tracks_large_error, num_tracks_degenerate, num_landmarks, num_landmarks_removed,
      num_observations_input, num_observations_kept, num_observations_removed,
      num_observations_rejected_by_triangulation, num_observations_restored,
      pose_graph_initial_cost, pose_graph_final_cost,
      pose_graph_iterations, bundle_initial_cost, bundle_final_cost, bundle_iterations,
      refinement_initial_cost, final_cost, refinement_iterations,
      final_rms_reprojection_error_px, odometry_scale, yaw_rate_bias_radps, body_pitch_rad,
      pose_graph_seconds,
      triangulation_seconds, bundle_seconds, outlier_removal_seconds, refinement_seconds,
      total_seconds, reason);
}

absl::StatusOr<SubmapEstimate> SubmapEstimator::Estimate(
    const submap::CameraCalibration& calibration,
    const std::vector<KeyframeInput>& keyframes,
    const Options& options) {
  const Clock::time_point start = Clock::now();
  if (absl::Status status = options.Validate(); !status.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("options.", status.message()));
  }
  if (absl::Status status = ValidateInput(calibration, keyframes); !status.ok()) return status;

  const slam::PinholeIntrinsics intrinsics = IntrinsicsOf(calibration);
  const int num_keyframes = static_cast<int>(keyframes.size());
  SubmapEstimate estimate;
  SubmapEstimatorSummary& summary = estimate.summary;
  summary.num_keyframes = num_keyframes;

  State state;
  state.odometry_calibration[2] = options.body_pitch_rad;
  state.keyframes.resize(keyframes.size());
  for (size_t k = 0; k < keyframes.size(); ++k) {
    const KeyframeInput& keyframe = keyframes[k];
    state.keyframes[k].pose = slam::PoseParameters::FromRigid(keyframe.enu_from_vehicle);
    summary.num_gps_fixes += keyframe.gps.has_value() ? 1 : 0;
    summary.num_observations_input += static_cast<int>(keyframe.observations.size());
  }
  state.model_gps_bias = options.gps_bias_model && summary.num_gps_fixes > 0;
  const auto finish = [&](bool success) {
    summary.success = success;
    summary.odometry_scale = state.odometry_calibration[0];
    summary.yaw_rate_bias_radps = state.odometry_calibration[1];
    summary.body_pitch_rad = state.odometry_calibration[2];
    estimate.enu_from_vehicle.clear();
    estimate.gps_bias_in_enu.clear();
    for (const KeyframeVariables& variables : state.keyframes) {
      estimate.enu_from_vehicle.push_back(variables.pose.ToRigid());
      if (state.model_gps_bias) estimate.gps_bias_in_enu.push_back(variables.gps_bias_in_enu);
    }
    summary.total_seconds = SecondsSince(start);
    return std::move(estimate);
  };

  // (a) Pose graph of odometry and GPS: removes the dead-reckoning drift before the
  // landmarks are triangulated.
  Clock::time_point stage_start = Clock::now();
  {
    ceres::Problem problem;
    AddMotionFactors(keyframes, options, &state, &problem);
    const bool usable = SolveStage(
        "pose_graph",
        SolverOptions(options, options.pose_graph_max_iterations),
        &problem, &summary.pose_graph_initial_cost, &summary.pose_graph_final_cost,
        &summary.pose_graph_iterations, &summary.reason);
    summary.pose_graph_seconds = SecondsSince(stage_start);
    if (!usable) return finish(false);
  }

  // (b) Triangulate every track seen often enough, from the pose-graph poses.
  stage_start = Clock::now();
  std::map<TrackId, std::vector<std::pair<int, int>>> tracks;  // keyframe, input index
  for (int k = 0; k < num_keyframes; ++k) {
    const std::vector<TrackObservation>& observations = keyframes[k].observations;
    for (int i = 0; i < static_cast<int>(observations.size()); ++i) {
      tracks[observations[i].track_id].emplace_back(k, i);
    }
  }
  summary.num_tracks = static_cast<int>(tracks.size());
  slam::Triangulator::Options triangulation = options.triangulation;
  triangulation.min_num_observations =
      std::max(triangulation.min_num_observations, options.min_track_length);
  std::vector<geo::Rigid3d> camera_from_enu = CameraFromEnu(state, calibration.camera_from_vehicle);
  std::vector<TrackId> landmark_track_ids;
  std::vector<BundleObservation> bundle_observations;
  // Observations of triangulated landmarks that the triangulation rejected: they may have
  // failed only through the pose graph's errors, so they get a second look after (c).
  std::vector<BundleObservation> rejected_observations;
  std::vector<slam::TriangulationObservation> track_observations;
  for (const auto& [track_id, members] : tracks) {
    if (static_cast<int>(members.size()) < options.min_track_length) {
      ++summary.num_tracks_too_short;
      continue;
    }
    track_observations.clear();
    for (const auto& [k, i] : members) {
      track_observations.push_back(
          {intrinsics, camera_from_enu[k], keyframes[k].observations[i].keypoint_px});
    }
    const slam::TriangulationResult result =
        slam::Triangulator::Triangulate(track_observations, triangulation);
    switch (result.status) {
      case slam::TriangulationStatus::kSuccess:
        break;
      case slam::TriangulationStatus::kSmallAngle:
        ++summary.num_tracks_small_angle;
        continue;
      case slam::TriangulationStatus::kBehindCamera:
        ++summary.num_tracks_behind_camera;
        continue;
      case slam::TriangulationStatus::kLargeError:
      case slam::TriangulationStatus::kTooFewObservations:
        ++summary.num_tracks_large_error;
        continue;
      case slam::TriangulationStatus::kDegenerate:
        ++summary.num_tracks_degenerate;
        continue;
    }
    const int landmark = static_cast<int>(state.landmarks_in_enu.size());
    state.landmarks_in_enu.push_back(result.point_in_world);
    landmark_track_ids.push_back(track_id);
    for (size_t j = 0; j < members.size(); ++j) {
      if (result.is_inlier[j]) {
        bundle_observations.push_back({members[j].first, members[j].second, landmark});
      } else {
        rejected_observations.push_back({members[j].first, members[j].second, landmark});
      }
    }
  }
  summary.num_landmarks_triangulated = static_cast<int>(state.landmarks_in_enu.size());
  summary.num_observations_rejected_by_triangulation =
      static_cast<int>(rejected_observations.size());
  summary.triangulation_seconds = SecondsSince(stage_start);
  // Without observations the bundle adjustment and the refinement would only solve the pose
  // graph's problem again (the whole-drive odometer calibration asks for none).
  if (bundle_observations.empty() && rejected_observations.empty()) {
    summary.bundle_initial_cost = summary.bundle_final_cost = summary.pose_graph_final_cost;
    summary.refinement_initial_cost = summary.final_cost = summary.pose_graph_final_cost;
    absl::StrAppend(&summary.reason, " bundle=SKIPPED refinement=SKIPPED (no observations)");
    return finish(true);
  }

  // Builds the full problem over `observations`: reprojection with a robust loss plus the
  // motion factors.
  const geo::Rigid3d& camera_from_vehicle = calibration.camera_from_vehicle;
  const auto build_bundle = [&](const std::vector<BundleObservation>& observations,
                                ceres::Problem* problem) {
    AddMotionFactors(keyframes, options, &state, problem);
    const double loss_scale = options.reprojection_loss_scale_px / options.keypoint_sigma_px;
    ceres::LossFunction* loss = nullptr;
    if (options.reprojection_loss == LossFunction::kHuber) {
      loss = new ceres::HuberLoss(loss_scale);
    } else {
      loss = new ceres::CauchyLoss(loss_scale);
    }
    for (const BundleObservation& observation : observations) {
      slam::PoseParameters& pose = state.keyframes[observation.keyframe].pose;
      problem->AddResidualBlock(
          slam::ReprojectionCostFunctor::Create(
              intrinsics, camera_from_vehicle,
              keyframes[observation.keyframe].observations[observation.input_index].keypoint_px,
              options.keypoint_sigma_px),
          loss, pose.rotation(), pose.translation(),
          state.landmarks_in_enu[observation.landmark].data());
    }
    if (observations.empty()) delete loss;
  };

  // (c) Robust bundle adjustment over poses and landmarks, motion factors kept.
  stage_start = Clock::now();
  {
    ceres::Problem problem;
    build_bundle(bundle_observations, &problem);
    const bool usable = SolveStage(
        "bundle",
        SolverOptions(options, options.bundle_max_iterations),
        &problem,
        &summary.bundle_initial_cost, &summary.bundle_final_cost, &summary.bundle_iterations,
        &summary.reason);
    summary.bundle_seconds = SecondsSince(stage_start);
    if (!usable) return finish(false);
  }

  // (d) Outlier removal: every observation of a landmark is judged by its reprojection
  // error after bundle adjustment (those the triangulation rejected get back in if they now
  // fit); then landmarks left with too few observations are dropped.
  stage_start = Clock::now();
  camera_from_enu = CameraFromEnu(state, camera_from_vehicle);
  const double max_squared_error_px =
      options.max_reprojection_error_px * options.max_reprojection_error_px;
  const auto fits = [&](const BundleObservation& observation) {
    const Eigen::Vector3d point_in_camera =
        camera_from_enu[observation.keyframe] * state.landmarks_in_enu[observation.landmark];
    if (point_in_camera.z() < triangulation.min_depth_m) return false;
    const Eigen::Vector2d& keypoint_px =
        keyframes[observation.keyframe].observations[observation.input_index].keypoint_px;
    return (intrinsics.Project(point_in_camera) - keypoint_px).squaredNorm() <=
           max_squared_error_px;
  };
  std::vector<int> landmark_observation_counts(state.landmarks_in_enu.size(), 0);
  std::vector<BundleObservation> candidates;
  candidates.reserve(bundle_observations.size() + rejected_observations.size());
  int num_bundle_observations_fitting = 0;
  for (const BundleObservation& observation : bundle_observations) {
    if (!fits(observation)) continue;
    candidates.push_back(observation);
    ++num_bundle_observations_fitting;
  }
  for (const BundleObservation& observation : rejected_observations) {
    if (fits(observation)) candidates.push_back(observation);
  }
  for (const BundleObservation& observation : candidates) {
    ++landmark_observation_counts[observation.landmark];
  }
  std::vector<BundleObservation> inliers;
  inliers.reserve(candidates.size());
  int num_restored_kept = 0;
  for (size_t j = 0; j < candidates.size(); ++j) {
    const BundleObservation& observation = candidates[j];
    if (landmark_observation_counts[observation.landmark] < options.min_track_length) continue;
    inliers.push_back(observation);
    if (static_cast<int>(j) >= num_bundle_observations_fitting) ++num_restored_kept;
  }
  for (int count : landmark_observation_counts) {
    if (count < options.min_track_length) ++summary.num_landmarks_removed;
  }
  summary.num_observations_restored = num_restored_kept;
  summary.num_observations_removed = static_cast<int>(bundle_observations.size()) -
                                     (static_cast<int>(inliers.size()) - num_restored_kept);
  summary.num_observations_kept = static_cast<int>(inliers.size());
  summary.num_landmarks = summary.num_landmarks_triangulated - summary.num_landmarks_removed;
  summary.outlier_removal_seconds = SecondsSince(stage_start);

  // Final refinement on the inliers.
  stage_start = Clock::now();
  {
    ceres::Problem problem;
    build_bundle(inliers, &problem);
    const bool usable = SolveStage(
        "refinement",
        SolverOptions(options, options.refinement_max_iterations),
        &problem, &summary.refinement_initial_cost, &summary.final_cost,
        &summary.refinement_iterations, &summary.reason);
    summary.refinement_seconds = SecondsSince(stage_start);
    if (!usable) return finish(false);
  }

  // Output: landmarks by track id (the map kept them sorted), inliers per keyframe.
  camera_from_enu = CameraFromEnu(state, camera_from_vehicle);
  std::vector<std::vector<int>> kept_inputs(keyframes.size());
  double sum_squared_error_px = 0.0;
  for (const BundleObservation& observation : inliers) {
    kept_inputs[observation.keyframe].push_back(observation.input_index);
    const Eigen::Vector3d point_in_camera =
        camera_from_enu[observation.keyframe] * state.landmarks_in_enu[observation.landmark];
    sum_squared_error_px +=
        (intrinsics.Project(point_in_camera) -
         keyframes[observation.keyframe].observations[observation.input_index].keypoint_px)
            .squaredNorm();
  }
  summary.final_rms_reprojection_error_px =
      inliers.empty() ? 0.0 : std::sqrt(sum_squared_error_px / inliers.size());
  estimate.inlier_observations.resize(keyframes.size());
  for (int k = 0; k < num_keyframes; ++k) {
    std::sort(kept_inputs[k].begin(), kept_inputs[k].end());
    for (int i : kept_inputs[k]) {
      estimate.inlier_observations[k].push_back(keyframes[k].observations[i]);
    }
  }
  for (size_t landmark = 0; landmark < state.landmarks_in_enu.size(); ++landmark) {
    const int count = landmark_observation_counts[landmark];
    if (count < options.min_track_length) continue;
    estimate.landmarks.push_back(
        {landmark_track_ids[landmark], state.landmarks_in_enu[landmark], count});
  }
  return finish(true);
}

}  // namespace semedge::vehicle_sim
