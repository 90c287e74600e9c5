#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "absl/status/statusor.h"
#include "clients/vehicle_sim/app/world_spec.h"
#include "clients/vehicle_sim/contours/contour_extractor.h"
#include "clients/vehicle_sim/drive/drive_simulator.h"
#include "clients/vehicle_sim/drive/sensor_models.h"
#include "clients/vehicle_sim/frontend/ground_motion.h"
#include "clients/vehicle_sim/frontend/submap_estimator.h"
#include "clients/vehicle_sim/sensors/label_renderer.h"
#include "clients/vehicle_sim/sensors/landmark_observer.h"
#include "clients/vehicle_sim/world/world.h"
#include "common/submap/submap.h"

namespace semedge::vehicle_sim {

// Records simulated drives: for each session a drive through the world, the camera, GPS and
// odometry along it, the vehicle frontend (paper III.A, IV.A: contours, landmark tracks,
// keyframes, per-submap pose graph and bundle adjustment), and compressed submaps, written
// with the ground truth to a recording directory:
//
//   DIR/manifest.json                 scenario, world, sessions and their submaps
//   DIR/submaps/<vehicle>/<id>.submap compressed submaps, as uploaded
//   DIR/truth/world.geojson           ground-truth edges (RFC 7946)
//   DIR/truth/<session>.csv           true keyframe poses in the world's ENU frame
//
// Deterministic per seed: the same options give byte-identical submaps.
//
//   Recorder recorder(Recorder::Options());
//   absl::StatusOr<RecordSummary> summary = recorder.Record(spec, world, "/tmp/rec");
struct RecordSummary {
  int sessions = 0;
  int submaps = 0;
  int keyframes = 0;
  // Frames the frontend tracked and optimized (keyframes among them).
  int tracked_frames = 0;
  double km = 0.0;
  uint64_t bytes = 0;
  // Serialized (uncompressed) bytes by part, scaled to the compressed total.
  uint64_t bytes_poses = 0;
  uint64_t bytes_gps_odometry = 0;
  uint64_t bytes_contours = 0;
  uint64_t bytes_observations = 0;
  uint64_t bytes_landmarks = 0;
  // What the submaps carry.
  int64_t num_contours = 0;
  int64_t num_contour_points = 0;
  int64_t num_landmarks = 0;
  int64_t num_observations = 0;
  double seconds = 0.0;
  // Seconds spent per stage, summed over the sessions (each session runs on one thread).
  double drive_seconds = 0.0;
  double render_seconds = 0.0;
  double contour_seconds = 0.0;
  double landmark_seconds = 0.0;
  double frontend_seconds = 0.0;
  double encode_seconds = 0.0;
  // Keyframe position error of the frontend against ground truth after aligning each
  // submap's anchor (submap-local accuracy), metres.
  double mean_local_error_m = 0.0;
  double max_local_error_m = 0.0;
  // Error of the position 100 m further along the drive, relative to an aligned keyframe
  // (every 5th keyframe as the start), metres.
  int num_100m_pairs = 0;
  double mean_error_100m_m = 0.0;
  double p95_error_100m_m = 0.0;
  // ... and the mean absolute error by axis of the aligned start's vehicle frame: along the
  // drive (the odometer's scale), sideways (heading) and up (pitch), metres.
  double mean_forward_error_100m_m = 0.0;
  double mean_lateral_error_100m_m = 0.0;
  double mean_vertical_error_100m_m = 0.0;
  // With Options::measure_drift: the frontend run again without GPS; the end-point error
  // after aligning the anchor, as a fraction of the submap's length (mean over submaps).
  double mean_drift_without_gps = 0.0;
  double max_drift_without_gps = 0.0;
  // Largest error of the per-drive odometry calibration: scale (unitless), yaw-rate bias.
  double max_odometry_scale_error = 0.0;
  double max_yaw_rate_bias_error_radps = 0.0;
  // ... and the mean over the drives of the scale's error (unitless), and of its signed
  // value (estimated less true): what all drives share, which closures between sessions
  // cannot take out of the map.
  double mean_odometry_scale_error = 0.0;
  double mean_signed_odometry_scale_error = 0.0;
  // Drives whose odometer scale came from the ground (Options::ground_scale), and the
  // keyframe pairs that measured it.
  int ground_scaled_sessions = 0;
  int ground_scale_pairs = 0;
  // With Options::estimate_body_pitch: the error of each drive's body pitch estimate, rad.
  double mean_body_pitch_error_rad = 0.0;
  double max_body_pitch_error_rad = 0.0;

  // CPU-seconds of the stages per keyframe, inverted: keyframes per second per core.
  double keyframes_per_core_second() const;

