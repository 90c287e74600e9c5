#include "services/merge/merge_core.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <iterator>
#include <limits>
#include <memory>
#include <numeric>
#include <set>
#include <tuple>

#include <ceres/loss_function.h>
#include <ceres/manifold.h>
#include <ceres/normal_prior.h>
#include <ceres/problem.h>
#include <ceres/solver.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/slam/cost_functors.h"
#include "common/slam/nested_dissection.h"
#include "common/slam/pinhole_camera.h"
#include "common/slam/pose_parameters.h"
#include "common/slam/solve.h"
#include "common/submap/validate.h"
#include "services/merge/merge_cost_functors.h"

namespace semedge::merge {
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

constexpr double kDegToRad = M_PI / 180.0;

double YawOf(const geo::Rigid3d& tile_from_vehicle) {
  const Eigen::Vector3d forward = tile_from_vehicle.rotation * Eigen::Vector3d::UnitX();
  return std::atan2(forward.y(), forward.x());
}

double AngleBetween(double a_rad, double b_rad) {
  return std::abs(std::remainder(a_rad - b_rad, 2.0 * M_PI));
}

double RotationAngle(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  return a.normalized().angularDistance(b.normalized());
}

// What the merge knows of one submap.
struct SubmapData {
  const submap::Submap* submap = nullptr;
  int session = 0;
  geo::Rigid3d tile_from_anchor;
  slam::PinholeIntrinsics intrinsics;
  // Per keyframe of the submap: its node, or -1 outside the region.
  std::vector<int> node_of_keyframe;
  // Per landmark: the keyframes (indices in the submap, increasing) that observe it.
  std::vector<std::vector<int>> observers;
  bool has_gps = false;
};

// The descriptor bits that two submaps both send: their descriptors are compared on these.
int CommonDescriptorBits(const SubmapData& a, const SubmapData& b) {
  return std::min(a.submap->descriptor_bits, b.submap->descriptor_bits);
}

// A keyframe taking part in the merge.
struct Node {
  int submap = 0;
  int keyframe = 0;
  int session = 0;
  int64_t stamp_ns = 0;
  geo::Rigid3d rough;
  double yaw_rad = 0.0;
  // Starts from the previous solution.
  bool warm = false;
};

// The request, checked and indexed.
struct Prepared {
  explicit Prepared(const geo::Wgs84& origin) : frame(origin) {}

  const submap::Keyframe& KeyframeOf(int node) const {
    return submaps[nodes[node].submap].submap->keyframes[nodes[node].keyframe];
  }
  KeyframeId IdOf(int node) const {
    return KeyframeId{submaps[nodes[node].submap].submap->submap_id, nodes[node].keyframe};
  }
  int NodeOf(const KeyframeId& id) const {
    const auto it = submap_by_id.find(id.submap_id);
    if (it == submap_by_id.end()) return -1;
    const SubmapData& data = submaps[it->second];
    if (id.keyframe_index < 0 ||
        id.keyframe_index >= static_cast<int>(data.node_of_keyframe.size()))
      return -1;
    return data.node_of_keyframe[id.keyframe_index];
  }

  TileFrame frame;
  std::vector<std::string> sessions;
  // Sorted by (session, sequence, submap id).
  std::vector<SubmapData> submaps;
  std::map<std::string, int> submap_by_id;
  // In submap order, then keyframe order.
  std::vector<Node> nodes;
  // The (last keyframe, first keyframe) nodes of consecutive submaps that wheel odometry
  // joins (SubmapLinks), and the links left out.
  std::vector<std::pair<int, int>> submap_links;
  int num_submap_links_skipped = 0;
  int num_outside_region = 0;
  int num_warm_started = 0;
};

bool Inside(const geo::LonLatBox& box, const geo::Wgs84& position) {
  return position.longitude_deg >= box.min_longitude_deg &&
         position.longitude_deg <= box.max_longitude_deg &&
         position.latitude_deg >= box.min_latitude_deg &&
         position.latitude_deg <= box.max_latitude_deg;
}

absl::StatusOr<Prepared> Prepare(const MergeRequest& request) {
  const geo::Wgs84& origin = request.frame_origin;
  if (!(std::abs(origin.latitude_deg) <= 90.0) || !(std::abs(origin.longitude_deg) <= 180.0) ||
      !std::isfinite(origin.altitude_m)) {
    return absl::InvalidArgumentError("frame_origin: not a WGS84 position");
  }
  Prepared prepared(origin);
  std::vector<int> order;
  for (size_t i = 0; i < request.submaps.size(); ++i) {
    const submap::Submap* submap = request.submaps[i];
    if (submap == nullptr)
      return absl::InvalidArgumentError(absl::StrCat("submaps[", i, "]: null"));
    if (absl::Status valid = submap::Validate(*submap); !valid.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("submaps[", i, "] (", submap->submap_id, "): ", valid.message()));
    }
    order.push_back(static_cast<int>(i));
  }
  std::sort(order.begin(), order.end(), [&](int a, int b) {
    const submap::Submap& sa = *request.submaps[a];
    const submap::Submap& sb = *request.submaps[b];
    return std::tie(sa.session_id, sa.sequence, sa.submap_id) <
           std::tie(sb.session_id, sb.sequence, sb.submap_id);
  });
  for (int i : order) {
    const submap::Submap& submap = *request.submaps[i];
    if (!prepared.submap_by_id.emplace(submap.submap_id, static_cast<int>(prepared.submaps.size()))
             .second) {
      return absl::InvalidArgumentError(
          absl::StrCat("submaps[", i, "].submap_id: ", submap.submap_id, " given twice"));
    }
    if (prepared.sessions.empty() || prepared.sessions.back() != submap.session_id) {
      prepared.sessions.push_back(submap.session_id);
    }
    SubmapData data;
    data.submap = &submap;
    data.session = static_cast<int>(prepared.sessions.size()) - 1;
    data.tile_from_anchor = prepared.frame.TileFromAnchor(submap.anchor);
    data.intrinsics = slam::PinholeIntrinsics{submap.calibration.fx_px,
                                              submap.calibration.fy_px,
                                              submap.calibration.cx_px,
                                              submap.calibration.cy_px};
    data.observers.resize(submap.landmarks.size());
    for (size_t k = 0; k < submap.keyframes.size(); ++k) {
      for (const submap::Observation& observation : submap.keyframes[k].observations) {
        data.observers[observation.landmark_index].push_back(static_cast<int>(k));
      }
      if (submap.keyframes[k].gps.has_value()) data.has_gps = true;
    }
    prepared.submaps.push_back(std::move(data));
  }

  for (int s = 0; s < static_cast<int>(prepared.submaps.size()); ++s) {
    SubmapData& data = prepared.submaps[s];
    const submap::Submap& submap = *data.submap;
    const int num_keyframes = static_cast<int>(submap.keyframes.size());
    // Rough poses: from the anchor, or from the previous solution where there is one; the
    // rest of a warm-started submap moves with its nearest warm keyframe.
    std::vector<geo::Rigid3d> from_anchor(num_keyframes);
    std::vector<std::optional<geo::Rigid3d>> warm(num_keyframes);
    for (int k = 0; k < num_keyframes; ++k) {
      from_anchor[k] = data.tile_from_anchor * submap.keyframes[k].anchor_from_vehicle;
      const auto previous = request.previous.find(KeyframeId{submap.submap_id, k});
      if (previous != request.previous.end()) warm[k] = prepared.frame.FromGlobal(previous->second);
    }
    std::vector<geo::Rigid3d> rough = from_anchor;
    const bool any_warm =
        std::any_of(warm.begin(), warm.end(), [](const std::optional<geo::Rigid3d>& pose) {
          return pose.has_value();
        });
    for (int k = 0; any_warm && k < num_keyframes; ++k) {
      if (warm[k].has_value()) {
        rough[k] = *warm[k];
        continue;
      }
      // Nearest warm keyframe by index (ties: the earlier).
      int nearest_warm = -1;
      for (int distance = 1; distance < num_keyframes && nearest_warm < 0; ++distance) {
        if (k - distance >= 0 && warm[k - distance].has_value()) {
          nearest_warm = k - distance;
        } else if (k + distance < num_keyframes && warm[k + distance].has_value()) {
          nearest_warm = k + distance;
        }
      }
      if (nearest_warm >= 0) {
        const geo::Rigid3d correction = *warm[nearest_warm] * from_anchor[nearest_warm].Inverse();
        rough[k] = correction * from_anchor[k];
      }
    }
    data.node_of_keyframe.assign(num_keyframes, -1);
    for (int k = 0; k < num_keyframes; ++k) {
      if (request.region.has_value() &&
          !Inside(*request.region, prepared.frame.ToWgs84(rough[k].translation))) {
        ++prepared.num_outside_region;
        continue;
      }
      if (warm[k].has_value()) ++prepared.num_warm_started;
      Node node;
      node.submap = s;
      node.keyframe = k;
      node.session = data.session;
      node.stamp_ns = submap.keyframes[k].stamp_ns;
      node.rough = rough[k];
      node.yaw_rad = YawOf(rough[k]);
      node.warm = warm[k].has_value();
      data.node_of_keyframe[k] = static_cast<int>(prepared.nodes.size());
      prepared.nodes.push_back(node);
    }
  }
  return prepared;
}

std::pair<std::string, std::string> SessionPair(const Prepared& prepared, int node_a, int node_b) {
  std::string a = prepared.sessions[prepared.nodes[node_a].session];
  std::string b = prepared.sessions[prepared.nodes[node_b].session];
  if (b < a) std::swap(a, b);
  return {a, b};
}

// The landmarks seen by the reference keyframe and by its best covisible keyframes, sorted.
std::vector<uint32_t> ReferenceLandmarks(const SubmapData& data,
                                         int keyframe,
                                         const MergeCore::Options& options) {
  const submap::Keyframe& reference = data.submap->keyframes[keyframe];
  std::map<int, int> shared;
  for (const submap::Observation& observation : reference.observations) {
    for (int other : data.observers[observation.landmark_index]) {
      if (other != keyframe) ++shared[other];
    }
  }
  std::vector<std::pair<int, int>> covisible;  // (-shared, keyframe)
  for (const auto& [other, count] : shared) {
    if (count >= options.min_covisible_landmarks) covisible.emplace_back(-count, other);
  }
  std::sort(covisible.begin(), covisible.end());
  if (static_cast<int>(covisible.size()) > options.max_covisible_keyframes) {
    covisible.resize(options.max_covisible_keyframes);
  }
  std::vector<uint32_t> landmarks;
  for (const submap::Observation& observation : reference.observations)
    landmarks.push_back(observation.landmark_index);
  for (const auto& entry : covisible) {
    for (const submap::Observation& observation :
         data.submap->keyframes[entry.second].observations) {
      landmarks.push_back(observation.landmark_index);
    }
  }
  std::sort(landmarks.begin(), landmarks.end());
  landmarks.erase(std::unique(landmarks.begin(), landmarks.end()), landmarks.end());
  return landmarks;
}

