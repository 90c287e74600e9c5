#include "common/submap/streams.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Geometry>
#include <google/protobuf/util/message_differencer.h>
#include <gtest/gtest.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/geo/local_frame.h"
#include "common/submap/codec.h"
#include "common/submap/random_submap.h"

namespace semedge::submap {
namespace {

using google::protobuf::util::MessageDifferencer;

// Version 2's fields of a random submap as `version` (3 or 4) sends them, labelled `version`:
// what PackStreams takes.
v1::Submap Unpacked(uint64_t seed = 1, int version = 3) {
  RandomSubmapOptions options;
  options.seed = seed;
  Submap submap = RandomSubmap(options);
  submap.format_version = version;
  v1::Submap message = *ToProto(submap);
  EXPECT_TRUE(UnpackStreams(CodecOptions(), &message).ok());
  return message;
}

v1::Submap Packed(uint64_t seed = 1, int version = 3) {
  v1::Submap message = Unpacked(seed, version);
  EXPECT_TRUE(PackStreams(&message).ok());
  return message;
}

// The tests that hold for every version with streams.
class StreamsOfEveryVersion : public ::testing::TestWithParam<int> {};

INSTANTIATE_TEST_SUITE_P(Versions, StreamsOfEveryVersion, ::testing::Range(3, kFormatVersion + 1));

std::string Message(const v1::Submap& packed, const CodecOptions& options = CodecOptions()) {
  v1::Submap copy = packed;
  return std::string(UnpackStreams(options, &copy).message());
}

TEST_P(StreamsOfEveryVersion, UnpackGivesBackVersion2sFieldsExactly) {
  for (uint64_t seed = 1; seed <= 10; ++seed) {
    const v1::Submap unpacked = Unpacked(seed, GetParam());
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

// A version-4 message of one keyframe per entry of `keyframes`, each a list of contours given
// by their absolute points in quarter pixels, on a 1280 x 720 image.
struct TestContour {
  bool start_cut = false;
  bool end_cut = false;
  std::vector<std::array<int32_t, 2>> points;
};

v1::Submap Version4(const std::vector<std::vector<TestContour>>& keyframes) {
  v1::Submap message;
  message.set_format_version(v1::FORMAT_VERSION_4);
  message.mutable_calibration()->set_width_px(1280);
  message.mutable_calibration()->set_height_px(720);
  for (const std::vector<TestContour>& contours : keyframes) {
    v1::Keyframe* kf = message.add_keyframes();
    kf->mutable_odometry();
    for (const TestContour& contour : contours) {
      v1::Contour* c = kf->add_contours();
      c->set_semantic_class(v1::SEMANTIC_CLASS_LANE_MARKING);
      c->set_start_cut(contour.start_cut);
      c->set_end_cut(contour.end_cut);
      std::array<int32_t, 2> previous{0, 0};
      for (const std::array<int32_t, 2>& point : contour.points) {
        c->add_uv_delta_quarter_px(point[0] - previous[0]);
        c->add_uv_delta_quarter_px(point[1] - previous[1]);
        previous = point;
      }
    }
  }
  return message;
}

size_t ContourStreamBytes(v1::Submap message) {
  EXPECT_TRUE(PackStreams(&message).ok());
  return message.contour_stream().size();
}

// Cut ends on each edge of the image (left u = 2, right u = 5118, bottom v = 2878 quarter px)
// and on the row where the contours begin, cut ends elsewhere, uncut, single-point, empty and
// far-off contours all come back exactly; the ends on the edges and the first row cost less
// than the same ends a pixel inside.
TEST(Streams, Version4CodesCutEndsOnTheImageEdges) {
  const auto scene = [](int32_t inset) {
    std::vector<std::vector<TestContour>> keyframes;
    for (int i = 0; i < 30; ++i) {
      const int32_t s = 8 * i;
      keyframes.push_back({
          {true, true, {{2 + inset, 2400 - s}, {900, 2100}, {1800, 1800 - s}, {2200, 1526 + inset * (i % 5)}}},
          {true, true, {{2210, 1526 + inset * (i % 5)}, {1820, 1810 - s}, {910, 2110}, {2 + inset, 2410 - s}}},
          {true, true, {{5118 - inset, 2600 + s}, {4000, 2200}, {3000, 1900 + s}, {2900, 2878 - inset}}},
          {true, false, {{1200 + s, 2878 - inset}, {1300, 2500}, {1400, 2300 + s}}},
          {false, true, {{3000, 1700}, {3100 + s, 1650}, {3300, 1640}, {3400, 1600 + 2 * s}}},  // cut by an occluder
          {false, false, {{100, 2000}, {300, 2000 + s}, {300, 2200}, {100, 2200}}},
          {true, true, {{5118 - inset, 1900 + s}}},
          {true, true, {}},
          {false, false, {{-4000, -6000 - 2 * s}, {268435456, -268435456}, {-268435456, 268435456}}},
      });
    }
    return Version4(keyframes);
  };
  for (const int32_t inset : {0, 4}) {
    const v1::Submap unpacked = scene(inset);
    v1::Submap message = unpacked;
    ASSERT_TRUE(PackStreams(&message).ok());
    const absl::Status status = UnpackStreams(CodecOptions(), &message);
    ASSERT_TRUE(status.ok()) << status;
    EXPECT_TRUE(MessageDifferencer::Equals(message, unpacked)) << "inset " << inset;
  }
  EXPECT_LT(ContourStreamBytes(scene(0)), 0.95 * ContourStreamBytes(scene(4)));
}

// Points anywhere within the range version 4 takes (2^28 quarter pixels either way), in random
// zig-zags whose steps turn every way against the one before, come back exactly.
TEST(Streams, Version4TakesItsWholeRange) {
  std::mt19937 rng(5);
  std::uniform_int_distribution<int32_t> half_px(-(1 << 27), 1 << 27);
  std::vector<std::vector<TestContour>> keyframes(20);
  for (std::vector<TestContour>& contours : keyframes) {
    for (int j = 0; j < 10; ++j) {
      TestContour contour{j % 2 == 0, j % 3 == 0, {}};
      for (int k = 0; k < 20; ++k) contour.points.push_back({2 * half_px(rng), 2 * half_px(rng)});
      contours.push_back(contour);
    }
  }
  // And the corners, a step across the whole range after one that points the other way.
  constexpr int32_t kEdge = 1 << 28;
  keyframes[0].push_back({false, false, {{kEdge, 0}, {kEdge, -kEdge}, {-kEdge, kEdge}, {kEdge, -kEdge}, {-kEdge, -kEdge},
                                         {kEdge, kEdge}, {kEdge - 2, -kEdge}, {-kEdge, kEdge - 2}}});
  const v1::Submap unpacked = Version4(keyframes);
  v1::Submap message = unpacked;
  ASSERT_TRUE(PackStreams(&message).ok());
  const absl::Status status = UnpackStreams(CodecOptions(), &message);
  ASSERT_TRUE(status.ok()) << status;
  EXPECT_TRUE(MessageDifferencer::Equals(message, unpacked));
}

// Version 4 codes contour points in half pixels and keypoint residuals in quarter pixels: a
// finer one, or a point beyond 2^28 quarter pixels, is refused by name.
TEST(Streams, Version4TakesHalfAndQuarterPixels) {
  v1::Submap message = Version4({{{true, true, {{2, 2400}, {900, 2100}}}}, {{false, false, {{10, 10}, {13, 20}}}}});
  EXPECT_EQ(PackStreams(&message).message(),
            "keyframes[1].contours[0].points[1]: 13 quarter px, format version 4 sends half pixels");
  message = Version4({{{false, false, {{10, 10}, {268435458, 20}}}}});
  EXPECT_EQ(PackStreams(&message).message(),
            "keyframes[0].contours[0].points[1]: 268435458 quarter px, format version 4 takes at most 268435456 "
            "either way");
  message = Unpacked(1, 4);
  v1::Observations* observations = message.mutable_keyframes(2)->mutable_observations();
  observations->set_v_residual_eighth_px(1, observations->v_residual_eighth_px(1) + 1);
  EXPECT_EQ(PackStreams(&message).message(),
            absl::StrCat("keyframes[2].observations.v_residual_eighth_px[1]: ", observations->v_residual_eighth_px(1),
                         ", format version 4 sends quarter pixels"));
}

// Outlines as a forward camera sees lane lines: both sides of each line from the bottom edge to
// the row where the contours begin, converging on the road's vanishing point, with vertices
// where a simplified, jittered outline puts them. Version 4 sends them in under 0.85x the bytes
// of version 3.
TEST(Streams, Version4SendsLaneLinesInFewerBytes) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::normal_distribution<double> jitter(0.0, 0.6);
  std::vector<std::vector<TestContour>> keyframes;
  const auto half_px = [](double px) { return static_cast<int32_t>(2 * std::lround(2 * px)); };
  for (int i = 0; i < 60; ++i) {
    const double vanishing_u = 640.0 + 40.0 * std::sin(0.1 * i);
    const double vanishing_v = 360.0;
    std::vector<TestContour> contours;
    for (const double bottom_u : {-700.0, 100.0, 1180.0, 1980.0}) {
      for (const double side : {-1.0, 1.0}) {
        TestContour contour{true, true, {}};
        const double width = 14.0 * side;
        const double first_row = 381.5;
        for (double t = 0.0;; t += 0.12 + 0.25 * unit(rng)) {
          t = std::min(t, 1.0);
          // From the first row (t = 0) to the bottom edge (t = 1).
          const double v = first_row + t * (719.5 - first_row);
          const double along = (v - vanishing_v) / (719.5 - vanishing_v);
          double u = vanishing_u + along * (bottom_u + width - vanishing_u);
          if (t > 0.0 && t < 1.0) u += jitter(rng);
          if (u < 0.5 || u > 1279.5) {
            if (!contour.points.empty()) break;
            continue;
          }
          contour.points.push_back({half_px(u), half_px(v)});
          if (t == 1.0) break;
        }
        if (contour.points.size() < 2) continue;
        if (side > 0) std::reverse(contour.points.begin(), contour.points.end());
        contours.push_back(contour);
      }
    }
    keyframes.push_back(contours);
  }
  const v1::Submap version4 = Version4(keyframes);
  v1::Submap version3 = version4;
  version3.set_format_version(v1::FORMAT_VERSION_3);
  const size_t bytes4 = ContourStreamBytes(version4);
  const size_t bytes3 = ContourStreamBytes(version3);
  EXPECT_LT(bytes4, 0.85 * bytes3) << bytes4 << " against " << bytes3;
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

// Version 2's fields of a drive as a vehicle's frontend gives it (version 5, without
// observations): keyframes every 6 to 7.5 m along a road that bends and climbs, the odometry
// 1 % long with a little noise, GPS with a slowly wandering bias.
v1::Submap Drive(uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> unit;
  RandomSubmapOptions options;
  options.seed = seed;
  Submap submap = RandomSubmap(options);
  submap.format_version = 5;
  submap.landmarks.clear();
  submap.keyframes.resize(60);
  const geo::LocalFrame frame({submap.anchor.latitude_deg, submap.anchor.longitude_deg, submap.anchor.altitude_m});
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  double yaw_rad = 0.0;
  double pitch_rad = 0.02 * normal(rng);
  Eigen::Vector3d gps_bias(1.5 * normal(rng), 1.5 * normal(rng), 3.0 * normal(rng));
  for (size_t i = 0; i < submap.keyframes.size(); ++i) {
    Keyframe& kf = submap.keyframes[i];
    kf.observations.clear();
    kf.contours.clear();
    const double step_m = i == 0 ? 0.0 : 6.0 + 1.5 * unit(rng);
    const double turn_rad = i == 0 ? 0.0 : 0.004 * step_m * std::sin(0.1 * static_cast<double>(i));
    position += step_m * Eigen::Vector3d(std::cos(yaw_rad + 0.5 * turn_rad) * std::cos(pitch_rad),
                                         std::sin(yaw_rad + 0.5 * turn_rad) * std::cos(pitch_rad), std::sin(pitch_rad));
    yaw_rad += turn_rad;
    pitch_rad += 0.002 * normal(rng);
    kf.stamp_ns = submap.anchor.stamp_ns + static_cast<int64_t>(i) * 500'000'000;
    kf.anchor_from_vehicle.translation = position + 0.003 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
    kf.anchor_from_vehicle.rotation = Eigen::AngleAxisd(yaw_rad + 0.001 * normal(rng), Eigen::Vector3d::UnitZ()) *
                                      Eigen::AngleAxisd(-pitch_rad, Eigen::Vector3d::UnitY()) *
                                      Eigen::AngleAxisd(0.002 * normal(rng), Eigen::Vector3d::UnitX());
    kf.odometry.distance_m = step_m * (1.01 + 0.002 * normal(rng));
    kf.odometry.yaw_change_rad = turn_rad + 0.001 * normal(rng);
    gps_bias = 0.99 * gps_bias + 0.2 * Eigen::Vector3d(normal(rng), normal(rng), 2.0 * normal(rng));
    const geo::Wgs84 gps = frame.ToWgs84(submap.anchor.enu_from_anchor * position + gps_bias);
    kf.gps = GpsFix{gps.latitude_deg, gps.longitude_deg, gps.altitude_m, Eigen::Vector3d(1.5, 1.5, 3.0)};
  }
  v1::Submap message = *ToProto(submap);
  EXPECT_TRUE(UnpackStreams(CodecOptions(), &message).ok());
  return message;
}

// Version 5's keyframe values against their predictions: on drives whose odometry agrees with
// their poses, the keyframes take much less than the same values coded as version 4 codes them.
TEST(Streams, Version5PredictsTheKeyframesFromTheirOdometry) {
  size_t bytes4 = 0;
  size_t bytes5 = 0;
  for (uint64_t seed = 1; seed <= 10; ++seed) {
    v1::Submap message = Drive(seed);
    v1::Submap as_version4 = message;
    as_version4.set_format_version(v1::FORMAT_VERSION_4);
    ASSERT_TRUE(PackStreams(&message).ok());
    ASSERT_TRUE(PackStreams(&as_version4).ok());
    bytes5 += message.keyframe_stream().size();
    bytes4 += as_version4.keyframe_stream().size();
  }
  EXPECT_LT(bytes5, 0.8 * bytes4) << bytes5 << " against " << bytes4;
}

// The extremes of every predicted value come back, whatever the predictions make of them.
TEST(Streams, Version5ExtremeValuesComeBack) {
  for (const int64_t extreme : {2147483640, -2147483640}) {
    SCOPED_TRACE(extreme);
    v1::Submap unpacked = Unpacked(1, 5);
    v1::Keyframe* kf = unpacked.mutable_keyframes(1);
    kf->set_position_delta_x_mm(-2147483647 - 1);
    kf->set_position_delta_y_mm(2147483647);
    kf->mutable_odometry()->set_distance_mm(4294967295u);
    kf->mutable_odometry()->set_yaw_change_urad(-2147483647 - 1);
    kf->mutable_gps()->set_latitude_offset_e7deg(-2147483647 - 1);
    kf->mutable_gps()->set_longitude_offset_e7deg(2147483647);
    // The rotation (about z, where the predictions are not zero) to the largest whole step an
    // int32 holds either way, then back by the largest step.
    unpacked.mutable_keyframes(0)->set_rotation_delta_rz_urad(0);
    unpacked.mutable_keyframes(1)->set_rotation_delta_rz_urad(0);
    unpacked.mutable_keyframes(2)->set_rotation_delta_rz_urad(static_cast<int32_t>(extreme));
    unpacked.mutable_keyframes(3)->set_rotation_delta_rz_urad(static_cast<int32_t>(-extreme));
    unpacked.mutable_keyframes(4)->set_rotation_delta_rz_urad(0);
    unpacked.mutable_keyframes(4)->clear_gps();
    unpacked.mutable_keyframes(5)->mutable_odometry()->set_distance_mm(0);
    v1::Submap message = unpacked;
    ASSERT_TRUE(PackStreams(&message).ok()) << PackStreams(&message);
    ASSERT_TRUE(UnpackStreams(CodecOptions(), &message).ok()) << UnpackStreams(CodecOptions(), &message);
    EXPECT_TRUE(MessageDifferencer::Equals(message, unpacked));
  }
}

TEST(Streams, PackRefusesWhatTheStreamsCannotHold) {
  v1::Submap message = Unpacked();
  message.mutable_keyframes(2)->set_stamp_delta_us(uint64_t{1} << 33);
  EXPECT_EQ(PackStreams(&message).message(),
            "keyframes[2].stamp_ns: 8589934592 us after the previous keyframe, format version 3 takes at most 4294967295");
  // Version 5 sends a keyframe's rotation in whole steps of 10 urad.
  message = Unpacked(1, 5);
  message.mutable_keyframes(3)->set_rotation_delta_ry_urad(message.keyframes(3).rotation_delta_ry_urad() + 3);
  int64_t ry = 0;
  for (int i = 0; i <= 3; ++i) ry += message.keyframes(i).rotation_delta_ry_urad();
  EXPECT_EQ(PackStreams(&message).message(),
            absl::StrCat("keyframes[3].rotation_delta_ry_urad: the rotation comes to ", ry,
                         " urad, format version 5 sends whole steps of 10 within an int32"));
  message = Unpacked();
  message.mutable_landmarks(3)->set_orb_descriptor("short");
  EXPECT_EQ(PackStreams(&message).message(), "landmarks[3].orb_descriptor: 5 bytes, need 32");
}

TEST_P(StreamsOfEveryVersion, TruncatedOverlongAndMixedStreamsAreRefused) {
  const v1::Submap packed = Packed(1, GetParam());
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
  EXPECT_EQ(Message(message), absl::StrCat("keyframes: format version ", GetParam(), " sends them in keyframe_stream"));
  message = packed;
  message.add_landmarks();
  EXPECT_EQ(Message(message), absl::StrCat("landmarks: format version ", GetParam(), " sends them in landmark_stream"));
}

TEST_P(StreamsOfEveryVersion, CountsAboveTheLimitsAreRefused) {
  const v1::Submap packed = Packed(1, GetParam());
  const v1::Submap unpacked = Unpacked(1, GetParam());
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
TEST_P(StreamsOfEveryVersion, GarbageStaysWithinTheLimits) {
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
  const v1::Submap packed = Packed(1, GetParam());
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
