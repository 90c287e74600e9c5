#include "clients/vehicle_sim/app/recorder.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <numeric>
#include <optional>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "clients/vehicle_sim/world/geojson.h"
#include "common/geo/local_frame.h"
#include "common/submap/codec.h"
#include "common/submap/streams.h"
#include "common/submap/validate.h"
#include "common/util/status_macros.h"

namespace semedge::vehicle_sim {
namespace {

namespace fs = std::filesystem;

// What the vehicle has at one keyframe, and the truth behind it.
struct KeyframeRecord {
  // Uploaded as a keyframe; the others are frames the frontend tracks and optimizes only.
  bool uploaded = false;
  FrameTruth truth;
  submap::Odometry odometry;  // since the previous keyframe
  Eigen::Vector3d gps_in_world = Eigen::Vector3d::Zero();
  std::vector<submap::Contour> contours;
  std::vector<LandmarkSighting> sightings;
};

struct SessionResult {
  std::string session_id;
  std::string vehicle_id;
  double length_m = 0.0;
  std::vector<std::string> submap_ids;
  int keyframes = 0;
  int tracked_frames = 0;
  std::string truth_csv;
  RecordSummary parts;  // bytes, stage times and the largest errors of this session
  double error_sum_m = 0.0;
  int error_count = 0;
  // Over 100 m: the end point's error in the vehicle frame of the aligned start (forward,
  // left, up).
  std::vector<Eigen::Vector3d> errors_100m_m;
  std::vector<double> drifts;
  // Odometry calibration: estimated and true (true distance = scale * measured).
  double odometry_scale = 1.0;
  double yaw_rate_bias_radps = 0.0;
  double true_odometry_scale = 1.0;
  double true_yaw_rate_bias_radps = 0.0;
  // Keyframe pairs whose ground motion set the odometer's scale (0: none did).
  int ground_scale_pairs = 0;
  // The body's pitch against the road (nose up), rad: as the frontend holds it, and true.
  double body_pitch_rad = 0.0;
  double true_body_pitch_rad = 0.0;
};

// The camera against the road under a body pitched nose up by `body_pitch_rad` about the
// vehicle's origin on the road: what the ground registration projects with. The camera ahead
// of the origin rises with the nose (1.5 mm per mrad at 1.5 m, 0.1 % of its height).
submap::CameraCalibration RoadCalibration(const submap::CameraCalibration& calibration, double body_pitch_rad) {
  submap::CameraCalibration road = calibration;
  const geo::Rigid3d body_from_road(Eigen::Quaterniond(Eigen::AngleAxisd(body_pitch_rad, Eigen::Vector3d::UnitY())),
                                    Eigen::Vector3d::Zero());
  road.camera_from_vehicle = calibration.camera_from_vehicle * body_from_road;
  road.camera_height_m += road.camera_from_vehicle.Inverse().translation.z() -
                          calibration.camera_from_vehicle.Inverse().translation.z();
  return road;
}

using Clock = std::chrono::steady_clock;
double SecondsSince(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }

// Position error of the last pose after aligning the first, in the first vehicle frame.
Eigen::Vector3d EndPointErrorAfterAligningFirst(const std::vector<geo::Rigid3d>& estimated,
                                                const std::vector<geo::Rigid3d>& truth) {
  const geo::Rigid3d first_estimated_inverse = estimated.front().Inverse();
  const geo::Rigid3d first_truth_inverse = truth.front().Inverse();
  return (first_estimated_inverse * estimated.back()).translation - (first_truth_inverse * truth.back()).translation;
}

// Bitwise majority of the noisy descriptors of one landmark: what a tracker keeps as the
// landmark's descriptor.
submap::Descriptor MajorityDescriptor(const std::vector<const submap::Descriptor*>& descriptors) {
  submap::Descriptor result{};
  for (int byte = 0; byte < submap::kDescriptorBytes; ++byte) {
    for (int bit = 0; bit < 8; ++bit) {
      int votes = 0;
      for (const submap::Descriptor* d : descriptors) votes += ((*d)[byte] >> bit) & 1;
      if (2 * votes > static_cast<int>(descriptors.size())) result[byte] |= static_cast<uint8_t>(1 << bit);
    }
  }
  return result;
}

// The bytes of a submap by part, as its format version (3 or later) sends it. The range-coded
// streams are what zstd cannot shrink, and the cost of each value in them does not depend on
// the others: the keyframe stream is split by packing it again without the observations, then
// also without GPS and odometry. What is left (ids, calibration, anchor, framing) counts as
// poses.
absl::Status AddPartSizes(const submap::Submap& submap, uint64_t compressed_bytes, RecordSummary* parts) {
  if (submap.format_version < 3) return absl::InvalidArgumentError("bytes by part: format version 3 or later");
  SEMEDGE_ASSIGN_OR_RETURN(v1::Submap message, submap::ToProto(submap));
  // The values that the streams send, as version 2's fields.
  SEMEDGE_RETURN_IF_ERROR(submap::UnpackStreams(submap::CodecOptions(), &message));
  parts->num_landmarks += message.landmarks_size();
  for (const v1::Keyframe& kf : message.keyframes()) {
    parts->num_observations += kf.observations().landmark_delta_size();
    parts->num_contours += kf.contours_size();
    // The points sent (those that quantize alike once).
    for (const v1::Contour& c : kf.contours()) parts->num_contour_points += c.uv_delta_quarter_px_size() / 2;
  }
  const auto keyframe_stream_bytes = [](v1::Submap m, uint64_t* contours, uint64_t* landmarks) -> absl::StatusOr<uint64_t> {
    SEMEDGE_RETURN_IF_ERROR(submap::PackStreams(&m));
    if (contours != nullptr) *contours = m.contour_stream().size();
    if (landmarks != nullptr) *landmarks = m.landmark_stream().size() + m.landmark_descriptors().size();
    return m.keyframe_stream().size();
  };
  uint64_t contours = 0, landmarks = 0;
  SEMEDGE_ASSIGN_OR_RETURN(const uint64_t all, keyframe_stream_bytes(message, &contours, &landmarks));
  for (v1::Keyframe& kf : *message.mutable_keyframes()) kf.clear_observations();
  SEMEDGE_ASSIGN_OR_RETURN(const uint64_t without_observations, keyframe_stream_bytes(message, nullptr, nullptr));
  for (v1::Keyframe& kf : *message.mutable_keyframes()) {
    kf.clear_gps();
    kf.clear_odometry();
  }
  SEMEDGE_ASSIGN_OR_RETURN(const uint64_t poses, keyframe_stream_bytes(message, nullptr, nullptr));
  const uint64_t observations = all - std::min(all, without_observations);
  const uint64_t gps_odometry = without_observations - std::min(without_observations, poses);
  parts->bytes_contours += contours;
  parts->bytes_landmarks += landmarks;
  parts->bytes_observations += observations;
  parts->bytes_gps_odometry += gps_odometry;
  parts->bytes_poses += compressed_bytes - std::min(compressed_bytes, contours + landmarks + observations + gps_odometry);
  return absl::OkStatus();
}

}  // namespace

int FlatGroundRow(const submap::CameraCalibration& calibration, double range_m) {
  if (!(range_m > 0)) return 0;
  const Eigen::Vector3d ahead_in_camera = calibration.camera_from_vehicle * Eigen::Vector3d(range_m, 0.0, 0.0);
  if (ahead_in_camera.z() <= 0) return 0;
  const double v = calibration.fy_px * ahead_in_camera.y() / ahead_in_camera.z() + calibration.cy_px;
  return std::clamp(static_cast<int>(std::floor(v)), 0, calibration.height_px - 1);
}

int ContourExtractionRow(const Recorder::Options& options) {
  const int range_row = FlatGroundRow(options.calibration, options.contour_range_m);
  const int ground_row = FlatGroundRow(options.calibration, options.ground_contour_range_m);
  return std::max(options.contours.first_row_px, std::min(range_row, ground_row));
}

namespace {

class SessionRecorder {
 public:
  SessionRecorder(const Recorder::Options& options, const World& world, const std::string& dir)
      : options_(options), world_(world), dir_(dir) {}