enum class ClosureOutcome { kVerified, kTooFewMatches, kPnpFailed, kTooFewInliers, kLargeError };

// Matches the query keyframe's landmarks against those around the reference keyframe and
// verifies the matches by RANSAC PnP of the query's keypoints.
ClosureOutcome TryClosure(const Prepared& prepared,
                          int query_node,
                          int reference_node,
                          const MergeCore::Options& options,
                          LoopClosure* closure) {
  const SubmapData& query_data = prepared.submaps[prepared.nodes[query_node].submap];
  const SubmapData& reference_data = prepared.submaps[prepared.nodes[reference_node].submap];
  const submap::Keyframe& query = prepared.KeyframeOf(query_node);
  const submap::Keyframe& reference = prepared.KeyframeOf(reference_node);

  std::vector<const submap::Descriptor*> query_descriptors;
  for (const submap::Observation& observation : query.observations) {
    query_descriptors.push_back(
        &query_data.submap->landmarks[observation.landmark_index].descriptor);
  }
  const std::vector<uint32_t> reference_landmarks =
      ReferenceLandmarks(reference_data, prepared.nodes[reference_node].keyframe, options);
  std::vector<const submap::Descriptor*> reference_descriptors;
  for (uint32_t index : reference_landmarks) {
    reference_descriptors.push_back(&reference_data.submap->landmarks[index].descriptor);
  }
  const std::vector<DescriptorMatch> matches =
      DescriptorMatcher::Match(query_descriptors, reference_descriptors, options.matching,
                               CommonDescriptorBits(query_data, reference_data));
  closure->num_matches = static_cast<int>(matches.size());
  if (static_cast<int>(matches.size()) < std::max(options.min_pnp_inliers, 4))
    return ClosureOutcome::kTooFewMatches;

  // Landmarks in the reference vehicle's frame, keypoints of the query camera.
  const geo::Rigid3d reference_from_anchor = reference.anchor_from_vehicle.Inverse();
  std::vector<cv::Point3d> object_points;
  std::vector<cv::Point2d> image_points;
  std::vector<Eigen::Vector3d> points_in_reference;
  for (const DescriptorMatch& match : matches) {
    const Eigen::Vector3d point =
        reference_from_anchor *
        reference_data.submap->landmarks[reference_landmarks[match.reference_index]]
            .position_in_anchor;
    points_in_reference.push_back(point);
    object_points.emplace_back(point.x(), point.y(), point.z());
    const Eigen::Vector2d& keypoint = query.observations[match.query_index].keypoint_px;
    image_points.emplace_back(keypoint.x(), keypoint.y());
  }
  const slam::PinholeIntrinsics& intrinsics = query_data.intrinsics;
  const cv::Matx33d camera_matrix(intrinsics.fx_px,
                                  0.0,
                                  intrinsics.cx_px,
                                  0.0,
                                  intrinsics.fy_px,
                                  intrinsics.cy_px,
                                  0.0,
                                  0.0,
                                  1.0);
  cv::Mat rotation_vector;
  cv::Mat translation;
  std::vector<int> inliers;
  bool solved = false;
  try {
    solved = cv::solvePnPRansac(object_points,
                                image_points,
                                camera_matrix,
                                cv::noArray(),
                                rotation_vector,
                                translation,
                                false,
                                options.pnp_max_iterations,
                                static_cast<float>(options.pnp_reprojection_threshold_px),
                                options.pnp_confidence,
                                inliers,
                                cv::SOLVEPNP_ITERATIVE);
  } catch (const cv::Exception&) {
    solved = false;
  }
  if (!solved || rotation_vector.empty() || translation.empty()) return ClosureOutcome::kPnpFailed;
  if (static_cast<int>(inliers.size()) < options.min_pnp_inliers ||
      inliers.size() < options.min_pnp_inlier_ratio * matches.size()) {
    return ClosureOutcome::kTooFewInliers;
  }
  rotation_vector.convertTo(rotation_vector, CV_64F);
  translation.convertTo(translation, CV_64F);
  cv::Mat rotation_matrix;
  cv::Rodrigues(rotation_vector, rotation_matrix);
  Eigen::Matrix3d rotation;
  Eigen::Vector3d camera_translation;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) rotation(r, c) = rotation_matrix.at<double>(r, c);
    camera_translation[r] = translation.at<double>(r);
  }
  const geo::Rigid3d camera_from_reference(Eigen::Quaterniond(rotation).normalized(),
                                           camera_translation);

  // Our own check of the inliers. OpenCV projects as PinholeIntrinsics does (u = fx x / z +
  // cx); the pixel-centre convention of proto/semedge/v1/submap.proto (centres at +0.5)
  // matters only when converting to pixel indices, which nothing here does.
  double sum_squared_px = 0.0;
  std::vector<std::pair<uint32_t, uint32_t>> pairs;
  for (int inlier : inliers) {
    const Eigen::Vector3d point_in_camera = camera_from_reference * points_in_reference[inlier];
    if (point_in_camera.z() < options.min_depth_m) return ClosureOutcome::kLargeError;
    const Eigen::Vector2d error = intrinsics.Project(point_in_camera) -
                                  query.observations[matches[inlier].query_index].keypoint_px;
    sum_squared_px += error.squaredNorm();
    pairs.emplace_back(query.observations[matches[inlier].query_index].landmark_index,
                       reference_landmarks[matches[inlier].reference_index]);
  }
  closure->num_inliers = static_cast<int>(inliers.size());
  closure->rms_error_px = std::sqrt(sum_squared_px / inliers.size());
  if (closure->rms_error_px > options.max_pnp_rms_error_px) return ClosureOutcome::kLargeError;
  const geo::Rigid3d query_from_reference =
      query_data.submap->calibration.camera_from_vehicle.Inverse() * camera_from_reference;
  closure->reference_from_query = query_from_reference.Inverse();
  const bool opposite_ways = AngleBetween(prepared.nodes[query_node].yaw_rad,
                                          prepared.nodes[reference_node].yaw_rad) > 0.5 * M_PI;
  const double expected_distance_m = opposite_ways ? options.opposite_candidate_ahead_m : 0.0;
  if (closure->reference_from_query.translation.norm() >
      expected_distance_m + options.max_closure_distance_m) {
    return ClosureOutcome::kLargeError;
  }
  std::sort(pairs.begin(), pairs.end());
  closure->landmark_pairs = std::move(pairs);
  closure->query = prepared.IdOf(query_node);
  closure->reference = prepared.IdOf(reference_node);
  return ClosureOutcome::kVerified;
}

LoopClosureSet FindClosures(const Prepared& prepared, const MergeCore::Options& options) {
  const Clock::time_point start = Clock::now();
  LoopClosureSet result;
  const double cell_m = options.max_candidate_distance_m;
  std::map<std::pair<int64_t, int64_t>, std::vector<int>> grid;
  auto cell_of = [cell_m](const Eigen::Vector3d& position) {
    return std::make_pair(static_cast<int64_t>(std::floor(position.x() / cell_m)),
                          static_cast<int64_t>(std::floor(position.y() / cell_m)));
  };
  for (int n = 0; n < static_cast<int>(prepared.nodes.size()); ++n) {
    grid[cell_of(prepared.nodes[n].rough.translation)].push_back(n);
  }
  const double max_heading_rad = options.max_candidate_heading_deg * kDegToRad;
  // Per other submap, its keyframe nearest to `centre` (distance, node) among those heading
  // within the gate of `yaw_rad`; the nearest submaps first, at most `limit` of them (so
  // that the work grows linearly with the sessions in a tile).
  auto nearest_per_submap = [&](const Node& query, const Eigen::Vector3d& centre, double yaw_rad,
                                int limit) {
    std::map<int, std::pair<double, int>> nearest;
    const std::pair<int64_t, int64_t> cell = cell_of(centre);
    for (int64_t dx = -1; dx <= 1; ++dx) {
      for (int64_t dy = -1; dy <= 1; ++dy) {
        const auto it = grid.find({cell.first + dx, cell.second + dy});
        if (it == grid.end()) continue;
        for (int r : it->second) {
          const Node& candidate = prepared.nodes[r];
          if (candidate.submap == query.submap) continue;
          if (options.hold_warm_started && candidate.warm && query.warm) continue;
          if (!options.match_within_session && candidate.session == query.session) continue;
          const double distance_m = (candidate.rough.translation - centre).head<2>().norm();
          if (distance_m > options.max_candidate_distance_m) continue;
          if (AngleBetween(candidate.yaw_rad, yaw_rad) > max_heading_rad) continue;
          auto [entry, inserted] = nearest.emplace(candidate.submap, std::make_pair(distance_m, r));
          if (!inserted && std::make_pair(distance_m, r) < entry->second)
            entry->second = {distance_m, r};
        }
      }
    }
    std::vector<std::pair<double, int>> candidates;
    for (const auto& entry : nearest) candidates.push_back(entry.second);
    std::sort(candidates.begin(), candidates.end());
    if (static_cast<int>(candidates.size()) > limit) candidates.resize(limit);
    return candidates;
  };
  std::set<std::pair<int, int>> tried;
  // Per submap pair (lower index first), where the keyframes lie whose candidates gave its
  // verified closures (q below). A candidate is left untried only beside several of them,
  // so that a wrong verified closure cannot keep the right ones away: the consensus vote
  // needs two that agree to outvote it.
  constexpr long kClosuresPerSpacing = 3;
  std::map<std::pair<int, int>, std::vector<Eigen::Vector2d>> verified_at;
  for (int q = 0; q < static_cast<int>(prepared.nodes.size()); ++q) {
    const Node& query = prepared.nodes[q];
    std::vector<std::pair<double, int>> candidates = nearest_per_submap(
        query, query.rough.translation, query.yaw_rad, options.max_candidates_per_keyframe);
    if (options.max_opposite_candidates_per_keyframe > 0) {
      // Driving the other way, the keyframe that looks back at what this one sees lies
      // ahead of it.
      const Eigen::Vector3d forward(std::cos(query.yaw_rad), std::sin(query.yaw_rad), 0.0);
      const Eigen::Vector3d ahead =
          query.rough.translation + options.opposite_candidate_ahead_m * forward;
      for (const std::pair<double, int>& opposite :
           nearest_per_submap(query, ahead, query.yaw_rad + M_PI,
                              options.max_opposite_candidates_per_keyframe)) {
        candidates.push_back(opposite);
      }
    }
    for (const std::pair<double, int>& best : candidates) {
      if (!tried.insert({std::min(q, best.second), std::max(q, best.second)}).second) continue;
      // The keyframe with more observations gives the keypoints (the last keyframes of a
      // submap see few landmarks that were tracked long enough to be uploaded).
      int query_node = q;
      int reference_node = best.second;
      if (prepared.KeyframeOf(reference_node).observations.size() >
          prepared.KeyframeOf(query_node).observations.size()) {
        std::swap(query_node, reference_node);
      }
      const std::pair<int, int> submap_pair = std::minmax(query.submap, prepared.nodes[best.second].submap);
      const Eigen::Vector2d at = query.rough.translation.head<2>();
      const std::vector<Eigen::Vector2d>& verified = verified_at[submap_pair];
      const auto near =
          std::count_if(verified.begin(), verified.end(), [&](const Eigen::Vector2d& p) {
            return (p - at).norm() < options.min_closure_spacing_m;
          });
      if (near >= kClosuresPerSpacing) {
        ++result.num_covered[SessionPair(prepared, query_node, reference_node)];
        continue;
      }
      ++result.num_tried[SessionPair(prepared, query_node, reference_node)];
      LoopClosure closure;
      const ClosureOutcome outcome =
          TryClosure(prepared, query_node, reference_node, options, &closure);
      switch (outcome) {
        case ClosureOutcome::kVerified:
          result.closures.push_back(std::move(closure));
          verified_at[submap_pair].push_back(at);
          break;
        case ClosureOutcome::kTooFewMatches:
          ++result.num_too_few_matches;
          break;
        case ClosureOutcome::kPnpFailed:
          ++result.num_pnp_failed;
          break;
        case ClosureOutcome::kTooFewInliers:
          ++result.num_too_few_inliers;
          break;
        case ClosureOutcome::kLargeError:
          ++result.num_large_error;
          break;
      }
    }
  }
  result.seconds = SecondsSince(start);
  return result;
}

