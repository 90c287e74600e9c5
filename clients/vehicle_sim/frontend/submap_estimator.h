// Per-submap optimization of the vehicle frontend (paper III.A): a pose graph of wheel
// odometry and GPS, triangulation of the tracked landmarks, robust bundle adjustment,
// outlier removal and a final refinement. No loop closure inside a submap. The GPS error is
// modelled as consumer receivers make it: a bias per keyframe that wanders as a first-order
// Gauss-Markov process, plus white noise per fix (Options::gps_bias_model).
//
// Example:
//   SubmapEstimator::Options options;
//   options.keypoint_sigma_px = 0.5;
//   absl::StatusOr<SubmapEstimate> estimate =
//       SubmapEstimator::Estimate(calibration, keyframes, options);
//   if (!estimate.ok()) return estimate.status();          // invalid input
//   LOG(INFO) << estimate->summary.BriefReport();          // success and reason inside

#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "clients/vehicle_sim/world/world_types.h"
#include "common/geo/rigid3.h"
#include "common/slam/triangulation.h"
#include "common/submap/submap.h"

namespace semedge::vehicle_sim {

// Identity of a landmark track; the tracker keeps it unique within a session.
using TrackId = TypedId<struct TrackTag>;

// A GPS fix already in the local ENU frame of the submap.
struct EnuGpsFix {
  // Antenna position, m.
  Eigen::Vector3d antenna_in_enu = Eigen::Vector3d::Zero();
  // Total standard deviation per ENU axis as the receiver reports it, m. Used only by the
  // independent-fix model (SubmapEstimator::Options::gps_bias_model = false): a receiver's
  // figure lumps bias and white noise together, so the bias model takes both from its
  // options instead and ignores this (it must still be positive).
  Eigen::Vector3d sigma_m = Eigen::Vector3d::Constant(1.5);
};

struct TrackObservation {
  TrackId track_id;
  // Image position (origin at the top-left corner of the top-left pixel), px.
  Eigen::Vector2d keypoint_px = Eigen::Vector2d::Zero();
};

struct KeyframeInput {
  int64_t stamp_ns = 0;
  // Wheel odometry since the previous keyframe (ignored for the first keyframe).
  submap::Odometry odometry;
  std::optional<EnuGpsFix> gps;
  // Initial guess, e.g. from dead reckoning.
  geo::Rigid3d enu_from_vehicle;
  // At most one observation per track.
  std::vector<TrackObservation> observations;
};

struct EstimatedLandmark {
  TrackId track_id;
  Eigen::Vector3d point_in_enu = Eigen::Vector3d::Zero();
  int num_observations = 0;
};

struct SubmapEstimatorSummary {
  bool success = false;
  // Why the estimate is (not) usable, with the termination of each solver stage.
  std::string reason;

  int num_keyframes = 0;
  int num_gps_fixes = 0;
  int num_tracks = 0;
  // Tracks seen in fewer than Options::min_track_length keyframes.
  int num_tracks_too_short = 0;
  // Tracks rejected by the triangulation, by cause.
  int num_tracks_small_angle = 0;
  int num_tracks_behind_camera = 0;
  int num_tracks_large_error = 0;
  int num_tracks_degenerate = 0;
  int num_landmarks_triangulated = 0;
  // Landmarks left with too few observations after outlier removal.
  int num_landmarks_removed = 0;
  int num_landmarks = 0;

  int num_observations_input = 0;
  // Observations of triangulated landmarks that the triangulation rejected.
  int num_observations_rejected_by_triangulation = 0;
  // Of those, observations that fit the bundle-adjusted landmark and were taken back.
  int num_observations_restored = 0;
  // Triangulation inliers dropped after bundle adjustment (large error or with a removed
  // landmark).
  int num_observations_removed = 0;
  int num_observations_kept = 0;

  double pose_graph_initial_cost = 0.0;
  double pose_graph_final_cost = 0.0;
  int pose_graph_iterations = 0;
  double bundle_initial_cost = 0.0;
  double bundle_final_cost = 0.0;
  int bundle_iterations = 0;
  double refinement_initial_cost = 0.0;
  double final_cost = 0.0;
  int refinement_iterations = 0;

