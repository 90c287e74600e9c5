#include "tools/eval/scenario/scenario.h"

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <thread>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "clients/uploader/uploader.h"
#include "common/auth/token.h"
#include "common/db/connection.h"
#include "common/db/embedded_postgis.h"
#include "common/db/migrations.h"
#include "common/geo/local_frame.h"
#include "common/geo/tile_math.h"
#include "common/submap/codec.h"
#include "common/submap/submap_geometry.h"
#include "common/submap/validate.h"
#include "common/util/hex.h"
#include "nlohmann/json.hpp"
#include "services/merge/tile_merger.h"
#include "services/merge/tile_store.h"
#include "services/reconstruct/tile_reconstructor.h"
#include "common/submap/semantic_class.h"
#include "semedge/v1/map.grpc.pb.h"
#include "tools/eval/scenario/service_process.h"
#include "common/util/file.h"

namespace semedge::eval {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

class StageTimer {
 public:
  explicit StageTimer(ScenarioResult* result) : result_(result) {}
  void Done(const std::string& stage) {
    const Clock::time_point now = Clock::now();
    result_->runtime_s.emplace_back(stage, std::chrono::duration<double>(now - last_).count());
    result_->stages_run.push_back(stage);
    last_ = now;
  }

 private:
  ScenarioResult* result_;
  Clock::time_point last_ = Clock::now();
};

void Say(const ScenarioOptions& options, const std::string& line) {
  if (options.progress) std::fprintf(stderr, "eval: %s\n", line.c_str());
}

// True keyframe poses of a recording, keyed by (submap id, keyframe index).
absl::StatusOr<std::map<std::pair<std::string, int>, KeyframePose>> ReadTruth(const std::string& dir) {
  std::map<std::pair<std::string, int>, KeyframePose> truth;
  for (const auto& entry : fs::directory_iterator(fs::path(dir) / "truth")) {
    if (entry.path().extension() != ".csv") continue;
    std::ifstream csv(entry.path());
    std::string line;
    std::getline(csv, line);  // header
    while (std::getline(csv, line)) {
      const std::vector<std::string> f = absl::StrSplit(line, ',');
      if (f.size() != 10) return absl::DataLossError(absl::StrCat(entry.path().string(), ": bad row '", line, "'"));
      KeyframePose pose;
      pose.submap_id = f[0];
      double v[7];
      if (!absl::SimpleAtoi(f[1], &pose.keyframe_index) || !absl::SimpleAtoi(f[2], &pose.stamp_ns)) {
        return absl::DataLossError(absl::StrCat(entry.path().string(), ": bad row '", line, "'"));
      }
      for (int i = 0; i < 7; ++i) {
        if (!absl::SimpleAtod(f[3 + i], &v[i])) {
          return absl::DataLossError(absl::StrCat(entry.path().string(), ": bad number in '", line, "'"));
        }
      }
      pose.position = Eigen::Vector3d(v[0], v[1], v[2]);
      pose.rotation = Eigen::Quaterniond(v[3], v[4], v[5], v[6]);
      truth[{pose.submap_id, pose.keyframe_index}] = pose;
    }
  }
  return truth;
}

// The keyframes of a submap in the world frame: anchor (WGS84 and ENU orientation there)
// composed with each keyframe's relative pose.
std::vector<KeyframePose> KeyframesInWorld(const submap::Submap& submap, const vehicle_sim::World& world) {
  const geo::LocalFrame anchor_frame(
      geo::Wgs84{submap.anchor.latitude_deg, submap.anchor.longitude_deg, submap.anchor.altitude_m});
  std::vector<KeyframePose> poses;
  for (size_t k = 0; k < submap.keyframes.size(); ++k) {
    const submap::Keyframe& kf = submap.keyframes[k];
    const Eigen::Vector3d in_anchor_enu = submap.anchor.enu_from_anchor * kf.anchor_from_vehicle.translation;
    const geo::Wgs84 wgs84 = anchor_frame.ToWgs84(in_anchor_enu);
    KeyframePose pose;
    pose.submap_id = submap.submap_id;
    pose.keyframe_index = static_cast<int>(k);
    pose.stamp_ns = kf.stamp_ns;
    pose.position = world.frame().ToEnu(wgs84.latitude_deg, wgs84.longitude_deg, wgs84.altitude_m);
    pose.rotation = submap.anchor.enu_from_anchor * kf.anchor_from_vehicle.rotation;
    poses.push_back(pose);
  }
  return poses;
}

double SelfPeakRssMib() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0;  // kB on Linux
}