// A closure resolved to nodes.
struct Closure {
  const LoopClosure* source = nullptr;
  // Index in the LoopClosureSet.
  int index = 0;
  int query = 0;
  int reference = 0;
  bool accepted = true;
  ClosureStatus status = ClosureStatus::kAccepted;
};

// Per submap pair, the closures vote on how the two submaps sit relative to each other;
// those that disagree with the best-supported placement are rejected. Returns the number
// rejected.
int ConsensusVote(const Prepared& prepared,
                  const MergeCore::Options& options,
                  std::vector<Closure>* closures) {
  std::map<std::pair<int, int>, std::vector<int>> by_pair;
  for (int c = 0; c < static_cast<int>(closures->size()); ++c) {
    const Closure& closure = (*closures)[c];
    const int a = prepared.nodes[closure.query].submap;
    const int b = prepared.nodes[closure.reference].submap;
    by_pair[{std::min(a, b), std::max(a, b)}].push_back(c);
  }
  const double max_rotation_rad = options.consensus_rotation_deg * kDegToRad;
  int num_rejected = 0;
  for (const auto& [pair, members] : by_pair) {
    if (members.size() < 2) continue;
    // Per closure: the placement of the higher submap's rough frame in the lower one's
    // (lower_from_higher), and the rough position of its keyframe in the higher submap.
    std::vector<geo::Rigid3d> placement;
    std::vector<Eigen::Vector3d> position;
    for (int c : members) {
      const Closure& closure = (*closures)[c];
      const Node& query = prepared.nodes[closure.query];
      const Node& reference = prepared.nodes[closure.reference];
      // Maps the query submap's rough frame into the reference submap's.
      const geo::Rigid3d reference_from_query_rough =
          reference.rough * closure.source->reference_from_query * query.rough.Inverse();
      if (query.submap == pair.second) {
        placement.push_back(reference_from_query_rough);
        position.push_back(query.rough.translation);
      } else {
        placement.push_back(reference_from_query_rough.Inverse());
        position.push_back(reference.rough.translation);
      }
    }
    const int n = static_cast<int>(members.size());
    auto agree = [&](int i, int j) {
      if (RotationAngle(placement[i].rotation, placement[j].rotation) > max_rotation_rad)
        return false;
      const double tolerance_m =
          options.consensus_translation_m +
          options.consensus_translation_per_m * (position[i] - position[j]).norm();
      return (placement[i] * position[i] - placement[j] * position[i]).norm() <= tolerance_m &&
             (placement[i] * position[j] - placement[j] * position[j]).norm() <= tolerance_m;
    };
    std::vector<std::vector<bool>> agreement(n, std::vector<bool>(n, false));
    int best = 0;
    int best_support = -1;
    for (int i = 0; i < n; ++i) {
      int support = 0;
      for (int j = 0; j < n; ++j) {
        agreement[i][j] = i == j || agree(i, j);
        if (agreement[i][j]) ++support;
      }
      if (support > best_support) {
        best_support = support;
        best = i;
      }
    }
    // No two agree: nothing to vote with; the pose graph's gating decides.
    if (best_support < 2) continue;
    for (int j = 0; j < n; ++j) {
      if (!agreement[best][j]) {
        (*closures)[members[j]].accepted = false;
        (*closures)[members[j]].status = ClosureStatus::kRejectedByConsensus;
        ++num_rejected;
      }
    }
  }
  return num_rejected;
}

// The optimization state: a pose per node and, with the GPS bias model, a bias per node
// with a fix.
struct Variables {
  std::vector<slam::PoseParameters> poses;
  std::vector<std::array<double, 3>> biases;
  // Wheel odometry calibration per session, {scale, yaw-rate bias, body pitch}: the vehicle
  // calibrated its odometer over the whole drive, and the merge estimates the scale
  // (Options::session_scale_sigma), which also stretches the session's submap steps, and the
  // body's pitch against the road (Options::session_body_pitch_sigma_rad), which the submaps
  // do not carry: held level, a body pitched by 1 mrad puts every odometry step of about 6 m
  // off vertically by 6 mm, two of its vertical sigmas. The yaw-rate bias stays 0.
  std::vector<std::array<double, 3>> odometry_calibration;
};

using Matrix6d = slam::RelativePoseCostFunctor::Matrix6d;

// Whitening of a submap's own relative pose over `distance_m`.
Matrix6d SubmapSqrtInformation(const MergeCore::Options& options, double distance_m) {
  Matrix6d sqrt_information = Matrix6d::Zero();
  for (int axis = 0; axis < 3; ++axis) {
    sqrt_information(axis, axis) =
        1.0 / (options.submap_translation_sigma_m[axis] +
               options.submap_translation_sigma_per_m[axis] * distance_m);
    sqrt_information(3 + axis, 3 + axis) =
        1.0 /
        (options.submap_rotation_sigma_rad + options.submap_rotation_sigma_per_m_rad * distance_m);
  }
  return sqrt_information;
}

Matrix6d ClosureSqrtInformation(const MergeCore::Options& options) {
  Matrix6d sqrt_information = Matrix6d::Zero();
  for (int axis = 0; axis < 3; ++axis) {
    sqrt_information(axis, axis) = 1.0 / options.closure_translation_sigma_m;
    sqrt_information(3 + axis, 3 + axis) = 1.0 / options.closure_rotation_sigma_rad;
  }
  return sqrt_information;
}

Variables InitialVariables(const Prepared& prepared) {
  Variables variables;
  for (const Node& node : prepared.nodes)
    variables.poses.push_back(slam::PoseParameters::FromRigid(node.rough));
  variables.biases.assign(prepared.nodes.size(), {0.0, 0.0, 0.0});
  variables.odometry_calibration.assign(prepared.sessions.size(), {1.0, 0.0, 0.0});
  return variables;
}

// The wheel odometry that keyframe `node` carries, from keyframe `previous`.
void AddWheelOdometryFactor(const Prepared& prepared,
                            const MergeCore::Options& options,
                            int previous,
                            int node,
                            Variables* variables,
                            ceres::Problem* problem) {
  const submap::Odometry& odometry = prepared.KeyframeOf(node).odometry;
  slam::WheelOdometryMeasurement measurement;
  measurement.distance_m = odometry.distance_m;
  measurement.yaw_change_rad = odometry.yaw_change_rad;
  measurement.duration_s =
      (prepared.nodes[node].stamp_ns - prepared.nodes[previous].stamp_ns) * 1e-9;
  slam::WheelOdometrySigmas sigmas = options.odometry_sigmas;
  sigmas.distance_m += options.odometry_distance_sigma_per_m * measurement.distance_m;
  problem->AddResidualBlock(slam::WheelOdometryCostFunctor::Create(measurement, sigmas),
                            nullptr,
                            variables->poses[previous].rotation(),
                            variables->poses[previous].translation(),
                            variables->poses[node].rotation(),
                            variables->poses[node].translation(),
                            variables->odometry_calibration[prepared.nodes[node].session].data());
}

