#include "common/geo/tile_math.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace semedge::geo {
namespace {

constexpr double kEarthRadiusM = 6378137.0;

double TileXFromLongitude(double longitude_deg, int z) {
  return (longitude_deg + 180.0) / 360.0 * std::ldexp(1.0, z);
}

double TileYFromLatitude(double latitude_deg, int z) {
  const double latitude_rad =
      std::clamp(latitude_deg, -kMaxLatitudeDeg, kMaxLatitudeDeg) * M_PI / 180.0;
  return (1.0 - std::asinh(std::tan(latitude_rad)) / M_PI) / 2.0 * std::ldexp(1.0, z);
}

double LongitudeFromTileX(double x, int z) { return x / std::ldexp(1.0, z) * 360.0 - 180.0; }

double LatitudeFromTileY(double y, int z) {
  const double n = M_PI - 2.0 * M_PI * y / std::ldexp(1.0, z);
  return std::atan(std::sinh(n)) * 180.0 / M_PI;
}

int64_t ClampIndex(double value, int z) {
  const int64_t max_index = (int64_t{1} << z) - 1;
  return std::clamp(static_cast<int64_t>(std::floor(value)), int64_t{0}, max_index);
}

}  // namespace

std::string TileKey::ToString() const { return absl::StrCat(z, "/", x, "/", y); }

absl::Status ValidateTileKey(const TileKey& key) {
  if (key.z < 0 || key.z > kMaxZoom) {
    return absl::InvalidArgumentError(
        absl::StrCat("z: ", key.z, " is outside [0, ", kMaxZoom, "]"));
  }
  const int64_t count = int64_t{1} << key.z;
  if (key.x < 0 || key.x >= count) {
    return absl::InvalidArgumentError(
        absl::StrCat("x: ", key.x, " is outside [0, ", count - 1, "] at zoom ", key.z));
  }
  if (key.y < 0 || key.y >= count) {
    return absl::InvalidArgumentError(
        absl::StrCat("y: ", key.y, " is outside [0, ", count - 1, "] at zoom ", key.z));
  }
  return absl::OkStatus();
}

TileKey TileContaining(double longitude_deg, double latitude_deg, int z) {
  return TileKey{z,
                 ClampIndex(TileXFromLongitude(longitude_deg, z), z),
                 ClampIndex(TileYFromLatitude(latitude_deg, z), z)};
}

LonLatBox TileBounds(const TileKey& key) {
  LonLatBox box;
  box.min_longitude_deg = LongitudeFromTileX(static_cast<double>(key.x), key.z);
  box.max_longitude_deg = LongitudeFromTileX(static_cast<double>(key.x + 1), key.z);
  box.max_latitude_deg = LatitudeFromTileY(static_cast<double>(key.y), key.z);
  box.min_latitude_deg = LatitudeFromTileY(static_cast<double>(key.y + 1), key.z);
  return box;
}

std::vector<TileKey> TilesIntersecting(const LonLatBox& box, int z) {
  const TileKey top_left = TileContaining(box.min_longitude_deg, box.max_latitude_deg, z);
  const TileKey bottom_right = TileContaining(box.max_longitude_deg, box.min_latitude_deg, z);
  std::vector<TileKey> tiles;
  for (int64_t x = top_left.x; x <= bottom_right.x; ++x) {
    for (int64_t y = top_left.y; y <= bottom_right.y; ++y) {
      tiles.push_back(TileKey{z, x, y});
    }
  }
  return tiles;
}

double TileSizeMeters(int z, double latitude_deg) {
  return 2.0 * M_PI * kEarthRadiusM * std::cos(latitude_deg * M_PI / 180.0) / std::ldexp(1.0, z);
}

}  // namespace semedge::geo
