// semedge-bench-sim: what the simulated vehicles upload and how well their frontend does.
//
// Records drives at the defaults (on the shared Vaduz extract where it is present, else in
// the built-in town) on one thread, and prints
//   - bytes per km by part against the 50 KB/km target, and for each documented knob
//     the bytes it saves and what it costs in local accuracy,
//   - submap-local accuracy (after aligning the anchor; over 100 m), the frontend's drift
//     without GPS, and the odometer's scale error per drive, beside the same drives with the
//     scale from GPS alone and with the bodies pitched against the road (load),
//   - the ground scale's error by source on exact markings (ground_scale_study.h),
//   - keyframes per second per core by stage, beside a baseline measured in the same run:
//     OpenCV's findContours alone over the same kind of label images (one pass per
//     transmitted class), the least that contour extraction costs.
// Figures also go to --out as JSON.

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "clients/vehicle_sim/app/ground_scale_study.h"
#include "clients/vehicle_sim/app/recorder.h"
#include "clients/vehicle_sim/app/world_spec.h"
#include "clients/vehicle_sim/drive/drive_simulator.h"
#include "clients/vehicle_sim/sensors/label_renderer.h"
#include "clients/vehicle_sim/world/shared_extract.h"
#include "tools/bench/bench_report.h"

ABSL_FLAG(std::string, world, "auto", "auto (Vaduz where the shared extract is, else builtin), builtin or osm");
ABSL_FLAG(std::string, osm, "", "the .osm.pbf file (default: the shared Liechtenstein extract)");
ABSL_FLAG(std::string, bbox, "9.51,47.13,9.53,47.15", "lon0,lat0,lon1,lat1 of the OSM area");
ABSL_FLAG(int, sessions, 3, "drives at the defaults");
ABSL_FLAG(double, km_per_session, 1.5, "route length per drive, km");
ABSL_FLAG(double, knob_km, 0.8, "route length of the one drive per knob setting, km");
ABSL_FLAG(uint64_t, seed, 1, "seed");
ABSL_FLAG(std::string, out, "build/bench/sim.json", "JSON figures");

