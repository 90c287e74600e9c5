#pragma once

// Per-tile co-registration of sessions (paper III.B; ../shared/DESIGN.md "Merge"): the step
// that turns many GPS-noisy drives into one consistent frame. Transport-free: no database,
// no gRPC; the worker loads the submaps of a tile (plus margin) and stores the result.
//
//  1. Rough global poses from the submaps' anchors (or from the previous solution).
//  2. For each keyframe, the nearest keyframe of every other submap (other sessions, and
//     the session's own other submaps) by rough position, within distance and heading
//     gates, and of submaps driving the other way the keyframe that looks back at what it
//     sees (the landmarks beside a road are seen from both ways); descriptor matching
//     (Hamming, ratio and mutual checks) of its landmarks against those of the other
//     keyframe and its covisible keyframes; RANSAC PnP (OpenCV) of its keypoints against
//     the matched landmarks; accepted on inlier count and reprojection error -> loop
//     closures (relative poses).
//  3. Outlier rejection: per submap pair, the closures must agree on how the two submaps
//     sit relative to each other (a consensus vote); then a multi-session pose graph
//     (Ceres, SE(3) with a quaternion manifold): the submaps' own relative poses between
//     consecutive keyframes and, by wheel odometry, between a session's consecutive
//     submaps, GPS with a Gauss-Markov bias per session (or independent fixes
//     with their covariance), a weak gravity prior, and the closures under a Huber loss,
//     relaxed and gated in rounds so that wrong closures are dropped before they bend the
//     map.
//  4. Robust bundle adjustment over intra- and inter-session observations, with the
//     landmarks matched by accepted closures merged, and outlier observations removed.
//
// Deterministic: the same request gives the same result (single-threaded Ceres, sorted
// iteration, OpenCV's RANSAC with its fixed seed).
//
//   MergeCore core(MergeCore::Options{});
//   const TileFrame frame = TileFrame::ForTile(tile);
//   MergeRequest request;
//   request.frame_origin = frame.origin();
//   request.region = region;                            // optional: the tile plus margin
//   for (const submap::Submap& s : submaps) request.submaps.push_back(&s);
//   absl::StatusOr<MergeResult> result = core.Merge(request);
//   if (!result.ok()) return result.status();           // invalid input
//   LOG(INFO) << result->summary.BriefReport();         // counts and reason inside
//   for (const AlignedKeyframe& kf : result->keyframes) {
//     Store(kf.id, frame.ToGlobal(kf.tile_from_vehicle));
//   }

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/geo/local_frame.h"
#include "common/geo/rigid3.h"
#include "common/geo/tile_math.h"
#include "common/slam/cost_functors.h"
#include "common/submap/submap.h"
#include "services/merge/descriptor_matcher.h"
#include "services/merge/merge_types.h"
#include "services/merge/tile_frame.h"

namespace semedge::merge {

struct MergeRequest {
  // Origin of the ENU frame of the result, normally TileFrame::TileCenter(tile).
  geo::Wgs84 frame_origin;
  // The submaps that overlap the tile and its margin (not owned; must outlive the call).
  std::vector<const submap::Submap*> submaps;
  // Keyframes whose rough position lies outside this box (WGS84) are left out, with their
  // observations; unset: all keyframes.
  std::optional<geo::LonLatBox> region;
  // Warm start: the previous solution's poses. Keyframes found here start from them; the
  // others of the same submap move along with their nearest warm keyframe.
  std::map<KeyframeId, GlobalPose> previous;
};

// A verified relative pose between a keyframe of one submap and the nearest keyframe of
// another (paper III.B: "loop closure constraints").
struct LoopClosure {
  // The keyframe whose keypoints were matched.
  KeyframeId query;
  // The keyframe of the other submap around which the landmarks were gathered.
  KeyframeId reference;
  // PnP result: the query vehicle's pose in the reference vehicle's frame.
  geo::Rigid3d reference_from_query;
  // Descriptor matches, and those RANSAC kept.
  int num_matches = 0;
  int num_inliers = 0;
  // Root mean square reprojection error of the inliers, px.
  double rms_error_px = 0.0;
  // The inlier matches: (landmark index in the query's submap, landmark index in the
  // reference's submap). Accepted closures merge these landmarks.
  std::vector<std::pair<uint32_t, uint32_t>> landmark_pairs;
};

// Matching statistics per pair of sessions (a session with itself: its own submaps).
struct SessionPairSummary {
  std::string session_a;
  std::string session_b;
  // Keyframe pairs for which matching was tried ...
  int num_tried = 0;
  // ... and candidates left untried beside verified closures of the same two submaps
  // (MergeCore::Options::min_closure_spacing_m).
  int num_covered = 0;
  // Closures that passed PnP verification.
  int num_verified = 0;
  // Closures that survived the consensus vote and the pose-graph gating.
  int num_accepted = 0;

