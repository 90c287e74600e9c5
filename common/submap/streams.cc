#include "common/submap/streams.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "absl/strings/str_cat.h"
#include "common/geo/rigid3.h"
#include "common/submap/field_path.h"
#include "common/submap/range_coder.h"
#include "common/submap/validate.h"
#include "common/util/status_macros.h"

namespace semedge::submap {
namespace {

constexpr int64_t kInt32Min = std::numeric_limits<int32_t>::min();
constexpr int64_t kInt32Max = std::numeric_limits<int32_t>::max();
constexpr int64_t kUint32Max = std::numeric_limits<uint32_t>::max();

// A field of the wire message as the streams see it: its name (for errors) and the range of
// its type.
struct Field {
  const char* name;
  int64_t lo;
  int64_t hi;
};

// The values of a keyframe that are sent as their change from the previous keyframe, in the
// order of the grammar. The stamp step is a uint64 on the wire; the streams take up to 2^32 - 1
// microseconds (71 minutes).
constexpr std::array<Field, 9> kKeyframeFields = {{
    {"stamp_delta_us", 0, kUint32Max},
    {"position_delta_x_mm", kInt32Min, kInt32Max},
    {"position_delta_y_mm", kInt32Min, kInt32Max},
    {"position_delta_z_mm", kInt32Min, kInt32Max},
    {"rotation_delta_rx_urad", kInt32Min, kInt32Max},
    {"rotation_delta_ry_urad", kInt32Min, kInt32Max},
    {"rotation_delta_rz_urad", kInt32Min, kInt32Max},
    {"odometry.distance_mm", 0, kUint32Max},
    {"odometry.yaw_change_urad", kInt32Min, kInt32Max},
}};
using KeyframeValues = std::array<int64_t, kKeyframeFields.size()>;

// Those of a GPS fix, sent as their change from the previous fix.
constexpr std::array<Field, 6> kGpsFields = {{
    {"gps.latitude_offset_e7deg", kInt32Min, kInt32Max},
    {"gps.longitude_offset_e7deg", kInt32Min, kInt32Max},
    {"gps.altitude_offset_mm", kInt32Min, kInt32Max},
    {"gps.sigma_east_mm", 0, kUint32Max},
    {"gps.sigma_north_mm", 0, kUint32Max},
    {"gps.sigma_up_mm", 0, kUint32Max},
}};
using GpsValues = std::array<int64_t, kGpsFields.size()>;

KeyframeValues ValuesOf(const v1::Keyframe& kf) {
  return {static_cast<int64_t>(kf.stamp_delta_us()),
          kf.position_delta_x_mm(),
          kf.position_delta_y_mm(),
          kf.position_delta_z_mm(),
          kf.rotation_delta_rx_urad(),
          kf.rotation_delta_ry_urad(),
          kf.rotation_delta_rz_urad(),
          kf.odometry().distance_mm(),
          kf.odometry().yaw_change_urad()};
}

void SetValues(const KeyframeValues& values, v1::Keyframe* kf) {
  kf->set_stamp_delta_us(static_cast<uint64_t>(values[0]));
  kf->set_position_delta_x_mm(static_cast<int32_t>(values[1]));
  kf->set_position_delta_y_mm(static_cast<int32_t>(values[2]));
  kf->set_position_delta_z_mm(static_cast<int32_t>(values[3]));
  kf->set_rotation_delta_rx_urad(static_cast<int32_t>(values[4]));
  kf->set_rotation_delta_ry_urad(static_cast<int32_t>(values[5]));
  kf->set_rotation_delta_rz_urad(static_cast<int32_t>(values[6]));
  kf->mutable_odometry()->set_distance_mm(static_cast<uint32_t>(values[7]));
  kf->mutable_odometry()->set_yaw_change_urad(static_cast<int32_t>(values[8]));
}

GpsValues ValuesOf(const v1::GpsFix& gps) {
  return {gps.latitude_offset_e7deg(), gps.longitude_offset_e7deg(), gps.altitude_offset_mm(),
          gps.sigma_east_mm(),         gps.sigma_north_mm(),         gps.sigma_up_mm()};
}

void SetValues(const GpsValues& values, v1::GpsFix* gps) {
  gps->set_latitude_offset_e7deg(static_cast<int32_t>(values[0]));
  gps->set_longitude_offset_e7deg(static_cast<int32_t>(values[1]));
  gps->set_altitude_offset_mm(static_cast<int32_t>(values[2]));
  gps->set_sigma_east_mm(static_cast<uint32_t>(values[3]));
  gps->set_sigma_north_mm(static_cast<uint32_t>(values[4]));
  gps->set_sigma_up_mm(static_cast<uint32_t>(values[5]));
}

// Indices into KeyframeValues.
constexpr size_t kStamp = 0;
constexpr size_t kPosition = 1;  // x, y, z
constexpr size_t kRotation = 4;  // rx, ry, rz
constexpr size_t kDistance = 7;
constexpr size_t kYawChange = 8;

// x rounded, NaN as 0, limited to [-limit, limit].
int64_t RoundWithin(double x, int64_t limit) {
  const double bound = static_cast<double>(limit);
  if (!(x == x)) return 0;
  return std::llround(std::clamp(x, -bound, bound));
}

// Format version 5's predictions (streams.h, kFirstPredictedKeyframeVersion), from the values
// decoded so far: the encoder and the decoder each keep one and feed it the same integers.
class KeyframePredictor {
 public:
  KeyframePredictor(const v1::AnchorPose& anchor, int64_t rotation_step_urad)
      : rotation_step_(rotation_step_urad),
        enu_from_anchor_(geo::QuaternionFromRotationVector(
                             Eigen::Vector3d(anchor.enu_from_anchor_rx_urad(), anchor.enu_from_anchor_ry_urad(),
                                             anchor.enu_from_anchor_rz_urad()) *
                             1e-6)
                             .toRotationMatrix()) {
    // A sphere of the WGS84 equatorial radius: only a prediction, so any fixed scale will do.
    metres_per_lat_unit_ = 6378137.0 * M_PI / 180.0 * 1e-7;
    metres_per_lon_unit_ =
        metres_per_lat_unit_ * std::max(std::cos(std::clamp(anchor.latitude_deg(), -90.0, 90.0) * M_PI / 180.0), 1e-3);
    if (!(metres_per_lon_unit_ > 0.0)) metres_per_lon_unit_ = metres_per_lat_unit_ * 1e-3;
  }