  // Root mean square reprojection error of the kept observations, px.
  double final_rms_reprojection_error_px = 0.0;
  // Estimated odometry calibration: true distance = scale * measured; measured yaw change =
  // true + bias * duration.
  double odometry_scale = 1.0;
  double yaw_rate_bias_radps = 0.0;
  // The body's pitch against the road (Options::body_pitch_rad, or its estimate), rad.
  double body_pitch_rad = 0.0;

  double pose_graph_seconds = 0.0;
  double triangulation_seconds = 0.0;
  double bundle_seconds = 0.0;
  double outlier_removal_seconds = 0.0;
  double refinement_seconds = 0.0;
  double total_seconds = 0.0;

  std::string BriefReport() const;
};

struct SubmapEstimate {
  // Optimized pose per input keyframe.
  std::vector<geo::Rigid3d> enu_from_vehicle;
  // With the GPS bias model and at least one fix, the estimated GPS bias per input keyframe
  // (fix = antenna + bias + white noise), m; else empty. Only its changes within the submap
  // are well observed: its mean trades against the submap's position, held only by the
  // bias prior.
  std::vector<Eigen::Vector3d> gps_bias_in_enu;
  // Sorted by track id.
  std::vector<EstimatedLandmark> landmarks;
  // Per keyframe, the observations of `landmarks` that survived outlier removal, in input
  // order.
  std::vector<std::vector<TrackObservation>> inlier_observations;
  SubmapEstimatorSummary summary;
};

class SubmapEstimator {
 public:
  enum class LossFunction { kHuber, kCauchy };

  struct Options {
    // Standard deviation of keypoint positions, px.
    double keypoint_sigma_px = 1.0;
    // Robust loss on reprojection errors and its scale, px.
    LossFunction reprojection_loss = LossFunction::kHuber;
    double reprojection_loss_scale_px = 2.0;
    // Observations with a larger reprojection error after bundle adjustment are outliers, px.
    double max_reprojection_error_px = 3.0;
    // Tracks seen in fewer keyframes are not triangulated, and landmarks left with fewer
    // observations after outlier removal are dropped.
    int min_track_length = 3;
    // Triangulation checks (angle, depth, error); min_num_observations is raised to
    // min_track_length.
    slam::Triangulator::Options triangulation = DefaultTriangulationOptions();

    // Odometry noise per keyframe step: sigma = fixed + per_m * distance, in m (odometer
    // units) and rad. The defaults are about twice the white noise of the simulated wheel
    // odometry (clients/vehicle_sim/drive/sensor_models.h) and of common automotive wheel
    // odometry; looser sigmas hand the relative pose to the camera alone, which drifts more
    // (about +25 % relative pose error over 100 m at twice these values).
    double odometry_distance_sigma_m = 0.002;
    double odometry_distance_sigma_per_m = 0.002;
    double odometry_yaw_sigma_rad = 0.0005;
    double odometry_yaw_sigma_per_m_rad = 0.0002;
    // Sideways slip of the vehicle origin (rear axle) per step, m; it also bounds how far the
    // heading may turn away from the direction of travel.
    double odometry_lateral_sigma_m = 0.005;
    // Vertical motion per step off the arc that follows half the pitch change (the body
    // pitching on its suspension; the simulated vehicles do not), m. On the Vaduz drives
    // (scripts/bench.sh sim) 0.002 against 0.02 brings the error over 100 m from 0.175 to
    // 0.168 m.
    double odometry_vertical_sigma_m = 0.002;
    // Roll and pitch change per step, rad.
    double odometry_roll_pitch_sigma_rad = 0.005;
    // Estimate an odometer scale and a yaw-rate bias per submap, with priors around 1 and 0.
    bool estimate_odometry_calibration = true;
    // Prior standard deviation of the odometer scale (unitless) and yaw-rate bias, rad/s.
    double odometry_scale_prior_sigma = 0.05;
    double yaw_rate_bias_prior_sigma_radps = 0.02;
    // The body's pitch against the road, nose up (its load pitches it), rad: the vehicle
    // drives along a direction this far below its x axis. Held, unless estimated.
    double body_pitch_rad = 0.0;
    // Estimate the body's pitch, with a prior around body_pitch_rad. The camera's view of
    // the landmarks tells the direction it moves in from the direction it looks in; the
    // odometry's motion along the road ties the first to the road.
    bool estimate_body_pitch = false;
    double body_pitch_prior_sigma_rad = 0.02;

