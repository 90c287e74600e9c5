// semedge-bench-tiles: latency and throughput of the tile server's HTTP path, uncached and
// cached, beside the raw ST_AsMVT query for the same tiles issued directly through libpq,
// all in one run against one throwaway PostGIS holding a synthetic map.
//
//   scripts/bench.sh tiles      (= semedge-bench-tiles --out build/bench/tiles.json)

#include <httplib.h>
#include <libpq-fe.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <random>
#include <thread>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "common/db/embedded_postgis.h"
#include "common/db/migrations.h"
#include "common/util/logging.h"
#include "fmt/format.h"
#include "nlohmann/json.hpp"
#include "services/tiles/tiles_core.h"
#include "services/tiles/tiles_http.h"
#include "services/tiles/tiles_test_util.h"
#include "tools/bench/bench_report.h"

ABSL_FLAG(std::string, out, "", "write the figures as JSON here");
ABSL_FLAG(int, tiles_per_side, 6, "the map covers this many processing tiles in x and in y");
ABSL_FLAG(int, edges_per_tile, 100, "edges per processing tile");
ABSL_FLAG(int, vertices_per_edge, 24, "vertices of each edge");
ABSL_FLAG(double, seconds, 2.5, "measuring time of each configuration");
ABSL_FLAG(std::string, concurrency, "1,16,64", "client concurrencies to measure");

namespace {

using semedge::geo::TileKey;
using Clock = std::chrono::steady_clock;

// The canonical per-class ST_AsMVT query over the published edges (the baseline a client of
// PostGIS would write): same index filter, same join, same clipping; no simplification,
// ranking or cap.
constexpr char kRawSql[] = R"sql(
WITH env AS (SELECT ST_TileEnvelope($1::int, $2::int, $3::int) AS b3857,
                    ST_Transform(ST_TileEnvelope($1::int, $2::int, $3::int, margin => 64.0 / 4096), 4326) AS b4326),
sel AS (
  SELECT e.edge_id, e.semantic_class AS class, e.edge_type AS type, e.confidence, e.mean_height_m AS height_m,
         ST_AsMVTGeom(ST_Transform(ST_Force2D(e.geom), 3857), env.b3857, 4096, 64, true) AS geom
  FROM edges e JOIN tiles t ON t.z = e.z AND t.x = e.x AND t.y = e.y AND t.version = e.tile_version, env
  WHERE e.geom && env.b4326)
SELECT coalesce(string_agg(mvt, ''::bytea), ''::bytea)
FROM (SELECT ST_AsMVT(s, s.class, 4096, 'geom') AS mvt FROM sel s WHERE geom IS NOT NULL GROUP BY s.class) l
)sql";

struct Figures {
  std::string mode;
  int concurrency = 0;
  int64_t requests = 0;
  int64_t errors = 0;
  double seconds = 0.0;
  double p50_ms = 0.0;
  double p99_ms = 0.0;
  double tiles_per_s = 0.0;
  double mean_bytes = 0.0;
};