  // The position step (mm, anchor frame) and the rotation vector (urad, whole steps) that the
  // keyframe's odometry predicts from the previous keyframe.
  void Predict(int64_t distance_mm, int64_t yaw_change_urad, std::array<int64_t, 3>* position_step,
               std::array<int64_t, 3>* rotation) const {
    if (!have_previous_) {
      *position_step = {0, 0, 0};
      *rotation = {0, 0, 0};
      return;
    }
    const double distance_m = static_cast<double>(distance_mm) * 1e-3;
    const double yaw_rad = static_cast<double>(yaw_change_urad) * 1e-6;
    double scale = 1.0;
    double climb = 0.0;
    if (have_previous_step_ && previous_distance_m_ > 0.1) {
      scale = std::min(previous_step_.norm() / previous_distance_m_, 4.0);
      climb = std::clamp(previous_step_.z() / previous_distance_m_, -1.0, 1.0);
    }
    const Eigen::Vector3d step_in_vehicle(scale * distance_m * std::cos(0.5 * yaw_rad),
                                          scale * distance_m * std::sin(0.5 * yaw_rad), climb * distance_m);
    const Eigen::Vector3d step_mm = anchor_from_previous_ * step_in_vehicle * 1e3;
    const Eigen::Matrix3d turned = anchor_from_previous_ * Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ());
    const Eigen::Vector3d rotation_urad = geo::RotationVectorFromQuaternion(Eigen::Quaterniond(turned)) * 1e6;
    const double step = static_cast<double>(rotation_step_);
    for (int axis = 0; axis < 3; ++axis) {
      (*position_step)[axis] = RoundWithin(step_mm[axis], kInt32Max);
      (*rotation)[axis] = RoundWithin(rotation_urad[axis] / step, kInt32Max / rotation_step_) * rotation_step_;
    }
  }

  // The keyframe as decoded: its position (mm) and rotation vector (urad) in the anchor frame.
  void Accept(const std::array<int64_t, 3>& position, const std::array<int64_t, 3>& rotation, int64_t distance_mm) {
    const Eigen::Vector3d position_m = Eigen::Vector3d(position[0], position[1], position[2]) * 1e-3;
    if (have_previous_) {
      previous_step_ = anchor_from_previous_.transpose() * (position_m - position_m_);
      previous_distance_m_ = static_cast<double>(distance_mm) * 1e-3;
      have_previous_step_ = true;
    }
    position_m_ = position_m;
    anchor_from_previous_ =
        geo::QuaternionFromRotationVector(Eigen::Vector3d(rotation[0], rotation[1], rotation[2]) * 1e-6)
            .toRotationMatrix();
    have_previous_ = true;
  }

  // The change of the GPS offsets (latitude, longitude in 1e-7 degrees, altitude in mm) since
  // the previous fix (or since the anchor) that the last accepted keyframe's motion predicts.
  std::array<int64_t, 3> FixChange() const {
    const Eigen::Vector3d enu = enu_from_anchor_ * (position_m_ - position_at_fix_m_);
    return {RoundWithin(enu.y() / metres_per_lat_unit_, kInt32Max),
            RoundWithin(enu.x() / metres_per_lon_unit_, kInt32Max), RoundWithin(enu.z() * 1e3, kInt32Max)};
  }
  void AcceptFix() { position_at_fix_m_ = position_m_; }

 private:
  int64_t rotation_step_;
  Eigen::Matrix3d enu_from_anchor_;
  double metres_per_lat_unit_ = 0.0;
  double metres_per_lon_unit_ = 0.0;
  bool have_previous_ = false;
  bool have_previous_step_ = false;
  Eigen::Vector3d position_m_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d anchor_from_previous_ = Eigen::Matrix3d::Identity();
  // The previous keyframe's step in the frame of the keyframe before it, and its odometry.
  Eigen::Vector3d previous_step_ = Eigen::Vector3d::Zero();
  double previous_distance_m_ = 0.0;
  Eigen::Vector3d position_at_fix_m_ = Eigen::Vector3d::Zero();
};

// What a fix's values are coded against: the previous fix's, the offsets moved by
// `change` (KeyframePredictor::FixChange), each kept within an int32 so that a value's
// difference from it fits the integer code.
GpsValues PredictedFix(const GpsValues& previous, const std::array<int64_t, 3>& change) {
  GpsValues base = previous;
  for (size_t v = 0; v < change.size(); ++v) base[v] = std::clamp(previous[v] + change[v], kInt32Min, kInt32Max);
  return base;
}

// One model per kind of value, as the grammar names them.
struct KeyframeModels {
  IntegerModel keyframes;
  std::array<IntegerModel, kKeyframeFields.size()> values;
  BitModel has_gps;
  std::array<IntegerModel, kGpsFields.size()> gps;
  IntegerModel observations;
  IntegerModel landmark_delta;
  IntegerModel u_residual;
  IntegerModel v_residual;
};

// A contour's header, as every version of the contour stream sends it: per keyframe the number
// of contours, per contour its class, the bits closed, start_cut and end_cut, and the number
// of its points.
struct ContourHeaderModels {
  IntegerModel contours;
  IntegerModel semantic_class;
  BitModel closed;
  BitModel start_cut;
  BitModel end_cut;
  IntegerModel points;
};

// Version 3's points: version 2's steps as they are.
struct ContourPointModelsV3 {
  IntegerModel first_u;
  IntegerModel first_v;
  IntegerModel delta_u;
  IntegerModel delta_v;
};

// Format version 4's contours. A contour's points are coded in half pixels as positions, not
// as version 2's steps: a cut end (start_cut, end_cut) says where it lies, on the image's left,
// right or bottom edge or on the row where the extractor starts its contours, so that only its
// other coordinate is sent; a first point elsewhere goes as its change from the previous
// contour's last point, the outlines of one marking cut apart starting where the other ended;
// each further step as its larger component (its sign against the previous step's along the
// same axis), then the smaller one as its difference from the value the previous step's
// direction gives it.
constexpr int64_t kQuarterPxPerUnit = ContourStepQuarters(kFirstHalfPixelContourVersion);
// Coordinates beyond this many units (2^27 half pixels) are no image's; the bound keeps every
// sum, product and step of the code within 64 bits and a step within an int32 of quarter pixels.
constexpr int64_t kMaxContourUnits = int64_t{1} << 27;

enum CutEdge : int64_t { kElsewhere = 0, kLeftEdge = 1, kRightEdge = 2, kBottomEdge = 3, kFirstRow = 4 };

// The image's edges in units (the outermost pixel centres, where the extractor cuts), and the
// row where the contours begin: the row most of the cut ends that lay on no edge shared so
// far (a majority vote that the decoder repeats).
class ContourEdges {
 public:
  explicit ContourEdges(const v1::CameraCalibration& calibration)
      : right_u_((4 * static_cast<int64_t>(calibration.width_px()) - 2) / kQuarterPxPerUnit),
        bottom_v_((4 * static_cast<int64_t>(calibration.height_px()) - 2) / kQuarterPxPerUnit) {}

