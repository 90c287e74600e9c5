#pragma once

#include <cstdint>
#include <deque>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <tuple>
#include <vector>

#include "absl/status/status.h"
#include "common/geo/tile_math.h"

namespace semedge::tiles {

// A 3D point in WGS84: degrees, height above the ellipsoid in metres.
struct Point3 {
  double longitude_deg = 0.0;
  double latitude_deg = 0.0;
  double altitude_m = 0.0;
};

// One reconstructed edge as stored in the `edges` table.
struct Edge {
  int64_t edge_id = 0;
  // "lane_marking", "drivable_area", "crosswalk", "stop_line", "arrow".
  std::string semantic_class;
  // "solid", "dashed", "boundary", ...
  std::string type;
  bool closed = false;
  // The polyline, or the exterior ring of a closed edge (first point repeated last).
  std::vector<Point3> points;
  int64_t observation_count = 0;
  int64_t session_count = 0;
  double residual_px = 0.0;
  double confidence = 0.0;
  double mean_height_m = 0.0;
  int64_t tile_version = 0;
};

enum class TileFormat { kMvt, kEdges };

// What a served tile holds; immutable once built, shared by the cache and the requests.
struct TileContent {
  // kMvt: the vector tile and its gzip encoding (both empty for an empty tile).
  std::string mvt;
  std::string mvt_gzip;
  // kEdges: the edges with full 3D coordinates.
  std::vector<Edge> edges;
  // Strong validator of the content (without quotes); equal tags mean equal content.
  std::string etag;
  // Features in the tile, and whether the per-tile cap cut some off.
  int64_t feature_count = 0;
  bool truncated = false;

  size_t ByteSize() const;
};

// True when the served tile, grown by `margin` (a fraction of its size on each side), overlaps
// the interior of the processing tile grown by `processing_overhang_m` on the ground (as far
// as the processing tile's edges may reach beyond it); tiles that only touch do not overlap.
bool ServedTileOverlaps(const geo::TileKey& served,
                        const geo::TileKey& processing,
                        double margin,
                        double processing_overhang_m);

// Served tiles in memory, least recently used evicted first, invalidated by publications.
//
// Consistency: a caller takes a ticket (Ticket()) before it reads the database and hands it
// to Insert(). Every invalidation advances the generation and is logged with the processing
// tile it names; Insert() refuses content whose ticket predates an invalidation that
// overlaps the tile, or predates a Clear(). So content read before a publication was
// processed is never stored after it, and a publication processed after the insertion
// removes the entry: the cache never holds a tile older than the last processed NOTIFY.
//
//   TileCache cache(options);
//   const uint64_t ticket = cache.Ticket();
//   ... content = query the database ...
//   cache.Insert(key, content, ticket);
//   cache.InvalidateProcessingTile({16, 34567, 22890});   // on NOTIFY
class TileCache {
 public:
  struct Options {
    // Memory budget for the contents, bytes; 0 disables the cache.
    int64_t capacity_bytes = 256ll << 20;
    // Invalidations remembered for the ticket check; older tickets are refused outright.
    size_t invalidation_log_size = 4096;
    // Margin of served tiles, a fraction of their size (the MVT buffer over the extent):
    // a served tile shows edges of every processing tile that its grown box overlaps.
    double margin = 0.0;
    // How far a processing tile's edges reach beyond its bounds, m: served tiles that far
    // around a republished processing tile are invalidated too (small outlines across a seam
    // belong whole to one tile, reconstruct_core.h).
    double processing_overhang_m = geo::kMaxEdgeOverhangM;

    absl::Status Validate() const;
  };

  struct Key {
    geo::TileKey tile;
    TileFormat format = TileFormat::kMvt;
    bool operator<(const Key& other) const {
      return std::tie(tile, format) < std::tie(other.tile, other.format);
    }
  };

  struct Stats {
    int64_t hits = 0;
    int64_t misses = 0;
    int64_t insertions = 0;
    // Inserts refused because a publication or a reset came in between.
    int64_t stale_refusals = 0;
    int64_t invalidated_entries = 0;
    int64_t evictions = 0;
    int64_t clears = 0;
    int64_t entries = 0;
    int64_t bytes = 0;
  };

  explicit TileCache(Options options);

  // Null on a miss (also while disabled).
  std::shared_ptr<const TileContent> Find(const Key& key);
  // The generation before a database read; see the class comment.
  uint64_t Ticket() const;
  // Stores the content unless the cache is disabled or the ticket is stale; true if stored.
  bool Insert(const Key& key, std::shared_ptr<const TileContent> content, uint64_t ticket);
  // Drops every entry that shows edges of the processing tile.
  void InvalidateProcessingTile(const geo::TileKey& processing);
  // Drops everything and refuses all earlier tickets.
  void Clear();
  // While disabled (no publication listener), nothing is found or stored.
  void SetEnabled(bool enabled);
  bool enabled() const;

  Stats stats() const;

 private:
  struct Entry {
    std::shared_ptr<const TileContent> content;
    size_t bytes = 0;
    std::list<Key>::iterator lru;
  };
  void EraseLocked(std::map<Key, Entry>::iterator it);

  const Options options_;
  mutable std::mutex mutex_;
  bool enabled_ = false;
  uint64_t generation_ = 0;
  // Tickets below this are refused (set by Clear and by a log overflow).
  uint64_t floor_ = 0;
  // (generation after the invalidation, processing tile), oldest first.
  std::deque<std::pair<uint64_t, geo::TileKey>> log_;
  std::map<Key, Entry> entries_;
  // Most recently used first.
  std::list<Key> lru_;
  Stats stats_;
};

}  // namespace semedge::tiles
