// semedge-bench-tiles: latency and throughput of the tile server's HTTP path, uncached and
// cached, beside the raw ST_AsMVT query for the same tiles issued directly through libpq and,
// where given, Martin serving the same edges, all in one run against one throwaway PostGIS
// holding a synthetic map.
//
//   scripts/bench.sh tiles      (= semedge-bench-tiles --out build/bench/tiles.json)

#include <httplib.h>
#include <libpq-fe.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <set>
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
#include "common/util/status_macros.h"
#include "fmt/format.h"
#include "nlohmann/json.hpp"
#include "services/tiles/tiles_core.h"
#include "services/tiles/tiles_http.h"
#include "services/tiles/tiles_test_util.h"
#include "tools/bench/bench_report.h"
#include "tools/eval/scenario/service_process.h"

ABSL_FLAG(std::string, out, "", "write the figures as JSON here");
ABSL_FLAG(std::string, map, "reconstructed",
          "'reconstructed': the map that semedge-eval makes of drives in the built-in town (--map_sessions "
          "drives of --map_km km); 'synthetic': striped edges over --tiles_per_side^2 processing tiles");
ABSL_FLAG(int, map_sessions, 8, "drives of the reconstructed map");
ABSL_FLAG(double, map_km, 1.5, "km per drive of the reconstructed map");
ABSL_FLAG(int, tiles_per_side, 6, "the synthetic map covers this many processing tiles in x and in y");
ABSL_FLAG(int, edges_per_tile, 100, "edges per processing tile (synthetic map)");
ABSL_FLAG(int, vertices_per_edge, 24, "vertices of each edge (synthetic map)");
ABSL_FLAG(double, seconds, 2.5, "measuring time of each configuration");
ABSL_FLAG(std::string, concurrency, "1,16,64", "client concurrencies to measure");
ABSL_FLAG(int, db_connections, 0,
          "database connections of the tile server and of Martin (0: as many as the largest concurrency)");
ABSL_FLAG(std::string, raw_sql_file, "", "measure this query ($1..$3 = z, x, y) as the raw baseline instead");
ABSL_FLAG(std::string, martin, "",
          "a Martin binary to measure beside, serving the same edges with its cache off (scripts/bench.sh tiles "
          "builds one with cargo where it can); empty: none");

namespace {

using semedge::geo::TileKey;
using Clock = std::chrono::steady_clock;

// The canonical per-class ST_AsMVT query over the published edges (the baseline a client of
// PostGIS would write, prepared once per connection): same index filter, same join, same
// clipping; no simplification, ranking or cap.
constexpr char kRawSql[] = R"sql(
WITH env AS (SELECT ST_TileEnvelope($1::int, $2::int, $3::int) AS b3857,
                    ST_TileEnvelope($1::int, $2::int, $3::int, margin => 64.0 / 4096) AS buffered),
sel AS (
  SELECT e.edge_id, e.semantic_class AS class, e.edge_type AS type, e.confidence, e.mean_height_m AS height_m,
         ST_AsMVTGeom(e.geom_3857, env.b3857, 4096, 64, true) AS geom
  FROM edges e JOIN tiles t ON t.z = e.z AND t.x = e.x AND t.y = e.y AND t.version = e.tile_version, env
  WHERE e.geom_3857 && env.buffered)
SELECT coalesce(string_agg(mvt, ''::bytea), ''::bytea)
FROM (SELECT ST_AsMVT(s, s.class, 4096, 'geom') AS mvt FROM sel s WHERE geom IS NOT NULL GROUP BY s.class) l
)sql";

// What Martin serves: the published edges (current tile versions) with the attributes that
// our tiles carry, in one layer (ours has a layer per class), in Web Mercator already (the
// stored edges.geom_3857, so that Martin transforms nothing either).
constexpr char kMartinViewSql[] = R"sql(
CREATE OR REPLACE VIEW martin_edges AS
SELECT e.edge_id, e.semantic_class AS class, e.edge_type AS type, e.observation_count, e.confidence,
       e.mean_height_m AS height_m, e.geom_3857 AS geom
