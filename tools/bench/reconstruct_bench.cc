// semedge-bench-reconstruct: accuracy, speed and memory of the reconstruct core
// (services/reconstruct/reconstruct_core.h) on drives recorded in the built-in town.
//
// Records --sessions drives per recorder seed, reconstructs the tile that holds the town's
// centre from the TRUE keyframe poses (the merge's error is left out on purpose: this measures
// reconstruction alone), and prints
//   - P/R/F1 at 5/10/20/50 cm, mean/median/p95 horizontal and mean vertical error per class,
//     absolute and relative (tools/eval/metrics),
//   - the share of ground-truth dashes found as separate outlines,
//   - seconds per stage, ms per keyframe on one core, grid memory and peak RSS,
//   - beside them, as the baseline of the same run, the same reconstruction without the
//     refinement (steps 1-3): its time and accuracy, and the ratio.
// Figures also go to --out as JSON.

#include <sys/resource.h>
#include <unistd.h>

#include <cmath>
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "clients/vehicle_sim/app/world_spec.h"
#include "services/merge/merge_test_util.h"
#include "services/merge/tile_frame.h"
#include "services/reconstruct/reconstruct_core.h"
#include "services/reconstruct/reconstruct_sim_util.h"
#include "tools/bench/bench_report.h"
#include "tools/eval/metrics/dash_recall.h"
#include "tools/eval/metrics/edge_accuracy.h"

ABSL_FLAG(std::string, seeds, "28,266,207", "recorder seeds, comma separated");
ABSL_FLAG(int, sessions, 2, "drives per recorder seed");
ABSL_FLAG(double, km_per_session, 0.6, "route length per drive, km");
ABSL_FLAG(bool, refine, true, "run step 4 (refinement)");
ABSL_FLAG(double, max_range_m, -1.0, "ReconstructCore::Options::max_range_m (negative: default)");
ABSL_FLAG(double, far_range_m, -1.0, "ReconstructCore::Options::far_range_m (negative: default; 0: off)");
ABSL_FLAG(double, mesh_extend_m, -1.0, "GroundMesh::Options::extend_m (negative: default)");
ABSL_FLAG(int, min_inside_votes, -1, "ReconstructCore::Options::min_inside_votes (negative: default)");
ABSL_FLAG(double, inside_ratio, -1.0, "ReconstructCore::Options::inside_ratio (negative: default)");
ABSL_FLAG(int, sure_inside_votes, -1, "ReconstructCore::Options::sure_inside_votes (negative: default)");
ABSL_FLAG(bool, crown, true, "ReconstructCore::Options::crown_from_road_edges");
ABSL_FLAG(double, band_m, -1.0, "ReconstructCore::Options::band_m (negative: default)");
ABSL_FLAG(double, sample_spacing_px, -1.0, "ReconstructCore::Options::sample_spacing_px (negative: default)");
ABSL_FLAG(int, refine_iterations, -1, "ReconstructCore::Options::refine_iterations (negative: default)");
ABSL_FLAG(bool, clip, false, "clip to the tile's core box");
ABSL_FLAG(std::string, out, "build/bench/reconstruct.json", "JSON figures");
ABSL_FLAG(std::string, dump_dir, "", "if set: per-sample errors and the edges as CSV files there, for diagnosis");

