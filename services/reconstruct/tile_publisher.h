#pragma once

// The read-visible side of a reconstruction: a processing tile's edges, published as a new
// version of the tile, and read back.
//
// Publication contract (the tile server relies on it, services/tiles): in ONE transaction,
// the tile's edges rows are inserted with tile_version = v (the tile's version + 1),
// tiles.version is set to v (and published_at), the tile's edges of older versions are
// deleted, and `NOTIFY semedge_publish, 'z/x/y/v'` is sent. Readers join edges to tiles on
// (z, x, y, tile_version = version), so a reader sees the old map of a tile or the new one,
// never a mix.
//
//   SEMEDGE_ASSIGN_OR_RETURN(int64_t version, PublishTileEdges(conn, tile, edges));  // in a transaction
//   SEMEDGE_ASSIGN_OR_RETURN(std::vector<PublishedEdge> map, LoadPublishedEdges(conn));

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/db/channels.h"
#include "common/db/connection.h"
#include "common/geo/local_frame.h"
#include "common/geo/tile_math.h"
#include "semedge/v1/submap.pb.h"

namespace semedge::reconstruct {

// The channel of publish notifications; the payload is "z/x/y/version".
using db::kPublishChannel;

// One edge of the map as stored: 3D polyline in WGS84 (heights above the ellipsoid).
struct PublishedEdge {
  v1::SemanticClass semantic_class = v1::SEMANTIC_CLASS_UNSPECIFIED;
  // "dash", "solid", "stop_line", "crosswalk_bar", "arrow", "boundary", ...
  std::string type;
  // A closed outline: the segment from the last point back to the first belongs to it (the
  // first point is not repeated).
  bool closed = false;
  std::vector<geo::Wgs84> points;
  int observation_count = 0;
  int session_count = 0;
  double residual_px = 0.0;
  double confidence = 0.0;
  double mean_height_m = 0.0;
  // Set when read back.
  geo::TileKey tile;
  int64_t tile_version = 0;
};

// Publishes `edges` as the tile's next version (see the contract above) and returns it. Run
// it inside a transaction (the one that completes the reconstruct job); the tiles row must
// exist. An edge with fewer than 2 points, a non-finite coordinate or an unnamed class is
// INVALID_ARGUMENT naming it (edges[3].points[7]), and nothing is written.
absl::StatusOr<int64_t> PublishTileEdges(db::Connection& conn,
                                         const geo::TileKey& tile,
                                         const std::vector<PublishedEdge>& edges);

// Every published edge (of every tile's current version), ordered by tile and edge id.
absl::StatusOr<std::vector<PublishedEdge>> LoadPublishedEdges(db::Connection& conn);

}  // namespace semedge::reconstruct
