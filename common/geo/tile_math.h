#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"

namespace semedge::geo {

// Web-mercator (EPSG:3857, "slippy map") tile addressing, as used by MVT servers.
//
// Processing tiles: merge and reconstruct work on tiles of the fixed zoom kProcessingZoom.
// At zoom 16 a tile spans 360/2^16 deg of longitude, 611.5 m at the equator times cos(latitude)
// (417 m at Vaduz, 47.14 N): large enough that a tile plus its margin holds whole junctions,
// small enough that a tile job's submaps fit in memory.
inline constexpr int kProcessingZoom = 16;
inline constexpr int kMaxZoom = 24;
// How far a processing tile's published edges may reach beyond its bounds, m: a small closed
// outline (a dash, an arrow, a stop line) across a seam is published whole by the tile that
// holds its centre (reconstruct_core.h, step 5), so that caches of served tiles invalidate
// this far around a republished tile (services/tiles/tile_cache.h).
inline constexpr double kMaxEdgeOverhangM = 5.0;
// Web mercator's latitude limit.
inline constexpr double kMaxLatitudeDeg = 85.0511287798066;

struct TileKey {
  int z = 0;
  int64_t x = 0;
  int64_t y = 0;

  bool operator==(const TileKey& other) const {
    return z == other.z && x == other.x && y == other.y;
  }
  bool operator<(const TileKey& other) const {
    if (z != other.z) return z < other.z;
    if (x != other.x) return x < other.x;
    return y < other.y;
  }
  std::string ToString() const;  // "z/x/y"
};

struct LonLatBox {
  double min_longitude_deg = 0.0;
  double min_latitude_deg = 0.0;
  double max_longitude_deg = 0.0;
  double max_latitude_deg = 0.0;
};

// OK when 0 <= z <= kMaxZoom and x, y lie in [0, 2^z); otherwise INVALID_ARGUMENT naming the
// offending coordinate.
absl::Status ValidateTileKey(const TileKey& key);

// The tile of zoom z that contains the point; latitudes beyond web mercator are clamped.
TileKey TileContaining(double longitude_deg, double latitude_deg, int z);

// The tile's bounds in degrees.
LonLatBox TileBounds(const TileKey& key);

// All tiles of zoom z that intersect the box, sorted.
std::vector<TileKey> TilesIntersecting(const LonLatBox& box, int z);

// Size of one tile edge in metres along the ground at the given latitude.
double TileSizeMeters(int z, double latitude_deg);

}  // namespace semedge::geo
