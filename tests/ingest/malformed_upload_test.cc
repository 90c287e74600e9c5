// A corpus of malformed uploads against the ingest service over real gRPC on loopback and a
// real PostGIS: every one is rejected with INVALID_ARGUMENT naming the offending field, stores
// nothing, and the service keeps serving. Strings meant as SQL injection are rejected as the
// text they are; all SQL of the service is parameterized, so nothing is ever executed.

#include <cmath>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/auth/token.h"
#include "common/db/test_database.h"
#include "common/submap/codec.h"
#include "common/submap/random_submap.h"
#include "common/util/logging.h"
#include "common/util/sha256.h"
#include "services/ingest/ingest_service.h"

namespace semedge::ingest {
namespace {

using db::testing::TestDatabase;

constexpr char kSecret[] = "malformed-test-secret-0123";
constexpr char kVehicle[] = "car-7";
constexpr char kSubmapId[] = "car-7-s:1";
constexpr size_t kMaxUploadBytes = 4u << 20;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

// What a vehicle sends: the upload header's fields and the bytes.
struct Upload {
  std::string submap_id = kSubmapId;
  std::string vehicle_id = kVehicle;
  std::string blob;
  // Empty: the SHA-256 of `blob`.
  std::string content_sha256;
  // Zero: the size of `blob`.
  uint64_t total_bytes = 0;
};

// One malformed upload: how it is made from a valid one, and the start of the message it must
// be rejected with (the field path).
struct Case {
  std::string name;
  std::function<void(v1::Submap&)> mutate_message;  // applied to the wire message, if set
  std::function<void(Upload&)> mutate_upload;       // applied to the encoded upload, if set
  std::string expected_prefix;
};

// Format version 2 unless asked otherwise: most cases edit contours and observations on the
// wire, which version 2 sends per keyframe; version 3's streams have cases of their own.
v1::Submap ValidMessage(int format_version = 2) {
  submap::RandomSubmapOptions options;
  options.seed = 11;
  options.vehicle_id = kVehicle;
  options.session_id = "car-7-s";
  options.sequence = 1;
  options.length_m = 120.0;
  submap::Submap submap = submap::RandomSubmap(options);
  submap.submap_id = kSubmapId;
  submap.format_version = format_version;
  return *submap::ToProto(submap);
}

std::string Compressed(const v1::Submap& message) {
  std::string raw;
  message.SerializeToString(&raw);
  return *submap::Compress(raw, 3);
}

v1::Keyframe& Kf(v1::Submap& m, int i) { return *m.mutable_keyframes(i); }
v1::Contour& FirstContour(v1::Submap& m, int kf) { return *Kf(m, kf).mutable_contours(0); }
v1::Observations& Obs(v1::Submap& m, int kf) { return *Kf(m, kf).mutable_observations(); }

// Injection attempts, one per string field; none may reach SQL as code.
const char* const kInjections[] = {
    "x'; DROP TABLE submaps; --",
    "car-7\"); DELETE FROM jobs; --",
    "s' OR '1'='1",
};

std::vector<Case> Corpus() {
  std::vector<Case> c;
  auto message = [&c](std::string name, std::function<void(v1::Submap&)> f, std::string prefix) {
    c.push_back({std::move(name), std::move(f), nullptr, std::move(prefix)});
  };
  auto upload = [&c](std::string name, std::function<void(Upload&)> f, std::string prefix) {
    c.push_back({std::move(name), nullptr, std::move(f), std::move(prefix)});
  };

  // Format version.
  message("version_unspecified", [](v1::Submap& m) { m.set_format_version(v1::FORMAT_VERSION_UNSPECIFIED); },
          "format_version");
  message("version_from_the_future", [](v1::Submap& m) { m.set_format_version(static_cast<v1::FormatVersion>(7)); },
          "format_version");

  // Ids and strings, including injection attempts (the header carries the same id, so the
  // submap's own rules decide).
  auto with_id = [](const std::string& id) {
    return [id](Upload& u) {
      v1::Submap m = ValidMessage();
      m.set_submap_id(id);
      u.submap_id = id;
      u.blob = Compressed(m);
    };
  };
  upload("submap_id_empty_in_submap", [](Upload& u) {
    v1::Submap m = ValidMessage();
    m.set_submap_id("");
    u.blob = Compressed(m);
  }, "submap_id");
  message("submap_id_too_long", [](v1::Submap& m) { m.set_submap_id(std::string(129, 'a')); }, "submap_id: 129");
  upload("submap_id_with_nul", with_id(std::string("car-7\0x", 7)), "submap_id");
  upload("submap_id_with_space", with_id("car 7"), "submap_id");
  upload("submap_id_utf8", with_id("car-7-\xc3\xa9"), "submap_id");
  for (int i = 0; i < 3; ++i) {
    upload(absl::StrCat("submap_id_injection_", i), with_id(kInjections[i]), "submap_id");
  }
  message("session_id_empty", [](v1::Submap& m) { m.set_session_id(""); }, "session_id");
  message("session_id_injection", [](v1::Submap& m) { m.set_session_id(kInjections[2]); }, "session_id");
  message("session_id_too_long", [](v1::Submap& m) { m.set_session_id(std::string(500, 's')); }, "session_id");
  message("vehicle_id_injection", [](v1::Submap& m) { m.set_vehicle_id(kInjections[1]); }, "vehicle_id");
  message("vehicle_id_empty", [](v1::Submap& m) { m.set_vehicle_id(""); }, "vehicle_id");

  // Non-finite and out-of-range numbers (the anchor is the only floating-point part of the
  // wire format; everything else is quantized integers).
  message("anchor_latitude_nan", [](v1::Submap& m) { m.mutable_anchor()->set_latitude_deg(kNaN); },
          "anchor.latitude_deg");
  message("anchor_latitude_inf", [](v1::Submap& m) { m.mutable_anchor()->set_latitude_deg(kInf); },
          "anchor.latitude_deg");
  message("anchor_latitude_91", [](v1::Submap& m) { m.mutable_anchor()->set_latitude_deg(91.0); },
          "anchor.latitude_deg");
  message("anchor_longitude_minus_inf", [](v1::Submap& m) { m.mutable_anchor()->set_longitude_deg(-kInf); },
          "anchor.longitude_deg");
  message("anchor_longitude_181", [](v1::Submap& m) { m.mutable_anchor()->set_longitude_deg(181.0); },
          "anchor.longitude_deg");
  message("anchor_altitude_nan", [](v1::Submap& m) { m.mutable_anchor()->set_altitude_m(kNaN); },
          "anchor.altitude_m");
  message("anchor_altitude_absurd", [](v1::Submap& m) { m.mutable_anchor()->set_altitude_m(1e9); },
          "anchor.altitude_m");
  message("anchor_stamp_negative", [](v1::Submap& m) { m.mutable_anchor()->set_stamp_ns(-5); }, "anchor.stamp_ns");

  // Calibration.
  message("image_width_zero", [](v1::Submap& m) { m.mutable_calibration()->set_width_px(0); }, "calibration");
  message("image_height_zero", [](v1::Submap& m) { m.mutable_calibration()->set_height_px(0); }, "calibration");
  message("image_width_absurd", [](v1::Submap& m) { m.mutable_calibration()->set_width_px(4000000000u); },
          "calibration.width_px");
  message("focal_length_zero", [](v1::Submap& m) { m.mutable_calibration()->set_fx_milli_px(0); },
          "calibration.fx_px");
  message("principal_point_outside", [](v1::Submap& m) { m.mutable_calibration()->set_cx_milli_px(4000000000u); },
          "calibration.cx_px");
  message("camera_height_zero", [](v1::Submap& m) { m.mutable_calibration()->set_camera_height_mm(0); },
          "calibration.camera_height_m");
  message("camera_height_absurd", [](v1::Submap& m) { m.mutable_calibration()->set_camera_height_mm(500000); },
          "calibration.camera_height_m");

  // Counts.
  message("no_keyframes", [](v1::Submap& m) { m.clear_keyframes(); }, "keyframes");
  message("too_many_keyframes", [](v1::Submap& m) {
    while (m.keyframes_size() <= 5000) {
      v1::Keyframe* kf = m.add_keyframes();
      kf->set_stamp_delta_us(100000);
      kf->set_position_delta_x_mm(1);
    }
  }, "keyframes");
  message("too_many_contours", [](v1::Submap& m) {
    const v1::Contour contour = FirstContour(m, 0);
    while (Kf(m, 0).contours_size() <= 1000) *Kf(m, 0).add_contours() = contour;
  }, "keyframes[0].contours");
  message("too_many_contour_points", [](v1::Submap& m) {
    v1::Contour& contour = FirstContour(m, 0);
    contour.clear_uv_delta_quarter_px();
    for (int i = 0; i <= 20000; ++i) {
      contour.add_uv_delta_quarter_px(i == 0 ? 400 : (i % 2 ? 1 : -1));
      contour.add_uv_delta_quarter_px(i == 0 ? 400 : 1);
    }
  }, "keyframes[0].contours[0].points");
  message("too_many_observations", [](v1::Submap& m) {
    v1::Observations& o = Obs(m, 0);
    o.clear_landmark_delta();
    o.clear_u_residual_eighth_px();
    o.clear_v_residual_eighth_px();
    for (int i = 0; i <= 5000; ++i) {
      o.add_landmark_delta(1);
      o.add_u_residual_eighth_px(800);
      o.add_v_residual_eighth_px(800);
    }
  }, "keyframes[0].observations");

  // Keyframes.
  message("stamp_not_increasing", [](v1::Submap& m) { Kf(m, 1).set_stamp_delta_us(0); }, "keyframes[1].stamp_ns");
  message("stamp_step_absurd", [](v1::Submap& m) {
    Kf(m, 1).set_stamp_delta_us(std::numeric_limits<uint64_t>::max());
  }, "keyframes[1].stamp_delta_us");
  message("position_far_from_anchor", [](v1::Submap& m) {
    Kf(m, 2).set_position_delta_x_mm(2000000000);
  }, "keyframes[2].anchor_from_vehicle.translation");
  message("position_sum_overflows", [](v1::Submap& m) {
    for (int i = 0; i < m.keyframes_size(); ++i) Kf(m, i).set_position_delta_y_mm(2147483647);
  }, "keyframes[");
  message("gps_sigma_zero", [](v1::Submap& m) { Kf(m, 0).mutable_gps()->set_sigma_east_mm(0); },
          "keyframes[0].gps.sigma_enu_m");
  message("gps_sigma_absurd", [](v1::Submap& m) { Kf(m, 0).mutable_gps()->set_sigma_up_mm(4000000000u); },
          "keyframes[0].gps.sigma_enu_m");
  message("gps_far_from_anchor", [](v1::Submap& m) {
    Kf(m, 0).mutable_gps()->set_latitude_offset_e7deg(20000000);
  }, "keyframes[0].gps");
  message("odometry_step_absurd", [](v1::Submap& m) {
    Kf(m, 1).mutable_odometry()->set_distance_mm(4000000000u);
  }, "keyframes[1].odometry");
  message("odometry_yaw_absurd", [](v1::Submap& m) {
    Kf(m, 1).mutable_odometry()->set_yaw_change_urad(2000000000);
  }, "keyframes[1].odometry");

  // Observations.
  message("observation_lists_mismatched", [](v1::Submap& m) { Obs(m, 0).add_u_residual_eighth_px(8); },
          "keyframes[0].observations: ");
  message("observation_keypoints_of_version_1", [](v1::Submap& m) {
    Obs(m, 0).add_u_eighth_px(8);
    Obs(m, 0).add_v_eighth_px(8);
  }, "keyframes[0].observations.u_eighth_px: ");
  message("observation_landmark_out_of_range", [](v1::Submap& m) {
    Obs(m, 0).set_landmark_delta(0, 1000000);
  }, "keyframes[0].observations[0].landmark_index");
  message("observation_landmark_negative", [](v1::Submap& m) { Obs(m, 0).set_landmark_delta(0, -1); },
          "keyframes[0].observations[0].landmark_index");
  message("observation_landmark_repeated", [](v1::Submap& m) { Obs(m, 0).set_landmark_delta(1, 0); },
          "keyframes[0].observations[1].landmark_index");
  message("keypoint_outside_image", [](v1::Submap& m) { Obs(m, 0).set_u_residual_eighth_px(0, 2000000000); },
          "keyframes[0].observations[0].keypoint_px");
  message("keypoint_left_of_image", [](v1::Submap& m) { Obs(m, 0).set_u_residual_eighth_px(0, -2000000000); },
          "keyframes[0].observations[0].keypoint_px");

  // Contours.
  message("contour_class_unspecified", [](v1::Submap& m) {
    FirstContour(m, 0).set_semantic_class(v1::SEMANTIC_CLASS_UNSPECIFIED);
  }, "keyframes[0].contours[0].semantic_class");
  message("contour_class_unknown", [](v1::Submap& m) {
    FirstContour(m, 0).set_semantic_class(static_cast<v1::SemanticClass>(99));
  }, "keyframes[0].contours[0].semantic_class");
  message("contour_odd_coordinates", [](v1::Submap& m) { FirstContour(m, 0).add_uv_delta_quarter_px(4); },
          "keyframes[0].contours[0].points");
  message("contour_one_point", [](v1::Submap& m) {
    v1::Contour& contour = FirstContour(m, 0);
    contour.mutable_uv_delta_quarter_px()->Truncate(2);
  }, "keyframes[0].contours[0].points");
  message("contour_no_points", [](v1::Submap& m) { FirstContour(m, 0).clear_uv_delta_quarter_px(); },
          "keyframes[0].contours[0].points");
  message("contour_closed_with_cut_end", [](v1::Submap& m) {
    FirstContour(m, 0).set_closed(true);
    FirstContour(m, 0).set_start_cut(true);
  }, "keyframes[0].contours[0].closed");
  message("contour_repeated_point", [](v1::Submap& m) {
    v1::Contour& contour = FirstContour(m, 0);
    contour.set_uv_delta_quarter_px(2, 0);
    contour.set_uv_delta_quarter_px(3, 0);
  }, "keyframes[0].contours[0].points[1]");
  message("contour_point_outside_image", [](v1::Submap& m) {
    FirstContour(m, 0).set_uv_delta_quarter_px(0, -100000);
  }, "keyframes[0].contours[0].points[0]");
  message("contour_sum_overflows", [](v1::Submap& m) {
    v1::Contour& contour = FirstContour(m, 0);
    for (int i = 0; i < contour.uv_delta_quarter_px_size(); ++i) contour.set_uv_delta_quarter_px(i, 2147483647);
  }, "keyframes[0].contours[0].points");

  // Format version 3's and 4's streams (each case replaces the whole message).
  auto of_version = [&c](int version) {
    return [&c, version](std::string name, std::function<void(v1::Submap&)> f, std::string prefix) {
      c.push_back({std::move(name), [f, version](v1::Submap& m) {
                     m = ValidMessage(version);
                     f(m);
                   }, nullptr, std::move(prefix)});
    };
  };
  auto v3 = of_version(3);
  auto v4 = of_version(4);
  v3("stream_keyframes_truncated", [](v1::Submap& m) {
    m.mutable_keyframe_stream()->resize(m.keyframe_stream().size() / 2);
  }, "keyframe_stream (keyframes[");
  v3("stream_keyframes_overlong", [](v1::Submap& m) { m.mutable_keyframe_stream()->append("\x01\x02"); },
     "keyframe_stream: ");
  v3("stream_contours_missing", [](v1::Submap& m) { m.clear_contour_stream(); }, "contour_stream (keyframes[0]");
  v3("stream_contours_truncated", [](v1::Submap& m) {
    m.mutable_contour_stream()->resize(m.contour_stream().size() / 2);
  }, "contour_stream");
  v3("stream_contours_overlong", [](v1::Submap& m) { m.mutable_contour_stream()->append("\xff"); }, "contour_stream: ");
  v3("stream_landmarks_truncated", [](v1::Submap& m) {
    m.mutable_landmark_stream()->resize(m.landmark_stream().size() / 2);
  }, "landmark_stream");
  v3("stream_descriptors_cut", [](v1::Submap& m) { m.mutable_landmark_descriptors()->pop_back(); },
     "landmark_descriptors");
  v3("stream_beside_keyframes", [](v1::Submap& m) { m.add_keyframes(); }, "keyframes");
  v3("stream_beside_landmarks", [](v1::Submap& m) { m.add_landmarks(); }, "landmarks");
  message("stream_in_version_2", [](v1::Submap& m) { m.set_contour_stream(ValidMessage(3).contour_stream()); },
          "contour_stream");
  v3("stream_contour_class_unspecified", [](v1::Submap& m) {
    submap::Submap decoded = *submap::FromProto(m);
    decoded.keyframes[0].contours[0].semantic_class = v1::SEMANTIC_CLASS_UNSPECIFIED;
    m = *submap::ToProto(decoded);
  }, "keyframes[0].contours[0].semantic_class");
  v3("stream_keypoint_outside_image", [](v1::Submap& m) {
    submap::Submap decoded = *submap::FromProto(m);
    decoded.keyframes[0].observations[0].keypoint_px.x() = 1e6;
    m = *submap::ToProto(decoded);
  }, "keyframes[0].observations[0].keypoint_px");
  v4("v4_stream_contours_truncated", [](v1::Submap& m) {
    m.mutable_contour_stream()->resize(m.contour_stream().size() / 2);
  }, "contour_stream (keyframes[");
  v4("v4_stream_contours_overlong", [](v1::Submap& m) { m.mutable_contour_stream()->append("\xff"); },
     "contour_stream: ");
  v4("v4_contour_point_outside_image", [](v1::Submap& m) {
    submap::Submap decoded = *submap::FromProto(m);
    decoded.keyframes[1].contours[0].points_px[1].y() = -5000.0;
    m = *submap::ToProto(decoded);
  }, "keyframes[1].contours[0].points[1]");
  v4("v4_stream_keypoint_outside_image", [](v1::Submap& m) {
    submap::Submap decoded = *submap::FromProto(m);
    decoded.keyframes[0].observations[0].keypoint_px.y() = 1e6;
    m = *submap::ToProto(decoded);
  }, "keyframes[0].observations[0].keypoint_px");

  // Landmarks.
  message("descriptor_short", [](v1::Submap& m) { m.mutable_landmarks(0)->mutable_orb_descriptor()->resize(31); },
          "landmarks[0].orb_descriptor");
  message("descriptor_missing", [](v1::Submap& m) { m.mutable_landmarks(3)->clear_orb_descriptor(); },
          "landmarks[3].orb_descriptor");
  message("descriptor_long", [](v1::Submap& m) { m.mutable_landmarks(0)->mutable_orb_descriptor()->append("x"); },
          "landmarks[0].orb_descriptor");
  message("landmark_far_from_anchor", [](v1::Submap& m) {
    m.mutable_landmarks(1)->set_position_delta_z_mm(2000000000);
  }, "landmarks[1].position_in_anchor");

  // The bytes themselves.
  upload("not_zstd", [](Upload& u) { u.blob = "this is not a zstd frame at all"; }, "blob");
  upload("zstd_of_garbage", [](Upload& u) { u.blob = *submap::Compress(std::string(4000, '\xff'), 3); }, "blob");
  upload("zstd_truncated", [](Upload& u) {
    u.blob = Compressed(ValidMessage());
    u.blob.resize(u.blob.size() / 2);
  }, "blob");
  upload("zstd_bomb", [](Upload& u) { u.blob = *submap::Compress(std::string(200u << 20, '\0'), 1); }, "blob");
  upload("empty_payload_of_valid_zstd", [](Upload& u) { u.blob = *submap::Compress("", 3); }, "format_version");

  // The header.
  upload("header_submap_id_empty", [](Upload& u) { u.submap_id = ""; }, "header.submap_id");
  upload("header_submap_id_injection", [](Upload& u) { u.submap_id = kInjections[0]; }, "submap_id");
  upload("header_submap_id_too_long", [](Upload& u) { u.submap_id = std::string(1000, 'a'); }, "header.submap_id");
  upload("header_hash_not_hex", [](Upload& u) { u.content_sha256 = std::string(64, 'z'); }, "header.content_sha256");
  upload("header_hash_short", [](Upload& u) { u.content_sha256 = "abc"; }, "header.content_sha256");
  upload("header_total_bytes_zero", [](Upload& u) {
    u.blob.clear();
    u.total_bytes = 0;
  }, "header.total_bytes");
  upload("header_total_bytes_oversize", [](Upload& u) { u.total_bytes = kMaxUploadBytes + 1; },
         "header.total_bytes");
  return c;
}

class MalformedUploadTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(TestDatabase::Get().Reset().ok());
    conn_ = std::make_unique<db::Connection>(*TestDatabase::Get().Connect());
    IngestCore::Options core_options;
    core_options.max_upload_bytes = kMaxUploadBytes;
    core_ = std::make_unique<IngestCore>(core_options, &pool_, util::NullLogger());
    IngestServer::Options server_options;
    server_options.listen_address = "127.0.0.1:0";
    server_options.shutdown_grace = std::chrono::seconds(5);
    absl::StatusOr<std::unique_ptr<IngestServer>> server =
        IngestServer::Start(server_options, core_.get(), &pool_, &authority_, util::NullLogger());
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = std::move(*server);
    stub_ = v1::IngestService::NewStub(
        grpc::CreateChannel(absl::StrCat("127.0.0.1:", server_->port()), grpc::InsecureChannelCredentials()));
  }
  void TearDown() override {
    if (server_) server_->Shutdown();
  }

