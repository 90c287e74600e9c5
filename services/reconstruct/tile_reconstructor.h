#pragma once

// The work of one reconstruct job: the map edges of a processing tile from its aligned
// keyframes (the newest merge) and the submaps around it, published as the tile's new
// version (services/reconstruct/tile_publisher.h). semedge-reconstruct runs it under a
// jobs::Worker; semedge-eval --inproc calls ReconstructTileInputs directly.
//
//   TileReconstructor reconstructor(TileReconstructor::Options(), &pool, logger);
//   jobs::Worker worker(worker_options, &queue,
//                       [&](const jobs::Job& job, const jobs::JobControl& control) {
//                         return reconstructor.Run(job, control);
//                       }, logger);

#include <map>
#include <memory>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/db/connection.h"
#include "common/geo/tile_math.h"
#include "common/jobs/worker.h"
#include "common/submap/codec.h"
#include "services/merge/merge_types.h"
#include "services/reconstruct/reconstruct_core.h"
#include "services/reconstruct/tile_publisher.h"
#include "spdlog/logger.h"

namespace semedge::reconstruct {

// The edges of one tile from inputs in memory, exactly as the worker computes them: the
// keyframes of `poses` (WGS84, from the tile's merge) in the tile's frame, the output
// clipped to the tile and converted to WGS84. A tile where no ground surface can be built
// (keyframes only in its margin) has no edges.
absl::StatusOr<std::vector<PublishedEdge>> ReconstructTileInputs(
    const ReconstructCore& core,
    const geo::TileKey& tile,
    const std::vector<const submap::Submap*>& submaps,
    const std::map<merge::KeyframeId, merge::GlobalPose>& poses,
    ReconstructSummary* summary);

class TileReconstructor {
 public:
  struct Options {
    // Submaps whose footprint reaches within this distance of the tile are loaded (their
    // contours seen from the margin reach into the tile), m; as semedge-merge's margin.
    double margin_m = 40.0;
    ReconstructCore::Options reconstruct;
    submap::CodecOptions codec;
    absl::Status Validate() const;
  };

  // `pool` outlives the reconstructor. Options are checked with Validate() by the caller.
  TileReconstructor(Options options, db::ConnectionPool* pool, std::shared_ptr<spdlog::logger> logger);

  // Loads the tile's newest aligned poses and its submaps, reconstructs, and returns the
  // writes that publish the edges as the tile's next version. A tile without a merge yet is
  // FAILED_PRECONDITION (retried: its merge job comes first).
  absl::StatusOr<jobs::JobResult> Run(const jobs::Job& job, const jobs::JobControl& control);

 private:
  const Options options_;
  const ReconstructCore core_;
  db::ConnectionPool* const pool_;
  std::shared_ptr<spdlog::logger> logger_;
};

}  // namespace semedge::reconstruct
