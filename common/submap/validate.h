#pragma once

#include <cstddef>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/submap/codec.h"
#include "common/submap/submap.h"

namespace semedge::submap {

// Limits of a valid submap. The defaults admit every plausible drive and reject what would
// harm the backend (absurd sizes, coordinates off the planet, non-finite numbers).
struct ValidationLimits {
  // Longest id (submap, vehicle, session), characters.
  size_t max_id_length = 128;
  // Keyframes per submap.
  size_t max_keyframes = 5000;
  // Landmarks per submap.
  size_t max_landmarks = 200000;
  // Observations per keyframe.
  size_t max_observations_per_keyframe = 5000;
  // Contours per keyframe.
  size_t max_contours_per_keyframe = 1000;
  // Contours per submap, all keyframes together.
  size_t max_contours_per_submap = 200000;
  // Points per contour.
  size_t max_points_per_contour = 20000;
  // Farthest keyframe or landmark from the anchor, metres.
  double max_distance_from_anchor_m = 5000.0;
  // Largest GPS offset from the anchor, degrees.
  double max_gps_offset_deg = 0.1;
  // Largest GPS standard deviation, metres.
  double max_gps_sigma_m = 1000.0;
  // Largest odometry step between keyframes, metres.
  double max_odometry_step_m = 1000.0;
  // How far contour points and keypoints may lie outside the image, pixels.
  double image_margin_px = 1.0;

  absl::Status Validate() const;
};

// Checks every rule a submap must satisfy before it is stored. On the first violation,
// INVALID_ARGUMENT whose message starts with the field path, for example
// "keyframes[12].contours[3].points: 1 point, need 2".
absl::Status Validate(const Submap& submap, const ValidationLimits& limits = ValidationLimits());

// OK for the format versions this build reads and writes (kOldestFormatVersion to
// kFormatVersion), else INVALID_ARGUMENT naming format_version; the codec checks it first.
absl::Status CheckFormatVersion(int version);

// OK for a descriptor length a submap may send (IsDescriptorBits), else INVALID_ARGUMENT
// naming descriptor_bits.
absl::Status CheckDescriptorBits(int bits);

// OK where landmark `index` of `submap` has no descriptor bit set beyond
// submap.descriptor_bits (which CheckDescriptorBits must accept), else INVALID_ARGUMENT naming
// landmarks[index].descriptor.
absl::Status CheckDescriptorTail(const Submap& submap, size_t index);

// The descriptor bits that a wire message sends (its descriptor_bits, 0 for all of them), or
// CheckDescriptorBits' error.
absl::StatusOr<int> DescriptorBitsOf(const v1::Submap& message);

// `codec` with the counts that its decode admits (CodecOptions::max_keyframes, ...) set to
// those that `limits` admits, so that a decode refuses early only what Validate would refuse.
CodecOptions WithCountLimits(CodecOptions codec, const ValidationLimits& limits);

}  // namespace semedge::submap
