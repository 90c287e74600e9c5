#include "common/submap/codec.h"

#include <algorithm>
#include <random>
#include <tuple>

#include <gtest/gtest.h>

#include "absl/strings/match.h"
#include "common/submap/random_submap.h"
#include "common/submap/streams.h"
#include "common/submap/validate.h"

namespace semedge::submap {
namespace {

double AngleBetween(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  return a.angularDistance(b);
}

void ExpectNear(const Submap& a, const Submap& b) {
  // Contour points go in quarter pixels and keypoints in eighths, from format version 4 on in
  // half and quarter pixels.
  const int version = std::max(a.format_version, b.format_version);
  const double contour_step_px = ContourStepQuarters(version) / 4.0;
  const double keypoint_step_px = KeypointStepEighths(version) / 8.0;
  // Rotation vectors within half a step on each axis.
  const double rotation_bound_rad = (std::sqrt(3.0) / 2 * KeyframeRotationStepUrad(version) + 0.2) * 1e-6;
  EXPECT_EQ(a.submap_id, b.submap_id);
  EXPECT_EQ(a.vehicle_id, b.vehicle_id);
  EXPECT_EQ(a.session_id, b.session_id);
  EXPECT_EQ(a.sequence, b.sequence);
  EXPECT_EQ(a.calibration.width_px, b.calibration.width_px);
  EXPECT_NEAR(a.calibration.fx_px, b.calibration.fx_px, 5e-4);
  EXPECT_NEAR(a.calibration.camera_height_m, b.calibration.camera_height_m, 5e-4);
  EXPECT_LT(AngleBetween(a.calibration.camera_from_vehicle.rotation,
                         b.calibration.camera_from_vehicle.rotation), 2e-6);
  EXPECT_DOUBLE_EQ(a.anchor.latitude_deg, b.anchor.latitude_deg);
  EXPECT_DOUBLE_EQ(a.anchor.longitude_deg, b.anchor.longitude_deg);
  EXPECT_LT(AngleBetween(a.anchor.enu_from_anchor, b.anchor.enu_from_anchor), 2e-6);
  ASSERT_EQ(a.keyframes.size(), b.keyframes.size());
  for (size_t i = 0; i < a.keyframes.size(); ++i) {
    const Keyframe& ka = a.keyframes[i];
    const Keyframe& kb = b.keyframes[i];
    EXPECT_LT(std::abs(ka.stamp_ns - kb.stamp_ns), 1000);
    // Positions are quantized to mm with no drift: each error is at most half a step.
    EXPECT_LE((ka.anchor_from_vehicle.translation - kb.anchor_from_vehicle.translation)
                  .cwiseAbs()
                  .maxCoeff(),
              0.5e-3 + 1e-12);
    EXPECT_LT(AngleBetween(ka.anchor_from_vehicle.rotation, kb.anchor_from_vehicle.rotation), rotation_bound_rad);
    ASSERT_EQ(ka.gps.has_value(), kb.gps.has_value());
    if (ka.gps) {
      EXPECT_NEAR(ka.gps->latitude_deg, kb.gps->latitude_deg, 0.5e-7 + 1e-12);
      EXPECT_NEAR(ka.gps->longitude_deg, kb.gps->longitude_deg, 0.5e-7 + 1e-12);
      EXPECT_NEAR(ka.gps->altitude_m, kb.gps->altitude_m, 0.5e-3 + 1e-12);
      EXPECT_NEAR(ka.gps->sigma_enu_m.x(), kb.gps->sigma_enu_m.x(), 0.5e-3);
    }
    EXPECT_NEAR(ka.odometry.distance_m, kb.odometry.distance_m, 0.5e-3 + 1e-12);
    EXPECT_NEAR(ka.odometry.yaw_change_rad, kb.odometry.yaw_change_rad, 0.5e-6 + 1e-12);
    ASSERT_EQ(ka.observations.size(), kb.observations.size());
    for (size_t j = 0; j < ka.observations.size(); ++j) {
      EXPECT_EQ(ka.observations[j].landmark_index, kb.observations[j].landmark_index);
      EXPECT_LE((ka.observations[j].keypoint_px - kb.observations[j].keypoint_px).cwiseAbs().maxCoeff(),
                keypoint_step_px / 2 + 1e-12);
    }
    ASSERT_EQ(ka.contours.size(), kb.contours.size());
    for (size_t j = 0; j < ka.contours.size(); ++j) {
      const Contour& ca = ka.contours[j];
      const Contour& cb = kb.contours[j];
      EXPECT_EQ(ca.semantic_class, cb.semantic_class);
      EXPECT_EQ(ca.closed, cb.closed);
      EXPECT_EQ(ca.start_cut, cb.start_cut);
      EXPECT_EQ(ca.end_cut, cb.end_cut);
      ASSERT_EQ(ca.points_px.size(), cb.points_px.size());
      for (size_t k = 0; k < ca.points_px.size(); ++k) {
        EXPECT_LE((ca.points_px[k] - cb.points_px[k]).cwiseAbs().maxCoeff(), contour_step_px / 2 + 1e-12);
      }
    }
  }
  ASSERT_EQ(a.landmarks.size(), b.landmarks.size());
  for (size_t i = 0; i < a.landmarks.size(); ++i) {
    EXPECT_LE((a.landmarks[i].position_in_anchor - b.landmarks[i].position_in_anchor).cwiseAbs().maxCoeff(),
              0.5e-3 + 1e-12);
    EXPECT_EQ(a.landmarks[i].descriptor, b.landmarks[i].descriptor);
  }
}

// (format version, seed)
class CodecRoundTrip : public ::testing::TestWithParam<std::tuple<int, uint64_t>> {};

TEST_P(CodecRoundTrip, RandomSubmapSurvivesWithinQuantization) {
  const auto [version, seed] = GetParam();
  RandomSubmapOptions options;
  options.seed = seed;
  options.length_m = 50.0 + 50.0 * static_cast<double>(seed % 5);
  Submap original = RandomSubmap(options);
  original.format_version = version;
  ASSERT_TRUE(Validate(original).ok()) << Validate(original);
  const absl::StatusOr<std::string> blob = EncodeCompressed(original);
  ASSERT_TRUE(blob.ok()) << blob.status();
  const absl::StatusOr<Submap> decoded = DecodeCompressed(*blob);
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(decoded->format_version, version);
  EXPECT_TRUE(Validate(*decoded).ok()) << Validate(*decoded);
  ExpectNear(original, *decoded);

  // Decoding is exact on quantized values: a second round trip changes nothing.
  const absl::StatusOr<std::string> again = EncodeCompressed(*decoded);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(*again, *blob);
}

INSTANTIATE_TEST_SUITE_P(VersionsAndSeeds, CodecRoundTrip,
                         ::testing::Combine(::testing::Range(kOldestFormatVersion, kFormatVersion + 1),
                                            ::testing::Range<uint64_t>(1, 21)));

TEST(Codec, CompressesRealisticSubmapsToTensOfKilobytes) {
  const Submap submap = RandomSubmap(RandomSubmapOptions());
  const absl::StatusOr<std::string> blob = EncodeCompressed(submap);
  ASSERT_TRUE(blob.ok());
  // Against version 2's message as it is on the wire before zstd.
  Submap v2 = submap;
  v2.format_version = 2;
  const v1::Submap message = *ToProto(v2);
  EXPECT_LT(blob->size(), 0.8 * message.ByteSizeLong());
  EXPECT_GT(blob->size(), 10'000u);
  EXPECT_LT(blob->size(), 400'000u);
}

// A submap that sends 128 descriptor bits sends 16 bytes per landmark fewer, in every format
// version, and decodes to the same descriptors with the rest zero.
TEST(Codec, SendsOnlyTheDescriptorBitsOfTheSubmap) {
  for (int version = kOldestFormatVersion; version <= kFormatVersion; ++version) {
    SCOPED_TRACE(version);
    Submap full = RandomSubmap(RandomSubmapOptions());
    full.format_version = version;
    Submap half = full;
    KeepDescriptorBits(128, &half);
    ASSERT_TRUE(Validate(half).ok()) << Validate(half);
    const absl::StatusOr<v1::Submap> full_message = ToProto(full);
    const absl::StatusOr<v1::Submap> half_message = ToProto(half);
    ASSERT_TRUE(full_message.ok() && half_message.ok());
    EXPECT_EQ(full_message->descriptor_bits(), 0u);
    EXPECT_EQ(half_message->descriptor_bits(), 128u);
    // Less the field itself and the framing of the shorter bytes.
    const size_t saved = full_message->ByteSizeLong() - half_message->ByteSizeLong();
    EXPECT_LE(saved, 16 * full.landmarks.size());
    EXPECT_GE(saved, 16 * full.landmarks.size() - 8);
    const absl::StatusOr<Submap> decoded = FromProto(*half_message);
    ASSERT_TRUE(decoded.ok()) << decoded.status();
    EXPECT_EQ(decoded->descriptor_bits, 128);
    ExpectNear(half, *decoded);
    // Descriptors are incompressible bits: the compressed blob is about as much smaller.
    const absl::StatusOr<std::string> full_blob = EncodeCompressed(full);
    const absl::StatusOr<std::string> half_blob = EncodeCompressed(half);
    ASSERT_TRUE(full_blob.ok() && half_blob.ok());
    EXPECT_GT(full_blob->size(), half_blob->size() + 15 * full.landmarks.size());
  }
}

TEST(Codec, NamesDescriptorLengthErrors) {
  Submap submap = RandomSubmap(RandomSubmapOptions());
  submap.descriptor_bits = 128;  // the tails still hold their bits
  EXPECT_EQ(ToProto(submap).status().message(), "landmarks[0].descriptor: bits set beyond descriptor_bits (128)");
  submap.descriptor_bits = 96;
  EXPECT_EQ(ToProto(submap).status().message(), "descriptor_bits: 96, need a multiple of 64 from 64 to 256");

  KeepDescriptorBits(64, &submap);
  v1::Submap message = *ToProto(submap);
  message.set_descriptor_bits(320);
  EXPECT_EQ(FromProto(message).status().message(), "descriptor_bits: 320, need a multiple of 64 from 64 to 256");
  // Version 3: the descriptors' bytes must be a whole number of descriptors of the length
  // the submap says.
  const size_t bytes = 8 * submap.landmarks.size();
  ASSERT_NE(bytes % 24, 0u);
  message = *ToProto(submap);
  message.set_descriptor_bits(192);
  EXPECT_EQ(FromProto(message).status().message(),
            absl::StrCat("landmark_descriptors: ", bytes, " bytes, not a multiple of 24"));
  // Version 2: each descriptor as long as the submap says.
  submap.format_version = 2;
  message = *ToProto(submap);
  message.set_descriptor_bits(128);
  EXPECT_EQ(FromProto(message).status().message(), "landmarks[0].orb_descriptor: 8 bytes, need 16");
}

// Format version 2 codes a keypoint against its landmark's projection: where keypoints lie
// within a pixel of it, as bundle adjustment leaves them, the observations take far fewer
// bytes, and both versions decode to the same keypoints.
TEST(Codec, Version2CodesKeypointsAgainstTheirProjection) {
  Submap submap = RandomSubmap(RandomSubmapOptions());
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> pixel_noise(-1.0, 1.0);
  // Observations whose landmark does not project into the image are dropped.
  int moved = 0;
  for (Keyframe& kf : submap.keyframes) {
    std::vector<Observation> kept;
    for (Observation o : kf.observations) {
      const Eigen::Vector3d p = submap.calibration.camera_from_vehicle *
                                (kf.anchor_from_vehicle.Inverse() * submap.landmarks[o.landmark_index].position_in_anchor);
      if (p.z() < 1.0) continue;
      const Eigen::Vector2d projected(submap.calibration.fx_px * p.x() / p.z() + submap.calibration.cx_px,
                                      submap.calibration.fy_px * p.y() / p.z() + submap.calibration.cy_px);
      const Eigen::Vector2d keypoint = projected + Eigen::Vector2d(pixel_noise(rng), pixel_noise(rng));
      if (keypoint.x() < 0 || keypoint.y() < 0 || keypoint.x() > submap.calibration.width_px ||
          keypoint.y() > submap.calibration.height_px) {
        continue;
      }
      o.keypoint_px = keypoint;
      kept.push_back(o);
      ++moved;
    }
    kf.observations = std::move(kept);
  }
  ASSERT_GT(moved, 100);
  submap.format_version = 2;
  ASSERT_TRUE(Validate(submap).ok()) << Validate(submap);
  Submap old = submap;
  old.format_version = 1;

  const absl::StatusOr<v1::Submap> message_v2 = ToProto(submap);
  const absl::StatusOr<v1::Submap> message_v1 = ToProto(old);
  ASSERT_TRUE(message_v2.ok() && message_v1.ok());
  size_t observation_bytes_v1 = 0;
  size_t observation_bytes_v2 = 0;
  for (int i = 0; i < message_v2->keyframes_size(); ++i) {
    EXPECT_EQ(message_v2->keyframes(i).observations().u_eighth_px_size(), 0);
    EXPECT_EQ(message_v1->keyframes(i).observations().u_residual_eighth_px_size(), 0);
    observation_bytes_v1 += message_v1->keyframes(i).observations().ByteSizeLong();
    observation_bytes_v2 += message_v2->keyframes(i).observations().ByteSizeLong();
  }
  EXPECT_LT(observation_bytes_v2, 0.75 * observation_bytes_v1);

  const absl::StatusOr<std::string> blob_v2 = EncodeCompressed(submap);
  const absl::StatusOr<std::string> blob_v1 = EncodeCompressed(old);
  ASSERT_TRUE(blob_v2.ok() && blob_v1.ok());
  EXPECT_LT(blob_v2->size(), blob_v1->size());
  const absl::StatusOr<Submap> decoded_v2 = DecodeCompressed(*blob_v2);
  const absl::StatusOr<Submap> decoded_v1 = DecodeCompressed(*blob_v1);
  ASSERT_TRUE(decoded_v2.ok()) << decoded_v2.status();
  ASSERT_TRUE(decoded_v1.ok()) << decoded_v1.status();
  EXPECT_EQ(decoded_v2->format_version, 2);
  EXPECT_EQ(decoded_v1->format_version, 1);
  EXPECT_TRUE(Validate(*decoded_v1).ok()) << Validate(*decoded_v1);
  ExpectNear(submap, *decoded_v2);
  for (size_t i = 0; i < submap.keyframes.size(); ++i) {
    for (size_t j = 0; j < submap.keyframes[i].observations.size(); ++j) {
      EXPECT_EQ(decoded_v2->keyframes[i].observations[j].keypoint_px, decoded_v1->keyframes[i].observations[j].keypoint_px);
    }
  }

  // Format version 3 range-codes the same residuals and the contours: smaller again, and the
  // same submap decoded.
  Submap v3 = submap;
  v3.format_version = 3;
  const absl::StatusOr<std::string> blob_v3 = EncodeCompressed(v3);
  ASSERT_TRUE(blob_v3.ok()) << blob_v3.status();
  EXPECT_LT(blob_v3->size(), 0.9 * blob_v2->size());
  const absl::StatusOr<Submap> decoded_v3 = DecodeCompressed(*blob_v3);
  ASSERT_TRUE(decoded_v3.ok()) << decoded_v3.status();
  EXPECT_EQ(decoded_v3->format_version, 3);
  for (size_t i = 0; i < submap.keyframes.size(); ++i) {
    const Keyframe& a = decoded_v2->keyframes[i];
    const Keyframe& b = decoded_v3->keyframes[i];
    ASSERT_EQ(a.observations.size(), b.observations.size());
    for (size_t j = 0; j < a.observations.size(); ++j) {
      EXPECT_EQ(a.observations[j].landmark_index, b.observations[j].landmark_index);
      EXPECT_EQ(a.observations[j].keypoint_px, b.observations[j].keypoint_px);
    }
    ASSERT_EQ(a.contours.size(), b.contours.size());
    for (size_t j = 0; j < a.contours.size(); ++j) EXPECT_EQ(a.contours[j].points_px, b.contours[j].points_px);
  }

  // Format version 4 sends the keypoints in quarter pixels and the contour points in half
  // pixels: smaller again, and every value on that grid, within half a step of the submap's.
  Submap v4 = submap;
  v4.format_version = 4;
  const absl::StatusOr<std::string> blob_v4 = EncodeCompressed(v4);
  ASSERT_TRUE(blob_v4.ok()) << blob_v4.status();
  EXPECT_LT(blob_v4->size(), 0.95 * blob_v3->size());
  const absl::StatusOr<Submap> decoded_v4 = DecodeCompressed(*blob_v4);
  ASSERT_TRUE(decoded_v4.ok()) << decoded_v4.status();
  EXPECT_EQ(decoded_v4->format_version, 4);
  ExpectNear(submap, *decoded_v4);
  const auto on_grid = [](const Eigen::Vector2d& px, double step) {
    return ((px / step).array() - (px / step).array().round()).abs().maxCoeff() < 1e-9;
  };
  for (const Keyframe& kf : decoded_v4->keyframes) {
    for (const Observation& o : kf.observations) EXPECT_TRUE(on_grid(o.keypoint_px, 0.25)) << o.keypoint_px.transpose();
    for (const Contour& c : kf.contours) {
      for (const Eigen::Vector2d& p : c.points_px) EXPECT_TRUE(on_grid(p, 0.5)) << p.transpose();
    }
  }
}

TEST(Codec, RejectsKeypointsOfTheOtherVersion) {
  Submap submap = RandomSubmap(RandomSubmapOptions());
  submap.format_version = 2;
  v1::Submap message = *ToProto(submap);
  message.mutable_keyframes(3)->mutable_observations()->add_u_eighth_px(1);
  message.mutable_keyframes(3)->mutable_observations()->add_v_eighth_px(1);
  EXPECT_EQ(FromProto(message).status().message(),
            "keyframes[3].observations.u_eighth_px: 1 values, but format version 2 sends u/v_residual_eighth_px");

  Submap old = submap;
  old.format_version = 1;
  message = *ToProto(old);
  message.mutable_keyframes(2)->mutable_observations()->add_v_residual_eighth_px(1);
  EXPECT_EQ(FromProto(message).status().message(),
            "keyframes[2].observations.v_residual_eighth_px: 1 values, but format version 1 sends u/v_eighth_px");

  // Neither encodes nor decodes a version it does not know.
  Submap future = submap;
  future.format_version = 6;
  EXPECT_EQ(ToProto(future).status().message(), "format_version: 6 is not supported (supported: 1 to 5)");
  message = *ToProto(submap);
  message.set_format_version(static_cast<v1::FormatVersion>(6));
  EXPECT_EQ(FromProto(message).status().message(), "format_version: 6 is not supported (supported: 1 to 5)");
}

TEST(Codec, RejectsGarbageAndTruncation) {
  const absl::StatusOr<std::string> blob = EncodeCompressed(RandomSubmap(RandomSubmapOptions()));
  ASSERT_TRUE(blob.ok());
  const absl::StatusOr<Submap> truncated = DecodeCompressed(blob->substr(0, blob->size() / 2));
  EXPECT_EQ(truncated.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(DecodeCompressed("definitely not zstd").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(DecodeCompressed("").status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(Codec, BoundsDecompressedSize) {
  const std::string zeros(1 << 20, '\0');
  const absl::StatusOr<std::string> bomb = Compress(zeros, 3);
  ASSERT_TRUE(bomb.ok());
  CodecOptions options;
  options.max_decompressed_bytes = 1 << 16;
  const absl::StatusOr<std::string> raw = Decompress(*bomb, options.max_decompressed_bytes);
  EXPECT_EQ(raw.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Decompress(*bomb, 1 << 21).value(), zeros);
}

TEST(Codec, CountsRepeatedMessagesOnTheWireBeforeParsing) {
  // Four million empty keyframes: 8 MB on the wire, 720 bytes compressed, over a gigabyte
  // once parsed. Refused from the wire counts, with the count.
  std::string raw;
  for (int i = 0; i < 4000000; ++i) raw += std::string("\x42\x00", 2);
  const absl::StatusOr<std::string> bomb = Compress(raw, 19);
  ASSERT_TRUE(bomb.ok());
  EXPECT_LT(bomb->size(), 4096u);
  const absl::StatusOr<Submap> decoded = DecodeCompressed(*bomb);
  EXPECT_EQ(decoded.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(decoded.status().message(), "keyframes: 4000000 keyframes, at most 5000");
  EXPECT_EQ(DecompressToProto(*bomb).status().message(), "keyframes: 4000000 keyframes, at most 5000");

  // Landmarks (field 9) and contours inside keyframes (field 11 of a keyframe, format versions
  // 1 and 2) alike.
  CodecOptions options;
  options.max_landmarks = 2;
  options.max_contours = 3;
  Submap v2 = RandomSubmap(RandomSubmapOptions());
  v2.format_version = 2;
  v1::Submap message = *ToProto(v2);
  std::string wire;
  message.SerializeToString(&wire);
  EXPECT_TRUE(absl::StartsWith(DecodeCompressed(*Compress(wire, 3), options).status().message(), "landmarks: "));
  options.max_landmarks = 1000000;
  EXPECT_TRUE(absl::StartsWith(DecodeCompressed(*Compress(wire, 3), options).status().message(),
                               "keyframes[].contours: "));
  // A truncated wire message is no submap.
  EXPECT_EQ(DecodeCompressed(*Compress(wire.substr(0, wire.size() - 3), 3)).status().message(),
            "blob: not a serialized semedge.v1.Submap");
}

TEST(Codec, NamesStructuralErrorsByPath) {
  // Format version 2, which sends contours and observations as messages.
  const auto random_v2 = [] {
    Submap submap = RandomSubmap(RandomSubmapOptions());
    submap.format_version = 2;
    return submap;
  };
  v1::Submap message = *ToProto(random_v2());
  message.mutable_landmarks(4)->set_orb_descriptor("short");
  EXPECT_EQ(FromProto(message).status().message(), "landmarks[4].orb_descriptor: 5 bytes, need 32");

  message = *ToProto(random_v2());
  message.mutable_keyframes(2)->mutable_contours(1)->add_uv_delta_quarter_px(3);
  EXPECT_EQ(FromProto(message).status().message(),
            "keyframes[2].contours[1].points: 49 coordinates, need an even count (u, v pairs)");

  message = *ToProto(random_v2());
  const int num_observations = message.keyframes(3).observations().landmark_delta_size();
  message.mutable_keyframes(3)->mutable_observations()->add_u_residual_eighth_px(1);
  EXPECT_EQ(FromProto(message).status().message(),
            absl::StrCat("keyframes[3].observations: ", num_observations, " landmarks but ", num_observations + 1,
                         " u and ", num_observations, " v residuals"));
  Submap old = RandomSubmap(RandomSubmapOptions());
  old.format_version = 1;
  message = *ToProto(old);
  message.mutable_keyframes(3)->mutable_observations()->add_v_eighth_px(1);
  EXPECT_EQ(FromProto(message).status().message(),
            absl::StrCat("keyframes[3].observations: ", num_observations, " landmarks but ", num_observations, " u and ",
                         num_observations + 1, " v coordinates"));

  message = *ToProto(random_v2());
  message.mutable_keyframes(1)->set_position_delta_x_mm(2'000'000'000);
  message.mutable_keyframes(2)->set_position_delta_x_mm(2'000'000'000);
  const absl::StatusOr<Submap> far = FromProto(message);
  ASSERT_TRUE(far.ok());
  EXPECT_TRUE(absl::StartsWith(Validate(*far).message(), "keyframes[1].anchor_from_vehicle.translation: "));
}

}  // namespace
}  // namespace semedge::submap