  absl::StatusOr<SessionResult> Record(int index) const {
    SessionResult result;
    const uint64_t session_seed = options_.seed * 1'000'003 + static_cast<uint64_t>(index);
    std::mt19937_64 rng(session_seed);
    result.session_id = absl::StrCat("s", options_.seed, "-", index);
    const int fleet = options_.fleet_size > 0 ? options_.fleet_size : options_.sessions;
    result.vehicle_id = absl::StrCat("sim-", options_.seed, "-", index % fleet);

    DriveSimulator::Options drive_options = options_.drive;
    drive_options.length_m = options_.km_per_session * 1000.0;
    // Sessions happen at different times: a day apart.
    drive_options.start_stamp_ns += int64_t{index} * 86'400 * 1'000'000'000;
    Clock::time_point stage_start = Clock::now();
    absl::StatusOr<Drive> drive = DriveSimulator(drive_options).Simulate(world_, rng);
    if (!drive.ok()) return drive.status();
    result.parts.drive_seconds += SecondsSince(stage_start);
    result.length_m = drive->length_m;
    result.true_body_pitch_rad = drive->body_pitch_rad;

    GpsModel gps(options_.gps, rng());
    OdometryModel odometry(options_.odometry, rng());
    // The label images draw their noise from a generator of their own, so that how many
    // draws an image takes (with its rings' vertices) leaves the landmarks' noise as it is.
    std::mt19937_64 render_rng(rng());
    absl::StatusOr<LabelRenderer> renderer = LabelRenderer::Create(world_, options_.calibration, options_.renderer);
    if (!renderer.ok()) return renderer.status();
    absl::StatusOr<LandmarkObserver> observer =
        LandmarkObserver::Create(world_, options_.calibration, options_.landmarks);
    if (!observer.ok()) return observer.status();
    ContourExtractor::Options contour_options = options_.contours;
    // Extracted to the farther of the two ranges; uploaded from upload_row on.
    const int range_row = FlatGroundRow(options_.calibration, options_.contour_range_m);
    const int upload_row = std::max(contour_options.first_row_px, range_row);
    contour_options.first_row_px = ContourExtractionRow(options_);
    absl::StatusOr<ContourExtractor> extractor = ContourExtractor::Create(contour_options);
    if (!extractor.ok()) return extractor.status();
    const geo::Rigid3d vehicle_from_camera = options_.calibration.camera_from_vehicle.Inverse();

    // Tracked frames and, among them, keyframes: chosen by the odometry the vehicle measures.
    std::vector<KeyframeRecord> keyframes;
    submap::Odometry since_keyframe;
    submap::Odometry since_upload;
    for (size_t i = 0; i < drive->frames.size(); ++i) {
      const FrameTruth& frame = drive->frames[i];
      if (i > 0) {
        const FrameTruth& previous = drive->frames[i - 1];
        const double dt_s = (frame.stamp_ns - previous.stamp_ns) * 1e-9;
        const double distance_m = (frame.enu_from_vehicle.translation - previous.enu_from_vehicle.translation).norm();
        const Eigen::Vector3d x0 = previous.enu_from_vehicle.rotation * Eigen::Vector3d::UnitX();
        const Eigen::Vector3d x1 = frame.enu_from_vehicle.rotation * Eigen::Vector3d::UnitX();
        const double yaw_change = std::remainder(std::atan2(x1.y(), x1.x()) - std::atan2(x0.y(), x0.x()), 2 * M_PI);
        const submap::Odometry step = odometry.Measure(distance_m, yaw_change, dt_s);
        since_keyframe.distance_m += step.distance_m;
        since_keyframe.yaw_change_rad += step.yaw_change_rad;
      }
      const bool first = keyframes.empty();
      if (!first && since_keyframe.distance_m < tracking_spacing_m() &&
          std::abs(since_keyframe.yaw_change_rad) < options_.keyframe_turn_rad) {
        continue;
      }
      KeyframeRecord record;
      record.truth = frame;
      record.odometry = first ? submap::Odometry() : since_keyframe;
      since_upload.distance_m += record.odometry.distance_m;
      since_upload.yaw_change_rad += record.odometry.yaw_change_rad;
      since_keyframe = submap::Odometry();
      record.gps_in_world = gps.Measure(frame.enu_from_vehicle.translation, frame.stamp_ns);
      const geo::Rigid3d enu_from_camera = frame.enu_from_vehicle * vehicle_from_camera;
      stage_start = Clock::now();
      record.sightings = observer->Observe(enu_from_camera, frame.other_cars, rng).sightings;
      result.parts.landmark_seconds += SecondsSince(stage_start);
      record.uploaded = first || since_upload.distance_m >= options_.keyframe_spacing_m - 1e-9 ||
                        std::abs(since_upload.yaw_change_rad) >= options_.keyframe_turn_rad;
      if (!record.uploaded) {
        keyframes.push_back(std::move(record));
        continue;
      }
      since_upload = submap::Odometry();
      ++result.keyframes;
      stage_start = Clock::now();
      const LabelImage labels = renderer->Render(enu_from_camera, frame.other_cars, render_rng);
      result.parts.render_seconds += SecondsSince(stage_start);
      stage_start = Clock::now();
      absl::StatusOr<ContourSet> contours = extractor->Extract(labels.labels);
      if (!contours.ok()) return contours.status();
      record.contours = std::move(contours->contours);
      result.parts.contour_seconds += SecondsSince(stage_start);
      keyframes.push_back(std::move(record));
    }
    result.tracked_frames = static_cast<int>(keyframes.size());
    if (options_.calibrate_odometry) {
      stage_start = Clock::now();
      if (absl::Status calibrated = CalibrateOdometry(&keyframes, &result); !calibrated.ok()) return calibrated;
      result.parts.frontend_seconds += SecondsSince(stage_start);
    }
    // What the ground registration saw beyond the upload range stays on the vehicle.
    if (upload_row > contour_options.first_row_px) {
      stage_start = Clock::now();
      for (KeyframeRecord& record : keyframes) {
        record.contours = KeepBelowRow(record.contours, upload_row, contour_options.min_open_length_px);
      }
      result.parts.contour_seconds += SecondsSince(stage_start);
    }
    result.true_odometry_scale = 1.0 / odometry.scale();
    result.true_yaw_rate_bias_radps = odometry.yaw_rate_bias_radps();

    // Submaps of about submap_length_m by odometry.
    std::vector<std::pair<size_t, size_t>> ranges;
    double length_m = 0.0;
    size_t begin = 0;
    for (size_t i = 1; i < keyframes.size(); ++i) {
      length_m += keyframes[i].odometry.distance_m;
      // A submap begins at a keyframe: its anchor.
      if (length_m >= options_.submap_length_m && keyframes[i].uploaded) {
        ranges.emplace_back(begin, i);
        begin = i;
        length_m = 0.0;
      }
    }
    size_t uploaded_left = 0;
    for (size_t i = begin; i < keyframes.size(); ++i) uploaded_left += keyframes[i].uploaded ? 1 : 0;
    if (uploaded_left >= 3) ranges.emplace_back(begin, keyframes.size());

    const fs::path vehicle_dir = fs::path(dir_) / "submaps" / result.vehicle_id;
    fs::create_directories(vehicle_dir);
    result.truth_csv = "submap_id,keyframe_index,stamp_ns,x_m,y_m,z_m,qw,qx,qy,qz\n";
    for (size_t s = 0; s < ranges.size(); ++s) {
      absl::Status status = RecordSubmap(keyframes, ranges[s].first, ranges[s].second, static_cast<uint32_t>(s),
                                         vehicle_dir, &result);
      if (!status.ok()) return status;
    }
    return result;
  }

