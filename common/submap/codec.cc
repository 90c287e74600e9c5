#include "common/submap/codec.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include <google/protobuf/arena.h>
#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/wire_format_lite.h>
#include <zstd.h>

#include "absl/strings/str_cat.h"
#include "common/geo/rigid3.h"
#include "common/submap/field_path.h"
#include "common/submap/streams.h"
#include "common/submap/validate.h"
#include "common/util/status_macros.h"

namespace semedge::submap {
namespace {

constexpr double kMm = 1e3;           // units per metre
constexpr double kUrad = 1e6;         // units per radian
constexpr double kMilliPx = 1e3;      // units per pixel (calibration)
constexpr double kEighthPx = 8.0;     // units per pixel (keypoints)
constexpr double kQuarterPx = 4.0;    // units per pixel (contours)
constexpr double kE7Deg = 1e7;        // units per degree (GPS offsets)
constexpr int64_t kNsPerUs = 1000;
constexpr int64_t kInt32Min = std::numeric_limits<int32_t>::min();
constexpr int64_t kInt32Max = std::numeric_limits<int32_t>::max();
constexpr int64_t kUint32Max = std::numeric_limits<uint32_t>::max();

// Quantizes value * scale to an integer in [lo, hi]; fails naming `path` otherwise.
absl::StatusOr<int64_t> Quantize(double value,
                                 double scale,
                                 int64_t lo,
                                 int64_t hi,
                                 const std::string& path) {
  const double scaled = value * scale;
  if (!std::isfinite(scaled) || scaled < static_cast<double>(lo) ||
      scaled > static_cast<double>(hi)) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": ", value, " does not fit the quantized range"));
  }
  return std::llround(scaled);
}

absl::StatusOr<int32_t> QuantizeS32(double value, double scale, const std::string& path) {
  SEMEDGE_ASSIGN_OR_RETURN(int64_t q, Quantize(value, scale, kInt32Min, kInt32Max, path));
  return static_cast<int32_t>(q);
}

absl::StatusOr<uint32_t> QuantizeU32(double value, double scale, const std::string& path) {
  SEMEDGE_ASSIGN_OR_RETURN(int64_t q, Quantize(value, scale, 0, kUint32Max, path));
  return static_cast<uint32_t>(q);
}

// Quantizes value * scale (the field's unit) to the nearest whole number of `step`s, in [lo, hi]:
// a multiple of `step` in the field's unit.
absl::StatusOr<int64_t> QuantizeInSteps(double value, double scale, int64_t step, int64_t lo, int64_t hi,
                                        const std::string& path) {
  SEMEDGE_ASSIGN_OR_RETURN(const int64_t steps, Quantize(value, scale / static_cast<double>(step), lo / step,
                                                         hi / step, path));
  return steps * step;
}

// Difference of two quantized values as sint32, failing where it does not fit.
absl::StatusOr<int32_t> Delta(int64_t current, int64_t previous, const std::string& path) {
  const int64_t delta = current - previous;
  if (delta < std::numeric_limits<int32_t>::min() || delta > std::numeric_limits<int32_t>::max()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": step of ", delta, " is too large"));
  }
  return static_cast<int32_t>(delta);
}

// Running sum of deltas with a bound on its magnitude, for decoding.
class Accumulator {
 public:
  explicit Accumulator(int64_t limit) : limit_(limit) {}
  absl::StatusOr<int64_t> Add(int64_t delta, const FieldPath& path) {
    value_ += delta;
    if (value_ > limit_ || value_ < -limit_) {
      return absl::InvalidArgumentError(absl::StrCat(path.ToString(), ": accumulated value ", value_,
                                                     " exceeds the limit ", limit_));
    }
    return value_;
  }
  int64_t value() const { return value_; }

 private:
  int64_t limit_;
  int64_t value_ = 0;
};

// Sums of deltas stay below this many units (about 2000 km in mm): far beyond any valid
// submap, so that Validate() reports the real rule while no sum can overflow.
constexpr int64_t kAccumulatorLimit = int64_t{1} << 41;

// In whole `step_urad`s of a microradian.
absl::Status EncodeRotationVector(const Eigen::Quaterniond& q,
                                  const std::string& path,
                                  int32_t* rx,
                                  int32_t* ry,
                                  int32_t* rz,
                                  int64_t step_urad = 1) {
  const Eigen::Vector3d rv = geo::RotationVectorFromQuaternion(q);
  int32_t* const out[3] = {rx, ry, rz};
  for (int axis = 0; axis < 3; ++axis) {
    SEMEDGE_ASSIGN_OR_RETURN(const int64_t value,
                             QuantizeInSteps(rv[axis], kUrad, step_urad, kInt32Min, kInt32Max, path));
    *out[axis] = static_cast<int32_t>(value);
  }
  return absl::OkStatus();
}

Eigen::Quaterniond DecodeRotationVector(int64_t rx, int64_t ry, int64_t rz) {
  return geo::QuaternionFromRotationVector(Eigen::Vector3d(static_cast<double>(rx),
                                                           static_cast<double>(ry),
                                                           static_cast<double>(rz)) /
                                           kUrad);
}

