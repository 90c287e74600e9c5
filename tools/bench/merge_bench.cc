// semedge-bench-merge: how the per-tile merge scales with the sessions in a tile.
//
// Records drives through the built-in town, picks the processing tile that the most sessions
// cross, and merges it with the first 1, 5, 10, 20 and 50 of its sessions (as many as
// there are) exactly as semedge-merge does (MergeTileInputs, one thread), then once more
// incrementally: the previous solution of all but the last session held, the last one
// added, and (--compare_ordering) the largest merge again without the nested dissection
// ordering. Prints seconds per tile, keyframes per second, peak memory per merge and the
// growth against the one-session merge of the same run: the cost per keyframe relative to it
// (1.0 is linear growth) and the exponent between neighbouring session counts. Also the
// bundle adjustment's reprojection residual with its Jacobians in closed form (what the merge
// uses) against automatic differentiation of the same functor, per evaluation.
// Figures also go to --out as JSON.

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <random>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <ceres/autodiff_cost_function.h>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "clients/vehicle_sim/app/world_spec.h"
#include "common/slam/cost_functors.h"
#include "common/slam/pose_parameters.h"
#include "common/submap/submap_geometry.h"
#include "services/merge/merge_test_util.h"
#include "services/merge/tile_merger.h"
#include "tools/bench/bench_report.h"

ABSL_FLAG(int, sessions, 50, "drives recorded");
ABSL_FLAG(double, km_per_session, 0.6, "route length per drive, km");
ABSL_FLAG(std::string, counts, "1,5,10,20,50", "session counts to merge");
ABSL_FLAG(uint64_t, seed, 3, "seed of the drives");
ABSL_FLAG(double, margin_m, 40.0, "tile margin, as semedge-merge --margin_m");
ABSL_FLAG(std::string, out, "build/bench/merge.json", "JSON figures");
ABSL_FLAG(bool, compare_ordering, true,
          "merge the most sessions once more with Ceres's default ordering, as a baseline");
ABSL_FLAG(bool, compare_spacing, true,
          "merge the most sessions once more trying every candidate pair (min_closure_spacing_m 0), as a baseline");
ABSL_FLAG(bool, compare_trust_region, true,
          "merge the most sessions once more by Levenberg-Marquardt instead of dogleg, as a baseline");

namespace semedge::merge {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// Resets the peak resident set (VmHWM) of this process, so that the next reading is the peak
// of what follows; false where the kernel does not allow it.
bool ResetPeakRss() {
  std::ofstream clear("/proc/self/clear_refs");
  clear << "5";
  return static_cast<bool>(clear);
}

double ReadProcStatusMib(const std::string& field) {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind(field + ":", 0) == 0) return std::stod(line.substr(field.size() + 1)) / 1024.0;
  }
  return 0.0;
}

struct Run {
  int sessions = 0;
  int keyframes = 0;
  double seconds = 0.0;
  double peak_mib = 0.0;
  // Above the resident set before the merge.
  double added_mib = 0.0;
  int closures = 0;
  int observations = 0;
  bool success = false;
  // Seconds by stage (MergeSummary).
  double prepare_s = 0.0, matching_s = 0.0, pose_graph_s = 0.0, bundle_s = 0.0;
  int bundle_iterations = 0;
};

Run Merge(const MergeCore& core,
          const geo::TileKey& tile,
          const std::vector<const submap::Submap*>& submaps,
          std::map<KeyframeId, GlobalPose> previous,
          int sessions,
          MergeResult* kept) {
  Run run;
  run.sessions = sessions;
  ResetPeakRss();
  const double before = ReadProcStatusMib("VmRSS");
  const Clock::time_point start = Clock::now();
  absl::StatusOr<MergeResult> result = MergeTileInputs(core, tile, absl::GetFlag(FLAGS_margin_m), submaps,
                                                       std::move(previous));
  run.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  run.peak_mib = ReadProcStatusMib("VmHWM");
  run.added_mib = std::max(0.0, run.peak_mib - before);
  if (!result.ok()) {
    std::fprintf(stderr, "merge failed: %s\n", std::string(result.status().message()).c_str());
    return run;
  }
  run.keyframes = result->summary.num_keyframes;
  run.closures = result->summary.num_closures_accepted;
  run.observations = result->summary.num_observations;
  run.success = result->summary.success;
  run.prepare_s = result->summary.prepare_seconds;
  run.matching_s = result->summary.matching_seconds;
  run.pose_graph_s = result->summary.pose_graph_seconds;
  run.bundle_s = result->summary.bundle_seconds;
  run.bundle_iterations = result->summary.bundle_iterations;
  if (kept != nullptr) *kept = std::move(*result);
  return run;
}