 private:
  geo::Wgs84 ToWgs84(const Eigen::Vector3d& point_in_world) const {
    const GeodeticPoint p = world_.frame().ToGeodetic(point_in_world);
    return geo::Wgs84{p.latitude_deg, p.longitude_deg, p.altitude_m};
  }

  // The frontend's input for keyframes [begin, end): GPS in the `local` frame, initial
  // poses by dead reckoning from the heading of the GPS track.
  std::vector<KeyframeInput> EstimatorInputs(const std::vector<KeyframeRecord>& all,
                                             size_t begin,
                                             size_t end,
                                             const geo::LocalFrame& local,
                                             bool with_observations) const {
    std::vector<KeyframeInput> inputs;
    const size_t ahead = std::min(end - 1, begin + 20);
    const Eigen::Vector3d d = local.ToEnu(ToWgs84(all[ahead].gps_in_world)) - local.ToEnu(ToWgs84(all[begin].gps_in_world));
    const double yaw = ahead > begin ? std::atan2(d.y(), d.x()) : 0.0;
    geo::Rigid3d dead_reckoning(Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ())),
                                local.ToEnu(ToWgs84(all[begin].gps_in_world)));
    for (size_t i = begin; i < end; ++i) {
      const KeyframeRecord& record = all[i];
      KeyframeInput input;
      input.stamp_ns = record.truth.stamp_ns;
      input.odometry = i == begin ? submap::Odometry() : record.odometry;
      if (i > begin) {
        const double half_yaw = 0.5 * input.odometry.yaw_change_rad;
        const geo::Rigid3d step(
            Eigen::Quaterniond(Eigen::AngleAxisd(input.odometry.yaw_change_rad, Eigen::Vector3d::UnitZ())),
            Eigen::Vector3d(std::cos(half_yaw), std::sin(half_yaw), 0.0) * input.odometry.distance_m);
        dead_reckoning = dead_reckoning * step;
      }
      input.enu_from_vehicle = dead_reckoning;
      input.gps = EnuGpsFix{local.ToEnu(ToWgs84(record.gps_in_world)), gps_sigma_};
      if (with_observations) {
        for (const LandmarkSighting& sighting : record.sightings) {
          input.observations.push_back({TrackId(sighting.landmark.value), sighting.keypoint_px});
        }
      }
      inputs.push_back(std::move(input));
    }
    return inputs;
  }

