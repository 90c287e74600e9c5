#include "services/merge/tile_merger.h"

#include <chrono>
#include <utility>

#include "absl/strings/str_cat.h"
#include "nlohmann/json.hpp"
#include "common/util/logging.h"
#include "common/util/status_macros.h"
#include "services/merge/tile_frame.h"
#include "services/merge/tile_store.h"

namespace semedge::merge {
namespace {

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

absl::Status CancelledError(const geo::TileKey& tile) {
  return absl::CancelledError(absl::StrCat("merge of tile ", tile.ToString(), " cancelled"));
}

}  // namespace

absl::StatusOr<MergeResult> MergeTileInputs(const MergeCore& core,
                                            const geo::TileKey& tile,
                                            double margin_m,
                                            const std::vector<const submap::Submap*>& submaps,
                                            std::map<KeyframeId, GlobalPose> previous) {
  MergeRequest request;
  request.frame_origin = TileFrame::TileCenter(tile);
  request.region = TileBoundsWithMargin(tile, margin_m);
  request.submaps = submaps;
  request.previous = std::move(previous);
  return core.Merge(request);
}

std::string TileMerger::Outcome::StatsJson() const {
  int inter_tried = 0;
  int inter_covered = 0;
  int inter_accepted = 0;
  for (const SessionPairSummary& pair : summary.session_pairs) {
    if (pair.session_a == pair.session_b) continue;
    inter_tried += pair.num_tried;
    inter_covered += pair.num_covered;
    inter_accepted += pair.num_accepted;
  }
  nlohmann::json stats = {
      {"submaps", num_submaps},
      {"sessions", summary.num_sessions},
      {"keyframes", summary.num_keyframes},
      {"keyframes_warm_started", summary.num_keyframes_warm_started},
      {"pairs_tried", summary.num_pairs_tried},
      {"pairs_covered", summary.num_pairs_covered},
      {"closures_verified", summary.num_closures_verified},
      {"closures_accepted", summary.num_closures_accepted},
      {"joined_groups", summary.num_joined_groups},
      {"largest_group_keyframes", summary.largest_group_keyframes},
      {"nearest_group_gap_m", summary.nearest_group_gap_m},
      {"max_session_scale_change", summary.max_session_scale_change()},
      {"inter_session_pairs_tried", inter_tried},
      {"inter_session_pairs_covered", inter_covered},
      {"inter_session_closures_accepted", inter_accepted},
      {"landmarks_merged", summary.num_landmarks_merged},
      {"rms_reprojection_error_px", summary.rms_reprojection_error_px},
      {"load_seconds", load_seconds},
      {"merge_seconds", summary.total_seconds},
  };
  return stats.dump();
}

absl::Status TileMerger::Options::Validate() const {
  if (!(margin_m >= 0.0 && margin_m <= 1000.0)) {
    return absl::InvalidArgumentError("margin_m: must lie in [0, 1000]");
  }
  if (absl::Status status = merge.Validate(); !status.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("merge.", status.message()));
  }
  return absl::OkStatus();
}

TileMerger::TileMerger(Options options, db::ConnectionPool* pool, std::shared_ptr<spdlog::logger> logger)
    : options_(std::move(options)), core_(options_.merge), pool_(pool), logger_(std::move(logger)) {}

absl::StatusOr<std::map<KeyframeId, GlobalPose>> TileMerger::MergeTile(const geo::TileKey& tile,
                                                                       const jobs::JobControl* control,
                                                                       Outcome* outcome) {
  const auto start = std::chrono::steady_clock::now();
  TileSubmaps inputs;
  StoredPoses previous;
  {
    SEMEDGE_ASSIGN_OR_RETURN(db::ConnectionPool::Lease conn, pool_->Acquire());
    SEMEDGE_ASSIGN_OR_RETURN(inputs, LoadTileSubmaps(*conn, tile, options_.margin_m, options_.codec));
    if (options_.warm_start) {
      SEMEDGE_ASSIGN_OR_RETURN(previous, LoadAlignedPoses(*conn, tile));
    }
  }
  outcome->num_submaps = static_cast<int>(inputs.submaps.size());
  outcome->compressed_bytes = inputs.compressed_bytes;
  outcome->num_previous_poses = static_cast<int>(previous.poses.size());
  outcome->load_seconds = SecondsSince(start);
  if (control != nullptr && control->Cancelled()) return CancelledError(tile);

  std::vector<const submap::Submap*> submaps;
  submaps.reserve(inputs.submaps.size());
  for (const submap::Submap& submap : inputs.submaps) submaps.push_back(&submap);
  SEMEDGE_ASSIGN_OR_RETURN(MergeResult result,
                           MergeTileInputs(core_, tile, options_.margin_m, submaps, std::move(previous.poses)));
  outcome->summary = result.summary;
  if (!result.summary.success) {
    return absl::InternalError(absl::StrCat("merge of tile ", tile.ToString(), " failed: ", result.summary.reason));
  }
  if (control != nullptr && control->Cancelled()) return CancelledError(tile);
  std::map<KeyframeId, GlobalPose> poses = result.GlobalPoses();
  outcome->num_poses_written = static_cast<int>(poses.size());
  return poses;
}

absl::StatusOr<jobs::JobResult> TileMerger::Run(const jobs::Job& job, const jobs::JobControl& control) {
  Outcome outcome;
  absl::StatusOr<std::map<KeyframeId, GlobalPose>> poses = MergeTile(job.tile, &control, &outcome);
  if (!poses.ok()) return poses.status();
  const MergeSummary& s = outcome.summary;
  logger_->info(
      "tile_merged tile={} job={} attempt={} submaps={} sessions={} keyframes={} warm={} closures={}/{} "
      "groups={} max_scale_change={:.5f} landmarks_merged={} rms_px={:.3f} load_s={:.3f} merge_s={:.3f} "
      "kf_per_s={:.0f}",
      job.tile.ToString(), job.job_id, job.attempt, outcome.num_submaps, s.num_sessions, s.num_keyframes,
      s.num_keyframes_warm_started, s.num_closures_accepted, s.num_closures_verified, s.num_joined_groups,
      s.max_session_scale_change(), s.num_landmarks_merged,
      s.rms_reprojection_error_px, outcome.load_seconds, s.total_seconds, s.keyframes_per_second());
  jobs::JobResult result;
  const geo::TileKey tile = job.tile;
  result.write_results = [tile, poses = std::move(*poses), stats = outcome.StatsJson()](db::Connection& conn) -> absl::Status {
    SEMEDGE_RETURN_IF_ERROR(WriteAlignedPoses(conn, tile, poses).status());
    return WriteMergeStats(conn, tile, stats);
  };
  result.follow_up = jobs::JobKind::kReconstruct;
  return result;
}

}  // namespace semedge::merge
