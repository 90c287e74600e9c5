#include "clients/vehicle_sim/app/ground_scale_study.h"

#include <algorithm>
#include <cmath>
#include <optional>
#include <random>
#include <utility>
#include <vector>

#include "absl/strings/str_format.h"
#include "clients/vehicle_sim/contours/contour_extractor.h"
#include "clients/vehicle_sim/drive/drive_simulator.h"
#include "clients/vehicle_sim/frontend/ground_motion.h"
#include "clients/vehicle_sim/sensors/label_renderer.h"
#include "clients/vehicle_sim/sensors/pinhole.h"
#include "clients/vehicle_sim/world/geometry.h"
#include "common/submap/semantic_class.h"

namespace semedge::vehicle_sim {
namespace {

// Markings are looked up this far around the vehicle, m.
constexpr double kMarkingRadiusM = 40.0;
// Their outlines are followed along the ground at this spacing, m.
constexpr double kOutlineSpacingM = 0.25;
// Points nearer the camera than this are not projected, m.
constexpr double kMinDepthM = 0.5;

// One keyframe's markings seen the three ways.
struct Views {
  geo::Rigid3d enu_from_vehicle;
  std::vector<GroundPolyline> true_ground;
  std::vector<GroundPolyline> plane;
  std::vector<GroundPolyline> extracted;
};

// The marking's outline along the ground, closed (first point not repeated).
std::vector<Eigen::Vector3d> OutlineOnGround(const World& world, const Polyline3& outline) {
  if (outline.empty()) return {};
  Polyline2 ring;
  for (const Eigen::Vector3d& p : outline) ring.push_back(p.head<2>());
  ring.push_back(ring.front());
  ring = DensifyPolyline(ring, kOutlineSpacingM);
  ring.pop_back();
  std::vector<Eigen::Vector3d> dense;
  dense.reserve(ring.size());
  for (const Eigen::Vector2d& xy : ring) dense.emplace_back(xy.x(), xy.y(), world.GroundHeight(xy));
  return dense;
}

// The runs of consecutive `visible` indices of a ring of n points: the whole ring (closed)
// where all are, else the open runs between the others.
std::vector<std::pair<std::vector<size_t>, bool>> VisibleRuns(const std::vector<bool>& visible) {
  const size_t n = visible.size();
  std::vector<std::pair<std::vector<size_t>, bool>> runs;
  const auto hidden = std::find(visible.begin(), visible.end(), false);
  if (hidden == visible.end()) {
    std::vector<size_t> all(n);
    for (size_t k = 0; k < n; ++k) all[k] = k;
    runs.emplace_back(std::move(all), true);
    return runs;
  }
  const size_t start = static_cast<size_t>(hidden - visible.begin());
  std::vector<size_t> run;
  for (size_t k = 1; k <= n; ++k) {
    const size_t i = (start + k) % n;
    if (visible[i]) {
      run.push_back(i);
    } else {
      if (run.size() >= 2) runs.emplace_back(run, false);
      run.clear();
    }
  }
  return runs;
}

GroundScaleBias::Source Summarize(const std::vector<double>& errors, const std::vector<double>& sigmas) {
  GroundScaleBias::Source source;
  if (errors.empty()) return source;
  double weight_sum = 0.0;
  double weighted_sum = 0.0;
  for (size_t i = 0; i < errors.size(); ++i) {
    const double weight = 1.0 / (sigmas[i] * sigmas[i]);
    weight_sum += weight;
    weighted_sum += weight * errors[i];
  }
  source.weighted_mean = weighted_sum / weight_sum;
  std::vector<double> sorted = errors;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  source.median = sorted[sorted.size() / 2];
  return source;
}

}  // namespace

std::string GroundScaleBias::BriefReport() const {
  return absl::StrFormat(
      "ground scale error by source over %d of %d keyframe pairs (weighted mean, median): true ground %+.4f %%, "
      "%+.4f %%; plane under the car %+.4f %%, %+.4f %%; exact images extracted %+.4f %%, %+.4f %%",
      common_pairs, pairs, 100 * true_ground.weighted_mean, 100 * true_ground.median, 100 * plane.weighted_mean,
      100 * plane.median, 100 * extracted.weighted_mean, 100 * extracted.median);
}

absl::StatusOr<GroundScaleBias> MeasureGroundScaleBias(const World& world, const Recorder::Options& options,
                                                       int drives, double length_m, uint64_t seed) {
  if (drives < 1) return absl::InvalidArgumentError(absl::StrFormat("drives: %d, need >= 1", drives));
  if (!(length_m > 0.0)) return absl::InvalidArgumentError(absl::StrFormat("length_m: %g, need > 0", length_m));
  const submap::CameraCalibration& calibration = options.calibration;
  absl::StatusOr<PinholeCamera> camera = PinholeCamera::Create(calibration);
  if (!camera.ok()) return camera.status();
  absl::StatusOr<LabelRenderer> renderer = LabelRenderer::Create(world, calibration, LabelRenderer::ExactOptions());
  if (!renderer.ok()) return renderer.status();
  ContourExtractor::Options contour_options = options.contours;
  contour_options.first_row_px = ContourExtractionRow(options);
  absl::StatusOr<ContourExtractor> extractor = ContourExtractor::Create(contour_options);
  if (!extractor.ok()) return extractor.status();
  if (absl::Status valid = options.ground_motion.Validate(); !valid.ok()) return valid;
  const GroundMotion ground(calibration, options.ground_motion);
  const geo::Rigid3d vehicle_from_camera = calibration.camera_from_vehicle.Inverse();

  GroundScaleBias bias;
  std::vector<double> errors[3];
  std::vector<double> sigmas[3];
  for (int d = 0; d < drives; ++d) {
    std::mt19937_64 rng(seed * 1'000'003 + static_cast<uint64_t>(d));
    DriveSimulator::Options drive_options = options.drive;
    drive_options.length_m = length_m;
    absl::StatusOr<Drive> drive = DriveSimulator(drive_options).Simulate(world, rng);
    if (!drive.ok()) return drive.status();
    std::mt19937_64 render_rng(rng());
    std::vector<Views> keyframes;
    for (const FrameTruth& frame : drive->frames) {
      if (!keyframes.empty() &&
          (frame.enu_from_vehicle.translation - keyframes.back().enu_from_vehicle.translation).norm() <
              options.keyframe_spacing_m) {
        continue;
      }
      Views views;
      views.enu_from_vehicle = frame.enu_from_vehicle;
      const geo::Rigid3d enu_from_camera = frame.enu_from_vehicle * vehicle_from_camera;
      const geo::Rigid3d camera_from_enu = enu_from_camera.Inverse();
      const geo::Rigid3d vehicle_from_enu = frame.enu_from_vehicle.Inverse();
      std::vector<submap::Contour> projected;
      for (const MarkingId id : world.MarkingsNear(frame.enu_from_vehicle.translation.head<2>(), kMarkingRadiusM)) {
        const Marking& marking = world.marking(id);
        const std::optional<submap::SemanticClass> semantic_class =
            submap::ParseSemanticClassName(EdgeClassName(marking.edge_class));
        if (!semantic_class) continue;
        const std::vector<Eigen::Vector3d> outline = OutlineOnGround(world, marking.outline_in_enu);
        std::vector<bool> visible(outline.size());
        std::vector<Eigen::Vector2d> pixels(outline.size());
        std::vector<std::optional<Eigen::Vector2d>> in_vehicle(outline.size());
        for (size_t k = 0; k < outline.size(); ++k) {
          in_vehicle[k] = (vehicle_from_enu * outline[k]).head<2>();
          const Eigen::Vector3d in_camera = camera_from_enu * outline[k];
          if (in_camera.z() < kMinDepthM) continue;
          pixels[k] = camera->Project(in_camera);
          visible[k] = pixels[k].x() >= 0 && pixels[k].x() <= calibration.width_px &&
                       pixels[k].y() >= contour_options.first_row_px && pixels[k].y() <= calibration.height_px;
        }
        for (const auto& [run, closed] : VisibleRuns(visible)) {
          submap::Contour contour;
          contour.semantic_class = *semantic_class;
          contour.closed = closed;
          std::vector<std::optional<Eigen::Vector2d>> run_in_vehicle;
          for (const size_t k : run) {
            contour.points_px.push_back(pixels[k]);
            run_in_vehicle.push_back(in_vehicle[k]);
          }
          projected.push_back(std::move(contour));
          for (GroundPolyline& piece : ground.InRange(*semantic_class, closed, run_in_vehicle)) {
            views.true_ground.push_back(std::move(piece));
          }
        }
      }
      views.plane = ground.Project(projected);
      const LabelImage labels = renderer->Render(enu_from_camera, /*other_cars=*/{}, render_rng);
      absl::StatusOr<ContourSet> contours = extractor->Extract(labels.labels);
      if (!contours.ok()) return contours.status();
      views.extracted = ground.Project(contours->contours);
      keyframes.push_back(std::move(views));
    }

    for (size_t k = 1; k < keyframes.size(); ++k) {
      const geo::Rigid3d b_in_a = keyframes[k - 1].enu_from_vehicle.Inverse() * keyframes[k].enu_from_vehicle;
      PlanarMotion truth;
      truth.translation_m = b_in_a.translation.head<2>();
      const Eigen::Vector3d x_axis = b_in_a.rotation * Eigen::Vector3d::UnitX();
      truth.yaw_rad = std::atan2(x_axis.y(), x_axis.x());
      PlanarMotion guess = truth;
      guess.translation_m *= 1.01;
      const double squared_m2 = truth.translation_m.squaredNorm();
      ++bias.pairs;
      GroundMotionEstimate estimates[3] = {
          ground.Estimate(keyframes[k - 1].true_ground, keyframes[k].true_ground, guess),
          ground.Estimate(keyframes[k - 1].plane, keyframes[k].plane, guess),
          ground.Estimate(keyframes[k - 1].extracted, keyframes[k].extracted, guess),
      };
      if (!estimates[0].success || !estimates[1].success || !estimates[2].success) continue;
      ++bias.common_pairs;
      for (int source = 0; source < 3; ++source) {
        errors[source].push_back(estimates[source].b_in_a.translation_m.dot(truth.translation_m) / squared_m2 - 1.0);
        sigmas[source].push_back(estimates[source].forward_sigma_m / std::sqrt(squared_m2));
      }
    }
  }
  bias.true_ground = Summarize(errors[0], sigmas[0]);
  bias.plane = Summarize(errors[1], sigmas[1]);
  bias.extracted = Summarize(errors[2], sigmas[2]);
  return bias;
}

}  // namespace semedge::vehicle_sim
