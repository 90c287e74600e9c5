#include "services/reconstruct/tile_reconstructor.h"

#include <chrono>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/util/logging.h"
#include "common/util/status_macros.h"
#include "services/merge/tile_frame.h"
#include "services/merge/tile_store.h"

namespace semedge::reconstruct {
namespace {

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace

absl::StatusOr<std::vector<PublishedEdge>> ReconstructTileInputs(
    const ReconstructCore& core,
    const geo::TileKey& tile,
    const std::vector<const submap::Submap*>& submaps,
    const std::map<merge::KeyframeId, merge::GlobalPose>& poses,
    ReconstructSummary* summary) {
  const merge::TileFrame frame = merge::TileFrame::ForTile(tile);
  ReconstructRequest request;
  request.frame_origin = frame.origin();
  request.submaps = submaps;
  for (const auto& [id, pose] : poses) request.tile_from_vehicle[id] = frame.FromGlobal(pose);
  request.core = geo::TileBounds(tile);
  std::vector<PublishedEdge> edges;
  if (request.tile_from_vehicle.empty()) return edges;
  absl::StatusOr<ReconstructResult> result = core.Reconstruct(request);
  if (result.status().code() == absl::StatusCode::kFailedPrecondition) return edges;  // no ground here
  if (!result.ok()) return result.status();
  if (summary != nullptr) *summary = result->summary;
  edges.reserve(result->edges.size());
  for (const ReconstructedEdge& edge : result->edges) {
    PublishedEdge published;
    published.semantic_class = edge.semantic_class;
    published.type = edge.type;
    published.closed = edge.closed;
    published.points.reserve(edge.points_in_tile.size());
    for (const Eigen::Vector3d& point : edge.points_in_tile) published.points.push_back(frame.ToWgs84(point));
    published.observation_count = edge.observation_count;
    published.session_count = edge.session_count;
    published.residual_px = edge.residual_px;
    published.confidence = edge.confidence;
    // Heights leave the tile frame as heights above the ellipsoid, like the points.
    double height_sum = 0.0;
    for (const geo::Wgs84& point : published.points) height_sum += point.altitude_m;
    published.mean_height_m = published.points.empty() ? 0.0 : height_sum / published.points.size();
    edges.push_back(std::move(published));
  }
  return edges;
}

absl::Status TileReconstructor::Options::Validate() const {
  if (!(margin_m >= 0.0 && margin_m <= 1000.0)) {
    return absl::InvalidArgumentError("margin_m: must lie in [0, 1000]");
  }
  if (absl::Status status = reconstruct.Validate(); !status.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("reconstruct.", status.message()));
  }
  return absl::OkStatus();
}

TileReconstructor::TileReconstructor(Options options,
                                     db::ConnectionPool* pool,
                                     std::shared_ptr<spdlog::logger> logger)
    : options_(std::move(options)), core_(options_.reconstruct), pool_(pool), logger_(std::move(logger)) {}

absl::StatusOr<jobs::JobResult> TileReconstructor::Run(const jobs::Job& job, const jobs::JobControl& control) {
  const auto start = std::chrono::steady_clock::now();
  merge::TileSubmaps inputs;
  merge::StoredPoses poses;
  {
    SEMEDGE_ASSIGN_OR_RETURN(db::ConnectionPool::Lease conn, pool_->Acquire());
    SEMEDGE_ASSIGN_OR_RETURN(poses, merge::LoadAlignedPoses(*conn, job.tile));
    if (poses.merge_version == 0) {
      return absl::FailedPreconditionError(absl::StrCat("tile ", job.tile.ToString(), ": not merged yet"));
    }
    SEMEDGE_ASSIGN_OR_RETURN(inputs, merge::LoadTileSubmaps(*conn, job.tile, options_.margin_m, options_.codec));
  }
  const double load_seconds = SecondsSince(start);
  if (control.Cancelled()) return absl::CancelledError("reconstruct cancelled");

  std::vector<const submap::Submap*> submaps;
  submaps.reserve(inputs.submaps.size());
  for (const submap::Submap& submap : inputs.submaps) submaps.push_back(&submap);
  ReconstructSummary summary;
  SEMEDGE_ASSIGN_OR_RETURN(std::vector<PublishedEdge> edges,
                           ReconstructTileInputs(core_, job.tile, submaps, poses.poses, &summary));
  logger_->info(
      "tile_reconstructed tile={} job={} attempt={} merge_version={} submaps={} keyframes={} edges={} "
      "residual_px={:.3f} load_s={:.3f} reconstruct_s={:.3f}",
      job.tile.ToString(), job.job_id, job.attempt, poses.merge_version, submaps.size(), summary.num_keyframes,
      edges.size(), summary.mean_residual_after_px, load_seconds, summary.total_seconds);
  if (control.Cancelled()) return absl::CancelledError("reconstruct cancelled");

  jobs::JobResult result;
  const geo::TileKey tile = job.tile;
  result.write_results = [tile, edges = std::move(edges)](db::Connection& conn) -> absl::Status {
    return PublishTileEdges(conn, tile, edges).status();
  };
  return result;
}

}  // namespace semedge::reconstruct
