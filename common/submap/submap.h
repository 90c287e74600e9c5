#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "common/geo/rigid3.h"
#include "semedge/v1/submap.pb.h"

namespace semedge::submap {

// The decoded, unquantized form of a semedge.v1.Submap (proto/semedge/v1/submap.proto gives
// the frames). Codec: EncodeCompressed / DecodeCompressed in common/submap/codec.h.

// The format version encoders write, and the oldest one decoders still read.
inline constexpr int kFormatVersion = 5;
inline constexpr int kOldestFormatVersion = 1;
inline constexpr int kDescriptorBytes = 32;
// A submap may send only the first bits of each descriptor (Submap::descriptor_bits): a
// multiple of kDescriptorBitStep up to 8 * kDescriptorBytes.
inline constexpr int kDescriptorBits = 8 * kDescriptorBytes;
inline constexpr int kDescriptorBitStep = 64;

// A descriptor as 32 bytes whatever a submap sends of it: the bits beyond its submap's
// descriptor_bits are zero.
using Descriptor = std::array<uint8_t, kDescriptorBytes>;
using SemanticClass = v1::SemanticClass;

struct CameraCalibration {
  int width_px = 1280;
  int height_px = 720;
  double fx_px = 800.0;
  double fy_px = 800.0;
  double cx_px = 640.0;
  double cy_px = 360.0;
  geo::Rigid3d camera_from_vehicle;
  double camera_height_m = 1.4;
};

struct AnchorPose {
  double latitude_deg = 0.0;
  double longitude_deg = 0.0;
  double altitude_m = 0.0;
  Eigen::Quaterniond enu_from_anchor = Eigen::Quaterniond::Identity();
  int64_t stamp_ns = 0;
};

// A GPS fix in WGS84 with the receiver's standard deviations.
struct GpsFix {
  double latitude_deg = 0.0;
  double longitude_deg = 0.0;
  double altitude_m = 0.0;
  Eigen::Vector3d sigma_enu_m = Eigen::Vector3d::Constant(1.5);
};

// Wheel odometry integrated since the previous keyframe (at a submap's first keyframe: since
// the last keyframe of the session's previous submap; zero where there is none).
struct Odometry {
  double distance_m = 0.0;
  double yaw_change_rad = 0.0;
};

struct Observation {
  uint32_t landmark_index = 0;
  Eigen::Vector2d keypoint_px = Eigen::Vector2d::Zero();
};

struct Contour {
  SemanticClass semantic_class = v1::SEMANTIC_CLASS_UNSPECIFIED;
  bool closed = false;
  bool start_cut = false;
  bool end_cut = false;
  std::vector<Eigen::Vector2d> points_px;
};

struct Keyframe {
  int64_t stamp_ns = 0;
  geo::Rigid3d anchor_from_vehicle;
  std::optional<GpsFix> gps;
  Odometry odometry;
  std::vector<Observation> observations;
  std::vector<Contour> contours;
};

struct Landmark {
  Eigen::Vector3d position_in_anchor = Eigen::Vector3d::Zero();
  Descriptor descriptor{};
};

struct Submap {
  int format_version = kFormatVersion;
  std::string submap_id;
  std::string vehicle_id;
  std::string session_id;
  uint32_t sequence = 0;
  CameraCalibration calibration;
  AnchorPose anchor;
  std::vector<Keyframe> keyframes;
  std::vector<Landmark> landmarks;
  // Bits of each landmark's descriptor that the submap sends: the first ones, the others
  // zero (a smaller upload; matching then compares fewer bits).
  int descriptor_bits = kDescriptorBits;
};

// Whether `bits` is a descriptor length a submap may send.
inline bool IsDescriptorBits(int bits) {
  return bits >= kDescriptorBitStep && bits <= kDescriptorBits && bits % kDescriptorBitStep == 0;
}

// Keeps the first `bits` of every landmark descriptor (IsDescriptorBits) and clears the
// others; Submap::descriptor_bits becomes `bits`.
inline void KeepDescriptorBits(int bits, Submap* submap) {
  submap->descriptor_bits = bits;
  const int kept_bytes = std::clamp(bits, 0, kDescriptorBits) / 8;
  for (Landmark& landmark : submap->landmarks) {
    std::fill(landmark.descriptor.begin() + kept_bytes, landmark.descriptor.end(), uint8_t{0});
  }
}

}  // namespace semedge::submap
