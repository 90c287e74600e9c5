// semedge-bench-reconstruct: accuracy, speed and memory of the reconstruct core
// (services/reconstruct/reconstruct_core.h) on drives recorded in the built-in town.
//
// Records --sessions drives per recorder seed, reconstructs the tile that holds the town's
// centre from the TRUE keyframe poses (the merge's error is left out on purpose: this measures
// reconstruction alone), and prints
//   - P/R/F1 at 5/10/20/50 cm, mean/median/p95 horizontal and mean vertical error per class,
//     absolute and relative (tools/eval/metrics),
//   - the share of ground-truth dashes found as separate outlines,
//   - seconds per stage, ms per keyframe on one core, grid memory and peak RSS.
// Figures also go to --out as JSON.

#include <sys/resource.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "clients/vehicle_sim/app/world_spec.h"
#include "services/merge/merge_test_util.h"
#include "services/merge/tile_frame.h"
#include "services/reconstruct/reconstruct_core.h"
#include "services/reconstruct/reconstruct_sim_util.h"
#include "tools/bench/bench_report.h"
#include "tools/eval/metrics/edge_accuracy.h"

ABSL_FLAG(std::string, seeds, "28,266,207", "recorder seeds, comma separated");
ABSL_FLAG(int, sessions, 2, "drives per recorder seed");
ABSL_FLAG(double, km_per_session, 0.6, "route length per drive, km");
ABSL_FLAG(bool, refine, true, "run step 4 (refinement)");
ABSL_FLAG(double, max_range_m, -1.0, "ReconstructCore::Options::max_range_m (negative: default)");
ABSL_FLAG(int, min_inside_votes, -1, "ReconstructCore::Options::min_inside_votes (negative: default)");
ABSL_FLAG(double, inside_ratio, -1.0, "ReconstructCore::Options::inside_ratio (negative: default)");
ABSL_FLAG(double, band_m, -1.0, "ReconstructCore::Options::band_m (negative: default)");
ABSL_FLAG(bool, clip, false, "clip to the tile's core box");
ABSL_FLAG(std::string, out, "build/bench/reconstruct.json", "JSON figures");