  // Wheel-odometry calibration over the whole drive, as a vehicle keeps it: a pose graph of
  // odometry and GPS over all keyframes gives the odometer scale and yaw-rate bias (GPS
  // bias wanders too slowly to be told from them within one submap, not over kilometres),
  // and the keyframes' odometry is corrected with them.
  //
  // With Options::estimate_body_pitch, first the body's pitch against the road: a bundle
  // adjustment over all tracked frames with the pitch free (unless it fails: then level).
  // With Options::ground_scale, the odometer's scale comes next from the ground: the
  // markings of consecutive keyframes registered on the road plane under the pitched body
  // (GroundMotion) measure the distance between them in metres, and the GPS pose graph then
  // starts from that scale with a prior of its standard error (at least
  // Options::min_ground_scale_sigma).
  absl::Status CalibrateOdometry(std::vector<KeyframeRecord>* keyframes, SessionResult* result) const {
    if (keyframes->size() < 3) return absl::OkStatus();
    const geo::LocalFrame local(ToWgs84(keyframes->front().gps_in_world));
    double ground_scale = 1.0;
    SubmapEstimator::Options options = options_.estimator;
    options.estimate_odometry_calibration = true;
    if (options_.estimate_body_pitch) {
      SubmapEstimator::Options pitch_options = options;
      pitch_options.estimate_body_pitch = true;
      absl::StatusOr<SubmapEstimate> estimate = SubmapEstimator::Estimate(
          options_.calibration, EstimatorInputs(*keyframes, 0, keyframes->size(), local, true), pitch_options);
      if (!estimate.ok()) return estimate.status();
      if (estimate->summary.success) result->body_pitch_rad = estimate->summary.body_pitch_rad;
      options.body_pitch_rad = result->body_pitch_rad;
    }
    if (options_.ground_scale) {
      const std::optional<OdometerScale> scale = GroundOdometerScale(*keyframes, result->body_pitch_rad);
      if (scale) {
        ground_scale = scale->scale;
        options.odometry_scale_prior_sigma = std::max(scale->sigma, options_.min_ground_scale_sigma);
        result->ground_scale_pairs = scale->pairs;
        for (size_t i = 1; i < keyframes->size(); ++i) (*keyframes)[i].odometry.distance_m *= ground_scale;
      }
    }
    absl::StatusOr<SubmapEstimate> estimate = SubmapEstimator::Estimate(
        options_.calibration, EstimatorInputs(*keyframes, 0, keyframes->size(), local, false), options);
    if (!estimate.ok()) return estimate.status();
    result->odometry_scale = ground_scale;
    if (!estimate->summary.success) return absl::OkStatus();  // no GPS calibration, as a new car has
    result->odometry_scale = ground_scale * estimate->summary.odometry_scale;
    result->yaw_rate_bias_radps = estimate->summary.yaw_rate_bias_radps;
    for (size_t i = 1; i < keyframes->size(); ++i) {
      submap::Odometry& odometry = (*keyframes)[i].odometry;
      const double dt_s = ((*keyframes)[i].truth.stamp_ns - (*keyframes)[i - 1].truth.stamp_ns) * 1e-9;
      odometry.distance_m *= estimate->summary.odometry_scale;
      odometry.yaw_change_rad -= result->yaw_rate_bias_radps * dt_s;
    }
    return absl::OkStatus();
  }

  struct OdometerScale {
    // True distance = scale * measured, and its standard error.
    double scale = 1.0;
    double sigma = 0.0;
    // Keyframe pairs the ground registered (after outliers).
    int pairs = 0;
  };

  // The odometer's scale from the ground motion between consecutive uploaded keyframes: per
  // pair, the registered translation projected onto the odometry's; a median and MAD reject
  // pairs that locked onto the wrong dash, and the rest are averaged by their information.
  std::optional<OdometerScale> GroundOdometerScale(const std::vector<KeyframeRecord>& keyframes,
                                                   double body_pitch_rad) const {
    const GroundMotion ground(RoadCalibration(options_.calibration, body_pitch_rad), options_.ground_motion);
    struct Pair {
      double scale;
      double sigma;
    };
    std::vector<Pair> pairs;
    std::vector<GroundPolyline> previous;
    bool have_previous = false;
    PlanarMotion since;  // dead reckoning since the previous uploaded keyframe, in its frame
    for (size_t i = 0; i < keyframes.size(); ++i) {
      if (i > 0) {
        const submap::Odometry& step = keyframes[i].odometry;
        const double half_yaw = 0.5 * step.yaw_change_rad;
        since.translation_m = since * (Eigen::Vector2d(std::cos(half_yaw), std::sin(half_yaw)) * step.distance_m);
        since.yaw_rad += step.yaw_change_rad;
      }
      if (!keyframes[i].uploaded) continue;
      std::vector<GroundPolyline> current = ground.Project(keyframes[i].contours);
      const double odometry_m = since.translation_m.norm();
      if (have_previous && odometry_m > 0.5) {
        const GroundMotionEstimate motion = ground.Estimate(previous, current, since);
        if (motion.success) {
          pairs.push_back({motion.b_in_a.translation_m.dot(since.translation_m) / (odometry_m * odometry_m),
                           motion.forward_sigma_m / odometry_m});
        }
      }
      previous = std::move(current);
      have_previous = true;
      since = PlanarMotion();
    }
    if (static_cast<int>(pairs.size()) < options_.min_ground_scale_pairs) return std::nullopt;

    std::vector<double> scales;
    for (const Pair& pair : pairs) scales.push_back(pair.scale);
    auto median = [](std::vector<double> values) {
      std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
      return values[values.size() / 2];
    };
    const double median_scale = median(scales);
    for (double& value : scales) value = std::abs(value - median_scale);
    const double spread = std::max(1.4826 * median(scales), 1e-6);
    std::vector<Pair> inliers;
    for (const Pair& pair : pairs) {
      if (std::abs(pair.scale - median_scale) <= 4.0 * spread) inliers.push_back(pair);
    }
    const int kept = static_cast<int>(inliers.size());
    if (kept < options_.min_ground_scale_pairs) return std::nullopt;
    double weight_sum = 0.0;
    double weighted_sum = 0.0;
    for (const Pair& pair : inliers) {
      const double weight = 1.0 / (pair.sigma * pair.sigma);
      weight_sum += weight;
      weighted_sum += weight * pair.scale;
    }
    OdometerScale scale;
    scale.scale = weighted_sum / weight_sum;
    double chi2 = 0.0;
    for (const Pair& pair : inliers) chi2 += std::pow((pair.scale - scale.scale) / pair.sigma, 2);
    // The samples of one edge are not independent: the scatter of the pairs, not their
    // stated sigmas, says how well the mean is known.
    scale.sigma = std::sqrt(1.0 / weight_sum) * std::max(1.0, std::sqrt(chi2 / std::max(1, kept - 1)));
    scale.pairs = kept;
    if (!std::isfinite(scale.scale) || !std::isfinite(scale.sigma) || scale.scale <= 0.0) return std::nullopt;
    return scale;
  }