absl::Status EncodeCalibration(const CameraCalibration& in, v1::CameraCalibration* out) {
  const std::string p = "calibration";
  if (in.width_px <= 0 || in.height_px <= 0) {
    return absl::InvalidArgumentError(p + ".width_px: image size must be positive");
  }
  out->set_width_px(static_cast<uint32_t>(in.width_px));
  out->set_height_px(static_cast<uint32_t>(in.height_px));
  SEMEDGE_ASSIGN_OR_RETURN(uint32_t fx, QuantizeU32(in.fx_px, kMilliPx, p + ".fx_px"));
  SEMEDGE_ASSIGN_OR_RETURN(uint32_t fy, QuantizeU32(in.fy_px, kMilliPx, p + ".fy_px"));
  SEMEDGE_ASSIGN_OR_RETURN(uint32_t cx, QuantizeU32(in.cx_px, kMilliPx, p + ".cx_px"));
  SEMEDGE_ASSIGN_OR_RETURN(uint32_t cy, QuantizeU32(in.cy_px, kMilliPx, p + ".cy_px"));
  out->set_fx_milli_px(fx);
  out->set_fy_milli_px(fy);
  out->set_cx_milli_px(cx);
  out->set_cy_milli_px(cy);
  const Eigen::Vector3d& t = in.camera_from_vehicle.translation;
  const std::string tp = p + ".camera_from_vehicle.translation";
  SEMEDGE_ASSIGN_OR_RETURN(int32_t tx, QuantizeS32(t.x(), kMm, tp));
  SEMEDGE_ASSIGN_OR_RETURN(int32_t ty, QuantizeS32(t.y(), kMm, tp));
  SEMEDGE_ASSIGN_OR_RETURN(int32_t tz, QuantizeS32(t.z(), kMm, tp));
  out->set_vehicle_in_camera_x_mm(tx);
  out->set_vehicle_in_camera_y_mm(ty);
  out->set_vehicle_in_camera_z_mm(tz);
  int32_t rx, ry, rz;
  SEMEDGE_RETURN_IF_ERROR(EncodeRotationVector(
      in.camera_from_vehicle.rotation, p + ".camera_from_vehicle.rotation", &rx, &ry, &rz));
  out->set_camera_from_vehicle_rx_urad(rx);
  out->set_camera_from_vehicle_ry_urad(ry);
  out->set_camera_from_vehicle_rz_urad(rz);
  SEMEDGE_ASSIGN_OR_RETURN(uint32_t height,
                           QuantizeU32(in.camera_height_m, kMm, p + ".camera_height_m"));
  out->set_camera_height_mm(height);
  return absl::OkStatus();
}

CameraCalibration DecodeCalibration(const v1::CameraCalibration& in) {
  CameraCalibration out;
  out.width_px = static_cast<int>(std::min<uint32_t>(in.width_px(), 1u << 30));
  out.height_px = static_cast<int>(std::min<uint32_t>(in.height_px(), 1u << 30));
  out.fx_px = in.fx_milli_px() / kMilliPx;
  out.fy_px = in.fy_milli_px() / kMilliPx;
  out.cx_px = in.cx_milli_px() / kMilliPx;
  out.cy_px = in.cy_milli_px() / kMilliPx;
  out.camera_from_vehicle.translation =
      Eigen::Vector3d(in.vehicle_in_camera_x_mm(), in.vehicle_in_camera_y_mm(),
                      in.vehicle_in_camera_z_mm()) /
      kMm;
  out.camera_from_vehicle.rotation = DecodeRotationVector(
      in.camera_from_vehicle_rx_urad(), in.camera_from_vehicle_ry_urad(),
      in.camera_from_vehicle_rz_urad());
  out.camera_height_m = in.camera_height_mm() / kMm;
  return out;
}

// From format version 2 on, keypoints are sent as residuals against their landmark's projection.
constexpr int kFirstResidualKeypointVersion = 2;
// From format version 3 on, version 2's keyframes and landmarks are range-coded (streams.h).
constexpr int kFirstStreamVersion = 3;

// The keypoint that the landmark's position predicts in the keyframe, in 1/8 px
// (proto/semedge/v1/submap.proto, Observations). From decoded values only, so that the encoder
// and the decoder compute the same; vehicle_from_anchor is the inverse of the decoded
// anchor_from_vehicle (Rigid3d::Inverse).
// Rounded to whole `step`s of 1/8 px (2 from format version 4 on, where keypoints go in
// quarter pixels).
std::array<int64_t, 2> PredictedKeypoint(const CameraCalibration& calibration,
                                         const geo::Rigid3d& vehicle_from_anchor,
                                         const Eigen::Vector3d& landmark_in_anchor,
                                         int64_t step) {
  const Eigen::Vector3d in_camera = calibration.camera_from_vehicle * (vehicle_from_anchor * landmark_in_anchor);
  if (!(in_camera.z() > 1e-3)) return {0, 0};
  const auto clamped = [](double value, double size) {
    // Written so that NaN becomes 0.
    return value > 0.0 ? std::min(value, size) : 0.0;
  };
  const double u = clamped(calibration.fx_px * in_camera.x() / in_camera.z() + calibration.cx_px,
                           calibration.width_px);
  const double v = clamped(calibration.fy_px * in_camera.y() / in_camera.z() + calibration.cy_px,
                           calibration.height_px);
  const double units = kEighthPx / static_cast<double>(step);
  return {std::llround(u * units) * step, std::llround(v * units) * step};
}