namespace semedge::reconstruct {
namespace {

namespace fs = std::filesystem;

int Run() {
  absl::StatusOr<vehicle_sim::World> world = vehicle_sim::BuildWorld(vehicle_sim::WorldSpec{});
  if (!world.ok()) {
    std::fprintf(stderr, "world: %s\n", std::string(world.status().message()).c_str());
    return 1;
  }
  const fs::path root = fs::temp_directory_path() / absl::StrCat("semedge-bench-reconstruct-", getpid());
  merge::testing::Recording recording;
  for (absl::string_view text : absl::StrSplit(absl::GetFlag(FLAGS_seeds), ',', absl::SkipEmpty())) {
    uint64_t seed = 0;
    if (!absl::SimpleAtoi(text, &seed)) {
      std::fprintf(stderr, "--seeds: bad seed %s\n", std::string(text).c_str());
      return 1;
    }
    absl::StatusOr<merge::testing::Recording> recorded =
        merge::testing::RecordSessions(*world, seed, absl::GetFlag(FLAGS_sessions), absl::GetFlag(FLAGS_km_per_session),
                                       (root / absl::StrCat("seed", seed)).string());
    if (!recorded.ok()) {
      std::fprintf(stderr, "record: %s\n", std::string(recorded.status().message()).c_str());
      return 1;
    }
    merge::testing::Append(std::move(*recorded), &recording);
  }
  fs::remove_all(root);
  struct rusage before_usage;
  getrusage(RUSAGE_SELF, &before_usage);

  const vehicle_sim::GeodeticPoint origin = world->frame().origin();
  const geo::TileKey tile = geo::TileContaining(origin.longitude_deg, origin.latitude_deg, geo::kProcessingZoom);
  const merge::TileFrame frame = merge::TileFrame::ForTile(tile);
  ReconstructRequest request;
  request.frame_origin = frame.origin();
  request.submaps = merge::testing::SubmapsOf(recording);
  request.tile_from_vehicle = merge::testing::TruthInTile(recording, *world, frame);
  if (absl::GetFlag(FLAGS_clip)) request.core = geo::TileBounds(tile);
  ReconstructCore::Options options;
  options.refine = absl::GetFlag(FLAGS_refine);
  if (absl::GetFlag(FLAGS_max_range_m) >= 0) options.max_range_m = absl::GetFlag(FLAGS_max_range_m);
  if (absl::GetFlag(FLAGS_min_inside_votes) >= 0) options.min_inside_votes = absl::GetFlag(FLAGS_min_inside_votes);
  if (absl::GetFlag(FLAGS_inside_ratio) >= 0) options.inside_ratio = absl::GetFlag(FLAGS_inside_ratio);
  if (absl::GetFlag(FLAGS_band_m) >= 0) options.band_m = absl::GetFlag(FLAGS_band_m);
  absl::StatusOr<ReconstructResult> result = ReconstructCore(options).Reconstruct(request);
  if (!result.ok()) {
    std::fprintf(stderr, "reconstruct: %s\n", std::string(result.status().message()).c_str());
    return 1;
  }
  struct rusage usage;
  getrusage(RUSAGE_SELF, &usage);
  const ReconstructSummary& summary = result->summary;
  std::printf("%s\n", summary.BriefReport().c_str());

  const testing::GroundTruthInTile truth = testing::GroundTruth(*world, frame);
  absl::StatusOr<eval::Coverage> seen = testing::SeenCoverage(request.tile_from_vehicle);
  if (!seen.ok()) return 1;
  const std::vector<eval::Edge> reconstructed = testing::ToEval(result->edges);
  absl::StatusOr<eval::EdgeAccuracy> absolute =
      eval::EvaluateEdges(truth.edges, reconstructed, *seen, eval::EdgeEvalOptions());
  absl::StatusOr<eval::RelativeAccuracy> relative =
      eval::EvaluateEdgesRelative(truth.edges, reconstructed, *seen, eval::RelativeEvalOptions());
  if (!absolute.ok() || !relative.ok()) {
    std::fprintf(stderr, "evaluate failed\n");
    return 1;
  }
  std::printf("absolute:\n%s\nrelative:\n%s\n", absolute->BriefReport().c_str(),
              relative->accuracy.BriefReport().c_str());
  const testing::DashRecall dashes = testing::DashesFound(truth, *seen, result->edges);
  const double ms_per_keyframe = 1e3 * summary.total_seconds / std::max(1, summary.num_keyframes);
  const eval::ClassAccuracy& all = relative->accuracy.all();
  std::printf(
      "relative F1@0.05 %.3f F1@0.1 %.3f F1@0.2 %.3f mean %.4f m vertical %.4f m | dashes %d of %d separate "
      "(%d merged, %d missed) = %.3f | %.2f ms per keyframe (%d keyframes, %.2f s) | grid %.1f MB, peak RSS %.0f MB "
      "(%.0f MB before reconstructing)\n",
      all.f1[0], all.f1[1], all.f1[2], all.mean_m, all.mean_vertical_m, dashes.separate, dashes.seen, dashes.merged,
      dashes.missed, dashes.recall(), ms_per_keyframe, summary.num_keyframes, summary.total_seconds,
      summary.grid_bytes / 1048576.0, usage.ru_maxrss / 1024.0, before_usage.ru_maxrss / 1024.0);

  bench::JsonReport report;
  report.Add("keyframes", summary.num_keyframes);
  report.Add("edges", summary.num_edges);
  report.Add("relative_f1_005", all.f1[0]);
  report.Add("relative_f1_010", all.f1[1]);
  report.Add("relative_f1_020", all.f1[2]);
  report.Add("relative_mean_m", all.mean_m);
  report.Add("absolute_f1_010", absolute->all().f1[1]);
  report.Add("absolute_mean_m", absolute->all().mean_m);
  report.Add("mean_vertical_m", all.mean_vertical_m);
  report.Add("dash_recall", dashes.recall());
  report.Add("ms_per_keyframe", ms_per_keyframe);
  report.Add("mesh_seconds", summary.mesh_seconds);
  report.Add("fuse_seconds", summary.fuse_seconds);
  report.Add("extract_seconds", summary.extract_seconds);
  report.Add("refine_seconds", summary.refine_seconds);
  report.Add("grid_mb", summary.grid_bytes / 1048576.0);
  report.Add("peak_rss_mb", usage.ru_maxrss / 1024.0);
  const std::string out = absl::GetFlag(FLAGS_out);
  if (!out.empty()) {
    fs::create_directories(fs::path(out).parent_path());
    if (!report.Write(out)) std::fprintf(stderr, "cannot write %s\n", out.c_str());
  }
  return 0;
}

}  // namespace
}  // namespace semedge::reconstruct

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  return semedge::reconstruct::Run();
}
