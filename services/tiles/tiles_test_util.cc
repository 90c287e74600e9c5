#include "services/tiles/tiles_test_util.h"

#include "absl/strings/str_cat.h"
#include "common/util/status_macros.h"
#include "fmt/format.h"
#include "services/tiles/tiles_core.h"

namespace semedge::tiles::testing {
namespace {

std::string Wkt(const TestEdge& edge) {
  std::string points;
  for (size_t i = 0; i < edge.points.size(); ++i) {
    absl::StrAppend(&points, i > 0 ? ", " : "",
                    fmt::format("{:.10f} {:.10f} {:.4f}", edge.points[i].longitude_deg, edge.points[i].latitude_deg,
                                edge.points[i].altitude_m));
  }
  return edge.closed ? absl::StrCat("POLYGON Z ((", points, "))") : absl::StrCat("LINESTRING Z (", points, ")");
}

}  // namespace

geo::TileKey TestProcessingTile(int dx, int dy) {
  geo::TileKey key = geo::TileContaining(kTestLongitudeDeg, kTestLatitudeDeg, geo::kProcessingZoom);
  key.x += dx;
  key.y += dy;
  return key;
}

absl::Status PublishTile(db::Connection& conn,
                         const geo::TileKey& processing,
                         int64_t version,
                         const std::vector<TestEdge>& edges) {
  const geo::LonLatBox box = geo::TileBounds(processing);
  const std::string zxy = absl::StrCat(processing.z, ", ", processing.x, ", ", processing.y);
  std::string sql = absl::StrCat(
      "BEGIN;\n"
      "INSERT INTO tiles (z, x, y, bounds) VALUES (", zxy, ", ST_MakeEnvelope(",
      fmt::format("{}, {}, {}, {}", box.min_longitude_deg, box.min_latitude_deg, box.max_longitude_deg,
                  box.max_latitude_deg),
      ", 4326)) ON CONFLICT DO NOTHING;\n");
  if (!edges.empty()) {
    absl::StrAppend(&sql,
                    "INSERT INTO edges (z, x, y, tile_version, semantic_class, edge_type, closed, geom, "
                    "observation_count, session_count, residual_px, confidence, mean_height_m) VALUES\n");
    for (size_t i = 0; i < edges.size(); ++i) {
      const TestEdge& edge = edges[i];
      double height_m = 0.0;
      for (const Point3& point : edge.points) height_m += point.altitude_m / static_cast<double>(edge.points.size());
      absl::StrAppend(&sql, i > 0 ? ",\n" : "", "(", zxy, ", ", version, ", '", edge.semantic_class, "', '",
                      edge.type, "', ", edge.closed ? "true" : "false", ", ST_GeomFromText('", Wkt(edge),
                      "', 4326), ", edge.observation_count, ", ", edge.session_count, ", 0.7, ",
                      fmt::format("{}", edge.confidence), ", ", fmt::format("{}", height_m), ")");
    }
    sql += ";\n";
  }
  absl::StrAppend(&sql, "UPDATE tiles SET version = ", version, ", published_at = now() WHERE (z, x, y) = (", zxy,
                  ");\n", "DELETE FROM edges WHERE (z, x, y) = (", zxy, ") AND tile_version < ", version, ";\n",
                  "NOTIFY ", kPublishChannel, ", '", processing.z, "/", processing.x, "/", processing.y, "/", version,
                  "';\n", "COMMIT;");
  absl::Status status = conn.ExecScript(sql);
  if (!status.ok()) conn.ExecScript("ROLLBACK").IgnoreError();
  return status;
}

std::vector<TestEdge> StripedEdges(const geo::TileKey& processing,
                                   int count,
                                   const std::vector<std::string>& classes,
                                   double base_height_m,
                                   int vertices) {
  const geo::LonLatBox box = geo::TileBounds(processing);
  const double width = box.max_longitude_deg - box.min_longitude_deg;
  const double height = box.max_latitude_deg - box.min_latitude_deg;
  std::vector<TestEdge> edges;
  for (int i = 0; i < count; ++i) {
    TestEdge edge;
    edge.semantic_class = classes[static_cast<size_t>(i) % classes.size()];
    edge.type = i % 2 == 0 ? "solid" : "dashed";
    edge.confidence = count > 1 ? 0.5 + 0.5 * i / (count - 1) : 0.9;
    const double latitude = box.min_latitude_deg + height * (i + 0.5) / count;
    for (int v = 0; v < vertices; ++v) {
      const double t = 0.05 + 0.9 * v / (vertices - 1);
      // A slight wiggle, so that simplification has something to do.
      const double wiggle = (v % 2 == 0 ? 1.0 : -1.0) * height * 1e-4;
      edge.points.push_back(
          Point3{box.min_longitude_deg + width * t, latitude + wiggle, base_height_m + i * 0.1 + v * 0.01});
    }
    edges.push_back(std::move(edge));
  }
  return edges;
}

}  // namespace semedge::tiles::testing