// The (last keyframe, first keyframe) node pairs of consecutive submaps of a session that
// their wheel odometry joins: a submap's first keyframe carries the odometry since the last
// keyframe of the session's previous submap. Left out, and counted in `*num_skipped`, where it
// contradicts the two keyframes' rough distance (older recordings carry zero there) or where
// a session has two submaps of one sequence number.
std::vector<std::pair<int, int>> SubmapLinks(const Prepared& prepared,
                                             const MergeCore::Options& options,
                                             int* num_skipped) {
  std::vector<std::pair<int, int>> links;
  *num_skipped = 0;
  if (!options.wheel_odometry || !options.link_consecutive_submaps) return links;
  int skipped = 0;
  std::map<std::pair<int, uint32_t>, std::vector<int>> submaps_of_sequence;
  for (size_t s = 0; s < prepared.submaps.size(); ++s) {
    const SubmapData& data = prepared.submaps[s];
    submaps_of_sequence[{data.session, data.submap->sequence}].push_back(static_cast<int>(s));
  }
  for (const auto& [key, members] : submaps_of_sequence) {
    const auto& [session, sequence] = key;
    if (sequence == 0) continue;
    const auto previous_submaps = submaps_of_sequence.find({session, sequence - 1});
    if (previous_submaps == submaps_of_sequence.end()) continue;
    if (members.size() > 1 || previous_submaps->second.size() > 1) {
      ++skipped;
      continue;
    }
    const SubmapData& data = prepared.submaps[members.front()];
    const SubmapData& previous_data = prepared.submaps[previous_submaps->second.front()];
    if (data.node_of_keyframe.empty() || previous_data.node_of_keyframe.empty()) continue;
    const int previous = previous_data.node_of_keyframe.back();
    const int node = data.node_of_keyframe.front();
    if (previous < 0 || node < 0) continue;
    const Node& a = prepared.nodes[previous];
    const Node& b = prepared.nodes[node];
    const double rough_distance_m = (b.rough.translation - a.rough.translation).head<2>().norm();
    if (b.stamp_ns <= a.stamp_ns ||
        std::abs(prepared.KeyframeOf(node).odometry.distance_m - rough_distance_m) >
            options.link_max_distance_disagreement_m + 0.1 * rough_distance_m) {
      ++skipped;
      continue;
    }
    links.emplace_back(previous, node);
  }
  *num_skipped = skipped;
  return links;
}

// The factors every stage shares: the submaps' own relative poses, wheel odometry (also
// across a session's submaps), GPS and the gravity prior.
void AddTrajectoryFactors(const Prepared& prepared,
                          const MergeCore::Options& options,
                          Variables* variables,
                          ceres::Problem* problem) {
  for (slam::PoseParameters& pose : variables->poses) pose.AddToProblem(problem);

  // Relative poses between consecutive merged keyframes of each submap.
  for (const SubmapData& data : prepared.submaps) {
    int previous = -1;
    for (size_t k = 0; k < data.node_of_keyframe.size(); ++k) {
      const int node = data.node_of_keyframe[k];
      if (node < 0) continue;
      if (previous >= 0 && options.wheel_odometry &&
          prepared.nodes[previous].keyframe + 1 == static_cast<int>(k)) {
        // The keyframe's odometry runs from the previous keyframe of the submap.
        AddWheelOdometryFactor(prepared, options, previous, node, variables, problem);
      }
      if (previous >= 0) {
        const geo::Rigid3d a_from_b = prepared.KeyframeOf(previous).anchor_from_vehicle.Inverse() *
                                      prepared.KeyframeOf(node).anchor_from_vehicle;
        problem->AddResidualBlock(
            ScaledRelativePoseCostFunctor::Create(
                a_from_b, SubmapSqrtInformation(options, a_from_b.translation.norm())),
            nullptr,
            variables->poses[previous].rotation(),
            variables->poses[previous].translation(),
            variables->poses[node].rotation(),
            variables->poses[node].translation(),
            variables->odometry_calibration[data.session].data());
      }
      previous = node;
    }
  }

  // Wheel odometry across a submap boundary.
  for (const auto& [previous, node] : prepared.submap_links) {
    AddWheelOdometryFactor(prepared, options, previous, node, variables, problem);
  }

  // Each session's scale near 1 and its body's pitch near level, either held where its
  // sigma is 0; the yaw-rate bias held.
  for (std::array<double, 3>& calibration : variables->odometry_calibration) {
    if (!problem->HasParameterBlock(calibration.data())) continue;
    std::vector<int> held;
    Eigen::Matrix3d whitening = Eigen::Matrix3d::Zero();
    if (options.session_scale_sigma > 0.0) {
      whitening(0, 0) = 1.0 / options.session_scale_sigma;
    } else {
      held.push_back(0);
    }
    held.push_back(1);
    if (options.session_body_pitch_sigma_rad > 0.0) {
      whitening(2, 2) = 1.0 / options.session_body_pitch_sigma_rad;
    } else {
      held.push_back(2);
    }
    if (held.size() == 3) {
      problem->SetParameterBlockConstant(calibration.data());
      continue;
    }
    problem->AddResidualBlock(
        new ceres::NormalPrior(whitening, Eigen::Vector3d(1.0, 0.0, 0.0)), nullptr, calibration.data());
    problem->SetManifold(calibration.data(), new ceres::SubsetManifold(3, held));
  }

  if (options.gravity_prior_sigma_rad > 0.0) {
    for (size_t n = 0; n < prepared.nodes.size(); ++n) {
      const Eigen::Vector3d up_in_vehicle =
          prepared.nodes[n].rough.rotation.conjugate() * Eigen::Vector3d::UnitZ();
      problem->AddResidualBlock(
          GravityPriorCostFunctor::Create(up_in_vehicle, options.gravity_prior_sigma_rad),
          nullptr,
          variables->poses[n].rotation());
    }
  }

  // GPS, per session in time order.
  const Eigen::Vector3d axis_factor(1.0, 1.0, options.gps_vertical_factor);
  std::vector<std::vector<int>> by_session(prepared.sessions.size());
  for (int n = 0; n < static_cast<int>(prepared.nodes.size()); ++n) {
    if (prepared.KeyframeOf(n).gps.has_value()) by_session[prepared.nodes[n].session].push_back(n);
  }
  for (std::vector<int>& nodes : by_session) {
    std::sort(nodes.begin(), nodes.end(), [&](int a, int b) {
      return std::make_pair(prepared.nodes[a].stamp_ns, a) <
             std::make_pair(prepared.nodes[b].stamp_ns, b);
    });
    for (size_t i = 0; i < nodes.size(); ++i) {
      const int n = nodes[i];
      const submap::GpsFix& fix = *prepared.KeyframeOf(n).gps;
      const Eigen::Vector3d antenna_in_tile =
          prepared.frame.ToTile(geo::Wgs84{fix.latitude_deg, fix.longitude_deg, fix.altitude_m});
      slam::PoseParameters& pose = variables->poses[n];
      ceres::LossFunction* loss = new ceres::HuberLoss(options.gps_loss_scale);
      if (!options.gps_bias_model) {
        problem->AddResidualBlock(
            slam::GpsPositionCostFunctor::Create(
                antenna_in_tile, fix.sigma_enu_m, options.gps_antenna_in_vehicle),
            loss,
            pose.rotation(),
            pose.translation());
        continue;
      }
      double* bias = variables->biases[n].data();
      problem->AddResidualBlock(
          slam::BiasedGpsPositionCostFunctor::Create(antenna_in_tile,
                                                     options.gps_white_sigma_m * axis_factor,
                                                     options.gps_antenna_in_vehicle),
          loss,
          pose.rotation(),
          pose.translation(),
          bias);
      const Eigen::Vector3d bias_sigma = options.gps_bias_sigma_m * axis_factor;
      if (i == 0) {
        const Eigen::Matrix3d whitening = bias_sigma.cwiseInverse().asDiagonal();
        problem->AddResidualBlock(
            new ceres::NormalPrior(whitening, Eigen::Vector3d::Zero()), nullptr, bias);
      } else {
        const double duration_s = std::max(
            1e-3, (prepared.nodes[n].stamp_ns - prepared.nodes[nodes[i - 1]].stamp_ns) * 1e-9);
        problem->AddResidualBlock(slam::GaussMarkovBiasCostFunctor::Create(
                                      duration_s, options.gps_bias_correlation_s, bias_sigma),
                                  nullptr,
                                  variables->biases[nodes[i - 1]].data(),
                                  bias);
      }
    }
  }

  // A submap without GPS is held near its rough placement (first and last keyframe), so
  // that it cannot float where no closure holds it either.
  for (const SubmapData& data : prepared.submaps) {
    if (data.has_gps) continue;
    int first = -1;
    int last = -1;
    for (int node : data.node_of_keyframe) {
      if (node < 0) continue;
      if (first < 0) first = node;
      last = node;
    }
    if (first < 0) continue;
    std::vector<int> held = {first};
    if (last != first) held.push_back(last);
    for (int node : held) {
      problem->AddResidualBlock(
          slam::GpsPositionCostFunctor::Create(prepared.nodes[node].rough.translation,
                                               Eigen::Vector3d::Constant(10.0),
                                               Eigen::Vector3d::Zero()),
          nullptr,
          variables->poses[node].rotation(),
          variables->poses[node].translation());
    }
  }

  // An incremental merge keeps the previous solution.
  if (options.hold_warm_started) {
    for (size_t n = 0; n < prepared.nodes.size(); ++n) {
      if (!prepared.nodes[n].warm) continue;
      variables->poses[n].SetConstant(problem);
      if (problem->HasParameterBlock(variables->biases[n].data())) {
        problem->SetParameterBlockConstant(variables->biases[n].data());
      }
    }
  }
}

ceres::Solver::Options SolverOptions(const MergeCore::Options& options,
                                     int max_iterations,
                                     ceres::LinearSolverType linear_solver,
                                     int num_free_keyframes) {
  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = linear_solver;
  solver_options.max_num_iterations = max_iterations;
  solver_options.function_tolerance = options.function_tolerance;
  if (options.dogleg) solver_options.trust_region_strategy_type = ceres::DOGLEG;
  solver_options.num_threads = 1;  // determinism
  // Eigen's simplicial Cholesky is faster on small problems and single-threaded; CHOLMOD's
  // supernodal one wins once many sessions share the roads (the factor fills in).
  solver_options.sparse_linear_algebra_library_type =
      num_free_keyframes >= options.suite_sparse_min_keyframes ? ceres::SUITE_SPARSE
                                                               : ceres::EIGEN_SPARSE;
  solver_options.logging_type = ceres::SILENT;
  solver_options.minimizer_progress_to_stdout = false;
  return solver_options;
}

int NumFreeKeyframes(const Prepared& prepared, const MergeCore::Options& options) {
  int count = 0;
  for (const Node& node : prepared.nodes) {
    if (!(options.hold_warm_started && node.warm)) ++count;
  }
  return count;
}