  CutEdge EdgeOf(int64_t u, int64_t v) const {
    if (u == kLeftU) return kLeftEdge;
    if (u == right_u_) return kRightEdge;
    if (v == bottom_v_) return kBottomEdge;
    if (votes_ > 0 && v == first_row_v_) return kFirstRow;
    return kElsewhere;
  }

  // The coordinate an edge fixes (u for left and right, v for the others).
  int64_t FixedCoordinate(CutEdge edge) const {
    switch (edge) {
      case kLeftEdge: return kLeftU;
      case kRightEdge: return right_u_;
      case kBottomEdge: return bottom_v_;
      default: return first_row_v_;
    }
  }

  // Counts a cut end that lay on no image edge.
  void Vote(CutEdge edge, int64_t v) {
    if (edge != kElsewhere && edge != kFirstRow) return;
    if (votes_ == 0) first_row_v_ = v;
    votes_ += v == first_row_v_ ? 1 : -1;
  }

 private:
  static constexpr int64_t kLeftU = 2 / kQuarterPxPerUnit;
  int64_t right_u_;
  int64_t bottom_v_;
  int64_t first_row_v_ = 0;
  int64_t votes_ = 0;
};

bool FixesU(CutEdge edge) { return edge == kLeftEdge || edge == kRightEdge; }

// The smaller component of a step whose larger one is `major`, as the previous step's
// direction (its components along the same axes) gives it: rounded, and no larger than
// `major` in magnitude, as the smaller component is.
int64_t PredictedMinor(int64_t major, int64_t previous_major, int64_t previous_minor) {
  if (previous_major == 0) return 0;
  // |major| and |previous_minor| are at most 2^28 (steps between coordinates within 2^27): the
  // product fits.
  const int64_t numerator = major * previous_minor;
  const int64_t denominator = previous_major < 0 ? -previous_major : previous_major;
  const int64_t signed_numerator = previous_major < 0 ? -numerator : numerator;
  const int64_t half = denominator / 2;
  const int64_t rounded = signed_numerator >= 0 ? (signed_numerator + half) / denominator
                                                : -((-signed_numerator + half) / denominator);
  const int64_t limit = major < 0 ? -major : major;
  return std::clamp(rounded, -limit, limit);
}

struct ContourPointModelsV4 {
  // Per end (start, end): the CutEdge of a cut end, and its coordinate along the edge.
  std::array<IntegerModel, 2> edge;
  std::array<IntegerModel, 2> along_edge;
  IntegerModel first_u;
  IntegerModel first_v;
  IntegerModel first_step_u;
  IntegerModel first_step_v;
  BitModel same_axis;
  IntegerModel major;
  IntegerModel minor;
};

struct LandmarkModels {
  std::array<IntegerModel, 3> position_delta;
};

// Reads one stream and words its errors: "<stream> (<where>): <what>".
class StreamReader {
 public:
  StreamReader(const char* name, std::string_view bytes) : name_(name), bytes_(bytes.size()), decoder_(bytes) {}

  RangeDecoder* decoder() { return &decoder_; }

  // The next integer plus `base`, which must lie in [lo, hi] (a change from `base`, or with
  // base 0 a value as it is).
  absl::StatusOr<int64_t> Read(IntegerModel* model, int64_t lo, int64_t hi, const FieldPath& where,
                               int64_t base = 0) {
    // A change is at most 2^32 - 1 in magnitude and `base` is a field's value: no overflow.
    const int64_t value = base + model->Decode(&decoder_);
    if (decoder_.truncated()) return Error(where, "truncated");
    if (value < lo || value > hi) return Error(where, absl::StrCat(value, " is outside [", lo, ", ", hi, "]"));
    return value;
  }

  // A count, at most `limit` (named by `limit_name` in the error).
  absl::StatusOr<int64_t> ReadCount(IntegerModel* model, size_t limit, const char* limit_name,
                                    const FieldPath& where) {
    const int64_t count = model->Decode(&decoder_);
    if (decoder_.truncated()) return Error(where, "truncated");
    if (static_cast<uint64_t>(count) > std::min<uint64_t>(limit, kUint32Max)) {
      return Error(where, absl::StrCat(count, ", more than ", limit_name, " (", limit, ")"));
    }
    return count;
  }

  absl::Status Error(const FieldPath& where, const std::string& what) const {
    return absl::InvalidArgumentError(absl::StrCat(name_, " (", where.ToString(), "): ", what));
  }