    // GPS antenna position in the vehicle frame, m.
    Eigen::Vector3d gps_antenna_in_vehicle = Eigen::Vector3d::Zero();
    // GPS error model. With the bias model, fix = antenna + bias + white noise, the bias a
    // state per keyframe that follows a first-order Gauss-Markov process per ENU axis (as
    // consumer receivers and the simulator's GpsModel,
    // clients/vehicle_sim/drive/sensor_models.h); EnuGpsFix::sigma_m is ignored. Without it,
    // fixes are independent with EnuGpsFix::sigma_m: hundreds of them then pull the
    // trajectory's shape and scale along with a bias that drifts within the submap.
    bool gps_bias_model = true;
    // Stationary standard deviation of the bias per horizontal axis, m.
    double gps_bias_sigma_m = 1.5;
    // Vertical bias and white noise relative to the horizontal ones (unitless; as
    // GpsModel::Options::vertical_factor).
    double gps_bias_vertical_factor = 2.0;
    // Correlation time of the bias, s.
    double gps_bias_correlation_s = 60.0;
    // White noise per fix and horizontal axis, m.
    double gps_white_sigma_m = 0.3;
    // Huber scale of the GPS residuals (of the white noise with the bias model), in standard
    // deviations.
    double gps_loss_scale_sigmas = 3.0;
    // With fewer GPS fixes or a smaller spread of them, m, the first pose's rotation (and
    // without any fix, also its position) is held at the initial guess.
    int min_gps_fixes = 3;
    double min_gps_extent_m = 20.0;
    // Weak prior that each keyframe stands about level, rad; 0 disables it. Without it
    // nothing holds the roll of a submap on a straight road (on the built-in town's hills
    // merged sessions then disagree by twice as much, services/merge tests). Every keyframe
    // adds its own, so a tight one pulls whole roads level: at 0.05 rad the submaps kept
    // half the roads' crossfall and flattened their grades, and on the Vaduz drives
    // (scripts/bench.sh sim) the error over 100 m was 0.168 m against 0.150 m at 0.1-0.2
    // and 0.145 m without; on the standard scenario (semedge-eval) the merged keyframes'
    // mean absolute roll error fell from 5.1 to 3.3 mrad and the map's relative F1 at
    // 0.1 m rose from 0.758 to 0.769 (0.4: 0.772, but 0.903 of the dashes apart against
    // 0.910). A prior on the roll alone (0.05 rad) gave 0.203 m.
    double tilt_prior_sigma_rad = 0.2;

    // Solver iteration limits per stage.
    int pose_graph_max_iterations = 50;
    int bundle_max_iterations = 20;
    int refinement_max_iterations = 10;
    // Relative decrease of the cost at which a stage stops (Ceres function_tolerance).
    double function_tolerance = 1e-6;
    // Initial Levenberg-Marquardt trust region (Ceres initial_trust_region_radius; unitless,
    // the inverse of the first damping). Ceres' default of 1e4 damps the weakly held
    // directions (the submap's position against the GPS bias, the odometer scale) so much
    // that each stage crawls for 8-12 iterations; from 1e8 the first steps are nearly
    // Gauss-Newton and a stage takes 3-5 (same solutions), and a step that fails shrinks the
    // region as usual.
    double initial_trust_region_radius = 1e8;
    // Solver threads; 1 keeps results bitwise reproducible.
    int num_threads = 1;

    absl::Status Validate() const;

    static slam::Triangulator::Options DefaultTriangulationOptions();
  };

  // Invalid options, calibration or keyframes give INVALID_ARGUMENT naming the field; a
  // solver failure gives an estimate whose summary says success = false and why.
  static absl::StatusOr<SubmapEstimate> Estimate(const submap::CameraCalibration& calibration,
                                                 const std::vector<KeyframeInput>& keyframes,
                                                 const Options& options);
};

}  // namespace semedge::vehicle_sim