  double tracking_spacing_m() const { return std::min(options_.tracking_spacing_m, options_.keyframe_spacing_m); }

  // Per submap, the odometer (and the body's pitch) is already calibrated over the drive.
  SubmapEstimator::Options SubmapOptions(const SessionResult& result) const {
    SubmapEstimator::Options options = options_.estimator;
    if (options_.calibrate_odometry) options.estimate_odometry_calibration = false;
    options.body_pitch_rad = result.body_pitch_rad;
    return options;
  }

  absl::Status RecordSubmap(const std::vector<KeyframeRecord>& all,
                            size_t begin,
                            size_t end,
                            uint32_t sequence,
                            const fs::path& vehicle_dir,
                            SessionResult* result) const {
    auto to_wgs84 = [this](const Eigen::Vector3d& point_in_world) { return ToWgs84(point_in_world); };
    // The vehicle's working frame: ENU at its first GPS fix of the submap.
    const geo::LocalFrame local(to_wgs84(all[begin].gps_in_world));

    const std::vector<KeyframeInput> inputs = EstimatorInputs(all, begin, end, local, /*with_observations=*/true);
    Clock::time_point stage_start = Clock::now();
    absl::StatusOr<SubmapEstimate> estimate = SubmapEstimator::Estimate(options_.calibration, inputs, SubmapOptions(*result));
    if (!estimate.ok()) return estimate.status();
    result->parts.frontend_seconds += SecondsSince(stage_start);
    if (!estimate->summary.success) {
      return absl::InternalError(absl::StrCat("submap ", result->session_id, ":", sequence,
                                              ": frontend failed: ", estimate->summary.reason));
    }

    submap::Submap submap;
    submap.vehicle_id = result->vehicle_id;
    submap.session_id = result->session_id;
    submap.sequence = sequence;
    submap.submap_id = absl::StrCat(result->session_id, ":", sequence);
    submap.calibration = options_.calibration;
    const geo::Rigid3d& local_from_anchor = estimate->enu_from_vehicle.front();
    const geo::Wgs84 anchor = local.ToWgs84(local_from_anchor.translation);
    submap.anchor.latitude_deg = anchor.latitude_deg;
    submap.anchor.longitude_deg = anchor.longitude_deg;
    submap.anchor.altitude_m = anchor.altitude_m;
    submap.anchor.enu_from_anchor = local_from_anchor.rotation;
    submap.anchor.stamp_ns = all[begin].truth.stamp_ns;
    const geo::Rigid3d anchor_from_local = local_from_anchor.Inverse();

    // Landmarks the estimator kept, in first-seen order, with their tracked descriptors.
    std::map<int32_t, std::vector<const submap::Descriptor*>> descriptors;
    for (size_t i = begin; i < end; ++i) {
      for (const LandmarkSighting& sighting : all[i].sightings) {
        descriptors[sighting.landmark.value].push_back(&sighting.descriptor);
      }
    }
    // What is uploaded: the keyframes among the tracked frames, and their inlier observations.
    std::vector<size_t> uploaded;  // indices into the estimate
    for (size_t k = 0; k < estimate->enu_from_vehicle.size(); ++k) {
      if (all[begin + k].uploaded) uploaded.push_back(k);
    }
    std::map<int32_t, int> inliers;
    for (size_t k : uploaded) {
      for (const TrackObservation& observation : estimate->inlier_observations[k]) ++inliers[observation.track_id.value];
    }
    std::map<int32_t, Eigen::Vector3d> landmark_in_local;
    for (const EstimatedLandmark& landmark : estimate->landmarks) {
      if (inliers[landmark.track_id.value] < options_.min_landmark_observations) continue;
      landmark_in_local[landmark.track_id.value] = landmark.point_in_enu;
    }
    std::map<int32_t, uint32_t> track_index;  // track id -> index in the submap
    for (size_t k : uploaded) {
      for (const TrackObservation& observation : estimate->inlier_observations[k]) {
        const int32_t track = observation.track_id.value;
        if (track_index.count(track) != 0) continue;
        const auto landmark = landmark_in_local.find(track);
        if (landmark == landmark_in_local.end()) continue;
        track_index[track] = static_cast<uint32_t>(submap.landmarks.size());
        submap::Landmark lm;
        lm.position_in_anchor = anchor_from_local * landmark->second;
        lm.descriptor = MajorityDescriptor(descriptors[track]);
        submap.landmarks.push_back(lm);
      }
    }

    // The first keyframe's odometry runs from the last uploaded keyframe of the previous
    // submap (zero for the drive's first).
    submap::Odometry since_previous;
    if (begin > 0) {
      size_t last = begin - 1;
      while (last > 0 && !all[last].uploaded) --last;
      for (size_t i = last + 1; i <= begin; ++i) {
        since_previous.distance_m += all[i].odometry.distance_m;
        since_previous.yaw_change_rad += all[i].odometry.yaw_change_rad;
      }
    }
    for (size_t k = 0; k < estimate->enu_from_vehicle.size(); ++k) {
      const KeyframeRecord& record = all[begin + k];
      if (k > 0) {
        since_previous.distance_m += record.odometry.distance_m;
        since_previous.yaw_change_rad += record.odometry.yaw_change_rad;
      }
      if (!record.uploaded) continue;
      submap::Keyframe kf;
      kf.stamp_ns = record.truth.stamp_ns;
      kf.anchor_from_vehicle = anchor_from_local * estimate->enu_from_vehicle[k];
      const geo::Wgs84 fix = to_wgs84(record.gps_in_world);
      kf.gps = submap::GpsFix{fix.latitude_deg, fix.longitude_deg, fix.altitude_m, gps_sigma_};
      kf.odometry = since_previous;
      since_previous = submap::Odometry();
      for (const TrackObservation& observation : estimate->inlier_observations[k]) {
        const auto index = track_index.find(observation.track_id.value);
        if (index != track_index.end()) kf.observations.push_back({index->second, observation.keypoint_px});
      }
      std::sort(kf.observations.begin(), kf.observations.end(),
                [](const submap::Observation& a, const submap::Observation& b) { return a.landmark_index < b.landmark_index; });
      kf.observations.erase(std::unique(kf.observations.begin(), kf.observations.end(),
                                        [](const submap::Observation& a, const submap::Observation& b) {
                                          return a.landmark_index == b.landmark_index;
                                        }),
                            kf.observations.end());
      kf.contours = record.contours;
      submap.keyframes.push_back(std::move(kf));

      // Truth, and the frontend's local error after aligning the first keyframe.
      const geo::Rigid3d& truth = record.truth.enu_from_vehicle;
      absl::StrAppendFormat(&result->truth_csv, "%s,%d,%d,%.4f,%.4f,%.4f,%.9f,%.9f,%.9f,%.9f\n", submap.submap_id,
                            submap.keyframes.size() - 1,
                            kf.stamp_ns, truth.translation.x(), truth.translation.y(), truth.translation.z(),
                            truth.rotation.w(), truth.rotation.x(), truth.rotation.y(), truth.rotation.z());
      const Eigen::Vector3d true_local = (all[begin].truth.enu_from_vehicle.Inverse() * truth).translation;
      const double error_m = (submap.keyframes.back().anchor_from_vehicle.translation - true_local).norm();
      result->error_sum_m += error_m;
      ++result->error_count;
      result->parts.max_local_error_m = std::max(result->parts.max_local_error_m, error_m);
    }

    // Accuracy over 100 m of driving, from every 5th keyframe.
    std::vector<geo::Rigid3d> truth_poses;  // of every tracked frame
    std::vector<double> distance_m = {0.0};
    for (size_t i = begin; i < end; ++i) {
      truth_poses.push_back(all[i].truth.enu_from_vehicle);
      if (i > begin) {
        distance_m.push_back(distance_m.back() +
                             (truth_poses.back().translation - truth_poses[truth_poses.size() - 2].translation).norm());
      }
    }
    // Over the uploaded keyframes, from every 2nd one.
    for (size_t a = 0, b = 0; a < uploaded.size(); a += 2) {
      while (b < uploaded.size() && distance_m[uploaded[b]] - distance_m[uploaded[a]] < 100.0) ++b;
      if (b == uploaded.size()) break;
      result->errors_100m_m.push_back(EndPointErrorAfterAligningFirst(
          {submap.keyframes[a].anchor_from_vehicle, submap.keyframes[b].anchor_from_vehicle},
          {truth_poses[uploaded[a]], truth_poses[uploaded[b]]}));
    }
    if (options_.measure_drift) {
      std::vector<KeyframeInput> without_gps = inputs;
      for (KeyframeInput& input : without_gps) input.gps.reset();
      absl::StatusOr<SubmapEstimate> drifting =
          SubmapEstimator::Estimate(options_.calibration, without_gps, SubmapOptions(*result));
      if (drifting.ok() && drifting->summary.success && distance_m.back() > 0) {
        result->drifts.push_back(EndPointErrorAfterAligningFirst(drifting->enu_from_vehicle, truth_poses).norm() /
                                 distance_m.back());
      }
    }

    submap::KeepDescriptorBits(options_.descriptor_bits, &submap);
    stage_start = Clock::now();
    if (absl::Status valid = submap::Validate(submap); !valid.ok()) {
      return absl::InternalError(absl::StrCat("recorded submap ", submap.submap_id, " is invalid: ", valid.message()));
    }
    absl::StatusOr<std::string> blob = submap::EncodeCompressed(submap);
    if (!blob.ok()) return blob.status();
    result->parts.encode_seconds += SecondsSince(stage_start);
    SEMEDGE_RETURN_IF_ERROR(AddPartSizes(submap, blob->size(), &result->parts));
    result->parts.bytes += blob->size();
    const fs::path path = vehicle_dir / absl::StrFormat("%s-%04d.submap", result->session_id, sequence);
    std::ofstream file(path, std::ios::binary);
    file.write(blob->data(), static_cast<std::streamsize>(blob->size()));
    if (!file) return absl::InternalError(absl::StrCat(path.string(), ": cannot write"));
    result->submap_ids.push_back(submap.submap_id);
    return absl::OkStatus();
  }

