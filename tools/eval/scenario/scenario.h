// One evaluation scenario run through the system: a world, recorded drives, their upload,
// and what the backend made of them, with the ground truth beside it.
//
// Modes:
//   services  a throwaway PostGIS (or --db_url) and the services as child processes on
//             loopback; the vehicles replay their recordings over gRPC and the results are
//             read back from the database.
//   attached  services that already run (ingest_target, tiles_target, db_url and the
//             vehicles' token secret given): the recording is replayed into them and their
//             own workers do the rest; nothing is started or stopped.
//   inproc    the same core libraries without network and database.
// Stages the backend does not have yet are listed as missing, never faked.
//
//   ScenarioOptions options;
//   options.out_dir = "/tmp/eval";
//   absl::StatusOr<ScenarioResult> result = RunScenario(options, world);

#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "clients/vehicle_sim/app/recorder.h"
#include "clients/vehicle_sim/app/replay.h"
#include "clients/vehicle_sim/app/world_spec.h"
#include "clients/vehicle_sim/world/world.h"
#include "common/db/embedded_postgis.h"
#include "tools/eval/scenario/service_process.h"

namespace semedge::eval {

// What of the true keyframe poses a diagnostic run reconstructs the map from.
enum class TruthForMap { kNone, kPose, kPosition, kRotation };

// "merged poses", "true poses", "true positions, merged rotations", "merged positions, true rotations".
std::string MapPosesName(TruthForMap truth);
// From "pose", "position" or "rotation" (and "" for kNone); INVALID_ARGUMENT naming the flag otherwise.
absl::StatusOr<TruthForMap> ParseTruthForMap(absl::string_view name);

struct ScenarioOptions {
  vehicle_sim::WorldSpec world;
  vehicle_sim::Recorder::Options record;
  bool inproc = false;
  // A diagnostic (inproc only): reconstruct from the true keyframe poses, or from their true
  // positions or rotations beside the merged rest, instead of the merged poses, so that the
  // map's error splits into what the merge (and which part of its poses) and what the
  // reconstruction leave. The pose figures still measure the merge.
  TruthForMap reconstruct_from_truth = TruthForMap::kNone;
  // An existing database; empty: a throwaway PostGIS cluster.
  std::string db_url;
  // Attached mode: the running stack's ingest service and tile server (gRPC, HOST:PORT) and
  // the file with the secret that signs its vehicle tokens; db_url is then its database.
  std::string ingest_target;
  std::string tiles_target;
  std::string token_secret_file;
  bool attached() const { return !ingest_target.empty(); }
  // Attached mode: give up when the stack's workers have not finished the jobs by then.
  double jobs_timeout_s = 3600.0;
  // Where the service programs are (semedge-ingest, ...).
  std::string bin_dir = "build/bin";
  // Vehicles uploading at once.
  int vehicles = 4;
  std::string out_dir;
  bool progress = true;
  // Leave the services running when done (services mode): ScenarioResult::stack holds them.
  bool keep_serving = false;
  // semedge-merge processes (services mode; attached mode starts none); they start once every submap is stored, so
  // that each tile is merged once, as --inproc does.
  int merge_workers = 2;
  // The workers' --margin_m.
  double merge_margin_m = 40.0;
  // semedge-reconstruct processes (services mode); they start once every tile is merged.
  int reconstruct_workers = 2;
};

// The services of a services-mode run, kept up for browsing when asked; they stop when
// this is destroyed.
struct ServiceStack {
  std::unique_ptr<db::EmbeddedPostgis> database;  // null with --db_url
  std::unique_ptr<ServiceProcess> ingest;
  std::vector<std::unique_ptr<ServiceProcess>> merge;
  std::vector<std::unique_ptr<ServiceProcess>> reconstruct;
  std::unique_ptr<ServiceProcess> tiles;
  std::string db_url;
  std::string ingest_target;
  // The tile server: gRPC MapService, and HTTP (viewer at /, tiles, GeoJSON).
  std::string tiles_grpc_target;
  std::string tiles_http_url;
  std::string token_secret_file;
};

// A keyframe pose in the world's ENU frame.
struct KeyframePose {
  std::string submap_id;
  int keyframe_index = 0;
  int64_t stamp_ns = 0;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
};

struct ScenarioResult {
  std::string mode;
  // The poses the map was reconstructed from (ScenarioOptions::reconstruct_from_truth).
  TruthForMap map_from = TruthForMap::kNone;
  vehicle_sim::RecordSummary record;
  std::optional<vehicle_sim::ReplaySummary> replay;
  // Stages that ran, and those the backend does not have yet (with the reason).
  std::vector<std::string> stages_run;
  std::map<std::string, std::string> stages_missing;
  // Seconds per stage in the order run.
  std::vector<std::pair<std::string, double>> runtime_s;
  double total_s = 0.0;
  std::map<std::string, double> peak_rss_mib;
  // Submaps as stored (services) or as decoded (inproc).
  int submaps_stored = 0;
  uint64_t bytes_stored = 0;
  std::map<std::string, int64_t> jobs_by_kind_and_state;
  // Per stored keyframe: the frontend's pose (anchor plus relative pose, in the world
  // frame) and the truth, in the same order, sorted by time.
  std::vector<KeyframePose> frontend;
  std::vector<KeyframePose> truth;
  // After merge, in the same order (empty when the merge did not run). A keyframe merged in
  // several tiles (the tiles' margins overlap) takes the pose of the tile that contains it.
  std::vector<KeyframePose> merged;
  // Merge figures summed over the tiles.
  int tiles_merged = 0;
  int64_t inter_session_pairs_tried = 0;
  // Candidate pairs left untried beside a verified closure of the same two submaps
  // (MergeCore::Options::min_closure_spacing_m): the tried ones are those farther from one.
  int64_t inter_session_pairs_covered = 0;
  int64_t inter_session_closures_accepted = 0;
  // Per merged tile ("z/x/y"), the groups of its keyframes that only GPS places relative to
  // each other (MergeSummary::num_joined_groups).
  std::map<std::string, int> joined_groups;
  // ... and, where there are several, how far apart their nearest keyframes are, m
  // (MergeSummary::nearest_group_gap_m).
  std::map<std::string, double> nearest_group_gap_m;
  // Accepted closures between sessions per keyframe pair tried (DESIGN.md, Evaluation).
  double registration_success() const {
    return inter_session_pairs_tried > 0
               ? static_cast<double>(inter_session_closures_accepted) / inter_session_pairs_tried
               : 0.0;
  }
  // The map as served (services mode: read back through the tile server's gRPC API) or as
  // reconstructed (inproc), in the world's ENU frame; empty when reconstruction did not run.
  struct MapEdge {
    std::string edge_class;
    std::string type;
    bool closed = false;
    std::vector<Eigen::Vector3d> points;
  };
  std::vector<MapEdge> edges;
  bool reconstructed = false;
  // Camera centres of the keyframes, world frame, by session (for coverage).
  std::map<std::string, std::vector<Eigen::Vector3d>> keyframes_by_session;
  // With ScenarioOptions::keep_serving, the running services.
  std::shared_ptr<ServiceStack> stack;
};

absl::StatusOr<ScenarioResult> RunScenario(const ScenarioOptions& options, const vehicle_sim::World& world);

}  // namespace semedge::eval