  grpc::Status Send(Upload upload, v1::UploadSubmapResponse* response) {
    if (upload.content_sha256.empty()) upload.content_sha256 = util::Sha256Hex(upload.blob);
    if (upload.total_bytes == 0) upload.total_bytes = upload.blob.size();
    grpc::ClientContext context;
    context.AddMetadata("authorization", "Bearer " + authority_.Issue(kVehicle));
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    std::unique_ptr<grpc::ClientWriter<v1::UploadSubmapRequest>> writer = stub_->UploadSubmap(&context, response);
    v1::UploadSubmapRequest header;
    header.mutable_header()->set_submap_id(upload.submap_id);
    header.mutable_header()->set_vehicle_id(upload.vehicle_id);
    header.mutable_header()->set_content_sha256(upload.content_sha256);
    header.mutable_header()->set_total_bytes(upload.total_bytes);
    if (writer->Write(header)) {
      for (size_t offset = 0; offset < upload.blob.size(); offset += 256u << 10) {
        v1::UploadSubmapRequest chunk;
        chunk.set_chunk(upload.blob.substr(offset, 256u << 10));
        if (!writer->Write(chunk)) break;
      }
    }
    writer->WritesDone();
    return writer->Finish();
  }

  int64_t Count(const std::string& table) {
    absl::StatusOr<db::Result> result = conn_->Exec(absl::StrCat("SELECT count(*) FROM ", table));
    EXPECT_TRUE(result.ok()) << result.status();
    return result.ok() ? result->GetInt64(0, 0) : -1;
  }