  // At the end: every byte read, none missing.
  absl::Status Finish(const std::string& what_it_held) const {
    if (decoder_.truncated()) return absl::InvalidArgumentError(absl::StrCat(name_, ": truncated"));
    if (decoder_.corrupt()) return absl::InvalidArgumentError(absl::StrCat(name_, ": not a range-coded stream"));
    if (!decoder_.Done()) {
      return absl::InvalidArgumentError(absl::StrCat(name_, ": ", bytes_, " bytes, more than ", what_it_held, " take"));
    }
    return absl::OkStatus();
  }

 private:
  const char* name_;
  size_t bytes_;
  RangeDecoder decoder_;
};

std::string KeyframePath(int i) { return absl::StrCat("keyframes[", i, "]"); }

const FieldPath kKeyframes("keyframes");

absl::Status PackKeyframes(const v1::Submap& message, std::string* keyframe_stream) {
  RangeEncoder keyframe_encoder;
  KeyframeModels km;
  const int32_t keypoint_step = KeypointStepEighths(message.format_version());
  km.keyframes.Encode(message.keyframes_size(), &keyframe_encoder);
  const bool predicted = message.format_version() >= kFirstPredictedKeyframeVersion;
  const int64_t rotation_step = KeyframeRotationStepUrad(message.format_version());
  KeyframePredictor predictor(message.anchor(), rotation_step);
  std::array<int64_t, 3> position{};  // the keyframe's, in the anchor frame
  std::array<int64_t, 3> rotation{};
  KeyframeValues previous{};
  GpsValues previous_gps{};
  for (int i = 0; i < message.keyframes_size(); ++i) {
    const v1::Keyframe& kf = message.keyframes(i);
    if (kf.stamp_delta_us() > static_cast<uint64_t>(kUint32Max)) {
      return absl::InvalidArgumentError(absl::StrCat(KeyframePath(i), ".stamp_ns: ", kf.stamp_delta_us(),
                                                     " us after the previous keyframe, format version ",
                                                     message.format_version(), " takes at most ",
                                                     kUint32Max));
    }
    const KeyframeValues values = ValuesOf(kf);
    if (!predicted) {
      for (size_t v = 0; v < values.size(); ++v) km.values[v].Encode(values[v] - previous[v], &keyframe_encoder);
    } else {
      for (size_t v : {kStamp, kDistance, kYawChange}) km.values[v].Encode(values[v] - previous[v], &keyframe_encoder);
      std::array<int64_t, 3> step_prediction;
      std::array<int64_t, 3> rotation_prediction;
      predictor.Predict(values[kDistance], values[kYawChange], &step_prediction, &rotation_prediction);
      for (size_t axis = 0; axis < 3; ++axis) {
        km.values[kPosition + axis].Encode(values[kPosition + axis] - step_prediction[axis], &keyframe_encoder);
        position[axis] += values[kPosition + axis];
      }
      for (size_t axis = 0; axis < 3; ++axis) {
        rotation[axis] += values[kRotation + axis];
        if (rotation[axis] % rotation_step != 0 || rotation[axis] < kInt32Min || rotation[axis] > kInt32Max) {
          return absl::InvalidArgumentError(absl::StrCat(KeyframePath(i), ".", kKeyframeFields[kRotation + axis].name,
                                                         ": the rotation comes to ", rotation[axis],
                                                         " urad, format version ", message.format_version(),
                                                         " sends whole steps of ", rotation_step,
                                                         " within an int32"));
        }
        km.values[kRotation + axis].Encode((rotation[axis] - rotation_prediction[axis]) / rotation_step,
                                           &keyframe_encoder);
      }
      predictor.Accept(position, rotation, values[kDistance]);
    }
    previous = values;
    keyframe_encoder.EncodeBit(kf.has_gps() ? 1 : 0, &km.has_gps);
    if (kf.has_gps()) {
      const GpsValues gps = ValuesOf(kf.gps());
      const GpsValues base = PredictedFix(previous_gps, predicted ? predictor.FixChange() : std::array<int64_t, 3>{});
      for (size_t v = 0; v < gps.size(); ++v) km.gps[v].Encode(gps[v] - base[v], &keyframe_encoder);
      previous_gps = gps;
      predictor.AcceptFix();
    }
    const v1::Observations& obs = kf.observations();
    if (obs.u_eighth_px_size() > 0 || obs.v_eighth_px_size() > 0 ||
        obs.u_residual_eighth_px_size() != obs.landmark_delta_size() ||
        obs.v_residual_eighth_px_size() != obs.landmark_delta_size()) {
      return absl::InvalidArgumentError(
          absl::StrCat(KeyframePath(i), ".observations: format version ", message.format_version(),
                       " packs one residual pair per landmark"));
    }
    km.observations.Encode(obs.landmark_delta_size(), &keyframe_encoder);
    for (int j = 0; j < obs.landmark_delta_size(); ++j) {
      km.landmark_delta.Encode(obs.landmark_delta(j), &keyframe_encoder);
      const int32_t residual[2] = {obs.u_residual_eighth_px(j), obs.v_residual_eighth_px(j)};
      for (int axis = 0; axis < 2; ++axis) {
        if (residual[axis] % keypoint_step != 0) {
          return absl::InvalidArgumentError(absl::StrCat(KeyframePath(i), ".observations.", axis == 0 ? "u" : "v",
                                                         "_residual_eighth_px[", j, "]: ", residual[axis],
                                                         ", format version ", message.format_version(),
                                                         " sends quarter pixels"));
        }
        (axis == 0 ? km.u_residual : km.v_residual).Encode(residual[axis] / keypoint_step, &keyframe_encoder);
      }
    }
  }
  *keyframe_stream = keyframe_encoder.Finish();
  return absl::OkStatus();
}

// The contours' points as positions in units, from version 2's quarter-pixel steps.
absl::Status UnitsOf(const v1::Contour& contour, const std::string& path, std::vector<std::array<int64_t, 2>>* points) {
  points->clear();
  int64_t quarter[2] = {0, 0};
  for (int k = 0; k + 1 < contour.uv_delta_quarter_px_size(); k += 2) {
    std::array<int64_t, 2> point;
    for (int axis = 0; axis < 2; ++axis) {
      quarter[axis] += contour.uv_delta_quarter_px(k + axis);
      if (quarter[axis] % kQuarterPxPerUnit != 0) {
        return absl::InvalidArgumentError(absl::StrCat(path, "[", k / 2, "]: ", quarter[axis],
                                                       " quarter px, format version 4 sends half pixels"));
      }
      point[axis] = quarter[axis] / kQuarterPxPerUnit;
      if (point[axis] < -kMaxContourUnits || point[axis] > kMaxContourUnits) {
        return absl::InvalidArgumentError(absl::StrCat(path, "[", k / 2, "]: ", quarter[axis],
                                                       " quarter px, format version 4 takes at most ",
                                                       kMaxContourUnits * kQuarterPxPerUnit, " either way"));
      }
    }
    points->push_back(point);
  }
  return absl::OkStatus();
}

// A contour stream: the contours' headers, and their points as `write_points(contour, path,
// encoder)` codes them (`path` names the points for errors).
template <typename WritePoints>
absl::Status PackContourStream(const v1::Submap& message, WritePoints write_points, std::string* contour_stream) {
  RangeEncoder encoder;
  ContourHeaderModels header;
  for (int i = 0; i < message.keyframes_size(); ++i) {
    const v1::Keyframe& kf = message.keyframes(i);
    header.contours.Encode(kf.contours_size(), &encoder);
    for (int j = 0; j < kf.contours_size(); ++j) {
      const v1::Contour& c = kf.contours(j);
      const std::string path = absl::StrCat(KeyframePath(i), ".contours[", j, "].points");
      if (c.uv_delta_quarter_px_size() % 2 != 0) {
        return absl::InvalidArgumentError(absl::StrCat(path, ": an odd number of coordinates"));
      }
      header.semantic_class.Encode(c.semantic_class(), &encoder);
      encoder.EncodeBit(c.closed() ? 1 : 0, &header.closed);
      encoder.EncodeBit(c.start_cut() ? 1 : 0, &header.start_cut);
      encoder.EncodeBit(c.end_cut() ? 1 : 0, &header.end_cut);
      header.points.Encode(c.uv_delta_quarter_px_size() / 2, &encoder);
      SEMEDGE_RETURN_IF_ERROR(write_points(c, path, &encoder));
    }
  }
  *contour_stream = encoder.Finish();
  return absl::OkStatus();
}

absl::Status PackContoursV3(const v1::Submap& message, std::string* contour_stream) {
  ContourPointModelsV3 pm;
  return PackContourStream(
      message,
      [&pm](const v1::Contour& c, const std::string&, RangeEncoder* encoder) {
        for (int k = 0; k < c.uv_delta_quarter_px_size(); k += 2) {
          (k == 0 ? pm.first_u : pm.delta_u).Encode(c.uv_delta_quarter_px(k), encoder);
          (k == 0 ? pm.first_v : pm.delta_v).Encode(c.uv_delta_quarter_px(k + 1), encoder);
        }
        return absl::OkStatus();
      },
      contour_stream);
}

// Version 4's points (ContourPointModelsV4 says how it codes them).
absl::Status PackContoursV4(const v1::Submap& message, std::string* contour_stream) {
  ContourPointModelsV4 pm;
  ContourEdges edges(message.calibration());
  std::array<int64_t, 2> last{0, 0};
  std::vector<std::array<int64_t, 2>> points;
  const auto write_points = [&](const v1::Contour& c, const std::string& path, RangeEncoder* encoder) {
    SEMEDGE_RETURN_IF_ERROR(UnitsOf(c, path, &points));
    const size_t n = points.size();
    for (size_t k = 0; k < n; ++k) {
      const auto [u, v] = points[k];
      const bool cut_end = k == 0 ? c.start_cut() : (k == n - 1 && c.end_cut());
      const int end = k == 0 ? 0 : 1;
      const std::array<int64_t, 2>& from = k == 0 ? last : points[k - 1];
      const int64_t du = u - from[0];
      const int64_t dv = v - from[1];
      if (cut_end) {
        const CutEdge edge = edges.EdgeOf(u, v);
        pm.edge[end].Encode(edge, encoder);
        edges.Vote(edge, v);
        if (edge != kElsewhere) {
          pm.along_edge[end].Encode(FixesU(edge) ? dv : du, encoder);
          continue;
        }
      }
      if (k <= 1) {
        (k == 0 ? pm.first_u : pm.first_step_u).Encode(du, encoder);
        (k == 0 ? pm.first_v : pm.first_step_v).Encode(dv, encoder);
        continue;
      }
      const int64_t pu = from[0] - points[k - 2][0];
      const int64_t pv = from[1] - points[k - 2][1];
      const bool u_major = std::abs(du) >= std::abs(dv);
      encoder->EncodeBit(u_major == (std::abs(pu) >= std::abs(pv)) ? 1 : 0, &pm.same_axis);
      const int64_t major = u_major ? du : dv;
      const int64_t previous_major = u_major ? pu : pv;
      pm.major.Encode(previous_major < 0 ? -major : major, encoder);
      pm.minor.Encode((u_major ? dv : du) - PredictedMinor(major, previous_major, u_major ? pv : pu), encoder);
    }
    if (n > 0) last = points[n - 1];
    return absl::OkStatus();
  };
  return PackContourStream(message, write_points, contour_stream);
}

absl::Status UnpackKeyframes(const CodecOptions& options, v1::Submap* message) {
  StreamReader keyframes_in("keyframe_stream", message->keyframe_stream());
  KeyframeModels km;
  const int64_t keypoint_step = KeypointStepEighths(message->format_version());
  SEMEDGE_ASSIGN_OR_RETURN(const int64_t num_keyframes,
                           keyframes_in.ReadCount(&km.keyframes, options.max_keyframes, "max_keyframes", kKeyframes));
  const bool predicted = message->format_version() >= kFirstPredictedKeyframeVersion;
  const int64_t rotation_step = KeyframeRotationStepUrad(message->format_version());
  KeyframePredictor predictor(message->anchor(), rotation_step);
  std::array<int64_t, 3> position{};
  std::array<int64_t, 3> rotation{};
  KeyframeValues previous{};
  GpsValues previous_gps{};
  size_t total_observations = 0;
  for (int i = 0; i < num_keyframes; ++i) {
    v1::Keyframe* kf = message->add_keyframes();
    const FieldPath where = kKeyframes.Index(static_cast<size_t>(i));
    KeyframeValues values;
    const auto read_value = [&](size_t v, int64_t base) -> absl::Status {
      const Field& field = kKeyframeFields[v];
      SEMEDGE_ASSIGN_OR_RETURN(values[v],
                               keyframes_in.Read(&km.values[v], field.lo, field.hi, where.Field(field.name), base));
      return absl::OkStatus();
    };
    if (!predicted) {
      for (size_t v = 0; v < values.size(); ++v) SEMEDGE_RETURN_IF_ERROR(read_value(v, previous[v]));
    } else {
      for (size_t v : {kStamp, kDistance, kYawChange}) SEMEDGE_RETURN_IF_ERROR(read_value(v, previous[v]));
      std::array<int64_t, 3> step_prediction;
      std::array<int64_t, 3> rotation_prediction;
      predictor.Predict(values[kDistance], values[kYawChange], &step_prediction, &rotation_prediction);
      for (size_t axis = 0; axis < 3; ++axis) {
        SEMEDGE_RETURN_IF_ERROR(read_value(kPosition + axis, step_prediction[axis]));
        position[axis] += values[kPosition + axis];
      }
      for (size_t axis = 0; axis < 3; ++axis) {
        const FieldPath field = where.Field(kKeyframeFields[kRotation + axis].name);
        // The change between two int32 values, in steps.
        const int64_t max_steps = (kInt32Max - kInt32Min) / rotation_step;
        SEMEDGE_ASSIGN_OR_RETURN(const int64_t steps,
                                 keyframes_in.Read(&km.values[kRotation + axis], -max_steps, max_steps, field));
        const int64_t value = rotation_prediction[axis] + steps * rotation_step;
        const int64_t delta = value - rotation[axis];
        if (value < kInt32Min || value > kInt32Max || delta < kInt32Min || delta > kInt32Max) {
          return keyframes_in.Error(field, absl::StrCat("the rotation comes to ", value, " urad, a step of ", delta,
                                                        ": beyond an int32"));
        }
        values[kRotation + axis] = delta;
        rotation[axis] = value;
      }
      predictor.Accept(position, rotation, values[kDistance]);
    }
    SetValues(values, kf);
    previous = values;
    if (keyframes_in.decoder()->DecodeBit(&km.has_gps) == 1) {
      GpsValues gps;
      const GpsValues base = PredictedFix(previous_gps, predicted ? predictor.FixChange() : std::array<int64_t, 3>{});
      for (size_t v = 0; v < gps.size(); ++v) {
        const Field& field = kGpsFields[v];
        SEMEDGE_ASSIGN_OR_RETURN(gps[v], keyframes_in.Read(&km.gps[v], field.lo, field.hi,
                                                           where.Field(field.name), base[v]));
      }
      SetValues(gps, kf->mutable_gps());
      previous_gps = gps;
      predictor.AcceptFix();
    }
    const FieldPath observations = where.Field("observations");
    const bool per_keyframe = options.max_observations_per_keyframe <= options.max_observations - total_observations;
    SEMEDGE_ASSIGN_OR_RETURN(
        const int64_t num_observations,
        keyframes_in.ReadCount(&km.observations,
                               per_keyframe ? options.max_observations_per_keyframe
                                            : options.max_observations - total_observations,
                               per_keyframe ? "max_observations_per_keyframe" : "what max_observations leaves",
                               observations));
    total_observations += static_cast<size_t>(num_observations);
    if (num_observations == 0) continue;
    v1::Observations* obs = kf->mutable_observations();
    obs->mutable_landmark_delta()->Reserve(static_cast<int>(num_observations));
    obs->mutable_u_residual_eighth_px()->Reserve(static_cast<int>(num_observations));
    obs->mutable_v_residual_eighth_px()->Reserve(static_cast<int>(num_observations));
    for (int j = 0; j < num_observations; ++j) {
      const FieldPath o = observations.Index(static_cast<size_t>(j));
      SEMEDGE_ASSIGN_OR_RETURN(const int64_t delta,
                               keyframes_in.Read(&km.landmark_delta, kInt32Min, kInt32Max, o.Field("landmark_delta")));
      SEMEDGE_ASSIGN_OR_RETURN(const int64_t u, keyframes_in.Read(&km.u_residual, kInt32Min / keypoint_step,
                                                                  kInt32Max / keypoint_step,
                                                                  o.Field("u_residual_eighth_px")));
      SEMEDGE_ASSIGN_OR_RETURN(const int64_t v, keyframes_in.Read(&km.v_residual, kInt32Min / keypoint_step,
                                                                  kInt32Max / keypoint_step,
                                                                  o.Field("v_residual_eighth_px")));
      obs->add_landmark_delta(static_cast<int32_t>(delta));
      obs->add_u_residual_eighth_px(static_cast<int32_t>(u * keypoint_step));
      obs->add_v_residual_eighth_px(static_cast<int32_t>(v * keypoint_step));
    }
  }
  return keyframes_in.Finish(absl::StrCat(num_keyframes, " keyframes"));
}

// Reads a contour stream: the contours' headers here, the points of each by
// `read_points(reader, num_points, contour path, contour)`.
template <typename ReadPoints>
absl::Status UnpackContourStream(const CodecOptions& options, v1::Submap* message, ReadPoints read_points) {
  StreamReader in("contour_stream", message->contour_stream());
  ContourHeaderModels header;
  size_t total_contours = 0;
  size_t total_points = 0;
  for (int i = 0; i < message->keyframes_size(); ++i) {
    const FieldPath where = kKeyframes.Index(static_cast<size_t>(i));
    const FieldPath contours = where.Field("contours");
    SEMEDGE_ASSIGN_OR_RETURN(const int64_t num_contours,
                             in.ReadCount(&header.contours, options.max_contours - total_contours,
                                          "what max_contours leaves", contours));
    total_contours += static_cast<size_t>(num_contours);
    v1::Keyframe* kf = message->mutable_keyframes(i);
    for (int j = 0; j < num_contours; ++j) {
      v1::Contour* c = kf->add_contours();
      const FieldPath contour = contours.Index(static_cast<size_t>(j));
      SEMEDGE_ASSIGN_OR_RETURN(const int64_t semantic_class,
                               in.Read(&header.semantic_class, kInt32Min, kInt32Max, contour.Field("semantic_class")));
      // Unknown classes are Validate()'s to report.
      c->set_semantic_class(static_cast<v1::SemanticClass>(semantic_class));
      c->set_closed(in.decoder()->DecodeBit(&header.closed) == 1);
      c->set_start_cut(in.decoder()->DecodeBit(&header.start_cut) == 1);
      c->set_end_cut(in.decoder()->DecodeBit(&header.end_cut) == 1);
      const bool per_contour = options.max_points_per_contour <= options.max_contour_points - total_points;
      SEMEDGE_ASSIGN_OR_RETURN(
          const int64_t num_points,
          in.ReadCount(&header.points,
                       per_contour ? options.max_points_per_contour : options.max_contour_points - total_points,
                       per_contour ? "max_points_per_contour" : "what max_contour_points leaves",
                       contour.Field("points")));
      total_points += static_cast<size_t>(num_points);
      c->mutable_uv_delta_quarter_px()->Reserve(static_cast<int>(2 * num_points));
      SEMEDGE_RETURN_IF_ERROR(read_points(&in, static_cast<size_t>(num_points), contour, c));
    }
  }
  return in.Finish(absl::StrCat("the contours of ", message->keyframes_size(), " keyframes"));
}

absl::Status UnpackContoursV3(const CodecOptions& options, v1::Submap* message) {
  ContourPointModelsV3 pm;
  const auto read_points = [&pm](StreamReader* in, size_t n, const FieldPath& contour, v1::Contour* c) {
    const FieldPath coordinates = contour.Field("uv_delta_quarter_px");
    for (size_t k = 0; k < n; ++k) {
      const FieldPath point = coordinates.Index(2 * k);
      SEMEDGE_ASSIGN_OR_RETURN(const int64_t u,
                               in->Read(k == 0 ? &pm.first_u : &pm.delta_u, kInt32Min, kInt32Max, point));
      SEMEDGE_ASSIGN_OR_RETURN(const int64_t v,
                               in->Read(k == 0 ? &pm.first_v : &pm.delta_v, kInt32Min, kInt32Max, point));
      c->add_uv_delta_quarter_px(static_cast<int32_t>(u));
      c->add_uv_delta_quarter_px(static_cast<int32_t>(v));
    }
    return absl::OkStatus();
  };
  return UnpackContourStream(options, message, read_points);
}

absl::Status UnpackContoursV4(const CodecOptions& options, v1::Submap* message) {
  ContourPointModelsV4 pm;
  ContourEdges edges(message->calibration());
  std::array<int64_t, 2> last{0, 0};
  std::vector<std::array<int64_t, 2>> points;
  constexpr int64_t kMaxStep = 2 * kMaxContourUnits;
  const auto read_points = [&](StreamReader* in, size_t n, const FieldPath& contour, v1::Contour* c) -> absl::Status {
    points.resize(n);
    const FieldPath coordinates = contour.Field("uv_delta_quarter_px");
    for (size_t k = 0; k < n; ++k) {
      const FieldPath point = coordinates.Index(2 * k);
      const bool cut_end = k == 0 ? c->start_cut() : (k == n - 1 && c->end_cut());
      const int end = k == 0 ? 0 : 1;
      const std::array<int64_t, 2> from = k == 0 ? last : points[k - 1];
      int64_t du = 0;
      int64_t dv = 0;
      CutEdge edge = kElsewhere;
      if (cut_end) {
        SEMEDGE_ASSIGN_OR_RETURN(const int64_t coded,
                                 in->Read(&pm.edge[end], kElsewhere, kFirstRow, point.Field("edge")));
        edge = static_cast<CutEdge>(coded);
      }
      if (edge != kElsewhere) {
        SEMEDGE_ASSIGN_OR_RETURN(const int64_t along, in->Read(&pm.along_edge[end], -kMaxStep, kMaxStep, point));
        const int64_t fixed = edges.FixedCoordinate(edge);
        du = FixesU(edge) ? fixed - from[0] : along;
        dv = FixesU(edge) ? along : fixed - from[1];
      } else if (k <= 1) {
        SEMEDGE_ASSIGN_OR_RETURN(du, in->Read(k == 0 ? &pm.first_u : &pm.first_step_u, -kMaxStep, kMaxStep, point));
        SEMEDGE_ASSIGN_OR_RETURN(dv, in->Read(k == 0 ? &pm.first_v : &pm.first_step_v, -kMaxStep, kMaxStep, point));
      } else {
        const int64_t pu = from[0] - points[k - 2][0];
        const int64_t pv = from[1] - points[k - 2][1];
        const bool same_axis = in->decoder()->DecodeBit(&pm.same_axis) == 1;
        const bool u_major = same_axis == (std::abs(pu) >= std::abs(pv));
        const int64_t previous_major = u_major ? pu : pv;
        SEMEDGE_ASSIGN_OR_RETURN(const int64_t coded_major, in->Read(&pm.major, -kMaxStep, kMaxStep, point));
        const int64_t major = previous_major < 0 ? -coded_major : coded_major;
        // The smaller component and its prediction are each at most |major|: the residual, twice.
        SEMEDGE_ASSIGN_OR_RETURN(const int64_t residual, in->Read(&pm.minor, -2 * kMaxStep, 2 * kMaxStep, point));
        const int64_t minor = residual + PredictedMinor(major, previous_major, u_major ? pv : pu);
        du = u_major ? major : minor;
        dv = u_major ? minor : major;
      }
      points[k] = {from[0] + du, from[1] + dv};
      for (const int64_t coordinate : points[k]) {
        if (coordinate < -kMaxContourUnits || coordinate > kMaxContourUnits) {
          return in->Error(point, absl::StrCat(coordinate * kQuarterPxPerUnit, " quarter px, beyond ",
                                               kMaxContourUnits * kQuarterPxPerUnit, " either way"));
        }
      }
      if (cut_end) edges.Vote(edge, points[k][1]);
    }
    std::array<int64_t, 2> previous{0, 0};
    for (const std::array<int64_t, 2>& p : points) {
      for (int axis = 0; axis < 2; ++axis) {
        c->add_uv_delta_quarter_px(static_cast<int32_t>((p[axis] - previous[axis]) * kQuarterPxPerUnit));
      }
      previous = p;
    }
    if (n > 0) last = points[n - 1];
    return absl::OkStatus();
  };
  return UnpackContourStream(options, message, read_points);
}

}  // namespace