  // Registration success rate: accepted closures per tried keyframe pair.
  double success_rate() const {
    return num_tried > 0 ? static_cast<double>(num_accepted) / num_tried : 0.0;
  }
};

// What FindLoopClosures produces; Optimize consumes it (tests may alter the closures
// between the two to probe the outlier rejection).
struct LoopClosureSet {
  std::vector<LoopClosure> closures;
  // Keyframe pairs tried, per session pair (sorted session ids) ...
  std::map<std::pair<std::string, std::string>, int> num_tried;
  // ... and candidate pairs left untried beside verified closures of the same two submaps.
  std::map<std::pair<std::string, std::string>, int> num_covered;
  // Why tried pairs failed.
  int num_too_few_matches = 0;
  int num_pnp_failed = 0;
  int num_too_few_inliers = 0;
  int num_large_error = 0;
  double seconds = 0.0;
};

struct MergeSummary {
  bool success = false;
  // Why the result is (not) usable, with the termination of each solver stage.
  std::string reason;

  int num_submaps = 0;
  int num_sessions = 0;
  int num_keyframes = 0;
  // Keyframes outside MergeRequest::region, left out.
  int num_keyframes_outside_region = 0;
  // Keyframes that started from MergeRequest::previous.
  int num_keyframes_warm_started = 0;

  // Loop closures.
  int num_pairs_tried = 0;
  // Candidate pairs left untried beside verified closures (Options::min_closure_spacing_m).
  int num_pairs_covered = 0;
  int num_closures_verified = 0;
  // Closures naming keyframes not in the merge, or two keyframes of one submap (only with
  // altered closure sets).
  int num_closures_unknown = 0;
  int num_closures_rejected_by_consensus = 0;
  int num_closures_rejected_by_gating = 0;
  int num_closures_accepted = 0;
  std::vector<SessionPairSummary> session_pairs;

  // Pose graph.
  double pose_graph_initial_cost = 0.0;
  double pose_graph_final_cost = 0.0;
  int pose_graph_iterations = 0;
  int pose_graph_rounds = 0;
  // Consecutive submaps of a session joined by wheel odometry, and links left out
  // (Options::link_consecutive_submaps).
  int num_submap_links = 0;
  int num_submap_links_skipped = 0;
  // The keyframes fall into this many groups that nothing but GPS places relative to each
  // other: no accepted closure and no odometry link joins a submap of one group to a submap
  // of another (e.g. roads of the tile that meet only beyond its margin). The tile's shape
  // across groups is then only as good as the GPS of their sessions; 1 when all are joined,
  // 0 without keyframes.
  int num_joined_groups = 0;
  // Keyframes of the largest group.
  int largest_group_keyframes = 0;
  // With several groups: the horizontal distance between the nearest two keyframes of
  // different groups, m (0 with one group). Metres: sessions on one road that no closure
  // joined; tens or hundreds: roads of the tile that meet only beyond its margin.
  double nearest_group_gap_m = 0.0;
  // Of the accepted closures after the pose graph: root mean square translation error, m,
  // and rotation error, rad.
  double closure_rms_translation_m = 0.0;
  double closure_rms_rotation_rad = 0.0;
  // Each session's odometry calibration after the final solve: its odometer scale
  // (Options::session_scale_sigma), how much longer the merge makes its drive than the
  // submaps and odometry say (1: as uploaded); its body's pitch against the road, nose up,
  // rad (Options::session_body_pitch_sigma_rad; 0: level).
  std::map<std::string, double> session_scales;
  std::map<std::string, double> session_body_pitches_rad;

