#include "services/reconstruct/tile_publisher.h"

#include <cmath>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "common/db/arrays.h"
#include "common/submap/semantic_class.h"
#include "common/util/status_macros.h"

namespace semedge::reconstruct {
namespace {

// LINESTRING Z in lon/lat/height; a closed outline repeats its first point at the end.
std::string LineStringWkt(const PublishedEdge& edge) {
  std::string wkt = "LINESTRING Z (";
  auto append = [&](const geo::Wgs84& p, bool first) {
    absl::StrAppendFormat(&wkt, "%s%.10f %.10f %.4f", first ? "" : ",", p.longitude_deg, p.latitude_deg,
                          p.altitude_m);
  };
  for (size_t i = 0; i < edge.points.size(); ++i) append(edge.points[i], i == 0);
  if (edge.closed) append(edge.points.front(), false);
  wkt += ")";
  return wkt;
}

absl::Status CheckEdge(const PublishedEdge& edge, size_t index) {
  const std::string path = absl::StrCat("edges[", index, "]");
  if (!submap::ParseSemanticClassName(submap::SemanticClassName(edge.semantic_class))) {
    return absl::InvalidArgumentError(absl::StrCat(path, ".semantic_class: not a named class"));
  }
  if (edge.points.size() < 2 || (edge.closed && edge.points.size() < 3)) {
    return absl::InvalidArgumentError(absl::StrCat(path, ".points: ", edge.points.size(), " points, need ",
                                                   edge.closed ? 3 : 2));
  }
  for (size_t i = 0; i < edge.points.size(); ++i) {
    const geo::Wgs84& p = edge.points[i];
    if (!std::isfinite(p.longitude_deg) || !std::isfinite(p.latitude_deg) || !std::isfinite(p.altitude_m) ||
        std::abs(p.longitude_deg) > 180.0 || std::abs(p.latitude_deg) > 90.0) {
      return absl::InvalidArgumentError(absl::StrCat(path, ".points[", i, "]: not a WGS84 position"));
    }
  }
  for (const double value : {edge.residual_px, edge.confidence, edge.mean_height_m}) {
    if (!std::isfinite(value)) return absl::InvalidArgumentError(absl::StrCat(path, ": attribute not finite"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<int64_t> PublishTileEdges(db::Connection& conn,
                                         const geo::TileKey& tile,
                                         const std::vector<PublishedEdge>& edges) {
  std::vector<std::string> classes, types, wkts;
  std::vector<int64_t> closed, observations, sessions;
  std::vector<double> residuals, confidences, heights;
  for (size_t i = 0; i < edges.size(); ++i) {
    const PublishedEdge& edge = edges[i];
    SEMEDGE_RETURN_IF_ERROR(CheckEdge(edge, i));
    classes.emplace_back(submap::SemanticClassName(edge.semantic_class));
    types.push_back(edge.type);
    wkts.push_back(LineStringWkt(edge));
    closed.push_back(edge.closed ? 1 : 0);
    observations.push_back(edge.observation_count);
    sessions.push_back(edge.session_count);
    residuals.push_back(edge.residual_px);
    confidences.push_back(edge.confidence);
    heights.push_back(edge.mean_height_m);
  }
  const std::vector<db::Param> key = {db::Param::Text(absl::StrCat(tile.z)), db::Param::Text(absl::StrCat(tile.x)),
                                      db::Param::Text(absl::StrCat(tile.y))};
  SEMEDGE_ASSIGN_OR_RETURN(db::Result version,
                           conn.Exec("UPDATE tiles SET version = version + 1, published_at = now() "
                                     "WHERE z = $1 AND x = $2 AND y = $3 RETURNING version",
                                     key));
  if (version.rows() != 1) return absl::NotFoundError(absl::StrCat("tile ", tile.ToString(), ": no tiles row"));
  const int64_t new_version = version.GetInt64(0, 0);
  std::vector<db::Param> params = key;
  params.push_back(db::Param::Text(absl::StrCat(new_version)));
  SEMEDGE_RETURN_IF_ERROR(
      conn.Exec("DELETE FROM edges WHERE z = $1 AND x = $2 AND y = $3 AND tile_version < $4", params).status());
  for (std::string values :
       {db::ArrayLiteral(classes), db::ArrayLiteral(types), db::ArrayLiteral(wkts), db::ArrayLiteral(closed),
        db::ArrayLiteral(observations), db::ArrayLiteral(sessions), db::ArrayLiteral(residuals),
        db::ArrayLiteral(confidences), db::ArrayLiteral(heights)}) {
    params.push_back(db::Param::Text(std::move(values)));
  }
  SEMEDGE_RETURN_IF_ERROR(
      conn.Exec("INSERT INTO edges (z, x, y, tile_version, semantic_class, edge_type, closed, geom,"
                " observation_count, session_count, residual_px, confidence, mean_height_m) "
                "SELECT $1, $2, $3, $4, c, t, cl = 1, ST_GeomFromText(w, 4326), o, s, r, f, h "
                "FROM unnest($5::text[], $6::text[], $7::text[], $8::int[], $9::int[], $10::int[],"
                " $11::float8[], $12::float8[], $13::float8[]) WITH ORDINALITY AS u(c, t, w, cl, o, s, r, f, h, i) "
                "ORDER BY i",
                params)
          .status());
  SEMEDGE_RETURN_IF_ERROR(conn.Exec("SELECT pg_notify($1, $2)",
                                    {db::Param::Text(kPublishChannel),
                                     db::Param::Text(absl::StrCat(tile.ToString(), "/", new_version))})
                              .status());
  return new_version;
}

absl::StatusOr<std::vector<PublishedEdge>> LoadPublishedEdges(db::Connection& conn) {
  SEMEDGE_ASSIGN_OR_RETURN(
      db::Result rows,
      conn.Exec("SELECT e.z, e.x, e.y, e.tile_version, e.semantic_class, e.edge_type, e.closed,"
                " e.observation_count, e.session_count, e.residual_px, e.confidence, e.mean_height_m,"
                " ST_AsText(e.geom) "
                "FROM edges e JOIN tiles t ON t.z = e.z AND t.x = e.x AND t.y = e.y AND t.version = e.tile_version "
                "ORDER BY e.z, e.x, e.y, e.edge_id"));
  std::vector<PublishedEdge> edges;
  edges.reserve(rows.rows());
  for (int r = 0; r < rows.rows(); ++r) {
    PublishedEdge edge;
    edge.tile = geo::TileKey{static_cast<int>(rows.GetInt64(r, 0)), rows.GetInt64(r, 1), rows.GetInt64(r, 2)};
    edge.tile_version = rows.GetInt64(r, 3);
    const std::optional<v1::SemanticClass> semantic_class = submap::ParseSemanticClassName(rows.Get(r, 4));
    if (!semantic_class) return absl::DataLossError(absl::StrCat("edges.semantic_class: '", std::string(rows.Get(r, 4)), "'"));
    edge.semantic_class = *semantic_class;
    edge.type = std::string(rows.Get(r, 5));
    edge.closed = rows.Get(r, 6) == "t";
    edge.observation_count = static_cast<int>(rows.GetInt64(r, 7));
    edge.session_count = static_cast<int>(rows.GetInt64(r, 8));
    edge.residual_px = rows.GetDouble(r, 9);
    edge.confidence = rows.GetDouble(r, 10);
    edge.mean_height_m = rows.GetDouble(r, 11);
    // "LINESTRING Z (lon lat h,lon lat h,...)"
    const std::string_view wkt = rows.Get(r, 12);
    const size_t open = wkt.find('(');
    const size_t close = wkt.rfind(')');
    if (open == std::string_view::npos || close == std::string_view::npos || close < open) {
      return absl::DataLossError(absl::StrCat("edges.geom: not a line string: ", std::string(wkt.substr(0, 40))));
    }
    for (absl::string_view point : absl::StrSplit(absl::string_view(wkt.data() + open + 1, close - open - 1), ',')) {
      const std::vector<absl::string_view> xyz = absl::StrSplit(point, ' ', absl::SkipEmpty());
      geo::Wgs84 p;
      if (xyz.size() != 3 || !absl::SimpleAtod(xyz[0], &p.longitude_deg) || !absl::SimpleAtod(xyz[1], &p.latitude_deg) ||
          !absl::SimpleAtod(xyz[2], &p.altitude_m)) {
        return absl::DataLossError(absl::StrCat("edges.geom: bad point '", std::string(point), "'"));
      }
      edge.points.push_back(p);
    }
    if (edge.closed && edge.points.size() > 1) edge.points.pop_back();  // the repeated first point
    edges.push_back(std::move(edge));
  }
  return edges;
}

}  // namespace semedge::reconstruct