  double bytes_per_km() const { return km > 0 ? bytes / km : 0.0; }
  std::string BriefReport() const;
};

class Recorder {
 public:
  struct Options {
    int sessions = 4;
    uint64_t seed = 1;
    // Route length of each session, km.
    double km_per_session = 2.0;
    // Length of one submap, metres.
    double submap_length_m = 300.0;
    // The frontend tracks and optimizes a frame every this many metres (or after
    // keyframe_turn_rad of turning)...
    double tracking_spacing_m = 1.5;
    // ... and uploads a keyframe every this many metres (or after keyframe_turn_rad of
    // turning): contours, observations and poses of keyframes only, so this sets the bytes
    // (scripts/bench.sh sim measures every knob).
    double keyframe_spacing_m = 6.0;
    // ... or after this much turning, radians.
    double keyframe_turn_rad = 0.1;
    // Landmarks the frontend kept with fewer inlier observations are not uploaded (nor
    // their observations): short tracks cost bytes and seldom match across sessions. 10
    // brings a drive under 50 KB/km but leaves about 5 landmarks a keyframe, too few for
    // registering sessions with each other.
    int min_landmark_observations = 5;
    // Bits of each landmark descriptor uploaded: the first ones (submap::Submap::descriptor_bits;
    // a multiple of 64 up to 256). 128 saves 16 bytes a landmark, about 9 KB/km; the
    // simulator's descriptor bits are independent, so matching loses nothing here, whereas
    // the bits of real ORB descriptors are correlated and each carries less.
    int descriptor_bits = submap::kDescriptorBits;
    // Contours are uploaded below the image row where flat ground this far ahead appears, m
    // (0: the whole image). The reconstruction lifts them to 15 m from the camera
    // (ReconstructCore::Options::far_range_m), 16.5 m from the vehicle's origin.
    double contour_range_m = 16.5;
    // ... and extracted below the row of this range, or of contour_range_m where that is
    // farther: the frontend registers consecutive keyframes' markings on the ground to
    // GroundMotion::Options::max_range_m from the camera (0: the whole image).
    double ground_contour_range_m = 20.0;
    // Sessions recorded in parallel.
    int threads = 2;
    // Vehicles of the fleet; sessions are dealt to them in turn.
    int fleet_size = 0;  // 0: one vehicle per session
    submap::CameraCalibration calibration = DefaultCalibration();
    DriveSimulator::Options drive;
    GpsModel::Options gps;
    OdometryModel::Options odometry;
    LabelRenderer::Options renderer;
    LandmarkObserver::Options landmarks;
    ContourExtractor::Options contours = DefaultContourOptions();
    SubmapEstimator::Options estimator = DefaultEstimatorOptions();
    // Progress on stderr where it is a terminal.
    bool progress = true;
    // Calibrate the wheel odometry over each whole drive before the per-submap frontend.
    bool calibrate_odometry = true;
    // ... its scale first from the ground motion between keyframes (the markings on the
    // ground plane at the camera's calibrated height), then with GPS; without, from GPS alone
    // (a few tenths of a percent off after 2 km).
    bool ground_scale = true;
    // Estimate the body's pitch against the road first, from a bundle adjustment over the
    // whole drive (SubmapEstimator::Options::estimate_body_pitch): the ground registration
    // takes the road for the plane under the body, where 1 mrad of pitch moves its scale by
    // about 0.75 %, and the submaps' odometry drives along the road. The estimate then
    // holds in both.
    bool estimate_body_pitch = true;
    // How consecutive keyframes' markings are registered on the ground.
    GroundMotion::Options ground_motion;
    // Fewer registered keyframe pairs leave the scale to GPS.
    int min_ground_scale_pairs = 20;
    // Floor of the ground scale's standard error, the GPS calibration's prior on it
    // (unitless): the scatter of the pairs does not show the bias of vertical curvature, so
    // GPS keeps a say.
    double min_ground_scale_sigma = 1e-3;
    // Also run the frontend without GPS to measure its drift (for benchmarks).
    bool measure_drift = false;

    absl::Status Validate() const;
  };

  // The extractor's options as recorded: 1.5 px tolerance, segments of at least 200 px.
  static ContourExtractor::Options DefaultContourOptions();

  // The frontend's options as recorded: keypoints weighted by the simulated detector's own
  // noise, 0.5 px (LandmarkObserver::Options::keypoint_sigma_px), where the estimator's
  // default takes twice that.
  static SubmapEstimator::Options DefaultEstimatorOptions();

  // A forward camera 1.4 m high, 1280x720, 70 degrees horizontal field of view, pitched
  // down by 3 degrees.
  static submap::CameraCalibration DefaultCalibration();

  explicit Recorder(Options options) : options_(std::move(options)) {}

  absl::StatusOr<RecordSummary> Record(const WorldSpec& spec, const World& world, const std::string& dir) const;

 private:
  Options options_;
};

// The image row where flat ground appears `range_m` straight ahead of the vehicle (0 for a
// range of 0: the whole image).
int FlatGroundRow(const submap::CameraCalibration& calibration, double range_m);

// The first image row the recorder extracts contours from: that of the farther of
// Options::contour_range_m and Options::ground_contour_range_m, never above
// Options::contours.first_row_px.
int ContourExtractionRow(const Recorder::Options& options);

}  // namespace semedge::vehicle_sim