FROM edges e JOIN tiles t ON t.z = e.z AND t.x = e.x AND t.y = e.y AND t.version = e.tile_version
)sql";

// Martin's configuration: the view as its only source, its tile cache off, as many database
// connections as our server gets.
std::string MartinConfig(int port, const std::string& db_url, int pool_size) {
  return fmt::format(R"yaml(listen_addresses: "127.0.0.1:{}"
cache_size_mb: 0
postgres:
  connection_string: "{}"
  pool_size: {}
  auto_publish: false
  auto_bounds: skip
  tables:
    edges:
      schema: public
      table: martin_edges
      srid: 3857
      geometry_column: geom
      geometry_type: GEOMETRY
      id_column: edge_id
      extent: 4096
      buffer: 64
      clip_geom: true
      properties:
        class: text
        type: text
        observation_count: int4
        confidence: float8
        height_m: float8
)yaml",
                     port, db_url, pool_size);
}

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

// Keep-alive HTTP clients to 127.0.0.1:port, one per worker, and a fetch for Measure() of
// the tile URL `prefix`/z/x/y`suffix`, raw bytes (no compression asked); `empty_ok`: 204 No
// Content is an empty tile (Martin), not an error.
struct TileClients {
  TileClients(int port, int count, std::string prefix, std::string suffix, bool empty_ok)
      : prefix_(std::move(prefix)), suffix_(std::move(suffix)), empty_ok_(empty_ok) {
    for (int i = 0; i < count; ++i) {
      clients_.push_back(std::make_unique<httplib::Client>("127.0.0.1", port));
      clients_.back()->set_keep_alive(true);
      clients_.back()->set_tcp_nodelay(true);
      clients_.back()->set_decompress(false);
    }
  }
  bool operator()(int w, const TileKey& key, size_t* size) {
    auto res = clients_[w]->Get(absl::StrCat(prefix_, key.z, "/", key.x, "/", key.y, suffix_).c_str(), headers_);
    if (!res || !(res->status == 200 || (empty_ok_ && res->status == 204))) return false;
    *size = res->body.size();
    return true;
  }
  httplib::Client& client(int w) { return *clients_[w]; }

 private:
  std::vector<std::unique_ptr<httplib::Client>> clients_;
  const httplib::Headers headers_ = {{"Accept-Encoding", "identity"}};
  std::string prefix_;
  std::string suffix_;
  bool empty_ok_;
};

// The map the tiles are cut from, and the tiles requested: the map at zooms 15 to 17.
struct BenchMap {
  int64_t edges = 0;
  int processing_tiles = 0;
  double area_km2 = 0.0;
  std::vector<TileKey> requested;
};

// The tiles of zooms 15 to 17 over the given processing tiles, each once.
std::vector<TileKey> RequestedTiles(const std::vector<TileKey>& processing) {
  std::set<TileKey> tiles;
  for (const TileKey& p : processing) {
    for (int z = 15; z <= 17; ++z) {
      const int shift = z - p.z;
      if (shift <= 0) {
        tiles.insert(TileKey{z, p.x >> -shift, p.y >> -shift});
        continue;
      }
      for (int64_t x = p.x << shift; x < (p.x + 1) << shift; ++x) {
        for (int64_t y = p.y << shift; y < (p.y + 1) << shift; ++y) tiles.insert(TileKey{z, x, y});
      }
    }
  }
  return {tiles.begin(), tiles.end()};
}