namespace semedge::reconstruct {
namespace {

namespace fs = std::filesystem;

// Ground-truth edges with their types, in the tile frame, for the diagnosis dump.
struct TypedEdge {
  std::string type;
  bool closed = true;
  std::vector<Eigen::Vector3d> points;
};

// The nearest ground-truth segment of a class to a point: its edge, its length and the
// distance to it, searched by brute force over a coarse grid.
class TypedEdgeIndex {
 public:
  explicit TypedEdgeIndex(const std::vector<TypedEdge>* edges, const std::vector<eval::Edge>* classes)
      : edges_(edges), classes_(classes) {
    for (size_t e = 0; e < edges->size(); ++e) {
      const std::vector<Eigen::Vector3d>& p = (*edges)[e].points;
      const size_t n = p.size();
      const size_t segments = (*edges)[e].closed ? n : n - 1;
      for (size_t s = 0; s < segments; ++s) {
        const Eigen::Vector2d a = p[s].head<2>();
        const Eigen::Vector2d b = p[(s + 1) % n].head<2>();
        for (int64_t ix = Cell(std::min(a.x(), b.x())); ix <= Cell(std::max(a.x(), b.x())); ++ix) {
          for (int64_t iy = Cell(std::min(a.y(), b.y())); iy <= Cell(std::max(a.y(), b.y())); ++iy) {
            cells_[Key(ix, iy)].push_back({static_cast<int>(e), static_cast<int>(s)});
          }
        }
      }
    }
  }
  struct Found {
    int edge = -1;
    int segment = -1;
    double distance = std::numeric_limits<double>::infinity();
    double segment_length = 0.0;
    double t = 0.0;
  };
  Found Nearest(const Eigen::Vector2d& q, const std::string& edge_class) const {
    Found best;
    for (int64_t ix = Cell(q.x()) - 1; ix <= Cell(q.x()) + 1; ++ix) {
      for (int64_t iy = Cell(q.y()) - 1; iy <= Cell(q.y()) + 1; ++iy) {
        const auto it = cells_.find(Key(ix, iy));
        if (it == cells_.end()) continue;
        for (const auto& [e, s] : it->second) {
          if ((*classes_)[e].edge_class != edge_class) continue;
          const std::vector<Eigen::Vector3d>& p = (*edges_)[e].points;
          const Eigen::Vector2d a = p[s].head<2>();
          const Eigen::Vector2d b = p[(s + 1) % p.size()].head<2>();
          const Eigen::Vector2d ab = b - a;
          const double l2 = std::max(1e-12, ab.squaredNorm());
          const double t = std::clamp((q - a).dot(ab) / l2, 0.0, 1.0);
          const double d = (q - a - t * ab).norm();
          if (d < best.distance) best = {e, s, d, std::sqrt(l2), t};
        }
      }
    }
    return best;
  }