  // Bundle adjustment.
  int num_landmarks = 0;
  // Landmarks of one submap merged into one of another (paper III.B: duplicate map points).
  int num_landmarks_merged = 0;
  // Landmark pairs of accepted closures not merged: too far apart after the pose graph, or
  // would join two landmarks of one submap.
  int num_landmark_merges_refused = 0;
  int num_observations = 0;
  // Of those, observations across sessions (of a merged landmark from another session).
  int num_inter_session_observations = 0;
  int num_observations_removed = 0;
  double bundle_initial_cost = 0.0;
  double bundle_final_cost = 0.0;
  int bundle_iterations = 0;
  // Over the kept observations after the final solve, px.
  double rms_reprojection_error_px = 0.0;

  double prepare_seconds = 0.0;
  double matching_seconds = 0.0;
  double pose_graph_seconds = 0.0;
  double bundle_seconds = 0.0;
  double total_seconds = 0.0;

  // The largest |scale - 1| of session_scales (0 without sessions).
  double max_session_scale_change() const;
  // Keyframes per second over the whole merge.
  double keyframes_per_second() const {
    return total_seconds > 0 ? num_keyframes / total_seconds : 0.0;
  }
  std::string BriefReport() const;
};

struct AlignedKeyframe {
  KeyframeId id;
  std::string session_id;
  int64_t stamp_ns = 0;
  // The aligned pose in the frame of MergeRequest::frame_origin (TileFrame::ToGlobal gives
  // WGS84).
  geo::Rigid3d tile_from_vehicle;
  // The rough pose it started from (anchor or previous solution).
  geo::Rigid3d initial_tile_from_vehicle;
};

// What became of one loop closure.
enum class ClosureStatus {
  kAccepted,
  // Names a keyframe that is not part of the merge.
  kUnknownKeyframe,
  // Disagreed with the other closures between the same two submaps.
  kRejectedByConsensus,
  // Beyond the gates after a pose-graph relaxation.
  kRejectedByGating,
};

const char* ClosureStatusName(ClosureStatus status);

struct MergeResult {
  geo::Wgs84 frame_origin;
  // Sorted by id.
  std::vector<AlignedKeyframe> keyframes;
  // Per closure of the LoopClosureSet, in its order.
  std::vector<ClosureStatus> closure_status;
  MergeSummary summary;

  // The keyframe's pose, or null.
  const AlignedKeyframe* Find(const KeyframeId& id) const;
  // All poses in WGS84, for storage or as the next MergeRequest::previous.
  std::map<KeyframeId, GlobalPose> GlobalPoses() const;
};

class MergeCore {
 public:
  struct Options {
    // --- Incremental merges.
    // Keyframes that start from MergeRequest::previous keep those poses (held constant in
    // the pose graph and the bundle adjustment, and not matched among themselves), so that
    // adding a session costs about what that session brings. Off: every merge re-estimates
    // the whole tile (the previous solution only starts it); the joint problem grows faster
    // than linearly with the sessions that share the roads.
    bool hold_warm_started = false;

    // --- Candidate keyframe pairs (rough global poses).
    // Largest horizontal distance between the rough positions of two keyframes, m (GPS
    // errors of two sessions add up: a few metres).
    double max_candidate_distance_m = 15.0;
    // Largest difference of heading, deg (the landmarks seen driving the other way differ
    // in where they are seen from: see the opposite-way candidates below).
    double max_candidate_heading_deg = 45.0;
    // Other submaps driving the same way matched per keyframe at most, the nearest first:
    // with many sessions in a tile a few links per keyframe suffice, and the matching stays
    // linear in the sessions.
    int max_candidates_per_keyframe = 6;
    // Also match keyframes of other submaps driving the opposite way (a landmark beside the
    // road is seen from both directions): per keyframe, at most this many submaps (0: none),
    // by their keyframe nearest to the point this far ahead of it, m, within the distance
    // and heading gates (against the reversed heading). The two views overlap best about
    // twice the mid range of the landmarks apart.
    int max_opposite_candidates_per_keyframe = 1;
    // A candidate pair is not tried where three verified closures between the same two
    // submaps came from keyframes within this distance of the one whose candidates are being
    // tried (rough positions), m (0: every candidate is tried). A few closures along each
    // overlap place the submaps for the pose graph and join their landmarks
    // (merge_duplicates finds the rest); one per keyframe costs matching and pose-graph time
    // and adds nothing. Three, so that two right ones outvote a wrong one in the consensus
    // vote. README ("Merge, reconstruct, serving") has the figures.
    double min_closure_spacing_m = 20.0;
    double opposite_candidate_ahead_m = 35.0;
    // Also close loops between submaps of one session (consecutive submaps share no
    // landmarks, only the odometry of link_consecutive_submaps; where a submap's last
    // keyframes carry no observations, as the simulator's do, such closures rarely verify).
    bool match_within_session = true;

