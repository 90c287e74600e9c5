#pragma once

// The read path's core: tiles (MVT or 3D edges) and area queries over the published map,
// GeoJSON and TileJSON, a tile cache invalidated by publications. No transport here: the
// gRPC and HTTP adapters (tiles_grpc.h, tiles_http.h) sit on top.
//
// Publication contract (followed by the reconstruct worker)
// --------------------------------------------------------
// A processing tile (zoom geo::kProcessingZoom = 16) publishes map version v in ONE
// transaction:
//
//   BEGIN;
//   INSERT INTO edges (z, x, y, tile_version, ...) VALUES (16, x, y, v, ...), ...;
//   UPDATE tiles SET version = v, published_at = now() WHERE (z, x, y) = (16, x, y);
//   DELETE FROM edges WHERE (z, x, y) = (16, x, y) AND tile_version < v;
//   NOTIFY semedge_publish, '16/x/y/v';        -- channel kPublishChannel
//   COMMIT;
//
// Readers serve only edges whose (z, x, y, tile_version) equals their tiles row's
// (z, x, y, version), by a join in the same statement (one snapshot), so a reader sees the
// old map of a tile or the new one, never a mix. Edges are clipped to their processing
// tile's core; a served tile at any zoom shows the edges of the processing tiles it overlaps.
// The cache is invalidated by the NOTIFY (delivered after the commit) of every processing
// tile that a cached tile overlaps; a lost listener connection drops the whole cache and
// disables it until LISTEN is back. Pages of an area query carry a fingerprint of the
// versions of the tiles under the area: a page token from before a publication is refused
// (ABORTED), so paged results are never a mix of two map versions either.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/db/channels.h"
#include "common/db/connection.h"
#include "common/geo/tile_math.h"
#include "services/tiles/metrics.h"
#include "services/tiles/tile_cache.h"
#include "spdlog/logger.h"

namespace semedge::tiles {

// NOTIFY channel of publications; payload "z/x/y/version" of the processing tile.
using db::kPublishChannel;

// The semantic classes the map knows (the `edges.semantic_class` values); MVT layer names.
const std::vector<std::string>& KnownClasses();

// An area query: a box or a WKT polygon (SRID 4326), filters and paging.
struct AreaQuery {
  std::optional<geo::LonLatBox> bbox;
  // POLYGON or MULTIPOLYGON in WGS84 degrees; used when bbox is not set.
  std::string polygon_wkt;
  // Only these classes (KnownClasses() names); empty means all.
  std::vector<std::string> classes;
  // Edges with at least this confidence, in [0, 1].
  double min_confidence = 0.0;
  // Edges per page; 0: the core's default.
  int page_size = 0;
  // Empty for the first page.
  std::string page_token;
};

struct EdgePage {
  // By ascending edge_id.
  std::vector<Edge> edges;
  // Empty on the last page.
  std::string next_page_token;
};

struct TileResult {
  std::shared_ptr<const TileContent> content;
  bool cache_hit = false;
};

// Parses "lon0,lat0,lon1,lat1"; INVALID_ARGUMENT naming `field` on failure.
absl::StatusOr<geo::LonLatBox> ParseBbox(const std::string& text, const std::string& field);
// Checks ranges and order of a box; errors name `field`.<member>.
absl::Status ValidateBbox(const geo::LonLatBox& box, const std::string& field);

// GeoJSON FeatureCollection of edges with [lon, lat, height] coordinates; `next_page_token`
// becomes a foreign member when not empty.
std::string EdgesToGeoJson(const std::vector<Edge>& edges, const std::string& next_page_token);

// Tiles and areas of the published map.
//
//   TilesCore::Options options;
//   TilesCore core(options, db_url, logger);
//   core.StartListener();
//   absl::StatusOr<TileResult> tile = core.GetTile({16, 34567, 22890}, TileFormat::kMvt);
//   absl::StatusOr<EdgePage> page = core.GetEdges(query);
class TilesCore {
 public:
  struct Options {
    // Zoom range announced in TileJSON; tiles outside are still served up to kMaxZoom.
    int min_zoom = 12;
    int max_zoom = 22;
    // MVT extent (tile side in integer units) and buffer around the tile, in those units.
    int mvt_extent = 4096;
    int mvt_buffer = 64;
    // Simplification tolerance in MVT units (pixels of a 4096 grid): Douglas-Peucker in web
    // mercator before encoding, so far-out zooms carry fewer vertices.
    double simplify_units = 1.0;
    // Most features in one tile (both formats); the most confident are kept.
    int max_features_per_tile = 10000;
    // Area queries: default and largest page, edges.
    int default_page_size = 500;
    int max_page_size = 10000;
    // Per-statement time limit on the database, ms.
    int statement_timeout_ms = 5000;
    // Database connections in the pool.
    int db_connections = 16;
    // Longest wait for a free connection, ms.
    int db_acquire_timeout_ms = 2000;
    // Tile cache memory, bytes; 0 disables caching.
    int64_t cache_bytes = 256ll << 20;
    // Pause before the publication listener reconnects, ms.
    int listen_retry_ms = 500;

    absl::Status Validate() const;
  };

  TilesCore(Options options, std::string conninfo, std::shared_ptr<spdlog::logger> logger);
  ~TilesCore();
  TilesCore(const TilesCore&) = delete;
  TilesCore& operator=(const TilesCore&) = delete;

  // Starts the LISTEN thread; the cache stays disabled until it is connected.
  void StartListener();
  // True while the listener holds a LISTEN connection (the cache is in use).
  bool listening() const { return listening_.load(); }
  // Waits up to `timeout` for the listener to be connected.
  bool WaitUntilListening(std::chrono::milliseconds timeout) const;

  // A served tile; INVALID_ARGUMENT for a bad z/x/y (the message names the coordinate).
  absl::StatusOr<TileResult> GetTile(const geo::TileKey& key, TileFormat format);
  // One page of the edges intersecting the area; INVALID_ARGUMENT naming the field for bad
  // input, ABORTED when the page token predates a publication in the area.
  absl::StatusOr<EdgePage> GetEdges(const AreaQuery& query);
  // TileJSON 3.0.0 for `tiles_url` (a template with {z}/{x}/{y}).
  absl::StatusOr<std::string> TileJson(const std::string& tiles_url);
  // OK when the database answers.
  absl::Status CheckDatabase();

  TileCache& cache() { return cache_; }
  Metrics& metrics() { return metrics_; }
  const Options& options() const { return options_; }

 private:
  absl::StatusOr<std::shared_ptr<TileContent>> QueryMvt(db::Connection& conn, const geo::TileKey& key);
  absl::StatusOr<std::shared_ptr<TileContent>> QueryTileEdges(db::Connection& conn, const geo::TileKey& key);
  void Listen();
  // Handles one NOTIFY payload "z/x/y/version".
  void OnPublish(const std::string& payload);

  const Options options_;
  const std::string conninfo_;
  std::shared_ptr<spdlog::logger> logger_;
  db::ConnectionPool pool_;
  TileCache cache_;
  Metrics metrics_;

  std::atomic<bool> listening_{false};
  mutable std::mutex listen_mutex_;
  mutable std::condition_variable listen_changed_;
  bool stopping_ = false;
  std::thread listener_;
};

}  // namespace semedge::tiles
