#include "common/submap/validate.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>

#include "absl/strings/str_cat.h"
#include "common/geo/tile_math.h"
#include "common/submap/field_path.h"
#include "common/util/status_macros.h"

namespace semedge::submap {
namespace {

absl::Status Invalid(const FieldPath& path, const std::string& reason) {
  return absl::InvalidArgumentError(absl::StrCat(path.ToString(), ": ", reason));
}

bool IsIdCharacter(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '-' ||
         c == '_' || c == '.' || c == ':' || c == '/' || c == '@';
}

absl::Status CheckId(const FieldPath& path, const std::string& id, size_t max_length) {
  if (id.empty()) return Invalid(path, "empty");
  if (id.size() > max_length) {
    return Invalid(path, absl::StrCat(id.size(), " characters, at most ", max_length));
  }
  for (size_t i = 0; i < id.size(); ++i) {
    if (!IsIdCharacter(id[i])) {
      return Invalid(path, absl::StrCat("character ", i, " is not one of A-Z a-z 0-9 - _ . : / @"));
    }
  }
  return absl::OkStatus();
}

absl::Status CheckRange(const FieldPath& path, double value, double lo, double hi) {
  if (!std::isfinite(value)) return Invalid(path, absl::StrCat(value, " is not finite"));
  if (value < lo || value > hi) {
    return Invalid(path, absl::StrCat(value, " is outside [", lo, ", ", hi, "]"));
  }
  return absl::OkStatus();
}

absl::Status CheckCount(const FieldPath& path, size_t count, size_t lo, size_t hi, const char* noun) {
  if (count < lo) {
    return Invalid(path, absl::StrCat(count, " ", noun, count == 1 ? "" : "s", ", need ", lo));
  }
  if (count > hi) {
    return Invalid(path, absl::StrCat(count, " ", noun, count == 1 ? "" : "s", ", at most ", hi));
  }
  return absl::OkStatus();
}

absl::Status CheckQuaternion(const FieldPath& path, const Eigen::Quaterniond& q) {
  const double norm = q.norm();
  if (!std::isfinite(norm) || std::abs(norm - 1.0) > 1e-6) return Invalid(path, "not a unit quaternion");
  return absl::OkStatus();
}

absl::Status CheckImagePoint(const FieldPath& path,
                             const Eigen::Vector2d& point,
                             const CameraCalibration& calibration,
                             double margin_px) {
  // Written so that NaN fails too.
  if (!(point.x() >= -margin_px && point.y() >= -margin_px && point.x() <= calibration.width_px + margin_px &&
        point.y() <= calibration.height_px + margin_px)) {
    return Invalid(path, absl::StrCat("(", point.x(), ", ", point.y(), ") lies outside the ", calibration.width_px,
                                      "x", calibration.height_px, " image"));
  }
  return absl::OkStatus();
}

bool IsKnownClass(SemanticClass semantic_class) {
  return semantic_class != v1::SEMANTIC_CLASS_UNSPECIFIED && v1::SemanticClass_IsValid(semantic_class);
}

absl::Status ValidateCalibration(const CameraCalibration& c) {
  const FieldPath path("calibration");
  SEMEDGE_RETURN_IF_ERROR(CheckRange(path.Field("width_px"), c.width_px, 16, 16384));
  SEMEDGE_RETURN_IF_ERROR(CheckRange(path.Field("height_px"), c.height_px, 16, 16384));
  SEMEDGE_RETURN_IF_ERROR(CheckRange(path.Field("fx_px"), c.fx_px, 1.0, 100000.0));
  SEMEDGE_RETURN_IF_ERROR(CheckRange(path.Field("fy_px"), c.fy_px, 1.0, 100000.0));
  SEMEDGE_RETURN_IF_ERROR(CheckRange(path.Field("cx_px"), c.cx_px, 0.0, c.width_px));
  SEMEDGE_RETURN_IF_ERROR(CheckRange(path.Field("cy_px"), c.cy_px, 0.0, c.height_px));
  SEMEDGE_RETURN_IF_ERROR(CheckRange(path.Field("camera_height_m"), c.camera_height_m, 0.2, 5.0));
  SEMEDGE_RETURN_IF_ERROR(
      CheckQuaternion(path.Field("camera_from_vehicle.rotation"), c.camera_from_vehicle.rotation));
  for (int axis = 0; axis < 3; ++axis) {
    SEMEDGE_RETURN_IF_ERROR(CheckRange(path.Field("camera_from_vehicle.translation"),
                                       c.camera_from_vehicle.translation[axis], -10.0, 10.0));
  }
  return absl::OkStatus();
}

absl::Status ValidateGps(const FieldPath& path, const Submap& submap, const GpsFix& gps,
                         const ValidationLimits& limits) {
  const double max = limits.max_gps_offset_deg;
  SEMEDGE_RETURN_IF_ERROR(CheckRange(path.Field("latitude_deg"), gps.latitude_deg,
                                     submap.anchor.latitude_deg - max, submap.anchor.latitude_deg + max));
  SEMEDGE_RETURN_IF_ERROR(CheckRange(path.Field("longitude_deg"), gps.longitude_deg,
                                     submap.anchor.longitude_deg - max, submap.anchor.longitude_deg + max));
  SEMEDGE_RETURN_IF_ERROR(CheckRange(path.Field("altitude_m"), gps.altitude_m, submap.anchor.altitude_m - 1000.0,
                                     submap.anchor.altitude_m + 1000.0));
  for (int axis = 0; axis < 3; ++axis) {
    SEMEDGE_RETURN_IF_ERROR(
        CheckRange(path.Field("sigma_enu_m"), gps.sigma_enu_m[axis], 0.001, limits.max_gps_sigma_m));
  }
  return absl::OkStatus();
}

absl::Status ValidateContour(const FieldPath& path, const Contour& c, const CameraCalibration& calibration,
                             const ValidationLimits& limits) {
  if (!IsKnownClass(c.semantic_class)) {
    return Invalid(path.Field("semantic_class"),
                   absl::StrCat(static_cast<int>(c.semantic_class), " is not a known class"));
  }
  const FieldPath points = path.Field("points");
  SEMEDGE_RETURN_IF_ERROR(
      CheckCount(points, c.points_px.size(), c.closed ? 3 : 2, limits.max_points_per_contour, "point"));
  if (c.closed && (c.start_cut || c.end_cut)) {
    return Invalid(path.Field("closed"), "a closed contour has no cut ends");
  }
  for (size_t k = 0; k < c.points_px.size(); ++k) {
    SEMEDGE_RETURN_IF_ERROR(CheckImagePoint(points.Index(k), c.points_px[k], calibration, limits.image_margin_px));
    if (k > 0 && c.points_px[k] == c.points_px[k - 1]) {
      return Invalid(points.Index(k), "repeats the previous point");
    }
  }
  return absl::OkStatus();
}

absl::Status ValidateKeyframe(const FieldPath& path,
                              const Submap& submap,
                              size_t index,
                              const ValidationLimits& limits) {
  const Keyframe& kf = submap.keyframes[index];
  if (index > 0 && kf.stamp_ns <= submap.keyframes[index - 1].stamp_ns) {
    return Invalid(path.Field("stamp_ns"), "not later than the previous keyframe");
  }
  if (index == 0 && kf.stamp_ns < submap.anchor.stamp_ns) {
    return Invalid(path.Field("stamp_ns"), "earlier than anchor.stamp_ns");
  }
  SEMEDGE_RETURN_IF_ERROR(CheckQuaternion(path.Field("anchor_from_vehicle.rotation"), kf.anchor_from_vehicle.rotation));
  const Eigen::Vector3d& position = kf.anchor_from_vehicle.translation;
  if (!position.allFinite() || position.norm() > limits.max_distance_from_anchor_m) {
    return Invalid(path.Field("anchor_from_vehicle.translation"),
                   absl::StrCat(position.norm(), " m from the anchor, at most ", limits.max_distance_from_anchor_m));
  }
  if (kf.gps) SEMEDGE_RETURN_IF_ERROR(ValidateGps(path.Field("gps"), submap, *kf.gps, limits));
  SEMEDGE_RETURN_IF_ERROR(
      CheckRange(path.Field("odometry.distance_m"), kf.odometry.distance_m, 0.0, limits.max_odometry_step_m));
  SEMEDGE_RETURN_IF_ERROR(CheckRange(path.Field("odometry.yaw_change_rad"), kf.odometry.yaw_change_rad, -M_PI, M_PI));

  const FieldPath observations = path.Field("observations");
  SEMEDGE_RETURN_IF_ERROR(
      CheckCount(observations, kf.observations.size(), 0, limits.max_observations_per_keyframe, "observation"));
  for (size_t j = 0; j < kf.observations.size(); ++j) {
    const Observation& o = kf.observations[j];
    const FieldPath observation = observations.Index(j);
    if (o.landmark_index >= submap.landmarks.size()) {
      return Invalid(observation.Field("landmark_index"),
                     absl::StrCat(o.landmark_index, " but the submap has ", submap.landmarks.size(), " landmarks"));
    }
    if (j > 0 && o.landmark_index <= kf.observations[j - 1].landmark_index) {
      return Invalid(observation.Field("landmark_index"), "not above the previous observation's (sorted, unique)");
    }
    SEMEDGE_RETURN_IF_ERROR(CheckImagePoint(observation.Field("keypoint_px"), o.keypoint_px, submap.calibration, 0.0));
  }

  const FieldPath contours = path.Field("contours");
  SEMEDGE_RETURN_IF_ERROR(CheckCount(contours, kf.contours.size(), 0, limits.max_contours_per_keyframe, "contour"));
  for (size_t j = 0; j < kf.contours.size(); ++j) {
    SEMEDGE_RETURN_IF_ERROR(ValidateContour(contours.Index(j), kf.contours[j], submap.calibration, limits));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status ValidationLimits::Validate() const {
  if (max_id_length == 0 || max_keyframes == 0 || max_points_per_contour < 3) {
    return absl::InvalidArgumentError("ValidationLimits: counts must admit a minimal submap");
  }
  if (!(max_distance_from_anchor_m > 0) || !(max_gps_offset_deg > 0) || !(max_gps_sigma_m > 0) ||
      !(image_margin_px >= 0)) {
    return absl::InvalidArgumentError("ValidationLimits: distances must be positive");
  }
  return absl::OkStatus();
}

CodecOptions WithCountLimits(CodecOptions codec, const ValidationLimits& limits) {
  codec.max_keyframes = limits.max_keyframes;
  codec.max_landmarks = limits.max_landmarks;
  codec.max_contours = limits.max_contours_per_submap;
  codec.max_points_per_contour = limits.max_points_per_contour;
  codec.max_observations_per_keyframe = limits.max_observations_per_keyframe;
  return codec;
}

absl::Status CheckFormatVersion(int version) {
  if (version < kOldestFormatVersion || version > kFormatVersion) {
    return Invalid(FieldPath("format_version"),
                   absl::StrCat(version, " is not supported (supported: ", kOldestFormatVersion, " to ", kFormatVersion, ")"));
  }
  return absl::OkStatus();
}

absl::Status CheckDescriptorBits(int bits) {
  if (!IsDescriptorBits(bits)) {
    return Invalid(FieldPath("descriptor_bits"), absl::StrCat(bits, ", need a multiple of ", kDescriptorBitStep,
                                                              " from ", kDescriptorBitStep, " to ", kDescriptorBits));
  }
  return absl::OkStatus();
}

absl::Status CheckDescriptorTail(const Submap& submap, size_t index) {
  const Descriptor& descriptor = submap.landmarks[index].descriptor;
  const auto is_set = [](uint8_t byte) { return byte != 0; };
  if (std::any_of(descriptor.begin() + submap.descriptor_bits / 8, descriptor.end(), is_set)) {
    return Invalid(FieldPath("landmarks").Index(index).Field("descriptor"),
                   absl::StrCat("bits set beyond descriptor_bits (", submap.descriptor_bits, ")"));
  }
  return absl::OkStatus();
}

absl::StatusOr<int> DescriptorBitsOf(const v1::Submap& message) {
  if (message.descriptor_bits() == 0) return kDescriptorBits;
  const int bits =
      static_cast<int>(std::min<uint32_t>(message.descriptor_bits(), std::numeric_limits<int>::max()));
  SEMEDGE_RETURN_IF_ERROR(CheckDescriptorBits(bits));
  return bits;
}

absl::Status Validate(const Submap& submap, const ValidationLimits& limits) {
  SEMEDGE_RETURN_IF_ERROR(CheckFormatVersion(submap.format_version));
  SEMEDGE_RETURN_IF_ERROR(CheckDescriptorBits(submap.descriptor_bits));
  SEMEDGE_RETURN_IF_ERROR(CheckId(FieldPath("submap_id"), submap.submap_id, limits.max_id_length));
  SEMEDGE_RETURN_IF_ERROR(CheckId(FieldPath("vehicle_id"), submap.vehicle_id, limits.max_id_length));
  SEMEDGE_RETURN_IF_ERROR(CheckId(FieldPath("session_id"), submap.session_id, limits.max_id_length));
  SEMEDGE_RETURN_IF_ERROR(ValidateCalibration(submap.calibration));

  const AnchorPose& anchor = submap.anchor;
  const FieldPath anchor_path("anchor");
  SEMEDGE_RETURN_IF_ERROR(CheckRange(anchor_path.Field("latitude_deg"), anchor.latitude_deg, -geo::kMaxLatitudeDeg,
                                     geo::kMaxLatitudeDeg));
  SEMEDGE_RETURN_IF_ERROR(CheckRange(anchor_path.Field("longitude_deg"), anchor.longitude_deg, -180.0, 180.0));
  SEMEDGE_RETURN_IF_ERROR(CheckRange(anchor_path.Field("altitude_m"), anchor.altitude_m, -1000.0, 10000.0));
  SEMEDGE_RETURN_IF_ERROR(CheckQuaternion(anchor_path.Field("enu_from_anchor"), anchor.enu_from_anchor));

  const FieldPath keyframes("keyframes");
  const FieldPath landmarks("landmarks");
  SEMEDGE_RETURN_IF_ERROR(CheckCount(keyframes, submap.keyframes.size(), 1, limits.max_keyframes, "keyframe"));
  SEMEDGE_RETURN_IF_ERROR(CheckCount(landmarks, submap.landmarks.size(), 0, limits.max_landmarks, "landmark"));
  size_t contours = 0;
  for (const Keyframe& kf : submap.keyframes) contours += kf.contours.size();
  if (contours > limits.max_contours_per_submap) {
    return Invalid(FieldPath("keyframes[].contours"),
                   absl::StrCat(contours, " contours in all, at most ", limits.max_contours_per_submap));
  }
  // Landmarks first: from format version 2 on, a bad landmark also moves the keypoints decoded
  // from its projection; it is reported as itself, not as a keypoint outside the image.
  for (size_t i = 0; i < submap.landmarks.size(); ++i) {
    const Eigen::Vector3d& position = submap.landmarks[i].position_in_anchor;
    if (!position.allFinite() || position.norm() > limits.max_distance_from_anchor_m) {
      const FieldPath landmark = landmarks.Index(i);
      return Invalid(landmark.Field("position_in_anchor"),
                     absl::StrCat(position.norm(), " m from the anchor, at most ", limits.max_distance_from_anchor_m));
    }
    SEMEDGE_RETURN_IF_ERROR(CheckDescriptorTail(submap, i));
  }
  for (size_t i = 0; i < submap.keyframes.size(); ++i) {
    SEMEDGE_RETURN_IF_ERROR(ValidateKeyframe(keyframes.Index(i), submap, i, limits));
  }
  return absl::OkStatus();
}

}  // namespace semedge::submap