// Nanoseconds per evaluation of the reprojection residual with all its Jacobians, closed form
// (slam::ReprojectionCostFunctor::Create) and by automatic differentiation of the functor, at
// the same camera poses and points (in front of a camera on the vehicle, as the bundle
// adjustment's): the fastest of a few interleaved passes each.
std::pair<double, double> ReprojectionNanoseconds() {
  constexpr int kPoints = 4096;
  constexpr int kRepeats = 25;
  constexpr int kPasses = 5;
  std::mt19937 random(7);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  const slam::PinholeIntrinsics intrinsics{800.0, 800.0, 640.0, 360.0};
  const geo::Rigid3d camera_from_vehicle(Eigen::Quaterniond(0.5, 0.5, -0.5, 0.5),
                                         Eigen::Vector3d(0.0, 1.4, -1.5));
  std::vector<slam::PoseParameters> poses;
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < kPoints; ++i) {
    const geo::Rigid3d world_from_vehicle(
        Eigen::Quaterniond(Eigen::AngleAxisd(M_PI * uniform(random), Eigen::Vector3d::UnitZ())),
        Eigen::Vector3d(100 * normal(random), 100 * normal(random), normal(random)));
    poses.push_back(slam::PoseParameters::FromRigid(world_from_vehicle));
    const Eigen::Vector3d in_camera(10 * uniform(random), 3 * uniform(random),
                                    25 + 20 * uniform(random));
    points.push_back(world_from_vehicle * (camera_from_vehicle.Inverse() * in_camera));
  }
  const Eigen::Vector2d keypoint_px(650.0, 350.0);
  const std::unique_ptr<ceres::CostFunction> closed_form(
      slam::ReprojectionCostFunctor::Create(intrinsics, camera_from_vehicle, keypoint_px, 0.5));
  const ceres::AutoDiffCostFunction<slam::ReprojectionCostFunctor, 2, 4, 3, 3> automatic(
      new slam::ReprojectionCostFunctor(intrinsics, camera_from_vehicle, keypoint_px, 0.5));
  const auto pass = [&](const ceres::CostFunction& cost) {
    double residuals[2];
    double jacobian_rotation[8], jacobian_translation[6], jacobian_point[6];
    double* jacobians[] = {jacobian_rotation, jacobian_translation, jacobian_point};
    double checksum = 0.0;
    const Clock::time_point start = Clock::now();
    for (int repeat = 0; repeat < kRepeats; ++repeat) {
      for (int i = 0; i < kPoints; ++i) {
        double* parameters[] = {poses[i].rotation(), poses[i].translation(), points[i].data()};
        if (cost.Evaluate(parameters, residuals, jacobians)) {
          checksum += residuals[0] + jacobian_point[0];
        }
      }
    }
    const double ns =
        std::chrono::duration<double, std::nano>(Clock::now() - start).count() / (kRepeats * kPoints);
    return std::isfinite(checksum) ? ns : std::nan("");
  };
  double best_closed = std::numeric_limits<double>::infinity();
  double best_automatic = std::numeric_limits<double>::infinity();
  for (int p = 0; p < kPasses; ++p) {
    best_closed = std::min(best_closed, pass(*closed_form));
    best_automatic = std::min(best_automatic, pass(automatic));
  }
  return {best_closed, best_automatic};
}

