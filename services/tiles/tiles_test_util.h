#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "common/db/connection.h"
#include "common/geo/tile_math.h"
#include "services/tiles/tile_cache.h"

namespace semedge::tiles::testing {

// An edge to publish, in WGS84 degrees and ellipsoidal height.
struct TestEdge {
  std::string semantic_class = "lane_marking";
  std::string type = "solid";
  bool closed = false;
  std::vector<Point3> points;
  double confidence = 0.9;
  int observation_count = 12;
  int session_count = 3;
};

// Near Vaduz, where the simulated world lies.
inline constexpr double kTestLongitudeDeg = 9.5215;
inline constexpr double kTestLatitudeDeg = 47.1410;

// The processing tile that holds (kTestLongitudeDeg, kTestLatitudeDeg), shifted by (dx, dy).
geo::TileKey TestProcessingTile(int dx = 0, int dy = 0);

// Publishes `edges` as version `version` of the processing tile, exactly as the publication
// contract of tiles_core.h says (one transaction, NOTIFY included); creates the tiles row.
absl::Status PublishTile(db::Connection& conn,
                         const geo::TileKey& processing,
                         int64_t version,
                         const std::vector<TestEdge>& edges);

// `count` edges inside the tile's core, straight lines across it from west to east at
// evenly spaced latitudes, heights rising from `base_height_m`; classes cycle through
// `classes`, confidence rises from 0.5 to 1.0 over the edges.
std::vector<TestEdge> StripedEdges(const geo::TileKey& processing,
                                   int count,
                                   const std::vector<std::string>& classes,
                                   double base_height_m = 450.0,
                                   int vertices = 8);

}  // namespace semedge::tiles::testing