// `landmarks`: the landmarks' positions as the decoder will see them (for format version 2).
absl::Status EncodeKeyframes(const Submap& in,
                             const std::vector<Eigen::Vector3d>& landmarks,
                             v1::Submap* out) {
  const CameraCalibration calibration = DecodeCalibration(out->calibration());
  const bool residual_keypoints = in.format_version >= kFirstResidualKeypointVersion;
  const int64_t keypoint_step = KeypointStepEighths(in.format_version);
  const int64_t contour_step = ContourStepQuarters(in.format_version);
  const int64_t rotation_step = KeyframeRotationStepUrad(in.format_version);
  int64_t previous_stamp_us = 0;
  int64_t previous_position[3] = {0, 0, 0};
  int64_t previous_rotation[3] = {0, 0, 0};
  for (size_t i = 0; i < in.keyframes.size(); ++i) {
    const Keyframe& kf = in.keyframes[i];
    const std::string p = absl::StrCat("keyframes[", i, "]");
    v1::Keyframe* kf_out = out->add_keyframes();

    const int64_t stamp_us = (kf.stamp_ns - in.anchor.stamp_ns) / kNsPerUs;
    if (stamp_us < previous_stamp_us) {
      return absl::InvalidArgumentError(p + ".stamp_ns: earlier than the previous keyframe");
    }
    kf_out->set_stamp_delta_us(static_cast<uint64_t>(stamp_us - previous_stamp_us));
    previous_stamp_us = stamp_us;

    const std::string pp = p + ".anchor_from_vehicle.translation";
    int64_t position[3];
    for (int axis = 0; axis < 3; ++axis) {
      SEMEDGE_ASSIGN_OR_RETURN(position[axis],
                               QuantizeS32(kf.anchor_from_vehicle.translation[axis], kMm, pp));
    }
    SEMEDGE_ASSIGN_OR_RETURN(int32_t dx, Delta(position[0], previous_position[0], pp));
    SEMEDGE_ASSIGN_OR_RETURN(int32_t dy, Delta(position[1], previous_position[1], pp));
    SEMEDGE_ASSIGN_OR_RETURN(int32_t dz, Delta(position[2], previous_position[2], pp));
    kf_out->set_position_delta_x_mm(dx);
    kf_out->set_position_delta_y_mm(dy);
    kf_out->set_position_delta_z_mm(dz);
    std::copy(position, position + 3, previous_position);

    int32_t rotation[3];
    SEMEDGE_RETURN_IF_ERROR(EncodeRotationVector(kf.anchor_from_vehicle.rotation,
                                                 p + ".anchor_from_vehicle.rotation",
                                                 &rotation[0], &rotation[1], &rotation[2], rotation_step));
    kf_out->set_rotation_delta_rx_urad(static_cast<int32_t>(rotation[0] - previous_rotation[0]));
    kf_out->set_rotation_delta_ry_urad(static_cast<int32_t>(rotation[1] - previous_rotation[1]));
    kf_out->set_rotation_delta_rz_urad(static_cast<int32_t>(rotation[2] - previous_rotation[2]));
    std::copy(rotation, rotation + 3, previous_rotation);
    // The pose as the decoder will see it.
    const geo::Rigid3d vehicle_from_anchor =
        geo::Rigid3d(DecodeRotationVector(rotation[0], rotation[1], rotation[2]),
                     Eigen::Vector3d(static_cast<double>(position[0]), static_cast<double>(position[1]),
                                     static_cast<double>(position[2])) /
                         kMm)
            .Inverse();

    if (kf.gps) {
      const std::string gp = p + ".gps";
      v1::GpsFix* gps = kf_out->mutable_gps();
      SEMEDGE_ASSIGN_OR_RETURN(
          int32_t dlat,
          QuantizeS32(kf.gps->latitude_deg - in.anchor.latitude_deg, kE7Deg, gp + ".latitude_deg"));
      SEMEDGE_ASSIGN_OR_RETURN(int32_t dlon,
                               QuantizeS32(kf.gps->longitude_deg - in.anchor.longitude_deg, kE7Deg,
                                           gp + ".longitude_deg"));
      SEMEDGE_ASSIGN_OR_RETURN(
          int32_t dalt,
          QuantizeS32(kf.gps->altitude_m - in.anchor.altitude_m, kMm, gp + ".altitude_m"));
      SEMEDGE_ASSIGN_OR_RETURN(uint32_t se, QuantizeU32(kf.gps->sigma_enu_m.x(), kMm, gp + ".sigma_enu_m"));
      SEMEDGE_ASSIGN_OR_RETURN(uint32_t sn, QuantizeU32(kf.gps->sigma_enu_m.y(), kMm, gp + ".sigma_enu_m"));
      SEMEDGE_ASSIGN_OR_RETURN(uint32_t su, QuantizeU32(kf.gps->sigma_enu_m.z(), kMm, gp + ".sigma_enu_m"));
      gps->set_latitude_offset_e7deg(dlat);
      gps->set_longitude_offset_e7deg(dlon);
      gps->set_altitude_offset_mm(dalt);
      gps->set_sigma_east_mm(se);
      gps->set_sigma_north_mm(sn);
      gps->set_sigma_up_mm(su);
    }

    SEMEDGE_ASSIGN_OR_RETURN(uint32_t distance,
                             QuantizeU32(kf.odometry.distance_m, kMm, p + ".odometry.distance_m"));
    SEMEDGE_ASSIGN_OR_RETURN(
        int32_t yaw, QuantizeS32(kf.odometry.yaw_change_rad, kUrad, p + ".odometry.yaw_change_rad"));
    kf_out->mutable_odometry()->set_distance_mm(distance);
    kf_out->mutable_odometry()->set_yaw_change_urad(yaw);

    if (!kf.observations.empty()) {
      v1::Observations* obs = kf_out->mutable_observations();
      int64_t previous_index = 0;
      for (size_t j = 0; j < kf.observations.size(); ++j) {
        const Observation& o = kf.observations[j];
        const std::string op = absl::StrCat(p, ".observations[", j, "]");
        obs->add_landmark_delta(static_cast<int32_t>(int64_t{o.landmark_index} - previous_index));
        previous_index = o.landmark_index;
        SEMEDGE_ASSIGN_OR_RETURN(const int64_t u, QuantizeInSteps(o.keypoint_px.x(), kEighthPx, keypoint_step, 0,
                                                                  kUint32Max, op + ".keypoint_px"));
        SEMEDGE_ASSIGN_OR_RETURN(const int64_t v, QuantizeInSteps(o.keypoint_px.y(), kEighthPx, keypoint_step, 0,
                                                                  kUint32Max, op + ".keypoint_px"));
        if (!residual_keypoints) {
          obs->add_u_eighth_px(static_cast<uint32_t>(u));
          obs->add_v_eighth_px(static_cast<uint32_t>(v));
          continue;
        }
        std::array<int64_t, 2> predicted = {0, 0};
        if (o.landmark_index < landmarks.size()) {
          predicted = PredictedKeypoint(calibration, vehicle_from_anchor, landmarks[o.landmark_index], keypoint_step);
        }
        const std::string residual_path = op + ".keypoint_px (residual against the landmark's projection)";
        SEMEDGE_ASSIGN_OR_RETURN(int32_t du, Delta(u, predicted[0], residual_path));
        SEMEDGE_ASSIGN_OR_RETURN(int32_t dv, Delta(v, predicted[1], residual_path));
        obs->add_u_residual_eighth_px(du);
        obs->add_v_residual_eighth_px(dv);
      }
    }

    for (size_t j = 0; j < kf.contours.size(); ++j) {
      const Contour& c = kf.contours[j];
      const std::string cp = absl::StrCat(p, ".contours[", j, "].points");
      v1::Contour* c_out = kf_out->add_contours();
      c_out->set_semantic_class(c.semantic_class);
      c_out->set_closed(c.closed);
      c_out->set_start_cut(c.start_cut);
      c_out->set_end_cut(c.end_cut);
      int64_t previous_u = 0;
      int64_t previous_v = 0;
      for (size_t k = 0; k < c.points_px.size(); ++k) {
        const Eigen::Vector2d& point = c.points_px[k];
        SEMEDGE_ASSIGN_OR_RETURN(const int64_t u,
                                 QuantizeInSteps(point.x(), kQuarterPx, contour_step, kInt32Min, kInt32Max, cp));
        SEMEDGE_ASSIGN_OR_RETURN(const int64_t v,
                                 QuantizeInSteps(point.y(), kQuarterPx, contour_step, kInt32Min, kInt32Max, cp));
        // Points closer than the quantization step collapse into one.
        if (k > 0 && u == previous_u && v == previous_v) continue;
        SEMEDGE_ASSIGN_OR_RETURN(int32_t du, Delta(u, previous_u, cp));
        SEMEDGE_ASSIGN_OR_RETURN(int32_t dv, Delta(v, previous_v, cp));
        c_out->add_uv_delta_quarter_px(du);
        c_out->add_uv_delta_quarter_px(dv);
        previous_u = u;
        previous_v = v;
      }
    }
  }
  return absl::OkStatus();
}

