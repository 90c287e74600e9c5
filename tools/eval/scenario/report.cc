#include "tools/eval/scenario/report.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <optional>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "tools/eval/metrics/coverage.h"
#include "tools/eval/metrics/edge.h"
#include "tools/eval/metrics/edge_accuracy.h"
#include "tools/eval/metrics/gps_bound.h"
#include "tools/eval/metrics/trajectory.h"
#include "tools/eval/scenario/plot.h"

namespace semedge::eval {
namespace {

namespace fs = std::filesystem;

// How far ahead of a keyframe its camera sees the ground it reports, and how wide: the
// footprint used for "the area seen by at least one keyframe".
constexpr double kFootprintAheadM = 15.0;
constexpr double kFootprintRadiusM = 17.0;

std::vector<Edge> GroundTruth(const vehicle_sim::World& world) {
  std::vector<Edge> edges;
  for (const vehicle_sim::GroundTruthEdge& gt : world.GroundTruthEdges()) {
    Edge edge;
    edge.edge_class = vehicle_sim::EdgeClassName(gt.edge_class);
    edge.closed = gt.closed;
    edge.points = gt.points_in_enu;
    edges.push_back(std::move(edge));
  }
  return edges;
}

std::vector<Eigen::Vector2d> Footprints(const std::vector<KeyframePose>& poses) {
  std::vector<Eigen::Vector2d> centres;
  centres.reserve(poses.size());
  for (const KeyframePose& pose : poses) {
    const Eigen::Vector3d forward = pose.rotation * Eigen::Vector3d::UnitX();
    centres.push_back(pose.position.head<2>() + kFootprintAheadM * forward.head<2>().normalized());
  }
  return centres;
}

Trajectory ToTrajectory(const std::vector<KeyframePose>& poses) {
  Trajectory trajectory;
  for (const KeyframePose& pose : poses) trajectory.push_back({pose.stamp_ns, pose.position, pose.rotation});
  return trajectory;
}

}  // namespace

absl::StatusOr<Report> WriteReport(const ScenarioOptions& options, const ScenarioResult& result,
                                   const vehicle_sim::World& world) {
  const fs::path out(options.out_dir);
  Report report;

  // Ground truth seen by the sessions: coverage per session gives each edge's session count.
  std::vector<Edge> ground_truth = GroundTruth(world);
  std::map<std::string, std::vector<KeyframePose>> truth_by_session;
  for (size_t i = 0; i < result.truth.size(); ++i) {
    const std::string& id = result.truth[i].submap_id;
    truth_by_session[id.substr(0, id.find(':'))].push_back(result.truth[i]);
  }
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

  // report.json
  nlohmann::json& j = report.json;
  j["mode"] = result.mode;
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
  // No reconstruction yet: the accuracy of map edges is not measured (null), never faked.
  j["accuracy"] = {{"absolute", nullptr}, {"relative", nullptr}};
  j["gps_bound_m"] = gps_bound.ok() ? nlohmann::json(*gps_bound) : nlohmann::json();
  j["trajectory"] = {{"ate_frontend_m", ate->unaligned.rmse_m},
                     {"ate_frontend_aligned_m", ate->has_alignment ? nlohmann::json(ate->aligned.rmse_m) : nlohmann::json()},
                     {"ate_merged_m", merged_ate ? nlohmann::json(merged_ate->unaligned.rmse_m) : nlohmann::json()},
                     {"ate_merged_aligned_m", merged_ate && merged_ate->has_alignment
                                                  ? nlohmann::json(merged_ate->aligned.rmse_m)
                                                  : nlohmann::json()},
                     {"registration_success", merged_ate ? nlohmann::json(result.registration_success())
                                                         : nlohmann::json()},
                     {"tiles_merged", result.tiles_merged},
                     {"inter_session_pairs_tried", result.inter_session_pairs_tried},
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

  // Summary table and report.md.
  std::string& t = report.summary_table;
  absl::StrAppendFormat(&t, "semedge-eval (%s mode): %s world, %d sessions, seed %d, GPS sigma %.2f m\n", result.mode,
                        options.world.kind, options.record.sessions, options.record.seed, sigma_bias_m);
  absl::StrAppendFormat(&t, "  %-34s %s\n", "stages run", absl::StrJoin(result.stages_run, ", "));
  for (const auto& [stage, why] : result.stages_missing) absl::StrAppendFormat(&t, "  %-34s %s\n", "not yet: " + stage, why);
  absl::StrAppendFormat(&t, "  %-34s %.2f km, %d keyframes, %d submaps stored\n", "driven", result.record.km,
                        result.frontend.size(), result.submaps_stored);
  absl::StrAppendFormat(&t, "  %-34s %.2f m (aligned %.2f m)\n", "keyframe ATE, frontend", ate->unaligned.rmse_m,
                        ate->has_alignment ? ate->aligned.rmse_m : NAN);
  if (merged_ate) {
    absl::StrAppendFormat(&t, "  %-34s %.2f m (aligned %.2f m), %d tiles\n", "keyframe ATE, merged",
                          merged_ate->unaligned.rmse_m, merged_ate->has_alignment ? merged_ate->aligned.rmse_m : NAN,
                          result.tiles_merged);
    absl::StrAppendFormat(&t, "  %-34s %.3f (%d of %d keyframe pairs between sessions)\n", "registration success",
                          result.registration_success(), result.inter_session_closures_accepted,
                          result.inter_session_pairs_tried);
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
  absl::StrAppendFormat(&t, "  %-34s %s\n", "map edges", "not measured: no reconstruction yet");

  std::ofstream md(out / "report.md");
  md << "# semedge evaluation\n\n```\n" << t << "```\n\n";
  md << "![map](map.png)\n\n![keyframe errors](keyframe_error_histogram.png)\n\n";
  if (merged_ate) md << "![merged keyframe errors](merged_keyframe_error_histogram.png)\n\n";
  md << "Trajectories (TUM): `trajectories/truth.tum`, `trajectories/frontend.tum`"
     << (merged_ate ? ", `trajectories/merged.tum`" : "") << ". Figures: `report.json`.\n";
  if (!md) return absl::InternalError((out / "report.md").string() + ": cannot write");
  return report;
}

}  // namespace semedge::eval