int Main() {
  absl::StatusOr<vehicle_sim::World> world = vehicle_sim::BuildWorld(vehicle_sim::WorldSpec{});
  if (!world.ok()) {
    std::fprintf(stderr, "world: %s\n", std::string(world.status().message()).c_str());
    return 1;
  }
  const fs::path dir = fs::temp_directory_path() / absl::StrCat("semedge-bench-merge-", getpid());
  std::fprintf(stderr, "recording %d drives of %.1f km ...\n", absl::GetFlag(FLAGS_sessions),
               absl::GetFlag(FLAGS_km_per_session));
  absl::StatusOr<testing::Recording> recording = testing::RecordSessions(
      *world, absl::GetFlag(FLAGS_seed), absl::GetFlag(FLAGS_sessions), absl::GetFlag(FLAGS_km_per_session),
      dir.string());
  fs::remove_all(dir);
  if (!recording.ok()) {
    std::fprintf(stderr, "record: %s\n", std::string(recording.status().message()).c_str());
    return 1;
  }

  // The tile most sessions touch, and its sessions in order of their id.
  std::map<geo::TileKey, std::set<std::string>> sessions_of_tile;
  for (const submap::Submap& s : recording->submaps) {
    for (const geo::TileKey& tile : submap::TilesTouched(s, geo::kProcessingZoom, submap::kFootprintRadiusM)) {
      sessions_of_tile[tile].insert(s.session_id);
    }
  }
  geo::TileKey tile;
  size_t most = 0;
  for (const auto& [key, sessions] : sessions_of_tile) {
    if (sessions.size() > most) {
      most = sessions.size();
      tile = key;
    }
  }
  const std::vector<std::string> sessions(sessions_of_tile[tile].begin(), sessions_of_tile[tile].end());
  std::fprintf(stderr, "tile %s: %zu sessions\n", tile.ToString().c_str(), sessions.size());

  std::vector<int> counts;
  for (absl::string_view part : absl::StrSplit(absl::GetFlag(FLAGS_counts), ',')) {
    int n = 0;
    if (absl::SimpleAtoi(part, &n) && n >= 1 && n <= static_cast<int>(sessions.size())) counts.push_back(n);
  }
  if (counts.empty() || counts.back() != static_cast<int>(sessions.size())) {
    if (counts.empty() || counts.back() < static_cast<int>(sessions.size())) {
      counts.push_back(static_cast<int>(sessions.size()));
    }
  }

  const MergeCore full{MergeCore::Options()};
  std::vector<Run> runs;
  MergeResult before_last;
  for (int n : counts) {
    const std::vector<std::string> subset(sessions.begin(), sessions.begin() + n);
    std::fprintf(stderr, "merging %d sessions ...\n", n);
    runs.push_back(Merge(full, tile, testing::SubmapsOf(*recording, subset), {}, n, nullptr));
  }
  // The largest merge once more with one option changed, as a baseline of that option.
  const auto merge_largest = [&](const MergeCore::Options& options, const char* what) {
    const int n = counts.back();
    std::fprintf(stderr, "merging %d sessions %s ...\n", n, what);
    const std::vector<std::string> subset(sessions.begin(), sessions.begin() + n);
    return Merge(MergeCore(options), tile, testing::SubmapsOf(*recording, subset), {}, n, nullptr);
  };
  // Ceres's default ordering, against nested dissection (MergeCore::Options::nested_dissection).
  Run minimum_degree;
  if (absl::GetFlag(FLAGS_compare_ordering)) {
    MergeCore::Options options;
    options.nested_dissection = false;
    minimum_degree = merge_largest(options, "with the default ordering");
  }
  // Every candidate pair tried, against the closures' spacing (MergeCore::Options::min_closure_spacing_m).
  Run every_pair;
  if (absl::GetFlag(FLAGS_compare_spacing)) {
    MergeCore::Options options;
    options.min_closure_spacing_m = 0.0;
    every_pair = merge_largest(options, "trying every candidate pair");
  }
  // Levenberg-Marquardt, against dogleg (MergeCore::Options::dogleg).
  Run levenberg_marquardt;
  if (absl::GetFlag(FLAGS_compare_trust_region)) {
    MergeCore::Options options;
    options.dogleg = false;
    levenberg_marquardt = merge_largest(options, "by Levenberg-Marquardt");
  }
  // Incremental: the solution of all but the last session, held; the last one added.
  const int all = static_cast<int>(sessions.size());
  Run incremental;
  if (all >= 2) {
    const std::vector<std::string> first(sessions.begin(), sessions.end() - 1);
    Merge(full, tile, testing::SubmapsOf(*recording, first), {}, all - 1, &before_last);
    MergeCore::Options hold;
    hold.hold_warm_started = true;
    const MergeCore held(hold);
    std::fprintf(stderr, "adding session %d to the merged %d ...\n", all, all - 1);
    incremental = Merge(held, tile, testing::SubmapsOf(*recording, sessions), before_last.GlobalPoses(), all, nullptr);
  }

  const Run& base = runs.front();
  const double base_s_per_kf = base.seconds / std::max(base.keyframes, 1);
  std::printf("\nmerge of one tile (%s), one thread; baseline: the 1-session merge of this run\n",
              tile.ToString().c_str());
  std::printf("  %8s %9s %9s %10s %12s %12s %9s %10s   %s\n", "sessions", "keyframes", "seconds", "kf/s",
              "cost/kf vs 1", "exponent", "closures", "peak MiB", "s: prepare/matching/pose graph/bundle (iterations)");
  // seconds ~ sessions^exponent between two runs.
  const auto exponent_between = [](const Run& from, const Run& to) {
    return std::log(to.seconds / from.seconds) / std::log(double(to.sessions) / from.sessions);
  };
  bench::JsonReport report;
  std::vector<std::string> rows;
  for (size_t i = 0; i < runs.size(); ++i) {
    const Run& r = runs[i];
    const double per_kf_ratio = (r.seconds / std::max(r.keyframes, 1)) / base_s_per_kf;
    const double exponent = i == 0 ? NAN : exponent_between(runs[i - 1], r);
    std::printf("  %8d %9d %9.3f %10.0f %12.2f %12.2f %9d %10.0f   %.2f/%.2f/%.2f/%.2f (%d)%s\n", r.sessions, r.keyframes,
                r.seconds, r.keyframes / r.seconds, per_kf_ratio, exponent, r.closures, r.peak_mib, r.prepare_s,
                r.matching_s, r.pose_graph_s, r.bundle_s, r.bundle_iterations, r.success ? "" : "  FAILED");
    rows.push_back(absl::StrFormat(
        "{\"sessions\": %d, \"keyframes\": %d, \"seconds\": %.4f, \"keyframes_per_second\": %.1f, "
        "\"cost_per_keyframe_vs_one_session\": %.3f, \"peak_rss_mib\": %.1f, \"added_rss_mib\": %.1f, "
        "\"closures\": %d, \"prepare_s\": %.4f, \"matching_s\": %.4f, \"pose_graph_s\": %.4f, "
        "\"bundle_s\": %.4f, \"bundle_iterations\": %d, \"success\": %s}",
        r.sessions, r.keyframes, r.seconds, r.keyframes / r.seconds, per_kf_ratio, r.peak_mib, r.added_mib,
        r.closures, r.prepare_s, r.matching_s, r.pose_graph_s, r.bundle_s, r.bundle_iterations, r.success ? "true" : "false"));
  }
  const Run& last = runs.back();
  const double growth = exponent_between(base, last);
  std::printf("  growth: seconds ~ sessions^%.2f from %d to %d sessions (target: near 1); "
              "%.0f keyframes/s per core at %d sessions (target >= 500)\n",
              growth, base.sessions, last.sessions, last.keyframes / last.seconds, last.sessions);
  // The same growth against the keyframes merged (the sessions cross the tile over different
  // lengths), and from the first merge of several sessions on, where every keyframe is also
  // matched against the other sessions'.
  const double growth_keyframes =
      std::log(last.seconds / base.seconds) / std::log(double(last.keyframes) / std::max(base.keyframes, 1));
  double growth_from_second = NAN;
  if (runs.size() >= 3) {
    const Run& second = runs[1];
    growth_from_second = exponent_between(second, last);
    std::printf("          seconds ~ keyframes^%.2f from %d to %d keyframes; seconds ~ sessions^%.2f from %d to %d "
                "sessions\n",
                growth_keyframes, base.keyframes, last.keyframes, growth_from_second, second.sessions, last.sessions);
  }
  if (absl::GetFlag(FLAGS_compare_ordering)) {
    std::printf("  ordering at %d sessions: nested dissection %.3f s (bundle %.3f s, %.0f MiB), Ceres's default "
                "minimum degree %.3f s (bundle %.3f s, %.0f MiB): %.2fx the time, %.2fx the bundle adjustment%s\n",
                last.sessions, last.seconds, last.bundle_s, last.peak_mib, minimum_degree.seconds,
                minimum_degree.bundle_s, minimum_degree.peak_mib, last.seconds / minimum_degree.seconds,
                last.bundle_s / minimum_degree.bundle_s, minimum_degree.success ? "" : "  (baseline FAILED)");
    report.Add("default_ordering_seconds", minimum_degree.seconds);
    report.Add("default_ordering_bundle_s", minimum_degree.bundle_s);
    report.Add("default_ordering_peak_rss_mib", minimum_degree.peak_mib);
    report.Add("nested_dissection_vs_default", last.seconds / minimum_degree.seconds);
  }
  if (absl::GetFlag(FLAGS_compare_spacing)) {
    std::printf("  closure spacing at %d sessions: %.0f m %.3f s (matching %.3f s, pose graph %.3f s, %d closures), "
                "every candidate pair %.3f s (matching %.3f s, pose graph %.3f s, %d): %.2fx the time%s\n",
                last.sessions, MergeCore::Options().min_closure_spacing_m, last.seconds, last.matching_s,
                last.pose_graph_s, last.closures, every_pair.seconds, every_pair.matching_s, every_pair.pose_graph_s,
                every_pair.closures, last.seconds / every_pair.seconds, every_pair.success ? "" : "  (baseline FAILED)");
    report.Add("every_pair_seconds", every_pair.seconds);
    report.Add("every_pair_matching_s", every_pair.matching_s);
    report.Add("every_pair_pose_graph_s", every_pair.pose_graph_s);
    report.Add("spacing_vs_every_pair", last.seconds / every_pair.seconds);
  }
  if (absl::GetFlag(FLAGS_compare_trust_region)) {
    std::printf("  trust region at %d sessions: dogleg %.3f s (pose graph %.3f s, bundle %.3f s, %d bundle "
                "iterations), Levenberg-Marquardt %.3f s (pose graph %.3f s, bundle %.3f s, %d): %.2fx the time%s\n",
                last.sessions, last.seconds, last.pose_graph_s, last.bundle_s, last.bundle_iterations,
                levenberg_marquardt.seconds, levenberg_marquardt.pose_graph_s, levenberg_marquardt.bundle_s,
                levenberg_marquardt.bundle_iterations, last.seconds / levenberg_marquardt.seconds,
                levenberg_marquardt.success ? "" : "  (baseline FAILED)");
    report.Add("levenberg_marquardt_seconds", levenberg_marquardt.seconds);
    report.Add("levenberg_marquardt_pose_graph_s", levenberg_marquardt.pose_graph_s);
    report.Add("levenberg_marquardt_bundle_s", levenberg_marquardt.bundle_s);
    report.Add("dogleg_vs_levenberg_marquardt", last.seconds / levenberg_marquardt.seconds);
  }
  if (all >= 2) {
    std::printf("  incremental: session %d added to the held solution of %d: %.3f s, %.0f keyframes/s "
                "(%.2fx the full merge's time)\n",
                all, all - 1, incremental.seconds, incremental.keyframes / incremental.seconds,
                incremental.seconds / last.seconds);
  }
  const auto [closed_form_ns, automatic_ns] = ReprojectionNanoseconds();
  std::printf("  reprojection residual with its Jacobians: closed form %.0f ns, automatic "
              "differentiation %.0f ns per evaluation (%.2fx the time); at %d sessions one "
              "evaluation of the first bundle round's %d observations: %.0f against %.0f ms\n",
              closed_form_ns, automatic_ns, closed_form_ns / automatic_ns, last.sessions, last.observations,
              1e-6 * closed_form_ns * last.observations, 1e-6 * automatic_ns * last.observations);
  report.Add("reprojection_closed_form_ns", closed_form_ns);
  report.Add("reprojection_automatic_ns", automatic_ns);
  report.Add("reprojection_closed_form_vs_automatic", closed_form_ns / automatic_ns);
  report.AddString("tile", tile.ToString());
  report.AddRaw("runs", "[" + absl::StrJoin(rows, ", ") + "]");
  report.Add("growth_exponent", growth);
  report.Add("growth_exponent_keyframes", growth_keyframes);
  if (!std::isnan(growth_from_second)) report.Add("growth_exponent_from_second_count", growth_from_second);
  report.Add("keyframes_per_second_at_most_sessions", last.keyframes / last.seconds);
  report.Add("incremental_seconds", incremental.seconds);
  report.Add("incremental_vs_full", incremental.seconds / last.seconds);
  const std::string out = absl::GetFlag(FLAGS_out);
  if (!report.Write(out)) {
    std::fprintf(stderr, "cannot write %s\n", out.c_str());
    return 1;
  }
  std::printf("figures: %s\n", out.c_str());
  return 0;
}

}  // namespace
}  // namespace semedge::merge

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  return semedge::merge::Main();
}