// The stored blobs of the given submaps (the database may hold other drives too).
absl::StatusOr<std::vector<std::string>> StoredBlobs(db::Connection& conn, const std::set<std::string>& submap_ids) {
  // Submap ids have no commas (submap::Validate).
  absl::StatusOr<db::Result> rows =
      conn.Exec("SELECT encode(blob, 'hex') FROM submaps WHERE submap_id = ANY(string_to_array($1, ','))"
                " ORDER BY submap_id",
                {db::Param::Text(absl::StrJoin(submap_ids, ","))});
  if (!rows.ok()) return rows.status();
  std::vector<std::string> blobs;
  for (int r = 0; r < rows->rows(); ++r) {
    std::optional<std::string> blob = util::FromHex(rows->Get(r, 0));
    if (!blob) return absl::DataLossError("submaps.blob: not hex");
    blobs.push_back(std::move(*blob));
  }
  return blobs;
}

using TilePoses = std::map<geo::TileKey, std::map<merge::KeyframeId, merge::GlobalPose>>;

// Adds a tile's merge figures (tiles.merge_stats, TileMerger::Outcome::StatsJson).
absl::Status AddMergeStats(const geo::TileKey& tile, const std::string& stats_json, ScenarioResult* result) {
  const nlohmann::json stats = nlohmann::json::parse(stats_json, nullptr, /*allow_exceptions=*/false);
  if (!stats.is_object()) return absl::DataLossError(absl::StrCat("tiles.merge_stats: not a JSON object: ", stats_json));
  ++result->tiles_merged;
  if (stats.contains("joined_groups")) result->joined_groups[tile.ToString()] = stats.value("joined_groups", 0);
  if (stats.value("joined_groups", 0) > 1 && stats.contains("nearest_group_gap_m")) {
    result->nearest_group_gap_m[tile.ToString()] = stats.value("nearest_group_gap_m", 0.0);
  }
  result->inter_session_pairs_tried += stats.value("inter_session_pairs_tried", int64_t{0});
  result->inter_session_pairs_covered += stats.value("inter_session_pairs_covered", int64_t{0});
  result->inter_session_closures_accepted += stats.value("inter_session_closures_accepted", int64_t{0});
  return absl::OkStatus();
}

