#include "common/submap/streams.h"

#include <random>

#include <google/protobuf/util/message_differencer.h>
#include <gtest/gtest.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/submap/codec.h"
#include "common/submap/random_submap.h"

namespace semedge::submap {
namespace {

using google::protobuf::util::MessageDifferencer;

// Version 2's message of a random submap, labelled version 3: what PackStreams takes.
v1::Submap Unpacked(uint64_t seed = 1) {
  RandomSubmapOptions options;
  options.seed = seed;
  Submap submap = RandomSubmap(options);
  submap.format_version = 2;
  v1::Submap message = *ToProto(submap);
  message.set_format_version(v1::FORMAT_VERSION_3);
  return message;
}

v1::Submap Packed(uint64_t seed = 1) {
  v1::Submap message = Unpacked(seed);
  EXPECT_TRUE(PackStreams(&message).ok());
  return message;
}

std::string Message(const v1::Submap& packed, const CodecOptions& options = CodecOptions()) {
  v1::Submap copy = packed;
  return std::string(UnpackStreams(options, &copy).message());
}

TEST(Streams, UnpackGivesBackVersion2sFieldsExactly) {
  for (uint64_t seed = 1; seed <= 10; ++seed) {
    const v1::Submap unpacked = Unpacked(seed);
    v1::Submap message = unpacked;
    ASSERT_TRUE(PackStreams(&message).ok());
    EXPECT_EQ(message.keyframes_size(), 0);
    EXPECT_EQ(message.landmarks_size(), 0);
    EXPECT_EQ(message.landmark_descriptors().size(), unpacked.landmarks_size() * size_t{kDescriptorBytes});
    // Range-coded, the parts take much less than as messages.
    EXPECT_LT(message.ByteSizeLong(), 0.8 * unpacked.ByteSizeLong());
    const absl::Status status = UnpackStreams(CodecOptions(), &message);
    ASSERT_TRUE(status.ok()) << status;
    EXPECT_TRUE(MessageDifferencer::Equals(message, unpacked)) << "seed " << seed;
  }
}

// Values at the ends of their fields' ranges, and keyframes without GPS, observations or
// contours, come back as they were.
TEST(Streams, ExtremeValuesComeBack) {
  v1::Submap unpacked = Unpacked();
  v1::Keyframe* kf = unpacked.mutable_keyframes(1);
  kf->set_stamp_delta_us(4294967295u);
  kf->set_position_delta_x_mm(-2147483647 - 1);
  // A change of 2^32 - 1, the largest.
  unpacked.mutable_keyframes(2)->set_position_delta_x_mm(2147483647);
  kf->set_rotation_delta_rz_urad(2147483647);
  kf->mutable_odometry()->set_distance_mm(4294967295u);
  kf->mutable_gps()->set_sigma_up_mm(4294967295u);
  kf->mutable_gps()->set_latitude_offset_e7deg(-2147483647 - 1);
  unpacked.mutable_keyframes(2)->clear_gps();
  unpacked.mutable_keyframes(2)->clear_observations();
  unpacked.mutable_keyframes(2)->clear_contours();
  unpacked.mutable_keyframes(3)->mutable_contours(0)->set_uv_delta_quarter_px(0, 2147483647);
  unpacked.mutable_keyframes(3)->mutable_contours(0)->set_semantic_class(static_cast<v1::SemanticClass>(-5));
  unpacked.mutable_landmarks(0)->set_position_delta_y_mm(-2147483647 - 1);
  v1::Submap message = unpacked;
  ASSERT_TRUE(PackStreams(&message).ok());
  ASSERT_TRUE(UnpackStreams(CodecOptions(), &message).ok());
  EXPECT_TRUE(MessageDifferencer::Equals(message, unpacked));
}

TEST(Streams, PackRefusesWhatTheStreamsCannotHold) {
  v1::Submap message = Unpacked();
  message.mutable_keyframes(2)->set_stamp_delta_us(uint64_t{1} << 33);
  EXPECT_EQ(PackStreams(&message).message(),
            "keyframes[2].stamp_ns: 8589934592 us after the previous keyframe, format version 3 takes at most 4294967295");
  message = Unpacked();
  message.mutable_landmarks(3)->set_orb_descriptor("short");
  EXPECT_EQ(PackStreams(&message).message(), "landmarks[3].orb_descriptor: 5 bytes, need 32");
}

TEST(Streams, TruncatedOverlongAndMixedStreamsAreRefused) {
  const v1::Submap packed = Packed();
  const struct {
    const char* name;
    std::string* (v1::Submap::*field)();
  } streams[] = {{"keyframe_stream", &v1::Submap::mutable_keyframe_stream},
                 {"contour_stream", &v1::Submap::mutable_contour_stream},
                 {"landmark_stream", &v1::Submap::mutable_landmark_stream}};
  for (const auto& stream : streams) {
    v1::Submap message = packed;
    std::string* bytes = (message.*stream.field)();
    const size_t size = bytes->size();
    bytes->resize(size / 2);
    EXPECT_TRUE(absl::StartsWith(Message(message), stream.name)) << Message(message);
    EXPECT_TRUE(absl::StrContains(Message(message), "truncated")) << Message(message);
    bytes = (message.*stream.field)();
    bytes->clear();
    EXPECT_TRUE(absl::StrContains(Message(message), "truncated")) << Message(message);
    message = packed;
    (message.*stream.field)()->append("x");
    EXPECT_TRUE(absl::StartsWith(Message(message), absl::StrCat(stream.name, ": ", size + 1, " bytes, more than ")))
        << Message(message);
  }
  v1::Submap message = packed;
  message.mutable_landmark_descriptors()->append("x");
  EXPECT_EQ(Message(message), absl::StrCat("landmark_descriptors: ", packed.landmark_descriptors().size() + 1,
                                           " bytes, not a multiple of 32"));
  message = packed;
  message.add_keyframes();
  EXPECT_EQ(Message(message), "keyframes: format version 3 sends them in keyframe_stream");
  message = packed;
  message.add_landmarks();
  EXPECT_EQ(Message(message), "landmarks: format version 3 sends them in landmark_stream");
}

TEST(Streams, CountsAboveTheLimitsAreRefused) {
  const v1::Submap packed = Packed();
  const v1::Submap unpacked = Unpacked();
  CodecOptions options;
  options.max_keyframes = 3;
  EXPECT_EQ(Message(packed, options),
            absl::StrCat("keyframe_stream (keyframes): ", unpacked.keyframes_size(), ", more than max_keyframes (3)"));
  options = CodecOptions();
  options.max_landmarks = 2;
  EXPECT_EQ(Message(packed, options), absl::StrCat("landmark_descriptors: ", unpacked.landmarks_size(),
                                                   " landmarks, more than max_landmarks (2)"));
  options = CodecOptions();
  options.max_contours = 1;
  EXPECT_EQ(Message(packed, options),
            absl::StrCat("contour_stream (keyframes[0].contours): ", unpacked.keyframes(0).contours_size(),
                         ", more than what max_contours leaves (1)"));
  options = CodecOptions();
  options.max_points_per_contour = 2;
  EXPECT_TRUE(absl::StartsWith(Message(packed, options), "contour_stream (keyframes[0].contours[0].points): "))
      << Message(packed, options);
  EXPECT_TRUE(absl::EndsWith(Message(packed, options), ", more than max_points_per_contour (2)"));
  options = CodecOptions();
  options.max_contour_points = 5;
  EXPECT_TRUE(absl::EndsWith(Message(packed, options), ", more than what max_contour_points leaves (5)"))
      << Message(packed, options);
  options = CodecOptions();
  options.max_observations_per_keyframe = 3;
  EXPECT_EQ(Message(packed, options),
            absl::StrCat("keyframe_stream (keyframes[0].observations): ",
                         unpacked.keyframes(0).observations().landmark_delta_size(),
                         ", more than max_observations_per_keyframe (3)"));
  options = CodecOptions();
  options.max_observations = 10;
  EXPECT_TRUE(absl::EndsWith(Message(packed, options), ", more than what max_observations leaves (10)"))
      << Message(packed, options);
}

// Random bytes in every stream are refused or unpack to something within the limits (the
// decoder reads them as version 2), and never crash the decoder.
TEST(Streams, GarbageStaysWithinTheLimits) {
  std::mt19937 rng(9);
  CodecOptions options;
  options.max_keyframes = 40;
  options.max_contours = 50;
  options.max_contour_points = 1000;
  options.max_observations = 1000;
  const auto garbage = [&rng] {
    std::string bytes(static_cast<size_t>(rng() % 300), '\0');
    for (char& c : bytes) c = static_cast<char>(rng());
    return bytes;
  };
  const v1::Submap packed = Packed();
  int refused = 0;
  for (int trial = 0; trial < 300; ++trial) {
    v1::Submap message = packed;
    message.set_keyframe_stream(garbage());
    message.set_contour_stream(garbage());
    if (trial % 2) message.set_landmark_stream(garbage());
    const absl::Status status = UnpackStreams(options, &message);
    if (!status.ok()) {
      ++refused;
      continue;
    }
    EXPECT_LE(message.keyframes_size(), 40);
    size_t points = 0;
    for (const v1::Keyframe& kf : message.keyframes()) {
      for (const v1::Contour& c : kf.contours()) points += c.uv_delta_quarter_px_size() / 2;
    }
    EXPECT_LE(points, options.max_contour_points);
  }
  EXPECT_GT(refused, 250);

  // One bit flipped in a valid stream: refused, naming the stream, or unpacked within the limits.
  for (int trial = 0; trial < 300; ++trial) {
    v1::Submap message = packed;
    std::string* stream = trial % 2 ? message.mutable_keyframe_stream() : message.mutable_contour_stream();
    const size_t bit = rng() % (8 * stream->size());
    (*stream)[bit / 8] = static_cast<char>((*stream)[bit / 8] ^ (1 << (bit % 8)));
    const absl::Status status = UnpackStreams(CodecOptions(), &message);
    if (status.ok()) {
      EXPECT_LE(message.keyframes_size(), 5000);
      continue;
    }
    EXPECT_TRUE(absl::StartsWith(status.message(), trial % 2 ? "keyframe_stream" : "contour_stream")) << status.message();
  }
}

}  // namespace
}  // namespace semedge::submap