    // --- Descriptor matching.
    // Landmarks of up to this many covisible keyframes of the reference keyframe join its
    // own in the matching set...
    int max_covisible_keyframes = 8;
    // ... those that share at least this many landmarks with it.
    int min_covisible_landmarks = 3;
    DescriptorMatcher::Options matching;

    // --- PnP verification (OpenCV solvePnPRansac).
    int pnp_max_iterations = 200;
    // RANSAC inlier threshold, px (loose: the other submap's landmarks carry their own
    // triangulation error).
    double pnp_reprojection_threshold_px = 4.0;
    double pnp_confidence = 0.999;
    // Fewest inliers, and fewest inliers per descriptor match, of an accepted closure.
    int min_pnp_inliers = 10;
    double min_pnp_inlier_ratio = 0.3;
    // Largest root mean square reprojection error of the inliers, px.
    double max_pnp_rms_error_px = 2.5;
    // Largest distance between the two keyframes of a closure, m, beyond the distance
    // expected (opposite_candidate_ahead_m for keyframes facing opposite ways, else 0).
    double max_closure_distance_m = 30.0;

    // --- Consensus vote per submap pair: two closures agree when the relative placements
    // of the two submaps they imply differ by less than
    // consensus_translation_m + consensus_translation_per_m * (distance between the query
    // keyframes) and consensus_rotation_deg.
    double consensus_translation_m = 0.75;
    double consensus_translation_per_m = 0.01;
    double consensus_rotation_deg = 3.0;

    // --- Pose graph.
    // Standard deviations of a closure's translation (m) and rotation (rad).
    double closure_translation_sigma_m = 0.15;
    double closure_rotation_sigma_rad = 0.01;
    // Huber scale of the closure residuals, in standard deviations.
    double closure_loss_scale = 3.0;
    // After each relaxation, closures whose error exceeds these are dropped (m, deg).
    double gate_translation_m = 0.6;
    double gate_rotation_deg = 2.5;
    // Relaxation rounds at most; each but the last drops the closures beyond the gates and,
    // if it dropped any, another round follows.
    int max_pose_graph_rounds = 4;
    // The submaps' own relative poses between consecutive keyframes: standard deviations
    // per axis of the earlier keyframe's vehicle frame (x forward, y left, z up), fixed plus
    // per metre between the keyframes. The simulated frontend (clients/vehicle_sim/frontend)
    // errs from one keyframe to the next (4.7 m on the Vaduz drives) by 0.6 cm along, 2.1 cm
    // sideways, 0.7 cm up, 1.3 mrad in roll and pitch and 0.5 mrad in yaw, and over 16 steps
    // (72 m) by 7, 6 and 9 cm and 4, 4 and 1.7 mrad; the defaults give 1.1, 2.5 and 0.8 cm and
    // 1.3 mrad (one figure for all axes) at a 5 m step, a little above the one-step errors,
    // so that the chain of steps holds the submap's shape about as well as the frontend
    // knows it. Looser sigmas (formerly 3-10 times these sideways and in rotation) let each
    // session's GPS bias bend it.
    Eigen::Vector3d submap_translation_sigma_m = Eigen::Vector3d(0.006, 0.02, 0.006);
    Eigen::Vector3d submap_translation_sigma_per_m = Eigen::Vector3d(0.001, 0.001, 0.0005);
    // Of the relative rotation, rad, fixed plus per metre.
    double submap_rotation_sigma_rad = 0.0008;
    double submap_rotation_sigma_per_m_rad = 0.0001;
    // Also the wheel odometry between consecutive keyframes (slam::WheelOdometryCostFunctor):
    // its heading change is better than the submap's relative rotation.
    bool wheel_odometry = true;
    // Also the wheel odometry from the last keyframe of a session's submap to the first of
    // its next one (Odometry of a submap's first keyframe), so that a session's submaps stay
    // joined; left out where it disagrees with their rough distance by more than
    // link_max_distance_disagreement_m plus 10 % (older recordings carry zero there; rough
    // positions of two submaps differ by their GPS errors), or where a session has two
    // submaps of one sequence number.
    bool link_consecutive_submaps = true;
    double link_max_distance_disagreement_m = 2.5;
    // Its standard deviations; the distance's grows by the per-metre part (the odometer's
    // residual scale error).
    slam::WheelOdometrySigmas odometry_sigmas = DefaultOdometrySigmas();
    double odometry_distance_sigma_per_m = 0.003;
    // Each session's odometer scale is a state of the merge, shared by its submaps' own
    // steps and its wheel odometry, under a prior of 1 with this standard deviation (0: held
    // at 1, the submaps' steps taken as the frontend scaled them). The frontend knows each
    // drive's scale to about 0.1 % (clients/vehicle_sim: the ground's scale, scattered by
    // 0.07-0.15 % per drive); where sessions share a road, the closures between them then
    // stretch a session as a whole instead of bending its chain of steps against the others.
    // On the standard scenario (semedge-eval, seeds 1, 2, 3) relative F1@0.1 0.818, 0.744,
    // 0.751 against 0.798, 0.696, 0.714 held at 1, the merged keyframes' error per tile
    // 0.067, 0.109, 0.148 m against 0.082, 0.137, 0.163 m. Other sigmas were better on one
    // seed and worse on another: 0.001 gave F1 0.824, 0.685, 0.761; 0.003 0.809, 0.753, 0.732.
    double session_scale_sigma = 0.002;
    // Each session's body pitch against the road (nose up, slam::WheelOdometryCostFunctor's
    // third calibration entry) is a state too, under a prior of level with this standard
    // deviation, rad (0: held level). A car's load pitches its body by a few mrad; the
    // frontend estimated it, but submaps do not carry it, and held level every odometry step
    // of a pitched body pulls its keyframes' pitch towards the direction it drives in. With
    // bodies pitched by 1 mrad (sigma; semedge-eval --body_pitch_sigma_mrad 1, seeds 1, 2, 3)
    // relative F1@0.1 0.807, 0.722, 0.759 against 0.800, 0.702, 0.745 held level; level
    // bodies 0.817, 0.741, 0.751 against 0.818, 0.744, 0.751.
    double session_body_pitch_sigma_rad = 0.01;
    // Weak prior on each keyframe's tilt against the submap's own estimate, rad (0: none).
    // Every keyframe adds its own, so it is loose: on the standard scenario (semedge-eval)
    // 0.1 against 0.02 brings the mean absolute roll error from 3.3 to 2.5 mrad and the map's
    // relative F1 at 0.1 m from 0.769 to 0.789; 0.3 gives the same F1 with larger tilt
    // errors (rms 4.1 against 3.3 mrad).
    double gravity_prior_sigma_rad = 0.1;

