#pragma once

// The work of one merge job: co-register the sessions of a processing tile (plus a margin)
// and hand back the writes that publish the tile's new aligned poses. semedge-merge runs it
// under a jobs::Worker (common/jobs/worker.h); tests and semedge-eval call it directly.
//
//   db::ConnectionPool pool(url, 2);
//   TileMerger merger(TileMerger::Options(), &pool, logger);
//   jobs::Worker worker(worker_options, &queue,
//                       [&](const jobs::Job& job, const jobs::JobControl& control) {
//                         return merger.Run(job, control);
//                       }, logger);

#include <cstdint>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/db/connection.h"
#include "common/geo/tile_math.h"
#include "common/jobs/worker.h"
#include "common/submap/codec.h"
#include "services/merge/merge_core.h"
#include "spdlog/logger.h"

namespace semedge::merge {

// The merge of one tile from inputs in memory, exactly as the worker runs it on what it
// loaded: the keyframes within `margin_m` of the tile, in the tile's frame. Submaps without a
// keyframe there contribute nothing, so any superset of the tile's submaps gives the same
// result.
absl::StatusOr<MergeResult> MergeTileInputs(const MergeCore& core,
                                            const geo::TileKey& tile,
                                            double margin_m,
                                            const std::vector<const submap::Submap*>& submaps,
                                            std::map<KeyframeId, GlobalPose> previous);

class TileMerger {
 public:
  struct Options {
    // Submaps whose footprint reaches within this distance of the tile join its merge, and
    // their keyframes within it are merged and stored with the tile: the keyframes outside
    // the tile that see into it (the camera's range) and a band that ties the tile to its
    // neighbours' solutions, m.
    double margin_m = 40.0;
    // Start from the tile's previous poses (keyframes new to the tile start from their
    // submap's anchor).
    bool warm_start = true;
    MergeCore::Options merge;
    submap::CodecOptions codec;
    absl::Status Validate() const;
  };

  // What one run did, for logs and for semedge-eval.
  struct Outcome {
    int num_submaps = 0;
    int64_t compressed_bytes = 0;
    int num_previous_poses = 0;
    int num_poses_written = 0;
    double load_seconds = 0.0;
    MergeSummary summary;
    // The figures stored with the tile (tiles.merge_stats), as a JSON object.
    std::string StatsJson() const;
  };

  // `pool` outlives the merger. Options are checked with Validate() by the caller.
  TileMerger(Options options, db::ConnectionPool* pool, std::shared_ptr<spdlog::logger> logger);

  // Loads and merges `tile`; the result's writes store the aligned poses as the tile's next
  // merge version, and its follow-up is the tile's reconstruct job. A merge whose solver
  // failed is an error (the attempt is retried, then parked with the reason); so is a
  // stored submap that no longer decodes (DATA_LOSS).
  absl::StatusOr<jobs::JobResult> Run(const jobs::Job& job, const jobs::JobControl& control);

  // The same without a job: merges and returns what Run would write.
  absl::StatusOr<std::map<KeyframeId, GlobalPose>> MergeTile(const geo::TileKey& tile,
                                                             const jobs::JobControl* control,
                                                             Outcome* outcome);

 private:
  const Options options_;
  const MergeCore core_;
  db::ConnectionPool* const pool_;
  std::shared_ptr<spdlog::logger> logger_;
};

}  // namespace semedge::merge