// A square of processing tiles, each with striped edges of all classes.
absl::StatusOr<BenchMap> SyntheticMap(semedge::db::Connection& conn) {
  BenchMap map;
  const int side = absl::GetFlag(FLAGS_tiles_per_side);
  std::vector<TileKey> processing;
  for (int dx = 0; dx < side; ++dx) {
    for (int dy = 0; dy < side; ++dy) {
      const TileKey tile = semedge::tiles::testing::TestProcessingTile(dx, dy);
      auto edges = semedge::tiles::testing::StripedEdges(tile, absl::GetFlag(FLAGS_edges_per_tile),
                                                         semedge::tiles::KnownClasses(), 450.0,
                                                         absl::GetFlag(FLAGS_vertices_per_edge));
      map.edges += static_cast<int64_t>(edges.size());
      SEMEDGE_RETURN_IF_ERROR(semedge::tiles::testing::PublishTile(conn, tile, 1, edges));
      processing.push_back(tile);
    }
  }
  const double tile_m =
      semedge::geo::TileSizeMeters(semedge::geo::kProcessingZoom, semedge::tiles::testing::kTestLatitudeDeg);
  map.processing_tiles = side * side;
  map.area_km2 = map.processing_tiles * tile_m * tile_m / 1e6;
  map.requested = RequestedTiles(processing);
  return map;
}