    // --- GPS.
    // With the bias model, fix = antenna + bias + white noise, the bias a state per
    // keyframe following a first-order Gauss-Markov process per session and axis (as
    // consumer receivers and the simulator's GpsModel); the fixes' reported sigmas are then
    // ignored. Without it, fixes are independent with their reported sigmas: sessions then
    // weigh by their number of keyframes and a bias wandering within the tile bends them.
    bool gps_bias_model = true;
    // Stationary standard deviation of the bias per horizontal axis, m.
    double gps_bias_sigma_m = 1.5;
    // Vertical bias and white noise relative to the horizontal ones.
    double gps_vertical_factor = 2.0;
    // Correlation time of the bias, s.
    double gps_bias_correlation_s = 60.0;
    // White noise per fix and horizontal axis, m.
    double gps_white_sigma_m = 0.3;
    // Huber scale of the GPS residuals, in standard deviations.
    double gps_loss_scale = 3.0;
    // GPS antenna position in the vehicle frame, m.
    Eigen::Vector3d gps_antenna_in_vehicle = Eigen::Vector3d::Zero();

    // --- Bundle adjustment.
    bool bundle_adjustment = true;
    // Standard deviation of keypoint positions, px.
    double keypoint_sigma_px = 0.5;
    // Huber scale of the reprojection error, px.
    double reprojection_loss_scale_px = 1.0;
    // Observations with a larger error after a solve are removed, px.
    double max_reprojection_error_px = 2.5;
    // Solve and remove outliers this many times.
    int bundle_rounds = 2;
    // Landmarks matched by a closure are merged only if, after the pose graph, they lie
    // closer than this plus the per-metre part times their distance from the query camera
    // (triangulated depth is uncertain), m.
    double max_merge_distance_m = 0.5;
    double max_merge_distance_per_m = 0.05;
    // Also merge landmarks of submaps that accepted closures link when they lie within the
    // distance above and their descriptors match (DescriptorMatcher::Options thresholds);
    // closures alone find only what one keyframe's keypoints see.
    bool merge_duplicates = true;
    // Observations of a landmark closer than this to the camera are left out, m.
    double min_depth_m = 0.5;