// Runs one solve; returns whether its solution is usable and notes its termination. With
// `nested_dissection`, a sparse normal Cholesky solve by SuiteSparse is ordered by it.
bool Solve(const char* name,
           const ceres::Solver::Options& solver_options,
           bool nested_dissection,
           ceres::Problem* problem,
           double* initial_cost,
           double* final_cost,
           int* iterations,
           std::string* reason) {
  ceres::Solver::Summary summary;
  ceres::Solver::Options ordered = solver_options;
  if (nested_dissection && ordered.linear_solver_type == ceres::SPARSE_NORMAL_CHOLESKY &&
      ordered.sparse_linear_algebra_library_type == ceres::SUITE_SPARSE) {
    absl::StatusOr<std::shared_ptr<ceres::ParameterBlockOrdering>> ordering =
        slam::NestedDissectionOrdering(*problem);
    if (ordering.ok()) {
      ordered.linear_solver_ordering = *std::move(ordering);
    } else {
      // Slower with Ceres's own ordering, but solved all the same.
      absl::StrAppend(reason, reason->empty() ? "" : " ", name, "_ordering=default (", ordering.status().message(), ")");
    }
  }
  slam::SolveOnCallingThread(ordered, problem, &summary);
  if (initial_cost != nullptr) *initial_cost = summary.initial_cost;
  *final_cost = summary.final_cost;
  *iterations += static_cast<int>(summary.iterations.size());
  absl::StrAppend(reason,
                  reason->empty() ? "" : " ",
                  name,
                  "=",
                  ceres::TerminationTypeToString(summary.termination_type));
  if (!summary.IsSolutionUsable()) {
    absl::StrAppend(reason, " (", summary.message, ")");
    return false;
  }
  return true;
}

geo::Rigid3d EstimatedReferenceFromQuery(const Variables& variables, const Closure& closure) {
  return variables.poses[closure.reference].ToRigid().Inverse() *
         variables.poses[closure.query].ToRigid();
}

// The pose graph, relaxed in rounds: each drops the closures beyond the gates.
bool RelaxPoseGraph(const Prepared& prepared,
                    const MergeCore::Options& options,
                    std::vector<Closure>* closures,
                    Variables* variables,
                    MergeSummary* summary) {
  const Matrix6d closure_sqrt_information = ClosureSqrtInformation(options);
  const double gate_rotation_rad = options.gate_rotation_deg * kDegToRad;
  for (int round = 0;; ++round) {
    ceres::Problem problem;
    AddTrajectoryFactors(prepared, options, variables, &problem);
    for (const Closure& closure : *closures) {
      if (!closure.accepted) continue;
      slam::PoseParameters& reference = variables->poses[closure.reference];
      slam::PoseParameters& query = variables->poses[closure.query];
      problem.AddResidualBlock(slam::RelativePoseCostFunctor::Create(
                                   closure.source->reference_from_query, closure_sqrt_information),
                               new ceres::HuberLoss(options.closure_loss_scale),
                               reference.rotation(),
                               reference.translation(),
                               query.rotation(),
                               query.translation());
    }
    ++summary->pose_graph_rounds;
    if (!Solve(absl::StrCat("pose_graph_", round).c_str(),
               SolverOptions(options,
                             options.pose_graph_max_iterations,
                             ceres::SPARSE_NORMAL_CHOLESKY,
                             NumFreeKeyframes(prepared, options)),
               options.nested_dissection,
               &problem,
               round == 0 ? &summary->pose_graph_initial_cost : nullptr,
               &summary->pose_graph_final_cost,
               &summary->pose_graph_iterations,
               &summary->reason)) {
      return false;
    }
    // The last round's solution stands (it saw no closure that is rejected afterwards).
    if (round + 1 >= options.max_pose_graph_rounds) break;
    int num_rejected = 0;
    for (Closure& closure : *closures) {
      if (!closure.accepted) continue;
      const geo::Rigid3d estimated = EstimatedReferenceFromQuery(*variables, closure);
      const geo::Rigid3d& measured = closure.source->reference_from_query;
      if ((estimated.translation - measured.translation).norm() > options.gate_translation_m ||
          RotationAngle(estimated.rotation, measured.rotation) > gate_rotation_rad) {
        closure.accepted = false;
        closure.status = ClosureStatus::kRejectedByGating;
        ++num_rejected;
      }
    }
    summary->num_closures_rejected_by_gating += num_rejected;
    if (num_rejected == 0) break;
  }
  return true;
}

// Union-find over the landmarks of all submaps, keeping apart two landmarks of one submap.
class LandmarkSets {
 public:
  explicit LandmarkSets(const std::vector<int>& submap_of)
      : parent_(submap_of.size()), submaps_(submap_of.size()) {
    std::iota(parent_.begin(), parent_.end(), 0);
    for (size_t i = 0; i < submap_of.size(); ++i) submaps_[i] = {submap_of[i]};
  }
  int Find(int i) {
    while (parent_[i] != i) {
      parent_[i] = parent_[parent_[i]];
      i = parent_[i];
    }
    return i;
  }
  // False when the two sets hold landmarks of one submap (then they stay apart).
  bool Union(int a, int b) {
    a = Find(a);
    b = Find(b);
    if (a == b) return true;
    std::vector<int> joined;
    std::set_union(submaps_[a].begin(),
                   submaps_[a].end(),
                   submaps_[b].begin(),
                   submaps_[b].end(),
                   std::back_inserter(joined));
    if (joined.size() != submaps_[a].size() + submaps_[b].size()) return false;
    if (b < a) std::swap(a, b);
    parent_[b] = a;
    submaps_[a] = std::move(joined);
    submaps_[b].clear();
    return true;
  }
  const std::vector<int>& SubmapsOf(int root) const { return submaps_[root]; }

 private:
  std::vector<int> parent_;
  std::vector<std::vector<int>> submaps_;
};

struct BundleObservation {
  int node = 0;
  int landmark = 0;
  Eigen::Vector2d keypoint_px = Eigen::Vector2d::Zero();
  ceres::ResidualBlockId residual = nullptr;
  bool removed = false;
};

double ReprojectionErrorPx(const Prepared& prepared,
                           const Variables& variables,
                           const std::vector<std::array<double, 3>>& landmarks,
                           const BundleObservation& observation,
                           bool* in_front) {
  const SubmapData& data = prepared.submaps[prepared.nodes[observation.node].submap];
  const geo::Rigid3d camera_from_tile = data.submap->calibration.camera_from_vehicle *
                                        variables.poses[observation.node].ToRigid().Inverse();
  const Eigen::Vector3d point_in_camera =
      camera_from_tile * Eigen::Map<const Eigen::Vector3d>(landmarks[observation.landmark].data());
  *in_front = point_in_camera.z() > 0.0;
  if (!*in_front) return std::numeric_limits<double>::infinity();
  return (data.intrinsics.Project(point_in_camera) - observation.keypoint_px).norm();
}

// Duplicate landmarks beyond the closures' matches (paper III.B: "merge duplicate map
// points"): landmarks of two submaps that accepted closures link, close to each other after
// the pose graph, with matching descriptors (the nearest in descriptor space among the
// other submap's landmarks within the first one's merge distance, passing the ratio test).
// Returns the merges refused
// because they would join two landmarks of one submap.
int MergeDuplicates(const Prepared& prepared,
                    const MergeCore::Options& options,
                    const std::vector<Closure>& closures,
                    const std::vector<int>& base,
                    const std::vector<int>& submap_of,
                    const std::vector<int>& host,
                    const std::vector<Eigen::Vector3d>& position,
                    const std::vector<double>& depth_m,
                    LandmarkSets* sets) {
  std::set<std::pair<int, int>> linked;
  for (const Closure& closure : closures) {
    if (!closure.accepted) continue;
    const int a = prepared.nodes[closure.query].submap;
    const int b = prepared.nodes[closure.reference].submap;
    linked.insert({std::min(a, b), std::max(a, b)});
  }
  if (linked.empty()) return 0;
  const int num_landmarks = static_cast<int>(host.size());
  auto radius_of = [&](int g) {
    return options.max_merge_distance_m + options.max_merge_distance_per_m * depth_m[g];
  };
  const double cell_m = 2.0;
  auto cell_of = [cell_m](const Eigen::Vector3d& p) {
    return std::make_tuple(static_cast<int64_t>(std::floor(p.x() / cell_m)),
                           static_cast<int64_t>(std::floor(p.y() / cell_m)),
                           static_cast<int64_t>(std::floor(p.z() / cell_m)));
  };
  std::map<std::tuple<int64_t, int64_t, int64_t>, std::vector<int>> grid;
  for (int g = 0; g < num_landmarks; ++g) {
    if (host[g] >= 0) grid[cell_of(position[g])].push_back(g);
  }
  int num_refused = 0;
  for (int a = 0; a < num_landmarks; ++a) {
    if (host[a] < 0) continue;
    const int submap_a = submap_of[a];
    const double radius_m = radius_of(a);
    const int reach = static_cast<int>(std::ceil(radius_m / cell_m));
    const auto [cx, cy, cz] = cell_of(position[a]);
    // Per other submap (linked, and later in the order so that each pair is seen once):
    // best and second best descriptor distance of the landmarks within the radius.
    std::map<int, std::tuple<int, int, int>> best;  // submap -> (best, second, landmark)
    for (int dx = -reach; dx <= reach; ++dx) {
      for (int dy = -reach; dy <= reach; ++dy) {
        for (int dz = -reach; dz <= reach; ++dz) {
          const auto it = grid.find({cx + dx, cy + dy, cz + dz});
          if (it == grid.end()) continue;
          for (int b : it->second) {
            const int submap_b = submap_of[b];
            if (submap_b <= submap_a || linked.count({submap_a, submap_b}) == 0) continue;
            if ((position[a] - position[b]).norm() > radius_m) continue;
            const SubmapData& data_a = prepared.submaps[submap_a];
            const SubmapData& data_b = prepared.submaps[submap_b];
            const int distance =
                HammingDistance(data_a.submap->landmarks[a - base[submap_a]].descriptor,
                                data_b.submap->landmarks[b - base[submap_b]].descriptor,
                                CommonDescriptorBits(data_a, data_b));
            auto [entry, inserted] = best.emplace(
                submap_b, std::make_tuple(distance, std::numeric_limits<int>::max(), b));
            if (inserted) continue;
            auto& [first, second, landmark] = entry->second;
            if (std::make_pair(distance, b) < std::make_pair(first, landmark)) {
              second = first;
              first = distance;
              landmark = b;
            } else if (distance < second) {
              second = distance;
            }
          }
        }
      }
    }
    for (const auto& [submap_b, entry] : best) {
      const auto& [first, second, b] = entry;
      const int bits = CommonDescriptorBits(prepared.submaps[submap_a], prepared.submaps[submap_b]);
      if (first > options.matching.MaxDistanceBits(bits)) continue;
      if (second != std::numeric_limits<int>::max() &&
          !(first < options.matching.max_ratio * second))
        continue;
      if (!sets->Union(a, b)) ++num_refused;
    }
  }
  return num_refused;
}