 private:
  static int64_t Cell(double v) { return static_cast<int64_t>(std::floor(v / 2.0)); }
  static int64_t Key(int64_t ix, int64_t iy) { return (ix << 32) ^ (iy & 0xffffffff); }
  const std::vector<TypedEdge>* edges_;
  const std::vector<eval::Edge>* classes_;
  std::unordered_map<int64_t, std::vector<std::pair<int, int>>> cells_;
};

void Dump(const std::string& dir,
          const vehicle_sim::World& world,
          const merge::TileFrame& frame,
          const std::vector<eval::Edge>& truth_edges,
          const ReconstructRequest& request,
          const std::vector<ReconstructedEdge>& edges,
          const eval::EdgeAccuracy& accuracy) {
  fs::create_directories(dir);
  std::vector<TypedEdge> typed;
  for (const vehicle_sim::GroundTruthEdge& edge : world.GroundTruthEdges()) {
    TypedEdge out;
    out.type = vehicle_sim::EdgeTypeName(edge.edge_type);
    out.closed = edge.closed;
    for (const Eigen::Vector3d& p : edge.points_in_enu) {
      const vehicle_sim::GeodeticPoint g = world.frame().ToGeodetic(p);
      out.points.push_back(frame.ToTile({g.latitude_deg, g.longitude_deg, g.altitude_m}));
    }
    typed.push_back(std::move(out));
  }
  const TypedEdgeIndex index(&typed, &truth_edges);
  std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> cameras;
  for (const auto& [id, pose] : request.tile_from_vehicle) {
    const Eigen::Vector2d forward = (pose.rotation * Eigen::Vector3d::UnitX()).head<2>().normalized();
    cameras.emplace_back(pose.translation.head<2>() + 1.5 * forward, forward);
  }
  auto range = [&](const Eigen::Vector2d& q) {
    double best = std::numeric_limits<double>::infinity();
    for (const auto& [c, f] : cameras) {
      const Eigen::Vector2d d = q - c;
      if (d.dot(f) < 2.0) continue;
      best = std::min(best, d.norm());
    }
    return best;
  };
  auto in_junction = [&](const Eigen::Vector3d& p) {
    const geo::Wgs84 g = frame.ToWgs84(p);
    const Eigen::Vector3d enu = world.frame().ToEnu(g.latitude_deg, g.longitude_deg, g.altitude_m);
    const std::optional<vehicle_sim::RoadSurfacePoint> s = world.RoadSurfaceAt(enu.head<2>());
    if (!s) return -1;
    return s->road.valid() ? 0 : 1;
  };
  auto write = [&](const std::string& name, const std::vector<eval::SampleError>& samples) {
    std::ofstream f(fs::path(dir) / name);
    f << "x,y,z,class,h,v,gt_edge,gt_type,gt_seg_len,gt_t,range,junction\n";
    for (const eval::SampleError& s : samples) {
      const std::string& cls = accuracy.class_names[s.class_index];
      const TypedEdgeIndex::Found found = index.Nearest(s.point_m.head<2>(), cls);
      f << absl::StrFormat("%.3f,%.3f,%.3f,%s,%.4f,%.4f,%d,%s,%.3f,%.3f,%.2f,%d\n", s.point_m.x(), s.point_m.y(),
                           s.point_m.z(), cls, std::isfinite(s.horizontal_m) ? s.horizontal_m : 9.0,
                           std::isfinite(s.vertical_m) ? s.vertical_m : 0.0, found.edge,
                           found.edge >= 0 ? typed[found.edge].type : "none", found.segment_length, found.t,
                           std::min(99.0, range(s.point_m.head<2>())), in_junction(s.point_m));
    }
  };
  write("rec.csv", accuracy.rec_errors);
  write("gt.csv", accuracy.gt_errors);
  std::ofstream f(fs::path(dir) / "edges.csv");
  f << "set,edge,class,type,closed,obs,sessions,residual,x,y,z\n";
  for (size_t e = 0; e < edges.size(); ++e) {
    for (const Eigen::Vector3d& p : edges[e].points_in_tile) {
      f << absl::StrFormat("rec,%d,%s,%s,%d,%d,%d,%.3f,%.3f,%.3f,%.3f\n", e, testing::ClassName(edges[e].semantic_class),
                           edges[e].type, edges[e].closed, edges[e].observation_count, edges[e].session_count,
                           edges[e].residual_px, p.x(), p.y(), p.z());
    }
  }
  for (size_t e = 0; e < typed.size(); ++e) {
    for (const Eigen::Vector3d& p : typed[e].points) {
      f << absl::StrFormat("gt,%d,%s,%s,%d,0,0,0,%.3f,%.3f,%.3f\n", e, truth_edges[e].edge_class, typed[e].type,
                           typed[e].closed, p.x(), p.y(), p.z());
    }
  }
  std::ofstream k(fs::path(dir) / "cameras.csv");
  k << "x,y,fx,fy\n";
  for (const auto& [c, fw] : cameras) k << absl::StrFormat("%.3f,%.3f,%.4f,%.4f\n", c.x(), c.y(), fw.x(), fw.y());
}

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
  if (absl::GetFlag(FLAGS_far_range_m) >= 0) options.far_range_m = absl::GetFlag(FLAGS_far_range_m);
  if (absl::GetFlag(FLAGS_mesh_extend_m) >= 0) options.mesh.extend_m = absl::GetFlag(FLAGS_mesh_extend_m);
  if (absl::GetFlag(FLAGS_min_inside_votes) >= 0) options.min_inside_votes = absl::GetFlag(FLAGS_min_inside_votes);
  if (absl::GetFlag(FLAGS_inside_ratio) >= 0) options.inside_ratio = absl::GetFlag(FLAGS_inside_ratio);
  if (absl::GetFlag(FLAGS_sure_inside_votes) >= 0) options.sure_inside_votes = absl::GetFlag(FLAGS_sure_inside_votes);
  options.crown_from_road_edges = absl::GetFlag(FLAGS_crown);
  if (absl::GetFlag(FLAGS_band_m) >= 0) options.band_m = absl::GetFlag(FLAGS_band_m);
  if (absl::GetFlag(FLAGS_sample_spacing_px) >= 0) options.sample_spacing_px = absl::GetFlag(FLAGS_sample_spacing_px);
  if (absl::GetFlag(FLAGS_refine_iterations) >= 0) options.refine_iterations = absl::GetFlag(FLAGS_refine_iterations);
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
  eval::EdgeEvalOptions eval_options;
  eval_options.export_sample_errors = !absl::GetFlag(FLAGS_dump_dir).empty();
  absl::StatusOr<eval::EdgeAccuracy> absolute = eval::EvaluateEdges(truth.edges, reconstructed, *seen, eval_options);
  absl::StatusOr<eval::RelativeAccuracy> relative =
      eval::EvaluateEdgesRelative(truth.edges, reconstructed, *seen, eval::RelativeEvalOptions());
  if (!absolute.ok() || !relative.ok()) {
    std::fprintf(stderr, "evaluate failed\n");
    return 1;
  }
  std::printf("absolute:\n%s\nrelative:\n%s\n", absolute->BriefReport().c_str(),
              relative->accuracy.BriefReport().c_str());
  if (!absl::GetFlag(FLAGS_dump_dir).empty()) {
    Dump(absl::GetFlag(FLAGS_dump_dir), *world, frame, truth.edges, request, result->edges, *absolute);
  }
  absl::StatusOr<eval::DashRecall> found =
      eval::DashesFound(truth.dashes, reconstructed, *seen, eval::DashRecallOptions());
  if (!found.ok()) {
    std::fprintf(stderr, "dashes: %s\n", std::string(found.status().message()).c_str());
    return 1;
  }
  const eval::DashRecall& dashes = *found;
  const double ms_per_keyframe = 1e3 * summary.total_seconds / std::max(1, summary.num_keyframes);
  const eval::ClassAccuracy& all = relative->accuracy.all();
  std::printf(
      "relative F1@0.05 %.3f F1@0.1 %.3f F1@0.2 %.3f mean %.4f m vertical %.4f m | dashes (absolute) %d of %d apart "
      "(%d merged, %d missed) = %.3f | %.2f ms per keyframe (%d keyframes, %.2f s) | grid %.1f MB, peak RSS %.0f MB "
      "(%.0f MB before reconstructing)\n",
      all.f1[0], all.f1[1], all.f1[2], all.mean_m, all.mean_vertical_m, dashes.separate, dashes.seen, dashes.merged,
      dashes.missed, dashes.recall(), ms_per_keyframe, summary.num_keyframes, summary.total_seconds,
      summary.grid_bytes / 1048576.0, usage.ru_maxrss / 1024.0, before_usage.ru_maxrss / 1024.0);