// After the calibration and the landmarks (format version 2 predicts keypoints from them).
absl::Status DecodeKeyframes(const v1::Submap& in, Submap* out) {
  const bool residual_keypoints = in.format_version() >= kFirstResidualKeypointVersion;
  Accumulator stamp_us(kAccumulatorLimit);
  Accumulator position[3] = {Accumulator(kAccumulatorLimit), Accumulator(kAccumulatorLimit),
                             Accumulator(kAccumulatorLimit)};
  Accumulator rotation[3] = {Accumulator(kAccumulatorLimit), Accumulator(kAccumulatorLimit),
                             Accumulator(kAccumulatorLimit)};
  const FieldPath keyframes("keyframes");
  out->keyframes.resize(in.keyframes_size());
  for (int i = 0; i < in.keyframes_size(); ++i) {
    const v1::Keyframe& kf = in.keyframes(i);
    Keyframe& kf_out = out->keyframes[i];
    const FieldPath p = keyframes.Index(i);

    if (kf.stamp_delta_us() > static_cast<uint64_t>(kAccumulatorLimit)) {
      return absl::InvalidArgumentError(p.Field("stamp_delta_us").ToString() + ": step is too large");
    }
    SEMEDGE_ASSIGN_OR_RETURN(int64_t stamp,
                             stamp_us.Add(static_cast<int64_t>(kf.stamp_delta_us()), p.Field("stamp_delta_us")));
    kf_out.stamp_ns = out->anchor.stamp_ns + stamp * kNsPerUs;

    const int64_t position_delta[3] = {kf.position_delta_x_mm(), kf.position_delta_y_mm(),
                                       kf.position_delta_z_mm()};
    for (int axis = 0; axis < 3; ++axis) {
      SEMEDGE_ASSIGN_OR_RETURN(int64_t value, position[axis].Add(position_delta[axis], p.Field("position_delta_mm")));
      kf_out.anchor_from_vehicle.translation[axis] = static_cast<double>(value) / kMm;
    }
    const int64_t rotation_delta[3] = {kf.rotation_delta_rx_urad(), kf.rotation_delta_ry_urad(),
                                       kf.rotation_delta_rz_urad()};
    for (int axis = 0; axis < 3; ++axis) {
      SEMEDGE_RETURN_IF_ERROR(rotation[axis].Add(rotation_delta[axis], p.Field("rotation_delta_urad")).status());
    }
    kf_out.anchor_from_vehicle.rotation =
        DecodeRotationVector(rotation[0].value(), rotation[1].value(), rotation[2].value());

    if (kf.has_gps()) {
      const v1::GpsFix& gps = kf.gps();
      GpsFix fix;
      fix.latitude_deg = out->anchor.latitude_deg + gps.latitude_offset_e7deg() / kE7Deg;
      fix.longitude_deg = out->anchor.longitude_deg + gps.longitude_offset_e7deg() / kE7Deg;
      fix.altitude_m = out->anchor.altitude_m + gps.altitude_offset_mm() / kMm;
      fix.sigma_enu_m = Eigen::Vector3d(gps.sigma_east_mm(), gps.sigma_north_mm(), gps.sigma_up_mm()) / kMm;
      kf_out.gps = fix;
    }
    kf_out.odometry.distance_m = kf.odometry().distance_mm() / kMm;
    kf_out.odometry.yaw_change_rad = kf.odometry().yaw_change_urad() / kUrad;

    const v1::Observations& obs = kf.observations();
    const FieldPath observations = p.Field("observations");
    // The keypoint fields of the other format version first: an encoder of another version is
    // the likeliest cause of a mismatch.
    const std::pair<const char*, int> other_version_fields[] = {
        {residual_keypoints ? "u_eighth_px" : "u_residual_eighth_px",
         residual_keypoints ? obs.u_eighth_px_size() : obs.u_residual_eighth_px_size()},
        {residual_keypoints ? "v_eighth_px" : "v_residual_eighth_px",
         residual_keypoints ? obs.v_eighth_px_size() : obs.v_residual_eighth_px_size()}};
    for (const auto& [field, count] : other_version_fields) {
      if (count == 0) continue;
      return absl::InvalidArgumentError(absl::StrCat(observations.Field(field).ToString(), ": ", count,
                                                     " values, but format version ", in.format_version(), " sends ",
                                                     residual_keypoints ? "u/v_residual_eighth_px" : "u/v_eighth_px"));
    }
    const int num_u = residual_keypoints ? obs.u_residual_eighth_px_size() : obs.u_eighth_px_size();
    const int num_v = residual_keypoints ? obs.v_residual_eighth_px_size() : obs.v_eighth_px_size();
    if (num_u != obs.landmark_delta_size() || num_v != obs.landmark_delta_size()) {
      return absl::InvalidArgumentError(absl::StrCat(observations.ToString(), ": ", obs.landmark_delta_size(),
                                                     " landmarks but ", num_u, " u and ", num_v, " v ",
                                                     residual_keypoints ? "residuals" : "coordinates"));
    }
    const geo::Rigid3d vehicle_from_anchor = kf_out.anchor_from_vehicle.Inverse();
    Accumulator landmark_index(std::numeric_limits<uint32_t>::max());
    kf_out.observations.resize(obs.landmark_delta_size());
    for (int j = 0; j < obs.landmark_delta_size(); ++j) {
      const FieldPath observation = observations.Index(j);
      SEMEDGE_ASSIGN_OR_RETURN(int64_t index,
                               landmark_index.Add(obs.landmark_delta(j), observation.Field("landmark_index")));
      if (index < 0) {
        return absl::InvalidArgumentError(observation.Field("landmark_index").ToString() + ": negative landmark index");
      }
      kf_out.observations[j].landmark_index = static_cast<uint32_t>(index);
      if (!residual_keypoints) {
        kf_out.observations[j].keypoint_px = Eigen::Vector2d(obs.u_eighth_px(j), obs.v_eighth_px(j)) / kEighthPx;
        continue;
      }
      // Out of range is Validate()'s to report.
      std::array<int64_t, 2> predicted = {0, 0};
      if (static_cast<size_t>(index) < out->landmarks.size()) {
        predicted = PredictedKeypoint(out->calibration, vehicle_from_anchor, out->landmarks[index].position_in_anchor,
                                      KeypointStepEighths(in.format_version()));
      }
      kf_out.observations[j].keypoint_px =
          Eigen::Vector2d(static_cast<double>(predicted[0] + obs.u_residual_eighth_px(j)),
                          static_cast<double>(predicted[1] + obs.v_residual_eighth_px(j))) /
          kEighthPx;
    }

    const FieldPath contours = p.Field("contours");
    kf_out.contours.resize(kf.contours_size());
    for (int j = 0; j < kf.contours_size(); ++j) {
      const v1::Contour& c = kf.contours(j);
      Contour& c_out = kf_out.contours[j];
      const FieldPath contour = contours.Index(j);
      const FieldPath points = contour.Field("points");
      if (c.uv_delta_quarter_px_size() % 2 != 0) {
        return absl::InvalidArgumentError(absl::StrCat(points.ToString(), ": ", c.uv_delta_quarter_px_size(),
                                                       " coordinates, need an even count (u, v pairs)"));
      }
      c_out.semantic_class = c.semantic_class();
      c_out.closed = c.closed();
      c_out.start_cut = c.start_cut();
      c_out.end_cut = c.end_cut();
      c_out.points_px.resize(c.uv_delta_quarter_px_size() / 2);
      Accumulator u(kAccumulatorLimit);
      Accumulator v(kAccumulatorLimit);
      for (size_t k = 0; k < c_out.points_px.size(); ++k) {
        SEMEDGE_ASSIGN_OR_RETURN(int64_t uq, u.Add(c.uv_delta_quarter_px(2 * k), points));
        SEMEDGE_ASSIGN_OR_RETURN(int64_t vq, v.Add(c.uv_delta_quarter_px(2 * k + 1), points));
        c_out.points_px[k] = Eigen::Vector2d(static_cast<double>(uq), static_cast<double>(vq)) / kQuarterPx;
      }
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<v1::Submap> ToProto(const Submap& submap) {
  SEMEDGE_RETURN_IF_ERROR(CheckFormatVersion(submap.format_version));
  v1::Submap out;
  out.set_format_version(static_cast<v1::FormatVersion>(submap.format_version));
  out.set_submap_id(submap.submap_id);
  out.set_vehicle_id(submap.vehicle_id);
  out.set_session_id(submap.session_id);
  out.set_sequence(submap.sequence);
  SEMEDGE_RETURN_IF_ERROR(CheckDescriptorBits(submap.descriptor_bits));
  if (submap.descriptor_bits != kDescriptorBits) out.set_descriptor_bits(static_cast<uint32_t>(submap.descriptor_bits));
  const size_t descriptor_bytes = static_cast<size_t>(submap.descriptor_bits / 8);
  SEMEDGE_RETURN_IF_ERROR(EncodeCalibration(submap.calibration, out.mutable_calibration()));

  v1::AnchorPose* anchor = out.mutable_anchor();
  anchor->set_latitude_deg(submap.anchor.latitude_deg);
  anchor->set_longitude_deg(submap.anchor.longitude_deg);
  anchor->set_altitude_m(submap.anchor.altitude_m);
  anchor->set_stamp_ns(submap.anchor.stamp_ns);
  int32_t rx, ry, rz;
  SEMEDGE_RETURN_IF_ERROR(
      EncodeRotationVector(submap.anchor.enu_from_anchor, "anchor.enu_from_anchor", &rx, &ry, &rz));
  anchor->set_enu_from_anchor_rx_urad(rx);
  anchor->set_enu_from_anchor_ry_urad(ry);
  anchor->set_enu_from_anchor_rz_urad(rz);

  // Landmarks first: format version 2 predicts the keypoints from their decoded positions.
  std::vector<Eigen::Vector3d> landmarks;
  landmarks.reserve(submap.landmarks.size());
  int64_t previous[3] = {0, 0, 0};
  for (size_t i = 0; i < submap.landmarks.size(); ++i) {
    const Landmark& lm = submap.landmarks[i];
    const std::string p = absl::StrCat("landmarks[", i, "].position_in_anchor");
    v1::Landmark* lm_out = out.add_landmarks();
    int64_t q[3];
    for (int axis = 0; axis < 3; ++axis) {
      SEMEDGE_ASSIGN_OR_RETURN(q[axis], QuantizeS32(lm.position_in_anchor[axis], kMm, p));
    }
    SEMEDGE_ASSIGN_OR_RETURN(int32_t dx, Delta(q[0], previous[0], p));
    SEMEDGE_ASSIGN_OR_RETURN(int32_t dy, Delta(q[1], previous[1], p));
    SEMEDGE_ASSIGN_OR_RETURN(int32_t dz, Delta(q[2], previous[2], p));
    lm_out->set_position_delta_x_mm(dx);
    lm_out->set_position_delta_y_mm(dy);
    lm_out->set_position_delta_z_mm(dz);
    std::copy(q, q + 3, previous);
    landmarks.emplace_back(static_cast<double>(q[0]) / kMm, static_cast<double>(q[1]) / kMm,
                           static_cast<double>(q[2]) / kMm);
    SEMEDGE_RETURN_IF_ERROR(CheckDescriptorTail(submap, i));
    lm_out->set_orb_descriptor(lm.descriptor.data(), descriptor_bytes);
  }
  SEMEDGE_RETURN_IF_ERROR(EncodeKeyframes(submap, landmarks, &out));
  if (submap.format_version >= kFirstStreamVersion) SEMEDGE_RETURN_IF_ERROR(PackStreams(&out));
  return out;
}

absl::StatusOr<Submap> FromProto(const v1::Submap& message, const CodecOptions& options) {
  // The version says how to read the rest.
  SEMEDGE_RETURN_IF_ERROR(CheckFormatVersion(message.format_version()));
  // Format version 3 is version 2 with the keyframes and landmarks in streams: unpacked, it
  // reads as version 2 does.
  v1::Submap unpacked;
  const bool streams = message.format_version() >= kFirstStreamVersion;
  if (streams) {
    unpacked.CopyFrom(message);
    SEMEDGE_RETURN_IF_ERROR(UnpackStreams(options, &unpacked));
  } else {
    const std::pair<const char*, size_t> stream_fields[] = {
        {"keyframe_stream", message.keyframe_stream().size()},
        {"contour_stream", message.contour_stream().size()},
        {"landmark_stream", message.landmark_stream().size()},
        {"landmark_descriptors", message.landmark_descriptors().size()}};
    for (const auto& [field, bytes] : stream_fields) {
      if (bytes == 0) continue;
      return absl::InvalidArgumentError(absl::StrCat(field, ": ", bytes, " bytes, but format version ",
                                                     message.format_version(), " sends keyframes and landmarks as messages"));
    }
  }
  const v1::Submap& in = streams ? unpacked : message;
  Submap out;
  out.format_version = in.format_version();
  out.submap_id = in.submap_id();
  out.vehicle_id = in.vehicle_id();
  out.session_id = in.session_id();
  out.sequence = in.sequence();
  SEMEDGE_ASSIGN_OR_RETURN(out.descriptor_bits, DescriptorBitsOf(in));
  const size_t descriptor_bytes = static_cast<size_t>(out.descriptor_bits / 8);
  out.calibration = DecodeCalibration(in.calibration());
  const v1::AnchorPose& anchor = in.anchor();
  out.anchor.latitude_deg = anchor.latitude_deg();
  out.anchor.longitude_deg = anchor.longitude_deg();
  out.anchor.altitude_m = anchor.altitude_m();
  out.anchor.stamp_ns = anchor.stamp_ns();
  out.anchor.enu_from_anchor = DecodeRotationVector(
      anchor.enu_from_anchor_rx_urad(), anchor.enu_from_anchor_ry_urad(), anchor.enu_from_anchor_rz_urad());
  if (anchor.stamp_ns() < 0 || anchor.stamp_ns() > (int64_t{1} << 62)) {
    return absl::InvalidArgumentError(absl::StrCat("anchor.stamp_ns: ", anchor.stamp_ns(),
                                                   " is outside [0, 2^62]"));
  }

  Accumulator position[3] = {Accumulator(kAccumulatorLimit), Accumulator(kAccumulatorLimit),
                             Accumulator(kAccumulatorLimit)};
  const FieldPath landmarks("landmarks");
  out.landmarks.resize(in.landmarks_size());
  for (int i = 0; i < in.landmarks_size(); ++i) {
    const v1::Landmark& lm = in.landmarks(i);
    const FieldPath p = landmarks.Index(i);
    const int64_t delta[3] = {lm.position_delta_x_mm(), lm.position_delta_y_mm(),
                              lm.position_delta_z_mm()};
    for (int axis = 0; axis < 3; ++axis) {
      SEMEDGE_ASSIGN_OR_RETURN(int64_t value, position[axis].Add(delta[axis], p.Field("position_delta_mm")));
      out.landmarks[i].position_in_anchor[axis] = static_cast<double>(value) / kMm;
    }
    if (lm.orb_descriptor().size() != descriptor_bytes) {
      return absl::InvalidArgumentError(absl::StrCat(p.Field("orb_descriptor").ToString(), ": ", lm.orb_descriptor().size(),
                                                     " bytes, need ", descriptor_bytes));
    }
    std::copy(lm.orb_descriptor().begin(), lm.orb_descriptor().end(), out.landmarks[i].descriptor.begin());
  }
  SEMEDGE_RETURN_IF_ERROR(DecodeKeyframes(in, &out));
  return out;
}

absl::StatusOr<std::string> Compress(std::string_view raw, int level) {
  std::string compressed(ZSTD_compressBound(raw.size()), '\0');
  const size_t size = ZSTD_compress(compressed.data(), compressed.size(), raw.data(), raw.size(), level);
  if (ZSTD_isError(size)) {
    return absl::InternalError(absl::StrCat("zstd: ", ZSTD_getErrorName(size)));
  }
  compressed.resize(size);
  return compressed;
}

absl::StatusOr<std::string> Decompress(std::string_view compressed, size_t max_bytes) {
  ZSTD_DStream* stream = ZSTD_createDStream();
  if (stream == nullptr) return absl::ResourceExhaustedError("zstd: cannot create a stream");
  std::string raw;
  ZSTD_inBuffer input{compressed.data(), compressed.size(), 0};
  size_t last = 1;
  while (true) {
    if (raw.size() == max_bytes) {
      ZSTD_freeDStream(stream);
      return absl::InvalidArgumentError(
          absl::StrCat("blob: decompresses to more than ", max_bytes, " bytes"));
    }
    const size_t offset = raw.size();
    raw.resize(std::min(max_bytes, offset + std::max<size_t>(ZSTD_DStreamOutSize(), offset)));
    ZSTD_outBuffer output{raw.data() + offset, raw.size() - offset, 0};
    last = ZSTD_decompressStream(stream, &output, &input);
    raw.resize(offset + output.pos);
    if (ZSTD_isError(last)) {
      ZSTD_freeDStream(stream);
      return absl::InvalidArgumentError(absl::StrCat("blob: not valid zstd (", ZSTD_getErrorName(last), ")"));
    }
    if (last == 0 && input.pos == input.size) break;
    if (input.pos == input.size && output.pos < output.size) {
      ZSTD_freeDStream(stream);
      return absl::InvalidArgumentError("blob: zstd frame is truncated");
    }
  }
  ZSTD_freeDStream(stream);
  return raw;
}

absl::StatusOr<std::string> EncodeCompressed(const Submap& submap, const CodecOptions& options) {
  SEMEDGE_ASSIGN_OR_RETURN(v1::Submap message, ToProto(submap));
  std::string raw;
  if (!message.SerializeToString(&raw)) return absl::InternalError("submap: serialization failed");
  return Compress(raw, options.zstd_level);
}

namespace {

// Counts the keyframes, landmarks and contours of a serialized Submap on the wire (nothing is
// parsed into memory) and refuses counts above the options' limits.
absl::Status CheckWireCounts(std::string_view raw, const CodecOptions& options) {
  using google::protobuf::internal::WireFormatLite;
  constexpr char kNotASubmap[] = "blob: not a serialized semedge.v1.Submap";
  google::protobuf::io::CodedInputStream input(reinterpret_cast<const uint8_t*>(raw.data()),
                                               static_cast<int>(raw.size()));
  size_t keyframes = 0;
  size_t landmarks = 0;
  size_t contours = 0;
  auto is_message = [](uint32_t tag) {
    return WireFormatLite::GetTagWireType(tag) == WireFormatLite::WIRETYPE_LENGTH_DELIMITED;
  };
  while (const uint32_t tag = input.ReadTag()) {
    const int field = WireFormatLite::GetTagFieldNumber(tag);
    if (field == v1::Submap::kKeyframesFieldNumber && is_message(tag)) {
      ++keyframes;
      uint32_t length = 0;
      if (!input.ReadVarint32(&length)) return absl::InvalidArgumentError(kNotASubmap);
      const auto limit = input.PushLimit(static_cast<int>(length));
      while (const uint32_t inner = input.ReadTag()) {
        if (WireFormatLite::GetTagFieldNumber(inner) == v1::Keyframe::kContoursFieldNumber && is_message(inner)) {
          ++contours;
        }
        if (!WireFormatLite::SkipField(&input, inner)) return absl::InvalidArgumentError(kNotASubmap);
      }
      if (!input.ConsumedEntireMessage()) return absl::InvalidArgumentError(kNotASubmap);
      input.PopLimit(limit);
      continue;
    }
    if (field == v1::Submap::kLandmarksFieldNumber && is_message(tag)) ++landmarks;
    if (!WireFormatLite::SkipField(&input, tag)) return absl::InvalidArgumentError(kNotASubmap);
  }
  if (!input.ConsumedEntireMessage() || input.CurrentPosition() != static_cast<int>(raw.size())) {
    return absl::InvalidArgumentError(kNotASubmap);
  }
  if (keyframes > options.max_keyframes) {
    return absl::InvalidArgumentError(
        absl::StrCat("keyframes: ", keyframes, " keyframes, at most ", options.max_keyframes));
  }
  if (landmarks > options.max_landmarks) {
    return absl::InvalidArgumentError(
        absl::StrCat("landmarks: ", landmarks, " landmarks, at most ", options.max_landmarks));
  }
  if (contours > options.max_contours) {
    return absl::InvalidArgumentError(
        absl::StrCat("keyframes[].contours: ", contours, " contours in all, at most ", options.max_contours));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<v1::Submap> DecompressToProto(std::string_view compressed, const CodecOptions& options) {
  SEMEDGE_ASSIGN_OR_RETURN(std::string raw, Decompress(compressed, options.max_decompressed_bytes));
  SEMEDGE_RETURN_IF_ERROR(CheckWireCounts(raw, options));
  v1::Submap message;
  if (!message.ParseFromString(raw)) {
    return absl::InvalidArgumentError("blob: not a serialized semedge.v1.Submap");
  }
  return message;
}

absl::StatusOr<Submap> DecodeCompressed(std::string_view compressed, const CodecOptions& options) {
  SEMEDGE_ASSIGN_OR_RETURN(std::string raw, Decompress(compressed, options.max_decompressed_bytes));
  SEMEDGE_RETURN_IF_ERROR(CheckWireCounts(raw, options));
  // An arena makes parsing the many small messages (contours, landmarks) cheap.
  google::protobuf::Arena arena;
  v1::Submap* message = google::protobuf::Arena::CreateMessage<v1::Submap>(&arena);
  if (!message->ParseFromString(raw)) {
    return absl::InvalidArgumentError("blob: not a serialized semedge.v1.Submap");
  }
  return FromProto(*message, options);
}

}  // namespace semedge::submap