  const Recorder::Options& options_;
  const World& world_;
  const std::string dir_;
  const Eigen::Vector3d gps_sigma_ = GpsModel(options_.gps, 0).ReportedSigma();
};

}  // namespace

double RecordSummary::keyframes_per_core_second() const {
  const double cpu_seconds =
      drive_seconds + render_seconds + contour_seconds + landmark_seconds + frontend_seconds + encode_seconds;
  return cpu_seconds > 0 ? keyframes / cpu_seconds : 0.0;
}

std::string RecordSummary::BriefReport() const {
  auto per_km = [this](uint64_t part) { return km > 0 ? part / km / 1e3 : 0.0; };
  const double per_keyframe_ms = keyframes > 0 ? 1e3 / keyframes : 0.0;
  std::string report = absl::StrFormat(
      "%d sessions, %d submaps, %d keyframes (of %d frames tracked), %.2f km in %.1f s (%.0f keyframes/s per core)\n"
      "  per keyframe: drive %.2f ms, render %.2f ms, contours %.2f ms, landmarks %.2f ms, frontend %.2f ms, "
      "encode %.2f ms\n"
      "  %.1f KB/km: poses %.1f, gps+odometry %.1f, contours %.1f, observations %.1f, landmarks %.1f\n"
      "  per keyframe: %.1f contours of %.1f points, %.1f observations; %.1f landmarks per submap\n"
      "  frontend position error after aligning the anchor: mean %.3f m, max %.3f m; over 100 m: mean %.3f m, "
      "p95 %.3f m (%d pairs; forward %.3f, lateral %.3f, vertical %.3f m)",
      sessions, submaps, keyframes, tracked_frames, km, seconds, keyframes_per_core_second(), drive_seconds * per_keyframe_ms,
      render_seconds * per_keyframe_ms, contour_seconds * per_keyframe_ms, landmark_seconds * per_keyframe_ms,
      frontend_seconds * per_keyframe_ms, encode_seconds * per_keyframe_ms, bytes_per_km() / 1e3,
      per_km(bytes_poses), per_km(bytes_gps_odometry), per_km(bytes_contours), per_km(bytes_observations),
      per_km(bytes_landmarks), num_contours / std::max(1.0, 1.0 * keyframes),
      num_contour_points / std::max(1.0, 1.0 * num_contours), num_observations / std::max(1.0, 1.0 * keyframes),
      num_landmarks / std::max(1.0, 1.0 * submaps), mean_local_error_m, max_local_error_m, mean_error_100m_m, p95_error_100m_m,
      num_100m_pairs, mean_forward_error_100m_m, mean_lateral_error_100m_m, mean_vertical_error_100m_m);
  if (max_odometry_scale_error > 0) {
    absl::StrAppendFormat(&report,
                          "\n  odometry calibration error per drive: scale %.3f %% (mean %.3f %%, "
                          "signed %+.3f %%), yaw-rate bias %.5f rad/s; scale from the ground in %d of "
                          "%d drives (%d keyframe pairs)",
                          100 * max_odometry_scale_error, 100 * mean_odometry_scale_error,
                          100 * mean_signed_odometry_scale_error, max_yaw_rate_bias_error_radps,
                          ground_scaled_sessions, sessions, ground_scale_pairs);
  }
  if (mean_body_pitch_error_rad > 0) {
    absl::StrAppendFormat(&report, "\n  body pitch error per drive: mean %.3f mrad, max %.3f mrad",
                          1e3 * mean_body_pitch_error_rad, 1e3 * max_body_pitch_error_rad);
  }
  if (mean_drift_without_gps > 0) {
    absl::StrAppendFormat(&report, "\n  drift without GPS: mean %.2f %%, max %.2f %% of the submap length",
                          100 * mean_drift_without_gps, 100 * max_drift_without_gps);
  }
  return report;
}