// Robust bundle adjustment over all observations, with the landmarks matched by accepted
// closures merged (paper III.B).
bool BundleAdjust(const Prepared& prepared,
                  const MergeCore::Options& options,
                  const std::vector<Closure>& closures,
                  Variables* variables,
                  MergeSummary* summary) {
  // Every landmark by a global index; its position after the pose graph through the first
  // merged keyframe that observes it.
  std::vector<int> base(prepared.submaps.size() + 1, 0);
  std::vector<int> submap_of;
  for (size_t s = 0; s < prepared.submaps.size(); ++s) {
    base[s + 1] = base[s] + static_cast<int>(prepared.submaps[s].submap->landmarks.size());
    submap_of.insert(
        submap_of.end(), prepared.submaps[s].submap->landmarks.size(), static_cast<int>(s));
  }
  std::vector<int> host(base.back(), -1);
  std::vector<Eigen::Vector3d> position(base.back(), Eigen::Vector3d::Zero());
  // Distance from the host keyframe's camera, m.
  std::vector<double> depth(base.back(), 0.0);
  for (size_t s = 0; s < prepared.submaps.size(); ++s) {
    const SubmapData& data = prepared.submaps[s];
    for (size_t l = 0; l < data.observers.size(); ++l) {
      for (int k : data.observers[l]) {
        const int node = data.node_of_keyframe[k];
        if (node < 0) continue;
        const int g = base[s] + static_cast<int>(l);
        host[g] = node;
        const geo::Rigid3d tile_from_vehicle = variables->poses[node].ToRigid();
        position[g] = tile_from_vehicle * data.submap->keyframes[k].anchor_from_vehicle.Inverse() *
                      data.submap->landmarks[l].position_in_anchor;
        depth[g] =
            (position[g] -
             tile_from_vehicle * data.submap->calibration.camera_from_vehicle.Inverse().translation)
                .norm();
        break;
      }
    }
  }

  LandmarkSets sets(submap_of);
  for (const Closure& closure : closures) {
    if (!closure.accepted) continue;
    const int query_submap = prepared.nodes[closure.query].submap;
    const int reference_submap = prepared.nodes[closure.reference].submap;
    const Eigen::Vector3d camera_in_tile = variables->poses[closure.query].ToRigid() *
                                           prepared.submaps[query_submap]
                                               .submap->calibration.camera_from_vehicle.Inverse()
                                               .translation;
    for (const auto& [query_landmark, reference_landmark] : closure.source->landmark_pairs) {
      const int a = base[query_submap] + static_cast<int>(query_landmark);
      const int b = base[reference_submap] + static_cast<int>(reference_landmark);
      if (host[a] < 0 || host[b] < 0) continue;
      const double tolerance_m =
          options.max_merge_distance_m +
          options.max_merge_distance_per_m * (position[a] - camera_in_tile).norm();
      if ((position[a] - position[b]).norm() > tolerance_m || !sets.Union(a, b)) {
        ++summary->num_landmark_merges_refused;
      }
    }
  }

  if (options.merge_duplicates) {
    summary->num_landmark_merges_refused +=
        MergeDuplicates(prepared, options, closures, base, submap_of, host, position, depth, &sets);
  }

  // One parameter block per set, at the mean of its members.
  std::vector<int> block_of_root(base.back(), -1);
  std::vector<std::array<double, 3>> landmarks;
  std::vector<int> members;
  for (int g = 0; g < base.back(); ++g) {
    if (host[g] < 0) continue;
    const int root = sets.Find(g);
    if (block_of_root[root] < 0) {
      block_of_root[root] = static_cast<int>(landmarks.size());
      landmarks.push_back({0.0, 0.0, 0.0});
      members.push_back(0);
    }
    const int block = block_of_root[root];
    Eigen::Map<Eigen::Vector3d>(landmarks[block].data()) += position[g];
    ++members[block];
  }
  for (size_t b = 0; b < landmarks.size(); ++b)
    Eigen::Map<Eigen::Vector3d>(landmarks[b].data()) /= members[b];
  std::vector<bool> multi_session(landmarks.size(), false);
  for (int g = 0; g < base.back(); ++g) {
    if (host[g] < 0 || sets.Find(g) != g) continue;
    std::set<int> sessions;
    for (int s : sets.SubmapsOf(g)) sessions.insert(prepared.submaps[s].session);
    multi_session[block_of_root[g]] = sessions.size() > 1;
    summary->num_landmarks_merged += static_cast<int>(sets.SubmapsOf(g).size()) - 1;
  }

  // Observations (one per keyframe and landmark block), in front of the camera.
  std::vector<BundleObservation> observations;
  std::vector<int> num_observers(landmarks.size(), 0);
  // With held warm keyframes, landmarks only they see change nothing and are left out.
  std::vector<bool> free_observer(landmarks.size(), !options.hold_warm_started);
  for (int n = 0; n < static_cast<int>(prepared.nodes.size()); ++n) {
    const int s = prepared.nodes[n].submap;
    std::set<int> seen;
    for (const submap::Observation& observation : prepared.KeyframeOf(n).observations) {
      const int block =
          block_of_root[sets.Find(base[s] + static_cast<int>(observation.landmark_index))];
      if (!seen.insert(block).second) continue;
      BundleObservation bundle_observation{n, block, observation.keypoint_px, nullptr, false};
      const SubmapData& data = prepared.submaps[s];
      const Eigen::Vector3d point_in_camera =
          data.submap->calibration.camera_from_vehicle *
          (variables->poses[n].ToRigid().Inverse() *
           Eigen::Map<const Eigen::Vector3d>(landmarks[block].data()));
      if (point_in_camera.z() < options.min_depth_m) continue;
      observations.push_back(bundle_observation);
      ++num_observers[block];
      if (!prepared.nodes[n].warm) free_observer[block] = true;
    }
  }

  ceres::Problem::Options problem_options;
  problem_options.enable_fast_removal = true;
  ceres::Problem problem(problem_options);
  AddTrajectoryFactors(prepared, options, variables, &problem);
  ceres::LossFunction* reprojection_loss =
      new ceres::HuberLoss(options.reprojection_loss_scale_px / options.keypoint_sigma_px);
  bool loss_used = false;
  for (BundleObservation& observation : observations) {
    if (num_observers[observation.landmark] < 2 || !free_observer[observation.landmark]) {
      observation.removed = true;
      continue;
    }
    const SubmapData& data = prepared.submaps[prepared.nodes[observation.node].submap];
    slam::PoseParameters& pose = variables->poses[observation.node];
    double* point = landmarks[observation.landmark].data();
    observation.residual = problem.AddResidualBlock(
        slam::ReprojectionCostFunctor::Create(data.intrinsics,
                                              data.submap->calibration.camera_from_vehicle,
                                              observation.keypoint_px,
                                              options.keypoint_sigma_px),
        reprojection_loss,
        pose.rotation(),
        pose.translation(),
        point);
    loss_used = true;
    ++summary->num_observations;
    if (multi_session[observation.landmark]) ++summary->num_inter_session_observations;
  }
  if (!loss_used) delete reprojection_loss;
  for (size_t b = 0; b < landmarks.size(); ++b) {
    if (num_observers[b] >= 2 && free_observer[b]) ++summary->num_landmarks;
  }
  const ceres::Solver::Options solver_options = SolverOptions(options,
                                                              options.bundle_max_iterations,
                                                              ceres::SPARSE_NORMAL_CHOLESKY,
                                                              NumFreeKeyframes(prepared, options));

  ceres::Solver::Options later_rounds_options = solver_options;
  later_rounds_options.function_tolerance = options.later_rounds_function_tolerance;
  for (int round = 0; round < options.bundle_rounds; ++round) {
    if (!Solve(absl::StrCat("bundle_", round).c_str(),
               round == 0 ? solver_options : later_rounds_options,
               options.nested_dissection,
               &problem,
               round == 0 ? &summary->bundle_initial_cost : nullptr,
               &summary->bundle_final_cost,
               &summary->bundle_iterations,
               &summary->reason)) {
      return false;
    }
    if (round + 1 == options.bundle_rounds) break;
    // Remove the outliers, then landmarks left with a single observation.
    int num_removed = 0;
    std::vector<int> remaining(landmarks.size(), 0);
    for (BundleObservation& observation : observations) {
      if (observation.removed) continue;
      bool in_front = false;
      if (ReprojectionErrorPx(prepared, *variables, landmarks, observation, &in_front) >
          options.max_reprojection_error_px) {
        problem.RemoveResidualBlock(observation.residual);
        observation.removed = true;
        ++num_removed;
      } else {
        ++remaining[observation.landmark];
      }
    }
    for (BundleObservation& observation : observations) {
      if (observation.removed || remaining[observation.landmark] >= 2) continue;
      problem.RemoveResidualBlock(observation.residual);
      observation.removed = true;
      ++num_removed;
    }
    for (size_t b = 0; b < landmarks.size(); ++b) {
      // All observations of such a landmark are gone.
      if (remaining[b] < 2 && problem.HasParameterBlock(landmarks[b].data())) {
        problem.RemoveParameterBlock(landmarks[b].data());
      }
    }
    summary->num_observations_removed += num_removed;
    if (num_removed == 0) break;
  }
  double sum_squared_px = 0.0;
  int num_kept = 0;
  for (const BundleObservation& observation : observations) {
    if (observation.removed) continue;
    bool in_front = false;
    const double error_px =
        ReprojectionErrorPx(prepared, *variables, landmarks, observation, &in_front);
    if (!in_front) continue;
    sum_squared_px += error_px * error_px;
    ++num_kept;
  }
  summary->rms_reprojection_error_px = num_kept > 0 ? std::sqrt(sum_squared_px / num_kept) : 0.0;
  return true;
}

}  // namespace