    // --- Solvers.
    int pose_graph_max_iterations = 100;
    int bundle_max_iterations = 50;
    // Relative decrease of the cost at which a solve stops. The map wants the bundle
    // adjustment converged: on the standard scenario (semedge-eval) 1e-5 gives relative
    // F1@0.1 0.793 against 0.803 (also when only the first bundle round stops early), with 9
    // bundle iterations against 13 on the 44-session tile of scripts/bench.sh merge; 1e-7
    // gives 0.805 with 17 (all measured by Levenberg-Marquardt, before `dogleg`).
    double function_tolerance = 1e-6;
    // The same for the bundle rounds after the first, which start from its converged solution
    // with only the removed outliers' pull gone: on the 44-session tile of scripts/bench.sh
    // merge 1e-4 takes 2 iterations there against 5 (12.4 s against 14.1 s for the merge), with
    // the same standard scenario (semedge-eval: relative F1@0.1 0.806, per-tile keyframe
    // errors unchanged).
    double later_rounds_function_tolerance = 1e-4;
    // From this many keyframes to optimize, SuiteSparse's Cholesky instead of Eigen's. On the
    // tile of scripts/bench.sh merge, 2 cores, Eigen's was faster at 70 keyframes (0.08
    // against 0.10 s) and SuiteSparse's from 229 (0.30-0.35 against 0.41 s; 1162 keyframes:
    // 2.2 against 3.3 s).
    int suite_sparse_min_keyframes = 200;
    // SuiteSparse's solves ordered by nested dissection (slam::NestedDissectionOrdering),
    // not by Ceres's default minimum degree, which fills the factor in more where many
    // sessions share the roads (scripts/bench.sh merge compares the two).
    bool nested_dissection = true;
    // Every solve by Powell's dogleg instead of Levenberg-Marquardt: after a rejected step
    // dogleg shrinks its region on the factorization it has, where Levenberg-Marquardt
    // factors the damped system anew. As good a map on the standard scenario (semedge-eval:
    // relative F1@0.1 0.806 against 0.803) in fewer factorizations: 0.87x the merge time on
    // the 44-session tile of scripts/bench.sh merge, which compares the two at its largest
    // count.
    bool dogleg = true;

    absl::Status Validate() const;
  };

  // Loose where the submaps' truth leaves the planar arc model (sideways motion of several
  // cm per keyframe step), tight on the heading change. Vertically tight, so that each
  // keyframe's pitch follows the grade its positions make (the mesh under the lifted
  // contours is built from them): on the standard scenario (semedge-eval) 3 mm against 5 cm
  // gives relative F1 at 0.1 m 0.800 against 0.789 and 6.5 against 6.8 cm; at 1 mm a
  // random submap without GPS is bent by more than 1 m (MergeCore tests).
  static slam::WheelOdometrySigmas DefaultOdometrySigmas() {
    slam::WheelOdometrySigmas sigmas;
    sigmas.distance_m = 0.01;
    sigmas.yaw_rad = 0.001;
    sigmas.lateral_m = 0.1;
    sigmas.vertical_m = 0.003;
    sigmas.roll_pitch_rad = 0.01;
    return sigmas;
  }

  // `options` must pass Validate() (Merge checks and fails with INVALID_ARGUMENT).
  explicit MergeCore(const Options& options) : options_(options) {}

  // The whole merge: FindLoopClosures, then Optimize.
  absl::StatusOr<MergeResult> Merge(const MergeRequest& request) const;

  // Steps 1-2: rough poses, candidate pairs, matching, PnP.
  absl::StatusOr<LoopClosureSet> FindLoopClosures(const MergeRequest& request) const;

  // Steps 3-4 from the given closures (normally FindLoopClosures' of the same request).
  absl::StatusOr<MergeResult> Optimize(const MergeRequest& request,
                                       const LoopClosureSet& closures) const;

  const Options& options() const { return options_; }

 private:
  Options options_;
};

}  // namespace semedge::merge