ContourExtractor::Options Recorder::DefaultContourOptions() {
  ContourExtractor::Options options;
  options.simplify_epsilon_px = 1.5;
  options.min_area_px = 200.0;
  return options;
}

SubmapEstimator::Options Recorder::DefaultEstimatorOptions() {
  SubmapEstimator::Options options;
  options.keypoint_sigma_px = LandmarkObserver::Options().keypoint_sigma_px;
  return options;
}

submap::CameraCalibration Recorder::DefaultCalibration() {
  submap::CameraCalibration calibration;
  calibration.width_px = 1280;
  calibration.height_px = 720;
  calibration.fx_px = 640.0 / std::tan(35.0 * M_PI / 180.0);
  calibration.fy_px = calibration.fx_px;
  calibration.cx_px = 640.0;
  calibration.cy_px = 360.0;
  calibration.camera_height_m = 1.4;
  // Camera axes from vehicle axes (x right = -y, y down = -z, z forward = x), pitched down.
  Eigen::Matrix3d camera_from_vehicle_axes;
  camera_from_vehicle_axes << 0, -1, 0, 0, 0, -1, 1, 0, 0;
  const Eigen::Matrix3d pitch = Eigen::AngleAxisd(3.0 * M_PI / 180.0, Eigen::Vector3d::UnitX()).toRotationMatrix();
  const Eigen::Matrix3d rotation = pitch * camera_from_vehicle_axes;
  const Eigen::Vector3d camera_in_vehicle(1.5, 0.0, 1.4);
  calibration.camera_from_vehicle = geo::Rigid3d(Eigen::Quaterniond(rotation), -(rotation * camera_in_vehicle));
  return calibration;
}

absl::Status Recorder::Options::Validate() const {
  if (sessions < 1) return absl::InvalidArgumentError("sessions: need at least 1");
  if (!(km_per_session > 0.05)) return absl::InvalidArgumentError("km_per_session: need more than 0.05");
  if (!(submap_length_m >= 50.0)) return absl::InvalidArgumentError("submap_length_m: need at least 50");
  if (!(keyframe_spacing_m > 0.1)) return absl::InvalidArgumentError("keyframe_spacing_m: need more than 0.1");
  if (!(tracking_spacing_m > 0.1)) return absl::InvalidArgumentError("tracking_spacing_m: need more than 0.1");
  if (threads < 1) return absl::InvalidArgumentError("threads: need at least 1");
  if (!(contour_range_m >= 0.0) || !std::isfinite(contour_range_m)) {
    return absl::InvalidArgumentError("contour_range_m: need a finite range >= 0 (0: the whole image)");
  }
  if (!(ground_contour_range_m >= 0.0) || !std::isfinite(ground_contour_range_m)) {
    return absl::InvalidArgumentError("ground_contour_range_m: need a finite range >= 0 (0: the whole image)");
  }
  if (absl::Status s = submap::CheckDescriptorBits(descriptor_bits); !s.ok()) return s;
  if (absl::Status s = drive.Validate(); !s.ok()) return s;
  if (absl::Status s = gps.Validate(); !s.ok()) return s;
  if (absl::Status s = ground_motion.Validate(); !s.ok()) return s;
  if (min_ground_scale_pairs < 2) return absl::InvalidArgumentError("min_ground_scale_pairs: need at least 2");
  if (!(min_ground_scale_sigma > 0.0)) return absl::InvalidArgumentError("min_ground_scale_sigma: need more than 0");
  return odometry.Validate();
}