absl::Status PackStreams(v1::Submap* message) {
  std::string keyframe_stream;
  std::string contour_stream;
  SEMEDGE_RETURN_IF_ERROR(PackKeyframes(*message, &keyframe_stream));
  SEMEDGE_RETURN_IF_ERROR(message->format_version() >= kFirstHalfPixelContourVersion
                              ? PackContoursV4(*message, &contour_stream)
                              : PackContoursV3(*message, &contour_stream));

  RangeEncoder landmark_encoder;
  LandmarkModels lm;
  SEMEDGE_ASSIGN_OR_RETURN(const int bits, DescriptorBitsOf(*message));
  const size_t descriptor_bytes = static_cast<size_t>(bits / 8);
  std::string descriptors;
  descriptors.reserve(static_cast<size_t>(message->landmarks_size()) * descriptor_bytes);
  for (int i = 0; i < message->landmarks_size(); ++i) {
    const v1::Landmark& landmark = message->landmarks(i);
    if (landmark.orb_descriptor().size() != descriptor_bytes) {
      return absl::InvalidArgumentError(absl::StrCat("landmarks[", i, "].orb_descriptor: ",
                                                     landmark.orb_descriptor().size(), " bytes, need ",
                                                     descriptor_bytes));
    }
    lm.position_delta[0].Encode(landmark.position_delta_x_mm(), &landmark_encoder);
    lm.position_delta[1].Encode(landmark.position_delta_y_mm(), &landmark_encoder);
    lm.position_delta[2].Encode(landmark.position_delta_z_mm(), &landmark_encoder);
    descriptors += landmark.orb_descriptor();
  }
  message->clear_keyframes();
  message->clear_landmarks();
  message->set_keyframe_stream(std::move(keyframe_stream));
  message->set_contour_stream(std::move(contour_stream));
  message->set_landmark_stream(landmark_encoder.Finish());
  message->set_landmark_descriptors(std::move(descriptors));
  return absl::OkStatus();
}

