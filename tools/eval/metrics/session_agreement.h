#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"

namespace semedge::eval {

// How well sessions agree with each other where they drive the same road. For every keyframe
// i and every other session with a keyframe within radius_m of it (horizontally, by the
// reference positions), take that session's nearest keyframe j; the error is the horizontal
// length of (estimate_i - estimate_j) - (reference_i - reference_j): how far the estimate
// has the two sessions placed against each other there. An offset that both sessions share,
// such as the tile's common GPS error, does not count, and a turn they share little (a
// turn by theta adds about theta times their distance); how far one session lies from the
// other counts, whatever its cause.
//
//   absl::StatusOr<SessionAgreement> agreement =
//       InterSessionAgreement(truth_xy, merged_xy, session_of_keyframe, {});
//   if (agreement.ok()) stats = ComputeErrorStats(agreement->errors_m);
struct SessionAgreementOptions {
  // Largest reference distance of two keyframes that are compared, m.
  double radius_m = 8.0;
};

struct SessionAgreement {
  // One error per (keyframe, other session) pair, metres, by keyframe in input order and
  // then by session.
  std::vector<double> errors_m;
  // Keyframes with at least one other session within the radius.
  int64_t num_keyframes_paired = 0;
};

// INVALID_ARGUMENT for differently sized inputs, non-finite positions or radius_m <= 0.
absl::StatusOr<SessionAgreement> InterSessionAgreement(const std::vector<Eigen::Vector2d>& reference,
                                                       const std::vector<Eigen::Vector2d>& estimate,
                                                       const std::vector<int>& session,
                                                       const SessionAgreementOptions& options);

}  // namespace semedge::eval