absl::Status MergeCore::Options::Validate() const {
  auto positive = [](double value) { return value > 0.0 && std::isfinite(value); };
  if (!positive(max_candidate_distance_m))
    return absl::InvalidArgumentError("max_candidate_distance_m: must be positive");
  if (!(max_candidate_heading_deg >= 0.0 && max_candidate_heading_deg <= 180.0)) {
    return absl::InvalidArgumentError("max_candidate_heading_deg: must lie in [0, 180]");
  }
  if (max_candidates_per_keyframe < 1) {
    return absl::InvalidArgumentError("max_candidates_per_keyframe: need at least 1");
  }
  if (!(link_max_distance_disagreement_m >= 0.0 &&
        std::isfinite(link_max_distance_disagreement_m))) {
    return absl::InvalidArgumentError(
        "link_max_distance_disagreement_m: must be finite and not negative");
  }
  if (!(min_closure_spacing_m >= 0.0 && std::isfinite(min_closure_spacing_m))) {
    return absl::InvalidArgumentError("min_closure_spacing_m: must be finite and not negative");
  }
  if (max_opposite_candidates_per_keyframe < 0) {
    return absl::InvalidArgumentError(
        "max_opposite_candidates_per_keyframe: must not be negative");
  }
  if (!(opposite_candidate_ahead_m >= 0.0 && std::isfinite(opposite_candidate_ahead_m))) {
    return absl::InvalidArgumentError(
        "opposite_candidate_ahead_m: must be finite and not negative");
  }
  if (max_covisible_keyframes < 0)
    return absl::InvalidArgumentError("max_covisible_keyframes: must not be negative");
  if (min_covisible_landmarks < 1)
    return absl::InvalidArgumentError("min_covisible_landmarks: need at least 1");
  if (absl::Status status = matching.Validate(); !status.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("matching.", status.message()));
  }
  if (pnp_max_iterations < 1)
    return absl::InvalidArgumentError("pnp_max_iterations: need at least 1");
  if (!positive(pnp_reprojection_threshold_px)) {
    return absl::InvalidArgumentError("pnp_reprojection_threshold_px: must be positive");
  }
  if (!(pnp_confidence > 0.0 && pnp_confidence < 1.0))
    return absl::InvalidArgumentError("pnp_confidence: must lie in (0, 1)");
  if (min_pnp_inliers < 4) return absl::InvalidArgumentError("min_pnp_inliers: need at least 4");
  if (!(min_pnp_inlier_ratio >= 0.0 && min_pnp_inlier_ratio <= 1.0)) {
    return absl::InvalidArgumentError("min_pnp_inlier_ratio: must lie in [0, 1]");
  }
  if (!positive(max_pnp_rms_error_px))
    return absl::InvalidArgumentError("max_pnp_rms_error_px: must be positive");
  if (!positive(max_closure_distance_m))
    return absl::InvalidArgumentError("max_closure_distance_m: must be positive");
  if (!positive(consensus_translation_m))
    return absl::InvalidArgumentError("consensus_translation_m: must be positive");
  if (!(consensus_translation_per_m >= 0.0)) {
    return absl::InvalidArgumentError("consensus_translation_per_m: must not be negative");
  }
  if (!positive(consensus_rotation_deg))
    return absl::InvalidArgumentError("consensus_rotation_deg: must be positive");
  if (!positive(closure_translation_sigma_m)) {
    return absl::InvalidArgumentError("closure_translation_sigma_m: must be positive");
  }
  if (!positive(closure_rotation_sigma_rad)) {
    return absl::InvalidArgumentError("closure_rotation_sigma_rad: must be positive");
  }
  if (!positive(closure_loss_scale))
    return absl::InvalidArgumentError("closure_loss_scale: must be positive");
  if (!positive(gate_translation_m))
    return absl::InvalidArgumentError("gate_translation_m: must be positive");
  if (!positive(gate_rotation_deg))
    return absl::InvalidArgumentError("gate_rotation_deg: must be positive");
  if (max_pose_graph_rounds < 1)
    return absl::InvalidArgumentError("max_pose_graph_rounds: need at least 1");
  for (int axis = 0; axis < 3; ++axis) {
    if (!positive(submap_translation_sigma_m[axis])) {
      return absl::InvalidArgumentError(
          absl::StrCat("submap_translation_sigma_m[", axis, "]: must be positive"));
    }
    if (!(submap_translation_sigma_per_m[axis] >= 0.0)) {
      return absl::InvalidArgumentError(
          absl::StrCat("submap_translation_sigma_per_m[", axis, "]: must not be negative"));
    }
  }
  if (!positive(submap_rotation_sigma_rad)) {
    return absl::InvalidArgumentError("submap_rotation_sigma_rad: must be positive");
  }
  if (!(submap_rotation_sigma_per_m_rad >= 0.0)) {
    return absl::InvalidArgumentError("submap_rotation_sigma_per_m_rad: must not be negative");
  }
  if (!(gravity_prior_sigma_rad >= 0.0))
    return absl::InvalidArgumentError("gravity_prior_sigma_rad: must not be negative");
  if (!(session_scale_sigma >= 0.0 && session_scale_sigma <= 0.1)) {
    return absl::InvalidArgumentError("session_scale_sigma: must lie in [0, 0.1]");
  }
  if (!(session_body_pitch_sigma_rad >= 0.0 && session_body_pitch_sigma_rad <= 0.1)) {
    return absl::InvalidArgumentError("session_body_pitch_sigma_rad: must lie in [0, 0.1]");
  }
  if (!positive(gps_bias_sigma_m))
    return absl::InvalidArgumentError("gps_bias_sigma_m: must be positive");
  if (!positive(gps_vertical_factor))
    return absl::InvalidArgumentError("gps_vertical_factor: must be positive");
  if (!positive(gps_bias_correlation_s))
    return absl::InvalidArgumentError("gps_bias_correlation_s: must be positive");
  if (!positive(gps_white_sigma_m))
    return absl::InvalidArgumentError("gps_white_sigma_m: must be positive");
  if (!positive(gps_loss_scale))
    return absl::InvalidArgumentError("gps_loss_scale: must be positive");
  if (!gps_antenna_in_vehicle.allFinite())
    return absl::InvalidArgumentError("gps_antenna_in_vehicle: must be finite");
  if (!positive(keypoint_sigma_px))
    return absl::InvalidArgumentError("keypoint_sigma_px: must be positive");
  if (!positive(reprojection_loss_scale_px)) {
    return absl::InvalidArgumentError("reprojection_loss_scale_px: must be positive");
  }
  if (!positive(max_reprojection_error_px)) {
    return absl::InvalidArgumentError("max_reprojection_error_px: must be positive");
  }
  if (bundle_rounds < 1) return absl::InvalidArgumentError("bundle_rounds: need at least 1");
  if (!(max_merge_distance_m >= 0.0))
    return absl::InvalidArgumentError("max_merge_distance_m: must not be negative");
  if (!(max_merge_distance_per_m >= 0.0)) {
    return absl::InvalidArgumentError("max_merge_distance_per_m: must not be negative");
  }
  if (!positive(min_depth_m)) return absl::InvalidArgumentError("min_depth_m: must be positive");
  if (pose_graph_max_iterations < 1)
    return absl::InvalidArgumentError("pose_graph_max_iterations: need at least 1");
  if (bundle_max_iterations < 1)
    return absl::InvalidArgumentError("bundle_max_iterations: need at least 1");
  if (!positive(function_tolerance))
    return absl::InvalidArgumentError("function_tolerance: must be positive");
  if (!positive(later_rounds_function_tolerance))
    return absl::InvalidArgumentError("later_rounds_function_tolerance: must be positive");
  return absl::OkStatus();
}

double MergeSummary::max_session_scale_change() const {
  double largest = 0.0;
  for (const auto& [session, scale] : session_scales) largest = std::max(largest, std::abs(scale - 1.0));
  return largest;
}

std::string MergeSummary::BriefReport() const {
  std::string report = absl::StrFormat(
      "merge %s: %d sessions, %d submaps, %d keyframes (%d outside the region, %d warm) in %.2f s "
      "(%.0f keyframes/s)\n"
      "  closures: %d pairs tried, %d verified, %d rejected by consensus, %d by gating, %d "
      "accepted "
      "(after the pose graph: rms %.3f m, %.4f rad)\n"
      "  pose graph: %d submap links (%d left out), %d rounds, %d iterations, cost %.1f -> %.1f; "
      "keyframes in %d groups joined by GPS alone (the largest %d; nearest %.1f m apart); "
      "session scales within %.3f %% of 1\n"
      "  bundle: %d landmarks (%d merged, %d merges refused), %d observations (%d across sessions, "
      "%d removed), "
      "%d iterations, cost %.1f -> %.1f, rms %.3f px\n"
      "  seconds: prepare %.3f, matching %.3f, pose graph %.3f, bundle %.3f\n"
      "  reason: %s",
      success ? "ok" : "FAILED",
      num_sessions,
      num_submaps,
      num_keyframes,
      num_keyframes_outside_region,
      num_keyframes_warm_started,
      total_seconds,
      keyframes_per_second(),
      num_pairs_tried,
      num_closures_verified,
      num_closures_rejected_by_consensus,
      num_closures_rejected_by_gating,
      num_closures_accepted,
      closure_rms_translation_m,
      closure_rms_rotation_rad,
      num_submap_links,
      num_submap_links_skipped,
      pose_graph_rounds,
      pose_graph_iterations,
      pose_graph_initial_cost,
      pose_graph_final_cost,
      num_joined_groups,
      largest_group_keyframes,
      nearest_group_gap_m,
      100.0 * max_session_scale_change(),
      num_landmarks,
      num_landmarks_merged,
      num_landmark_merges_refused,
      num_observations,
      num_inter_session_observations,
      num_observations_removed,
      bundle_iterations,
      bundle_initial_cost,
      bundle_final_cost,
      rms_reprojection_error_px,
      prepare_seconds,
      matching_seconds,
      pose_graph_seconds,
      bundle_seconds,
      reason);
  for (const SessionPairSummary& pair : session_pairs) {
    absl::StrAppendFormat(&report,
                          "\n  %s ~ %s: %d tried (%d more beside closures), %d verified, %d "
                          "accepted (%.0f %%)",
                          pair.session_a,
                          pair.session_b,
                          pair.num_tried,
                          pair.num_covered,
                          pair.num_verified,
                          pair.num_accepted,
                          100.0 * pair.success_rate());
  }
  return report;
}

const char* ClosureStatusName(ClosureStatus status) {
  switch (status) {
    case ClosureStatus::kAccepted:
      return "accepted";
    case ClosureStatus::kUnknownKeyframe:
      return "unknown_keyframe";
    case ClosureStatus::kRejectedByConsensus:
      return "rejected_by_consensus";
    case ClosureStatus::kRejectedByGating:
      return "rejected_by_gating";
  }
  return "unknown";
}

