#include "common/submap/validate.h"

#include <cmath>
#include <functional>
#include <limits>

#include <gtest/gtest.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/submap/random_submap.h"

namespace semedge::submap {
namespace {

struct Rule {
  const char* name;
  std::function<void(Submap&)> break_it;
  // The error message must start with this (the field path, and often the reason).
  const char* expected_prefix;
};

const double kNan = std::numeric_limits<double>::quiet_NaN();
const double kInf = std::numeric_limits<double>::infinity();

std::vector<Rule> Rules() {
  return {
      {"format_version_future", [](Submap& s) { s.format_version = kFormatVersion + 1; }, "format_version: 6 is not supported"},
      {"format_version_zero", [](Submap& s) { s.format_version = 0; }, "format_version: 0 is not supported"},
      {"submap_id_empty", [](Submap& s) { s.submap_id.clear(); }, "submap_id: empty"},
      {"submap_id_long", [](Submap& s) { s.submap_id = std::string(129, 'a'); }, "submap_id: 129 characters, at most 128"},
      {"submap_id_charset", [](Submap& s) { s.submap_id = "a'; DROP TABLE submaps;--"; }, "submap_id: character 1 is not one of"},
      {"vehicle_id", [](Submap& s) { s.vehicle_id = ""; }, "vehicle_id: empty"},
      {"session_id", [](Submap& s) { s.session_id = "x y"; }, "session_id: character 1"},
      {"width", [](Submap& s) { s.calibration.width_px = 0; }, "calibration.width_px: 0 is outside"},
      {"height", [](Submap& s) { s.calibration.height_px = 100000; }, "calibration.height_px: 100000 is outside"},
      {"fx_nan", [](Submap& s) { s.calibration.fx_px = kNan; }, "calibration.fx_px: nan is not finite"},
      {"fy", [](Submap& s) { s.calibration.fy_px = -3; }, "calibration.fy_px: -3 is outside"},
      {"cx", [](Submap& s) { s.calibration.cx_px = 5000; }, "calibration.cx_px: 5000 is outside"},
      {"cy", [](Submap& s) { s.calibration.cy_px = -1; }, "calibration.cy_px: -1 is outside"},
      {"camera_height", [](Submap& s) { s.calibration.camera_height_m = 0; }, "calibration.camera_height_m: 0 is outside"},
      {"camera_rotation", [](Submap& s) { s.calibration.camera_from_vehicle.rotation.coeffs() *= 2; }, "calibration.camera_from_vehicle.rotation: not a unit quaternion"},
      {"camera_translation", [](Submap& s) { s.calibration.camera_from_vehicle.translation.x() = kInf; }, "calibration.camera_from_vehicle.translation: inf is not finite"},
      {"anchor_latitude", [](Submap& s) { s.anchor.latitude_deg = 91; }, "anchor.latitude_deg: 91 is outside"},
      {"anchor_latitude_nan", [](Submap& s) { s.anchor.latitude_deg = kNan; }, "anchor.latitude_deg: nan is not finite"},
      {"anchor_longitude", [](Submap& s) { s.anchor.longitude_deg = -181; }, "anchor.longitude_deg: -181 is outside"},
      {"anchor_altitude", [](Submap& s) { s.anchor.altitude_m = 20000; }, "anchor.altitude_m: 20000 is outside"},
      {"anchor_rotation", [](Submap& s) { s.anchor.enu_from_anchor.coeffs().setZero(); }, "anchor.enu_from_anchor: not a unit quaternion"},
      {"no_keyframes", [](Submap& s) { s.keyframes.clear(); }, "keyframes: 0 keyframes, need 1"},
      {"too_many_keyframes", [](Submap& s) { s.keyframes.resize(5001, s.keyframes.back()); }, "keyframes: 5001 keyframes, at most 5000"},
      {"stamp_order", [](Submap& s) { s.keyframes[5].stamp_ns = s.keyframes[4].stamp_ns; }, "keyframes[5].stamp_ns: not later than the previous keyframe"},
      {"stamp_before_anchor", [](Submap& s) { s.keyframes[0].stamp_ns = s.anchor.stamp_ns - 1; }, "keyframes[0].stamp_ns: earlier than anchor.stamp_ns"},
      {"keyframe_rotation", [](Submap& s) { s.keyframes[3].anchor_from_vehicle.rotation.w() = kNan; }, "keyframes[3].anchor_from_vehicle.rotation: not a unit quaternion"},
      {"keyframe_far", [](Submap& s) { s.keyframes[7].anchor_from_vehicle.translation.x() = 6000; }, "keyframes[7].anchor_from_vehicle.translation: "},
      {"keyframe_nan", [](Submap& s) { s.keyframes[7].anchor_from_vehicle.translation.y() = kNan; }, "keyframes[7].anchor_from_vehicle.translation: "},
      {"gps_latitude", [](Submap& s) { s.keyframes[2].gps->latitude_deg += 1.0; }, "keyframes[2].gps.latitude_deg: "},
      {"gps_longitude", [](Submap& s) { s.keyframes[2].gps->longitude_deg = kNan; }, "keyframes[2].gps.longitude_deg: nan is not finite"},
      {"gps_altitude", [](Submap& s) { s.keyframes[2].gps->altitude_m = -5000; }, "keyframes[2].gps.altitude_m: -5000 is outside"},
      {"gps_sigma", [](Submap& s) { s.keyframes[2].gps->sigma_enu_m.y() = 0; }, "keyframes[2].gps.sigma_enu_m: 0 is outside"},
      {"odometry_distance", [](Submap& s) { s.keyframes[9].odometry.distance_m = -1; }, "keyframes[9].odometry.distance_m: -1 is outside"},
      {"odometry_yaw", [](Submap& s) { s.keyframes[9].odometry.yaw_change_rad = 4; }, "keyframes[9].odometry.yaw_change_rad: 4 is outside"},
      {"observation_landmark", [](Submap& s) { s.keyframes[1].observations[0].landmark_index = 1u << 30; }, "keyframes[1].observations[0].landmark_index: 1073741824 but the submap has"},
      {"observation_order", [](Submap& s) { s.keyframes[1].observations[1].landmark_index = s.keyframes[1].observations[0].landmark_index; }, "keyframes[1].observations[1].landmark_index: not above the previous"},
      {"observation_keypoint", [](Submap& s) { s.keyframes[1].observations[2].keypoint_px.x() = -4; }, "keyframes[1].observations[2].keypoint_px: (-4, "},
      {"too_many_observations", [](Submap& s) { s.keyframes[1].observations.resize(5001); }, "keyframes[1].observations: 5001 observations, at most 5000"},
      {"contour_class", [](Submap& s) { s.keyframes[4].contours[0].semantic_class = static_cast<SemanticClass>(99); }, "keyframes[4].contours[0].semantic_class: 99 is not a known class"},
      {"contour_unspecified", [](Submap& s) { s.keyframes[4].contours[1].semantic_class = v1::SEMANTIC_CLASS_UNSPECIFIED; }, "keyframes[4].contours[1].semantic_class: 0 is not a known class"},
      {"contour_open_points", [](Submap& s) { auto& c = s.keyframes[12].contours[3]; c.closed = false; c.points_px.resize(1); }, "keyframes[12].contours[3].points: 1 point, need 2"},
      {"contour_closed_points", [](Submap& s) { auto& c = s.keyframes[12].contours[3]; c.closed = true; c.start_cut = c.end_cut = false; c.points_px.resize(2); }, "keyframes[12].contours[3].points: 2 points, need 3"},
      {"contour_closed_cut", [](Submap& s) { auto& c = s.keyframes[12].contours[2]; c.closed = true; c.start_cut = true; }, "keyframes[12].contours[2].closed: a closed contour has no cut ends"},
      {"contour_point_outside", [](Submap& s) { s.keyframes[12].contours[1].points_px[5].y() = 800; }, "keyframes[12].contours[1].points[5]: "},
      {"contour_point_nan", [](Submap& s) { s.keyframes[12].contours[1].points_px[5].x() = kNan; }, "keyframes[12].contours[1].points[5]: "},
      {"contour_repeated_point", [](Submap& s) { auto& p = s.keyframes[12].contours[1].points_px; p[6] = p[5]; }, "keyframes[12].contours[1].points[6]: repeats the previous point"},
      {"too_many_contours", [](Submap& s) { s.keyframes[0].contours.resize(1001, s.keyframes[0].contours[0]); }, "keyframes[0].contours: 1001 contours, at most 1000"},
      {"too_many_points", [](Submap& s) { auto& c = s.keyframes[0].contours[0]; c.points_px.resize(20001); }, "keyframes[0].contours[0].points: 20001 points, at most 20000"},
      {"landmark_far", [](Submap& s) { s.landmarks[3].position_in_anchor.z() = 1e7; }, "landmarks[3].position_in_anchor: "},
      {"landmark_inf", [](Submap& s) { s.landmarks[3].position_in_anchor.z() = -kInf; }, "landmarks[3].position_in_anchor: "},
      {"too_many_landmarks", [](Submap& s) { s.landmarks.resize(200001); }, "landmarks: 200001 landmarks, at most 200000"},
      {"descriptor_bits", [](Submap& s) { s.descriptor_bits = 100; }, "descriptor_bits: 100, need a multiple of 64 from 64 to 256"},
      {"descriptor_beyond_bits", [](Submap& s) { KeepDescriptorBits(128, &s); s.landmarks[2].descriptor[16] = 1; }, "landmarks[2].descriptor: bits set beyond descriptor_bits (128)"},
  };
}

class ValidateRule : public ::testing::TestWithParam<Rule> {};

TEST_P(ValidateRule, NamesTheFailingField) {
  Submap submap = RandomSubmap(RandomSubmapOptions());
  ASSERT_TRUE(Validate(submap).ok());
  GetParam().break_it(submap);
  const absl::Status status = Validate(submap);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(absl::StartsWith(status.message(), GetParam().expected_prefix))
      << "got: " << status.message() << "\nwant prefix: " << GetParam().expected_prefix;
}

INSTANTIATE_TEST_SUITE_P(Rules, ValidateRule, ::testing::ValuesIn(Rules()),
                         [](const ::testing::TestParamInfo<Rule>& info) { return info.param.name; });

TEST(Validate, AcceptsGeneratedSubmaps) {
  for (uint64_t seed = 1; seed <= 10; ++seed) {
    RandomSubmapOptions options;
    options.seed = seed;
    EXPECT_TRUE(Validate(RandomSubmap(options)).ok());
  }
}

TEST(Validate, AcceptsEveryFormatVersionTheDecoderReads) {
  for (int version = kOldestFormatVersion; version <= kFormatVersion; ++version) {
    Submap submap = RandomSubmap(RandomSubmapOptions());
    submap.format_version = version;
    EXPECT_TRUE(Validate(submap).ok()) << version;
  }
  EXPECT_EQ(kOldestFormatVersion, 1);
}

TEST(ValidationLimits, RejectsNonsense) {
  ValidationLimits limits;
  EXPECT_TRUE(limits.Validate().ok());
  limits.max_keyframes = 0;
  EXPECT_FALSE(limits.Validate().ok());
}

TEST(Validate, BoundsTheContoursOfTheWholeSubmap) {
  const Submap submap = RandomSubmap(RandomSubmapOptions());
  size_t contours = 0;
  for (const Keyframe& kf : submap.keyframes) contours += kf.contours.size();
  ValidationLimits limits;
  limits.max_contours_per_submap = contours;
  EXPECT_TRUE(Validate(submap, limits).ok());
  limits.max_contours_per_submap = contours - 1;
  const absl::Status status = Validate(submap, limits);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(status.message(), absl::StrCat("keyframes[].contours: ", contours, " contours in all, at most ", contours - 1));
}

// A decode with the counts of the limits refuses early what Validate would refuse, and
// admits what it admits.
TEST(ValidationLimits, SetTheCountsADecodeAdmits) {
  ValidationLimits limits;
  limits.max_keyframes = 7;
  limits.max_landmarks = 11;
  limits.max_contours_per_submap = 13;
  CodecOptions codec;
  codec.zstd_level = 3;
  codec = WithCountLimits(codec, limits);
  EXPECT_EQ(codec.max_keyframes, 7u);
  EXPECT_EQ(codec.max_landmarks, 11u);
  EXPECT_EQ(codec.max_contours, 13u);
  EXPECT_EQ(codec.zstd_level, 3);
  // The defaults agree.
  const CodecOptions defaults = WithCountLimits(CodecOptions(), ValidationLimits());
  EXPECT_EQ(defaults.max_keyframes, CodecOptions().max_keyframes);
  EXPECT_EQ(defaults.max_landmarks, CodecOptions().max_landmarks);
  EXPECT_EQ(defaults.max_contours, CodecOptions().max_contours);

  const Submap submap = RandomSubmap(RandomSubmapOptions());
  absl::StatusOr<std::string> blob = EncodeCompressed(submap);
  ASSERT_TRUE(blob.ok()) << blob.status();
  ValidationLimits tight;
  tight.max_keyframes = submap.keyframes.size() - 1;
  EXPECT_FALSE(Validate(submap, tight).ok());
  const absl::StatusOr<Submap> decoded = DecodeCompressed(*blob, WithCountLimits(CodecOptions(), tight));
  EXPECT_EQ(decoded.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(absl::StartsWith(decoded.status().message(),
                               absl::StrCat("keyframe_stream (keyframes): ", submap.keyframes.size(),
                                            ", more than max_keyframes (", submap.keyframes.size() - 1, ")")))
      << decoded.status();
  EXPECT_TRUE(DecodeCompressed(*blob, WithCountLimits(CodecOptions(), ValidationLimits())).ok());
}

}  // namespace
}  // namespace semedge::submap