absl::Status UnpackStreams(const CodecOptions& options, v1::Submap* message) {
  if (message->keyframes_size() > 0 || message->landmarks_size() > 0) {
    const bool keyframes = message->keyframes_size() > 0;
    return absl::InvalidArgumentError(absl::StrCat(keyframes ? "keyframes" : "landmarks", ": format version ",
                                                   message->format_version(), " sends them in ",
                                                   keyframes ? "keyframe_stream" : "landmark_stream"));
  }
  SEMEDGE_ASSIGN_OR_RETURN(const int bits, DescriptorBitsOf(*message));
  const size_t descriptor_bytes = static_cast<size_t>(bits / 8);
  const std::string& descriptors = message->landmark_descriptors();
  if (descriptors.size() % descriptor_bytes != 0) {
    return absl::InvalidArgumentError(absl::StrCat("landmark_descriptors: ", descriptors.size(),
                                                   " bytes, not a multiple of ", descriptor_bytes));
  }
  const size_t num_landmarks = descriptors.size() / descriptor_bytes;
  if (num_landmarks > options.max_landmarks) {
    return absl::InvalidArgumentError(absl::StrCat("landmark_descriptors: ", num_landmarks,
                                                   " landmarks, more than max_landmarks (", options.max_landmarks, ")"));
  }
  StreamReader landmarks_in("landmark_stream", message->landmark_stream());
  const FieldPath landmarks("landmarks");
  LandmarkModels lm;
  message->mutable_landmarks()->Reserve(static_cast<int>(num_landmarks));
  for (size_t i = 0; i < num_landmarks; ++i) {
    int64_t delta[3];
    for (int axis = 0; axis < 3; ++axis) {
      static constexpr const char* kAxes[] = {"position_delta_x_mm", "position_delta_y_mm", "position_delta_z_mm"};
      SEMEDGE_ASSIGN_OR_RETURN(delta[axis], landmarks_in.Read(&lm.position_delta[axis], kInt32Min, kInt32Max,
                                                              landmarks.Index(i).Field(kAxes[axis])));
    }
    v1::Landmark* landmark = message->add_landmarks();
    landmark->set_position_delta_x_mm(static_cast<int32_t>(delta[0]));
    landmark->set_position_delta_y_mm(static_cast<int32_t>(delta[1]));
    landmark->set_position_delta_z_mm(static_cast<int32_t>(delta[2]));
    landmark->set_orb_descriptor(descriptors.substr(i * descriptor_bytes, descriptor_bytes));
  }
  SEMEDGE_RETURN_IF_ERROR(landmarks_in.Finish(absl::StrCat("the positions of ", num_landmarks, " landmarks")));
  SEMEDGE_RETURN_IF_ERROR(UnpackKeyframes(options, message));
  SEMEDGE_RETURN_IF_ERROR(message->format_version() >= kFirstHalfPixelContourVersion
                              ? UnpackContoursV4(options, message)
                              : UnpackContoursV3(options, message));
  message->clear_keyframe_stream();
  message->clear_contour_stream();
  message->clear_landmark_stream();
  message->clear_landmark_descriptors();
  return absl::OkStatus();
}

}  // namespace semedge::submap