const AlignedKeyframe* MergeResult::Find(const KeyframeId& id) const {
  const auto it = std::lower_bound(
      keyframes.begin(),
      keyframes.end(),
      id,
      [](const AlignedKeyframe& keyframe, const KeyframeId& key) { return keyframe.id < key; });
  return it != keyframes.end() && it->id == id ? &*it : nullptr;
}

std::map<KeyframeId, GlobalPose> MergeResult::GlobalPoses() const {
  const TileFrame frame(frame_origin);
  std::map<KeyframeId, GlobalPose> poses;
  for (const AlignedKeyframe& keyframe : keyframes)
    poses[keyframe.id] = frame.ToGlobal(keyframe.tile_from_vehicle);
  return poses;
}

absl::StatusOr<LoopClosureSet> MergeCore::FindLoopClosures(const MergeRequest& request) const {
  if (absl::Status valid = options_.Validate(); !valid.ok()) return valid;
  absl::StatusOr<Prepared> prepared = Prepare(request);
  if (!prepared.ok()) return prepared.status();
  return FindClosures(*prepared, options_);
}

// Groups of the merged keyframes that only GPS places relative to each other: a submap's
// keyframes form one piece (its own relative poses chain them, across the stretches outside
// the region too), which the odometry links between consecutive submaps and the accepted
// closures join.
struct JoinedGroups {
  int count = 0;
  int largest_keyframes = 0;
  // Per node, its group (a submap index standing for it), and the largest group.
  std::vector<int> group_of_node;
  int largest = -1;
};

JoinedGroups CountJoinedGroups(const Prepared& prepared, const std::vector<Closure>& closures) {
  std::vector<int> parent(prepared.submaps.size());
  for (size_t s = 0; s < parent.size(); ++s) parent[s] = static_cast<int>(s);
  auto root = [&parent](int s) {
    while (parent[s] != s) s = parent[s] = parent[parent[s]];
    return s;
  };
  auto join = [&](int node_a, int node_b) {
    parent[root(prepared.nodes[node_a].submap)] = root(prepared.nodes[node_b].submap);
  };
  for (const auto& [previous, node] : prepared.submap_links) join(previous, node);
  for (const Closure& closure : closures) {
    if (closure.accepted) join(closure.query, closure.reference);
  }
  std::map<int, int> keyframes_of_group;
  for (const Node& node : prepared.nodes) ++keyframes_of_group[root(node.submap)];
  JoinedGroups groups;
  groups.count = static_cast<int>(keyframes_of_group.size());
  for (const auto& [group, keyframes] : keyframes_of_group) {
    if (keyframes > groups.largest_keyframes) groups.largest = group;
    groups.largest_keyframes = std::max(groups.largest_keyframes, keyframes);
  }
  for (const Node& node : prepared.nodes) groups.group_of_node.push_back(root(node.submap));
  return groups;
}

// The horizontal distance between the nearest two keyframes of different groups at
// `variables`, m; 0 with one group.
double NearestGroupGapM(const JoinedGroups& groups, const Variables& variables) {
  if (groups.count < 2) return 0.0;
  // Every pair of groups has a member outside the largest group: from those keyframes to
  // every keyframe of another group.
  double nearest_squared_m2 = std::numeric_limits<double>::infinity();
  for (size_t a = 0; a < groups.group_of_node.size(); ++a) {
    if (groups.group_of_node[a] == groups.largest) continue;
    const std::array<double, 3>& position_a = variables.poses[a].translation_m;
    for (size_t b = 0; b < groups.group_of_node.size(); ++b) {
      if (groups.group_of_node[b] == groups.group_of_node[a]) continue;
      const std::array<double, 3>& position_b = variables.poses[b].translation_m;
      nearest_squared_m2 = std::min(nearest_squared_m2, std::pow(position_b[0] - position_a[0], 2) +
                                                            std::pow(position_b[1] - position_a[1], 2));
    }
  }
  return std::sqrt(nearest_squared_m2);
}

absl::StatusOr<MergeResult> MergeCore::Optimize(const MergeRequest& request,
                                                const LoopClosureSet& closure_set) const {
  if (absl::Status valid = options_.Validate(); !valid.ok()) return valid;
  const Clock::time_point start = Clock::now();
  absl::StatusOr<Prepared> prepared_or = Prepare(request);
  if (!prepared_or.ok()) return prepared_or.status();
  prepared_or->submap_links =
      SubmapLinks(*prepared_or, options_, &prepared_or->num_submap_links_skipped);
  const Prepared& prepared = *prepared_or;

  MergeResult result;
  result.frame_origin = request.frame_origin;
  MergeSummary& summary = result.summary;
  summary.num_submaps = static_cast<int>(prepared.submaps.size());
  summary.num_sessions = static_cast<int>(prepared.sessions.size());
  summary.num_keyframes = static_cast<int>(prepared.nodes.size());
  summary.num_submap_links = static_cast<int>(prepared.submap_links.size());
  summary.num_submap_links_skipped = prepared.num_submap_links_skipped;
  summary.num_keyframes_outside_region = prepared.num_outside_region;
  summary.num_keyframes_warm_started = prepared.num_warm_started;
  summary.matching_seconds = closure_set.seconds;
  for (const auto& [pair, count] : closure_set.num_tried) summary.num_pairs_tried += count;
  for (const auto& [pair, count] : closure_set.num_covered) summary.num_pairs_covered += count;

  std::vector<Closure> closures;
  result.closure_status.assign(closure_set.closures.size(), ClosureStatus::kUnknownKeyframe);
  for (size_t c = 0; c < closure_set.closures.size(); ++c) {
    const LoopClosure& source = closure_set.closures[c];
    const int query = prepared.NodeOf(source.query);
    const int reference = prepared.NodeOf(source.reference);
    if (query < 0 || reference < 0 ||
        prepared.nodes[query].submap == prepared.nodes[reference].submap) {
      ++summary.num_closures_unknown;
      continue;
    }
    closures.push_back(
        Closure{&source, static_cast<int>(c), query, reference, true, ClosureStatus::kAccepted});
  }
  summary.num_closures_verified = static_cast<int>(closures.size());
  summary.prepare_seconds = SecondsSince(start);

  if (prepared.nodes.empty()) {
    summary.success = true;
    summary.reason = "no keyframes to merge";
    summary.total_seconds = summary.matching_seconds + SecondsSince(start);
    return result;
  }

  Clock::time_point stage_start = Clock::now();
  Variables variables = InitialVariables(prepared);
  summary.num_closures_rejected_by_consensus = ConsensusVote(prepared, options_, &closures);
  const bool relaxed = RelaxPoseGraph(prepared, options_, &closures, &variables, &summary);
  summary.pose_graph_seconds = SecondsSince(stage_start);

  double sum_squared_m = 0.0;
  double sum_squared_rad = 0.0;
  std::map<std::pair<std::string, std::string>, SessionPairSummary> pairs;
  auto entry_of = [&pairs](const std::pair<std::string, std::string>& pair) -> SessionPairSummary& {
    SessionPairSummary& entry = pairs[pair];
    entry.session_a = pair.first;
    entry.session_b = pair.second;
    return entry;
  };
  for (const auto& [pair, count] : closure_set.num_tried) entry_of(pair).num_tried = count;
  for (const auto& [pair, count] : closure_set.num_covered) entry_of(pair).num_covered = count;
  for (const Closure& closure : closures) {
    SessionPairSummary& entry = entry_of(SessionPair(prepared, closure.query, closure.reference));
    ++entry.num_verified;
    if (!closure.accepted) continue;
    ++entry.num_accepted;
    ++summary.num_closures_accepted;
    const geo::Rigid3d estimated = EstimatedReferenceFromQuery(variables, closure);
    sum_squared_m +=
        (estimated.translation - closure.source->reference_from_query.translation).squaredNorm();
    sum_squared_rad += std::pow(
        RotationAngle(estimated.rotation, closure.source->reference_from_query.rotation), 2);
  }
  for (auto& [pair, entry] : pairs) summary.session_pairs.push_back(entry);
  const JoinedGroups groups = CountJoinedGroups(prepared, closures);
  summary.num_joined_groups = groups.count;
  summary.largest_group_keyframes = groups.largest_keyframes;
  for (const Closure& closure : closures) result.closure_status[closure.index] = closure.status;
  if (summary.num_closures_accepted > 0) {
    summary.closure_rms_translation_m = std::sqrt(sum_squared_m / summary.num_closures_accepted);
    summary.closure_rms_rotation_rad = std::sqrt(sum_squared_rad / summary.num_closures_accepted);
  }

  bool bundled = true;
  if (relaxed && options_.bundle_adjustment) {
    stage_start = Clock::now();
    bundled = BundleAdjust(prepared, options_, closures, &variables, &summary);
    summary.bundle_seconds = SecondsSince(stage_start);
  }
  summary.success = relaxed && bundled;
  summary.nearest_group_gap_m = NearestGroupGapM(groups, variables);
  for (size_t s = 0; s < prepared.sessions.size(); ++s) {
    summary.session_scales[prepared.sessions[s]] = variables.odometry_calibration[s][0];
    summary.session_body_pitches_rad[prepared.sessions[s]] = variables.odometry_calibration[s][2];
  }

  for (size_t n = 0; n < prepared.nodes.size(); ++n) {
    AlignedKeyframe keyframe;
    keyframe.id = prepared.IdOf(static_cast<int>(n));
    keyframe.session_id = prepared.sessions[prepared.nodes[n].session];
    keyframe.stamp_ns = prepared.nodes[n].stamp_ns;
    keyframe.tile_from_vehicle = variables.poses[n].ToRigid();
    keyframe.initial_tile_from_vehicle = prepared.nodes[n].rough;
    result.keyframes.push_back(std::move(keyframe));
  }
  std::sort(result.keyframes.begin(),
            result.keyframes.end(),
            [](const AlignedKeyframe& a, const AlignedKeyframe& b) { return a.id < b.id; });
  summary.total_seconds = summary.matching_seconds + SecondsSince(start);
  return result;
}

absl::StatusOr<MergeResult> MergeCore::Merge(const MergeRequest& request) const {
  const Clock::time_point start = Clock::now();
  absl::StatusOr<LoopClosureSet> closures = FindLoopClosures(request);
  if (!closures.ok()) return closures.status();
  absl::StatusOr<MergeResult> result = Optimize(request, *closures);
  if (result.ok()) result->summary.total_seconds = SecondsSince(start);
  return result;
}

}  // namespace semedge::merge
