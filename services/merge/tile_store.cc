#include "services/merge/tile_store.h"

#include <cmath>
#include <string>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "common/db/arrays.h"
#include "common/util/hex.h"
#include "common/util/status_macros.h"

namespace semedge::merge {
namespace {

std::vector<db::Param> TileParams(const geo::TileKey& tile) {
  return {db::Param::Text(absl::StrCat(tile.z)), db::Param::Text(absl::StrCat(tile.x)),
          db::Param::Text(absl::StrCat(tile.y))};
}

double ParseDouble(std::string_view text) {
  double value = 0.0;
  if (!absl::SimpleAtod(std::string(text), &value)) return std::nan("");
  return value;
}

}  // namespace

geo::LonLatBox TileBoundsWithMargin(const geo::TileKey& tile, double margin_m) {
  const geo::LonLatBox bounds = geo::TileBounds(tile);
  const double latitude_rad = 0.5 * (bounds.min_latitude_deg + bounds.max_latitude_deg) * M_PI / 180.0;
  // Metres per degree on the WGS84 ellipsoid (series to the cos 2phi term: < 0.1 % error).
  const double m_per_deg_latitude = 111132.954 - 559.822 * std::cos(2.0 * latitude_rad);
  const double m_per_deg_longitude = 111412.84 * std::cos(latitude_rad);
  const double dlat = margin_m / m_per_deg_latitude;
  const double dlon = margin_m / std::max(m_per_deg_longitude, 1.0);
  return geo::LonLatBox{bounds.min_longitude_deg - dlon, bounds.min_latitude_deg - dlat,
                        bounds.max_longitude_deg + dlon, bounds.max_latitude_deg + dlat};
}

absl::StatusOr<TileSubmaps> LoadTileSubmaps(db::Connection& conn,
                                            const geo::TileKey& tile,
                                            double margin_m,
                                            const submap::CodecOptions& codec) {
  const geo::LonLatBox box = TileBoundsWithMargin(tile, margin_m);
  SEMEDGE_ASSIGN_OR_RETURN(
      db::Result rows,
      conn.Exec("SELECT submap_id, encode(blob, 'hex') FROM submaps "
                "WHERE footprint && ST_MakeEnvelope($1, $2, $3, $4, 4326) "
                "AND ST_Intersects(footprint, ST_MakeEnvelope($1, $2, $3, $4, 4326)) "
                "ORDER BY submap_id",
                {db::Param::Text(absl::StrCat(box.min_longitude_deg)),
                 db::Param::Text(absl::StrCat(box.min_latitude_deg)),
                 db::Param::Text(absl::StrCat(box.max_longitude_deg)),
                 db::Param::Text(absl::StrCat(box.max_latitude_deg))}));
  TileSubmaps result;
  result.submaps.reserve(rows.rows());
  for (int r = 0; r < rows.rows(); ++r) {
    const std::string submap_id(rows.Get(r, 0));
    std::optional<std::string> blob = util::FromHex(rows.Get(r, 1));
    if (!blob) return absl::DataLossError(absl::StrCat("submaps[", submap_id, "].blob: not hex"));
    absl::StatusOr<submap::Submap> decoded = submap::DecodeCompressed(*blob, codec);
    if (!decoded.ok()) {
      return absl::DataLossError(
          absl::StrCat("submaps[", submap_id, "].blob: stored submap does not decode: ", decoded.status().message()));
    }
    result.compressed_bytes += static_cast<int64_t>(blob->size());
    result.submaps.push_back(std::move(*decoded));
  }
  return result;
}

absl::StatusOr<StoredPoses> LoadAlignedPoses(db::Connection& conn, const geo::TileKey& tile) {
  SEMEDGE_ASSIGN_OR_RETURN(
      db::Result rows,
      conn.Exec("SELECT t.merge_version, p.submap_id, p.keyframe_index, ST_X(p.position), ST_Y(p.position),"
                " ST_Z(p.position), p.qw, p.qx, p.qy, p.qz "
                "FROM tiles t LEFT JOIN aligned_poses p ON p.z = t.z AND p.x = t.x AND p.y = t.y"
                " AND p.tile_version = t.merge_version "
                "WHERE t.z = $1 AND t.x = $2 AND t.y = $3 ORDER BY p.submap_id, p.keyframe_index",
                TileParams(tile)));
  StoredPoses stored;
  for (int r = 0; r < rows.rows(); ++r) {
    stored.merge_version = rows.GetInt64(r, 0);
    if (rows.IsNull(r, 1)) continue;
    KeyframeId id{std::string(rows.Get(r, 1)), static_cast<int>(rows.GetInt64(r, 2))};
    GlobalPose pose;
    pose.position.longitude_deg = ParseDouble(rows.Get(r, 3));
    pose.position.latitude_deg = ParseDouble(rows.Get(r, 4));
    pose.position.altitude_m = ParseDouble(rows.Get(r, 5));
    pose.enu_from_vehicle = Eigen::Quaterniond(ParseDouble(rows.Get(r, 6)), ParseDouble(rows.Get(r, 7)),
                                               ParseDouble(rows.Get(r, 8)), ParseDouble(rows.Get(r, 9)));
    stored.poses.emplace(std::move(id), pose);
  }
  return stored;
}

absl::StatusOr<int64_t> WriteAlignedPoses(db::Connection& conn,
                                          const geo::TileKey& tile,
                                          const std::map<KeyframeId, GlobalPose>& poses) {
  std::vector<std::string> submap_ids;
  std::vector<int64_t> keyframes;
  std::vector<double> lon, lat, height, qw, qx, qy, qz;
  for (const auto& [id, pose] : poses) {
    const Eigen::Quaterniond& q = pose.enu_from_vehicle;
    const bool finite = std::isfinite(pose.position.longitude_deg) && std::isfinite(pose.position.latitude_deg) &&
                        std::isfinite(pose.position.altitude_m) && q.coeffs().allFinite() &&
                        std::abs(q.norm() - 1.0) < 1e-6;
    if (!finite) return absl::InvalidArgumentError(absl::StrCat("poses[", id.ToString(), "]: not a finite pose"));
    submap_ids.push_back(id.submap_id);
    keyframes.push_back(id.keyframe_index);
    lon.push_back(pose.position.longitude_deg);
    lat.push_back(pose.position.latitude_deg);
    height.push_back(pose.position.altitude_m);
    qw.push_back(q.w());
    qx.push_back(q.x());
    qy.push_back(q.y());
    qz.push_back(q.z());
  }
  SEMEDGE_ASSIGN_OR_RETURN(db::Result version,
                           conn.Exec("UPDATE tiles SET merge_version = merge_version + 1, merged_at = now() "
                                     "WHERE z = $1 AND x = $2 AND y = $3 RETURNING merge_version",
                                     TileParams(tile)));
  if (version.rows() != 1) return absl::NotFoundError(absl::StrCat("tile ", tile.ToString(), ": no tiles row"));
  const int64_t new_version = version.GetInt64(0, 0);
  std::vector<db::Param> params = TileParams(tile);
  params.push_back(db::Param::Text(absl::StrCat(new_version)));
  SEMEDGE_RETURN_IF_ERROR(
      conn.Exec("DELETE FROM aligned_poses WHERE z = $1 AND x = $2 AND y = $3 AND tile_version < $4", params)
          .status());
  for (const auto& values : {db::ArrayLiteral(submap_ids), db::ArrayLiteral(keyframes), db::ArrayLiteral(lon),
                             db::ArrayLiteral(lat), db::ArrayLiteral(height), db::ArrayLiteral(qw),
                             db::ArrayLiteral(qx), db::ArrayLiteral(qy), db::ArrayLiteral(qz)}) {
    params.push_back(db::Param::Text(values));
  }
  SEMEDGE_RETURN_IF_ERROR(
      conn.Exec("INSERT INTO aligned_poses (z, x, y, tile_version, submap_id, keyframe_index, position,"
                " qw, qx, qy, qz) "
                "SELECT $1, $2, $3, $4, s, k, ST_SetSRID(ST_MakePoint(lon, lat, h), 4326), qw, qx, qy, qz "
                "FROM unnest($5::text[], $6::int[], $7::float8[], $8::float8[], $9::float8[],"
                " $10::float8[], $11::float8[], $12::float8[], $13::float8[])"
                " AS u(s, k, lon, lat, h, qw, qx, qy, qz)",
                params)
          .status());
  return new_version;
}

absl::Status WriteMergeStats(db::Connection& conn, const geo::TileKey& tile, const std::string& stats_json) {
  std::vector<db::Param> params = TileParams(tile);
  params.push_back(db::Param::Text(stats_json));
  SEMEDGE_ASSIGN_OR_RETURN(
      db::Result updated,
      conn.Exec("UPDATE tiles SET merge_stats = $4::jsonb WHERE z = $1 AND x = $2 AND y = $3 RETURNING 1", params));
  if (updated.rows() != 1) return absl::NotFoundError(absl::StrCat("tile ", tile.ToString(), ": no tiles row"));
  return absl::OkStatus();
}

}  // namespace semedge::merge