  // The baseline, in the same run: the same reconstruction without step 4 (the refinement),
  // so the ratio is what refining costs and the figures beside it what it gains.
  ReconstructCore::Options baseline_options = options;
  baseline_options.refine = false;
  absl::StatusOr<ReconstructResult> baseline = ReconstructCore(baseline_options).Reconstruct(request);
  if (!baseline.ok()) {
    std::fprintf(stderr, "reconstruct (baseline): %s\n", std::string(baseline.status().message()).c_str());
    return 1;
  }
  absl::StatusOr<eval::RelativeAccuracy> baseline_relative = eval::EvaluateEdgesRelative(
      truth.edges, testing::ToEval(baseline->edges), *seen, eval::RelativeEvalOptions());
  if (!baseline_relative.ok()) return 1;
  const double baseline_ms_per_keyframe =
      1e3 * baseline->summary.total_seconds / std::max(1, baseline->summary.num_keyframes);
  const eval::ClassAccuracy& baseline_all = baseline_relative->accuracy.all();
  std::printf(
      "baseline (same run, without refinement): %.2f ms per keyframe, relative F1@0.05 %.3f mean %.4f m | "
      "with refinement %.2fx the time, F1@0.05 %+.3f, mean %+.4f m\n",
      baseline_ms_per_keyframe, baseline_all.f1[0], baseline_all.mean_m, ms_per_keyframe / baseline_ms_per_keyframe,
      all.f1[0] - baseline_all.f1[0], all.mean_m - baseline_all.mean_m);

  bench::JsonReport report;
  report.Add("keyframes", summary.num_keyframes);
  report.Add("baseline_ms_per_keyframe", baseline_ms_per_keyframe);
  report.Add("ms_per_keyframe_vs_baseline", ms_per_keyframe / baseline_ms_per_keyframe);
  report.Add("baseline_relative_f1_005", baseline_all.f1[0]);
  report.Add("baseline_relative_mean_m", baseline_all.mean_m);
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
  report.Add("refine_solve_seconds", summary.refine_solve_seconds);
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