absl::StatusOr<RecordSummary> Recorder::Record(const WorldSpec& spec, const World& world, const std::string& dir) const {
  if (absl::Status valid = options_.Validate(); !valid.ok()) return valid;
  const auto start = std::chrono::steady_clock::now();
  fs::create_directories(fs::path(dir) / "truth");
  if (absl::Status written = WriteGeoJson(world, (fs::path(dir) / "truth" / "world.geojson").string()); !written.ok()) {
    return written;
  }

  const SessionRecorder session_recorder(options_, world, dir);
  std::vector<absl::StatusOr<SessionResult>> results(options_.sessions, absl::UnknownError("not recorded"));
  std::atomic<int> next{0};
  std::atomic<int> done{0};
  std::mutex progress_mutex;
  const bool progress = options_.progress && isatty(STDERR_FILENO);
  auto worker = [&]() {
    for (int index = next++; index < options_.sessions; index = next++) {
      results[index] = session_recorder.Record(index);
      const int finished = ++done;
      if (progress) {
        std::lock_guard<std::mutex> lock(progress_mutex);
        std::fprintf(stderr, "\rrecording: %d/%d sessions%s", finished, options_.sessions,
                     finished == options_.sessions ? "\n" : "");
      }
    }
  };
  std::vector<std::thread> threads;
  for (int t = 0; t < std::min(options_.threads, options_.sessions); ++t) threads.emplace_back(worker);
  for (std::thread& thread : threads) thread.join();

  RecordSummary summary;
  nlohmann::json sessions = nlohmann::json::array();
  double error_sum = 0.0;
  int error_count = 0;
  std::vector<double> errors_100m;
  Eigen::Vector3d abs_error_sum_100m = Eigen::Vector3d::Zero();
  std::vector<double> drifts;
  for (auto& result : results) {
    if (!result.ok()) return result.status();
    std::ofstream truth(fs::path(dir) / "truth" / (result->session_id + ".csv"));
    truth << result->truth_csv;
    sessions.push_back({{"session_id", result->session_id},
                        {"vehicle_id", result->vehicle_id},
                        {"length_m", result->length_m},
                        {"keyframes", result->keyframes},
                        {"submaps", result->submap_ids}});
    ++summary.sessions;
    summary.submaps += static_cast<int>(result->submap_ids.size());
    summary.keyframes += result->keyframes;
    summary.tracked_frames += result->tracked_frames;
    summary.km += result->length_m / 1000.0;
    summary.bytes += result->parts.bytes;
    summary.bytes_poses += result->parts.bytes_poses;
    summary.bytes_gps_odometry += result->parts.bytes_gps_odometry;
    summary.bytes_contours += result->parts.bytes_contours;
    summary.bytes_observations += result->parts.bytes_observations;
    summary.bytes_landmarks += result->parts.bytes_landmarks;
    summary.num_contours += result->parts.num_contours;
    summary.num_contour_points += result->parts.num_contour_points;
    summary.num_landmarks += result->parts.num_landmarks;
    summary.num_observations += result->parts.num_observations;
    summary.drive_seconds += result->parts.drive_seconds;
    summary.render_seconds += result->parts.render_seconds;
    summary.contour_seconds += result->parts.contour_seconds;
    summary.landmark_seconds += result->parts.landmark_seconds;
    summary.frontend_seconds += result->parts.frontend_seconds;
    summary.encode_seconds += result->parts.encode_seconds;
    summary.max_local_error_m = std::max(summary.max_local_error_m, result->parts.max_local_error_m);
    error_sum += result->error_sum_m;
    error_count += result->error_count;
    if (options_.calibrate_odometry) {
      summary.max_odometry_scale_error = std::max(summary.max_odometry_scale_error,
                                                  std::abs(result->odometry_scale - result->true_odometry_scale));
      summary.max_yaw_rate_bias_error_radps =
          std::max(summary.max_yaw_rate_bias_error_radps,
                   std::abs(result->yaw_rate_bias_radps - result->true_yaw_rate_bias_radps));
      summary.mean_odometry_scale_error +=
          std::abs(result->odometry_scale - result->true_odometry_scale) / options_.sessions;
      summary.mean_signed_odometry_scale_error +=
          (result->odometry_scale - result->true_odometry_scale) / options_.sessions;
      summary.ground_scale_pairs += result->ground_scale_pairs;
      summary.ground_scaled_sessions += result->ground_scale_pairs > 0 ? 1 : 0;
      if (options_.estimate_body_pitch) {
        const double pitch_error_rad = std::abs(result->body_pitch_rad - result->true_body_pitch_rad);
        summary.mean_body_pitch_error_rad += pitch_error_rad / options_.sessions;
        summary.max_body_pitch_error_rad = std::max(summary.max_body_pitch_error_rad, pitch_error_rad);
      }
    }
    for (const Eigen::Vector3d& error : result->errors_100m_m) {
      errors_100m.push_back(error.norm());
      abs_error_sum_100m += error.cwiseAbs();
    }
    drifts.insert(drifts.end(), result->drifts.begin(), result->drifts.end());
  }
  summary.mean_local_error_m = error_count > 0 ? error_sum / error_count : 0.0;
  summary.num_100m_pairs = static_cast<int>(errors_100m.size());
  if (!errors_100m.empty()) {
    std::sort(errors_100m.begin(), errors_100m.end());
    summary.mean_error_100m_m =
        std::accumulate(errors_100m.begin(), errors_100m.end(), 0.0) / static_cast<double>(errors_100m.size());
    summary.p95_error_100m_m = errors_100m[static_cast<size_t>(0.95 * (errors_100m.size() - 1))];
    const Eigen::Vector3d mean_abs = abs_error_sum_100m / static_cast<double>(errors_100m.size());
    summary.mean_forward_error_100m_m = mean_abs.x();
    summary.mean_lateral_error_100m_m = mean_abs.y();
    summary.mean_vertical_error_100m_m = mean_abs.z();
  }
  if (!drifts.empty()) {
    summary.mean_drift_without_gps =
        std::accumulate(drifts.begin(), drifts.end(), 0.0) / static_cast<double>(drifts.size());
    summary.max_drift_without_gps = *std::max_element(drifts.begin(), drifts.end());
  }
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  const nlohmann::json manifest = {
      {"format", 1},
      {"world", spec.ToJson()},
      {"scenario",
       {{"sessions", options_.sessions},
        {"seed", options_.seed},
        {"km_per_session", options_.km_per_session},
        {"gps_sigma_bias_m", options_.gps.sigma_bias_m},
        {"gps_sigma_white_m", options_.gps.sigma_white_m},
        {"km_driven", summary.km},
        {"keyframes", summary.keyframes},
        {"bytes", summary.bytes}}},
      {"sessions", sessions}};
  std::ofstream file(fs::path(dir) / "manifest.json");
  file << manifest.dump(2) << "\n";
  if (!file) return absl::InternalError(absl::StrCat(dir, "/manifest.json: cannot write"));
  return summary;
}

}  // namespace semedge::vehicle_sim