// The map that the system makes of drives in the built-in town: semedge-eval (beside this
// program) runs them through the services into the bench's database.
absl::StatusOr<BenchMap> ReconstructedMap(semedge::db::Connection& conn, const std::string& db_url,
                                          const char* argv0) {
  const std::filesystem::path bin = std::filesystem::absolute(argv0).parent_path();
  const std::filesystem::path out =
      std::filesystem::temp_directory_path() / absl::StrCat("semedge-bench-tiles-map-", getpid());
  std::filesystem::create_directories(out);
  std::cout << fmt::format("map: semedge-eval drives {} sessions of {} km in the built-in town (log: {}/eval.log)\n",
                           absl::GetFlag(FLAGS_map_sessions), absl::GetFlag(FLAGS_map_km), out.string())
            << std::flush;
  absl::StatusOr<std::unique_ptr<semedge::eval::ServiceProcess>> eval = semedge::eval::ServiceProcess::Start(
      "semedge-eval", (bin / "semedge-eval").string(),
      {"--world=builtin", absl::StrCat("--sessions=", absl::GetFlag(FLAGS_map_sessions)),
       absl::StrCat("--km_per_session=", absl::GetFlag(FLAGS_map_km)), "--seed=1",
       absl::StrCat("--db_url=", db_url), absl::StrCat("--out=", (out / "eval").string())},
      (out / "eval.log").string());
  if (!eval.ok()) return eval.status();
  while ((*eval)->Running()) std::this_thread::sleep_for(std::chrono::milliseconds(200));
  if (absl::Status stopped = (*eval)->Stop(); !stopped.ok()) {
    return absl::InternalError(absl::StrCat("semedge-eval failed:\n", (*eval)->LogTail()));
  }
  SEMEDGE_ASSIGN_OR_RETURN(semedge::db::Result rows, conn.Exec("SELECT z, x, y FROM tiles WHERE version > 0"));
  BenchMap map;
  std::vector<TileKey> processing;
  double area_m2 = 0.0;
  for (int r = 0; r < rows.rows(); ++r) {
    const TileKey tile{static_cast<int>(rows.GetInt64(r, 0)), rows.GetInt64(r, 1), rows.GetInt64(r, 2)};
    processing.push_back(tile);
    const semedge::geo::LonLatBox box = semedge::geo::TileBounds(tile);
    const double side_m = semedge::geo::TileSizeMeters(tile.z, 0.5 * (box.min_latitude_deg + box.max_latitude_deg));
    area_m2 += side_m * side_m;
  }
  if (processing.empty()) return absl::InternalError("semedge-eval published no tile");
  SEMEDGE_ASSIGN_OR_RETURN(semedge::db::Result edges, conn.Exec("SELECT count(*) FROM edges"));
  map.edges = edges.GetInt64(0, 0);
  map.processing_tiles = static_cast<int>(processing.size());
  map.area_km2 = area_m2 / 1e6;
  map.requested = RequestedTiles(processing);
  std::filesystem::remove_all(out);
  return map;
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
  const int db_connections =
      absl::GetFlag(FLAGS_db_connections) > 0 ? absl::GetFlag(FLAGS_db_connections) : max_concurrency;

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

  absl::StatusOr<BenchMap> map = absl::GetFlag(FLAGS_map) == "synthetic"
                                     ? SyntheticMap(*conn)
                                     : ReconstructedMap(*conn, (*pg)->url(), argv[0]);
  if (!map.ok()) {
    std::cerr << "bench: " << map.status() << "\n";
    return 1;
  }
  conn->ExecScript("ANALYZE").IgnoreError();
  const std::vector<TileKey>& tiles = map->requested;
  std::cout << fmt::format("map ({}): {} edges over {:.1f} km2 ({} processing tiles); {} tiles at z15-17\n",
                           absl::GetFlag(FLAGS_map), map->edges, map->area_km2, map->processing_tiles,
                           tiles.size());

  std::vector<Figures> results;
  // Raw libpq: one connection per worker, binary results.
  {
    std::string raw_sql = kRawSql;
    if (const std::string file = absl::GetFlag(FLAGS_raw_sql_file); !file.empty()) {
      std::ifstream in(file);
      raw_sql.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    }
    std::vector<PGconn*> raw(max_concurrency);
    for (PGconn*& c : raw) {
      c = PQconnectdb((*pg)->conninfo().c_str());
      PQclear(PQprepare(c, "tile", raw_sql.c_str(), 3, nullptr));
    }
    for (int concurrency : concurrencies) {
      results.push_back(Measure("raw_libpq", concurrency, seconds, tiles, [&](int w, const TileKey& key, size_t* size) {
        const std::string z = std::to_string(key.z), x = std::to_string(key.x), y = std::to_string(key.y);
        const char* values[] = {z.c_str(), x.c_str(), y.c_str()};
        PGresult* result = PQexecPrepared(raw[w], "tile", 3, values, nullptr, nullptr, 1);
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
    options.db_connections = db_connections;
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
    TileClients clients((*server)->port(), max_concurrency, "/tiles/", ".mvt", /*empty_ok=*/false);
    auto fetch = [&](int w, const TileKey& key, size_t* size) { return clients(w, key, size); };
    if (cached) {
      size_t ignored = 0;
      for (const TileKey& key : tiles) fetch(0, key, &ignored);
    }
    for (int concurrency : concurrencies) {
      results.push_back(Measure(cached ? "http_cached" : "http_uncached", concurrency, seconds, tiles, fetch));
    }
    (*server)->Shutdown();
  }

  // Martin, where given: the same tiles of the same edges over HTTP.
  std::string martin_note = "not measured: no --martin binary given";
  if (const std::string martin = absl::GetFlag(FLAGS_martin); !martin.empty()) {
    const std::filesystem::path work =
        std::filesystem::temp_directory_path() / absl::StrCat("semedge-bench-tiles-", getpid());
    std::filesystem::create_directories(work);
    if (absl::Status view = conn->ExecScript(kMartinViewSql); !view.ok()) {
      std::cerr << "bench: " << view << "\n";
      return 1;
    }
    absl::StatusOr<int> port = semedge::eval::PickFreePort();
    if (!port.ok()) return 1;
    std::ofstream(work / "martin.yaml") << MartinConfig(*port, (*pg)->url(), db_connections);
    absl::StatusOr<std::unique_ptr<semedge::eval::ServiceProcess>> process = semedge::eval::ServiceProcess::Start(
        "martin", martin, {"--config", (work / "martin.yaml").string()}, (work / "martin.log").string());
    if (!process.ok()) {
      std::cerr << "bench: " << process.status() << "\n";
      return 1;
    }
    TileClients clients(*port, max_concurrency, "/edges/", "", /*empty_ok=*/true);
    auto fetch = [&](int w, const TileKey& key, size_t* size) { return clients(w, key, size); };
    bool up = false;
    for (int i = 0; i < 300 && !up && (*process)->Running(); ++i) {
      auto res = clients.client(0).Get("/health");
      up = res && res->status == 200;
      if (!up) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    if (!up) {
      std::cerr << "bench: Martin did not come up:\n" << (*process)->LogTail() << "\n";
      return 1;
    }
    int64_t nonempty = 0;
    for (const TileKey& key : tiles) {
      size_t size = 0;
      if (fetch(0, key, &size) && size > 0) ++nonempty;
    }
    std::cout << fmt::format("martin: {} of {} tiles have features\n", nonempty, tiles.size());
    for (int concurrency : concurrencies) {
      results.push_back(Measure("martin", concurrency, seconds, tiles, fetch));
    }
    martin_note = fmt::format("Martin ({}) serving the view martin_edges (the published edges, one layer), cache off, "
                              "pool {} connections; peak {:.0f} MiB", martin, db_connections, (*process)->PeakRssMib());
    (void)(*process)->Stop();
    std::filesystem::remove_all(work);
  }

  auto tiles_per_s_of = [&](const std::string& mode, int concurrency) {
    for (const Figures& f : results) {
      if (f.mode == mode && f.concurrency == concurrency) return f.tiles_per_s;
    }
    return 0.0;
  };
  std::cout << fmt::format("{:<14} {:>5} {:>9} {:>7} {:>9} {:>9} {:>10} {:>9} {:>11} {:>14}\n", "mode", "conc",
                           "requests", "errors", "p50_ms", "p99_ms", "tiles/s", "bytes", "vs_raw_tps", "vs_martin_tps");
  nlohmann::json json_results = nlohmann::json::array();
  for (const Figures& f : results) {
    const double raw = tiles_per_s_of("raw_libpq", f.concurrency);
    const double martin = tiles_per_s_of("martin", f.concurrency);
    const double ratio = raw > 0 ? f.tiles_per_s / raw : 0.0;
    const double vs_martin = martin > 0 ? f.tiles_per_s / martin : 0.0;
    std::cout << fmt::format("{:<14} {:>5} {:>9} {:>7} {:>9.3f} {:>9.3f} {:>10.0f} {:>9.0f} {:>10.2f}x {:>13}\n",
                             f.mode, f.concurrency, f.requests, f.errors, f.p50_ms, f.p99_ms, f.tiles_per_s,
                             f.mean_bytes, ratio, martin > 0 ? fmt::format("{:.2f}x", vs_martin) : "-");
    json_results.push_back({{"mode", f.mode},
                            {"concurrency", f.concurrency},
                            {"requests", f.requests},
                            {"errors", f.errors},
                            {"seconds", f.seconds},
                            {"p50_ms", f.p50_ms},
                            {"p99_ms", f.p99_ms},
                            {"tiles_per_s", f.tiles_per_s},
                            {"mean_bytes", f.mean_bytes},
                            {"tiles_per_s_vs_raw", ratio},
                            {"tiles_per_s_vs_martin", martin > 0 ? nlohmann::json(vs_martin) : nlohmann::json()}});
  }
  if (const std::string out = absl::GetFlag(FLAGS_out); !out.empty()) {
    const nlohmann::json json = {{"benchmark", "tiles"},
                                 {"map", {{"kind", absl::GetFlag(FLAGS_map)},
                                          {"edges", map->edges},
                                          {"area_km2", map->area_km2},
                                          {"processing_tiles", map->processing_tiles},
                                          {"requested_tiles", tiles.size()},
                                          {"zooms", {15, 16, 17}}}},
                                 {"hardware_threads", std::thread::hardware_concurrency()},
                                 {"baseline", "raw_libpq: the canonical per-class ST_AsMVT query, prepared, binary results, "
                                              "one libpq connection per worker"},
                                 {"martin", martin_note},
                                 {"results", json_results}};
    std::ofstream(out) << json.dump(2) << "\n";
    std::cout << "wrote " << out << "\n";
  }
  return 0;
}