  const auth::TokenAuthority authority_{kSecret};
  db::ConnectionPool pool_{TestDatabase::Get().conninfo(), 8};
  std::unique_ptr<IngestCore> core_;
  std::unique_ptr<IngestServer> server_;
  std::unique_ptr<v1::IngestService::Stub> stub_;
  std::unique_ptr<db::Connection> conn_;
};

TEST_F(MalformedUploadTest, TheValidBaseIsAccepted) {
  Upload upload;
  upload.blob = Compressed(ValidMessage());
  v1::UploadSubmapResponse response;
  const grpc::Status status = Send(upload, &response);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(Count("submaps"), 1);
}

TEST_F(MalformedUploadTest, EveryMalformedUploadIsInvalidArgumentWithItsFieldAndStoresNothing) {
  const std::vector<Case> corpus = Corpus();
  ASSERT_GE(corpus.size(), 50u);
  for (const Case& c : corpus) {
    SCOPED_TRACE(c.name);
    Upload upload;
    v1::Submap message = ValidMessage();
    if (c.mutate_message) c.mutate_message(message);
    upload.blob = Compressed(message);
    if (c.mutate_upload) c.mutate_upload(upload);
    v1::UploadSubmapResponse response;
    const grpc::Status status = Send(upload, &response);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << c.name << ": " << status.error_message();
    EXPECT_TRUE(absl::StartsWith(status.error_message(), c.expected_prefix))
        << c.name << ": '" << status.error_message() << "' should start with '" << c.expected_prefix << "'";
    // Nothing stored, no job queued, and the tables are all still there.
    ASSERT_EQ(Count("submaps"), 0) << c.name;
    ASSERT_EQ(Count("submap_tiles"), 0) << c.name;
    ASSERT_EQ(Count("jobs"), 0) << c.name;
    ASSERT_EQ(Count("tiles"), 0) << c.name;
  }
  // The service still serves: the valid submap goes in after all of that.
  Upload upload;
  upload.blob = Compressed(ValidMessage());
  v1::UploadSubmapResponse response;
  const grpc::Status status = Send(upload, &response);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_FALSE(response.duplicate());
  EXPECT_EQ(Count("submaps"), 1);
  EXPECT_GT(Count("jobs"), 0);
}

TEST_F(MalformedUploadTest, ARejectionQuotesTheOffendingTextVerbatim) {
  // The id the header announces is echoed back as sent, so an operator reads what came.
  Upload upload;
  upload.blob = Compressed(ValidMessage());
  upload.submap_id = kInjections[0];
  v1::UploadSubmapResponse response;
  const grpc::Status status = Send(upload, &response);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_TRUE(absl::StrContains(status.error_message(), kInjections[0])) << status.error_message();
  EXPECT_EQ(Count("submaps"), 0);
}

}  // namespace
}  // namespace semedge::ingest
