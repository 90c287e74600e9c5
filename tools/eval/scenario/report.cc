#include "tools/eval/scenario/report.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "common/geo/tile_math.h"
#include "tools/eval/metrics/accuracy_json.h"
#include "tools/eval/metrics/coverage.h"
#include "tools/eval/metrics/dash_recall.h"
#include "tools/eval/metrics/edge.h"
#include "tools/eval/metrics/edge_accuracy.h"
#include "tools/eval/metrics/gps_bound.h"
#include "tools/eval/metrics/session_agreement.h"
#include "tools/eval/metrics/trajectory.h"
#include "tools/eval/scenario/plot.h"

namespace semedge::eval {
namespace {

namespace fs = std::filesystem;

// How far ahead of a keyframe its camera sees the ground it reports, and how wide: the
// footprint used for "the area seen by at least one keyframe".
constexpr double kFootprintAheadM = 15.0;
constexpr double kFootprintRadiusM = 17.0;
// Tiles with fewer keyframes are left out of the per-tile keyframe alignment.
constexpr int kMinKeyframesPerAlignedTile = 10;

// The ground truth's edges, or only the dashes of dashed lines (closed outlines).
std::vector<Edge> GroundTruth(const vehicle_sim::World& world, bool dashes_only = false) {
  std::vector<Edge> edges;
  for (const vehicle_sim::GroundTruthEdge& gt : world.GroundTruthEdges()) {
    if (dashes_only && gt.edge_type != vehicle_sim::EdgeType::kDash) continue;
    Edge edge;
    edge.edge_class = vehicle_sim::EdgeClassName(gt.edge_class);
    edge.closed = gt.closed;
    edge.points = gt.points_in_enu;
    edges.push_back(std::move(edge));
  }
  return edges;
}

nlohmann::json DashesToJson(const DashRecall& dashes) {
  return {{"seen", dashes.seen},
          {"separate", dashes.separate},
          {"merged", dashes.merged},
          {"missed", dashes.missed},
          {"recall", dashes.seen > 0 ? nlohmann::json(dashes.recall()) : nlohmann::json()}};
}

// The name ("16/x/y") of a processing tile's id as processing_tile_of (below) makes it.
std::string ProcessingTileName(TileId tile) {
  return geo::TileKey{geo::kProcessingZoom, tile.value >> 32, tile.value & 0xffffffff}.ToString();
}

// The index of `threshold_m` among `thresholds_m` (the first where it is missing).
size_t ThresholdIndex(const std::vector<double>& thresholds_m, double threshold_m) {
  const auto it = std::find(thresholds_m.begin(), thresholds_m.end(), threshold_m);
  return it == thresholds_m.end() ? 0 : static_cast<size_t>(it - thresholds_m.begin());
}

// The session of a keyframe's submap id ("session:sequence").
std::string SessionOf(const std::string& submap_id) { return submap_id.substr(0, submap_id.find(':')); }

std::vector<Eigen::Vector2d> Footprints(const std::vector<KeyframePose>& poses) {
  std::vector<Eigen::Vector2d> centres;
  centres.reserve(poses.size());
  for (const KeyframePose& pose : poses) {
    const Eigen::Vector3d forward = pose.rotation * Eigen::Vector3d::UnitX();
    centres.push_back(pose.position.head<2>() + kFootprintAheadM * forward.head<2>().normalized());
  }
  return centres;
}

std::vector<Edge> MapEdges(const std::vector<ScenarioResult::MapEdge>& edges) {
  std::vector<Edge> out;
  out.reserve(edges.size());
  for (const ScenarioResult::MapEdge& edge : edges) {
    Edge e;
    e.edge_class = edge.edge_class;
    e.closed = edge.closed;
    e.points = edge.points;
    out.push_back(std::move(e));
  }
  return out;
}

Trajectory ToTrajectory(const std::vector<KeyframePose>& poses) {
  Trajectory trajectory;
  for (const KeyframePose& pose : poses) trajectory.push_back({pose.stamp_ns, pose.position, pose.rotation});
  return trajectory;
}

// The distribution of the keyframes' orientation error about each vehicle axis, before and
// after the merge: the share of keyframes within x mrad, up to the 98th percentile of all
// errors (the rest would squeeze the curves). Nothing is drawn without keyframes.
absl::Status SaveRotationErrorPicture(const RotationErrorStats& frontend,
                                      const RotationErrorStats& merged,
                                      const std::string& path,
                                      Report* report) {
  std::vector<double> all_mrad;
  for (const RotationErrorStats* stats : {&frontend, &merged}) {
    for (const Eigen::Vector3d& error : stats->errors_rad) {
      for (int axis = 0; axis < 3; ++axis) all_mrad.push_back(1e3 * std::abs(error[axis]));
    }
  }
  if (all_mrad.empty()) return absl::OkStatus();
  std::sort(all_mrad.begin(), all_mrad.end());
  const double x_max_mrad = all_mrad[static_cast<size_t>(0.98 * (all_mrad.size() - 1))];
  if (!(x_max_mrad > 0.0)) return absl::OkStatus();
  constexpr int kSteps = 40;
  const char* const kAxes[] = {"roll", "pitch", "yaw"};
  const cv::Scalar kColours[] = {cv::Scalar(40, 40, 200), cv::Scalar(30, 140, 30), cv::Scalar(200, 80, 30)};
  std::vector<Curve> curves;
  for (const auto& [name, stats] : {std::pair{"frontend", &frontend}, std::pair{"merged", &merged}}) {
    if (stats->errors_rad.empty()) continue;
    for (int axis = 0; axis < 3; ++axis) {
      std::vector<double> errors_mrad;
      for (const Eigen::Vector3d& error : stats->errors_rad) errors_mrad.push_back(1e3 * std::abs(error[axis]));
      std::sort(errors_mrad.begin(), errors_mrad.end());
      Curve curve;
      curve.label = absl::StrCat(name, ", ", kAxes[axis]);
      // The merged curves in full colour, the frontend's paler.
      curve.colour = stats == &merged ? kColours[axis] : 0.45 * kColours[axis] + 0.55 * cv::Scalar(255, 255, 255);
      for (int step = 0; step <= kSteps; ++step) {
        const double x = x_max_mrad * step / kSteps;
        const auto within = std::upper_bound(errors_mrad.begin(), errors_mrad.end(), x) - errors_mrad.begin();
        curve.x.push_back(x);
        curve.y.push_back(static_cast<double>(within) / static_cast<double>(errors_mrad.size()));
      }
      curves.push_back(std::move(curve));
    }
  }
  if (absl::Status s = SaveCurves(curves, 1.0, "keyframes within an orientation error, by vehicle axis",
                                  "absolute error, mrad", "share", path);
      !s.ok()) {
    return s;
  }
  report->pictures.push_back(path);
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<Report> WriteReport(const ScenarioOptions& options, const ScenarioResult& result,
                                   const vehicle_sim::World& world) {
  const fs::path out(options.out_dir);
  Report report;

  // Ground truth seen by the sessions: coverage per session gives each edge's session count.
  std::vector<Edge> ground_truth = GroundTruth(world);
  std::map<std::string, std::vector<KeyframePose>> truth_by_session;
  for (const KeyframePose& pose : result.truth) truth_by_session[SessionOf(pose.submap_id)].push_back(pose);
  absl::StatusOr<Coverage> seen = Coverage::FromDisks(Footprints(result.truth), kFootprintRadiusM);
  if (!seen.ok()) return seen.status();
  std::vector<Coverage> per_session;
  for (const auto& [session, poses] : truth_by_session) {
    absl::StatusOr<Coverage> coverage = Coverage::FromDisks(Footprints(poses), kFootprintRadiusM);
    if (!coverage.ok()) return coverage.status();
    per_session.push_back(std::move(*coverage));
  }
  for (Edge& edge : ground_truth) {
    for (const Coverage& coverage : per_session) {
      if (std::any_of(edge.points.begin(), edge.points.end(),
                      [&](const Eigen::Vector3d& p) { return coverage.Contains(p.head<2>()); })) {
        ++edge.sessions;
      }
    }
  }
  const double sigma_bias_m = options.record.gps.sigma_bias_m;
  absl::StatusOr<std::vector<int>> counts = GroundTruthSessionCounts(ground_truth, *seen, EdgeSampler::Options());
  if (!counts.ok()) return counts.status();
  absl::StatusOr<double> gps_bound = GpsBound(*counts, sigma_bias_m);
  absl::StatusOr<EdgeAccuracy> gt_only = EvaluateEdges(ground_truth, {}, *seen, EdgeEvalOptions());
  if (!gt_only.ok()) return gt_only.status();
  const double gt_seen_length_m = gt_only->all().gt_length_m;

  // Map edges against the ground truth: absolute, and relative (each processing tile
  // rigidly aligned first: the shape, free of the remaining GPS offset).
  const TileOfFn processing_tile_of = [&world](const Eigen::Vector2d& point_m) {
    const vehicle_sim::GeodeticPoint p = world.frame().ToGeodetic(Eigen::Vector3d(point_m.x(), point_m.y(), 0.0));
    const geo::TileKey tile = geo::TileContaining(p.longitude_deg, p.latitude_deg, geo::kProcessingZoom);
    return TileId{tile.x * (int64_t{1} << 32) + tile.y};
  };
  std::optional<EdgeAccuracy> absolute;
  std::optional<RelativeAccuracy> relative;
  // Dashes found as outlines of their own, where the map is (absolute) and after each tile's
  // alignment (relative).
  const DashRecallOptions dash_options;
  std::optional<DashRecall> dashes_absolute, dashes_relative;
  if (result.reconstructed) {
    const std::vector<Edge> reconstructed = MapEdges(result.edges);
    EdgeEvalOptions eval_options;
    eval_options.export_sample_errors = true;
    absl::StatusOr<EdgeAccuracy> computed = EvaluateEdges(ground_truth, reconstructed, *seen, eval_options);
    if (!computed.ok()) return computed.status();
    absolute = std::move(*computed);
    RelativeEvalOptions relative_options;
    relative_options.tile_of = processing_tile_of;
    absl::StatusOr<RelativeAccuracy> aligned =
        EvaluateEdgesRelative(ground_truth, reconstructed, *seen, relative_options);
    if (!aligned.ok()) return aligned.status();
    relative = std::move(*aligned);
    const std::vector<Edge> truth_dashes = GroundTruth(world, /*dashes_only=*/true);
    absl::StatusOr<DashRecall> found = DashesFound(truth_dashes, reconstructed, *seen, dash_options);
    if (!found.ok()) return found.status();
    dashes_absolute = *found;
    found = DashesFound(truth_dashes, MoveEdgesByTile(reconstructed, *relative, relative_options), *seen,
                        dash_options);
    if (!found.ok()) return found.status();
    dashes_relative = *found;
  }

  // The relative map accuracy of each processing tile, the worst F1@0.1 first, beside the
  // number of groups the merge left joined by GPS alone there (one where the merge did not say),
  // and pooled over the tiles of one group and those of several: how much of what the map
  // lacks lies where GPS alone placed parts of a tile against each other.
  const size_t headline_k = relative ? ThresholdIndex(relative->accuracy.thresholds_m, 0.1) : 0;
  nlohmann::json tiles_accuracy = nlohmann::json::array();
  nlohmann::json groups_accuracy;
  if (relative) {
    const std::vector<double>& thresholds = relative->accuracy.thresholds_m;
    std::vector<std::pair<std::string, const ClassAccuracy*>> tiles;
    for (const auto& [tile, accuracy] : relative->accuracy.tiles) tiles.emplace_back(ProcessingTileName(tile), &accuracy);
    const auto f1_of = [&](const ClassAccuracy* a) { return std::isnan(a->f1[headline_k]) ? 2.0 : a->f1[headline_k]; };
    std::stable_sort(tiles.begin(), tiles.end(), [&](const auto& a, const auto& b) { return f1_of(a.second) < f1_of(b.second); });
    std::vector<const ClassAccuracy*> one_group, several_groups;
    for (const auto& [name, accuracy] : tiles) {
      nlohmann::json entry = ClassAccuracyToJson(*accuracy, thresholds);
      entry["tile"] = name;
      const auto groups = result.joined_groups.find(name);
      const int num_groups = groups != result.joined_groups.end() ? groups->second : 1;
      if (groups != result.joined_groups.end()) entry["joined_groups"] = num_groups;
      (num_groups > 1 ? several_groups : one_group).push_back(accuracy);
      tiles_accuracy.push_back(std::move(entry));
    }
    for (const auto& [key, parts] : {std::pair{"one_group", &one_group}, std::pair{"several_groups", &several_groups}}) {
      nlohmann::json pooled = ClassAccuracyToJson(PoolAccuracies(*parts, thresholds.size()), thresholds);
      pooled["tiles"] = parts->size();
      groups_accuracy[key] = std::move(pooled);
    }
  }

  // Trajectories.
  const Trajectory truth = ToTrajectory(result.truth);
  const Trajectory frontend = ToTrajectory(result.frontend);
  fs::create_directories(out / "trajectories");
  if (absl::Status s = WriteTum((out / "trajectories" / "truth.tum").string(), truth); !s.ok()) return s;
  if (absl::Status s = WriteTum((out / "trajectories" / "frontend.tum").string(), frontend); !s.ok()) return s;
  absl::StatusOr<AteResult> ate = ComputeAte(truth, frontend, AteOptions());
  if (!ate.ok()) return ate.status();
  std::optional<AteResult> merged_ate;
  if (!result.merged.empty()) {
    const Trajectory merged = ToTrajectory(result.merged);
    if (absl::Status s = WriteTum((out / "trajectories" / "merged.tum").string(), merged); !s.ok()) return s;
    absl::StatusOr<AteResult> computed = ComputeAte(truth, merged, AteOptions());
    if (!computed.ok()) return computed.status();
    merged_ate = std::move(*computed);
  }

  // The horizontal positions of the truth and of `poses` (in the truth's order).
  const auto horizontal_positions = [&](const std::vector<KeyframePose>& poses) {
    std::pair<std::vector<Eigen::Vector2d>, std::vector<Eigen::Vector2d>> positions;
    for (size_t i = 0; i < poses.size(); ++i) {
      positions.first.push_back(result.truth[i].position.head<2>());
      positions.second.push_back(poses[i].position.head<2>());
    }
    return positions;
  };

  // Keyframe orientations against the truth (no alignment: the frames share gravity and
  // north), by vehicle axis.
  const auto rotation_errors = [&](const std::vector<KeyframePose>& poses) -> absl::StatusOr<RotationErrorStats> {
    std::vector<Eigen::Quaterniond> reference;
    std::vector<Eigen::Quaterniond> estimate;
    for (size_t i = 0; i < poses.size(); ++i) {
      reference.push_back(result.truth[i].rotation);
      estimate.push_back(poses[i].rotation);
    }
    return ComputeRotationErrors(reference, estimate);
  };
  const auto rotation_json = [](const RotationErrorStats& stats) {
    if (stats.count == 0) return nlohmann::json();
    return nlohmann::json{{"roll_mean_abs_mrad", 1e3 * stats.mean_abs_rad.x()},
                          {"pitch_mean_abs_mrad", 1e3 * stats.mean_abs_rad.y()},
                          {"yaw_mean_abs_mrad", 1e3 * stats.mean_abs_rad.z()},
                          {"rms_angle_mrad", 1e3 * stats.rms_angle_rad},
                          {"keyframes", stats.count}};
  };
  absl::StatusOr<RotationErrorStats> frontend_rotation_stats = rotation_errors(result.frontend);
  if (!frontend_rotation_stats.ok()) return frontend_rotation_stats.status();
  absl::StatusOr<RotationErrorStats> merged_rotation_stats = rotation_errors(result.merged);
  if (!merged_rotation_stats.ok()) return merged_rotation_stats.status();
  const nlohmann::json frontend_rotation = rotation_json(*frontend_rotation_stats);
  const nlohmann::json merged_rotation = rotation_json(*merged_rotation_stats);

  // Keyframe positions within each processing tile, rigidly aligned per tile: the shape
  // error the poses bring into the map (before and after merge).
  const auto tile_relative = [&](const std::vector<KeyframePose>& poses) -> absl::StatusOr<nlohmann::json> {
    if (poses.empty()) return nlohmann::json();
    const auto [reference, estimate] = horizontal_positions(poses);
    absl::StatusOr<TileAlignedErrors> errors =
        TileAlignedPointErrors(reference, estimate, processing_tile_of, kMinKeyframesPerAlignedTile);
    if (!errors.ok()) return errors.status();
    const ErrorStats stats = ComputeErrorStats(errors->errors_m);
    // Every tile, the worst first: where the poses bend the map.
    std::vector<TileAlignedErrors::Tile> tiles = errors->tiles;
    std::stable_sort(tiles.begin(), tiles.end(),
                     [](const TileAlignedErrors::Tile& a, const TileAlignedErrors::Tile& b) { return a.mean_m > b.mean_m; });
    nlohmann::json per_tile = nlohmann::json::array();
    for (const TileAlignedErrors::Tile& tile : tiles) {
      const std::string name = ProcessingTileName(tile.tile);
      nlohmann::json entry = {
          {"tile", name}, {"keyframes", tile.num_points}, {"mean_m", tile.mean_m}, {"max_m", tile.max_m}};
      const auto groups = result.joined_groups.find(name);
      if (groups != result.joined_groups.end()) entry["joined_groups"] = groups->second;
      const auto gap = result.nearest_group_gap_m.find(name);
      if (gap != result.nearest_group_gap_m.end()) entry["nearest_group_gap_m"] = gap->second;
      per_tile.push_back(std::move(entry));
    }
    return nlohmann::json{{"mean_m", stats.mean_m}, {"median_m", stats.median_m}, {"rmse_m", stats.rmse_m},
                          {"max_m", stats.max_m}, {"keyframes", stats.count}, {"tiles", errors->num_tiles},
                          {"per_tile", per_tile}};
  };
  absl::StatusOr<nlohmann::json> frontend_relative = tile_relative(result.frontend);
  if (!frontend_relative.ok()) return frontend_relative.status();
  absl::StatusOr<nlohmann::json> merged_relative = tile_relative(result.merged);
  if (!merged_relative.ok()) return merged_relative.status();

  // Where sessions drive the same road: how far the poses place each session against the
  // others nearby, against the truth (free of what they share, such as a tile's common GPS
  // error).
  std::vector<int> session_of_keyframe;
  {
    std::map<std::string, int> session_index;
    for (const KeyframePose& pose : result.truth) {
      session_of_keyframe.push_back(
          session_index.emplace(SessionOf(pose.submap_id), session_index.size()).first->second);
    }
  }
  const auto session_agreement = [&](const std::vector<KeyframePose>& poses) -> absl::StatusOr<nlohmann::json> {
    if (poses.empty()) return nlohmann::json();
    const auto [reference, estimate] = horizontal_positions(poses);
    const SessionAgreementOptions agreement_options;
    absl::StatusOr<SessionAgreement> agreement =
        InterSessionAgreement(reference, estimate, session_of_keyframe, agreement_options);
    if (!agreement.ok()) return agreement.status();
    // No two sessions on one road: nothing to say (null, not a perfect zero).
    if (agreement->errors_m.empty()) return nlohmann::json();
    const ErrorStats stats = ComputeErrorStats(agreement->errors_m);
    return nlohmann::json{{"mean_m", stats.mean_m},
                          {"median_m", stats.median_m},
                          {"rmse_m", stats.rmse_m},
                          {"max_m", stats.max_m},
                          {"pairs", stats.count},
                          {"keyframes_paired", agreement->num_keyframes_paired},
                          {"radius_m", agreement_options.radius_m}};
  };
  absl::StatusOr<nlohmann::json> frontend_agreement = session_agreement(result.frontend);
  if (!frontend_agreement.ok()) return frontend_agreement.status();
  absl::StatusOr<nlohmann::json> merged_agreement = session_agreement(result.merged);
  if (!merged_agreement.ok()) return merged_agreement.status();

  // report.json
  nlohmann::json& j = report.json;
  j["mode"] = result.mode;
  j["map_from"] = MapPosesName(result.map_from);
  nlohmann::json bbox;
  if (options.world.kind == "osm") {
    bbox = {options.world.min_longitude_deg, options.world.min_latitude_deg, options.world.max_longitude_deg,
            options.world.max_latitude_deg};
  }
  j["scenario"] = {{"world", options.world.kind == "osm" ? options.world.osm_path : std::string("builtin")},
                   {"bbox", bbox},
                   {"sessions", options.record.sessions},
                   {"seed", options.record.seed},
                   {"gps_sigma_m", sigma_bias_m},
                   {"km_driven", result.record.km},
                   {"keyframes", static_cast<int64_t>(result.frontend.size())}};
  // Without a reconstruction the accuracy of map edges is not measured (null), never faked.
  j["accuracy"] = {{"absolute", absolute ? AccuracyToJson(*absolute) : nlohmann::json()},
                   {"relative", relative ? AccuracyToJson(relative->accuracy) : nlohmann::json()}};
  if (relative) {
    j["accuracy"]["relative_tiles"] = {{"aligned", relative->num_tiles_aligned},
                                       {"unaligned", relative->num_tiles_unaligned}};
    j["accuracy"]["relative_per_tile"] = tiles_accuracy;
    j["accuracy"]["relative_by_groups"] = groups_accuracy;
    j["accuracy"]["dashes"] = {{"absolute", DashesToJson(*dashes_absolute)},
                               {"relative", DashesToJson(*dashes_relative)},
                               {"tolerance_m", dash_options.tolerance_m}};
  }
  j["map"] = {{"edges", result.edges.size()}};
  j["gps_bound_m"] = gps_bound.ok() ? nlohmann::json(*gps_bound) : nlohmann::json();
  j["trajectory"] = {{"ate_frontend_m", ate->unaligned.rmse_m},
                     {"ate_frontend_aligned_m", ate->has_alignment ? nlohmann::json(ate->aligned.rmse_m) : nlohmann::json()},
                     {"ate_merged_m", merged_ate ? nlohmann::json(merged_ate->unaligned.rmse_m) : nlohmann::json()},
                     {"ate_merged_aligned_m", merged_ate && merged_ate->has_alignment
                                                  ? nlohmann::json(merged_ate->aligned.rmse_m)
                                                  : nlohmann::json()},
                     {"relative_frontend", *frontend_relative},
                     {"relative_merged", *merged_relative},
                     {"inter_session_frontend", *frontend_agreement},
                     {"inter_session_merged", *merged_agreement},
                     {"rotation_frontend", frontend_rotation},
                     {"rotation_merged", merged_rotation},
                     {"registration_success", merged_ate ? nlohmann::json(result.registration_success())
                                                         : nlohmann::json()},
                     {"tiles_merged", result.tiles_merged},
                     {"inter_session_pairs_tried", result.inter_session_pairs_tried},
                     {"inter_session_pairs_covered", result.inter_session_pairs_covered},
                     {"inter_session_closures_accepted", result.inter_session_closures_accepted}};
  const double km = std::max(result.record.km, 1e-9);
  j["bandwidth"] = {{"bytes_per_km", result.bytes_stored / km},
                    {"parts",
                     {{"contours", result.record.bytes_contours / km},
                      {"landmarks", result.record.bytes_landmarks / km},
                      {"observations", result.record.bytes_observations / km},
                      {"poses", result.record.bytes_poses / km},
                      {"gps_odometry", result.record.bytes_gps_odometry / km}}}};
  nlohmann::json runtime = nlohmann::json::object();
  for (const auto& [stage, seconds] : result.runtime_s) runtime[stage] = seconds;
  runtime["total"] = result.total_s;
  j["runtime_s"] = runtime;
  j["peak_rss_mib"] = result.peak_rss_mib;
  j["stages"] = {{"run", result.stages_run}, {"missing", result.stages_missing}};
  j["ground_truth"] = {{"seen_length_m", gt_seen_length_m}, {"edges", ground_truth.size()}};
  j["storage"] = {{"submaps", result.submaps_stored}, {"bytes", result.bytes_stored},
                  {"jobs", result.jobs_by_kind_and_state}};
  {
    std::ofstream file(out / "report.json");
    file << j.dump(2) << "\n";
    if (!file) return absl::InternalError((out / "report.json").string() + ": cannot write");
  }

  // Pictures: the map area with ground truth and the frontend's keyframes coloured by error.
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(INFINITY), hi = Eigen::Vector2d::Constant(-INFINITY);
  for (const KeyframePose& p : result.truth) {
    lo = lo.cwiseMin(p.position.head<2>());
    hi = hi.cwiseMax(p.position.head<2>());
  }
  lo.array() -= 40.0;
  hi.array() += 40.0;
  MapCanvas canvas(lo, hi, 1800);
  for (const Edge& edge : ground_truth) {
    std::vector<Eigen::Vector2d> points;
    for (const Eigen::Vector3d& p : edge.points) points.push_back(p.head<2>());
    const bool boundary = edge.edge_class == "drivable_area";
    canvas.Polyline(points, boundary ? cv::Scalar(120, 120, 120) : cv::Scalar(200, 170, 150), 1, edge.closed);
  }
  constexpr double kErrorScaleM = 3.0;
  // The keyframes as the backend has them: merged where the merge ran, else the frontend's.
  const std::vector<KeyframePose>& shown = merged_ate ? result.merged : result.frontend;
  const AteResult& shown_ate = merged_ate ? *merged_ate : *ate;
  for (size_t i = 0; i < shown_ate.unaligned_errors_m.size() && i < shown.size(); ++i) {
    canvas.Dot(shown[i].position.head<2>(), ErrorColour(shown_ate.unaligned_errors_m[i], kErrorScaleM), 2);
  }
  canvas.Title(absl::StrFormat("%s: %d sessions, %.1f km; %s keyframes coloured by position error (ATE %.2f m)",
                               options.world.kind, options.record.sessions, result.record.km,
                               merged_ate ? "merged" : "frontend", shown_ate.unaligned.rmse_m));
  canvas.Legend({{"ground truth: drivable-area boundary", cv::Scalar(120, 120, 120)},
                 {"ground truth: markings", cv::Scalar(200, 170, 150)}});
  canvas.ErrorScale(kErrorScaleM, "keyframe position error");
  const std::string map_png = (out / "map.png").string();
  if (absl::Status s = canvas.Save(map_png); !s.ok()) return s;
  report.pictures.push_back(map_png);
  const std::string hist_png = (out / "keyframe_error_histogram.png").string();
  if (absl::Status s = SaveHistogram(ate->unaligned_errors_m, kErrorScaleM, 30,
                                     "frontend keyframe position error (before merge)", "error, m", hist_png);
      !s.ok()) {
    return s;
  }
  report.pictures.push_back(hist_png);
  if (merged_ate) {
    const std::string merged_png = (out / "merged_keyframe_error_histogram.png").string();
    if (absl::Status s = SaveHistogram(merged_ate->unaligned_errors_m, kErrorScaleM, 30,
                                       "merged keyframe position error (after merge)", "error, m", merged_png);
        !s.ok()) {
      return s;
    }
    report.pictures.push_back(merged_png);
  }
  if (absolute) {
    // The map itself: reconstructed samples coloured by their distance to the ground truth.
    constexpr double kEdgeErrorScaleM = 0.5;
    MapCanvas edges_canvas(lo, hi, 2400);
    for (const Edge& edge : ground_truth) {
      std::vector<Eigen::Vector2d> points;
      for (const Eigen::Vector3d& p : edge.points) points.push_back(p.head<2>());
      edges_canvas.Polyline(points, cv::Scalar(200, 200, 200), 1, edge.closed);
    }
    std::vector<double> sample_errors;
    for (const SampleError& sample : absolute->rec_errors) {
      const double error = std::isfinite(sample.horizontal_m) ? sample.horizontal_m : kEdgeErrorScaleM;
      edges_canvas.Dot(sample.point_m.head<2>(), ErrorColour(error, kEdgeErrorScaleM), 1);
      sample_errors.push_back(error);
    }
    const ClassAccuracy& all = absolute->all();
    edges_canvas.Title(absl::StrFormat("map edges (%d) coloured by distance to the ground truth: mean %.3f m, "
                                       "F1@0.1 m %.3f, F1@0.5 m %.3f",
                                       result.edges.size(), all.mean_m, all.f1.size() > 1 ? all.f1[1] : NAN,
                                       all.f1.empty() ? NAN : all.f1.back()));
    edges_canvas.Legend({{"ground truth", cv::Scalar(200, 200, 200)}});
    edges_canvas.ErrorScale(kEdgeErrorScaleM, "edge error (absolute)");
    const std::string edges_png = (out / "map_edges.png").string();
    if (absl::Status st = edges_canvas.Save(edges_png); !st.ok()) return st;
    report.pictures.push_back(edges_png);
    const std::string edge_hist_png = (out / "edge_error_histogram.png").string();
    if (absl::Status st = SaveHistogram(sample_errors, kEdgeErrorScaleM, 50,
                                        "map edge error, absolute (samples every 5 cm)", "error, m", edge_hist_png);
        !st.ok()) {
      return st;
    }
    report.pictures.push_back(edge_hist_png);
    std::vector<Curve> curves;
    curves.push_back({"absolute", absolute->thresholds_m, absolute->all().f1, cv::Scalar(200, 80, 30)});
    curves.push_back({"relative", relative->accuracy.thresholds_m, relative->accuracy.all().f1, cv::Scalar(30, 140, 30)});
    const std::string f1_png = (out / "f1_threshold.png").string();
    if (absl::Status st = SaveCurves(curves, 1.0, "F1 of the map edges against the threshold", "threshold, m", "F1",
                                     f1_png);
        !st.ok()) {
      return st;
    }
    report.pictures.push_back(f1_png);
  }
  if (absl::Status s = SaveRotationErrorPicture(*frontend_rotation_stats, *merged_rotation_stats,
                                                (out / "rotation_error.png").string(), &report);
      !s.ok()) {
    return s;
  }

  // Summary table and report.md.
  std::string& t = report.summary_table;
  absl::StrAppendFormat(&t, "semedge-eval (%s mode): %s world, %d sessions, seed %d, GPS sigma %.2f m\n", result.mode,
                        options.world.kind, options.record.sessions, options.record.seed, sigma_bias_m);
  absl::StrAppendFormat(&t, "  %-34s %s\n", "stages run", absl::StrJoin(result.stages_run, ", "));
  if (result.map_from != TruthForMap::kNone) {
    absl::StrAppendFormat(&t, "  %-34s %s (diagnostic; the pose figures measure the merge)\n", "map from",
                          MapPosesName(result.map_from));
  }
  for (const auto& [stage, why] : result.stages_missing) absl::StrAppendFormat(&t, "  %-34s %s\n", "not yet: " + stage, why);
  absl::StrAppendFormat(&t, "  %-34s %.2f km, %d keyframes, %d submaps stored\n", "driven", result.record.km,
                        result.frontend.size(), result.submaps_stored);
  absl::StrAppendFormat(&t, "  %-34s %.2f m (aligned %.2f m)\n", "keyframe ATE, frontend", ate->unaligned.rmse_m,
                        ate->has_alignment ? ate->aligned.rmse_m : NAN);
  for (const auto& [name, stats] : {std::pair{"keyframe error per tile, frontend", &*frontend_relative},
                                     std::pair{"keyframe error per tile, merged", &*merged_relative}}) {
    if (!stats->is_object()) continue;
    absl::StrAppendFormat(&t, "  %-34s mean %.3f m, median %.3f m, max %.3f m (%d tiles)\n", name,
                          (*stats)["mean_m"].get<double>(), (*stats)["median_m"].get<double>(),
                          (*stats)["max_m"].get<double>(), (*stats)["tiles"].get<int>());
  }
  if (merged_relative->is_object() && !(*merged_relative)["per_tile"].empty()) {
    std::vector<std::string> worst;
    for (const nlohmann::json& tile : (*merged_relative)["per_tile"]) {
      if (worst.size() == 3) break;
      std::string groups;
      if (tile.contains("joined_groups") && tile["joined_groups"].get<int>() > 1) {
        groups = absl::StrFormat("; merged in %d groups joined by GPS alone", tile["joined_groups"].get<int>());
        if (tile.contains("nearest_group_gap_m")) {
          absl::StrAppendFormat(&groups, ", %.0f m apart at the nearest", tile["nearest_group_gap_m"].get<double>());
        }
      }
      worst.push_back(absl::StrFormat("%s %.3f m (%d keyframes%s)", tile["tile"].get<std::string>(),
                                      tile["mean_m"].get<double>(), tile["keyframes"].get<int64_t>(), groups));
    }
    absl::StrAppendFormat(&t, "  %-34s %s\n", "  worst tiles, merged", absl::StrJoin(worst, ", "));
  }
  for (const auto& [name, stats] : {std::pair{"between sessions, frontend", &*frontend_agreement},
                                     std::pair{"between sessions, merged", &*merged_agreement}}) {
    if (!stats->is_object()) continue;
    absl::StrAppendFormat(&t, "  %-34s mean %.3f m, median %.3f m, max %.3f m (%d keyframe pairs within %.0f m)\n",
                          name, (*stats)["mean_m"].get<double>(), (*stats)["median_m"].get<double>(),
                          (*stats)["max_m"].get<double>(), (*stats)["pairs"].get<int64_t>(),
                          (*stats)["radius_m"].get<double>());
  }
  for (const auto& [name, stats] : {std::pair{"keyframe rotation error, frontend", &frontend_rotation},
                                     std::pair{"keyframe rotation error, merged", &merged_rotation}}) {
    if (!stats->is_object()) continue;
    absl::StrAppendFormat(&t, "  %-34s roll %.2f, pitch %.2f, yaw %.2f mrad (mean absolute), rms %.2f mrad\n", name,
                          (*stats)["roll_mean_abs_mrad"].get<double>(), (*stats)["pitch_mean_abs_mrad"].get<double>(),
                          (*stats)["yaw_mean_abs_mrad"].get<double>(), (*stats)["rms_angle_mrad"].get<double>());
  }
  if (merged_ate) {
    absl::StrAppendFormat(&t, "  %-34s %.2f m (aligned %.2f m), %d tiles\n", "keyframe ATE, merged",
                          merged_ate->unaligned.rmse_m, merged_ate->has_alignment ? merged_ate->aligned.rmse_m : NAN,
                          result.tiles_merged);
    absl::StrAppendFormat(&t,
                          "  %-34s %.3f (%d of %d keyframe pairs between sessions tried; %d more left untried beside "
                          "closures)\n",
                          "registration success", result.registration_success(),
                          result.inter_session_closures_accepted, result.inter_session_pairs_tried,
                          result.inter_session_pairs_covered);
  }
  absl::StrAppendFormat(&t, "  %-34s %.3f m\n", "GPS-averaging bound", gps_bound.ok() ? *gps_bound : NAN);
  absl::StrAppendFormat(&t, "  %-34s %.1f KB/km (contours %.1f, landmarks %.1f, observations %.1f)\n", "bandwidth",
                        result.bytes_stored / km / 1e3, result.record.bytes_contours / km / 1e3,
                        result.record.bytes_landmarks / km / 1e3, result.record.bytes_observations / km / 1e3);
  std::string times;
  for (const auto& [stage, seconds] : result.runtime_s) absl::StrAppendFormat(&times, "%s %.1f s, ", stage, seconds);
  absl::StrAppendFormat(&t, "  %-34s %stotal %.1f s\n", "runtime", times, result.total_s);
  std::string memory;
  for (const auto& [service, mib] : result.peak_rss_mib) absl::StrAppendFormat(&memory, "%s %.0f MiB  ", service, mib);
  absl::StrAppendFormat(&t, "  %-34s %s\n", "peak memory", memory);
  if (absolute) {
    auto accuracy_line = [&](const char* name, const ClassAccuracy& a, const std::vector<double>& thresholds) {
      std::string f1;
      for (size_t i = 0; i < thresholds.size() && i < a.f1.size(); ++i) {
        absl::StrAppendFormat(&f1, "%s@%g %.3f", i > 0 ? ", " : "", thresholds[i], a.f1[i]);
      }
      absl::StrAppendFormat(&t, "  %-34s F1 %s; mean %.3f m, median %.3f, p95 %.3f, vertical %.3f\n", name, f1,
                            a.mean_m, a.median_m, a.p95_m, a.mean_vertical_m);
    };
    absl::StrAppendFormat(&t, "  %-34s %d edges, %.0f m (ground truth seen %.0f m)\n", "map", result.edges.size(),
                          absolute->all().rec_length_m, absolute->all().gt_length_m);
    accuracy_line("map accuracy, absolute", absolute->all(), absolute->thresholds_m);
    accuracy_line("map accuracy, relative", relative->accuracy.all(), relative->accuracy.thresholds_m);
    const double headline_m = relative->accuracy.thresholds_m[headline_k];
    std::vector<std::string> worst;
    for (const nlohmann::json& tile : tiles_accuracy) {
      if (worst.size() == 3) break;
      const nlohmann::json& f1 = tile["f1"][ThresholdKey(headline_m)];
      if (f1.is_null()) continue;
      std::string groups;
      if (tile.value("joined_groups", 1) > 1) groups = absl::StrFormat(", %d groups", tile["joined_groups"].get<int>());
      worst.push_back(absl::StrFormat("%s %.3f (%.0f m%s)", tile["tile"].get<std::string>(), f1.get<double>(),
                                      tile["gt_length_m"].get<double>(), groups));
    }
    absl::StrAppendFormat(&t, "  %-34s %s\n", absl::StrFormat("  worst tiles, F1@%g", headline_m), absl::StrJoin(worst, ", "));
    const double gt_total_m = std::max(relative->accuracy.all().gt_length_m, 1e-9);
    for (const auto& [name, key] : {std::pair{"  tiles merged as one group", "one_group"},
                                    std::pair{"  tiles merged in several groups", "several_groups"}}) {
      const nlohmann::json& pooled = groups_accuracy[key];
      const nlohmann::json& f1 = pooled["f1"][ThresholdKey(headline_m)];
      const nlohmann::json& mean = pooled["mean_m"];
      absl::StrAppendFormat(&t, "  %-34s F1@%g %s, mean %s m (%d tiles, %.0f %% of the ground truth seen)\n", name,
                            headline_m, f1.is_null() ? "n/a" : absl::StrFormat("%.3f", f1.get<double>()),
                            mean.is_null() ? "n/a" : absl::StrFormat("%.3f", mean.get<double>()),
                            pooled["tiles"].get<int>(), 100.0 * pooled["gt_length_m"].get<double>() / gt_total_m);
    }
    for (const auto& [name, dashes] : {std::pair{"dashes apart, absolute", &*dashes_absolute},
                                       std::pair{"dashes apart, relative", &*dashes_relative}}) {
      absl::StrAppendFormat(&t, "  %-34s %.3f (%d of %d seen dashes; %d merged with another, %d missed)\n", name,
                            dashes->recall(), dashes->separate, dashes->seen, dashes->merged, dashes->missed);
    }
    for (const auto& [name, a] : absolute->classes) {
      if (name == std::string(kAllClasses)) continue;
      accuracy_line(absl::StrCat("  absolute, ", name).c_str(), a, absolute->thresholds_m);
    }
  } else {
    absl::StrAppendFormat(&t, "  %-34s %s\n", "map edges", "not measured: no reconstruction");
  }

  std::ofstream md(out / "report.md");
  md << "# semedge evaluation\n\n```\n" << t << "```\n\n";
  md << "![map](map.png)\n\n![keyframe errors](keyframe_error_histogram.png)\n\n";
  if (merged_ate) md << "![merged keyframe errors](merged_keyframe_error_histogram.png)\n\n";
  if (fs::exists(out / "rotation_error.png")) md << "![keyframe orientation errors](rotation_error.png)\n\n";
  if (absolute) {
    md << "![map edges](map_edges.png)\n\n![edge errors](edge_error_histogram.png)\n\n"
       << "![F1 against threshold](f1_threshold.png)\n\n";
  }
  md << "Trajectories (TUM): `trajectories/truth.tum`, `trajectories/frontend.tum`"
     << (merged_ate ? ", `trajectories/merged.tum`" : "") << ". Figures: `report.json`.\n";
  if (!md) return absl::InternalError((out / "report.md").string() + ": cannot write");
  return report;
}

}  // namespace semedge::eval
