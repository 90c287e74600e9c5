#pragma once

// What the merge and reconstruct workers read and write in PostGIS for one processing tile
// (deploy/migrations): the decoded submaps around it, and its aligned keyframe poses.
//
// Aligned poses are versioned by the tile's merge_version: each completed merge writes a
// whole new set under merge_version + 1 and removes the older sets, inside the transaction
// that completes its job, so that a reader sees one merge's poses or the next one's.
//
//   SEMEDGE_ASSIGN_OR_RETURN(TileSubmaps inputs, LoadTileSubmaps(conn, tile, 60.0));
//   SEMEDGE_ASSIGN_OR_RETURN(StoredPoses previous, LoadAlignedPoses(conn, tile));
//   ... merge ...
//   SEMEDGE_ASSIGN_OR_RETURN(int64_t version, WriteAlignedPoses(conn, tile, poses));

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/db/connection.h"
#include "common/geo/tile_math.h"
#include "common/submap/codec.h"
#include "common/submap/submap.h"
#include "services/merge/merge_types.h"

namespace semedge::merge {

// The tile's bounds grown by `margin_m` on every side (metres along the ground at the
// tile's centre latitude).
geo::LonLatBox TileBoundsWithMargin(const geo::TileKey& tile, double margin_m);

struct TileSubmaps {
  // Decoded, sorted by submap id.
  std::vector<submap::Submap> submaps;
  // Their stored (compressed) size.
  int64_t compressed_bytes = 0;
};

// The submaps whose footprint (the area their camera can have seen) intersects the tile
// grown by `margin_m`. A stored blob that no longer decodes is DATA_LOSS naming its id.
absl::StatusOr<TileSubmaps> LoadTileSubmaps(db::Connection& conn,
                                            const geo::TileKey& tile,
                                            double margin_m,
                                            const submap::CodecOptions& codec = submap::CodecOptions());

struct StoredPoses {
  // The tile's merge_version these poses belong to; 0 (and no poses) before the first merge.
  int64_t merge_version = 0;
  std::map<KeyframeId, GlobalPose> poses;
};

// The poses of the tile's newest merge.
absl::StatusOr<StoredPoses> LoadAlignedPoses(db::Connection& conn, const geo::TileKey& tile);

// Stores `poses` as the tile's next merge version (and sets merged_at), removing the older
// versions; returns the new version. Run it inside a transaction (the one that completes the
// merge job); the tiles row must exist. Non-finite poses are INVALID_ARGUMENT naming the
// keyframe, and nothing is written.
absl::StatusOr<int64_t> WriteAlignedPoses(db::Connection& conn,
                                          const geo::TileKey& tile,
                                          const std::map<KeyframeId, GlobalPose>& poses);

// Records the figures of the tile's newest merge (tiles.merge_stats; `stats_json` a JSON
// object), beside its poses and in the same transaction.
absl::Status WriteMergeStats(db::Connection& conn, const geo::TileKey& tile, const std::string& stats_json);

}  // namespace semedge::merge