// Runs `concurrency` workers for `seconds`; each fetches tiles (in its own shuffled order)
// with `fetch(worker, tile, &bytes)`, which returns false on an error.
template <typename Fetch>
Figures Measure(const std::string& mode, int concurrency, double seconds, const std::vector<TileKey>& tiles,
                Fetch fetch) {
  std::vector<std::vector<double>> latencies(concurrency);
  std::vector<int64_t> errors(concurrency, 0), bytes(concurrency, 0);
  const auto start = Clock::now();
  const auto end = start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
  std::vector<std::thread> workers;
  for (int w = 0; w < concurrency; ++w) {
    workers.emplace_back([&, w] {
      std::vector<TileKey> order = tiles;
      std::shuffle(order.begin(), order.end(), std::mt19937(w + 1));
      for (size_t i = 0; Clock::now() < end; ++i) {
        const auto t0 = Clock::now();
        size_t size = 0;
        if (!fetch(w, order[i % order.size()], &size)) ++errors[w];
        latencies[w].push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
        bytes[w] += static_cast<int64_t>(size);
      }
    });
  }
  for (std::thread& worker : workers) worker.join();
  Figures figures;
  figures.mode = mode;
  figures.concurrency = concurrency;
  figures.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  std::vector<double> all;
  int64_t total_bytes = 0;
  for (int w = 0; w < concurrency; ++w) {
    all.insert(all.end(), latencies[w].begin(), latencies[w].end());
    figures.errors += errors[w];
    total_bytes += bytes[w];
  }
  figures.requests = static_cast<int64_t>(all.size());
  figures.tiles_per_s = static_cast<double>(figures.requests) / figures.seconds;
  figures.mean_bytes = figures.requests > 0 ? static_cast<double>(total_bytes) / figures.requests : 0.0;
  figures.p50_ms = ::semedge::bench::Percentile(all, 0.50);
  figures.p99_ms = ::semedge::bench::Percentile(all, 0.99);
  return figures;
}

}  // namespace

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  std::vector<int> concurrencies;
  for (absl::string_view part : absl::StrSplit(absl::GetFlag(FLAGS_concurrency), ',')) {
    int concurrency = 0;
    if (!absl::SimpleAtoi(part, &concurrency) || concurrency < 1) {
      std::cerr << "bench: --concurrency: '" << part << "' is not a positive integer\n";
      return 2;
    }
    concurrencies.push_back(concurrency);
  }
  const int max_concurrency = *std::max_element(concurrencies.begin(), concurrencies.end());
  const double seconds = absl::GetFlag(FLAGS_seconds);

  semedge::db::EmbeddedPostgis::Options pg_options;
  pg_options.max_connections = 3 * max_concurrency + 20;
  auto pg = semedge::db::EmbeddedPostgis::Start(pg_options);
  if (!pg.ok()) {
    std::cerr << "bench: " << pg.status() << "\n";
    return 1;
  }
  auto conn = semedge::db::Connection::Open((*pg)->conninfo());
  if (!conn.ok() || !semedge::db::ApplyMigrations(*conn).ok()) {
    std::cerr << "bench: cannot migrate\n";
    return 1;
  }

  // The synthetic map: a square of processing tiles, each with striped edges of all classes.
  const int side = absl::GetFlag(FLAGS_tiles_per_side);
  const TileKey origin = semedge::tiles::testing::TestProcessingTile();
  int64_t edge_count = 0;
  for (int dx = 0; dx < side; ++dx) {
    for (int dy = 0; dy < side; ++dy) {
      const TileKey tile = semedge::tiles::testing::TestProcessingTile(dx, dy);
      auto edges = semedge::tiles::testing::StripedEdges(tile, absl::GetFlag(FLAGS_edges_per_tile),
                                                         semedge::tiles::KnownClasses(), 450.0,
                                                         absl::GetFlag(FLAGS_vertices_per_edge));
      edge_count += static_cast<int64_t>(edges.size());
      if (absl::Status status = semedge::tiles::testing::PublishTile(*conn, tile, 1, edges); !status.ok()) {
        std::cerr << "bench: " << status << "\n";
        return 1;
      }
    }
  }
  conn->ExecScript("ANALYZE").IgnoreError();
  const double tile_m = semedge::geo::TileSizeMeters(semedge::geo::kProcessingZoom, semedge::tiles::testing::kTestLatitudeDeg);
  const double area_km2 = side * side * tile_m * tile_m / 1e6;

  // The requested tiles: the map at zooms 15 to 17.
  std::vector<TileKey> tiles;
  for (int z = 15; z <= 17; ++z) {
    const int shift = z - origin.z;
    const int64_t x0 = shift >= 0 ? origin.x << shift : origin.x >> -shift;
    const int64_t y0 = shift >= 0 ? origin.y << shift : origin.y >> -shift;
    const int64_t x1 = shift >= 0 ? (origin.x + side) << shift : (origin.x + side - 1) >> -shift;
    const int64_t y1 = shift >= 0 ? (origin.y + side) << shift : (origin.y + side - 1) >> -shift;
    for (int64_t x = x0; x < std::max(x1, x0 + 1); ++x) {
      for (int64_t y = y0; y < std::max(y1, y0 + 1); ++y) tiles.push_back(TileKey{z, x, y});
    }
  }
  std::cout << fmt::format("map: {} edges over {:.1f} km2 ({}x{} processing tiles); {} tiles at z15-17\n",
                           edge_count, area_km2, side, side, tiles.size());

  std::vector<Figures> results;
  // Raw libpq: one connection per worker, binary results.
  {
    std::vector<PGconn*> raw(max_concurrency);
    for (PGconn*& c : raw) c = PQconnectdb((*pg)->conninfo().c_str());
    for (int concurrency : concurrencies) {
      results.push_back(Measure("raw_libpq", concurrency, seconds, tiles, [&](int w, const TileKey& key, size_t* size) {
        const std::string z = std::to_string(key.z), x = std::to_string(key.x), y = std::to_string(key.y);
        const char* values[] = {z.c_str(), x.c_str(), y.c_str()};
        PGresult* result = PQexecParams(raw[w], kRawSql, 3, nullptr, values, nullptr, nullptr, 1);
        const bool ok = PQresultStatus(result) == PGRES_TUPLES_OK;
        if (ok) *size = static_cast<size_t>(PQgetlength(result, 0, 0));
        PQclear(result);
        return ok;
      }));
    }
    for (PGconn* c : raw) PQfinish(c);
  }
  // The service over HTTP (keep-alive clients), without and with its cache.
  for (const bool cached : {false, true}) {
    semedge::tiles::TilesCore::Options options;
    options.cache_bytes = cached ? (256ll << 20) : 0;
    options.db_connections = max_concurrency;
    semedge::tiles::TilesCore core(options, (*pg)->conninfo(), semedge::util::NullLogger());
    core.StartListener();
    core.WaitUntilListening(std::chrono::seconds(10));
    semedge::tiles::TilesHttpServer::Options http_options;
    http_options.host = "127.0.0.1";
    http_options.port = 0;
    http_options.threads = max_concurrency;
    auto server = semedge::tiles::TilesHttpServer::Start(http_options, &core, semedge::util::NullLogger());
    if (!server.ok()) {
      std::cerr << "bench: " << server.status() << "\n";
      return 1;
    }
    std::vector<std::unique_ptr<httplib::Client>> clients;
    for (int i = 0; i < max_concurrency; ++i) {
      clients.push_back(std::make_unique<httplib::Client>("127.0.0.1", (*server)->port()));
      clients.back()->set_keep_alive(true);
      clients.back()->set_tcp_nodelay(true);
      clients.back()->set_decompress(false);
    }
    const httplib::Headers headers = {{"Accept-Encoding", "identity"}};
    auto fetch = [&](int w, const TileKey& key, size_t* size) {
      auto res = clients[w]->Get(absl::StrCat("/tiles/", key.z, "/", key.x, "/", key.y, ".mvt").c_str(), headers);
      if (!res || res->status != 200) return false;
      *size = res->body.size();
      return true;
    };
    if (cached) {
      size_t ignored = 0;
      for (const TileKey& key : tiles) fetch(0, key, &ignored);
    }
    for (int concurrency : concurrencies) {
      results.push_back(Measure(cached ? "http_cached" : "http_uncached", concurrency, seconds, tiles, fetch));
    }
    (*server)->Shutdown();
  }

  auto raw_of = [&](int concurrency) {
    for (const Figures& f : results) {
      if (f.mode == "raw_libpq" && f.concurrency == concurrency) return f;
    }
    return Figures();
  };
  std::cout << fmt::format("{:<14} {:>5} {:>9} {:>7} {:>9} {:>9} {:>10} {:>9} {:>13}\n", "mode", "conc", "requests",
                           "errors", "p50_ms", "p99_ms", "tiles/s", "bytes", "vs_raw_tps");
  nlohmann::json json_results = nlohmann::json::array();
  for (const Figures& f : results) {
    const Figures raw = raw_of(f.concurrency);
    const double ratio = raw.tiles_per_s > 0 ? f.tiles_per_s / raw.tiles_per_s : 0.0;
    std::cout << fmt::format("{:<14} {:>5} {:>9} {:>7} {:>9.3f} {:>9.3f} {:>10.0f} {:>9.0f} {:>12.2f}x\n", f.mode,
                             f.concurrency, f.requests, f.errors, f.p50_ms, f.p99_ms, f.tiles_per_s, f.mean_bytes,
                             ratio);
    json_results.push_back({{"mode", f.mode},
                            {"concurrency", f.concurrency},
                            {"requests", f.requests},
                            {"errors", f.errors},
                            {"seconds", f.seconds},
                            {"p50_ms", f.p50_ms},
                            {"p99_ms", f.p99_ms},
                            {"tiles_per_s", f.tiles_per_s},
                            {"mean_bytes", f.mean_bytes},
                            {"tiles_per_s_vs_raw", ratio}});
  }
  if (const std::string out = absl::GetFlag(FLAGS_out); !out.empty()) {
    const nlohmann::json json = {{"benchmark", "tiles"},
                                 {"map", {{"edges", edge_count},
                                          {"area_km2", area_km2},
                                          {"processing_tiles", side * side},
                                          {"vertices_per_edge", absl::GetFlag(FLAGS_vertices_per_edge)},
                                          {"requested_tiles", tiles.size()},
                                          {"zooms", {15, 16, 17}}}},
                                 {"hardware_threads", std::thread::hardware_concurrency()},
                                 {"baseline", "raw_libpq: the canonical per-class ST_AsMVT query, binary results, "
                                              "one libpq connection per worker"},
                                 {"results", json_results}};
    std::ofstream(out) << json.dump(2) << "\n";
    std::cout << "wrote " << out << "\n";
  }
  return 0;
}