// Waits until no job of `kind` is pending or running; `workers` (none in attached mode) must
// keep running meanwhile.
absl::Status AwaitJobs(const ScenarioOptions& options,
                       const std::string& kind,
                       db::Connection& conn,
                       std::vector<std::unique_ptr<ServiceProcess>>& workers,
                       Clock::time_point deadline) {
  int64_t last_left = -1;
  while (true) {
    absl::StatusOr<db::Result> jobs = conn.Exec(
        "SELECT count(*) FILTER (WHERE state IN ('pending', 'running')), count(*) FILTER (WHERE state = 'failed'),"
        " count(*) FROM jobs WHERE kind = $1",
        {db::Param::Text(kind)});
    if (!jobs.ok()) return jobs.status();
    const int64_t left = jobs->GetInt64(0, 0);
    if (left != last_left) {
      Say(options, absl::StrCat(kind, ": ", jobs->GetInt64(0, 2) - left, " of ", jobs->GetInt64(0, 2), " tiles done",
                                jobs->GetInt64(0, 1) > 0 ? absl::StrCat(", ", jobs->GetInt64(0, 1), " parked") : ""));
      last_left = left;
    }
    if (left == 0) return absl::OkStatus();
    for (auto& worker : workers) {
      if (!worker->Running()) {
        return absl::InternalError(absl::StrCat(worker->name(), " exited:\n", worker->LogTail()));
      }
    }
    if (Clock::now() > deadline) {
      return absl::DeadlineExceededError(absl::StrCat(left, " ", kind, " jobs still pending or running after ",
                                                      options.jobs_timeout_s, " s (jobs_timeout_s)"));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
}

// Starts `count` workers of `program` ("merge" runs semedge-merge), waits until no job of
// that kind is pending or running; the workers keep running (idle) afterwards.
absl::Status RunWorkers(const ScenarioOptions& options,
                        const std::string& kind,
                        int count,
                        const std::vector<std::string>& extra_args,
                        const std::string& db_url,
                        db::Connection& conn,
                        const fs::path& logs,
                        ScenarioResult* result,
                        std::vector<std::unique_ptr<ServiceProcess>>* workers) {
  for (int i = 0; i < count; ++i) {
    const std::string name = absl::StrCat(kind, "-", i);
    std::vector<std::string> args = {absl::StrCat("--db_url=", db_url), absl::StrCat("--worker_id=eval-", name),
                                     "--poll_ms=500"};
    args.insert(args.end(), extra_args.begin(), extra_args.end());
    // One thread per worker, as deployed (OMP_NUM_THREADS, for any OpenMP region that the
    // solves, common/slam/solve.h, do not hold already), unless this environment says otherwise.
    absl::StatusOr<std::unique_ptr<ServiceProcess>> worker = ServiceProcess::Start(
        name, (fs::path(options.bin_dir) / absl::StrCat("semedge-", kind)).string(), args,
        (logs / (name + ".log")).string(), {"OMP_NUM_THREADS=1"});
    if (!worker.ok()) return worker.status();
    workers->push_back(std::move(*worker));
  }
  if (absl::Status done = AwaitJobs(options, kind, conn, *workers, Clock::time_point::max()); !done.ok()) return done;
  for (auto& worker : *workers) result->peak_rss_mib[worker->name()] = worker->PeakRssMib();
  return absl::OkStatus();
}

// Waits until a gRPC server answers its health check; `process` is null for a service that
// this run did not start.
absl::Status AwaitHealthy(const std::string& target, ServiceProcess* process) {
  const Clock::time_point deadline = Clock::now() + std::chrono::seconds(60);
  // A fresh channel per attempt: a channel that failed to connect backs off for seconds.
  while (!uploader::CheckHealth(grpc::CreateChannel(target, grpc::InsecureChannelCredentials()), "",
                                std::chrono::milliseconds(500))
              .ok()) {
    if (process != nullptr && !process->Running()) {
      return absl::UnavailableError(absl::StrCat(process->name(), " exited at start:\n", process->LogTail()));
    }
    if (Clock::now() > deadline) {
      return absl::DeadlineExceededError(
          process != nullptr ? absl::StrCat(process->name(), " not serving after 60 s:\n", process->LogTail())
                             : absl::StrCat(target, ": no healthy gRPC server there after 60 s"));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return absl::OkStatus();
}

// The whole map through the tile server's gRPC API (MapService.GetEdges over the area the
// keyframes cover), in the world frame.
absl::StatusOr<std::vector<ScenarioResult::MapEdge>> ReadServedEdges(const std::string& target,
                                                                      const std::vector<submap::Submap>& submaps,
                                                                      const vehicle_sim::World& world) {
  geo::LonLatBox box{180.0, 90.0, -180.0, -90.0};
  for (const submap::Submap& submap : submaps) {
    for (const geo::Wgs84& p : submap::KeyframeTrack(submap)) {
      box.min_longitude_deg = std::min(box.min_longitude_deg, p.longitude_deg - 0.01);
      box.min_latitude_deg = std::min(box.min_latitude_deg, p.latitude_deg - 0.01);
      box.max_longitude_deg = std::max(box.max_longitude_deg, p.longitude_deg + 0.01);
      box.max_latitude_deg = std::max(box.max_latitude_deg, p.latitude_deg + 0.01);
    }
  }
  std::vector<ScenarioResult::MapEdge> edges;
  if (submaps.empty()) return edges;
  auto stub = v1::MapService::NewStub(grpc::CreateChannel(target, grpc::InsecureChannelCredentials()));
  v1::GetEdgesRequest request;
  request.mutable_bbox()->set_min_longitude_deg(box.min_longitude_deg);
  request.mutable_bbox()->set_min_latitude_deg(box.min_latitude_deg);
  request.mutable_bbox()->set_max_longitude_deg(box.max_longitude_deg);
  request.mutable_bbox()->set_max_latitude_deg(box.max_latitude_deg);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::minutes(5));
  std::unique_ptr<grpc::ClientReader<v1::GetEdgesResponse>> reader = stub->GetEdges(&context, request);
  v1::GetEdgesResponse page;
  while (reader->Read(&page)) {
    for (const v1::Edge& edge : page.edges()) {
      ScenarioResult::MapEdge out;
      out.edge_class = std::string(submap::SemanticClassName(edge.semantic_class()));
      out.type = edge.type();
      out.closed = edge.closed();
      for (const v1::Point3& p : edge.points()) {
        out.points.push_back(world.frame().ToEnu(p.latitude_deg(), p.longitude_deg(), p.altitude_m()));
      }
      // A closed outline as a line string repeats its first point; the edge model does not.
      if (out.closed && out.points.size() > 3 && out.points.front() == out.points.back()) out.points.pop_back();
      edges.push_back(std::move(out));
    }
  }
  const grpc::Status status = reader->Finish();
  if (!status.ok()) {
    return absl::Status(static_cast<absl::StatusCode>(status.error_code()),
                        absl::StrCat("MapService.GetEdges: ", status.error_message()));
  }
  return edges;
}

// The reconstruction of every merged tile, as the workers do it.
absl::StatusOr<std::vector<ScenarioResult::MapEdge>> ReconstructInProcess(const ScenarioOptions& options,
                                                                          const std::vector<submap::Submap>& submaps,
                                                                          const TilePoses& tile_poses,
                                                                          const vehicle_sim::World& world) {
  std::vector<const submap::Submap*> pointers;
  for (const submap::Submap& submap : submaps) pointers.push_back(&submap);
  const reconstruct::ReconstructCore core{reconstruct::ReconstructCore::Options()};
  std::vector<ScenarioResult::MapEdge> edges;
  int done = 0;
  for (const auto& [tile, poses] : tile_poses) {
    absl::StatusOr<std::vector<reconstruct::PublishedEdge>> tile_edges =
        reconstruct::ReconstructTileInputs(core, tile, pointers, poses, nullptr);
    if (!tile_edges.ok()) return tile_edges.status();
    for (const reconstruct::PublishedEdge& edge : *tile_edges) {
      ScenarioResult::MapEdge out;
      out.edge_class = std::string(submap::SemanticClassName(edge.semantic_class));
      out.type = edge.type;
      out.closed = edge.closed;
      for (const geo::Wgs84& p : edge.points) {
        out.points.push_back(world.frame().ToEnu(p.latitude_deg, p.longitude_deg, p.altitude_m));
      }
      edges.push_back(std::move(out));
    }
    Say(options, absl::StrCat("reconstruct: ", ++done, " of ", tile_poses.size(), " tiles done"));
  }
  return edges;
}

// The processing tiles that the submaps touch.
std::set<geo::TileKey> TilesTouched(const std::vector<submap::Submap>& submaps) {
  std::set<geo::TileKey> tiles;
  for (const submap::Submap& submap : submaps) {
    for (const geo::TileKey& tile : submap::TilesTouched(submap, geo::kProcessingZoom, submap::kFootprintRadiusM)) {
      tiles.insert(tile);
    }
  }
  return tiles;
}

// The aligned poses and merge figures of the merged tiles among `wanted`.
absl::StatusOr<TilePoses> ReadMergedTiles(db::Connection& conn,
                                          const std::set<geo::TileKey>& wanted,
                                          ScenarioResult* result) {
  absl::StatusOr<db::Result> tiles =
      conn.Exec("SELECT z, x, y, merge_stats::text FROM tiles WHERE merge_version > 0 ORDER BY z, x, y");
  if (!tiles.ok()) return tiles.status();
  TilePoses poses;
  for (int r = 0; r < tiles->rows(); ++r) {
    const geo::TileKey tile{static_cast<int>(tiles->GetInt64(r, 0)), tiles->GetInt64(r, 1), tiles->GetInt64(r, 2)};
    if (!wanted.count(tile)) continue;
    if (absl::Status added = AddMergeStats(tile, std::string(tiles->Get(r, 3)), result); !added.ok()) return added;
    absl::StatusOr<merge::StoredPoses> stored = merge::LoadAlignedPoses(conn, tile);
    if (!stored.ok()) return stored.status();
    poses[tile] = std::move(stored->poses);
  }
  return poses;
}

// The merge of every tile that the submaps touch, as the workers do it.
absl::StatusOr<TilePoses> MergeInProcess(const ScenarioOptions& options,
                                         const std::vector<submap::Submap>& submaps,
                                         ScenarioResult* result) {
  const std::set<geo::TileKey> tiles = TilesTouched(submaps);
  std::vector<const submap::Submap*> pointers;
  for (const submap::Submap& submap : submaps) pointers.push_back(&submap);
  const merge::MergeCore core{merge::MergeCore::Options()};
  TilePoses poses;
  int done = 0;
  for (const geo::TileKey& tile : tiles) {
    merge::TileMerger::Outcome outcome;
    absl::StatusOr<merge::MergeResult> merged =
        merge::MergeTileInputs(core, tile, options.merge_margin_m, pointers, {});
    if (!merged.ok()) return merged.status();
    if (!merged->summary.success) {
      return absl::InternalError(absl::StrCat("merge of tile ", tile.ToString(), " failed: ", merged->summary.reason));
    }
    outcome.summary = merged->summary;
    if (absl::Status added = AddMergeStats(tile, outcome.StatsJson(), result); !added.ok()) return added;
    poses[tile] = merged->GlobalPoses();
    Say(options, absl::StrCat("merge: ", ++done, " of ", tiles.size(), " tiles done"));
  }
  return poses;
}

// The tiles' keyframes as `tiles` holds them, each with the part of its true pose that
// `which` names (the rest merged).
absl::StatusOr<TilePoses> TruePoses(const TilePoses& tiles,
                                    const std::map<std::pair<std::string, int>, KeyframePose>& truth,
                                    const vehicle_sim::World& world,
                                    TruthForMap which) {
  TilePoses true_poses;
  for (const auto& [tile, poses] : tiles) {
    auto& out = true_poses[tile];
    for (const auto& [id, pose] : poses) {
      const auto true_pose = truth.find({id.submap_id, id.keyframe_index});
      if (true_pose == truth.end()) {
        return absl::DataLossError(absl::StrCat("no truth for ", id.submap_id, " keyframe ", id.keyframe_index));
      }
      merge::GlobalPose global = pose;
      if (which == TruthForMap::kPose || which == TruthForMap::kPosition) {
        const vehicle_sim::GeodeticPoint p = world.frame().ToGeodetic(true_pose->second.position);
        global.position = {p.latitude_deg, p.longitude_deg, p.altitude_m};
      }
      if (which == TruthForMap::kPose || which == TruthForMap::kRotation) {
        // As the evaluation reads merged poses back: the ENU frames at the keyframe and at the
        // world's origin differ by microradians here.
        global.enu_from_vehicle = true_pose->second.rotation;
      }
      out.emplace(id, global);
    }
  }
  return true_poses;
}

// Per keyframe, its pose from the tile that contains it, else from any tile that merged it.
std::map<std::pair<std::string, int>, merge::GlobalPose> PickKeyframePoses(const TilePoses& tiles) {
  std::map<std::pair<std::string, int>, merge::GlobalPose> picked;
  std::set<std::pair<std::string, int>> from_own_tile;
  for (const auto& [tile, poses] : tiles) {
    for (const auto& [id, pose] : poses) {
      const std::pair<std::string, int> key{id.submap_id, id.keyframe_index};
      const bool own = geo::TileContaining(pose.position.longitude_deg, pose.position.latitude_deg, tile.z) == tile;
      if (own) {
        picked[key] = pose;
        from_own_tile.insert(key);
      } else if (!from_own_tile.count(key)) {
        picked.emplace(key, pose);
      }
    }
  }
  return picked;
}

}  // namespace

std::string MapPosesName(TruthForMap truth) {
  switch (truth) {
    case TruthForMap::kNone:
      return "merged poses";
    case TruthForMap::kPose:
      return "true poses";
    case TruthForMap::kPosition:
      return "true positions, merged rotations";
    case TruthForMap::kRotation:
      return "merged positions, true rotations";
  }
  return "merged poses";
}

absl::StatusOr<TruthForMap> ParseTruthForMap(absl::string_view name) {
  if (name.empty()) return TruthForMap::kNone;
  if (name == "pose") return TruthForMap::kPose;
  if (name == "position") return TruthForMap::kPosition;
  if (name == "rotation") return TruthForMap::kRotation;
  return absl::InvalidArgumentError(
      absl::StrCat("reconstruct_from_truth: '", name, "' is none of pose, position, rotation"));
}

absl::StatusOr<ScenarioResult> RunScenario(const ScenarioOptions& options, const vehicle_sim::World& world) {
  if (options.out_dir.empty()) return absl::InvalidArgumentError("out_dir: empty");
  if (options.reconstruct_from_truth != TruthForMap::kNone && !options.inproc) {
    return absl::InvalidArgumentError("reconstruct_from_truth: a diagnostic of the inproc mode");
  }
  if (options.attached()) {
    if (options.inproc) return absl::InvalidArgumentError("ingest_target: attached mode runs through services, not inproc");
    if (options.db_url.empty()) return absl::InvalidArgumentError("db_url: attached mode needs the stack's database");
    if (options.tiles_target.empty()) return absl::InvalidArgumentError("tiles_target: attached mode needs the tile server");
    if (options.token_secret_file.empty()) {
      return absl::InvalidArgumentError("token_secret_file: attached mode needs the secret of the vehicle tokens");
    }
  }
  // Attached mode: the stack's secret, read before anything is recorded.
  std::string secret;
  if (options.attached()) {
    absl::StatusOr<std::string> read = auth::ReadSecretFile(options.token_secret_file);
    if (!read.ok()) return read.status();
    secret = std::move(*read);
  }
  ScenarioResult result;
  result.mode = options.inproc ? "inproc" : options.attached() ? "attached" : "services";
  result.map_from = options.reconstruct_from_truth;
  const Clock::time_point start = Clock::now();
  StageTimer timer(&result);
  const fs::path out(options.out_dir);
  const fs::path recording = out / "recording";
  fs::remove_all(recording);
  fs::create_directories(out / "logs");

  // Record.
  Say(options, absl::StrCat("recording ", options.record.sessions, " sessions of ", options.record.km_per_session,
                            " km (seed ", options.record.seed, ")"));
  vehicle_sim::Recorder::Options record_options = options.record;
  record_options.progress = options.progress;
  absl::StatusOr<vehicle_sim::RecordSummary> recorded =
      vehicle_sim::Recorder(record_options).Record(options.world, world, recording.string());
  if (!recorded.ok()) return recorded.status();
  result.record = *recorded;
  absl::StatusOr<std::map<std::pair<std::string, int>, KeyframePose>> truth = ReadTruth(recording.string());
  if (!truth.ok()) return truth.status();
  std::set<std::string> recorded_ids;
  for (const auto& [key, pose] : *truth) recorded_ids.insert(key.first);
  timer.Done("record");

  std::vector<std::string> blobs;
  std::unique_ptr<db::EmbeddedPostgis> embedded;
  std::unique_ptr<ServiceProcess> ingest;
  std::vector<std::unique_ptr<ServiceProcess>> merge_workers;
  std::vector<std::unique_ptr<ServiceProcess>> reconstruct_workers;
  std::unique_ptr<ServiceProcess> tiles;
  std::optional<db::Connection> conn;
  auto stack = std::make_shared<ServiceStack>();
  if (options.inproc) {
    absl::StatusOr<std::vector<vehicle_sim::RecordedSubmap>> files = vehicle_sim::ListRecordedSubmaps(recording.string());
    if (!files.ok()) return files.status();
    for (const vehicle_sim::RecordedSubmap& file : *files) {
      absl::StatusOr<std::string> blob = util::ReadFileToString(file.path);
      if (!blob.ok()) return blob.status();
      blobs.push_back(std::move(*blob));
    }
    timer.Done("ingest");
  } else {
    std::string db_url = options.db_url;
    if (db_url.empty()) {
      Say(options, "starting a throwaway PostGIS");
      absl::StatusOr<std::unique_ptr<db::EmbeddedPostgis>> pg = db::EmbeddedPostgis::Start({});
      if (!pg.ok()) return pg.status();
      embedded = std::move(*pg);
      db_url = embedded->url();
    }
    stack->db_url = db_url;
    if (options.attached()) {
      stack->token_secret_file = options.token_secret_file;
      stack->ingest_target = options.ingest_target;
      stack->tiles_grpc_target = options.tiles_target;
      Say(options, absl::StrCat("attached to semedge-ingest at ", options.ingest_target, " and semedge-tiles at ",
                                options.tiles_target));
      for (const std::string& target : {options.ingest_target, options.tiles_target}) {
        if (absl::Status healthy = AwaitHealthy(target, nullptr); !healthy.ok()) return healthy;
      }
    } else {
      secret = absl::StrCat("eval-secret-", getpid(), "-", options.record.seed, "-0123456789");
      const fs::path secret_file = out / "logs" / "token_secret.txt";
      {
        std::ofstream file(secret_file);
        file << secret << "\n";
      }
      fs::permissions(secret_file, fs::perms::owner_read | fs::perms::owner_write);
      stack->token_secret_file = secret_file.string();
      absl::StatusOr<int> port = PickFreePort();
      if (!port.ok()) return port.status();
      stack->ingest_target = absl::StrCat("127.0.0.1:", *port);
      Say(options, absl::StrCat("starting semedge-ingest on ", stack->ingest_target));
      absl::StatusOr<std::unique_ptr<ServiceProcess>> started = ServiceProcess::Start(
          "ingest", (fs::path(options.bin_dir) / "semedge-ingest").string(),
          {absl::StrCat("--listen=", stack->ingest_target), absl::StrCat("--db_url=", db_url),
           absl::StrCat("--token_secret_file=", stack->token_secret_file)},
          (out / "logs" / "ingest.log").string());
      if (!started.ok()) return started.status();
      ingest = std::move(*started);
      if (absl::Status healthy = AwaitHealthy(stack->ingest_target, ingest.get()); !healthy.ok()) return healthy;
      absl::StatusOr<int> tiles_grpc_port = PickFreePort();
      absl::StatusOr<int> tiles_http_port = PickFreePort();
      if (!tiles_grpc_port.ok()) return tiles_grpc_port.status();
      if (!tiles_http_port.ok()) return tiles_http_port.status();
      stack->tiles_grpc_target = absl::StrCat("127.0.0.1:", *tiles_grpc_port);
      stack->tiles_http_url = absl::StrCat("http://127.0.0.1:", *tiles_http_port, "/");
      Say(options, absl::StrCat("starting semedge-tiles on ", stack->tiles_grpc_target, " (gRPC) and ",
                                stack->tiles_http_url, " (HTTP)"));
      absl::StatusOr<std::unique_ptr<ServiceProcess>> tiles_started = ServiceProcess::Start(
          "tiles", (fs::path(options.bin_dir) / "semedge-tiles").string(),
          {absl::StrCat("--db_url=", db_url), absl::StrCat("--grpc_address=", stack->tiles_grpc_target),
           absl::StrCat("--http_address=127.0.0.1:", *tiles_http_port)},
          (out / "logs" / "tiles.log").string());
      if (!tiles_started.ok()) return tiles_started.status();
      tiles = std::move(*tiles_started);
      if (absl::Status healthy = AwaitHealthy(stack->tiles_grpc_target, tiles.get()); !healthy.ok()) return healthy;
    }
    timer.Done("start_services");

    absl::StatusOr<std::vector<vehicle_sim::RecordedSubmap>> files = vehicle_sim::ListRecordedSubmaps(recording.string());
    if (!files.ok()) return files.status();
    Say(options, absl::StrCat("replaying ", files->size(), " submaps as ", options.vehicles, " vehicles"));
    vehicle_sim::FleetReplayer::Options replay_options;
    replay_options.target = stack->ingest_target;
    replay_options.vehicles = options.vehicles;
    replay_options.token_secret = secret;
    replay_options.progress = options.progress;
    absl::StatusOr<vehicle_sim::ReplaySummary> replayed = vehicle_sim::FleetReplayer(replay_options).Replay(*files);
    if (!replayed.ok()) return replayed.status();
    result.replay = *replayed;
    if (replayed->rejected > 0) {
      return absl::InternalError(absl::StrCat("the ingest service rejected recorded submaps: ", replayed->BriefReport()));
    }
    timer.Done("ingest");

    absl::StatusOr<db::Connection> opened = db::Connection::Open(db_url);
    if (!opened.ok()) return opened.status();
    conn = std::move(*opened);
    if (options.attached()) {
      // The stack's own workers took the jobs as the submaps arrived; a merge enqueues its
      // tile's reconstruct job as it completes, so once no merge is left every reconstruct
      // job exists.
      Say(options, "waiting for the stack's workers");
      const Clock::time_point deadline =
          Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(options.jobs_timeout_s));
      std::vector<std::unique_ptr<ServiceProcess>> none;
      for (const char* kind : {"merge", "reconstruct"}) {
        if (absl::Status done = AwaitJobs(options, kind, *conn, none, deadline); !done.ok()) return done;
        timer.Done(kind);
      }
    } else {
      struct Stage {
        const char* kind;
        int count;
        std::vector<std::unique_ptr<ServiceProcess>>* workers;
      };
      for (const Stage& stage : {Stage{"merge", options.merge_workers, &merge_workers},
                                 Stage{"reconstruct", options.reconstruct_workers, &reconstruct_workers}}) {
        Say(options, absl::StrCat(stage.kind, " with ", stage.count, " semedge-", stage.kind, " workers"));
        if (absl::Status done = RunWorkers(options, stage.kind, stage.count,
                                           {absl::StrCat("--margin_m=", options.merge_margin_m)}, db_url, *conn,
                                           out / "logs", &result, stage.workers);
            !done.ok()) {
          return done;
        }
        timer.Done(stage.kind);
      }
    }

    absl::StatusOr<db::Result> jobs = conn->Exec("SELECT kind || ':' || state, count(*) FROM jobs GROUP BY 1 ORDER BY 1");
    if (!jobs.ok()) return jobs.status();
    for (int r = 0; r < jobs->rows(); ++r) result.jobs_by_kind_and_state[std::string(jobs->Get(r, 0))] = jobs->GetInt64(r, 1);
    absl::StatusOr<std::vector<std::string>> stored = StoredBlobs(*conn, recorded_ids);
    if (!stored.ok()) return stored.status();
    if (stored->size() != recorded_ids.size()) {
      return absl::DataLossError(absl::StrCat(recorded_ids.size(), " submaps recorded and acknowledged, ", stored->size(),
                                              " found in the database"));
    }
    blobs = std::move(*stored);
  }

  // What was stored, against the truth.
  std::vector<submap::Submap> submaps;
  for (const std::string& blob : blobs) {
    absl::StatusOr<submap::Submap> submap = submap::DecodeCompressed(blob);
    if (!submap.ok()) return submap.status();
    if (absl::Status valid = submap::Validate(*submap); !valid.ok()) return valid;
    ++result.submaps_stored;
    result.bytes_stored += blob.size();
    submaps.push_back(std::move(*submap));
  }
  std::sort(submaps.begin(), submaps.end(),
            [](const submap::Submap& a, const submap::Submap& b) { return a.submap_id < b.submap_id; });
  TilePoses tile_poses;
  if (options.inproc) {
    absl::StatusOr<TilePoses> poses = MergeInProcess(options, submaps, &result);
    if (!poses.ok()) return poses.status();
    tile_poses = std::move(*poses);
    timer.Done("merge");
    const bool from_truth = options.reconstruct_from_truth != TruthForMap::kNone;
    absl::StatusOr<TilePoses> true_poses;
    if (from_truth) {
      true_poses = TruePoses(tile_poses, *truth, world, options.reconstruct_from_truth);
      if (!true_poses.ok()) return true_poses.status();
    }
    absl::StatusOr<std::vector<ScenarioResult::MapEdge>> edges =
        ReconstructInProcess(options, submaps, from_truth ? *true_poses : tile_poses, world);
    if (!edges.ok()) return edges.status();
    result.edges = std::move(*edges);
    timer.Done("reconstruct");
  } else {
    absl::StatusOr<TilePoses> poses = ReadMergedTiles(*conn, TilesTouched(submaps), &result);
    if (!poses.ok()) return poses.status();
    tile_poses = std::move(*poses);
    timer.Done("read_back");
    Say(options, "reading the map back through the tile server (MapService.GetEdges)");
    absl::StatusOr<std::vector<ScenarioResult::MapEdge>> edges =
        ReadServedEdges(stack->tiles_grpc_target, submaps, world);
    if (!edges.ok()) return edges.status();
    result.edges = std::move(*edges);
    timer.Done("serve");
  }
  result.reconstructed = true;
  const std::map<std::pair<std::string, int>, merge::GlobalPose> merged_poses = PickKeyframePoses(tile_poses);
  for (const submap::Submap* submap = submaps.data(); submap != submaps.data() + submaps.size(); ++submap) {
    for (const KeyframePose& pose : KeyframesInWorld(*submap, world)) {
      const auto true_pose = truth->find({pose.submap_id, pose.keyframe_index});
      if (true_pose == truth->end()) {
        return absl::DataLossError(absl::StrCat("no truth for ", pose.submap_id, " keyframe ", pose.keyframe_index));
      }
      const auto merged = merged_poses.find({pose.submap_id, pose.keyframe_index});
      if (merged == merged_poses.end()) {
        return absl::DataLossError(absl::StrCat("no tile merged ", pose.submap_id, " keyframe ", pose.keyframe_index));
      }
      KeyframePose merged_pose = pose;
      const geo::Wgs84& p = merged->second.position;
      merged_pose.position = world.frame().ToEnu(p.latitude_deg, p.longitude_deg, p.altitude_m);
      // The ENU frames at the keyframe and at the world's origin differ by microradians here.
      merged_pose.rotation = merged->second.enu_from_vehicle;
      result.frontend.push_back(pose);
      result.merged.push_back(merged_pose);
      result.truth.push_back(true_pose->second);
      result.keyframes_by_session[submap->session_id].push_back(pose.position);
    }
  }
  std::vector<size_t> order(result.frontend.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(),
            [&](size_t a, size_t b) { return result.frontend[a].stamp_ns < result.frontend[b].stamp_ns; });
  std::vector<KeyframePose> frontend, merged_sorted, truth_sorted;
  for (size_t i : order) {
    frontend.push_back(result.frontend[i]);
    merged_sorted.push_back(result.merged[i]);
    truth_sorted.push_back(result.truth[i]);
  }
  result.frontend = std::move(frontend);
  result.merged = std::move(merged_sorted);
  result.truth = std::move(truth_sorted);
  timer.Done("evaluate_inputs");

  if (ingest) {
    result.peak_rss_mib["ingest"] = ingest->PeakRssMib();
    if (options.keep_serving) {
      stack->database = std::move(embedded);
      stack->ingest = std::move(ingest);
      stack->merge = std::move(merge_workers);
      stack->reconstruct = std::move(reconstruct_workers);
      stack->tiles = std::move(tiles);
      result.stack = stack;
    } else {
      result.peak_rss_mib["tiles"] = tiles->PeakRssMib();
      for (auto* workers : {&merge_workers, &reconstruct_workers}) {
        for (auto& worker : *workers) {
          if (absl::Status stopped = worker->Stop(); !stopped.ok()) return stopped;
        }
      }
      if (absl::Status stopped = tiles->Stop(); !stopped.ok()) return stopped;
      if (absl::Status stopped = ingest->Stop(); !stopped.ok()) return stopped;
    }
  }
  result.peak_rss_mib["eval"] = SelfPeakRssMib();
  result.total_s = std::chrono::duration<double>(Clock::now() - start).count();
  return result;
}

}  // namespace semedge::eval