namespace semedge::vehicle_sim {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// Sigma of the static body pitch of the bench's pitched drives, rad: what a change of load
// does to a car (a few mrad), taken small.
constexpr double kBenchBodyPitchSigmaRad = 1e-3;
// The ground scale's error by source is measured on this many drives of this length, m.
constexpr int kStudyDrives = 6;
constexpr double kStudyDriveLengthM = 1000.0;

// Seconds per keyframe of OpenCV's findContours alone, one pass per transmitted class, on
// label images rendered along a drive.
double FindContoursBaseline(const World& world, const Recorder::Options& options, int frames) {
  DriveSimulator::Options drive_options = options.drive;
  drive_options.length_m = 300.0;
  std::mt19937_64 rng(options.seed);
  absl::StatusOr<Drive> drive = DriveSimulator(drive_options).Simulate(world, rng);
  absl::StatusOr<LabelRenderer> renderer = LabelRenderer::Create(world, options.calibration, options.renderer);
  if (!drive.ok() || !renderer.ok() || drive->frames.empty()) return 0.0;
  const geo::Rigid3d vehicle_from_camera = options.calibration.camera_from_vehicle.Inverse();
  std::vector<cv::Mat> images;
  const size_t step = std::max<size_t>(1, drive->frames.size() / frames);
  for (size_t i = 0; i < drive->frames.size() && static_cast<int>(images.size()) < frames; i += step) {
    const FrameTruth& frame = drive->frames[i];
    images.push_back(renderer->Render(frame.enu_from_vehicle * vehicle_from_camera, frame.other_cars, rng).labels);
  }
  const Clock::time_point start = Clock::now();
  size_t found = 0;
  for (const cv::Mat& labels : images) {
    for (int label = 1; label <= 5; ++label) {
      cv::Mat mask = labels == label;
      std::vector<std::vector<cv::Point>> contours;
      cv::findContours(mask, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
      found += contours.size();
    }
  }
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  std::fprintf(stderr, "baseline: findContours over %zu label images, %zu contours\n", images.size(), found);
  return images.empty() ? 0.0 : seconds / images.size();
}

struct Knob {
  std::string name;
  std::string description;
  std::function<void(Recorder::Options*)> apply;
};

// The low settings, on which the lower knob sets build.
void Low(Recorder::Options* o) {
  o->min_landmark_observations = 10;
  o->landmarks.max_range_m = 30.0;
  o->contours.min_area_px = 300;
  o->contours.simplify_epsilon_px = 2.0;
}

std::vector<Knob> Knobs() {
  return {
      {"defaults", "keyframes every 6 m, contours to 16.5 m (to 20 m for the ground scale) at 1.5 px of segments >= 200 px, landmarks of 5+ observations",
       [](Recorder::Options*) {}},
      {"keyframes_3m", "keyframe_spacing_m = 3", [](Recorder::Options* o) { o->keyframe_spacing_m = 3.0; }},
      {"keyframes_1.5m", "keyframe_spacing_m = 1.5", [](Recorder::Options* o) { o->keyframe_spacing_m = 1.5; }},
      {"simplify_1.0px", "contours.simplify_epsilon_px = 1.0",
       [](Recorder::Options* o) { o->contours.simplify_epsilon_px = 1.0; }},
      {"min_area_30px", "contours.min_area_px = 30: small and far segments kept",
       [](Recorder::Options* o) { o->contours.min_area_px = 30; }},
      {"contours_30m", "contour_range_m = 30: more of the far ground",
       [](Recorder::Options* o) { o->contour_range_m = 30; }},
      {"landmarks_10_obs", "min_landmark_observations = 10: under 50 KB/km, but ~5 landmarks a keyframe starve cross-session matching",
       [](Recorder::Options* o) { o->min_landmark_observations = 10; }},
      {"landmarks_30m", "landmarks.max_range_m = 30", [](Recorder::Options* o) { o->landmarks.max_range_m = 30.0; }},
      {"descriptors_128", "descriptor_bits = 128: the first half of each descriptor",
       [](Recorder::Options* o) { o->descriptor_bits = 128; }},
      {"descriptors_64", "descriptor_bits = 64", [](Recorder::Options* o) { o->descriptor_bits = 64; }},
      {"low", "landmarks of 10+ observations within 30 m, segments >= 300 px, 2 px tolerance", Low},
      {"lowest", "as low, keyframes every 12 m",
       [](Recorder::Options* o) {
         Low(o);
         o->keyframe_spacing_m = 12.0;
       }},
      {"minimal", "as low, landmarks of 12+ observations, 3 px tolerance, contours to 12 m, keyframes every 20 m",
       [](Recorder::Options* o) {
         Low(o);
         o->min_landmark_observations = 12;
         o->contours.simplify_epsilon_px = 3.0;
         o->contour_range_m = 12.0;
         o->keyframe_spacing_m = 20.0;
       }},
      {"rich", "keyframes every 3 m, 1.0 px, segments >= 30 px, landmarks of 6+ observations (no range limit change)",
       [](Recorder::Options* o) {
         o->keyframe_spacing_m = 3.0;
         o->contours.simplify_epsilon_px = 1.0;
         o->contours.min_area_px = 30;
         o->min_landmark_observations = 6;
       }},
  };
}

int Main() {
  WorldSpec spec;
  spec.seed = absl::GetFlag(FLAGS_seed);
  std::string world_kind = absl::GetFlag(FLAGS_world);
  const std::string osm = absl::GetFlag(FLAGS_osm).empty() ? VaduzExtractPath() : absl::GetFlag(FLAGS_osm);
  if (world_kind == "auto") world_kind = fs::exists(osm) ? "osm" : "builtin";
  if (world_kind == "osm") {
    spec.kind = "osm";
    spec.osm_path = osm;
    if (absl::Status parsed = spec.ParseBbox(absl::GetFlag(FLAGS_bbox)); !parsed.ok()) {
      std::fprintf(stderr, "bench-sim: --bbox: %s\n", std::string(parsed.message()).c_str());
      return 2;
    }
  }
  std::fprintf(stderr, "bench-sim: building the %s world...\n", spec.kind.c_str());
  absl::StatusOr<World> world = BuildWorld(spec);
  if (!world.ok()) {
    std::fprintf(stderr, "bench-sim: %s\n", std::string(world.status().message()).c_str());
    return 1;
  }
  const fs::path scratch = fs::temp_directory_path() / absl::StrCat("semedge-bench-sim-", getpid());

  Recorder::Options options;
  options.seed = absl::GetFlag(FLAGS_seed);
  options.sessions = absl::GetFlag(FLAGS_sessions);
  options.km_per_session = absl::GetFlag(FLAGS_km_per_session);
  options.threads = 1;
  options.measure_drift = true;
  const double baseline_s = FindContoursBaseline(*world, options, 40);

  std::fprintf(stderr, "bench-sim: %d sessions of %.1f km at the defaults...\n", options.sessions,
               options.km_per_session);
  absl::StatusOr<RecordSummary> main_run = Recorder(options).Record(spec, *world, (scratch / "defaults").string());
  if (!main_run.ok()) {
    std::fprintf(stderr, "bench-sim: %s\n", std::string(main_run.status().message()).c_str());
    return 1;
  }
  const RecordSummary& r = *main_run;
  const double keyframe_s = 1.0 / std::max(r.keyframes_per_core_second(), 1e-9);
  const double contour_s = r.keyframes > 0 ? r.contour_seconds / r.keyframes : 0.0;

  std::printf("semedge-bench-sim: %s world, %d sessions, %.2f km, %d keyframes, %d submaps\n\n", spec.kind.c_str(),
              r.sessions, r.km, r.keyframes, r.submaps);
  std::printf("speed (one core)                 keyframes/s   ms/keyframe\n");
  std::printf("  whole vehicle pipeline         %11.0f   %11.2f   target >= 100 keyframes/s\n",
              r.keyframes_per_core_second(), 1e3 * keyframe_s);
  auto stage = [&](const char* name, double seconds) {
    std::printf("  %-30s %11s   %11.2f   %4.0f %%\n", name, "", r.keyframes > 0 ? 1e3 * seconds / r.keyframes : 0.0,
                100 * seconds / std::max(keyframe_s * r.keyframes, 1e-9));
  };
  stage("drive simulation", r.drive_seconds);
  stage("label rendering", r.render_seconds);
  stage("contour extraction", r.contour_seconds);
  stage("landmark detection", r.landmark_seconds);
  stage("frontend (pose graph, BA)", r.frontend_seconds);
  stage("validate, encode, compress", r.encode_seconds);
  std::printf("  baseline: findContours alone   %11.0f   %11.2f   (contour extraction is %.2fx it)\n\n",
              baseline_s > 0 ? 1.0 / baseline_s : 0.0, 1e3 * baseline_s, baseline_s > 0 ? contour_s / baseline_s : 0.0);

  auto per_km = [&](uint64_t bytes) { return r.km > 0 ? bytes / r.km / 1e3 : 0.0; };
  std::printf("bandwidth                        KB/km\n");
  std::printf("  total                          %7.1f   target <= 50 (%.2fx of it)\n", r.bytes_per_km() / 1e3,
              r.bytes_per_km() / 50e3);
  std::printf("  contours                       %7.1f\n", per_km(r.bytes_contours));
  std::printf("  landmarks                      %7.1f\n", per_km(r.bytes_landmarks));
  std::printf("  observations                   %7.1f\n", per_km(r.bytes_observations));
  std::printf("  poses                          %7.1f\n", per_km(r.bytes_poses));
  std::printf("  gps + odometry                 %7.1f\n\n", per_km(r.bytes_gps_odometry));

  std::printf("submap-local accuracy\n");
  std::printf("  error after aligning the anchor: mean %.3f m, max %.3f m\n", r.mean_local_error_m,
              r.max_local_error_m);
  std::printf("  error over 100 m: mean %.3f m, p95 %.3f m (%d pairs)   target <= 0.05 m\n", r.mean_error_100m_m,
              r.p95_error_100m_m, r.num_100m_pairs);
  std::printf("    by axis of the aligned keyframe (mean absolute): forward %.3f m, lateral %.3f m, vertical %.3f m\n",
              r.mean_forward_error_100m_m, r.mean_lateral_error_100m_m, r.mean_vertical_error_100m_m);
  std::printf("  drift without GPS: mean %.2f %%, max %.2f %% of the submap length   target < 1 %%\n",
              100 * r.mean_drift_without_gps, 100 * r.max_drift_without_gps);
  std::printf("  odometer scale error per drive: mean %.3f %%, max %.3f %%, signed mean %+.3f %% "
              "(from the ground in %d of %d drives, %d keyframe pairs)\n",
              100 * r.mean_odometry_scale_error, 100 * r.max_odometry_scale_error,
              100 * r.mean_signed_odometry_scale_error, r.ground_scaled_sessions, r.sessions,
              r.ground_scale_pairs);
  // The same drives again with one thing changed, quietly and without the drift run.
  auto record_variant = [&](const char* name, const std::function<void(Recorder::Options*)>& change) {
    Recorder::Options variant = options;
    variant.measure_drift = false;
    variant.progress = false;
    change(&variant);
    absl::StatusOr<RecordSummary> summary = Recorder(variant).Record(spec, *world, (scratch / name).string());
    if (!summary.ok()) std::fprintf(stderr, "bench-sim: %s\n", std::string(summary.status().message()).c_str());
    return summary;
  };
  // The odometer's scale from GPS alone: what the ground's scale gains.
  const absl::StatusOr<RecordSummary> gps_run =
      record_variant("gps_scale", [](Recorder::Options* o) { o->ground_scale = false; });
  if (!gps_run.ok()) return 1;
  std::printf("  baseline, scale from GPS alone: scale error mean %.3f %%, max %.3f %%; error over 100 m mean %.3f m "
              "(%.2fx of it with the ground's)\n",
              100 * gps_run->mean_odometry_scale_error, 100 * gps_run->max_odometry_scale_error,
              gps_run->mean_error_100m_m, r.mean_error_100m_m / std::max(gps_run->mean_error_100m_m, 1e-9));

  // The bodies pitched against the road (load; 1 mrad sigma per drive): the ground takes the
  // plane under the body for the road, so the scale it gives is only as good as the pitch
  // the frontend estimates first; held level instead, as the baseline.
  const auto pitch_bodies = [](Recorder::Options* o) { o->drive.body_pitch_sigma_rad = kBenchBodyPitchSigmaRad; };
  const absl::StatusOr<RecordSummary> pitched_run = record_variant("pitched", pitch_bodies);
  if (!pitched_run.ok()) return 1;
  const absl::StatusOr<RecordSummary> held_run = record_variant("pitched_held_level", [&](Recorder::Options* o) {
    pitch_bodies(o);
    o->estimate_body_pitch = false;
  });
  if (!held_run.ok()) return 1;
  std::printf("  bodies pitched against the road (sigma %.1f mrad per drive), the pitch estimated (error mean %.3f mrad, "
              "max %.3f mrad; level bodies: mean %.3f mrad): scale error mean %.3f %%, max %.3f %%; error over 100 m mean "
              "%.3f m (%.2fx of it level, %.2fx of GPS alone's)\n",
              1e3 * kBenchBodyPitchSigmaRad, 1e3 * pitched_run->mean_body_pitch_error_rad,
              1e3 * pitched_run->max_body_pitch_error_rad, 1e3 * r.mean_body_pitch_error_rad,
              100 * pitched_run->mean_odometry_scale_error, 100 * pitched_run->max_odometry_scale_error,
              pitched_run->mean_error_100m_m, pitched_run->mean_error_100m_m / std::max(r.mean_error_100m_m, 1e-9),
              pitched_run->mean_error_100m_m / std::max(gps_run->mean_error_100m_m, 1e-9));
  std::printf("  baseline, the same bodies held level: scale error mean %.3f %%, max %.3f %%; error over 100 m mean %.3f m "
              "(%.2fx of it with the pitch estimated)\n\n",
              100 * held_run->mean_odometry_scale_error, 100 * held_run->max_odometry_scale_error,
              held_run->mean_error_100m_m, pitched_run->mean_error_100m_m / std::max(held_run->mean_error_100m_m, 1e-9));

  // Where the ground's scale goes wrong, on exact markings of drives of the same world.
  std::fprintf(stderr, "bench-sim: the ground scale's error by source...\n");
  const absl::StatusOr<GroundScaleBias> bias =
      MeasureGroundScaleBias(*world, options, kStudyDrives, kStudyDriveLengthM, options.seed);
  if (!bias.ok()) {
    std::fprintf(stderr, "bench-sim: %s\n", std::string(bias.status().message()).c_str());
    return 1;
  }
  std::printf("ground scale error by source (%d drives of %.0f m, %d keyframe pairs registered from all three; weighted\n"
              "mean, median): the registration on the true ground %+.4f %%, %+.4f %%; the markings projected exactly\n"
              "onto the plane under the car %+.4f %%, %+.4f %%; exact label images through the contour extractor\n"
              "%+.4f %%, %+.4f %%\n\n",
              kStudyDrives, kStudyDriveLengthM, bias->common_pairs, 100 * bias->true_ground.weighted_mean,
              100 * bias->true_ground.median, 100 * bias->plane.weighted_mean, 100 * bias->plane.median,
              100 * bias->extracted.weighted_mean, 100 * bias->extracted.median);

  bench::JsonReport json;
  json.AddString("world", spec.kind);
  json.Add("sessions", r.sessions);
  json.Add("km", r.km);
  json.Add("keyframes", r.keyframes);
  json.Add("keyframes_per_core_second", r.keyframes_per_core_second());
  json.Add("ms_per_keyframe", 1e3 * keyframe_s);
  json.Add("ms_per_keyframe_render", r.keyframes > 0 ? 1e3 * r.render_seconds / r.keyframes : 0.0);
  json.Add("ms_per_keyframe_contours", 1e3 * contour_s);
  json.Add("ms_per_keyframe_landmarks", r.keyframes > 0 ? 1e3 * r.landmark_seconds / r.keyframes : 0.0);
  json.Add("ms_per_keyframe_frontend", r.keyframes > 0 ? 1e3 * r.frontend_seconds / r.keyframes : 0.0);
  json.Add("baseline_findcontours_ms_per_keyframe", 1e3 * baseline_s);
  json.Add("contours_over_baseline", baseline_s > 0 ? contour_s / baseline_s : 0.0);
  json.Add("bytes_per_km", r.bytes_per_km());
  json.Add("bytes_per_km_contours", per_km(r.bytes_contours) * 1e3);
  json.Add("bytes_per_km_landmarks", per_km(r.bytes_landmarks) * 1e3);
  json.Add("bytes_per_km_observations", per_km(r.bytes_observations) * 1e3);
  json.Add("bytes_per_km_poses", per_km(r.bytes_poses) * 1e3);
  json.Add("bytes_per_km_gps_odometry", per_km(r.bytes_gps_odometry) * 1e3);
  json.Add("local_error_mean_m", r.mean_local_error_m);
  json.Add("local_error_max_m", r.max_local_error_m);
  json.Add("error_100m_mean_m", r.mean_error_100m_m);
  json.Add("error_100m_p95_m", r.p95_error_100m_m);
  json.Add("error_100m_forward_mean_m", r.mean_forward_error_100m_m);
  json.Add("error_100m_lateral_mean_m", r.mean_lateral_error_100m_m);
  json.Add("error_100m_vertical_mean_m", r.mean_vertical_error_100m_m);
  json.Add("drift_without_gps_mean", r.mean_drift_without_gps);
  json.Add("drift_without_gps_max", r.max_drift_without_gps);
  json.Add("odometry_scale_error_mean", r.mean_odometry_scale_error);
  json.Add("odometry_scale_error_max", r.max_odometry_scale_error);
  json.Add("odometry_scale_error_mean_signed", r.mean_signed_odometry_scale_error);
  json.Add("ground_scale_pairs", r.ground_scale_pairs);
  json.Add("gps_scale_odometry_scale_error_mean", gps_run->mean_odometry_scale_error);
  json.Add("gps_scale_odometry_scale_error_max", gps_run->max_odometry_scale_error);
  json.Add("gps_scale_error_100m_mean_m", gps_run->mean_error_100m_m);
  json.Add("pitched_body_pitch_sigma_rad", kBenchBodyPitchSigmaRad);
  json.Add("pitched_odometry_scale_error_mean", pitched_run->mean_odometry_scale_error);
  json.Add("pitched_odometry_scale_error_max", pitched_run->max_odometry_scale_error);
  json.Add("pitched_error_100m_mean_m", pitched_run->mean_error_100m_m);
  json.Add("pitched_body_pitch_error_mean_rad", pitched_run->mean_body_pitch_error_rad);
  json.Add("pitched_body_pitch_error_max_rad", pitched_run->max_body_pitch_error_rad);
  json.Add("level_body_pitch_error_mean_rad", r.mean_body_pitch_error_rad);
  json.Add("pitched_held_level_odometry_scale_error_mean", held_run->mean_odometry_scale_error);
  json.Add("pitched_held_level_odometry_scale_error_max", held_run->max_odometry_scale_error);
  json.Add("pitched_held_level_error_100m_mean_m", held_run->mean_error_100m_m);
  json.Add("ground_scale_study_pairs", bias->common_pairs);
  json.Add("ground_scale_error_true_ground", bias->true_ground.weighted_mean);
  json.Add("ground_scale_error_plane", bias->plane.weighted_mean);
  json.Add("ground_scale_error_exact_images", bias->extracted.weighted_mean);

  std::printf("knobs (one %.1f km drive each)       KB/km   error over 100 m (mean)   contour tolerance\n",
              absl::GetFlag(FLAGS_knob_km));
  std::string knobs_json = "[";
  for (const Knob& knob : Knobs()) {
    Recorder::Options knob_options = options;
    knob_options.sessions = 1;
    knob_options.km_per_session = absl::GetFlag(FLAGS_knob_km);
    knob_options.measure_drift = false;
    knob_options.progress = false;
    knob.apply(&knob_options);
    absl::StatusOr<RecordSummary> k = Recorder(knob_options).Record(spec, *world, (scratch / knob.name).string());
    if (!k.ok()) {
      std::printf("  %-30s failed: %s\n", knob.name.c_str(), std::string(k.status().message()).c_str());
      continue;
    }
    std::printf("  %-33s %6.1f   %10.3f m               %.1f px   %s\n", knob.name.c_str(), k->bytes_per_km() / 1e3,
                k->mean_error_100m_m, knob_options.contours.simplify_epsilon_px, knob.description.c_str());
    absl::StrAppendFormat(&knobs_json,
                          "%s{\"name\": \"%s\", \"bytes_per_km\": %.1f, \"error_100m_mean_m\": %.4f, "
                          "\"simplify_epsilon_px\": %.2f}",
                          knobs_json.size() > 1 ? ", " : "", knob.name, k->bytes_per_km(), k->mean_error_100m_m,
                          knob_options.contours.simplify_epsilon_px);
  }
  knobs_json += "]";
  json.AddRaw("knobs", knobs_json);
  fs::remove_all(scratch);
  const std::string out = absl::GetFlag(FLAGS_out);
  if (!out.empty()) {
    fs::create_directories(fs::path(out).parent_path());
    if (!json.Write(out)) std::fprintf(stderr, "bench-sim: cannot write %s\n", out.c_str());
    std::printf("\nwritten: %s\n", out.c_str());
  }
  return 0;
}

}  // namespace
}  // namespace semedge::vehicle_sim

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  return semedge::vehicle_sim::Main();
}
